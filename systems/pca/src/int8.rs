//! The 8-bit projection: u8 pixels × i8 basis with exact i32 accumulation.
//!
//! Owns [`QuantBasis`] (the basis quantised per component and packed for VNNI) and the kernels
//! that project a batch of frames with it. The images are 8-bit already, so only the basis is
//! rounded: u_i ≈ s_i q_i with q_i ∈ [−127, 127] and s_i = max_p |u_i(p)| / 127. The score of
//! eq. (1) on [0, 1] pixels is then
//!
//! w_i = Σ_p (x_p / 255 − I_avg,p) s_i q_i(p) = (s_i / 255) · Σ_p x_p q_i(p) − s_i · Σ_p I_avg,p q_i(p),
//!
//! where the middle sum is an integer computed exactly. Integer addition is associative, so a
//! frame's scores do not depend on the batch it runs in, the thread count, the tiling, or which
//! kernel ran (AVX-512 VNNI, AVX-512 BW, AVX2 or portable): every path gives the same bits.
//!
//! The AVX-512 BW kernel (CPUs with AVX-512 but no VNNI, e.g. Skylake-SP Xeons) emulates
//! `vpdpbusd` exactly: `vpmaddubsw` sums two u8 × i8 products into a *saturating* i16, which
//! 255 · 127 · 2 would overflow, so each pixel byte is split as x = 2 (x >> 1) + (x & 1) and both
//! halves go through `vpmaddubsw` (|127 · 127 · 2| and |1 · 127 · 2| fit in i16) and `vpmaddwd`
//! (by 2 and by 1) into i32. Six instructions instead of one, measured in `viewteach bench
//! --stages pca` (README, "Speed"). The AVX2 kernel (CPUs without AVX-512, e.g. AMD Zen 3) has
//! no saturating step at all: it multiplies i16 by i16 with `vpmaddwd` (two exact products
//! into each i32 lane), on the weights widened once to i16 ([`Wide`], built on the kernel's
//! first use, twice `packed`'s bytes) and the pixels zero-extended once per run of quads, not
//! once per component block. A block of 16 components is two halves of 8 lanes; per quad and
//! half, two multiplies and two adds (the byte split of the BW kernel took four and four, and
//! measured 24 % slower in pushing's PCA stage on Zen 3, docs/experiments.md).
//!
//! Packing: quads of 4 consecutive pixels × blocks of 16 components, 64 bytes per (quad, block):
//! `packed[((q * kb + j) * 16 + l) * 4 + t]` is q_{16j+l}(4q + t). One `vpdpbusd` multiplies a
//! quad's 4 pixel bytes (broadcast) by one block and adds into 16 i32 lanes.
//!
//! Exactness needs Σ_p 255 |q_i(p)| ≤ i32::MAX; [`QuantBasis::new`] checks it (it holds for any
//! unit-norm component of up to 66,000 pixels, and for most far larger).
//!
//! **Band projection over a background.** Every rendered frame is a copy of the camera's static
//! layer (the table) with the hand and cube drawn over it, so most of its rows equal that
//! background. [`Background`] holds the background image and, per component, the prefix sums
//! P_r = Σ_{rows < r} Σ_{p in the row} bg_p q_i(p). [`QuantBasis::project_over`] finds, for each
//! frame, the first row r0 and one past the last row r1 that differ from the background (row by
//! row from the top and from the bottom) and computes
//!
//! Σ_p x_p q_i(p) = P_r0 + (P_H − P_r1) + Σ_{p in rows r0..r1} x_p q_i(p),
//!
//! running the kernels over the band's quads only (a frame equal to the background needs none).
//! Every partial value is a sum of products over a subset of the pixels, so bounded like the
//! total: the scores are the bits of the full projection, on every kernel, batch, split and
//! thread count (tested below). The band is found by comparing the frames themselves with the
//! background, so it is right whatever wrote them (the tick's render, a reset, the Python
//! environment, demonstrations). The SIMD kernels project ROWS frames at a time over the
//! *union* of the group's bands (per-frame bands measured no faster, README "Step
//! throughput"; the portable kernel goes frame by frame over each one's own band), in
//! blocks of [`BAND_BLOCK`] frames whose bands are kept on the stack. Needs a width that is a
//! multiple of 4 (rows start on whole quads); otherwise [`Background::new`] gives `None` and the
//! full projection runs. A background remembers the [`QuantBasis::fingerprint`] of the basis it
//! was summed with, and one from another basis is ignored (full projection), never misused.

use vt_camera::Rows;

/// Pixel quads per tile: 256 quads × 7 blocks × 64 B = 115 KB of basis (230 KB of the AVX2
/// kernel's i16 weights) stays in L2 while every row block of the chunk passes over it.
const TILE_QUADS: usize = 256;
/// Frames projected together by the kernel (one broadcast register each).
const ROWS: usize = 4;
/// Component blocks of 16 accumulated together (ROWS × GROUP = 16 accumulator registers).
const GROUP: usize = 4;
/// The same on AVX2, whose block is two registers (ROWS × GROUP_AVX2 × 2 = 8 accumulators and
/// 8 pixel broadcasts; the compiler spills the weights' loads to memory operands).
const GROUP_AVX2: usize = 1;
/// Quads the AVX2 kernel's zero-extended pixels hold per frame (on the stack: ROWS × 4 × this
/// u16 = 8 KB).
const WIDE_QUADS: usize = 256;
/// Frames whose bands are found before one kernel pass over the basis tiles (their bands stay on
/// the stack; the basis is streamed once per block, which costs nothing measurable next to the
/// block's arithmetic).
pub const BAND_BLOCK: usize = 64;

/// The basis rounded to i8 per component and packed for the 8-bit projection.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantBasis {
    /// Pixels per frame.
    pub n_pixel: usize,
    /// Components (N_PC).
    pub n_pc: usize,
    /// Blocks of 16 components (N_PC rounded up).
    pub kb: usize,
    /// Pixel quads (N_pixel / 4 rounded up; a short last quad is zero-padded).
    pub nq: usize,
    /// `[nq][kb][16][4]` i8 weights (see the module docs).
    pub packed: Vec<i8>,
    /// s_i / 255 per component.
    pub scale: Vec<f64>,
    /// s_i Σ_p I_avg,p q_i(p) per component.
    pub offset: Vec<f64>,
    /// A 64-bit hash of the sizes and `packed`, so that a [`Background`] summed with another
    /// basis is recognised (equal bases give equal fingerprints).
    pub fingerprint: u64,
    /// `packed` widened to i16 in the AVX2 kernel's order, made on the AVX2 kernel's first use
    /// (module docs).
    pub wide: Wide,
}

