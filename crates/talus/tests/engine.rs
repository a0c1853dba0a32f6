//! Engine behaviour beyond the published cases: neighbour search against brute force,
//! determinism, history carried across rebuilds, time-step refusal, blow-up detection,
//! input validation.

use std::collections::BTreeSet;

use proptest::prelude::*;
use talus::glam::DVec3;
use talus::{
    Body, ContactLaw, Damping, Material, NormalModel, ParticleSpec, SimConfig, Simulation, TalusError, TangentialModel,
    Wall,
};

fn soft_linear() -> ContactLaw {
    ContactLaw {
        normal: NormalModel::Linear { stiffness: 10.0, damping: Damping::Restitution },
        tangential: TangentialModel::Linear { stiffness: 10.0 * 2.0 / 7.0, damping: Damping::None },
        ..ContactLaw::hertz_mindlin()
    }
}

/// Pairs in contact according to the engine's neighbour list.
fn engine_pairs(sim: &Simulation) -> BTreeSet<(u64, u64)> {
    sim.contacts()
        .into_iter()
        .filter_map(|c| match c.b {
            Body::Particle(b) => Some((c.a.min(b), c.a.max(b))),
            Body::Wall(_) => None,
        })
        .collect()
}

/// Pairs in contact by an O(N²) loop over all pairs.
fn brute_force_pairs(sim: &Simulation) -> BTreeSet<(u64, u64)> {
    let p = sim.particles();
    let mut out = BTreeSet::new();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            if (p.positions()[i] - p.positions()[j]).length() < p.radii()[i] + p.radii()[j] {
                let (a, b) = (p.ids()[i], p.ids()[j]);
                out.insert((a.min(b), a.max(b)));
            }
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random polydisperse clouds (size ratio up to 4): the contacts found through the cell
    /// grid and Verlet list equal a brute-force search, at the start and after many steps.
    #[test]
    fn neighbour_search_matches_brute_force(
        seed_pos in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0, 1.0f64..4.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0), 20..160),
        box_scale in 0.4f64..1.5,
        skin_frac in 0.05f64..1.0,
    ) {
        let r0 = 1e-3;
        let l = box_scale * r0 * 4.0 * (seed_pos.len() as f64).cbrt() * 2.5;
        let mut cfg = SimConfig::new(1e-4).contact_law(soft_linear()).skin(skin_frac * r0);
        cfg.max_overlap_fraction = f64::INFINITY;
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("m", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
        for &(x, y, z, rr, vx, vy, vz) in &seed_pos {
            let spec = ParticleSpec::new(DVec3::new(x, y, z) * l, r0 * rr, m).velocity(DVec3::new(vx, vy, vz) * 0.05);
            sim.add_particle(spec).unwrap();
        }
        sim.setup().unwrap();
        prop_assert_eq!(engine_pairs(&sim), brute_force_pairs(&sim));
        for _ in 0..6 {
            sim.run(40).unwrap();
            prop_assert_eq!(engine_pairs(&sim), brute_force_pairs(&sim));
        }
    }
}

/// A small pile poured onto a floor: friction, damping, walls, polydisperse sizes.
fn small_pile(skin: f64, n_side: usize) -> Simulation {
    let cfg = SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).skin(skin);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("sand", 1e7, 0.3, 2600.0, 0.5, 0.5)).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
    let (lo, hi) = (-1.5e-3, n_side as f64 * 3.2e-3 - 1.0e-3);
    for (p, nrm) in [
        (DVec3::splat(lo), DVec3::X),
        (DVec3::splat(lo), DVec3::Y),
        (DVec3::splat(hi), -DVec3::X),
        (DVec3::splat(hi), -DVec3::Y),
    ] {
        sim.add_wall(Wall::plane(p, nrm, m).unwrap()).unwrap();
    }
    let mut k = 0u64;
    for ix in 0..n_side {
        for iy in 0..n_side {
            for iz in 0..n_side {
                k += 1;
                let jitter = ((k * 2654435761) % 1000) as f64 / 1000.0;
                let r = 1e-3 * (1.0 + 0.5 * jitter);
                let x = DVec3::new(ix as f64 * 3.2e-3 + 0.3e-3 * jitter, iy as f64 * 3.2e-3, 2e-3 + iz as f64 * 3.2e-3);
                sim.add_particle(ParticleSpec::new(x, r, m)).unwrap();
            }
        }
    }
    sim
}

