//! Broad phase: a uniform cell grid filled by a counting sort, and a half Verlet neighbour
//! list with a skin (Verlet, Phys. Rev. 159 (1967) 98; Allen & Tildesley 2017, §5.3).
//!
//! The list holds every pair i < j with |xᵢ − xⱼ| < rᵢ + rⱼ + skin + range, and every particle
//! within `skin + range` of a wall; `range` is the reach of cohesion beyond contact (0 without
//! JKR or liquid bridges). It stays valid while no particle has moved more than skin/2 since the
//! build (two particles then close by at most `skin`), so it is rebuilt only then.
//! Cells are at least the largest diameter plus the skin, which covers every pair of a
//! polydisperse system; the cost is that small grains in a wide size distribution see more
//! candidates per cell (about (2r_max/(2r_min))³ times more for size ratio r_max/r_min).
//!
//! The cell grid is `grid`'s; the histories' storage is `history`'s. Contact history lives
//! beside the list (one entry per listed pair, see `PairHistory`) and is carried over at each
//! rebuild, by merging the old and new partner lists while indices are
//! unchanged, or through a map keyed by the pair of stable ids when they change.

use rustc_hash::FxHashMap as HashMap;

use glam::DVec3;

use crate::boundary::{BoxMotion, Image, Periodic, Shear};
use crate::contact::History;
use crate::particles::Particles;
use crate::util::heap_bytes as held;
use crate::wall::Wall;

mod grid;
mod history;

pub(crate) use grid::spatial_order;
use grid::{counting_sort, Grid};
pub(crate) use history::{HistCells, HistMut, PairHistory};
pub use history::{WallSlots, MAX_WALL_CONTACTS};

/// One particle–wall candidate: the particle, the wall, the mesh triangles that may touch
/// (`mesh_cands[cands.0..cands.1]`) and the contact histories.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct WallPair {
    pub particle: u32,
    pub wall: u32,
    pub cands: (u32, u32),
    pub slots: WallSlots,
}

/// The neighbour list and its contact history.
#[derive(Debug, Clone, Default)]
pub(crate) struct NeighborList {
    skin: f64,
    /// CSR offsets: the partners of i are `partner[start[i]..start[i+1]]`, all > i.
    start: Vec<u32>,
    partner: Vec<u32>,
    /// History of each listed pair, oriented as body i relative to body j.
    hist: PairHistory,
    /// Extra reach beyond contact (m): cohesion that acts across a gap (JKR, liquid bridges).
    range: f64,
    wall_pairs: Vec<WallPair>,
    /// Candidate triangles of mesh walls, referred to by [`WallPair::cands`].
    mesh_cands: Vec<u32>,
    /// Simulated time of the last build (s), for moving walls.
    t_build: f64,
    /// Each wall's servo displacement at the last build (m; zero without a servo): a servo
    /// moves as the loads steer it, which no function of time says beforehand.
    servo_at_build: Vec<f64>,
    /// Where a sheared box's images stood at the build ([`Periodic::mark`]).
    slide_mark: [f64; 2],
    /// Periodic axes of the domain.
    periodic: Periodic,
    /// Number of builds so far.
    rebuilds: u64,
    /// Per row i: no partner of i needs a periodic image, now or before the next build (every
    /// separation along a periodic axis is below half the box less the skin at the build, and
    /// positions wrap only at builds), so the force loop may skip the minimum image.
    direct: Vec<bool>,
    /// The row of each listed pair (`row[k] = i` for k in `start[i]..start[i + 1]`): the
    /// force loop walks the pairs in one flat loop, with no row loop whose varying length the
    /// processor mispredicts at every row.
    row: Vec<u32>,
    x_ref: Vec<DVec3>,
    valid: bool,
    cell_start: Vec<u32>,
    cell_items: Vec<u32>,
    cell_of: Vec<u32>,
    carry: HashMap<(u64, u64), History>,
    wall_carry: HashMap<(u64, u32), WallSlots>,
    /// Build the pair list on the current rayon pool.
    parallel: bool,
    /// In a distributed run, the particles from this index on are ghosts (copies of
    /// particles another process owns): a ghost lists no partners and no walls, and the pair
    /// of an owned particle and a ghost is listed only when the owned one has the smaller id
    /// (the other process lists it otherwise), so that every pair is computed exactly once.
    /// `None`: no ghosts.
    owned: Option<usize>,
    /// Builds so far in this object's life (never restored from a checkpoint, unlike
    /// `rebuilds`): what a stage that derives data from the list compares to know the list is
    /// still the one it derived it from.
    generation: u64,
    /// The arrays of the list before the last build, kept for the next one (see [`Spare`]).
    spare: Spare,
}

/// The offsets, partners and histories of the list before the last build, emptied but with
/// their capacity: a build merges the histories of the old list into the new one, so both
/// exist during a build, and the next build fills these instead of allocating (some 30 bytes
/// per listed pair). Freshly allocated, each build's arrays would come from the kernel again,
/// page by page, and at 10⁶ spheres under huge pages ([`crate::pages`]) zeroing them is a
/// large part of a build (docs/benchmarks.md). The peak is the same either way; what stays
/// resident between builds is the list twice.
#[derive(Debug, Clone, Default)]
pub(crate) struct Spare {
    pub start: Vec<u32>,
    pub partner: Vec<u32>,
    pub hist: PairHistory,
}

