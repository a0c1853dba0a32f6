//! Materials and the precomputed material-pair table.
//!
//! Mixing rules (also in `docs/physics.md`):
//! * E* = [(1−ν₁²)/E₁ + (1−ν₂²)/E₂]⁻¹, and E/(1−ν²) of the particle alone against a rigid wall
//!   (Johnson, Contact Mechanics, 1985, eq. 4.22);
//! * G* = [2(2−ν₁)(1+ν₁)/E₁ + 2(2−ν₂)(1+ν₂)/E₂]⁻¹, the particle's term alone against a rigid
//!   wall (Mindlin 1949; Di Renzo & Di Maio 2004, eq. 7);
//! * restitution, friction and rolling friction: geometric mean √(a₁a₂) (as LAMMPS `granular` mixes its
//!   coefficients), unless the pair is given explicit values with
//!   [`crate::Simulation::set_pair`].

use crate::contact::{calibrate_damping_ratio, ContactLaw, PairProps};
use crate::error::{in_closed, non_negative, positive, Result, TalusError};

/// Index of a material in a simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MaterialId(pub u32);

/// A grain or wall material, SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Material {
    /// Name used in messages and scenario files.
    pub name: String,
    /// Young's modulus E (Pa).
    pub youngs_modulus: f64,
    /// Poisson ratio ν, in (−1, 0.5).
    pub poisson: f64,
    /// Density ρ (kg/m³).
    pub density: f64,
    /// Coefficient of restitution e, in [0, 1].
    pub restitution: f64,
    /// Sliding friction coefficient μ ≥ 0.
    pub friction: f64,
    /// Rolling friction coefficient μ_r ≥ 0 (0 unless set with
    /// [`Material::with_rolling_friction`]).
    pub rolling_friction: f64,
}

impl Material {
    /// A material from its SI properties.
    pub fn new(name: &str, youngs_modulus: f64, poisson: f64, density: f64, restitution: f64, friction: f64) -> Self {
        Material {
            name: name.to_string(),
            youngs_modulus,
            poisson,
            density,
            restitution,
            friction,
            rolling_friction: 0.0,
        }
    }

    /// The same material with rolling friction coefficient μ_r.
    pub fn with_rolling_friction(mut self, mu_r: f64) -> Self {
        self.rolling_friction = mu_r;
        self
    }

    /// Checks every property's range.
    pub fn validate(&self) -> Result<()> {
        let obj = format!("material '{}'", self.name);
        positive(&obj, "youngs_modulus", self.youngs_modulus)?;
        positive(&obj, "density", self.density)?;
        if !(self.poisson.is_finite() && self.poisson > -1.0 && self.poisson < 0.5) {
            return Err(TalusError::InvalidParameter {
                object: obj,
                field: "poisson",
                value: self.poisson.into(),
                problem: "must be in the open interval (-1, 0.5)".into(),
            });
        }
        in_closed(&obj, "restitution", self.restitution, 0.0, 1.0)?;
        non_negative(&obj, "friction", self.friction)?;
        non_negative(&obj, "rolling_friction", self.rolling_friction)?;
        Ok(())
    }

    /// Shear modulus G = E / (2(1+ν)) (Pa).
    pub fn shear_modulus(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson))
    }

    /// (1−ν²)/E, this material's term of E*.
    fn e_term(&self) -> f64 {
        (1.0 - self.poisson * self.poisson) / self.youngs_modulus
    }

    /// 2(2−ν)(1+ν)/E, this material's term of G*.
    fn g_term(&self) -> f64 {
        2.0 * (2.0 - self.poisson) * (1.0 + self.poisson) / self.youngs_modulus
    }
}

/// Explicit values for one material pair, replacing the mixing rules and the default law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PairOverride {
    /// Contact law for this pair.
    pub law: Option<ContactLaw>,
    /// Restitution for this pair.
    pub restitution: Option<f64>,
    /// Friction for this pair.
    pub friction: Option<f64>,
    /// Rolling friction for this pair.
    pub rolling_friction: Option<f64>,
}

/// Pair properties of two materials; `rigid_second` makes the second body a rigid wall.
pub(crate) fn pair_props(
    a: &Material,
    b: &Material,
    rigid_second: bool,
    default_law: &ContactLaw,
    ov: Option<&PairOverride>,
) -> Result<PairProps> {
    let law = ov.and_then(|o| o.law).unwrap_or(*default_law);
    let (e_star, g_star) = if rigid_second {
        (1.0 / a.e_term(), 1.0 / a.g_term())
    } else {
        (1.0 / (a.e_term() + b.e_term()), 1.0 / (a.g_term() + b.g_term()))
    };
    let pair = format!("material pair '{}'-'{}'", a.name, b.name);
    let restitution = ov.and_then(|o| o.restitution).unwrap_or((a.restitution * b.restitution).sqrt());
    let friction = ov.and_then(|o| o.friction).unwrap_or((a.friction * b.friction).sqrt());
    let rolling_friction =
        ov.and_then(|o| o.rolling_friction).unwrap_or((a.rolling_friction * b.rolling_friction).sqrt());
    in_closed(&pair, "restitution", restitution, 0.0, 1.0)?;
    non_negative(&pair, "friction", friction)?;
    non_negative(&pair, "rolling_friction", rolling_friction)?;
    law.validate(&pair)?;
    let damping_ratio = calibrate_damping_ratio(&law, restitution, &pair)?;
    Ok(PairProps { law, e_star, g_star, restitution, friction, rolling_friction, damping_ratio })
}

