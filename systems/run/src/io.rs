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

/// Opens `path` for reading only if it is a regular file (following symlinks), and returns it
/// with its length. A FIFO, a device, a socket or a folder is refused by its kind before it is
/// opened (opening a FIFO would block; reading `/dev/zero` never ends); the open itself is
/// non-blocking and the opened file is checked again, so a path swapped in between is refused
/// too. Errors start with "cannot read:" and do not name the file (callers do).
pub fn open_regular(path: &Path) -> Result<(std::fs::File, u64), String> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let kind = |t: std::fs::FileType| -> Option<&'static str> {
        if t.is_file() {
            None
        } else if t.is_dir() {
            Some("a folder")
        } else if t.is_fifo() {
            Some("a FIFO (named pipe)")
        } else if t.is_char_device() {
            Some("a character device")
        } else if t.is_block_device() {
            Some("a block device")
        } else if t.is_socket() {
            Some("a socket")
        } else {
            Some("not a regular file")
        }
    };
    let refuse = |k: &str| format!("cannot read: it is {k}, not a regular file; only regular files are read");
    let md = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?;
    if let Some(k) = kind(md.file_type()) {
        return Err(refuse(k));
    }
    let f = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK).open(path).map_err(|e| format!("cannot read: {e}"))?;
    let md = f.metadata().map_err(|e| format!("cannot read: {e}"))?;
    if let Some(k) = kind(md.file_type()) {
        return Err(refuse(k));
    }
    Ok((f, md.len()))
}

/// Reads a regular file of at most `max` bytes whole ([`open_regular`]); `what` names the
/// kind of file in the refusal ("a scene file").
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let (f, len) = open_regular(path)?;
    if len > max {
        return Err(format!("cannot read: the file is {len} bytes, more than {what} can be ({max} bytes at most)"));
    }
    let mut buf = Vec::with_capacity(len as usize);
    // One byte more than allowed, so a file that grew after the check is still refused.
    f.take(max + 1).read_to_end(&mut buf).map_err(|e| format!("cannot read: {e}"))?;
    if buf.len() as u64 > max {
        return Err(format!("cannot read: the file grew past {max} bytes while being read"));
    }
    Ok(buf)
}

/// Largest safetensors header read, bytes (the `safetensors` crate's own limit).
pub const MAX_HEADER_BYTES: u64 = 100_000_000;

/// Reads a safetensors file (demo, model, RL checkpoint) with every size checked before the
/// body is read: the file must be regular ([`open_regular`]); the 8-byte header length must fit
/// the file and [`MAX_HEADER_BYTES`]; the header is read and parsed alone, and the bytes its
/// tensors declare (shape × dtype size, overflow-checked) must be exactly what the file holds
/// after it; and the file (plus the copy that parsing it makes) must fit in the memory
/// [`crate::limits::check`] allows. Only then is the body read, so `/dev/zero`, a FIFO, a huge
/// mistaken file, a file truncated after its header and a header declaring a 100 GB tensor are
/// all refused with a message and no large allocation. Returns the whole file's bytes, for
/// `SafeTensors::deserialize` and the format's own checks. Messages of a malformed file end in
/// "truncated or corrupt?", like the parsers' own.
pub fn read_safetensors(path: &Path) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let bad = |m: String| format!("not a readable safetensors file ({m}); truncated or corrupt?");
    let (mut f, len) = open_regular(path)?;
    if len < 8 {
        return Err(bad(format!("the file holds {len} bytes, fewer than the 8 of a header length")));
    }
    let mut n8 = [0u8; 8];
    f.read_exact(&mut n8).map_err(|e| format!("cannot read: {e}"))?;
    let n = u64::from_le_bytes(n8);
    if n > MAX_HEADER_BYTES || n > len - 8 {
        return Err(bad(format!(
            "the header length field says {n} bytes, but the file holds {} after it (and at most {MAX_HEADER_BYTES} are read)",
            len - 8
        )));
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header).map_err(|e| format!("cannot read: {e}"))?;
    let meta: safetensors::tensor::Metadata = serde_json::from_slice(&header).map_err(|e| bad(format!("bad header: {e}")))?;
    let body = len - 8 - n;
    let mut declared: u64 = 0;
    let mut largest: Option<(String, u64)> = None;
    for (name, info) in meta.tensors() {
        let bytes = info
            .shape
            .iter()
            .try_fold(info.dtype.bitsize() as u64, |acc, &d| acc.checked_mul(d as u64))
            .map(|bits| bits.div_ceil(8))
            .ok_or_else(|| bad(format!("tensor `{name}` declares a shape {:?} of more than 2^64 bytes", info.shape)))?;
        declared = declared.checked_add(bytes).ok_or_else(|| bad("the tensors declare more than 2^64 bytes".into()))?;
        if largest.as_ref().is_none_or(|l| bytes > l.1) {
            largest = Some((name.clone(), bytes));
        }
    }
    if declared != body {
        let biggest = largest.map(|(n, b)| format!(", the largest `{n}` {}", crate::limits::human(b))).unwrap_or_default();
        return Err(bad(format!(
            "its header declares {declared} bytes of tensors{biggest}, but the file holds {body} bytes after the header"
        )));
    }
    crate::limits::check(&format!("reading this {} file", crate::limits::human(len)), len.saturating_mul(3), "is it the file you meant?")
        .map_err(|e| format!("cannot read: {e}"))?;
    let mut buf = Vec::with_capacity(len as usize);
    buf.extend_from_slice(&n8);
    buf.extend_from_slice(&header);
    drop(header);
    f.take(body).read_to_end(&mut buf).map_err(|e| format!("cannot read: {e}"))?;
    if buf.len() as u64 != len {
        return Err(bad(format!("the file changed while being read: {} bytes read of {len}", buf.len())));
    }
    Ok(buf)
}

