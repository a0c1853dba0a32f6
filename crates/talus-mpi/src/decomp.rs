//! The spatial decomposition: a grid of px × py × pz sub-domains whose cuts along each axis
//! can move (a tensor-product grid, as LAMMPS's `balance shift`), one sub-domain per rank.

use glam::DVec3;

/// Sub-domains of a box, rank = x + px (y + py z) in grid coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    /// Sub-domains along x, y, z.
    pub dims: [usize; 3],
    /// Cut positions along each axis: `dims[k] + 1` ascending values from the box's lower
    /// to its upper bound. Along an open (non-periodic) axis the first and last sub-domains
    /// reach to infinity: a particle beyond the bounds belongs to the end one.
    pub cuts: [Vec<f64>; 3],
    /// Periodic axes.
    pub periodic: [bool; 3],
}

impl Decomposition {
    /// The grid for `ranks` processes over the box `lo..hi`: of all factorisations
    /// px·py·pz = ranks, the one whose sub-domains have the least surface (the ghost layers'
    /// volume is proportional to it), cuts evenly spaced. Ties go to splitting x first.
    pub fn new(ranks: usize, lo: DVec3, hi: DVec3, periodic: [bool; 3]) -> Decomposition {
        let ext = (hi - lo).max(DVec3::splat(1e-300));
        let mut best = ([1, 1, ranks], f64::INFINITY);
        for px in 1..=ranks {
            if ranks % px != 0 {
                continue;
            }
            for py in 1..=ranks / px {
                if (ranks / px) % py != 0 {
                    continue;
                }
                let pz = ranks / px / py;
                let (sx, sy, sz) = (ext.x / px as f64, ext.y / py as f64, ext.z / pz as f64);
                let surface = sx * sy + sy * sz + sz * sx;
                if surface < best.1 * (1.0 - 1e-12) {
                    best = ([px, py, pz], surface);
                }
            }
        }
        let dims = best.0;
        let cuts = std::array::from_fn(|k| {
            (0..=dims[k])
                .map(|c| if c == dims[k] { hi[k] } else { lo[k] + ext[k] * c as f64 / dims[k] as f64 })
                .collect()
        });
        Decomposition { dims, cuts, periodic }
    }

