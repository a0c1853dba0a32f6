//! Contact laws: the force and torque between two bodies as a pure function of the contact
//! geometry, the relative motion and the contact's history.
//!
//! A law is composed of sub-models, each chosen per material pair (see `docs/physics.md`):
//! * normal: [`NormalModel::Linear`] spring or [`NormalModel::Hertz`], with [`Damping`];
//! * tangential: [`TangentialModel::Linear`] or [`TangentialModel::Mindlin`] spring with
//!   history, Coulomb-limited, or [`TangentialModel::Frictionless`];
//! * rolling resistance: [`RollingModel`]; twisting resistance: [`ContactLaw::twisting`];
//! * cohesion: [`CohesionModel`] (simplified JKR, JKR, DMT, capillary bridges).
//!
//! The laws are plain `Copy` enums, dispatched with `match` in [`contact_force`], so the inner
//! loop is monomorphic: no trait object or string is looked at per contact.
//!
//! Sign conventions: body 1 and body 2 touch; `n` is the unit normal pointing from body 2 to
//! body 1; `overlap` δ > 0 in contact; `v_rel` is the velocity of body 1's contact point minus
//! body 2's, `w_rel` = ω₁ − ω₂. The returned force and torque act on body 1; body 2 gets the
//! negative force and the negative of the returned torque (plus the lever-arm torques the
//! caller adds).

pub mod cohesion;
pub mod restitution;

use glam::DVec3;

use crate::error::{Result, TalusError};
pub use restitution::{calibrate_damping_ratio, damping_ratio, simulated_restitution};

/// √(5/6), the factor of the restitution-based damping of Hertz contacts
/// (Tsuji et al., Powder Technol. 71 (1992) 239; in the β form of LIGGGHTS and EDEM).
pub const SQRT_5_6: f64 = 0.912_870_929_175_276_9;

/// How a spring's dashpot coefficient is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// No dashpot.
    None,
    /// From the pair's coefficient of restitution e, through the damping ratio
    /// β' = −ln e / √(ln² e + π²) (see [`damping_ratio`]).
    ///
    /// Linear spring k: c = 2 β' √(m* k), which gives exactly e for an unclipped
    /// linear spring–dashpot (Schwager & Pöschel, Phys. Rev. E 78 (2008) 051304, eq. 4).
    /// Hertz: c = 2 √(5/6) β' √(S m*), S = 2E*√(R*δ) normal or 8G*√(R*δ) tangential
    /// (Tsuji et al. 1992; LIGGGHTS `hertz`, EDEM Hertz–Mindlin), velocity independent and, unclipped,
    /// exact to the integration error (Antypov & Elliott, EPL 94 (2011) 50004).
    Restitution,
    /// Viscous damping per unit effective mass γ (1/s): F = m* γ v, as in LAMMPS `gran/hooke`.
    PerMass(f64),
}

/// Normal force law.
#[derive(Debug, Clone, Copy, PartialEq)]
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
}

/// Tangential force law.
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// Rolling resistance, with the pair's rolling friction coefficient μ_r.
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// Cohesion between the bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CohesionModel {
    /// None.
    None,
    /// Simplified JKR of LIGGGHTS `cohesion sjkr`: an attraction k·A while in contact, A the
    /// area of the overlap's intersection circle ([`cohesion::intersection_area`]).
    Sjkr {
        /// Cohesion energy density k (J/m³).
        energy_density: f64,
    },
    /// JKR adhesion (Johnson, Kendall & Roberts 1971): the Hertz elasticity is replaced by the
    /// JKR force–overlap curve; the contact forms at δ = 0 and holds, when pulled, down to the
    /// separation overlap δ_c < 0 (hysteresis); pull-off force (3/2)πΓR*. Requires the Hertz
    /// normal law.
    Jkr {
        /// Work of adhesion Γ (J/m²).
        work_of_adhesion: f64,
    },
    /// DMT adhesion (Derjaguin, Muller & Toporov 1975): a constant attraction 2πΓR* in contact.
    Dmt {
        /// Work of adhesion Γ (J/m²).
        work_of_adhesion: f64,
    },
    /// Capillary liquid bridge (Willett et al., Langmuir 16 (2000) 9396): formed at contact,
    /// acting across the gap until the rupture distance (1 + θ/2) V^(1/3) (Lian et al. 1993).
    Capillary {
        /// Surface tension γ (N/m).
        surface_tension: f64,
        /// Contact angle θ (rad).
        contact_angle: f64,
        /// Liquid volume of one bridge V (m³).
        volume: f64,
    },
}