/// What an existing file holds, judged from its first bytes, so that a command does not write
/// one kind of file over another (a model over a demonstration) without `--force`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A viewteach demonstration (`viewteach-demo` safetensors).
    Demo,
    /// A viewteach model.
    Model,
    /// An RL checkpoint.
    Checkpoint,
    /// A scene file (TOML with a `[scene]` table).
    Scene,
    /// A PNG image.
    Png,
    /// A GIF image.
    Gif,
    /// Comma-separated text.
    Csv,
    /// Anything else.
    Other,
}

impl FileKind {
    /// Name in messages.
    pub fn name(self) -> &'static str {
        match self {
            FileKind::Demo => "demonstration",
            FileKind::Model => "model",
            FileKind::Checkpoint => "RL checkpoint",
            FileKind::Scene => "scene file",
            FileKind::Png => "PNG image",
            FileKind::Gif => "GIF image",
            FileKind::Csv => "CSV file",
            FileKind::Other => "file of another kind",
        }
    }
}

/// The kind of the regular file at `path` from its first 64 kB, or `None` when there is
/// nothing to lose (no such file, or an empty one).
pub fn sniff(path: &Path) -> Option<FileKind> {
    use std::io::Read;
    let (f, len) = open_regular(path).ok()?;
    if len == 0 {
        return None;
    }
    let mut head = Vec::new();
    f.take(64 * 1024).read_to_end(&mut head).ok()?;
    let has = |pat: &[u8]| head.windows(pat.len()).any(|w| w == pat);
    Some(if head.starts_with(b"\x89PNG") {
        FileKind::Png
    } else if head.starts_with(b"GIF8") {
        FileKind::Gif
    } else if has(b"\"format\":\"viewteach-demo\"") {
        FileKind::Demo
    } else if has(b"\"format\":\"viewteach-model\"") {
        FileKind::Model
    } else if has(b"\"format\":\"viewteach-rl-checkpoint\"") {
        FileKind::Checkpoint
    } else if std::str::from_utf8(&head).is_ok_and(|t| t.lines().any(|l| l.trim() == "[scene]")) {
        FileKind::Scene
    } else if std::str::from_utf8(&head).is_ok_and(|t| t.lines().next().is_some_and(|l| l.contains(',') && !l.contains('\0'))) {
        FileKind::Csv
    } else {
        FileKind::Other
    })
}

/// Whether two paths name the same existing file: the same (device, inode) after following
/// symlinks, so a symlink or a hard link to a file counts as that file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// A safetensors file being written (demo, model and RL checkpoint files): named tensors and
/// string metadata, serialised by [`serialize_sorted`] so the same content gives the same bytes.
#[derive(Debug, Default)]
pub struct TensorWriter {
    tensors: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)>,
    meta: std::collections::HashMap<String, String>,
}

