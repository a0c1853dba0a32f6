//! One process's share of a distributed run: the hooks a domain-decomposition driver (the
//! `talus-mpi` crate) needs, and nothing about how the processes talk.
//!
//! A process holds the particles it *owns* followed by *ghosts*, copies of particles owned by
//! other processes that lie within interaction range of its sub-domain. Between neighbour
//! rebuilds the driver refreshes the ghosts' positions and velocities every step and hands the
//! forces the ghosts collected back to their owners (LAMMPS's forward and reverse
//! communication; Plimpton, J. Comput. Phys. 117, 1–19, 1995, §3). At a rebuild it works in
//! place: [`Simulation::emigrate`] hands out the particles that left the sub-domain with the
//! histories they hold, [`Simulation::settle_owned`] takes in the arrivals, and
//! [`Simulation::finish_repartition`] appends the new ghosts and rebuilds the neighbour list,
//! carrying the histories of the particles that stayed by index. At the start every process
//! holds the whole system and keeps its share through the same phases (what the others own
//! is dropped: each owner holds it too).
//!
//! Every pair is computed by exactly one process: the one that owns the pair's particle of
//! smaller id (the neighbour list's `owned` rule); that process also keeps its
//! contact history, so a history moves with the smaller-id particle. Wall contacts are
//! computed by the owner of the particle. Walls, materials, pours and outlets are the same
//! on every process.
//!
//! A step of a share is [`Simulation::begin_step`] (half kick and drift of the owned
//! particles), the driver's exchange, [`Simulation::evaluate_forces`], the driver's return of
//! ghost forces, then [`Simulation::end_step`] (closing half kick).

use glam::{DQuat, DVec3};

use super::Simulation;
use crate::checkpoint::{SavedBody, SavedParticle};
use crate::contact::History;
use crate::error::{Result, TalusError};
use crate::insert::NewParticle;
use crate::neighbor::WallSlots;
use crate::particles::Particles;

/// Grains as states: particles (spheres and clumps' members), and the bodies of the clumps
/// among them, members by id.
#[derive(Debug, Clone, Default)]
pub struct Grains {
    /// The particles' states.
    pub particles: Vec<SavedParticle>,
    /// The clumps' bodies.
    pub bodies: Vec<SavedBody>,
}

/// A ghost as its owner sends it: its state and the mass its contacts see (a clump member's
/// is its body's).
#[derive(Debug, Clone, Copy)]
pub struct Ghost {
    /// Its state.
    pub state: SavedParticle,
    /// The mass its contacts see (kg).
    pub contact_mass: f64,
}

/// Particles leaving a share, with the histories that go with them.
#[derive(Debug, Clone, Default)]
pub struct Handover {
    /// The particles' states (positions wrapped into a periodic box) and the bodies of the
    /// clumps among them, which leave whole.
    pub grains: Grains,
    /// Pair histories keyed by ids (smaller first, oriented as the smaller relative to the
    /// larger), each held by the process that owns its smaller id.
    pub pair_hist: Vec<((u64, u64), History)>,
    /// Wall histories keyed by (particle id, wall index).
    pub wall_hist: Vec<((u64, u32), WallSlots)>,
}

