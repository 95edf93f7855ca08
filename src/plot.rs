//! Small figure renderer (no system fonts, no plotting dependency): line plots with axes,
//! ticks and labels, and image grids. Text comes from [`crate::text`].

use image::{Rgb, RgbImage};

use crate::text::{draw_text_rgb, text_width};

/// One line of a plot.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f32, f32)>,
    /// Colour.
    pub color: [u8; 3],
    /// Line width in pixels.
    pub width: u32,
}

fn nice_ticks(lo: f32, hi: f32, n: usize) -> Vec<f32> {
    let span = (hi - lo).max(1e-12);
    let raw = span / n as f32;
    let mag = 10f32.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(mag * 10.0);
    let mut t = (lo / step).ceil() * step;
    let mut v = Vec::new();
    while t <= hi + step * 1e-3 {
        v.push(t);
        t += step;
    }
    v
}

fn fmt_tick(v: f32) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1000.0 || v.abs() < 0.01 {
        format!("{v:.1e}")
    } else if v.fract().abs() < 1e-4 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}").trim_end_matches('0').to_string()
    }
}

fn line(img: &mut RgbImage, (x0, y0): (f32, f32), (x1, y1): (f32, f32), c: [u8; 3], w: u32) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for i in 0..=n {
        let t = i as f32 / n as f32;
        let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
        let r = w as i32 / 2;
        for dx in -r..=r.max(0) {
            for dy in -r..=r.max(0) {
                let (px, py) = (x.round() as i32 + dx, y.round() as i32 + dy);
                if px >= 0 && py >= 0 && (px as u32) < img.width() && (py as u32) < img.height() {
                    img.put_pixel(px as u32, py as u32, Rgb(c));
                }
            }
        }
    }
}

/// A line plot, `w × h` pixels, with title, axis labels and a legend. `log_y` plots log10(y).
pub fn line_plot(series: &[Series], title: &str, xlabel: &str, ylabel: &str, w: u32, h: u32, log_y: bool) -> RgbImage {
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let (l, r, t, b) = (78.0, 20.0, 40.0, 56.0);
    let (pw, ph) = (w as f32 - l - r, h as f32 - t - b);
    let tr = |y: f32| if log_y { y.max(1e-12).log10() } else { y };
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(tr(y));
        y1 = y1.max(tr(y));
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if (x1 - x0).abs() < 1e-12 {
        x1 = x0 + 1.0;
    }
    if (y1 - y0).abs() < 1e-12 {
        y0 -= 0.5;
        y1 += 0.5;
    }
    let pad = (y1 - y0) * 0.05;
    let (y0, y1) = (y0 - pad, y1 + pad);
    let sx = |x: f32| l + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f32| t + ph - (tr(y) - y0) / (y1 - y0) * ph;
    let sy_raw = |v: f32| t + ph - (v - y0) / (y1 - y0) * ph;
    let grid = [225, 225, 225];
    let axis = [60, 60, 60];
    for tx in nice_ticks(x0, x1, 6) {
        line(&mut img, (sx(tx), t), (sx(tx), t + ph), grid, 1);
        let s = fmt_tick(tx);
        draw_text_rgb(&mut img, sx(tx) - text_width(12.0, &s) / 2.0, t + ph + 6.0, 12.0, &s, axis);
    }
    for ty in nice_ticks(y0, y1, 5) {
        line(&mut img, (l, sy_raw(ty)), (l + pw, sy_raw(ty)), grid, 1);
        let s = if log_y { format!("1e{}", fmt_tick(ty)) } else { fmt_tick(ty) };
        draw_text_rgb(&mut img, l - 6.0 - text_width(12.0, &s), sy_raw(ty) - 7.0, 12.0, &s, axis);
    }
    line(&mut img, (l, t + ph), (l + pw, t + ph), axis, 1);
    line(&mut img, (l, t), (l, t + ph), axis, 1);
    for s in series {
        let mut prev: Option<(f32, f32)> = None;
        for &(x, y) in &s.points {
            if !(x.is_finite() && y.is_finite()) {
                prev = None;
                continue;
            }
            let p = (sx(x), sy(y));
            if let Some(q) = prev {
                line(&mut img, q, p, s.color, s.width);
            } else if s.points.len() == 1 {
                line(&mut img, p, p, s.color, s.width + 2);
            }
            prev = Some(p);
        }
    }
    draw_text_rgb(&mut img, l, 10.0, 16.0, title, [0, 0, 0]);
    draw_text_rgb(&mut img, l + pw / 2.0 - text_width(13.0, xlabel) / 2.0, h as f32 - 24.0, 13.0, xlabel, axis);
    draw_text_rgb(&mut img, 4.0, t - 18.0, 12.0, ylabel, axis);
    let mut ly = t + 6.0;
    for s in series.iter().filter(|s| !s.label.is_empty()).take(8) {
        let lx = l + pw - 10.0 - text_width(12.0, &s.label) - 26.0;
        line(&mut img, (lx, ly + 7.0), (lx + 20.0, ly + 7.0), s.color, 3);
        draw_text_rgb(&mut img, lx + 24.0, ly, 12.0, &s.label, [20, 20, 20]);
        ly += 16.0;
    }
    img
}

/// A grid of gray images with captions: `cols` per row.
pub fn image_grid(images: &[Vec<u8>], w: usize, h: usize, captions: &[String], cols: usize, title: &str) -> RgbImage {
    let cols = cols.max(1);
    let rows = images.len().div_ceil(cols);
    let (gap, cap, top) = (6u32, 18u32, 30u32);
    let iw = cols as u32 * (w as u32 + gap) + gap;
    let ih = top + rows as u32 * (h as u32 + cap + gap) + gap;
    let mut img = RgbImage::from_pixel(iw, ih, Rgb([255, 255, 255]));
    draw_text_rgb(&mut img, 8.0, 6.0, 16.0, title, [0, 0, 0]);
    for (k, im) in images.iter().enumerate() {
        let (c, r) = ((k % cols) as u32, (k / cols) as u32);
        let x0 = gap + c * (w as u32 + gap);
        let y0 = top + r * (h as u32 + cap + gap);
        for y in 0..h {
            for x in 0..w {
                let g = im[y * w + x];
                img.put_pixel(x0 + x as u32, y0 + cap + y as u32, Rgb([g, g, g]));
            }
        }
        if let Some(s) = captions.get(k) {
            draw_text_rgb(&mut img, x0 as f32, y0 as f32 + 1.0, 13.0, s, [30, 30, 30]);
        }
    }
    img
}

/// Encodes an RGB image as PNG and writes it atomically.
pub fn save_rgb(path: &std::path::Path, img: &RgbImage) -> Result<(), String> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).map_err(|e| format!("{}: {e}", path.display()))?;
    crate::io::write_atomic(path, buf.get_ref()).map_err(|e| format!("{}: {e}", path.display()))
}
