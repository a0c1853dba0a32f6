//! The particle–particle stage: gravity and every pair force and torque, deterministic for
//! any number of threads, fused with the next step's opening pass where no wall needs the
//! forces first.
//!
//! The particles are cut into blocks of [`force_block`] consecutive indices. Each block, on
//! its own (in parallel), starts its particles at gravity and runs its rows of the half list
//! in order, adding each pair's contribution to i and, when j is in the same block, to j at
//! once (the serial scatter, restricted to the block); a contribution to a j of a later block
//! is kept in the block's [`CrossBuf`] ([`pass`]). Then each block adds the contributions kept
//! for its particles by earlier blocks, block after block, each in its pair order. Every
//! particle's sum therefore has one order, fixed by the list and the block size; threads only
//! decide which block runs where ([`threaded`]). Without threads each block goes through both
//! passes before the next (every row's partners come after it, so nothing touches a block's
//! particles once it is through). Only touching pairs that cross a block boundary cost memory
//! (about a tenth of the contacts), unlike one slot per listed pair.
//!
//! With a plain law for every particle pair the rows run through the batched fast path of
//! [`super::lanes`], with the same bits. With the opening fused, each block whose forces are
//! final also goes through the next step's opening pass at once (with threads, as soon as
//! every block whose rows read its particles is through its first pass: see [`BlockDeps`]).

mod pass;
mod threaded;

use std::sync::atomic::AtomicUsize;
use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};

use crate::integrate::{self, Motion, OpenPass, OpenReads, Opened};
use crate::material::PairTable;
use crate::neighbor::{ListRead, PairHistory};
use crate::parallel::{Buffers, Runs, Shared};
use crate::particles::Particles;
use crate::util::heap_bytes as held;

use super::bodies::{PairState, Props};
use super::lanes;
use super::scratch::PairScratch;
pub(super) use pass::separation;
use pass::{add_cross, first_pass, freeze, Block, PassInputs};
use threaded::{run_threaded, Threaded};

/// The largest overlap found, relative to the smaller radius of its pair, and the particle
/// with that radius.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Worst {
    pub ratio: f64,
    pub particle: usize,
}

impl Worst {
    /// Notes the overlap of particles i and j (radii `ri`, `rj`). One division, and only when
    /// the overlap may set a new worst.
    #[inline(always)]
    pub fn note(&mut self, overlap: f64, ri: f64, rj: f64, i: usize, j: usize) {
        let r_min = ri.min(rj);
        if overlap > self.ratio * r_min {
            let ratio = overlap / r_min;
            if ratio > self.ratio {
                *self = Worst { ratio, particle: if ri <= rj { i } else { j } };
            }
        }
    }

    /// The worse of two, the earlier on a tie (as one loop over both would find).
    pub fn or_later(self, later: Worst) -> Worst {
        if later.ratio > self.ratio {
            later
        } else {
            self
        }
    }
}

/// What a pass over pairs found: touching pairs and the worst overlap.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Found {
    pub contacts: usize,
    pub worst: Worst,
}

impl Found {
    /// This, then `later`: contacts added, the worst overlap as one loop over both finds it.
    pub fn and(self, later: Found) -> Found {
        Found { contacts: self.contacts + later.contacts, worst: self.worst.or_later(later.worst) }
    }
}

/// The contributions one force block leaves for particles of later blocks: (j, force to
/// subtract, torque to subtract), in the block's pair order, and the range of the j's.
/// Aligned to two cache lines, so that blocks running on different threads never write to
/// one line (false sharing).
#[derive(Debug, Clone, Default)]
#[repr(align(128))]
pub(crate) struct CrossBuf {
    pub(super) items: Vec<(u32, DVec3, DVec3)>,
    j_min: u32,
    j_max: u32,
    /// The fast path's batch of pairs (made at the block's first use).
    batch: Option<Box<lanes::Batch>>,
}

/// A force block's forces and torques, summed apart from the particles' arrays.
#[derive(Debug, Clone, Default)]
pub(crate) struct BlockForces {
    pub force: Vec<DVec3>,
    pub torque: Vec<DVec3>,
}

/// The threaded stage's record of each block, kept from step to step so that no step
/// allocates it: whether its first pass is over, whether it has been claimed for its second
/// pass and opening, and what its passes found. Scratch, not state: a clone starts with none.
#[derive(Debug, Default)]
pub(crate) struct BlockSched {
    done: Vec<std::sync::atomic::AtomicBool>,
    opening: Vec<std::sync::atomic::AtomicBool>,
    out: Buffers<BlockOut>,
}

/// What a force block's passes found: touching pairs and the worst overlap, what its opening
/// pass found and the time it took.
#[derive(Debug, Default)]
struct BlockOut {
    found: Found,
    opened: Opened,
    t_open: Duration,
}