/// A complete contact law for one material pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Normal sub-model.
    pub normal: NormalModel,
    /// Tangential sub-model.
    pub tangential: TangentialModel,
    /// Rolling resistance.
    pub rolling: RollingModel,
    /// Twisting resistance (Marshall, J. Comput. Phys. 228 (2009) 1541, as LAMMPS `twisting
    /// marshall`): a spring k = ½kₜa², dashpot ½cₜa² and Coulomb limit (2/3)aμFₙ on the
    /// relative spin about the normal, a = √(R*δ) the contact radius.
    pub twisting: bool,
    /// Cohesion.
    pub cohesion: CohesionModel,
    /// Clip the normal force so that the dashpot never pulls the bodies together (below the
    /// elastic-plus-adhesive force). Off by default (as in LAMMPS, LIGGGHTS and EDEM). When on,
    /// the damping ratio is calibrated numerically so that the requested restitution is still
    /// met (see [`calibrate_damping_ratio`]).
    pub clip_attractive: bool,
}

impl ContactLaw {
    /// Hertz–Mindlin with restitution-based damping on both springs: the EDEM / LIGGGHTS
    /// default model.
    pub fn hertz_mindlin() -> Self {
        ContactLaw {
            normal: NormalModel::Hertz { damping: Damping::Restitution },
            tangential: TangentialModel::Mindlin { damping: Damping::Restitution },
            rolling: RollingModel::None,
            twisting: false,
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

    /// Returns a copy with twisting resistance on or off.
    pub fn with_twisting(mut self, on: bool) -> Self {
        self.twisting = on;
        self
    }

    /// Returns a copy with clipping of attractive normal forces switched on or off.
    pub fn with_clipping(mut self, clip: bool) -> Self {
        self.clip_attractive = clip;
        self
    }

    /// Checks the law's own constants and that its sub-models fit together.
    pub fn validate(&self, object: &str) -> Result<()> {
        let bad = |field: &'static str, value: f64, problem: &str| {
            Err(TalusError::InvalidParameter {
                object: object.into(),
                field,
                value: value.into(),
                problem: problem.into(),
            })
        };
        let check_damping = |d: Damping, field: &'static str| -> Result<()> {
            if let Damping::PerMass(g) = d {
                if !(g.is_finite() && g >= 0.0) {
                    return bad(field, g, "damping per mass must be finite and >= 0");
                }
            }
            Ok(())
        };
        match self.normal {
            NormalModel::Linear { stiffness, damping } => {
                crate::error::positive(object, "normal_stiffness", stiffness)?;
                check_damping(damping, "normal_damping")?;
            }
            NormalModel::Hertz { damping } => check_damping(damping, "normal_damping")?,
        }
        match self.tangential {
            TangentialModel::Frictionless => {}
            TangentialModel::Linear { stiffness, damping } => {
                crate::error::positive(object, "tangential_stiffness", stiffness)?;
                check_damping(damping, "tangential_damping")?;
            }
            TangentialModel::Mindlin { damping } => check_damping(damping, "tangential_damping")?,
        }
        if let RollingModel::Epsd { damping_ratio } = self.rolling {
            if !(damping_ratio.is_finite() && damping_ratio >= 0.0) {
                return bad("rolling_damping", damping_ratio, "must be finite and >= 0");
            }
        }
        if self.twisting && self.tangential == TangentialModel::Frictionless {
            return bad("twisting", 1.0, "twisting resistance needs a tangential spring (not `none`)");
        }
        match self.cohesion {
            CohesionModel::None => {}
            CohesionModel::Sjkr { energy_density } => {
                crate::error::positive(object, "cohesion_energy_density", energy_density)?
            }
            CohesionModel::Dmt { work_of_adhesion } => {
                crate::error::positive(object, "work_of_adhesion", work_of_adhesion)?
            }
            CohesionModel::Jkr { work_of_adhesion } => {
                crate::error::positive(object, "work_of_adhesion", work_of_adhesion)?;
                if !self.is_hertz() {
                    return bad("cohesion", 0.0, "JKR adhesion replaces Hertz elasticity: it needs normal = \"hertz\"");
                }
            }
            CohesionModel::Capillary { surface_tension, contact_angle, volume } => {
                crate::error::positive(object, "surface_tension", surface_tension)?;
                crate::error::positive(object, "liquid_volume", volume)?;
                if !(contact_angle.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&contact_angle)) {
                    return bad(
                        "contact_angle_deg",
                        contact_angle.to_degrees(),
                        "must be in [0, 90) degrees (a wetting liquid)",
                    );
                }
            }
        }
        Ok(())
    }

    /// True when the normal law is Hertzian.
    pub fn is_hertz(&self) -> bool {
        matches!(self.normal, NormalModel::Hertz { .. })
    }

    /// True for a law with no cohesion, rolling or twisting resistance and no clipping: the
    /// normal and tangential springs alone, which [`contact_force`] evaluates without the code
    /// of the other parts (the same arithmetic: they would add nothing).
    #[inline]
    pub fn is_plain(&self) -> bool {
        matches!(self.cohesion, CohesionModel::None)
            && matches!(self.rolling, RollingModel::None)
            && !self.twisting
            && !self.clip_attractive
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
        match self.law.cohesion {
            CohesionModel::Jkr { work_of_adhesion } => {
                -cohesion::jkr_separation_overlap(r_eff, self.e_star, work_of_adhesion)
            }
            CohesionModel::Capillary { contact_angle, volume, .. } => {
                cohesion::capillary_rupture_distance(contact_angle, volume)
            }
            _ => 0.0,
        }
    }
}

