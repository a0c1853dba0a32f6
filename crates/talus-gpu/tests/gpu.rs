//! The GPU backend against the f64 CPU engine (and against theory), on whatever adapter the
//! machine has: in CI Debian's lavapipe, a CPU Vulkan device. Without an adapter every test
//! prints why and passes without checking anything GPU-side (the rest of the suite does not
//! depend on them); `TALUS_REQUIRE_TOOLS=1` (set by `./test.sh`, which installs lavapipe) turns
//! that into a failure.

use glam::DVec3;
use talus::validation::hertz_impact_theory;
use talus::{ContactLaw, Material, ParticleSpec, SimConfig, Simulation, Wall};
use talus_gpu::{Gpu, GpuError, GpuOptions, GpuSim};

fn gpu() -> Option<Gpu> {
    match Gpu::new() {
        Ok(g) => Some(g),
        Err(e) => {
            tools::skipped(
                "the GPU test",
                "a Vulkan device",
                &format!("{e}; on Debian: apt-get install mesa-vulkan-drivers"),
            );
            None
        }
    }
}

/// One Hertz impact on the device, stepped one step at a time: (t_c, δ_max, F_max).
fn impact_on_gpu(g: &Gpu, sim: &mut Simulation, wall: bool, t_max: f64) -> (f64, f64, f64) {
    let mut dev = GpuSim::new(g, sim, &GpuOptions::default()).unwrap();
    let dt = sim.config().dt;
    let r = sim.particles().radii()[0];
    let overlap = |m: &[(DVec3, DVec3, DVec3)]| {
        if wall {
            r - m[0].0.z
        } else {
            2.0 * r - (m[0].0 - m[1].0).length()
        }
    };
    let (mut dmax, mut fmax) = (0.0f64, 0.0f64);
    let mut prev = overlap(&dev.motion().unwrap());
    let mut t = 0.0;
    while t < t_max {
        dev.run(1, 0).unwrap();
        t += dt;
        let m = dev.motion().unwrap();
        let d = overlap(&m);
        dmax = dmax.max(d);
        fmax = fmax.max(dev.forces().unwrap()[0].length());
        if d <= 0.0 && t > 1.5 * dt {
            return (t - dt + dt * prev / (prev - d), dmax, fmax);
        }
        prev = d;
    }
    panic!("the contact did not end within {t_max} s");
}

#[test]
fn chung_ooi_hertz_impacts_match_theory_in_f32() {
    let Some(g) = gpu() else { return };
    // Chung & Ooi (2011) tests 1-2 (VALIDATION.md): sphere pairs at ±v/2 and spheres on a
    // rigid plane. f32 tolerances: 1 % on t_c (the CPU engine meets it within 0.2 %), 0.5 %
    // on δ_max and F_max.
    let rows = [
        ("glass-glass", 4.8e10, 0.20, 2800.0, 0.010, 20.0, false, 40.34, 274.11, 10.697),
        ("Al alloy-rigid plane", 7.0e10, 0.30, 2699.0, 0.10, 0.2, true, 731.7, 49.72, 11.370),
    ];
    for (name, e, nu, rho, r, v, wall, tc, dmax, fmax) in rows {
        let dt = tc * 1e-6 / 400.0;
        let mut sim = Simulation::new(SimConfig::new(dt).contact_law(ContactLaw::hertz_mindlin())).unwrap();
        let m = sim.add_material(Material::new(name, e, nu, rho, 1.0, 0.0)).unwrap();
        if wall {
            sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
            sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m).velocity(DVec3::new(0.0, 0.0, -v)))
                .unwrap();
        } else {
            let s = ParticleSpec::new(DVec3::new(-r, 0.0, 0.0), r, m).velocity(DVec3::new(0.5 * v, 0.0, 0.0));
            sim.add_particle(s).unwrap();
            let s = ParticleSpec::new(DVec3::new(r, 0.0, 0.0), r, m).velocity(DVec3::new(-0.5 * v, 0.0, 0.0));
            sim.add_particle(s).unwrap();
        }
        let (t, d, f) = impact_on_gpu(&g, &mut sim, wall, 3.0 * tc * 1e-6);
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        eprintln!(
            "{name}: t_c {:.2} us (paper {tc}), d_max {:.2} um ({dmax}), F_max {:.3} kN ({fmax})",
            t * 1e6,
            d * 1e6,
            f * 1e-3
        );
        assert!(rel(t * 1e6, tc) < 0.01, "{name}: t_c {} us vs {tc}", t * 1e6);
        assert!(rel(d * 1e6, dmax) < 0.005, "{name}: d_max {} um vs {dmax}", d * 1e6);
        assert!(rel(f * 1e-3, fmax) < 0.005, "{name}: F_max {} kN vs {fmax}", f * 1e-3);
        let m_eff = if wall { 1.0 } else { 0.5 } * rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let e_star = if wall { e / (1.0 - nu * nu) } else { 0.5 * e / (1.0 - nu * nu) };
        let (tt, _, _) = hertz_impact_theory(m_eff, if wall { r } else { 0.5 * r }, e_star, v);
        assert!(rel(t, tt) < 0.01, "{name}: t_c {t} vs Hertz {tt}");
    }
}

/// The settling tests' box: a glass floor and four side walls around `n_side` × `n_side`
/// lattice columns of pitch [`PITCH`], under gravity, Hertz–Mindlin at `dt`.
fn glass_box(dt: f64, n_side: usize) -> (Simulation, talus::MaterialId) {
    let cfg = SimConfig::new(dt).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("glass", 5e6, 0.3, 2500.0, 0.5, 0.5)).unwrap();
    let w = n_side as f64 * PITCH;
    for (p, n) in [(DVec3::ZERO, DVec3::Z), (DVec3::ZERO, DVec3::X), (DVec3::ZERO, DVec3::Y)] {
        sim.add_wall(Wall::plane(p, n, m).unwrap()).unwrap();
    }
    for (p, n) in [(DVec3::new(w, 0.0, 0.0), -DVec3::X), (DVec3::new(0.0, w, 0.0), -DVec3::Y)] {
        sim.add_wall(Wall::plane(p, n, m).unwrap()).unwrap();
    }
    (sim, m)
}

/// The lattice pitch of the settling tests (m).
const PITCH: f64 = 2.6e-3;

/// The grains of `layers` lattice layers in a [`glass_box`]: each site's centre, a radius drawn
/// in 0.9–1.2 mm and a small sideways velocity, from `rng`.
fn lattice_sites(n_side: usize, layers: usize, rng: &mut talus::insert::InsertRng) -> Vec<(DVec3, f64, DVec3)> {
    use rand::RngExt;
    let mut sites = Vec::with_capacity(n_side * n_side * layers);
    for k in 0..layers {
        for j in 0..n_side {
            for i in 0..n_side {
                let r = rng.random_range(0.9e-3..1.2e-3);
                let x = DVec3::new((i as f64 + 0.5) * PITCH, (j as f64 + 0.5) * PITCH, (k as f64 + 0.5) * PITCH + 1e-3);
                let v = DVec3::new(rng.random_range(-0.05..0.05), rng.random_range(-0.05..0.05), 0.0);
                sites.push((x, r, v));
            }
        }
    }
    sites
}

/// A box of 10⁴ polydisperse Hertz–Mindlin spheres on a jittered lattice, falling onto the
/// floor and settling.
fn settle_box(n_side: usize, layers: usize) -> Simulation {
    let (mut sim, m) = glass_box(2e-5, n_side);
    for (x, r, v) in lattice_sites(n_side, layers, &mut talus::insert::rng(7)) {
        sim.add_particle(ParticleSpec::new(x, r, m).velocity(v)).unwrap();
    }
    sim
}

