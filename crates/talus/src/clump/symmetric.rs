//! Eigenvalues and eigenvectors of a symmetric 3×3 matrix by the cyclic Jacobi method
//! (Golub & Van Loan, Matrix Computations, 4th ed. 2013, §8.5.2, Algorithm 8.5.3): plane
//! rotations that zero the off-diagonal entries one after the other, converging
//! quadratically. Written here rather than taken from a linear-algebra crate because it is
//! the only decomposition the engine needs, on 3×3 matrices only, and its fixed order of
//! operations gives the same bits on every platform.

use glam::{DMat3, DVec3};

/// The eigenvalues of the symmetric matrix `a` in ascending order, and a right-handed
/// rotation whose columns are the matching unit eigenvectors: `a = r · diag(λ) · rᵀ`.
pub fn eigen(a: DMat3) -> (DVec3, DMat3) {
    let mut m = a.to_cols_array_2d();
    let mut v = DMat3::IDENTITY.to_cols_array_2d();
    let scale = m.iter().flatten().fold(0.0f64, |s, x| s.max(x.abs()));
    for _sweep in 0..50 {
        let off = (m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2]).sqrt();
        if off <= 1e-15 * scale || scale == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            rotate(&mut m, &mut v, p, q);
        }
    }
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| m[i][i].total_cmp(&m[j][j]));
    let values = DVec3::new(m[order[0]][order[0]], m[order[1]][order[1]], m[order[2]][order[2]]);
    let col = |k: usize| DVec3::from_array(v[order[k]]);
    let (e0, e1) = (col(0), col(1));
    // The third axis from the first two: a right-handed frame whatever the signs found.
    (values, DMat3::from_cols(e0, e1, e0.cross(e1)))
}

/// One Jacobi rotation in the (p, q) plane that zeroes `m[p][q]` (Golub & Van Loan,
/// Algorithm 8.5.1, the symmetric Schur decomposition of a 2×2 block); `v` gathers the
/// rotations. `m` and `v` are stored by columns, and `m` is symmetric.
fn rotate(m: &mut [[f64; 3]; 3], v: &mut [[f64; 3]; 3], p: usize, q: usize) {
    if m[q][p] == 0.0 {
        return;
    }
    let tau = (m[q][q] - m[p][p]) / (2.0 * m[q][p]);
    // The smaller root of t² + 2τt − 1 = 0: the rotation by at most π/4.
    let t = if tau >= 0.0 { 1.0 } else { -1.0 } / (tau.abs() + (1.0 + tau * tau).sqrt());
    let c = 1.0 / (1.0 + t * t).sqrt();
    let s = t * c;
    // m ← Jᵀ m J, J the rotation by (c, s) in the (p, q) plane: its columns p and q, then
    // its rows p and q; v ← v J, its columns.
    let turn = |a: &mut f64, b: &mut f64| (*a, *b) = (c * *a - s * *b, s * *a + c * *b);
    let (lo, hi) = m.split_at_mut(q);
    for (a, b) in lo[p].iter_mut().zip(hi[0].iter_mut()) {
        turn(a, b);
    }
    for col in m.iter_mut() {
        let (a, b) = (col[p], col[q]);
        (col[p], col[q]) = (c * a - s * b, s * a + c * b);
    }
    let (lo, hi) = v.split_at_mut(q);
    for (a, b) in lo[p].iter_mut().zip(hi[0].iter_mut()) {
        turn(a, b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenpairs_reconstruct_the_matrix() {
        let a = DMat3::from_cols(DVec3::new(4.0, 1.0, -2.0), DVec3::new(1.0, 3.0, 0.5), DVec3::new(-2.0, 0.5, 5.0));
        let (l, r) = eigen(a);
        assert!(l.x <= l.y && l.y <= l.z);
        let back = r * DMat3::from_diagonal(l) * r.transpose();
        for (x, y) in back.to_cols_array().iter().zip(a.to_cols_array()) {
            assert!((x - y).abs() < 1e-13, "{back} against {a}");
        }
        assert!((r.determinant() - 1.0).abs() < 1e-13);
        // The trace is the sum of the eigenvalues.
        assert!((l.element_sum() - 12.0).abs() < 1e-13);
    }

    #[test]
    fn a_diagonal_matrix_is_sorted() {
        let (l, r) = eigen(DMat3::from_diagonal(DVec3::new(3.0, 1.0, 2.0)));
        assert_eq!(l, DVec3::new(1.0, 2.0, 3.0));
        assert_eq!(r * DVec3::X, DVec3::Y);
    }
}
