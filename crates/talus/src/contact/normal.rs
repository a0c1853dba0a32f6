//! Normal force laws: the elastic force along the contact normal (with the adhesion of the
//! adhesive laws) and its dashpot.

use std::fmt;

use super::real::Real;
use super::{adhesion, ContactInput, Damping, Needs, PairProps, SQRT_5_6};
use crate::error::{positive, Result};

/// Normal force law.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum NormalModel {
    /// Linear spring–dashpot F = kₙ δ + c δ̇ (Cundall & Strack, Géotechnique 29 (1979) 47).
    Linear {
        /// Spring constant kₙ (N/m).
        stiffness: f64,
        /// Dashpot.
        damping: Damping,
    },
    /// Hertz F = (4/3) E* √R* δ^(3/2) (Johnson, Contact Mechanics, 1985, eq. 4.22) plus dashpot.
    Hertz {
        /// Dashpot.
        damping: Damping,
    },
    /// JKR adhesion (Johnson, Kendall & Roberts, Proc. R. Soc. Lond. A 324 (1971) 301): the
    /// Hertz force–overlap curve replaced by the JKR one; the contact forms at δ = 0 and holds,
    /// when pulled, down to the separation overlap δ_c < 0 (hysteresis); pull-off force
    /// (3/2)πΓR*. Friction is limited by the load plus 2F_c (Thornton & Yin, Powder Technol.
    /// 65 (1991) 153).
    Jkr {
        /// Dashpot (on the Hertzian stiffness of the JKR contact radius).
        damping: Damping,
        /// Work of adhesion Γ (J/m²).
        work_of_adhesion: f64,
    },
    /// DMT adhesion (Derjaguin, Muller & Toporov, J. Colloid Interface Sci. 53 (1975) 314):
    /// the Hertz force less a constant attraction 2πΓR* while in contact.
    Dmt {
        /// Dashpot.
        damping: Damping,
        /// Work of adhesion Γ (J/m²).
        work_of_adhesion: f64,
    },
}

/// The Hertz force (4/3)E* √(R*δ) δ (Johnson 1985, eq. 4.22: F = (4/3) E* R*^½ δ^(3/2)), from
/// `four_thirds_e_star` = (4/3)E* and `length` = √(R*δ); over any [`Real`], for the scalar
/// contact and the lanes alike.
#[inline(always)]
pub(crate) fn hertz_force<T: Real>(four_thirds_e_star: T, length: T, overlap: T) -> T {
    four_thirds_e_star * length * overlap
}

/// The Hertz normal stiffness dF/dδ = 2E*√(R*δ) (the derivative of Johnson 1985, eq. 4.22), on
/// which the dashpot acts (Tsuji et al. 1992), from `two_e_star` = 2E* and `length` = √(R*δ).
#[inline(always)]
pub(crate) fn hertz_stiffness<T: Real>(two_e_star: T, length: T) -> T {
    two_e_star * length
}

/// The normal law's part of one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Normal {
    /// Elastic force along the normal, positive repulsive (N); the JKR curve's includes its
    /// adhesion.
    pub elastic: f64,
    /// Attraction subtracted from the elastic force (N): DMT's, or a cohesion model's.
    pub attraction: f64,
    /// Adhesion added to the load that limits friction and rolling (N).
    pub adhesion: f64,
    /// The length that sets the Hertzian stiffnesses: √(R*δ), or the JKR contact radius a;
    /// zero for a linear spring and out of contact.
    pub length: f64,
    /// The contact has an area (the bodies overlap, or a JKR neck is stretched): the dashpot
    /// and the tangential, rolling and twisting springs act.
    pub has_area: bool,
}

impl Normal {
    /// A force `elastic` without adhesion; an area while `touching`.
    #[inline(always)]
    fn elastic(elastic: f64, length: f64, touching: bool) -> Self {
        Normal { elastic, attraction: 0.0, adhesion: 0.0, length, has_area: touching }
    }

    /// A cohesion model's attraction `f` (N), also the adhesion that adds to the load.
    #[inline(always)]
    pub fn pulled_by(&mut self, f: f64) {
        self.attraction = f;
        self.adhesion = f;
    }
}

impl NormalModel {
    /// The normal force of contact `c`; `None` when a stretched JKR contact separates.
    #[inline(always)]
    pub(crate) fn force(&self, p: &PairProps, c: &ContactInput) -> Option<Normal> {
        let overlap = c.overlap;
        let touching = overlap > 0.0;
        let hertz = || {
            let s = if touching { (c.r_eff * overlap).sqrt() } else { 0.0 };
            Normal::elastic(if touching { hertz_force((4.0 / 3.0) * p.e_star, s, overlap) } else { 0.0 }, s, touching)
        };
        Some(match *self {
            NormalModel::Linear { stiffness, .. } => {
                Normal::elastic(if touching { stiffness * overlap } else { 0.0 }, 0.0, touching)
            }
            NormalModel::Hertz { .. } => hertz(),
            NormalModel::Dmt { work_of_adhesion, .. } => {
                let mut n = hertz();
                if touching {
                    n.pulled_by(adhesion::dmt_adhesion(c.r_eff, work_of_adhesion));
                }
                n
            }
            NormalModel::Jkr { work_of_adhesion: w, .. } => {
                let a = adhesion::jkr_contact_radius(overlap, c.r_eff, p.e_star, w)?;
                Normal {
                    elastic: adhesion::jkr_force(a, c.r_eff, p.e_star, w),
                    attraction: 0.0,
                    adhesion: 2.0 * adhesion::jkr_pull_off_force(c.r_eff, w),
                    length: a,
                    has_area: touching || a > 0.0,
                }
            }
        })
    }

