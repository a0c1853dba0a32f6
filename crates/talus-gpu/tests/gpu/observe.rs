//! A series row's figures observed on the device, without the state's return to the host,
//! against the host's figures of the same state once it has come back (part of the GPU test
//! binary, `gpu.rs`).

use glam::DVec3;
use talus::{ParticleSpec, SimConfig, Simulation};
use talus_gpu::{DeviceRun, GpuOptions, Observation};

use super::{dimer_box, gpu, settle_box};

/// The host's figures of its state, as `Observation` holds them.
fn host_figures(sim: &Simulation, left: u64) -> Observation {
    Observation {
        kinetic: sim.kinetic_energy(),
        potential: sim.gravitational_energy(),
        elastic: sim.elastic_energy(),
        contacts: sim.contact_count() as u64,
        pair_contacts: sim.pair_contact_count() as u64,
        max_overlap_ratio: sim.max_overlap_ratio(),
        left,
        wall_forces: sim.wall_forces().to_vec(),
        wall_torques: sim.wall_torques().to_vec(),
        servo_offsets: sim.walls().iter().filter_map(|w| w.servo.as_ref().map(|s| s.offset_at(sim.time()))).collect(),
    }
}

/// `settle` steps with the state brought back, then `observed` steps observed on the device;
/// the observation and the host's figures of the same state once it has come back.
fn observed_and_host(make: impl Fn() -> Simulation, settle: u64, observed: u64) -> Option<(Observation, Observation)> {
    let g = gpu()?;
    let mut sim = make();
    let mut run = DeviceRun::new(GpuOptions::default());
    run.advance(&g, &mut sim, settle).unwrap();
    let (step, lost) = (sim.step_count(), sim.lost_particles());
    let seen = run.advance_observed(&g, &mut sim, observed).unwrap().expect("nothing of the host's is due");
    // The host's state stayed where it was; the device's went on.
    assert_eq!((sim.step_count(), run.ahead()), (step, observed));
    run.catch_up(&g, &mut sim).unwrap();
    assert_eq!((sim.step_count(), run.ahead()), (step + observed, 0));
    // Observed again at the same state on a second device run: the same bits.
    let mut again = make();
    let mut run2 = DeviceRun::new(GpuOptions::default());
    run2.advance(&g, &mut again, settle).unwrap();
    let twice = run2.advance_observed(&g, &mut again, observed).unwrap().unwrap();
    assert_eq!(seen, twice, "two observations of the same run differ");
    Some((seen, host_figures(&sim, sim.lost_particles() - lost)))
}

/// `a` within `rel` of `b` (relative to `scale`).
fn near(what: &str, a: f64, b: f64, rel: f64, scale: f64) {
    assert!((a - b).abs() <= rel * scale, "{what}: device {a:e}, host {b:e} (bound {:e})", rel * scale);
}

/// Device and host figures of one state agree within f32's round-off: the device sums f32
/// terms per workgroup, the host re-evaluates each in f64 from the f32 state it took back.
/// The walls' loads only `at_rest`: the device's are those of the step's force evaluation,
/// whose dashpots see the half-step velocities (as the CPU engine's own, stepping), the host
/// evaluates its forces afresh at the full-step velocities it took back.
fn assert_alike(dev: &Observation, host: &Observation, (weight, size): (f64, f64), at_rest: bool) {
    eprintln!("device {dev:?}\nhost   {host:?}");
    let (kt, kr) = (host.kinetic.0, host.kinetic.1);
    near("translational kinetic energy", dev.kinetic.0, kt, 1e-5, kt);
    near("rotational kinetic energy", dev.kinetic.1, kr, 1e-5, kr);
    near("potential energy", dev.potential, host.potential, 1e-6, weight * size);
    // An overlap of 10⁻⁶ of a radius keeps 10⁻⁴ of itself through f32 positions.
    near("elastic energy", dev.elastic, host.elastic, 1e-3, host.elastic);
    near("largest overlap", dev.max_overlap_ratio, host.max_overlap_ratio, 1e-3, host.max_overlap_ratio);
    // A contact at the threshold of touching may count on one side only.
    let slack = 2 + host.contacts / 200;
    assert!(dev.contacts.abs_diff(host.contacts) <= slack, "contacts {} against {}", dev.contacts, host.contacts);
    assert!(dev.pair_contacts.abs_diff(host.pair_contacts) <= slack, "pairs {dev:?} against {host:?}");
    assert_eq!(dev.left, host.left, "particles out of the domain");
    assert_eq!(dev.wall_forces.len(), host.wall_forces.len());
    for w in (0..dev.wall_forces.len()).filter(|_| at_rest) {
        for k in 0..3 {
            near(&format!("wall {w} force {k}"), dev.wall_forces[w][k], host.wall_forces[w][k], 2e-3, weight);
            near(&format!("wall {w} torque {k}"), dev.wall_torques[w][k], host.wall_torques[w][k], 2e-3, weight * size);
        }
    }
}

