//! Minibatch Adam for the network of Fig. 4: the engine's optional fit of large training sets
//! (`[learning] fit = "adam"` for every supervised fit, `vsil_fit = "adam"` for distill's
//! alone: pick-and-place's default), beside the paper's per-sample BPM
//! ([`crate::mlp::Trainer`], §V, eqs. 2–3's fit), which stays the default of `train` and of
//! every RL retraining.
//!
//! Why: `rl --algo vsil`'s `distill` fits thousands of rows (the demonstrations and every goal
//! episode a learner kept) for 3,000 epochs; per-sample BPM touches every weight and its
//! velocity once per row, and those fits were most of pick-and-place's wall time
//! (docs/experiments.md). A minibatch computes each batch's gradient with every sum running
//! over the batch in SIMD lanes and updates the weights once per batch; Adam (Kingma & Ba
//! 2015) scales each weight's step by its own gradient size, so one learning rate fits sets of
//! any size. Per epoch it is about as fast as BPM (`cargo bench --bench bpm`); what it saves is
//! epochs: 500 fit distill's sets about as well as BPM's 3,000 (docs/experiments.md,
//! twenty-first session).
//!
//! Owns: [`AdamConfig`] and [`AdamTrainer`] (moments, step count and the batch buffers: plain
//! data over caller-owned networks and sets). Same bits on every CPU: no fused multiply-add,
//! every sum in a fixed order ([`sum`]'s 16 lanes, then the lanes in order), the hidden units'
//! tanh [`crate::tanh`]'s; one fit runs on one thread, so thread counts cannot change it.
//!
//! Loss: ½‖out − target‖² per row as BPM's, its gradient averaged over the batch.

use rand::Rng;

use crate::mlp::{Mlp, TrainSet, shuffle, transpose};

/// Adam's settings (`[learning] fit = "adam"`, `adam_rate`, `adam_batch`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Step size α. Default [`AdamConfig::DEFAULT`]'s 0.001 (Kingma & Ba's).
    pub rate: f32,
    /// Rows per batch: 16, 32 or 64 (the kernel is compiled for each). Default 32.
    pub batch: usize,
}

impl AdamConfig {
    /// α 0.001 and 32 rows per batch.
    pub const DEFAULT: AdamConfig = AdamConfig { rate: 1e-3, batch: 32 };
    /// β₁, β₂ and ε of Kingma & Ba.
    pub const BETA1: f32 = 0.9;
    /// See [`AdamConfig::BETA1`].
    pub const BETA2: f32 = 0.999;
    /// See [`AdamConfig::BETA1`].
    pub const EPS: f32 = 1e-8;

    /// Checks the values; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(self.rate.is_finite() && self.rate > 0.0 && self.rate < 1.0) {
            return Err(("learning.adam_rate".into(), format!("must be in (0, 1), got {}", self.rate)));
        }
        if ![16, 32, 64].contains(&self.batch) {
            return Err(("learning.adam_batch".into(), format!("must be 16, 32 or 64, got {}", self.batch)));
        }
        Ok(())
    }
}

/// Σ a_k over a slice in a fixed order on every CPU: sixteen partial sums (lane k mod 16, each
/// in order of k), then the lanes added in order. Every gradient sum over a batch takes this
/// order.
#[inline(always)]
fn sum(a: &[f32]) -> f32 {
    const L: usize = 16;
    let mut acc = [0f32; L];
    let c = a.chunks_exact(L);
    let r = c.remainder();
    for x in c {
        for l in 0..L {
            acc[l] += x[l];
        }
    }
    for (l, x) in r.iter().enumerate() {
        acc[l] += x;
    }
    acc.iter().fold(0.0, |s, v| s + v)
}

/// One Adam step of `p` with gradient `g` and moments `m`, `v`: m ← β₁m + (1−β₁)g,
/// v ← β₂v + (1−β₂)g², p ← p − α_t m / (√v + ε), α_t the bias-corrected step.
#[inline(always)]
fn adam_step(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], step: f32) {
    let (b1, b2) = (AdamConfig::BETA1, AdamConfig::BETA2);
    for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        *m = b1 * *m + (1.0 - b1) * g;
        *v = b2 * *v + (1.0 - b2) * (g * g);
        *p -= step * *m / (v.sqrt() + AdamConfig::EPS);
    }
}