#[test]
fn two_runs_are_bitwise_identical() {
    let mut a = small_pile(2.5e-4, 5);
    let mut b = small_pile(2.5e-4, 5);
    a.run(10_000).unwrap();
    b.run(10_000).unwrap();
    assert!(a.contact_count() > 100, "the pile should be in contact: {}", a.contact_count());
    let pa = a.particles();
    let pb = b.particles();
    for i in 0..pa.len() {
        for (u, v) in [
            (pa.positions()[i], pb.positions()[i]),
            (pa.velocities()[i], pb.velocities()[i]),
            (pa.angular_velocities()[i], pb.angular_velocities()[i]),
        ] {
            assert_eq!(u.to_array().map(f64::to_bits), v.to_array().map(f64::to_bits), "particle {i}");
        }
    }
}

#[test]
fn rebuilds_only_when_half_skin_is_exceeded() {
    let skin = 1e-3;
    let mut sim = Simulation::new(SimConfig::new(1e-4).skin(skin).contact_law(soft_linear())).unwrap();
    let m = sim.add_material(Material::new("m", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
    let (v, dt, steps) = (0.7, 1e-4, 1000u64);
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m).velocity(DVec3::X * v)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.1, 0.0), 1e-3, m)).unwrap();
    sim.run(steps).unwrap();
    // One build at setup, then one each time the mover has gone more than skin/2 = 0.5 mm,
    // which takes ceil(0.5 mm / 70 µm) = 8 steps.
    let per_build = (0.5 * skin / (v * dt)).ceil() as u64;
    let expected = 1 + steps / per_build;
    let got = sim.neighbor_rebuilds();
    assert!(got.abs_diff(expected) <= 1, "rebuilds {got}, expected about {expected}");
}

#[test]
fn history_survives_many_rebuilds() {
    // A sphere rolling down an incline needs its static-friction spring; with a tiny skin the
    // list is rebuilt every few steps, and the rolling acceleration 5/7 g sin θ must still hold.
    let (g, th) = (9.81_f64, 20.0_f64.to_radians());
    let gv = DVec3::new(g * th.sin(), 0.0, -g * th.cos());
    let cfg = SimConfig::new(1e-5).gravity(gv).skin(1e-6);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("soft", 1e7, 0.3, 2500.0, 0.3, 0.3)).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
    let r = 5e-3;
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r - 5.6e-6), r, m)).unwrap();
    sim.run(5000).unwrap();
    let (t1, v1) = (sim.time(), sim.particles().velocities()[0].x);
    sim.run(10000).unwrap();
    let a = (sim.particles().velocities()[0].x - v1) / (sim.time() - t1);
    let expected = 5.0 / 7.0 * g * th.sin();
    // Rolling without slip: the contact point is at rest. Were the spring reset at each
    // rebuild, only the dashpot would resist and the sphere would creep at about 1 mm/s.
    let p = sim.particles();
    let overlap = r - p.positions()[0].z;
    let slip = p.velocities()[0].x - (r - 0.5 * overlap) * p.angular_velocities()[0].y;
    assert!(slip.abs() < 1e-5, "slip velocity {slip} m/s");
    assert!(sim.neighbor_rebuilds() > 1000, "rebuilds: {}", sim.neighbor_rebuilds());
    assert!((a - expected).abs() < 0.01 * expected, "a = {a}, expected {expected}");
}

