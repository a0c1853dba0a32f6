//! The stress a periodic box's grains carry, and what a sheared box's flow is measured by:
//! the shear and normal stresses on the shear plane, their ratio μ and the inertial number I.

use glam::{DMat3, DVec3};

use super::Simulation;

/// The mean stress tensor of the grains in the domain (Pa, compression positive), split into
/// what the contacts carry and what the grains' fluctuating motion carries:
///
/// σ = (1/V) [Σ_c f_c ⊗ d_c + Σ_i m_i v′_i ⊗ v′_i]
///
/// over the particle–particle contacts c (f_c the force on i, d_c = xᵢ − xⱼ the branch vector
/// through the minimum image: the average stress of Christoffersen, Mehrabadi & Nemat-Nasser,
/// J. Appl. Mech. 48 (1981) 339, signs turned so that compression is positive) and the grains
/// i (v′ the velocity less the mean flow: the mean velocity, plus γ̇ (x_g − ⟨x_g⟩) along the
/// flow in a sheared box; the streaming stress of Campbell, Annu. Rev. Fluid Mech. 22 (1990)
/// 57). V is the domain's volume (a sheared box's as its servo has made it): exact for a box
/// periodic along every axis; with walls, their contacts are left out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxStress {
    /// The contacts' part (Pa); `col(b)[a]` is σ_ab (force along a, branch along b).
    pub contact: DMat3,
    /// The fluctuating motion's part (Pa).
    pub kinetic: DMat3,
}

impl BoxStress {
    /// σ, both parts (Pa).
    pub fn total(&self) -> DMat3 {
        self.contact + self.kinetic
    }

    /// σ_ab, both parts (Pa).
    pub fn component(&self, a: usize, b: usize) -> f64 {
        self.total().col(b)[a]
    }

    /// The mean normal stress p = tr σ / 3 (Pa).
    pub fn pressure(&self) -> f64 {
        let s = self.total();
        (s.x_axis.x + s.y_axis.y + s.z_axis.z) / 3.0
    }
}

/// How a sheared box flows: the stresses on the shear plane (normal to the gradient axis),
/// their ratio and the inertial number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShearFlow {
    /// τ, the shear stress the flow carries (Pa): −(σ_fg + σ_gf)/2 for a positive rate (the
    /// symmetrised component, its sign turned so that a flow resisting the shear has τ > 0).
    pub shear_stress: f64,
    /// σ_gg, the normal stress on the shear plane (Pa).
    pub normal_stress: f64,
    /// μ = τ / σ_gg, the effective friction.
    pub friction: f64,
    /// I = γ̇ d / √(σ_gg / ρ_s) (GDR MiDi, Eur. Phys. J. E 14 (2004) 341, eq. 1; da Cruz et al.,
    /// Phys. Rev. E 72 (2005) 021309), with d the mean diameter and ρ_s the grains' density
    /// (their mass over their volume).
    pub inertial_number: f64,
    /// The grains' volume over the box's.
    pub solid_fraction: f64,
    /// The box's length along the gradient (m; a pressure servo changes it).
    pub gradient_length: f64,
}

impl Simulation {
    /// The grains' mean stress over the domain ([`BoxStress`]); `None` before the first
    /// step's set-up, or without a domain.
    pub fn box_stress(&self) -> Option<BoxStress> {
        let volume = self.box_extent()?.element_product();
        if !self.phase.is_set_up() {
            return None;
        }
        let mut contact = DMat3::ZERO;
        self.for_each_pair_contact(|pc| contact += outer(pc.force.force, pc.separation));
        Some(BoxStress { contact: contact / volume, kinetic: self.kinetic_stress() / volume })
    }

    /// The domain's edge lengths (m), a sheared box's gradient length as it is now.
    fn box_extent(&self) -> Option<DVec3> {
        let domain = self.config.domain?;
        let per = self.neighbors.periodic().as_of(self.time);
        let mut extent = domain.max - domain.min;
        if let Some(s) = per.shear {
            extent[s.gradient] = per.len[s.gradient];
        }
        Some(extent)
    }

    /// Σ m v′ ⊗ v′ over the free particles (J), v′ as [`BoxStress`] defines it.
    fn kinetic_stress(&self) -> DMat3 {
        let p = &self.particles;
        let n = self.owned_count();
        let free = || (0..n).filter(|&i| !p.fixed[i]);
        let mass: f64 = free().map(|i| p.mass[i]).sum();
        if mass <= 0.0 {
            return DMat3::ZERO;
        }
        let mean_v = free().map(|i| p.mass[i] * p.velocity[i]).sum::<DVec3>() / mass;
        let mean_x = free().map(|i| p.mass[i] * p.position[i]).sum::<DVec3>() / mass;
        let shear = self.config.shear;
        free().fold(DMat3::ZERO, |acc, i| {
            let mut v = p.velocity[i] - mean_v;
            if let Some(s) = shear {
                v[s.flow] -= s.rate * (p.position[i][s.gradient] - mean_x[s.gradient]);
            }
            acc + p.mass[i] * outer(v, v)
        })
    }

    /// How the sheared box flows now; `None` without Lees–Edwards shear or before set-up.
    pub fn shear_flow(&self) -> Option<ShearFlow> {
        let s = self.config.shear?;
        let stress = self.box_stress()?;
        let (f, g) = (s.flow, s.gradient);
        let shear_stress = -s.rate.signum() * 0.5 * (stress.component(f, g) + stress.component(g, f));
        let normal_stress = stress.component(g, g);
        let p = &self.particles;
        let n = self.owned_count();
        let diameter = (0..n).map(|i| 2.0 * p.radius[i]).sum::<f64>() / n as f64;
        let volume: f64 = (0..n).map(|i| 4.0 / 3.0 * std::f64::consts::PI * p.radius[i].powi(3)).sum();
        let density = p.mass[..n].iter().sum::<f64>() / volume;
        let extent = self.box_extent()?;
        Some(ShearFlow {
            shear_stress,
            normal_stress,
            friction: shear_stress / normal_stress,
            inertial_number: s.rate.abs() * diameter / (normal_stress / density).sqrt(),
            solid_fraction: volume / extent.element_product(),
            gradient_length: extent[g],
        })
    }
}

/// a ⊗ b: the matrix whose column k is a bₖ (element (r, k) is a_r b_k).
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}