/// What [`side_by_side`] measured.
struct SideBySide {
    /// After each chunk: the time, the CPU's kinetic energy, the GPU's.
    ke: Vec<(f64, f64, f64)>,
    /// Seconds on the CPU and through the device.
    seconds: (f64, f64),
    /// What the device did.
    stats: talus_gpu::DriveStats,
}

/// `chunks` runs of `chunk` steps, on the CPU for `cpu` and through [`talus_gpu::drive`] for
/// `gsim`.
fn side_by_side(g: &Gpu, (cpu, gsim): (&mut Simulation, &mut Simulation), (chunk, chunks): (u64, usize)) -> SideBySide {
    let opts = GpuOptions::default();
    let (mut dev, mut stats) = (None, talus_gpu::DriveStats::default());
    let (mut t_cpu, mut t_gpu) = (0.0, 0.0);
    let mut ke = Vec::new();
    for _ in 0..chunks {
        let t0 = std::time::Instant::now();
        cpu.run(chunk).unwrap();
        t_cpu += t0.elapsed().as_secs_f64();
        let t0 = std::time::Instant::now();
        talus_gpu::drive(g, &mut dev, gsim, chunk, &opts, &mut stats).unwrap();
        t_gpu += t0.elapsed().as_secs_f64();
        let (a, b) = (cpu.kinetic_energy(), gsim.kinetic_energy());
        ke.push((cpu.time(), a.0 + a.1, b.0 + b.1));
    }
    SideBySide { ke, seconds: (t_cpu, t_gpu), stats }
}

/// Bed height (twice the mean centre height: exact for a uniform bed) and solid fraction.
fn bed(sim: &Simulation, area: f64) -> (f64, f64) {
    let p = sim.particles();
    let h = 2.0 * p.positions().iter().map(|x| x.z).sum::<f64>() / p.len() as f64;
    let vol: f64 = p.radii().iter().map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r).sum();
    (h, vol / (area * h))
}

#[test]
fn pour_and_settle_of_10k_spheres_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    let (n_side, layers) = (20, 25);
    let area = (n_side as f64 * 2.6e-3).powi(2);
    let (chunk, chunks) = (1000, 8);
    let mut cpu = settle_box(n_side, layers);
    let mut gsim = settle_box(n_side, layers);
    let SideBySide { ke, seconds: (t_cpu, t_gpu), stats } = side_by_side(&g, (&mut cpu, &mut gsim), (chunk, chunks));
    let (h_c, phi_c) = bed(&cpu, area);
    let (h_g, phi_g) = bed(&gsim, area);
    let n = cpu.particles().len() as f64 * (chunk * chunks as u64) as f64;
    eprintln!(
        "settle: CPU {:.1} s ({:.2e} p-steps/s), GPU {:.1} s ({:.2e}); {} rebuilds, max {} neighbours, {} slots",
        t_cpu,
        n / t_cpu,
        t_gpu,
        n / t_gpu,
        stats.rebuilds,
        stats.max_neighbors,
        stats.max_slots
    );
    assert_eq!(gsim.particles().len(), cpu.particles().len());
    // The measured kinetic-energy ratio stays within 0.9 to 1.3 at every sample.
    assert_settled_alike("spheres", &ke, [(h_c, phi_c), (h_g, phi_g)], 0.0);
}

/// A bed settled on the CPU and on the GPU: both ran different trajectories of a chaotic flow
/// (f32 against f64), so their kinetic energies (`ke`: time, CPU, GPU) agree within a factor
/// of two at every sample above `band_from` of the peak, and both end below a thousandth of
/// it; then the beds' heights and solid fractions (`beds`: CPU's, GPU's) within 1 %.
fn assert_settled_alike(what: &str, ke: &[(f64, f64, f64)], beds: [(f64, f64); 2], band_from: f64) {
    let [(h_c, phi_c), (h_g, phi_g)] = beds;
    eprintln!(
        "{what}: bed height CPU {:.3} mm GPU {:.3} mm; solid fraction {phi_c:.4} / {phi_g:.4}",
        h_c * 1e3,
        h_g * 1e3
    );
    for (t, a, b) in ke {
        eprintln!("t = {t:.3} s: KE CPU {a:.3e} J, GPU {b:.3e} J");
    }
    let peak = ke.iter().map(|k| k.1.max(k.2)).fold(0.0, f64::max);
    for (t, a, b) in ke.iter().filter(|k| k.1.max(k.2) >= band_from * peak) {
        assert!(b / a < 2.0 && a / b < 2.0, "{what}, t = {t}: kinetic energy {b} on the GPU, {a} on the CPU");
    }
    let last = ke.last().unwrap();
    assert!(last.1 < 1e-3 * peak && last.2 < 1e-3 * peak, "{what}: not settled: {last:?}, peak {peak}");
    assert!((h_g - h_c).abs() / h_c < 0.01, "{what}: bed height {h_g} vs CPU {h_c}");
    assert!((phi_g - phi_c).abs() / phi_c < 0.01, "{what}: solid fraction {phi_g} vs CPU {phi_c}");
}

/// A small frictional system: a frozen rough floor of spheres and a few free spheres resting
/// on it under gravity tilted by `tilt` (rad) along x.
fn rough_floor(tilt: f64) -> Simulation {
    let g = 9.81 * DVec3::new(tilt.sin(), 0.0, -tilt.cos());
    let cfg = SimConfig::new(1e-5).gravity(g).contact_law(ContactLaw::hertz_mindlin());
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("sand", 1e7, 0.3, 2600.0, 0.5, 0.6)).unwrap();
    let r = 1e-3;
    for j in 0..6 {
        for i in 0..6 {
            let x = DVec3::new(i as f64 * 2.0 * r, j as f64 * 2.0 * r, 0.0);
            sim.add_particle(ParticleSpec::new(x, r, m).fixed()).unwrap();
        }
    }
    // Free spheres in the hollows of the floor, just touching it.
    let z = 2.0f64.sqrt() * r * 0.9999;
    for (i, j) in [(1, 1), (3, 1), (1, 3), (3, 3)] {
        let x = DVec3::new((i as f64 + 0.5) * 2.0 * r, (j as f64 + 0.5) * 2.0 * r, z);
        sim.add_particle(ParticleSpec::new(x, r, m)).unwrap();
    }
    sim
}

#[test]
// Spheres 36..40 are read from several runs by index.
#[allow(clippy::needless_range_loop)]
fn history_survives_forced_rebuilds_bit_for_bit() {
    let Some(g) = gpu() else { return };
    // Spheres rest in the hollows of a rough floor tilted by 15°: their contacts carry
    // tangential load in the springs. Rebuilding the list every 5 steps must not change one
    // bit of the trajectory (history slots are keyed by partner id and untouched by a
    // rebuild; the list is sorted, so its order does not depend on the counting sort): a
    // history reset or a reordered force sum at any of the 600 rebuilds would show.
    let steps = 3000;
    let run = |rebuild_every: u64| {
        let mut sim = rough_floor(15f64.to_radians());
        let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
        let mut done = 0;
        while done < steps {
            if rebuild_every > 0 {
                dev.request_rebuild().unwrap();
            }
            let k = if rebuild_every > 0 { rebuild_every } else { steps };
            dev.run(k, done).unwrap();
            done += k;
        }
        let (rebuilds, _, slots) = dev.counters();
        let hist = dev.download().unwrap().pair_hist;
        let loaded = hist.iter().filter(|(_, h)| h.tangential.length() > 1e-9).count();
        assert!(loaded >= 16, "{loaded} loaded tangential springs (four spheres on four floor spheres each)");
        (dev.motion().unwrap(), rebuilds, slots)
    };
    let (a, ra, slots) = run(0);
    let (b, rb, _) = run(5);
    assert!(rb >= 500 && ra < 10, "rebuilds: {ra} without forcing, {rb} forced");
    assert!(slots >= 4, "each free sphere rests on four floor spheres ({slots} slots used)");
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x.0.to_array().map(f64::to_bits), y.0.to_array().map(f64::to_bits), "position of {k}");
        assert_eq!(x.1.to_array().map(f64::to_bits), y.1.to_array().map(f64::to_bits), "velocity of {k}");
    }
    let start = rough_floor(0.0);
    for k in 36..40 {
        let moved = (a[k].0 - start.particles().positions()[k]).length();
        assert!(moved < 2e-5, "sphere {k} moved {moved} m: it should stay in its hollow");
    }
    // And the CPU engine agrees on the creep of the held spheres.
    let mut cpu = rough_floor(15f64.to_radians());
    cpu.run(steps).unwrap();
    for k in 36..40 {
        let (dg, dc) = (
            a[k].0 - start.particles().positions()[k],
            cpu.particles().positions()[k] - start.particles().positions()[k],
        );
        eprintln!("sphere {k}: GPU moved {dg}, CPU {dc}");
        assert!((dg - dc).length() < 0.05 * dc.length() + 1e-8, "sphere {k}: GPU moved {dg}, CPU {dc}");
    }
}

