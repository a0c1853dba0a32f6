//! Rigid clumps in the step (the impacts against theory are validation cases,
//! `clump-impact`): colliding clumps conserve momentum with the same bits on any number of
//! threads, members of one clump never touch, every law acts on clumps, a restored run
//! continues bitwise, and what clumps cannot do yet is refused.

use glam::{DQuat, DVec3};
use talus::benchmarks::{clump_deck, clump_lammps_data, ClumpLaw};
use talus::clump::{ClumpSpec, ClumpTemplate, Component};
use talus::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use talus::{Material, ParticleSpec, SimConfig, Simulation, Wall};

#[path = "support/lammps.rs"]
mod lammps;

/// A cloud of dimers, bent trimers and spheres, frictional and damped, colliding in free
/// space: one set of bits on 1 and 2 threads; momentum and angular momentum conserved.
#[test]
fn colliding_clumps_conserve_momentum_on_any_number_of_threads() {
    let run = |threads: usize| {
        let mut sim =
            Simulation::new(SimConfig::new(1e-6).contact_law(ContactLaw::hertz_mindlin()).threads(threads)).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.6, 0.4)).unwrap();
        let r = 1e-3;
        let dimer =
            ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.2 * r * DVec3::X, r)]).unwrap();
        let trimer = ClumpTemplate::new(&[
            Component::new(DVec3::ZERO, r),
            Component::new(DVec3::new(1.4 * r, 0.0, 0.0), r),
            Component::new(DVec3::new(1.4 * r, 1.2 * r, 0.2 * r), 0.8 * r),
        ])
        .unwrap();
        let (td, tt) = (sim.add_clump_template(dimer), sim.add_clump_template(trimer));
        let mut k = 0u32;
        for ix in 0..4 {
            for iy in 0..4 {
                for iz in 0..4 {
                    k += 1;
                    let x = 4.2 * r * DVec3::new(ix as f64, iy as f64, iz as f64);
                    // Velocities towards the cloud's centre, spins of every direction.
                    let v = (DVec3::splat(6.3 * r) - x) * 40.0;
                    let w = DVec3::new((k % 3) as f64, (k % 5) as f64 - 2.0, (k % 7) as f64 - 3.0) * 50.0;
                    let q = DQuat::from_euler(glam::EulerRot::ZYX, 0.3 * k as f64, 0.7 * k as f64, 1.1 * k as f64);
                    match k % 3 {
                        0 => sim.add_particle(ParticleSpec::new(x, r, m).velocity(v).angular_velocity(w)).map(|_| ()),
                        1 => sim
                            .add_clump(ClumpSpec::new(td, x, m).orientation(q).velocity(v).angular_velocity(w))
                            .map(|_| ()),
                        _ => sim
                            .add_clump(ClumpSpec::new(tt, x, m).orientation(q).velocity(v).angular_velocity(w))
                            .map(|_| ()),
                    }
                    .unwrap();
                }
            }
        }
        sim.setup().unwrap();
        let (p0, l0) = (sim.momentum(), sim.angular_momentum());
        let mut contacts = 0;
        for _ in 0..20 {
            sim.run(1000).unwrap();
            contacts = contacts.max(sim.contact_count());
        }
        let bits: Vec<[u64; 3]> = sim.particles().positions().iter().map(|x| x.to_array().map(f64::to_bits)).collect();
        (bits, p0, l0, sim.momentum(), sim.angular_momentum(), contacts)
    };
    let one = run(1);
    let two = run(2);
    assert!(one.5 > 10, "only {} contacts at most: no collisions", one.5);
    assert_eq!(one.0, two.0, "1 and 2 threads differ");
    let (p0, l0, p1, l1) = (one.1, one.2, one.3, one.4);
    let scale_p: f64 = 64.0 * 2500.0 * 4e-9 * 0.25;
    assert!((p1 - p0).length() < 1e-12 * scale_p.max(p0.length()), "dP = {}", p1 - p0);
    assert!((l1 - l0).length() < 1e-9 * l0.length(), "dL = {} of {}", (l1 - l0).length(), l0.length());
}

