//! The three-layer feed-forward network of Fig. 4 and its training by backpropagation with
//! momentum (BPM, paper §V). Plain functions over caller-owned buffers; no allocation in
//! `forward`, `backward` or `bpm_step`. [`Trainer::train`] runs the three fused per sample over
//! its own transposed copy of w1 (the same arithmetic in the same order, so the same bits:
//! tested against them), 2–3× faster (`cargo bench --bench bpm`); the hidden units' tanh is
//! [`crate::tanh`]'s, glibc's `tanhf` bit for bit in SIMD lanes, and on AVX2 CPUs the trainer's
//! loop runs as an AVX2 build of itself (with the new tanh 1.8–2.0×, the same bits).
//!
//! Layout: input s = [w̃, ã_{t−1}] (scaled factor scores and previous action), hidden layer of
//! N_hidden tanh units, output [ã_t, Ṽ] all linear. Choices (the paper is silent):
//! - **tanh hidden units**: zero-centred, bounded; the usual choice for small regressors.
//! - **linear outputs**: the actor's targets are key presses in units of the increment
//!   (−1, 0, +1) and its RL targets (eq. 11) move them continuously; a linear output reaches
//!   ±1 exactly, where a tanh output would need infinite pre-activations. The applied action is
//!   clamped to ±1 increment (a key cannot be pressed harder). The critic's targets are sums of
//!   negative rewards, unbounded below, so it is linear too.
//! - **squared error** on every output, equally weighted.

use rand::{Rng, RngExt};

/// Network weights. `w1` is `[n_hidden × n_in]` row-major, `w2` is `[n_out × n_hidden]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Inputs.
    pub n_in: usize,
    /// Hidden units.
    pub n_hidden: usize,
    /// Outputs.
    pub n_out: usize,
    /// Input → hidden weights.
    pub w1: Vec<f32>,
    /// Hidden biases.
    pub b1: Vec<f32>,
    /// Hidden → output weights.
    pub w2: Vec<f32>,
    /// Output biases.
    pub b2: Vec<f32>,
}

/// Gradients (or momentum velocities) with the same shapes as [`Mlp`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grads {
    /// d/d w1.
    pub w1: Vec<f32>,
    /// d/d b1.
    pub b1: Vec<f32>,
    /// d/d w2.
    pub w2: Vec<f32>,
    /// d/d b2.
    pub b2: Vec<f32>,
}

/// The names of a network's four tensors, in the order of [`Mlp::tensors`].
pub const TENSOR_NAMES: [&str; 4] = ["w1", "b1", "w2", "b2"];

