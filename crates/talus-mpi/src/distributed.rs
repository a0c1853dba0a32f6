//! The distributed run: [`Distributed`], its step with ghost exchanges, migration at
//! rebuilds, pours and totals over ranks (needs MPI: the crate's `mpi` feature).

use rustc_hash::FxHashMap as HashMap;
use std::time::{Duration, Instant};

use glam::DVec3;
use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use talus::checkpoint::{Provenance, Reader, Saved, Writer, PARTICLE_BYTES};
use talus::contact::History;
use talus::neighbor::WallSlots;
use talus::sim::{Ghost, Grains};
use talus::{NewParticle, Simulation, TalusError};

use crate::decomp::Decomposition;

/// Load balancing: when the most loaded rank holds more than `threshold` times the mean
/// particle count at a rebuild (and at least `every` steps passed since the last balance),
/// the cuts move to the count quantiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Balance {
    /// Imbalance (max / mean particles per rank) that triggers a balance.
    pub threshold: f64,
    /// Fewest steps between two balances.
    pub every: u64,
}

impl Default for Balance {
    fn default() -> Self {
        Balance { threshold: 1.1, every: 1000 }
    }
}

/// What the communication did, for benchmarks and `summary.json`.
#[derive(Debug, Clone, Default)]
pub struct CommStats {
    /// Rebuilds (migration and new ghost layers), all ranks together.
    pub rebuilds: u64,
    /// Particles this rank sent to another owner.
    pub migrated: u64,
    /// Balances done.
    pub balances: u64,
    /// Ghosts held after the last rebuild.
    pub ghosts: usize,
    /// Ranks this rank sends ghosts to (after the last rebuild).
    pub ghost_peers: usize,
    /// Bytes sent by this rank in the per-step exchanges (forward and reverse).
    pub step_bytes: u64,
    /// Bytes sent by this rank at rebuilds (migration and ghost layers).
    pub rebuild_bytes: u64,
    /// Time in the per-step exchanges, waits included.
    pub step_comm: Duration,
    /// Time in rebuilds (migration, ghosts, the neighbour build).
    pub rebuild_time: Duration,
}

/// Sums over all ranks, as a serial run reports them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Totals {
    /// Particles.
    pub particles: u64,
    /// Free (not frozen) particles.
    pub free: u64,
    /// Translational kinetic energy (J).
    pub kinetic_translational: f64,
    /// Rotational kinetic energy (J).
    pub kinetic_rotational: f64,
    /// Gravitational potential energy (J).
    pub potential_gravity: f64,
    /// Elastic energy in the contacts (J).
    pub elastic: f64,
    /// Contacts, pairs and walls.
    pub contacts: u64,
    /// Particle–particle contacts.
    pub pair_contacts: u64,
    /// Largest overlap over the smaller radius.
    pub max_overlap_ratio: f64,
    /// Particles lost through open faces.
    pub lost: u64,
    /// The same by face (`talus::DOMAIN_FACES`).
    pub lost_by_face: [u64; 6],
    /// Linear momentum (kg m/s).
    pub momentum: DVec3,
    /// Angular momentum about the origin (kg m²/s).
    pub angular_momentum: DVec3,
    /// Force on each wall (N).
    pub wall_forces: Vec<DVec3>,
    /// Torque on each wall (N m).
    pub wall_torques: Vec<DVec3>,
    /// Per outlet: particles removed and their mass (kg).
    pub outlets: Vec<(u64, f64)>,
}

impl Totals {
    /// Mean number of particle contacts per free particle, 2 N_pairs / N_free.
    pub fn coordination(&self) -> f64 {
        if self.free == 0 {
            0.0
        } else {
            2.0 * self.pair_contacts as f64 / self.free as f64
        }
    }
}

/// One rank's part of a distributed run.
pub struct Distributed {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    sim: Simulation,
    dec: Decomposition,
    /// Ghost cut-off: 2 r_max + skin + range.
    rc: f64,
    /// Largest radius of the whole system (pours included).
    r_max: f64,
    balance: Option<Balance>,
    last_balance: u64,
    /// Owned indices whose ghosts go to each rank, grouped by rank.
    send_idx: Vec<u32>,
    /// MPI counts and displacements (in f64) of the forward and the reverse exchange, fixed
    /// from one rebuild to the next.
    forward_layout: Layout,
    reverse_layout: Layout,
    buf_out: Vec<f64>,
    buf_in: Vec<f64>,
    /// The last step's closing half kick is still to do (only between the steps of one
    /// [`Distributed::run`]).
    kick_pending: bool,
    /// The external forces and torques by particle id ([`Distributed::set_external_forces`]),
    /// held again on the owned particles after every migration.
    external: HashMap<u64, (DVec3, DVec3)>,
    /// Statistics of the communication.
    pub stats: CommStats,
}

