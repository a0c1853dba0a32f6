//! How elongated grains lie: the nematic order of their long axes and the distribution of
//! the axes' angle to a direction.
//!
//! The order tensor of N unit axes uᵢ is Q = (1/N) Σ (3/2 uᵢ uᵢᵀ − 1/2 I) (de Gennes & Prost,
//! The Physics of Liquid Crystals, 2nd ed. 1993, §2.1.2, eq. 2.6); its largest eigenvalue is
//! the order parameter S (1: every axis along one line; 0 for axes spread uniformly over
//! directions, to within about 1/√N for N of them), its eigenvector the director n. Sign does
//! not matter: u and −u give the same Q. For granular rods see Börzsönyi & Stannarius, Soft
//! Matter 9 (2013) 7401.

use glam::{DMat3, DVec3};

use crate::clump::symmetric;

/// The nematic order of a set of axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NematicOrder {
    /// The order parameter S, the largest eigenvalue of Q (−1/2 to 1).
    pub order: f64,
    /// The director: the eigenvector of S, a unit vector (its sign arbitrary).
    pub director: DVec3,
    /// The number of axes.
    pub count: usize,
}

/// The nematic order of the unit `axes` (None for none).
pub fn nematic_order(axes: &[DVec3]) -> Option<NematicOrder> {
    if axes.is_empty() {
        return None;
    }
    let mut q = DMat3::ZERO;
    for u in axes {
        q += DMat3::from_cols(u * u.x, u * u.y, u * u.z);
    }
    let q = q * (1.5 / axes.len() as f64) - DMat3::from_diagonal(DVec3::splat(0.5));
    let (values, vectors) = symmetric::eigen(q);
    Some(NematicOrder { order: values.z, director: vectors.z_axis, count: axes.len() })
}

/// The distribution of |cos θ| between the `axes` and `direction` (unit) in `bins` equal bins
/// of [0, 1]: the fraction of axes in each. Axes spread uniformly over directions fill every
/// bin alike (|cos θ| is then uniform: Archimedes' hat-box theorem).
pub fn cos_histogram(axes: &[DVec3], direction: DVec3, bins: usize) -> Vec<f64> {
    let mut h = vec![0.0; bins.max(1)];
    for u in axes {
        let c = u.dot(direction).abs().min(1.0);
        let k = ((c * h.len() as f64) as usize).min(h.len() - 1);
        h[k] += 1.0;
    }
    let n = axes.len().max(1) as f64;
    h.iter_mut().for_each(|x| *x /= n);
    h
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clump::shapes::random_orientation;

    #[test]
    fn aligned_axes_are_fully_ordered() {
        let axes = vec![DVec3::Z, -DVec3::Z, DVec3::Z];
        let s = nematic_order(&axes).unwrap();
        assert!((s.order - 1.0).abs() < 1e-14 && s.director.z.abs() > 1.0 - 1e-14);
        let h = cos_histogram(&axes, DVec3::Z, 4);
        assert_eq!(h, vec![0.0, 0.0, 0.0, 1.0]);
    }

    #[test]
    fn random_axes_are_disordered_and_their_cosines_uniform() {
        let mut g = crate::insert::rng(11);
        let axes: Vec<DVec3> = (0..20_000).map(|_| random_orientation(&mut g) * DVec3::X).collect();
        let s = nematic_order(&axes).unwrap();
        // S of N isotropic axes is of order 1/√N (here 0.007); 4/√N is a wide bound.
        assert!(s.order < 4.0 / (20_000f64).sqrt(), "S = {}", s.order);
        for f in cos_histogram(&axes, DVec3::Z, 5) {
            assert!((f - 0.2).abs() < 0.015, "{f}");
        }
    }

    #[test]
    fn axes_in_a_plane_have_order_one_quarter() {
        // Uniform in the xy plane: Q has eigenvalues 1/4, 1/4, −1/2.
        let axes: Vec<DVec3> = (0..360)
            .map(|k| {
                let a = (k as f64).to_radians();
                DVec3::new(a.cos(), a.sin(), 0.0)
            })
            .collect();
        let s = nematic_order(&axes).unwrap();
        assert!((s.order - 0.25).abs() < 1e-12, "{}", s.order);
    }
}
