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
//! kernel ran (AVX-512 VNNI, AVX-512 BW or portable): every path gives the same bits.
//!
//! The AVX-512 BW kernel (CPUs with AVX-512 but no VNNI, e.g. Skylake-SP Xeons) emulates
//! `vpdpbusd` exactly: `vpmaddubsw` sums two u8 × i8 products into a *saturating* i16, which
//! 255 · 127 · 2 would overflow, so each pixel byte is split as x = 2 (x >> 1) + (x & 1) and both
//! halves go through `vpmaddubsw` (|127 · 127 · 2| and |1 · 127 · 2| fit in i16) and `vpmaddwd`
//! (by 2 and by 1) into i32. Six instructions instead of one, measured in `viewteach bench
//! --stages pca` (README, "Speed").
//!
//! Packing: quads of 4 consecutive pixels × blocks of 16 components, 64 bytes per (quad, block):
//! `packed[((q * kb + j) * 16 + l) * 4 + t]` is q_{16j+l}(4q + t). One `vpdpbusd` multiplies a
//! quad's 4 pixel bytes (broadcast) by one block and adds into 16 i32 lanes.
//!
//! Exactness needs Σ_p 255 |q_i(p)| ≤ i32::MAX; [`QuantBasis::new`] checks it (it holds for any
//! unit-norm component of up to 66,000 pixels, and for most far larger).

/// Pixel quads per tile: 256 quads × 7 blocks × 64 B = 115 KB of basis stays in L2 while every
/// row block of the chunk passes over it.
const TILE_QUADS: usize = 256;
/// Frames projected together by the kernel (one broadcast register each).
const ROWS: usize = 4;
/// Component blocks of 16 accumulated together (ROWS × GROUP = 16 accumulator registers).
const GROUP: usize = 4;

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
        Ok(QuantBasis { n_pixel, n_pc, kb, nq, packed, scale, offset })
    }

    /// i32 accumulator lanes per frame (`kb × 16`): the scratch [`Self::project`] needs per frame.
    pub fn lanes(&self) -> usize {
        self.kb * 16
    }

    /// Factor scores of `b` 8-bit frames (`frames` is `b × n_pixel`) into `scores` (`b × n_pc`),
    /// using `acc` (`b × lanes()`) as scratch. With `split` the frames are cut into one
    /// contiguous chunk per rayon thread. Bit-identical for any batch, split or CPU.
    pub fn project(&self, frames: &[u8], b: usize, scores: &mut [f32], acc: &mut [i32], split: bool) {
        let (p, k, lanes) = (self.n_pixel, self.n_pc, self.lanes());
        assert_eq!(frames.len(), b * p, "frames buffer");
        assert_eq!(scores.len(), b * k, "scores buffer");
        assert!(acc.len() >= b * lanes, "accumulator scratch");
        let acc = &mut acc[..b * lanes];
        let threads = rayon::current_num_threads();
        if split && threads > 1 && b >= 2 * ROWS {
            use rayon::prelude::*;
            let per = b.div_ceil(threads).next_multiple_of(ROWS);
            acc.par_chunks_mut(per * lanes)
                .zip(frames.par_chunks(per * p))
                .zip(scores.par_chunks_mut(per * k))
                .for_each(|((a, f), s)| self.project_chunk(f, s, a));
        } else {
            self.project_chunk(frames, scores, acc);
        }
    }

    fn project_chunk(&self, frames: &[u8], scores: &mut [f32], acc: &mut [i32]) {
        let (p, k, lanes) = (self.n_pixel, self.n_pc, self.lanes());
        let rows = frames.len() / p;
        acc.fill(0);
        let full = p / 4;
        let mut done = false;
        #[cfg(target_arch = "x86_64")]
        if kernel() != Kernel::Portable {
            let bw = kernel() == Kernel::Avx512Bw;
            for q0 in (0..full).step_by(TILE_QUADS) {
                let q1 = (q0 + TILE_QUADS).min(full);
                let mut r = 0;
                while r < rows {
                    let n = (rows - r).min(ROWS);
                    vnni::rows(self, &frames[r * p..(r + n) * p], &mut acc[r * lanes..(r + n) * lanes], n, q0, q1, bw);
                    r += n;
                }
            }
            done = true;
        }
        if !done {
            for r in 0..rows {
                portable_quads(self, &frames[r * p..(r + 1) * p], &mut acc[r * lanes..(r + 1) * lanes], 0, full);
            }
        }
        if full < self.nq {
            // The short last quad, zero-padded.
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

    /// Scores from one frame's integer sums: w_i = (s_i / 255) · acc_i − s_i Σ_p I_avg,p q_i(p).
    fn finish(&self, acc: &[i32], scores: &mut [f32]) {
        for (i, s) in scores.iter_mut().enumerate() {
            *s = (acc[i] as f64 * self.scale[i] - self.offset[i]) as f32;
        }
    }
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

/// The kernels of the 8-bit projection; all give the same bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    /// AVX-512 VNNI (`vpdpbusd`).
    Vnni,
    /// AVX-512 BW without VNNI (`vpmaddubsw` + `vpmaddwd` on split pixel bytes).
    Avx512Bw,
    /// Plain Rust.
    Portable,
}

/// The kernel this CPU runs (checked once). `VT_PCA_KERNEL=portable|avx512bw|vnni` picks a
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
            Some("avx512bw") => Kernel::Avx512Bw,
            _ if set(std::env::var_os("VT_PCA_PORTABLE")).is_some() => Kernel::Portable,
            _ => best,
        };
        // Order by speed: never pick one faster than the CPU supports.
        let rank = |k: Kernel| match k {
            Kernel::Vnni => 2,
            Kernel::Avx512Bw => 1,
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
        Kernel::Portable => "u8×i8 portable",
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "AVX-512 intrinsics behind runtime feature detection (module docs)")]
mod vnni {
    //! The AVX-512 VNNI kernel. The only `unsafe` in the project outside FFI-free std calls:
    //! unaligned 64-byte loads and stores at offsets checked against the slice lengths below,
    //! and calls of `#[target_feature]` functions after [`super::vnni_available`] said yes.
    use super::{GROUP, QuantBasis, ROWS};
    use std::arch::x86_64::*;

