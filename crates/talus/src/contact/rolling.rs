//! Rolling resistance: a torque opposing the relative rolling of the bodies.

use std::fmt;

use glam::DVec3;

use super::tangential::rotate_into_plane;
use super::{ContactInput, Needs, PairProps};
use crate::error::{invalid, Result};

/// Rolling resistance, with the pair's rolling friction coefficient μ_r.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RollingModel {
    /// None.
    None,
    /// Constant directional torque |M| = μ_r R* Fₙ opposing the relative rolling velocity
    /// (Zhou et al., Physica A 269 (1999) 536; Ai et al., Powder Technol. 206 (2011) 269,
    /// model A), capped so that one step can at most stop the rolling: a grain that has
    /// stopped does not rock back and forth.
    ConstantTorque,
    /// Elastic–plastic spring–dashpot (Ai et al. 2011, model C): a torsional spring
    /// k_r = 2.25 kₙ μ_r² R*² with history, limited to μ_r R* Fₙ, and a dashpot
    /// C_r = η_r 2√(I_r k_r), I_r = [1/(I₁+m₁r₁²) + 1/(I₂+m₂r₂²)]⁻¹, off at full mobilisation.
    Epsd {
        /// Viscous damping ratio η_r (Ai et al. use 0.3).
        damping_ratio: f64,
    },
}

impl RollingModel {
    /// The rolling torque on body 1 of contact `c` under the compressive `load` (N, adhesion
    /// included), where the normal law's secant stiffness is `kn`; `spring` is the EPSD
    /// torque carried from step to step, advanced by `dt`.
    #[inline(always)]
    pub(crate) fn torque(
        &self,
        p: &PairProps,
        c: &ContactInput,
        kn: f64,
        load: f64,
        spring: &mut DVec3,
        dt: f64,
    ) -> DVec3 {
        if *self == RollingModel::None {
            return DVec3::ZERO;
        }
        let n = c.n;
        let w_roll = c.w_rel - c.w_rel.dot(n) * n;
        let m_max = p.rolling_friction * c.r_eff * load;
        match *self {
            RollingModel::None => DVec3::ZERO,
            RollingModel::ConstantTorque => {
                let w = w_roll.length();
                if w > 0.0 {
                    let cap = if dt > 0.0 { c.rolling_inertia * w / dt } else { f64::INFINITY };
                    -(w_roll * (m_max.min(cap) / w))
                } else {
                    DVec3::ZERO
                }
            }
            RollingModel::Epsd { damping_ratio } => {
                let kr = 2.25 * kn * p.rolling_friction * p.rolling_friction * c.r_eff * c.r_eff;
                let mut mk = rotate_into_plane(*spring, n) - kr * w_roll * dt;
                let full = mk.length_squared() >= m_max * m_max;
                if full {
                    let l = mk.length();
                    mk = if l > 0.0 { mk * (m_max / l) } else { DVec3::ZERO };
                }
                *spring = mk;
                let md =
                    if full { DVec3::ZERO } else { -damping_ratio * 2.0 * (c.rolling_inertia * kr).sqrt() * w_roll };
                mk + md
            }
        }
    }

    /// What the model asks of the engine: the full path; EPSD also keeps its spring.
    #[inline]
    pub fn needs(&self) -> Needs {
        match self {
            RollingModel::None => Needs::NOTHING,
            RollingModel::ConstantTorque => Needs::FULL_PATH,
            RollingModel::Epsd { .. } => Needs::FULL_HISTORY,
        }
    }

    /// Checks the model's constants.
    pub(crate) fn validate(&self, object: &str) -> Result<()> {
        if let RollingModel::Epsd { damping_ratio } = *self {
            if !(damping_ratio.is_finite() && damping_ratio >= 0.0) {
                return Err(invalid(object, "rolling_damping", damping_ratio, "must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

impl fmt::Display for RollingModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            RollingModel::None => write!(f, "none"),
            RollingModel::ConstantTorque => write!(f, "constant torque"),
            RollingModel::Epsd { damping_ratio } => write!(f, "EPSD (damping ratio {damping_ratio})"),
        }
    }
}
