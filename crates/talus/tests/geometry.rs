//! Geometry: triangle meshes against analytic walls, moving walls (a rotating drum, a
//! vibrating floor), periodic boundaries and outlets.

use talus::glam::DVec3;
use talus::wall::{TriMesh, WallMotion};
use talus::{ContactLaw, Material, ParticleSpec, Region, SimConfig, Simulation, Wall};

fn soft(mu: f64) -> Material {
    Material::new("soft", 1e7, 0.3, 2500.0, 0.5, mu)
}

/// A flat square of side n·h at height z made of 2n² triangles, centred at the origin.
fn floor_mesh(n: usize, h: f64, z: f64) -> TriMesh {
    TriMesh::flat_square(DVec3::new(0.0, 0.0, z), n as f64 * h, n).unwrap()
}

/// A sphere launched sliding over a floor: the mesh and the analytic plane must agree.
fn slide(mesh: bool) -> Simulation {
    let mut sim = Simulation::new(SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
    let m = sim.add_material(soft(0.3)).unwrap();
    let wall =
        if mesh { Wall::mesh(floor_mesh(40, 5e-3, 0.0), m) } else { Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap() };
    sim.add_wall(wall.rigid()).unwrap();
    let r = 5e-3;
    sim.add_particle(
        ParticleSpec::new(DVec3::new(-0.07, -0.03, r - 5.6e-6), r, m).velocity(DVec3::new(0.8, 0.35, 0.0)),
    )
    .unwrap();
    sim
}

#[test]
fn sphere_rolls_across_a_triangle_floor_as_on_a_plane() {
    let (mut a, mut b) = (slide(false), slide(true));
    for _ in 0..200 {
        a.run(100).unwrap();
        b.run(100).unwrap();
        let (pa, pb) = (a.particles(), b.particles());
        assert!(
            (pa.positions()[0] - pb.positions()[0]).length() < 1e-12,
            "{} vs {}",
            pa.positions()[0],
            pb.positions()[0]
        );
        assert!((pa.velocities()[0] - pb.velocities()[0]).length() < 1e-10);
        // Compared with the contact force scale, the weight (the net force is nearly zero).
        let weight = pa.masses()[0] * 9.81;
        assert!(
            (pa.forces()[0] - pb.forces()[0]).length() < 1e-9 * weight,
            "t {}: {} vs {}",
            a.time(),
            pa.forces()[0],
            pb.forces()[0]
        );
        assert_eq!(b.contact_count(), 1, "one contact, whatever triangle, edge or vertex it is over");
    }
    // It crossed many triangles, slipping then rolling (history carried across them).
    let p = b.particles();
    assert!(p.positions()[0].x > 0.0, "travelled {}", p.positions()[0].x);
    let w = p.angular_velocities()[0];
    let v = p.velocities()[0];
    assert!(
        (v.x - w.y * 5e-3).abs() < 1e-3 * v.length() && (v.y + w.x * 5e-3).abs() < 1e-3 * v.length(),
        "rolls: v {v} w {w}"
    );
}

/// A sphere dropped obliquely into the corner of a box: three triangle walls or three planes.
fn corner(mesh: bool) -> Simulation {
    let mut sim = Simulation::new(SimConfig::new(1e-6).contact_law(ContactLaw::hertz_mindlin())).unwrap();
    let m = sim.add_material(soft(0.4)).unwrap();
    if mesh {
        let l = 0.05;
        let (o, x, y, z) = (DVec3::ZERO, DVec3::X * l, DVec3::Y * l, DVec3::Z * l);
        let tris = vec![
            [o, x, x + y],
            [o, x + y, y], // floor
            [o, z, z + y],
            [o, z + y, y], // wall x = 0
            [o, x, x + z],
            [o, x + z, z], // wall y = 0
        ];
        sim.add_wall(Wall::mesh(TriMesh::new(tris).unwrap(), m).rigid()).unwrap();
    } else {
        for n in [DVec3::Z, DVec3::X, DVec3::Y] {
            sim.add_wall(Wall::plane(DVec3::ZERO, n, m).unwrap().rigid()).unwrap();
        }
    }
    let r = 5e-3;
    sim.add_particle(
        ParticleSpec::new(DVec3::splat(r + 1e-4), r, m)
            .velocity(DVec3::new(-0.3, -0.2, -0.5))
            .angular_velocity(DVec3::new(3.0, -2.0, 1.0)),
    )
    .unwrap();
    sim
}

#[test]
fn sphere_rebounds_from_a_triangle_corner_as_from_the_analytic_box() {
    let (mut a, mut b) = (corner(false), corner(true));
    let mut max_contacts = 0;
    for _ in 0..100 {
        a.run(100).unwrap();
        b.run(100).unwrap();
        max_contacts = max_contacts.max(b.contact_count());
    }
    let (pa, pb) = (a.particles(), b.particles());
    let (va, vb) = (pa.velocities()[0], pb.velocities()[0]);
    assert!(va.x > 0.0 && va.y > 0.0 && va.z > 0.0, "it rebounded off all three walls: {va}");
    assert!((va - vb).length() < 1e-9 * va.length(), "{va} vs {vb}");
    assert!(
        (pa.angular_velocities()[0] - pb.angular_velocities()[0]).length() < 1e-9 * pa.angular_velocities()[0].length()
    );
    assert!((2..=3).contains(&max_contacts), "one contact per face touched, got {max_contacts}");
}

/// A half-filled drum of radius 5 cm turning at `omega` about y; returns the bed's tilt
/// (degrees, from the principal axis of the grains in the x–z plane) at 1.0 s and 1.5 s,
/// and the torque on the drum.
fn drum(omega: f64) -> (f64, f64, f64) {
    let mut sim = Simulation::new(SimConfig::new(5e-5).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
    let m = sim.add_material(Material::new("grain", 1e6, 0.3, 2500.0, 0.3, 0.6).with_rolling_friction(0.05)).unwrap();
    let (rd, len) = (0.05, 0.02);
    let spin = WallMotion { angular_velocity: DVec3::Y * omega, ..Default::default() };
    let drum = Wall::cylinder(DVec3::ZERO, DVec3::Y, rd, [f64::NEG_INFINITY, f64::INFINITY], true, m).unwrap();
    sim.add_wall(drum.with_motion(spin).unwrap()).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Y, m).unwrap()).unwrap();
    sim.add_wall(Wall::plane(DVec3::Y * len, -DVec3::Y, m).unwrap()).unwrap();
    let law = ContactLaw::hertz_mindlin().with_rolling(talus::contact::RollingModel::Epsd { damping_ratio: 0.3 });
    sim.set_pair(m, m, talus::PairOverride { law: Some(law), ..Default::default() }).unwrap();
    let r = 2e-3;
    let region = Region { min: DVec3::new(-0.035, 0.0, -0.045), max: DVec3::new(0.035, len, 0.0) };
    for p in talus::insert::lattice(
        &region,
        &talus::SizeDistribution::Constant(r),
        Some(2.1 * r),
        None,
        0.0,
        &mut talus::insert::rng(1),
        "bed",
    )
    .unwrap()
    {
        if p.position.truncate().length() < 1.0 && (p.position.x.powi(2) + p.position.z.powi(2)).sqrt() < rd - r {
            sim.add_particle(ParticleSpec::new(p.position, p.radius, m)).unwrap();
        }
    }
    let tilt = |s: &Simulation| {
        let xs = s.particles().positions();
        let n = xs.len() as f64;
        let (mx, mz) = (xs.iter().map(|x| x.x).sum::<f64>() / n, xs.iter().map(|x| x.z).sum::<f64>() / n);
        let (mut sxx, mut szz, mut sxz) = (0.0, 0.0, 0.0);
        for x in xs {
            let (dx, dz) = (x.x - mx, x.z - mz);
            sxx += dx * dx;
            szz += dz * dz;
            sxz += dx * dz;
        }
        // Angle of the major principal axis from the x axis.
        (0.5 * (2.0 * sxz).atan2(sxx - szz)).to_degrees()
    };
    // The surface of a turning bed fluctuates (avalanches): average the tilt over ten samples
    // in each of two windows, 1.0–1.5 s and 1.5–2.0 s.
    let mut window = |from: f64, to: f64| {
        let mut sum = 0.0;
        for k in 1..=10 {
            while sim.time() < from + (to - from) * k as f64 / 10.0 {
                sim.step().unwrap();
            }
            sum += tilt(&sim);
        }
        sum / 10.0
    };
    let t1 = window(1.0, 1.5);
    let t2 = window(1.5, 2.0);
    (t1, t2, sim.wall_torques()[0].y)
}