/// `out[h] = inv · Σ_b c[b] · m[b·nh + h]` for every hidden unit h, each sum in [`sum`]'s
/// order: lane l = b mod 16 adds its rows in order of b from 0.0, then the lanes in order from
/// 0.0 (the order of [`sum`] and of the reference fit's dot products, so the same bits). One
/// pass over the units per lane, the lane's B/16 rows summed in registers and added to `out`
/// at once: the earlier form filled a lane buffer, added each row into it and then the buffer
/// into `out`, three passes through memory per lane (`cargo bench --bench bpm`).
#[inline(always)]
fn column_sums<const B: usize>(c: &[f32], m: &[f32], nh: usize, out: &mut [f32], inv: f32) {
    const L: usize = 16;
    let out = &mut out[..nh];
    out.fill(0.0);
    for l in 0..L.min(B) {
        match B / L {
            1 => {
                let (c0, r0) = (c[l], &m[l * nh..(l + 1) * nh]);
                for (o, x0) in out.iter_mut().zip(r0) {
                    *o += 0.0 + c0 * x0;
                }
            }
            2 => {
                let (c0, r0) = (c[l], &m[l * nh..(l + 1) * nh]);
                let (c1, r1) = (c[l + L], &m[(l + L) * nh..(l + L + 1) * nh]);
                for ((o, x0), x1) in out.iter_mut().zip(r0).zip(r1) {
                    *o += (0.0 + c0 * x0) + c1 * x1;
                }
            }
            4 => {
                let (c0, r0) = (c[l], &m[l * nh..(l + 1) * nh]);
                let (c1, r1) = (c[l + L], &m[(l + L) * nh..(l + L + 1) * nh]);
                let (c2, r2) = (c[l + 2 * L], &m[(l + 2 * L) * nh..(l + 2 * L + 1) * nh]);
                let (c3, r3) = (c[l + 3 * L], &m[(l + 3 * L) * nh..(l + 3 * L + 1) * nh]);
                for ((((o, x0), x1), x2), x3) in out.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
                    *o += (((0.0 + c0 * x0) + c1 * x1) + c2 * x2) + c3 * x3;
                }
            }
            _ => unreachable!("AdamConfig::validate allows 16, 32 and 64 rows"),
        }
    }
    out.iter_mut().for_each(|o| *o *= inv);
}

/// Minibatch Adam's state over one network: the first and second moments of each tensor, the
/// step count, the shuffle order and the batch buffers.
#[derive(Debug, Clone)]
pub struct AdamTrainer {
    cfg: AdamConfig,
    m: [Vec<f32>; 4],
    v: [Vec<f32>; 4],
    g: [Vec<f32>; 4],
    /// Steps taken (for the bias correction).
    pub steps: u64,
    order: Vec<usize>,
    /// `w1` transposed to `[n_in × n_hidden]` during [`AdamTrainer::train`]; its moments and
    /// gradient (`m[0]`, `v[0]`, `g[0]`) are always kept in that layout.
    w1t: Vec<f32>,
    /// The batch's inputs by input, `[n_in × B]` (rows past the batch's end zero).
    xt: Vec<f32>,
    /// Hidden activations by unit `[n_hidden × B]` and by row `[B × n_hidden]`.
    ht: Vec<f32>,
    hb: Vec<f32>,
    /// The hidden units' errors by row, `[B × n_hidden]`.
    dhb: Vec<f32>,
    /// Output errors by output, `[n_out × B]` (zero past the batch's end).
    et: Vec<f32>,
}

impl AdamTrainer {
    /// A trainer for `net` with zero moments.
    pub fn new(net: &Mlp, cfg: AdamConfig) -> Self {
        let zeros = || [vec![0.0; net.w1.len()], vec![0.0; net.b1.len()], vec![0.0; net.w2.len()], vec![0.0; net.b2.len()]];
        AdamTrainer {
            cfg,
            m: zeros(),
            v: zeros(),
            g: zeros(),
            steps: 0,
            order: Vec::new(),
            w1t: Vec::new(),
            xt: Vec::new(),
            ht: Vec::new(),
            hb: Vec::new(),
            dhb: Vec::new(),
            et: Vec::new(),
        }
    }

