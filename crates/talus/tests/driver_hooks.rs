//! What a driver changes between steps: external forces (the hook of a coupled solver),
//! particles moved and removed, walls moved or set moving at another speed.

use talus::checkpoint::Provenance;
use talus::glam::DVec3;
use talus::{Material, ParticleSpec, SimConfig, Simulation, TalusError, Wall};

fn glass() -> Material {
    Material::new("glass", 6.3e10, 0.24, 2500.0, 0.9, 0.4)
}

/// One sphere in empty space.
fn lone_sphere() -> (Simulation, f64, f64) {
    let mut sim = Simulation::new(SimConfig::new(1e-6).allow_unstable_dt(true)).unwrap();
    let m = sim.add_material(glass()).unwrap();
    let r = 1e-3;
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, r, m)).unwrap();
    let mass = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    (sim, mass, 0.4 * mass * r * r)
}

/// A force field differing from grain to grain, a tenth of the weight on Earth.
fn field(sim: &Simulation) -> (Vec<DVec3>, Vec<DVec3>) {
    let p = sim.particles();
    (0..p.len())
        .map(|i| {
            let id = p.ids()[i] as f64;
            let dir = DVec3::new(id.sin(), (1.7 * id).cos(), (0.3 * id).sin());
            (0.981 * p.masses()[i] * dir, 0.981 * p.masses()[i] * p.radii()[i] * dir.cross(DVec3::Z))
        })
        .unzip()
}

/// Velocity Verlet integrates a constant force exactly: x = F t² / 2m, v = F t / m, and the
/// spin of a constant torque ω = T t / I, to round-off.
#[test]
fn a_constant_external_force_accelerates_a_sphere_exactly() {
    let (mut sim, mass, inertia) = lone_sphere();
    let (f, t) = (DVec3::new(1e-5, -2e-5, 3e-5), DVec3::new(0.0, 0.0, 1e-11));
    sim.set_external_forces(&[f], Some(&[t])).unwrap();
    let steps = 20_000;
    sim.run(steps).unwrap();
    let time = steps as f64 * 1e-6;
    let p = sim.particles();
    let x = f * time * time / (2.0 * mass);
    assert!((p.positions()[0] - x).length() <= 1e-9 * x.length(), "{} vs {x}", p.positions()[0]);
    assert!((p.velocities()[0] - f * time / mass).length() <= 1e-9 * (f * time / mass).length());
    let w = t * time / inertia;
    assert!((p.angular_velocities()[0] - w).length() <= 1e-9 * w.length());
    assert_eq!(p.forces()[0], f, "the force of the state is the external one");
    sim.clear_external_forces();
    let v = sim.particles().velocities()[0];
    sim.run(100).unwrap();
    assert_eq!(sim.particles().velocities()[0], v, "cleared, it coasts");
}

#[test]
fn external_forces_of_the_wrong_shape_or_not_finite_are_refused_naming_them() {
    let (mut sim, _, _) = lone_sphere();
    let e = sim.set_external_forces(&[DVec3::ZERO, DVec3::ZERO], None).unwrap_err().to_string();
    assert!(e.contains("forces") && e.contains("one per particle (1)"), "{e}");
    let e = sim.set_external_forces(&[DVec3::new(f64::NAN, 0.0, 0.0)], None).unwrap_err().to_string();
    assert!(e.contains("particle 0") && e.contains("finite"), "{e}");
    let e = sim.set_external_forces(&[DVec3::ZERO], Some(&[DVec3::splat(f64::INFINITY)])).unwrap_err();
    assert!(e.to_string().contains("torques"), "{e}");
    assert!(!sim.set_external_force_of(99, DVec3::X, DVec3::ZERO).unwrap(), "no particle 99");
    assert!(sim.set_external_force_of(0, DVec3::X, DVec3::ZERO).unwrap());
}