/// [`TENSOR_NAMES`] beside `shapes` and `values`, in that order.
fn named(shapes: [Vec<usize>; 4], values: [&[f32]; 4]) -> [(&'static str, Vec<usize>, &[f32]); 4] {
    let mut shapes = shapes.into_iter();
    std::array::from_fn(|i| (TENSOR_NAMES[i], shapes.next().unwrap_or_default(), values[i]))
}

impl Grads {
    /// Zeros shaped like `net`.
    pub fn zeros(net: &Mlp) -> Self {
        Grads { w1: vec![0.0; net.w1.len()], b1: vec![0.0; net.b1.len()], w2: vec![0.0; net.w2.len()], b2: vec![0.0; net.b2.len()] }
    }

    /// The four tensors shaped like `net`'s ([`Mlp::tensors`]), for files.
    pub fn tensors(&self, net: &Mlp) -> [(&'static str, Vec<usize>, &[f32]); 4] {
        named(net.shapes(), [&self.w1, &self.b1, &self.w2, &self.b2])
    }

    /// The four tensors to fill, in [`TENSOR_NAMES`] order.
    pub fn tensors_mut(&mut self) -> [&mut Vec<f32>; 4] {
        [&mut self.w1, &mut self.b1, &mut self.w2, &mut self.b2]
    }
}

/// Per-sample scratch: hidden activations, outputs and the hidden error.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// Hidden activations.
    pub hidden: Vec<f32>,
    /// Outputs.
    pub out: Vec<f32>,
    /// Back-propagated hidden error.
    pub dhidden: Vec<f32>,
}

impl Scratch {
    /// Scratch sized for `net`.
    pub fn new(net: &Mlp) -> Self {
        Scratch { hidden: vec![0.0; net.n_hidden], out: vec![0.0; net.n_out], dhidden: vec![0.0; net.n_hidden] }
    }
}

impl Mlp {
    /// The shapes of `w1` [N_hidden, n_in], `b1` [N_hidden], `w2` [n_out, N_hidden], `b2` [n_out].
    pub fn shapes(&self) -> [Vec<usize>; 4] {
        [vec![self.n_hidden, self.n_in], vec![self.n_hidden], vec![self.n_out, self.n_hidden], vec![self.n_out]]
    }

    /// The four tensors as files store them: (name, shape, values), in [`TENSOR_NAMES`] order.
    pub fn tensors(&self) -> [(&'static str, Vec<usize>, &[f32]); 4] {
        named(self.shapes(), [&self.w1, &self.b1, &self.w2, &self.b2])
    }

    /// The four tensors to fill, in [`TENSOR_NAMES`] order.
    pub fn tensors_mut(&mut self) -> [&mut Vec<f32>; 4] {
        [&mut self.w1, &mut self.b1, &mut self.w2, &mut self.b2]
    }

    /// Weights drawn uniformly in ±1/√fan_in (LeCun-style), biases zero, from `rng`.
    pub fn new(n_in: usize, n_hidden: usize, n_out: usize, rng: &mut impl Rng) -> Self {
        let mut u = |fan_in: usize, n: usize| -> Vec<f32> {
            let s = 1.0 / (fan_in as f32).sqrt();
            (0..n).map(|_| (rng.random::<f32>() * 2.0 - 1.0) * s).collect()
        };
        let w1 = u(n_in, n_hidden * n_in);
        let w2 = u(n_hidden, n_out * n_hidden);
        Mlp { n_in, n_hidden, n_out, w1, b1: vec![0.0; n_hidden], w2, b2: vec![0.0; n_out] }
    }

    /// Whether every weight is finite.
    pub fn is_finite(&self) -> bool {
        [&self.w1, &self.b1, &self.w2, &self.b2].iter().all(|v| v.iter().all(|x| x.is_finite()))
    }

    /// The same network with `count` new inputs inserted before input `at`, their weights
    /// zero: every output is unchanged, bit for bit, whatever the new inputs hold (each hidden
    /// unit's sum gains only exact zeros), and training can then grow their weights.
    pub fn with_inputs_inserted(&self, at: usize, count: usize) -> Mlp {
        assert!(at <= self.n_in, "insert position");
        let n_in = self.n_in + count;
        let mut w1 = Vec::with_capacity(self.n_hidden * n_in);
        for h in 0..self.n_hidden {
            let row = &self.w1[h * self.n_in..(h + 1) * self.n_in];
            w1.extend_from_slice(&row[..at]);
            w1.extend(std::iter::repeat_n(0.0, count));
            w1.extend_from_slice(&row[at..]);
        }
        Mlp { n_in, w1, ..self.clone() }
    }

    /// The mean of `nets` (same inputs and outputs) as one network: their hidden units side
    /// by side, each output the mean of theirs (w2 rows scaled by 1/K, b2 averaged), so its
    /// outputs are the members' mean up to rounding.
    pub fn average(nets: &[Mlp]) -> Mlp {
        let first = &nets[0];
        let (n_in, n_out, k) = (first.n_in, first.n_out, nets.len());
        assert!(nets.iter().all(|n| n.n_in == n_in && n.n_out == n_out), "members share inputs and outputs");
        let n_hidden = nets.iter().map(|n| n.n_hidden).sum();
        let inv = 1.0 / k as f32;
        let mut w2 = Vec::with_capacity(n_out * n_hidden);
        for o in 0..n_out {
            for n in nets {
                w2.extend(n.w2[o * n.n_hidden..(o + 1) * n.n_hidden].iter().map(|w| w * inv));
            }
        }
        Mlp {
            n_in,
            n_hidden,
            n_out,
            w1: nets.iter().flat_map(|n| n.w1.iter().copied()).collect(),
            b1: nets.iter().flat_map(|n| n.b1.iter().copied()).collect(),
            w2,
            b2: (0..n_out).map(|o| nets.iter().map(|n| n.b2[o]).sum::<f32>() * inv).collect(),
        }
    }

    /// Forward pass: fills `s.hidden` and `s.out` from input `x`.
    pub fn forward(&self, x: &[f32], s: &mut Scratch) {
        assert_eq!(x.len(), self.n_in, "input size");
        for h in 0..self.n_hidden {
            let row = &self.w1[h * self.n_in..(h + 1) * self.n_in];
            s.hidden[h] = row.iter().zip(x).map(|(w, v)| w * v).sum::<f32>() + self.b1[h];
        }
        crate::tanh::tanh_in_place(&mut s.hidden);
        for o in 0..self.n_out {
            let row = &self.w2[o * self.n_hidden..(o + 1) * self.n_hidden];
            s.out[o] = row.iter().zip(&s.hidden).map(|(w, v)| w * v).sum::<f32>() + self.b2[o];
        }
    }

    /// Backward pass of the loss ½ Σ_o (out_o − target_o)² after [`Mlp::forward`] on `x`:
    /// adds the gradient into `g` and returns the loss.
    pub fn backward(&self, x: &[f32], target: &[f32], s: &mut Scratch, g: &mut Grads) -> f32 {
        let mut loss = 0.0;
        s.dhidden.iter_mut().for_each(|d| *d = 0.0);
        for o in 0..self.n_out {
            let e = s.out[o] - target[o];
            loss += 0.5 * e * e;
            g.b2[o] += e;
            let row = &self.w2[o * self.n_hidden..(o + 1) * self.n_hidden];
            let grow = &mut g.w2[o * self.n_hidden..(o + 1) * self.n_hidden];
            for h in 0..self.n_hidden {
                grow[h] += e * s.hidden[h];
                s.dhidden[h] += e * row[h];
            }
        }
        for h in 0..self.n_hidden {
            let d = s.dhidden[h] * (1.0 - s.hidden[h] * s.hidden[h]);
            g.b1[h] += d;
            let grow = &mut g.w1[h * self.n_in..(h + 1) * self.n_in];
            for (gw, v) in grow.iter_mut().zip(x) {
                *gw += d * v;
            }
        }
        loss
    }
}

/// One BPM update: v ← μ v − η g; θ ← θ + v; then g is cleared.
pub fn bpm_step(net: &mut Mlp, g: &mut Grads, vel: &mut Grads, lr: f32, momentum: f32) {
    let upd = |p: &mut [f32], gr: &mut [f32], v: &mut [f32]| {
        for ((p, gr), v) in p.iter_mut().zip(gr.iter_mut()).zip(v.iter_mut()) {
            *v = momentum * *v - lr * *gr;
            *p += *v;
            *gr = 0.0;
        }
    };
    upd(&mut net.w1, &mut g.w1, &mut vel.w1);
    upd(&mut net.b1, &mut g.b1, &mut vel.b1);
    upd(&mut net.w2, &mut g.w2, &mut vel.w2);
    upd(&mut net.b2, &mut g.b2, &mut vel.b2);
}

/// A training set: `n` rows of inputs and targets.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainSet {
    /// `n × n_in` inputs.
    pub inputs: Vec<f32>,
    /// `n × n_out` targets.
    pub targets: Vec<f32>,
    /// Inputs per row.
    pub n_in: usize,
    /// Targets per row.
    pub n_out: usize,
}

impl TrainSet {
    /// An empty set.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        TrainSet { inputs: Vec::new(), targets: Vec::new(), n_in, n_out }
    }
    /// Rows.
    pub fn len(&self) -> usize {
        if self.n_in == 0 { 0 } else { self.inputs.len() / self.n_in }
    }
    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.inputs.is_empty()
    }
    /// Appends a row.
    pub fn push(&mut self, x: &[f32], t: &[f32]) {
        assert_eq!(x.len(), self.n_in);
        assert_eq!(t.len(), self.n_out);
        self.inputs.extend_from_slice(x);
        self.targets.extend_from_slice(t);
    }
    /// Appends every row of `other`.
    pub fn extend(&mut self, other: &TrainSet) {
        self.inputs.extend_from_slice(&other.inputs);
        self.targets.extend_from_slice(&other.targets);
    }
}

