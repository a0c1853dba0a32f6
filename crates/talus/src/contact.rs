//! Contact laws: the force between two touching bodies as a pure function of the contact
//! geometry, the relative velocity and the contact's tangential history.
//!
//! A law is composed of sub-models (see `docs/physics.md`):
//! * normal: [`NormalModel::Linear`] spring or [`NormalModel::Hertz`];
//! * damping of the normal and tangential springs: [`Damping`];
//! * tangential: [`TangentialModel::Linear`] or [`TangentialModel::Mindlin`] spring with
//!   history, Coulomb-limited, or [`TangentialModel::Frictionless`].
//!
//! The laws are plain `Copy` enums, dispatched with `match` in [`contact_force`], so the inner
//! loop is monomorphic: no trait object or string is looked at per contact.
//!
//! Sign conventions: body 1 and body 2 touch; `n` is the unit normal pointing from body 2 to
//! body 1; `overlap` δ > 0 in contact; `v_rel` is the velocity of body 1's contact point minus
//! body 2's. The returned force acts on body 1 (body 2 gets its negative).

use glam::DVec3;

use crate::error::{Result, TalusError};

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
    /// Linear spring kₜ with history, dashpot, Coulomb limit μ|Fₙ| (Cundall & Strack 1979).
    Linear {
        /// Spring constant kₜ (N/m).
        stiffness: f64,
        /// Dashpot.
        damping: Damping,
    },
    /// Mindlin no-slip spring kₜ = 8 G* √(R*δ) with history (Mindlin, J. Appl. Mech. 16 (1949)
    /// 259; Di Renzo & Di Maio, Chem. Eng. Sci. 59 (2004) 525, eq. 6), Coulomb limit μ|Fₙ|.
    Mindlin {
        /// Dashpot.
        damping: Damping,
    },
}

/// A complete contact law for one material pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactLaw {
    /// Normal sub-model.
    pub normal: NormalModel,
    /// Tangential sub-model.
    pub tangential: TangentialModel,
    /// Clip the normal force at zero, so that the dashpot never pulls the bodies together.
    /// Off by default (as in LAMMPS, LIGGGHTS and EDEM). When on, the damping ratio is
    /// calibrated numerically so that the requested restitution is still met (see
    /// [`calibrate_damping_ratio`]).
    pub clip_attractive: bool,
}

impl ContactLaw {
    /// Hertz–Mindlin with restitution-based damping on both springs: the EDEM / LIGGGHTS
    /// default model.
    pub fn hertz_mindlin() -> Self {
        ContactLaw {
            normal: NormalModel::Hertz {
                damping: Damping::Restitution,
            },
            tangential: TangentialModel::Mindlin {
                damping: Damping::Restitution,
            },
            clip_attractive: false,
        }
    }

    /// Linear spring–dashpot with normal and tangential stiffness (N/m), damping from restitution.
    pub fn linear(kn: f64, kt: f64) -> Self {
        ContactLaw {
            normal: NormalModel::Linear {
                stiffness: kn,
                damping: Damping::Restitution,
            },
            tangential: TangentialModel::Linear {
                stiffness: kt,
                damping: Damping::None,
            },
            clip_attractive: false,
        }
    }

    /// Returns a copy with the tangential model replaced.
    pub fn with_tangential(mut self, t: TangentialModel) -> Self {
        self.tangential = t;
        self
    }

    /// Returns a copy with clipping of attractive normal forces switched on or off.
    pub fn with_clipping(mut self, clip: bool) -> Self {
        self.clip_attractive = clip;
        self
    }

