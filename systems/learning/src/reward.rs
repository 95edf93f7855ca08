//! The view-based reward of §VI-B: image distance (eq. 12), hand distance (eq. 13) and their
//! weighted sum (eq. 14). Plain functions.

/// Eq. (12): D_I(I₁, I₂) = Σ_j |I₁j − I₂j| / N_pixel on [0, 1]-normalised pixels, for two
/// 8-bit images: |a/255 − g/255| = |a − g|/255, so the sum is an exact integer sum of absolute
/// differences (a vectorised SAD), divided once. The result is exact up to the final rounding
/// and independent of thread count or batch composition.
pub fn image_distance(a: &[u8], goal: &[u8]) -> f32 {
    assert_eq!(a.len(), goal.len(), "image sizes");
    (sad(a, goal) as f64 / (255.0 * a.len() as f64)) as f32
}

/// Running totals of the goal image's distance from the camera's static layer, row by row:
/// `prefix[r]` = Σ over rows < r of Σ_j |layer_j − goal_j| (`height + 1` entries, `width`
/// pixels a row), over the pixels where `keep` is 0xFF if given ([`masked_sad`]). With them,
/// [`image_distance_over`] and [`band_sad`] need only a frame's drawn rows.
pub fn row_prefix_where(layer: &[u8], goal: &[u8], keep: Option<&[u8]>, width: usize, prefix: &mut Vec<u64>) {
    assert_eq!(layer.len(), goal.len(), "image sizes");
    prefix.clear();
    prefix.push(0);
    let mut total = 0;
    for (r, (l, g)) in layer.chunks(width).zip(goal.chunks(width)).enumerate() {
        total += match keep {
            Some(k) => masked_sad(l, g, &k[r * width..r * width + l.len()]),
            None => sad(l, g),
        };
        prefix.push(total);
    }
}

/// [`row_prefix_where`] over every pixel.
pub fn row_prefix(layer: &[u8], goal: &[u8], width: usize, prefix: &mut Vec<u64>) {
    row_prefix_where(layer, goal, None, width, prefix);
}

/// Σ |a − goal| (over the pixels where `keep` is 0xFF if given) for a frame `a` that equals
/// the static layer outside `rows` (the renderer's `vt_camera::FrameBatch::rows`): those rows
/// are compared, the others come from `prefix` ([`row_prefix_where`] of the same layer, goal
/// and keep). The same integer sum as over the whole frame (tested).
pub fn band_sad(a: &[u8], goal: &[u8], keep: Option<&[u8]>, rows: std::ops::Range<usize>, prefix: &[u64]) -> u64 {
    assert_eq!(a.len(), goal.len(), "image sizes");
    let h = prefix.len() - 1;
    let w = a.len() / h;
    let (r0, r1) = if rows.is_empty() { (h, h) } else { (rows.start.min(h), rows.end.min(h)) };
    let band = r0 * w..r1 * w;
    let drawn = match keep {
        Some(k) => masked_sad(&a[band.clone()], &goal[band.clone()], &k[band]),
        None => sad(&a[band.clone()], &goal[band]),
    };
    prefix[r0] + (prefix[h] - prefix[r1]) + drawn
}

/// Eq. (12)'s D_I(a, goal) for a frame `a` that equals the static layer outside `rows`
/// ([`band_sad`] with `prefix` from [`row_prefix`]): the same integer sum as
/// [`image_distance`], so the same bits (tested).
pub fn image_distance_over(a: &[u8], goal: &[u8], rows: std::ops::Range<usize>, prefix: &[u64]) -> f32 {
    (band_sad(a, goal, None, rows, prefix) as f64 / (255.0 * a.len() as f64)) as f32
}

/// Σ_j |a_j − b_j| over two equal-length 8-bit slices, exactly. Written so that the compiler
/// vectorises it on the baseline x86-64 target (SSE2): |a − b| as u8 (max − min), summed in
/// 32 u16 lanes for at most 256 blocks of 32 (256 × 255 < 2¹⁶), then widened. The previous
/// `map(abs_diff as u32).sum()` compiled to 4 bytes per step (measured 9.9 µs against 4.0 µs
/// per 256 × 256 image, 2026-12-21, Zen 4 VM).
pub fn sad(a: &[u8], b: &[u8]) -> u64 {
    assert_eq!(a.len(), b.len(), "slice lengths");
    blocked_sad(a, b, |_| None)
}

/// [`sad`] over the pixels where `keep` is 0xFF (`keep` holds 0x00 or 0xFF): the hand-masked
/// goal check's D_I ([`crate::masked`]).
pub fn masked_sad(a: &[u8], b: &[u8], keep: &[u8]) -> u64 {
    assert!(a.len() == b.len() && a.len() == keep.len(), "slice lengths");
    blocked_sad(a, b, |range| Some(&keep[range]))
}