    /// `epochs` passes over `data` in batches of [`AdamConfig::batch`] rows, in an order
    /// shuffled by `rng` each epoch (the last batch of an epoch may be smaller). Returns the
    /// mean per-row loss ½‖out − target‖² of each epoch (as [`crate::mlp::Trainer::train`]);
    /// a non-finite loss stops training and is returned as the last entry.
    pub fn train(&mut self, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if crate::tanh::simd::avx512() {
            return simd::train512(self, net, data, epochs, rng);
        }
        #[cfg(target_arch = "x86_64")]
        if crate::tanh::simd::avx2() {
            return simd::train(self, net, data, epochs, rng);
        }
        self.train_body(net, data, epochs, rng)
    }

    #[inline(always)]
    fn train_body(&mut self, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        let n = data.len();
        let mut curve = Vec::with_capacity(epochs);
        if n == 0 {
            return curve;
        }
        self.order.clear();
        self.order.extend(0..n);
        transpose(&net.w1, net.n_hidden, net.n_in, &mut self.w1t);
        let bsz = self.cfg.batch;
        for _ in 0..epochs {
            shuffle(&mut self.order, rng);
            let mut total = 0.0f64;
            for start in (0..n).step_by(bsz) {
                let end = (start + bsz).min(n);
                total += match bsz {
                    16 => self.batch::<16>(net, data, start, end),
                    32 => self.batch::<32>(net, data, start, end),
                    64 => self.batch::<64>(net, data, start, end),
                    _ => unreachable!("AdamConfig::validate allows 16, 32 and 64 rows"),
                } as f64;
            }
            let mean = (total / n as f64) as f32;
            curve.push(mean);
            if !mean.is_finite() {
                break;
            }
        }
        let mut w1 = std::mem::take(&mut net.w1);
        transpose(&self.w1t, net.n_in, net.n_hidden, &mut w1);
        net.w1 = w1;
        curve
    }

