//! The GPU backend against the f64 CPU engine (and against theory), on whatever adapter the
//! machine has: in CI Debian's lavapipe, a CPU Vulkan device. Without an adapter every test
//! prints why and passes without checking anything GPU-side (the rest of the suite does not
//! depend on them); `TALUS_REQUIRE_GPU=1` turns that into a failure.

use glam::DVec3;
use talus::validation::hertz_impact_theory;
use talus::{ContactLaw, Material, ParticleSpec, SimConfig, Simulation, Wall};
use talus_gpu::{Gpu, GpuOptions, GpuSim};

fn gpu() -> Option<Gpu> {
    match Gpu::new() {
        Ok(g) => Some(g),
        Err(e) => {
            if std::env::var("TALUS_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("TALUS_REQUIRE_GPU=1 but {e}");
            }
            eprintln!("GPU test skipped: {e}");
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
        eprintln!("{name}: t_c {:.2} us (paper {tc}), d_max {:.2} um ({dmax}), F_max {:.3} kN ({fmax})", t * 1e6, d * 1e6, f * 1e-3);
        assert!(rel(t * 1e6, tc) < 0.01, "{name}: t_c {} us vs {tc}", t * 1e6);
        assert!(rel(d * 1e6, dmax) < 0.005, "{name}: d_max {} um vs {dmax}", d * 1e6);
        assert!(rel(f * 1e-3, fmax) < 0.005, "{name}: F_max {} kN vs {fmax}", f * 1e-3);
        let m_eff = if wall { 1.0 } else { 0.5 } * rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        let e_star = if wall { e / (1.0 - nu * nu) } else { 0.5 * e / (1.0 - nu * nu) };
        let (tt, _, _) = hertz_impact_theory(m_eff, if wall { r } else { 0.5 * r }, e_star, v);
        assert!(rel(t, tt) < 0.01, "{name}: t_c {t} vs Hertz {tt}");
    }
}