/// Two members of one clump overlap but are no contact; the clump rests on a floor on its
/// two members' contacts.
#[test]
fn members_of_one_clump_never_touch() {
    let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.3, 0.5)).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
    let r = 1e-3;
    let t = sim.add_clump_template(
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.5 * r * DVec3::X, r)]).unwrap(),
    );
    let axis = sim.clumps().templates()[t].to_given * DVec3::X;
    let q = DQuat::from_rotation_arc(axis, DVec3::X);
    sim.add_clump(ClumpSpec::new(t, DVec3::new(0.0, 0.0, 1.05 * r), m).orientation(q)).unwrap();
    sim.setup().unwrap();
    assert_eq!(sim.pair_contact_count(), 0);
    sim.run(30_000).unwrap();
    // At rest on the floor: both members touch it, the body's weight carried (the wall's
    // force is the grains' push on it, downwards).
    assert_eq!(sim.pair_contact_count(), 0);
    assert_eq!(sim.contact_count(), 2);
    let b = &sim.clumps().bodies()[0];
    assert!(b.velocity.length() < 1e-3, "still moving at {}", b.velocity);
    let weight = b.mass * 9.81;
    let push = -sim.wall_forces()[0].z;
    assert!((push - weight).abs() < 0.01 * weight, "floor carries {push} of {weight}");
}

/// A run of clumps on a floor, checkpointed half-way and restored into a fresh simulation
/// built the same way, continues with the same bits as the run that never stopped.
#[test]
fn a_restored_clump_run_continues_bitwise() {
    let build = || {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
        let r = 1e-3;
        let t = sim.add_clump_template(
            ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.3 * r * DVec3::X, r)]).unwrap(),
        );
        for k in 0..6 {
            let x = DVec3::new(0.4 * r * k as f64, 0.0, 1.5 * r + 2.4 * r * k as f64);
            let q = DQuat::from_rotation_z(0.9 * k as f64) * DQuat::from_rotation_y(0.3);
            let (v, w) = (DVec3::new(0.0, 0.0, -0.4), DVec3::new(0.0, 20.0, 5.0));
            sim.add_clump(ClumpSpec::new(t, x, m).orientation(q).velocity(v).angular_velocity(w)).unwrap();
        }
        sim
    };
    let whole = assert_resumes_bitwise(build, 6000, |_| ());
    assert!(whole.contact_count() > 0, "the clumps never landed");
}

/// Runs `build()` for `steps` steps, and again stopped half-way (where `halfway` looks at it),
/// checkpointed and restored into a fresh `build()`: both end with the same bits and bodies.
/// The run that never stopped is returned.
fn assert_resumes_bitwise(build: impl Fn() -> Simulation, steps: u64, halfway: impl FnOnce(&Simulation)) -> Simulation {
    let bits = |sim: &Simulation| -> Vec<u64> {
        let p = sim.particles();
        p.positions().iter().chain(p.velocities()).flat_map(|x| x.to_array().map(f64::to_bits)).collect()
    };
    let mut whole = build();
    whole.run(steps).unwrap();
    let mut first = build();
    first.run(steps / 2).unwrap();
    halfway(&first);
    let provenance = talus::checkpoint::Provenance::hash_only(7);
    let bytes = first.checkpoint(&provenance);
    let mut second = build();
    second.restore(&bytes, &provenance).unwrap();
    second.run(steps - steps / 2).unwrap();
    assert_eq!(bits(&whole), bits(&second));
    assert_eq!(whole.clumps().bodies(), second.clumps().bodies());
    whole
}

