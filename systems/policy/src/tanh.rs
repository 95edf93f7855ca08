//! The hidden units' activation: tanh for f32, the same bits as glibc 2.36's `tanhf` (fdlibm's
//! `s_tanhf.c` over `s_expm1f.c`, the libm the measured runs used through `f32::tanh`) for every
//! one of the 2³² inputs, eight lanes at a time.
//!
//! Why our own: `f32::tanh` calls the platform's libm, one value per call (about 22 ns on the
//! Zen 4 VM), and was half of a supervised fit's time (`perf` of `cargo bench --bench bpm`,
//! docs/experiments.md, twelfth session). A faster approximation would change every weight and
//! every measured figure; this is the same function, evaluated branch-free over a block so the
//! compiler keeps it in SIMD registers (about 6 ns per value with AVX2). It also makes the
//! network's bits independent of the platform's libm (glibc 2.41 and later, musl and macOS
//! round some values differently).
//!
//! Owns: [`tanh`] (the scalar reference, line for line the C code), [`tanh_in_place`] (a slice,
//! AVX2 when the CPU has it) and [`tanh_lanes`] (the same body for callers that compile their
//! own AVX2 version, the trainer). The blocks give the scalar function's bits: checked for
//! every input by `cargo test --release -p vt_policy -- --ignored every_f32`, both with and
//! without AVX2, and on a sample in the default tests.

// fdlibm's constants, as the bits its decimal literals round to.
const LN2_HI: f32 = f32::from_bits(0x3f31_7180); // 6.9313812256e-01
const LN2_LO: f32 = f32::from_bits(0x3717_f7d1); // 9.0580006145e-06
const INVLN2: f32 = f32::from_bits(0x3fb8_aa3b); // 1.4426950216e+00
// The scaled coefficients of expm1f's rational approximation (glibc keeps all five).
const Q1: f32 = f32::from_bits(0xbd08_8889); // -3.3333335072e-02
const Q2: f32 = f32::from_bits(0x3ad0_0d01); // 1.5873016091e-03
const Q3: f32 = f32::from_bits(0xb8a6_70cd); // -7.9365076090e-05
const Q4: f32 = f32::from_bits(0x3686_7e54); // 4.0082177293e-06
const Q5: f32 = f32::from_bits(0xb457_edbb); // -2.0109921195e-07

/// Values per block of [`tanh_lanes`].
pub const LANES: usize = 8;

/// fdlibm's `expm1f`, as glibc 2.36 compiles it (f32 arithmetic, no fused multiply-add).
fn expm1f(x0: f32) -> f32 {
    let mut x = x0;
    let xsb = x.to_bits() & 0x8000_0000;
    let hx = x.to_bits() & 0x7fff_ffff;
    if hx >= 0x4195_b844 {
        // |x| ≥ 27 ln 2
        if hx >= 0x42b1_7218 {
            if hx > 0x7f80_0000 {
                return x + x;
            }
            if hx == 0x7f80_0000 {
                return if xsb == 0 { x } else { -1.0 };
            }
            if x > f32::from_bits(0x42b1_7180) {
                // 8.8721679688e+01
                return f32::INFINITY;
            }
        }
        if xsb != 0 {
            return 1.0e-30 - 1.0;
        }
    }
    let k: i32;
    let mut c = 0.0;
    if hx > 0x3eb1_7218 {
        // |x| > ln 2 / 2: x = k ln 2 + r
        let (hi, lo);
        if hx < 0x3F85_1592 {
            (hi, lo, k) = if xsb == 0 { (x - LN2_HI, LN2_LO, 1) } else { (x + LN2_HI, -LN2_LO, -1) };
        } else {
            k = (INVLN2 * x + if xsb == 0 { 0.5 } else { -0.5 }) as i32;
            let t = k as f32;
            hi = x - t * LN2_HI;
            lo = t * LN2_LO;
        }
        x = hi - lo;
        c = (hi - x) - lo;
    } else if hx < 0x3300_0000 {
        return x;
    } else {
        k = 0;
    }
    let hfx = 0.5 * x;
    let hxs = x * hfx;
    let r1 = 1.0 + hxs * (Q1 + hxs * (Q2 + hxs * (Q3 + hxs * (Q4 + hxs * Q5))));
    let t = 3.0 - r1 * hfx;
    let mut e = hxs * ((r1 - t) / (6.0 - x * t));
    if k == 0 {
        return x - (x * e - hxs);
    }
    let twopk = f32::from_bits(0x3f80_0000i32.wrapping_add(k << 23) as u32);
    e = x * (e - c) - c;
    e -= hxs;
    if k == -1 {
        return 0.5 * (x - e) - 0.5;
    }
    if k == 1 {
        return if x < -0.25 { -2.0 * (e - (x + 0.5)) } else { 1.0 + 2.0 * (x - e) };
    }
    if k <= -2 || k > 56 {
        let y = 1.0 - (e - x);
        let y = if k == 128 { y * 2.0 * f32::from_bits(0x7f00_0000) } else { y * twopk };
        return y - 1.0;
    }
    if k < 23 {
        let t = f32::from_bits(0x3f80_0000 - (0x0100_0000u32 >> k));
        (t - (e - x)) * twopk
    } else {
        let t = f32::from_bits(((0x7f - k) << 23) as u32);
        ((x - (e + t)) + 1.0) * twopk
    }
}

