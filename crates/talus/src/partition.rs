//! One process's share of a distributed run: the hooks a domain-decomposition driver (the
//! `talus-mpi` crate) needs, and nothing about how the processes talk.
//!
//! A process holds the particles it *owns* followed by *ghosts*, copies of particles owned by
//! other processes that lie within interaction range of its sub-domain. Between neighbour
//! rebuilds the driver refreshes the ghosts' positions and velocities every step and hands the
//! forces the ghosts collected back to their owners (LAMMPS's forward and reverse
//! communication; Plimpton, J. Comput. Phys. 117, 1–19, 1995, §3). At a rebuild it takes the
//! owned particles out with [`Simulation::take_owned`] (their states and the contact
//! histories that go with them), sends each to its new owner, and puts the new share back
//! with [`Simulation::install`].
//!
//! Every pair is computed by exactly one process: the one that owns the pair's particle of
//! smaller id (see [`crate::neighbor::NeighborList::owned`]); that process also keeps its
//! contact history, so a history moves with the smaller-id particle. Wall contacts are
//! computed by the owner of the particle. Walls, materials, pours and outlets are the same
//! on every process.
//!
//! A step of a share is [`Simulation::begin_step`] (half kick and drift of the owned
//! particles), the driver's exchange, [`Simulation::evaluate_forces`], the driver's return of
//! ghost forces, then [`Simulation::end_step`] (closing half kick).

use glam::{DQuat, DVec3};

use super::Simulation;
use crate::checkpoint::SavedParticle;
use crate::contact::History;
use crate::error::{Result, TalusError};
use crate::insert::NewParticle;
use crate::integrate;
use crate::neighbor::WallSlots;
use crate::particles::Particles;

/// Owned particles taken out of a share, with the histories that go with them.
#[derive(Debug, Clone, Default)]
pub struct Handover {
    /// The particles' states (positions wrapped into a periodic box).
    pub particles: Vec<SavedParticle>,
    /// Pair histories keyed by ids (smaller first, oriented as the smaller relative to the
    /// larger), each held by the process that owns its smaller id.
    pub pair_hist: Vec<((u64, u64), History)>,
    /// Wall histories keyed by (particle id, wall index).
    pub wall_hist: Vec<((u64, u32), WallSlots)>,
}

/// The kinematic arrays a driver exchanges every step: ghosts are `owned..`.
pub struct Exchange<'a> {
    /// Number of owned particles (the first ones).
    pub owned: usize,
    /// Centres (m).
    pub position: &'a mut [DVec3],
    /// Velocities (m/s).
    pub velocity: &'a mut [DVec3],
    /// Angular velocities (rad/s).
    pub omega: &'a mut [DVec3],
    /// Forces of the last evaluation (a ghost's: what its contacts here give it, N).
    pub force: &'a mut [DVec3],
    /// Torques of the last evaluation (N m).
    pub torque: &'a mut [DVec3],
    /// Frozen particles (their forces are never applied).
    pub fixed: &'a [bool],
    /// Stable ids.
    pub id: &'a [u64],
}

