//! What the contact kernels read of the particles, and the contact inputs built from it.

use glam::DVec3;

use crate::contact::ContactInput;
use crate::parallel::Shared;
use crate::particles::Particles;
use crate::wall::WallContact;

/// The contact input of pair (i, j) with unit normal `n` (from j to i) and `overlap`, and the
/// lever arms aᵢ, aⱼ; j's image moves `image_velocity` faster than j (zero but across sheared
/// periodic faces, [`crate::boundary::Image::of_moving`]). Both forces act at one point, the
/// middle of the overlap (or gap), at −aᵢn from i and +aⱼn from j, so that the torques
/// conserve angular momentum exactly.
#[inline(always)]
pub(super) fn pair_input<B: Bodies>(
    p: &B,
    i: usize,
    j: usize,
    n: DVec3,
    overlap: f64,
    rolling: bool,
    image_velocity: DVec3,
) -> (ContactInput, f64, f64) {
    let (ri, rj) = (p.radius(i), p.radius(j));
    let (ai, aj) = (ri - 0.5 * overlap, rj - 0.5 * overlap);
    let (wi, wj) = (p.omega(i), p.omega(j));
    let vj = image_velocity_of(p.velocity(j), image_velocity);
    let c = ContactInput {
        n,
        overlap,
        r1: ri,
        r2: rj,
        r_eff: ri * rj / (ri + rj),
        m_eff: effective_mass(p.mass(i), p.fixed(i), p.mass(j), p.fixed(j)),
        v_rel: p.velocity(i) - vj - (ai * wi + aj * wj).cross(n),
        w_rel: wi - wj,
        rolling_inertia: if rolling { rolling_inertia(p, i, Some(j)) } else { 0.0 },
    };
    (c, ai, aj)
}

/// The velocity of a partner moving at `v` as its periodic image that moves `w` faster sees
/// it; `v` itself where `w` is zero (adding a zero would turn −0 into +0, and the same pair
/// would differ in its last bit between the lanes and the general kernel, which both call this).
#[inline(always)]
pub(super) fn image_velocity_of(v: DVec3, w: DVec3) -> DVec3 {
    if w != DVec3::ZERO {
        v + w
    } else {
        v
    }
}

/// The contact input of particle i against the wall contact `wc` (a wall spinning at
/// `wall_omega`), and the lever arm.
#[inline]
pub(super) fn wall_input(
    p: &Particles,
    i: usize,
    wc: &WallContact,
    wall_omega: DVec3,
    overlap: f64,
) -> (ContactInput, f64) {
    let ri = p.radius[i];
    let ai = ri - 0.5 * overlap;
    let n = wc.normal;
    let c = ContactInput {
        n,
        overlap,
        r1: ri,
        r2: f64::INFINITY,
        r_eff: ri,
        m_eff: p.mass[i],
        v_rel: p.velocity[i] - (ai * p.omega[i]).cross(n) - wc.velocity,
        w_rel: p.omega[i] - wall_omega,
        rolling_inertia: rolling_inertia(p, i, None),
    };
    (c, ai)
}

/// I_r = [1/(I₁ + m₁r₁²) + 1/(I₂ + m₂r₂²)]⁻¹ (Ai et al., Powder Technol. 206 (2011) 269), the
/// inertia of rolling without slip; a fixed body or a wall contributes nothing.
#[inline]
pub(super) fn rolling_inertia<B: Bodies>(p: &B, i: usize, j: Option<usize>) -> f64 {
    let inv = |k: usize| {
        if p.fixed(k) {
            0.0
        } else {
            1.0 / (1.0 / p.inv_inertia(k) + p.mass(k) * p.radius(k) * p.radius(k))
        }
    };
    let s = inv(i) + j.map_or(0.0, inv);
    if s > 0.0 {
        1.0 / s
    } else {
        f64::INFINITY
    }
}

/// What the contact kernels read of the particles, by index: [`Particles`] itself, or the
/// force stage's [`PairState`]. Radii, masses, fixed flags, materials and inverse inertias are
/// plain slices in both ([`Props`]); velocities and spins are read as each stores them.
pub(crate) trait Bodies {
    fn props(&self) -> Props<'_>;
    fn velocity(&self, i: usize) -> DVec3;
    fn omega(&self, i: usize) -> DVec3;
    #[inline(always)]
    fn radius(&self, i: usize) -> f64 {
        self.props().radius[i]
    }
    #[inline(always)]
    fn mass(&self, i: usize) -> f64 {
        self.props().mass[i]
    }
    #[inline(always)]
    fn fixed(&self, i: usize) -> bool {
        self.props().fixed[i]
    }
    #[inline(always)]
    fn material(&self, i: usize) -> u32 {
        self.props().material[i]
    }
    #[inline(always)]
    fn inv_inertia(&self, i: usize) -> f64 {
        self.props().inv_inertia[i]
    }
}

/// The particle properties no stage of a step changes.
#[derive(Clone, Copy)]
pub(crate) struct Props<'a> {
    pub radius: &'a [f64],
    pub mass: &'a [f64],
    pub fixed: &'a [bool],
    pub material: &'a [u32],
    pub inv_inertia: &'a [f64],
}

impl Bodies for Particles {
    #[inline(always)]
    fn props(&self) -> Props<'_> {
        let Particles { radius, mass, fixed, material, inv_inertia, .. } = self;
        Props { radius, mass, fixed, material, inv_inertia }
    }
    #[inline(always)]
    fn velocity(&self, i: usize) -> DVec3 {
        self.velocity[i]
    }
    #[inline(always)]
    fn omega(&self, i: usize) -> DVec3 {
        self.omega[i]
    }
}

/// The particles as the force stage reads them while it opens blocks of them for the next
/// step: positions, velocities and spins as [`Shared`] cells (a block's are written by its
/// opening pass while later blocks' pair passes read theirs), the rest plain slices that
/// nothing writes during the stage.
pub(crate) struct PairState<'a> {
    pub position: &'a [Shared<DVec3>],
    pub velocity: &'a [Shared<DVec3>],
    pub omega: &'a [Shared<DVec3>],
    pub props: Props<'a>,
}

impl Bodies for PairState<'_> {
    #[inline(always)]
    fn props(&self) -> Props<'_> {
        self.props
    }
    #[inline(always)]
    fn velocity(&self, i: usize) -> DVec3 {
        self.velocity[i].get()
    }
    #[inline(always)]
    fn omega(&self, i: usize) -> DVec3 {
        self.omega[i].get()
    }
}

/// m* = m₁m₂/(m₁+m₂); against a fixed body, the moving body's own mass (as LAMMPS
/// `fix freeze` with `gran/*` pair styles).
#[inline]
pub(super) fn effective_mass(m1: f64, fixed1: bool, m2: f64, fixed2: bool) -> f64 {
    match (fixed1, fixed2) {
        (true, false) => m2,
        (false, true) => m1,
        _ => m1 * m2 / (m1 + m2),
    }
}