#[test]
fn slot_and_neighbour_overflow_are_reported_with_the_particle() {
    let Some(g) = gpu() else { return };
    // Each free sphere touches four floor spheres: two slots are too few.
    let mut sim = rough_floor(0.0);
    sim.run(1).unwrap();
    let settle_opts = GpuOptions { slots: 2, ..Default::default() };
    let err = match GpuSim::new(&g, &mut sim, &settle_opts) {
        Ok(mut dev) => dev.run(200, 0).unwrap_err(),
        Err(e) => e,
    };
    match err {
        GpuError::SlotOverflow { id, slots } => {
            assert_eq!(slots, 2);
            assert!((36..40).contains(&id), "particle {id}");
        }
        other => panic!("expected a slot overflow, got {other}"),
    }
    assert!(err.to_string().contains("raise [gpu] slots"), "{err}");
    let mut sim = rough_floor(0.0);
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions { max_neighbors: 2, ..Default::default() }).unwrap();
    match dev.run(5, 0).unwrap_err() {
        GpuError::NeighborOverflow { id, max } => assert!(max == 2 && (36..40).contains(&id), "{id}"),
        other => panic!("expected a neighbour overflow, got {other}"),
    }
}

#[test]
fn arrays_split_across_bindings_give_the_same_bits_and_runs_repeat() {
    let Some(g) = gpu() else { return };
    let run = |max_binding: Option<u64>| {
        let mut sim = settle_box(6, 4);
        let opts = GpuOptions { max_binding, ..Default::default() };
        let mut dev = GpuSim::new(&g, &mut sim, &opts).unwrap();
        // The last step observed, as for a series row (its force kernel binds the most).
        let seen = dev.run_observed(&g, 1500, 0).unwrap();
        (dev.pieces(), dev.motion().unwrap(), seen)
    };
    let (p1, a, seen1) = run(None);
    let (p1b, a2, _) = run(None);
    // 40 particles per piece: the 144 bodies need four pieces of every array.
    let (p4, b, seen4) = run(Some(40 * 512));
    assert_eq!((p1, p1b, p4), (1, 1, 4));
    assert_eq!(seen1, seen4, "splitting the arrays changed the row");
    let bits = |m: &[(DVec3, DVec3, DVec3)]| {
        m.iter().flat_map(|(x, v, w)| [*x, *v, *w]).flat_map(|v| v.to_array()).map(f64::to_bits).collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&a2), "two runs of the same state differ");
    assert_eq!(bits(&a), bits(&b), "splitting the arrays changed the trajectory");
    assert!(a.iter().any(|m| m.1.length() > 1e-3), "the bodies should be moving");
}

#[test]
fn a_pair_across_the_periodic_seam_collides() {
    let Some(g) = gpu() else { return };
    // Two spheres at either end of a periodic x axis, approaching through the seam: they
    // must bounce (elastic, equal masses: velocities exchanged), as on the CPU.
    let make = || {
        let mut cfg = SimConfig::new(2e-7).contact_law(ContactLaw::hertz_mindlin());
        cfg.domain = Some(talus::Region { min: DVec3::ZERO, max: DVec3::new(0.1, 0.02, 0.02) });
        cfg.periodic = [true, true, true];
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("glass", 4.8e10, 0.2, 2800.0, 1.0, 0.0)).unwrap();
        let r = 2e-3;
        sim.add_particle(
            ParticleSpec::new(DVec3::new(r * 1.01, 0.01, 0.01), r, m).velocity(DVec3::new(-1.0, 0.0, 0.0)),
        )
        .unwrap();
        sim.add_particle(
            ParticleSpec::new(DVec3::new(0.1 - r * 1.01, 0.01, 0.01), r, m).velocity(DVec3::new(0.5, 0.0, 0.0)),
        )
        .unwrap();
        sim
    };
    let mut cpu = make();
    cpu.run(20000).unwrap();
    let mut sim = make();
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(20000, 0).unwrap();
    let m = dev.motion().unwrap();
    let (vc0, vc1) = (cpu.particles().velocities()[0].x, cpu.particles().velocities()[1].x);
    eprintln!("seam: CPU {vc0} {vc1}, GPU {} {}", m[0].1.x, m[1].1.x);
    assert!((vc0 - 0.5).abs() < 1e-3 && (vc1 + 1.0).abs() < 1e-3, "CPU: {vc0} {vc1}");
    // Measured: 1.1e-5 m/s apart (f32); a missed seam contact would leave them unchanged.
    assert!((m[0].1.x - vc0).abs() < 1e-4 && (m[1].1.x - vc1).abs() < 1e-4, "GPU: {} {}", m[0].1.x, m[1].1.x);
}

#[test]
fn oblique_frictional_impact_matches_the_cpu() {
    let Some(g) = gpu() else { return };
    // Chung & Ooi test 4 family: Al oxide (R = 2.5 mm, e = 0.98, μ = 0.092) at 3.9 m/s and
    // 30° from the normal onto a rigid plane: rebound spin and tangential velocity against the
    // CPU engine, which meets the published values (tests/validation.rs). f32: 0.3 %
    // (measured 1e-4 to 4.5e-4).
    let make = || {
        let mut sim = Simulation::new(SimConfig::new(2e-8).contact_law(ContactLaw::hertz_mindlin())).unwrap();
        let m = sim.add_material(Material::new("Al oxide", 3.8e11, 0.23, 4000.0, 0.98, 0.092)).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
        let r = 2.5e-3;
        let th = 30f64.to_radians();
        let v = 3.9 * DVec3::new(th.sin(), 0.0, -th.cos());
        sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m).velocity(v)).unwrap();
        sim
    };
    let steps = 1500;
    let mut cpu = make();
    cpu.run(steps).unwrap();
    let mut sim = make();
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(steps, 0).unwrap();
    let m = dev.motion().unwrap();
    let (vc, wc) = (cpu.particles().velocities()[0], cpu.particles().angular_velocities()[0]);
    assert!(vc.z > 0.0 && m[0].0.z > 2.5e-3, "the impact should be over");
    for (name, a, b) in [("v_x", m[0].1.x, vc.x), ("v_z", m[0].1.z, vc.z), ("w_y", m[0].2.y, wc.y)] {
        eprintln!("{name}: GPU {a:.6}, CPU {b:.6}, relative difference {:.1e}", (a - b).abs() / b.abs());
        assert!((a - b).abs() < 0.003 * b.abs(), "{name}: GPU {a}, CPU {b}");
    }
}