    /// The batch of `order[start..end]` (at most `B` rows, padded with zero rows): forward,
    /// gradient averaged over its rows, one Adam step. Returns the batch's summed loss.
    ///
    /// Every sum has one order, whichever loop computes it: a hidden unit's or an output's
    /// over its inputs in order from −0.0 (as [`Mlp::forward`]); a gradient's over the batch
    /// as [`sum`] takes it (lane b mod 16 in order of b, then the lanes in order),
    /// computed for all hidden units side by side. The padding adds exact zeros to partial
    /// sums that are never −0.0, so it changes no bit.
    #[inline(always)]
    fn batch<const B: usize>(&mut self, net: &mut Mlp, data: &TrainSet, start: usize, end: usize) -> f32 {
        let (ni, nh, no, nb) = (net.n_in, net.n_hidden, net.n_out, end - start);
        let rows = &self.order[start..end];
        self.xt.clear();
        self.xt.resize(ni * B, 0.0);
        self.ht.resize(nh * B, 0.0);
        self.hb.resize(B * nh, 0.0);
        self.dhb.resize(B * nh, 0.0);
        self.et.resize(no * B, 0.0);
        for (b, &r) in rows.iter().enumerate() {
            for (i, &x) in data.inputs[r * ni..(r + 1) * ni].iter().enumerate() {
                self.xt[i * B + b] = x;
            }
        }
        // Forward: h = tanh(W₁x + b₁), out = W₂h + b₂, the batch's rows side by side.
        for h in 0..nh {
            let mut acc = [-0.0f32; B];
            for (i, x) in self.xt.chunks_exact(B).enumerate() {
                let w = self.w1t[i * nh + h];
                for (a, x) in acc.iter_mut().zip(x) {
                    *a += w * x;
                }
            }
            let bias = net.b1[h];
            acc.iter_mut().for_each(|a| *a += bias);
            self.ht[h * B..(h + 1) * B].copy_from_slice(&acc);
        }
        crate::tanh::tanh_blocks::<16>(&mut self.ht);
        for h in 0..nh {
            for b in 0..B {
                self.hb[b * nh + h] = self.ht[h * B + b];
            }
        }
        let mut loss = 0.0;
        for o in 0..no {
            let mut acc = [-0.0f32; B];
            for (h, hv) in self.ht.chunks_exact(B).enumerate() {
                let w = net.w2[o * nh + h];
                for (a, hv) in acc.iter_mut().zip(hv) {
                    *a += w * hv;
                }
            }
            for (l, a) in acc.iter_mut().enumerate() {
                if l < nb {
                    *a += net.b2[o] - data.targets[rows[l] * no + o];
                    loss += 0.5 * *a * *a;
                } else {
                    *a = 0.0;
                }
            }
            self.et[o * B..(o + 1) * B].copy_from_slice(&acc);
        }
        // Backward, averaged over the batch: every gradient a column sum over the batch's rows
        // in sum's order ([`column_sums`]).
        let inv = 1.0 / nb as f32;
        let [gw1t, gb1, gw2, gb2] = &mut self.g;
        for o in 0..no {
            let e = &self.et[o * B..(o + 1) * B];
            gb2[o] = sum(e) * inv;
            column_sums::<B>(e, &self.hb, nh, &mut gw2[o * nh..(o + 1) * nh], inv);
        }
        for b in 0..B {
            let d = &mut self.dhb[b * nh..(b + 1) * nh];
            d.fill(0.0);
            for o in 0..no {
                let ev = self.et[o * B + b];
                for (dv, w) in d.iter_mut().zip(&net.w2[o * nh..(o + 1) * nh]) {
                    *dv += w * ev;
                }
            }
            for (dv, hv) in d.iter_mut().zip(&self.hb[b * nh..(b + 1) * nh]) {
                *dv *= 1.0 - hv * hv;
            }
        }
        // Σ_b d_bh is Σ_b 1·d_bh: multiplying by 1 changes no bit.
        column_sums::<B>(&[1.0; B], &self.dhb, nh, gb1, inv);
        for i in 0..ni {
            column_sums::<B>(&self.xt[i * B..(i + 1) * B], &self.dhb, nh, &mut gw1t[i * nh..(i + 1) * nh], inv);
        }
        // One Adam step with the bias-corrected rate α √(1 − β₂ᵗ) / (1 − β₁ᵗ).
        self.steps += 1;
        let t = self.steps.min(i32::MAX as u64) as i32;
        let corr = (1.0 - (AdamConfig::BETA2 as f64).powi(t)).sqrt() / (1.0 - (AdamConfig::BETA1 as f64).powi(t));
        let step = (self.cfg.rate as f64 * corr) as f32;
        let params = [&mut self.w1t, &mut net.b1, &mut net.w2, &mut net.b2];
        for (k, p) in params.into_iter().enumerate() {
            adam_step(p, &self.g[k], &mut self.m[k], &mut self.v[k], step);
        }
        loss
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "a #[target_feature] function called after run-time feature detection")]
mod simd {
    //! [`AdamTrainer::train`]'s loop compiled for AVX2, called only after
    //! [`crate::tanh::simd::avx2`] found it (the only `unsafe` here).
    use super::*;

    pub(super) fn train(tr: &mut AdamTrainer, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        assert!(crate::tanh::simd::avx2());
        // SAFETY: AVX2 is present (checked above).
        unsafe { inner(tr, net, data, epochs, rng) }
    }

