//! The particle–particle stage: gravity and every pair force and torque, in force blocks that
//! give the same sums for any number of threads, fused with the next step's opening pass.

use glam::DQuat;
use glam::DVec3;
use std::time::Duration;
use std::time::Instant;

use crate::contact::contact_force;
use crate::contact::History;
use crate::contact::RollingModel;
use crate::integrate;
use crate::material::PairTable;
use crate::neighbor::HistMut;
use crate::neighbor::NeighborList;
use crate::parallel::Buffers;
use crate::parallel::Shared;
use crate::particles::Particles;
use crate::util::heap_bytes as held;

use super::bodies::pair_input;
use super::bodies::Bodies;
use super::bodies::PairState;
use super::bodies::Props;
use super::lanes;

/// What one pair contributes: the force on i (j feels −force), the torque added to i and the
/// torque subtracted from j.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PairOut {
    force: DVec3,
    ti: DVec3,
    tj: DVec3,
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

/// The contact of listed pair k = (i, j) (`hist` index k) at separation `d` (the minimum
/// image of xᵢ − xⱼ): updates its history and the worst overlap ratio; `None` when the pair is
/// apart (history reset) or its bond broke.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn pair_kernel<B: Bodies>(
    p: &B,
    table: &PairTable,
    d: DVec3,
    i: usize,
    j: usize,
    hist: &mut HistMut,
    k: usize,
    dt_hist: f64,
    update_history: bool,
    worst: &mut (f64, usize),
) -> Option<PairOut> {
    let (r_i, r_j) = (p.radius(i), p.radius(j));
    let rs = r_i + r_j;
    let dist2 = d.length_squared();
    if dist2 >= rs * rs {
        if !hist.live(k) {
            return None;
        }
        if !hist.bonded(k) {
            hist.set(k, History::default());
            return None;
        }
    }
    let dist = dist2.sqrt();
    let overlap = rs - dist;
    // Coincident centres (only a broken input makes them): push apart along x.
    // One division for the normal, and none for the overlap check unless it sets a new worst.
    let n = if dist > 0.0 { d * (1.0 / dist) } else { DVec3::X };
    let r_min = r_i.min(r_j);
    if overlap > worst.0 * r_min {
        let ratio = overlap / r_min;
        if ratio > worst.0 {
            *worst = (ratio, if r_i <= r_j { i } else { j });
        }
    }
    let props = table.particle(p.material(i), p.material(j));
    let (c, ai, aj) = pair_input(p, i, j, n, overlap, props.law.rolling != RollingModel::None);
    let mut h = hist.get(k);
    let cf = contact_force(props, &c, &mut h, dt_hist);
    if update_history || cf.broken {
        hist.set(k, h);
    }
    if cf.broken {
        return None;
    }
    let nxt = c.n.cross(cf.tangential);
    Some(PairOut { force: cf.force, ti: cf.torque - ai * nxt, tj: cf.torque + aj * nxt })
}

/// The particles lo..hi of force block `b` (blocks of `bs` of the `n` particles).
pub(super) fn block_range(b: usize, bs: usize, n: usize) -> (usize, usize) {
    (b * bs, ((b + 1) * bs).min(n))
}

/// Particles per force block for `n` particles: a function of n alone, never of the number
/// of threads, so that the order of every sum is the same for any number of threads.
pub(crate) fn force_block(n: usize) -> usize {
    (n / 32).next_power_of_two().clamp(2048, 16384)
}

