//! Size segregation: the height of a tracked intruder, and a segregation index for binary
//! mixtures.
//!
//! The Brazil-nut effect — a large intruder rising to the top of a vertically shaken bed of
//! small grains — was first reproduced in simulation by Rosato, Strandburg, Prinz & Swendsen,
//! *Phys. Rev. Lett.* 58 (1987) 1038; in experiments the intruder rises when the dimensionless
//! acceleration Γ = Aω²/g exceeds about 1 (Knight, Jaeger & Nagel, *Phys. Rev. Lett.* 70 (1993)
//! 3728; Möbius et al., *Nature* 414 (2001) 270).

use glam::DVec3;

use super::{fit_line, quantile};

/// Height of the bed's free surface: the `q`-quantile (0.95 by default in the callers) of the
/// grain tops z + R, which ignores the few grains thrown above the surface.
pub fn bed_surface(positions: &[DVec3], radii: &[f64], q: f64) -> f64 {
    let tops: Vec<f64> = positions.iter().zip(radii).map(|(x, r)| x.z + r).collect();
    quantile(&tops, q)
}

/// Segregation index of a binary mixture split into `large` and the rest:
/// S = (⟨z⟩_large − ⟨z⟩_small) / (½ (⟨z⟩_large + ⟨z⟩_small) − z_floor) — the difference of the
/// two species' mean heights, relative to the mean height of the bed above the floor. S = 0 when
/// mixed, S > 0 when the large grains are on top, S < 0 for the reverse Brazil nut. It follows
/// the comparison of the species' centres of mass used by Hong, Quinn & Luding, *Phys. Rev.
/// Lett.* 86 (2001) 3423; the normalisation by the mean height is ours. `None` when either species is empty.
pub fn segregation_index(z: &[f64], large: &[bool], z_floor: f64) -> Option<f64> {
    let (mut sl, mut nl, mut ss, mut ns) = (0.0, 0usize, 0.0, 0usize);
    for (&zi, &l) in z.iter().zip(large) {
        if l {
            sl += zi;
            nl += 1;
        } else {
            ss += zi;
            ns += 1;
        }
    }
    if nl == 0 || ns == 0 {
        return None;
    }
    let (zl, zs) = (sl / nl as f64, ss / ns as f64);
    let mid = 0.5 * (zl + zs) - z_floor;
    (mid > 0.0).then(|| (zl - zs) / mid)
}

/// The trajectory of an intruder: height of its centre, of the bed surface, and their
/// difference (the depth below the surface, negative when buried) at each sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IntruderTrack {
    /// Sample times (s).
    pub time: Vec<f64>,
    /// Height of the intruder's centre (m).
    pub height: Vec<f64>,
    /// Height of the bed surface without the intruder (m).
    pub surface: Vec<f64>,
}

/// Summary of an intruder's rise.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Rise {
    /// Height gained from the first to the mean of the last tenth of samples (m).
    pub gain: f64,
    /// Mean rise speed: least-squares slope of height against time over the samples before
    /// the intruder reaches the surface (m/s).
    pub speed: f64,
    /// First time the intruder's top reached the bed surface (s), if it did.
    pub surfaced_at: Option<f64>,
    /// With samples taken once a period of the shaking (stroboscopically: at the same phase
    /// of every cycle), the rise per period (m): least-squares slope of height against the
    /// period count, over the samples before the intruder reaches the surface.
    pub per_period: Option<f64>,
    /// Its standard error, from the residuals (m).
    pub per_period_stderr: Option<f64>,
    /// Periods the fit spans.
    pub periods: Option<f64>,
    /// The fitted height at the first sample (m).
    pub fit_start: Option<f64>,
}

impl IntruderTrack {
    /// Adds a sample: the intruder at `x` with radius `r`, and the bed surface.
    pub fn push(&mut self, t: f64, x: DVec3, surface: f64) {
        self.time.push(t);
        self.height.push(x.z);
        self.surface.push(surface);
    }

    /// How far and how fast it rose; `None` with fewer than three samples. With the shaking's
    /// `period` (s), also the rise per period: the samples should then be stroboscopic (one a
    /// period, at the same phase), as a sample at a random phase adds the bed's own motion in
    /// the cycle to the intruder's.
    pub fn rise(&self, radius: f64, period: Option<f64>) -> Option<Rise> {
        let n = self.time.len();
        if n < 3 {
            return None;
        }
        let tail = (n / 10).max(1);
        let late = self.height[n - tail..].iter().sum::<f64>() / tail as f64;
        let surfaced = (0..n).find(|&k| self.height[k] + radius >= self.surface[k]);
        let upto = surfaced.map_or(n, |k| (k + 1).max(3).min(n));
        let (t, z) = (&self.time[..upto], &self.height[..upto]);
        let speed = fit_line(t, z, None, false).map_or(0.0, |f| f.slope);
        let cycles = period
            .filter(|p| p.is_finite() && *p > 0.0)
            .map(|p| t.iter().map(|ti| (ti - t[0]) / p).collect::<Vec<_>>());
        let fit = cycles.as_ref().and_then(|c| fit_line(c, z, None, false));
        Some(Rise {
            gain: late - self.height[0],
            speed,
            surfaced_at: surfaced.map(|k| self.time[k]),
            per_period: fit.map(|f| f.slope),
            per_period_stderr: fit.map(|f| f.slope_stderr),
            periods: cycles.and_then(|c| c.last().copied()),
            fit_start: fit.map(|f| f.intercept),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_signs() {
        let z = [1.0, 1.0, 3.0, 3.0];
        assert!((segregation_index(&z, &[false, false, true, true], 0.0).unwrap() - 1.0).abs() < 1e-15);
        assert!((segregation_index(&z, &[true, true, false, false], 0.0).unwrap() + 1.0).abs() < 1e-15);
        assert_eq!(segregation_index(&z, &[true, false, true, false], 0.0), Some(0.0));
        assert_eq!(segregation_index(&z, &[false; 4], 0.0), None);
    }

    #[test]
    fn rise_of_a_steady_climb() {
        let mut t = IntruderTrack::default();
        for k in 0..=20 {
            let tk = k as f64 * 0.1;
            t.push(tk, DVec3::new(0.0, 0.0, 0.01 + 0.005 * tk), 0.03);
        }
        let r = t.rise(0.002, None).unwrap();
        assert!((r.speed - 0.005).abs() < 1e-12);
        assert_eq!(r.surfaced_at, None);
        assert!(r.gain > 0.009 && r.gain < 0.0101);
        assert_eq!(r.per_period, None);
    }

    /// Sampled once a period (0.1 s), a climb of 0.5 mm a period with a scatter of ±0.1 mm:
    /// 0.5 mm a period, its error about 0.1 mm over √(Σ(k − k̄)²), and the periods counted.
    #[test]
    fn rise_per_period_of_a_noisy_stroboscopic_climb() {
        let mut t = IntruderTrack::default();
        for k in 0..=40 {
            let noise = if k % 2 == 0 { 1e-4 } else { -1e-4 };
            t.push(0.3 + 0.1 * k as f64, DVec3::new(0.0, 0.0, 0.01 + 5e-4 * k as f64 + noise), 0.05);
        }
        let r = t.rise(0.002, Some(0.1)).unwrap();
        assert!((r.per_period.unwrap() - 5e-4).abs() < 1e-5, "{r:?}");
        let e = r.per_period_stderr.unwrap();
        assert!(e > 1e-6 && e < 2e-5, "{e}");
        assert!((r.periods.unwrap() - 40.0).abs() < 1e-9);
    }
}
