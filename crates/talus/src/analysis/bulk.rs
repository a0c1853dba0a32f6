//! Bulk measures in a sampling region: solid fraction and coordination number.

use glam::DVec3;

/// An axis-aligned sampling box (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Lower corner.
    pub min: DVec3,
    /// Upper corner.
    pub max: DVec3,
}

/// Solid fraction and coordination in a region.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Bulk {
    /// Volume fraction of the box occupied by grains.
    pub solid_fraction: f64,
    /// Standard error of the solid fraction from the point sampling.
    pub solid_fraction_stderr: f64,
    /// Mean number of contacts of the grains whose centres lie in the box.
    pub coordination: f64,
    /// Mean number of contacts of those grains with at least two contacts (rattlers out).
    pub coordination_no_rattlers: f64,
    /// Fraction of those grains with fewer than two contacts.
    pub rattlers: f64,
    /// Grains whose centres lie in the box.
    pub grains: usize,
}

/// Solid fraction of `sample` by counting, on a regular lattice of `points_per_axis`³ points,
/// those that fall inside some grain (each grain tested only against the points of its own
/// bounding box, so the cost is O(N·(r/h)³)); exact in the limit of a fine lattice, with
/// relative error of order (h/r)² for spacing h. Coordination counts `contacts` (pairs of grain
/// indices; walls left out).
pub fn bulk(
    positions: &[DVec3],
    radii: &[f64],
    contacts: &[(usize, usize)],
    sample: &Sample,
    points_per_axis: usize,
) -> Bulk {
    let m = points_per_axis.max(2);
    let size = sample.max - sample.min;
    let h = size / m as f64;
    let mut inside = vec![false; m * m * m];
    for (x, &r) in positions.iter().zip(radii) {
        // Lattice points at min + (i + 1/2) h.
        let lo = ((*x - DVec3::splat(r) - sample.min) / h - DVec3::splat(0.5)).ceil().max(DVec3::ZERO);
        let hi =
            ((*x + DVec3::splat(r) - sample.min) / h - DVec3::splat(0.5)).floor().min(DVec3::splat(m as f64 - 1.0));
        if lo.cmpgt(hi).any() {
            continue;
        }
        for i in lo.x as usize..=hi.x as usize {
            for j in lo.y as usize..=hi.y as usize {
                for k in lo.z as usize..=hi.z as usize {
                    let p = sample.min + (DVec3::new(i as f64, j as f64, k as f64) + DVec3::splat(0.5)) * h;
                    if (p - *x).length_squared() <= r * r {
                        inside[(i * m + j) * m + k] = true;
                    }
                }
            }
        }
    }
    let total = inside.len() as f64;
    let phi = inside.iter().filter(|&&b| b).count() as f64 / total;
    let mut z = vec![0usize; positions.len()];
    for &(a, b) in contacts {
        z[a] += 1;
        z[b] += 1;
    }
    let in_box: Vec<usize> = (0..positions.len())
        .filter(|&i| positions[i].cmpge(sample.min).all() && positions[i].cmple(sample.max).all())
        .collect();
    let count = in_box.len().max(1) as f64;
    let zsum: usize = in_box.iter().map(|&i| z[i]).sum();
    let kept: Vec<usize> = in_box.iter().copied().filter(|&i| z[i] >= 2).collect();
    Bulk {
        solid_fraction: phi,
        // Binomial error of independent points: an underestimate for correlated points, and
        // the lattice error is separate.
        solid_fraction_stderr: (phi * (1.0 - phi) / total).sqrt(),
        coordination: zsum as f64 / count,
        coordination_no_rattlers: kept.iter().map(|&i| z[i]).sum::<usize>() as f64 / kept.len().max(1) as f64,
        rattlers: (in_box.len() - kept.len()) as f64 / count,
        grains: in_box.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simple_cubic_lattice() {
        // Touching spheres on a simple cubic lattice: φ = π/6, six contacts each inside.
        let r = 0.5;
        let n = 8;
        let mut x = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    x.push(DVec3::new(i as f64, j as f64, k as f64));
                }
            }
        }
        let radii = vec![r; x.len()];
        let idx = |i: usize, j: usize, k: usize| (i * n + j) * n + k;
        let mut c = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    if i + 1 < n {
                        c.push((idx(i, j, k), idx(i + 1, j, k)));
                    }
                    if j + 1 < n {
                        c.push((idx(i, j, k), idx(i, j + 1, k)));
                    }
                    if k + 1 < n {
                        c.push((idx(i, j, k), idx(i, j, k + 1)));
                    }
                }
            }
        }
        let s = Sample { min: DVec3::splat(2.0), max: DVec3::splat(5.0) };
        let b = bulk(&x, &radii, &c, &s, 120);
        assert!((b.solid_fraction - std::f64::consts::PI / 6.0).abs() < 3e-3, "{}", b.solid_fraction);
        assert_eq!(b.coordination, 6.0);
        assert_eq!(b.rattlers, 0.0);
        assert_eq!(b.grains, 64);
    }
}
