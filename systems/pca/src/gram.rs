//! The exact Gram matrix of 8-bit images, the heavy part of eq. (1)'s fit.
//!
//! Owns [`centred_gram`]: the lower triangle of C = X Xᵀ for the images centred by their mean,
//! X = I/255 − Ī (n × N_pixel), as f64. The products of the pixel bytes are summed as integers,
//! exactly, so every kernel, CPU, thread count and summation order gives the same bits; the
//! centring is exact too, in integers ([`centred_from_raw`]), and each entry is rounded to f64
//! once. The f64 route it replaces (faer's product of the centred f64 rows, 630 MB for 1,200
//! images) rounded at every addition and took 2.2 s for 1,200 images of 256 × 256 on one
//! thread of the Zen 4 VM; this one took 0.30 s on its two threads (AVX2 kernel 0.70 s, plain
//! Rust 3.8 s), and the whole fit 1.0 s against 3.4 s (docs/experiments.md, twenty-fifth
//! session).
//!
//! Kernels (chosen as [`crate::int8::kernel`] chooses the projection's): AVX-512 VNNI
//! `vpdpbusd` on (u8 pixel) × (pixel − 128 as i8), with 128 Σ pixels added back; AVX2 (also on
//! AVX-512 CPUs without VNNI) `vpmaddwd` on the bytes widened to 16 bits; plain Rust. All
//! accumulate in 32-bit lanes over chunks short enough never to overflow, then in 64 bits.

use rayon::prelude::*;

/// Pixels per chunk: a block of rows' chunks stays in L2 while the other rows stream past it.
/// Every 32-bit lane sum over one chunk is bounded: VNNI adds at most 4 · 255 · 128 per lane and
/// step (64 bytes), CHUNK / 64 steps; the others at most 255² per byte, CHUNK / 8 bytes per lane
/// (AVX2) or CHUNK / 16 (portable): all below 2³² (unsigned) or 2³¹ (signed).
const CHUNK: usize = 16 * 1024;
/// Rows per register tile edge (a 4 × 4 tile of accumulators).
const T: usize = 4;
/// Rows of the block whose chunks stay cached while the tiles sweep the rows before it.
const BLOCK: usize = 32;

/// Raw sums of products G_ij = Σ_p x_ip x_jp for j ≤ i (lower triangle, row-major n × n; the
/// upper triangle is zero), exact in u64.
pub fn raw_gram(images: &[u8], n: usize, n_pixel: usize) -> Vec<u64> {
    assert_eq!(images.len(), n * n_pixel, "images buffer");
    let kern = crate::int8::kernel();
    // VNNI multiplies unsigned by signed bytes: the column operand is stored as x − 128.
    let shifted: Vec<u8> = if kern == crate::int8::Kernel::Vnni { images.iter().map(|&b| b ^ 0x80).collect() } else { Vec::new() };
    let blocks: Vec<usize> = (0..n.div_ceil(BLOCK)).collect();
    // Each block of rows i owns its rows of G: no two tasks write the same entry.
    let rows: Vec<Vec<u64>> = blocks
        .par_iter()
        .map(|&b| {
            let (i0, i1) = (b * BLOCK, ((b + 1) * BLOCK).min(n));
            let mut g = vec![0u64; (i1 - i0) * n];
            let mut p0 = 0;
            while p0 < n_pixel {
                let p1 = (p0 + CHUNK).min(n_pixel);
                block_chunk(kern, images, &shifted, n_pixel, i0, i1, p0, p1, &mut g);
                p0 = p1;
            }
            g
        })
        .collect();
    let mut out = Vec::with_capacity(n * n);
    rows.into_iter().for_each(|r| out.extend(r));
    out
}

