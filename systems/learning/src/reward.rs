//! The view-based reward of §VI-B: image distance (eq. 12), hand distance (eq. 13) and their
//! weighted sum (eq. 14). Plain functions.

/// Eq. (12): D_I(I₁, I₂) = Σ_j |I₁j − I₂j| / N_pixel on [0, 1]-normalised pixels, for two
/// 8-bit images: |a/255 − g/255| = |a − g|/255, so the sum is an exact integer sum of absolute
/// differences (a vectorised SAD), divided once. The result is exact up to the final rounding
/// and independent of thread count or batch composition.
pub fn image_distance(a: &[u8], goal: &[u8]) -> f32 {
    assert_eq!(a.len(), goal.len(), "image sizes");
    let mut total = 0u64;
    // u32 partial sums per 4,096-pixel chunk cannot overflow (4,096 × 255 < 2^32).
    for (ca, cg) in a.chunks(4096).zip(goal.chunks(4096)) {
        let s: u32 = ca.iter().zip(cg).map(|(&p, &g)| p.abs_diff(g) as u32).sum();
        total += s as u64;
    }
    (total as f64 / (255.0 * a.len() as f64)) as f32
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
}