#[test]
fn rotating_drum_tilts_its_bed_to_a_steady_angle() {
    let (a1, a2, torque) = drum(3.0);
    let (s1, s2, _) = drum(0.0);
    eprintln!("drum tilt {a1:.1}° then {a2:.1}°, at rest {s1:.1}° then {s2:.1}°, torque {torque:.3e}");
    // Turning about +y carries the bed up on the −x side: the surface tilts (x up to the left),
    // the major axis rotates to a negative angle from +x; at rest it stays level.
    assert!(a2.abs() > 15.0, "tilt {a2}°");
    assert!((a1 - a2).abs() < 5.0, "steady: {a1}° then {a2}°");
    assert!(s1.abs() < 5.0 && s2.abs() < 5.0, "at rest: {s1}°, {s2}°");
    // The bed resists the rotation: the torque on the drum opposes ω.
    assert!(torque < 0.0, "torque on the drum {torque}");
}

/// Largest gap (m) between a sphere and a floor vibrating vertically with Γ = Aω²/g.
fn vibrate(gamma: f64) -> (f64, usize) {
    let (g, amp) = (9.81, 1e-3);
    let f = (gamma * g / amp).sqrt() / (2.0 * std::f64::consts::PI);
    let mut sim = Simulation::new(SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -g))).unwrap();
    let m = sim.add_material(soft(0.3)).unwrap();
    let shake = WallMotion { amplitude: amp, frequency: f, direction: DVec3::Z, ..Default::default() };
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid().with_motion(shake).unwrap()).unwrap();
    let r = 5e-3;
    // Resting on the floor and moving with it (the floor starts at its centre, rising).
    let v0 = DVec3::Z * amp * 2.0 * std::f64::consts::PI * f;
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r - 5.6e-6), r, m).velocity(v0)).unwrap();
    let (mut gap, mut lost) = (0.0_f64, 0usize);
    while sim.time() < 0.5 {
        sim.step().unwrap();
        let floor = amp * (2.0 * std::f64::consts::PI * f * sim.time()).sin();
        gap = gap.max(sim.particles().positions()[0].z - r - floor);
        if sim.contact_count() == 0 {
            lost += 1;
        }
    }
    (gap, lost)
}