/// [`QuantBasis::packed`] as i16, laid out for `vpmaddwd` (AVX2 kernel, module docs):
/// `[nq][kb][2 halves of 8 components][2 pixel pairs][8 components][2 pixels]`. Built once, on
/// first use, from `packed`; a function of it, so it takes no part in equality.
#[derive(Debug, Clone, Default)]
pub struct Wide(std::sync::OnceLock<Vec<i16>>);

impl PartialEq for Wide {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Wide {
    /// The widened weights of `qb`, made on the first call.
    pub fn of(qb: &QuantBasis) -> &[i16] {
        qb.wide.0.get_or_init(|| {
            let mut w = vec![0i16; qb.packed.len()];
            for (qj, block) in qb.packed.chunks_exact(64).enumerate() {
                for l in 0..16 {
                    for t in 0..4 {
                        w[qj * 64 + (l / 8) * 32 + (t / 2) * 16 + (l % 8) * 2 + t % 2] = block[l * 4 + t] as i16;
                    }
                }
            }
            w
        })
    }
}

impl QuantBasis {
    /// Quantises `basis` (`[n_pixel × n_pc]` row-major) with mean image `mean`. Errors when a
    /// component's integer sum could overflow i32 (then use the f32 projection).
    pub fn new(basis: &[f32], mean: &[f32], n_pixel: usize, n_pc: usize) -> Result<Self, String> {
        assert_eq!(basis.len(), n_pixel * n_pc, "basis buffer");
        let kb = n_pc.div_ceil(16);
        let nq = n_pixel.div_ceil(4);
        let mut packed = vec![0i8; nq * kb * 64];
        let mut scale = vec![0f64; n_pc];
        let mut offset = vec![0f64; n_pc];
        for i in 0..n_pc {
            let m = (0..n_pixel).map(|p| basis[p * n_pc + i].abs() as f64).fold(0.0, f64::max);
            let s = if m > 0.0 { m / 127.0 } else { 1.0 };
            let (j, l) = (i / 16, i % 16);
            let (mut abs_sum, mut off) = (0i64, 0f64);
            for p in 0..n_pixel {
                let q = (basis[p * n_pc + i] as f64 / s).round().clamp(-127.0, 127.0) as i8;
                packed[((p / 4 * kb + j) * 16 + l) * 4 + p % 4] = q;
                abs_sum += (q as i64).abs();
                off += mean[p] as f64 * q as f64;
            }
            if abs_sum * 255 > i32::MAX as i64 {
                return Err(format!(
                    "component {i}: 255 · Σ|q| = {} exceeds the i32 range of the 8-bit projection; use pca_precision = \"f32\"",
                    abs_sum * 255
                ));
            }
            scale[i] = s / 255.0;
            offset[i] = s * off;
        }
        let fingerprint = fingerprint(&packed, n_pixel, n_pc);
        Ok(QuantBasis { n_pixel, n_pc, kb, nq, packed, scale, offset, fingerprint, wide: Wide::default() })
    }

    /// i32 accumulator lanes per frame (`kb × 16`): the scratch [`Self::project`] needs per frame.
    pub fn lanes(&self) -> usize {
        self.kb * 16
    }

    /// Factor scores of `b` 8-bit frames (`frames` is `b × n_pixel`) into `scores` (`b × n_pc`),
    /// using `acc` (`b × lanes()`) as scratch. With `split` the frames are cut into one
    /// contiguous chunk per rayon thread. Bit-identical for any batch, split or CPU.
    pub fn project(&self, frames: &[u8], b: usize, scores: &mut [f32], acc: &mut [i32], split: bool) {
        self.project_over(None, None, frames, b, scores, acc, split);
    }

    /// [`Self::project`] with the rows that equal `background` taken from its prefix sums (module
    /// docs): the same bits, at a cost proportional to the rows that differ. A background of
    /// another basis (see [`Self::fingerprint`]) or `None` gives the full projection.
    ///
    /// `rows`, when given with a background (one entry per frame), are rows outside which each
    /// frame equals the background (the renderer knows them: `vt_camera::FrameBatch::rows`);
    /// any superset of a frame's [`Background::band`] gives the same sums, so the rows are not
    /// searched for. Empty rows: the frame is the background.
    #[allow(clippy::too_many_arguments, reason = "the buffers are the caller's, as every kernel here")]
    pub fn project_over(
        &self,
        background: Option<&Background>,
        rows: Option<&[Rows]>,
        frames: &[u8],
        b: usize,
        scores: &mut [f32],
        acc: &mut [i32],
        split: bool,
    ) {
        let (p, k, lanes) = (self.n_pixel, self.n_pc, self.lanes());
        assert_eq!(frames.len(), b * p, "frames buffer");
        assert_eq!(scores.len(), b * k, "scores buffer");
        assert!(acc.len() >= b * lanes, "accumulator scratch");
        let bg = background.filter(|g| g.fingerprint == self.fingerprint && g.width * g.height == p && g.lanes == lanes);
        let rows = rows.filter(|r| r.len() == b);
        let acc = &mut acc[..b * lanes];
        let kern = kernel();
        let threads = rayon::current_num_threads();
        if split && threads > 1 && b >= 2 * ROWS {
            use rayon::prelude::*;
            let per = b.div_ceil(threads).next_multiple_of(ROWS);
            acc.par_chunks_mut(per * lanes)
                .zip(frames.par_chunks(per * p))
                .zip(scores.par_chunks_mut(per * k))
                .enumerate()
                .for_each(|(c, ((a, f), s))| self.project_chunk(kern, bg, rows.map(|r| &r[c * per..(c * per + f.len() / p)]), f, s, a));
        } else {
            self.project_chunk(kern, bg, rows, frames, scores, acc);
        }
    }