/// Reusable training state: momentum velocities, per-sample scratch, the shuffle order, and
/// the transposed input weights [`Trainer::train`] works on.
#[derive(Debug, Clone)]
pub struct Trainer {
    /// Momentum velocities (kept across calls, as BPM keeps them across epochs), laid out as
    /// [`Mlp`]'s tensors.
    pub vel: Grads,
    scratch: Scratch,
    order: Vec<usize>,
    /// `w1` and its velocity transposed to `[n_in × n_hidden]` during [`Trainer::train`].
    w1t: Vec<f32>,
    v1t: Vec<f32>,
}

/// The output layer's N sums Σ_h w2[o, h] · hidden[h], each in order of h from −0.0, kept in
/// N registers side by side (the bundled networks have 4 and 5 outputs): the same bits as one
/// sum per output, without a store and reload of each partial sum per term.
#[inline(always)]
fn output_sums<const N: usize>(w2: &[f32], hidden: &[f32], out: &mut [f32]) {
    let nh = hidden.len();
    let rows: [&[f32]; N] = std::array::from_fn(|o| &w2[o * nh..(o + 1) * nh]);
    let mut acc = [-0.0f32; N];
    for (h, &hv) in hidden.iter().enumerate() {
        for (a, row) in acc.iter_mut().zip(&rows) {
            *a += row[h] * hv;
        }
    }
    out.copy_from_slice(&acc);
}