#[test]
fn pair_history_survives_rebuilds() {
    // Two spheres side by side on a floor, the right one pushed sideways by gravity's
    // tilt: their contact carries tangential history. Compare a run with one list build and
    // a run with a build every step: the trajectories agree to round-off.
    let make = |skin: f64| {
        let cfg = SimConfig::new(1e-5).gravity(DVec3::new(-0.5, 0.2, -9.81)).skin(skin);
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("soft", 1e7, 0.3, 2500.0, 0.3, 0.8)).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
        sim.add_wall(Wall::plane(DVec3::new(0.0, 0.0, 0.0), DVec3::X, m).unwrap().rigid()).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(1e-3, 0.0, 1e-3), 1e-3, m)).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(2.999e-3, 0.0, 1e-3), 1e-3, m)).unwrap();
        sim
    };
    let mut a = make(1e-2);
    let mut b = make(1e-9);
    a.run(4000).unwrap();
    b.run(4000).unwrap();
    let (ra, rb) = (a.neighbor_rebuilds(), b.neighbor_rebuilds());
    assert!(rb > 1000 && ra < 3, "rebuilds {ra} and {rb}");
    let ca = a.contacts();
    assert!(ca.iter().any(|c| matches!(c.b, Body::Particle(_)) && c.tangential_force.length() > 1e-9));
    for i in 0..2 {
        let (xa, xb) = (a.particles().positions()[i], b.particles().positions()[i]);
        assert!((xa - xb).length() < 1e-12, "particle {i}: {xa} vs {xb}");
        let (wa, wb) = (a.particles().angular_velocities()[i], b.particles().angular_velocities()[i]);
        assert!((wa - wb).length() < 1e-7 * wa.length().max(1e-3), "spin {i}: {wa} vs {wb}");
    }
}

#[test]
fn too_large_time_step_is_refused_with_its_cause() {
    let mut sim = Simulation::new(SimConfig::new(1e-4)).unwrap();
    let m = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::X * 0.01, 4e-4, m)).unwrap();
    let err = sim.step().unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, TalusError::UnstableTimestep { .. }), "{msg}");
    assert!(msg.contains("glass") && msg.contains("4.0000e-4") && msg.contains("Rayleigh"), "{msg}");
    // The explicit override runs.
    let mut ok = Simulation::new(SimConfig::new(1e-4).allow_unstable_dt(true)).unwrap();
    let m = ok.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
    ok.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m)).unwrap();
    ok.step().unwrap();
}

#[test]
fn linear_critical_step_names_the_spring() {
    let mut sim = Simulation::new(SimConfig::new(1e-2).contact_law(ContactLaw::linear(1e3, 5e3))).unwrap();
    let m = sim.add_material(Material::new("beads", 1e7, 0.3, 1000.0, 0.9, 0.4)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m)).unwrap();
    let c = sim.critical_step().unwrap().unwrap();
    let mass = 1000.0 * 4.0 / 3.0 * std::f64::consts::PI * 1e-9;
    assert!((c.dt - std::f64::consts::PI * (mass / 5e3).sqrt()).abs() < 1e-15);
    assert!(c.limiter.contains("5.0000e3"), "{}", c.limiter);
}

#[test]
fn blow_up_is_reported_with_step_and_particle() {
    let cfg = SimConfig::new(2e-5).contact_law(ContactLaw::hertz_mindlin()).allow_unstable_dt(true);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m).velocity(DVec3::X * 30.0)).unwrap();
    let id = sim.add_particle(ParticleSpec::new(DVec3::X * 3e-3, 5e-4, m).velocity(-DVec3::X * 30.0)).unwrap();
    let err = sim.run(1000).unwrap_err();
    match &err {
        TalusError::BlowUp { step, particle_id, reason, .. } => {
            assert!(*step > 0 && *step < 1000);
            assert_eq!(*particle_id, id, "the smaller sphere is named");
            assert!(reason.contains("overlap"), "{reason}");
        }
        other => panic!("expected a blow-up, got {other}"),
    }
    // It never silently continues.
    assert!(sim.step().is_err());
}

#[test]
fn fixed_particles_do_not_move_and_stop_others() {
    let cfg = SimConfig::new(2e-7).gravity(DVec3::new(0.0, 0.0, -9.81));
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.5, 0.4)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1e-3, m).fixed()).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 2.01e-3), 1e-3, m)).unwrap();
    sim.run(50_000).unwrap();
    let p = sim.particles();
    assert_eq!(p.positions()[0], DVec3::ZERO);
    assert!(
        p.positions()[1].z > 1.99e-3 && p.positions()[1].z < 2.0e-3,
        "rests on the fixed one: {}",
        p.positions()[1].z
    );
}

