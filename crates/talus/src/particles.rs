//! Particle storage: structure of arrays with dense indices `0..n` and a stable id per grain.
//!
//! Indices may change (reordering for locality, deletion); the stable `id` does not, and is
//! what outputs and contact history key on.

use glam::{DQuat, DVec3};

/// Moment of inertia factor of a solid sphere, I = 2/5 m r².
pub const SPHERE_INERTIA_FACTOR: f64 = 0.4;

/// All particles of a simulation, one array per field.
#[derive(Debug, Clone, Default)]
pub struct Particles {
    pub(crate) id: Vec<u64>,
    pub(crate) position: Vec<DVec3>,
    pub(crate) velocity: Vec<DVec3>,
    pub(crate) omega: Vec<DVec3>,
    pub(crate) orientation: Vec<DQuat>,
    pub(crate) force: Vec<DVec3>,
    pub(crate) torque: Vec<DVec3>,
    pub(crate) radius: Vec<f64>,
    pub(crate) mass: Vec<f64>,
    pub(crate) inv_mass: Vec<f64>,
    pub(crate) inv_inertia: Vec<f64>,
    pub(crate) material: Vec<u32>,
    pub(crate) fixed: Vec<bool>,
    /// The clump each particle belongs to ([`FREE`]: none); empty while there are no clumps,
    /// so that a run of spheres carries nothing of it.
    pub(crate) body: Vec<u32>,
    /// Forces (N) and torques (N m) set from outside the engine (a fluid's drag in a coupled
    /// run: [`crate::Simulation::set_external_forces`]), added to every force evaluation;
    /// empty while none were set, so that a run without them carries nothing of them.
    pub(crate) external_force: Vec<DVec3>,
    pub(crate) external_torque: Vec<DVec3>,
}

/// The body index of a particle that belongs to no clump.
pub const FREE: u32 = u32::MAX;