/// A gas big enough to be reordered by cell (indices change, the forces follow their
/// particles), pushed grain by grain: bitwise the same on 1 and 2 threads, and a checkpoint
/// taken midway continues bitwise.
#[test]
fn external_forces_follow_reorders_threads_and_checkpoints() {
    let run = |threads: usize, split: bool| {
        let mut sim = talus::benchmarks::gas(3000, 7).unwrap();
        sim.set_threads(threads).unwrap();
        let (f, t) = field(&sim);
        sim.set_external_forces(&f, Some(&t)).unwrap();
        sim.run(600).unwrap();
        if split {
            let bytes = sim.checkpoint(&Provenance::default());
            let mut fresh = talus::benchmarks::gas(3000, 7).unwrap();
            fresh.restore(&bytes, &Provenance::default()).unwrap();
            sim = fresh;
        }
        sim.run(600).unwrap();
        sim.state()
    };
    let one = run(1, false);
    assert!(one.rebuilds >= talus::sim::REORDER_EVERY, "reordered at least once ({} builds)", one.rebuilds);
    let pushed = one.external.iter().filter(|(f, _)| *f != DVec3::ZERO).count();
    assert_eq!(pushed, 3000);
    assert_eq!(run(2, false), one, "2 threads");
    assert_eq!(run(1, true), one, "through a checkpoint");
    // The forces act: without them the gas goes elsewhere.
    let mut plain = talus::benchmarks::gas(3000, 7).unwrap();
    plain.run(1200).unwrap();
    assert_ne!(plain.state().particles, one.particles);
}

#[test]
fn removed_particles_go_with_their_histories_and_bad_ids_are_refused() {
    let mut sim = talus::benchmarks::gas(3000, 7).unwrap();
    sim.run(200).unwrap();
    let ids: Vec<u64> = sim.particles().ids().iter().copied().step_by(3).collect();
    let e = sim.remove_particles(&[ids[0], 1_000_000]).unwrap_err().to_string();
    assert!(e.contains("no particle with id 1000000"), "{e}");
    assert_eq!(sim.particles().len(), 3000, "nothing removed on an error");
    assert_eq!(sim.remove_particles(&ids).unwrap(), 1000);
    assert_eq!(sim.particles().len(), 2000);
    assert!(sim.particles().ids().iter().all(|id| !ids.contains(id)));
    let state = sim.state();
    assert!(state.pair_hist.iter().all(|((a, b), _)| !ids.contains(a) && !ids.contains(b)));
    sim.run(200).unwrap();
    assert_eq!(sim.particles().len(), 2000);
}

#[test]
fn a_moved_particle_and_a_moved_wall_are_felt_from_the_next_step() {
    let mut sim = Simulation::new(SimConfig::new(1e-7)).unwrap();
    let m = sim.add_material(glass()).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.01), 1e-3, m)).unwrap();
    sim.run(10).unwrap();
    assert_eq!(sim.contact_count(), 0);
    // Put onto the wall, overlapping it by 1 µm: it is pushed up at once.
    sim.set_position(0, DVec3::new(0.0, 0.0, 0.999e-3)).unwrap();
    sim.run(1).unwrap();
    assert_eq!(sim.contact_count(), 1);
    assert!(sim.particles().velocities()[0].z > 0.0);
    assert!(matches!(sim.set_position(5, DVec3::ZERO), Err(TalusError::Setup(_))));
    // The wall moved 1 mm down: no contact any more.
    sim.move_wall(0, DVec3::new(0.0, 0.0, -1e-3)).unwrap();
    sim.run(1).unwrap();
    assert_eq!(sim.contact_count(), 0);
    assert_eq!(sim.walls()[0].plane_at(sim.time()).unwrap().0.z, -1e-3);
    // Set moving up at 1 m/s from where it stands: there at once, then 1 µm per µs.
    let (t0, z0) = (sim.time(), sim.walls()[0].plane_at(sim.time()).unwrap().0.z);
    sim.set_wall_velocity(0, DVec3::new(0.0, 0.0, 1.0)).unwrap();
    assert!((sim.walls()[0].plane_at(t0).unwrap().0.z - z0).abs() < 1e-15);
    sim.run(10).unwrap();
    let z = sim.walls()[0].plane_at(sim.time()).unwrap().0.z;
    assert!((z - (z0 + (sim.time() - t0))).abs() < 1e-15, "{z}");
    assert!(sim.move_wall(3, DVec3::ZERO).unwrap_err().to_string().contains("no wall 3"));
}
