//! Orthographic pictures of the particles as shaded spheres, and of the contact-force network
//! as lines. Spheres are ray-cast per pixel with a depth buffer at 2× resolution and
//! box-filtered down (anti-aliasing); shading is Lambert plus a Blinn–Phong highlight
//! (Blinn, "Models of light reflection for computer synthesized pictures", SIGGRAPH 1977).

use std::path::Path;

use talus::glam::DVec3;
use tiny_skia::{Paint, PathBuilder, Pixmap, Stroke, Transform};

use super::text::{self, Align};

/// Which plane the picture shows; the third axis points away from the viewer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// Looking along +y: x to the right, z up.
    Xz,
    /// Looking along −x: y to the right, z up.
    Yz,
    /// Looking down −z: x to the right, y up.
    Xy,
}

impl View {
    /// The names of the screen's right and up axes.
    pub fn axes(self) -> (&'static str, &'static str) {
        match self {
            View::Xz => ("x", "z"),
            View::Yz => ("y", "z"),
            View::Xy => ("x", "y"),
        }
    }

    /// Parses `"xz"`, `"yz"`, `"xy"`.
    pub fn parse(s: &str) -> Option<View> {
        match s {
            "xz" | "side" => Some(View::Xz),
            "yz" => Some(View::Yz),
            "xy" | "top" => Some(View::Xy),
            _ => None,
        }
    }

    /// The world coordinate along the viewing axis (y for xz, x for yz, z for xy): what a cut
    /// through the sample selects on.
    pub fn depth(self, p: DVec3) -> f64 {
        match self {
            View::Xz => p.y,
            View::Yz => p.x,
            View::Xy => p.z,
        }
    }

    /// (screen right, screen up, toward the viewer) of a point.
    pub fn project(self, p: DVec3) -> (f64, f64, f64) {
        match self {
            View::Xz => (p.x, p.z, -p.y),
            View::Yz => (p.y, p.z, p.x),
            View::Xy => (p.x, p.y, p.z),
        }
    }
}

/// What to draw: spheres with their colours, the walls' edges, in a world box.
pub struct Scene<'a> {
    /// Centres (m).
    pub positions: &'a [DVec3],
    /// Radii (m).
    pub radii: &'a [f64],
    /// Colour of each sphere.
    pub colors: &'a [[u8; 3]],
    /// Projection.
    pub view: View,
    /// Picture width (px); the height follows the aspect ratio of the data.
    pub width: u32,
    /// Title and colour-bar legend: (field name, min, max, colour map) if any.
    pub title: String,
    /// Colour bar.
    pub colorbar: Option<(String, f64, f64, &'a [[u8; 3]])>,
    /// Named colour swatches (colour by material), drawn where the colour bar would be.
    pub legend: Vec<(String, [u8; 3])>,
    /// Wall edges, drawn over the spheres in grey (world segments).
    pub edges: &'a [(DVec3, DVec3)],
    /// A screen-plane box the picture must hold besides the spheres: (lower left, upper right).
    pub extent: Option<((f64, f64), (f64, f64))>,
}

/// Mapping from world (screen-plane) coordinates to pixels.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    lo: (f64, f64),
    scale: f64,
    height: u32,
    offset: (f32, f32),
}

impl Frame {
    /// Pixel of a projected point.
    pub fn px(&self, u: f64, v: f64) -> (f32, f32) {
        (
            self.offset.0 + ((u - self.lo.0) * self.scale) as f32,
            self.offset.1 + (self.height as f64 - (v - self.lo.1) * self.scale) as f32,
        )
    }
}

const MARGIN_TOP: u32 = 40;
/// Below the picture: the scale bar and the axes' names.
const MARGIN_BOTTOM: u32 = 44;
const BAR: u32 = 150;

