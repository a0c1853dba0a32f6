//! Line and scatter plots as PNG: axes with "nice" ticks (Heckbert, "Nice numbers for graph
//! labels", *Graphics Gems* I, 1990), optional logarithmic y axis, legend and notes.

use std::path::Path;

use tiny_skia::{Paint, PathBuilder, Pixmap, Stroke, StrokeDash, Transform};

use super::text::{self, Align};
use super::PALETTE;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Style {
    /// Joined by a solid line.
    Line,
    /// Joined by a dashed line (fits, references).
    Dashed,
    /// Circles only.
    Points,
    /// Circles joined by a line.
    LinePoints,
}

/// One data series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text (empty: not in the legend).
    pub label: String,
    /// (x, y) points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// Colour; `None`: the next palette colour.
    pub color: Option<[u8; 3]>,
}

impl Series {
    /// A series with the next palette colour.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Self {
        Series { label: label.into(), points, style, color: None }
    }
}

/// A plot.
#[derive(Debug, Clone)]
pub struct Plot {
    /// Title above the frame.
    pub title: String,
    /// x-axis label.
    pub xlabel: String,
    /// y-axis label.
    pub ylabel: String,
    /// Logarithmic y axis.
    pub log_y: bool,
    /// The series, drawn in order.
    pub series: Vec<Series>,
    /// Lines of text printed in the upper left of the frame (lower left with `notes_low`).
    pub notes: Vec<String>,
    /// Put the notes in the lower left corner.
    pub notes_low: bool,
    /// Fixed x range; `None`: from the data.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; `None`: from the data.
    pub y_range: Option<(f64, f64)>,
    /// Image size (px).
    pub size: (u32, u32),
}

impl Plot {
    /// An empty plot with labels.
    pub fn new(title: &str, xlabel: &str, ylabel: &str) -> Self {
        Plot {
            title: title.into(),
            xlabel: xlabel.into(),
            ylabel: ylabel.into(),
            log_y: false,
            series: Vec::new(),
            notes: Vec::new(),
            notes_low: false,
            x_range: None,
            y_range: None,
            size: (900, 600),
        }
    }

    /// Writes the plot as PNG.
    pub fn save(&self, path: &Path) -> anyhow::Result<()> {
        let png = self.render().encode_png().map_err(|e| anyhow::anyhow!("cannot encode {}: {e}", path.display()))?;
        crate::output::write_atomic(path, &png).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
    }

