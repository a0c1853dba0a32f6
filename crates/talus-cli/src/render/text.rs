//! Text on a pixmap with the bundled DejaVu Sans (Bitstream Vera licence, in `assets/`).

use ab_glyph::{Font, FontRef, PxScale, ScaleFont};
use tiny_skia::Pixmap;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn font() -> FontRef<'static> {
    FontRef::try_from_slice(FONT).expect("the bundled font parses")
}

/// Horizontal placement of a text relative to its anchor x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Align {
    /// Text starts at x.
    Left,
    /// Text is centred on x.
    Center,
    /// Text ends at x.
    Right,
}

/// Width of `text` at `size` px.
pub fn width(text: &str, size: f32) -> f32 {
    let f = font();
    let sf = f.as_scaled(PxScale::from(size));
    text.chars().map(|c| sf.h_advance(f.glyph_id(c))).sum()
}

/// Blends an opaque colour with coverage `a` into pixel (x, y) of an opaque pixmap.
pub fn blend(pix: &mut Pixmap, x: i64, y: i64, rgb: [u8; 3], a: f32) {
    if x < 0 || y < 0 || x >= pix.width() as i64 || y >= pix.height() as i64 || a <= 0.0 {
        return;
    }
    let w = pix.width() as usize;
    let k = 4 * (y as usize * w + x as usize);
    let d = pix.data_mut();
    let a = a.min(1.0);
    for c in 0..3 {
        d[k + c] = (d[k + c] as f32 * (1.0 - a) + rgb[c] as f32 * a).round() as u8;
    }
    d[k + 3] = 255;
}

/// Draws `text` with its baseline at `y`, placed at `x` by `align`.
pub fn draw(pix: &mut Pixmap, text: &str, x: f32, y: f32, size: f32, rgb: [u8; 3], align: Align) {
    let f = font();
    let sf = f.as_scaled(PxScale::from(size));
    let w = width(text, size);
    let mut pen = match align {
        Align::Left => x,
        Align::Center => x - 0.5 * w,
        Align::Right => x - w,
    };
    for c in text.chars() {
        let id = f.glyph_id(c);
        let glyph = id.with_scale_and_position(PxScale::from(size), ab_glyph::point(pen, y));
        pen += sf.h_advance(id);
        if let Some(outline) = f.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|gx, gy, cov| {
                blend(pix, b.min.x as i64 + gx as i64, b.min.y as i64 + gy as i64, rgb, cov);
            });
        }
    }
}