#[path = "gpu/meshes.rs"]
mod meshes;
use meshes::mesh_rect;

#[path = "gpu/observe.rs"]
mod observe;

#[path = "../../talus/tests/support/chute_data.rs"]
mod chute_data;
#[path = "../../talus/tests/support/lammps.rs"]
mod lammps;
use lammps::tools;

#[test]
fn chute_deck_on_the_gpu_matches_lammps() {
    let Some(g) = gpu() else { return };
    // LAMMPS on the generated deck (bench/in.chute: gran/hooke/history; in.chute.hertz:
    // pair granular, Hertz-Mindlin), summed over all atoms. The tolerances of the CPU's
    // comparison (1 % on the change of KE_trans over 100 steps, 0.2 % on KE_rot) hold in f32
    // too, and periodic x, y with the frozen base exercise the seam and frozen bodies.
    for (model, script) in [
        (talus::benchmarks::ChuteModel::Hooke, "in.chute"),
        (talus::benchmarks::ChuteModel::HertzMindlin, "in.chute.hertz"),
    ] {
        let Some(rows) = lammps::thermo(script, &chute_data::data_file(), 100) else { return };
        let (l0, l100) = (rows[0], rows[1]);
        let mut sim = talus::benchmarks::chute(chute_data::data(), model).unwrap();
        let mut dev = None;
        let mut stats = talus_gpu::DriveStats::default();
        sim.setup().unwrap();
        let (t0, _) = sim.kinetic_energy();
        talus_gpu::drive(&g, &mut dev, &mut sim, 100, &GpuOptions::default(), &mut stats).unwrap();
        let (t1, r1) = sim.kinetic_energy();
        let (dl, dg) = (l100.kinetic - l0.kinetic, t1 - t0);
        let r100 = l100.rotational;
        eprintln!("{model:?} on the GPU: change of KE_trans {dg} (LAMMPS {dl}), KE_rot {r1} (LAMMPS {r100})");
        assert!((dg / dl - 1.0).abs() < 0.01, "{model:?}: change of translational energy {dg} vs {dl}");
        assert!((r1 / r100 - 1.0).abs() < 0.002, "{model:?}: rotational energy {r1} vs {r100}");
        assert_eq!(sim.particles().len(), 32_000);
    }
}

/// The scene `make` builds, run `steps` steps on the CPU and on the device: the CPU's
/// simulation, and each particle's position, velocity and spin on the device.
fn on_both(g: &Gpu, make: impl Fn() -> Simulation, steps: u64) -> (Simulation, Vec<(DVec3, DVec3, DVec3)>) {
    let mut cpu = make();
    cpu.run(steps).unwrap();
    let mut sim = make();
    let mut dev = GpuSim::new(g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(steps, 0).unwrap();
    (cpu, dev.motion().unwrap())
}

/// A rectangle (10 × 6 mm, tilted 10° about its long side, translating slowly) catches one
/// sphere on its face and one on its edge, and lets one fall past it; a second rectangle is hit
/// from below: each sphere's velocity and spin as the CPU's, within 1 % of the scene's scales.
#[test]
fn rectangles_catch_spheres_on_faces_and_edges_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    let make = || {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4)).unwrap();
        let tilt = 10f64.to_radians();
        let normal = DVec3::new(0.0, -tilt.sin(), tilt.cos());
        let plate = Wall::rect(DVec3::ZERO, normal, DVec3::X, [5e-3, 3e-3], m).unwrap();
        let slide = talus::wall::WallMotion { velocity: DVec3::new(0.01, 0.0, 0.0), ..Default::default() };
        let plate = plate.with_motion(slide).unwrap();
        sim.add_wall(plate).unwrap();
        let ceiling = Wall::rect(DVec3::new(0.03, 0.0, 0.0), DVec3::Z, DVec3::Y, [2e-3, 2e-3], m).unwrap();
        sim.add_wall(ceiling).unwrap();
        let r = 1e-3;
        let down = DVec3::new(0.0, 0.0, -0.2);
        for (x, v) in [
            (DVec3::new(1e-3, 0.0, r + 1e-5), down),
            (DVec3::new(5.5e-3, 0.0, 0.9e-3), down),
            (DVec3::new(8e-3, 0.0, 2e-3), down),
            (DVec3::new(0.03, 0.0, -r - 1e-5), DVec3::new(0.0, 0.0, 0.3)),
        ] {
            sim.add_particle(ParticleSpec::new(x, r, m).velocity(v)).unwrap();
        }
        sim
    };
    let (cpu, m) = on_both(&g, make, 2000);
    let p = cpu.particles();
    let (v_scale, w_scale) = (0.2, 100.0);
    for (k, (_, v, w)) in m.iter().enumerate() {
        let (vc, wc) = (p.velocities()[k], p.angular_velocities()[k]);
        eprintln!("sphere {k}: GPU v {v:.5?} w {w:.3?}; CPU v {vc:.5?} w {wc:.3?}");
        assert!((*v - vc).length() < 0.01 * v_scale && (*w - wc).length() < 0.01 * w_scale, "sphere {k}");
    }
    // The face and the edge threw theirs back up, the one beside fell past, the ceiling
    // sent the last down.
    let vz: Vec<f64> = p.velocities().iter().map(|v| v.z).collect();
    assert!(vz[0] > 0.0 && vz[1] > 0.0 && vz[2] < -0.2 && vz[3] < 0.0, "{vz:?}");
    assert!(p.velocities()[1].x > 0.01, "the edge pushes its sphere outwards: {:?}", p.velocities()[1]);
}

/// Walls whose rotation turns their shape: a paddle (10 × 6 mm at the origin, facing +z)
/// spinning about its long side flicks a sphere resting on it, and a floor (30 × 10 mm centred
/// at x = 5 cm) tilting about a horizontal axis off its centre carries one and lets it roll;
/// each sphere's position, velocity and spin against the CPU's over 20 ms (0.4 and 0.2 rad of
/// turn), within 1 % of the scene's scales. `shapes` makes the paddle and the floor of a
/// material.
fn turning_walls_move_spheres_as_on_the_cpu(g: &Gpu, shapes: impl Fn(talus::MaterialId) -> (Wall, Wall)) {
    let r = 1e-3;
    let make = || {
        let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4)).unwrap();
        let (paddle, floor) = shapes(m);
        let spin = talus::wall::WallMotion { angular_velocity: DVec3::new(20.0, 0.0, 0.0), ..Default::default() };
        sim.add_wall(paddle.with_motion(spin).unwrap()).unwrap();
        let tilt = talus::wall::WallMotion {
            angular_velocity: DVec3::new(0.0, -10.0, 0.0),
            center: DVec3::new(0.04, 0.0, 0.0),
            ..Default::default()
        };
        sim.add_wall(floor.with_motion(tilt).unwrap()).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(1e-3, 1.5e-3, 0.999 * r), r, m)).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(0.05, 0.0, 0.999 * r), r, m)).unwrap();
        sim
    };
    let (cpu, m) = on_both(g, make, 20_000);
    let p = cpu.particles();
    let (x_scale, v_scale, w_scale) = (1e-3, 0.1, 50.0);
    for (k, (x, v, w)) in m.iter().enumerate() {
        let (xc, vc, wc) = (p.positions()[k], p.velocities()[k], p.angular_velocities()[k]);
        eprintln!("sphere {k}: GPU x {x:.6?} v {v:.5?} w {w:.3?}; CPU x {xc:.6?} v {vc:.5?} w {wc:.3?}");
        assert!((*x - xc).length() < 0.01 * x_scale, "sphere {k}: at {x:?}, the CPU's at {xc:?}");
        assert!((*v - vc).length() < 0.01 * v_scale && (*w - wc).length() < 0.01 * w_scale, "sphere {k}");
    }
    // The paddle's face rose under its sphere (at 20 rad/s × 1.5 mm) and threw it; the
    // floor's far side rose by 10 rad/s × 10 mm, carrying its sphere up.
    assert!(p.velocities()[0].z > 0.02 && p.positions()[1].z > 0.999 * r + 1e-4, "{:?}", p.velocities());
}