/// The state a contact carries from step to step, keyed by the pair of stable ids.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct History {
    /// Tangential spring elongation ξ of body 1 relative to body 2 (m).
    pub tangential: DVec3,
    /// Rolling spring torque on body 1 (N m), EPSD only.
    pub rolling: DVec3,
    /// Twist angle of body 1 relative to body 2 about the normal (rad).
    pub twist: f64,
    /// A JKR contact or a liquid bridge that has formed and still holds, possibly across a gap.
    pub bonded: bool,
}

impl History {
    /// The same history seen from the other body: vectors change sign, the twist angle
    /// (measured about a normal that flips too) and the bond do not.
    pub fn reversed(self) -> Self {
        History { tangential: -self.tangential, rolling: -self.rolling, twist: self.twist, bonded: self.bonded }
    }

    /// True when there is nothing to carry over.
    pub fn is_empty(&self) -> bool {
        *self == History::default()
    }
}

/// Geometry and motion of one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactInput {
    /// Unit normal from body 2 to body 1.
    pub n: DVec3,
    /// Overlap δ (m), negative for a gap.
    pub overlap: f64,
    /// Radius of body 1 (m).
    pub r1: f64,
    /// Radius of body 2 (m), infinite for a wall.
    pub r2: f64,
    /// Effective radius R* (m).
    pub r_eff: f64,
    /// Effective mass m* (kg).
    pub m_eff: f64,
    /// Velocity of body 1's contact point relative to body 2's (m/s).
    pub v_rel: DVec3,
    /// Angular velocity of body 1 relative to body 2 (rad/s).
    pub w_rel: DVec3,
    /// Effective rolling inertia I_r (kg m²), used by EPSD rolling.
    pub rolling_inertia: f64,
}

/// The force and torque of one contact on body 1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Total force on body 1 (N).
    pub force: DVec3,
    /// Signed normal force along `n` (N); positive is repulsive.
    pub normal: f64,
    /// Tangential force on body 1 (N).
    pub tangential: DVec3,
    /// Rolling and twisting torque on body 1 (N m); body 2 gets the negative.
    pub torque: DVec3,
    /// The bond broke this step (beyond the interaction range): the history was reset.
    pub broken: bool,
}