/// fdlibm's `tanhf` (glibc 2.36): the scalar reference [`tanh_lanes`] reproduces.
pub fn tanh(x: f32) -> f32 {
    let jx = x.to_bits() as i32;
    let ix = jx & 0x7fff_ffff;
    if ix >= 0x7f80_0000 {
        return if jx >= 0 { 1.0 / x + 1.0 } else { 1.0 / x - 1.0 };
    }
    let z = if ix < 0x41b0_0000 {
        // |x| < 22
        if ix == 0 {
            return x;
        }
        if ix < 0x2400_0000 {
            return x * (1.0 + x);
        }
        if ix >= 0x3f80_0000 {
            1.0 - 2.0 / (expm1f(2.0 * x.abs()) + 2.0)
        } else {
            let t = expm1f(-2.0 * x.abs());
            -t / (t + 2.0)
        }
    } else {
        1.0 - 1.0e-30
    };
    if jx >= 0 { z } else { -z }
}

/// [`tanh`] of one finite value with every branch evaluated and the result selected, so that a
/// loop over lanes compiles to SIMD: the same operations on the same values as the scalar
/// code's taken branch (the untaken ones only cost time).
#[inline(always)]
fn lane(x: f32) -> f32 {
    let ix = x.to_bits() & 0x7fff_ffff;
    // |x| ≥ 22 gives ±1 below; clamped so that the reduction's conversion stays in range.
    let ax = if ix >= 0x41b0_0000 { 1.0 } else { f32::from_bits(ix) };
    let big = ix >= 0x3f80_0000;
    // expm1f's argument, |y| < 44, and its reduction y = k ln 2 + r (hi − lo).
    let y = if big { 2.0 * ax } else { -2.0 * ax };
    let hy = y.to_bits() & 0x7fff_ffff;
    let neg = y.to_bits() >> 31 != 0;
    let reduce = hy > 0x3eb1_7218;
    let near = hy < 0x3F85_1592;
    // C's float-to-int conversion truncates; |y| < 44, so `as` never saturates here, and the
    // clamp keeps that visible to the compiler's vectoriser (a saturating conversion is scalar).
    let kg = (INVLN2 * y + if neg { -0.5 } else { 0.5 }).clamp(-64.0, 64.0) as i32;
    let k = if !reduce {
        0
    } else if near {
        if neg { -1 } else { 1 }
    } else {
        kg
    };
    let kf = k as f32;
    let (hi, lo) = if !reduce {
        (y, 0.0)
    } else if near {
        if neg { (y + LN2_HI, -LN2_LO) } else { (y - LN2_HI, LN2_LO) }
    } else {
        (y - kf * LN2_HI, kf * LN2_LO)
    };
    let r = hi - lo;
    let c = (hi - r) - lo;
    let hfx = 0.5 * r;
    let hxs = r * hfx;
    let r1 = 1.0 + hxs * (Q1 + hxs * (Q2 + hxs * (Q3 + hxs * (Q4 + hxs * Q5))));
    let t = 3.0 - r1 * hfx;
    let e0 = hxs * ((r1 - t) / (6.0 - r * t));
    let e = (r * (e0 - c) - c) - hxs;
    let twopk = f32::from_bits(0x3f80_0000i32.wrapping_add(k.wrapping_shl(23)) as u32);
    let t_mid = f32::from_bits(0x3f80_0000u32.wrapping_sub(0x0100_0000u32 >> k.clamp(0, 31) as u32));
    let t_hi = f32::from_bits(0x7fi32.wrapping_sub(k).wrapping_shl(23) as u32);
    let em1 = if hy < 0x3300_0000 {
        y
    } else if k == 0 {
        r - (r * e0 - hxs)
    } else if k == -1 {
        0.5 * (r - e) - 0.5
    } else if k == 1 {
        if r < -0.25 { -2.0 * (e - (r + 0.5)) } else { 1.0 + 2.0 * (r - e) }
    } else if k <= -2 || k > 56 {
        (1.0 - (e - r)) * twopk - 1.0
    } else if k < 23 {
        (t_mid - (e - r)) * twopk
    } else {
        ((r - (e + t_hi)) + 1.0) * twopk
    };
    let z = if big { 1.0 - 2.0 / (em1 + 2.0) } else { -em1 / (em1 + 2.0) };
    // 1 − 10⁻³⁰ rounds to 1.
    let z = if ix >= 0x41b0_0000 { 1.0 } else { z };
    let z = f32::from_bits(z.to_bits() | (x.to_bits() & 0x8000_0000));
    // ±0 and |x| < 2⁻⁵⁵: x (1 + x).
    if ix < 0x2400_0000 { x * (1.0 + x) } else { z }
}

