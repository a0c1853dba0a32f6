//! Pictures without any system library: shaded spheres and force networks rasterised here,
//! plots drawn with tiny-skia, text with the bundled DejaVu Sans through ab_glyph, PNG encoded
//! by tiny-skia's `png`. (plotters would need font-kit and fontconfig for any text.)

pub mod plot;
pub mod raster;
pub mod text;

/// How field values map onto a colour map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scale {
    /// From the smallest value to the largest.
    Linear,
    /// From the 2nd to the 98th percentile, values beyond at the ends: a few extreme grains
    /// (one fast grain in a still bed) do not wash out the rest.
    Clipped,
    /// Logarithmic, from the smallest positive value to the largest.
    Log,
}

impl Scale {
    /// Parses `"linear"`, `"clipped"`, `"log"`.
    pub fn parse(s: &str) -> Option<Scale> {
        match s {
            "linear" => Some(Scale::Linear),
            "clipped" => Some(Scale::Clipped),
            "log" => Some(Scale::Log),
            _ => None,
        }
    }

    /// The values at the ends of the colour map, for `values`; `None` when nothing can be
    /// coloured (no values, or none positive on a log scale).
    pub fn range(self, values: &[f64]) -> Option<(f64, f64)> {
        let mut v: Vec<f64> =
            values.iter().copied().filter(|x| x.is_finite() && (self != Scale::Log || *x > 0.0)).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some(match self {
            Scale::Linear | Scale::Log => (v[0], v[v.len() - 1]),
            Scale::Clipped => (at(0.02), at(0.98)),
        })
    }

    /// Where `x` lies between `lo` and `hi`, from 0 to 1 (clamped).
    pub fn position(self, x: f64, (lo, hi): (f64, f64)) -> f64 {
        let t = match self {
            Scale::Log => (x.max(lo).ln() - lo.ln()) / (hi.ln() - lo.ln()),
            _ => (x - lo) / (hi - lo),
        };
        if t.is_finite() {
            t.clamp(0.0, 1.0)
        } else {
            0.5
        }
    }

    /// What the colour bar's label adds (on a line of its own).
    pub fn note(self) -> &'static str {
        match self {
            Scale::Linear => "",
            Scale::Clipped => "\n2nd to 98th percentile",
            Scale::Log => "\nlog scale",
        }
    }
}

/// A colour map: `t` in [0, 1] to RGB, linear between stops.
pub fn colormap(stops: &[[u8; 3]], t: f64) -> [u8; 3] {
    let t = if t.is_finite() { t.clamp(0.0, 1.0) } else { 0.0 };
    let x = t * (stops.len() - 1) as f64;
    let k = (x.floor() as usize).min(stops.len() - 2);
    let f = x - k as f64;
    let (a, b) = (stops[k], stops[k + 1]);
    [0, 1, 2].map(|c| (a[c] as f64 + (b[c] as f64 - a[c] as f64) * f).round() as u8)
}

/// Matplotlib's viridis at nine evenly spaced points (van der Walt & Smith, 2015).
pub const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

/// Blue through orange to dark red, for forces on a light background.
pub const FORCE: [[u8; 3]; 4] = [[70, 110, 200], [240, 170, 40], [215, 60, 30], [110, 0, 10]];

/// Distinct colours for series and materials (Tableau 10).
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_spread_the_bulk_of_the_values() {
        // 98 slow grains and two fast ones: clipped, the slow ones span the map.
        let mut v: Vec<f64> = (0..98).map(|k| 1e-4 * (1.0 + k as f64 / 97.0)).collect();
        v.extend([0.8, 0.83]);
        let (lo, hi) = Scale::Clipped.range(&v).unwrap();
        assert!(lo >= 1e-4 && hi <= 2e-4 + 1e-12, "{lo} {hi}");
        assert_eq!(Scale::Clipped.position(0.83, (lo, hi)), 1.0);
        assert_eq!(Scale::Linear.range(&v), Some((1e-4, 0.83)));
        let (a, b) = Scale::Log.range(&[0.0, 1e-3, 1e-1]).unwrap();
        assert_eq!((a, b), (1e-3, 1e-1));
        assert!((Scale::Log.position(1e-2, (a, b)) - 0.5).abs() < 1e-12);
        assert_eq!(Scale::Log.range(&[0.0, -1.0]), None);
    }
}
