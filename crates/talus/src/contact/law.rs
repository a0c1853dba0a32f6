//! A contact law: one sub-model of each kind, what the composition asks of the engine, and
//! the precomputed properties of a material pair under it.

use std::fmt;

use super::{CohesionModel, Damping, NormalModel, RollingModel, TangentialModel, TwistingModel};
use crate::error::{invalid, Result};

/// A complete contact law for one material pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Normal sub-model, adhesive ones (JKR, DMT) included.
    pub normal: NormalModel,
    /// Tangential sub-model.
    pub tangential: TangentialModel,
    /// Rolling resistance.
    pub rolling: RollingModel,
    /// Twisting resistance.
    pub twisting: TwistingModel,
    /// Cohesion added to the normal law.
    pub cohesion: CohesionModel,
    /// Clip the normal force so that the dashpot never pulls the bodies together (below the
    /// elastic-plus-adhesive force). Off by default (as in LAMMPS, LIGGGHTS and EDEM). When on,
    /// the damping ratio is calibrated numerically so that the requested restitution is still
    /// met (see [`calibrate_damping_ratio`](super::calibrate_damping_ratio)).
    pub clip_attractive: bool,
}

/// What a sub-model, or a whole law, asks of the engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Needs {
    /// It needs the full contact path: without it the law is the plain springs', which the
    /// engine evaluates with the other sub-models' code left out (and in lanes).
    pub full_path: bool,
    /// It keeps more than the tangential spring from step to step (a rolling spring, a twist
    /// angle, a bond): the neighbour list stores the whole [`History`](super::History).
    pub full_history: bool,
    /// Once the bodies have touched, it holds them across a gap until its
    /// [reach](PairProps::reach): the contact carries a bond.
    pub bond: bool,
}

impl Needs {
    /// Nothing beyond the plain springs.
    pub const NOTHING: Needs = Needs { full_path: false, full_history: false, bond: false };
    /// The full contact path.
    pub const FULL_PATH: Needs = Needs { full_path: true, ..Needs::NOTHING };
    /// The full path and the whole history.
    pub const FULL_HISTORY: Needs = Needs { full_history: true, ..Needs::FULL_PATH };
    /// The full path, the whole history and a bond.
    pub const BOND: Needs = Needs { bond: true, ..Needs::FULL_HISTORY };

    /// What `self` and `other` need together.
    #[inline]
    pub fn and(self, other: Needs) -> Needs {
        Needs {
            full_path: self.full_path || other.full_path,
            full_history: self.full_history || other.full_history,
            bond: self.bond || other.bond,
        }
    }
}

impl ContactLaw {
    /// Hertz–Mindlin with restitution-based damping on both springs: the EDEM / LIGGGHTS
    /// default model.
    pub fn hertz_mindlin() -> Self {
        ContactLaw {
            normal: NormalModel::Hertz { damping: Damping::Restitution },
            tangential: TangentialModel::Mindlin { damping: Damping::Restitution },
            rolling: RollingModel::None,
            twisting: TwistingModel::None,
            cohesion: CohesionModel::None,
            clip_attractive: false,
        }
    }

    /// Linear spring–dashpot with normal and tangential stiffness (N/m), damping from restitution.
    pub fn linear(kn: f64, kt: f64) -> Self {
        ContactLaw {
            normal: NormalModel::Linear { stiffness: kn, damping: Damping::Restitution },
            tangential: TangentialModel::Linear { stiffness: kt, damping: Damping::None },
            ..Self::hertz_mindlin()
        }
    }

    /// Returns a copy with the normal model replaced.
    pub fn with_normal(mut self, n: NormalModel) -> Self {
        self.normal = n;
        self
    }

    /// Returns a copy with the tangential model replaced.
    pub fn with_tangential(mut self, t: TangentialModel) -> Self {
        self.tangential = t;
        self
    }

    /// Returns a copy with the rolling model replaced.
    pub fn with_rolling(mut self, r: RollingModel) -> Self {
        self.rolling = r;
        self
    }