    fn project_chunk(
        &self,
        kern: Kernel,
        bg: Option<&Background>,
        hint: Option<&[Rows]>,
        frames: &[u8],
        scores: &mut [f32],
        acc: &mut [i32],
    ) {
        let (p, k, lanes) = (self.n_pixel, self.n_pc, self.lanes());
        let rows = frames.len() / p;
        let full = p / 4;
        let mut r = 0;
        while r < rows {
            let m = (rows - r).min(BAND_BLOCK);
            let (f, a) = (&frames[r * p..(r + m) * p], &mut acc[r * lanes..(r + m) * lanes]);
            // Quads [q0, q1) each frame still needs, after its accumulators start from the
            // background's sums outside those rows.
            let mut bands = [(0usize, full); BAND_BLOCK];
            match bg {
                None => a.fill(0),
                Some(bg) => {
                    let h = bg.height;
                    let mut rows_of = [(h, h); BAND_BLOCK];
                    for (t, band) in rows_of.iter_mut().enumerate().take(m) {
                        *band = match hint {
                            Some(hint) => match hint[r + t].range(h) {
                                x if x.is_empty() => (h, h),
                                x => (x.start, x.end),
                            },
                            None => bg.band(&f[t * p..(t + 1) * p]),
                        };
                    }
                    if grouped(kern) {
                        // The kernel runs ROWS frames over the same quads: each takes the union
                        // of its group's bands (a frame equal to the background included).
                        for group in rows_of[..m].chunks_mut(ROWS) {
                            let u = group.iter().filter(|b| b.0 < b.1).fold((h, 0), |u, b| (u.0.min(b.0), u.1.max(b.1)));
                            if u.0 < u.1 {
                                group.fill(u);
                            }
                        }
                    }
                    let qr = bg.width / 4;
                    for (t, &(r0, r1)) in rows_of[..m].iter().enumerate() {
                        bg.start(r0, r1, &mut a[t * lanes..(t + 1) * lanes]);
                        bands[t] = (r0 * qr, r1 * qr);
                    }
                }
            }
            self.accumulate(kern, f, a, &bands[..m]);
            r += m;
        }
        if full < self.nq {
            // The short last quad, zero-padded (never with a background: its width is a
            // multiple of 4).
            for r in 0..rows {
                let mut x = [0u8; 4];
                x[..p - 4 * full].copy_from_slice(&frames[r * p + 4 * full..(r + 1) * p]);
                quad(self, x, full, &mut acc[r * lanes..(r + 1) * lanes]);
            }
        }
        for (a, s) in acc.chunks_exact(lanes).zip(scores.chunks_exact_mut(k)) {
            self.finish(a, s);
        }
    }

    /// Adds quads `bands[t]` of every frame t of `frames` into its accumulators, on `kern` (one
    /// this CPU has). SIMD: tile by tile over the basis, so a tile stays in L2 while all frames
    /// pass over it, ROWS frames at a time when [`grouped`] (the caller gave each group one
    /// band, or empty ones); portable: frame by frame.
    fn accumulate(&self, kern: Kernel, frames: &[u8], acc: &mut [i32], bands: &[(usize, usize)]) {
        let (p, lanes) = (self.n_pixel, self.lanes());
        assert_eq!(bands.len(), frames.len() / p, "one band per frame");
        #[cfg(target_arch = "x86_64")]
        if kern != Kernel::Portable {
            let filled = || bands.iter().filter(|b| b.0 < b.1);
            let (lo, hi) = (filled().map(|b| b.0).min().unwrap_or(0), filled().map(|b| b.1).max().unwrap_or(0));
            let per_frame = !grouped(kern);
            let mut t0 = lo / TILE_QUADS * TILE_QUADS;
            while t0 < hi {
                let t1 = t0 + TILE_QUADS;
                if per_frame {
                    for (t, &(b0, b1)) in bands.iter().enumerate() {
                        let (q0, q1) = (b0.max(t0), b1.min(t1));
                        if q0 < q1 {
                            vnni::rows(self, &frames[t * p..(t + 1) * p], &mut acc[t * lanes..(t + 1) * lanes], 1, q0, q1, kern);
                        }
                    }
                } else {
                    for (g, group) in bands.chunks(ROWS).enumerate() {
                        let (r, n) = (g * ROWS, group.len());
                        debug_assert!(group.iter().all(|b| b == &group[0]), "one band per group");
                        let (q0, q1) = (group[0].0.max(t0), group[0].1.min(t1));
                        if q0 < q1 {
                            vnni::rows(self, &frames[r * p..(r + n) * p], &mut acc[r * lanes..(r + n) * lanes], n, q0, q1, kern);
                        }
                    }
                }
                t0 = t1;
            }
            return;
        }
        let _ = kern;
        for (t, &(q0, q1)) in bands.iter().enumerate() {
            portable_quads(self, &frames[t * p..(t + 1) * p], &mut acc[t * lanes..(t + 1) * lanes], q0, q1);
        }
    }

    /// Scores from one frame's integer sums: w_i = (s_i / 255) · acc_i − s_i Σ_p I_avg,p q_i(p).
    fn finish(&self, acc: &[i32], scores: &mut [f32]) {
        for (i, s) in scores.iter_mut().enumerate() {
            *s = (acc[i] as f64 * self.scale[i] - self.offset[i]) as f32;
        }
    }
}

/// The background every frame is drawn over, with the basis's integer sums of its rows: what
/// [`QuantBasis::project_over`] needs to project only the rows of a frame that differ from it
/// (module docs). Built once per (basis, background).
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// Image width, pixels (a multiple of 4).
    pub width: usize,
    /// Image height, rows.
    pub height: usize,
    /// The background's `width × height` gray levels, top row first.
    pub image: Vec<u8>,
    /// Accumulator lanes per row of `prefix` ([`QuantBasis::lanes`]).
    pub lanes: usize,
    /// `(height + 1) × lanes`: row r holds P_r = Σ_{rows < r} Σ_p bg_p q_i(p) per lane.
    pub prefix: Vec<i32>,
    /// [`QuantBasis::fingerprint`] of the basis the sums were taken with.
    pub fingerprint: u64,
}

impl Background {
    /// The prefix sums of `image` (`width` pixels per row) under `qb`; `None` when the width is
    /// not a multiple of 4 or the image is not one frame of `qb` (then project in full).
    pub fn new(qb: &QuantBasis, image: &[u8], width: usize) -> Option<Self> {
        if width == 0 || width % 4 != 0 || image.len() != qb.n_pixel || image.len() % width != 0 {
            return None;
        }
        let (height, lanes, qr) = (image.len() / width, qb.lanes(), width / 4);
        let mut prefix = vec![0i32; (height + 1) * lanes];
        // Row sums first (each row alone, on this CPU's kernel), then running totals.
        let mut row = vec![0i32; lanes];
        for r in 0..height {
            row.fill(0);
            let bands = [(r * qr, (r + 1) * qr)];
            qb.accumulate(kernel(), image, &mut row, &bands);
            let (done, next) = prefix.split_at_mut((r + 1) * lanes);
            for ((n, d), x) in next[..lanes].iter_mut().zip(&done[r * lanes..]).zip(&row) {
                *n = d + x;
            }
        }
        Some(Background { width, height, image: image.to_vec(), lanes, prefix, fingerprint: qb.fingerprint })
    }