impl BlockSched {
    /// `nb` blocks, none through a pass.
    fn reset(&mut self, nb: usize) {
        for flags in [&mut self.done, &mut self.opening] {
            flags.resize_with(nb, Default::default);
            flags.iter_mut().for_each(|f| *f.get_mut() = false);
        }
        self.out.resize(nb);
        (0..nb).for_each(|b| *self.out.get_mut(b) = BlockOut::default());
    }

    pub(super) fn bytes(&self) -> usize {
        held(&self.done) + held(&self.opening) + self.out.bytes(|_| 0)
    }
}

impl Clone for BlockSched {
    fn clone(&self) -> Self {
        BlockSched::default()
    }
}

/// Per force block of `size` of the `particles` particles, for the neighbour list of build
/// `list` (`ListRead::generation`): the first block whose rows read particles of the
/// block, and the last block whose particles the rows of blocks 0..=b read ([`block_deps`]).
/// The threaded schedule's safety rests on it describing the list in use.
#[derive(Debug, Clone, Default)]
pub(crate) struct BlockDeps {
    size: usize,
    particles: usize,
    list: Option<u64>,
    of: Vec<(u32, u32)>,
}

impl BlockDeps {
    /// Made anew unless it describes blocks of `bs` of the `n` particles of `list` already.
    fn update(&mut self, list: &ListRead, bs: usize, n: usize) {
        let built = Some(list.generation);
        if (self.size, self.particles, self.list) != (bs, n, built) {
            *self = BlockDeps { size: bs, particles: n, list: built, of: block_deps(list.start, list.partner, bs, n) };
        }
    }

    pub(super) fn bytes(&self) -> usize {
        held(&self.of)
    }
}

/// The particles lo..hi of force block `b` (blocks of `bs` of the `n` particles).
fn block_range(b: usize, bs: usize, n: usize) -> (usize, usize) {
    (b * bs, ((b + 1) * bs).min(n))
}

/// Particles per force block for `n` particles: a function of n alone, never of the number
/// of threads, so that the order of every sum is the same for any number of threads.
pub(crate) fn force_block(n: usize) -> usize {
    (n / 32).next_power_of_two().clamp(2048, 16384)
}

/// The next step's opening pass, fused into the pair stage: its parameters, and what it reads
/// that the pair passes do not (inverse masses, the list's reference positions).
pub(super) struct FusedOpening<'a> {
    pub pass: OpenPass,
    pub inv_mass: &'a [f64],
    pub x_ref: &'a [DVec3],
}

/// What the pair stage found, and with the opening fused what the opening found and the time
/// it took (the opening's share of the stage's time).
pub(super) struct PairStageOut {
    pub found: Found,
    pub opened: Option<Opened>,
    pub open_time: Duration,
}

/// What the pair stage reads besides the particles and the list: the laws, gravity, the
/// owned particles, and how the histories advance.
pub(super) struct PairSettings<'a> {
    pub table: &'a PairTable,
    /// The one plain law of every particle pair, when there is one (the fast path).
    pub plain: Option<lanes::Plain>,
    pub gravity: DVec3,
    /// Particles from this index on are ghosts of a distributed run.
    pub owned: usize,
    /// The time step the histories advance by (0: evaluate without advancing).
    pub dt_hist: f64,
    pub update_history: bool,
}

