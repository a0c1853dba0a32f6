//! Rolling resistance: a sphere rolling on a plane, and a sphere resting on an incline.
//!
//! With a torque μ_r R Fₙ opposing the rolling and no slip, (I + mR²) ω̇ = −μ_r R m g, so the
//! sphere decelerates at (5/7) μ_r g: it stops after 7v₀²/(10 μ_r g) in 7v₀/(5 μ_r g)
//! (VALIDATION.md §3; Ai et al., Powder Technol. 206 (2011) 269). On an incline it stays at
//! rest while tan θ ≤ μ_r.

use glam::DVec3;

use super::{resting_sphere_with, Check, Tolerance};
use crate::contact::{ContactLaw, RollingModel};
use crate::error::Result;
use crate::material::Material;
use crate::sim::Simulation;

const MU_R: f64 = 0.1;
const G: f64 = 9.81;
const DT: f64 = 1e-5;

fn law(model: RollingModel) -> ContactLaw {
    ContactLaw::hertz_mindlin().with_rolling(model)
}

fn material() -> Material {
    Material::new("soft", 1e7, 0.3, 2500.0, 0.3, 0.5).with_rolling_friction(MU_R)
}

/// Lever arm of the resting sphere, the distance from its centre to the contact point.
fn lever(sim: &Simulation) -> f64 {
    let p = sim.particles();
    let r = p.radii()[0];
    r - 0.5 * (r - p.positions()[0].z)
}

/// Rolls a sphere at v₀ until it stops; returns (stop time, stop distance, largest speed and
/// displacement between 0.3 s and 0.5 s after stopping).
fn roll_to_rest(model: RollingModel, v0: f64) -> Result<(f64, f64, f64, f64)> {
    let mut sim = resting_sphere_with(law(model), material(), DVec3::new(0.0, 0.0, -G), DT)?;
    let a = lever(&sim);
    sim.set_velocity(0, DVec3::new(v0, 0.0, 0.0));
    sim.set_angular_velocity(0, DVec3::new(0.0, v0 / a, 0.0));
    let t_limit = 3.0 * 7.0 * v0 / (5.0 * MU_R * G);
    let (mut t_stop, mut x_stop) = (f64::NAN, f64::NAN);
    while sim.time() < t_limit {
        sim.step()?;
        let vx = sim.particles().velocities()[0].x;
        if vx <= 1e-4 * v0 {
            t_stop = sim.time();
            x_stop = sim.particles().positions()[0].x;
            break;
        }
    }
    // The contact springs unload after the stop (a decaying micro-rocking); then the sphere
    // must stay put: no speed and no drift in the window 0.3–0.5 s after the stop.
    let (mut v_after, mut dx_after) = (0.0_f64, 0.0_f64);
    let t_settled = sim.time() + 0.3;
    while sim.time() < t_settled && t_stop.is_finite() {
        sim.step()?;
    }
    let x_settled = sim.particles().positions()[0].x;
    let t_end = sim.time() + 0.2;
    while sim.time() < t_end && t_stop.is_finite() {
        sim.step()?;
        v_after = v_after.max(sim.particles().velocities()[0].length());
        dx_after = dx_after.max((sim.particles().positions()[0].x - x_settled).abs());
    }
    Ok((t_stop, x_stop, v_after, dx_after))
}

/// Displacement along the slope of a sphere released at rest on an incline at `deg` degrees:
/// (from 0 to `t1`, from `t1` to `t2`).
fn incline_drift(model: RollingModel, deg: f64, t1: f64, t2: f64) -> Result<(f64, f64)> {
    let th = deg.to_radians();
    let mut sim = resting_sphere_with(law(model), material(), DVec3::new(G * th.sin(), 0.0, -G * th.cos()), DT)?;
    let x0 = sim.particles().positions()[0].x;
    while sim.time() < t1 {
        sim.step()?;
    }
    let x1 = sim.particles().positions()[0].x;
    while sim.time() < t2 {
        sim.step()?;
    }
    Ok((x1 - x0, sim.particles().positions()[0].x - x1))
}

pub(super) fn rolling_resistance() -> Result<Vec<Check>> {
    let v0 = 0.3;
    let (t_exp, x_exp) = (7.0 * v0 / (5.0 * MU_R * G), 7.0 * v0 * v0 / (10.0 * MU_R * G));
    let mut checks = Vec::new();
    let th = 0.08_f64.atan();
    // The constant torque only acts once the grain turns, so on a slope it holds the grain to
    // within a creep: each step gravity adds (5/7) g sin θ Δt of speed that the next step
    // removes, a mean creep of about that speed (6 µm/s here, vanishing with Δt). EPSD's
    // spring holds it exactly.
    let creep = 2.0 * 5.0 / 7.0 * G * th.sin() * DT * 0.1;
    // (model, tolerance on stopping, slope drift bound, after-stop speed and drift bounds):
    // the constant torque leaves a micro-rocking of the contact springs (~1e-6 m/s); EPSD's
    // spring and dashpot damp it out.
    for (name, model, tol, hold, still) in [
        ("constant torque", RollingModel::ConstantTorque, 0.01, creep, (1e-5, 1e-6)),
        // EPSD builds its spring up first, then rolls like the constant torque.
        ("EPSD", RollingModel::Epsd { damping_ratio: 0.3 }, 0.02, 1e-7, (1e-8, 1e-9)),
    ] {
        let (t, x, v_after, dx_after) = roll_to_rest(model, v0)?;
        let case = format!("rolling resistance / {name}");
        checks.push(Check::new(&case, "stopping time (s)", t_exp, t, Tolerance::Relative(tol)));
        checks.push(Check::new(&case, "stopping distance (m)", x_exp, x, Tolerance::Relative(tol)));
        checks.push(Check::new(
            &case,
            "largest speed 0.3-0.5 s after the stop (m/s)",
            0.0,
            v_after,
            Tolerance::Absolute(still.0),
        ));
        checks.push(Check::new(
            &case,
            "drift 0.3-0.5 s after the stop (m)",
            0.0,
            dx_after,
            Tolerance::Absolute(still.1),
        ));
        // tan θ = 0.08 < μ_r: at rest after the contact springs take the load (EPSD's rolling
        // spring deflects by about M/k_r). A free sphere rolls 11 mm in 0.2 s.
        let (_, drift) = incline_drift(model, th.to_degrees(), 0.1, 0.2)?;
        checks.push(Check::new(
            &case,
            "drift on a slope tan = 0.08, 0.1-0.2 s (m)",
            0.0,
            drift,
            Tolerance::Absolute(hold),
        ));
    }
    // Without rolling resistance the same slope rolls at 5/7 g sin θ.
    let (free, _) = incline_drift(RollingModel::None, th.to_degrees(), 0.1, 0.1)?;
    checks.push(Check::new(
        "rolling resistance / none",
        "distance rolled on the slope in 0.1 s (m)",
        0.5 * 5.0 / 7.0 * G * th.sin() * 0.01,
        free,
        Tolerance::Relative(0.02),
    ));
    Ok(checks)
}