    /// The rows `[r0, r1)` of `frame` from its first to its last row that differ from the
    /// background; `(height, height)` when none does.
    pub fn band(&self, frame: &[u8]) -> (usize, usize) {
        let w = self.width;
        let same = |r: usize| frame[r * w..(r + 1) * w] == self.image[r * w..(r + 1) * w];
        let mut r0 = 0;
        while r0 < self.height && same(r0) {
            r0 += 1;
        }
        if r0 == self.height {
            return (self.height, self.height);
        }
        let mut r1 = self.height;
        while same(r1 - 1) {
            r1 -= 1;
        }
        (r0, r1)
    }

    /// Sets a frame's accumulators to the background's sums outside rows `[r0, r1)`:
    /// P_r0 + (P_H − P_r1), each a sum over a subset of the pixels (so within the i32 range).
    fn start(&self, r0: usize, r1: usize, acc: &mut [i32]) {
        let l = self.lanes;
        let (p0, p1, ph) = (&self.prefix[r0 * l..(r0 + 1) * l], &self.prefix[r1 * l..(r1 + 1) * l], &self.prefix[self.height * l..]);
        for (((a, x0), x1), xh) in acc.iter_mut().zip(p0).zip(p1).zip(ph) {
            *a = x0 + (xh - x1);
        }
    }
}

/// FNV-1a over the sizes and the packed weights, eight bytes at a time, rotated after each
/// multiply so the high bits mix down too (a check against mix-ups, not cryptographic).
fn fingerprint(packed: &[i8], n_pixel: usize, n_pc: usize) -> u64 {
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for w in [n_pixel as u64, n_pc as u64].into_iter().chain(packed.chunks(8).map(|c| {
        let mut b = [0u8; 8];
        for (d, s) in b.iter_mut().zip(c) {
            *d = *s as u8;
        }
        u64::from_le_bytes(b)
    })) {
        h = (h ^ w).wrapping_mul(PRIME).rotate_left(29);
    }
    h
}

/// One quad of one frame into its accumulator lanes, portable.
fn quad(qb: &QuantBasis, x: [u8; 4], q: usize, acc: &mut [i32]) {
    let w = &qb.packed[q * qb.kb * 64..(q + 1) * qb.kb * 64];
    for (a, w4) in acc.iter_mut().zip(w.chunks_exact(4)) {
        *a += x[0] as i32 * w4[0] as i32 + x[1] as i32 * w4[1] as i32 + x[2] as i32 * w4[2] as i32 + x[3] as i32 * w4[3] as i32;
    }
}

/// Quads `q0..q1` of one frame, portable (the reference for the VNNI kernel, and the path on
/// CPUs without it).
fn portable_quads(qb: &QuantBasis, frame: &[u8], acc: &mut [i32], q0: usize, q1: usize) {
    for q in q0..q1 {
        let x = [frame[4 * q], frame[4 * q + 1], frame[4 * q + 2], frame[4 * q + 3]];
        if x != [0; 4] {
            quad(qb, x, q, acc);
        }
    }
}

/// Whether `kern` projects ROWS frames at a time over one band (the SIMD kernels) rather than
/// each frame over its own (portable).
/// Per-frame bands on the SIMD kernels (n = 1 calls) measured no faster than the union of each
/// group's (README, "Step throughput"), so the SIMD kernels group.
fn grouped(kern: Kernel) -> bool {
    kern != Kernel::Portable
}

/// The kernels of the 8-bit projection; all give the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// AVX-512 VNNI (`vpdpbusd`).
    Vnni,
    /// AVX-512 BW without VNNI (`vpmaddubsw` + `vpmaddwd` on split pixel bytes).
    Avx512Bw,
    /// AVX2 without AVX-512: exact i16 × i16 `vpmaddwd` on widened weights and pixels.
    Avx2,
    /// Plain Rust.
    Portable,
}

/// The kernel this CPU runs (checked once). `VT_PCA_KERNEL=portable|avx2|avx512bw|vnni` picks a
/// slower one, for tests and comparisons (a faster one than the CPU has is never used);
/// `VT_PCA_PORTABLE=1` is the older spelling of `portable`.
pub fn kernel() -> Kernel {
    use std::sync::OnceLock;
    static K: OnceLock<Kernel> = OnceLock::new();
    *K.get_or_init(|| {
        let best = best_kernel();
        let set = |v: Option<std::ffi::OsString>| v.filter(|v| !v.is_empty() && v != "0");
        let want = match set(std::env::var_os("VT_PCA_KERNEL")).as_deref().and_then(|v| v.to_str()) {
            Some("portable") => Kernel::Portable,
            Some("avx2") => Kernel::Avx2,
            Some("avx512bw") => Kernel::Avx512Bw,
            _ if set(std::env::var_os("VT_PCA_PORTABLE")).is_some() => Kernel::Portable,
            _ => best,
        };
        // Order by speed: never pick one faster than the CPU supports.
        let rank = |k: Kernel| match k {
            Kernel::Vnni => 3,
            Kernel::Avx512Bw => 2,
            Kernel::Avx2 => 1,
            Kernel::Portable => 0,
        };
        if rank(want) <= rank(best) { want } else { best }
    })
}

fn best_kernel() -> Kernel {
    #[cfg(target_arch = "x86_64")]
    {
        let bw = std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw");
        if bw && std::arch::is_x86_feature_detected!("avx512vnni") {
            return Kernel::Vnni;
        }
        if bw {
            return Kernel::Avx512Bw;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return Kernel::Avx2;
        }
    }
    Kernel::Portable
}

/// Whether this CPU runs the VNNI kernel.
pub fn vnni_available() -> bool {
    kernel() == Kernel::Vnni
}

/// Name of the kernel [`QuantBasis::project`] uses on this CPU.
pub fn kernel_name() -> &'static str {
    match kernel() {
        Kernel::Vnni => "u8×i8 AVX-512 VNNI",
        Kernel::Avx512Bw => "u8×i8 AVX-512 BW (no VNNI on this CPU)",
        Kernel::Avx2 => "u8×i8 AVX2, as i16 pairs (no AVX-512 on this CPU)",
        Kernel::Portable => "u8×i8 portable",
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "AVX-512 and AVX2 intrinsics behind runtime feature detection (module docs)")]
mod vnni {
    //! The SIMD kernels (AVX-512 VNNI, AVX-512 BW, AVX2). The only `unsafe` in the project
    //! outside FFI-free std calls: unaligned 64- and 32-byte loads and stores at offsets checked
    //! against the slice lengths below, and calls of `#[target_feature]` functions after
    //! [`super::kernel`] found the features on this CPU.
    use super::{GROUP, GROUP_AVX2, Kernel, QuantBasis, ROWS, WIDE_QUADS};
    use std::arch::x86_64::*;