/// `src` (`[rows × cols]` row-major) transposed into `dst` (`[cols × rows]`).
pub(crate) fn transpose(src: &[f32], rows: usize, cols: usize, dst: &mut Vec<f32>) {
    dst.clear();
    dst.resize(rows * cols, 0.0);
    for r in 0..rows {
        for c in 0..cols {
            dst[c * rows + r] = src[r * cols + c];
        }
    }
}

/// Fisher–Yates: `order` shuffled in place by `rng`, one draw per position from the last
/// (each epoch's order of both trainers).
pub(crate) fn shuffle(order: &mut [usize], rng: &mut impl Rng) {
    for i in (1..order.len()).rev() {
        let j = rng.random_range(0..=i);
        order.swap(i, j);
    }
}

impl Trainer {
    /// A trainer for `net`.
    pub fn new(net: &Mlp) -> Self {
        Trainer { vel: Grads::zeros(net), scratch: Scratch::new(net), order: Vec::new(), w1t: Vec::new(), v1t: Vec::new() }
    }

    /// One sample of BPM: [`Mlp::forward`], [`Mlp::backward`] and [`bpm_step`] fused, the same
    /// arithmetic in the same order, so the same bits. What differs is the layout: the hidden
    /// layer reads the transposed `w1t` so each unit's sum Σ_i w_hi x_i (in order of i) runs
    /// in a SIMD lane beside the other units', and each weight's gradient (0 + its product, as
    /// the cleared gradient held) goes straight into its momentum step instead of through a
    /// gradient buffer. Returns the sample's loss.
    #[inline(always)]
    fn step(&mut self, net: &mut Mlp, x: &[f32], t: &[f32], lr: f32, momentum: f32) -> f32 {
        let (nh, no) = (net.n_hidden, net.n_out);
        let s = &mut self.scratch;
        // Forward, hidden layer: Mlp::forward's `Σ_i w_hi x_i` (a fold from −0.0) + b_h.
        s.hidden.fill(-0.0);
        for (col, &xi) in self.w1t.chunks_exact(nh).zip(x) {
            for (z, w) in s.hidden.iter_mut().zip(col) {
                *z += w * xi;
            }
        }
        for (z, b) in s.hidden.iter_mut().zip(&net.b1) {
            *z += b;
        }
        crate::tanh::tanh_lanes(&mut s.hidden);
        // Output layer: each output's sum in order of h (from −0.0, as Mlp::forward's fold).
        match no {
            4 => output_sums::<4>(&net.w2, &s.hidden, &mut s.out),
            5 => output_sums::<5>(&net.w2, &s.hidden, &mut s.out),
            _ => {
                s.out.fill(-0.0);
                for (h, &hv) in s.hidden.iter().enumerate() {
                    for (o, out) in s.out.iter_mut().enumerate() {
                        *out += net.w2[o * nh + h] * hv;
                    }
                }
            }
        }
        for (out, b) in s.out.iter_mut().zip(&net.b2) {
            *out += b;
        }
        // Backward, with the old w2 (as Mlp::backward runs before bpm_step), then the step.
        let upd = |p: &mut f32, v: &mut f32, g: f32| {
            let g = 0.0 + g;
            *v = momentum * *v - lr * g;
            *p += *v;
        };
        let mut loss = 0.0;
        s.dhidden.fill(0.0);
        for o in 0..no {
            let e = s.out[o] - t[o];
            loss += 0.5 * e * e;
            let row = &net.w2[o * nh..(o + 1) * nh];
            for (dh, w) in s.dhidden.iter_mut().zip(row) {
                *dh += e * w;
            }
        }
        for o in 0..no {
            let e = s.out[o] - t[o];
            upd(&mut net.b2[o], &mut self.vel.b2[o], e);
            let (row, vrow) = (&mut net.w2[o * nh..(o + 1) * nh], &mut self.vel.w2[o * nh..(o + 1) * nh]);
            for ((p, v), hv) in row.iter_mut().zip(vrow.iter_mut()).zip(&s.hidden) {
                upd(p, v, e * hv);
            }
        }
        for ((dh, hv), (b, vb)) in s.dhidden.iter_mut().zip(&s.hidden).zip(net.b1.iter_mut().zip(self.vel.b1.iter_mut())) {
            *dh *= 1.0 - hv * hv;
            upd(b, vb, *dh);
        }
        for ((col, vcol), &xi) in self.w1t.chunks_exact_mut(nh).zip(self.v1t.chunks_exact_mut(nh)).zip(x) {
            for ((p, v), d) in col.iter_mut().zip(vcol.iter_mut()).zip(&s.dhidden) {
                upd(p, v, d * xi);
            }
        }
        loss
    }

