//! Twisting resistance: a torque opposing the relative spin of the bodies about the normal.

use std::fmt;

use super::tangential::Spring;
use super::{ContactInput, Needs};

/// Twisting resistance.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum TwistingModel {
    /// None: a point contact transmits no torque about its normal.
    None,
    /// Marshall, J. Comput. Phys. 228 (2009) 1541 (as LAMMPS `twisting marshall`): a spring
    /// k = ½kₜa², dashpot ½cₜa² and Coulomb limit (2/3)aμFₙ on the relative spin about the
    /// normal, a = √(R*δ) the contact radius.
    Marshall,
}

impl TwistingModel {
    /// The twisting torque (N m, along the normal) on body 1 of contact `c`, whose tangential
    /// spring is `spring` and contact length `length`, under friction `friction` and the
    /// compressive `load` (N); `twist` is the angle carried from step to step, advanced by `dt`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // each a quantity the recipe holds; bundled, they would be unpacked at once
    pub(crate) fn torque(
        &self,
        c: &ContactInput,
        spring: Spring,
        length: f64,
        friction: f64,
        load: f64,
        twist: &mut f64,
        dt: f64,
    ) -> Option<f64> {
        if *self == TwistingModel::None || spring.stiffness <= 0.0 {
            return None;
        }
        let a = length.max((c.r_eff * c.overlap.max(0.0)).sqrt());
        let (kt, ct) = (spring.stiffness, spring.damping);
        let (k_tw, c_tw, limit) = (0.5 * kt * a * a, 0.5 * ct * a * a, 2.0 / 3.0 * a * friction * load);
        let w_tw = c.w_rel.dot(c.n);
        let mut psi = *twist + w_tw * dt;
        let mut m = -k_tw * psi - c_tw * w_tw;
        if m.abs() > limit {
            m = limit.copysign(m);
            psi = if k_tw > 0.0 { -(m + c_tw * w_tw) / k_tw } else { 0.0 };
        }
        *twist = psi;
        Some(m)
    }

    /// What the model asks of the engine: Marshall's keeps the twist angle.
    #[inline]
    pub fn needs(&self) -> Needs {
        match self {
            TwistingModel::None => Needs::NOTHING,
            TwistingModel::Marshall => Needs::FULL_HISTORY,
        }
    }
}

impl fmt::Display for TwistingModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TwistingModel::None => write!(f, "none"),
            TwistingModel::Marshall => write!(f, "Marshall"),
        }
    }
}