/// Every kind of law (each normal model, dampings, frictionless, both rolling models,
/// twisting, SJKR, JKR and DMT adhesion, clipping) acts between clumps and with a floor: two
/// dimers, one spinning, land and collide; the run stays finite, the clumps touch the floor
/// and each other and stay on the floor.
#[test]
fn every_contact_law_acts_on_clumps() {
    use talus::contact::{CohesionModel, RollingModel};
    let hertz = ContactLaw::hertz_mindlin();
    let linear = ContactLaw::linear(1e3, 2.0 / 7.0 * 1e3);
    let laws = [
        ("Hertz-Mindlin", hertz),
        ("linear", linear),
        ("Hertz, undamped", hertz.with_normal(NormalModel::Hertz { damping: Damping::None })),
        (
            "linear, per-mass damping",
            linear.with_normal(NormalModel::Linear { stiffness: 1e3, damping: Damping::PerMass(2000.0) }),
        ),
        ("frictionless", hertz.with_tangential(TangentialModel::Frictionless)),
        ("rolling constant torque", hertz.with_rolling(RollingModel::ConstantTorque)),
        ("rolling EPSD", hertz.with_rolling(RollingModel::Epsd { damping_ratio: 0.3 })),
        ("twisting", hertz.with_twisting(true)),
        ("SJKR", hertz.with_cohesion(CohesionModel::Sjkr { energy_density: 3e5 })),
        ("JKR", hertz.with_normal(NormalModel::Jkr { damping: Damping::Restitution, work_of_adhesion: 0.05 })),
        ("DMT", hertz.with_normal(NormalModel::Dmt { damping: Damping::Restitution, work_of_adhesion: 0.05 })),
        ("clipped", hertz.with_clipping(true)),
    ];
    for (name, law) in laws {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(law);
        let mut sim = Simulation::new(cfg).unwrap();
        let bead = Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4).with_rolling_friction(0.1);
        let m = sim.add_material(bead).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
        let r = 1e-3;
        let t = sim.add_clump_template(
            ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.4 * r * DVec3::X, r)]).unwrap(),
        );
        let spin = DVec3::new(3.0, -40.0, 10.0);
        sim.add_clump(
            ClumpSpec::new(t, DVec3::new(0.0, 0.0, 1.2e-3), m)
                .velocity(DVec3::new(0.1, 0.0, -0.1))
                .angular_velocity(spin),
        )
        .unwrap();
        let q = DQuat::from_rotation_z(1.0);
        sim.add_clump(
            ClumpSpec::new(t, DVec3::new(3.2e-3, 0.3e-3, 1.2e-3), m)
                .orientation(q)
                .velocity(DVec3::new(-0.1, 0.0, -0.1)),
        )
        .unwrap();
        let (mut wall, mut pair) = (0, 0);
        for _ in 0..40 {
            sim.run(500).unwrap_or_else(|e| panic!("{name}: {e}"));
            pair = pair.max(sim.pair_contact_count());
            wall = wall.max(sim.contact_count() - sim.pair_contact_count());
        }
        let (kt, kr) = sim.kinetic_energy();
        assert!(kt.is_finite() && kr.is_finite(), "{name}: energy {kt}, {kr}");
        assert!(pair > 0 && wall > 0, "{name}: {pair} pair and {wall} wall contacts at most");
        for b in sim.clumps().bodies() {
            assert!(b.position.z > 0.0 && b.position.z < 3e-3, "{name}: a clump at {}", b.position);
        }
    }
}

/// Clumps falling out of the domain's open floor and into an outlet leave whole: every
/// member of a body goes at the build after its centre of mass left, the others stay with
/// their bodies renumbered; the outlet counts the bodies' mass once.
#[test]
fn clumps_leave_whole() {
    use talus::Region;
    let mut cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
    cfg.domain = Some(Region { min: DVec3::new(-0.01, -0.01, 0.0), max: DVec3::new(0.03, 0.01, 0.02) });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
    let outlet =
        sim.add_outlet(Region { min: DVec3::new(0.015, -0.01, 0.0), max: DVec3::new(0.03, 0.01, 0.004) }).unwrap();
    let r = 1e-3;
    let t = sim.add_clump_template(
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.5 * r * DVec3::X, r)]).unwrap(),
    );
    // Three dimers fall: one out of the open floor, one into the outlet; one rests on a
    // plate that holds it inside the domain.
    sim.add_wall(Wall::rect(DVec3::new(-0.005, 0.0, 0.008), DVec3::Z, DVec3::X, [0.004, 0.004], m).unwrap()).unwrap();
    for x in [0.0, 0.02, -0.005] {
        let z = if x < 0.0 { 0.0095 } else { 0.006 };
        sim.add_clump(ClumpSpec::new(t, DVec3::new(x, 0.0, z), m)).unwrap();
    }
    let mass = sim.clumps().bodies()[0].mass;
    sim.run(60_000).unwrap();
    assert_eq!(sim.clumps().bodies().len(), 1, "two clumps should have left");
    assert_eq!(sim.particles().len(), 2);
    let kept = &sim.clumps().bodies()[0];
    assert!((kept.position.x + 0.005).abs() < 2e-3, "the clump on the plate is at {}", kept.position);
    for &i in &kept.members {
        assert_eq!(sim.particles().body_of(i as usize), Some(0));
    }
    let (n, kg) = sim.outlet_removed()[outlet];
    assert_eq!(n, 2, "both members of one dimer into the outlet");
    assert!((kg - mass).abs() < 1e-12 * mass, "the outlet counts {kg} kg, the dimer is {mass}");
    assert_eq!(sim.lost_by_face()[4], 2, "both members of one dimer through the floor");
}

