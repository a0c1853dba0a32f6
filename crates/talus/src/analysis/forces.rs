//! Contact-force statistics of a packing.
//!
//! In a static granular packing the normal contact forces are broadly distributed: the
//! probability density of f/⟨f⟩ is roughly flat (or slowly varying) below the mean and decays
//! exponentially above it, P ∝ exp(−β f/⟨f⟩) (Radjai, Jean, Moreau & Roux, *Phys. Rev. Lett.*
//! 77 (1996) 274; Mueth, Jaeger & Nagel, *Phys. Rev. E* 57 (1998) 3164, who measured β ≈ 1.5;
//! the q-model of Coppersmith et al., *Phys. Rev. E* 53 (1996) 4673). Contacts above the mean
//! form the *strong network*, the load-bearing chains; those below, the weak network.
//!
//! Under gravity the mean force grows with depth; with `layers` > 1 each force is divided by
//! the mean of its horizontal layer before the statistics are taken, which removes that trend.

use super::fit_line;

/// Settings of the force statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceOptions {
    /// Histogram bin width in f/⟨f⟩.
    pub bin: f64,
    /// Lower end of the exponential fit, in f/⟨f⟩.
    pub tail_from: f64,
    /// The fit spans the bins from `tail_from` up to the last bin before the first with fewer
    /// contacts than this: ln P of a bin of n contacts has a relative error of about 1/√n (18 %
    /// for 30), and the far tail, where a few contacts per bin fall below the exponential, is
    /// left to the plot, not to the fit.
    pub min_count: usize,
}

impl Default for ForceOptions {
    fn default() -> Self {
        ForceOptions { bin: 0.2, tail_from: 1.0, min_count: 30 }
    }
}

/// Statistics of normal-force magnitudes.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct ForceStats {
    /// Contacts counted.
    pub contacts: usize,
    /// Mean normal force ⟨f⟩ (N), before any layer normalisation.
    pub mean: f64,
    /// Fraction of contacts carrying more than the (local) mean: the strong network.
    pub fraction_above_mean: f64,
    /// Share of the total force carried by the strong network.
    pub strong_force_share: f64,
    /// Probability density of x = f/⟨f⟩: (bin centre, density, count).
    pub pdf: Vec<(f64, f64, usize)>,
    /// β of P ∝ exp(−β x) over x ≥ `tail_from`, with its standard error.
    pub beta: f64,
    /// Standard error of β.
    pub beta_stderr: f64,
    /// Prefactor A of the fitted P = A exp(−β x).
    pub tail_prefactor: f64,
    /// x range of the fit.
    pub fit_range: (f64, f64),
    /// Mean density below the mean divided by the density at x = 1 (≈ 1 for a flat head).
    pub head_ratio: f64,
}

/// Statistics of the normal forces `f` (N, ≥ 0). `x` = f/⟨f⟩ is taken as given when
/// `normalised` is provided (forces already divided by a local mean); otherwise by the global
/// mean. Returns `None` for fewer than 20 contacts.
pub fn force_statistics(f: &[f64], normalised: Option<&[f64]>, opts: &ForceOptions) -> Option<ForceStats> {
    let f: Vec<f64> = f.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect();
    if f.len() < 20 || opts.bin.is_nan() || opts.bin <= 0.0 {
        return None;
    }
    let mean = f.iter().sum::<f64>() / f.len() as f64;
    let x: Vec<f64> = match normalised {
        Some(x) => x.iter().copied().filter(|v| v.is_finite() && *v > 0.0).collect(),
        None => f.iter().map(|v| v / mean).collect(),
    };
    let n = x.len();
    let above = x.iter().filter(|&&v| v > 1.0).count();
    let strong: f64 = x.iter().filter(|&&v| v > 1.0).sum();
    let total: f64 = x.iter().sum();
    let x_max = x.iter().copied().fold(0.0, f64::max);
    let bins = (x_max / opts.bin).floor() as usize + 1;
    let mut counts = vec![0usize; bins];
    for &v in &x {
        counts[((v / opts.bin) as usize).min(bins - 1)] += 1;
    }
    let pdf: Vec<(f64, f64, usize)> = counts
        .iter()
        .enumerate()
        .map(|(k, &c)| ((k as f64 + 0.5) * opts.bin, c as f64 / (n as f64 * opts.bin), c))
        .collect();
    // ln P against x with Poisson weights: var(ln P) ≈ 1/count.
    let (mut xs, mut ys, mut ws) = (Vec::new(), Vec::new(), Vec::new());
    for &(xc, p, c) in pdf.iter().filter(|q| q.0 >= opts.tail_from) {
        if c < opts.min_count {
            break;
        }
        xs.push(xc);
        ys.push(p.ln());
        ws.push(c as f64);
    }
    let fit = fit_line(&xs, &ys, Some(&ws), true);
    let (beta, beta_stderr, pref, range) = match fit {
        Some(l) => (-l.slope, l.slope_stderr, l.intercept.exp(), (xs[0], xs[xs.len() - 1])),
        None => (f64::NAN, f64::NAN, f64::NAN, (f64::NAN, f64::NAN)),
    };
    let head: Vec<f64> = pdf.iter().filter(|p| p.0 < 1.0).map(|p| p.1).collect();
    let at_one =
        pdf.iter().find(|p| p.0 - 0.5 * opts.bin <= 1.0 && 1.0 < p.0 + 0.5 * opts.bin).map_or(f64::NAN, |p| p.1);
    let head_ratio = head.iter().sum::<f64>() / head.len().max(1) as f64 / at_one;
    Some(ForceStats {
        contacts: n,
        mean,
        fraction_above_mean: above as f64 / n as f64,
        strong_force_share: strong / total,
        pdf,
        beta,
        beta_stderr,
        tail_prefactor: pref,
        fit_range: range,
        head_ratio,
    })
}