    /// Returns a copy with the cohesion model replaced.
    pub fn with_cohesion(mut self, c: CohesionModel) -> Self {
        self.cohesion = c;
        self
    }

    /// Returns a copy with Marshall's twisting resistance on or off.
    pub fn with_twisting(mut self, on: bool) -> Self {
        self.twisting = if on { TwistingModel::Marshall } else { TwistingModel::None };
        self
    }

    /// Returns a copy with clipping of attractive normal forces switched on or off.
    pub fn with_clipping(mut self, clip: bool) -> Self {
        self.clip_attractive = clip;
        self
    }

    /// Checks the law's own constants and that its sub-models fit together.
    pub fn validate(&self, object: &str) -> Result<()> {
        self.normal.validate(object)?;
        self.tangential.validate(object)?;
        self.rolling.validate(object)?;
        self.cohesion.validate(object)?;
        if self.twisting != TwistingModel::None && self.tangential == TangentialModel::Frictionless {
            return Err(invalid(object, "twisting", 1.0, "twisting resistance needs a tangential spring (not `none`)"));
        }
        if self.normal.needs().full_path && self.cohesion != CohesionModel::None {
            return Err(invalid(
                object,
                "cohesion",
                0.0,
                &format!(
                    "the {} normal law holds the bodies together itself: it takes no cohesion model",
                    self.normal.name()
                ),
            ));
        }
        Ok(())
    }

    /// True when the normal law is Hertzian (Hertz, JKR, DMT): its stiffness grows with the
    /// overlap.
    pub fn is_hertz(&self) -> bool {
        self.normal.linear_stiffness().is_none()
    }

    /// What the law asks of the engine: what its sub-models ask, and the full path to clip.
    #[inline]
    pub fn needs(&self) -> Needs {
        let clip = if self.clip_attractive { Needs::FULL_PATH } else { Needs::NOTHING };
        self.normal
            .needs()
            .and(self.tangential.needs())
            .and(self.rolling.needs())
            .and(self.twisting.needs())
            .and(self.cohesion.needs())
            .and(clip)
    }

    /// True for a law of the normal and tangential springs alone, with no adhesion, cohesion,
    /// rolling or twisting resistance and no clipping, which [`contact_force`](super::contact_force)
    /// evaluates without the code of the other parts (the same arithmetic: they would add nothing).
    #[inline]
    pub fn is_plain(&self) -> bool {
        !self.needs().full_path
    }
}

impl fmt::Display for ContactLaw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "normal {}; tangential {}", self.normal, self.tangential)?;
        if self.rolling != RollingModel::None {
            write!(f, "; rolling: {}", self.rolling)?;
        }
        if self.twisting != TwistingModel::None {
            write!(f, "; twisting resistance ({})", self.twisting)?;
        }
        if self.cohesion != CohesionModel::None {
            write!(f, "; cohesion: {}", self.cohesion)?;
        }
        if self.clip_attractive {
            write!(f, "; attractive force clipped")?;
        }
        Ok(())
    }
}

/// Pair properties of two materials under one law, precomputed once per pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairProps {
    /// The law.
    pub law: ContactLaw,
    /// Effective Young's modulus E* (Pa).
    pub e_star: f64,
    /// Effective shear modulus G* (Pa).
    pub g_star: f64,
    /// Coefficient of restitution requested for the pair.
    pub restitution: f64,
    /// Sliding friction coefficient μ.
    pub friction: f64,
    /// Rolling friction coefficient μ_r (dimensionless: a lever arm per unit radius).
    pub rolling_friction: f64,
    /// Damping ratio β' ≥ 0 used by [`Damping::Restitution`] (calibrated when clipping).
    pub damping_ratio: f64,
}

impl PairProps {
    /// How far beyond contact (m, a positive gap) this pair can still interact once bonded, for
    /// effective radius `r_eff`: the JKR separation overlap or the capillary rupture distance.
    pub fn reach(&self, r_eff: f64) -> f64 {
        self.law.normal.reach(self, r_eff).max(self.law.cohesion.reach())
    }
}