/// What another rank of this same program packed: reading it fails only on a bug.
const OWN: &str = "a buffer packed by another rank of this program";

/// Bytes per ghost at a rebuild: its state and the mass its contacts see.
const GHOST_BYTES: usize = PARTICLE_BYTES + 8;

/// Values per ghost sent forward (x, v, ω) and back (F, T).
const FORWARD: usize = 9;
const REVERSE: usize = 6;

/// The counts and displacements of one `MPI_Alltoallv` of f64, per rank.
#[derive(Debug, Clone, Default)]
struct Layout {
    send: Vec<i32>,
    send_displs: Vec<i32>,
    recv: Vec<i32>,
    recv_displs: Vec<i32>,
    recv_total: usize,
}

impl Layout {
    /// `w` values for each of `send[r]` particles to rank r and `recv[r]` from it.
    fn new(send: &[i32], recv: &[i32], w: usize) -> Layout {
        let send: Vec<i32> = send.iter().map(|c| c * w as i32).collect();
        let recv: Vec<i32> = recv.iter().map(|c| c * w as i32).collect();
        let recv_total = recv.iter().sum::<i32>() as usize;
        Layout { send_displs: displs(&send), recv_displs: displs(&recv), send, recv, recv_total }
    }
}

/// Exclusive prefix sums of counts (MPI displacements).
fn displs(counts: &[i32]) -> Vec<i32> {
    let mut d = Vec::with_capacity(counts.len());
    let mut s = 0;
    for &c in counts {
        d.push(s);
        s += c;
    }
    d
}

fn stopped_elsewhere(rank: usize) -> TalusError {
    TalusError::Setup(format!("the run stopped on another process (this is rank {rank}); its error is reported there"))
}

impl Distributed {
    /// Splits `sim`, the whole system as every rank built it (from the same scenario, set up
    /// or restored from a checkpoint), over the ranks of `world`. Collective.
    pub fn new(world: SimpleCommunicator, mut sim: Simulation, balance: Option<Balance>) -> talus::Result<Distributed> {
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        if sim.config().shear.is_some() {
            // Ghosts across sliding faces would go to ranks that change as the images slide.
            return Err(TalusError::Setup(
                "Lees-Edwards shear is not distributed yet: run it threaded (talus run --threads N)".into(),
            ));
        }
        let setup = sim.setup();
        Self::agree(&world, rank, setup.err())?;
        let pour_r = sim.pours().iter().map(|p| p.sizes.max_radius()).fold(0.0, f64::max);
        let r_max = sim.particles().max_radius().max(pour_r);
        // A clump's members stand up to its reach from its centre, which is in its owner's
        // sub-domain: a pair of members is then within 2 r_max + skin + range of the owner's
        // sub-domain plus that reach.
        let rc = 2.0 * r_max + sim.skin() + sim.neighbor_range() + sim.clump_reach();
        // Bounds: the periodic box along periodic axes, elsewhere the particles and pour
        // regions (the end sub-domains of open axes reach beyond them anyway).
        let cfg = sim.config();
        let periodic = cfg.periodic;
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for x in sim.particles().positions() {
            (lo, hi) = (lo.min(*x), hi.max(*x));
        }
        for p in sim.pours() {
            (lo, hi) = (lo.min(p.region.min), hi.max(p.region.max));
        }
        if !lo.is_finite() {
            (lo, hi) = (DVec3::ZERO, DVec3::ONE);
        }
        // Within the domain, when the scenario has one (an open axis of a domain can reach far
        // above the particles: the chute's does).
        if let Some(d) = cfg.domain {
            for k in 0..3 {
                (lo[k], hi[k]) = if periodic[k] || lo[k] >= hi[k] {
                    (d.min[k], d.max[k])
                } else {
                    (lo[k].max(d.min[k]), hi[k].min(d.max[k]))
                };
            }
        }
        let dec = Decomposition::new(size, lo, hi, periodic);
        let mut d = Distributed {
            world,
            rank,
            size,
            sim,
            dec,
            rc,
            r_max,
            balance,
            last_balance: 0,
            send_idx: Vec::new(),
            forward_layout: Layout::default(),
            reverse_layout: Layout::default(),
            buf_out: Vec::new(),
            buf_in: Vec::new(),
            kick_pending: false,
            external: HashMap::default(),
            stats: CommStats::default(),
        };
        // A restored state's external forces, which every rank holds whole.
        if let Some((f, t)) = d.sim.particles().external() {
            let ids = d.sim.particles().ids();
            d.external = ids.iter().zip(f.iter().zip(t)).map(|(&id, (&f, &t))| (id, (f, t))).collect();
        }
        // Every rank holds the whole system and keeps its share through the phases of a
        // rebuild: the particles other ranks own are dropped (each owner has them too, with the
        // histories it keeps), the pairs with those that become ghosts here keep theirs by id.
        if d.balance.is_some() {
            let xs = d.sim.particles().positions().to_vec();
            d.rebalance(&xs);
        }
        let dec = &d.dec;
        let others = d.sim.emigrate(rank, |x| dec.owner(x));
        Self::agree_ok(&d.world, rank, others)?;
        if rank != 0 {
            // The counters of a restored run are the whole system's: one rank keeps them.
            d.sim.clear_counters();
        }
        let settled = d.sim.settle_owned(&Grains::default(), true);
        Self::agree_ok(&d.world, rank, settled)?;
        d.send_ghosts(Vec::new(), Vec::new())?;
        // The forces of the whole system's setup again, now share by share: the same values
        // (summed in another order), and each share's contact counts and wall forces its own.
        // A continued saved state keeps the forces it brought (its first half kick's).
        d.reevaluate()?;
        d.sim.keep_inherited_forces();
        Ok(d)
    }

