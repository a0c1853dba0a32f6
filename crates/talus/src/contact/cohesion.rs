//! Cohesion: adhesive and liquid-bridge forces, as pure functions of the contact geometry.
//! Forces are magnitudes; the caller subtracts attractive ones from the normal force.

use std::f64::consts::PI;

/// Area of the circle where two spheres of radii `r1`, `r2` overlapping by `overlap`
/// intersect (π a², with a² = (d² − (r₁−r₂)²)((r₁+r₂)² − d²)/(4d²), d = r₁ + r₂ − δ), the
/// area of LIGGGHTS `cohesion sjkr`. `r2 = ∞` is a plane: π(2r₁δ − δ²).
pub fn intersection_area(r1: f64, r2: f64, overlap: f64) -> f64 {
    if overlap <= 0.0 {
        return 0.0;
    }
    if r2.is_infinite() {
        return PI * (2.0 * r1 * overlap - overlap * overlap).max(0.0);
    }
    let d = r1 + r2 - overlap;
    let s = r1 + r2;
    let dr = r1 - r2;
    (PI * (d * d - dr * dr) * (s * s - d * d) / (4.0 * d * d)).max(0.0)
}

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

/// Capillary bridge force at separation S ≥ 0 (gap between the surfaces), Willett, Adams,
/// Johnson & Seville, Langmuir 16 (2000) 9396, closed form for equal spheres:
/// F = 2πRγ cos θ / (1 + 2.1 Ŝ + 10 Ŝ²), Ŝ = (S/2) √(R/V). For unequal spheres R = 2R* (the
/// harmonic mean of the radii; against a plane R = 2r, which gives the sphere–plate limit
/// 4πrγ cos θ).
pub fn capillary_force(separation: f64, r_eff: f64, surface_tension: f64, contact_angle: f64, volume: f64) -> f64 {
    let r = 2.0 * r_eff;
    let s_hat = 0.5 * separation.max(0.0) * (r / volume).sqrt();
    2.0 * PI * r * surface_tension * contact_angle.cos() / (1.0 + 2.1 * s_hat + 10.0 * s_hat * s_hat)
}

/// Rupture distance of a liquid bridge, S_c = (1 + θ/2) V^(1/3) (θ in radians; Lian, Thornton
/// & Adams, J. Colloid Interface Sci. 161 (1993) 138).
pub fn capillary_rupture_distance(contact_angle: f64, volume: f64) -> f64 {
    (1.0 + 0.5 * contact_angle) * volume.cbrt()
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

    #[test]
    fn intersection_area_limits() {
        // Small overlap: π a² → 2π R* δ.
        let (r1, r2, d) = (1e-3, 2e-3, 1e-9);
        let rs = r1 * r2 / (r1 + r2);
        assert!((intersection_area(r1, r2, d) / (2.0 * PI * rs * d) - 1.0).abs() < 1e-5);
        // Plane: a sphere cut through its centre has area π r².
        assert!((intersection_area(r1, f64::INFINITY, r1) - PI * r1 * r1).abs() < 1e-18);
    }

    #[test]
    fn capillary_force_decays_and_ruptures() {
        let (r, g, th, v) = (1e-3, 0.072, 0.2, 1e-11);
        let f0 = capillary_force(0.0, r / 2.0, g, th, v);
        assert!((f0 - 2.0 * PI * r * g * th.cos()).abs() < 1e-15);
        assert!(capillary_force(1e-4, r / 2.0, g, th, v) < f0);
        assert!((capillary_rupture_distance(th, v) - 1.1 * v.cbrt()).abs() < 1e-18);
    }
}