/// C = X Xᵀ of the centred images X = x/255 − Ī, Ī the mean image, from the raw products G:
/// C_ij = (n² G_ij − n r_i − n r_j + Σ r) / (255² n²) with r_i = Σ_k G_ik (so Σ_p x_ip Ī_p =
/// r_i / (255² n)), the numerator exact in i128 and rounded to f64 once. Lower triangle, as
/// [`raw_gram`]'s, in a faer matrix (the upper triangle zero).
pub fn centred_from_raw(g: &[u64], n: usize) -> faer::Mat<f64> {
    let at = |i: usize, j: usize| if j <= i { g[i * n + j] } else { g[j * n + i] } as i128;
    let r: Vec<i128> = (0..n).map(|i| (0..n).map(|k| at(i, k)).sum()).collect();
    let total: i128 = r.iter().sum();
    let nn = n as i128;
    let scale = 255.0f64 * 255.0 * (n as f64) * (n as f64);
    let mut c = faer::Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..=i {
            let num = nn * nn * at(i, j) - nn * r[i] - nn * r[j] + total;
            c[(i, j)] = num as f64 / scale;
        }
    }
    c
}

/// The lower triangle of the centred images' Gram matrix (see the module docs).
pub fn centred_gram(images: &[u8], n: usize, n_pixel: usize) -> faer::Mat<f64> {
    centred_from_raw(&raw_gram(images, n, n_pixel), n)
}

/// Adds the products over pixels `p0..p1` of rows `i0..i1` with every row j ≤ i into `g`
/// (rows `i0..i1` of G).
#[allow(clippy::too_many_arguments, reason = "one chunk of one block, as raw_gram holds them")]
fn block_chunk(kern: crate::int8::Kernel, x: &[u8], shifted: &[u8], np: usize, i0: usize, i1: usize, p0: usize, p1: usize, g: &mut [u64]) {
    let n = g.len() / (i1 - i0);
    // Σ_p x_ip over the chunk, per row of the block (VNNI's correction).
    let sums: Vec<u64> = (i0..i1).map(|i| x[i * np + p0..i * np + p1].iter().map(|&b| b as u64).sum()).collect();
    let mut j0 = 0;
    while j0 < i1 {
        let j1 = (j0 + T).min(i1);
        // Tiles of rows i ≥ j0 (i0 and j0 are multiples of T; rows above hold no entry j ≤ i).
        let mut i = i0.max(j0);
        while i < i1 {
            let ie = (i + T).min(i1);
            let mut acc = [[0u64; T]; T];
            tile(kern, x, shifted, np, (i, ie, &sums[i - i0..ie - i0]), (j0, j1), (p0, p1), &mut acc);
            for a in i..ie {
                for b in j0..j1.min(a + 1) {
                    g[(a - i0) * n + b] += acc[a - i][b - j0];
                }
            }
            i = ie;
        }
        j0 = j1;
    }
}