/// Gravity and every pair force and torque (see the module's text). `open`: the next step's
/// opening pass, fused.
pub(super) fn pair_forces(
    p: &mut Particles,
    (list, hist): (ListRead, &mut PairHistory),
    settings: &PairSettings,
    scratch: &mut PairScratch,
    open: Option<OpenPass>,
    pool: Option<&rayon::ThreadPool>,
) -> PairStageOut {
    let n = p.len();
    if n == 0 {
        return PairStageOut {
            found: Found::default(),
            opened: open.map(|_| Opened::default()),
            open_time: Duration::ZERO,
        };
    }
    let bs = force_block(n);
    let nb = n.div_ceil(bs);
    scratch.cross.resize(nb);
    if pool.is_some() {
        scratch.deps.update(&list, bs, n);
    }
    if open.is_some() {
        let threads = pool.map_or(1, |pool| pool.current_num_threads().clamp(1, nb));
        scratch.block_forces.at_least(threads);
        for k in 0..threads {
            let BlockForces { force, torque } = scratch.block_forces.get_mut(k);
            if force.len() < bs.min(n) {
                force.resize(bs.min(n), DVec3::ZERO);
                torque.resize(bs.min(n), DVec3::ZERO);
            }
        }
    }
    // Taken out for the stage (only read) and put back, as the forces are.
    let external = (std::mem::take(&mut p.external_force), std::mem::take(&mut p.external_torque));
    let inp = PassInputs {
        start: list.start,
        partner: list.partner,
        row: list.row,
        direct: list.direct,
        image: list.image,
        table: settings.table,
        plain: settings.plain.as_ref(),
        gravity: settings.gravity,
        owned: settings.owned,
        external: (!external.0.is_empty()).then_some((&external.0[..], &external.1[..])),
        dt_hist: settings.dt_hist,
        update_history: settings.update_history,
    };
    // Forces and torques are written by blocks, everything else only read.
    let (mut force, mut torque) = (std::mem::take(&mut p.force), std::mem::take(&mut p.torque));
    let out = {
        // Positions, velocities and spins as cells: a block's opening pass writes its own while
        // later blocks' pair passes read theirs (see `threaded` for why they never meet).
        let Particles {
            position,
            velocity,
            omega,
            orientation,
            radius,
            mass,
            inv_mass,
            inv_inertia,
            fixed,
            material,
            ..
        } = &mut *p;
        let orientation = Shared::cells(orientation);
        let st = PairState {
            position: Shared::cells(position),
            velocity: Shared::cells(velocity),
            omega: Shared::cells(omega),
            props: Props { radius, mass, fixed, material, inv_inertia },
        };
        let fused = open.map(|pass| FusedOpening { pass, inv_mass, x_ref: list.x_ref });
        let stage = Stage { inp: &inp, st: &st, orientation, open: fused.as_ref(), bs, n };
        match pool {
            Some(pool) => stage.threaded(pool, scratch, &mut force, &mut torque, hist),
            None => stage.serial(scratch, &mut force, &mut torque, hist),
        }
    };
    (p.force, p.torque) = (force, torque);
    (p.external_force, p.external_torque) = external;
    out
}

/// One pair stage's shared reads.
struct Stage<'a> {
    inp: &'a PassInputs<'a>,
    st: &'a PairState<'a>,
    orientation: &'a [Shared<DQuat>],
    open: Option<&'a FusedOpening<'a>>,
    bs: usize,
    n: usize,
}

impl Stage<'_> {
    /// Serially, block after block through both passes and the opening pass: once blocks
    /// 0..=b are through the first pass, nothing reads or adds to block b's particles any
    /// more (every row's partners come after it). Nothing is allocated. With the opening
    /// fused, nothing reads a block's forces after its opening: they are summed in one
    /// block's scratch, which stays in the cache, and the particles' force arrays are
    /// neither written nor read (each one of them is 24 bytes per particle to and from
    /// memory at every step). The same sums.
    fn serial(
        &self,
        scratch: &mut PairScratch,
        force: &mut [DVec3],
        torque: &mut [DVec3],
        hist: &mut PairHistory,
    ) -> PairStageOut {
        let (start, n, bs) = (self.inp.start, self.n, self.bs);
        let (mut found, mut opened, mut t_open) = (Found::default(), Opened::default(), Duration::ZERO);
        // The blocks' pieces, in order: its rows lo..hi, its forces and torques, its piece of
        // the history.
        let mut hist_rest = hist.view_mut();
        let (mut f_rest, mut t_rest) = (force, torque);
        for b in 0..n.div_ceil(bs) {
            let (lo, hi) = block_range(b, bs, n);
            let hist;
            (hist, hist_rest) = hist_rest.split_at((start[hi] - start[lo]) as usize);
            let (fb, fr) = std::mem::take(&mut f_rest).split_at_mut(hi - lo);
            let (tb, tr) = std::mem::take(&mut t_rest).split_at_mut(hi - lo);
            (f_rest, t_rest) = (fr, tr);
            let (fb, tb) = match self.open {
                Some(_) => {
                    let BlockForces { force, torque } = scratch.block_forces.get_mut(0);
                    (&mut force[..hi - lo], &mut torque[..hi - lo])
                }
                None => (fb, tb),
            };
            let blk = Block { lo, hi, hist, force: &mut *fb, torque: &mut *tb, cross: scratch.cross.get_mut(b) };
            found = found.and(first_pass(self.inp, self.st, blk));
            for a in 0..b {
                add_cross(lo, fb, tb, scratch.cross.get_mut(a));
            }
            freeze(self.st.props.fixed, lo, fb, tb);
            if let Some(o) = self.open {
                let t0 = Instant::now();
                // SAFETY: one thread, and block b's pair pass is over: nothing else touches its
                // state while these slices live.
                let m = unsafe { motion_mut(self.st, self.orientation, lo..hi) };
                opened = opened.and(open_block(self.st, o, lo, (&*fb, &*tb), m));
                t_open += t0.elapsed();
            }
        }
        PairStageOut { found, opened: self.open.map(|_| opened), open_time: t_open }
    }

    /// Both passes of every block in one parallel region ([`threaded`]).
    fn threaded(
        &self,
        pool: &rayon::ThreadPool,
        scratch: &mut PairScratch,
        force: &mut [DVec3],
        torque: &mut [DVec3],
        hist: &mut PairHistory,
    ) -> PairStageOut {
        let nb = self.n.div_ceil(self.bs);
        let threads = pool.current_num_threads().clamp(1, nb);
        scratch.sched.reset(nb);
        let th = Threaded {
            inp: self.inp,
            st: self.st,
            orientation: self.orientation,
            open: self.open,
            bs: self.bs,
            n: self.n,
            deps: &scratch.deps,
            sched: &scratch.sched,
            crosses: &scratch.cross,
            scratch: &scratch.block_forces,
            force: Shared::cells(force),
            torque: Shared::cells(torque),
            hist: hist.cells(),
            n_open: AtomicUsize::new(0),
            runs: Runs::new(nb, threads),
        };
        let (found, opened, t_open) = run_threaded(pool, &th, threads);
        PairStageOut { found, opened: self.open.map(|_| opened), open_time: t_open }
    }
}