#[test]
fn bad_input_is_rejected_with_the_field() {
    let mut sim = Simulation::new(SimConfig::new(1e-6)).unwrap();
    let m = sim.add_material(Material::new("glass", 6.3e10, 0.24, 2500.0, 0.5, 0.4)).unwrap();
    let e = sim.add_particle(ParticleSpec::new(DVec3::ZERO, -1.0, m)).unwrap_err().to_string();
    assert!(e.contains("radius"), "{e}");
    let e = sim.add_particle(ParticleSpec::new(DVec3::new(f64::NAN, 0.0, 0.0), 1.0, m)).unwrap_err().to_string();
    assert!(e.contains("position"), "{e}");
    let e = sim.add_particle(ParticleSpec::new(DVec3::ZERO, 1.0, talus::MaterialId(3))).unwrap_err().to_string();
    assert!(e.contains("material index 3"), "{e}");
    let e = sim.add_material(Material::new("x", 1e9, 0.7, 1000.0, 0.5, 0.5)).unwrap_err().to_string();
    assert!(e.contains("poisson"), "{e}");
    assert!(Simulation::new(SimConfig::new(0.0)).unwrap_err().to_string().contains("dt"));
    assert!(Wall::plane(DVec3::ZERO, DVec3::ZERO, m).is_err());
    let e = sim
        .set_pair(m, m, talus::PairOverride { restitution: Some(1.5), ..Default::default() })
        .and_then(|_| sim.setup())
        .unwrap_err()
        .to_string();
    assert!(e.contains("restitution"), "{e}");
}

/// A bed of 6000 polydisperse Hertz–Mindlin grains with rolling resistance, a frozen base,
/// walls and gravity, settling with neighbour rebuilds on `threads` threads.
fn threaded_bed(threads: usize) -> Simulation {
    bed_of(threads, true)
}

/// [`threaded_bed`] with the orientations advanced or not.
fn bed_of(threads: usize, orientation: bool) -> Simulation {
    let law = ContactLaw {
        rolling: talus::contact::RollingModel::Epsd { damping_ratio: 0.3 },
        ..ContactLaw::hertz_mindlin()
    };
    bed_with(threads, orientation, law, false)
}

/// A polydisperse bed of 6000 grains falling onto a frozen base between walls in x, under
/// `law`; periodic along y or walled there too.
fn bed_with(threads: usize, orientation: bool, law: ContactLaw, periodic_y: bool) -> Simulation {
    use talus::insert::{random_pack, rng, PackTarget, SizeDistribution};
    use talus::Region;
    let mut cfg = SimConfig::new(2e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(law).threads(threads);
    cfg.orientation = orientation;
    let region = Region { min: DVec3::new(0.0, 0.0, 0.0), max: DVec3::new(0.04, 0.03, 0.045) };
    if periodic_y {
        cfg.periodic = [false, true, false];
        cfg.domain = Some(Region { min: DVec3::new(-0.01, 0.0, -0.01), max: DVec3::new(0.05, 0.03, 0.1) });
    }
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("g", 1e7, 0.3, 2500.0, 0.5, 0.5).with_rolling_friction(0.1)).unwrap();
    for (p, n) in [(DVec3::ZERO, DVec3::Z), (DVec3::ZERO, DVec3::X), (DVec3::new(0.04, 0.0, 0.0), -DVec3::X)] {
        sim.add_wall(Wall::plane(p, n, m).unwrap()).unwrap();
    }
    let sizes = SizeDistribution::Uniform { min: 0.6e-3, max: 1.2e-3 };
    let placed = random_pack(&region, &sizes, PackTarget::Count(6000), &[], &mut rng(7), "bed").unwrap();
    for (k, q) in placed.iter().enumerate() {
        let spec = ParticleSpec::new(q.position, q.radius, m).velocity(DVec3::new(
            0.1 * ((k % 7) as f64 - 3.0),
            0.1 * ((k % 5) as f64 - 2.0),
            -0.2,
        ));
        sim.add_particle(if q.position.z < 2e-3 { spec.fixed() } else { spec }).unwrap();
    }
    sim
}

