//! Pictures without any system library: shaded spheres and force networks rasterised here,
//! plots drawn with tiny-skia, text with the bundled DejaVu Sans through ab_glyph, PNG encoded
//! by tiny-skia's `png`. (plotters would need font-kit and fontconfig for any text.)

pub mod plot;
pub mod raster;
pub mod text;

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
