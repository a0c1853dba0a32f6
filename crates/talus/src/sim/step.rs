//! The step pipeline ([`Simulation::advance`]): velocity Verlet's opening pass (closing kick,
//! half kick, drift), the neighbour build when due (removals, reordering), the force stage,
//! the closing half kick, the pours due; and a run of steps.

use glam::DVec3;
use std::time::Instant;

use crate::error::{Result, TalusError};
use crate::insert::NewParticle;
use crate::integrate::{self, OpenPass, Opened};
use crate::timestep::SAFETY_FRACTION;

use super::phase::Phase;
use super::Simulation;

/// Systems of at least this many particles are reordered by cell every [`REORDER_EVERY`]-th
/// neighbour build (particle indices then change; stable ids never do).
pub const REORDER_MIN: usize = 1024;

/// See [`REORDER_MIN`].
pub const REORDER_EVERY: u64 = 16;

impl Simulation {
    /// Builds the pair table, checks the time step and evaluates the initial forces. Called
    /// by the first [`Simulation::step`] (and again after particles or walls are added); call
    /// it directly to inspect contacts or the time-step check before stepping.
    pub fn setup(&mut self) -> Result<()> {
        self.ensure_table()?;
        if self.phase.is_set_up() {
            return Ok(());
        }
        self.check_time_step()?;
        // Grains still to pour count for the automatic skin and the cohesion range.
        let r_max = self.pours.iter().map(|p| p.sizes.max_radius()).fold(self.particles.max_radius(), f64::max);
        let skin = match self.neighbors.skin() {
            // Automatic skin: a saved state's, else a quarter of the largest radius.
            0.0 => self.config.skin.or(self.inherited.as_ref().and_then(|h| h.skin())).unwrap_or(0.25 * r_max),
            skin => skin,
        };
        let table = self.table.as_ref().expect("table built");
        let (range, full_history) = (table.max_reach(r_max), table.needs_full_history());
        let periodic = self.periodic_box(r_max, skin, range)?;
        self.neighbors.configure(skin, range, periodic, full_history);
        if let Some(inherited) = self.inherited.take() {
            return self.set_up_inherited(inherited);
        }
        self.neighbors.invalidate();
        self.rebuild_neighbors()?;
        // Initial forces: like LAMMPS's setup, evaluate without advancing the history.
        self.force_stage(false, false)?;
        self.close_clumps(false)?;
        self.phase = Phase::Ready;
        Ok(())
    }

    /// Refuses a time step above [`SAFETY_FRACTION`] of the critical one (unless allowed).
    fn check_time_step(&mut self) -> Result<()> {
        if let Some(c) = self.critical_step()? {
            let max = SAFETY_FRACTION * c.dt;
            if self.config.dt > max && !self.config.allow_unstable_dt {
                return Err(TalusError::UnstableTimestep {
                    dt: self.config.dt,
                    critical: c.dt,
                    fraction: SAFETY_FRACTION,
                    max,
                    limiter: c.limiter,
                });
            }
        }
        Ok(())
    }

    /// Advances one time step with velocity Verlet.
    pub fn step(&mut self) -> Result<()> {
        self.advance(false)
    }

    /// Advances `n` steps, stopping at the first error.
    pub fn run(&mut self, n: u64) -> Result<()> {
        self.in_team(|sim| {
            for s in 0..n {
                sim.advance(s + 1 < n)?;
            }
            // Ready, or Stale where the last step's pours added particles (or no step ran).
            debug_assert!(!sim.phase.is_mid_run(), "a run ends with its last step closed: {:?}", sim.phase);
            debug_assert!(!sim.clumps_close_pending, "a run ends with its clumps closed");
            Ok(())
        })
    }

