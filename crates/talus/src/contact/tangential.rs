//! Tangential force laws: a spring with history on the tangential displacement, its dashpot,
//! and the Coulomb limit.

use std::fmt;

use glam::DVec3;

use super::{ContactInput, Damping, Needs, PairProps, SQRT_5_6};
use crate::error::{positive, Result};

/// Tangential force law.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum TangentialModel {
    /// No tangential force.
    Frictionless,
    /// Linear spring kₜ with history, dashpot, Coulomb limit (Cundall & Strack 1979).
    Linear {
        /// Spring constant kₜ (N/m).
        stiffness: f64,
        /// Dashpot.
        damping: Damping,
    },
    /// Mindlin no-slip spring kₜ = 8 G* √(R*δ) with history (Mindlin, J. Appl. Mech. 16 (1949)
    /// 259; Di Renzo & Di Maio, Chem. Eng. Sci. 59 (2004) 525, eq. 6), Coulomb limit.
    Mindlin {
        /// Dashpot.
        damping: Damping,
    },
}

/// A tangential spring at one contact: its stiffness and dashpot (zero for no spring).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Spring {
    /// kₜ (N/m).
    pub stiffness: f64,
    /// cₜ (kg/s).
    pub damping: f64,
}

impl TangentialModel {
    /// The spring of contact `c`, where the normal law's contact length is `length` (see
    /// [`Normal::length`](super::normal::Normal::length); Mindlin takes √(R*δ) when it is zero).
    #[inline(always)]
    pub(crate) fn spring(&self, p: &PairProps, c: &ContactInput, length: f64) -> Spring {
        match *self {
            TangentialModel::Frictionless => Spring { stiffness: 0.0, damping: 0.0 },
            TangentialModel::Linear { stiffness, damping } => {
                Spring { stiffness, damping: damping.coefficient(p.damping_ratio, c.m_eff, stiffness, 1.0) }
            }
            TangentialModel::Mindlin { damping } => {
                let s = if length == 0.0 { (c.r_eff * c.overlap).sqrt() } else { length };
                let kt = 8.0 * p.g_star * s;
                Spring { stiffness: kt, damping: damping.coefficient(p.damping_ratio, c.m_eff, kt, SQRT_5_6) }
            }
        }
    }

    /// kₜ at √(R*δ) = `sqrt_rd`, for the elastic energy.
    pub(crate) fn stiffness_at(&self, p: &PairProps, sqrt_rd: f64) -> f64 {
        match *self {
            TangentialModel::Frictionless => 0.0,
            TangentialModel::Linear { stiffness, .. } => stiffness,
            TangentialModel::Mindlin { .. } => 8.0 * p.g_star * sqrt_rd,
        }
    }

    /// The spring constant of a linear spring.
    pub fn linear_stiffness(&self) -> Option<f64> {
        match *self {
            TangentialModel::Linear { stiffness, .. } => Some(stiffness),
            _ => None,
        }
    }

    /// What the law asks of the engine: the tangential spring is the history every law keeps.
    pub fn needs(&self) -> Needs {
        Needs::NOTHING
    }

    /// Checks the law's constants.
    pub(crate) fn validate(&self, object: &str) -> Result<()> {
        match *self {
            TangentialModel::Frictionless => Ok(()),
            TangentialModel::Linear { stiffness, damping } => {
                positive(object, "tangential_stiffness", stiffness)?;
                damping.validate(object, "tangential_damping")
            }
            TangentialModel::Mindlin { damping } => damping.validate(object, "tangential_damping"),
        }
    }
}

impl Spring {
    /// The tangential force on body 1 for tangential velocity `vt` and Coulomb limit `f_max`,
    /// advancing the elongation `xi` by `dt` (see [`contact_force`](super::contact_force),
    /// steps 2 and 3); without a spring the elongation is cleared.
    #[inline(always)]
    pub fn force(self, xi: &mut DVec3, n: DVec3, vt: DVec3, f_max: f64, dt: f64) -> DVec3 {
        if self.stiffness > 0.0 {
            coulomb_spring(xi, n, vt, self.stiffness, self.damping, f_max, dt)
        } else {
            *xi = DVec3::ZERO;
            DVec3::ZERO
        }
    }
}

/// Drops the normal part of `h` and restores its length: a first-order rotation into the
/// plane normal to `n` (as LAMMPS `gran/*/history` and LIGGGHTS `tangential_history`).
#[inline]
pub(crate) fn rotate_into_plane(h: DVec3, n: DVec3) -> DVec3 {
    let hn = h.dot(n);
    if hn == 0.0 {
        return h;
    }
    let mag2 = h.length_squared();
    let proj = h - hn * n;
    let pl2 = proj.length_squared();
    if pl2 > 0.0 {
        proj * (mag2 / pl2).sqrt()
    } else {
        DVec3::ZERO
    }
}

/// Spring with history, Coulomb-limited: ξ rotated into the tangent plane, ξ += vₜΔt,
/// Fₜ = −kₜξ − cₜvₜ; beyond |Fₜ| > `f_max` the force is scaled back to the limit and the
/// spring trimmed to ξ = −(Fₜ + cₜvₜ)/kₜ, so that it stays consistent (Coulomb sliding).
#[inline]
fn coulomb_spring(xi: &mut DVec3, n: DVec3, vt: DVec3, kt: f64, ct: f64, f_max: f64, dt: f64) -> DVec3 {
    let mut x = rotate_into_plane(*xi, n) + vt * dt;
    let mut ft = -kt * x - ct * vt;
    let ft2 = ft.length_squared();
    if ft2 > f_max * f_max {
        ft *= f_max / ft2.sqrt();
        // One division for the three components.
        x = -(ft + ct * vt) * (1.0 / kt);
    }
    *xi = x;
    ft
}

impl fmt::Display for TangentialModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            TangentialModel::Frictionless => write!(f, "frictionless"),
            TangentialModel::Mindlin { damping } => write!(f, "Mindlin, {damping}"),
            TangentialModel::Linear { stiffness, damping } => write!(f, "linear kt = {stiffness:.4e} N/m, {damping}"),
        }
    }
}