    /// Calls `$f::<R, G>` for the run-time frame count `$n` (1..=4) and block count `$g` (1..=4).
    macro_rules! dispatch {
        ($f:ident, $n:expr, $g:expr, $($arg:expr),*) => {
            match ($n, $g) {
                (4, 4) => $f::<4, 4>($($arg),*),
                (4, 3) => $f::<4, 3>($($arg),*),
                (4, 2) => $f::<4, 2>($($arg),*),
                (4, 1) => $f::<4, 1>($($arg),*),
                (3, 4) => $f::<3, 4>($($arg),*),
                (3, 3) => $f::<3, 3>($($arg),*),
                (3, 2) => $f::<3, 2>($($arg),*),
                (3, 1) => $f::<3, 1>($($arg),*),
                (2, 4) => $f::<2, 4>($($arg),*),
                (2, 3) => $f::<2, 3>($($arg),*),
                (2, 2) => $f::<2, 2>($($arg),*),
                (2, 1) => $f::<2, 1>($($arg),*),
                (1, 4) => $f::<1, 4>($($arg),*),
                (1, 3) => $f::<1, 3>($($arg),*),
                (1, 2) => $f::<1, 2>($($arg),*),
                _ => $f::<1, 1>($($arg),*),
            }
        };
    }

    /// Quads `q0..q1` of `n ≤ ROWS` frames, all component blocks, into their accumulators, on
    /// `kern` (a SIMD kernel the caller checked this CPU has, through [`super::kernel`]).
    pub(super) fn rows(qb: &QuantBasis, frames: &[u8], acc: &mut [i32], n: usize, q0: usize, q1: usize, kern: Kernel) {
        assert!((1..=ROWS).contains(&n) && frames.len() == n * qb.n_pixel && acc.len() == n * qb.lanes());
        assert!(4 * q1 <= qb.n_pixel && q1 <= qb.nq && q0 <= q1);
        // AVX2 holds a block in two registers: half the blocks per pass keep R·G·2 accumulators
        // within its 16 registers.
        let group = if kern == Kernel::Avx2 { GROUP_AVX2 } else { GROUP };
        if kern == Kernel::Avx2 {
            // The AVX2 kernel reads each quad's pixels as two pairs of zero-extended i16: widen
            // the frames once per run of quads here, not once per component block in the kernel.
            let mut wide = [0u16; ROWS * 4 * WIDE_QUADS];
            let mut c0 = q0;
            while c0 < q1 {
                let c1 = (c0 + WIDE_QUADS).min(q1);
                for r in 0..n {
                    let src = &frames[r * qb.n_pixel + 4 * c0..r * qb.n_pixel + 4 * c1];
                    for (d, &x) in wide[r * 4 * WIDE_QUADS..].iter_mut().zip(src) {
                        *d = x as u16;
                    }
                }
                let mut j = 0;
                while j < qb.kb {
                    let g = (qb.kb - j).min(group);
                    // SAFETY: the CPU has AVX2 (checked by the caller through `kernel()`); the
                    // kernel reads `wide` at r·4·WIDE_QUADS + 4(q − c0) + 3 < ROWS·4·WIDE_QUADS
                    // for r < n ≤ ROWS, q < c1 ≤ c0 + WIDE_QUADS; weights and accumulator lanes
                    // as below.
                    unsafe { dispatch!(block_avx2, n, g, qb, &wide, acc, j, c0, c1) };
                    j += g;
                }
                c0 = c1;
            }
            return;
        }
        let mut j = 0;
        while j < qb.kb {
            let g = (qb.kb - j).min(group);
            // SAFETY: the CPU has the features `kern` names (avx512f/bw and vnni, or avx512f/bw;
            // checked by the caller through `kernel()`); every pointer offset the kernels
            // form is bounded by the asserts above: frame bytes r·P + 4q + 3 < n·P for
            // q < q1 ≤ P/4, weights ((q·kb + j + g')·64 + 63) < nq·kb·64, and accumulator lanes
            // (r·lanes + (j + g')·16 + 15) < n·lanes.
            unsafe {
                match kern {
                    Kernel::Vnni => dispatch!(block, n, g, qb, frames, acc, j, q0, q1),
                    Kernel::Avx512Bw => dispatch!(block_bw, n, g, qb, frames, acc, j, q0, q1),
                    Kernel::Avx2 => unreachable!("AVX2 runs above"),
                    Kernel::Portable => unreachable!("the portable kernel has no SIMD rows"),
                }
            }
            j += g;
        }
    }

    /// R frames × G component blocks: R·G accumulator registers live across the quad loop.
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[allow(clippy::needless_range_loop, reason = "register arrays indexed by row and block, unrolled")]
    unsafe fn block<const R: usize, const G: usize>(qb: &QuantBasis, frames: &[u8], acc: &mut [i32], j: usize, q0: usize, q1: usize) {
        let (p, kb, lanes) = (qb.n_pixel, qb.kb, qb.lanes());
        let fp = frames.as_ptr();
        let wp = qb.packed.as_ptr();
        let ap = acc.as_mut_ptr();
        let mut a = [[_mm512_setzero_si512(); G]; R];
        for r in 0..R {
            for g in 0..G {
                a[r][g] = unsafe { _mm512_loadu_si512(ap.add(r * lanes + (j + g) * 16) as *const __m512i) };
            }
        }
        for q in q0..q1 {
            let mut x = [_mm512_setzero_si512(); R];
            for r in 0..R {
                let v = unsafe { (fp.add(r * p + 4 * q) as *const i32).read_unaligned() };
                x[r] = _mm512_set1_epi32(v);
            }
            let base = unsafe { wp.add((q * kb + j) * 64) };
            for g in 0..G {
                let w = unsafe { _mm512_loadu_si512(base.add(g * 64) as *const __m512i) };
                for r in 0..R {
                    a[r][g] = _mm512_dpbusd_epi32(a[r][g], x[r], w);
                }
            }
        }
        for r in 0..R {
            for g in 0..G {
                unsafe { _mm512_storeu_si512(ap.add(r * lanes + (j + g) * 16) as *mut __m512i, a[r][g]) };
            }
        }
    }