/// The next step's opening pass over a block (from particle `lo`) whose forces `f`, `t` are
/// final.
fn open_block(st: &PairState, o: &FusedOpening, lo: usize, (f, t): (&[DVec3], &[DVec3]), m: Motion) -> Opened {
    let hi = lo + f.len();
    let n = st.props.radius.len();
    let read = OpenReads {
        force: f,
        torque: t,
        inv_mass: &o.inv_mass[lo..hi],
        inv_inertia: &st.props.inv_inertia[lo..hi],
        fixed: &st.props.fixed[lo..hi],
        // The fused opening runs only without clumps (`Simulation::step`).
        body: &[][..],
        x_ref: if o.x_ref.len() == n { &o.x_ref[lo..hi] } else { &[][..] },
    };
    integrate::open_chunk(lo, m, &read, &o.pass)
}

/// Per block of `bs` of the `n` particles, for the list `start`/`partner`: the first block
/// whose rows read particles of the block, and the last block whose particles the rows of the
/// blocks up to this one read (see [`BlockDeps`]).
fn block_deps(start: &[u32], partner: &[u32], bs: usize, n: usize) -> Vec<(u32, u32)> {
    let nb = n.div_ceil(bs);
    // The last particle each block's rows read (its own last one at least).
    let reach: Vec<usize> = (0..nb)
        .map(|b| {
            let (lo, hi) = block_range(b, bs, n);
            let rows = &partner[start[lo] as usize..start[hi] as usize];
            rows.iter().map(|&j| j as usize).max().unwrap_or(0).max(hi - 1)
        })
        .collect();
    let first: Vec<u32> = (0..nb).map(|c| (0..=c).find(|&b| reach[b] >= c * bs).unwrap_or(c) as u32).collect();
    (0..nb)
        .map(|b| {
            let last = (b..nb).rev().find(|&c| first[c] as usize <= b).unwrap_or(b);
            (first[b], last as u32)
        })
        .collect()
}

/// The particles `r`'s motion in `st` (and `orientation`) as mutable slices.
///
/// # Safety
/// Nothing else reads or writes these particles' positions, orientations, velocities or spins
/// while the slices live.
unsafe fn motion_mut<'a>(
    st: &PairState<'a>,
    orientation: &'a [Shared<DQuat>],
    r: std::ops::Range<usize>,
) -> Motion<'a> {
    // SAFETY: the caller's promise is the one `Shared::slice_mut` asks for.
    unsafe {
        Motion {
            position: Shared::slice_mut(st.position, r.clone()),
            orientation: Shared::slice_mut(orientation, r.clone()),
            velocity: Shared::slice_mut(st.velocity, r.clone()),
            omega: Shared::slice_mut(st.omega, r),
        }
    }
}

#[cfg(test)]
mod tests {
    /// Three blocks of two particles; rows 0 → {1, 3}, 2 → {3}, 4 → {5}: block 0 reads block 1,
    /// nothing reads block 2 from outside.
    #[test]
    fn block_deps_follow_the_rows() {
        let (start, partner) = ([0, 2, 2, 3, 3, 4, 4], [1, 3, 3, 5]);
        assert_eq!(super::block_deps(&start, &partner, 2, 6), [(0, 1), (0, 1), (2, 2)]);
        // A row of block 0 reaching block 2 makes block 2 wait for blocks 0 and 1.
        let (start, partner) = ([0, 2, 2, 3, 3, 4, 4], [1, 5, 3, 5]);
        assert_eq!(super::block_deps(&start, &partner, 2, 6), [(0, 2), (0, 2), (0, 2)]);
    }
}