/// Every particle's position, velocity, spin, force and orientation, as bits, by id.
fn state_bits(s: &Simulation) -> Vec<(u64, [u64; 16])> {
    let p = s.particles();
    let mut v: Vec<(u64, [u64; 16])> = (0..p.len())
        .map(|i| {
            let (x, v, w, f) = (p.positions()[i], p.velocities()[i], p.angular_velocities()[i], p.forces()[i]);
            let q = p.orientations()[i].to_array();
            let mut b = [0u64; 16];
            for (k, a) in [x, v, w, f].iter().flat_map(|a| a.to_array()).chain(q).enumerate() {
                b[k] = a.to_bits();
            }
            (p.ids()[i], b)
        })
        .collect();
    v.sort_by_key(|e| e.0);
    v
}

/// The id of the first particle whose [`state_bits`] in `s` differ from `reference`.
fn first_difference(reference: &[(u64, [u64; 16])], s: &Simulation) -> Option<u64> {
    let k = state_bits(s);
    assert_eq!(k.len(), reference.len(), "particle counts");
    reference.iter().zip(&k).find(|(a, b)| a != b).map(|(a, _)| a.0)
}

/// The walls' total forces and torques, as bits.
fn wall_bits(s: &Simulation) -> Vec<u64> {
    s.wall_forces().iter().chain(s.wall_torques()).flat_map(|v| v.to_array().map(f64::to_bits)).collect()
}

/// `make(threads)` advanced `a + b` single steps on one thread (which never defer or fuse),
/// then through `run(a)` and `run(b)` on one and on two threads: the time, every particle's
/// state and the walls' totals the same to the bit. Returns the single-stepped simulation.
fn runs_match_single_steps(what: &str, make: impl Fn(usize) -> Simulation, (a, b): (u64, u64)) -> Simulation {
    let mut stepped = make(1);
    for _ in 0..a + b {
        stepped.step().unwrap();
    }
    let reference = state_bits(&stepped);
    for threads in [1, 2] {
        let mut run = make(threads);
        run.run(a).unwrap();
        run.run(b).unwrap();
        assert_eq!(run.step_count(), a + b);
        assert_eq!(run.time().to_bits(), stepped.time().to_bits(), "{what}, {threads} threads");
        let first = first_difference(&reference, &run);
        assert_eq!(first, None, "{what}, {threads} threads: differs first at particle {first:?}");
        assert_eq!(wall_bits(&run), wall_bits(&stepped), "{what}, {threads} threads: the walls' totals");
    }
    stepped
}

/// A linear spring–dashpot with damping per mass and no tangential dashpot, as LAMMPS's
/// `gran/hooke/history` (kₜ = 2/7 kₙ), for grains of a millimetre.
fn hooke_law() -> ContactLaw {
    use talus::contact::{Damping, NormalModel, TangentialModel};
    ContactLaw {
        normal: NormalModel::Linear { stiffness: 2e3, damping: Damping::PerMass(300.0) },
        tangential: TangentialModel::Linear { stiffness: 2e3 * 2.0 / 7.0, damping: Damping::None },
        ..ContactLaw::hertz_mindlin()
    }
}

