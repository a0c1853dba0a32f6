//! The threaded schedule of the pair stage: both passes of every block in one parallel region.
//!
//! Each thread runs the first passes of a run of consecutive blocks, then takes single blocks
//! from the end of the longest run left ([`Runs`]). A block's second pass (and its opening
//! for the next step) follows as soon as the first passes of every block whose rows reach it
//! are over ([`BlockDeps`]), usually at once on the thread whose cache holds it. The same
//! arithmetic per particle, and the same order of every sum, as serially. Nothing is
//! allocated: the blocks' flags and results are kept from step to step ([`BlockSched`]).

use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
use std::time::{Duration, Instant};

use glam::{DQuat, DVec3};

use crate::integrate::Opened;
use crate::neighbor::HistCells;
use crate::parallel::{Buffers, Runs, Shared};

use super::super::bodies::PairState;
use super::pass::{add_cross, first_pass, freeze, Block, PassInputs};
use super::{block_range, open_block, BlockDeps, BlockForces, BlockSched, CrossBuf, Found, FusedOpening};

/// Everything the threads of one pair stage share.
pub(super) struct Threaded<'a> {
    pub inp: &'a PassInputs<'a>,
    pub st: &'a PairState<'a>,
    pub orientation: &'a [Shared<DQuat>],
    pub open: Option<&'a FusedOpening<'a>>,
    /// The block size and the particle count.
    pub bs: usize,
    pub n: usize,
    pub deps: &'a BlockDeps,
    pub sched: &'a BlockSched,
    pub crosses: &'a Buffers<CrossBuf>,
    pub scratch: &'a Buffers<BlockForces>,
    /// Forces, torques and the pairs' history as cells: a block's share of them is written by
    /// one thread at a time, as the schedule keeps them apart.
    pub force: &'a [Shared<DVec3>],
    pub torque: &'a [Shared<DVec3>],
    pub hist: HistCells<'a>,
    /// Blocks claimed for their second pass.
    pub n_open: AtomicUsize,
    pub runs: Runs,
}

/// What the stage found, over the blocks in block order (as the serial loop finds it), and
/// the opening's share of the stage's time (its time summed over the threads, divided by
/// their number).
pub(super) fn run_threaded(pool: &rayon::ThreadPool, th: &Threaded, threads: usize) -> (Found, Opened, Duration) {
    Runs::on_threads(pool, threads, |t| th.work(t));
    let (mut found, mut opened, mut t_open) = (Found::default(), Opened::default(), Duration::ZERO);
    for b in 0..th.nb() {
        let slot = th.sched.out.lock(b);
        (found, opened) = (found.and(slot.found), opened.and(slot.opened));
        t_open += slot.t_open;
    }
    (found, opened, t_open / threads as u32)
}