/// The neighbour schedule of a restored state: the skin, the time restored to, and the
/// reference positions and time of the build the saved run was using (none: rebuild at
/// once), with its build count, and where a sheared box's images stood at that build.
pub(crate) struct Schedule {
    pub skin: f64,
    pub time: f64,
    pub t_build: f64,
    pub x_ref: Vec<DVec3>,
    pub rebuilds: u64,
    pub slide_mark: Option<[f64; 2]>,
}

/// A saved state's histories keyed by stable ids: pairs (smaller id first), wall contacts.
pub(crate) type KeyedHistories = (Vec<((u64, u64), History)>, Vec<((u64, u32), WallSlots)>);

/// The list as the pair stage reads it (beside the histories it writes).
pub(crate) struct ListRead<'a> {
    /// CSR offsets: the partners of i are `partner[start[i]..start[i+1]]`, all > i.
    pub start: &'a [u32],
    pub partner: &'a [u32],
    /// The row of each listed pair.
    pub row: &'a [u32],
    /// Per row: no partner needs a periodic image before the next build.
    pub direct: &'a [bool],
    /// The minimum image at the time of the positions the stage reads.
    pub image: Image,
    /// The particles' positions at the build.
    pub x_ref: &'a [DVec3],
    /// Which build this is (the list's count of builds in its life, never restored).
    pub generation: u64,
}

/// The particle–wall pairs as the wall stage works through them: the pairs (their histories
/// to write), the mesh triangles they refer to, the reach beyond contact.
pub(crate) struct WallPairsMut<'a> {
    pub pairs: &'a mut [WallPair],
    pub mesh_cands: &'a [u32],
    pub range: f64,
}

impl NeighborList {
    pub fn new(skin: f64) -> Self {
        NeighborList { skin, ..Default::default() }
    }

    /// Stores every part of the pair histories (`full`), or the tangential spring alone; the
    /// histories already held are kept (parts the laws no longer use are dropped).
    fn set_full_history(&mut self, full: bool) {
        if self.hist.full != full {
            let all: Vec<History> = (0..self.hist.len()).map(|k| self.hist.get(k)).collect();
            self.hist = PairHistory { full, ..Default::default() };
            for h in all {
                self.hist.push(h);
            }
        }
    }

    /// The list for a restored state: built from the restored positions with the saved
    /// histories, then following the saved schedule. Built with twice the skin: until the next
    /// scheduled rebuild (the saved reference positions and time decide when), a particle can
    /// move up to one skin from where it is now.
    pub fn restore(&mut self, p: &Particles, walls: &[Wall], s: Schedule, (pairs, wall_pairs): KeyedHistories) {
        self.carry = pairs.into_iter().collect();
        self.wall_carry = wall_pairs.into_iter().collect();
        self.skin = 2.0 * s.skin;
        self.build(p, walls, s.time);
        self.skin = s.skin;
        if !s.x_ref.is_empty() {
            self.x_ref = s.x_ref;
            self.t_build = s.t_build;
            self.slide_mark = s.slide_mark.unwrap_or(self.slide_mark);
        }
        self.rebuilds = s.rebuilds;
    }

    /// The list for the pair stage at time `t`, and the histories it writes.
    pub fn for_forces(&mut self, t: f64) -> (ListRead<'_>, &mut PairHistory) {
        let list = ListRead {
            start: &self.start,
            partner: &self.partner,
            row: &self.row,
            direct: &self.direct,
            image: self.periodic.at(t),
            x_ref: &self.x_ref,
            generation: self.generation,
        };
        (list, &mut self.hist)
    }