/// The contact force of one pair, updating its history.
///
/// Steps, in order (as LAMMPS `gran/*/history` and LIGGGHTS `tangential_history`):
/// 1. normal force Fₙ = F_el(δ) − F_coh + c δ̇ with δ̇ = −v_rel·n, where the elastic part is the
///    normal law (or the JKR curve) and F_coh the cohesion model's attraction; clipped if the
///    law says so;
/// 2. ξ rotated into the current tangent plane keeping its length, then ξ += vₜ Δt;
/// 3. Fₜ = −kₜ ξ − cₜ vₜ; if |Fₜ| > μ|Fₙ + F_adh| (F_adh the adhesion, 2F_c for JKR after
///    Thornton & Yin, Powder Technol. 65 (1991) 153) it is scaled back to that limit and the
///    spring trimmed to ξ = −(Fₜ + cₜ vₜ)/kₜ so that it stays consistent (Coulomb sliding);
/// 4. rolling and twisting torques, limited by the same compressive load.
///
/// Out of contact (δ ≤ 0) only a bonded JKR contact or a liquid bridge acts; beyond its range
/// the bond breaks and the history is reset. `dt = 0` evaluates without advancing history.
#[inline(always)]
pub fn contact_force(p: &PairProps, c: &ContactInput, hist: &mut History, dt: f64) -> ContactForce {
    if p.law.is_plain() {
        contact_force_of::<false>(p, c, hist, dt)
    } else {
        contact_force_of::<true>(p, c, hist, dt)
    }
}