/// [`tanh`] of every value of `v`, in blocks of [`LANES`] (the tail padded to one); a block
/// holding an infinity or a NaN goes through the scalar function. Inlined into its caller, so a caller
/// compiled for AVX2 gets eight-lane code.
#[inline(always)]
pub fn tanh_lanes(v: &mut [f32]) {
    tanh_blocks::<LANES>(v)
}

/// [`tanh_lanes`] in blocks of `N` values (16 fill an AVX-512 register): the same bits for
/// every `N`, since each value's lane computes the same operations.
#[inline(always)]
pub fn tanh_blocks<const N: usize>(v: &mut [f32]) {
    let mut blocks = v.chunks_exact_mut(N);
    for b in &mut blocks {
        if b.iter().any(|x| x.to_bits() & 0x7fff_ffff >= 0x7f80_0000) {
            b.iter_mut().for_each(|x| *x = tanh(*x));
            continue;
        }
        let mut out = [0f32; N];
        for (o, x) in out.iter_mut().zip(b.iter()) {
            *o = lane(*x);
        }
        b.copy_from_slice(&out);
    }
    // The tail (100 hidden units are 12 blocks of 8 and 4) as one block padded with zeros.
    let tail = blocks.into_remainder();
    if tail.is_empty() {
        return;
    }
    if tail.iter().any(|x| x.to_bits() & 0x7fff_ffff >= 0x7f80_0000) {
        tail.iter_mut().for_each(|x| *x = tanh(*x));
        return;
    }
    let mut pad = [0f32; N];
    pad[..tail.len()].copy_from_slice(tail);
    let mut out = [0f32; N];
    for (o, x) in out.iter_mut().zip(pad.iter()) {
        *o = lane(*x);
    }
    tail.copy_from_slice(&out[..tail.len()]);
}

/// [`tanh`] of every value of `v`: [`tanh_lanes`] compiled for AVX2 when the CPU has it
/// (the same bits either way: Rust neither fuses nor reorders f32 arithmetic).
pub fn tanh_in_place(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if simd::avx2() {
        simd::tanh_avx2(v);
        return;
    }
    tanh_lanes(v)
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "a #[target_feature] function called after run-time feature detection (module docs)")]
pub(crate) mod simd {
    //! The AVX2 build of [`super::tanh_lanes`], called only after `is_x86_feature_detected`
    //! found AVX2 (the only `unsafe` here).

    /// Whether this CPU has AVX2 (cached by std).
    pub fn avx2() -> bool {
        std::is_x86_feature_detected!("avx2")
    }

    /// Whether this CPU has AVX-512F (cached by std).
    pub fn avx512() -> bool {
        std::is_x86_feature_detected!("avx512f")
    }

