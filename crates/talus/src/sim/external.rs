//! Forces and torques applied from outside the engine: the hook of a coupling (the drag of a
//! fluid solver in CFD–DEM, a magnetic or electrostatic field), held per particle until
//! changed and added to every force evaluation after gravity and before the contacts.

use glam::DVec3;

use crate::error::{finite_vector, Result, TalusError};

use super::Simulation;

impl Simulation {
    /// Holds `forces` (N) and `torques` (N m; `None`: none) on the particles, one per
    /// particle in index order ([`crate::Particles::ids`] names them), from now until they
    /// are changed or cleared. They follow their particles through reorders and removals;
    /// fixed particles feel none; a clump's members pass theirs to the body (the torque of a
    /// member's force about the body's centre included). Checkpoints record them.
    ///
    /// The forces of the current state are updated at once, so that the next half kick uses
    /// them (velocity Verlet then integrates a force set at t as a force acting at t).
    pub fn set_external_forces(&mut self, forces: &[DVec3], torques: Option<&[DVec3]>) -> Result<()> {
        let n = self.owned_count();
        check_external("forces", forces, n, self.particles.ids())?;
        if let Some(t) = torques {
            check_external("torques", t, n, self.particles.ids())?;
        }
        self.make_external_room();
        for (i, f) in forces.iter().enumerate() {
            self.hold_external(i, *f, torques.map_or(DVec3::ZERO, |t| t[i]));
        }
        self.external_changed();
        Ok(())
    }

    /// The external force (N) and torque (N m) on the particle with stable id `id`, the
    /// others' unchanged (a distributed run sets each process's particles by id). False when
    /// no owned particle has that id.
    pub fn set_external_force_of(&mut self, id: u64, force: DVec3, torque: DVec3) -> Result<bool> {
        finite_vector(&format!("external forces of particle {id}"), "force", force)?;
        finite_vector(&format!("external forces of particle {id}"), "torque", torque)?;
        let Some(i) = self.particles.ids()[..self.owned_count()].iter().position(|&x| x == id) else {
            return Ok(false);
        };
        self.make_external_room();
        self.hold_external(i, force, torque);
        self.external_changed();
        Ok(true)
    }

    /// Removes every external force and torque.
    pub fn clear_external_forces(&mut self) {
        if self.particles.external().is_some() {
            for i in 0..self.owned_count() {
                self.hold_external(i, DVec3::ZERO, DVec3::ZERO);
            }
            self.particles.external_force = Vec::new();
            self.particles.external_torque = Vec::new();
            self.external_changed();
        }
    }

    /// An external force and torque for every particle (zero where none was set; ghosts, the
    /// trailing particles of a distributed share, keep zero).
    fn make_external_room(&mut self) {
        let p = &mut self.particles;
        p.external_force.resize(p.id.len(), DVec3::ZERO);
        p.external_torque.resize(p.id.len(), DVec3::ZERO);
    }

    /// Holds force `f` and torque `t` on particle `i`, and moves the forces of the current
    /// state by the change (fixed particles feel none).
    fn hold_external(&mut self, i: usize, f: DVec3, t: DVec3) {
        let p = &mut self.particles;
        if !p.fixed[i] {
            p.force[i] += f - p.external_force[i];
            p.torque[i] += t - p.external_torque[i];
        }
        (p.external_force[i], p.external_torque[i]) = (f, t);
    }

    /// A clump's body gathers its members' forces only when it closes a step: with clumps,
    /// the next step evaluates the forces anew.
    fn external_changed(&mut self) {
        if !self.clumps.is_empty() && self.phase.is_set_up() {
            self.invalidate();
        }
    }
}

/// Refuses an array of external forces or torques of the wrong length or with a non-finite
/// component.
fn check_external(field: &'static str, v: &[DVec3], n: usize, ids: &[u64]) -> Result<()> {
    if v.len() != n {
        return Err(TalusError::InvalidParameter {
            object: "external forces".into(),
            field,
            value: (v.len() as f64).into(),
            problem: format!("there must be one per particle ({n}), in the order of the particle arrays"),
        });
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => finite_vector(&format!("external forces of particle {}", ids[i]), field, v[i]),
        None => Ok(()),
    }
}