    /// One step. With `defer` (every step of a [`Simulation::run`] but its last), what is
    /// left of the step after its forces may be left to the next one ([`Phase`]): the closing
    /// half kick, or the next step's whole opening pass, fused into the force stage. A step
    /// that pours closes at once.
    pub(super) fn advance(&mut self, defer: bool) -> Result<()> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if self.share.partitioned {
            return Err(TalusError::Setup(
                "this simulation is one share of a distributed run: it steps with its driver (talus-mpi)".into(),
            ));
        }
        self.setup()?;
        self.inherited_forces = None;
        // 1. Open: closing kick (when deferred), half kick, drift; the clock advances.
        let rebuild = match std::mem::replace(&mut self.phase, Phase::Ready) {
            Phase::Opened(found) => self.finish_open(found)?,
            Phase::KickPending => self.open_pass(true)?,
            Phase::Ready | Phase::Stale => self.open_pass(false)?,
        };
        // The clumps' opening (after the last step's close when that was left to it): their
        // members, which the spheres' pass left alone, placed.
        let closing = std::mem::take(&mut self.clumps_close_pending);
        let rebuild = self.open_clumps(closing)? || rebuild;
        // 2. The neighbour list, when a particle or a wall moved far enough.
        if rebuild {
            self.rebuild_neighbors()?;
        }
        // 3. Forces, fused with the next step's opening when it follows at once (no pour due,
        // no clump: the bodies read their members' forces from the particles' arrays).
        let next_follows = defer && !self.pours_due();
        // A box servo measures the stress of the positions the forces were evaluated at.
        let fuse = next_follows && self.clumps.is_empty() && self.box_servo.is_none();
        let opened = self.force_stage(true, fuse)?;
        self.steer_own_servos()?;
        // 4. Close: the half kick now, or left to the next step; the clumps' likewise.
        self.phase = match opened {
            Some(found) => Phase::Opened(found),
            None if next_follows => Phase::KickPending,
            None => {
                self.close_step()?;
                Phase::Ready
            }
        };
        if next_follows && !self.clumps.is_empty() {
            self.clumps_close_pending = true;
        } else {
            self.close_clumps(true)?;
        }
        // 5. Pours, felt from the next step on.
        if !self.pours.is_empty() {
            self.run_pours()?;
        }
        Ok(())
    }

    /// The opening pass of a step over the owned particles (the deferred closing kick when
    /// `closing`, the half kick, the drift); the clock advances. True when the neighbour list
    /// must be rebuilt (a particle moved half the skin, or a wall moved).
    pub(crate) fn open_pass(&mut self, closing: bool) -> Result<bool> {
        let dt = self.config.dt;
        let t0 = Instant::now();
        let limit = self.move_limit();
        let pass =
            OpenPass { half_dt: 0.5 * dt, dt, closing, max_move2: limit * limit, rotate: self.config.orientation };
        let n = self.owned_count();
        let found = integrate::open_step(
            &mut self.particles,
            n,
            &pass,
            self.neighbors.reference_positions(),
            self.pool.as_deref(),
        );
        self.timers.integrate += t0.elapsed();
        self.finish_open(found)
    }

    /// How far a particle may move from its place at the last build before the list is rebuilt,
    /// for the positions one step on: half the skin, less half what the sliding images of a
    /// sheared box moved by then (a pair across the faces moves apart by both grains'
    /// displacements and the slide; [`NeighborList::needs_rebuild`] rebuilds before the slide
    /// reaches half the skin).
    pub(super) fn move_limit(&self) -> f64 {
        let nl = &self.neighbors;
        let slid = nl.periodic().slid(nl.slide_mark(), self.time + self.config.dt);
        (0.5 * (nl.skin() - slid)).max(0.0)
    }

    /// After an opening pass: fails on a non-finite particle, advances the clock, and says
    /// whether the neighbour list must be rebuilt.
    fn finish_open(&mut self, found: Opened) -> Result<bool> {
        if let Some(i) = found.non_finite {
            return self.fail(i, "position or velocity is not finite".into());
        }
        self.time += self.config.dt;
        self.step += 1;
        Ok(found.moved_far || self.neighbors.needs_rebuild(&self.particles, &self.walls, self.time))
    }

    /// The closing half kick of the current step.
    pub(super) fn close_step(&mut self) -> Result<()> {
        let t0 = Instant::now();
        let n = self.owned_count();
        let bad = integrate::kick(&mut self.particles, n, 0.5 * self.config.dt, self.pool.as_deref());
        self.timers.integrate += t0.elapsed();
        match bad {
            Some(i) => self.fail(i, "velocity is not finite".into()),
            None => Ok(()),
        }
    }

    /// Rebuilds the neighbour list: positions wrapped into a periodic box, the particles that
    /// left removed, a large system reordered every [`REORDER_EVERY`]-th build, the histories
    /// carried over.
    pub(super) fn rebuild_neighbors(&mut self) -> Result<()> {
        let t0 = Instant::now();
        self.wrap_periodic();
        let escaped =
            if self.config.domain.is_some() || !self.removal.outlets.is_empty() { self.escaped()? } else { None };
        let keep = super::removal::kept_by_both(escaped, self.removal.requested.take(), self.particles.len());
        // The schedule of reorders depends only on the build count, so it is the same in a
        // restarted run.
        let reorder = self.particles.len() >= REORDER_MIN && self.neighbors.rebuilds() % REORDER_EVERY == 0;
        self.neighbors.set_parallel(self.pool.is_some());
        if keep.is_some() || reorder {
            // Indices change: particle i becomes new_of_old[i] (removed: u32::MAX), and the
            // histories are renumbered with it.
            let new_of_old = self.renumber(keep, reorder);
            let (nl, p, w, t) = (&mut self.neighbors, &self.particles, &self.walls, self.time);
            match &self.pool {
                Some(pool) => pool.install(|| nl.rebuild_remapped(p, w, t, &new_of_old)),
                None => nl.rebuild_remapped(p, w, t, &new_of_old),
            }
        } else {
            // Indices unchanged (particles at most appended): carry it over by index.
            let (nl, p, w, t) = (&mut self.neighbors, &self.particles, &self.walls, self.time);
            match &self.pool {
                Some(pool) => pool.install(|| nl.rebuild_keeping_indices(p, w, t)),
                None => nl.rebuild_keeping_indices(p, w, t),
            }
        }
        self.timers.neighbor += t0.elapsed();
        Ok(())
    }

    /// Every position into the periodic box (positions wrap only at builds).
    fn wrap_periodic(&mut self) {
        let per = *self.neighbors.periodic();
        if per.shear.is_some() {
            // Across sheared faces a grain becomes its sliding image: velocity too.
            let now = per.at(self.time);
            let p = &mut self.particles;
            let wrap = |(x, v): (&mut DVec3, &mut DVec3)| (*x, *v) = per.wrap_moving(*x, *v, &now);
            match &self.pool {
                Some(_) => {
                    use rayon::prelude::*;
                    p.position.par_iter_mut().zip(p.velocity.par_iter_mut()).with_min_len(4096).for_each(wrap);
                }
                None => p.position.iter_mut().zip(&mut p.velocity).for_each(wrap),
            }
        } else if per.any() {
            let wrap = |xs: &mut [DVec3]| xs.iter_mut().for_each(|x| *x = per.wrap(*x));
            match &self.pool {
                Some(_) => {
                    use rayon::prelude::*;
                    self.particles.position.par_chunks_mut(4096).for_each(wrap);
                }
                None => wrap(&mut self.particles.position),
            }
        }
        // A clump's members keep to its shape: the body's centre wrapped, each member at the
        // image that keeps it in the box.
        if per.any() && !self.clumps.is_empty() {
            self.clumps.wrap(&per, &mut self.particles);
        }
    }

    /// Removes the particles not in `keep` and, with `reorder`, sorts the rest by cell;
    /// returns where each particle went (`u32::MAX`: removed).
    fn renumber(&mut self, keep: Option<Vec<bool>>, reorder: bool) -> Vec<u32> {
        let mut new_of_old: Vec<u32> = (0..self.particles.len() as u32).collect();
        if let Some(keep) = keep {
            let mut k = 0;
            for (i, m) in new_of_old.iter_mut().enumerate() {
                *m = if keep[i] { k } else { u32::MAX };
                k += keep[i] as u32;
            }
            self.particles.retain(&keep);
        }
        if reorder {
            let new_of_kept = self.sort_by_cell();
            for m in new_of_old.iter_mut().filter(|m| **m != u32::MAX) {
                *m = new_of_kept[*m as usize];
            }
        }
        self.clumps.renumber(&new_of_old, &mut self.particles);
        new_of_old
    }

    /// Sorts the particles cell by cell for locality (see [`REORDER_EVERY`]) and returns
    /// where each went: particle i is now `new_of_old[i]`.
    pub(crate) fn sort_by_cell(&mut self) -> Vec<u32> {
        let cell = 2.0 * self.particles.max_radius() + self.neighbors.skin() + self.neighbors.range();
        let order = crate::neighbor::spatial_order(&self.particles, cell, self.neighbors.periodic());
        let mut new_of_old = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_of_old[o as usize] = k as u32;
        }
        self.particles.permute(&order);
        new_of_old
    }

    /// Runs the pours whose batch is due now.
    pub(crate) fn run_due_pours(&mut self) -> Result<()> {
        if self.pours.is_empty() {
            return Ok(());
        }
        self.run_pours()
    }

    /// Runs the pours whose batch is due; the new particles are felt from the next step on.
    fn run_pours(&mut self) -> Result<()> {
        let r_max = self.particles.max_radius();
        let new = self.pour_grains(r_max, |p, lo, hi| {
            (0..p.len())
                .filter(|&i| p.position[i].cmpge(lo).all() && p.position[i].cmple(hi).all())
                .map(|i| NewParticle { position: p.position[i], radius: p.radius[i] })
                .collect()
        })?;
        if !new.particles.is_empty() {
            // The next step re-checks the time step and re-evaluates forces (history untouched).
            self.add_grains(&new)?;
        }
        Ok(())
    }

    /// True when some pour has a batch due now (see [`Simulation::run_pours`]).
    fn pours_due(&self) -> bool {
        self.pours.iter().any(|p| p.is_due(self.time))
    }

    /// Runs `f` on one of the simulation's worker threads (directly when serial). A loop of
    /// steps inside it hands no work between threads at every stage: the thread that runs
    /// the loop takes its share of each parallel stage at once, the others join as they wake
    /// (a sleeping core can take a long time to wake on a virtual machine).
    pub fn in_pool<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        match self.pool.clone() {
            Some(pool) => pool.install(|| f(self)),
            None => f(self),
        }
    }

    /// [`Simulation::in_pool`], with the pool's other threads kept awake for the stages of
    /// `f` ([`crate::parallel::Team`]): for a run of steps, not for work between them (output,
    /// a GPU's turn), during which the other threads would spin.
    fn in_team<R: Send>(&mut self, f: impl FnOnce(&mut Simulation) -> R + Send) -> R {
        match self.pool.clone() {
            Some(pool) => crate::parallel::Team::lead(&pool, || f(self)),
            None => f(self),
        }
    }

    /// Stops the simulation for good: particle `i` (by index) broke it for `reason`.
    pub(super) fn fail<T>(&mut self, i: usize, reason: String) -> Result<T> {
        let e = TalusError::BlowUp { step: self.step, time: self.time, particle_id: self.particles.id[i], reason };
        self.failed = Some(e.clone());
        Err(e)
    }
}
