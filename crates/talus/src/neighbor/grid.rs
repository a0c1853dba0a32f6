//! The cell grid of the broad phase: cells of at least the interaction cut-off, filled by a
//! counting sort, numbered in slabs across the widest axis; and the particle order it gives.

use glam::DVec3;

use crate::boundary::Periodic;
use crate::particles::Particles;

/// Cell grid geometry: cells of at least the requested size; along periodic axes they tile
/// the box exactly and neighbouring cells wrap around.
#[derive(Debug, Clone, Copy)]
pub(super) struct Grid {
    pub(super) origin: DVec3,
    pub(super) inv_cell: DVec3,
    pub(super) dims: [usize; 3],
    pub(super) periodic: [bool; 3],
    /// The axes from the one along which the cell index varies fastest to the slowest: z
    /// slowest, unless x or y has more than twice as many cells as z, then that one (the
    /// one with more, x on a tie), the other two in x, y, z order. Particles are sorted by
    /// cell index, so a particle's partners lie up to a slab of cells (the cells of one index
    /// along the slowest axis) ahead in memory: across the axis with the most cells the slabs
    /// are the smallest (a bed 6 times as wide as it is tall: slabs a sixth of the size of
    /// slabs across its height; its pair stage 10 % faster at 10⁶ spheres). Not by number of
    /// cells alone: grains that drift along the slowest axis (the chute's flow along x) leave
    /// the cell order sooner, and the 32,000-sphere chute's builds took over 10 % longer with x
    /// slowest.
    pub(super) order: [usize; 3],
    /// How far apart in index two cells next to each other along each axis are (1 along
    /// `order[0]`).
    pub(super) stride: [usize; 3],
}

impl Grid {
    pub(super) fn new(p: &Particles, cell_min: f64, per: &Periodic) -> Grid {
        let n = p.len();
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for x in &p.position {
            lo = lo.min(*x);
            hi = hi.max(*x);
        }
        for k in 0..3 {
            if per.axes[k] {
                lo[k] = per.min[k];
                hi[k] = per.min[k] + per.len[k];
            }
        }
        let extent = (hi - lo).max(DVec3::ZERO);
        // Cap the number of cells near 8 per particle, so that one stray grain far away
        // cannot make the grid huge: widen the cells instead.
        let limit = (8 * n + 1000) as f64;
        let mut cell = cell_min;
        loop {
            let mut d = [0usize; 3];
            let mut inv = DVec3::ZERO;
            for k in 0..3 {
                if per.axes[k] {
                    d[k] = ((extent[k] / cell).floor().min(1e9) as usize).max(1);
                    inv[k] = d[k] as f64 / extent[k];
                } else {
                    // Capped before the conversion: a particle far away cannot overflow it.
                    d[k] = (extent[k] / cell).floor().min(1e9) as usize + 1;
                    inv[k] = 1.0 / cell;
                }
            }
            if d[0] as f64 * d[1] as f64 * d[2] as f64 <= limit {
                // z unless x or y has more than twice its cells, then the one with the most.
                let s = if d[0].max(d[1]) > 2 * d[2] { usize::from(d[1] > d[0]) } else { 2 };
                let order = match s {
                    0 => [1, 2, 0],
                    1 => [0, 2, 1],
                    _ => [0, 1, 2],
                };
                let mut stride = [1; 3];
                stride[order[1]] = d[order[0]];
                stride[order[2]] = d[order[0]] * d[order[1]];
                return Grid { origin: lo, inv_cell: inv, dims: d, periodic: per.axes, order, stride };
            }
            cell *= 1.5;
        }
    }

    #[inline]
    pub(super) fn coords(&self, x: DVec3) -> [usize; 3] {
        let c = (x - self.origin) * self.inv_cell;
        [
            (c.x.max(0.0) as usize).min(self.dims[0] - 1),
            (c.y.max(0.0) as usize).min(self.dims[1] - 1),
            (c.z.max(0.0) as usize).min(self.dims[2] - 1),
        ]
    }

    #[inline]
    pub(super) fn linear(&self, c: [usize; 3]) -> usize {
        c[0] * self.stride[0] + c[1] * self.stride[1] + c[2] * self.stride[2]
    }

    /// The cells next to `c` along axis `k` (itself included), each once.
    #[inline]
    pub(super) fn around(&self, c: usize, k: usize) -> ([usize; 3], usize) {
        let d = self.dims[k];
        let mut out = [c; 3];
        let mut n = 1;
        let mut add = |v: usize, out: &mut [usize; 3]| {
            if !out[..n].contains(&v) {
                out[n] = v;
                n += 1;
            }
        };
        if self.periodic[k] {
            add((c + d - 1) % d, &mut out);
            add((c + 1) % d, &mut out);
        } else {
            if c > 0 {
                add(c - 1, &mut out);
            }
            if c + 1 < d {
                add(c + 1, &mut out);
            }
        }
        (out, n)
    }
}

/// An order of the particles cell by cell (slabs of the neighbour grid across its slowest axis,
/// rows across the next: [`Grid::order`]), stable within a cell, so that particles near in
/// space are near in memory. Deterministic.
pub(crate) fn spatial_order(p: &Particles, cell: f64, per: &Periodic) -> Vec<u32> {
    let grid = Grid::new(p, cell, per);
    let keys: Vec<usize> = p.position.iter().map(|x| grid.linear(grid.coords(*x))).collect();
    let mut order: Vec<u32> = (0..p.len() as u32).collect();
    order.sort_by_key(|&i| keys[i as usize]);
    order
}

/// Counting sort of the positions `0..keys.len()` by key (each key < `buckets`), stable:
/// afterwards `items[start[b]..start[b + 1]]` are, ascending, the positions whose key is b.
pub(super) fn counting_sort(keys: &[u32], buckets: usize, start: &mut Vec<u32>, items: &mut Vec<u32>) {
    start.clear();
    start.resize(buckets + 1, 0);
    for &k in keys {
        start[k as usize + 1] += 1;
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    items.clear();
    items.resize(keys.len(), 0);
    // start[k] serves as bucket k's cursor and ends at its bucket's end (the next one's
    // start); shifted back by one entry afterwards. No copy of the buckets' starts: at 10⁶
    // spheres of a dilute gas the grid has some 8×10⁶ cells.
    for (i, &k) in keys.iter().enumerate() {
        items[start[k as usize] as usize] = i as u32;
        start[k as usize] += 1;
    }
    start.copy_within(..buckets, 1);
    start[0] = 0;
}