/// Pair properties for every pair of materials, and for every wall against every material.
#[derive(Debug, Clone)]
pub(crate) struct PairTable {
    n: usize,
    particle: Vec<PairProps>,
    /// `wall[w * n + m]`: wall w against particle material m.
    wall: Vec<PairProps>,
}

impl PairTable {
    pub(crate) fn build(
        materials: &[Material],
        walls: &[(MaterialId, bool)],
        default_law: &ContactLaw,
        overrides: &[((MaterialId, MaterialId), PairOverride)],
    ) -> Result<Self> {
        let n = materials.len();
        let find = |a: MaterialId, b: MaterialId| {
            overrides.iter().find(|((x, y), _)| (*x == a && *y == b) || (*x == b && *y == a)).map(|(_, o)| o)
        };
        let mut particle = Vec::with_capacity(n * n);
        for i in 0..n {
            for j in 0..n {
                let ov = find(MaterialId(i as u32), MaterialId(j as u32));
                particle.push(pair_props(&materials[i], &materials[j], false, default_law, ov)?);
            }
        }
        let mut wall = Vec::with_capacity(walls.len() * n);
        for &(wm, rigid) in walls {
            for (m, mat) in materials.iter().enumerate() {
                let ov = find(MaterialId(m as u32), wm);
                wall.push(pair_props(mat, &materials[wm.0 as usize], rigid, default_law, ov)?);
            }
        }
        Ok(PairTable { n, particle, wall })
    }

    /// The properties every particle pair shares, when they are all the same.
    pub(crate) fn uniform_particle(&self) -> Option<&PairProps> {
        let first = self.particle.first()?;
        self.particle.iter().all(|p| p == first).then_some(first)
    }

    #[inline]
    pub(crate) fn particle(&self, a: u32, b: u32) -> &PairProps {
        &self.particle[a as usize * self.n + b as usize]
    }

    #[inline]
    pub(crate) fn wall(&self, w: usize, m: u32) -> &PairProps {
        &self.wall[w * self.n + m as usize]
    }

    /// True when some particle pair's law keeps more than a tangential spring from step to
    /// step: a rolling spring (EPSD), a twist angle, or a bond across a gap (JKR, liquid
    /// bridges). Otherwise the neighbour list stores only the tangential part.
    pub(crate) fn needs_full_history(&self) -> bool {
        self.particle.iter().any(|p| p.law.needs().full_history)
    }

    /// The largest distance beyond contact at which any pair can still interact, for
    /// effective radii up to `r_max` (m).
    pub(crate) fn max_reach(&self, r_max: f64) -> f64 {
        self.particle.iter().chain(&self.wall).map(|p| p.reach(r_max)).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_wall_uses_particle_modulus_alone() {
        // VALIDATION.md section 1: Al alloy on a rigid plane, E* = E/(1-ν²).
        let al = Material::new("al", 7.0e10, 0.3, 2699.0, 1.0, 0.0);
        let p = pair_props(&al, &al, true, &ContactLaw::hertz_mindlin(), None).unwrap();
        assert!((p.e_star - 7.0e10 / (1.0 - 0.09)).abs() < 1.0);
        let q = pair_props(&al, &al, false, &ContactLaw::hertz_mindlin(), None).unwrap();
        assert!((q.e_star - 0.5 * p.e_star).abs() < 1.0);
        assert!((q.g_star - 7.0e10 / (4.0 * 1.7 * 1.3)).abs() < 1.0);
    }

    #[test]
    fn bad_material_names_field() {
        let m = Material::new("sand", 1e7, 0.6, 2600.0, 0.5, 0.5);
        let err = m.validate().unwrap_err().to_string();
        assert!(err.contains("poisson") && err.contains("sand"), "{err}");
        let m = Material::new("sand", 1e7, 0.3, 2600.0, 1.5, 0.5);
        assert!(m.validate().unwrap_err().to_string().contains("restitution"));
        let m = Material::new("sand", f64::NAN, 0.3, 2600.0, 0.5, 0.5);
        assert!(m.validate().unwrap_err().to_string().contains("youngs_modulus"));
    }
}
