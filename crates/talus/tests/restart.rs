//! Checkpoints: a restart continues bitwise identically, and damaged or foreign checkpoints
//! are refused with a message that says which.

use proptest::prelude::*;
use talus::checkpoint::Provenance;
use talus::glam::DVec3;
use talus::{CheckpointError, Simulation, Wall};

const HASH: u64 = 0x1234_5678;

/// Grains with EPSD rolling poured onto a vibrating floor in a box: tangential and rolling
/// history, a pour in progress and a moving wall, all at once.
fn build() -> Simulation {
    talus::benchmarks::shaken_pour().unwrap()
}

fn assert_same(a: &Simulation, b: &Simulation) {
    assert_eq!(a.step_count(), b.step_count());
    assert_eq!(a.time().to_bits(), b.time().to_bits());
    let (pa, pb) = (a.particles(), b.particles());
    assert_eq!(pa.ids(), pb.ids());
    for i in 0..pa.len() {
        for (u, v) in [
            (pa.positions()[i], pb.positions()[i]),
            (pa.velocities()[i], pb.velocities()[i]),
            (pa.angular_velocities()[i], pb.angular_velocities()[i]),
            (pa.forces()[i], pb.forces()[i]),
        ] {
            assert_eq!(u.to_array().map(f64::to_bits), v.to_array().map(f64::to_bits), "particle id {}", pa.ids()[i]);
        }
    }
}

#[test]
fn restart_is_bitwise_exact() {
    let n = 8000;
    let mut whole = build();
    whole.run(2 * n).unwrap();

    let mut first = build();
    first.run(n).unwrap();
    // The checkpoint is taken mid-pour, with sliding and rolling contacts.
    let pour = &first.pours()[0];
    assert!(
        pour.inserted > 0 && pour.inserted < pour.total(),
        "pour in progress: {} of {}",
        pour.inserted,
        pour.total()
    );
    assert!(first.pair_contact_count() > 20, "contacts at the checkpoint: {}", first.pair_contact_count());
    let bytes = first.checkpoint(&Provenance::hash_only(HASH));

    let mut resumed = build();
    resumed.restore(&bytes, &Provenance::hash_only(HASH)).unwrap();
    assert_same(&first, &resumed);
    resumed.run(n).unwrap();
    assert_same(&whole, &resumed);
    assert_eq!(whole.neighbor_rebuilds(), resumed.neighbor_rebuilds());
}