impl Simulation {
    /// Takes every owned particle out of this share, with the histories of the pairs this
    /// share computes and of its wall contacts; the ghosts are dropped. Particles that left
    /// the domain or fell into an outlet are removed and counted first, exactly as in a
    /// serial rebuild (a particle that tunnelled through a wall is an error). The share is
    /// then empty until [`Simulation::install`].
    pub fn take_owned(&mut self) -> Result<Handover> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let (pair_hist, wall_hist) =
            if self.ready { self.neighbors.histories(&self.particles) } else { (Vec::new(), Vec::new()) };
        let n = self.owned_count();
        if self.ghosts > 0 {
            let keep: Vec<bool> = (0..self.particles.len()).map(|i| i < n).collect();
            self.particles.retain(&keep);
            self.ghosts = 0;
        }
        if self.config.domain.is_some() || !self.outlets.is_empty() {
            if let Some(keep) = self.escaped()? {
                self.particles.retain(&keep);
            }
        }
        let per = self.neighbors.periodic;
        let p = std::mem::take(&mut self.particles);
        let particles = (0..p.len())
            .map(|i| SavedParticle {
                id: p.id[i],
                x: if per.any() { per.wrap(p.position[i]) } else { p.position[i] },
                v: p.velocity[i],
                w: p.omega[i],
                q: p.orientation[i],
                f: p.force[i],
                t: p.torque[i],
                r: p.radius[i],
                material: p.material[i],
                fixed: p.fixed[i],
            })
            .collect();
        self.neighbors.invalidate();
        self.ready = false;
        Ok(Handover { particles, pair_hist, wall_hist })
    }

    /// Makes `owned` (then `ghosts`) this share's particles and builds the neighbour list,
    /// taking each listed pair's and wall contact's history from `pair_hist` / `wall_hist`
    /// by id. Forces and torques of the owned particles are their states' (the next half kick
    /// uses them); ghosts start with none. Call [`Simulation::setup`] once on the whole
    /// system before the first install: it fixes the skin, the interaction range and the
    /// periodic box, which every share must share.
    pub fn install(
        &mut self,
        owned: &[SavedParticle],
        ghosts: &[SavedParticle],
        pair_hist: impl IntoIterator<Item = ((u64, u64), History)>,
        wall_hist: impl IntoIterator<Item = ((u64, u32), WallSlots)>,
    ) -> Result<()> {
        self.ensure_table()?;
        if self.neighbors.skin == 0.0 && self.neighbors.range == 0.0 {
            return Err(TalusError::Setup("install needs the whole system set up first (Simulation::setup)".into()));
        }
        let mut parts = Particles::default();
        for (k, q) in owned.iter().chain(ghosts).enumerate() {
            let m = q.material as usize;
            if m >= self.materials.len() {
                return Err(TalusError::Setup(format!("particle {} has an unknown material {m}", q.id)));
            }
            parts.push(q.id, q.x, q.v, q.w, q.r, self.materials[m].density, q.material, q.fixed);
            let i = parts.len() - 1;
            parts.orientation[i] = q.q;
            if k < owned.len() {
                parts.force[i] = q.f;
                parts.torque[i] = q.t;
            }
        }
        self.particles = parts;
        self.ghosts = ghosts.len();
        self.partitioned = true;
        let nl = &mut self.neighbors;
        nl.owned = Some(owned.len());
        nl.carry = pair_hist.into_iter().collect();
        nl.wall_carry = wall_hist.into_iter().collect();
        nl.parallel = self.pool.is_some();
        let (p, w, t) = (&self.particles, &self.walls, self.time);
        match &self.pool {
            Some(pool) => pool.install(|| nl.build(p, w, t)),
            None => nl.build(p, w, t),
        }
        self.ready = true;
        Ok(())
    }

    /// The arrays a driver reads and writes between the stages of a step.
    pub fn exchange(&mut self) -> Exchange<'_> {
        let owned = self.owned_count();
        let p = &mut self.particles;
        Exchange {
            owned,
            position: &mut p.position,
            velocity: &mut p.velocity,
            omega: &mut p.omega,
            force: &mut p.force,
            torque: &mut p.torque,
            fixed: &p.fixed,
            id: &p.id,
        }
    }

    /// Opens a step of an installed share: half kick and drift of the owned particles
    /// (velocity Verlet, as [`Simulation::step`]); the clock advances. Returns true when this
    /// share wants its neighbour list rebuilt (an owned particle moved more than half the
    /// skin, or a wall moved): the driver rebuilds when any share does.
    pub fn begin_step(&mut self) -> Result<bool> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if !(self.partitioned && self.ready) {
            return Err(TalusError::Setup("begin_step needs an installed share (Simulation::install)".into()));
        }
        let dt = self.config.dt;
        let t0 = std::time::Instant::now();
        let half = 0.5 * self.neighbors.skin;
        let n = self.owned_count();
        let (bad, moved) = integrate::open_step(
            &mut self.particles,
            n,
            0.5 * dt,
            dt,
            false,
            &self.neighbors.x_ref,
            half * half,
            self.config.orientation,
            self.pool.as_deref(),
        );
        self.timers.integrate += t0.elapsed();
        if let Some(i) = bad {
            return self.fail(i, "position or velocity is not finite".into());
        }
        self.time += dt;
        self.step += 1;
        Ok(moved || self.neighbors.needs_rebuild(&self.particles, &self.walls, self.time))
    }

    /// Evaluates the forces of the step opened by [`Simulation::begin_step`], advancing the
    /// contact histories (the ghosts' positions and velocities must be current).
    pub fn evaluate_forces(&mut self) -> Result<()> {
        self.compute_forces(true)
    }

    /// Evaluates the forces again without advancing the histories, as a serial run does
    /// after particles were added (the next step's half kick then uses them, gravity
    /// included); the driver returns the ghosts' part as after [`Simulation::evaluate_forces`].
    pub fn reevaluate_forces(&mut self) -> Result<()> {
        self.compute_forces(false)
    }

    /// Closes the step: the second half kick of the owned particles (their forces complete,
    /// the ghosts' contributions added by the driver).
    pub fn end_step(&mut self) -> Result<()> {
        self.close_step()
    }

    /// Runs every pour whose batch is due, as [`Simulation::step`] does after a step, but
    /// returns the new particles instead of adding them: ids are assigned in the same order
    /// as in a serial run, so every share, calling this with the same `nearby`, gets the same
    /// list and keeps the particles of its own sub-domain. `nearby(lo, hi)` must return every
    /// particle of the whole system inside that box (in any order) and is called once per
    /// due pour, in pour order; `r_max` is the largest radius of the whole system.
    pub fn pour_batches(
        &mut self,
        r_max: f64,
        mut nearby: impl FnMut(DVec3, DVec3) -> Vec<NewParticle>,
    ) -> Result<Vec<SavedParticle>> {
        let mut out = Vec::new();
        for k in 0..self.pours.len() {
            if !self.pours[k].is_due(self.time) {
                continue;
            }
            let reach = DVec3::splat(self.pours[k].sizes.max_radius() + r_max);
            let near = nearby(self.pours[k].region.min - reach, self.pours[k].region.max + reach);
            let batch = self.pours[k].batch(self.time, &near);
            let (material, velocity) = (self.pours[k].material, self.pours[k].velocity);
            for np in batch {
                out.push(SavedParticle {
                    id: self.next_id,
                    x: np.position,
                    v: velocity,
                    w: DVec3::ZERO,
                    q: DQuat::IDENTITY,
                    f: DVec3::ZERO,
                    t: DVec3::ZERO,
                    r: np.radius,
                    material: material.0,
                    fixed: false,
                });
                self.next_id += 1;
            }
        }
        Ok(out)
    }

    /// The error that stopped this simulation, if one did (it is returned by every later step).
    pub fn failure(&self) -> Option<TalusError> {
        self.failed.clone()
    }

    /// True when some pour has a batch due now.
    pub fn pour_due(&self) -> bool {
        self.pours.iter().any(|p| p.is_due(self.time))
    }

    /// Forgets the lost-particle and outlet counts (a share that restored a whole-system
    /// checkpoint keeps them on one process only, so that their sum over processes is right).
    pub fn clear_counters(&mut self) {
        self.lost = 0;
        for r in &mut self.removed {
            *r = (0, 0.0);
        }
    }
}
