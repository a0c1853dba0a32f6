//! One force block's first pass: its particles start at gravity, then its rows of the half
//! list add each touching (or bonded) pair's force and torques, through the batched fast path
//! of plain laws ([`super::super::lanes`]) or the general kernel, in list order either way.

use glam::DVec3;

use crate::boundary::Image;
use crate::contact::{contact_force, History, RollingModel};
use crate::material::PairTable;
use crate::neighbor::HistMut;
use crate::parallel::Shared;

use super::super::bodies::{pair_input, Bodies, PairState};
use super::super::lanes;
use super::{CrossBuf, Found, Worst};

/// What every block's pass reads, the same for all blocks: the list, the laws, and the step.
pub(super) struct PassInputs<'a> {
    /// CSR offsets of the half list: the partners of i are `partner[start[i]..start[i + 1]]`.
    pub start: &'a [u32],
    pub partner: &'a [u32],
    /// The row of each listed pair.
    pub row: &'a [u32],
    /// Rows whose partners need no periodic image.
    pub direct: &'a [bool],
    pub image: Image,
    pub table: &'a PairTable,
    /// The one plain law of every particle pair, when there is one (the fast path).
    pub plain: Option<&'a lanes::Plain>,
    pub gravity: DVec3,
    /// Particles from this index on are ghosts of a distributed run (no gravity).
    pub owned: usize,
    /// The forces and torques set from outside, per particle (see
    /// [`crate::Simulation::set_external_forces`]), when any are.
    pub external: Option<(&'a [DVec3], &'a [DVec3])>,
    /// The time step the histories advance by (0: evaluate without advancing).
    pub dt_hist: f64,
    pub update_history: bool,
}

/// One block's particles `lo..hi`, with their pairs' history, their forces and torques and
/// the buffer of what they leave for later blocks.
pub(super) struct Block<'b> {
    pub lo: usize,
    pub hi: usize,
    pub hist: HistMut<'b>,
    pub force: &'b mut [DVec3],
    pub torque: &'b mut [DVec3],
    pub cross: &'b mut CrossBuf,
}

/// What one pair contributes: the force on i (j feels −force), the torque added to i and the
/// torque subtracted from j.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct PairOut {
    force: DVec3,
    ti: DVec3,
    tj: DVec3,
}

/// Block `blk`'s first pass over the state `pr`: the touching pairs and the worst overlap.
pub(super) fn first_pass(inp: &PassInputs, pr: &PairState, blk: Block) -> Found {
    let Block { lo, hi, mut hist, force, torque, cross } = blk;
    start_at_gravity(inp, pr, lo, hi, force);
    torque.fill(DVec3::ZERO);
    if let Some(external) = inp.external {
        add_external(inp, pr, external, lo, hi, (force, torque));
    }
    cross.items.clear();
    (cross.j_min, cross.j_max) = (u32::MAX, 0);
    let CrossBuf { items, j_min, j_max, batch } = cross;
    let mut sc = Scatter { f: force, t: torque, lo, hi, items, j_min, j_max };
    match inp.plain {
        Some(law) => {
            let bt = &mut **batch.get_or_insert_with(lanes::Batch::new);
            plain_rows(inp, pr, law, bt, lo, hi, &mut hist, &mut sc)
        }
        None => general_rows(inp, pr, lo, hi, &mut hist, &mut sc),
    }
}

/// Gravity m·g on the block's free owned particles (zero on fixed ones and ghosts).
fn start_at_gravity(inp: &PassInputs, pr: &PairState, lo: usize, hi: usize, f: &mut [DVec3]) {
    let g = inp.gravity;
    if g.to_array().map(f64::to_bits) == [0; 3] {
        // m·(+0) is +0 for every mass: the masses need not be read.
        f.fill(DVec3::ZERO);
    } else {
        for i in lo..hi {
            // A ghost collects only its contacts' forces, for its owner.
            f[i - lo] = if pr.fixed(i) || i >= inp.owned { DVec3::ZERO } else { pr.mass(i) * g };
        }
    }
}

