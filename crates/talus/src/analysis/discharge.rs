//! Discharge of a silo or hopper: the mass flow rate through an outlet, its steady part, and
//! Beverloo's law over a set of orifice sizes.
//!
//! Beverloo, Leniger & van de Velde, *Chem. Eng. Sci.* 15 (1961) 260: the mass flow rate
//! through a circular orifice of diameter D is W = C ρ_b √g (D − k d)^(5/2), with ρ_b the bulk
//! density, d the grain diameter, C ≈ 0.58 and k ≈ 1.4–1.6, independent of the fill height
//! while it exceeds about two orifice diameters (Nedderman, *Statics and Kinematics of
//! Granular Materials*, 1992, §10.3).

use super::{fit_line, mean_std};

/// The steady part of a discharge.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SteadyRate {
    /// Mass flow rate over the steady part (kg/s): the least-squares slope of m(t).
    pub rate: f64,
    /// Standard error of that slope (kg/s).
    pub rate_stderr: f64,
    /// Start and end of the steady part (s).
    pub window: (f64, f64),
    /// Discharged mass at the start and end of the steady part (kg).
    pub mass_window: (f64, f64),
    /// Local rates (window centre time, kg/s) over the whole discharge.
    pub local: Vec<(f64, f64)>,
    /// Largest relative deviation of a local rate inside the steady part from `rate`.
    pub max_deviation: f64,
    /// Relative standard deviation of the local rates in the steady part.
    pub relative_std: f64,
}

/// Local rates: slope of m(t) over consecutive windows of `w` samples.
fn local_rates(t: &[f64], m: &[f64], w: usize) -> Vec<(f64, f64)> {
    let w = w.max(3);
    (0..t.len().saturating_sub(w - 1))
        .step_by((w / 2).max(1))
        .filter_map(|k| {
            fit_line(&t[k..k + w], &m[k..k + w], None, false).map(|f| (0.5 * (t[k] + t[k + w - 1]), f.slope))
        })
        .collect()
}

/// Finds the steady part of a discharge given the cumulative discharged mass `m` (kg) at times
/// `t` (s). The reference rate is the median of the local rates between 20 % and 80 % of the
/// final mass; the steady part is the longest run of consecutive local rates within
/// `tolerance` (relative) of it (a lone window outside the band between two inside it does not
/// break the run), and the rate is refitted over that run. `None` when fewer than
/// ten samples show flow.
pub fn steady_rate(t: &[f64], m: &[f64], tolerance: f64) -> Option<SteadyRate> {
    let n = t.len().min(m.len());
    let total = m[..n].iter().copied().fold(0.0, f64::max);
    if total <= 0.0 {
        return None;
    }
    // From the sample before the first outflow to the first sample at the final mass.
    let first = m[..n].iter().position(|&v| v > 0.0)?.saturating_sub(1);
    let last = m[..n].iter().position(|&v| v >= total)?;
    if last < first + 10 {
        return None;
    }
    let (t, m) = (&t[first..=last], &m[first..=last]);
    // Windows of a tenth of the discharge: short windows see the grain-by-grain noise
    // (√N of the N grains passing).
    let w = (t.len() / 10).max(5);
    let local = local_rates(t, m, w);
    // Local rate k covers samples [k·w/2, k·w/2 + w).
    let stride = (w / 2).max(1);
    let mass_at = |k: usize| m[(k * stride + w / 2).min(m.len() - 1)];
    let mid: Vec<f64> =
        (0..local.len()).filter(|&k| (0.2 * total..=0.8 * total).contains(&mass_at(k))).map(|k| local[k].1).collect();
    if mid.is_empty() {
        return None;
    }
    let reference = super::quantile(&mid, 0.5);
    let within: Vec<bool> = local.iter().map(|&(_, r)| (r - reference).abs() <= tolerance * reference.abs()).collect();
    // A single window outside the band between two inside it is intermittency, not the end of
    // the steady part.
    let ok: Vec<bool> = (0..within.len())
        .map(|k| within[k] || (k > 0 && k + 1 < within.len() && within[k - 1] && within[k + 1]))
        .collect();
    let (mut best, mut run_start) = ((0, 0), 0);
    for k in 0..=ok.len() {
        if k == ok.len() || !ok[k] {
            if k - run_start > best.1 - best.0 {
                best = (run_start, k);
            }
            run_start = k + 1;
        }
    }
    if best.1 <= best.0 {
        return None;
    }
    let s0 = best.0 * stride;
    let s1 = ((best.1 - 1) * stride + w).min(t.len());
    let fit = fit_line(&t[s0..s1], &m[s0..s1], None, false)?;
    let in_steady: Vec<f64> = local[best.0..best.1].iter().map(|l| l.1).collect();
    let (mean, std) = mean_std(&in_steady);
    let max_dev = in_steady.iter().map(|r| (r / fit.slope - 1.0).abs()).fold(0.0, f64::max);
    Some(SteadyRate {
        rate: fit.slope,
        rate_stderr: fit.slope_stderr,
        window: (t[s0], t[s1 - 1]),
        mass_window: (m[s0], m[s1 - 1]),
        local,
        max_deviation: max_dev,
        relative_std: std / mean,
    })
}