#[test]
fn damaged_and_foreign_checkpoints_are_refused_with_the_reason() {
    let mut sim = build();
    sim.run(3000).unwrap();
    let good = sim.checkpoint(&Provenance::hash_only(HASH));
    let fresh = || build();

    let mut s = fresh();
    let e = s.restore(&good[..good.len() / 2], &Provenance::hash_only(HASH)).unwrap_err();
    assert!(matches!(e, CheckpointError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("truncated"));

    let mut flipped = good.clone();
    let k = flipped.len() / 3;
    flipped[k] ^= 0x10;
    let e = fresh().restore(&flipped, &Provenance::hash_only(HASH)).unwrap_err();
    assert_eq!(e, CheckpointError::Corrupted, "{e}");

    // Resealed around bytes that do not follow the layout: malformed, not "corrupted".
    let mut longer = good[28..good.len() - 8].to_vec();
    longer.extend_from_slice(&[1, 2, 3]);
    let e = fresh().restore(&sealed(&longer), &Provenance::hash_only(HASH)).unwrap_err();
    assert_eq!(e.to_string(), "is malformed: 3 bytes after the end of the state");

    let mut other_version = good.clone();
    let older = talus::checkpoint::OLDEST_READ - 1;
    other_version[8..12].copy_from_slice(&older.to_le_bytes());
    let e = fresh().restore(&other_version, &Provenance::hash_only(HASH)).unwrap_err();
    assert!(matches!(e, CheckpointError::Version { found, .. } if found == older), "{e}");

    let e = fresh().restore(&good, &Provenance::hash_only(HASH + 1)).unwrap_err();
    assert!(matches!(e, CheckpointError::OtherScenario { .. }), "{e}");
    assert!(e.to_string().contains("another scenario"));

    let e = fresh().restore(b"a text file, not a checkpoint", &Provenance::hash_only(HASH)).unwrap_err();
    assert_eq!(e, CheckpointError::NotACheckpoint);

    // Built differently (one wall more): refused, naming what differs.
    let mut other = build();
    let m = talus::MaterialId(0);
    other.add_wall(Wall::plane(DVec3::Z * 0.05, -DVec3::Z, m).unwrap()).unwrap();
    let e = other.restore(&good, &Provenance::hash_only(HASH)).unwrap_err();
    assert!(e.to_string().contains("walls"), "{e}");

    // The good one still restores.
    fresh().restore(&good, &Provenance::hash_only(HASH)).unwrap();
}

/// A checkpoint names the input that changed since it was written.
#[test]
fn a_changed_input_file_is_named() {
    let mut sim = build();
    sim.run(200).unwrap();
    let was = Provenance::default().with("the scenario text", b"scenario").with("the mesh file box.stl", b"solid a");
    let bytes = sim.checkpoint(&was);
    build().restore(&bytes, &was).unwrap();
    let now = Provenance::default().with("the scenario text", b"scenario").with("the mesh file box.stl", b"solid b");
    let e = build().restore(&bytes, &now).unwrap_err();
    assert!(e.to_string().starts_with("written for another scenario: the mesh file box.stl changed (hash"), "{e}");
}

/// An edited checkpoint whose checksum was recomputed is still refused when its state is
/// impossible: two particles of one id, an orientation that is not a unit quaternion, a step
/// no run reaches.
#[test]
fn an_edited_checkpoint_with_a_good_checksum_is_refused_for_its_state() {
    use talus::checkpoint::{decode, encode};
    let mut sim = build();
    sim.run(300).unwrap();
    let p = Provenance::hash_only(HASH);
    let saved = decode(&sim.checkpoint(&p), &p).unwrap();
    let mut twin = saved.clone();
    twin.particles[1].id = twin.particles[0].id;
    let mut flat = saved.clone();
    flat.particles[0].q = talus::glam::DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0);
    let mut late = saved.clone();
    late.step = u64::MAX;
    for (edited, says) in [(twin, "two particles have id"), (flat, "not a unit quaternion"), (late, "beyond any run")] {
        let e = build().restore(&encode(&edited, &p), &p).unwrap_err();
        assert!(matches!(e, CheckpointError::Invalid(_)) && e.to_string().contains(says), "{e}");
    }
}

/// Found by the fuzz test below: a resealed checkpoint with a particle 1e300 m away made the
/// cell grid's size overflow. It must restore (the state is finite) and step or fail cleanly.
#[test]
fn regression_far_away_particle_in_a_checkpoint() {
    let mut sim = build();
    sim.run(1500).unwrap();
    let mut bytes = sim.checkpoint(&Provenance::hash_only(HASH));
    // The first particle's x coordinate: after the 28-byte header, 6 scalars (48 bytes), the
    // 3 vector gravity (24), 2 counts (16), the particle count (8) and its id (8).
    let at = 28 + 48 + 24 + 16 + 8 + 8;
    bytes[at..at + 8].copy_from_slice(&1e300f64.to_le_bytes());
    reseal(&mut bytes);
    let mut target = build();
    target.restore(&bytes, &Provenance::hash_only(HASH)).unwrap();
    let _ = target.run(10);
}

/// The checkpoint's checksum, recomputed after editing the payload (to fuzz the parser).
fn reseal(bytes: &mut [u8]) {
    let n = bytes.len();
    let sum = talus::checkpoint::fnv1a(&bytes[..n - 8]);
    bytes[n - 8..].copy_from_slice(&sum.to_le_bytes());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// Any edit of a checkpoint, resealed or not, is refused or restored: never a panic.
    #[test]
    fn checkpoint_reader_never_panics(edits in prop::collection::vec((0usize..100_000, any::<u8>()), 1..8), cut in 0usize..100_000, reseal_it in any::<bool>()) {
        let mut sim = build();
        sim.run(1500).unwrap();
        let mut bytes = sim.checkpoint(&Provenance::hash_only(HASH));
        for (at, v) in edits {
            let k = 28 + at % (bytes.len() - 36);
            bytes[k] = v;
        }
        if reseal_it {
            reseal(&mut bytes);
        } else {
            bytes.truncate(cut % (bytes.len() + 1));
        }
        let mut target = build();
        if target.restore(&bytes, &Provenance::hash_only(HASH)).is_ok() {
            // Whatever was restored must still step or fail cleanly.
            let _ = target.run(10);
        }
    }
}