/// The external forces and torques on the block's free owned particles (fixed ones and
/// ghosts feel none), added to gravity before any contact.
fn add_external(
    inp: &PassInputs,
    pr: &PairState,
    (ext_f, ext_t): (&[DVec3], &[DVec3]),
    lo: usize,
    hi: usize,
    (f, t): (&mut [DVec3], &mut [DVec3]),
) {
    for i in lo..hi.min(inp.owned) {
        if !pr.fixed(i) {
            f[i - lo] += ext_f[i];
            t[i - lo] = ext_t[i];
        }
    }
}

/// The fast path: the candidates of many rows in one batch, evaluated lane by lane (see
/// `lanes`), then applied in list order.
#[allow(clippy::too_many_arguments)]
fn plain_rows(
    inp: &PassInputs,
    pr: &PairState,
    law: &lanes::Plain,
    bt: &mut lanes::Batch,
    lo: usize,
    hi: usize,
    hist: &mut HistMut,
    sc: &mut Scatter,
) -> Found {
    let (start, partner, row, direct, per) = (inp.start, inp.partner, inp.row, inp.direct, &inp.image);
    let (pos, rad) = (pr.position, pr.props.radius);
    let mut found = Found::default();
    // Lanes taken so far (in a register, not the batch).
    let mut m = 0;
    // One flat loop over the block's listed pairs (row by row, in order), in stretches that
    // fill the batch.
    let base = start[lo] as usize;
    let (a, b) = (base, start[hi] as usize);
    let mut k = a;
    while k < b {
        let live = &hist.live_flags()[k - base..b - base];
        (m, k) = bt.fill(m, (k, b), (row, partner, live), pos, rad, direct, per, (pr.velocity, pr.omega));
        if m == lanes::LANES {
            bt.len = m;
            flush(inp, pr, law, bt, base, hist, sc, &mut found);
            m = 0;
        }
    }
    if m > 0 {
        bt.len = m;
        flush(inp, pr, law, bt, base, hist, sc, &mut found);
    }
    found
}

/// Evaluates the batch and applies its pairs in list order: history, worst overlap, forces.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn flush(
    inp: &PassInputs,
    pr: &PairState,
    law: &lanes::Plain,
    bt: &mut lanes::Batch,
    base: usize,
    hist: &mut HistMut,
    sc: &mut Scatter,
    found: &mut Found,
) {
    let (pos, direct, per) = (pr.position, inp.direct, &inp.image);
    bt.gather(pr, |i, j| moving_separation(pos, direct, per, i, j), |k| hist.tangential(k - base));
    bt.run(law, inp.dt_hist);
    for l in 0..bt.len {
        let (i, j, k) = (bt.i[l] as usize, bt.j[l], bt.k[l] as usize - base);
        let (c, q) = (l / lanes::W, l % lanes::W);
        if !bt.inside[c][q] {
            hist.set(k, History::default());
            continue;
        }
        let (ri, rj, overlap) = (bt.ri[c][q], bt.rj[c][q], bt.overlap[c][q]);
        found.worst.note(overlap, ri, rj, i, j as usize);
        if inp.update_history {
            let xi = DVec3::new(bt.xi[0][c][q], bt.xi[1][c][q], bt.xi[2][c][q]);
            if overlap > 0.0 {
                hist.set_tangential(k, xi);
            } else {
                hist.set(k, History::default());
            }
        }
        found.contacts += 1;
        let v = |a: &[lanes::Lanes; 3]| DVec3::new(a[0][c][q], a[1][c][q], a[2][c][q]);
        sc.add(i, j, v(&bt.f), v(&bt.ti), v(&bt.tj));
    }
    bt.len = 0;
}