/// Gravity and every pair force and torque, deterministic for any number of threads.
///
/// The particles are cut into blocks of [`force_block`] consecutive indices. Each block, on
/// its own (in parallel), starts its particles at gravity and runs its rows of the half list
/// in order, adding each pair's contribution to i and, when j is in the same block, to j at
/// once (the serial scatter, restricted to the block); a contribution to a j of a later block
/// is kept in the block's [`CrossBuf`]. Then each block adds the contributions kept for its
/// particles by earlier blocks, block after block, each in its pair order. Every particle's
/// sum therefore has one order, fixed by the list and the block size; threads only decide
/// which block runs where. Without threads each block goes through both passes before the
/// next (every row's partners come after it, so nothing touches a block's particles once it
/// is through). Only touching pairs that cross a block boundary cost memory (about a tenth of
/// the contacts), unlike one slot per listed pair.
///
/// With `plain` (one plain law for every particle pair) the rows run through the batched fast
/// path of [`lanes`], with the same bits. With `open`, each block whose forces are final also
/// goes through the next step's opening pass, at once (with threads, as soon as every block
/// whose rows read its particles is through its first pass: see [`block_deps`]). Returns the
/// number of touching pairs, the worst overlap ratio (reduced in block order, as the serial
/// loop finds it), and with `open` what the opening pass found and the time it took.
#[allow(clippy::too_many_arguments)]
pub(super) fn pair_forces(
    p: &mut Particles,
    owned: usize,
    nl: &mut NeighborList,
    table: &PairTable,
    plain: Option<lanes::Plain>,
    g: DVec3,
    dt_hist: f64,
    update_history: bool,
    cross: &mut Buffers<CrossBuf>,
    scratch: &mut Buffers<BlockForces>,
    sched: &mut BlockSched,
    open: Option<FusedOpen>,
    pool: Option<&rayon::ThreadPool>,
) -> (usize, (f64, usize), Option<(Opened, Duration)>) {
    let n = p.len();
    if n == 0 {
        return (0, (0.0, 0), open.map(|_| ((None, false), Duration::ZERO)));
    }
    let bs = force_block(n);
    let nb = n.div_ceil(bs);
    cross.resize(nb);
    // Forces and torques are written by blocks, everything else only read.
    let b = &nl.blocks;
    if pool.is_some() && (b.size, b.particles, b.of.len()) != (bs, n, nb) {
        nl.blocks =
            crate::neighbor::BlockDeps { size: bs, particles: n, of: block_deps(&nl.start, &nl.partner, bs, n) };
    }
    let (mut force, mut torque) = (std::mem::take(&mut p.force), std::mem::take(&mut p.torque));
    // With the opening fused, a block opened at once after its first pass (always without
    // threads) sums its forces in its thread's scratch: see the serial case below.
    if open.is_some() {
        let threads = pool.map_or(1, |pool| pool.current_num_threads().clamp(1, nb));
        scratch.at_least(threads);
        for k in 0..threads {
            let (f, t) = scratch.get_mut(k);
            if f.len() < bs.min(n) {
                f.resize(bs.min(n), DVec3::ZERO);
                t.resize(bs.min(n), DVec3::ZERO);
            }
        }
    }
    let (start, partner, periodic, direct, row) = (&nl.start, &nl.partner, &nl.periodic, &nl.direct, &nl.row);
    let deps = &nl.blocks.of;
    {
        // Positions, velocities and spins as cells: a block's opening pass writes its own while
        // later blocks' pair passes read theirs (see `second` below for why they never meet).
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
        let (inv_mass, inv_inertia, fixed) = (&inv_mass[..], st.props.inv_inertia, st.props.fixed);
        let block = |pr: &PairState,
                     (lo, hi, mut hist, f, t, buf): (
            usize,
            usize,
            HistMut,
            &mut [DVec3],
            &mut [DVec3],
            &mut CrossBuf,
        )| {
            if g.to_array().map(f64::to_bits) == [0; 3] {
                // m·(+0) is +0 for every mass: the masses need not be read.
                f.fill(DVec3::ZERO);
            } else {
                for i in lo..hi {
                    // A ghost collects only its contacts' forces, for its owner.
                    f[i - lo] = if pr.fixed(i) || i >= owned { DVec3::ZERO } else { pr.mass(i) * g };
                }
            }
            t.fill(DVec3::ZERO);
            buf.items.clear();
            (buf.j_min, buf.j_max) = (u32::MAX, 0);
            let base = start[lo] as usize;
            let mut contacts = 0usize;
            let mut worst = (0.0_f64, 0usize);
            let (pos, rad, per) = (pr.position, pr.props.radius, periodic.imager());
            let sep = |i: usize, j: usize| separation(pos, direct, &per, i, j);
            let CrossBuf { items, j_min, j_max, batch } = buf;
            // A contribution to i and to j: at once within the block, kept for later
            // blocks otherwise (see [`Scatter`]).
            let mut sc = Scatter { f, t, lo, hi, items, j_min, j_max };
            if let Some(law) = &plain {
                // The fast path: the candidates of many rows in one batch, evaluated lane by
                // lane (see `lanes`), then applied in list order.
                let bt = &mut **batch.get_or_insert_with(lanes::Batch::new);
                let mut flush = |bt: &mut lanes::Batch, hist: &mut HistMut| {
                    bt.gather(pr, sep, |k| hist.tangential(k - base));
                    bt.run(law, dt_hist);
                    for l in 0..bt.len {
                        let (i, j, k) = (bt.i[l] as usize, bt.j[l], bt.k[l] as usize - base);
                        let (c, q) = (l / lanes::W, l % lanes::W);
                        if !bt.inside[c][q] {
                            hist.set(k, History::default());
                            continue;
                        }
                        let (ri, rj, overlap) = (bt.ri[c][q], bt.rj[c][q], bt.overlap[c][q]);
                        let r_min = ri.min(rj);
                        if overlap > worst.0 * r_min {
                            let ratio = overlap / r_min;
                            if ratio > worst.0 {
                                worst = (ratio, if ri <= rj { i } else { j as usize });
                            }
                        }
                        if update_history {
                            let xi = DVec3::new(bt.xi[0][c][q], bt.xi[1][c][q], bt.xi[2][c][q]);
                            if overlap > 0.0 {
                                hist.set_tangential(k, xi);
                            } else {
                                hist.set(k, History::default());
                            }
                        }
                        contacts += 1;
                        let v = |a: &[lanes::Lanes; 3]| DVec3::new(a[0][c][q], a[1][c][q], a[2][c][q]);
                        sc.add(i, j, v(&bt.f), v(&bt.ti), v(&bt.tj));
                    }
                    bt.len = 0;
                };
                // Lanes taken so far (in a register, not the batch).
                let mut m = 0;
                // One flat loop over the block's listed pairs (row by row, in order), in
                // stretches that fill the batch.
                let (a, b) = (start[lo] as usize, start[hi] as usize);
                let mut k = a;
                while k < b {
                    let live = &hist.live_flags()[k - base..b - base];
                    (m, k) = bt.fill(m, (k, b), (row, partner, live), pos, rad, direct, &per, (pr.velocity, pr.omega));
                    if m == lanes::LANES {
                        bt.len = m;
                        flush(bt, &mut hist);
                        m = 0;
                    }
                }
                if m > 0 {
                    bt.len = m;
                    flush(bt, &mut hist);
                }
                return (contacts, worst);
            }
            // The pairs of a row that touch or hold history, gathered a few at a time.
            const CAND: usize = 32;
            let mut cand = [(0u32, DVec3::ZERO); CAND];
            for i in lo..hi {
                let (a, b) = (start[i] as usize, start[i + 1] as usize);
                let ri = rad[i];
                // First the candidates, in list order, a few at a time (a tight loop: most
                // listed pairs neither touch nor hold history), then their contacts.
                let mut next = a;
                while next < b {
                    let mut m = 0;
                    while next < b && m < CAND {
                        let j = partner[next] as usize;
                        let rs = ri + rad[j];
                        let d = sep(i, j);
                        if d.length_squared() < rs * rs || hist.live(next - base) {
                            cand[m] = (next as u32, d);
                            m += 1;
                        }
                        next += 1;
                    }
                    for &(k, d) in &cand[..m] {
                        let (k, j) = (k as usize, partner[k as usize]);
                        let Some(q) = pair_kernel(
                            pr,
                            table,
                            d,
                            i,
                            j as usize,
                            &mut hist,
                            k - base,
                            dt_hist,
                            update_history,
                            &mut worst,
                        ) else {
                            continue;
                        };
                        contacts += 1;
                        sc.add(i, j, q.force, q.ti, q.tj);
                    }
                }
            }
            (contacts, worst)
        };
        // Counts added and the worst overlap taken in block order, as the serial loop finds it.
        let reduce =
            |(c0, w0): (usize, (f64, usize)), (c, w): (usize, (f64, usize))| (c0 + c, if w.0 > w0.0 { w } else { w0 });
        // The second pass of a block (from particle `lo`): what each earlier block left for its
        // particles, block after block, then a fixed particle feels nothing (as LAMMPS
        // `fix freeze`).
        let add_cross = |lo: usize, f: &mut [DVec3], t: &mut [DVec3], buf: &CrossBuf| {
            let (lo32, hi32) = (lo as u32, (lo + f.len()) as u32);
            if buf.j_max < lo32 || buf.j_min >= hi32 {
                return;
            }
            for &(j, fj, tj) in &buf.items {
                if (lo32..hi32).contains(&j) {
                    f[(j - lo32) as usize] -= fj;
                    t[(j - lo32) as usize] -= tj;
                }
            }
        };
        let freeze = |lo: usize, f: &mut [DVec3], t: &mut [DVec3]| {
            for (o, &fixed) in fixed[lo..lo + f.len()].iter().enumerate() {
                if fixed {
                    (f[o], t[o]) = (DVec3::ZERO, DVec3::ZERO);
                }
            }
        };
        let x_ref = &nl.x_ref;
        // The next step's opening pass over a block whose forces are final.
        let open_block = |o: &FusedOpen, lo: usize, (f, t): (&[DVec3], &[DVec3]), (xs, qs, vs, ws): Motion| {
            let hi = lo + f.len();
            let read = integrate::Opening {
                force: f,
                torque: t,
                inv_mass: &inv_mass[lo..hi],
                inv_inertia: &inv_inertia[lo..hi],
                fixed: &fixed[lo..hi],
                x_ref: if x_ref.len() == n { &x_ref[lo..hi] } else { &[][..] },
            };
            integrate::open_chunk(lo, xs, qs, vs, ws, &read, o.h, o.dt, true, o.lim2, o.rotate)
        };
        let merge = |a: (Option<usize>, bool), b: (Option<usize>, bool)| (integrate::first(a.0, b.0), a.1 | b.1);
        let (contacts, worst, opened, t_open) = match pool {
            Some(pool) => {
                use std::sync::atomic::{AtomicUsize, Ordering::SeqCst};
                // Both passes in one parallel region. Each thread runs the first passes of a
                // run of consecutive blocks, then takes single blocks from the end of the
                // longest run left. A block's second pass (and opening) follows as soon as the
                // first passes of every block whose rows reach it are over (`deps`), usually
                // at once on the thread whose cache holds it. The same arithmetic per
                // particle, and the same order of every sum, as serially. Nothing is
                // allocated: the blocks' flags and results are kept from step to step.
                sched.reset(nb);
                let BlockSched { done, opening: open_claimed, out } = &*sched;
                let crosses = &*cross;
                // Forces, torques and the pairs' history as cells: a block's share of them is
                // written by one thread at a time, as the schedule below keeps them apart.
                let (fc, tc) = (Shared::cells(&mut force), Shared::cells(&mut torque));
                let hc = nl.hist.cells();
                let rows = |b: usize| block_range(b, bs, n);
                // Block c's second pass and opening, its forces in `fb`, `tb`.
                let second_in = |c: usize, fb: &mut [DVec3], tb: &mut [DVec3]| {
                    let lo = c * bs;
                    // Blocks before the first one that reaches this one leave it nothing (and
                    // may still be running).
                    for a in deps[c].0 as usize..c {
                        add_cross(lo, fb, tb, &crosses.lock(a));
                    }
                    freeze(lo, fb, tb);
                    if let Some(o) = &open {
                        let t0 = Instant::now();
                        // SAFETY: block c is claimed once (`open_claimed`), and opened only when
                        // the first passes of blocks deps[c].0..=c are all over (`ready`, or for
                        // a block opened at once the check before its first pass). A first
                        // pass still running is then of a later block, whose rows read only
                        // particles after their own (every row's partners come after it), or of
                        // a block before deps[c].0, whose rows read no particle of block c
                        // (`block_deps`, made from this very list: every build empties it).
                        // Nothing else reads or writes block c's state while it is opened.
                        let m = unsafe { motion_mut(&st, orientation, lo..lo + fb.len()) };
                        let opened = open_block(o, lo, (&*fb, &*tb), m);
                        let mut slot = out.lock(c);
                        (slot.opened, slot.t_open) = (opened, t0.elapsed());
                    }
                };
                // Block c's second pass on the forces its first pass left in the arrays.
                let second = |c: usize| {
                    let (lo, hi) = rows(c);
                    // SAFETY: block c's first pass, the only other writer of its forces, is
                    // over (`ready(c)`, read after its `done` flag was set), and its second pass
                    // runs once (claimed in `open_claimed`); no other block touches them.
                    let (fb, tb) = unsafe { (Shared::slice_mut(fc, lo..hi), Shared::slice_mut(tc, lo..hi)) };
                    second_in(c, fb, tb);
                };
                // Block b's first pass. Its forces go to its part of the arrays, for its second
                // pass; or, with `scratch` (block b claimed for opening at once: the blocks
                // whose rows reach it are through their first passes), to a thread's scratch,
                // and its second pass and opening follow at once.
                let first = |b: usize, scratch: Option<&mut BlockForces>| {
                    let (lo, hi) = rows(b);
                    // SAFETY: `runs` hands block b out once, and the history of its rows' pairs
                    // (start[lo]..start[hi]) belongs to no other block.
                    let h = unsafe { hc.range(start[lo] as usize..start[hi] as usize) };
                    let pass = |h, f: &mut [DVec3], t: &mut [DVec3]| {
                        let found = block(&st, (lo, hi, h, f, t, &mut crosses.lock(b)));
                        out.lock(b).found = found;
                    };
                    match scratch {
                        None => {
                            // SAFETY: block b's forces are written by its first pass (this one,
                            // run once) and then by its second, which waits for `done[b]`.
                            let (fb, tb) = unsafe { (Shared::slice_mut(fc, lo..hi), Shared::slice_mut(tc, lo..hi)) };
                            pass(h, fb, tb);
                            done[b].store(true, SeqCst);
                        }
                        Some((sf, sq)) => {
                            let (sf, sq) = (&mut sf[..hi - lo], &mut sq[..hi - lo]);
                            pass(h, &mut *sf, &mut *sq);
                            done[b].store(true, SeqCst);
                            second_in(b, sf, sq);
                        }
                    }
                };
                let threads = pool.current_num_threads().clamp(1, nb);
                let n_open = AtomicUsize::new(0);
                // Block c can be opened once the first passes of the blocks from the first one
                // whose rows reach it up to c itself are over (earlier blocks never read it):
                // deps[c].0 is that first block.
                let ready = |c: usize| (deps[c].0 as usize..=c).all(|b| done[b].load(SeqCst));
                let try_open = |c: usize| {
                    if !open_claimed[c].swap(true, SeqCst) {
                        n_open.fetch_add(1, SeqCst);
                        second(c);
                    }
                };
                // Each thread starts on a run of consecutive blocks (so that a block's opening
                // finds what its first pass left in the cache, and the blocks it reads are its
                // own), then takes single blocks from the end of the longest run left.
                let runs = crate::parallel::Runs::new(nb, threads);
                let scratch = &*scratch;
                let worker = |t: usize| {
                    let mut idle = 0u32;
                    // Only with the opening fused: otherwise the forces must reach the arrays.
                    let mut own = open.as_ref().map(|_| scratch.lock(t));
                    loop {
                        if n_open.load(SeqCst) == nb {
                            break;
                        }
                        if let Some(b) = runs.next(t) {
                            let at_once = own.is_some()
                                && (deps[b].0 as usize..b).all(|a| done[a].load(SeqCst))
                                && !open_claimed[b].swap(true, SeqCst);
                            if at_once {
                                n_open.fetch_add(1, SeqCst);
                            }
                            first(b, own.as_deref_mut().filter(|_| at_once));
                            // The block itself, and those after it that waited for it.
                            for c in b..=deps[b].1 as usize {
                                if deps[c].0 as usize <= b && !open_claimed[c].load(SeqCst) && ready(c) {
                                    try_open(c);
                                }
                            }
                        } else if let Some(c) = (0..nb).find(|&c| !open_claimed[c].load(SeqCst) && ready(c)) {
                            try_open(c);
                        } else {
                            // The first passes some opening waits for are under way elsewhere
                            // (more threads than cores: let the one that holds them run).
                            idle += 1;
                            if idle % 64 == 0 {
                                std::thread::yield_now();
                            } else {
                                std::hint::spin_loop();
                            }
                        }
                    }
                };
                crate::parallel::Runs::on_threads(pool, threads, worker);
                let (mut acc, mut opened, mut t_open) = ((0, (0.0, 0)), (None, false), Duration::ZERO);
                for b in 0..nb {
                    let slot = out.lock(b);
                    (acc, opened) = (reduce(acc, slot.found), merge(opened, slot.opened));
                    t_open += slot.t_open;
                }
                // The opening's share of the stage's time: its time summed over the threads,
                // divided by their number.
                (acc.0, acc.1, opened, t_open / threads as u32)
            }
            None => {
                // Serially, block after block through both passes and the opening pass: once
                // blocks 0..=b are through the first pass, nothing reads or adds to block b's
                // particles any more (every row's partners come after it). Nothing is allocated.
                // With the opening fused, nothing reads a block's forces after its opening:
                // they are summed in one block's scratch, which stays in the cache, and the
                // particles' force arrays are neither written nor read (each one of them is
                // 24 bytes per particle to and from memory at every step). The same sums.
                let (mut acc, mut opened, mut t_open) = ((0, (0.0, 0)), (None, false), Duration::ZERO);
                // The blocks' pieces, in order: its rows lo..hi, its forces and torques, its
                // piece of the history.
                let mut hist_rest = nl.hist.view_mut();
                let (mut f_rest, mut t_rest) = (&mut force[..], &mut torque[..]);
                for b in 0..nb {
                    let (lo, hi) = block_range(b, bs, n);
                    let h;
                    (h, hist_rest) = hist_rest.split_at((start[hi] - start[lo]) as usize);
                    let (fb, fr) = std::mem::take(&mut f_rest).split_at_mut(hi - lo);
                    let (tb, tr) = std::mem::take(&mut t_rest).split_at_mut(hi - lo);
                    (f_rest, t_rest) = (fr, tr);
                    let (fb, tb) = match open {
                        Some(_) => {
                            let (sf, sq) = scratch.get_mut(0);
                            (&mut sf[..hi - lo], &mut sq[..hi - lo])
                        }
                        None => (fb, tb),
                    };
                    acc = reduce(acc, block(&st, (lo, hi, h, &mut *fb, &mut *tb, cross.get_mut(b))));
                    for a in 0..b {
                        add_cross(lo, fb, tb, cross.get_mut(a));
                    }
                    freeze(lo, fb, tb);
                    if let Some(o) = &open {
                        let t0 = Instant::now();
                        // SAFETY: one thread, and block b's pair pass is over: nothing else
                        // touches its state while these slices live.
                        let m = unsafe { motion_mut(&st, orientation, lo..hi) };
                        opened = merge(opened, open_block(o, lo, (&*fb, &*tb), m));
                        t_open += t0.elapsed();
                    }
                }
                (acc.0, acc.1, opened, t_open)
            }
        };
        (p.force, p.torque) = (force, torque);
        (contacts, worst, open.map(|_| (opened, t_open)))
    }
}