    /// Number of sub-domains.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Always false (a decomposition has at least one sub-domain).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The rank of grid cell `c`.
    pub fn rank_of(&self, c: [usize; 3]) -> usize {
        c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])
    }

    /// The grid cell of `rank`.
    pub fn cell_of(&self, rank: usize) -> [usize; 3] {
        let (px, py) = (self.dims[0], self.dims[1]);
        [rank % px, (rank / px) % py, rank / (px * py)]
    }

    /// The slab along axis `k` that holds coordinate `x` (positions along periodic axes must
    /// be wrapped into the box).
    fn slab(&self, k: usize, x: f64) -> usize {
        let cuts = &self.cuts[k];
        let inner = &cuts[1..cuts.len() - 1];
        inner.partition_point(|&c| c <= x)
    }

    /// The rank that owns a particle centred at `x`.
    pub fn owner(&self, x: DVec3) -> usize {
        self.rank_of([self.slab(0, x.x), self.slab(1, x.y), self.slab(2, x.z)])
    }

    /// The slabs along axis `k` whose interval widened by `rc` holds `x` (or, along a
    /// periodic axis, one of its images), into `out`.
    fn slabs_near(&self, k: usize, x: f64, rc: f64, out: &mut Vec<usize>) {
        out.clear();
        let cuts = &self.cuts[k];
        let d = self.dims[k];
        let len = cuts[d] - cuts[0];
        for c in 0..d {
            let lo = if c == 0 && !self.periodic[k] { f64::NEG_INFINITY } else { cuts[c] - rc };
            let hi = if c + 1 == d && !self.periodic[k] { f64::INFINITY } else { cuts[c + 1] + rc };
            let hit = if self.periodic[k] {
                [x, x - len, x + len].iter().any(|&y| y >= lo && y <= hi)
            } else {
                x >= lo && x <= hi
            };
            if hit {
                out.push(c);
            }
        }
    }

    /// Every rank other than `me` whose sub-domain widened by `rc` holds `x` (or a periodic
    /// image of it): the ranks that need the particle as a ghost. Appended to `out` in
    /// ascending order.
    pub fn ghost_ranks(&self, x: DVec3, rc: f64, me: usize, out: &mut Vec<usize>, scratch: &mut [Vec<usize>; 3]) {
        for (k, s) in scratch.iter_mut().enumerate() {
            self.slabs_near(k, x[k], rc, s);
        }
        let start = out.len();
        for &cz in &scratch[2] {
            for &cy in &scratch[1] {
                for &cx in &scratch[0] {
                    let r = self.rank_of([cx, cy, cz]);
                    if r != me {
                        out.push(r);
                    }
                }
            }
        }
        out[start..].sort_unstable();
    }

    /// Moves the cuts along every split axis to the quantiles of the particle count: `hist[k]`
    /// counts the particles of the whole system in `bins` equal bins from `cuts[k][0]` to
    /// `cuts[k][dims]` (open ends fold into the end bins). Each sub-domain slab then holds
    /// about the same number of particles along each axis (a tensor-product balance: exact in
    /// one dimension, approximate across axes). Cuts stay at least `min_width` apart.
    pub fn balance(&mut self, hist: &[Vec<f64>; 3], min_width: f64) {
        for (k, h) in hist.iter().enumerate() {
            let d = self.dims[k];
            if d == 1 {
                continue;
            }
            let (lo, hi) = (self.cuts[k][0], self.cuts[k][d]);
            let total: f64 = h.iter().sum();
            if total == 0.0 {
                continue;
            }
            let w = (hi - lo) / h.len() as f64;
            // Widths below `min_width` cannot all fit: leave such an axis as it is.
            if hi - lo < d as f64 * min_width {
                continue;
            }
            let mut cuts = vec![lo];
            let (mut acc, mut b) = (0.0, 0usize);
            for c in 1..d {
                let target = total * c as f64 / d as f64;
                while b < h.len() && acc + h[b] < target {
                    acc += h[b];
                    b += 1;
                }
                // Linear within the bin that crosses the target.
                let frac = if b < h.len() && h[b] > 0.0 { (target - acc) / h[b] } else { 0.0 };
                let x = lo + (b as f64 + frac) * w;
                let prev = *cuts.last().expect("the lower bound");
                cuts.push(x.max(prev + min_width).min(hi - (d - c) as f64 * min_width));
            }
            cuts.push(hi);
            self.cuts[k] = cuts;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_follows_the_box_shape() {
        let d = Decomposition::new(4, DVec3::ZERO, DVec3::new(40.0, 20.0, 10.0), [true, true, false]);
        assert_eq!(d.dims, [2, 2, 1]);
        let d = Decomposition::new(2, DVec3::ZERO, DVec3::new(40.0, 20.0, 37.0), [true, true, false]);
        assert_eq!(d.dims, [2, 1, 1]);
        assert_eq!(d.cuts[0], vec![0.0, 20.0, 40.0]);
    }

    #[test]
    fn owners_and_ghosts_cover_periodic_images() {
        let d = Decomposition::new(2, DVec3::ZERO, DVec3::new(40.0, 20.0, 37.0), [true, true, false]);
        assert_eq!(d.owner(DVec3::new(19.9, 5.0, 1.0)), 0);
        assert_eq!(d.owner(DVec3::new(20.0, 5.0, 1.0)), 1);
        // Beyond the bounds of an open axis: the end sub-domain.
        assert_eq!(d.owner(DVec3::new(30.0, 5.0, 99.0)), 1);
        let mut out = Vec::new();
        let mut s = Default::default();
        // Near x = 40, rank 1's particle is a ghost of rank 0 through the periodic face.
        d.ghost_ranks(DVec3::new(39.5, 5.0, 1.0), 1.2, 1, &mut out, &mut s);
        assert_eq!(out, vec![0]);
        out.clear();
        d.ghost_ranks(DVec3::new(30.0, 5.0, 1.0), 1.2, 1, &mut out, &mut s);
        assert!(out.is_empty());
    }

    #[test]
    fn balance_puts_the_cut_at_the_median() {
        let mut d = Decomposition::new(2, DVec3::ZERO, DVec3::new(10.0, 1.0, 1.0), [false; 3]);
        // All particles in the lower fifth.
        let mut hx = vec![0.0; 100];
        hx[..20].fill(1.0);
        d.balance(&[hx, vec![0.0; 100], vec![0.0; 100]], 0.01);
        assert!((d.cuts[0][1] - 1.0).abs() < 1e-9, "{:?}", d.cuts[0]);
    }
}
