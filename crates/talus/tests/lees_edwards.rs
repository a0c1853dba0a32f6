//! Lees–Edwards shear: a pair across the sliding faces is one contact, with the forces and
//! history of the same two grains placed side by side in an unsheared box (the image where
//! the slide puts it, moving at the image's speed), through the slide, the wrap of a grain
//! across the faces and the rebuilds.

use talus::boundary::Shear;
use talus::glam::DVec3;
use talus::insert::Region;
use talus::{Material, ParticleSpec, SimConfig, Simulation};

const L: f64 = 0.01;
const R: f64 = 1e-3;
const RATE: f64 = 20.0;
const DT: f64 = 2e-7;

/// Two grains, A high in the box and B sinking through its floor, both at 20 mm/s downwards:
/// in the sheared box B's image one length above grazes A; in the reference box B itself
/// stands there, moving at the images' speed u = γ̇ L along x.
fn pair(sheared: bool) -> Simulation {
    let mut cfg = SimConfig::new(DT);
    let u = RATE * L;
    let (a, b) = (DVec3::new(0.005, 0.005, 0.008032), DVec3::new(0.0046, 0.005, 0.000022));
    let sink = DVec3::new(0.0, 0.0, -0.02);
    let (b, vb) = if sheared {
        cfg.domain = Some(Region { min: DVec3::ZERO, max: DVec3::splat(L) });
        cfg.periodic = [true, true, true];
        cfg.shear = Some(Shear { flow: 0, gradient: 2, rate: RATE });
        (b, sink)
    } else {
        cfg.domain = Some(Region { min: DVec3::new(0.0, 0.0, -L), max: DVec3::new(L, L, 2.0 * L) });
        cfg.periodic = [true, true, false];
        (b + DVec3::new(0.0, 0.0, L), sink + DVec3::new(u, 0.0, 0.0))
    };
    cfg.skin = Some(0.1 * R);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("grain", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
    sim.add_particle(ParticleSpec::new(a, R, m).velocity(sink)).unwrap();
    sim.add_particle(ParticleSpec::new(b, R, m).velocity(vb)).unwrap();
    sim
}

#[test]
fn a_pair_across_the_sliding_faces_is_one_contact_as_beside_each_other() {
    let (mut le, mut flat) = (pair(true), pair(false));
    let (mut touching, mut most, mut wrapped_touching) = (0, 0.0f64, false);
    let steps = (0.006 / DT) as u64;
    for _ in 0..steps {
        let high = |s: &Simulation| s.particles().positions().iter().filter(|x| x.z > 0.5 * L).count();
        let before = high(&le);
        le.step().unwrap();
        wrapped_touching |= high(&le) > before && le.pair_contact_count() == 1;
        flat.step().unwrap();
        assert_eq!(le.pair_contact_count(), flat.pair_contact_count(), "at t = {:.3e} s", le.time());
        touching += le.pair_contact_count();
        let (pa, pb) = (le.particles(), flat.particles());
        let ia = |p: &talus::Particles| p.ids().iter().position(|&id| id == 0).unwrap();
        let (a1, a2) = (ia(pa), ia(pb));
        let off = (pa.positions()[a1] - pb.positions()[a2]).length();
        most = most.max(off);
        assert!(off < 1e-12, "A {off:.3e} m from the reference at t = {:.3e} s", le.time());
        let dv = (pa.velocities()[a1] - pb.velocities()[a2]).length();
        assert!(dv < 1e-9, "A's velocity {dv:.3e} m/s off at t = {:.3e} s", le.time());
        let dw = (pa.angular_velocities()[a1] - pb.angular_velocities()[a2]).length();
        assert!(dw < 1e-6, "A's spin {dw:.3e} rad/s off at t = {:.3e} s", le.time());
    }
    // The grains touched for most of the run and parted before its end; A was pushed and spun.
    assert!(touching > 2000 && le.pair_contact_count() == 0, "{touching} steps in contact");
    let p = le.particles();
    let ib = p.ids().iter().position(|&id| id == 1).unwrap();
    // B sank through the floor: it is now its own image near the top, moving at u more.
    assert!(p.positions()[ib].z > 0.5 * L, "B wrapped to the top: z = {:.4e}", p.positions()[ib].z);
    assert!((p.velocities()[ib].x - RATE * L).abs() < 0.05 * RATE * L, "B's flow velocity {:?}", p.velocities()[ib]);
    assert!(wrapped_touching, "B wrapped while touching A");
    assert!(le.neighbor_rebuilds() > 5, "the slide rebuilt the list ({} builds)", le.neighbor_rebuilds());
    assert!(p.angular_velocities()[1 - ib].length() > 1.0, "friction spun A");
    eprintln!(
        "largest offset of A {most:.3e} m over {steps} steps, {touching} in contact, {} builds",
        le.neighbor_rebuilds()
    );
}

/// 400 grains of 0.8 to 1.2 mm on a loose lattice in a box of 6.25 × 6.25 × 20 mm sheared at
/// 20 /s along x, its top face holding σ_zz = 200 Pa.
fn pressed_shear() -> Simulation {
    let a = 1.25e-3;
    let bx = DVec3::new(5.0 * a, 5.0 * a, 16.0 * a);
    let mut cfg = SimConfig::new(4e-6);
    cfg.domain = Some(Region { min: DVec3::ZERO, max: bx });
    cfg.periodic = [true, true, true];
    cfg.shear = Some(Shear { flow: 0, gradient: 2, rate: 20.0 });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 1e7, 0.3, 2500.0, 0.6, 0.5)).unwrap();
    for k in 0..400u64 {
        let (ix, iy, iz) = (k % 5, k / 5 % 5, k / 25);
        let jitter = DVec3::new((k * 37 % 11) as f64, (k * 53 % 13) as f64, (k * 71 % 7) as f64) * 1e-5;
        let r = 0.4e-3 + 0.2e-3 * (k * 7919 % 101) as f64 / 100.0;
        let x = (DVec3::new(ix as f64, iy as f64, iz as f64) + 0.5) * a + jitter;
        sim.add_particle(ParticleSpec::new(x, r, m)).unwrap();
    }
    sim.hold_shear_pressure(200.0, 0.05, None, 0.0).unwrap();
    sim
}