/// Enough clumps for the clump stage to split among threads (more than a task's 256 bodies):
/// 640 dimers in layers that collide in pairs, over a floor, give the same bits on 1 and 2
/// threads.
#[test]
fn many_clumps_give_the_same_bits_on_one_and_two_threads() {
    let run = |threads: usize| {
        let cfg = SimConfig::new(1e-6)
            .gravity(DVec3::new(0.0, 0.0, -9.81))
            .contact_law(ContactLaw::hertz_mindlin())
            .threads(threads);
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
        let r = 5e-4;
        let t = sim.add_clump_template(
            ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.5 * r * DVec3::X, r)]).unwrap(),
        );
        let mut k = 0;
        for ix in 0..8 {
            for iy in 0..8 {
                for iz in 0..10 {
                    k += 1;
                    let x = 2.6e-3 * DVec3::new(ix as f64, iy as f64, iz as f64) + DVec3::new(0.0, 0.0, 1.3e-3);
                    let q = DQuat::from_euler(glam::EulerRot::ZYX, 0.7 * k as f64, 0.3 * k as f64, 1.3 * k as f64);
                    // Layers moving towards each other in pairs.
                    let v = DVec3::new(0.0, 0.0, if iz % 2 == 0 { 0.5 } else { -0.5 });
                    sim.add_clump(ClumpSpec::new(t, x, m).orientation(q).velocity(v)).unwrap();
                }
            }
        }
        let mut most = 0;
        for _ in 0..30 {
            sim.run(100).unwrap();
            most = most.max(sim.pair_contact_count());
        }
        let p = sim.particles();
        let bits: Vec<u64> =
            p.positions().iter().chain(p.velocities()).flat_map(|x| x.to_array().map(f64::to_bits)).collect();
        (bits, most)
    };
    let (one, two) = (run(1), run(2));
    assert!(one.1 > 50, "only {} pair contacts at most", one.1);
    assert!(one.0 == two.0, "1 and 2 threads differ");
}

/// A spinning dimer drifting through the periodic faces of a box, corner first, keeps its
/// shape (its members, kept inside the box, stand the template's distance apart across the
/// face) and moves as the same dimer in an open box: the same velocity and spin to the bit, the
/// same position but for whole box lengths. Two dimers colliding across a face conserve
/// momentum.
#[test]
fn clumps_cross_periodic_faces_whole() {
    use talus::Region;
    let r = 1e-3;
    let template =
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.6 * r * DVec3::X, r)]).unwrap();
    let sim = |periodic: bool| {
        let mut cfg = SimConfig::new(1e-6).contact_law(ContactLaw::hertz_mindlin());
        if periodic {
            cfg.domain = Some(Region { min: DVec3::ZERO, max: DVec3::splat(0.01) });
            cfg.periodic = [true, true, true];
        }
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
        let t = sim.add_clump_template(template.clone());
        (sim, m, t)
    };
    let (mut open, m, t) = sim(false);
    let (mut boxed, _, _) = sim(true);
    let spec = ClumpSpec::new(t, DVec3::splat(0.008), m)
        .velocity(DVec3::new(2.0, 1.5, -1.0))
        .angular_velocity(DVec3::new(300.0, -200.0, 500.0));
    open.add_clump(spec).unwrap();
    boxed.add_clump(spec).unwrap();
    let gap = template.components[1].centre - template.components[0].centre;
    for _ in 0..20 {
        open.run(500).unwrap();
        boxed.run(500).unwrap();
        let (a, b) = (&open.clumps().bodies()[0], &boxed.clumps().bodies()[0]);
        assert_eq!(a.velocity, b.velocity);
        assert_eq!(a.rotor.orientation, b.rotor.orientation);
        let across = (a.position - b.position) / 0.01;
        assert!((across - across.round()).abs().max_element() < 1e-9, "positions differ by {across}");
        // The members stand apart as the template's, by the minimum image.
        let x = boxed.particles().positions();
        let mut d = x[1] - x[0];
        d -= 0.01 * (d / 0.01).round();
        assert!((d.length() - gap.length()).abs() < 1e-12, "members {} apart", d.length());
        assert!(x.iter().all(|x| x.min_element() > -0.01 && x.max_element() < 0.02));
    }
    // It crossed faces: the open box's dimer has left the periodic box's volume.
    assert!(open.clumps().bodies()[0].position.max_element() > 0.01);

    // Two dimers collide across the x face.
    let (mut pair, m, t) = sim(true);
    let q = DQuat::from_rotation_arc(template.to_given * DVec3::X, DVec3::X);
    pair.add_clump(ClumpSpec::new(t, DVec3::new(0.0075, 0.005, 0.005), m).orientation(q).velocity(DVec3::X)).unwrap();
    pair.add_clump(ClumpSpec::new(t, DVec3::new(0.0025, 0.005, 0.005), m).orientation(q).velocity(-DVec3::X)).unwrap();
    pair.setup().unwrap();
    let p0 = pair.momentum();
    let mut touched = false;
    for _ in 0..40 {
        pair.run(100).unwrap();
        touched |= pair.pair_contact_count() > 0;
    }
    assert!(touched, "the dimers never met across the face");
    assert!((pair.momentum() - p0).length() < 1e-12 * p0.length().max(1e-9));
}