/// The general path: per row, the pairs that touch or hold history, gathered a few at a
/// time, through [`pair_kernel`].
fn general_rows(inp: &PassInputs, pr: &PairState, lo: usize, hi: usize, hist: &mut HistMut, sc: &mut Scatter) -> Found {
    const CAND: usize = 32;
    let (start, partner, direct, per) = (inp.start, inp.partner, inp.direct, &inp.image);
    let (pos, rad) = (pr.position, pr.props.radius);
    let base = start[lo] as usize;
    let mut found = Found::default();
    let mut cand = [(0u32, DVec3::ZERO, DVec3::ZERO); CAND];
    for i in lo..hi {
        let (a, b) = (start[i] as usize, start[i + 1] as usize);
        let ri = rad[i];
        // First the candidates, in list order, a few at a time (a tight loop: most listed
        // pairs neither touch nor hold history), then their contacts.
        let mut next = a;
        while next < b {
            let mut m = 0;
            while next < b && m < CAND {
                let j = partner[next] as usize;
                let rs = ri + rad[j];
                let (d, w) = moving_separation(pos, direct, per, i, j);
                if d.length_squared() < rs * rs || hist.live(next - base) {
                    cand[m] = (next as u32, d, w);
                    m += 1;
                }
                next += 1;
            }
            for &(k, d, w) in &cand[..m] {
                let (k, j) = (k as usize, partner[k as usize]);
                let pair = PairAt { i, j: j as usize, d, w, k: k - base };
                if let Some(q) = pair_kernel(pr, inp, pair, hist, &mut found.worst) {
                    found.contacts += 1;
                    sc.add(i, j, q.force, q.ti, q.tj);
                }
            }
        }
    }
    found
}

/// A listed pair (i, j) at separation `d` (the minimum image of xᵢ − xⱼ, whose image of j
/// moves `w` faster than j), its history at index `k` of the block's history.
#[derive(Clone, Copy)]
pub(super) struct PairAt {
    pub i: usize,
    pub j: usize,
    pub d: DVec3,
    pub w: DVec3,
    pub k: usize,
}

/// The contact of a listed pair: updates its history and the worst overlap; `None` when the
/// pair is apart (history reset) or its bond broke.
#[inline(always)]
pub(super) fn pair_kernel<B: Bodies>(
    p: &B,
    inp: &PassInputs,
    pair: PairAt,
    hist: &mut HistMut,
    worst: &mut Worst,
) -> Option<PairOut> {
    let PairAt { i, j, d, w, k } = pair;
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
    worst.note(overlap, r_i, r_j, i, j);
    let props = inp.table.particle(p.material(i), p.material(j));
    let (c, ai, aj) = pair_input(p, i, j, n, overlap, props.law.rolling != RollingModel::None, w);
    let mut h = hist.get(k);
    let cf = contact_force(props, &c, &mut h, inp.dt_hist);
    if inp.update_history || cf.broken {
        hist.set(k, h);
    }
    if cf.broken {
        return None;
    }
    let nxt = c.n.cross(cf.tangential);
    Some(PairOut { force: cf.force, ti: cf.torque - ai * nxt, tj: cf.torque + aj * nxt })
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

/// xᵢ − xⱼ, through the minimum image only for rows that may need it
/// ([`crate::neighbor::NeighborList::direct`]).
#[inline(always)]
pub(in crate::sim) fn separation(pos: &[Shared<DVec3>], direct: &[bool], per: &Image, i: usize, j: usize) -> DVec3 {
    let d = pos[i].get() - pos[j].get();
    if direct[i] {
        d
    } else {
        per.of(d)
    }
}

/// xᵢ − xⱼ as [`separation`] finds it, and how much faster than j the image of j it reaches
/// moves (zero but across sheared faces).
#[inline(always)]
pub(in crate::sim) fn moving_separation(
    pos: &[Shared<DVec3>],
    direct: &[bool],
    per: &Image,
    i: usize,
    j: usize,
) -> (DVec3, DVec3) {
    let d = pos[i].get() - pos[j].get();
    if direct[i] {
        (d, DVec3::ZERO)
    } else {
        per.of_moving(d)
    }
}

/// The second pass of a block (from particle `lo`): what an earlier block left in `buf` for
/// its particles.
pub(super) fn add_cross(lo: usize, f: &mut [DVec3], t: &mut [DVec3], buf: &CrossBuf) {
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
}

/// A fixed particle feels nothing (as LAMMPS `fix freeze`): the block's forces from `lo`.
pub(super) fn freeze(fixed: &[bool], lo: usize, f: &mut [DVec3], t: &mut [DVec3]) {
    for (o, &fixed) in fixed[lo..lo + f.len()].iter().enumerate() {
        if fixed {
            (f[o], t[o]) = (DVec3::ZERO, DVec3::ZERO);
        }
    }
}