#[test]
fn vibrating_floor_throws_a_sphere_only_above_gamma_one() {
    let (gap_hi, lost_hi) = vibrate(1.5);
    let (gap_lo, lost_lo) = vibrate(0.7);
    assert!(gap_hi > 1e-5 && lost_hi > 100, "Γ = 1.5: gap {gap_hi} m, {lost_hi} steps airborne");
    assert!(gap_lo <= 0.0 && lost_lo == 0, "Γ = 0.7: gap {gap_lo} m, {lost_lo} steps airborne");
}

/// Two touching spheres drifting along +x, one spinning so that their contact carries
/// tangential history; `periodic` puts a seam at x = L in their way.
fn drift(periodic: bool) -> Simulation {
    let l = 0.05;
    let mut cfg = SimConfig::new(1e-6);
    cfg.domain = Some(Region {
        min: DVec3::new(0.0, -0.05, -0.05),
        max: DVec3::new(if periodic { l } else { 4.0 * l }, 0.05, 0.05),
    });
    cfg.periodic = [periodic, false, false];
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(soft(0.5)).unwrap();
    let r = 2e-3;
    let x0 = l - 0.5 * r;
    sim.add_particle(
        ParticleSpec::new(DVec3::new(x0, 0.0, 0.0), r, m).velocity(DVec3::X * 1.0).angular_velocity(DVec3::Z * 30.0),
    )
    .unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(x0 + 2.0 * r - 1e-5, 0.0, 0.0), r, m).velocity(DVec3::X * 1.0))
        .unwrap();
    sim
}

#[test]
fn periodic_boundary_carries_particles_and_contacts_across() {
    let (mut a, mut b) = (drift(true), drift(false));
    let mut wrapped = false;
    for _ in 0..2000 {
        a.step().unwrap();
        b.step().unwrap();
        assert_eq!(a.contact_count(), b.contact_count(), "the pair stays in contact across the seam");
        let (pa, pb) = (a.particles(), b.particles());
        for i in 0..2 {
            let d = pb.positions()[i] - pa.positions()[i];
            // Same place up to whole box lengths along x.
            let k = (d.x / 0.05).round();
            wrapped |= k != 0.0;
            assert!((d - DVec3::X * 0.05 * k).length() < 1e-12, "particle {i}: {d}");
            assert!((pa.angular_velocities()[i] - pb.angular_velocities()[i]).length() < 1e-9);
        }
    }
    assert!(wrapped, "the particles crossed the seam and were wrapped");
    assert!(a.particles().positions().iter().all(|x| x.x >= 0.0 && x.x < 0.05 + 1e-3));
}

#[test]
fn outlet_removes_particles_and_counts_their_mass() {
    let mut sim = Simulation::new(SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81))).unwrap();
    let m = sim.add_material(soft(0.3)).unwrap();
    sim.add_outlet(Region { min: DVec3::splat(-1.0), max: DVec3::new(1.0, 1.0, -0.01) }).unwrap();
    for k in 0..10 {
        sim.add_particle(ParticleSpec::new(DVec3::new(0.01 * k as f64, 0.0, 0.0), 1e-3, m)).unwrap();
    }
    let mass: f64 = sim.particles().masses().iter().sum();
    sim.run(20_000).unwrap(); // 0.2 s: they fall 0.2 m
    assert_eq!(sim.particles().len(), 0);
    let (n, kg) = sim.outlet_removed()[0];
    assert_eq!(n, 10);
    assert!((kg - mass).abs() < 1e-15);
}