/// Clumps in a periodic box, checkpointed while some straddle a face and restored into a
/// fresh simulation, continue with the same bits (the members' images are saved).
#[test]
fn a_restored_periodic_clump_run_continues_bitwise() {
    use talus::Region;
    let build = || {
        let mut cfg = SimConfig::new(1e-6).contact_law(ContactLaw::hertz_mindlin());
        cfg.domain = Some(Region { min: DVec3::ZERO, max: DVec3::splat(0.008) });
        cfg.periodic = [true, true, true];
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
        let r = 7e-4;
        let t = sim.add_clump_template(
            ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.4 * r * DVec3::X, r)]).unwrap(),
        );
        for k in 0..27 {
            let x = 0.0026 * DVec3::new((k % 3) as f64, ((k / 3) % 3) as f64, (k / 9) as f64) + DVec3::splat(0.0013);
            let q = DQuat::from_euler(glam::EulerRot::ZYX, 0.9 * k as f64, 0.4 * k as f64, 1.7 * k as f64);
            let v = DVec3::new((k % 5) as f64 - 2.0, (k % 7) as f64 - 3.0, (k % 3) as f64 - 1.0) * 0.5;
            sim.add_clump(ClumpSpec::new(t, x, m).orientation(q).velocity(v).angular_velocity(v * 300.0)).unwrap();
        }
        sim
    };
    let mut straddling = 0;
    assert_resumes_bitwise(build, 4000, |first| {
        straddling = first.clumps().bodies().iter().filter(|b| b.images.iter().any(|i| *i != [0; 3])).count();
    });
    assert!(straddling > 0, "no clump straddled a face at the checkpoint");
}