/// Each force divided by the mean force of its horizontal layer (`layers` equal slabs between
/// the lowest and highest `z`): removes the hydrostatic growth of force with depth.
pub fn normalise_by_layer(f: &[f64], z: &[f64], layers: usize) -> Vec<f64> {
    let (lo, hi) = z.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &v| (a.0.min(v), a.1.max(v)));
    let layers = layers.max(1);
    let width = ((hi - lo) / layers as f64).max(f64::MIN_POSITIVE);
    let layer = |v: f64| (((v - lo) / width) as usize).min(layers - 1);
    let (mut sum, mut cnt) = (vec![0.0; layers], vec![0usize; layers]);
    for (&fi, &zi) in f.iter().zip(z) {
        sum[layer(zi)] += fi;
        cnt[layer(zi)] += 1;
    }
    f.iter().zip(z).map(|(&fi, &zi)| fi / (sum[layer(zi)] / cnt[layer(zi)] as f64)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_beta_of_an_exponential_sample() {
        // Forces at the quantiles of P(x) = exp(−x) (mean 1): β = 1 within the binning error,
        // and e^−1 = 36.8 % of them above the mean.
        let n = 200_000;
        let f: Vec<f64> = (0..n).map(|k| -(1.0 - (k as f64 + 0.5) / n as f64).ln()).collect();
        let s = force_statistics(&f, None, &ForceOptions::default()).unwrap();
        assert!((s.beta - 1.0).abs() < 0.03, "{}", s.beta);
        assert!((s.fraction_above_mean - (-1.0f64).exp()).abs() < 0.01);
        assert!(s.beta_stderr > 0.0 && s.beta_stderr < 0.05);
    }

    #[test]
    fn uniform_forces_have_a_flat_head() {
        let f: Vec<f64> = (0..10_000).map(|k| 2.0 * (k as f64 + 0.5) / 10_000.0).collect();
        let s = force_statistics(&f, None, &ForceOptions::default()).unwrap();
        assert!((s.head_ratio - 1.0).abs() < 0.05, "{}", s.head_ratio);
        assert!((s.fraction_above_mean - 0.5).abs() < 0.01);
    }

    #[test]
    fn layer_normalisation_removes_a_depth_trend() {
        // f = depth × (1 or 3), alternating: after normalisation every layer has mean 1.
        let z: Vec<f64> = (0..1000).map(|k| (k / 10) as f64).collect();
        let f: Vec<f64> = z.iter().enumerate().map(|(k, z)| (100.0 - z) * if k % 2 == 0 { 1.0 } else { 3.0 }).collect();
        let x = normalise_by_layer(&f, &z, 100);
        for w in x.chunks(10) {
            assert!((w.iter().sum::<f64>() / 10.0 - 1.0).abs() < 1e-12);
        }
    }
}