    /// [`super::tanh_lanes`] compiled for AVX2; call only when [`avx2`] is true.
    pub fn tanh_avx2(v: &mut [f32]) {
        assert!(avx2());
        // SAFETY: AVX2 is present (checked above).
        unsafe { inner(v) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn inner(v: &mut [f32]) {
        super::tanh_lanes(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs every test checks: the thresholds of both functions and their neighbours, the
    /// specials, and a stride over all bit patterns.
    fn sample(stride: u64) -> Vec<f32> {
        let mut v = vec![0.0, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, f32::MIN_POSITIVE, f32::MAX, f32::MIN];
        for b in [0x2400_0000u32, 0x3f80_0000, 0x41b0_0000, 0x3db1_7218, 0x3e31_7218, 0x3f05_1592, 0x3300_0000, 0x3280_0000] {
            for d in -3i64..=3 {
                let x = f32::from_bits((b as i64 + d) as u32);
                v.extend([x, -x]);
            }
        }
        v.extend((0..1u64 << 32).step_by(stride as usize).map(|b| f32::from_bits(b as u32)));
        v
    }

    fn same(a: f32, b: f32) -> bool {
        a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
    }

    fn check_blocks(xs: &[f32], f: fn(&mut [f32])) -> usize {
        let mut v = xs.to_vec();
        f(&mut v);
        xs.iter().zip(&v).filter(|(x, y)| !same(tanh(**x), **y)).count()
    }

    #[test]
    fn blocks_give_the_scalar_functions_bits() {
        let xs = sample(997);
        assert_eq!(check_blocks(&xs, tanh_lanes), 0);
        assert_eq!(check_blocks(&xs, tanh_blocks::<16>), 0);
        assert_eq!(check_blocks(&xs, tanh_in_place), 0);
        // Every tail length, padded to a block.
        for len in 1..=2 * LANES + 3 {
            for c in xs.chunks_exact(len).take(3000) {
                let mut v = c.to_vec();
                tanh_in_place(&mut v);
                assert!(c.iter().zip(&v).all(|(x, y)| same(tanh(*x), *y)), "a slice of {len}");
            }
        }
        // A NaN or an infinity in a block sends only that block to the scalar path.
        let mut v: Vec<f32> = (0..20).map(|i| i as f32 * 0.3 - 3.0).collect();
        v[9] = f32::NAN;
        let want: Vec<f32> = v.iter().map(|x| tanh(*x)).collect();
        tanh_in_place(&mut v);
        assert!(v.iter().zip(&want).all(|(a, b)| same(*a, *b)));
    }

    /// The reference is the function the earlier runs computed: glibc's `tanhf`, which
    /// `f32::tanh` calls on a GNU/Linux build (compared where the system's is fdlibm's, see
    /// [`system_tanhf_is_fdlibms`]), and its value is pinned where a close variant differs.
    #[test]
    fn the_reference_is_glibcs_fdlibm_tanhf() {
        // fdlibm's two-coefficient expm1f (FreeBSD's) gives 1.6767224e-2 here, and differs
        // from glibc 2.36 on 742 of the 2³² inputs: this pin would catch that change.
        assert_eq!(tanh(f32::from_bits(0x3c89_5eb7)).to_bits(), 0x3c89_5b6c);
        if !system_tanhf_is_fdlibms() {
            eprintln!("the system's tanhf is not fdlibm's (glibc 2.41+, musl, macOS): not compared");
        } else {
            let xs = sample(4099);
            assert_eq!(xs.iter().filter(|x| !same(tanh(**x), x.tanh())).count(), 0);
        }
    }

    trait TanhF64 {
        fn tanh_f64(self) -> f32;
    }
    impl TanhF64 for f32 {
        /// tanh rounded from f64 (correctly rounded but for values within 10⁻¹⁶ of a midpoint).
        fn tanh_f64(self) -> f32 {
            (self as f64).tanh() as f32
        }
    }

    /// Whether the platform's `tanhf` is fdlibm's (glibc before 2.41; later ones, musl and
    /// macOS round differently): it agrees with [`tanh`] at 50 inputs where [`tanh`] is not
    /// the correctly rounded value.
    fn system_tanhf_is_fdlibms() -> bool {
        let off: Vec<f32> =
            (0x3c00_0000u32..0x4100_0000).step_by(4093).map(f32::from_bits).filter(|x| tanh(*x) != x.tanh_f64()).take(50).collect();
        assert_eq!(off.len(), 50, "fdlibm's tanhf is not correctly rounded everywhere");
        off.iter().all(|x| same(tanh(*x), x.tanh()))
    }

    /// All 2³² inputs, with and without AVX2, and against the system's tanhf (171 s in release
    /// on the Zen 4 VM).
    #[test]
    #[ignore = "exhaustive: cargo test --release -p vt_policy -- --ignored every_f32"]
    fn every_f32_input_gives_the_scalar_functions_bits_and_glibcs() {
        let fdlibm = system_tanhf_is_fdlibms();
        if !fdlibm {
            eprintln!("the system's tanhf is not fdlibm's: compared with the reference only");
        }
        let mut bad = [0usize; 3];
        let mut buf = vec![0f32; 1 << 16];
        for start in (0..1u64 << 32).step_by(1 << 16) {
            let xs: Vec<f32> = (0..1u32 << 16).map(|i| f32::from_bits(start as u32 + i)).collect();
            buf.copy_from_slice(&xs);
            tanh_lanes(&mut buf);
            bad[0] += xs.iter().zip(&buf).filter(|(x, y)| !same(tanh(**x), **y)).count();
            buf.copy_from_slice(&xs);
            tanh_in_place(&mut buf);
            bad[1] += xs.iter().zip(&buf).filter(|(x, y)| !same(tanh(**x), **y)).count();
            if fdlibm {
                bad[2] += xs.iter().filter(|x| !same(tanh(**x), x.tanh())).count();
            }
        }
        assert_eq!(bad, [0, 0, 0], "portable blocks, dispatched blocks, reference against the system's (fdlibm: {fdlibm})");
    }
}