/// The clump deck's LAMMPS data file holds Talus's bodies: each body's atoms carry its mass
/// between them, and LAMMPS's `fix rigid/small` (`bench/in.clumps`) reads them into rigid
/// bodies whose translational kinetic energy is Talus's to round-off (LAMMPS takes a body's
/// centre as its atoms' mean, Talus the union's centroid: the same point for these symmetric
/// shapes).
#[test]
fn the_clump_deck_reads_into_lammps_rigid_bodies_of_talus_masses_and_velocities() {
    let mut sim = clump_deck(60, 3, ClumpLaw::Hooke).unwrap();
    // Falling and turning: every body moves.
    sim.run(3000).unwrap();
    let (data, molecules) = clump_lammps_data(&sim);
    let bodies = sim.clumps().bodies();
    for (k, b) in bodies.iter().enumerate() {
        let atoms = molecules.iter().zip(&data.atoms).filter(|(m, _)| **m == k as u64 + 1);
        let mass: f64 = atoms.map(|(_, a)| a.density * std::f64::consts::PI / 6.0 * a.diameter.powi(3)).sum();
        assert!((mass - b.mass).abs() <= 1e-14 * b.mass, "body {k}: atoms' mass {mass}, body's {}", b.mass);
    }
    let dir = std::env::temp_dir().join(format!("talus-clump-lammps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("clumps.data");
    std::fs::write(&path, talus::lammps::write_with_molecules(&data, "clump deck", &molecules)).unwrap();
    let rows = lammps::thermo_of("in.clumps", &path, 0, ["c_ke", "c_erot"]);
    std::fs::remove_dir_all(&dir).ok();
    let Some(rows) = rows else { return };
    let (talus_ke, _) = sim.kinetic_energy();
    assert!(talus_ke > 0.0);
    let diff = (rows[0].kinetic - talus_ke).abs() / talus_ke;
    assert!(diff < 1e-12, "LAMMPS's bodies' kinetic energy {:e}, Talus's {talus_ke:e} ({diff:e})", rows[0].kinetic);
}

/// The critical step of a run whose clumps are all still to be poured is the one their
/// bodies set once poured: the smallest clump's smallest member's Rayleigh time and its
/// body's contact mass bound, not a sphere of the pour's (bounding) radius.
#[test]
fn a_pour_of_clumps_sets_the_critical_step_of_its_members() {
    use talus::Region;
    let build = || {
        let mut sim = Simulation::new(SimConfig::new(1e-7).contact_law(ContactLaw::hertz_mindlin())).unwrap();
        let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
        let dimer = ClumpTemplate::new(&[Component::new(DVec3::ZERO, 6e-4), Component::new(1.2e-3 * DVec3::X, 4e-4)]);
        let t = sim.add_clump_template(dimer.unwrap());
        (sim, m, t)
    };
    let (mut poured, m, t) = build();
    let bound = poured.clumps().templates()[t].bounding_radius();
    let region = Region { min: DVec3::ZERO, max: DVec3::splat(1e-2) };
    let sizes = talus::SizeDistribution::Constant(bound);
    let pour = talus::Pour::new(region, sizes, m, 100.0, 0.0, 0.1, DVec3::ZERO, None, 1, "pour").unwrap();
    poured.add_pour(pour.with_shape(t)).unwrap();
    let (mut placed, m, t) = build();
    placed.add_clump(ClumpSpec::new(t, DVec3::splat(5e-3), m)).unwrap();
    let (from_pour, from_body) = (poured.critical_step().unwrap().unwrap(), placed.critical_step().unwrap().unwrap());
    assert_eq!(from_pour.dt, from_body.dt, "{} / {}", from_pour.limiter, from_body.limiter);
    assert!(from_pour.limiter.contains("4.0000e-4"), "{}", from_pour.limiter);
    // Of several sizes: the smallest clump's, at half the template's size.
    let (mut poured, m, t) = build();
    let sizes = talus::SizeDistribution::Uniform { min: 0.5 * bound, max: bound };
    let pour = talus::Pour::new(region, sizes, m, 100.0, 0.0, 0.1, DVec3::ZERO, None, 1, "pour").unwrap();
    poured.add_pour(pour.with_shape(t)).unwrap();
    let (mut placed, m, t) = build();
    placed.add_clump(ClumpSpec::new(t, DVec3::splat(5e-3), m).scale(0.5)).unwrap();
    let (from_pour, from_body) = (poured.critical_step().unwrap().unwrap(), placed.critical_step().unwrap().unwrap());
    assert!((from_pour.dt / from_body.dt - 1.0).abs() < 1e-14, "{} / {}", from_pour.limiter, from_body.limiter);
    assert!(from_pour.limiter.contains("2.0000e-4"), "{}", from_pour.limiter);
}

/// A clump of scale s is its template with every length times s: its members' radii and
/// places times s, its mass times s³, its principal moments times s⁵; a scale that is not a
/// positive number is refused.
#[test]
fn a_scaled_clump_is_its_template_grown() {
    let mut sim = Simulation::new(SimConfig::new(1e-6).contact_law(ContactLaw::hertz_mindlin())).unwrap();
    let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.5, 0.5)).unwrap();
    let t = sim.add_clump_template(
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, 1e-3), Component::new(1.5e-3 * DVec3::X, 5e-4)]).unwrap(),
    );
    let q = DQuat::from_rotation_y(0.4);
    let one = sim.add_clump(ClumpSpec::new(t, DVec3::ZERO, m).orientation(q)).unwrap();
    let big = sim.add_clump(ClumpSpec::new(t, DVec3::splat(0.02), m).orientation(q).scale(2.0)).unwrap();
    let (b1, b2) = (sim.clumps().bodies()[one].clone(), sim.clumps().bodies()[big].clone());
    assert!((b2.mass / b1.mass - 8.0).abs() < 1e-14);
    assert!((b2.rotor.inertia / b1.rotor.inertia - DVec3::splat(32.0)).abs().max_element() < 1e-13);
    let p = sim.particles();
    for (&i, &j) in b1.members.iter().zip(&b2.members) {
        let (i, j) = (i as usize, j as usize);
        assert_eq!(p.radii()[j], 2.0 * p.radii()[i]);
        let (arm1, arm2) = (p.positions()[i] - b1.position, p.positions()[j] - b2.position);
        assert!((arm2 - 2.0 * arm1).length() < 1e-18, "{arm1} {arm2}");
    }
    // The scale's powers against a template built twice as large (a quadrature's error apart
    // for these overlapping spheres: 10⁻⁵).
    let direct =
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, 2e-3), Component::new(3e-3 * DVec3::X, 1e-3)]).unwrap();
    assert!((b2.mass / (2500.0 * direct.volume) - 1.0).abs() < 1e-9);
    assert!(((b2.rotor.inertia / (2500.0 * direct.principal)) - DVec3::ONE).abs().max_element() < 1e-6);
    for bad in [0.0, -1.0, f64::NAN] {
        let e = sim.add_clump(ClumpSpec::new(t, DVec3::ONE, m).scale(bad)).unwrap_err().to_string();
        assert!(e.contains("scale"), "{e}");
    }
}