    /// [`block`] without VNNI: `vpdpbusd` emulated exactly (module docs), same layout and bits.
    #[target_feature(enable = "avx512f,avx512bw")]
    #[allow(clippy::needless_range_loop, reason = "register arrays indexed by row and block, unrolled")]
    unsafe fn block_bw<const R: usize, const G: usize>(qb: &QuantBasis, frames: &[u8], acc: &mut [i32], j: usize, q0: usize, q1: usize) {
        let (p, kb, lanes) = (qb.n_pixel, qb.kb, qb.lanes());
        let fp = frames.as_ptr();
        let wp = qb.packed.as_ptr();
        let ap = acc.as_mut_ptr();
        let ones = _mm512_set1_epi16(1);
        let twos = _mm512_set1_epi16(2);
        let mut a = [[_mm512_setzero_si512(); G]; R];
        for r in 0..R {
            for g in 0..G {
                a[r][g] = unsafe { _mm512_loadu_si512(ap.add(r * lanes + (j + g) * 16) as *const __m512i) };
            }
        }
        for q in q0..q1 {
            let mut hi = [_mm512_setzero_si512(); R];
            let mut lo = [_mm512_setzero_si512(); R];
            for r in 0..R {
                let v = unsafe { (fp.add(r * p + 4 * q) as *const u32).read_unaligned() };
                // x = 2 (x >> 1) + (x & 1), byte by byte.
                hi[r] = _mm512_set1_epi32(((v >> 1) & 0x7f7f_7f7f) as i32);
                lo[r] = _mm512_set1_epi32((v & 0x0101_0101) as i32);
            }
            let base = unsafe { wp.add((q * kb + j) * 64) };
            for g in 0..G {
                let w = unsafe { _mm512_loadu_si512(base.add(g * 64) as *const __m512i) };
                for r in 0..R {
                    let h = _mm512_madd_epi16(_mm512_maddubs_epi16(hi[r], w), twos);
                    let l = _mm512_madd_epi16(_mm512_maddubs_epi16(lo[r], w), ones);
                    a[r][g] = _mm512_add_epi32(a[r][g], _mm512_add_epi32(h, l));
                }
            }
        }
        for r in 0..R {
            for g in 0..G {
                unsafe { _mm512_storeu_si512(ap.add(r * lanes + (j + g) * 16) as *mut __m512i, a[r][g]) };
            }
        }
    }

