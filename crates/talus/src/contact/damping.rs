//! Dashpots: how a spring's viscous damping coefficient is chosen.

use super::real::Real;

/// √(5/6), the factor of the restitution-based damping of Hertz contacts
/// (Tsuji et al., Powder Technol. 71 (1992) 239; in the β form of LIGGGHTS and EDEM).
pub const SQRT_5_6: f64 = 0.912_870_929_175_276_9;

/// How a spring's dashpot coefficient is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// No dashpot.
    None,
    /// From the pair's coefficient of restitution e, through the damping ratio
    /// β' = −ln e / √(ln² e + π²) (see [`damping_ratio`](super::damping_ratio)).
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

impl Damping {
    /// The dashpot coefficient (kg/s) of a spring of stiffness `k` (N/m) between bodies of
    /// effective mass `m_eff`, with the pair's damping ratio `beta`; `factor` is 1 for linear
    /// springs and [`SQRT_5_6`] for Hertz–Mindlin ones.
    #[inline]
    pub fn coefficient(self, beta: f64, m_eff: f64, k: f64, factor: f64) -> f64 {
        match self {
            Damping::None => 0.0,
            Damping::Restitution => restitution_dashpot(2.0 * factor * beta, m_eff, k),
            Damping::PerMass(g) => m_eff * g,
        }
    }

    /// Checks the damping's constant; `field` names it in the error.
    pub(crate) fn validate(self, object: &str, field: &'static str) -> crate::error::Result<()> {
        if let Damping::PerMass(g) = self {
            if !(g.is_finite() && g >= 0.0) {
                return Err(crate::error::invalid(object, field, g, "damping per mass must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// The restitution dashpot c = `prefactor` √(m* k), the prefactor 2·factor·β' (see
/// [`Damping::Restitution`]); over any [`Real`], for the scalar contact and the lanes alike.
#[inline(always)]
pub(crate) fn restitution_dashpot<T: Real>(prefactor: T, m_eff: T, k: T) -> T {
    prefactor * (m_eff * k).sqrt()
}

impl std::fmt::Display for Damping {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Damping::None => write!(f, "undamped"),
            Damping::Restitution => write!(f, "damping from restitution"),
            Damping::PerMass(g) => write!(f, "damping {g} 1/s per unit mass"),
        }
    }
}
