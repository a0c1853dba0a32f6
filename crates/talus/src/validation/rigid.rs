//! Rigid clumps: the rotation integrator of [`crate::clump::rotation`] on a torque-free
//! body, and clumps in the step hitting a plane.
//!
//! Without torque the angular momentum in space and the kinetic energy are constants of
//! the motion (Landau & Lifshitz, Mechanics, §36). Spun about its intermediate principal
//! axis with a small spin about the largest one, the body turns over periodically (the
//! intermediate-axis or Dzhanibekov effect); the time between two reversals is
//! 2K(k)/√((I₃ − I₂)(M² − 2EI₁)/(I₁I₂I₃)) (§37), K the complete elliptic integral.

use glam::{DQuat, DVec3};

use super::{single_material, Check, Tolerance};
use crate::clump::rotation::intermediate_axis_flip_time;
use crate::clump::{ClumpSpec, ClumpTemplate, Component, Rotor};
use crate::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::{Result, TalusError};
use crate::material::Material;
use crate::sim::ParticleSpec;

/// Glass (kg/m³).
const DENSITY: f64 = 2500.0;
/// The spin (rad/s) and the time step (s): 10⁻⁴ rad per step, a DEM step's order.
const SPIN: f64 = 100.0;
const DT: f64 = 1e-6;

/// The principal moments (kg m²) of a bent trimer of millimetre spheres.
fn trimer_inertia() -> Result<DVec3> {
    let mm = 1e-3;
    let spheres = [
        Component::new(DVec3::ZERO, 0.5 * mm),
        Component::new(DVec3::new(0.7 * mm, 0.0, 0.0), 0.5 * mm),
        Component::new(DVec3::new(0.7 * mm, 0.6 * mm, 0.1 * mm), 0.4 * mm),
    ];
    let t = ClumpTemplate::new(&spheres).map_err(TalusError::Setup)?;
    Ok(DENSITY * t.principal)
}

/// Torque-free rotation: the angular momentum and the energy over 10⁵ steps of a generic
/// spin, and the intermediate axis's flip time against Landau & Lifshitz.
pub fn torque_free_rotor() -> Result<Vec<Check>> {
    let inertia = trimer_inertia()?;
    let mut checks = conservation(inertia);
    checks.push(flip_time(inertia));
    Ok(checks)
}

/// 10⁵ steps of a spin about no principal axis: the largest relative change of M (in
/// space) and of E.
fn conservation(inertia: DVec3) -> Vec<Check> {
    let q0 = DQuat::from_euler(glam::EulerRot::ZYX, 0.3, -0.5, 1.1);
    let mut r = Rotor::new(q0, inertia, SPIN * DVec3::new(0.6, -0.3, 0.74));
    let (m0, e0) = (r.space_momentum(), r.energy());
    let (mut dm, mut de) = (0.0f64, 0.0f64);
    for _ in 0..100_000 {
        r.drift(DT);
        dm = dm.max((r.space_momentum() - m0).length() / m0.length());
        de = de.max((r.energy() - e0).abs() / e0);
    }
    let case = "torque-free rotor / generic spin, 1e5 steps";
    vec![
        Check::new(case, "max |dM|/|M| (space)", 0.0, dm, Tolerance::Absolute(1e-10)),
        Check::new(case, "max |dE|/E", 0.0, de, Tolerance::Absolute(1e-8)),
    ]
}

/// A spin about the intermediate axis with 2 % of it about the largest: the mean time
/// between the reversals of the intermediate component of ω (each found by linear
/// interpolation between steps) over the first six.
fn flip_time(inertia: DVec3) -> Check {
    let mut r = Rotor::new(DQuat::IDENTITY, inertia, SPIN * DVec3::new(0.0, 1.0, 0.02));
    let (m2, e) = (r.space_momentum().length_squared(), r.energy());
    let expected = intermediate_axis_flip_time(inertia, m2, e);
    let body_spin = |r: &Rotor| r.momentum.y / r.inertia.y;
    let mut crossings = Vec::new();
    let (mut t, mut prev) = (0.0, body_spin(&r));
    while crossings.len() < 7 && t < 20.0 * expected {
        r.drift(DT);
        t += DT;
        let now = body_spin(&r);
        if prev.signum() != now.signum() {
            crossings.push(t - DT * now / (now - prev));
        }
        prev = now;
    }
    let measured = match crossings.len() {
        n if n >= 2 => (crossings[n - 1] - crossings[0]) / (n - 1) as f64,
        _ => f64::NAN,
    };
    Check::new(
        "torque-free rotor / intermediate-axis flip",
        "time between flips (s)",
        expected,
        measured,
        Tolerance::Relative(0.01),
    )
}

/// Impacts of clumps on a rigid plane: a one-sphere clump against the sphere itself (Chung &
/// Ooi test 4 at 45°: the same trajectory to round-off), and an elastic frictionless
/// dumbbell against the rigid-body impulse solution.
pub fn clump_impacts() -> Result<Vec<Check>> {
    let mut checks = vec![one_sphere_clump()?];
    checks.extend(dumbbell_bounce()?);
    Ok(checks)
}