    /// [`block`] on AVX2, exactly: the weights widened to i16 ([`super::Wide`]) and the pixels
    /// zero-extended (`wide_px`: per frame r, the quads from `q0` at r · 4 · WIDE_QUADS, made by
    /// [`rows`]), so that `vpmaddwd` adds two exact products into each i32 lane (no
    /// saturating step to split around). Per quad and 8 components, two multiplies and two adds
    /// instead of the byte split's four and four. Each 16-component block is two halves of 8
    /// lanes, each half two registers of weights (pixels 0–1 and 2–3 of the quad).
    #[target_feature(enable = "avx2")]
    #[allow(clippy::needless_range_loop, reason = "register arrays indexed by row and block, unrolled")]
    unsafe fn block_avx2<const R: usize, const G: usize>(
        qb: &QuantBasis,
        wide_px: &[u16],
        acc: &mut [i32],
        j: usize,
        q0: usize,
        q1: usize,
    ) {
        let (kb, lanes) = (qb.kb, qb.lanes());
        let fp = wide_px.as_ptr();
        let wide = super::Wide::of(qb);
        assert_eq!(wide.len(), qb.packed.len(), "widened weights");
        assert!(q1 - q0 <= WIDE_QUADS && wide_px.len() >= R * 4 * WIDE_QUADS, "widened pixels");
        let wp = wide.as_ptr();
        let ap = acc.as_mut_ptr();
        let mut a = [[[_mm256_setzero_si256(); 2]; G]; R];
        for r in 0..R {
            for g in 0..G {
                for h in 0..2 {
                    a[r][g][h] = unsafe { _mm256_loadu_si256(ap.add(r * lanes + (j + g) * 16 + h * 8) as *const __m256i) };
                }
            }
        }
        for q in q0..q1 {
            let mut x01 = [_mm256_setzero_si256(); R];
            let mut x23 = [_mm256_setzero_si256(); R];
            for r in 0..R {
                // Pixels 0, 1 and 2, 3 of the quad, each a pair of zero-extended i16.
                let px = unsafe { fp.add(r * 4 * super::WIDE_QUADS + 4 * (q - q0)) };
                x01[r] = _mm256_set1_epi32(unsafe { (px as *const i32).read_unaligned() });
                x23[r] = _mm256_set1_epi32(unsafe { (px.add(2) as *const i32).read_unaligned() });
            }
            let base = unsafe { wp.add((q * kb + j) * 64) };
            for g in 0..G {
                for h in 0..2 {
                    let w01 = unsafe { _mm256_loadu_si256(base.add(g * 64 + h * 32) as *const __m256i) };
                    let w23 = unsafe { _mm256_loadu_si256(base.add(g * 64 + h * 32 + 16) as *const __m256i) };
                    for r in 0..R {
                        let s = _mm256_add_epi32(_mm256_madd_epi16(x01[r], w01), _mm256_madd_epi16(x23[r], w23));
                        a[r][g][h] = _mm256_add_epi32(a[r][g][h], s);
                    }
                }
            }
        }
        for r in 0..R {
            for g in 0..G {
                for h in 0..2 {
                    unsafe { _mm256_storeu_si256(ap.add(r * lanes + (j + g) * 16 + h * 8) as *mut __m256i, a[r][g][h]) };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Projects frames with the same arithmetic, one at a time and without tiling, for tests.
    fn project_portable(qb: &QuantBasis, frames: &[u8], scores: &mut [f32]) {
        let (p, k, lanes) = (qb.n_pixel, qb.n_pc, qb.lanes());
        let mut acc = vec![0i32; lanes];
        for (f, s) in frames.chunks_exact(p).zip(scores.chunks_exact_mut(k)) {
            acc.fill(0);
            portable_quads(qb, f, &mut acc, 0, p / 4);
            if p / 4 < qb.nq {
                let mut x = [0u8; 4];
                x[..p % 4].copy_from_slice(&f[p / 4 * 4..]);
                quad(qb, x, p / 4, &mut acc);
            }
            qb.finish(&acc, s);
        }
    }

    fn basis(n_pixel: usize, n_pc: usize) -> (Vec<f32>, Vec<f32>) {
        let b: Vec<f32> = (0..n_pixel * n_pc).map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * 0.02).collect();
        let m: Vec<f32> = (0..n_pixel).map(|p| (p % 17) as f32 / 17.0).collect();
        (b, m)
    }

    #[test]
    fn every_path_gives_the_same_bits_at_any_batch_and_split() {
        // Odd sizes: a short last quad (p % 4 = 2), a partial last block (21 components), row
        // counts that leave remainders of every size.
        for (p, k) in [(1030usize, 21usize), (4096, 100), (64, 1)] {
            let (b, m) = basis(p, k);
            let qb = QuantBasis::new(&b, &m, p, k).unwrap();
            let n = 11;
            let frames: Vec<u8> = (0..n * p).map(|i| ((i * 31 + i / 7) % 256) as u8).collect();
            let mut want = vec![0f32; n * k];
            project_portable(&qb, &frames, &mut want);
            let mut acc = vec![0i32; n * qb.lanes()];
            for split in [false, true] {
                let mut got = vec![0f32; n * k];
                qb.project(&frames, n, &mut got, &mut acc, split);
                assert_eq!(got, want, "p={p} k={k} split={split}");
            }
            for r in 0..n {
                let mut one = vec![0f32; k];
                qb.project(&frames[r * p..(r + 1) * p], 1, &mut one, &mut acc, false);
                assert_eq!(one, want[r * k..(r + 1) * k], "frame {r} alone");
            }
        }
    }

    /// Each emulating SIMD kernel (AVX-512 BW, AVX2) against the portable one on every CPU that
    /// has it, also where `project` would choose a faster one; the largest pixel and weight
    /// values are included, where an unsplit `vpmaddubsw` (BW) would saturate and i16 pair sums
    /// (AVX2) are largest.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_emulating_kernels_give_the_portable_bits() {
        let has_bw = std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw");
        let has_avx2 = std::arch::is_x86_feature_detected!("avx2");
        let kerns: Vec<Kernel> = [(Kernel::Avx512Bw, has_bw), (Kernel::Avx2, has_avx2)].into_iter().filter(|k| k.1).map(|k| k.0).collect();
        if kerns.is_empty() {
            eprintln!("neither AVX-512 BW nor AVX2 on this CPU: nothing to compare");
            return;
        }
        for (p, k) in [(1024usize, 21usize), (4096, 100), (64, 1)] {
            let (mut b, m) = basis(p, k);
            // Components of equal sign and full scale, and saturated pixels: pair sums of
            // 2 · 255 · 127 per lane.
            b.iter_mut().take(8 * k).for_each(|v| *v = 0.01);
            let qb = QuantBasis::new(&b, &m, p, k).unwrap();
            for n in 1..=ROWS {
                let mut frames: Vec<u8> = (0..n * p).map(|i| ((i * 31 + i / 7) % 256) as u8).collect();
                frames.iter_mut().step_by(p).for_each(|f| *f = 255);
                frames[..8.min(p)].iter_mut().for_each(|f| *f = 255);
                let mut want = vec![0i32; n * qb.lanes()];
                for r in 0..n {
                    portable_quads(&qb, &frames[r * p..(r + 1) * p], &mut want[r * qb.lanes()..(r + 1) * qb.lanes()], 0, p / 4);
                }
                for &kern in &kerns {
                    let mut got = vec![0i32; n * qb.lanes()];
                    vnni::rows(&qb, &frames, &mut got, n, 0, p / 4, kern);
                    assert_eq!(got, want, "{kern:?} p={p} k={k} rows={n}");
                }
            }
        }
    }

    /// A small deterministic generator for the band tests.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            self.0 >> 33
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    /// The kernels this CPU can run, slowest first.
    fn kernels() -> Vec<Kernel> {
        let mut k = vec![Kernel::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                k.push(Kernel::Avx2);
            }
            if matches!(best_kernel(), Kernel::Avx512Bw | Kernel::Vnni) {
                k.push(Kernel::Avx512Bw);
            }
            if best_kernel() == Kernel::Vnni {
                k.push(Kernel::Vnni);
            }
        }
        k
    }

    /// A background and frames drawn over it: copies that differ in row bands of every kind.
    fn banded_frames(rng: &mut Lcg, w: usize, h: usize, n: usize) -> (Vec<u8>, Vec<u8>, Vec<(usize, usize)>) {
        let p = w * h;
        let bg: Vec<u8> = (0..p).map(|_| rng.below(256) as u8).collect();
        let mut frames = Vec::with_capacity(n * p);
        let mut bands = Vec::with_capacity(n);
        for t in 0..n {
            // Identical, first row, last row, one middle row, whole frame, then random bands.
            let (r0, r1) = match t % 8 {
                0 => (h, h),
                1 => (0, 1),
                2 => (h - 1, h),
                3 => (h / 2, h / 2 + 1),
                4 => (0, h),
                _ => {
                    let a = rng.below(h);
                    (a, a + 1 + rng.below(h - a))
                }
            };
            let mut f = bg.clone();
            if r0 < r1 {
                // The band's first and last rows differ in one pixel at least, rows between
                // maybe not at all.
                for r in r0..r1 {
                    let edge = r == r0 || r == r1 - 1;
                    if edge || rng.below(2) == 0 {
                        for x in &mut f[r * w..(r + 1) * w] {
                            if rng.below(3) == 0 {
                                *x = rng.below(256) as u8;
                            }
                        }
                        let c = r * w + rng.below(w);
                        f[c] = bg[c].wrapping_add(1 + rng.below(255) as u8);
                    }
                }
            }
            frames.extend_from_slice(&f);
            bands.push((r0, r1));
        }
        (bg, frames, bands)
    }

    fn random_basis(rng: &mut Lcg, p: usize, k: usize) -> QuantBasis {
        let b: Vec<f32> = (0..p * k).map(|_| (rng.below(2001) as f32 - 1000.0) * 1e-5).collect();
        let m: Vec<f32> = (0..p).map(|_| rng.below(256) as f32 / 255.0).collect();
        QuantBasis::new(&b, &m, p, k).unwrap()
    }

    /// Runs `project_over`'s chunk on one kernel, unsplit (the split is tested through
    /// `project_over` itself, on the CPU's kernel).
    fn project_on(qb: &QuantBasis, kern: Kernel, bg: Option<&Background>, frames: &[u8], n: usize) -> Vec<f32> {
        let mut s = vec![0f32; n * qb.n_pc];
        let mut acc = vec![0i32; n * qb.lanes()];
        qb.project_chunk(kern, bg, None, frames, &mut s, &mut acc);
        s
    }

    #[test]
    fn band_projection_gives_the_full_bits_on_every_kernel_batch_and_split() {
        let mut rng = Lcg(7);
        // Square, wide and tall images; one and several component blocks, a partial last one.
        for (w, h, k) in [(64usize, 64usize, 100usize), (40, 30, 21), (256, 12, 7), (4, 9, 16)] {
            let p = w * h;
            let qb = random_basis(&mut rng, p, k);
            // More than BAND_BLOCK frames, so blocks and groups of every size occur.
            let n = BAND_BLOCK + 13;
            let (bg_img, frames, want_bands) = banded_frames(&mut rng, w, h, n);
            let bg = Background::new(&qb, &bg_img, w).expect("width is a multiple of 4");
            for (t, &(r0, r1)) in want_bands.iter().enumerate() {
                assert_eq!(bg.band(&frames[t * p..(t + 1) * p]), (r0, r1), "{w}×{h} frame {t}");
            }
            let mut want = vec![0f32; n * k];
            project_portable(&qb, &frames, &mut want);
            for kern in kernels() {
                for b in [1, 2, 3, 4, 5, 8, 11, BAND_BLOCK, n] {
                    let f = &frames[(n - b) * p..];
                    let w_b = &want[(n - b) * k..];
                    assert_eq!(project_on(&qb, kern, Some(&bg), f, b), w_b, "{w}×{h} k={k} {kern:?} batch {b}");
                    assert_eq!(project_on(&qb, kern, None, f, b), w_b, "{w}×{h} k={k} {kern:?} batch {b}, full");
                }
            }
            let mut acc = vec![0i32; n * qb.lanes()];
            for split in [false, true] {
                for b in [1, 7, 8, 33, n] {
                    let mut got = vec![0f32; b * k];
                    qb.project_over(Some(&bg), None, &frames[..b * p], b, &mut got, &mut acc, split);
                    assert_eq!(got, want[..b * k], "{w}×{h} k={k} batch {b} split={split}");
                    // Rows from the renderer: any superset of each band (here: the band grown
                    // by up to 3 rows each way, or every row) gives the same bits.
                    let hint: Vec<Rows> = want_bands[..b]
                        .iter()
                        .enumerate()
                        .map(|(t, &(r0, r1))| match t % 3 {
                            0 => Rows::all(h),
                            _ if r0 >= r1 => Rows::EMPTY,
                            g => Rows { start: r0.saturating_sub(g), end: (r1 + 3 - g).min(h) },
                        })
                        .collect();
                    qb.project_over(Some(&bg), Some(&hint), &frames[..b * p], b, &mut got, &mut acc, split);
                    assert_eq!(got, want[..b * k], "{w}×{h} k={k} batch {b} split={split}, renderer's rows");
                }
            }
        }
    }

    #[test]
    fn a_frame_differing_in_its_last_row_only_needs_the_right_prefix() {
        // One differing row at the bottom: the scores come from P_{H−1} (the rows above, from
        // the table) plus that row; an off-by-one in the prefix rows changes them.
        let mut rng = Lcg(11);
        let (w, h, k) = (32, 16, 16);
        let p = w * h;
        let qb = random_basis(&mut rng, p, k);
        let bg_img: Vec<u8> = (0..p).map(|_| 1 + rng.below(255) as u8).collect();
        let bg = Background::new(&qb, &bg_img, w).unwrap();
        let mut frame = bg_img.clone();
        frame[p - 1] = frame[p - 1].wrapping_add(100);
        assert_eq!(bg.band(&frame), (h - 1, h));
        let mut want = vec![0f32; k];
        project_portable(&qb, &frame, &mut want);
        for kern in kernels() {
            assert_eq!(project_on(&qb, kern, Some(&bg), &frame, 1), want, "{kern:?}");
        }
        // The same sums with the prefix rows shifted by one are wrong: the test can fail.
        let mut shifted = bg.clone();
        shifted.prefix.copy_within(0..h * bg.lanes, bg.lanes);
        assert_ne!(project_on(&qb, Kernel::Portable, Some(&shifted), &frame, 1), want);
        // And the background itself needs no kernel pass at all: P_H are its whole sums.
        let mut whole = vec![0f32; k];
        project_portable(&qb, &bg_img, &mut whole);
        assert_eq!(bg.band(&bg_img), (h, h));
        let mut acc = vec![0i32; qb.lanes()];
        bg.start(h, h, &mut acc);
        let mut s = vec![0f32; k];
        qb.finish(&acc, &mut s);
        assert_eq!(s, whole);
    }

    #[test]
    fn a_background_of_another_basis_or_width_is_not_used() {
        let mut rng = Lcg(3);
        let (w, h, k) = (16, 16, 5);
        let p = w * h;
        let (qa, qb) = (random_basis(&mut rng, p, k), random_basis(&mut rng, p, k));
        assert_ne!(qa.fingerprint, qb.fingerprint);
        assert_eq!(qa.fingerprint, qa.clone().fingerprint);
        let (bg_img, frames, _) = banded_frames(&mut rng, w, h, 9);
        let foreign = Background::new(&qa, &bg_img, w).unwrap();
        let mut want = vec![0f32; 9 * k];
        project_portable(&qb, &frames, &mut want);
        let mut got = vec![0f32; 9 * k];
        let mut acc = vec![0i32; 9 * qb.lanes()];
        qb.project_over(Some(&foreign), None, &frames, 9, &mut got, &mut acc, false);
        assert_eq!(got, want);
        // Rows that do not start on whole quads: no background.
        assert!(Background::new(&qb, &bg_img, 2).is_none());
        assert!(Background::new(&qb, &bg_img[1..], w).is_none());
    }

    #[test]
    fn scores_are_close_to_the_f32_projection() {
        let (p, k) = (4096, 16);
        let (b, m) = basis(p, k);
        let qb = QuantBasis::new(&b, &m, p, k).unwrap();
        let frame: Vec<u8> = (0..p).map(|i| ((i * 13) % 256) as u8).collect();
        let mut s = vec![0f32; k];
        project_portable(&qb, &frame, &mut s);
        for i in 0..k {
            let exact: f64 = (0..p).map(|q| (frame[q] as f64 / 255.0 - m[q] as f64) * b[q * k + i] as f64).sum();
            let norm: f64 = (0..p).map(|q| (frame[q] as f64 / 255.0 - m[q] as f64).abs() * b[q * k + i].abs() as f64).sum();
            assert!((s[i] as f64 - exact).abs() < 0.01 * norm, "score {i}: {} vs {exact}", s[i]);
        }
    }

    #[test]
    fn an_overflowing_basis_is_refused() {
        let p = 70_000;
        let b = vec![1.0f32; p];
        let m = vec![0.0f32; p];
        let e = QuantBasis::new(&b, &m, p, 1).unwrap_err();
        assert!(e.contains("i32"), "{e}");
    }
}