impl Particles {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.id.len()
    }
    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }
    /// Stable ids.
    pub fn ids(&self) -> &[u64] {
        &self.id
    }
    /// Centres (m).
    pub fn positions(&self) -> &[DVec3] {
        &self.position
    }
    /// Velocities (m/s).
    pub fn velocities(&self) -> &[DVec3] {
        &self.velocity
    }
    /// Angular velocities (rad/s).
    pub fn angular_velocities(&self) -> &[DVec3] {
        &self.omega
    }
    /// Orientations as unit quaternions (body to world).
    pub fn orientations(&self) -> &[DQuat] {
        &self.orientation
    }
    /// Forces of the last force evaluation, gravity included (N), as they stand after every
    /// `Simulation::step` and `Simulation::run` (between the steps of one run the engine may
    /// keep them in a scratch of its own; a run that fails may leave those of an earlier step).
    pub fn forces(&self) -> &[DVec3] {
        &self.force
    }
    /// Torques of the last force evaluation (N m).
    pub fn torques(&self) -> &[DVec3] {
        &self.torque
    }
    /// Radii (m).
    pub fn radii(&self) -> &[f64] {
        &self.radius
    }
    /// Masses (kg).
    pub fn masses(&self) -> &[f64] {
        &self.mass
    }
    /// Material indices.
    pub fn materials(&self) -> &[u32] {
        &self.material
    }
    /// Fixed (frozen) flags: a fixed particle is never moved by forces.
    pub fn fixed(&self) -> &[bool] {
        &self.fixed
    }
    /// The external forces (N) and torques (N m) held on the particles, when any were set
    /// (see [`crate::Simulation::set_external_forces`]).
    pub fn external(&self) -> Option<(&[DVec3], &[DVec3])> {
        (!self.external_force.is_empty()).then_some((&self.external_force, &self.external_torque))
    }

    /// The clump particle `i` is a member of, if any.
    pub fn body_of(&self, i: usize) -> Option<u32> {
        self.body.get(i).copied().filter(|&b| b != FREE)
    }

    /// Makes particle `i` a member of clump `body`: it carries the body's `mass` in its
    /// contacts (the effective mass of their damping, and (2/5)·mass·r² the inertia of their
    /// rolling damping), and its velocity is the body's to set (inverse mass zero: the
    /// spheres' kicks add nothing to it; whatever the spheres' pass does to its position,
    /// spin and orientation, the body places it again before they are read).
    pub(crate) fn set_member(&mut self, i: usize, body: u32, mass: f64) {
        if self.body.len() < self.len() {
            self.body.resize(self.len(), FREE);
        }
        self.body[i] = body;
        self.carry_mass(i, mass);
        self.inv_mass[i] = 0.0;
    }

    /// Gives particle `i` the `mass` its contacts see (a clump member's is its body's): the
    /// effective mass of their damping and (2/5)·mass·r² the inertia of their rolling
    /// damping. For a sphere's own mass this changes nothing.
    pub(crate) fn carry_mass(&mut self, i: usize, mass: f64) {
        self.mass[i] = mass;
        self.inv_inertia[i] = 1.0 / (SPHERE_INERTIA_FACTOR * mass * self.radius[i] * self.radius[i]);
    }

    /// Index of the particle with stable id `id` (linear search).
    pub fn index_of(&self, id: u64) -> Option<usize> {
        self.id.iter().position(|&x| x == id)
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn push(
        &mut self,
        id: u64,
        x: DVec3,
        v: DVec3,
        w: DVec3,
        r: f64,
        density: f64,
        material: u32,
        fixed: bool,
    ) {
        let mass = sphere_mass(density, r);
        self.id.push(id);
        self.position.push(x);
        self.velocity.push(v);
        self.omega.push(w);
        self.orientation.push(DQuat::IDENTITY);
        self.force.push(DVec3::ZERO);
        self.torque.push(DVec3::ZERO);
        self.radius.push(r);
        self.mass.push(mass);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia.push(1.0 / (SPHERE_INERTIA_FACTOR * mass * r * r));
        self.material.push(material);
        self.fixed.push(fixed);
        if !self.body.is_empty() {
            self.body.push(FREE);
        }
        if !self.external_force.is_empty() {
            self.external_force.push(DVec3::ZERO);
            self.external_torque.push(DVec3::ZERO);
        }
    }

    /// Reorders the particles: the new particle k is the old particle `order[k]`.
    pub(crate) fn permute(&mut self, order: &[u32]) {
        // A gather into a new array each (a reorder comes every 16th build): permuted in
        // place, cycle by cycle, each step waits for the load of the last, and 1.02×10⁶
        // spheres took 0.43–0.55 s against 0.08–0.14 s.
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[u32]) {
            let new: Vec<T> = order.iter().map(|&i| v[i as usize]).collect();
            *v = new;
        }
        apply(&mut self.id, order);
        apply(&mut self.position, order);
        apply(&mut self.velocity, order);
        apply(&mut self.omega, order);
        apply(&mut self.orientation, order);
        apply(&mut self.force, order);
        apply(&mut self.torque, order);
        apply(&mut self.radius, order);
        apply(&mut self.mass, order);
        apply(&mut self.inv_mass, order);
        apply(&mut self.inv_inertia, order);
        apply(&mut self.material, order);
        apply(&mut self.fixed, order);
        if !self.body.is_empty() {
            apply(&mut self.body, order);
        }
        if !self.external_force.is_empty() {
            apply(&mut self.external_force, order);
            apply(&mut self.external_torque, order);
        }
    }

    /// Keeps the particles for which `keep(i)` is true, in their order; returns how many went.
    pub(crate) fn retain(&mut self, keep: &[bool]) -> usize {
        fn compact<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        let before = self.len();
        compact(&mut self.id, keep);
        compact(&mut self.position, keep);
        compact(&mut self.velocity, keep);
        compact(&mut self.omega, keep);
        compact(&mut self.orientation, keep);
        compact(&mut self.force, keep);
        compact(&mut self.torque, keep);
        compact(&mut self.radius, keep);
        compact(&mut self.mass, keep);
        compact(&mut self.inv_mass, keep);
        compact(&mut self.inv_inertia, keep);
        compact(&mut self.material, keep);
        compact(&mut self.fixed, keep);
        if !self.body.is_empty() {
            compact(&mut self.body, keep);
        }
        if !self.external_force.is_empty() {
            compact(&mut self.external_force, keep);
            compact(&mut self.external_torque, keep);
        }
        before - self.len()
    }

    /// Heap bytes held by the arrays (their capacities).
    pub(crate) fn heap_bytes(&self) -> usize {
        use crate::util::heap_bytes as held;
        held(&self.id)
            + held(&self.position)
            + held(&self.velocity)
            + held(&self.omega)
            + held(&self.orientation)
            + held(&self.force)
            + held(&self.torque)
            + held(&self.radius)
            + held(&self.mass)
            + held(&self.inv_mass)
            + held(&self.inv_inertia)
            + held(&self.material)
            + held(&self.fixed)
            + held(&self.body)
            + held(&self.external_force)
            + held(&self.external_torque)
    }

    /// Largest radius, 0 when empty.
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }
}

/// The mass of a sphere of `density` (kg/m³) and radius `r` (m): ρ 4/3 π r³, in the one order
/// of operations every backend and output uses, so that a particle's mass has the same bits
/// wherever it is computed.
pub fn sphere_mass(density: f64, r: f64) -> f64 {
    density * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permute_moves_every_array_alike() {
        // Cycles of every length, fixed points and one long cycle, in one permutation.
        let n = 300;
        let mut order: Vec<u32> = (0..n as u32).collect();
        order[..7].rotate_left(3);
        order[10..12].swap(0, 1);
        order[50..250].reverse();
        order[250..].rotate_right(17);
        let mut p = Particles::default();
        for i in 0..n {
            let x = DVec3::new(i as f64, 2.0 * i as f64, -(i as f64));
            p.push(i as u64 * 7, x, -x, 0.5 * x, 1.0 + i as f64, 1000.0 + i as f64, (i % 3) as u32, i % 5 == 0);
        }
        let before = p.clone();
        p.permute(&order);
        for (k, &o) in order.iter().enumerate() {
            let o = o as usize;
            assert_eq!(p.id[k], before.id[o]);
            assert_eq!(p.position[k], before.position[o]);
            assert_eq!(p.velocity[k], before.velocity[o]);
            assert_eq!(p.omega[k], before.omega[o]);
            assert_eq!(p.radius[k], before.radius[o]);
            assert_eq!(p.mass[k], before.mass[o]);
            assert_eq!(p.inv_mass[k], before.inv_mass[o]);
            assert_eq!(p.inv_inertia[k], before.inv_inertia[o]);
            assert_eq!(p.material[k], before.material[o]);
            assert_eq!(p.fixed[k], before.fixed[o]);
        }
    }
}
