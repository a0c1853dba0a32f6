//! Angle of repose of a conical heap.
//!
//! Method (the one of Zhou, Xu, Yu & Zulli, *Powder Technol.* 125 (2002) 45, who take the
//! angle from the free surface of a simulated heap, fitted on its straight flanks):
//! 1. Grains are taken in cylindrical coordinates (r, θ, h) about the heap's vertical axis
//!    (z up), h measured from the base plane to the grain's top, h = z + R − z_base.
//! 2. The azimuth is cut into `sectors` wedges and r into bins one mean diameter wide; the free
//!    surface in each (wedge, bin) is the highest grain top there.
//! 3. In each wedge the flank is the part of the profile between `flank.0` and `flank.1` of the
//!    heap height H (the apex, rounded by the pour, and the toe, where grains run out, are
//!    left out); a least-squares line h = a + b r through it gives that wedge's angle
//!    atan(−b).
//! 4. The angle is the mean over wedges; its uncertainty is the standard error of that mean
//!    (the wedge-to-wedge scatter over √n), combined in quadrature with the mean fit error of
//!    the slopes. Both are reported.

use glam::DVec3;

use super::{fit_line, mean_std};

/// Settings of the heap analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct HeapOptions {
    /// (x, y) of the heap axis; `None`: the centroid of the grains.
    pub center: Option<[f64; 2]>,
    /// Height of the base (m); `None`: the lowest grain bottom.
    pub base: Option<f64>,
    /// Azimuthal wedges fitted separately (≥ 1).
    pub sectors: usize,
    /// Fractions of the heap height bounding the fitted flank.
    pub flank: (f64, f64),
    /// Radial bin width (m); `None`: the mean grain diameter.
    pub bin: Option<f64>,
}

impl Default for HeapOptions {
    fn default() -> Self {
        HeapOptions { center: None, base: None, sectors: 8, flank: (0.2, 0.8), bin: None }
    }
}

/// The fitted heap.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct HeapFit {
    /// Angle of repose (degrees), mean over wedges.
    pub angle_deg: f64,
    /// Uncertainty (degrees): wedge scatter / √n and fit error, in quadrature.
    pub uncertainty_deg: f64,
    /// Standard deviation of the wedge angles (degrees).
    pub sector_spread_deg: f64,
    /// Angle of each wedge that had a flank to fit (degrees).
    pub sector_angles_deg: Vec<f64>,
    /// Heap height H above the base (m): the highest surface point.
    pub height: f64,
    /// The axis used (x, y) and the base height (m).
    pub center: [f64; 2],
    /// Base height (m).
    pub base: f64,
    /// Azimuthally averaged free-surface profile (r, h) (m), one point per radial bin.
    pub profile: Vec<(f64, f64)>,
    /// The flank line of the averaged profile, h = a + b r: (a, b), and its r range (m).
    pub line: (f64, f64),
    /// r range of the fitted flank of the averaged profile (m).
    pub flank_r: (f64, f64),
}

