//! The force stage of a step: gravity and the pair forces ([`super::pairs`]), then the wall
//! forces ([`super::walls`]), and the check of the largest overlap.

use std::time::Instant;

use crate::error::Result;
use crate::integrate::{OpenPass, Opened};

use super::lanes;
use super::pairs::{pair_forces, PairSettings};
use super::walls::{wall_forces, WallSettings};
use super::Simulation;

impl Simulation {
    /// Every force and torque of the current state: gravity, then every particle–particle and
    /// particle–wall contact, in an order fixed by the neighbour list (deterministic for any
    /// number of threads). The histories advance by a step when `update_history`.
    ///
    /// With `open_next`, when no wall can touch a particle, the next step's opening pass (this
    /// step's deferred closing kick, the next half kick and drift) runs inside the pair stage,
    /// block by block as each block's forces are final (the same arithmetic as
    /// [`Simulation::open_pass`], with the particles still in cache); what it found is
    /// returned.
    pub(super) fn force_stage(&mut self, update_history: bool, open_next: bool) -> Result<Option<Opened>> {
        let t0 = Instant::now();
        let limit = self.move_limit();
        let fuse = open_next && self.neighbors.wall_pairs().is_empty();
        let open = fuse.then_some(OpenPass {
            half_dt: 0.5 * self.config.dt,
            dt: self.config.dt,
            closing: true,
            max_move2: limit * limit,
            rotate: self.config.orientation,
        });
        let dt_hist = if update_history { self.config.dt } else { 0.0 };
        let table = self.table.as_ref().expect("table built before forces");
        let settings = PairSettings {
            table,
            // The fast path when every particle pair has the same plain law.
            plain: if self.general_path { None } else { table.uniform_particle().and_then(lanes::Plain::of) },
            gravity: self.config.gravity,
            owned: self.particles.len() - self.share.ghosts,
            dt_hist,
            update_history,
        };
        let pool = self.pool.as_deref();
        let pairs = pair_forces(
            &mut self.particles,
            self.neighbors.for_forces(self.time),
            &settings,
            &mut self.scratch.pairs,
            open,
            pool,
        );
        let t1 = Instant::now();
        // The fused opening pass counts as integration.
        self.timers.pair_forces += t1 - t0 - pairs.open_time;
        self.timers.integrate += pairs.open_time;
        let walls = WallSettings { walls: &self.walls, table, time: self.time, dt_hist, update_history };
        let totals = (&mut self.last.wall_force[..], &mut self.last.wall_torque[..]);
        let (wall_contacts, wall_worst) = wall_forces(
            &mut self.particles,
            self.neighbors.wall_pairs_mut(),
            &walls,
            &mut self.scratch.walls,
            totals,
            pool,
        );
        // Fixed particles were zeroed by the pair stage; walls never touch them (no wall pairs).
        self.timers.wall_forces += t1.elapsed();
        let worst = pairs.found.worst.or_later(wall_worst);
        self.last.pair_contacts = pairs.found.contacts;
        self.last.contacts = pairs.found.contacts + wall_contacts;
        self.last.max_overlap_ratio = worst.ratio;
        if worst.ratio > self.config.max_overlap_fraction {
            let reason = format!(
                "overlap reached {:.3} of its radius (limit {})",
                worst.ratio, self.config.max_overlap_fraction
            );
            return self.fail(worst.particle, reason);
        }
        Ok(pairs.opened)
    }
}