    pub(super) fn train512(tr: &mut AdamTrainer, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        assert!(crate::tanh::simd::avx512());
        // SAFETY: AVX-512F is present (checked above).
        unsafe { inner512(tr, net, data, epochs, rng) }
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn inner512(tr: &mut AdamTrainer, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        tr.train_body(net, data, epochs, rng)
    }

    #[target_feature(enable = "avx2")]
    unsafe fn inner(tr: &mut AdamTrainer, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
        tr.train_body(net, data, epochs, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::{Grads, Scratch};
    use rand::rngs::Xoshiro256PlusPlus;
    use rand::{RngExt, SeedableRng};

    fn random_set(ni: usize, no: usize, rows: usize, rng: &mut impl Rng) -> TrainSet {
        let mut data = TrainSet::new(ni, no);
        for _ in 0..rows {
            let x: Vec<f32> = (0..ni).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
            let t: Vec<f32> = (0..no).map(|_| rng.random::<f32>() - 0.5).collect();
            data.push(&x, &t);
        }
        data
    }

    #[test]
    fn the_batch_gradient_is_the_mean_of_the_per_row_gradients() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let (ni, nh, no) = (7, 37, 5);
        let data = random_set(ni, no, 21, &mut rng);
        let net = Mlp::new(ni, nh, no, &mut rng);
        // Reference: Mlp::backward summed over the rows, divided by their count.
        let (mut s, mut g) = (Scratch::new(&net), Grads::zeros(&net));
        let mut want_loss = 0.0;
        for r in 0..data.len() {
            let (x, t) = (&data.inputs[r * ni..(r + 1) * ni], &data.targets[r * no..(r + 1) * no]);
            net.forward(x, &mut s);
            want_loss += net.backward(x, t, &mut s, &mut g);
        }
        let mut tr = AdamTrainer::new(&net, AdamConfig { rate: 1e-3, batch: 32 });
        tr.order = (0..data.len()).collect();
        transpose(&net.w1, nh, ni, &mut tr.w1t);
        let mut copy = net.clone();
        let loss = tr.batch::<32>(&mut copy, &data, 0, data.len());
        assert!((loss - want_loss).abs() < 1e-4 * want_loss.abs().max(1.0), "{loss} vs {want_loss}");
        let n = data.len() as f32;
        let mut gw1 = Vec::new();
        transpose(&tr.g[0], ni, nh, &mut gw1);
        for (k, (got, want)) in [&gw1, &tr.g[1], &tr.g[2], &tr.g[3]].iter().zip([&g.w1, &g.b1, &g.w2, &g.b2]).enumerate() {
            for (a, b) in got.iter().zip(want.iter()) {
                assert!((a - b / n).abs() < 1e-5, "tensor {k}: {a} vs {}", b / n);
            }
        }
        // The first step moves every weight with a nonzero gradient by about α (Adam's first
        // step is α · sign(g)).
        let mut w1 = Vec::new();
        transpose(&tr.w1t, ni, nh, &mut w1);
        for (p0, (p1, g)) in net.w1.iter().zip(w1.iter().zip(&gw1)) {
            if g.abs() > 1e-4 {
                assert!(((p0 - p1) - 1e-3 * g.signum()).abs() < 1e-5, "{p0} → {p1} for g {g}");
            }
        }
    }

    #[test]
    fn the_kernel_gives_the_straightforward_loops_bits() {
        // Row counts with full and partial last batches, each batch size, two epoch calls
        // (moments carried across calls, as fit_network calls epoch by epoch).
        for (ni, nh, no, rows, batch) in [(18, 100, 5, 300, 32), (7, 37, 4, 77, 16), (103, 100, 4, 130, 64), (9, 20, 3, 10, 32)] {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(ni as u64);
            let data = random_set(ni, no, rows, &mut rng);
            let start = Mlp::new(ni, nh, no, &mut rng);
            let cfg = AdamConfig { rate: 1e-3, batch };
            let (mut a, mut b) = (start.clone(), start.clone());
            let mut ta = AdamTrainer::new(&a, cfg);
            let mut tb = reference::Reference::new(&b, cfg);
            let (mut ra, mut rb) = (Xoshiro256PlusPlus::seed_from_u64(9), Xoshiro256PlusPlus::seed_from_u64(9));
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for _ in 0..2 {
                let ca = ta.train(&mut a, &data, 2, &mut ra);
                let cb = tb.train(&mut b, &data, 2, &mut rb);
                assert_eq!(bits(&ca), bits(&cb), "losses ({ni}, {nh}, {no}, {rows}, {batch})");
                for (x, y) in a.tensors().iter().zip(b.tensors()) {
                    assert_eq!(bits(x.2), bits(y.2), "{} ({ni}, {nh}, {no}, {rows}, {batch})", x.0);
                }
            }
            assert_ne!(a, start);
        }
    }

    /// The fit as first written (commit b2aba22, the measured runs' code): every sum a loop of
    /// its own over a batch of `nb` rows; [`AdamTrainer`] must give its bits.
    mod reference {
        use super::super::*;
        use rand::RngExt;

        /// Σ a_k b_k over equal-length slices in a fixed order on every CPU: sixteen partial sums
        /// (lane k mod 16, each in order of k), then the lanes added in order.
        fn dot(a: &[f32], b: &[f32]) -> f32 {
            const L: usize = 16;
            let mut acc = [0f32; L];
            let (ca, cb) = (a.chunks_exact(L), b.chunks_exact(L));
            let (ra, rb) = (ca.remainder(), cb.remainder());
            for (x, y) in ca.zip(cb) {
                for l in 0..L {
                    acc[l] += x[l] * y[l];
                }
            }
            for (l, (x, y)) in ra.iter().zip(rb).enumerate() {
                acc[l] += x * y;
            }
            acc.iter().fold(0.0, |s, v| s + v)
        }

        pub struct Reference {
            cfg: AdamConfig,
            m: [Vec<f32>; 4],
            v: [Vec<f32>; 4],
            g: [Vec<f32>; 4],
            steps: u64,
            order: Vec<usize>,
        }

        impl Reference {
            pub fn new(net: &Mlp, cfg: AdamConfig) -> Self {
                let zeros = || [vec![0.0; net.w1.len()], vec![0.0; net.b1.len()], vec![0.0; net.w2.len()], vec![0.0; net.b2.len()]];
                Reference { cfg, m: zeros(), v: zeros(), g: zeros(), steps: 0, order: Vec::new() }
            }

            pub fn train(&mut self, net: &mut Mlp, data: &TrainSet, epochs: usize, rng: &mut impl Rng) -> Vec<f32> {
                let n = data.len();
                self.order = (0..n).collect();
                let mut curve = Vec::new();
                for _ in 0..epochs {
                    for i in (1..n).rev() {
                        let j = rng.random_range(0..=i);
                        self.order.swap(i, j);
                    }
                    let mut total = 0.0f64;
                    for start in (0..n).step_by(self.cfg.batch) {
                        total += self.batch(net, data, start, (start + self.cfg.batch).min(n)) as f64;
                    }
                    curve.push((total / n as f64) as f32);
                }
                curve
            }

            fn batch(&mut self, net: &mut Mlp, data: &TrainSet, start: usize, end: usize) -> f32 {
                let (ni, nh, no, nb) = (net.n_in, net.n_hidden, net.n_out, end - start);
                let rows = &self.order[start..end];
                let mut xt = vec![0.0; ni * nb];
                let (mut ht, mut dht, mut et) = (vec![0.0; nh * nb], vec![0.0; nh * nb], vec![0.0; no * nb]);
                for (b, &r) in rows.iter().enumerate() {
                    for (i, &x) in data.inputs[r * ni..(r + 1) * ni].iter().enumerate() {
                        xt[i * nb + b] = x;
                    }
                }
                for h in 0..nh {
                    let row = &mut ht[h * nb..(h + 1) * nb];
                    row.fill(-0.0);
                    for (i, &w) in net.w1[h * ni..(h + 1) * ni].iter().enumerate() {
                        for (z, x) in row.iter_mut().zip(&xt[i * nb..(i + 1) * nb]) {
                            *z += w * x;
                        }
                    }
                    let bias = net.b1[h];
                    row.iter_mut().for_each(|z| *z += bias);
                }
                crate::tanh::tanh_lanes(&mut ht);
                let mut loss = 0.0;
                for o in 0..no {
                    let e = &mut et[o * nb..(o + 1) * nb];
                    e.fill(-0.0);
                    for (h, &w) in net.w2[o * nh..(o + 1) * nh].iter().enumerate() {
                        for (z, hv) in e.iter_mut().zip(&ht[h * nb..(h + 1) * nb]) {
                            *z += w * hv;
                        }
                    }
                    for (z, &r) in e.iter_mut().zip(rows) {
                        *z += net.b2[o] - data.targets[r * no + o];
                        loss += 0.5 * *z * *z;
                    }
                }
                let inv = 1.0 / nb as f32;
                let [gw1, gb1, gw2, gb2] = &mut self.g;
                for o in 0..no {
                    let e = &et[o * nb..(o + 1) * nb];
                    gb2[o] = sum(e) * inv;
                    for h in 0..nh {
                        gw2[o * nh + h] = dot(e, &ht[h * nb..(h + 1) * nb]) * inv;
                    }
                }
                for h in 0..nh {
                    let d = &mut dht[h * nb..(h + 1) * nb];
                    d.fill(0.0);
                    for o in 0..no {
                        let w = net.w2[o * nh + h];
                        for (dv, e) in d.iter_mut().zip(&et[o * nb..(o + 1) * nb]) {
                            *dv += w * e;
                        }
                    }
                    for (dv, hv) in d.iter_mut().zip(&ht[h * nb..(h + 1) * nb]) {
                        *dv *= 1.0 - hv * hv;
                    }
                    gb1[h] = sum(d) * inv;
                    for i in 0..ni {
                        gw1[h * ni + i] = dot(d, &xt[i * nb..(i + 1) * nb]) * inv;
                    }
                }
                self.steps += 1;
                let t = self.steps as i32;
                let corr = (1.0 - (AdamConfig::BETA2 as f64).powi(t)).sqrt() / (1.0 - (AdamConfig::BETA1 as f64).powi(t));
                let step = (self.cfg.rate as f64 * corr) as f32;
                for (k, p) in net.tensors_mut().into_iter().enumerate() {
                    adam_step(p, &self.g[k], &mut self.m[k], &mut self.v[k], step);
                }
                loss
            }
        }
    }

    #[test]
    fn adam_fits_a_small_known_function_and_a_flipped_step_does_not() {
        // y = sin(2x₀) + 0.5 x₁ and y₂ = x₀ x₁ on [-1, 1]², as BPM's test.
        let mut data = TrainSet::new(2, 2);
        for i in 0..15 {
            for j in 0..15 {
                let (a, b) = (i as f32 / 7.0 - 1.0, j as f32 / 7.0 - 1.0);
                data.push(&[a, b], &[(2.0 * a).sin() + 0.5 * b, a * b]);
            }
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let start = Mlp::new(2, 20, 2, &mut rng);
        let mut net = start.clone();
        let mut tr = AdamTrainer::new(&net, AdamConfig { rate: 3e-3, batch: 16 });
        let curve = tr.train(&mut net, &data, 300, &mut rng);
        let (first, last) = (curve[0], *curve.last().unwrap());
        assert!(last < 0.002, "final loss {last}");
        assert!(last < first / 20.0, "loss fell from {first} to {last}");
        // Control: the same steps uphill (a negative rate) must not fit.
        let mut up = start.clone();
        let mut tr = AdamTrainer::new(&up, AdamConfig { rate: -3e-3, batch: 16 });
        let curve = tr.train(&mut up, &data, 300, &mut rng);
        assert!(*curve.last().unwrap() > 0.05, "uphill loss {}", curve.last().unwrap());
    }

    #[test]
    fn the_portable_and_dispatched_builds_give_the_same_bits() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
        let data = random_set(18, 5, 300, &mut rng);
        let start = Mlp::new(18, 100, 5, &mut rng);
        let (mut a, mut b) = (start.clone(), start.clone());
        let cfg = AdamConfig { rate: 1e-3, batch: 32 };
        let (mut ta, mut tb) = (AdamTrainer::new(&a, cfg), AdamTrainer::new(&b, cfg));
        let (mut ra, mut rb) = (Xoshiro256PlusPlus::seed_from_u64(9), Xoshiro256PlusPlus::seed_from_u64(9));
        let ca = ta.train(&mut a, &data, 3, &mut ra);
        let cb = tb.train_body(&mut b, &data, 3, &mut rb);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&ca), bits(&cb));
        for (x, y) in a.tensors().iter().zip(b.tensors()) {
            assert_eq!(bits(x.2), bits(y.2), "{}", x.0);
        }
        assert_ne!(a, start);
    }
}