/// Where a force block's pair contributions go: to its own particles `lo..hi` at once (forces
/// `f` and torques `t` from `lo`), to particles of later blocks into `items` (with their range).
pub(super) struct Scatter<'a> {
    f: &'a mut [DVec3],
    t: &'a mut [DVec3],
    lo: usize,
    hi: usize,
    items: &'a mut Vec<(u32, DVec3, DVec3)>,
    j_min: &'a mut u32,
    j_max: &'a mut u32,
}

impl Scatter<'_> {
    /// Pair (i, j)'s force on i (−force on j) and torques on i and (−) j. Always inlined: as a
    /// call it took its vectors from the stack, stored as three numbers and loaded as pairs,
    /// a stalled load on every contact.
    #[inline(always)]
    fn add(&mut self, i: usize, j: u32, force: DVec3, ti: DVec3, tj: DVec3) {
        let lo = self.lo;
        self.f[i - lo] += force;
        self.t[i - lo] += ti;
        if (j as usize) < self.hi {
            self.f[j as usize - lo] -= force;
            self.t[j as usize - lo] -= tj;
        } else {
            self.items.push((j, force, tj));
            *self.j_min = (*self.j_min).min(j);
            *self.j_max = (*self.j_max).max(j);
        }
    }
}

/// A force block's forces and torques, summed apart from the particles' arrays.
pub(super) type BlockForces = (Vec<DVec3>, Vec<DVec3>);