/// A sphere spinning about the vertical on a floor: with twisting resistance the spin stops,
/// at the rate set by the limit torque (2/3) a μ m g (a = √(Rδ) the contact radius) while the
/// contact slips; without it the spin is untouched (a point contact has no twisting torque).
fn spin_down(twisting: bool) -> (f64, f64) {
    let law = ContactLaw::hertz_mindlin().with_twisting(twisting);
    let mut sim = Simulation::new(SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(law)).unwrap();
    let m = sim.add_material(soft(0.5)).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
    let r = 5e-3;
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r - 5.6e-6), r, m).angular_velocity(DVec3::Z * 2.0))
        .unwrap();
    sim.run(2000).unwrap(); // settle the contact
    let w0 = sim.particles().angular_velocities()[0].z;
    let t0 = sim.time();
    while sim.time() < 2.0 && sim.particles().angular_velocities()[0].z > 1e-3 * w0 {
        sim.step().unwrap();
    }
    (w0, sim.time() - t0)
}

#[test]
fn twisting_resistance_stops_a_spinning_sphere_at_the_coulomb_rate() {
    let (w_free, t_free) = spin_down(false);
    assert!(t_free >= 1.9 && w_free > 1.99, "no twisting: spin kept ({w_free} rad/s for {t_free} s)");
    let (w0, t_stop) = spin_down(true);
    // Expected stop time: I ω / ((2/3) a μ m g), I = 2/5 m r², a = √(r δ), δ the static overlap.
    let (r, mu, g) = (5e-3, 0.5, 9.81);
    let e_star = 1e7 / (1.0 - 0.09);
    let mass = 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let delta = (mass * g / (4.0 / 3.0 * e_star * r.sqrt())).powf(2.0 / 3.0);
    let a = (r * delta).sqrt();
    let expected = 0.4 * mass * r * r * w0 / (2.0 / 3.0 * a * mu * mass * g);
    eprintln!("twisting: stopped in {t_stop} s, expected {expected} s; free spin {w_free} rad/s after {t_free} s");
    assert!((t_stop / expected - 1.0).abs() < 0.03, "stopped in {t_stop} s, expected {expected} s");
}

/// A gate (`Wall::until`) holds a sphere until its time, then the sphere falls freely; a flat
/// ring (a silo floor) holds a sphere resting on it, lets one over its orifice through, and
/// pushes a sphere under it downwards instead of pulling it through (two-sided).
#[test]
fn gate_opens_at_its_time_and_a_flat_ring_is_a_two_sided_floor() {
    let g = 9.81;
    let mut sim = Simulation::new(SimConfig::new(2e-6).gravity(DVec3::new(0.0, 0.0, -g))).unwrap();
    let m = sim.add_material(soft(0.3)).unwrap();
    let r = 1e-3;
    let ring = Wall::cone(DVec3::ZERO, DVec3::Z, [5e-3, 20e-3], [0.0, 0.0], true, m).unwrap();
    sim.add_wall(ring).unwrap();
    let gate = Wall::rect(DVec3::ZERO, DVec3::Z, DVec3::X, [6e-3, 6e-3], m).unwrap().until(0.05).unwrap();
    sim.add_wall(gate).unwrap();
    // On the ring; over the orifice (held by the gate); under the ring, thrown up at it.
    sim.add_particle(ParticleSpec::new(DVec3::new(10e-3, 0.0, r), r, m)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 12e-3, -3.0 * r), r, m).velocity(DVec3::new(0.0, 0.0, 0.3)))
        .unwrap();
    let z = |s: &Simulation, id: u64| {
        let p = s.particles();
        p.positions()[p.ids().iter().position(|&i| i == id).unwrap()].z
    };
    let mut highest = f64::NEG_INFINITY;
    for _ in 0..200 {
        sim.run(100).unwrap(); // to 0.04 s: the gate still there
        highest = highest.max(z(&sim, 2));
    }
    // Free flight would have taken it to −3r + v²/2g = +1.6 mm; the ring's underside stops it.
    assert!(highest < -0.95 * r && highest > -1.1 * r, "highest {highest}");
    assert!((z(&sim, 1) - r).abs() < 2e-5, "held by the gate: {}", z(&sim, 1));
    let t_open = 0.05;
    sim.run(40_000).unwrap(); // to 0.12 s
    let t = sim.time() - t_open;
    // Free fall from rest at the gate's time (the small elastic rebound at release aside).
    let expect = r - 0.5 * g * t * t;
    assert!((z(&sim, 1) - expect).abs() < 5e-5, "falls through the orifice: {} vs {expect}", z(&sim, 1));
    assert!((z(&sim, 0) - r).abs() < 2e-5, "rests on the ring: {}", z(&sim, 0));
}