    /// Draws the plot.
    pub fn render(&self) -> Pixmap {
        let (w, h) = self.size;
        let mut pix = Pixmap::new(w, h).expect("non-zero size");
        pix.fill(tiny_skia::Color::WHITE);
        let (l, r, t, b) = (90.0_f32, 30.0_f32, 50.0_f32, 70.0_f32);
        let (fw, fh) = (w as f32 - l - r, h as f32 - t - b);
        let ty = |y: f64| if self.log_y { y.log10() } else { y };
        let pts = || self.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
        let xs = self.x_range.unwrap_or_else(|| range(pts().map(|p| p.0)));
        let ys = self
            .y_range
            .map(|(a, b)| (ty(a), ty(b)))
            .unwrap_or_else(|| range(pts().filter(|p| !self.log_y || p.1 > 0.0).map(|p| ty(p.1))));
        let (xt, xs) = ticks(xs, false);
        let (yt, ys) = ticks(ys, self.log_y);
        let px = |x: f64| l + ((x - xs.0) / (xs.1 - xs.0)) as f32 * fw;
        let py = |y: f64| t + fh - ((ty(y) - ys.0) / (ys.1 - ys.0)) as f32 * fh;
        let pyt = |y: f64| t + fh - ((y - ys.0) / (ys.1 - ys.0)) as f32 * fh;
        let grey = |v: u8| {
            let mut p = Paint::default();
            p.set_color_rgba8(v, v, v, 255);
            p.anti_alias = true;
            p
        };
        let thin = Stroke { width: 1.0, ..Default::default() };
        // Grid and ticks.
        for &x in &xt {
            line(&mut pix, &[(px(x), t), (px(x), t + fh)], &grey(225), &thin);
            text::draw(&mut pix, &fmt_tick(x, &xt, false), px(x), t + fh + 20.0, 14.0, [40; 3], Align::Center);
        }
        for &y in &yt {
            line(&mut pix, &[(l, pyt(y)), (l + fw, pyt(y))], &grey(225), &thin);
            text::draw(&mut pix, &fmt_tick(y, &yt, self.log_y), l - 8.0, pyt(y) + 5.0, 14.0, [40; 3], Align::Right);
        }
        let frame = [(l, t), (l + fw, t), (l + fw, t + fh), (l, t + fh), (l, t)];
        line(&mut pix, &frame, &grey(60), &Stroke { width: 1.5, ..Default::default() });
        text::draw(&mut pix, &self.title, w as f32 / 2.0, 30.0, 19.0, [20; 3], Align::Center);
        text::draw(&mut pix, &self.xlabel, l + fw / 2.0, h as f32 - 22.0, 16.0, [20; 3], Align::Center);
        text::draw(&mut pix, &self.ylabel, 12.0, t - 12.0, 16.0, [20; 3], Align::Left);
        // Series, clipped to the frame.
        let mut mask = tiny_skia::Mask::new(w, h).expect("size");
        if let Some(rect) = tiny_skia::Rect::from_xywh(l, t, fw, fh) {
            mask.fill_path(&PathBuilder::from_rect(rect), tiny_skia::FillRule::Winding, false, Transform::identity());
        }
        let mut legend = Vec::new();
        for (k, s) in self.series.iter().enumerate() {
            let rgb = s.color.unwrap_or(PALETTE[k % PALETTE.len()]);
            let mut paint = Paint::default();
            paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
            paint.anti_alias = true;
            let p: Vec<(f32, f32)> = s
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.log_y || p.1 > 0.0))
                .map(|p| (px(p.0), py(p.1)))
                .collect();
            let mut stroke = Stroke { width: 2.0, ..Default::default() };
            if s.style == Style::Dashed {
                stroke.dash = StrokeDash::new(vec![8.0, 5.0], 0.0);
            }
            if matches!(s.style, Style::Line | Style::Dashed | Style::LinePoints) && p.len() > 1 {
                if let Some(path) = polyline(&p) {
                    pix.stroke_path(&path, &paint, &stroke, Transform::identity(), Some(&mask));
                }
            }
            if matches!(s.style, Style::Points | Style::LinePoints) {
                for &(x, y) in &p {
                    if let Some(c) = PathBuilder::from_circle(x, y, 3.5) {
                        pix.fill_path(&c, &paint, tiny_skia::FillRule::Winding, Transform::identity(), Some(&mask));
                    }
                }
            }
            if !s.label.is_empty() {
                legend.push((s.label.clone(), rgb, s.style));
            }
        }
        // Legend, upper right.
        let lw = legend.iter().map(|(s, _, _)| text::width(s, 14.0)).fold(0.0, f32::max) + 50.0;
        for (k, (label, rgb, style)) in legend.iter().enumerate() {
            let y = t + 22.0 + 20.0 * k as f32;
            let x0 = l + fw - lw;
            let mut paint = Paint::default();
            paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
            paint.anti_alias = true;
            let mut stroke = Stroke { width: 2.0, ..Default::default() };
            if *style == Style::Dashed {
                stroke.dash = StrokeDash::new(vec![6.0, 4.0], 0.0);
            }
            if *style == Style::Points {
                if let Some(c) = PathBuilder::from_circle(x0 + 15.0, y - 5.0, 3.5) {
                    pix.fill_path(&c, &paint, tiny_skia::FillRule::Winding, Transform::identity(), None);
                }
            } else {
                line(&mut pix, &[(x0 + 2.0, y - 5.0), (x0 + 30.0, y - 5.0)], &paint, &stroke);
            }
            text::draw(&mut pix, label, x0 + 38.0, y, 14.0, [30; 3], Align::Left);
        }
        let first = if self.notes_low { t + fh - 10.0 - 18.0 * (self.notes.len() as f32 - 1.0) } else { t + 20.0 };
        for (k, note) in self.notes.iter().enumerate() {
            text::draw(&mut pix, note, l + 10.0, first + 18.0 * k as f32, 13.0, [30; 3], Align::Left);
        }
        pix
    }
}

fn polyline(p: &[(f32, f32)]) -> Option<tiny_skia::Path> {
    let mut pb = PathBuilder::new();
    pb.move_to(p[0].0, p[0].1);
    for &(x, y) in &p[1..] {
        pb.line_to(x, y);
    }
    pb.finish()
}