    /// This rank.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.size
    }

    /// This rank's share (owned particles, then ghosts).
    pub fn share(&self) -> &Simulation {
        &self.sim
    }

    /// The decomposition in use.
    pub fn decomposition(&self) -> &Decomposition {
        &self.dec
    }

    /// The communicator.
    pub fn world(&self) -> &SimpleCommunicator {
        &self.world
    }

    /// Ghost cut-off (m).
    pub fn ghost_cutoff(&self) -> f64 {
        self.rc
    }

    /// Turns an error on some ranks into an error on all: the rank that failed returns its
    /// own error, the others say where to look. Collective.
    fn agree(world: &SimpleCommunicator, rank: usize, e: Option<TalusError>) -> talus::Result<()> {
        let mine = e.is_some() as i32;
        let mut any = 0i32;
        world.all_reduce_into(&mine, &mut any, SystemOperation::max());
        match (e, any) {
            (Some(e), _) => Err(e),
            (None, 0) => Ok(()),
            (None, _) => Err(stopped_elsewhere(rank)),
        }
    }

    fn agree_ok<T>(world: &SimpleCommunicator, rank: usize, r: talus::Result<T>) -> talus::Result<T> {
        match r {
            Ok(v) => {
                Self::agree(world, rank, None)?;
                Ok(v)
            }
            Err(e) => Err(Self::agree(world, rank, Some(e)).expect_err("an error")),
        }
    }

    /// Sends `out[r]` to rank r and returns what every rank sent here, concatenated in rank
    /// order. Collective.
    fn exchange_bytes(&mut self, out: Vec<Vec<u8>>) -> Vec<u8> {
        let send_n: Vec<i32> = out.iter().map(|b| b.len() as i32).collect();
        let mut recv_n = vec![0i32; self.size];
        self.world.all_to_all_into(&send_n[..], &mut recv_n[..]);
        let mut flat: Vec<u8> = out.concat();
        self.stats.rebuild_bytes += (flat.len() - out[self.rank].len()) as u64;
        let total: i32 = recv_n.iter().sum();
        // One spare element each: two empty vectors share a dangling address, which MPI
        // takes for an aliased send and receive buffer (MPI_ERR_ARG).
        flat.push(0);
        let mut got = vec![0u8; total as usize + 1];
        let (sd, rd) = (displs(&send_n), displs(&recv_n));
        {
            let send = Partition::new(&flat[..], &send_n[..], &sd[..]);
            let mut recv = PartitionMut::new(&mut got[..], &recv_n[..], &rd[..]);
            self.world.all_to_all_varcount_into(&send, &mut recv);
        }
        got.pop();
        got
    }

    /// Counts of every rank's particles along each axis, summed over ranks. Collective.
    fn histograms(&self, xs: &[DVec3]) -> [Vec<f64>; 3] {
        const BINS: usize = 1024;
        let mut local = vec![0.0f64; 3 * BINS];
        for x in xs {
            for k in 0..3 {
                let (lo, hi) = (self.dec.cuts[k][0], *self.dec.cuts[k].last().expect("cuts"));
                let b = (((x[k] - lo) / (hi - lo)) * BINS as f64).floor();
                local[k * BINS + (b.max(0.0) as usize).min(BINS - 1)] += 1.0;
            }
        }
        let mut global = vec![0.0f64; 3 * BINS];
        self.world.all_reduce_into(&local[..], &mut global[..], SystemOperation::sum());
        std::array::from_fn(|k| global[k * BINS..(k + 1) * BINS].to_vec())
    }

    /// Moves the cuts to the particle-count quantiles of the particles at `xs` (this rank's
    /// owned ones). Collective.
    fn rebalance(&mut self, xs: &[DVec3]) {
        // Along open axes the outer bounds follow the particles (the end sub-domains reach to
        // infinity anyway): a bed that settled below where the pour began is then still cut.
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for x in xs {
            (lo, hi) = (lo.min(*x), hi.max(*x));
        }
        let (mut glo, mut ghi) = ([0.0f64; 3], [0.0f64; 3]);
        self.world.all_reduce_into(&lo.to_array()[..], &mut glo[..], SystemOperation::min());
        self.world.all_reduce_into(&hi.to_array()[..], &mut ghi[..], SystemOperation::max());
        for k in 0..3 {
            let d = self.dec.dims[k];
            if !self.dec.periodic[k] && glo[k] < ghi[k] {
                (self.dec.cuts[k][0], self.dec.cuts[k][d]) = (glo[k], ghi[k]);
            }
        }
        let hist = self.histograms(xs);
        // A sub-domain narrower than the ghost cut-off still works (ghosts then come from
        // further ranks), but stays at least one particle diameter wide.
        self.dec.balance(&hist, 2.0 * self.r_max);
        self.last_balance = self.sim.step_count();
        self.stats.balances += 1;
    }

    /// Rebuilds in place: balances when due, sends the particles that left this sub-domain
    /// (with the histories they hold) to their owners, takes in those that arrive, and
    /// rebuilds the ghost layers and the neighbour list (the histories of particles that stay
    /// are carried by index, as in a serial rebuild). `extra` are new particles (a pour) that
    /// every rank has: each keeps its own. Collective.
    fn rebuild(&mut self, extra: Grains) -> talus::Result<()> {
        let t0 = Instant::now();
        let me = self.rank;
        if let Some(b) = self.balance {
            let n = self.sim.owned_count() as u64;
            let (mut max, mut sum) = (0u64, 0u64);
            self.world.all_reduce_into(&n, &mut max, SystemOperation::max());
            self.world.all_reduce_into(&n, &mut sum, SystemOperation::sum());
            let mean = sum as f64 / self.size as f64;
            if max as f64 > b.threshold * mean && self.sim.step_count() >= self.last_balance + b.every {
                let xs = self.sim.particles().positions()[..self.sim.owned_count()].to_vec();
                self.rebalance(&xs);
            }
        }
        let dec = &self.dec;
        let out = self.sim.emigrate(me, |x| dec.owner(x));
        let h = Self::agree_ok(&self.world, me, out)?;
        // Each emigrant to its owner (a clump's members to its body's), each history to the
        // owner of its smaller id.
        let dest = self.owners(&h.grains);
        let mut out: Vec<Writer> = (0..self.size).map(|_| Writer::default()).collect();
        let mut counts = vec![[0u64; 4]; self.size];
        for p in &h.grains.particles {
            counts[dest[&p.id]][0] += 1;
        }
        for b in &h.grains.bodies {
            counts[dest[&b.members[0]]][1] += 1;
        }
        for (k, _) in &h.pair_hist {
            counts[dest[&k.0]][2] += 1;
        }
        for (k, _) in &h.wall_hist {
            counts[dest[&k.0]][3] += 1;
        }
        for (r, w) in out.iter_mut().enumerate() {
            counts[r].iter().for_each(|&c| w.u64(c));
        }
        for p in &h.grains.particles {
            out[dest[&p.id]].particle(p);
        }
        for b in &h.grains.bodies {
            out[dest[&b.members[0]]].body(b);
        }
        for (k, hist) in &h.pair_hist {
            out[dest[&k.0]].pair(*k, hist);
        }
        for (k, s) in &h.wall_hist {
            out[dest[&k.0]].wall(*k, s);
        }
        self.stats.migrated += h.grains.particles.len() as u64;
        drop(h);
        let got = self.exchange_bytes(out.into_iter().map(|w| w.0).collect());
        let mut arrived = self.own_share(extra);
        let (mut pairs, mut walls) = (Vec::new(), Vec::new());
        let mut rd = Reader::new(&got);
        while !rd.done() {
            let [np, nb, nh, nw] = [0; 4].map(|_| rd.u64().expect(OWN));
            (0..np).for_each(|_| arrived.particles.push(rd.particle().expect(OWN)));
            (0..nb).for_each(|_| arrived.bodies.push(rd.body().expect(OWN)));
            (0..nh).for_each(|_| pairs.push(rd.pair().expect(OWN)));
            (0..nw).for_each(|_| walls.push(rd.wall().expect(OWN)));
        }
        // Arrival order (rank order, then each sender's order) is deterministic; every
        // REORDER_EVERY-th rebuild sorts the share by cell, as a serial run does.
        let reorder = (self.stats.rebuilds + 1) % talus::sim::REORDER_EVERY == 0;
        let settled = self.sim.settle_owned(&arrived, reorder);
        Self::agree_ok(&self.world, me, settled)?;
        if !self.external.is_empty() {
            let table = &self.external;
            self.sim.hold_external_forces(|id| table.get(&id).copied());
        }
        let r = self.send_ghosts(pairs, walls);
        self.stats.rebuild_time += t0.elapsed();
        r
    }

    /// The rank that owns each particle of `g`, by id: a sphere's the one holding its centre,
    /// a clump member's the one holding its body's centre of mass.
    fn owners(&self, g: &Grains) -> HashMap<u64, usize> {
        let mut dest: HashMap<u64, usize> = g.particles.iter().map(|p| (p.id, self.dec.owner(p.x))).collect();
        for b in &g.bodies {
            let owner = self.dec.owner(b.x);
            b.members.iter().for_each(|id| _ = dest.insert(*id, owner));
        }
        dest
    }

    /// The part of `g` (grains every rank has) that this rank owns.
    fn own_share(&self, g: Grains) -> Grains {
        let dest = self.owners(&g);
        let mine = |id: &u64| dest[id] == self.rank;
        Grains {
            bodies: g.bodies.into_iter().filter(|b| mine(&b.members[0])).collect(),
            particles: g.particles.into_iter().filter(|p| mine(&p.id)).collect(),
        }
    }

    /// Sends the ghost layers of the owned particles (this share's particles, after
    /// [`Simulation::settle_owned`]) and finishes the repartition with them. Collective.
    fn send_ghosts(
        &mut self,
        pairs: Vec<((u64, u64), History)>,
        walls: Vec<((u64, u32), WallSlots)>,
    ) -> talus::Result<()> {
        let ghosts = self.exchange_ghosts(self.sim.particles().positions().to_vec(), |d, i| d.sim.ghost(i));
        let r = self.sim.finish_repartition(&ghosts, pairs, walls);
        Self::agree(&self.world, self.rank, r.err())
    }

    /// Sends every particle at `xs[i]` (state from `state(self, i)`) to each rank whose
    /// widened sub-domain holds it, remembers the send lists and counts for the per-step
    /// exchanges, and returns the ghosts received (in rank order). Collective.
    fn exchange_ghosts(&mut self, xs: Vec<DVec3>, state: impl Fn(&Distributed, usize) -> Ghost) -> Vec<Ghost> {
        let mut targets: Vec<Vec<u32>> = vec![Vec::new(); self.size];
        let (mut ranks, mut scratch) = (Vec::new(), Default::default());
        for (i, x) in xs.iter().enumerate() {
            ranks.clear();
            self.dec.ghost_ranks(*x, self.rc, self.rank, &mut ranks, &mut scratch);
            for &r in &ranks {
                targets[r].push(i as u32);
            }
        }
        let mut out: Vec<Vec<u8>> = Vec::with_capacity(self.size);
        for t in &targets {
            let mut w = Writer(Vec::with_capacity(t.len() * GHOST_BYTES));
            for &i in t {
                let g = state(self, i as usize);
                w.particle(&g.state);
                w.f64(g.contact_mass);
            }
            out.push(w.0);
        }
        let send_n: Vec<i32> = targets.iter().map(|t| t.len() as i32).collect();
        self.stats.ghost_peers = targets.iter().filter(|t| !t.is_empty()).count();
        self.send_idx = targets.concat();
        let got = self.exchange_bytes(out);
        let mut rd = Reader::new(&got);
        let mut ghosts = Vec::with_capacity(got.len() / GHOST_BYTES);
        while !rd.done() {
            let state = rd.particle().expect(OWN);
            ghosts.push(Ghost { state, contact_mass: rd.f64().expect(OWN) });
        }
        // How many ghosts came from each rank (ranks sent in rank order).
        let mut recv_n = vec![0i32; self.size];
        self.world.all_to_all_into(&send_n[..], &mut recv_n[..]);
        self.forward_layout = Layout::new(&send_n, &recv_n, FORWARD);
        self.reverse_layout = Layout::new(&recv_n, &send_n, REVERSE);
        self.stats.ghosts = ghosts.len();
        self.stats.rebuilds += 1;
        ghosts
    }

    /// Sends `buf_out` along the ghost lists into `buf_in`: owners to ghosts (`forward`) or
    /// back. Collective; allocates nothing once the buffers have grown.
    fn swap_f64(&mut self, forward: bool) {
        let l = if forward { &self.forward_layout } else { &self.reverse_layout };
        // A spare element each (see `exchange_bytes`).
        self.buf_out.push(0.0);
        self.buf_in.resize(l.recv_total + 1, 0.0);
        {
            let send = Partition::new(&self.buf_out[..], &l.send[..], &l.send_displs[..]);
            let mut recv = PartitionMut::new(&mut self.buf_in[..], &l.recv[..], &l.recv_displs[..]);
            self.world.all_to_all_varcount_into(&send, &mut recv);
        }
        self.buf_out.pop();
        self.buf_in.pop();
    }

    /// Forward communication: the ghosts' positions and velocities from their owners.
    /// Collective.
    fn forward(&mut self) {
        const W: usize = FORWARD;
        let t0 = Instant::now();
        let ex = self.sim.exchange();
        self.buf_out.clear();
        for &i in &self.send_idx {
            let i = i as usize;
            for v in [ex.position[i], ex.velocity[i], ex.omega[i]] {
                self.buf_out.extend_from_slice(&v.to_array());
            }
        }
        let owned = ex.owned;
        self.swap_f64(true);
        let ex = self.sim.exchange();
        for (g, c) in self.buf_in.chunks_exact(W).enumerate() {
            let i = owned + g;
            ex.position[i] = DVec3::new(c[0], c[1], c[2]);
            ex.velocity[i] = DVec3::new(c[3], c[4], c[5]);
            ex.omega[i] = DVec3::new(c[6], c[7], c[8]);
        }
        self.stats.step_bytes += (self.buf_out.len() * 8) as u64;
        self.stats.step_comm += t0.elapsed();
    }

    /// Reverse communication: the forces and torques the ghosts collected, added to their
    /// owners in rank order (deterministic for a given number of ranks). Collective.
    fn reverse(&mut self) {
        const W: usize = REVERSE;
        let t0 = Instant::now();
        let ex = self.sim.exchange();
        let owned = ex.owned;
        self.buf_out.clear();
        for g in owned..ex.force.len() {
            self.buf_out.extend_from_slice(&ex.force[g].to_array());
            self.buf_out.extend_from_slice(&ex.torque[g].to_array());
        }
        self.swap_f64(false);
        let ex = self.sim.exchange();
        for (k, c) in self.buf_in.chunks_exact(W).enumerate() {
            let i = self.send_idx[k] as usize;
            if !ex.fixed[i] {
                ex.force[i] += DVec3::new(c[0], c[1], c[2]);
                ex.torque[i] += DVec3::new(c[3], c[4], c[5]);
            }
        }
        self.stats.step_bytes += (self.buf_out.len() * 8) as u64;
        self.stats.step_comm += t0.elapsed();
    }

    /// One time step of the whole system. Collective; an error on any rank stops all.
    pub fn step(&mut self) -> talus::Result<()> {
        self.advance(false)
    }

    /// One step; with `defer`, its closing half kick is left to the next step's opening pass
    /// (only inside [`Distributed::run`], never across a pour or past the last step, so that
    /// no caller sees a state with a kick pending).
    fn advance(&mut self, defer: bool) -> talus::Result<()> {
        let closing = std::mem::take(&mut self.kick_pending);
        let opened = self.sim.begin_step_closing(closing);
        let (want, failed) = match &opened {
            Ok(w) => (*w as i32, 0i32),
            Err(_) => (0, 1),
        };
        let mut flags = [0i32; 2];
        self.world.all_reduce_into(&[want, failed][..], &mut flags[..], SystemOperation::max());
        if flags[1] != 0 {
            return Err(opened.err().unwrap_or_else(|| stopped_elsewhere(self.rank)));
        }
        if flags[0] != 0 {
            self.rebuild(Grains::default())?;
        } else {
            self.forward();
        }
        // A failure here is seen by every rank at the next step's flags (or by `check`).
        let _ = self.sim.evaluate_forces();
        self.reverse();
        if self.sim.has_servos() {
            // Each servo by the whole system's load on it, the same on every rank.
            let mine = self.sim.servo_loads();
            let mut all = vec![0.0; mine.len()];
            self.world.all_reduce_into(&mine[..], &mut all[..], SystemOperation::sum());
            self.sim.steer_servos(&all);
        }
        let pour = self.sim.pour_due();
        if defer && !pour {
            self.kick_pending = true;
        } else {
            let _ = self.sim.end_step();
        }
        let _ = self.sim.close_bodies(true);
        if pour {
            self.pour()?;
        }
        Ok(())
    }

    /// Runs the due pours: every rank draws the same batch against the whole system's
    /// particles near the pour region and keeps those in its sub-domain. Collective.
    fn pour(&mut self) -> talus::Result<()> {
        let (world, sim) = (&self.world, &mut self.sim);
        let owned = sim.owned_count();
        let batch = sim.pour_grains(self.r_max, |p, lo, hi| {
            let mut local = Vec::new();
            for (x, r) in p.positions()[..owned].iter().zip(p.radii()) {
                if x.cmpge(lo).all() && x.cmple(hi).all() {
                    local.extend_from_slice(&[x.x, x.y, x.z, *r]);
                }
            }
            let all = all_gather_f64(world, &local);
            all.chunks_exact(4).map(|c| NewParticle { position: DVec3::new(c[0], c[1], c[2]), radius: c[3] }).collect()
        });
        let batch = Self::agree_ok(&self.world, self.rank, batch)?;
        // The new particles need ghosts and list entries: rebuild now, and evaluate the
        // forces again with the histories held, as a serial run does after adding particles
        // (the new ones then feel gravity in their first half kick).
        self.rebuild(batch)?;
        self.reevaluate()
    }

    /// The forces evaluated again without advancing the histories (after a repartition that
    /// added particles), the ghosts' part returned, and the clumps' forces gathered from
    /// their members without a kick. Collective.
    fn reevaluate(&mut self) -> talus::Result<()> {
        let r = self.sim.reevaluate_forces();
        self.reverse();
        let r = r.and_then(|_| self.sim.close_bodies(false));
        Self::agree(&self.world, self.rank, r.err())
    }

    /// Runs `n` steps; stops every rank at the first error on any. Collective.
    pub fn run(&mut self, n: u64) -> talus::Result<()> {
        for s in 0..n {
            if let Err(e) = self.advance(s + 1 < n) {
                self.kick_pending = false;
                return Err(e);
            }
        }
        debug_assert!(!self.kick_pending);
        self.check()
    }

    /// An error from the last step's forces on any rank, on every rank. Collective.
    pub fn check(&mut self) -> talus::Result<()> {
        let e = self.sim.failure();
        Self::agree(&self.world, self.rank, e)
    }

    /// The whole system's totals, on every rank. Collective.
    pub fn totals(&self) -> Totals {
        let s = &self.sim;
        let (kt, kr) = s.kinetic_energy();
        let n = s.owned_count();
        let free = s.particles().fixed()[..n].iter().filter(|f| !**f).count();
        let (pm, am) = (s.momentum(), s.angular_momentum());
        let mut v = vec![
            n as f64,
            free as f64,
            kt,
            kr,
            s.gravitational_energy(),
            s.elastic_energy(),
            s.contact_count() as f64,
            s.pair_contact_count() as f64,
            pm.x,
            pm.y,
            pm.z,
            am.x,
            am.y,
            am.z,
        ];
        v.extend(s.lost_by_face().map(|l| l as f64));
        for (f, t) in s.wall_forces().iter().zip(s.wall_torques()) {
            v.extend_from_slice(&f.to_array());
            v.extend_from_slice(&t.to_array());
        }
        for (c, m) in s.outlet_removed() {
            v.extend_from_slice(&[*c as f64, *m]);
        }
        let mut g = vec![0.0; v.len()];
        self.world.all_reduce_into(&v[..], &mut g[..], SystemOperation::sum());
        let mut worst = 0.0f64;
        self.world.all_reduce_into(&s.max_overlap_ratio(), &mut worst, SystemOperation::max());
        let nw = s.walls().len();
        let lost_by_face: [u64; 6] = std::array::from_fn(|k| g[14 + k] as u64);
        let base = 20;
        Totals {
            particles: g[0] as u64,
            free: g[1] as u64,
            kinetic_translational: g[2],
            kinetic_rotational: g[3],
            potential_gravity: g[4],
            elastic: g[5],
            contacts: g[6] as u64,
            pair_contacts: g[7] as u64,
            lost: lost_by_face.iter().sum(),
            lost_by_face,
            momentum: DVec3::new(g[8], g[9], g[10]),
            angular_momentum: DVec3::new(g[11], g[12], g[13]),
            max_overlap_ratio: worst,
            wall_forces: (0..nw).map(|w| DVec3::from_slice(&g[base + 6 * w..])).collect(),
            wall_torques: (0..nw).map(|w| DVec3::from_slice(&g[base + 6 * w + 3..])).collect(),
            outlets: (0..s.outlet_removed().len())
                .map(|o| (g[base + 6 * nw + 2 * o] as u64, g[base + 6 * nw + 2 * o + 1]))
                .collect(),
        }
    }

    /// Holds these external forces (N) and torques (N m) on the particles with these stable
    /// ids, all others none, from now until they are set again (the hook of a coupled solver,
    /// [`Simulation::set_external_forces`] of a serial run). Each rank may list any ids, its
    /// own or all of them; a particle keeps its force when it migrates. Collective: every rank
    /// calls it between the same steps, with the same list.
    pub fn set_external_forces(&mut self, by_id: &[(u64, DVec3, DVec3)]) -> talus::Result<()> {
        if !self.sim.clumps().is_empty() {
            return Err(TalusError::Setup(
                "external forces on clumps are not distributed yet: run the coupling threaded".into(),
            ));
        }
        let external: HashMap<u64, (DVec3, DVec3)> = by_id.iter().map(|&(id, f, t)| (id, (f, t))).collect();
        let n = self.sim.owned_count();
        let owned = &self.sim.particles().ids()[..n];
        let (f, t): (Vec<DVec3>, Vec<DVec3>) =
            owned.iter().map(|id| external.get(id).copied().unwrap_or_default()).unzip();
        let set = if external.is_empty() {
            self.sim.clear_external_forces();
            Ok(())
        } else {
            self.sim.set_external_forces(&f, Some(&t))
        };
        self.external = external;
        Self::agree(&self.world, self.rank, set.err())
    }

    /// The whole system's state, merged on rank 0 (`None` elsewhere): particles by id,
    /// histories by key, counters summed. What a serial run of the same scenario would
    /// checkpoint, so it restarts on any number of ranks, or serially. Collective.
    pub fn gather_state(&self) -> Option<Saved> {
        let own = talus::checkpoint::encode(&self.sim.state(), &Provenance::default());
        let parts = gather_bytes(&self.world, &own)?;
        let mut merged: Option<Saved> = None;
        for bytes in parts {
            let s = talus::checkpoint::decode_share(&bytes).expect("a share's own encoding");
            match merged.as_mut() {
                None => merged = Some(s),
                Some(m) => {
                    if !(m.external.is_empty() && s.external.is_empty()) {
                        // A share without external forces holds zero ones.
                        let none = (DVec3::ZERO, DVec3::ZERO);
                        m.external.resize(m.particles.len(), none);
                        m.external
                            .extend(s.external.iter().copied().chain(std::iter::repeat(none)).take(s.particles.len()));
                    }
                    m.particles.extend(s.particles);
                    m.bodies.extend(s.bodies);
                    m.x_ref.extend(s.x_ref);
                    m.pair_hist.extend(s.pair_hist);
                    m.wall_hist.extend(s.wall_hist);
                    for (a, b) in m.lost.iter_mut().zip(s.lost) {
                        *a += b;
                    }
                    for (a, b) in m.outlets.iter_mut().zip(s.outlets) {
                        (a.0, a.1) = (a.0 + b.0, a.1 + b.1);
                    }
                }
            }
        }
        let mut m = merged.expect("rank 0's own share");
        let mut order: Vec<usize> = (0..m.particles.len()).collect();
        order.sort_by_key(|&i| m.particles[i].id);
        let with_ref = m.x_ref.len() == m.particles.len();
        m.x_ref = if with_ref { order.iter().map(|&i| m.x_ref[i]).collect() } else { Vec::new() };
        m.particles = order.iter().map(|&i| m.particles[i]).collect();
        if !m.external.is_empty() {
            m.external = order.iter().map(|&i| m.external[i]).collect();
        }
        // Bodies in their members' order, as a serial run keeps them.
        m.bodies.sort_by_key(|b| b.members.iter().copied().min());
        m.pair_hist.sort_by_key(|(k, _)| *k);
        m.wall_hist.sort_by_key(|(k, _)| *k);
        Some(m)
    }

    /// A checkpoint of the whole system (see [`Distributed::gather_state`]), on rank 0.
    /// Collective.
    pub fn checkpoint(&self, provenance: &Provenance) -> Option<Vec<u8>> {
        self.gather_state().map(|s| talus::checkpoint::encode(&s, provenance))
    }

    /// Particles per rank, on every rank. Collective.
    pub fn counts(&self) -> Vec<u64> {
        let n = self.sim.owned_count() as u64;
        let mut all = vec![0u64; self.size];
        self.world.all_gather_into(&n, &mut all[..]);
        all
    }
}