#[test]
fn walls_turning_about_any_axis_move_spheres_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    turning_walls_move_spheres_as_on_the_cpu(&g, |m| {
        let paddle = Wall::rect(DVec3::ZERO, DVec3::Z, DVec3::X, [5e-3, 3e-3], m).unwrap();
        (paddle, Wall::rect(DVec3::new(0.05, 0.0, 0.0), DVec3::Z, DVec3::X, [0.015, 5e-3], m).unwrap())
    });
}

#[test]
fn a_vibrating_floor_moves_on_the_device_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    // A sphere resting on a floor vibrating at 15 Hz and Γ = 0.5 rides with it. The device
    // returns to the host every 800 steps, restarting its clock there (phase computed on the
    // host in f64): the sphere's height must follow the CPU run's at every return, within
    // 20 nm (f32 round-off; a phase error of one time step would show as about 0.5 µm).
    let make = || {
        let cfg = SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("steel", 1e8, 0.3, 7800.0, 0.5, 0.3)).unwrap();
        let w = 2.0 * std::f64::consts::PI * 15.0;
        let motion = talus::wall::WallMotion {
            amplitude: 0.5 * 9.81 / (w * w),
            frequency: 15.0,
            direction: DVec3::Z,
            ..Default::default()
        };
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().with_motion(motion).unwrap()).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 2e-3), 2e-3, m)).unwrap();
        sim
    };
    let mut cpu = make();
    let mut gsim = make();
    let mut dev = None;
    let mut stats = talus_gpu::DriveStats::default();
    let mut zs = Vec::new();
    for _ in 0..10 {
        cpu.run(800).unwrap();
        talus_gpu::drive(&g, &mut dev, &mut gsim, 800, &GpuOptions::default(), &mut stats).unwrap();
        let (zc, zg) = (cpu.particles().positions()[0].z, gsim.particles().positions()[0].z);
        zs.push(zc);
        eprintln!("t = {:.4} s: z CPU {zc:.9}, GPU {zg:.9}, difference {:.2e} m", cpu.time(), (zc - zg).abs());
        // Measured: at most 1.5e-9 m. A wall phase off by one step would move it ~5e-7 m.
        assert!((zc - zg).abs() < 2e-8, "t = {:.4} s: z {zg} on the GPU, {zc} on the CPU", cpu.time());
    }
    let span = zs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - zs.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(span > 5e-4, "the sphere should ride the floor up and down ({span} m)");
}

/// Every contact law the device supports, one sub-model choice at a time on top of a base law
/// and in a few combinations: each normal law with each damping, each tangential law, each
/// rolling model, twisting, SJKR cohesion, clipping.
fn device_laws() -> Vec<(String, ContactLaw)> {
    use talus::contact::{CohesionModel, Damping, NormalModel, RollingModel, TangentialModel};
    let dampings = [Damping::None, Damping::Restitution, Damping::PerMass(2000.0)];
    let mut laws = Vec::new();
    for d in dampings {
        laws.push((format!("Hertz, {d}"), ContactLaw::hertz_mindlin().with_normal(NormalModel::Hertz { damping: d })));
        let linear =
            ContactLaw::linear(1e3, 2.0 / 7.0 * 1e3).with_normal(NormalModel::Linear { stiffness: 1e3, damping: d });
        laws.push((format!("linear, {d}"), linear));
    }
    let base = ContactLaw::hertz_mindlin();
    let linear = ContactLaw::linear(1e3, 2.0 / 7.0 * 1e3);
    let sjkr = CohesionModel::Sjkr { energy_density: 3e5 };
    let tangentials = [
        ("frictionless", TangentialModel::Frictionless),
        (
            "linear tangential, restitution damping",
            TangentialModel::Linear { stiffness: 300.0, damping: Damping::Restitution },
        ),
        (
            "linear tangential, per-mass damping",
            TangentialModel::Linear { stiffness: 300.0, damping: Damping::PerMass(500.0) },
        ),
        ("Mindlin, undamped", TangentialModel::Mindlin { damping: Damping::None }),
    ];
    for (name, t) in tangentials {
        laws.push((format!("Hertz + {name}"), base.with_tangential(t)));
    }
    for (name, r) in
        [("constant torque", RollingModel::ConstantTorque), ("EPSD", RollingModel::Epsd { damping_ratio: 0.3 })]
    {
        laws.push((format!("Hertz-Mindlin + rolling {name}"), base.with_rolling(r)));
        laws.push((format!("linear + rolling {name}"), linear.with_rolling(r)));
    }
    laws.push(("Hertz-Mindlin + twisting".into(), base.with_twisting(true)));
    laws.push(("linear + twisting".into(), linear.with_twisting(true)));
    laws.push(("Hertz-Mindlin + SJKR".into(), base.with_cohesion(sjkr)));
    for (name, normal) in adhesive_laws() {
        laws.push((format!("{name}-Mindlin"), base.with_normal(normal)));
    }
    laws.push(("Hertz-Mindlin + liquid bridges".into(), base.with_cohesion(bridge())));
    laws.push(("Hertz-Mindlin, clipped".into(), base.with_clipping(true)));
    laws.push(("linear, clipped".into(), linear.with_clipping(true)));
    laws.push((
        "everything: EPSD, twisting, SJKR, clipped".into(),
        base.with_rolling(RollingModel::Epsd { damping_ratio: 0.3 })
            .with_twisting(true)
            .with_cohesion(sjkr)
            .with_clipping(true),
    ));
    laws
}

/// The adhesive normal laws, with a work of adhesion large enough to change a bounce.
fn adhesive_laws() -> [(&'static str, talus::contact::NormalModel); 2] {
    use talus::contact::{Damping, NormalModel};
    [
        ("JKR", NormalModel::Jkr { damping: Damping::Restitution, work_of_adhesion: 0.5 }),
        ("DMT", NormalModel::Dmt { damping: Damping::Restitution, work_of_adhesion: 0.5 }),
    ]
}

/// Water bridges (γ = 0.072 N/m, θ = 20°) of 10⁻¹² m³, rupturing 0.12 mm apart.
fn bridge() -> talus::contact::CohesionModel {
    talus::contact::CohesionModel::Capillary {
        surface_tension: 0.072,
        contact_angle: 20f64.to_radians(),
        volume: 1e-12,
    }
}

/// A spinning sphere landing obliquely on a plane and two spinning spheres colliding off
/// centre, under gravity: every part of a law (normal, damping, tangential spring, rolling,
/// twisting, cohesion) acts, at a wall and between particles.
fn law_scene(law: ContactLaw) -> Simulation {
    let cfg = SimConfig::new(1e-6).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(law);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4).with_rolling_friction(0.1)).unwrap();
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
    let r = 1e-3;
    let falling = ParticleSpec::new(DVec3::new(0.0, 0.0, r + 1e-5), r, m)
        .velocity(DVec3::new(0.05, 0.0, -0.1))
        .angular_velocity(DVec3::new(0.0, 30.0, 20.0));
    sim.add_particle(falling).unwrap();
    let a = ParticleSpec::new(DVec3::new(0.01 - r - 1e-5, 0.0, 0.01), r, m)
        .velocity(DVec3::new(0.1, 0.0, 0.0))
        .angular_velocity(DVec3::new(10.0, 0.0, 25.0));
    let b = ParticleSpec::new(DVec3::new(0.01 + r + 1e-5, 0.4 * r, 0.01), r, m)
        .velocity(DVec3::new(-0.1, 0.0, 0.0))
        .angular_velocity(DVec3::new(0.0, -15.0, 0.0));
    sim.add_particle(a).unwrap();
    sim.add_particle(b).unwrap();
    sim
}

