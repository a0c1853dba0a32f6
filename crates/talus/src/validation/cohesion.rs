//! Cohesion cases: pull-off forces measured by hanging a sphere under a fixed one and raising
//! gravity slowly until it falls (load control), JKR hysteresis in collisions, the SJKR
//! equilibrium, and a liquid bridge stretched to rupture.

use std::f64::consts::PI;

use glam::DVec3;

use super::{sphere_mass, Check, Tolerance};
use crate::contact::{adhesion as formulas, cohesion};
use crate::contact::{CohesionModel, ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::Result;
use crate::material::Material;
use crate::sim::{ParticleSpec, SimConfig, Simulation};
use crate::wall::Wall;

const R: f64 = 1e-3;

fn sticky() -> Material {
    Material::new("sticky", 1e7, 0.3, 2500.0, 0.3, 0.3)
}

fn e_star_pair(m: &Material) -> f64 {
    m.youngs_modulus / (2.0 * (1.0 - m.poisson * m.poisson))
}

/// A sphere hanging under a fixed one at `overlap`; gravity grows linearly from 0 to
/// `g_max` over `ramp` seconds. Returns the gravity at which the bond broke.
fn detach_gravity(law: ContactLaw, overlap: f64, g_max: f64, ramp: f64) -> Result<f64> {
    let mut sim = Simulation::new(SimConfig::new(5e-6).contact_law(law))?;
    let m = sim.add_material(sticky())?;
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, R, m).fixed())?;
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, -(2.0 * R - overlap)), R, m))?;
    sim.setup()?;
    while sim.time() < ramp {
        let g = g_max * sim.time() / ramp;
        sim.set_gravity(DVec3::new(0.0, 0.0, -g))?;
        sim.step()?;
        if sim.contact_count() == 0 {
            return Ok(g);
        }
    }
    Ok(f64::NAN)
}

/// Restitution of a head-on collision of two spheres at relative speed `v` (0 when they stay
/// together); no dashpot, so any loss is the adhesion hysteresis.
fn collision_restitution(normal: NormalModel, v: f64) -> Result<(f64, bool)> {
    let mut mat = sticky();
    mat.restitution = 1.0;
    let law = ContactLaw::hertz_mindlin().with_tangential(TangentialModel::Frictionless).with_normal(normal);
    let mut sim = Simulation::new(SimConfig::new(5e-7).contact_law(law))?;
    let m = sim.add_material(mat)?;
    let gap = 1e-6;
    sim.add_particle(ParticleSpec::new(DVec3::new(-R - gap, 0.0, 0.0), R, m).velocity(DVec3::X * 0.5 * v))?;
    sim.add_particle(ParticleSpec::new(DVec3::new(R + gap, 0.0, 0.0), R, m).velocity(-DVec3::X * 0.5 * v))?;
    let mut touched = false;
    let t_max = 200.0 * gap / v + 0.02;
    while sim.time() < t_max {
        sim.step()?;
        touched |= sim.contact_count() > 0;
        if touched && sim.contact_count() == 0 {
            let p = sim.particles();
            return Ok(((p.velocities()[1].x - p.velocities()[0].x) / v, false));
        }
    }
    Ok((0.0, touched && sim.contact_count() > 0))
}