    /// The wall pairs for the wall stage.
    pub fn wall_pairs_mut(&mut self) -> WallPairsMut<'_> {
        WallPairsMut { pairs: &mut self.wall_pairs, mesh_cands: &self.mesh_cands, range: self.range }
    }

    /// The particles' positions at the last build (what the integrator measures displacements
    /// from); empty before the first.
    pub fn reference_positions(&self) -> &[DVec3] {
        &self.x_ref
    }

    /// Sets what the list reaches and stores: the Verlet `skin` (m), the `range` beyond
    /// contact of bonded pairs (m), the periodic axes, and whether the whole history is kept
    /// (see [`NeighborList::set_full_history`]). The next build uses them.
    pub fn configure(&mut self, skin: f64, range: f64, periodic: Periodic, full_history: bool) {
        // A sheared box keeps how far its images slid and its gradient length (the set-up
        // runs again whenever particles or walls are added).
        let same_box = |p: &Periodic| (p.min, p.axes, p.shear) == (periodic.min, periodic.axes, periodic.shear);
        if periodic.shear.is_none() || !same_box(&self.periodic) {
            self.periodic = periodic;
        }
        (self.skin, self.range) = (skin, range);
        self.set_full_history(full_history);
    }

    /// A sheared box's gradient length changes at `growth` (m/s) from time `t` on.
    pub(crate) fn steer_box(&mut self, t: f64, growth: f64) {
        self.periodic = self.periodic.rebased(t, growth);
    }

    /// A sheared box as a checkpoint left it: its gradient length and motion (before the
    /// restore's build, which uses them).
    pub(crate) fn restore_box(&mut self, length: f64, motion: BoxMotion) {
        if let Some(s) = self.periodic.shear {
            self.periodic.len[s.gradient] = length;
            self.periodic.motion = motion;
        }
    }

    /// Where a sheared box's images stood at the last build ([`Periodic::mark`]).
    pub fn slide_mark(&self) -> [f64; 2] {
        self.slide_mark
    }

    /// The Verlet skin (m); zero until set.
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// The reach beyond contact of bonded pairs (m).
    pub fn range(&self) -> f64 {
        self.range
    }

    /// The periodic axes.
    pub fn periodic(&self) -> &Periodic {
        &self.periodic
    }

    /// Builds so far in the run (restored with a checkpoint).
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Simulated time of the last build (s).
    pub fn build_time(&self) -> f64 {
        self.t_build
    }

    /// Builds on the current rayon pool (`true`) or on the calling thread.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    /// In a distributed run, the particles from `owned` on are ghosts (see the field's
    /// comment); `None`: no ghosts.
    pub fn set_owned(&mut self, owned: Option<usize>) {
        self.owned = owned;
    }

    /// Rows of the list (particles at the build, plus one offset).
    pub fn rows(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// The listed pairs of row `i`: (index of the pair in the list, partner j > i).
    pub fn pairs_of(&self, i: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        let ks = self.start[i] as usize..self.start[i + 1] as usize;
        ks.map(|k| (k, self.partner[k] as usize))
    }

    /// Listed particle pairs.
    pub fn pair_count(&self) -> usize {
        self.partner.len()
    }

    /// The stored history of listed pair `k`, oriented as body i relative to body j.
    pub fn history(&self, k: usize) -> History {
        self.hist.get(k)
    }

    /// True when listed pair `k` holds a history (a contact now or at the last step).
    pub fn has_history(&self, k: usize) -> bool {
        self.hist.live[k]
    }

    /// True when listed pair `k` is bonded (holds across a gap).
    pub fn is_bonded(&self, k: usize) -> bool {
        self.hist.view().bonded(k)
    }

    /// The particle–wall pairs.
    pub fn wall_pairs(&self) -> &[WallPair] {
        &self.wall_pairs
    }

    /// The candidate mesh triangles of wall pair `wp`.
    pub fn mesh_candidates(&self, wp: &WallPair) -> &[u32] {
        &self.mesh_cands[wp.cands.0 as usize..wp.cands.1 as usize]
    }

    /// Bytes held by the list: offsets, partners, rows, reference positions, the cell grid,
    /// and the spare arrays of the last build.
    pub fn list_bytes(&self) -> usize {
        held(&self.start)
            + held(&self.partner)
            + held(&self.row)
            + held(&self.direct)
            + held(&self.x_ref)
            + self.grid_bytes()
            + held(&self.spare.start)
            + held(&self.spare.partner)
    }

    /// Bytes held by the pair histories (and the spare's).
    pub fn history_bytes(&self) -> usize {
        self.hist.bytes() + self.spare.hist.bytes()
    }

    /// Bytes held by the particle–wall pairs and the mesh candidates they refer to.
    pub fn wall_pair_bytes(&self) -> usize {
        held(&self.wall_pairs) + held(&self.mesh_cands)
    }

    /// Bytes held by the cell grid (kept between builds so that a build does not allocate).
    pub fn grid_bytes(&self) -> usize {
        (self.cell_start.capacity() + self.cell_items.capacity() + self.cell_of.capacity()) * 4
    }

    /// Marks the list stale (particles were added, or the skin changed).
    pub fn invalidate(&mut self) {
        self.valid = false;
    }

    /// True when the list is stale or some wall has moved more than half the skin since the
    /// last build (a particle and a wall then close by at most `skin`). The particles' own
    /// displacement is checked by the integrator's drift pass
    /// ([`crate::integrate::open_step`]) against [`NeighborList::x_ref`].
    pub fn needs_rebuild(&self, p: &Particles, walls: &[Wall], t: f64) -> bool {
        if !self.valid || self.x_ref.len() != p.len() {
            return true;
        }
        let half = 0.5 * self.skin;
        let servo_moved = |k: usize, w: &Wall| match &w.servo {
            Some(s) => (s.offset_at(t) - self.servo_at_build.get(k).copied().unwrap_or(f64::INFINITY)).abs(),
            None => 0.0,
        };
        if self.periodic.slid(self.slide_mark, t) > half {
            return true;
        }
        walls.iter().enumerate().any(|(k, w)| {
            w.displacement_bound(self.t_build, t) + servo_moved(k, w) > half || w.present(self.t_build) != w.present(t)
        })
    }

    /// Calls `pair(key, history)` for every non-empty pair history, keyed by ids (smaller
    /// first, oriented as the smaller relative to the larger), then `wall(key, slots)` for every
    /// non-empty wall history. The list's indices must still refer to the current particle
    /// order (particles only appended since the build).
    fn for_each_history(
        &self,
        p: &Particles,
        mut pair: impl FnMut((u64, u64), History),
        mut wall: impl FnMut((u64, u32), WallSlots),
    ) {
        let old_n = self.start.len().saturating_sub(1);
        for i in 0..old_n {
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                let h = self.hist.get(k);
                if !h.is_empty() {
                    let (ii, jj) = (p.id[i], p.id[self.partner[k] as usize]);
                    if ii < jj {
                        pair((ii, jj), h);
                    } else {
                        pair((jj, ii), h.reversed());
                    }
                }
            }
        }
        for wp in &self.wall_pairs {
            if !wp.slots.is_empty() {
                wall((p.id[wp.particle as usize], wp.wall), wp.slots);
            }
        }
    }

    /// Moves every non-zero history into the id-keyed maps.
    #[cfg(test)]
    pub fn stash_history(&mut self, p: &Particles) {
        let (mut carry, mut wall_carry) = (std::mem::take(&mut self.carry), std::mem::take(&mut self.wall_carry));
        carry.clear();
        wall_carry.clear();
        self.for_each_history(
            p,
            |k, h| {
                carry.insert(k, h);
            },
            |k, s| {
                wall_carry.insert(k, s);
            },
        );
        (self.carry, self.wall_carry) = (carry, wall_carry);
    }

    /// Every non-empty history keyed by stable ids (see [`NeighborList::for_each_history`]),
    /// sorted by key.
    #[allow(clippy::type_complexity)]
    pub fn histories(&self, p: &Particles) -> (Vec<((u64, u64), History)>, Vec<((u64, u32), WallSlots)>) {
        let (mut pairs, mut walls) = (Vec::new(), Vec::new());
        self.for_each_history(p, |k, h| pairs.push((k, h)), |k, s| walls.push((k, s)));
        pairs.sort_by_key(|(k, _)| *k);
        walls.sort_by_key(|(k, _)| *k);
        (pairs, walls)
    }

    /// Builds the list from scratch when no particle was removed or reordered since the last
    /// build (some may have been appended): histories are carried over by index, merging the
    /// old and new partner lists (both sorted), with no map.
    pub fn rebuild_keeping_indices(&mut self, p: &Particles, walls: &[Wall], t: f64) {
        // The new list goes into the spare arrays, the old one becomes the spare.
        let spare = std::mem::take(&mut self.spare);
        let prev = Spare {
            start: std::mem::replace(&mut self.start, spare.start),
            partner: std::mem::replace(&mut self.partner, spare.partner),
            hist: std::mem::replace(&mut self.hist, spare.hist),
        };
        let prev_walls = std::mem::take(&mut self.wall_pairs);
        // The new list is about as long as the old one: reserve that, not a doubling.
        let len = prev.partner.len() + prev.partner.len() / 8 + 16;
        self.build_merging(p, walls, t, len, prev, &prev_walls);
    }

    /// Builds the list into its own arrays (emptied, with room for `len` pairs: the list they
    /// held is no longer needed), merges in the histories of `prev` and `prev_walls` (a list
    /// in the new numbering), and keeps `prev`'s arrays as the spare for the next build.
    fn build_merging(
        &mut self,
        p: &Particles,
        walls: &[Wall],
        t: f64,
        len: usize,
        prev: Spare,
        prev_walls: &[WallPair],
    ) {
        self.carry.clear();
        self.wall_carry.clear();
        self.partner.clear();
        self.partner.reserve_exact(len);
        self.hist.reset(prev.hist.full, len);
        self.start.clear();
        self.start.reserve_exact(prev.start.len());
        self.build(p, walls, t);
        self.merge_history(&prev.start, &prev.partner, &prev.hist, prev_walls);
        self.spare = prev;
    }

    /// Builds the list from scratch after the particles were removed or reordered: particle i
    /// of the last build is now particle `new_of_old[i]` (`u32::MAX`: removed). The non-empty
    /// histories are renumbered into a sorted list and merged into the new one as by
    /// [`NeighborList::rebuild_keeping_indices`]: memory for the histories that exist (a few
    /// per particle), never a map over all of them.
    pub fn rebuild_remapped(&mut self, p: &Particles, walls: &[Wall], t: f64, new_of_old: &[u32]) {
        self.rebuild_remapped_with(p, walls, t, new_of_old, Vec::new(), Vec::new());
    }

    /// [`NeighborList::rebuild_remapped`] with more histories in the new numbering: `extra`
    /// pairs (i, j, history of i relative to j) and wall pairs (a distributed run's
    /// immigrants bring theirs).
    pub fn rebuild_remapped_with(
        &mut self,
        p: &Particles,
        walls: &[Wall],
        t: f64,
        new_of_old: &[u32],
        extra: Vec<(u32, u32, History)>,
        extra_walls: Vec<WallPair>,
    ) {
        let old_n = self.start.len().saturating_sub(1).min(new_of_old.len());
        // Every non-empty history as its pair in the new numbering, smaller index first (the
        // sort key), where it comes from (below `from_extra` a listed pair of the old list,
        // otherwise `extra`) and whether it is seen from the other side: 16 bytes an entry,
        // not a copy of the histories (72 bytes), so that a reorder needs little memory
        // beyond the two lists. Sorted whole, in parallel on a pool (the entries differ).
        let key = |a: u32, b: u32| if a < b { ((a as u64) << 32) | b as u64 } else { ((b as u64) << 32) | a as u64 };
        let from_extra = self.hist.len() as u32;
        let mut order: Vec<(u64, u32, bool)> = Vec::new();
        for i in 0..old_n {
            let a = new_of_old[i];
            for k in self.start[i] as usize..self.start[i + 1] as usize {
                let b = new_of_old[self.partner[k] as usize];
                if a == u32::MAX || b == u32::MAX || !self.hist.live[k] {
                    continue;
                }
                order.push((key(a, b), k as u32, a > b));
            }
        }
        order.extend(extra.iter().enumerate().map(|(e, &(a, b, _))| (key(a, b), from_extra + e as u32, a > b)));
        if self.parallel {
            use rayon::slice::ParallelSliceMut;
            order.par_sort_unstable();
        } else {
            order.sort_unstable();
        }
        let mut prev_walls: Vec<WallPair> = std::mem::take(&mut self.wall_pairs)
            .into_iter()
            .filter(|w| !w.slots.is_empty() && new_of_old[w.particle as usize] != u32::MAX)
            .map(|w| WallPair { particle: new_of_old[w.particle as usize], ..w })
            .chain(extra_walls)
            .collect();
        prev_walls.sort_unstable_by_key(|w| (w.wall, w.particle));
        // The renumbered histories as a list in the layout of a build, in the spare arrays;
        // the new list in the arrays of the old one.
        let n = p.len();
        let Spare { start: mut prev_start, partner: mut prev_partner, hist: mut prev_hist } =
            std::mem::take(&mut self.spare);
        prev_start.clear();
        prev_start.resize(n + 1, 0);
        for &(key, _, _) in &order {
            prev_start[(key >> 32) as usize + 1] += 1;
        }
        for i in 0..n {
            prev_start[i + 1] += prev_start[i];
        }
        prev_partner.clear();
        prev_partner.extend(order.iter().map(|&(key, _, _)| key as u32));
        prev_hist.reset(self.hist.full, order.len());
        for &(_, src, reversed) in &order {
            let h = match src.checked_sub(from_extra) {
                None => self.hist.get(src as usize),
                Some(e) => extra[e as usize].2,
            };
            prev_hist.push(if reversed { h.reversed() } else { h });
        }
        drop((order, extra));
        let len = self.partner.len();
        let prev = Spare { start: prev_start, partner: prev_partner, hist: prev_hist };
        self.build_merging(p, walls, t, len + len / 8 + 16, prev, &prev_walls);
    }

    /// Copies into the freshly built list the histories of an earlier list in the same
    /// numbering: partners of each row and wall pairs are sorted in both, so one merge pass.
    fn merge_history(
        &mut self,
        prev_start: &[u32],
        prev_partner: &[u32],
        prev_hist: &PairHistory,
        prev_walls: &[WallPair],
    ) {
        let n_old = prev_start.len().saturating_sub(1).min(self.start.len().saturating_sub(1));
        // Rows in chunks, each with its piece of the new history (in parallel on a pool).
        const ROWS: usize = 2048;
        let (start, partner) = (&self.start, &self.partner);
        let merge_rows = |r0: usize, r1: usize, mut h: HistMut| {
            let base = start[r0] as usize;
            for i in r0..r1 {
                let (mut a, b) = (prev_start[i] as usize, prev_start[i + 1] as usize);
                let (mut c, d) = (start[i] as usize, start[i + 1] as usize);
                while a < b && c < d {
                    match prev_partner[a].cmp(&partner[c]) {
                        std::cmp::Ordering::Equal => {
                            if prev_hist.live[a] {
                                h.set(c - base, prev_hist.get(a));
                            }
                            a += 1;
                            c += 1;
                        }
                        std::cmp::Ordering::Less => a += 1,
                        std::cmp::Ordering::Greater => c += 1,
                    }
                }
            }
        };
        let mut tasks = Vec::with_capacity(n_old.div_ceil(ROWS));
        let mut rest = Some(self.hist.view_mut());
        for r0 in (0..n_old).step_by(ROWS) {
            let r1 = (r0 + ROWS).min(n_old);
            let (h, r) = rest.take().expect("the rest of the list").split_at((start[r1] - start[r0]) as usize);
            rest = Some(r);
            tasks.push((r0, r1, h));
        }
        if self.parallel && tasks.len() > 1 {
            use rayon::prelude::*;
            tasks.into_par_iter().for_each(|(r0, r1, h)| merge_rows(r0, r1, h));
        } else {
            tasks.into_iter().for_each(|(r0, r1, h)| merge_rows(r0, r1, h));
        }
        // Wall pairs are ordered by (wall, particle) in both lists.
        let key = |w: &WallPair| (w.wall, w.particle);
        let mut a = 0;
        for wp in &mut self.wall_pairs {
            while a < prev_walls.len() && key(&prev_walls[a]) < key(wp) {
                a += 1;
            }
            if a < prev_walls.len() && key(&prev_walls[a]) == key(wp) {
                wp.slots = prev_walls[a].slots;
            }
        }
    }

    /// Builds the list from scratch, carrying contact history over by stable id.
    #[cfg(test)]
    pub fn rebuild(&mut self, p: &Particles, walls: &[Wall]) {
        self.stash_history(p);
        self.build(p, walls, 0.0);
    }

    /// Builds the list from scratch, taking history from the maps filled by the last
    /// [`NeighborList::stash_history`].
    pub fn build(&mut self, p: &Particles, walls: &[Wall], t: f64) {
        let n = p.len();
        self.start.clear();
        self.partner.clear();
        self.generation += 1;
        self.hist.clear();
        self.wall_pairs.clear();
        self.mesh_cands.clear();
        self.start.push(0);
        if n > 0 {
            self.build_pairs(p, t);
        }
        for (w, wall) in walls.iter().enumerate() {
            if !wall.present(t) {
                continue;
            }
            for i in 0..n.min(self.owned.unwrap_or(n)) {
                if p.fixed[i] {
                    continue;
                }
                let reach = p.radius[i] + self.skin + self.range;
                let first = self.mesh_cands.len();
                let near = if wall.is_mesh() {
                    wall.candidates(p.position[i], t, reach, &mut self.mesh_cands);
                    self.mesh_cands.len() > first
                } else {
                    wall.distance(p.position[i], t, &[]) < reach
                };
                if near {
                    let slots = self.wall_carry.get(&(p.id[i], w as u32)).copied().unwrap_or_default();
                    let cands = (first as u32, self.mesh_cands.len() as u32);
                    self.wall_pairs.push(WallPair { particle: i as u32, wall: w as u32, cands, slots });
                }
            }
        }
        self.x_ref.clear();
        self.x_ref.extend_from_slice(&p.position);
        // Memory: the id-keyed maps are needed only during a build, and a list grown by
        // doubling can hold twice its length; neither is kept (a settled bed of 10⁶ spheres
        // otherwise carries some hundred bytes per sphere of spare capacity).
        if !self.carry.is_empty() || self.carry.capacity() > 0 {
            self.carry = HashMap::default();
        }
        if self.wall_carry.capacity() > 0 {
            self.wall_carry = HashMap::default();
        }
        self.hist.trim();
        if self.partner.capacity() > self.partner.len() + self.partner.len() / 4 + 1024 {
            self.partner.shrink_to(self.partner.len() + self.partner.len() / 8);
        }
        self.t_build = t;
        self.slide_mark = self.periodic.mark(t);
        self.servo_at_build.clear();
        self.servo_at_build.extend(walls.iter().map(|w| w.servo.as_ref().map_or(0.0, |s| s.offset_at(t))));
        self.valid = true;
        self.rebuilds += 1;
    }

    fn build_pairs(&mut self, p: &Particles, t: f64) {
        let n = p.len();
        let grid = Grid::new(p, 2.0 * p.max_radius() + self.skin + self.range, &self.periodic.as_of(t));
        let image = self.periodic.at(t);
        let ncell = grid.dims[0] * grid.dims[1] * grid.dims[2];
        // Counting sort of particle indices by cell.
        self.cell_of.clear();
        let cell_of = |x: &DVec3| grid.linear(grid.coords(*x)) as u32;
        if self.parallel && n > 4096 {
            use rayon::prelude::*;
            p.position.par_iter().map(cell_of).collect_into_vec(&mut self.cell_of);
        } else {
            self.cell_of.extend(p.position.iter().map(cell_of));
        }
        counting_sort(&self.cell_of, ncell, &mut self.cell_start, &mut self.cell_items);
        // Histories come from the carry map only; without one every new pair starts empty and
        // the store is filled once at the end (histories kept by index are merged in later).
        let with_carry = !self.carry.is_empty();
        if self.parallel && n > 4096 {
            use rayon::prelude::*;
            const CHUNK: usize = 1024;
            let this = &*self;
            let pieces: Vec<(Vec<u32>, Option<PairHistory>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
                .into_par_iter()
                .map(|c| {
                    let (mut partner, mut count) = (Vec::new(), Vec::with_capacity(CHUNK));
                    let mut hist = with_carry.then(|| this.hist.with_capacity_like(0));
                    for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                        let from = partner.len();
                        this.partners_of(p, (&grid, &image), i, &mut partner, hist.as_mut());
                        count.push((partner.len() - from) as u32);
                    }
                    (partner, hist, count)
                })
                .collect();
            // The pieces copied into place in parallel, each at its offset.
            for (_, _, count) in &pieces {
                for &c in count {
                    let last = *self.start.last().expect("start has its first entry");
                    self.start.push(last + c);
                }
            }
            let total = *self.start.last().expect("start has its first entry") as usize;
            self.partner.resize(total, 0);
            self.row.clear();
            self.row.resize(total, 0);
            self.hist.resize_empty_parallel(total);
            let mut tasks = Vec::with_capacity(pieces.len());
            let (mut pr, mut rr, mut hr) = (&mut self.partner[..], &mut self.row[..], Some(self.hist.view_mut()));
            for (c, (partner, hist, count)) in pieces.iter().enumerate() {
                let (pa, pb) = std::mem::take(&mut pr).split_at_mut(partner.len());
                let (ra, rb) = std::mem::take(&mut rr).split_at_mut(partner.len());
                let (ha, hb) = hr.take().expect("the rest of the list").split_at(partner.len());
                (pr, rr, hr) = (pb, rb, Some(hb));
                tasks.push((c * CHUNK, pa, ra, ha, partner, hist, count));
            }
            // Each piece's partners and histories into place, and its rows' indices.
            tasks.into_par_iter().for_each(|(first, pa, ra, mut ha, partner, hist, count)| {
                pa.copy_from_slice(partner);
                if let Some(hist) = hist {
                    ha.copy_from(hist);
                }
                let mut k = 0;
                for (i, &m) in (first..).zip(count) {
                    ra[k..k + m as usize].fill(i as u32);
                    k += m as usize;
                }
            });
        } else {
            let (mut partner, mut hist) = (std::mem::take(&mut self.partner), std::mem::take(&mut self.hist));
            for i in 0..n {
                self.partners_of(p, (&grid, &image), i, &mut partner, with_carry.then_some(&mut hist));
                self.start.push(partner.len() as u32);
            }
            if !with_carry {
                hist.resize_empty(partner.len());
            }
            (self.partner, self.hist) = (partner, hist);
            self.row.clear();
            for i in 0..n {
                let len = (self.start[i + 1] - self.start[i]) as usize;
                self.row.extend(std::iter::repeat_n(i as u32, len));
            }
        }
        self.index_rows(p, t);
    }

    /// Fills [`NeighborList::direct`] (the build has filled [`NeighborList::row`]).
    fn index_rows(&mut self, p: &Particles, t: f64) {
        let n = self.start.len() - 1;
        let lim = self.periodic.at(t).half() - DVec3::splat(self.skin);
        let (start, partner, x) = (&self.start, &self.partner, &p.position);
        let row = |i: usize| {
            partner[start[i] as usize..start[i + 1] as usize]
                .iter()
                .all(|&j| (x[i] - x[j as usize]).abs().cmplt(lim).all())
        };
        self.direct.clear();
        if self.parallel && n > 4096 {
            use rayon::prelude::*;
            (0..n).into_par_iter().with_min_len(1024).map(row).collect_into_vec(&mut self.direct);
        } else {
            self.direct.extend((0..n).map(row));
        }
    }

    /// Appends the partners j > i of particle i within the cut-off (ascending, with their
    /// carried histories). Partners in increasing index: with the outer loop over i, every
    /// particle then sums its pair forces in an order fixed by the set of contacts alone,
    /// whatever the grid, the skin or the moment of the build (restarts are bitwise exact).
    #[inline]
    fn partners_of(
        &self,
        p: &Particles,
        (grid, per): (&Grid, &Image),
        i: usize,
        partner: &mut Vec<u32>,
        mut hist: Option<&mut PairHistory>,
    ) {
        let with_carry = !self.carry.is_empty();
        let from = partner.len();
        let owned = self.owned.unwrap_or(usize::MAX);
        if i >= owned {
            return;
        }
        let c = grid.coords(p.position[i]);
        let sheared = self.periodic.shear.filter(|s| c[s.gradient] == 0 || c[s.gradient] + 1 == grid.dims[s.gradient]);
        match sheared {
            Some(shear) => self.sheared_partners(p, (grid, per), shear, i, partner),
            None => {
                // Away from the periodic faces by a cell (at least the cut-off), no partner is an image.
                let direct = (0..3).all(|k| !grid.periodic[k] || (c[k] >= 1 && c[k] + 2 <= grid.dims[k]));
                // The cells around, as offsets of their index along each axis, visited in the
                // order of their index (the slowest axis outermost).
                let offsets = |k: usize| {
                    let (cs, n) = grid.around(c[k], k);
                    (cs.map(|v| v * grid.stride[k]), n)
                };
                let [fast, mid, slow] = grid.order;
                let ((os, ns), (ob, nb), (oa, na)) = (offsets(slow), offsets(mid), offsets(fast));
                for &cs in &os[..ns] {
                    for &cb in &ob[..nb] {
                        for &ca in &oa[..na] {
                            self.cell_partners(p, (per, direct), i, cs + cb + ca, partner);
                        }
                    }
                }
            }
        }
        // The histories of the new partners, in their order (carried over from the last
        // build when the carry map holds them).
        if let Some(hist) = hist.as_deref_mut() {
            for &j in &partner[from..] {
                let h = if with_carry {
                    let (ii, jj) = (p.id[i], p.id[j as usize]);
                    if ii < jj {
                        self.carry.get(&(ii, jj)).copied().unwrap_or_default()
                    } else {
                        self.carry.get(&(jj, ii)).map_or(History::default(), |h| h.reversed())
                    }
                } else {
                    History::default()
                };
                hist.push(h);
            }
        }
        sort_segment(partner, hist, from);
    }

    /// The partners j > i of a particle in a cell at the sheared faces: the cells of the
    /// layer beyond a face are those around the point the sliding image brings beside it
    /// (xᵢ less the images' offset along the flow above the top face, plus it below the
    /// bottom one). A box of one or two cells across the gradient visits a layer both
    /// directly and through the face, so the partners are sorted and each kept once.
    fn sheared_partners(
        &self,
        p: &Particles,
        (grid, per): (&Grid, &Image),
        shear: Shear,
        i: usize,
        partner: &mut Vec<u32>,
    ) {
        let from = partner.len();
        let (f, g) = (shear.flow, shear.gradient);
        let v = 3 - f - g;
        let xi = p.position[i];
        let c = grid.coords(xi);
        let dims = grid.dims[g] as isize;
        let (vs, nv) = grid.around(c[v], v);
        for step in [-1isize, 0, 1] {
            let layer = c[g] as isize + step;
            // Across the top face (layer past the last), the image above slides by +δ: the
            // grains there stand beside xᵢ − δ; across the bottom face, beside xᵢ + δ.
            let across = if layer >= dims {
                1.0
            } else if layer < 0 {
                -1.0
            } else {
                0.0
            };
            let layer = layer.rem_euclid(dims) as usize;
            let mut x = xi;
            x[f] -= across * per.offset();
            let x = self.periodic.wrap(x);
            let (fs, nf) = grid.around(grid.coords(x)[f], f);
            for &cv in &vs[..nv] {
                for &cf in &fs[..nf] {
                    let mut cell = [0; 3];
                    (cell[f], cell[g], cell[v]) = (cf, layer, cv);
                    self.cell_partners(p, (per, false), i, grid.linear(cell), partner);
                }
            }
        }
        crate::util::sort_dedup_tail(partner, from);
    }

    /// Appends the particles j > i of `cell` within the cut-off of particle i (through the
    /// minimum image unless `direct`).
    #[inline(always)]
    fn cell_partners(
        &self,
        p: &Particles,
        (per, direct): (&Image, bool),
        i: usize,
        cell: usize,
        partner: &mut Vec<u32>,
    ) {
        let (a, b) = (self.cell_start[cell] as usize, self.cell_start[cell + 1] as usize);
        // A cell's items ascend: skip the cell when its last one is not above i (about half
        // the cells once the particles are sorted by cell).
        if a == b || self.cell_items[b - 1] as usize <= i {
            return;
        }
        let skin = self.skin + self.range;
        let owned = self.owned.unwrap_or(usize::MAX);
        let (xi, ri, fixed_i, id_i, body_i) = (p.position[i], p.radius[i], p.fixed[i], p.id[i], p.body_of(i));
        // Pairs of two fixed particles are not listed, nor a pair with a ghost of smaller id
        // (the ghost's own process lists it), nor two members of one clump.
        let screen = fixed_i || owned != usize::MAX || body_i.is_some();
        // The items above i, each written to the next slot, kept when within the cut-off (no
        // branch on the distance to mispredict).
        let items = &self.cell_items[a..b];
        let items = &items[items.partition_point(|&j| j as usize <= i)..];
        let mut len = partner.len();
        partner.resize(len + items.len(), 0);
        for &j in items {
            let ju = j as usize;
            let cut = ri + p.radius[ju] + skin;
            let d = xi - p.position[ju];
            let d = if direct { d } else { per.of(d) };
            let mut keep = d.length_squared() < cut * cut;
            if screen {
                let same_body = body_i.is_some() && p.body_of(ju) == body_i;
                keep &= !((fixed_i && p.fixed[ju]) || (ju >= owned && p.id[ju] < id_i) || same_body);
            }
            partner[len] = j;
            len += keep as usize;
        }
        partner.truncate(len);
    }
}