/// After 0.3 s (the servo closes the loose lattice to a dense packing, φ ≈ 0.58), the mean
/// σ_zz over four blocks of 0.08 s against the target: within 3 % (the block means scatter by
/// some 3 % in a box of 400 grains). The flow is a dense one: φ above 0.55, μ between 0.3
/// and 0.6 for grains of friction 0.5 at I ≈ 0.06 (GDR MiDi 2004).
#[test]
fn a_sheared_box_holds_its_normal_stress() {
    let mut sim = pressed_shear();
    sim.run(75_000).unwrap();
    let mut blocks = Vec::new();
    for _ in 0..4 {
        let mut sum = 0.0;
        for _ in 0..200 {
            sim.run(100).unwrap();
            sum += sim.shear_flow().unwrap().normal_stress;
        }
        blocks.push(sum / 200.0);
    }
    let mean = blocks.iter().sum::<f64>() / 4.0;
    let f = sim.shear_flow().unwrap();
    assert!((mean - 200.0).abs() < 0.03 * 200.0, "mean sigma_zz {mean} Pa over blocks {blocks:?}");
    assert!(f.solid_fraction > 0.55 && (0.3..0.6).contains(&f.friction), "{f:?}");
    eprintln!("mean sigma_zz {mean:.2} Pa (blocks {blocks:?}); {f:?}");
}