/// A settled box of 144 spheres: the device's row is the host's row of the state it gives
/// back, and the walls carry the bed's weight (Σ of the walls' forces = M g, the bed at rest).
#[test]
fn a_row_observed_on_the_device_is_the_hosts_row_of_the_same_state() {
    let (n_side, layers) = (6, 4);
    let Some((dev, host)) = observed_and_host(|| settle_box(n_side, layers), 8000, 200) else { return };
    let sim = settle_box(n_side, layers);
    let mass: f64 = sim.particles().masses().iter().sum();
    let weight = mass * 9.81;
    assert_alike(&dev, &host, (weight, n_side as f64 * 2.6e-3), true);
    // What a bed still ringing at rest (10⁻¹⁰ J against 5×10⁻⁵ J of potential energy, its
    // contacts' periods ~10⁻⁴ s) leaves of M a: measured 0.15 % of M g.
    let total: DVec3 = dev.wall_forces.iter().sum();
    assert!((total - DVec3::new(0.0, 0.0, -weight)).length() < 1e-2 * weight, "walls carry {total}, weight {weight}");
    assert!(host.contacts > 200 && host.elastic > 0.0, "a bed in contact: {host:?}");
}

/// Dimers (rigid clumps of two spheres) in the box: a clump's kinetic energy is its body's,
/// its rotational part from its angular momentum in its principal frame.
#[test]
fn a_row_of_clumps_observed_on_the_device_is_the_hosts_row() {
    let (n_side, layers) = (6, 3);
    let Some((dev, host)) = observed_and_host(|| dimer_box(n_side, layers), 3000, 100) else { return };
    let mass: f64 = dimer_box(n_side, layers).clumps().bodies().iter().map(|b| b.mass).sum();
    assert!(host.kinetic.1 > 0.0, "the dimers turn: {host:?}");
    assert_alike(&dev, &host, (mass * 9.81, n_side as f64 * 2.6e-3), false);
}

/// Spheres falling out of an open domain: those whose centre has left it are counted and left
/// out of the row, as the host removes them when the state comes back.
#[test]
fn particles_that_left_the_domain_are_left_out_of_the_row() {
    let make = || {
        let mut cfg = SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81));
        cfg.domain = Some(talus::Region { min: DVec3::splat(-0.01), max: DVec3::splat(0.01) });
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(talus::Material::new("glass", 5e6, 0.3, 2500.0, 0.5, 0.5)).unwrap();
        // A column of spheres, the lowest 2 mm above the domain's floor: after 0.03 s the
        // lower ones have fallen through it (g t²/2 = 4.4 mm).
        for k in 0..8 {
            let x = DVec3::new(0.0, 0.0, -0.008 + 2.5e-3 * k as f64);
            sim.add_particle(ParticleSpec::new(x, 1e-3, m)).unwrap();
        }
        sim
    };
    let Some((dev, host)) = observed_and_host(make, 1000, 2000) else { return };
    assert!(dev.left > 0 && dev.left < 8, "some, not all, left: {dev:?}");
    assert_alike(&dev, &host, (8.0 * 2500.0 * 4.19e-9 * 9.81, 0.02), false);
    // Once an observation has counted them, the next stretch brings the state back and the
    // host removes them (they would crowd the grid's border cells on the device).
    let (Some(g), mut sim) = (gpu(), make()) else { return };
    let mut run = DeviceRun::new(GpuOptions::default());
    run.advance(&g, &mut sim, 1000).unwrap();
    let seen = run.advance_observed(&g, &mut sim, 2000).unwrap().expect("nothing of the host's is due");
    assert_eq!(seen.left, dev.left);
    let next = run.advance_observed(&g, &mut sim, 10).unwrap();
    assert!(next.is_none() && run.ahead() == 0, "the state came back");
    assert_eq!((sim.lost_particles(), sim.particles().len() as u64), (dev.left, 8 - dev.left));
}