/// At a reorder of the particles (a system of 1024 or more, every 16th build) the bodies are
/// put in their members' order; each keeps its id (its first member's particle id) and its
/// members.
#[test]
fn reordered_bodies_keep_their_ids_and_members() {
    use std::collections::BTreeMap;
    let mut cfg = SimConfig::new(2e-6).contact_law(ContactLaw::hertz_mindlin());
    cfg.domain = Some(talus::Region { min: DVec3::ZERO, max: DVec3::splat(0.03) });
    cfg.periodic = [true; 3];
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 1e8, 0.25, 2500.0, 0.9, 0.3)).unwrap();
    let r = 5e-4;
    let t = sim.add_clump_template(
        ClumpTemplate::new(&[Component::new(DVec3::ZERO, r), Component::new(1.5 * r * DVec3::X, r)]).unwrap(),
    );
    for k in 0..600u32 {
        let x = 0.0025 * DVec3::new((k % 10) as f64, ((k / 10) % 10) as f64, (k / 100) as f64) + DVec3::splat(1e-3);
        let q = DQuat::from_euler(glam::EulerRot::ZYX, 0.9 * k as f64, 0.4 * k as f64, 1.7 * k as f64);
        let v = DVec3::new((k % 5) as f64 - 2.0, (k % 7) as f64 - 3.0, (k % 3) as f64 - 1.0);
        sim.add_clump(ClumpSpec::new(t, x, m).orientation(q).velocity(v)).unwrap();
    }
    let members_by_id = |sim: &Simulation| -> BTreeMap<u64, Vec<u64>> {
        let (c, p) = (sim.clumps(), sim.particles());
        (0..c.bodies().len())
            .map(|b| (c.body_id(p, b), c.bodies()[b].members.iter().map(|&i| p.ids()[i as usize]).collect()))
            .collect()
    };
    let before = members_by_id(&sim);
    while sim.neighbor_rebuilds() < 40 {
        sim.run(200).unwrap();
    }
    assert_eq!(members_by_id(&sim), before);
    let first: Vec<u32> = sim.clumps().bodies().iter().map(|b| *b.members.iter().min().unwrap()).collect();
    assert!(first.windows(2).all(|w| w[0] < w[1]), "bodies not in their members' order");
    assert!(sim.particles().ids().windows(2).any(|w| w[0] > w[1]), "the particles were never reordered");
}
