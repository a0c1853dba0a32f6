//! Cohesion added to a normal law: the simplified JKR attraction and liquid bridges. Forces
//! are magnitudes; the contact law subtracts them from the normal force. (JKR and DMT
//! adhesion, which change the elastic law itself, are normal models.)

use std::f64::consts::PI;
use std::fmt;

use super::{ContactInput, Needs};
use crate::error::{invalid, positive, Result};

/// Cohesion between the bodies.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum CohesionModel {
    /// None.
    None,
    /// Simplified JKR of LIGGGHTS `cohesion sjkr`: an attraction k·A while in contact, A the
    /// area of the overlap's intersection circle ([`intersection_area`]).
    Sjkr {
        /// Cohesion energy density k (J/m³).
        energy_density: f64,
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

/// What a cohesion model does at one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Attraction {
    /// Nothing: the normal law acts alone.
    Nothing,
    /// An attraction (N) along the normal, which also adds to the load that limits friction.
    Pull(f64),
    /// A bridge stretched beyond its rupture distance broke.
    Broken,
}

impl CohesionModel {
    /// The attraction at contact `c`.
    #[inline(always)]
    pub(crate) fn attraction(&self, c: &ContactInput) -> Attraction {
        match *self {
            CohesionModel::None => Attraction::Nothing,
            CohesionModel::Sjkr { energy_density } => {
                Attraction::Pull(energy_density * intersection_area(c.r1, c.r2, c.overlap))
            }
            CohesionModel::Capillary { surface_tension, contact_angle, volume } => {
                let gap = (-c.overlap).max(0.0);
                if gap > capillary_rupture_distance(contact_angle, volume) {
                    return Attraction::Broken;
                }
                Attraction::Pull(capillary_force(gap, c.r_eff, surface_tension, contact_angle, volume))
            }
        }
    }

    /// What the model asks of the engine: the full path; a bridge also holds across a gap.
    #[inline]
    pub fn needs(&self) -> Needs {
        match self {
            CohesionModel::None => Needs::NOTHING,
            CohesionModel::Sjkr { .. } => Needs::FULL_PATH,
            CohesionModel::Capillary { .. } => Needs::BOND,
        }
    }

    /// How far beyond contact (m, a positive gap) a bond still holds: a bridge's rupture
    /// distance, zero for the others.
    pub fn reach(&self) -> f64 {
        match *self {
            CohesionModel::Capillary { contact_angle, volume, .. } => capillary_rupture_distance(contact_angle, volume),
            _ => 0.0,
        }
    }

    /// Checks the model's constants.
    pub(crate) fn validate(&self, object: &str) -> Result<()> {
        match *self {
            CohesionModel::None => Ok(()),
            CohesionModel::Sjkr { energy_density } => positive(object, "cohesion_energy_density", energy_density),
            CohesionModel::Capillary { surface_tension, contact_angle, volume } => {
                positive(object, "surface_tension", surface_tension)?;
                positive(object, "liquid_volume", volume)?;
                if !(contact_angle.is_finite() && (0.0..std::f64::consts::FRAC_PI_2).contains(&contact_angle)) {
                    return Err(invalid(
                        object,
                        "contact_angle_deg",
                        contact_angle.to_degrees(),
                        "must be in [0, 90) degrees (a wetting liquid)",
                    ));
                }
                Ok(())
            }
        }
    }
}

impl fmt::Display for CohesionModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            CohesionModel::None => write!(f, "none"),
            CohesionModel::Sjkr { energy_density } => write!(f, "SJKR {energy_density:.3e} J/m3"),
            CohesionModel::Capillary { surface_tension, contact_angle, volume } => write!(
                f,
                "liquid bridge gamma {surface_tension} N/m, angle {:.1} deg, volume {volume:.3e} m3",
                contact_angle.to_degrees()
            ),
        }
    }
}

/// Area of the circle where two spheres of radii `r1`, `r2` overlapping by `overlap`
/// intersect (π a², with a² = (d² − (r₁−r₂)²)((r₁+r₂)² − d²)/(4d²), d = r₁ + r₂ − δ), the
/// area of LIGGGHTS `cohesion sjkr`. `r2 = ∞` is a plane: π(2r₁δ − δ²).
pub fn intersection_area(r1: f64, r2: f64, overlap: f64) -> f64 {
    if overlap <= 0.0 {
        return 0.0;
    }
    if r2.is_infinite() {
        return PI * (2.0 * r1 * overlap - overlap * overlap).max(0.0);
    }
    let d = r1 + r2 - overlap;
    let s = r1 + r2;
    let dr = r1 - r2;
    (PI * (d * d - dr * dr) * (s * s - d * d) / (4.0 * d * d)).max(0.0)
}

/// Capillary bridge force at separation S ≥ 0 (gap between the surfaces), Willett, Adams,
/// Johnson & Seville, Langmuir 16 (2000) 9396, closed form for equal spheres:
/// F = 2πRγ cos θ / (1 + 2.1 Ŝ + 10 Ŝ²), Ŝ = (S/2) √(R/V). For unequal spheres R = 2R* (the
/// harmonic mean of the radii; against a plane R = 2r, which gives the sphere–plate limit
/// 4πrγ cos θ).
pub fn capillary_force(separation: f64, r_eff: f64, surface_tension: f64, contact_angle: f64, volume: f64) -> f64 {
    let r = 2.0 * r_eff;
    let s_hat = 0.5 * separation.max(0.0) * (r / volume).sqrt();
    2.0 * PI * r * surface_tension * contact_angle.cos() / (1.0 + 2.1 * s_hat + 10.0 * s_hat * s_hat)
}

/// Rupture distance of a liquid bridge, S_c = (1 + θ/2) V^(1/3) (θ in radians; Lian, Thornton
/// & Adams, J. Colloid Interface Sci. 161 (1993) 138).
pub fn capillary_rupture_distance(contact_angle: f64, volume: f64) -> f64 {
    (1.0 + 0.5 * contact_angle) * volume.cbrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intersection_area_limits() {
        // Small overlap: π a² → 2π R* δ.
        let (r1, r2, d) = (1e-3, 2e-3, 1e-9);
        let rs = r1 * r2 / (r1 + r2);
        assert!((intersection_area(r1, r2, d) / (2.0 * PI * rs * d) - 1.0).abs() < 1e-5);
        // Plane: a sphere cut through its centre has area π r².
        assert!((intersection_area(r1, f64::INFINITY, r1) - PI * r1 * r1).abs() < 1e-18);
    }

    #[test]
    fn capillary_force_decays_and_ruptures() {
        let (r, g, th, v) = (1e-3, 0.072, 0.2, 1e-11);
        let f0 = capillary_force(0.0, r / 2.0, g, th, v);
        assert!((f0 - 2.0 * PI * r * g * th.cos()).abs() < 1e-15);
        assert!(capillary_force(1e-4, r / 2.0, g, th, v) < f0);
        assert!((capillary_rupture_distance(th, v) - 1.1 * v.cbrt()).abs() < 1e-18);
    }
}