/// Renders the spheres; returns the pixmap and the mapping used (for overlays).
pub fn spheres(scene: &Scene) -> (Pixmap, Frame) {
    let n = scene.positions.len().min(scene.radii.len());
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for i in 0..n {
        let (u, v, _) = scene.view.project(scene.positions[i]);
        let r = scene.radii[i];
        lo = (lo.0.min(u - r), lo.1.min(v - r));
        hi = (hi.0.max(u + r), hi.1.max(v + r));
    }
    if let Some((a, b)) = scene.extent {
        lo = (lo.0.min(a.0), lo.1.min(a.1));
        hi = (hi.0.max(b.0), hi.1.max(b.1));
    }
    if !(lo.0.is_finite() && lo.1.is_finite() && hi.0.is_finite() && hi.1.is_finite()) {
        (lo, hi) = ((0.0, 0.0), (1.0, 1.0));
    }
    // A margin, so that a wall the grains rest against is drawn inside the picture.
    if !scene.edges.is_empty() {
        let m = 0.02 * (hi.0 - lo.0).max(hi.1 - lo.1);
        (lo, hi) = ((lo.0 - m, lo.1 - m), (hi.0 + m, hi.1 + m));
    }
    let bar = if scene.colorbar.is_some() || !scene.legend.is_empty() { BAR } else { 0 };
    let plot_w = scene.width.max(200) - 20 - bar;
    let span = ((hi.0 - lo.0).max(1e-12), (hi.1 - lo.1).max(1e-12));
    let scale = plot_w as f64 / span.0;
    let plot_h = ((span.1 * scale).ceil() as u32).clamp(50, 4 * scene.width);
    let scale = scale.min(plot_h as f64 / span.1);
    let (w, h) = (scene.width.max(200), plot_h + MARGIN_TOP + MARGIN_BOTTOM);
    // Supersampled colour and depth buffers.
    let ss = 2usize;
    let (sw, sh) = (plot_w as usize * ss, plot_h as usize * ss);
    let mut rgb = vec![[255u8; 3]; sw * sh];
    let mut depth = vec![f64::NEG_INFINITY; sw * sh];
    let light = DVec3::new(-0.45, 0.55, 0.70).normalize();
    let half = (light + DVec3::Z).normalize();
    let s = scale * ss as f64;
    for i in 0..n {
        let (u, v, d) = scene.view.project(scene.positions[i]);
        let r = scene.radii[i];
        let (cx, cy) = ((u - lo.0) * s, (hi.1 - v) * s);
        let rp = r * s;
        let (x0, x1) = ((cx - rp).floor().max(0.0) as usize, ((cx + rp).ceil() as usize).min(sw));
        let (y0, y1) = ((cy - rp).floor().max(0.0) as usize, ((cy + rp).ceil() as usize).min(sh));
        let base = scene.colors.get(i).copied().unwrap_or([200, 200, 200]);
        for py in y0..y1 {
            for px in x0..x1 {
                let (dx, dy) = ((px as f64 + 0.5 - cx) / rp, (cy - (py as f64 + 0.5)) / rp);
                let q = dx * dx + dy * dy;
                if q >= 1.0 {
                    continue;
                }
                let nz = (1.0 - q).sqrt();
                let front = d + r * nz;
                let k = py * sw + px;
                if front <= depth[k] {
                    continue;
                }
                depth[k] = front;
                let nrm = DVec3::new(dx, dy, nz);
                let diffuse = nrm.dot(light).max(0.0);
                let spec = nrm.dot(half).max(0.0).powi(40);
                let lit = 0.35 + 0.65 * diffuse;
                rgb[k] = [0, 1, 2].map(|c| (base[c] as f64 * lit + 255.0 * 0.35 * spec).min(255.0) as u8);
            }
        }
    }
    let mut pix = Pixmap::new(w, h).expect("non-zero size");
    pix.fill(tiny_skia::Color::WHITE);
    let data = pix.data_mut();
    for y in 0..plot_h as usize {
        for x in 0..plot_w as usize {
            let mut acc = [0u32; 3];
            for sy in 0..ss {
                for sx in 0..ss {
                    let c = rgb[(y * ss + sy) * sw + x * ss + sx];
                    for k in 0..3 {
                        acc[k] += c[k] as u32;
                    }
                }
            }
            let o = 4 * ((y + MARGIN_TOP as usize) * w as usize + x + 10);
            for k in 0..3 {
                data[o + k] = (acc[k] / (ss * ss) as u32) as u8;
            }
            data[o + 3] = 255;
        }
    }
    let frame = Frame { lo: (lo.0, lo.1), scale, height: plot_h, offset: (10.0, MARGIN_TOP as f32) };
    edges(&mut pix, &frame, scene.view, scene.edges, (plot_w, plot_h));
    text::draw(&mut pix, &scene.title, w as f32 / 2.0, 27.0, 18.0, [20; 3], Align::Center);
    if let Some((name, a, b, map)) = &scene.colorbar {
        colorbar(&mut pix, name, *a, *b, map, w - bar + 20, MARGIN_TOP + 10, plot_h.saturating_sub(20).min(400));
    }
    legend(&mut pix, &scene.legend, w - bar + 20, MARGIN_TOP + 10);
    scale_bar(&mut pix, &frame, span.0, plot_h + MARGIN_TOP);
    let (right, up) = scene.view.axes();
    let axes = format!("{right} to the right, {up} up");
    text::draw(&mut pix, &axes, w as f32 - 12.0, (plot_h + MARGIN_TOP + 30) as f32, 13.0, [60; 3], Align::Right);
    (pix, frame)
}