/// Chung & Ooi test 4's Al oxide sphere (R = 2.5 mm, 3.9 m/s at 45°, μ = 0.092, e = 0.98)
/// as a sphere and as a one-sphere clump, sampled every 100 steps through the impact: the
/// largest difference of position (in R), velocity (in v) and spin (in v/R).
fn one_sphere_clump() -> Result<Check> {
    let (r, v) = (2.5e-3, 3.9);
    let v0 = DVec3::new(v * 0.5f64.sqrt(), 0.0, -v * 0.5f64.sqrt());
    let run = |clump: bool| -> Result<Vec<[DVec3; 3]>> {
        let mat = Material::new("Al oxide", 3.8e11, 0.23, 4000.0, 0.98, 0.092);
        let (mut sim, m) = single_material(2e-8, ContactLaw::hertz_mindlin(), mat, true)?;
        let x0 = DVec3::new(0.0, 0.0, r * 1.001);
        if clump {
            let t = ClumpTemplate::new(&[Component::new(DVec3::ZERO, r)]).map_err(TalusError::Setup)?;
            let t = sim.add_clump_template(t);
            sim.add_clump(ClumpSpec::new(t, x0, m).velocity(v0))?;
        } else {
            sim.add_particle(ParticleSpec::new(x0, r, m).velocity(v0))?;
        }
        let mut track = Vec::new();
        for _ in 0..40 {
            sim.run(100)?;
            let p = sim.particles();
            track.push([p.positions()[0] / r, p.velocities()[0] / v, p.angular_velocities()[0] * (r / v)]);
        }
        Ok(track)
    };
    let (sphere, clump) = (run(false)?, run(true)?);
    let rebounded = sphere.last().is_some_and(|s| s[1].z > 0.1);
    let worst =
        sphere.iter().zip(&clump).flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).length())).fold(0.0, f64::max);
    let measured = if rebounded { worst } else { f64::NAN };
    let case = "clump impact / one-sphere clump against the sphere";
    Ok(Check::new(case, "largest difference (R, v, v/R)", 0.0, measured, Tolerance::Absolute(1e-12)))
}

/// A frictionless elastic dumbbell (spheres of 1 mm, centres 3 mm apart), its axis 30° from
/// the horizontal, falling at 1 m/s without spin onto a stiff linear plane: one sphere hits.
/// The rigid-body impulse solution (Goldsmith, Impact, 1960, ch. 2, with e = 1): r from the
/// centre of mass to the contact point, n the normal, J = 2vₙ/(1/M + (r×n)·I⁻¹(r×n)),
/// V' = V + J n/M, ω' = I⁻¹(r × J n). Elastic, because the dashpot of a member is calibrated
/// on its body's mass, not on the effective mass of an off-centre impact.
fn dumbbell_bounce() -> Result<Vec<Check>> {
    let (r, half, v, tilt) = (1e-3, 1.5e-3, 1.0, 30f64.to_radians());
    let law = ContactLaw {
        normal: NormalModel::Linear { stiffness: 1e6, damping: Damping::Restitution },
        tangential: TangentialModel::Frictionless,
        ..ContactLaw::hertz_mindlin()
    };
    let (mut sim, m) = single_material(1e-8, law, Material::new("steel", 2e11, 0.3, 7800.0, 1.0, 0.0), true)?;
    let spheres = [Component::new(-half * DVec3::X, r), Component::new(half * DVec3::X, r)];
    let template = ClumpTemplate::new(&spheres).map_err(TalusError::Setup)?;
    // Its axis (principal x) turned −30° about y from the horizontal.
    let q = DQuat::from_rotation_y(-tilt) * DQuat::from_rotation_arc(template.to_given * DVec3::X, DVec3::X);
    let x0 = DVec3::new(0.0, 0.0, (half * tilt.sin() + r) * 1.0001);
    let t = sim.add_clump_template(template.clone());
    sim.add_clump(ClumpSpec::new(t, x0, m).orientation(q).velocity(-v * DVec3::Z))?;
    let body = sim.clumps().bodies()[0].clone();
    let low = template.components.iter().map(|c| q * c.centre).min_by(|a, b| a.z.total_cmp(&b.z));
    let (n, arm) = (DVec3::Z, low.unwrap_or_default() - r * DVec3::Z);
    let inv_i = |a: DVec3| q * ((q.inverse() * a) / body.rotor.inertia);
    let rxn = arm.cross(n);
    let j = 2.0 * v / (1.0 / body.mass + rxn.dot(inv_i(rxn)));
    let (v_exp, w_exp) = (-v * n + j * n / body.mass, inv_i(arm.cross(j * n)));
    // The contact lasts about π√(M/k) = 43 µs: run 200 µs.
    sim.run(20_000)?;
    let b = &sim.clumps().bodies()[0];
    let case = "clump impact / elastic dumbbell on a plane";
    Ok(vec![
        Check::new(case, "rebound speed of the centre (m/s)", v_exp.z, b.velocity.z, Tolerance::Relative(0.01)),
        Check::new(case, "rebound spin about y (rad/s)", w_exp.y, b.rotor.omega().y, Tolerance::Relative(0.01)),
    ])
}