/// [`contact_force`]; without `FULL` the law [is plain](ContactLaw::is_plain) and the code of
/// cohesion, rolling, twisting and clipping is left out at compile time.
#[inline(always)]
fn contact_force_of<const FULL: bool>(p: &PairProps, c: &ContactInput, hist: &mut History, dt: f64) -> ContactForce {
    let law = &p.law;
    let overlap = c.overlap;
    let touching = overlap > 0.0;
    let n = c.n;
    if !touching && !hist.bonded {
        // A gap that was never closed: nothing acts (JKR and bridges form at contact).
        *hist = History::default();
        return ContactForce::default();
    }

    // 1. Normal: elastic part, cohesion, and the contact radius-like length s that sets the
    //    Hertz stiffnesses (√(R*δ), or the JKR contact radius a).
    let mut s = if touching && law.is_hertz() { (c.r_eff * overlap).sqrt() } else { 0.0 };
    let mut f_el = if touching {
        match law.normal {
            NormalModel::Linear { stiffness, .. } => stiffness * overlap,
            // Johnson (1985) eq. 4.22: F = 4/3 E* R*^½ δ^(3/2) = 4/3 E* √(R*δ) δ.
            NormalModel::Hertz { .. } => (4.0 / 3.0) * p.e_star * s * overlap,
        }
    } else {
        0.0
    };
    let mut f_adh = 0.0;
    let cohesion = if FULL { law.cohesion } else { CohesionModel::None };
    match cohesion {
        CohesionModel::None => {}
        CohesionModel::Sjkr { energy_density } => {
            f_adh = energy_density * cohesion::intersection_area(c.r1, c.r2, overlap);
        }
        CohesionModel::Dmt { work_of_adhesion } => {
            if touching {
                f_adh = cohesion::dmt_adhesion(c.r_eff, work_of_adhesion);
            }
        }
        CohesionModel::Jkr { work_of_adhesion } => {
            match cohesion::jkr_contact_radius(overlap, c.r_eff, p.e_star, work_of_adhesion) {
                Some(a) => {
                    s = a;
                    f_el = cohesion::jkr_force(a, c.r_eff, p.e_star, work_of_adhesion);
                    f_adh = 2.0 * cohesion::jkr_pull_off_force(c.r_eff, work_of_adhesion);
                }
                None => return broken(hist),
            }
        }
        CohesionModel::Capillary { surface_tension, contact_angle, volume } => {
            let gap = (-overlap).max(0.0);
            if gap > cohesion::capillary_rupture_distance(contact_angle, volume) {
                return broken(hist);
            }
            f_adh = cohesion::capillary_force(gap, c.r_eff, surface_tension, contact_angle, volume);
        }
    }
    // Only cohesion that reaches across a gap keeps a bond beyond contact.
    if touching && matches!(cohesion, CohesionModel::Jkr { .. } | CohesionModel::Capillary { .. }) {
        hist.bonded = true;
    }
    // JKR keeps a contact area when stretched below δ = 0; nothing else has one out of contact.
    let has_area = touching || (s > 0.0 && matches!(cohesion, CohesionModel::Jkr { .. }));
    // The elastic force that JKR returns already includes its adhesion.
    let f_attr = if matches!(cohesion, CohesionModel::Jkr { .. }) { 0.0 } else { f_adh };

    let vn = c.v_rel.dot(n);
    let vt = c.v_rel - vn * n;
    let c_n = if has_area {
        match law.normal {
            NormalModel::Linear { stiffness, damping } => dashpot(damping, p.damping_ratio, c.m_eff, stiffness, 1.0),
            NormalModel::Hertz { damping } => dashpot(damping, p.damping_ratio, c.m_eff, 2.0 * p.e_star * s, SQRT_5_6),
        }
    } else {
        0.0
    };
    let elastic = f_el - f_attr;
    let mut normal = elastic - c_n * vn;
    if FULL && law.clip_attractive && normal < elastic.min(0.0) {
        normal = elastic.min(0.0);
    }

    if !has_area {
        hist.tangential = DVec3::ZERO;
        hist.rolling = DVec3::ZERO;
        hist.twist = 0.0;
        return ContactForce { force: normal * n, normal, tangential: DVec3::ZERO, torque: DVec3::ZERO, broken: false };
    }

    // 2–3. Tangential spring.
    let load = (normal + f_adh).abs();
    let (kt, ct) = match law.tangential {
        TangentialModel::Frictionless => (0.0, 0.0),
        TangentialModel::Linear { stiffness, damping } => {
            (stiffness, dashpot(damping, p.damping_ratio, c.m_eff, stiffness, 1.0))
        }
        TangentialModel::Mindlin { damping } => {
            if s == 0.0 {
                s = (c.r_eff * overlap).sqrt();
            }
            let kt = 8.0 * p.g_star * s;
            (kt, dashpot(damping, p.damping_ratio, c.m_eff, kt, SQRT_5_6))
        }
    };
    let tangential = if kt > 0.0 {
        tangential_spring(&mut hist.tangential, n, vt, kt, ct, p.friction * load, dt)
    } else {
        hist.tangential = DVec3::ZERO;
        DVec3::ZERO
    };

    // 4. Rolling and twisting.
    let mut torque = DVec3::ZERO;
    if !FULL {
        return ContactForce { force: normal * n + tangential, normal, tangential, torque, broken: false };
    }
    let w_roll = c.w_rel - c.w_rel.dot(n) * n;
    let m_max = p.rolling_friction * c.r_eff * load;
    match law.rolling {
        RollingModel::None => {}
        RollingModel::ConstantTorque => {
            let w = w_roll.length();
            if w > 0.0 {
                let cap = if dt > 0.0 { c.rolling_inertia * w / dt } else { f64::INFINITY };
                torque -= w_roll * (m_max.min(cap) / w);
            }
        }
        RollingModel::Epsd { damping_ratio } => {
            let kn = match law.normal {
                NormalModel::Linear { stiffness, .. } => stiffness,
                NormalModel::Hertz { .. } => (4.0 / 3.0) * p.e_star * s,
            };
            let kr = 2.25 * kn * p.rolling_friction * p.rolling_friction * c.r_eff * c.r_eff;
            let mut mk = rotate_into_plane(hist.rolling, n) - kr * w_roll * dt;
            let full = mk.length_squared() >= m_max * m_max;
            if full {
                let l = mk.length();
                mk = if l > 0.0 { mk * (m_max / l) } else { DVec3::ZERO };
            }
            hist.rolling = mk;
            let md = if full { DVec3::ZERO } else { -damping_ratio * 2.0 * (c.rolling_inertia * kr).sqrt() * w_roll };
            torque += mk + md;
        }
    }
    if law.twisting && kt > 0.0 {
        let a = s.max((c.r_eff * overlap.max(0.0)).sqrt());
        let (k_tw, c_tw, limit) = (0.5 * kt * a * a, 0.5 * ct * a * a, 2.0 / 3.0 * a * p.friction * load);
        let w_tw = c.w_rel.dot(n);
        let mut psi = hist.twist + w_tw * dt;
        let mut m = -k_tw * psi - c_tw * w_tw;
        if m.abs() > limit {
            m = limit.copysign(m);
            psi = if k_tw > 0.0 { -(m + c_tw * w_tw) / k_tw } else { 0.0 };
        }
        hist.twist = psi;
        torque += m * n;
    }

    ContactForce { force: normal * n + tangential, normal, tangential, torque, broken: false }
}

#[inline]
fn broken(hist: &mut History) -> ContactForce {
    *hist = History::default();
    ContactForce { broken: true, ..Default::default() }
}