/// The WGSL copy of the contact law cannot drift from the CPU's: every law the device runs
/// gives, in the same scene, the CPU engine's velocities and spins within f32 round-off
/// (1 % of the scene's speed and spin scales; a wrong factor in any sub-model moves them more).
#[test]
fn every_contact_law_runs_on_the_gpu_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    let steps = 1500;
    let (v_scale, w_scale) = (0.1, 30.0);
    let mut worst = (0.0f64, String::new());
    for (name, law) in device_laws() {
        let mut cpu = law_scene(law);
        cpu.run(steps).unwrap();
        let mut sim = law_scene(law);
        let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
        dev.run(steps, 0).unwrap();
        let m = dev.motion().unwrap();
        let p = cpu.particles();
        // Every particle touched something: its velocity is not free flight's.
        let t = cpu.time();
        for (k, v0) in
            [DVec3::new(0.05, 0.0, -0.1), DVec3::new(0.1, 0.0, 0.0), DVec3::new(-0.1, 0.0, 0.0)].iter().enumerate()
        {
            let free = *v0 + DVec3::new(0.0, 0.0, -9.81 * t);
            assert!((p.velocities()[k] - free).length() > 0.1 * v_scale, "{name}: particle {k} touched nothing");
        }
        for (k, (_, v, w)) in m.iter().enumerate() {
            let dv = (*v - p.velocities()[k]).length() / v_scale;
            let dw = (*w - p.angular_velocities()[k]).length() / w_scale;
            let d = dv.max(dw);
            if d > worst.0 {
                worst = (d, format!("{name}, particle {k}"));
            }
            assert!(
                d < 0.01,
                "{name}, particle {k}: GPU v {v:?} w {w:?}, CPU v {:?} w {:?}",
                p.velocities()[k],
                p.angular_velocities()[k]
            );
        }
    }
    eprintln!("largest difference, relative to the scene's scales: {:.1e} ({})", worst.0, worst.1);
}

/// A box of dimers (two spheres, aspect ratio 1.5; bounding radii 0.9–1.2 mm) on a jittered
/// lattice, turned at random, falling onto the floor and settling: the GPU's clumps test.
fn dimer_box(n_side: usize, layers: usize) -> Simulation {
    use talus::clump::{shapes, ClumpSpec, ClumpTemplate};
    let (mut sim, m) = glass_box(1.4e-5, n_side);
    let dimer = ClumpTemplate::new(&shapes::rod(2, 1.0, 1.5).unwrap()).unwrap();
    let bound = dimer.bounding_radius();
    let t = sim.add_clump_template(dimer);
    let mut rng = talus::insert::rng(11);
    for (x, r, v) in lattice_sites(n_side, layers, &mut rng) {
        let q = shapes::random_orientation(&mut rng);
        sim.add_clump(ClumpSpec::new(t, x, m).scale(r / bound).orientation(q).velocity(v)).unwrap();
    }
    sim
}

/// Bed height (twice the clumps' mean centre height) and solid fraction of a bed of clumps.
fn clump_bed(sim: &Simulation, area: f64) -> (f64, f64) {
    let bodies = sim.clumps().bodies();
    let h = 2.0 * bodies.iter().map(|b| b.position.z).sum::<f64>() / bodies.len() as f64;
    let vol: f64 = bodies.iter().map(|b| b.mass / 2500.0).sum();
    (h, vol / (area * h))
}

/// 3200 dimers fall and settle on the device as on the CPU: the same bed height and solid
/// fraction within 1 % (f32 against f64: two trajectories of one chaotic flow), kinetic
/// energy within a factor of two throughout, and the GPU run bitwise the same run to run.
#[test]
fn a_settling_bed_of_dimers_matches_the_cpu_and_repeats_bitwise() {
    let Some(g) = gpu() else { return };
    let (n_side, layers) = (20, 8);
    let area = (n_side as f64 * 2.6e-3).powi(2);
    let (chunk, chunks) = (1000, 10);
    let mut cpu = dimer_box(n_side, layers);
    let mut gsim = dimer_box(n_side, layers);
    let ke = side_by_side(&g, (&mut cpu, &mut gsim), (chunk, chunks)).ke;
    let (h_c, phi_c) = clump_bed(&cpu, area);
    let (h_g, phi_g) = clump_bed(&gsim, area);
    assert_eq!(gsim.clumps().bodies().len(), cpu.clumps().bodies().len());
    // The factor-two band through the fall and the collapse of the bed (measured ratios 0.9
    // to 1.1); below a thousandth of the peak what is left is the rattling of a settled bed, a
    // different few grains' in each trajectory (ratios up to 3).
    assert_settled_alike("dimers", &ke, [(h_c, phi_c), (h_g, phi_g)], 1e-3);
    // Every clump still whole: its members where its body holds them.
    for b in gsim.clumps().bodies() {
        let t = &gsim.clumps().templates()[b.template as usize];
        for (c, &i) in t.components.iter().zip(&b.members) {
            let x = b.position + b.rotor.orientation * (b.scale * c.centre);
            let d = (x - gsim.particles().positions()[i as usize]).length();
            assert!(d < 1e-6 * b.scale, "a member {d} m from its place");
        }
    }
    // Run to run, bit for bit: the same 1500 steps of the fall twice.
    let fall = || {
        let mut sim = dimer_box(n_side, 2);
        let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
        dev.run(1500, 0).unwrap();
        dev.download().unwrap()
    };
    let (a, b) = (fall(), fall());
    assert!(!a.bodies.is_empty() && a == b, "two runs of the same clumps differ");
}

/// A sphere set at rest on a conveyor belt (a rigid plane whose surface slides at v_b) is
/// dragged until it rolls without slip with its centre at (2/7) v_b, on the device as in
/// the CPU's validation case `conveyor`: within 1 % in f32.
#[test]
fn a_sphere_on_a_conveyor_belt_rolls_at_two_sevenths_of_its_speed() {
    let Some(g) = gpu() else { return };
    let (vb, mu, r) = (0.5, 0.3, 5e-3);
    let cfg = SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(ContactLaw::hertz_mindlin());
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("soft", 1e7, 0.3, 2500.0, 0.3, mu)).unwrap();
    let belt = Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid().with_conveyor(vb * DVec3::X).unwrap();
    sim.add_wall(belt).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.999 * r), r, m)).unwrap();
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    dev.run(15_000, 0).unwrap();
    let (_, v, w) = dev.motion().unwrap()[0];
    eprintln!("on the belt: v = {v}, w = {w}");
    assert!((v.x - 2.0 / 7.0 * vb).abs() < 0.01 * 2.0 / 7.0 * vb, "rolling at {} m/s", v.x);
    assert!((v.x - r * w.y - vb).abs() < 1e-3 * vb, "still slipping: {}", v.x - r * w.y - vb);
}

const DT_HANG: f64 = 5e-6;

/// How far from the CPU's rest a sphere may stop on the device: f32 offsets in a cell of about
/// 2 mm lie 2.4·10⁻¹⁰ m apart, and a sphere creeping slower than half of that per step stays
/// put, held off its equilibrium by its dashpot; where the contact is soft (a JKR neck
/// stretched near its pull-off force) that is a few of those steps (measured 1.4·10⁻⁹ m).
const F32_REST: f64 = 4e-9;