/// The one blocked loop of [`sad`] and [`masked_sad`]: `keep_of(range)` gives the mask of the
/// pixels `range` (taken once per group, so the inner loop has no branch).
#[inline(always)]
fn blocked_sad<'k>(a: &[u8], b: &[u8], keep_of: impl Fn(std::ops::Range<usize>) -> Option<&'k [u8]>) -> u64 {
    const LANES: usize = 32;
    const GROUP: usize = 256 * LANES;
    let mut total = 0u64;
    for (gi, (ga, gb)) in a.chunks(GROUP).zip(b.chunks(GROUP)).enumerate() {
        let mut acc = [0u16; LANES];
        let (xa, xb) = (ga.chunks_exact(LANES), gb.chunks_exact(LANES));
        let (ra, rb) = (xa.remainder(), xb.remainder());
        match keep_of(gi * GROUP..gi * GROUP + ga.len()) {
            None => {
                for (x, y) in xa.zip(xb) {
                    for i in 0..LANES {
                        acc[i] += x[i].abs_diff(y[i]) as u16;
                    }
                }
                total += ra.iter().zip(rb).map(|(&p, &g)| p.abs_diff(g) as u64).sum::<u64>();
            }
            Some(gk) => {
                let xk = gk.chunks_exact(LANES);
                let rk = xk.remainder();
                for ((x, y), k) in xa.zip(xb).zip(xk) {
                    for i in 0..LANES {
                        acc[i] += (x[i].abs_diff(y[i]) & k[i]) as u16;
                    }
                }
                total += ra.iter().zip(rb).zip(rk).map(|((&p, &g), &k)| (p.abs_diff(g) & k) as u64).sum::<u64>();
            }
        }
        total += acc.iter().map(|&v| v as u64).sum::<u64>();
    }
    total
}

/// Eq. (13): D_H(x, x_G) = √((x − x_G)² + (y − y_G)² + (z − z_G)²), metres.
pub fn hand_distance(hand: [f32; 3], goal: [f32; 3]) -> f32 {
    let d = [hand[0] - goal[0], hand[1] - goal[1], hand[2] - goal[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Eq. (14): r_t = −α_I D_I(I, I_G) − α_H D_H(x, x_G).
pub fn reward(alpha_i: f32, alpha_h: f32, d_i: f32, d_h: f32) -> f32 {
    -alpha_i * d_i - alpha_h * d_h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_and_reward_by_hand() {
        // Two pixels: |255 − 0| + |0 − 255| = 510 → D_I = 510 / (255 · 2) = 1; and
        // |255 − 51| + |0 − 51| = 255 → 0.5.
        assert_eq!(image_distance(&[255, 0], &[0, 255]), 1.0);
        assert_eq!(image_distance(&[255, 0], &[51, 51]), 0.5);
        assert!((hand_distance([1.0, 2.0, 2.0], [0.0, 0.0, 0.0]) - 3.0).abs() < 1e-6);
        // Eq. 14: −1.0·0.5 − 0.1·3 = −0.8.
        assert!((reward(1.0, 0.1, 0.5, 3.0) - -0.8).abs() < 1e-6);
    }

    #[test]
    fn distance_over_the_drawn_rows_is_the_full_distance() {
        let (w, h) = (16usize, 12usize);
        let mut s = 9u32;
        let mut next = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 24) as u8
        };
        let layer: Vec<u8> = (0..w * h).map(|_| next()).collect();
        let goal: Vec<u8> = (0..w * h).map(|_| next()).collect();
        let mut prefix = Vec::new();
        row_prefix(&layer, &goal, w, &mut prefix);
        assert_eq!(prefix.len(), h + 1);
        for (r0, r1) in [(0, h), (3, 7), (0, 1), (11, 12), (5, 5), (usize::MAX, 0)] {
            // The frame: the layer, with other pixels inside the drawn rows.
            let mut a = layer.clone();
            if r0 < r1 {
                for p in &mut a[r0 * w..r1 * w] {
                    *p = next();
                }
            }
            assert_eq!(image_distance_over(&a, &goal, r0..r1, &prefix).to_bits(), image_distance(&a, &goal).to_bits(), "rows {r0}..{r1}");
        }
    }

    #[test]
    fn sad_is_the_plain_sum_at_every_length_and_extreme() {
        let mut s = 1u32;
        let mut next = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 24) as u8
        };
        let a: Vec<u8> = (0..70_000).map(|_| next()).collect();
        let b: Vec<u8> = (0..70_000).map(|_| next()).collect();
        let plain = |a: &[u8], b: &[u8]| a.iter().zip(b).map(|(&x, &y)| x.abs_diff(y) as u64).sum::<u64>();
        for n in [0, 1, 31, 32, 33, 8191, 8192, 8193, 65_536, 70_000] {
            assert_eq!(sad(&a[..n], &b[..n]), plain(&a[..n], &b[..n]), "length {n}");
        }
        // Every lane at its maximum for whole groups: 255 per pixel, no u16 overflow.
        let (hi, lo) = (vec![255u8; 65_536 + 7], vec![0u8; 65_536 + 7]);
        assert_eq!(sad(&hi, &lo), 255 * (65_536 + 7));
        assert_eq!(sad(&lo, &hi), 255 * (65_536 + 7));
    }
}