/// A genuine checkpoint's payload, taken once: the base the sealed fuzz edits.
fn genuine_payload() -> &'static [u8] {
    static PAYLOAD: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    PAYLOAD.get_or_init(|| {
        let mut sim = build();
        sim.run(1500).unwrap();
        let bytes = sim.checkpoint(&Provenance::hash_only(HASH));
        bytes[28..bytes.len() - 8].to_vec()
    })
}

/// A checkpoint written at the step a pour added grains (the next step sets up first) keeps
/// the contact histories and that setup: it resumes bitwise.
#[test]
fn a_checkpoint_written_as_a_pour_adds_grains_resumes_bitwise() {
    let n = 3000;
    let mut whole = build();
    whole.run(n + 500).unwrap();
    let mut first = build();
    first.run(n - 1).unwrap();
    let before = first.pours()[0].inserted;
    first.run(1).unwrap();
    assert!(first.pours()[0].inserted > before, "the last step poured");
    let bytes = first.checkpoint(&Provenance::hash_only(HASH));
    let mut resumed = build();
    resumed.restore(&bytes, &Provenance::hash_only(HASH)).unwrap();
    resumed.run(500).unwrap();
    assert_same(&whole, &resumed);
    assert_eq!(whole.neighbor_rebuilds(), resumed.neighbor_rebuilds());
}

/// Checkpoints of format versions 4 (which lists no templates, material names, wall
/// fingerprints, servo states, sheared box or external forces), 5 (no sheared box nor external
/// forces) and 6 (no external forces) still resume bitwise.
#[test]
fn a_checkpoint_of_the_previous_formats_resumes() {
    let mut sim = build();
    sim.run(1500).unwrap();
    let mut s = sim.state();
    (s.templates, s.material_names, s.wall_prints, s.wall_servos) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let v7 = talus::checkpoint::encode(&s, &Provenance::hash_only(HASH));
    let payload = &v7[28..v7.len() - 8];
    // The four empty lists (a zero count each), the sheared box's absence (a zero byte) and
    // the external forces' absence (a zero count) stand before the inputs, which end it.
    let inputs = 8 + 8 + "the inputs".len() + 8;
    let cut = payload.len() - inputs;
    assert_eq!(payload[cut - 41..cut], [0u8; 41]);
    let v6 = sealed_as(6, &[&payload[..cut - 8], &payload[cut..]].concat());
    let v5 = sealed_as(5, &[&payload[..cut - 9], &payload[cut..]].concat());
    let v4 = sealed_as(4, &[&payload[..cut - 41], &payload[cut..]].concat());
    sim.run(500).unwrap();
    for old in [v4, v5, v6] {
        let mut resumed = build();
        resumed.restore(&old, &Provenance::hash_only(HASH)).unwrap();
        resumed.run(500).unwrap();
        assert_same(&sim, &resumed);
    }
}

/// Checkpoint bytes in a sound envelope (magic, version, length, hash and checksum all right)
/// around `payload`.
fn sealed(payload: &[u8]) -> Vec<u8> {
    sealed_as(talus::checkpoint::VERSION, payload)
}