    /// `epochs` passes of per-sample BPM over `data` in an order shuffled by `rng` each epoch.
    /// Returns the mean loss of each epoch. A non-finite loss stops training early and is
    /// returned as the last entry, so the caller can reject the weights.
    ///
    /// On a CPU with AVX2 the loop runs as an AVX2 build of itself (eight hidden units per
    /// register, [`crate::tanh`]'s eight-lane tanh): the same bits, since Rust neither fuses
    /// nor reorders f32 arithmetic.
    pub fn train(&mut self, net: &mut Mlp, data: &TrainSet, epochs: usize, lr: f32, momentum: f32, rng: &mut impl Rng) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if crate::tanh::simd::avx2() {
            return avx2::train(self, net, data, epochs, lr, momentum, rng);
        }
        self.train_body(net, data, epochs, lr, momentum, rng)
    }

    #[inline(always)]
    fn train_body(&mut self, net: &mut Mlp, data: &TrainSet, epochs: usize, lr: f32, momentum: f32, rng: &mut impl Rng) -> Vec<f32> {
        let n = data.len();
        let mut curve = Vec::with_capacity(epochs);
        if n == 0 {
            return curve;
        }
        self.order.clear();
        self.order.extend(0..n);
        transpose(&net.w1, net.n_hidden, net.n_in, &mut self.w1t);
        transpose(&self.vel.w1, net.n_hidden, net.n_in, &mut self.v1t);
        for _ in 0..epochs {
            shuffle(&mut self.order, rng);
            let mut total = 0.0;
            for k in 0..n {
                let r = self.order[k];
                let x = &data.inputs[r * data.n_in..(r + 1) * data.n_in];
                let t = &data.targets[r * data.n_out..(r + 1) * data.n_out];
                total += self.step(net, x, t, lr, momentum);
            }
            let mean = total / n as f32;
            curve.push(mean);
            if !mean.is_finite() {
                break;
            }
        }
        transpose(&self.w1t, net.n_in, net.n_hidden, &mut net.w1);
        transpose(&self.v1t, net.n_in, net.n_hidden, &mut self.vel.w1);
        curve
    }
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "a #[target_feature] function called after run-time feature detection")]
mod avx2 {
    //! [`Trainer::train`]'s loop compiled for AVX2, called only after
    //! [`crate::tanh::simd::avx2`] found it (the only `unsafe` here).
    use super::*;