/// Sorts `partner[from..]` ascending and permutes `hist` alongside (a handful of entries:
/// insertion sort).
fn sort_segment(partner: &mut [u32], mut hist: Option<&mut PairHistory>, from: usize) {
    for i in from + 1..partner.len() {
        let mut k = i;
        while k > from && partner[k - 1] > partner[k] {
            partner.swap(k - 1, k);
            if let Some(h) = hist.as_deref_mut() {
                h.swap(k - 1, k);
            }
            k -= 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn particles(ids: &[u64], xs: &[DVec3]) -> Particles {
        let mut p = Particles::default();
        for (&id, &x) in ids.iter().zip(xs) {
            p.push(id, x, DVec3::ZERO, DVec3::ZERO, 1.0, 1.0, 0, false);
        }
        p
    }

    #[test]
    fn history_follows_ids_with_the_right_sign() {
        // Index order and id order disagree (id 9 at index 0, id 3 at index 1).
        let xs = [DVec3::ZERO, DVec3::new(1.9, 0.0, 0.0), DVec3::new(10.0, 0.0, 0.0)];
        let p = particles(&[9, 3, 4], &xs);
        let mut nl = NeighborList::new(0.5);
        nl.hist.full = true;
        nl.rebuild(&p, &[]);
        assert_eq!(nl.partner.len(), 1);
        let h = History { tangential: DVec3::new(0.0, 1e-3, -2e-3), rolling: DVec3::X, twist: 0.1, bonded: true };
        nl.hist.set(0, h);
        nl.rebuild(&p, &[]);
        assert_eq!((nl.hist.len(), nl.hist.get(0)), (1, h), "carried unchanged across a rebuild");
        // The same pair with the indices swapped (as after a reorder) sees the opposite sign:
        // the history of body 3 relative to body 9.
        let q = particles(&[3, 9, 4], &[xs[1], xs[0], xs[2]]);
        nl.stash_history(&p);
        let swapped = nl.carry.get(&(3, 9)).copied().unwrap();
        assert_eq!(swapped, h.reversed());
        let mut fresh = NeighborList { carry: nl.carry.clone(), skin: 0.5, ..Default::default() };
        fresh.hist.full = true;
        fresh.start.push(0);
        fresh.build_pairs(&q, 0.0);
        assert_eq!((fresh.hist.len(), fresh.hist.get(0)), (1, h.reversed()));
        assert_eq!(nl.rebuilds, 2);
    }

    #[test]
    fn renumbered_histories_follow_their_pairs() {
        let xs = [DVec3::ZERO, DVec3::new(1.9, 0.0, 0.0), DVec3::new(3.8, 0.0, 0.0), DVec3::new(5.7, 0.0, 0.0)];
        let p = particles(&[0, 1, 2, 3], &xs);
        let mut nl = NeighborList::new(0.5);
        nl.rebuild(&p, &[]);
        assert_eq!(nl.partner, vec![1, 2, 3]);
        let h = |x: f64| History { tangential: DVec3::new(x, 2.0 * x, 0.0), ..Default::default() };
        for k in 0..3 {
            nl.hist.set(k, h(k as f64 + 1.0));
        }
        // Remove particle 3 and reorder the rest: old 0, 1, 2 become 1, 2, 0.
        let q = particles(&[2, 0, 1], &[xs[2], xs[0], xs[1]]);
        nl.rebuild_remapped(&q, &[], 0.0, &[1, 2, 0, u32::MAX]);
        // Pairs now (0, 2) = old (2, 1), seen from the other body, and (1, 2) = old (0, 1).
        assert_eq!(nl.partner, vec![2, 2]);
        assert_eq!(nl.hist.get(0), h(2.0).reversed());
        assert_eq!(nl.hist.get(1), h(1.0));
    }

    #[test]
    fn stray_particle_does_not_blow_up_the_grid() {
        let xs = [DVec3::ZERO, DVec3::new(1.5, 0.0, 0.0), DVec3::new(1e9, 1e9, 1e9)];
        let p = particles(&[0, 1, 2], &xs);
        let mut nl = NeighborList::new(0.1);
        nl.rebuild(&p, &[]);
        assert_eq!(nl.partner, vec![1]);
        assert!(nl.cell_start.len() < 10_000);
    }
}