pub(super) fn adhesion() -> Result<Vec<Check>> {
    let mat = sticky();
    let e_star = e_star_pair(&mat);
    let r_eff = 0.5 * R;
    let w = 0.05;
    let mass = sphere_mass(mat.density, R);
    let mut checks = Vec::new();

    // JKR: start at the zero-load overlap, ramp the weight through the pull-off force.
    let a0 = (9.0 * PI * w * r_eff * r_eff / (2.0 * e_star)).cbrt();
    let d0 = a0 * a0 / r_eff - (2.0 * PI * w * a0 / e_star).sqrt();
    let jkr_normal = NormalModel::Jkr { damping: Damping::Restitution, work_of_adhesion: w };
    let jkr = ContactLaw::hertz_mindlin().with_normal(jkr_normal);
    let f_jkr = formulas::jkr_pull_off_force(r_eff, w);
    let g = detach_gravity(jkr, d0, 1.2 * f_jkr / mass, 2.0)?;
    checks.push(Check::new("adhesion / JKR", "pull-off force (N)", f_jkr, mass * g, Tolerance::Relative(0.01)));

    // DMT: start where Hertz balances the adhesion.
    let f_dmt = formulas::dmt_adhesion(r_eff, w);
    let d_dmt = (f_dmt / (4.0 / 3.0 * e_star * r_eff.sqrt())).powf(2.0 / 3.0);
    let dmt = ContactLaw::hertz_mindlin()
        .with_normal(NormalModel::Dmt { damping: Damping::Restitution, work_of_adhesion: w });
    let g = detach_gravity(dmt, d_dmt, 1.2 * f_dmt / mass, 2.0)?;
    checks.push(Check::new("adhesion / DMT", "pull-off force (N)", f_dmt, mass * g, Tolerance::Relative(0.01)));

    // JKR hysteresis: slow collisions stick, fast ones rebound with e < 1, while the same
    // elastic spheres without adhesion rebound with e = 1.
    let (_, stuck) = collision_restitution(jkr_normal, 0.002)?;
    checks.push(Check::new(
        "adhesion / JKR hysteresis",
        "slow impact (2 mm/s) sticks (1 = yes)",
        1.0,
        stuck as u8 as f64,
        Tolerance::Absolute(0.0),
    ));
    let (e_fast, _) = collision_restitution(jkr_normal, 0.05)?;
    let (e_plain, _) = collision_restitution(NormalModel::Hertz { damping: Damping::Restitution }, 0.05)?;
    checks.push(Check::new(
        "adhesion / JKR hysteresis",
        "restitution at 5 cm/s, no adhesion",
        1.0,
        e_plain,
        Tolerance::Absolute(1e-4),
    ));
    checks.push(Check::new(
        "adhesion / JKR hysteresis",
        "energy lost at 5 cm/s: 1 - e^2 >= 1e-3",
        1e-3,
        1.0 - e_fast * e_fast,
        Tolerance::AtLeast,
    ));
    checks.push(Check::new(
        "adhesion / JKR hysteresis",
        "rebounds at 5 cm/s: e >= 0.5",
        0.5,
        e_fast,
        Tolerance::AtLeast,
    ));

    // SJKR: a sphere resting on a floor settles where Hertz − k·A balances its weight.
    let k = 2e5;
    let sjkr = ContactLaw::hertz_mindlin().with_cohesion(CohesionModel::Sjkr { energy_density: k });
    let r = 5e-3;
    let mut sim = Simulation::new(SimConfig::new(1e-5).gravity(DVec3::new(0.0, 0.0, -9.81)).contact_law(sjkr))?;
    let m = sim.add_material(mat.clone())?;
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m)?.rigid())?;
    let e_wall = mat.youngs_modulus / (1.0 - mat.poisson * mat.poisson);
    let weight = sphere_mass(mat.density, r) * 9.81;
    let net = |d: f64| {
        4.0 / 3.0 * e_wall * r.sqrt() * d.powf(1.5) - k * cohesion::intersection_area(r, f64::INFINITY, d) - weight
    };
    // The stable root lies above the Hertz-only overlap; bisect between it and 10× it.
    let d_hertz = (weight / (4.0 / 3.0 * e_wall * r.sqrt())).powf(2.0 / 3.0);
    let (mut lo, mut hi) = (d_hertz, 1e3 * d_hertz);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if net(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let d_expected = 0.5 * (lo + hi);
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r - d_hertz), r, m))?;
    sim.run(100_000)?;
    let d_measured = r - sim.particles().positions()[0].z;
    checks.push(Check::new(
        "adhesion / SJKR",
        "static overlap on a floor (m)",
        d_expected,
        d_measured,
        Tolerance::Relative(1e-3),
    ));
    Ok(checks)
}

pub(super) fn liquid_bridge() -> Result<Vec<Check>> {
    let (gamma, theta, volume) = (0.072, 0.2, 1e-11);
    let law = ContactLaw::hertz_mindlin().with_cohesion(CohesionModel::Capillary {
        surface_tension: gamma,
        contact_angle: theta,
        volume,
    });
    let mut sim = Simulation::new(SimConfig::new(1e-6).contact_law(law))?;
    let m = sim.add_material(sticky())?;
    let v = 0.3;
    sim.add_particle(ParticleSpec::new(DVec3::ZERO, R, m).fixed())?;
    // Touching by more than one step's travel, so that the bridge forms in the first step.
    sim.add_particle(ParticleSpec::new(DVec3::new(2.0 * R - 1e-6, 0.0, 0.0), R, m).velocity(DVec3::X * v))?;
    let s_c = cohesion::capillary_rupture_distance(theta, volume);
    let gap = |s: &Simulation| s.particles().positions()[1].x - 2.0 * R;
    let mut force_check = None;
    let mut last_bonded_gap = f64::NAN;
    let mut rupture_gap = f64::NAN;
    while sim.time() < 0.01 {
        sim.step()?;
        let s = gap(&sim);
        let f = sim.particles().forces()[1].x;
        if sim.contact_count() > 0 {
            last_bonded_gap = s;
            if force_check.is_none() && s > 0.5 * s_c {
                force_check = Some((cohesion::capillary_force(s, 0.5 * R, gamma, theta, volume), -f));
            }
        } else if s > 0.0 {
            rupture_gap = 0.5 * (last_bonded_gap + s);
            break;
        }
    }
    let (f_exp, f_meas) = force_check.unwrap_or((f64::NAN, f64::NAN));
    Ok(vec![
        Check::new("liquid bridge", "force at half the rupture gap (N)", f_exp, f_meas, Tolerance::Relative(1e-9)),
        Check::new("liquid bridge", "rupture gap (m)", s_c, rupture_gap, Tolerance::Relative(0.01)),
    ])
}
