//! Tangential force laws: a spring with history on the tangential displacement, its dashpot,
//! and the Coulomb limit.

use std::fmt;

use glam::DVec3;

use super::real::{Real, Vec3};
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
                let kt = mindlin_stiffness(8.0 * p.g_star, s);
                Spring { stiffness: kt, damping: damping.coefficient(p.damping_ratio, c.m_eff, kt, SQRT_5_6) }
            }
        }
    }

    /// kₜ at √(R*δ) = `sqrt_rd`, for the elastic energy.
    pub(crate) fn stiffness_at(&self, p: &PairProps, sqrt_rd: f64) -> f64 {
        match *self {
            TangentialModel::Frictionless => 0.0,
            TangentialModel::Linear { stiffness, .. } => stiffness,
            TangentialModel::Mindlin { .. } => mindlin_stiffness(8.0 * p.g_star, sqrt_rd),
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
    #[inline]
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
            let (k, c) = (self.stiffness, self.damping);
            let (ft, x) = coulomb_spring((*xi).into(), n.into(), vt.into(), k, c, 1.0 / k, f_max, dt);
            *xi = x.into();
            ft.into()
        } else {
            *xi = DVec3::ZERO;
            DVec3::ZERO
        }
    }
}

/// The Mindlin stiffness kₜ = 8G*√(R*δ) (Di Renzo & Di Maio 2004, eq. 6), from `eight_g_star`
/// = 8G* and `length` = √(R*δ); over any [`Real`].
#[inline(always)]
pub(crate) fn mindlin_stiffness<T: Real>(eight_g_star: T, length: T) -> T {
    eight_g_star * length
}

/// Drops the normal part of `h` and restores its length: a first-order rotation into the
/// plane normal to `n` (as LAMMPS `gran/*/history` and LIGGGHTS `tangential_history`).
#[inline]
pub(crate) fn rotate_into_plane(h: DVec3, n: DVec3) -> DVec3 {
    rotated_into_plane(h.into(), n.into()).into()
}

/// [`rotate_into_plane`] over any [`Real`]: `h` unchanged when it lies in the plane already,
/// zero when it is normal to it.
#[inline(always)]
pub(crate) fn rotated_into_plane<T: Real>(h: Vec3<T>, n: Vec3<T>) -> Vec3<T> {
    let zero = T::splat(0.0);
    let hn = h.dot(n);
    let mag2 = h.dot(h);
    let proj = h - n.scale(hn);
    let pl2 = proj.dot(proj);
    let kept = Vec3::select(pl2.gt(zero), proj.scale((mag2 / pl2).sqrt()), Vec3::zero());
    Vec3::select(hn.eq(zero), h, kept)
}

/// Spring with history, Coulomb-limited: ξ rotated into the tangent plane, ξ += vₜΔt,
/// Fₜ = −kₜξ − cₜvₜ; beyond |Fₜ| > `f_max` the force is scaled back to the limit and the
/// spring trimmed to ξ = −(Fₜ + cₜvₜ)/kₜ (`inv_kt` = 1/kₜ), so that it stays consistent
/// (Coulomb sliding). Returns the force and the spring after the step. Written over any
/// [`Real`], every branch a select: the scalar contact and the pair stage's lanes share it.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the spring's state and constants, as the law holds them
pub(crate) fn coulomb_spring<T: Real>(
    xi: Vec3<T>,
    n: Vec3<T>,
    vt: Vec3<T>,
    kt: T,
    ct: T,
    inv_kt: T,
    f_max: T,
    dt: T,
) -> (Vec3<T>, Vec3<T>) {
    let stuck = rotated_into_plane(xi, n) + vt.scale(dt);
    let ft = stuck.scale(-kt) - vt.scale(ct);
    let ft2 = ft.dot(ft);
    let slide = ft2.gt(f_max * f_max);
    let ft_slid = ft.scale(f_max / ft2.sqrt());
    let slid = (-(ft_slid + vt.scale(ct))).scale(inv_kt);
    (Vec3::select(slide, ft_slid, ft), Vec3::select(slide, slid, stuck))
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