    /// Quads `q0..q1` of `n ≤ ROWS` frames, all component blocks, into their accumulators.
    /// `bw`: the AVX-512 BW kernel instead of VNNI (the caller checked which the CPU has).
    pub(super) fn rows(qb: &QuantBasis, frames: &[u8], acc: &mut [i32], n: usize, q0: usize, q1: usize, bw: bool) {
        assert!((1..=ROWS).contains(&n) && frames.len() == n * qb.n_pixel && acc.len() == n * qb.lanes());
        assert!(4 * q1 <= qb.n_pixel && q1 <= qb.nq && q0 <= q1);
        let mut j = 0;
        while j < qb.kb {
            let g = (qb.kb - j).min(GROUP);
            // SAFETY: the CPU has avx512f/bw, and vnni unless `bw` (checked by the caller through
            // `kernel()`);
            // every pointer offset the kernel forms is bounded by the asserts above: frame bytes
            // r·P + 4q + 3 < n·P for q < q1 ≤ P/4, weights ((q·kb + j + g')·64 + 63) < nq·kb·64,
            // and accumulator lanes (r·lanes + (j + g')·16 + 15) < n·lanes.
            unsafe {
                if bw {
                    match (n, g) {
                        (4, 4) => block_bw::<4, 4>(qb, frames, acc, j, q0, q1),
                        (4, 3) => block_bw::<4, 3>(qb, frames, acc, j, q0, q1),
                        (4, 2) => block_bw::<4, 2>(qb, frames, acc, j, q0, q1),
                        (4, 1) => block_bw::<4, 1>(qb, frames, acc, j, q0, q1),
                        (3, 4) => block_bw::<3, 4>(qb, frames, acc, j, q0, q1),
                        (3, 3) => block_bw::<3, 3>(qb, frames, acc, j, q0, q1),
                        (3, 2) => block_bw::<3, 2>(qb, frames, acc, j, q0, q1),
                        (3, 1) => block_bw::<3, 1>(qb, frames, acc, j, q0, q1),
                        (2, 4) => block_bw::<2, 4>(qb, frames, acc, j, q0, q1),
                        (2, 3) => block_bw::<2, 3>(qb, frames, acc, j, q0, q1),
                        (2, 2) => block_bw::<2, 2>(qb, frames, acc, j, q0, q1),
                        (2, 1) => block_bw::<2, 1>(qb, frames, acc, j, q0, q1),
                        (1, 4) => block_bw::<1, 4>(qb, frames, acc, j, q0, q1),
                        (1, 3) => block_bw::<1, 3>(qb, frames, acc, j, q0, q1),
                        (1, 2) => block_bw::<1, 2>(qb, frames, acc, j, q0, q1),
                        _ => block_bw::<1, 1>(qb, frames, acc, j, q0, q1),
                    }
                } else {
                    match (n, g) {
                        (4, 4) => block::<4, 4>(qb, frames, acc, j, q0, q1),
                        (4, 3) => block::<4, 3>(qb, frames, acc, j, q0, q1),
                        (4, 2) => block::<4, 2>(qb, frames, acc, j, q0, q1),
                        (4, 1) => block::<4, 1>(qb, frames, acc, j, q0, q1),
                        (3, 4) => block::<3, 4>(qb, frames, acc, j, q0, q1),
                        (3, 3) => block::<3, 3>(qb, frames, acc, j, q0, q1),
                        (3, 2) => block::<3, 2>(qb, frames, acc, j, q0, q1),
                        (3, 1) => block::<3, 1>(qb, frames, acc, j, q0, q1),
                        (2, 4) => block::<2, 4>(qb, frames, acc, j, q0, q1),
                        (2, 3) => block::<2, 3>(qb, frames, acc, j, q0, q1),
                        (2, 2) => block::<2, 2>(qb, frames, acc, j, q0, q1),
                        (2, 1) => block::<2, 1>(qb, frames, acc, j, q0, q1),
                        (1, 4) => block::<1, 4>(qb, frames, acc, j, q0, q1),
                        (1, 3) => block::<1, 3>(qb, frames, acc, j, q0, q1),
                        (1, 2) => block::<1, 2>(qb, frames, acc, j, q0, q1),
                        _ => block::<1, 1>(qb, frames, acc, j, q0, q1),
                    }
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

    /// The AVX-512 BW kernel against the portable one on every CPU that has AVX-512 BW, also
    /// where `project` would choose VNNI; the largest pixel and weight values are included, where
    /// an unsplit `vpmaddubsw` would saturate.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx512_bw_kernel_gives_the_portable_bits() {
        if !(std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512bw")) {
            eprintln!("no AVX-512 BW on this CPU: nothing to compare");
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
                let mut got = vec![0i32; n * qb.lanes()];
                vnni::rows(&qb, &frames, &mut got, n, 0, p / 4, true);
                assert_eq!(got, want, "p={p} k={k} rows={n}");
            }
        }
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