    /// Checks the law's own constants.
    pub fn validate(&self, object: &str) -> Result<()> {
        let check_damping = |d: Damping, field: &'static str| -> Result<()> {
            if let Damping::PerMass(g) = d {
                if !(g.is_finite() && g >= 0.0) {
                    return Err(TalusError::InvalidParameter {
                        object: object.into(),
                        field,
                        value: g,
                        problem: "damping per mass must be finite and >= 0".into(),
                    });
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
        Ok(())
    }

    /// True when the normal law is Hertzian.
    pub fn is_hertz(&self) -> bool {
        matches!(self.normal, NormalModel::Hertz { .. })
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
    /// Damping ratio β' ≥ 0 used by [`Damping::Restitution`] (calibrated when clipping).
    pub damping_ratio: f64,
}

/// The force of one contact on body 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForce {
    /// Total force on body 1 (N).
    pub force: DVec3,
    /// Signed normal force along `n` (N); positive is repulsive.
    pub normal: f64,
    /// Tangential force on body 1 (N).
    pub tangential: DVec3,
}

/// Damping ratio β' = −ln e / √(ln² e + π²) ∈ [0, 1] of a spring–dashpot with restitution e
/// (the damped harmonic oscillator; Schwager & Pöschel 2008, eq. 4; β = −β' in LIGGGHTS).
pub fn damping_ratio(e: f64) -> f64 {
    if e <= 0.0 {
        1.0
    } else if e >= 1.0 {
        0.0
    } else {
        let l = e.ln();
        -l / (l * l + std::f64::consts::PI * std::f64::consts::PI).sqrt()
    }
}

/// The contact force of one pair, updating its tangential history `hist` (the tangential
/// spring elongation ξ, in m).
///
/// Steps, in order (as LAMMPS `gran/*/history` and LIGGGHTS `tangential_history`):
/// 1. normal force Fₙ = F_el(δ) + c δ̇ with δ̇ = −v_rel·n, clipped at 0 if the law says so;
/// 2. ξ rotated into the current tangent plane keeping its length, then ξ += vₜ Δt;
/// 3. Fₜ = −kₜ ξ − cₜ vₜ; if |Fₜ| > μ|Fₙ| it is scaled back to μ|Fₙ| and the spring trimmed to
///    ξ = −(Fₜ + cₜ vₜ)/kₜ so that it stays consistent with the force (Coulomb sliding).
///
/// `r_eff` = R*, `m_eff` = m*; the caller guarantees `overlap > 0`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn contact_force(
    p: &PairProps,
    n: DVec3,
    overlap: f64,
    r_eff: f64,
    m_eff: f64,
    v_rel: DVec3,
    hist: &mut DVec3,
    dt: f64,
) -> ContactForce {
    let vn = v_rel.dot(n);
    let vt = v_rel - vn * n;
    let overlap_rate = -vn;
    let law = &p.law;
    let mut sqrt_rd = f64::NAN; // √(R* δ), computed once if a Hertz/Mindlin term needs it

    let normal = match law.normal {
        NormalModel::Linear { stiffness, damping } => {
            let c = match damping {
                Damping::None => 0.0,
                Damping::Restitution => 2.0 * p.damping_ratio * (m_eff * stiffness).sqrt(),
                Damping::PerMass(g) => m_eff * g,
            };
            stiffness * overlap + c * overlap_rate
        }
        NormalModel::Hertz { damping } => {
            sqrt_rd = (r_eff * overlap).sqrt();
            // Johnson (1985) eq. 4.22: F = 4/3 E* R*^½ δ^(3/2) = 4/3 E* √(R*δ) δ.
            let f_el = (4.0 / 3.0) * p.e_star * sqrt_rd * overlap;
            let c = match damping {
                Damping::None => 0.0,
                Damping::Restitution => {
                    let s_n = 2.0 * p.e_star * sqrt_rd;
                    2.0 * SQRT_5_6 * p.damping_ratio * (s_n * m_eff).sqrt()
                }
                Damping::PerMass(g) => m_eff * g,
            };
            f_el + c * overlap_rate
        }
    };
    let normal = if law.clip_attractive && normal < 0.0 {
        0.0
    } else {
        normal
    };

    let tangential = match law.tangential {
        TangentialModel::Frictionless => {
            *hist = DVec3::ZERO;
            DVec3::ZERO
        }
        TangentialModel::Linear { stiffness, damping } => {
            let c = match damping {
                Damping::None => 0.0,
                Damping::Restitution => 2.0 * p.damping_ratio * (m_eff * stiffness).sqrt(),
                Damping::PerMass(g) => m_eff * g,
            };
            tangential_spring(hist, n, vt, stiffness, c, p.friction * normal.abs(), dt)
        }
        TangentialModel::Mindlin { damping } => {
            if sqrt_rd.is_nan() {
                sqrt_rd = (r_eff * overlap).sqrt();
            }
            let kt = 8.0 * p.g_star * sqrt_rd;
            let c = match damping {
                Damping::None => 0.0,
                Damping::Restitution => 2.0 * SQRT_5_6 * p.damping_ratio * (kt * m_eff).sqrt(),
                Damping::PerMass(g) => m_eff * g,
            };
            tangential_spring(hist, n, vt, kt, c, p.friction * normal.abs(), dt)
        }
    };

    ContactForce {
        force: normal * n + tangential,
        normal,
        tangential,
    }
}

/// Tangential spring with history, Coulomb-limited (see [`contact_force`], steps 2 and 3).
#[inline]
fn tangential_spring(
    hist: &mut DVec3,
    n: DVec3,
    vt: DVec3,
    kt: f64,
    ct: f64,
    f_max: f64,
    dt: f64,
) -> DVec3 {
    let h = *hist;
    let hn = h.dot(n);
    let mut xi = if hn != 0.0 {
        // Rotate into the tangent plane: drop the normal part, restore the length.
        let mag2 = h.length_squared();
        let proj = h - hn * n;
        let pl2 = proj.length_squared();
        if pl2 > 0.0 {
            proj * (mag2 / pl2).sqrt()
        } else {
            DVec3::ZERO
        }
    } else {
        h
    };
    xi += vt * dt;
    let mut ft = -kt * xi - ct * vt;
    let ft2 = ft.length_squared();
    if ft2 > f_max * f_max {
        ft *= f_max / ft2.sqrt();
        xi = -(ft + ct * vt) / kt;
    }
    *hist = xi;
    ft
}

/// Elastic energy stored in one contact: normal spring (linear ½kₙδ², Hertz (8/15)E*√R* δ^(5/2),
/// the integral of Johnson eq. 4.22) plus tangential spring ½kₜ|ξ|².
pub fn elastic_energy(p: &PairProps, overlap: f64, r_eff: f64, hist: DVec3) -> f64 {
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
    normal + 0.5 * kt * hist.length_squared()
}

/// Restitution of a normal impact for damping ratio `beta` under `law`, found by integrating
/// the dimensionless collision (m* = 1, impact speed 1, kₙ = 1 or E*√R* = 1; both laws are
/// scale-free in velocity, so e depends on β' alone) with classical RK4.
/// With clipping the bodies separate when the normal force reaches zero while unloading.
pub fn simulated_restitution(hertz: bool, clip: bool, beta: f64) -> f64 {
    let force = |x: f64, v: f64| -> f64 {
        if x <= 0.0 {
            return 0.0;
        }
        let f = if hertz {
            (4.0 / 3.0) * x * x.sqrt() + 2.0 * SQRT_5_6 * beta * (2.0 * x.sqrt()).sqrt() * v
        } else {
            x + 2.0 * beta * v
        };
        if clip && f < 0.0 {
            0.0
        } else {
            f
        }
    };
    let acc = |x: f64, v: f64| -force(x, v);
    let (mut x, mut v) = (0.0_f64, 1.0_f64);
    let h = 2e-4;
    let mut t = 0.0;
    while t < 1.0e3 {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        t += h;
        if x <= 0.0 {
            return (-v).max(0.0);
        }
        // Clipped and separating: no force acts any more, the exit speed is final.
        if clip && v < 0.0 && force(x, v) == 0.0 {
            return -v;
        }
        // Unclipped overdamped contact creeping back: it never leaves.
        if !clip && v.abs() < 1e-9 && x < 1e-12 {
            return 0.0;
        }
    }
    0.0
}

/// Damping ratio β' that gives restitution `e` under `law`, by bisection on
/// [`simulated_restitution`] when the law clips attractive forces (Schwager & Pöschel 2008
/// show that clipping raises e: unclipped β' for 0.5 gives 0.55), or the closed form
/// [`damping_ratio`] when it does not. Errors when `e` cannot be reached with β' ≤ 10.
pub fn calibrate_damping_ratio(law: &ContactLaw, e: f64, pair: &str) -> Result<f64> {
    if !law.clip_attractive {
        return Ok(damping_ratio(e));
    }
    if e >= 1.0 {
        return Ok(0.0);
    }
    let hertz = law.is_hertz();
    let beta_max = 10.0;
    let e_min = simulated_restitution(hertz, true, beta_max);
    if e < e_min {
        return Err(TalusError::Calibration {
            pair: pair.into(),
            problem: format!(
                "restitution {e} cannot be reached with clip_attractive = true (the lowest \
                 reachable is {e_min:.4}); raise the restitution or switch clipping off"
            ),
        });
    }
    let (mut lo, mut hi) = (0.0, beta_max);
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if simulated_restitution(hertz, true, mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-7 {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unclipped_closed_form_matches_integration() {
        for &e in &[0.1, 0.3, 0.5, 0.7, 0.9] {
            let b = damping_ratio(e);
            assert!(
                (simulated_restitution(false, false, b) - e).abs() < 1e-4,
                "linear e={e}"
            );
            assert!(
                (simulated_restitution(true, false, b) - e).abs() < 1e-4,
                "hertz e={e}"
            );
        }
    }

    #[test]
    fn clipping_raises_restitution_as_schwager_poschel() {
        // VALIDATION.md section 2: unclipped formula under clipping yields 0.397/0.550/0.718/0.902.
        for &(e, clipped) in &[(0.3, 0.397), (0.5, 0.550), (0.7, 0.718), (0.9, 0.902)] {
            let got = simulated_restitution(false, true, damping_ratio(e));
            assert!((got - clipped).abs() < 2e-3, "e={e}: {got} vs {clipped}");
        }
    }

    #[test]
    fn calibration_under_clipping_hits_target() {
        for hertz in [false, true] {
            let law = if hertz {
                ContactLaw::hertz_mindlin()
            } else {
                ContactLaw::linear(1.0, 1.0)
            }
            .with_clipping(true);
            for &e in &[0.2, 0.5, 0.8] {
                let b = calibrate_damping_ratio(&law, e, "test").unwrap();
                assert!((simulated_restitution(hertz, true, b) - e).abs() < 1e-4);
                assert!(b > damping_ratio(e));
            }
        }
    }

    #[test]
    fn coulomb_limit_trims_spring() {
        let law = ContactLaw::linear(1e5, 1e5);
        let p = PairProps {
            law,
            e_star: 0.0,
            g_star: 0.0,
            restitution: 1.0,
            friction: 0.5,
            damping_ratio: 0.0,
        };
        let n = DVec3::Z;
        let mut hist = DVec3::new(1.0, 0.0, 0.0); // far beyond the limit
        let f = contact_force(&p, n, 1e-3, 1.0, 1.0, DVec3::ZERO, &mut hist, 1e-4);
        let fn_ = 1e5 * 1e-3;
        assert!((f.tangential.length() - 0.5 * fn_).abs() < 1e-9);
        assert!((hist.length() * 1e5 - 0.5 * fn_).abs() < 1e-9);
        assert!(f.tangential.x < 0.0);
    }

    #[test]
    fn history_is_rotated_into_tangent_plane_keeping_length() {
        let law = ContactLaw::linear(1.0, 1.0);
        let p = PairProps {
            law,
            e_star: 0.0,
            g_star: 0.0,
            restitution: 1.0,
            friction: 1e9,
            damping_ratio: 0.0,
        };
        let n = DVec3::new(0.0, 0.6, 0.8);
        let mut hist = DVec3::new(0.0, 1e-3, 0.0);
        contact_force(&p, n, 1e-3, 1.0, 1.0, DVec3::ZERO, &mut hist, 1e-4);
        assert!(hist.dot(n).abs() < 1e-15);
        assert!((hist.length() - 1e-3).abs() < 1e-15);
    }
}