/// The wall edges in grey, clipped to the picture.
fn edges(pix: &mut Pixmap, frame: &Frame, view: View, segs: &[(DVec3, DVec3)], (pw, ph): (u32, u32)) {
    if segs.is_empty() {
        return;
    }
    let mut clip = tiny_skia::Mask::new(pix.width(), pix.height()).expect("size");
    if let Some(r) = tiny_skia::Rect::from_xywh(frame.offset.0, frame.offset.1, pw as f32, ph as f32) {
        clip.fill_path(&PathBuilder::from_rect(r), tiny_skia::FillRule::Winding, true, Transform::identity());
    }
    let mut paint = Paint::default();
    paint.set_color_rgba8(90, 90, 90, 210);
    paint.anti_alias = true;
    let stroke = Stroke { width: 1.4, line_cap: tiny_skia::LineCap::Round, ..Default::default() };
    let mut path = PathBuilder::new();
    for (a, b) in segs {
        let ((ua, va, _), (ub, vb, _)) = (view.project(*a), view.project(*b));
        let (pa, pb) = (frame.px(ua, va), frame.px(ub, vb));
        path.move_to(pa.0, pa.1);
        path.line_to(pb.0, pb.1);
    }
    if let Some(p) = path.finish() {
        pix.stroke_path(&p, &paint, &stroke, Transform::identity(), Some(&clip));
    }
}

/// A bar of a round length, about a fifth of the picture's width, under its lower left.
fn scale_bar(pix: &mut Pixmap, frame: &Frame, span: f64, y: u32) {
    let target = span / 5.0;
    if !(target.is_finite() && target > 0.0) {
        return;
    }
    let e = target.log10().floor();
    let f = target / 10f64.powf(e);
    let length = [1.0, 2.0, 5.0].iter().rev().find(|&&m| m <= f).copied().unwrap_or(1.0) * 10f64.powf(e);
    let px = (length * frame.scale) as f32;
    let (x0, y0) = (frame.offset.0 + 4.0, y as f32 + 12.0);
    let mut paint = Paint::default();
    paint.set_color_rgba8(30, 30, 30, 255);
    let stroke = Stroke { width: 2.0, ..Default::default() };
    let mut path = PathBuilder::new();
    path.move_to(x0, y0 - 4.0);
    path.line_to(x0, y0);
    path.line_to(x0 + px, y0);
    path.line_to(x0 + px, y0 - 4.0);
    if let Some(p) = path.finish() {
        pix.stroke_path(&p, &paint, &stroke, Transform::identity(), None);
    }
    let label = if length >= 1.0 {
        format!("{} m", length)
    } else if length >= 1e-3 {
        format!("{} mm", (length * 1e3 * 1e6).round() / 1e6)
    } else {
        format!("{} µm", (length * 1e6 * 1e6).round() / 1e6)
    };
    text::draw(pix, &label, x0 + px + 8.0, y0 + 4.0, 13.0, [30; 3], Align::Left);
}

/// Colour swatches with their names, one a line.
fn legend(pix: &mut Pixmap, entries: &[(String, [u8; 3])], x: u32, y: u32) {
    for (k, (name, c)) in entries.iter().enumerate() {
        let top = y + 22 * k as u32;
        for dy in 0..14 {
            for dx in 0..18 {
                text::blend(pix, (x + dx) as i64, (top + dy) as i64, *c, 1.0);
            }
        }
        text::draw(pix, name, (x + 24) as f32, (top + 12) as f32, 13.0, [30; 3], Align::Left);
    }
}

