//! The critical time step of an explicit DEM integration.
//!
//! * Hertz contacts: the Rayleigh time T_R = π R √(ρ/G) / (0.1631 ν + 0.8766), the time a
//!   Rayleigh surface wave takes to cross the grain, with the usual fit of the Rayleigh wave
//!   speed (Li, Xu & Thornton, Powder Technol. 160 (2005) 219), for the smallest grain of each
//!   material.
//! * Linear springs: π √(m/k), the half period of the smallest grain of the material on the
//!   stiffest spring of its laws (O'Sullivan & Bray, Eng. Comput. 21 (2004) 278).
//!
//! A run is refused when Δt exceeds [`SAFETY_FRACTION`] of the smallest of these, unless the
//! caller sets `allow_unstable_dt`. The fraction 0.2 is the usual advice for the Rayleigh time
//! (LIGGGHTS `check/timestep/gran` warns above it); for a linear spring it leaves Δt well
//! inside velocity Verlet's stability limit 2√(m*/k) ≈ 0.45 π√(m/k).

use crate::material::{Material, PairTable};

/// Largest admissible fraction of the critical step.
pub const SAFETY_FRACTION: f64 = 0.2;

/// The critical step and what sets it.
#[derive(Debug, Clone, PartialEq)]
pub struct CriticalStep {
    /// Critical step (s).
    pub dt: f64,
    /// Human-readable cause: the particle radius, material and law.
    pub limiter: String,
}

/// Rayleigh time of a sphere of radius `r` of material `m` (s).
pub fn rayleigh_time(r: f64, m: &Material) -> f64 {
    std::f64::consts::PI * r * (m.density / m.shear_modulus()).sqrt() / (0.1631 * m.poisson + 0.8766)
}

/// The smallest critical step over all materials in use. `r_min[m]` and `m_min[m]` are the
/// smallest radius and mass of material `m` among the particles (present or to be inserted),
/// infinite for a material not in use; `None` when no material is in use.
pub(crate) fn critical_step(
    r_min: &[f64],
    m_min: &[f64],
    materials: &[Material],
    table: &PairTable,
    n_walls: usize,
) -> Option<CriticalStep> {
    let nm = materials.len();
    let mut best: Option<CriticalStep> = None;
    let mut consider = |dt: f64, limiter: String| {
        if best.as_ref().is_none_or(|b| dt < b.dt) {
            best = Some(CriticalStep { dt, limiter });
        }
    };
    for a in 0..nm {
        if !r_min[a].is_finite() {
            continue;
        }
        let partners = (0..nm)
            .filter(|&b| r_min[b].is_finite())
            .map(|b| table.particle(a as u32, b as u32))
            .chain((0..n_walls).map(|w| table.wall(w, a as u32)));
        for props in partners {
            match props.law.normal.linear_stiffness() {
                None => consider(
                    rayleigh_time(r_min[a], &materials[a]),
                    format!(
                        "the Rayleigh time of the smallest particle (radius {:.4e} m) of material '{}'",
                        r_min[a], materials[a].name
                    ),
                ),
                Some(stiffness) => {
                    let k = props.law.tangential.linear_stiffness().map_or(stiffness, |kt| stiffness.max(kt));
                    consider(
                        std::f64::consts::PI * (m_min[a] / k).sqrt(),
                        format!(
                            "pi*sqrt(m/k) of the lightest particle (mass {:.4e} kg) of material '{}' \
                             on a linear spring k = {:.4e} N/m",
                            m_min[a], materials[a].name, k
                        ),
                    )
                }
            }
        }
    }
    best
}