/// Beverloo's constants fitted to rates `w` (kg/s) through orifices `d_orifice` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct BeverlooFit {
    /// C of W = C ρ_b √g (D − k d)^(5/2).
    pub c: f64,
    /// k of the same.
    pub k: f64,
    /// Standard error of C (propagated from the linear fit).
    pub c_stderr: f64,
    /// Standard error of k.
    pub k_stderr: f64,
}

/// Fits C and k of Beverloo's law to (D, W) pairs for grains of diameter `d` (m), bulk density
/// `rho_b` (kg/m³) and gravity `g` (m/s²). Linearised as W^(2/5) = a D + b with
/// a = (C ρ_b √g)^(2/5) and b = −a k d (the usual route, e.g. Nedderman 1992 §10.3), so that
/// C = a^(5/2)/(ρ_b √g) and k = −b/(a d). `None` with fewer than three orifices.
pub fn beverloo_fit(d_orifice: &[f64], w: &[f64], d: f64, rho_b: f64, g: f64) -> Option<BeverlooFit> {
    let y: Vec<f64> = w.iter().map(|w| w.max(0.0).powf(0.4)).collect();
    let f = fit_line(d_orifice, &y, None, false)?;
    let (a, b) = (f.slope, f.intercept);
    if a.is_nan() || a <= 0.0 {
        return None;
    }
    let c = a.powf(2.5) / (rho_b * g.sqrt());
    let k = -b / (a * d);
    // First-order propagation; a and b are correlated, ignored here (upper bound-ish).
    let c_stderr = 2.5 * c / a * f.slope_stderr;
    let k_stderr = ((f.intercept_stderr / (a * d)).powi(2) + (b / (a * a * d) * f.slope_stderr).powi(2)).sqrt();
    Some(BeverlooFit { c, k, c_stderr, k_stderr })
}

/// Beverloo's rate for orifice `d_orifice` (m), from fitted or given constants.
pub fn beverloo_rate(c: f64, k: f64, d_orifice: f64, d: f64, rho_b: f64, g: f64) -> f64 {
    c * rho_b * g.sqrt() * (d_orifice - k * d).max(0.0).powf(2.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_part_of_a_ramp_with_a_tail() {
        // 1 kg/s from t = 0.1 to 1.1 s, then slowing down exponentially to a stop.
        let t: Vec<f64> = (0..=300).map(|k| k as f64 * 0.005).collect();
        let m: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < 0.1 {
                    0.0
                } else if t < 1.1 {
                    t - 0.1
                } else {
                    1.0 + 0.05 * (1.0 - (-(t - 1.1) / 0.05).exp())
                }
            })
            .map(|m: f64| (m * 1e6).round() / 1e6)
            .collect();
        let s = steady_rate(&t, &m, 0.1).unwrap();
        // Windows are a tenth of the flow long: the last one accepted reaches a little into the
        // tail, which costs a few parts in a thousand.
        assert!((s.rate - 1.0).abs() < 5e-3, "{s:?}");
        assert!(s.window.0 < 0.2 && s.window.1 > 1.0 && s.window.1 < 1.2, "{:?}", s.window);
        assert!(s.max_deviation < 0.1);
    }

    #[test]
    fn beverloo_constants_recovered() {
        let (d, rho, g) = (2e-3, 1500.0, 9.81);
        let ds = [8e-3, 10e-3, 12e-3, 16e-3];
        let w: Vec<f64> = ds.iter().map(|&dd| beverloo_rate(0.58, 1.5, dd, d, rho, g)).collect();
        let f = beverloo_fit(&ds, &w, d, rho, g).unwrap();
        assert!((f.c - 0.58).abs() < 1e-9 && (f.k - 1.5).abs() < 1e-9, "{f:?}");
    }
}
