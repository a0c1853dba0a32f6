//! A clump template: a rigid set of component spheres, and the mass properties of their
//! union (overlaps counted once): volume, centre of mass and inertia tensor per unit
//! density, the principal moments and axes, and the components in the principal frame.
//!
//! The union's integrals are found three ways, the most exact that applies:
//! - spheres that do not overlap (after dropping those inside another): sums of the
//!   spheres' own V = 4πr³/3 and I = (2/5)·m·r², moved to the centroid by the parallel-axis
//!   theorem (Goldstein, Classical Mechanics, 3rd ed. 2002, §5.3), exact;
//! - centres on one line (dimers, rods): the union is a solid of revolution whose squared
//!   radius ρ²(s) along the axis is the upper envelope of the spheres' parabolas
//!   rᵢ² − (s − sᵢ)², a polynomial between the breakpoints (the spheres' ends and the
//!   planes where two parabolas cross, those of the lens circles). V = π∫ρ²ds,
//!   ∫s dV = π∫ρ²s ds, ∫s² dV = π∫ρ²s² ds and the second moment across the axis
//!   ∫x² dV = (π/4)∫ρ⁴ds are integrated by 3-point Gauss–Legendre quadrature on each piece,
//!   exact for these polynomials of degree 4 (Abramowitz & Stegun 1964, 25.4.29). For two
//!   overlapping spheres this is the lens (spherical-cap) formula;
//! - any other arrangement: lines parallel to x through the midpoints of an N×N grid over
//!   the union's extent in y and z; on each line the spheres' chords are merged and ∫1,
//!   ∫x, ∫x² over them are exact, the sum over lines is the midpoint rule in y and z. The
//!   chords' square-root edges make the error fall as about N^(-3/2) rather than N^(-2);
//!   at the default N = 512 it is about 10⁻⁵ relative in volume and inertia (1.6×10⁻⁵ at
//!   most on the tilted rod of the tests, against its exact integrals).

use glam::{DMat3, DVec3};

use super::symmetric;

/// One component sphere: its centre (m) in the template's frame and its radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    /// Centre (m).
    pub centre: DVec3,
    /// Radius (m).
    pub radius: f64,
}

impl Component {
    /// A sphere of radius `radius` at `centre`.
    pub fn new(centre: DVec3, radius: f64) -> Self {
        Component { centre, radius }
    }
}

/// How a union's integrals were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integration {
    /// Disjoint spheres, or centres on one line: exact to round-off.
    Exact,
    /// The line quadrature on an N×N grid of lines.
    Lines(usize),
}

/// The geometry of a union of spheres, per unit density: volume (m³), centroid (m) and the
/// inertia tensor about the centroid (m⁵; times the density, kg m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnionGeometry {
    /// Volume (m³).
    pub volume: f64,
    /// Centroid (m).
    pub centroid: DVec3,
    /// Inertia tensor about the centroid per unit density (m⁵).
    pub inertia: DMat3,
    /// How the integrals were found.
    pub integration: Integration,
}

/// Lines per side of the quadrature's grid by default.
pub const DEFAULT_LINES: usize = 512;

/// The volume, centroid and inertia tensor of the union of `spheres` (see the module's
/// text for the method). `lines`: the quadrature's grid, when it is needed. Spheres lying
/// wholly inside another are dropped first (they add nothing to the union).
pub fn union_geometry(spheres: &[Component], lines: usize) -> UnionGeometry {
    let kept = outermost(spheres);
    if !any_overlap(&kept) {
        return disjoint(&kept);
    }
    match common_axis(&kept) {
        Some((origin, axis)) => collinear(&kept, origin, axis),
        None => quadrature(&kept, lines.max(2)),
    }
}

/// The spheres that no other contains (of equal spheres, the first).
fn outermost(spheres: &[Component]) -> Vec<Component> {
    let inside = |a: &Component, b: &Component| (a.centre - b.centre).length() + a.radius <= b.radius;
    let mut kept = Vec::new();
    for (i, a) in spheres.iter().enumerate() {
        let contained = spheres.iter().enumerate().any(|(j, b)| j != i && inside(a, b) && (a != b || j < i));
        if !contained {
            kept.push(*a);
        }
    }
    kept
}