/// Dashpot coefficient of a spring of stiffness `k` (see [`Damping`]); `factor` is 1 for
/// linear springs and √(5/6) for Hertz–Mindlin ones.
#[inline]
fn dashpot(d: Damping, beta: f64, m_eff: f64, k: f64, factor: f64) -> f64 {
    match d {
        Damping::None => 0.0,
        Damping::Restitution => 2.0 * factor * beta * (m_eff * k).sqrt(),
        Damping::PerMass(g) => m_eff * g,
    }
}

/// Drops the normal part of `h` and restores its length: a first-order rotation into the
/// plane normal to `n`.
#[inline]
fn rotate_into_plane(h: DVec3, n: DVec3) -> DVec3 {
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

/// Tangential spring with history, Coulomb-limited (see [`contact_force`], steps 2 and 3).
#[inline]
fn tangential_spring(hist: &mut DVec3, n: DVec3, vt: DVec3, kt: f64, ct: f64, f_max: f64, dt: f64) -> DVec3 {
    let mut xi = rotate_into_plane(*hist, n) + vt * dt;
    let mut ft = -kt * xi - ct * vt;
    let ft2 = ft.length_squared();
    if ft2 > f_max * f_max {
        ft *= f_max / ft2.sqrt();
        // One division for the three components.
        xi = -(ft + ct * vt) * (1.0 / kt);
    }
    *hist = xi;
    ft
}

/// Elastic energy stored in one contact: normal spring (linear ½kₙδ², Hertz (8/15)E*√R* δ^(5/2),
/// the integral of Johnson eq. 4.22) plus tangential spring ½kₜ|ξ|². Cohesion energy is not
/// included.
pub fn elastic_energy(p: &PairProps, overlap: f64, r_eff: f64, hist: &History) -> f64 {
    if overlap <= 0.0 {
        return 0.0;
    }
    let sqrt_rd = (r_eff * overlap).sqrt();
    let normal = match p.law.normal {
        NormalModel::Linear { stiffness, .. } => 0.5 * stiffness * overlap * overlap,
        NormalModel::Hertz { .. } => (8.0 / 15.0) * p.e_star * sqrt_rd * overlap * overlap,
    };
    let kt = match p.law.tangential {
        TangentialModel::Frictionless => 0.0,
        TangentialModel::Linear { stiffness, .. } => stiffness,
        TangentialModel::Mindlin { .. } => 8.0 * p.g_star * sqrt_rd,
    };
    normal + 0.5 * kt * hist.tangential.length_squared()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(law: ContactLaw, friction: f64) -> PairProps {
        PairProps {
            law,
            e_star: 1e7,
            g_star: 4e6,
            restitution: 1.0,
            friction,
            rolling_friction: 0.1,
            damping_ratio: 0.0,
        }
    }

    /// The plain-law path leaves code out, never arithmetic: for plain laws it gives the full
    /// path's force, torque and history to the bit, in contact, sliding, sticking and apart.
    #[test]
    fn plain_path_is_the_full_path_to_the_bit() {
        let hooke = ContactLaw {
            normal: NormalModel::Linear { stiffness: 2e5, damping: Damping::PerMass(50.0) },
            tangential: TangentialModel::Linear { stiffness: 2.0 / 7.0 * 2e5, damping: Damping::None },
            ..ContactLaw::hertz_mindlin()
        };
        use rand::RngExt;
        let mut g = crate::insert::rng(11);
        let mut u = move || g.random_range(-1.0..1.0);
        let (mut slid, mut stuck, mut apart) = (0, 0, 0);
        for law in [hooke, ContactLaw::hertz_mindlin()] {
            assert!(law.is_plain());
            let mut p = props(law, 0.5);
            p.damping_ratio = 0.3;
            for _ in 0..2000 {
                let n = DVec3::new(u(), u(), u()).normalize();
                let mut c = input(n, 1e-3 * u());
                c.m_eff = 1.0 + u().abs();
                c.v_rel = DVec3::new(u(), u(), u()) * 0.1;
                c.w_rel = DVec3::new(u(), u(), u());
                // Springs from well inside to well beyond the Coulomb limit.
                let scale = 10f64.powf(-4.25 + 1.75 * u());
                let h0 = History { tangential: DVec3::new(u(), u(), u()) * scale, ..Default::default() };
                for dt in [1e-5, 0.0] {
                    let (mut a, mut b) = (h0, h0);
                    let fa = contact_force_of::<true>(&p, &c, &mut a, dt);
                    let fb = contact_force_of::<false>(&p, &c, &mut b, dt);
                    assert_eq!((fa, a), (fb, b), "{law:?} {c:?}");
                    if c.overlap <= 0.0 {
                        apart += 1;
                    } else if fa.tangential.length() >= 0.999 * 0.5 * fa.normal.abs() {
                        slid += 1;
                    } else {
                        stuck += 1;
                    }
                }
            }
        }
        assert!(slid > 500 && stuck > 500 && apart > 500, "sliding {slid}, sticking {stuck}, apart {apart}");
    }

    fn input(n: DVec3, overlap: f64) -> ContactInput {
        ContactInput {
            n,
            overlap,
            r1: 1.0,
            r2: 1.0,
            r_eff: 0.5,
            m_eff: 1.0,
            v_rel: DVec3::ZERO,
            w_rel: DVec3::ZERO,
            rolling_inertia: 1.0,
        }
    }

    #[test]
    fn coulomb_limit_trims_spring() {
        let p = props(ContactLaw::linear(1e5, 1e5), 0.5);
        let mut hist = History { tangential: DVec3::new(1.0, 0.0, 0.0), ..Default::default() }; // far beyond the limit
        let f = contact_force(&p, &input(DVec3::Z, 1e-3), &mut hist, 1e-4);
        let fn_ = 1e5 * 1e-3;
        assert!((f.tangential.length() - 0.5 * fn_).abs() < 1e-9);
        assert!((hist.tangential.length() * 1e5 - 0.5 * fn_).abs() < 1e-9);
        assert!(f.tangential.x < 0.0);
    }

    #[test]
    fn history_is_rotated_into_tangent_plane_keeping_length() {
        let p = props(ContactLaw::linear(1.0, 1.0), 1e9);
        let n = DVec3::new(0.0, 0.6, 0.8);
        let mut hist = History { tangential: DVec3::new(0.0, 1e-3, 0.0), ..Default::default() };
        contact_force(&p, &input(n, 1e-3), &mut hist, 1e-4);
        assert!(hist.tangential.dot(n).abs() < 1e-15);
        assert!((hist.tangential.length() - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn sjkr_attraction_is_energy_density_times_area() {
        let k = 3e5;
        let base = ContactLaw::hertz_mindlin();
        let (p0, p1) = (props(base, 0.5), props(base.with_cohesion(CohesionModel::Sjkr { energy_density: k }), 0.5));
        let c = input(DVec3::Z, 1e-3);
        let f0 = contact_force(&p0, &c, &mut History::default(), 0.0).normal;
        let f1 = contact_force(&p1, &c, &mut History::default(), 0.0).normal;
        let area = cohesion::intersection_area(1.0, 1.0, 1e-3);
        assert!(((f0 - f1) / (k * area) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jkr_holds_beyond_contact_only_once_bonded() {
        let law = ContactLaw::hertz_mindlin().with_cohesion(CohesionModel::Jkr { work_of_adhesion: 0.5 });
        let p = props(law, 0.5);
        let reach = p.reach(0.5);
        assert!(reach > 0.0);
        let stretched = input(DVec3::Z, -0.5 * reach);
        // Approaching through a gap: no force before touching.
        let mut h = History::default();
        let f = contact_force(&p, &stretched, &mut h, 1e-6);
        assert!(!h.bonded && f.normal == 0.0);
        // Bonded by a contact, the same gap pulls.
        let mut h = History::default();
        contact_force(&p, &input(DVec3::Z, 1e-4), &mut h, 1e-6);
        assert!(h.bonded);
        let f = contact_force(&p, &stretched, &mut h, 1e-6);
        assert!(f.normal < 0.0 && !f.broken);
        // Beyond the separation overlap the bond breaks.
        let f = contact_force(&p, &input(DVec3::Z, -1.01 * reach), &mut h, 1e-6);
        assert!(f.broken && !h.bonded);
    }

    #[test]
    fn reversed_history_flips_vectors_only() {
        let h = History { tangential: DVec3::X, rolling: DVec3::Y, twist: 0.3, bonded: true };
        let r = h.reversed();
        assert_eq!((r.tangential, r.rolling, r.twist, r.bonded), (-DVec3::X, -DVec3::Y, 0.3, true));
        assert_eq!(r.reversed(), h);
    }
}
