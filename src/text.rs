//! Text drawing with the bundled DejaVu Sans Mono (assets/fonts, Bitstream Vera licence), used by
//! the teaching window's status bar and by the figures. No system fonts are needed.

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};

static FONT_BYTES: &[u8] = include_bytes!("../assets/fonts/DejaVuSansMono.ttf");

/// The bundled font.
pub fn font() -> FontRef<'static> {
    FontRef::try_from_slice(FONT_BYTES).expect("bundled font parses")
}

/// Draws `text` with its top-left corner at (x, y), `size` pixels high, blending `rgb` into a
/// 0RGB `u32` buffer of `width × height`.
pub fn draw_text_u32(buf: &mut [u32], width: usize, height: usize, x: f32, y: f32, size: f32, text: &str, rgb: [u8; 3]) {
    draw_text_with(width, height, x, y, size, text, |px, py, cov| {
        let i = py * width + px;
        let old = buf[i];
        let blend = |shift: u32, c: u8| {
            let o = ((old >> shift) & 0xff) as f32;
            ((o + (c as f32 - o) * cov).round() as u32) << shift
        };
        buf[i] = blend(16, rgb[0]) | blend(8, rgb[1]) | blend(0, rgb[2]);
    });
}

/// Draws `text` into an RGB image (for figures).
pub fn draw_text_rgb(img: &mut image::RgbImage, x: f32, y: f32, size: f32, text: &str, rgb: [u8; 3]) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    draw_text_with(w, h, x, y, size, text, |px, py, cov| {
        let p = img.get_pixel_mut(px as u32, py as u32);
        for c in 0..3 {
            p.0[c] = (p.0[c] as f32 + (rgb[c] as f32 - p.0[c] as f32) * cov).round() as u8;
        }
    });
}

/// Width in pixels `text` takes at `size`.
pub fn text_width(size: f32, text: &str) -> f32 {
    let f = font();
    let sf = f.as_scaled(PxScale::from(size));
    text.chars().map(|c| sf.h_advance(f.glyph_id(c))).sum()
}

fn draw_text_with(width: usize, height: usize, x: f32, y: f32, size: f32, text: &str, mut put: impl FnMut(usize, usize, f32)) {
    let f = font();
    let scale = PxScale::from(size);
    let sf = f.as_scaled(scale);
    let mut caret = x;
    let baseline = y + sf.ascent();
    for c in text.chars() {
        let id = f.glyph_id(c);
        let g = id.with_scale_and_position(scale, point(caret, baseline));
        caret += sf.h_advance(id);
        if let Some(og) = f.outline_glyph(g) {
            let b = og.px_bounds();
            og.draw(|gx, gy, cov| {
                let px = b.min.x as i64 + gx as i64;
                let py = b.min.y as i64 + gy as i64;
                if px >= 0 && py >= 0 && (px as usize) < width && (py as usize) < height && cov > 0.0 {
                    put(px as usize, py as usize, cov.min(1.0));
                }
            });
        }
    }
}