/// A sphere hanging under a ceiling (a plane, or with `mesh` a mesh of 32 triangles with the
/// sphere under the vertex that eight of them share) and one under a fixed sphere, held by
/// adhesion against a gravity that pulls them off: (the hanging spheres' heights, their speeds).
fn hanging(law: ContactLaw, g: f64, steps: u64, on_gpu: Option<&Gpu>, mesh: bool) -> ([f64; 2], [f64; 2]) {
    let cfg = SimConfig::new(DT_HANG).gravity(DVec3::new(0.0, 0.0, -g)).contact_law(law);
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4)).unwrap();
    let r = 1e-3;
    let ceiling = if mesh {
        Wall::mesh(mesh_rect(DVec3::ZERO, (DVec3::Y, DVec3::X), [5e-3, 5e-3], 4), m)
    } else {
        Wall::plane(DVec3::ZERO, -DVec3::Z, m).unwrap()
    };
    sim.add_wall(ceiling).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, -(r - 1e-7)), r, m)).unwrap();
    let top = DVec3::new(0.01, 0.0, -r - 1e-3);
    sim.add_particle(ParticleSpec::new(top, r, m).fixed()).unwrap();
    sim.add_particle(ParticleSpec::new(top - DVec3::new(0.0, 0.0, 2.0 * r - 1e-7), r, m)).unwrap();
    match on_gpu {
        Some(g) => {
            let mut dev = GpuSim::new(g, &mut sim, &GpuOptions::default()).unwrap();
            dev.run(steps, 0).unwrap();
            let m = dev.motion().unwrap();
            ([m[0].0.z, m[2].0.z], [m[0].1.length(), m[2].1.length()])
        }
        None => {
            sim.run(steps).unwrap();
            let p = sim.particles();
            ([p.positions()[0].z, p.positions()[2].z], [p.velocities()[0].length(), p.velocities()[2].length()])
        }
    }
}

/// JKR, DMT and liquid bridges on the device as on the CPU: spheres hanging by adhesion (the
/// JKR pair stretched across a gap, at 92 % of its pull-off force, the others at 40 %), under a
/// plane and under a mesh, come to rest at the CPU's heights (within 1 % of the contact's
/// deformation and [`F32_REST`]), and
/// spheres twice as heavy as the stronger bond (the wall's) tear off, through the gap, and
/// fall as on the CPU.
#[test]
fn adhesive_contacts_hold_and_tear_off_on_the_device_as_on_the_cpu() {
    use std::f64::consts::PI;
    let Some(gpu) = gpu() else { return };
    let (r, mass) = (1e-3, 2500.0 * 4.0 / 3.0 * PI * 1e-9);
    let base = ContactLaw::hertz_mindlin();
    let tension = 0.072 * 20f64.to_radians().cos();
    // Each law, its pull-off force between the two spheres (R* = r/2) and the share of it
    // that the weight is.
    let mut cases: Vec<(String, ContactLaw, f64, f64)> = adhesive_laws()
        .into_iter()
        .map(|(name, normal)| {
            let pull = if name == "JKR" { 1.5 * PI * 0.5 * 0.5 * r } else { 2.0 * PI * 0.5 * 0.5 * r };
            (name.to_string(), base.with_normal(normal), pull, if name == "JKR" { 0.92 } else { 0.4 })
        })
        .collect();
    cases.push(("liquid bridges".into(), base.with_cohesion(bridge()), 2.0 * PI * r * tension, 0.4));
    let steps = 10_000;
    for (name, law, pull, share) in cases {
        let g = share * pull / mass;
        // The deformation of each contact: how far each sphere hangs from its touching height.
        let touching = [-r, -r - 1e-3 - 2.0 * r];
        for mesh in [false, true] {
            let (cpu, _) = hanging(law, g, steps, None, mesh);
            let (dev, speeds) = hanging(law, g, steps, Some(&gpu), mesh);
            let under = if mesh { "mesh" } else { "plane" };
            for k in 0..2 {
                let (d_cpu, d_dev) = (cpu[k] - touching[k], dev[k] - touching[k]);
                eprintln!(
                    "{name} under a {under}, sphere {k}: displaced {d_cpu:.4e} m on the CPU, {d_dev:.4e} on the GPU"
                );
                assert!(speeds[k] < 1e-3, "{name}, {under}, sphere {k}: still moving at {} m/s", speeds[k]);
                assert!(
                    (d_dev - d_cpu).abs() < 0.01 * d_cpu.abs() + F32_REST,
                    "{name}, {under}, sphere {k}: {d_dev} against {d_cpu}"
                );
            }
        }
        // Twice the wall's pull-off (twice the pair's): both tear off and fall freely.
        let heavy = 4.0 * pull / mass;
        let (cpu, _) = hanging(law, heavy, steps, None, false);
        let (dev, _) = hanging(law, heavy, steps, Some(&gpu), false);
        let free_fall = 0.5 * heavy * (steps as f64 * DT_HANG).powi(2);
        for k in 0..2 {
            let fell = touching[k] - dev[k];
            eprintln!(
                "{name}, sphere {k}, heavy: fell {fell:.4e} m on the GPU, {:.4e} on the CPU",
                touching[k] - cpu[k]
            );
            assert!(fell > 0.5 * free_fall, "{name}, sphere {k}: held on, fell only {fell} m");
            assert!((dev[k] - cpu[k]).abs() < 0.01 * fell, "{name}, sphere {k}: {} against {}", dev[k], cpu[k]);
        }
    }
}

/// Spheres turn on the device as on the CPU: three spinning freely about different axes and
/// one rolling down a frictional plane (its spin growing as it rolls), over 20 000 steps; each
/// orientation against the CPU's, in f32, and none turned with `orientation` off.
#[test]
fn spheres_turn_on_the_device_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    let make = |turn: bool| {
        let slope = 20f64.to_radians();
        let gravity = 9.81 * DVec3::new(slope.sin(), 0.0, -slope.cos());
        let mut cfg = SimConfig::new(1e-5).gravity(gravity).contact_law(ContactLaw::hertz_mindlin());
        cfg.orientation = turn;
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("soft", 1e7, 0.3, 2500.0, 0.3, 0.5)).unwrap();
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap().rigid()).unwrap();
        let r = 5e-3;
        sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.999 * r), r, m)).unwrap();
        for (k, w) in [DVec3::new(30.0, 0.0, 0.0), DVec3::new(0.0, -20.0, 10.0), DVec3::new(12.0, 17.0, -25.0)]
            .into_iter()
            .enumerate()
        {
            // High above the plane, falling freely through the run.
            let x = DVec3::new(0.05 * (k + 1) as f64, 0.0, 1.0);
            sim.add_particle(ParticleSpec::new(x, r, m).angular_velocity(w)).unwrap();
        }
        sim
    };
    let steps = 20_000;
    let mut cpu = make(true);
    cpu.run(steps).unwrap();
    for turn in [true, false] {
        let mut sim = make(turn);
        let start = sim.particles().orientations().to_vec();
        let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
        dev.run(steps, 0).unwrap();
        let state = dev.download().unwrap();
        for (i, p) in state.particles.iter().enumerate() {
            let q = cpu.particles().orientations()[i];
            let (want, what) = if turn { (q, "the CPU's") } else { (start[i], "as inserted") };
            let off = (p.q - want).length();
            eprintln!(
                "sphere {i}: turned by {:.2} rad on the CPU, {off:.1e} from {what}",
                2.0 * q.w.clamp(-1.0, 1.0).acos()
            );
            // The rolling sphere's spin comes from f32 contact forces, which agree with the
            // CPU's to some 10⁻⁴ (the oblique impact above); the free spins are exact.
            let tolerance = if i == 0 && turn { 1e-3 } else { 1e-4 };
            assert!(off < tolerance, "sphere {i}: {:?} against {what} {want:?}", p.q);
        }
    }
}