/// A pressed, sheared box saved and restored continues bitwise as the run that never stopped
/// (the images' travel, the box's length and its servo come back with the grains), and on two
/// threads, or through the general contact kernel instead of the lanes, runs as on one.
#[test]
fn a_pressed_sheared_box_restarts_bitwise() {
    let mut whole = pressed_shear();
    whole.run(30_000).unwrap();
    let mut threaded = pressed_shear();
    threaded.set_threads(2).unwrap();
    threaded.run(30_000).unwrap();
    let mut general = pressed_shear();
    general.use_general_path(true);
    general.run(30_000).unwrap();
    let mut first = pressed_shear();
    first.run(20_000).unwrap();
    let bytes = first.checkpoint(&talus::checkpoint::Provenance::hash_only(1));
    let mut second = pressed_shear();
    second.restore(&bytes, &talus::checkpoint::Provenance::hash_only(1)).unwrap();
    second.run(10_000).unwrap();
    let bits = |v: DVec3| v.to_array().map(f64::to_bits);
    for other in [&second, &threaded, &general] {
        let (a, b) = (whole.particles(), other.particles());
        assert_eq!(a.ids(), b.ids());
        for i in 0..a.len() {
            assert_eq!(bits(a.positions()[i]), bits(b.positions()[i]), "position of {}", a.ids()[i]);
            assert_eq!(bits(a.velocities()[i]), bits(b.velocities()[i]), "velocity of {}", a.ids()[i]);
        }
    }
    let (fa, fb) = (whole.shear_flow().unwrap(), second.shear_flow().unwrap());
    assert_eq!(fa.gradient_length.to_bits(), fb.gradient_length.to_bits());
    assert_eq!(whole.neighbor_rebuilds(), second.neighbor_rebuilds());
    // A box that is not sheared refuses the state, naming why.
    let mut flat = pair(false);
    let e = flat.restore(&bytes, &talus::checkpoint::Provenance::hash_only(1)).unwrap_err();
    assert!(e.to_string().contains("Lees-Edwards"), "{e}");
}

/// The box stress of two grains pressed together, moving with the shear flow v_x = γ̇ (z − z̄):
/// the contacts' part is F ⊗ d / V, and the motion, all of it mean flow, carries none.
#[test]
fn the_box_stress_is_the_contact_virial_beside_the_fluctuations() {
    let mut cfg = SimConfig::new(DT);
    cfg.domain = Some(Region { min: DVec3::ZERO, max: DVec3::splat(L) });
    cfg.periodic = [true, true, true];
    cfg.shear = Some(Shear { flow: 0, gradient: 2, rate: RATE });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("grain", 1e7, 0.3, 2500.0, 0.5, 0.0)).unwrap();
    let (a, b) = (DVec3::new(0.004, 0.005, 0.0045), DVec3::new(0.0056, 0.005, 0.0056));
    let flow = |x: DVec3| DVec3::new(RATE * (x.z - 0.005), 0.0, 0.0);
    sim.add_particle(ParticleSpec::new(a, R, m).velocity(flow(a))).unwrap();
    sim.add_particle(ParticleSpec::new(b, R, m).velocity(flow(b))).unwrap();
    sim.setup().unwrap();
    let s = sim.box_stress().unwrap();
    assert!(s.kinetic.to_cols_array().iter().all(|x| x.abs() < 1e-18), "{:?}", s.kinetic);
    let c = sim.contacts();
    assert_eq!(c.len(), 1);
    let d = a - b;
    let f = c[0].normal * c[0].normal_force + c[0].tangential_force;
    let expected = f.x * d.x / (L * L * L);
    assert!((s.contact.col(0).x - expected).abs() < 1e-12 * expected.abs(), "{} {expected}", s.contact.col(0).x);
    for (r, k) in [(2, 2), (0, 2), (2, 0)] {
        let want = f[r] * d[k] / (L * L * L);
        assert!((s.contact.col(k)[r] - want).abs() < 1e-12 * expected.abs(), "sigma_{r}{k}");
    }
    assert!(s.pressure() > 0.0, "a pressed pair: compression is positive");
}

/// A servo asked for more than the grains can give closes the box until it is too thin for
/// the minimum image, and stops the run there, saying why.
#[test]
fn a_servo_that_closes_the_box_too_far_stops_the_run() {
    let mut cfg = SimConfig::new(DT);
    cfg.domain = Some(Region { min: DVec3::ZERO, max: DVec3::new(L, L, 0.02) });
    cfg.periodic = [true, true, true];
    cfg.shear = Some(Shear { flow: 0, gradient: 2, rate: RATE });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("grain", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::splat(0.005), R, m)).unwrap();
    sim.hold_shear_pressure(100.0, 50.0, None, 0.0).unwrap();
    let e = sim.run(2000).unwrap_err().to_string();
    assert!(e.contains("within twice the interaction cut-off"), "{e}");
    assert_eq!(sim.step().unwrap_err().to_string(), e);
}