/// What an in-place repartition remembers between its phases.
#[derive(Debug, Clone, Default)]
pub(crate) struct Repart {
    /// Old index → new index (`u32::MAX`: gone), for the owned particles of the last build;
    /// old ghosts are mapped by id in the last phase.
    new_of_old: Vec<u32>,
    /// Old ghosts and emigrants: (old index, id). Either may be a ghost here after the
    /// rebuild (an emigrant that just crossed the face usually is), and its pairs with
    /// the particles that stay keep their histories.
    old_ghosts: Vec<(u32, u64)>,
    /// New indices of the immigrants, in the order given.
    immigrants: Vec<u32>,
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
    /// First phase of an in-place rebuild (the cheap path of a distributed rebuild, where most
    /// particles stay): removes and counts the owned particles that left the domain or fell
    /// into an outlet (as a serial rebuild does), wraps positions into a periodic box, and
    /// returns the particles whose `owner` is not `me` with the histories they take along
    /// (pairs whose smaller id is theirs, and their wall contacts). Follow with
    /// [`Simulation::settle_owned`] and [`Simulation::finish_repartition`].
    pub fn emigrate(&mut self, me: usize, owner: impl Fn(DVec3) -> usize) -> Result<Handover> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let n_all = self.particles.len();
        let n = self.owned_count();
        let mut keep = match self.escaped()? {
            Some(k) => k,
            None => vec![true; n_all],
        };
        let per = *self.neighbors.periodic();
        if per.any() {
            for x in &mut self.particles.position[..n] {
                *x = per.wrap(*x);
            }
            if !self.clumps.is_empty() {
                self.clumps.wrap(&per, &mut self.particles);
            }
        }
        let p = &self.particles;
        let mut out = Handover::default();
        let mut leaves = vec![false; n_all];
        for i in 0..n {
            // A clump's members go where its centre of mass goes: a body moves whole.
            if keep[i] && owner(self.clumps.judged_position(p, i)) != me {
                leaves[i] = true;
                keep[i] = false;
                out.grains.particles.push(self.particle_state(i));
            }
        }
        let leaving = self.clumps.bodies().iter().filter(|b| leaves[b.members[0] as usize]);
        out.grains.bodies = leaving.map(|b| super::saved::saved_body(b, p)).collect();
        keep[n..].iter_mut().for_each(|k| *k = false);
        if !out.grains.particles.is_empty() && self.phase.is_set_up() {
            let nl = &self.neighbors;
            for i in 0..nl.rows().min(n_all) {
                for (k, j) in nl.pairs_of(i) {
                    let lo = if p.id[i] < p.id[j] { i } else { j };
                    if leaves[lo] && nl.has_history(k) {
                        let h = nl.history(k);
                        out.pair_hist.push(if lo == i {
                            ((p.id[i], p.id[j]), h)
                        } else {
                            ((p.id[j], p.id[i]), h.reversed())
                        });
                    }
                }
            }
            for wp in nl.wall_pairs() {
                if leaves[wp.particle as usize] && !wp.slots.is_empty() {
                    out.wall_hist.push(((p.id[wp.particle as usize], wp.wall), wp.slots));
                }
            }
        }
        // The survivors' new indices, in order; ghosts are mapped later, by id.
        let mut new_of_old = vec![u32::MAX; n];
        let mut next = 0u32;
        for i in 0..n {
            if keep[i] {
                new_of_old[i] = next;
                next += 1;
            }
        }
        let old_ghosts = (0..n_all).filter(|&i| i >= n || leaves[i]).map(|i| (i as u32, p.id[i])).collect();
        self.particles.retain(&keep);
        self.clumps.renumber(&new_of_old, &mut self.particles);
        self.share.ghosts = 0;
        self.share.repart = Some(Repart { new_of_old, old_ghosts, immigrants: Vec::new() });
        Ok(out)
    }

    /// Second phase: the owned particles become the survivors and then the `immigrants`
    /// (with their clumps), sorted by cell for locality when `reorder` (as a serial run does
    /// every few builds). The driver then reads the owned positions (all of
    /// [`Simulation::particles`] until the last phase) to send the ghost layers.
    pub fn settle_owned(&mut self, immigrants: &Grains, reorder: bool) -> Result<()> {
        let Some(mut r) = self.share.repart.take() else {
            return Err(TalusError::Setup("settle_owned follows emigrate".into()));
        };
        let first = self.particles.len();
        for q in &immigrants.particles {
            self.push_state(q, true)?;
        }
        self.attach_bodies(&immigrants.bodies, first)?;
        r.immigrants = (first as u32..self.particles.len() as u32).collect();
        if reorder {
            let new_of_kept = self.sort_by_cell();
            for m in r.new_of_old.iter_mut().chain(&mut r.immigrants).filter(|m| **m != u32::MAX) {
                *m = new_of_kept[*m as usize];
            }
            self.clumps.renumber(&new_of_kept, &mut self.particles);
        } else if !immigrants.bodies.is_empty() {
            // The bodies in their members' order again (arrivals' follow the survivors').
            let same: Vec<u32> = (0..self.particles.len() as u32).collect();
            self.clumps.renumber(&same, &mut self.particles);
        }
        self.share.repart = Some(r);
        Ok(())
    }

    /// Holds the external force and torque `of(id)` on each particle (zero where `None`), the
    /// forces of the current state left as they are: a distributed driver's, after its
    /// particles migrated (they travel without theirs) and before their forces are evaluated.
    pub fn hold_external_forces(&mut self, of: impl Fn(u64) -> Option<(DVec3, DVec3)>) {
        let p = &mut self.particles;
        (p.external_force, p.external_torque) = p.id.iter().map(|&id| of(id).unwrap_or_default()).unzip();
    }

    /// Last phase: appends the `ghosts` and builds the neighbour list, carrying every history:
    /// the survivors' by index (a merge, no map), those the immigrants brought (`pairs`,
    /// `walls`, keyed by id) and those with old ghosts that are still here, by id.
    pub fn finish_repartition(
        &mut self,
        ghosts: &[Ghost],
        pairs: Vec<((u64, u64), History)>,
        walls: Vec<((u64, u32), WallSlots)>,
    ) -> Result<()> {
        let Some(mut r) = self.share.repart.take() else {
            return Err(TalusError::Setup("finish_repartition follows settle_owned".into()));
        };
        let owned = self.particles.len();
        for g in ghosts {
            self.push_state(&g.state, false)?;
            self.particles.carry_mass(self.particles.len() - 1, g.contact_mass);
        }
        self.share.ghosts = ghosts.len();
        // Ids of the particles that are new here: immigrants and ghosts.
        let p = &self.particles;
        let mut index: rustc_hash::FxHashMap<u64, u32> = rustc_hash::FxHashMap::default();
        index.reserve(r.immigrants.len() + ghosts.len());
        for &i in &r.immigrants {
            index.insert(p.id[i as usize], i);
        }
        for i in owned..p.len() {
            index.insert(p.id[i], i as u32);
        }
        let old_n = r.new_of_old.len() + r.old_ghosts.iter().filter(|g| g.0 as usize >= r.new_of_old.len()).count();
        r.new_of_old.resize(old_n, u32::MAX);
        for &(i, id) in &r.old_ghosts {
            r.new_of_old[i as usize] = index.get(&id).copied().unwrap_or(u32::MAX);
        }
        // What the immigrants brought: the smaller id is an immigrant; the other may be any
        // particle here, so those need the full map (built only when something came).
        let (mut extra, mut extra_walls) = (Vec::new(), Vec::new());
        if !pairs.is_empty() || !walls.is_empty() {
            for i in 0..owned {
                index.entry(p.id[i]).or_insert(i as u32);
            }
            for ((a, b), h) in pairs {
                if let (Some(&i), Some(&j)) = (index.get(&a), index.get(&b)) {
                    extra.push((i, j, h));
                }
            }
            for ((a, w), slots) in walls {
                if let Some(&i) = index.get(&a) {
                    extra_walls.push(crate::neighbor::WallPair { particle: i, wall: w, cands: (0, 0), slots });
                }
            }
        }
        let t0 = std::time::Instant::now();
        let nl = &mut self.neighbors;
        nl.set_owned(Some(owned));
        nl.set_parallel(self.pool.is_some());
        let (p, w, t) = (&self.particles, &self.walls, self.time);
        let m = &r.new_of_old;
        match &self.pool {
            Some(pool) => pool.install(|| nl.rebuild_remapped_with(p, w, t, m, extra, extra_walls)),
            None => nl.rebuild_remapped_with(p, w, t, m, extra, extra_walls),
        }
        self.timers.neighbor += t0.elapsed();
        self.share.partitioned = true;
        self.phase = super::phase::Phase::Ready;
        Ok(())
    }

    /// The state of particle `i`.
    pub fn particle_state(&self, i: usize) -> SavedParticle {
        let p = &self.particles;
        SavedParticle {
            id: p.id[i],
            x: p.position[i],
            v: p.velocity[i],
            w: p.omega[i],
            q: p.orientation[i],
            f: p.force[i],
            t: p.torque[i],
            r: p.radius[i],
            material: p.material[i],
            fixed: p.fixed[i],
        }
    }

    /// Particle `i` as a ghost of it (see [`Ghost`]).
    pub fn ghost(&self, i: usize) -> Ghost {
        Ghost { state: self.particle_state(i), contact_mass: self.particles.mass[i] }
    }

    /// Appends a particle from its state (with its force and torque when `with_forces`).
    pub(crate) fn push_state(&mut self, q: &SavedParticle, with_forces: bool) -> Result<()> {
        let m = q.material as usize;
        if m >= self.materials.len() {
            return Err(TalusError::Setup(format!("particle {} has an unknown material {m}", q.id)));
        }
        let parts = &mut self.particles;
        parts.push(q.id, q.x, q.v, q.w, q.r, self.materials[m].density, q.material, q.fixed);
        let i = parts.len() - 1;
        parts.orientation[i] = q.q;
        if with_forces {
            parts.force[i] = q.f;
            parts.torque[i] = q.t;
        }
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

    /// Opens a step of a share (after [`Simulation::finish_repartition`]): half kick and drift of the owned particles
    /// (velocity Verlet, as [`Simulation::step`]); the clock advances. Returns true when this
    /// share wants its neighbour list rebuilt (an owned particle moved more than half the
    /// skin, or a wall moved): the driver rebuilds when any share does.
    pub fn begin_step(&mut self) -> Result<bool> {
        self.begin_step_closing(false)
    }

    /// [`Simulation::begin_step`] that first does the previous step's closing half kick, left
    /// out by the driver (`closing`): one pass over the particles instead of two, the same
    /// arithmetic per particle (as [`Simulation::run`] does serially).
    pub fn begin_step_closing(&mut self, closing: bool) -> Result<bool> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        if !(self.share.partitioned && self.phase.is_set_up()) {
            return Err(TalusError::Setup("begin_step needs a share set up by finish_repartition".into()));
        }
        self.inherited_forces = None;
        let moved_far = self.open_pass(closing)?;
        // The clumps' opening: their members, which the spheres' pass left alone, placed.
        Ok(self.open_clumps(false)? || moved_far)
    }

    /// Evaluates the forces of the step opened by [`Simulation::begin_step`], advancing the
    /// contact histories (the ghosts' positions and velocities must be current).
    pub fn evaluate_forces(&mut self) -> Result<()> {
        self.force_stage(true, false).map(|_| ())
    }

    /// Evaluates the forces again without advancing the histories, as a serial run does
    /// after particles were added (the next step's half kick then uses them, gravity
    /// included); the driver returns the ghosts' part as after [`Simulation::evaluate_forces`].
    pub fn reevaluate_forces(&mut self) -> Result<()> {
        self.force_stage(false, false).map(|_| ())
    }

    /// Closes the step: the second half kick of the owned particles (their forces complete,
    /// the ghosts' contributions added by the driver). A driver that leaves it to the next
    /// [`Simulation::begin_step_closing`] still closes the clumps now.
    pub fn end_step(&mut self) -> Result<()> {
        self.close_step()
    }

    /// The clumps' close of a step, once their members' forces are complete (the ghosts'
    /// contributions added by the driver): each body's force and torque gathered from its
    /// members, its closing half kick (none when `kick` is false: after
    /// [`Simulation::reevaluate_forces`]), its members' velocities. Every step calls it.
    pub fn close_bodies(&mut self, kick: bool) -> Result<()> {
        self.close_clumps(kick)
    }

    /// The farthest a clump's sphere reaches from its body's centre of mass (m): its
    /// bounding radius, over the bodies and the clumps still to pour; 0 without clumps.
    pub fn clump_reach(&self) -> f64 {
        let poured = self.pours.iter().filter(|p| p.shape.is_some()).map(|p| p.sizes.max_radius());
        poured.fold(self.clumps.max_bounding_radius(), f64::max)
    }

    /// Runs every pour whose batch is due, as [`Simulation::step`] does after a step, but
    /// returns the new grains instead of adding them: ids are assigned in the same order as
    /// in a serial run, so every share, calling this with the same `nearby`, gets the same
    /// grains and keeps those of its own sub-domain (a clump where its centre of mass is; a
    /// serial run adds them all). `nearby(particles, lo, hi)` must return every particle of
    /// the whole system inside that box (in any order; `particles` are this simulation's)
    /// and is called once per due pour, in pour order; the particles of earlier pours of the
    /// same call count as nearby too. `r_max` is the largest radius of the whole system.
    pub fn pour_grains(
        &mut self,
        r_max: f64,
        nearby: impl FnMut(&Particles, DVec3, DVec3) -> Vec<NewParticle>,
    ) -> Result<Grains> {
        let mut grains = Grains::default();
        for (shape, q) in self.shaped_pour_batches(r_max, nearby)? {
            match shape {
                None => grains.particles.push(q),
                Some(t) => {
                    let (body, members) = self.poured_clump(t, &q)?;
                    grains.particles.extend(members);
                    grains.bodies.push(body);
                }
            }
        }
        Ok(grains)
    }

    /// The spheres the due pours draw, each with the clump template its pour makes of it
    /// (None: a sphere).
    fn shaped_pour_batches(
        &mut self,
        r_max: f64,
        mut nearby: impl FnMut(&Particles, DVec3, DVec3) -> Vec<NewParticle>,
    ) -> Result<Vec<(Option<usize>, SavedParticle)>> {
        let mut out: Vec<(Option<usize>, SavedParticle)> = Vec::new();
        for k in 0..self.pours.len() {
            if !self.pours[k].is_due(self.time) {
                continue;
            }
            let reach = DVec3::splat(self.pours[k].sizes.max_radius() + r_max);
            let (lo, hi) = (self.pours[k].region.min - reach, self.pours[k].region.max + reach);
            let mut near = nearby(&self.particles, lo, hi);
            near.extend(
                out.iter()
                    .map(|(_, q)| q)
                    .filter(|q| q.x.cmpge(lo).all() && q.x.cmple(hi).all())
                    .map(|q| NewParticle { position: q.x, radius: q.r }),
            );
            let batch = self.pours[k].batch(self.time, &near);
            let (material, velocity, shape) = (self.pours[k].material, self.pours[k].velocity, self.pours[k].shape);
            for np in batch {
                out.push((
                    shape,
                    SavedParticle {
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
                    },
                ));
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
        self.removal.by_face = [0; 6];
        for r in &mut self.removal.by_outlet {
            *r = (0, 0.0);
        }
    }
}