/// Every rank's `local` values, concatenated in rank order, on every rank. Collective.
pub fn all_gather_f64(world: &SimpleCommunicator, local: &[f64]) -> Vec<f64> {
    let size = world.size() as usize;
    let n = local.len() as i32;
    let mut counts = vec![0i32; size];
    world.all_gather_into(&n, &mut counts[..]);
    let d = displs(&counts);
    // A spare element each (see `Distributed::exchange_bytes`).
    let mut all = vec![0.0f64; counts.iter().sum::<i32>() as usize + 1];
    let mut send = local.to_vec();
    send.push(0.0);
    {
        let mut recv = PartitionMut::new(&mut all[..], &counts[..], &d[..]);
        world.all_gather_varcount_into(&send[..local.len()], &mut recv);
    }
    all.pop();
    all
}

/// Every rank's bytes on rank 0, one vector per rank (`None` elsewhere). Collective.
pub fn gather_bytes(world: &SimpleCommunicator, own: &[u8]) -> Option<Vec<Vec<u8>>> {
    let size = world.size() as usize;
    let root = world.process_at_rank(0);
    let n = own.len() as i32;
    if world.rank() == 0 {
        let mut counts = vec![0i32; size];
        root.gather_into_root(&n, &mut counts[..]);
        let d = displs(&counts);
        let mut all = vec![0u8; counts.iter().sum::<i32>() as usize + 1];
        {
            let mut recv = PartitionMut::new(&mut all[..], &counts[..], &d[..]);
            root.gather_varcount_into_root(own, &mut recv);
        }
        Some((0..size).map(|r| all[d[r] as usize..(d[r] + counts[r]) as usize].to_vec()).collect())
    } else {
        root.gather_into(&n);
        root.gather_varcount_into(own);
        None
    }
}