/// The threaded force stage's record of each block (see [`pair_forces`]), kept from step to
/// step so that no step allocates it: whether its first pass is over, whether it has been
/// claimed for its second pass and opening, and what its passes found. Scratch, not state: a
/// clone starts with none.
#[derive(Debug, Default)]
pub(crate) struct BlockSched {
    done: Vec<std::sync::atomic::AtomicBool>,
    opening: Vec<std::sync::atomic::AtomicBool>,
    out: Buffers<BlockOut>,
}

/// What a force block's passes found: touching pairs and the worst overlap, what its opening
/// pass found and the time it took.
#[derive(Debug, Default)]
pub(super) struct BlockOut {
    found: (usize, (f64, usize)),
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

/// What an opening pass found: the first particle whose state is not finite, and whether one
/// moved half the skin.
pub(super) type Opened = (Option<usize>, bool);

/// The next step's opening pass, fused into the force stage (see [`pair_forces`]): half the
/// time step, the time step, the squared limit of displacement from the neighbour list's
/// reference positions, whether orientations turn.
pub(crate) struct FusedOpen {
    pub(super) h: f64,
    pub(super) dt: f64,
    pub(super) lim2: f64,
    pub(super) rotate: bool,
}

/// Per block of `bs` of the `n` particles, for the list `start`/`partner`: the first block
/// whose rows read particles of the block, and the last block whose particles the rows of the
/// blocks up to this one read (see [`crate::neighbor::BlockDeps`]).
pub(super) fn block_deps(start: &[u32], partner: &[u32], bs: usize, n: usize) -> Vec<(u32, u32)> {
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

/// A block's positions, orientations, velocities and spins, to advance.
pub(super) type Motion<'a> = (&'a mut [DVec3], &'a mut [DQuat], &'a mut [DVec3], &'a mut [DVec3]);

/// The particles `r`'s state in `st` (and `orientation`) as mutable slices.
///
/// # Safety
/// Nothing else reads or writes these particles' positions, orientations, velocities or spins
/// while the slices live.
pub(super) unsafe fn motion_mut<'a>(
    st: &PairState<'a>,
    orientation: &'a [Shared<DQuat>],
    r: std::ops::Range<usize>,
) -> Motion<'a> {
    // SAFETY: the caller's promise is the one `Shared::slice_mut` asks for.
    unsafe {
        (
            Shared::slice_mut(st.position, r.clone()),
            Shared::slice_mut(orientation, r.clone()),
            Shared::slice_mut(st.velocity, r.clone()),
            Shared::slice_mut(st.omega, r),
        )
    }
}

/// xᵢ − xⱼ, through the minimum image only for rows that may need it
/// ([`NeighborList::direct`]).
#[inline(always)]
pub(super) fn separation(
    pos: &[Shared<DVec3>],
    direct: &[bool],
    per: &crate::boundary::Image,
    i: usize,
    j: usize,
) -> DVec3 {
    let d = pos[i].get() - pos[j].get();
    if direct[i] {
        d
    } else {
        per.of(d)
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