/// Fits the angle of repose of the heap formed by the grains at `positions` with `radii`.
/// Returns `None` when there are too few grains or no wedge has a flank of at least three bins.
pub fn heap_angle(positions: &[DVec3], radii: &[f64], opts: &HeapOptions) -> Option<HeapFit> {
    let n = positions.len().min(radii.len());
    if n < 10 || opts.sectors == 0 {
        return None;
    }
    let center = opts.center.unwrap_or_else(|| {
        let c = positions[..n].iter().fold(DVec3::ZERO, |a, &x| a + x) / n as f64;
        [c.x, c.y]
    });
    let base = opts.base.unwrap_or_else(|| (0..n).map(|i| positions[i].z - radii[i]).fold(f64::INFINITY, f64::min));
    let bin = opts.bin.unwrap_or(2.0 * radii[..n].iter().sum::<f64>() / n as f64);
    if bin.is_nan() || bin <= 0.0 {
        return None;
    }
    let r_max = (0..n)
        .map(|i| ((positions[i].x - center[0]).powi(2) + (positions[i].y - center[1]).powi(2)).sqrt())
        .fold(0.0, f64::max);
    let bins = (r_max / bin).floor() as usize + 1;
    let ns = opts.sectors;
    // Highest grain top per (wedge, bin); NaN where empty.
    let mut top = vec![f64::NAN; ns * bins];
    let mut top_all = vec![f64::NAN; bins];
    for i in 0..n {
        let (dx, dy) = (positions[i].x - center[0], positions[i].y - center[1]);
        let r = (dx * dx + dy * dy).sqrt();
        let theta = dy.atan2(dx) + std::f64::consts::PI; // 0..2π
        let s = ((theta / std::f64::consts::TAU * ns as f64) as usize).min(ns - 1);
        let b = ((r / bin) as usize).min(bins - 1);
        let h = positions[i].z + radii[i] - base;
        let cell = &mut top[s * bins + b];
        if cell.is_nan() || h > *cell {
            *cell = h;
        }
        if top_all[b].is_nan() || h > top_all[b] {
            top_all[b] = h;
        }
    }
    let height = top_all.iter().copied().filter(|h| h.is_finite()).fold(0.0, f64::max);
    if height <= 0.0 {
        return None;
    }
    let (lo, hi) = (opts.flank.0 * height, opts.flank.1 * height);
    // A flank: the bins of a profile whose surface lies in [lo, hi], taken from the axis
    // outwards up to the first bin that drops below lo (the toe).
    let flank = |prof: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let peak = prof.iter().enumerate().filter(|(_, h)| h.is_finite()).fold((0, f64::MIN), |a, (k, &h)| {
            if h > a.1 {
                (k, h)
            } else {
                a
            }
        });
        for (k, &h) in prof.iter().enumerate().skip(peak.0) {
            if !h.is_finite() {
                continue;
            }
            if h < lo {
                break;
            }
            if h <= hi {
                xs.push((k as f64 + 0.5) * bin);
                ys.push(h);
            }
        }
        (xs, ys)
    };
    let mut angles = Vec::new();
    let mut fit_err2 = Vec::new();
    for s in 0..ns {
        let (xs, ys) = flank(&top[s * bins..(s + 1) * bins]);
        if let Some(f) = fit_line(&xs, &ys, None, false) {
            if f.slope < 0.0 {
                let a = (-f.slope).atan().to_degrees();
                // d(atan b)/db = 1/(1+b²), in degrees.
                let e = (f.slope_stderr / (1.0 + f.slope * f.slope)).to_degrees();
                angles.push(a);
                fit_err2.push(e * e);
            }
        }
    }
    if angles.is_empty() {
        return None;
    }
    let (mean, spread) = mean_std(&angles);
    let fit_err = (fit_err2.iter().sum::<f64>() / fit_err2.len() as f64).sqrt();
    let uncertainty = ((spread * spread) / angles.len() as f64 + fit_err * fit_err).sqrt();
    // The averaged profile: mean over wedges of the wedge surfaces, where present.
    let profile: Vec<(f64, f64)> = (0..bins)
        .filter_map(|b| {
            let hs: Vec<f64> = (0..ns).map(|s| top[s * bins + b]).filter(|h| h.is_finite()).collect();
            (!hs.is_empty()).then(|| ((b as f64 + 0.5) * bin, hs.iter().sum::<f64>() / hs.len() as f64))
        })
        .collect();
    let mut avg = vec![f64::NAN; bins];
    for &(r, h) in &profile {
        avg[((r / bin) as usize).min(bins - 1)] = h;
    }
    let (xs, ys) = flank(&avg);
    let (line, flank_r) = match fit_line(&xs, &ys, None, false) {
        Some(f) => ((f.intercept, f.slope), (xs[0], xs[xs.len() - 1])),
        None => ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN)),
    };
    Some(HeapFit {
        angle_deg: mean,
        uncertainty_deg: uncertainty,
        sector_spread_deg: spread,
        sector_angles_deg: angles,
        height,
        center,
        base,
        profile,
        line,
        flank_r,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Grains packed on a lattice filling a cone of known slope: the fit recovers the slope.
    fn cone(angle_deg: f64, r_grain: f64) -> (Vec<DVec3>, Vec<f64>) {
        let (mut x, mut r) = (Vec::new(), Vec::new());
        let slope = angle_deg.to_radians().tan();
        let radius = 0.05;
        let height = radius * slope;
        let a = 2.0 * r_grain;
        let m = (radius / a) as i64 + 1;
        for i in -m..=m {
            for j in -m..=m {
                for k in 0..((height / a) as i64 + 1) {
                    let p = DVec3::new(i as f64 * a, j as f64 * a, r_grain + k as f64 * a);
                    let rho = (p.x * p.x + p.y * p.y).sqrt();
                    if p.z + r_grain <= height - slope * rho + 1e-12 && p.z >= r_grain - 1e-12 {
                        x.push(p);
                        r.push(r_grain);
                    }
                }
            }
        }
        (x, r)
    }

    #[test]
    fn recovers_the_slope_of_a_lattice_cone() {
        for angle in [20.0, 30.0, 40.0] {
            let (x, r) = cone(angle, 1e-3);
            let opts = HeapOptions { center: Some([0.0, 0.0]), base: Some(0.0), ..Default::default() };
            let fit = heap_angle(&x, &r, &opts).unwrap();
            // The lattice staircases the surface by one grain: about ±1.5°.
            assert!((fit.angle_deg - angle).abs() < 1.5, "{angle}: {fit:?}");
            assert!(fit.uncertainty_deg < 2.0 && fit.uncertainty_deg > 0.0);
            assert_eq!(fit.sector_angles_deg.len(), 8);
        }
    }

    #[test]
    fn a_flat_layer_has_no_heap() {
        let (x, r): (Vec<DVec3>, Vec<f64>) =
            (0..400).map(|k| (DVec3::new((k % 20) as f64 * 2e-3, (k / 20) as f64 * 2e-3, 1e-3), 1e-3)).unzip();
        let fit = heap_angle(&x, &r, &HeapOptions::default());
        // One layer: every wedge profile is flat, no negative slope beyond noise.
        assert!(fit.as_ref().is_none_or(|f| f.angle_deg < 3.0), "{fit:?}");
    }
}