impl Threaded<'_> {
    fn nb(&self) -> usize {
        self.n.div_ceil(self.bs)
    }

    /// Thread `t`'s loop: first passes of its run (each block's second pass as soon as it is
    /// ready), then whatever second pass is ready, until every block is through.
    fn work(&self, t: usize) {
        let (deps, done, claimed) = (&self.deps.of, &self.sched.done, &self.sched.opening);
        let nb = self.nb();
        let mut idle = 0u32;
        // Only with the opening fused: otherwise the forces must reach the arrays.
        let mut own = self.open.map(|_| self.scratch.lock(t));
        loop {
            if self.n_open.load(SeqCst) == nb {
                break;
            }
            if let Some(b) = self.runs.next(t) {
                let at_once = own.is_some()
                    && (deps[b].0 as usize..b).all(|a| done[a].load(SeqCst))
                    && !claimed[b].swap(true, SeqCst);
                if at_once {
                    self.n_open.fetch_add(1, SeqCst);
                }
                self.first(b, own.as_deref_mut().filter(|_| at_once));
                // The block itself, and those after it that waited for it.
                for c in b..=deps[b].1 as usize {
                    if deps[c].0 as usize <= b && !claimed[c].load(SeqCst) && self.ready(c) {
                        self.try_open(c);
                    }
                }
            } else if let Some(c) = (0..nb).find(|&c| !claimed[c].load(SeqCst) && self.ready(c)) {
                self.try_open(c);
            } else {
                // The first passes some opening waits for are under way elsewhere (more
                // threads than cores: let the one that holds them run).
                idle += 1;
                if idle % 64 == 0 {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
        }
    }

    /// Block c can be opened once the first passes of the blocks from the first one whose
    /// rows reach it up to c itself are over (earlier blocks never read it).
    fn ready(&self, c: usize) -> bool {
        (self.deps.of[c].0 as usize..=c).all(|b| self.sched.done[b].load(SeqCst))
    }

    fn try_open(&self, c: usize) {
        if !self.sched.opening[c].swap(true, SeqCst) {
            self.n_open.fetch_add(1, SeqCst);
            self.second(c);
        }
    }

    /// Block b's first pass. Its forces go to its part of the arrays, for its second pass; or,
    /// with `scratch` (block b claimed for opening at once: the blocks whose rows reach it are
    /// through their first passes), to a thread's scratch, and its second pass and opening
    /// follow at once.
    fn first(&self, b: usize, scratch: Option<&mut BlockForces>) {
        let (lo, hi) = block_range(b, self.bs, self.n);
        let start = self.inp.start;
        // SAFETY: `runs` hands block b out once, and the history of its rows' pairs
        // (start[lo]..start[hi]) belongs to no other block.
        let hist = unsafe { self.hist.range(start[lo] as usize..start[hi] as usize) };
        let pass = |hist, force: &mut [DVec3], torque: &mut [DVec3]| {
            let blk = Block { lo, hi, hist, force, torque, cross: &mut self.crosses.lock(b) };
            self.sched.out.lock(b).found = first_pass(self.inp, self.st, blk);
        };
        match scratch {
            None => {
                // SAFETY: block b's forces are written by its first pass (this one, run once)
                // and then by its second, which waits for `done[b]`.
                let (fb, tb) =
                    unsafe { (Shared::slice_mut(self.force, lo..hi), Shared::slice_mut(self.torque, lo..hi)) };
                pass(hist, fb, tb);
                self.sched.done[b].store(true, SeqCst);
            }
            Some(BlockForces { force, torque }) => {
                let (sf, sq) = (&mut force[..hi - lo], &mut torque[..hi - lo]);
                pass(hist, &mut *sf, &mut *sq);
                self.sched.done[b].store(true, SeqCst);
                self.second_in(b, sf, sq);
            }
        }
    }

    /// Block c's second pass on the forces its first pass left in the arrays.
    fn second(&self, c: usize) {
        let (lo, hi) = block_range(c, self.bs, self.n);
        // SAFETY: block c's first pass, the only other writer of its forces, is over
        // (`ready(c)`, read after its `done` flag was set), and its second pass runs once
        // (claimed in `opening`); no other block touches them.
        let (fb, tb) = unsafe { (Shared::slice_mut(self.force, lo..hi), Shared::slice_mut(self.torque, lo..hi)) };
        self.second_in(c, fb, tb);
    }

    /// Block c's second pass and opening, its forces in `fb`, `tb`.
    fn second_in(&self, c: usize, fb: &mut [DVec3], tb: &mut [DVec3]) {
        let lo = c * self.bs;
        // Blocks before the first one that reaches this one leave it nothing (and may still
        // be running).
        for a in self.deps.of[c].0 as usize..c {
            add_cross(lo, fb, tb, &self.crosses.lock(a));
        }
        freeze(self.st.props.fixed, lo, fb, tb);
        if let Some(o) = self.open {
            let t0 = Instant::now();
            // SAFETY: block c is claimed once (`opening`), and opened only when the first
            // passes of blocks deps[c].0..=c are all over (`ready`, or for a block opened at
            // once the check before its first pass). A first pass still running is then of a
            // later block, whose rows read only particles after their own (every row's
            // partners come after it), or of a block before deps[c].0, whose rows read no
            // particle of block c (`block_deps`, made from this very list: see
            // `BlockDeps::list`). Nothing else reads or writes block c's state while it is
            // opened.
            let m = unsafe { super::motion_mut(self.st, self.orientation, lo..lo + fb.len()) };
            let opened = open_block(self.st, o, lo, (&*fb, &*tb), m);
            let mut slot = self.sched.out.lock(c);
            (slot.opened, slot.t_open) = (opened, t0.elapsed());
        }
    }
}