fn line(pix: &mut Pixmap, p: &[(f32, f32)], paint: &Paint, stroke: &Stroke) {
    if let Some(path) = polyline(p) {
        pix.stroke_path(&path, paint, stroke, Transform::identity(), None);
    }
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |a, x| (a.0.min(x), a.1.max(x)));
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo <= 1e-12 * lo.abs().max(1e-300) {
        (lo - 0.5 * lo.abs().max(1.0), hi + 0.5 * hi.abs().max(1.0))
    } else {
        (lo, hi)
    }
}

/// A "nice" number near `x`: 1, 2, 5 × 10ⁿ (Heckbert 1990).
fn nice(x: f64, round: bool) -> f64 {
    let e = x.log10().floor();
    let f = x / 10f64.powf(e);
    let nf = if round {
        if f < 1.5 {
            1.0
        } else if f < 3.0 {
            2.0
        } else if f < 7.0 {
            5.0
        } else {
            10.0
        }
    } else if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    nf * 10f64.powf(e)
}

/// Tick positions and the axis range. On a log axis the values are log10 and the ticks fall
/// on whole decades. On a linear axis the range is the data's with a margin of 2 % on each
/// side (an end within 5 % of zero goes to zero), so that the axis ends near the data, and
/// the ticks are the multiples of a nice step inside it.
fn ticks((lo, hi): (f64, f64), log: bool) -> (Vec<f64>, (f64, f64)) {
    if log {
        let (a, b) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
        return ((a as i64..=b as i64).map(|e| e as f64).collect(), (a, b));
    }
    let span = hi - lo;
    let pad = 0.02 * span;
    let a = if lo >= 0.0 && lo <= 0.05 * span { 0.0 } else { lo - pad };
    let b = if hi <= 0.0 && -hi <= 0.05 * span { 0.0 } else { hi + pad };
    let step = nice(nice(b - a, false) / 5.0, true);
    let first = (a / step - 1e-9).ceil() as i64;
    let last = (b / step + 1e-9).floor() as i64;
    ((first..=last).map(|k| k as f64 * step).collect(), (a, b))
}

fn fmt_tick(v: f64, all: &[f64], log: bool) -> String {
    if log {
        return if (0.0..=3.0).contains(&v) { format!("{}", 10f64.powf(v)) } else { format!("1e{}", v as i64) };
    }
    let step = if all.len() > 1 { (all[1] - all[0]).abs() } else { 1.0 };
    let mag = all.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
    if v.abs() < 1e-12 * mag.max(1e-300) {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&mag) {
        let digits = ((mag.log10().floor() - step.log10().floor()).max(0.0) as usize).min(6);
        return format!("{:.*e}", digits, v);
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{:.*}", decimals, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_ticks() {
        // The axis ends near the data, the ticks are round numbers inside it.
        let (t, r) = ticks((0.13, 0.91), false);
        assert!((r.0 - 0.1144).abs() < 1e-12 && (r.1 - 0.9256).abs() < 1e-12, "{r:?}");
        assert_eq!(t.len(), 4);
        assert!((t[0] - 0.2).abs() < 1e-12 && (t[3] - 0.8).abs() < 1e-12, "{t:?}");
        // Data from 0 to 2.01 s: the axis stops at 2.05 s, not 3.
        let (t, r) = ticks((0.0, 2.01), false);
        assert_eq!(r.0, 0.0);
        assert!(r.1 < 2.1, "{r:?}");
        assert_eq!(*t.last().unwrap(), 2.0);
        let (t, r) = ticks((-2.3, 0.4), true);
        assert_eq!(r, (-3.0, 1.0));
        assert_eq!(t, vec![-3.0, -2.0, -1.0, 0.0, 1.0]);
        assert_eq!(fmt_tick(0.2, &[0.0, 0.2, 0.4], false), "0.2");
        assert_eq!(fmt_tick(-2.0, &[-3.0, -2.0], true), "1e-2");
    }

    #[test]
    fn draws_something() {
        let mut p = Plot::new("t", "x", "y");
        p.series.push(Series::new("a", vec![(0.0, 1.0), (1.0, 2.0)], Style::LinePoints));
        let pix = p.render();
        // Some pixel carries the first palette colour.
        let c = PALETTE[0];
        assert!(pix.data().chunks_exact(4).any(|px| px[0] == c[0] && px[1] == c[1] && px[2] == c[2]));
    }
}
