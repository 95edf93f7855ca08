//! File output shared by every command: atomic writes (temporary name, then rename) so that an
//! interrupted run never leaves a half-written file in place of a good one.

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically: a sibling temporary file is written, flushed, synced and
/// renamed over `path`. Parent folders are created.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

/// Encodes an 8-bit gray image as PNG and writes it atomically.
pub fn write_gray_png(path: &Path, width: u32, height: u32, pixels: &[u8]) -> Result<(), String> {
    let img = image::GrayImage::from_raw(width, height, pixels.to_vec())
        .ok_or_else(|| format!("{}: image buffer does not match {width}×{height}", path.display()))?;
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).map_err(|e| format!("{}: {e}", path.display()))?;
    write_atomic(path, buf.get_ref()).map_err(|e| format!("{}: {e}", path.display()))
}

/// Writes an animated GIF of gray frames (`frames` is `n × width × height`), `delay_ms` per frame.
pub fn write_gray_gif(path: &Path, width: usize, height: usize, frames: &[&[u8]], delay_ms: u32) -> Result<(), String> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let mut buf = Vec::new();
    {
        let mut enc = GifEncoder::new_with_speed(&mut buf, 10);
        enc.set_repeat(Repeat::Infinite).map_err(|e| format!("{}: {e}", path.display()))?;
        for f in frames {
            let rgba: Vec<u8> = f.iter().flat_map(|&g| [g, g, g, 255]).collect();
            let img = image::RgbaImage::from_raw(width as u32, height as u32, rgba).ok_or("frame size")?;
            let frame = image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(delay_ms, 1));
            enc.encode_frame(frame).map_err(|e| format!("{}: {e}", path.display()))?;
        }
    }
    write_atomic(path, &buf).map_err(|e| format!("{}: {e}", path.display()))
}

/// Writes a filmstrip PNG: `frames` side by side with a 4-pixel white gap.
pub fn write_filmstrip(path: &Path, width: usize, height: usize, frames: &[&[u8]]) -> Result<(), String> {
    let gap = 4;
    let w = frames.len() * width + (frames.len().saturating_sub(1)) * gap;
    let mut out = vec![255u8; w * height];
    for (k, f) in frames.iter().enumerate() {
        let x0 = k * (width + gap);
        for y in 0..height {
            out[y * w + x0..y * w + x0 + width].copy_from_slice(&f[y * width..(y + 1) * width]);
        }
    }
    write_gray_png(path, w as u32, height as u32, &out)
}

/// `n` evenly spaced indices in `0..len`, always including the first and the last.
pub fn even_indices(len: usize, n: usize) -> Vec<usize> {
    if len == 0 {
        return vec![];
    }
    let n = n.min(len).max(1);
    if n == 1 {
        return vec![len - 1];
    }
    (0..n).map(|k| k * (len - 1) / (n - 1)).collect()
}

/// Serialises tensors and metadata in the safetensors format with a **deterministic** header:
/// metadata keys sorted, tensors ordered by (element size, descending; name), so that the same
/// content always gives the same bytes (the `safetensors` crate writes its metadata `HashMap` in
/// a random per-process order, which made two identical runs' files differ). Read back with
/// `safetensors::SafeTensors::deserialize` as usual.
pub fn serialize_sorted(
    mut views: Vec<(&str, safetensors::tensor::TensorView<'_>)>,
    meta: std::collections::HashMap<String, String>,
) -> Vec<u8> {
    fn esc(s: &str, out: &mut String) {
        out.push('"');
        for c in s.chars() {
            match c {
                '"' => out.push_str("\\\""),
                '\\' => out.push_str("\\\\"),
                '\n' => out.push_str("\\n"),
                '\r' => out.push_str("\\r"),
                '\t' => out.push_str("\\t"),
                c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
                c => out.push(c),
            }
        }
        out.push('"');
    }
    views.sort_by(|a, b| b.1.dtype().bitsize().cmp(&a.1.dtype().bitsize()).then(a.0.cmp(b.0)));
    let mut keys: Vec<&String> = meta.keys().collect();
    keys.sort();
    let mut h = String::from("{\"__metadata__\":{");
    for (i, k) in keys.iter().enumerate() {
        if i > 0 {
            h.push(',');
        }
        esc(k, &mut h);
        h.push(':');
        esc(&meta[*k], &mut h);
    }
    h.push('}');
    let mut offset = 0usize;
    for (name, v) in &views {
        h.push(',');
        esc(name, &mut h);
        let shape: Vec<String> = v.shape().iter().map(|d| d.to_string()).collect();
        let n = v.data().len();
        h.push_str(&format!(
            ":{{\"dtype\":\"{:?}\",\"shape\":[{}],\"data_offsets\":[{},{}]}}",
            v.dtype(),
            shape.join(","),
            offset,
            offset + n
        ));
        offset += n;
    }
    h.push('}');
    while (8 + h.len()) % 8 != 0 {
        h.push(' ');
    }
    let mut out = Vec::with_capacity(8 + h.len() + offset);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    for (_, v) in &views {
        out.extend_from_slice(v.data());
    }
    out
}