/// A vertical colour bar with its end values and name.
#[allow(clippy::too_many_arguments)]
fn colorbar(pix: &mut Pixmap, name: &str, a: f64, b: f64, map: &[[u8; 3]], x: u32, y: u32, h: u32) {
    let h = h.max(60);
    for k in 0..h {
        let c = super::colormap(map, 1.0 - k as f64 / (h - 1) as f64);
        for dx in 0..18 {
            text::blend(pix, (x + dx) as i64, (y + k) as i64, c, 1.0);
        }
    }
    let fmt =
        |v: f64| if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e4) { format!("{v:.2e}") } else { format!("{v:.3}") };
    text::draw(pix, &fmt(b), (x + 24) as f32, (y + 10) as f32, 13.0, [30; 3], Align::Left);
    text::draw(pix, &fmt(a), (x + 24) as f32, (y + h) as f32, 13.0, [30; 3], Align::Left);
    for (k, line) in name.lines().enumerate() {
        text::draw(pix, line, x as f32, (y + h + 22 + 17 * k as u32) as f32, 13.0, [30; 3], Align::Left);
    }
}

/// One line of the force network: endpoints (m) and the force relative to the mean.
pub struct Chain {
    /// One end.
    pub a: DVec3,
    /// The other end.
    pub b: DVec3,
    /// f / ⟨f⟩.
    pub x: f64,
}

/// Draws force lines over a picture: width and colour grow with f/⟨f⟩ (colour saturating at
/// `x_max`), weakest first so that the strong chains lie on top.
pub fn chains(pix: &mut Pixmap, frame: &Frame, view: View, lines: &mut [Chain], x_max: f64) {
    lines.sort_by(|p, q| p.x.total_cmp(&q.x));
    for c in lines.iter() {
        let (ua, va, _) = view.project(c.a);
        let (ub, vb, _) = view.project(c.b);
        let (pa, pb) = (frame.px(ua, va), frame.px(ub, vb));
        let rgb = super::colormap(&super::FORCE, c.x / x_max);
        let mut paint = Paint::default();
        paint.set_color_rgba8(rgb[0], rgb[1], rgb[2], 255);
        paint.anti_alias = true;
        let stroke = Stroke {
            width: (0.6 + 2.2 * c.x).min(9.0) as f32,
            line_cap: tiny_skia::LineCap::Round,
            ..Default::default()
        };
        let mut path = PathBuilder::new();
        path.move_to(pa.0, pa.1);
        path.line_to(pb.0, pb.1);
        if let Some(p) = path.finish() {
            pix.stroke_path(&p, &paint, &stroke, Transform::identity(), None);
        }
    }
}

/// Writes a pixmap as PNG, atomically.
pub fn save(pix: &Pixmap, path: &Path) -> anyhow::Result<()> {
    let png = pix.encode_png().map_err(|e| anyhow::anyhow!("cannot encode {}: {e}", path.display()))?;
    crate::output::write_atomic(path, &png).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A side view of the given spheres, 220 px wide, no title or colour bar.
    fn side<'a>(x: &'a [DVec3], r: &'a [f64], c: &'a [[u8; 3]]) -> Scene<'a> {
        Scene {
            positions: x,
            radii: r,
            colors: c,
            view: View::Xz,
            width: 220,
            title: String::new(),
            colorbar: None,
            legend: Vec::new(),
            edges: &[],
            extent: None,
        }
    }

    #[test]
    fn a_sphere_is_round_and_shaded() {
        let (x, r, c) = ([DVec3::ZERO], [1.0], [[200, 40, 40]]);
        let (pix, frame) = spheres(&side(&x, &r, &c));
        let at = |u: f64, v: f64| {
            let (x, y) = frame.px(u, v);
            let k = 4 * (y as usize * pix.width() as usize + x as usize);
            [pix.data()[k], pix.data()[k + 1], pix.data()[k + 2]]
        };
        // Centre is red-dominated, outside the disc is white, the lit side brighter than the dark.
        let centre = at(0.0, 0.0);
        assert!(centre[0] > 100 && centre[0] as u32 > 2 * centre[1] as u32);
        assert_eq!(at(0.99, 0.99), [255, 255, 255]);
        assert!(at(-0.6, 0.6)[0] > at(0.6, -0.6)[0]);
    }

    #[test]
    fn nearer_sphere_hides_the_farther() {
        // Looking along +y: the sphere at smaller y is in front.
        let x = [DVec3::new(0.0, 1.0, 0.0), DVec3::new(0.0, -1.0, 0.0)];
        let r = [1.0, 0.5];
        let c = [[0, 0, 255], [0, 255, 0]];
        let (pix, frame) = spheres(&side(&x, &r, &c));
        let (px, py) = frame.px(0.0, 0.0);
        let k = 4 * (py as usize * pix.width() as usize + px as usize);
        assert!(pix.data()[k + 1] > pix.data()[k + 2], "the green (front) sphere is seen");
    }
}