/// [`sealed`] with the format version `version`.
fn sealed_as(version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(talus::checkpoint::MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&Provenance::hash_only(HASH).hash().to_le_bytes());
    out.extend_from_slice(payload);
    let sum = talus::checkpoint::fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// Eight bytes that steer a parser: small counts, zero, the largest integer, NaN,
/// infinities, negative and tiny numbers, or anything.
fn steering_word() -> impl Strategy<Value = u64> {
    prop_oneof![
        4 => 0u64..4,
        1 => Just(u64::MAX),
        1 => Just(1.0f64.to_bits()),
        1 => Just((-1.0f64).to_bits()),
        1 => Just(f64::NAN.to_bits()),
        1 => Just(f64::INFINITY.to_bits()),
        1 => Just(1e-300f64.to_bits()),
        1 => any::<u64>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    /// A genuine payload with words overwritten by steering values, and a quarter of the time
    /// cut short or lengthened, in a sound envelope: refused with a reason (truncated, impossible state, another
    /// simulation's) or restored and stepped; never a panic, never an allocation sized by an
    /// unchecked count.
    #[test]
    fn sealed_edited_checkpoints_never_panic(
        edits in prop::collection::vec((any::<prop::sample::Index>(), steering_word()), 1..6),
        shape in 0u8..4,
        cut in any::<prop::sample::Index>(),
        extra in prop::collection::vec(any::<u8>(), 1..16),
    ) {
        let mut payload = genuine_payload().to_vec();
        for (at, word) in edits {
            let k = at.index(payload.len() - 8);
            payload[k..k + 8].copy_from_slice(&word.to_le_bytes());
        }
        match shape {
            0 => payload.truncate(cut.index(payload.len())),
            1 => payload.extend_from_slice(&extra),
            _ => {}
        }
        let bytes = sealed(&payload);
        let mut target = build();
        if target.restore(&bytes, &Provenance::hash_only(HASH)).is_ok() {
            let _ = target.run(10);
        }
    }
}

/// A bed pressed by a servo lid: the lid's position and speed come back with the checkpoint,
/// and the restart continues bitwise.
#[test]
fn a_servo_wall_restarts_bitwise() {
    let make_with = |servo: bool| {
        let mut cfg = talus::SimConfig::new(5e-6).gravity(DVec3::new(0.0, 0.0, -9.81));
        cfg.domain = Some(talus::Region { min: DVec3::splat(-0.001), max: DVec3::new(0.011, 0.011, 0.02) });
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(talus::Material::new("grain", 1e7, 0.3, 2500.0, 0.3, 0.5)).unwrap();
        for (p, n) in [(DVec3::ZERO, DVec3::Z), (DVec3::ZERO, DVec3::X), (DVec3::ZERO, DVec3::Y)] {
            sim.add_wall(Wall::plane(p, n, m).unwrap()).unwrap();
        }
        for n in [-DVec3::X, -DVec3::Y] {
            sim.add_wall(Wall::plane(DVec3::splat(0.01), n, m).unwrap()).unwrap();
        }
        let lid = Wall::plane(DVec3::new(0.0, 0.0, 0.008), -DVec3::Z, m).unwrap();
        let lid = if servo { lid.with_servo(talus::wall::Servo::new(0.05, 0.05).unwrap()).unwrap() } else { lid };
        sim.add_wall(lid).unwrap();
        for k in 0..5 * 5 * 3 {
            let x = DVec3::new(1.2 + 1.9 * (k % 5) as f64, 1.2 + 1.9 * (k / 5 % 5) as f64, 1.2 + 1.9 * (k / 25) as f64);
            sim.add_particle(talus::ParticleSpec::new(x * 1e-3, 0.9e-3, m)).unwrap();
        }
        sim
    };
    let make = || make_with(true);
    let n = 4000;
    let mut whole = make();
    whole.run(2 * n).unwrap();
    let mut first = make();
    first.run(n).unwrap();
    let lid = first.walls()[5].servo.clone().unwrap();
    assert!(lid.offset > 1e-4 && lid.speed != 0.0, "the lid is on its way: {lid:?}");
    let bytes = first.checkpoint(&Provenance::hash_only(HASH));
    let mut resumed = make();
    resumed.restore(&bytes, &Provenance::hash_only(HASH)).unwrap();
    let state = |s: &talus::wall::Servo| [s.offset, s.speed, s.since, s.load].map(f64::to_bits);
    assert_eq!(state(resumed.walls()[5].servo.as_ref().unwrap()), state(&lid));
    resumed.run(n).unwrap();
    assert_same(&whole, &resumed);
    assert_eq!(state(whole.walls()[5].servo.as_ref().unwrap()), state(resumed.walls()[5].servo.as_ref().unwrap()));
    // A simulation without that servo refuses the checkpoint, saying why.
    let e = make_with(false).restore(&bytes, &Provenance::hash_only(HASH)).unwrap_err();
    assert!(e.to_string().contains("1 servo walls, this simulation 0"), "{e}");
}