impl TensorWriter {
    /// An empty file.
    pub fn new() -> TensorWriter {
        TensorWriter::default()
    }

    /// Adds an f32 tensor (little-endian).
    pub fn f32s(&mut self, name: impl Into<String>, shape: Vec<usize>, v: &[f32]) -> &mut TensorWriter {
        self.tensors.push((name.into(), safetensors::Dtype::F32, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect()));
        self
    }

    /// Adds a u8 tensor.
    pub fn u8s(&mut self, name: impl Into<String>, shape: Vec<usize>, v: &[u8]) -> &mut TensorWriter {
        self.tensors.push((name.into(), safetensors::Dtype::U8, shape, v.to_vec()));
        self
    }

    /// Sets a metadata field.
    pub fn meta(&mut self, key: impl Into<String>, value: impl Into<String>) -> &mut TensorWriter {
        self.meta.insert(key.into(), value.into());
        self
    }

    /// The file's bytes; fails when a tensor's shape does not match its data.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut views = Vec::with_capacity(self.tensors.len());
        for (n, d, s, b) in &self.tensors {
            let v = safetensors::tensor::TensorView::new(*d, s.clone(), b).map_err(|e| format!("tensor `{n}`: {e}"))?;
            views.push((n.as_str(), v));
        }
        Ok(serialize_sorted(views, self.meta.clone()))
    }
}

/// A safetensors file being read: metadata by key and tensors by name with their dtype checked.
/// Every error names the field or tensor (callers prefix the file).
pub struct TensorReader<'a> {
    st: safetensors::SafeTensors<'a>,
    /// The metadata fields.
    pub meta: std::collections::HashMap<String, String>,
}

impl<'a> TensorReader<'a> {
    /// Parses `bytes`; `kind` names the expected file in the error for a file without metadata
    /// ("a viewteach model").
    pub fn parse(bytes: &'a [u8], kind: &str) -> Result<TensorReader<'a>, String> {
        use safetensors::SafeTensors;
        let st = SafeTensors::deserialize(bytes).map_err(|e| format!("not a readable safetensors file ({e}); truncated or corrupt?"))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| format!("bad header: {e}"))?;
        let meta = header.metadata().clone().ok_or_else(|| format!("no metadata header: not {kind}"))?;
        Ok(TensorReader { st, meta })
    }

    /// A metadata field that must be there.
    pub fn get(&self, key: &str) -> Result<String, String> {
        self.meta.get(key).cloned().ok_or_else(|| format!("metadata field `{key}` is missing"))
    }

    /// A numeric metadata field that must be there.
    pub fn num<T: std::str::FromStr>(&self, key: &str) -> Result<T, String> {
        self.get(key)?.parse::<T>().map_err(|_| format!("metadata `{key}` is not a number"))
    }

    /// A tensor's shape and raw little-endian bytes, which must have `dtype`.
    pub fn raw(&self, name: &str, dtype: safetensors::Dtype) -> Result<(Vec<usize>, &'a [u8]), String> {
        let v = self.st.tensor(name).map_err(|_| format!("tensor `{name}` is missing"))?;
        if v.dtype() != dtype {
            return Err(format!("tensor `{name}` has dtype {:?}, expected {dtype:?}", v.dtype()));
        }
        Ok((v.shape().to_vec(), v.data()))
    }

    /// An f32 tensor's shape and values; with `finite`, a NaN or infinity is refused.
    pub fn f32s(&self, name: &str, finite: bool) -> Result<(Vec<usize>, Vec<f32>), String> {
        let (shape, b) = self.raw(name, safetensors::Dtype::F32)?;
        let v: Vec<f32> = b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
        if finite && let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(format!("tensor `{name}` {shape:?} holds a non-finite value at flat index {i}"));
        }
        Ok((shape, v))
    }
}

/// `Err` naming tensor `name` unless its shape is `expect`.
pub fn want_shape(name: &str, got: &[usize], expect: &[usize]) -> Result<(), String> {
    if got == expect { Ok(()) } else { Err(format!("tensor `{name}` has shape {got:?}, expected {expect:?}")) }
}