    /// The dashpot coefficient (kg/s) at the contact length `length` (see [`Normal::length`]):
    /// on kₙ for a linear spring, on the Hertzian normal stiffness 2E*a otherwise.
    #[inline(always)]
    pub(crate) fn dashpot(&self, p: &PairProps, m_eff: f64, length: f64) -> f64 {
        match *self {
            NormalModel::Linear { stiffness, damping } => damping.coefficient(p.damping_ratio, m_eff, stiffness, 1.0),
            NormalModel::Hertz { damping } | NormalModel::Jkr { damping, .. } | NormalModel::Dmt { damping, .. } => {
                damping.coefficient(p.damping_ratio, m_eff, hertz_stiffness(2.0 * p.e_star, length), SQRT_5_6)
            }
        }
    }

    /// The secant stiffness F/δ of the elastic law (N/m): kₙ, or (4/3)E*a for the Hertzian
    /// laws; the kₙ of EPSD rolling's spring.
    #[inline(always)]
    pub(crate) fn secant_stiffness(&self, p: &PairProps, length: f64) -> f64 {
        match *self {
            NormalModel::Linear { stiffness, .. } => stiffness,
            _ => (4.0 / 3.0) * p.e_star * length,
        }
    }

    /// Elastic energy of the normal spring at `overlap` with √(R*δ) = `sqrt_rd`: ½kₙδ², or
    /// (8/15)E*√R* δ^(5/2), the integral of Johnson eq. 4.22 (adhesion not included).
    pub(crate) fn elastic_energy(&self, p: &PairProps, overlap: f64, sqrt_rd: f64) -> f64 {
        match *self {
            NormalModel::Linear { stiffness, .. } => 0.5 * stiffness * overlap * overlap,
            _ => (8.0 / 15.0) * p.e_star * sqrt_rd * overlap * overlap,
        }
    }

    /// The spring constant of a linear law; `None` for the Hertzian ones, whose stiffness
    /// grows with the overlap.
    pub fn linear_stiffness(&self) -> Option<f64> {
        match *self {
            NormalModel::Linear { stiffness, .. } => Some(stiffness),
            _ => None,
        }
    }

    /// The law's short name.
    pub fn name(&self) -> &'static str {
        match self {
            NormalModel::Linear { .. } => "linear",
            NormalModel::Hertz { .. } => "Hertz",
            NormalModel::Jkr { .. } => "JKR",
            NormalModel::Dmt { .. } => "DMT",
        }
    }

    /// The dashpot.
    pub fn damping(&self) -> Damping {
        match *self {
            NormalModel::Linear { damping, .. }
            | NormalModel::Hertz { damping }
            | NormalModel::Jkr { damping, .. }
            | NormalModel::Dmt { damping, .. } => damping,
        }
    }

    /// What the law asks of the engine: the adhesive laws need the full contact path, JKR
    /// also a bond that holds across a gap.
    #[inline]
    pub fn needs(&self) -> Needs {
        match self {
            NormalModel::Linear { .. } | NormalModel::Hertz { .. } => Needs::NOTHING,
            NormalModel::Dmt { .. } => Needs::FULL_PATH,
            NormalModel::Jkr { .. } => Needs::BOND,
        }
    }

    /// How far beyond contact (m, a positive gap) a bonded contact still holds, for effective
    /// radius `r_eff`: the JKR separation overlap, zero for the others.
    pub fn reach(&self, p: &PairProps, r_eff: f64) -> f64 {
        match *self {
            NormalModel::Jkr { work_of_adhesion, .. } => {
                -adhesion::jkr_separation_overlap(r_eff, p.e_star, work_of_adhesion)
            }
            _ => 0.0,
        }
    }

    /// Checks the law's constants.
    pub(crate) fn validate(&self, object: &str) -> Result<()> {
        match *self {
            NormalModel::Linear { stiffness, .. } => positive(object, "normal_stiffness", stiffness)?,
            NormalModel::Hertz { .. } => {}
            NormalModel::Jkr { work_of_adhesion, .. } | NormalModel::Dmt { work_of_adhesion, .. } => {
                positive(object, "work_of_adhesion", work_of_adhesion)?
            }
        }
        self.damping().validate(object, "normal_damping")
    }
}

impl fmt::Display for NormalModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            NormalModel::Linear { stiffness, damping } => write!(f, "linear kn = {stiffness:.4e} N/m, {damping}"),
            NormalModel::Hertz { damping } => write!(f, "Hertz, {damping}"),
            NormalModel::Jkr { damping, work_of_adhesion } => {
                write!(f, "JKR, work of adhesion {work_of_adhesion} J/m2, {damping}")
            }
            NormalModel::Dmt { damping, work_of_adhesion } => {
                write!(f, "DMT, work of adhesion {work_of_adhesion} J/m2, {damping}")
            }
        }
    }
}
