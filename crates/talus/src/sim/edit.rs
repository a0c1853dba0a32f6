//! What a driver (a script, a coupled solver) changes between steps: a particle's place,
//! particles taken out, a wall moved or set moving at another speed. Each change is felt from
//! the next step on, whose forces are evaluated anew at the changed state.

use glam::DVec3;

use crate::error::{finite_vector, Result, TalusError};

use super::Simulation;

impl Simulation {
    /// Moves the particle at index `i` to `x` (m). Clump members move with their body only.
    pub fn set_position(&mut self, i: usize, x: DVec3) -> Result<()> {
        let id = self.editable(i)?;
        if self.particles.body_of(i).is_some() {
            return Err(TalusError::Setup(format!("particle {id} is a member of a clump: it moves with its body")));
        }
        finite_vector(&format!("particle {id}"), "position", x)?;
        self.particles.position[i] = x;
        self.neighbors.invalidate();
        self.invalidate();
        Ok(())
    }

    /// Takes the particles with these stable ids out of the simulation (their contact
    /// histories go with them); returns how many went. Unknown ids, and members of clumps
    /// (a body goes whole or not at all), are refused before anything is removed.
    pub fn remove_particles(&mut self, ids: &[u64]) -> Result<usize> {
        let n = self.owned_count();
        let index: rustc_hash::FxHashMap<u64, usize> =
            self.particles.ids()[..n].iter().enumerate().map(|(i, &id)| (id, i)).collect();
        let mut keep = vec![true; self.particles.len()];
        for &id in ids {
            let Some(&i) = index.get(&id) else {
                return Err(TalusError::Setup(format!("there is no particle with id {id} to remove")));
            };
            if self.particles.body_of(i).is_some() {
                return Err(TalusError::Setup(format!(
                    "particle {id} is a member of a clump: it cannot be removed alone"
                )));
            }
            keep[i] = false;
        }
        let gone = keep.iter().filter(|k| !**k).count();
        if gone == 0 {
            return Ok(0);
        }
        // Taken out by a neighbour build, which renumbers the histories with them: the one
        // of the setup below, so that the arrays no longer hold them when this returns.
        let len = self.particles.len();
        self.removal.requested = super::removal::kept_by_both(self.removal.requested.take(), Some(keep), len);
        self.neighbors.invalidate();
        self.invalidate();
        self.setup()?;
        Ok(gone)
    }

    /// Moves wall `w` by `d` (m) at once (its motion, if any, goes on from the new place).
    pub fn move_wall(&mut self, w: usize, d: DVec3) -> Result<()> {
        self.steerable_wall(w)?;
        finite_vector(&format!("wall {w}"), "displacement", d)?;
        self.walls[w].translate(d);
        self.walls_moved();
        Ok(())
    }

    /// Sets wall `w`'s translational velocity (m/s) from now on; it goes on from where it
    /// stands (its vibration and rotation, if any, unchanged).
    pub fn set_wall_velocity(&mut self, w: usize, v: DVec3) -> Result<()> {
        self.steerable_wall(w)?;
        finite_vector(&format!("wall {w}"), "velocity", v)?;
        let wall = &mut self.walls[w];
        // x(t) = c + v t + …: where it stands now with the old velocity it stands with the new.
        let jump = (wall.motion.velocity - v) * self.time;
        wall.motion.velocity = v;
        wall.translate(jump);
        self.walls_moved();
        Ok(())
    }

    /// The stable id of the owned particle at index `i`, or the error for an index past them.
    fn editable(&self, i: usize) -> Result<u64> {
        match self.particles.ids()[..self.owned_count()].get(i) {
            Some(&id) => Ok(id),
            None => {
                Err(TalusError::Setup(format!("there is no particle at index {i} (there are {})", self.owned_count())))
            }
        }
    }

    /// Refuses a wall that does not exist, or one a servo steers.
    fn steerable_wall(&self, w: usize) -> Result<()> {
        match self.walls.get(w) {
            None => Err(TalusError::Setup(format!("there is no wall {w} (there are {})", self.walls.len()))),
            Some(wall) if wall.servo.is_some() => {
                Err(TalusError::Setup(format!("wall {w} is a servo wall: its servo moves it")))
            }
            Some(_) => Ok(()),
        }
    }

    /// After a wall moved other than by its motion: the list and the forces anew.
    fn walls_moved(&mut self) {
        self.neighbors.invalidate();
        self.invalidate();
    }
}