    /// [`Trainer::train_body`] on AVX2.
    pub(super) fn train(
        tr: &mut Trainer,
        net: &mut Mlp,
        data: &TrainSet,
        epochs: usize,
        lr: f32,
        momentum: f32,
        rng: &mut impl Rng,
    ) -> Vec<f32> {
        assert!(crate::tanh::simd::avx2());
        // SAFETY: AVX2 is present (checked above).
        unsafe { inner(tr, net, data, epochs, lr, momentum, rng) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn inner(
        tr: &mut Trainer,
        net: &mut Mlp,
        data: &TrainSet,
        epochs: usize,
        lr: f32,
        momentum: f32,
        rng: &mut impl Rng,
    ) -> Vec<f32> {
        tr.train_body(net, data, epochs, lr, momentum, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::Xoshiro256PlusPlus;

    #[test]
    fn inserted_inputs_with_zero_weights_change_nothing() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let net = Mlp::new(4, 6, 2, &mut rng);
        let wide = net.with_inputs_inserted(2, 3);
        assert_eq!((wide.n_in, wide.w1.len()), (7, 42));
        let (mut s, mut sw) = (Scratch::new(&net), Scratch::new(&wide));
        net.forward(&[0.3, -0.2, 0.9, 0.1], &mut s);
        wide.forward(&[0.3, -0.2, 5.0, -7.0, 1e3, 0.9, 0.1], &mut sw);
        assert_eq!(s.out, sw.out, "bit for bit, whatever the new inputs hold");
        assert_eq!(&wide.w1[..2], &net.w1[..2]);
        assert_eq!(&wide.w1[2..5], &[0.0; 3]);
        assert_eq!(&wide.w1[5..7], &net.w1[2..4]);
    }

    #[test]
    fn the_average_network_outputs_the_members_mean() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
        let nets: Vec<Mlp> = (0..3).map(|_| Mlp::new(6, 10, 3, &mut rng)).collect();
        let mean = Mlp::average(&nets);
        assert_eq!((mean.n_in, mean.n_hidden, mean.n_out), (6, 30, 3));
        for _ in 0..20 {
            let x: Vec<f32> = (0..6).map(|_| rng.random::<f32>() * 4.0 - 2.0).collect();
            let mut want = [0f32; 3];
            for n in &nets {
                let mut s = Scratch::new(n);
                n.forward(&x, &mut s);
                want.iter_mut().zip(&s.out).for_each(|(w, o)| *w += o / 3.0);
            }
            let mut s = Scratch::new(&mean);
            mean.forward(&x, &mut s);
            for (a, b) in s.out.iter().zip(want) {
                assert!((a - b).abs() < 1e-5, "{a} vs {b}");
            }
            assert!(want.iter().any(|w| w.abs() > 0.05), "outputs not trivially zero: {want:?}");
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let net = Mlp::new(5, 7, 3, &mut rng);
        let x = [0.3, -0.2, 0.9, 0.1, -0.7];
        let t = [0.5, -1.0, 0.2];
        let mut s = Scratch::new(&net);
        let mut g = Grads::zeros(&net);
        net.forward(&x, &mut s);
        net.backward(&x, &t, &mut s, &mut g);
        let loss = |n: &Mlp| {
            let mut s = Scratch::new(n);
            n.forward(&x, &mut s);
            s.out.iter().zip(&t).map(|(o, t)| 0.5 * (o - t) * (o - t)).sum::<f32>() as f64
        };
        let eps = 1e-3f32;
        let check = |name: &str, get: &dyn Fn(&mut Mlp) -> &mut Vec<f32>, grad: &[f32]| {
            for i in 0..grad.len() {
                let mut a = net.clone();
                get(&mut a)[i] += eps;
                let mut b = net.clone();
                get(&mut b)[i] -= eps;
                let fd = (loss(&a) - loss(&b)) / (2.0 * eps as f64);
                assert!((fd - grad[i] as f64).abs() < 2e-3, "{name}[{i}]: analytic {} vs numeric {fd}", grad[i]);
            }
        };
        check("w1", &|n| &mut n.w1, &g.w1);
        check("b1", &|n| &mut n.b1, &g.b1);
        check("w2", &|n| &mut n.w2, &g.w2);
        check("b2", &|n| &mut n.b2, &g.b2);
    }

    #[test]
    fn the_fused_trainer_gives_forward_backward_and_bpm_steps_bits() {
        // The reference: Mlp::forward, Mlp::backward and bpm_step per sample, in the same
        // shuffled order; momentum carried across calls, as fit_supervised calls epoch by epoch.
        // Output counts 4 and 5 take the trainer's unrolled output layer, 3 the general one.
        for (ni, nh, no) in [(9, 37, 3), (9, 37, 4), (23, 100, 5)] {
            fused_matches_reference(ni, nh, no);
        }
    }

    fn fused_matches_reference(ni: usize, nh: usize, no: usize) {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
        let mut data = TrainSet::new(ni, no);
        for _ in 0..200 {
            let x: Vec<f32> = (0..ni).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
            let t: Vec<f32> = (0..no).map(|_| rng.random::<f32>() - 0.5).collect();
            data.push(&x, &t);
        }
        let start = Mlp::new(ni, nh, no, &mut rng);
        // `portable`: the loop as built for any CPU (train_body; `train` takes the AVX2 build
        // where the CPU has it).
        let (mut fused, mut reference, mut portable) = (start.clone(), start.clone(), start.clone());
        let (mut tr, mut trp) = (Trainer::new(&fused), Trainer::new(&portable));
        let (mut vel, mut grad, mut s) = (Grads::zeros(&start), Grads::zeros(&start), Scratch::new(&start));
        let (mut rf, mut rr, mut rp) =
            (Xoshiro256PlusPlus::seed_from_u64(4), Xoshiro256PlusPlus::seed_from_u64(4), Xoshiro256PlusPlus::seed_from_u64(4));
        for _ in 0..3 {
            let cf = tr.train(&mut fused, &data, 2, 0.01, 0.9, &mut rf);
            let cp = trp.train_body(&mut portable, &data, 2, 0.01, 0.9, &mut rp);
            let mut cr = Vec::new();
            let mut order: Vec<usize> = (0..data.len()).collect();
            for _ in 0..2 {
                for i in (1..order.len()).rev() {
                    let j = rr.random_range(0..=i);
                    order.swap(i, j);
                }
                let mut total = 0.0;
                for &r in &order {
                    let (x, t) = (&data.inputs[r * ni..(r + 1) * ni], &data.targets[r * no..(r + 1) * no]);
                    reference.forward(x, &mut s);
                    total += reference.backward(x, t, &mut s, &mut grad);
                    bpm_step(&mut reference, &mut grad, &mut vel, 0.01, 0.9);
                }
                cr.push(total / data.len() as f32);
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&cf), bits(&cr), "losses");
            assert_eq!(bits(&cp), bits(&cr), "losses of the portable build");
            for (a, b) in portable.tensors().iter().zip(reference.tensors()) {
                assert_eq!(bits(a.2), bits(b.2), "weights {} of the portable build", a.0);
            }
            for (a, b) in fused.tensors().iter().zip(reference.tensors()) {
                assert_eq!(bits(a.2), bits(b.2), "weights {}", a.0);
            }
            for (a, b) in tr.vel.tensors(&fused).iter().zip(vel.tensors(&reference)) {
                assert_eq!(bits(a.2), bits(b.2), "velocities {}", a.0);
            }
        }
        assert_ne!(fused, start, "it trained");
    }

    #[test]
    fn bpm_fits_a_small_known_function() {
        // y = sin(2x₀) + 0.5 x₁ and y₂ = x₀ x₁ on [-1, 1]².
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
        let mut data = TrainSet::new(2, 2);
        for i in 0..15 {
            for j in 0..15 {
                let (a, b) = (i as f32 / 7.0 - 1.0, j as f32 / 7.0 - 1.0);
                data.push(&[a, b], &[(2.0 * a).sin() + 0.5 * b, a * b]);
            }
        }
        let mut net = Mlp::new(2, 20, 2, &mut rng);
        let mut tr = Trainer::new(&net);
        let curve = tr.train(&mut net, &data, 400, 0.01, 0.9, &mut rng);
        let (first, last) = (curve[0], *curve.last().unwrap());
        assert!(last < 0.002, "final loss {last}");
        assert!(last < first / 20.0, "loss fell from {first} to {last}");
    }
}