/// A contact as a frame shows it, by its unordered pair (or particle and wall): the overlap,
/// the normal force and the tangential force's magnitude.
type Shown = std::collections::BTreeMap<(u64, i64), (f64, f64, f64)>;

/// Contacts by their pair, each once (a pair listed from either side).
fn by_pair(contacts: &[talus::ContactInfo]) -> Shown {
    let key = |c: &talus::ContactInfo| match c.b {
        talus::Body::Particle(id) => (c.a.min(id), c.a.max(id) as i64),
        talus::Body::Wall(w) => (c.a, -1 - w as i64),
    };
    let shown: Shown =
        contacts.iter().map(|c| (key(c), (c.overlap, c.normal_force, c.tangential_force.length()))).collect();
    assert_eq!(shown.len(), contacts.len(), "each contact once");
    shown
}

/// The settled box's contact network recorded on the device, without the state's return,
/// against the host's list of the same state once it has come back: the same contacts (but
/// one at the threshold of touching), their overlaps, normal forces and tangential forces
/// within f32's round-off of the host's (the bed at rest, its dashpots idle), their points
/// midway through the overlaps; twice the same records.
#[test]
fn a_frames_contacts_recorded_on_the_device_are_the_hosts_of_the_same_state() {
    let Some(g) = gpu() else { return };
    let record = |sim: &mut Simulation| {
        let mut run = DeviceRun::new(GpuOptions::default());
        run.advance(&g, sim, 8000).unwrap();
        let look = talus_gpu::Look { row: false, contacts: true };
        let ahead = run.advance_ahead(&g, sim, 200, look).unwrap().expect("nothing of the host's is due");
        let records = ahead.contacts.expect("the records' buffer holds a settled bed's contacts");
        let state = run.snapshot().unwrap().expect("uploaded");
        assert_eq!(run.stats.recorded, 1);
        run.catch_up(&g, sim).unwrap();
        let network = talus_gpu::contact_network(&records, &state);
        (records, network, state)
    };
    let mut sim = settle_box(6, 4);
    let (records, network, state) = record(&mut sim);
    let (again, _, _) = record(&mut settle_box(6, 4));
    assert_eq!(records, again, "two recordings of the same run differ");
    let (dev, host) = (by_pair(&network), by_pair(&sim.contacts()));
    assert!(host.len() > 200, "a bed in contact: {}", host.len());
    let largest = host.values().map(|c| c.1).fold(0.0, f64::max);
    let missing =
        host.keys().filter(|k| !dev.contains_key(k)).count() + dev.keys().filter(|k| !host.contains_key(k)).count();
    assert!(missing <= 2, "{missing} contacts on one side only");
    for (k, d) in dev.iter().filter_map(|(k, d)| Some((k, (d, host.get(k)?)))) {
        let (d, h) = d;
        // f32 offsets resolve the distance of two millimetre grains to some 10⁻¹⁰ m.
        near(&format!("{k:?} overlap"), d.0, h.0, 1.0, 2e-3 * h.0 + 1e-9);
        near(&format!("{k:?} normal force"), d.1, h.1, 2e-3, largest);
        near(&format!("{k:?} tangential force"), d.2, h.2, 2e-3, largest);
    }
    // Each contact's point midway through its overlap, from the snapshot's positions (along
    // a normal of f32's unit length).
    for c in &network {
        let p = state.particles.iter().find(|p| p.id == c.a).unwrap();
        assert!(((p.x - c.point).length() - (p.r - 0.5 * c.overlap)).abs() < 1e-6 * p.r, "{c:?}");
    }
}