/// A sphere at rest on a plate, saved, and started on the device without the plate: the
/// device's first half kick uses the forces the state brought, as the CPU's does
/// (crates/talus/tests/state_insert.rs), so that after N steps it falls at (N − ½) g Δt.
#[test]
fn a_saved_state_continues_on_the_device_with_the_forces_it_brought() {
    let Some(g) = gpu() else { return };
    let (dt, gz) = (1e-5, 9.81);
    let empty = || {
        let mut cfg = SimConfig::new(dt).gravity(DVec3::new(0.0, 0.0, -gz));
        cfg.domain = Some(talus::Region { min: DVec3::splat(-0.1), max: DVec3::splat(0.1) });
        let mut sim = Simulation::new(cfg).unwrap();
        let m = sim.add_material(Material::new("grain", 5e6, 0.3, 2500.0, 0.1, 0.5)).unwrap();
        (sim, m)
    };
    let (mut plate, m) = empty();
    plate.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m).unwrap()).unwrap();
    plate.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 1e-3), 1e-3, m)).unwrap();
    plate.run(40_000).unwrap();
    let (mut free, _) = empty();
    free.add_state(plate.state(), &talus::StateInsert::default()).unwrap();
    let n = 10;
    let mut dev = GpuSim::new(&g, &mut free, &GpuOptions::default()).unwrap();
    dev.run(n, 0).unwrap();
    let v = dev.motion().unwrap()[0].1.z;
    let expected = -(n as f64 - 0.5) * gz * dt;
    assert!((v - expected).abs() < 1e-3 * expected.abs(), "v = {v}, expected {expected} m/s");
}

/// A box sheared by Lees–Edwards images is refused before anything runs, naming the shear.
#[test]
fn lees_edwards_shear_is_refused_naming_it() {
    let Some(g) = gpu() else { return };
    let mut cfg = SimConfig::new(1e-5);
    cfg.domain = Some(talus::Region { min: DVec3::ZERO, max: DVec3::splat(0.01) });
    cfg.periodic = [true, true, true];
    cfg.shear = Some(talus::boundary::Shear { flow: 0, gradient: 2, rate: 10.0 });
    let mut sim = Simulation::new(cfg).unwrap();
    let m = sim.add_material(Material::new("grain", 5e6, 0.3, 2500.0, 0.1, 0.5)).unwrap();
    sim.add_particle(ParticleSpec::new(DVec3::splat(0.005), 1e-3, m)).unwrap();
    let e = GpuSim::new(&g, &mut sim, &GpuOptions::default()).err().expect("refused");
    assert!(matches!(&e, GpuError::Unsupported(s) if s.contains("Lees-Edwards shear")), "{e}");
}

/// A box of 108 spheres falling under a servo lid that comes down at up to 5 cm/s to hold
/// 0.1 N (about nine times the bed's weight), 0.3 s: on the device (the lid steered at every
/// step by the loads summed there) the lid comes down onto the bed, in 0.1 s, and holds the
/// load from 0.2 s on, as on the CPU (measured: offsets 6.1665 and 6.1579 mm, 0.14 % apart,
/// loads 0.10000 and 0.09999 N); a row observed on the device gives the lid's offset that
/// the state then brings back.
#[test]
fn a_servo_lid_holds_its_load_on_the_device_as_on_the_cpu() {
    let Some(g) = gpu() else { return };
    let (target, steps, chunk) = (0.1, 15000, 500);
    let make = || {
        let (mut sim, m) = glass_box(2e-5, 6);
        for (x, r, v) in lattice_sites(6, 3, &mut talus::insert::rng(7)) {
            sim.add_particle(ParticleSpec::new(x, r, m).velocity(v)).unwrap();
        }
        let servo = talus::wall::Servo::new(target, 0.05).unwrap();
        let lid = Wall::plane(DVec3::new(0.0, 0.0, 0.011), -DVec3::Z, m).unwrap().with_servo(servo).unwrap();
        sim.add_wall(lid).unwrap();
        sim
    };
    let lid = |sim: &Simulation| sim.walls()[5].servo.clone().unwrap();
    let mut cpu = make();
    let mut gsim = make();
    let mut run = talus_gpu::DeviceRun::new(GpuOptions::default());
    let mut seen = None;
    cpu.run(steps).unwrap();
    for _ in 0..steps / chunk {
        seen = run.advance_observed(&g, &mut gsim, chunk).unwrap();
    }
    let observed = seen.expect("no host event: every stretch observed").servo_offsets[0];
    run.catch_up(&g, &mut gsim).unwrap();
    let (c, d) = (lid(&cpu), lid(&gsim));
    let (oc, od) = (c.offset_at(cpu.time()), d.offset_at(gsim.time()));
    eprintln!("lid offset: CPU {oc:.6e} m, device {od:.6e} m (observed {observed:.6e}); load CPU {:.5} N, device {:.5} N; flips {} {}", c.load, d.load, c.flips, d.flips);
    assert!((observed - od).abs() < 1e-9, "the observed offset {observed} against the state's {od}");
    // The lid travels some 6 mm; where it stops is the bed's height under the load, a bulk
    // figure of two trajectories of one chaotic fall.
    assert!(oc > 5e-3 && (od - oc).abs() < 0.01 * oc, "lid offset: CPU {oc}, device {od}");
    for load in [c.load, d.load] {
        assert!((load / target - 1.0).abs() < 0.01, "the lid holds {load} N of {target}");
    }
}

/// Each pair is evaluated from both of its sides; the two forces must be exact negatives (the
/// third law, and the two copies of the history, rest on it). Two spinning spheres of unequal
/// radii pressed together off centre, no gravity, no wall, under the law with every sub-model
/// (EPSD rolling, twisting, SJKR cohesion): at every step the one's force is bit for bit the
/// other's negated.
#[test]
fn the_two_sides_of_a_pair_are_exact_negatives() {
    use talus::contact::{CohesionModel, RollingModel};
    let Some(g) = gpu() else { return };
    let law = ContactLaw::hertz_mindlin()
        .with_rolling(RollingModel::Epsd { damping_ratio: 0.3 })
        .with_twisting(true)
        .with_cohesion(CohesionModel::Sjkr { energy_density: 3e5 });
    let mut sim = Simulation::new(SimConfig::new(1e-6).contact_law(law)).unwrap();
    let m = sim.add_material(Material::new("bead", 1e7, 0.3, 2500.0, 0.5, 0.4).with_rolling_friction(0.1)).unwrap();
    let (ra, rb) = (1e-3, 0.7e-3);
    let a = ParticleSpec::new(DVec3::new(0.0, 0.0, 0.0), ra, m)
        .velocity(DVec3::new(0.05, 0.01, 0.0))
        .angular_velocity(DVec3::new(10.0, -5.0, 25.0));
    let b = ParticleSpec::new(DVec3::new(ra + rb - 2e-5, 0.3 * rb, 0.1 * rb), rb, m)
        .velocity(DVec3::new(-0.05, 0.0, 0.02))
        .angular_velocity(DVec3::new(0.0, -15.0, 7.0));
    sim.add_particle(a).unwrap();
    sim.add_particle(b).unwrap();
    let mut dev = GpuSim::new(&g, &mut sim, &GpuOptions::default()).unwrap();
    let mut touching = 0;
    for step in 0..40 {
        dev.run(25, step * 25).unwrap();
        let f = dev.forces().unwrap();
        if f[0] != DVec3::ZERO {
            touching += 1;
        }
        assert_eq!(f[0].to_array().map(f64::to_bits), (-f[1]).to_array().map(f64::to_bits), "step {}", (step + 1) * 25);
    }
    assert!(touching > 10, "the spheres should stay in contact a while ({touching} of 40 samples)");
}