/// The 4 × 4 (or smaller, at the edges) tile of products of rows `i..ie` with rows `j..je` over
/// pixels `p0..p1`. With VNNI the column rows are read from `shifted` (x − 128).
#[allow(clippy::too_many_arguments, reason = "a tile's rows and pixels")]
fn tile(
    kern: crate::int8::Kernel,
    x: &[u8],
    shifted: &[u8],
    np: usize,
    (i, ie, sums): (usize, usize, &[u64]),
    (j, je): (usize, usize),
    (p0, p1): (usize, usize),
    acc: &mut [[u64; T]; T],
) {
    #[cfg(target_arch = "x86_64")]
    {
        let full = ie - i == T && je - j == T;
        let len = p1 - p0;
        if full && len.is_multiple_of(64) && kern == crate::int8::Kernel::Vnni {
            simd::tile_vnni(x, shifted, np, i, j, p0, p1, acc);
            // x_i · (x_j − 128) + 128 Σ_p x_ip = x_i · x_j (wrapping: the first term may be
            // negative, the sum is not).
            for (row, &sum) in acc.iter_mut().zip(sums) {
                row.iter_mut().for_each(|a| *a = a.wrapping_add(128 * sum));
            }
            return;
        }
        if full && len.is_multiple_of(32) && kern != crate::int8::Kernel::Portable {
            simd::tile_avx2(x, np, i, j, p0, p1, acc);
            return;
        }
    }
    let _ = (kern, shifted, sums);
    for a in i..ie {
        let ra = &x[a * np + p0..a * np + p1];
        for b in j..je {
            let rb = &x[b * np + p0..b * np + p1];
            // 16 lanes of 32-bit partial sums over at most CHUNK / 16 bytes each (≤ 255² · 2¹⁰),
            // in a loop the compiler vectorises.
            let mut lanes = [0u32; 16];
            let (ca, cb) = (ra.chunks_exact(16), rb.chunks_exact(16));
            let tail: u64 = ca.remainder().iter().zip(cb.remainder()).map(|(&u, &v)| u as u64 * v as u64).sum();
            for (u, v) in ca.zip(cb) {
                for l in 0..16 {
                    lanes[l] += u[l] as u32 * v[l] as u32;
                }
            }
            acc[a - i][b - j] += tail + lanes.iter().map(|&l| l as u64).sum::<u64>();
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "AVX-512 VNNI and AVX2 intrinsics behind runtime feature detection (int8::kernel)")]
mod simd {
    //! The SIMD tiles: unaligned loads at offsets the caller bounds (`tile`: rows < n, pixels
    //! p0..p1 ≤ N_pixel with a whole number of vectors), called only after
    //! [`crate::int8::kernel`] found the features on this CPU.
    use super::T;
    use std::arch::x86_64::*;

    #[allow(clippy::too_many_arguments, reason = "a tile's rows and pixels")]
    pub(super) fn tile_vnni(x: &[u8], shifted: &[u8], np: usize, i: usize, j: usize, p0: usize, p1: usize, acc: &mut [[u64; T]; T]) {
        assert!((i + T) * np <= x.len() && (j + T) * np <= shifted.len() && p1 <= np && (p1 - p0).is_multiple_of(64));
        // SAFETY: the CPU has avx512f/bw/vnni (the caller's kernel is Vnni); every load reads
        // 64 bytes at row·np + p for p + 64 ≤ p1 ≤ np, rows < i + T or j + T, inside the slices
        // (assert above).
        unsafe { vnni(x.as_ptr(), shifted.as_ptr(), np, i, j, p0, p1, acc) }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop, reason = "a tile's rows and pixels; register arrays unrolled")]
    unsafe fn vnni(x: *const u8, s: *const u8, np: usize, i: usize, j: usize, p0: usize, p1: usize, acc: &mut [[u64; T]; T]) {
        let mut a = [[_mm512_setzero_si512(); T]; T];
        let mut p = p0;
        while p < p1 {
            let mut u = [_mm512_setzero_si512(); T];
            let mut v = [_mm512_setzero_si512(); T];
            for r in 0..T {
                u[r] = unsafe { _mm512_loadu_si512(x.add((i + r) * np + p) as *const __m512i) };
                v[r] = unsafe { _mm512_loadu_si512(s.add((j + r) * np + p) as *const __m512i) };
            }
            for r in 0..T {
                for c in 0..T {
                    a[r][c] = _mm512_dpbusd_epi32(a[r][c], u[r], v[c]);
                }
            }
            p += 64;
        }
        for r in 0..T {
            for c in 0..T {
                // Signed lane sums: x_i (x_j − 128) can be negative; their total is added to the
                // u64 with wrapping, and 128 Σ x_i later makes it the true non-negative product.
                acc[r][c] = acc[r][c].wrapping_add(_mm512_reduce_add_epi64(_mm512_add_epi64(
                    _mm512_cvtepi32_epi64(_mm512_castsi512_si256(a[r][c])),
                    _mm512_cvtepi32_epi64(_mm512_extracti64x4_epi64::<1>(a[r][c])),
                )) as u64);
            }
        }
    }

    pub(super) fn tile_avx2(x: &[u8], np: usize, i: usize, j: usize, p0: usize, p1: usize, acc: &mut [[u64; T]; T]) {
        assert!((i + T) * np <= x.len() && (j + T) * np <= x.len() && p1 <= np && (p1 - p0).is_multiple_of(32));
        assert!(std::arch::is_x86_feature_detected!("avx2"));
        // SAFETY: avx2 is present (checked above); every load reads 16 bytes at row·np + p and
        // p + 16 for p + 32 ≤ p1 ≤ np, rows < i + T or j + T, inside `x` (assert above).
        unsafe { avx2(x.as_ptr(), np, i, j, p0, p1, acc) }
    }

    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop, reason = "a tile's rows and pixels; register arrays unrolled")]
    unsafe fn avx2(x: *const u8, np: usize, i: usize, j: usize, p0: usize, p1: usize, acc: &mut [[u64; T]; T]) {
        // Bytes widened to 16 bits; vpmaddwd's pair sums (≤ 2 · 255²) fit 32-bit lanes, and the
        // lanes, unsigned, hold a chunk (≤ 2¹⁴ / 8 · 2 · 255² < 2³²).
        let mut a = [[_mm256_setzero_si256(); T]; T];
        let mut p = p0;
        while p < p1 {
            for half in 0..2 {
                let mut u = [_mm256_setzero_si256(); T];
                let mut v = [_mm256_setzero_si256(); T];
                for r in 0..T {
                    u[r] = _mm256_cvtepu8_epi16(unsafe { _mm_loadu_si128(x.add((i + r) * np + p + 16 * half) as *const __m128i) });
                    v[r] = _mm256_cvtepu8_epi16(unsafe { _mm_loadu_si128(x.add((j + r) * np + p + 16 * half) as *const __m128i) });
                }
                for r in 0..T {
                    for c in 0..T {
                        a[r][c] = _mm256_add_epi32(a[r][c], _mm256_madd_epi16(u[r], v[c]));
                    }
                }
            }
            p += 32;
        }
        for r in 0..T {
            for c in 0..T {
                let mut lanes = [0u32; 8];
                unsafe { _mm256_storeu_si256(lanes.as_mut_ptr() as *mut __m256i, a[r][c]) };
                acc[r][c] += lanes.iter().map(|&l| l as u64).sum::<u64>();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn images(n: usize, p: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        (0..n * p)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn raw_gram_is_the_exact_product_at_every_size() {
        // Sizes off the tile, block and chunk edges, with pixels of 0 and 255 among them.
        for (n, p) in [(1, 64), (3, 40), (5, 96), (37, 17 * 1024 + 96), (9, 2 * 1024 + 7)] {
            let mut x = images(n, p, 7 + n as u64);
            x[0] = 255;
            x[p - 1] = 0;
            let g = raw_gram(&x, n, p);
            for i in 0..n {
                for j in 0..n {
                    let want: u64 = if j <= i { (0..p).map(|k| x[i * p + k] as u64 * x[j * p + k] as u64).sum() } else { 0 };
                    assert_eq!(g[i * n + j], want, "n {n} p {p} entry ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn all_white_images_do_not_overflow() {
        let (n, p) = (6, 65536);
        let g = raw_gram(&vec![255u8; n * p], n, p);
        assert!(g.iter().enumerate().all(|(k, &v)| v == if k % n <= k / n { 255 * 255 * p as u64 } else { 0 }));
    }

    #[test]
    fn the_centred_gram_matches_the_f64_product_of_the_centred_rows() {
        let (n, p) = (11, 3000);
        let x = images(n, p, 99);
        let c = centred_gram(&x, n, p);
        let mean: Vec<f64> = (0..p).map(|k| (0..n).map(|i| x[i * p + k] as f64 / 255.0).sum::<f64>() / n as f64).collect();
        for i in 0..n {
            for j in 0..=i {
                let want: f64 = (0..p).map(|k| (x[i * p + k] as f64 / 255.0 - mean[k]) * (x[j * p + k] as f64 / 255.0 - mean[k])).sum();
                assert!((c[(i, j)] - want).abs() <= 1e-9 * want.abs().max(1.0), "({i}, {j}): {} vs {want}", c[(i, j)]);
            }
        }
    }
}