/// The fast path of plain laws (batches of pairs evaluated four at a time) gives the general
/// kernel's bits: Hertz–Mindlin with restitution damping, a linear spring–dashpot with damping
/// per mass and no tangential dashpot (LAMMPS's `gran/hooke/history`), and one with
/// restitution damping on both springs; a bed periodic along y (rows through the minimum
/// image and rows without), on one thread and on two, every particle compared bit for bit
/// after 1500 steps with rebuilds.
#[test]
fn fast_path_is_the_general_path_to_the_bit() {
    use talus::contact::{Damping, TangentialModel};
    let hooke = hooke_law();
    let linear = ContactLaw {
        tangential: TangentialModel::Linear { stiffness: 1e3, damping: Damping::Restitution },
        ..ContactLaw::linear(2e3, 1e3)
    };
    for (name, law) in [("Hertz-Mindlin", ContactLaw::hertz_mindlin()), ("hooke", hooke), ("linear", linear)] {
        let mut runs = Vec::new();
        for (general, threads) in [(true, 1), (false, 1), (false, 2)] {
            let mut sim = bed_with(threads, false, law, true);
            sim.use_general_path(general);
            sim.run(1500).unwrap();
            runs.push(sim);
        }
        let reference = state_bits(&runs[0]);
        assert!(runs[0].neighbor_rebuilds() > 3, "{name}: rebuilt {} times", runs[0].neighbor_rebuilds());
        assert!(runs[0].pair_contact_count() > 300, "{name}: {} contacts", runs[0].pair_contact_count());
        for (sim, what) in runs.iter().zip(["", "fast path", "fast path on 2 threads"]).skip(1) {
            assert_eq!(sim.pair_contact_count(), runs[0].pair_contact_count(), "{name}, {what}");
            let first = first_difference(&reference, sim);
            assert_eq!(first, None, "{name}: the {what} differs first at particle {first:?}");
        }
    }
}

/// A flow down a rough incline without walls, periodic in x and y: 4000 grains above a frozen
/// base of fixed ones, gravity tilted by 26° (LAMMPS's chute in small).
fn incline(threads: usize, law: ContactLaw) -> Simulation {
    incline_of(threads, law, 1)
}

