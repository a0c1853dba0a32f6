//! Adhesion of elastic spheres: the JKR and DMT theories, as pure functions of the contact
//! geometry. The normal models [`NormalModel::Jkr`](super::NormalModel::Jkr) and
//! [`NormalModel::Dmt`](super::NormalModel::Dmt) are built on them.

use std::f64::consts::PI;

/// JKR pull-off force (3/2) π Γ R* under load control (Johnson, Kendall & Roberts, Proc. R.
/// Soc. Lond. A 324 (1971) 301), Γ the work of adhesion (J/m²).
pub fn jkr_pull_off_force(r_eff: f64, work_of_adhesion: f64) -> f64 {
    1.5 * PI * work_of_adhesion * r_eff
}

/// Overlap at which a JKR contact separates when pulled apart: δ_c = −(3/4)(π²Γ²R*/E*²)^(1/3),
/// where dδ/da = 0 on the JKR curve (Johnson, Contact Mechanics 1985, §5.5; displacement control).
pub fn jkr_separation_overlap(r_eff: f64, e_star: f64, work_of_adhesion: f64) -> f64 {
    -0.75 * (PI * PI * work_of_adhesion * work_of_adhesion * r_eff / (e_star * e_star)).cbrt()
}

/// Contact radius a of a JKR contact at overlap δ on the stable branch, from
/// δ = a²/R* − √(2πΓa/E*) (JKR 1971; Johnson 1985 §5.5); `None` below the separation
/// overlap. Newton's method on x = √a from an upper bound (the curve is convex in x), so the
/// iteration converges monotonically onto the stable root.
pub fn jkr_contact_radius(overlap: f64, r_eff: f64, e_star: f64, work_of_adhesion: f64) -> Option<f64> {
    if overlap < jkr_separation_overlap(r_eff, e_star, work_of_adhesion) {
        return None;
    }
    let c = (2.0 * PI * work_of_adhesion / e_star).sqrt();
    // g(x) = x⁴/R − c x − δ; x₀ = (R max(δ,0))^¼ + (R c)^⅓ ≥ root (see docs/physics.md).
    let mut x = (r_eff * overlap.max(0.0)).sqrt().sqrt() + (r_eff * c).cbrt();
    for _ in 0..60 {
        let x3 = x * x * x;
        let g = x3 * x / r_eff - c * x - overlap;
        let dg = 4.0 * x3 / r_eff - c;
        if dg <= 0.0 {
            break;
        }
        let step = g / dg;
        x -= step;
        if step.abs() <= 1e-15 * x {
            break;
        }
    }
    Some(x * x)
}

/// JKR normal force at contact radius a (positive repulsive):
/// F = 4E*a³/(3R*) − √(8πΓE*a³) (JKR 1971; Johnson 1985 §5.5).
pub fn jkr_force(a: f64, r_eff: f64, e_star: f64, work_of_adhesion: f64) -> f64 {
    let a3 = a * a * a;
    4.0 * e_star * a3 / (3.0 * r_eff) - (8.0 * PI * work_of_adhesion * e_star * a3).sqrt()
}

/// DMT adhesion 2πΓR*, constant while in contact; also the pull-off force (Derjaguin, Muller &
/// Toporov, J. Colloid Interface Sci. 53 (1975) 314).
pub fn dmt_adhesion(r_eff: f64, work_of_adhesion: f64) -> f64 {
    2.0 * PI * work_of_adhesion * r_eff
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jkr_curve_has_the_classic_points() {
        let (r, e, w) = (1e-3, 1e7, 0.05);
        let a0 = (9.0 * PI * w * r * r / (2.0 * e)).cbrt(); // zero-load radius
        let d0 = a0 * a0 / r - (2.0 * PI * w * a0 / e).sqrt();
        let a = jkr_contact_radius(d0, r, e, w).unwrap();
        assert!((a / a0 - 1.0).abs() < 1e-12, "{a} {a0}");
        assert!(jkr_force(a, r, e, w).abs() < 1e-12 * jkr_pull_off_force(r, w));
        // The minimum of F over the stable branch is the pull-off force.
        let ds = jkr_separation_overlap(r, e, w);
        let fmin = (0..=20000)
            .map(|k| ds + (d0 - ds) * k as f64 / 20000.0)
            .filter_map(|d| jkr_contact_radius(d, r, e, w).map(|a| jkr_force(a, r, e, w)))
            .fold(f64::INFINITY, f64::min);
        assert!((-fmin / jkr_pull_off_force(r, w) - 1.0).abs() < 1e-6, "{fmin}");
        assert!(jkr_contact_radius(ds * 1.0001, r, e, w).is_none());
        // At zero overlap the force is −8/9 of the pull-off force.
        let a_zero = jkr_contact_radius(0.0, r, e, w).unwrap();
        assert!((jkr_force(a_zero, r, e, w) / jkr_pull_off_force(r, w) + 8.0 / 9.0).abs() < 1e-9);
    }
}