fn any_overlap(s: &[Component]) -> bool {
    (0..s.len()).any(|i| (i + 1..s.len()).any(|j| (s[i].centre - s[j].centre).length() < s[i].radius + s[j].radius))
}

/// Disjoint spheres: each one's V and (2/5)·V·r² summed, moved to the common centroid.
fn disjoint(s: &[Component]) -> UnionGeometry {
    let vol = |c: &Component| 4.0 / 3.0 * std::f64::consts::PI * c.radius.powi(3);
    let volume: f64 = s.iter().map(vol).sum();
    let centroid = s.iter().map(|c| vol(c) * c.centre).sum::<DVec3>() / volume;
    let mut inertia = DMat3::ZERO;
    for c in s {
        let d = c.centre - centroid;
        let own = 0.4 * vol(c) * c.radius * c.radius;
        // Parallel axes: I + V (|d|² 1 − d dᵀ).
        inertia += DMat3::from_diagonal(DVec3::splat(own + vol(c) * d.length_squared())) - vol(c) * outer(d, d);
    }
    UnionGeometry { volume, centroid, inertia, integration: Integration::Exact }
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// The line through every centre, when there is one (a point and a unit direction).
fn common_axis(s: &[Component]) -> Option<(DVec3, DVec3)> {
    let origin = s[0].centre;
    let far = s.iter().map(|c| c.centre - origin).max_by(|a, b| a.length_squared().total_cmp(&b.length_squared()))?;
    if far.length_squared() == 0.0 {
        return None;
    }
    let axis = far.normalize();
    let size = s.iter().map(|c| c.radius).fold(0.0, f64::max);
    let on_line = s.iter().all(|c| (c.centre - origin).reject_from_normalized(axis).length() <= 1e-12 * size);
    on_line.then_some((origin, axis))
}

/// Centres on the line `origin + s·axis`: the solid of revolution, integrated piece by
/// piece between the breakpoints of the parabolas' envelope.
fn collinear(spheres: &[Component], origin: DVec3, axis: DVec3) -> UnionGeometry {
    let pos: Vec<(f64, f64)> = spheres.iter().map(|c| ((c.centre - origin).dot(axis), c.radius)).collect();
    // Sphere (sᵢ, rᵢ)'s parabola rᵢ² − (s − sᵢ)² at s.
    let parabola = |&(si, r): &(f64, f64), s: f64| r * r - (s - si) * (s - si);
    let mut cuts: Vec<f64> = pos.iter().flat_map(|&(si, r)| [si - r, si + r]).collect();
    for (i, &(si, ri)) in pos.iter().enumerate() {
        for &(sj, rj) in &pos[i + 1..] {
            if si != sj {
                cuts.push((rj * rj - ri * ri + si * si - sj * sj) / (2.0 * (si - sj)));
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    let (lo, hi) = (cuts[0], cuts[cuts.len() - 1]);
    cuts.retain(|&c| (lo..=hi).contains(&c));
    cuts.dedup();
    // ∫ρ², ∫ρ² s, ∫ρ² s², ∫ρ⁴ over the axis.
    let mut m = [0.0; 4];
    let nodes = [-(0.6f64).sqrt(), 0.0, (0.6f64).sqrt()];
    let weights = [5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0];
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (mid, half) = (0.5 * (a + b), 0.5 * (b - a));
        // The parabola that is the envelope on this piece; none above 0: a gap between spheres.
        let top = pos.iter().max_by(|x, y| parabola(x, mid).total_cmp(&parabola(y, mid)));
        let Some(top) = top.filter(|t| parabola(t, mid) > 0.0) else {
            continue;
        };
        for (x, wt) in nodes.iter().zip(weights) {
            let s = mid + half * x;
            let r2 = parabola(top, s);
            let f = [r2, r2 * s, r2 * s * s, r2 * r2];
            for k in 0..4 {
                m[k] += wt * half * f[k];
            }
        }
    }
    let pi = std::f64::consts::PI;
    let volume = pi * m[0];
    let s_bar = pi * m[1] / volume;
    // About the centroid: along the axis (π/2)∫ρ⁴; across it ∫(s − s̄)² dV + (π/4)∫ρ⁴.
    let axial = 0.5 * pi * m[3];
    let across = pi * m[2] - volume * s_bar * s_bar + 0.25 * pi * m[3];
    let inertia = DMat3::from_diagonal(DVec3::splat(across)) + (axial - across) * outer(axis, axis);
    UnionGeometry { volume, centroid: origin + s_bar * axis, inertia, integration: Integration::Exact }
}

/// Lines along x through the midpoints of an `n`×`n` grid over the union's extent in y and
/// z: exact along each line, the midpoint rule across them.
fn quadrature(spheres: &[Component], n: usize) -> UnionGeometry {
    let lo = spheres.iter().map(|c| c.centre - DVec3::splat(c.radius)).fold(DVec3::INFINITY, DVec3::min);
    let hi = spheres.iter().map(|c| c.centre + DVec3::splat(c.radius)).fold(DVec3::NEG_INFINITY, DVec3::max);
    let (dy, dz) = ((hi.y - lo.y) / n as f64, (hi.z - lo.z) / n as f64);
    // Raw moments: ∫1, ∫r, and ∫ r rᵀ as xx, yy, zz, xy, xz, yz.
    let (mut v, mut first, mut second) = (0.0, DVec3::ZERO, [0.0; 6]);
    let mut chords: Vec<(f64, f64)> = Vec::with_capacity(spheres.len());
    for iy in 0..n {
        let y = lo.y + (iy as f64 + 0.5) * dy;
        for iz in 0..n {
            let z = lo.z + (iz as f64 + 0.5) * dz;
            chords.clear();
            for c in spheres {
                let d2 = (y - c.centre.y).powi(2) + (z - c.centre.z).powi(2);
                if d2 < c.radius * c.radius {
                    let h = (c.radius * c.radius - d2).sqrt();
                    chords.push((c.centre.x - h, c.centre.x + h));
                }
            }
            let [l0, l1, l2] = merged_moments(&mut chords);
            if l0 == 0.0 {
                continue;
            }
            v += l0;
            first += DVec3::new(l1, y * l0, z * l0);
            let s = [l2, y * y * l0, z * z * l0, y * l1, z * l1, y * z * l0];
            for k in 0..6 {
                second[k] += s[k];
            }
        }
    }
    let area = dy * dz;
    let volume = v * area;
    let centroid = first * area / volume;
    let [xx, yy, zz, xy, xz, yz] = second.map(|s| s * area);
    let raw = DMat3::from_cols(DVec3::new(xx, xy, xz), DVec3::new(xy, yy, yz), DVec3::new(xz, yz, zz));
    // About the centroid: S = ∫ r rᵀ dV − V c cᵀ, and I = tr(S)·1 − S.
    let s = raw - volume * outer(centroid, centroid);
    let trace = s.x_axis.x + s.y_axis.y + s.z_axis.z;
    let inertia = DMat3::from_diagonal(DVec3::splat(trace)) - s;
    UnionGeometry { volume, centroid, inertia, integration: Integration::Lines(n) }
}

/// ∫1, ∫x and ∫x² over the union of the intervals `chords` (sorted here).
fn merged_moments(chords: &mut [(f64, f64)]) -> [f64; 3] {
    chords.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut m = [0.0; 3];
    let mut add = |a: f64, b: f64| {
        m[0] += b - a;
        m[1] += 0.5 * (b * b - a * a);
        m[2] += (b * b * b - a * a * a) / 3.0;
    };
    let mut run: Option<(f64, f64)> = None;
    for &(a, b) in chords.iter() {
        run = match run {
            Some((ra, rb)) if a <= rb => Some((ra, rb.max(b))),
            Some((ra, rb)) => {
                add(ra, rb);
                Some((a, b))
            }
            None => Some((a, b)),
        };
    }
    if let Some((a, b)) = run {
        add(a, b);
    }
    m
}

/// A clump template in its principal frame: the components about the centre of mass, along
/// the principal axes, and the union's volume and principal moments per unit density.
#[derive(Debug, Clone, PartialEq)]
pub struct ClumpTemplate {
    /// The components, centred on the union's centroid, in the principal frame.
    pub components: Vec<Component>,
    /// Volume of the union (m³).
    pub volume: f64,
    /// Principal moments per unit density, ascending (m⁵).
    pub principal: DVec3,
    /// The rotation from the principal frame to the frame the components were given in:
    /// a given centre is `centroid + to_given · c` for the template's centre `c`.
    pub to_given: DMat3,
    /// The union's centroid in the frame the components were given in (m).
    pub centroid: DVec3,
    /// How the integrals were found.
    pub integration: Integration,
}

impl ClumpTemplate {
    /// The template of `spheres` (given in any frame), with the default quadrature where it
    /// is needed. Refuses no spheres, and radii or centres that are not finite and positive.
    pub fn new(spheres: &[Component]) -> Result<ClumpTemplate, String> {
        Self::with_lines(spheres, DEFAULT_LINES)
    }

    /// [`ClumpTemplate::new`] with an `lines`×`lines` quadrature grid.
    pub fn with_lines(spheres: &[Component], lines: usize) -> Result<ClumpTemplate, String> {
        if spheres.is_empty() {
            return Err("a clump needs at least one sphere".into());
        }
        if let Some((k, c)) =
            spheres.iter().enumerate().find(|(_, c)| !(c.radius.is_finite() && c.radius > 0.0 && c.centre.is_finite()))
        {
            return Err(format!(
                "sphere {} has radius {} at {}: radii must be positive, centres finite",
                k + 1,
                c.radius,
                c.centre
            ));
        }
        let g = union_geometry(spheres, lines);
        let (principal, axes) = symmetric::eigen(g.inertia);
        let components =
            spheres.iter().map(|c| Component::new(axes.transpose() * (c.centre - g.centroid), c.radius)).collect();
        Ok(ClumpTemplate {
            components,
            volume: g.volume,
            principal,
            to_given: axes,
            centroid: g.centroid,
            integration: g.integration,
        })
    }

    /// The distance from the centre of mass to the farthest point of any component (m).
    pub fn bounding_radius(&self) -> f64 {
        self.components.iter().map(|c| c.centre.length() + c.radius).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300)
    }

    /// Volume and inertia about the centroid, along and across the axis, of two spheres of
    /// radius `r` whose centres are `d` apart (d < 2r), from the spherical-cap formulas
    /// (a cap of height h of a sphere of radius r: V = πh²(3r − h)/3).
    fn two_sphere_lens_volume(r: f64, d: f64) -> f64 {
        let h = r - d / 2.0;
        2.0 * (4.0 / 3.0 * PI * r.powi(3)) - 2.0 * PI * h * h * (3.0 * r - h) / 3.0
    }

    #[test]
    fn one_sphere_is_exact() {
        let t = ClumpTemplate::new(&[Component::new(DVec3::new(1.0, 2.0, 3.0), 0.5)]).unwrap();
        let v = 4.0 / 3.0 * PI * 0.125;
        assert_eq!(t.integration, Integration::Exact);
        assert!(close(t.volume, v, 1e-15));
        for m in t.principal.to_array() {
            assert!(close(m, 0.4 * v * 0.25, 1e-15));
        }
        assert!(t.components[0].centre.length() < 1e-15);
        assert_eq!(t.centroid, DVec3::new(1.0, 2.0, 3.0));
    }

    #[test]
    fn two_overlapping_spheres_match_the_lens_formula() {
        let (r, d) = (1.0, 1.2);
        let spheres = [
            Component::new(DVec3::new(0.3, -0.2, 0.1), r),
            Component::new(DVec3::new(0.3, -0.2, 0.1) + d * DVec3::new(0.6, 0.0, 0.8), r),
        ];
        let t = ClumpTemplate::new(&spheres).unwrap();
        assert_eq!(t.integration, Integration::Exact);
        assert!(close(t.volume, two_sphere_lens_volume(r, d), 1e-14), "{}", t.volume);
        // The axis of the dimer is the principal axis of the smallest moment; the two
        // others are equal.
        assert!(close(t.principal.y, t.principal.z, 1e-13));
        let axis = t.to_given * DVec3::X;
        assert!(axis.dot(DVec3::new(0.6, 0.0, 0.8)).abs() > 1.0 - 1e-13);
        // The axial moment: (π/2)∫ρ⁴ds of the union, by hand for the lens: each sphere
        // gives (8/15)πr⁵ less its cap beyond the midplane, whose axial moment is
        // (π/2)∫_{d/2}^{r}(r² − z²)² dz from the centre.
        let cap = |a: f64| {
            PI / 2.0
                * ((r.powi(4) * (r - a)) - 2.0 * r * r * (r.powi(3) - a.powi(3)) / 3.0 + (r.powi(5) - a.powi(5)) / 5.0)
        };
        let axial = 2.0 * (8.0 / 15.0 * PI * r.powi(5) - cap(d / 2.0));
        assert!(close(t.principal.x, axial, 1e-13), "{} against {axial}", t.principal.x);
    }

    #[test]
    fn disjoint_spheres_follow_the_parallel_axis_theorem() {
        let spheres = [Component::new(DVec3::new(-1.0, 0.0, 0.0), 0.5), Component::new(DVec3::new(1.0, 0.0, 0.0), 0.5)];
        let t = ClumpTemplate::new(&spheres).unwrap();
        let v = 4.0 / 3.0 * PI * 0.125;
        assert!(close(t.volume, 2.0 * v, 1e-15));
        assert!(close(t.principal.x, 2.0 * 0.4 * v * 0.25, 1e-14));
        assert!(close(t.principal.z, 2.0 * (0.4 * v * 0.25 + v), 1e-14));
    }

    #[test]
    fn a_sphere_inside_another_adds_nothing() {
        let big = Component::new(DVec3::ZERO, 1.0);
        let t = ClumpTemplate::new(&[big, Component::new(DVec3::new(0.2, 0.1, 0.0), 0.5)]).unwrap();
        assert!(close(t.volume, 4.0 / 3.0 * PI, 1e-15));
    }

    #[test]
    fn the_line_quadrature_converges_to_the_exact_rod() {
        // A rod of three overlapping spheres, tilted, integrated exactly and by the lines.
        let axis = DVec3::new(1.0, 2.0, 2.0) / 3.0;
        let rod: Vec<Component> = (0..3).map(|k| Component::new(0.8 * k as f64 * axis, 0.5 + 0.1 * k as f64)).collect();
        let exact = union_geometry(&rod, 0);
        assert_eq!(exact.integration, Integration::Exact);
        let mut last = f64::INFINITY;
        for n in [64, 128, 256, 512] {
            let q = quadrature(&rod, n);
            let err_v = (q.volume - exact.volume).abs() / exact.volume;
            let err_i = (q.inertia - exact.inertia).to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()))
                / exact.inertia.to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = err_v.max(err_i).max((q.centroid - exact.centroid).length() / 0.5);
            assert!(err < last, "no convergence at {n}: {err} after {last}");
            last = err;
        }
        assert!(last < 2e-5, "error {last} at 512 lines");
    }

    #[test]
    fn principal_frame_holds_the_centred_components() {
        // A bent trimer (not collinear): the quadrature; the principal frame must diagonalise
        // the inertia of the components as given.
        let spheres = [
            Component::new(DVec3::new(0.0, 0.0, 0.0), 0.5),
            Component::new(DVec3::new(0.7, 0.0, 0.0), 0.5),
            Component::new(DVec3::new(0.7, 0.6, 0.1), 0.4),
        ];
        let t = ClumpTemplate::new(&spheres).unwrap();
        assert_eq!(t.integration, Integration::Lines(DEFAULT_LINES));
        let centred: Vec<Component> = t.components.clone();
        let g = quadrature(&centred, DEFAULT_LINES);
        // Off-diagonal moments vanish (to the quadrature's error) and the centroid is at 0.
        let scale = t.principal.z;
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            assert!(g.inertia.col(i)[j].abs() < 1e-4 * scale, "I[{i}][{j}] = {}", g.inertia.col(i)[j]);
        }
        assert!(g.centroid.length() < 1e-4);
        for (c, s) in t.components.iter().zip(&spheres) {
            assert!((t.centroid + t.to_given * c.centre - s.centre).length() < 1e-14);
        }
    }

    #[test]
    fn bad_spheres_are_refused() {
        assert!(ClumpTemplate::new(&[]).is_err());
        let e = ClumpTemplate::new(&[Component::new(DVec3::ZERO, 1.0), Component::new(DVec3::X, -1.0)]).unwrap_err();
        assert!(e.contains("sphere 2"), "{e}");
    }
}