/// [`incline`] `wide` times as long in x, with `wide` times as many grains.
fn incline_of(threads: usize, law: ContactLaw, wide: usize) -> Simulation {
    use talus::insert::{random_pack, rng, PackTarget, SizeDistribution};
    use talus::Region;
    let (s, c) = 26f64.to_radians().sin_cos();
    let mut cfg = SimConfig::new(2e-6).gravity(9.81 * DVec3::new(s, 0.0, -c)).contact_law(law).threads(threads);
    cfg.periodic = [true, true, false];
    let lx = 0.03 * wide as f64;
    cfg.domain = Some(Region { min: DVec3::new(0.0, 0.0, -0.01), max: DVec3::new(lx, 0.02, 0.12) });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("g", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
    let region = Region { min: DVec3::new(0.0, 0.0, 0.0), max: DVec3::new(lx, 0.02, 0.045) };
    let sizes = SizeDistribution::Uniform { min: 0.6e-3, max: 1.0e-3 };
    let count = PackTarget::Count(4000 * wide);
    let placed = random_pack(&region, &sizes, count, &[], &mut rng(11), "incline").unwrap();
    for (k, q) in placed.iter().enumerate() {
        let v = DVec3::new(0.2 * ((k % 7) as f64 - 3.0), 0.2 * ((k % 5) as f64 - 2.0), -0.3);
        let spec = ParticleSpec::new(q.position, q.radius, m).velocity(v);
        sim.add_particle(if q.position.z < 2.5e-3 { spec.fixed() } else { spec }).unwrap();
    }
    sim
}

/// Without walls, [`Simulation::run`] opens each next step inside the force stage (block by
/// block as each block's forces are final; with threads, once the blocks whose rows reach it
/// are through their first pass):
/// the same bits as steps taken one at a time (which never fuse), on one thread and on two,
/// for a Hertz–Mindlin and a linear law, after 1500 steps with rebuilds.
#[test]
fn fused_opening_changes_no_bit() {
    for (name, law) in [("Hertz-Mindlin", ContactLaw::hertz_mindlin()), ("hooke", hooke_law())] {
        let stepped = runs_match_single_steps(name, |threads| incline(threads, law), (1000, 500));
        assert!(stepped.neighbor_rebuilds() > 3, "{name}: rebuilt {} times", stepped.neighbor_rebuilds());
        assert!(stepped.pair_contact_count() > 300, "{name}: {} contacts", stepped.pair_contact_count());
    }
}

/// Many force blocks on several threads: 20,000 grains (ten blocks) down the incline, whose
/// threads run first passes in runs of blocks, take blocks from each other and open each block
/// once the blocks whose rows reach it are through. On 2, 3 and 4 threads (more threads than
/// this machine's cores: more taking), in the fast and the general kernel, every particle's
/// state is bitwise that of one thread.
#[test]
fn many_blocks_on_threads_give_the_bits_of_one_thread() {
    let law = hooke_law();
    let run = |threads: usize, general: bool| {
        let mut sim = incline_of(threads, law, 5);
        sim.use_general_path(general);
        // Two runs: the last step of a run opens no next step, so the trajectory crosses one
        // unfused step in its middle.
        sim.run(300).unwrap();
        sim.run(100).unwrap();
        sim
    };
    let one = run(1, false);
    assert!(one.particles().len() >= 20_000 && one.neighbor_rebuilds() > 2, "{} rebuilds", one.neighbor_rebuilds());
    assert!(one.pair_contact_count() > 2000, "{} contacts", one.pair_contact_count());
    let reference = state_bits(&one);
    for (threads, general) in [(2, false), (3, false), (4, false), (3, true)] {
        let sim = run(threads, general);
        let first = first_difference(&reference, &sim);
        assert_eq!(first, None, "{threads} threads (general kernel {general}): differs first at particle {first:?}");
        assert_eq!(sim.contact_count(), one.contact_count());
    }
}

/// With walls `run` defers each closing kick to the next step's opening pass (`talus run`
/// steps this way): the bits, the walls' totals included, are those of single steps (a bed
/// on three planes with a frozen base and rolling resistance, 1 and 2 threads).
#[test]
fn run_with_walls_gives_the_bits_of_single_steps() {
    let law = ContactLaw::hertz_mindlin();
    let stepped = runs_match_single_steps("bed", |threads| bed_with(threads, true, law, false), (400, 200));
    let wall_contacts = stepped.contact_count() - stepped.pair_contact_count();
    assert!(wall_contacts > 20, "{wall_contacts} wall contacts");
}

/// Orientations off change nothing else: positions, velocities, spins and forces are bitwise
/// those of a run that advances them, and the orientations stay as inserted.
#[test]
fn orientation_off_changes_only_the_orientations() {
    let (mut on, mut off) = (bed_of(1, true), bed_of(1, false));
    on.run(1000).unwrap();
    off.run(1000).unwrap();
    let (a, b) = (on.particles(), off.particles());
    assert_eq!(a.positions(), b.positions());
    assert_eq!(a.velocities(), b.velocities());
    assert_eq!(a.angular_velocities(), b.angular_velocities());
    assert_eq!(a.forces(), b.forces());
    assert!(b.orientations().iter().all(|q| *q == talus::glam::DQuat::IDENTITY));
    let turned = a.orientations().iter().filter(|q| **q != talus::glam::DQuat::IDENTITY).count();
    assert!(turned > a.len() / 2, "with orientations on, {turned} of {} grains turned", a.len());
}

/// The same trajectory, bit for bit, on 1, 2 and 4 threads: every particle's state, the
/// contact count, the rebuilds and the energy.
#[test]
fn threads_give_bitwise_the_same_trajectory() {
    let mut runs: Vec<Simulation> = [1, 2, 4].into_iter().map(threaded_bed).collect();
    for sim in &mut runs {
        sim.run(3000).unwrap();
    }
    let reference = state_bits(&runs[0]);
    assert!(runs[0].neighbor_rebuilds() > 3, "rebuilt {} times", runs[0].neighbor_rebuilds());
    assert!(runs[0].contact_count() > 500, "{} contacts", runs[0].contact_count());
    for (sim, threads) in runs.iter().zip([1, 2, 4]).skip(1) {
        assert_eq!(sim.neighbor_rebuilds(), runs[0].neighbor_rebuilds(), "{threads} threads");
        assert_eq!(sim.contact_count(), runs[0].contact_count(), "{threads} threads");
        assert_eq!(sim.kinetic_energy().0.to_bits(), runs[0].kinetic_energy().0.to_bits(), "{threads} threads");
        let first = first_difference(&reference, sim);
        assert_eq!(first, None, "{threads} threads differ from 1 first at particle {first:?}");
    }
}
