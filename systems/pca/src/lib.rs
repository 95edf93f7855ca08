//! PCA plugin: view-based image compression (paper §V, eq. 1).
//!
//! Owns: [`PcaModel`] (mean image I_avg, principal components u_i, eigenvalues),
//! [`ScoreBatch`] (every episode's factor scores w_t, plus the f32 pixel scratch the projection
//! reads) and, where some actor reads a basis of its own, [`ActorBases`]. Reads
//! [`vt_camera::FrameBatch`]. The projection runs once per tick for all episodes
//! as one batched matrix product.
//!
//! Two projections, chosen by [`Precision`] (the scene's `[learning] pca_precision`):
//! - **int8** (default): u8 pixels × the basis rounded to i8 per component, exact i32 sums, on
//!   AVX-512 VNNI where the CPU has it ([`int8`]). `viewteach bench` measured 42,781 against
//!   2,934 frames/s for f32 at batch 64 on 2 threads; the scores differ from f32 by the basis
//!   rounding only (measured in the README). [`project_frames`] gives it the camera's
//!   [`StaticLayer`]: a frame's rows equal to it are taken from precomputed sums and only the band
//!   of rows the hand and cube touch is projected, with the same bits ([`int8`], "Band
//!   projection"). The sums live in the [`Scratch`] (built on first use, rebuilt only when the
//!   model or the layer change), so vt_pca owns them and the camera knows nothing of them;
//!   callers outside the ECS (demonstrations, SL training, `project_image`) project in full,
//!   the same bits.
//! - **f32**: the basis **[N_pixel × N_PC] row-major** (each pixel's N_PC weights contiguous,
//!   `../shared/MEASURED.md`) and our own fixed-order kernel ([`PcaModel::project`]).
//!
//! Both give every episode scores independent of the batch it runs in and of the thread count;
//! faer is used for the fit only.
//!
//! Fitting uses the eigen-decomposition of the small Gram matrix X Xᵀ (n × n for n images)
//! rather than an SVD of the n × 65,536 data matrix: n ≪ N_pixel, so the Gram route costs one
//! n × 65,536 × n product plus an n × n eigenproblem. [`fit`] sums the product of the 8-bit
//! pixels exactly in integers and centres it exactly ([`gram`]), then solves the eigenproblem
//! and forms the axes in f64, a block of pixels at a time; [`extend`] builds its residuals'
//! Gram matrix from the same exact product and the base's scores. Neither holds the images as
//! an n × 65,536 f64 matrix.

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par, Side};
use rayon::prelude::*;
use vt_camera::{FrameBatch, Rows, StaticLayer};
use vt_core::{BatchSize, SimSet};

pub mod gram;
pub mod int8;
pub use int8::{Background, QuantBasis};

/// The PCA plugin's configuration: the scene's `[learning] n_pc` and `pca_precision`, which the
/// scene loader reads out of Table I's one table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PcaConfig {
    /// N_PC: principal components used as the state (eq. 1).
    pub n_pc: usize,
    /// Arithmetic of the projection: `int8` (u8 pixels × i8 basis, exact integer sums; the
    /// default, 10–15× faster in `viewteach bench`) or `f32`. Not in the paper; a trained model
    /// keeps the one it was trained with.
    pub precision: Precision,
}

impl PcaConfig {
    /// Checks N_PC against the camera's pixel count; the error names the scene key.
    pub fn validate(&self, pixels: usize) -> Result<(), (String, String)> {
        if self.n_pc == 0 || self.n_pc > pixels {
            return Err(("learning.n_pc".into(), format!("must be in 1..=N_pixel, got {}", self.n_pc)));
        }
        Ok(())
    }
}

/// Arithmetic of the projection (the scene's `[learning] pca_precision`, `"int8"` or `"f32"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// u8 × i8 with exact integer sums ([`int8`]).
    #[default]
    Int8,
    /// f32 pixels × f32 basis.
    F32,
}

impl Precision {
    /// `int8` or `f32`, as in scene and model files.
    pub fn as_str(self) -> &'static str {
        match self {
            Precision::Int8 => "int8",
            Precision::F32 => "f32",
        }
    }

    /// Parses [`Self::as_str`]'s names.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "int8" => Some(Precision::Int8),
            "f32" => Some(Precision::F32),
            _ => None,
        }
    }
}

/// Caller-owned scratch of a projection of up to `b` frames (no allocation per tick).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// `b × n_pixel` normalised pixels (f32 path only).
    pub pixels: Vec<f32>,
    /// `b × lanes` i32 accumulators (int8 path only).
    pub acc: Vec<i32>,
    /// The background the frames are drawn over, with its sums under the int8 basis (set by
    /// [`PcaModel::use_background`]): rows equal to it are not projected again ([`int8`]).
    pub background: Option<Background>,
}

/// Rows projected together (each group of four basis rows is reused across them from L1).
pub const ROW_BLOCK: usize = 8;

/// A fitted PCA model: eq. (1), I ≈ I_avg + Σ_{i ≤ N_PC} w_i u_i, on [0, 1]-normalised pixels.
#[derive(Resource, Debug, Clone, PartialEq)]
pub struct PcaModel {
    /// N_pixel.
    pub n_pixel: usize,
    /// Number of components kept (N_PC, or fewer when the images' rank is lower).
    pub n_pc: usize,
    /// I_avg, `n_pixel` values in [0, 1].
    pub mean: Vec<f32>,
    /// u_1 … u_N_PC as `[n_pixel × n_pc]` row-major: `basis[p * n_pc + i]` is pixel p of u_i.
    pub basis: Vec<f32>,
    /// Variance of each factor score over the fitting images (eigenvalues of the covariance),
    /// largest first.
    pub eigenvalues: Vec<f32>,
    /// I_avg · u_i, subtracted after the product so the projection never centres the pixels.
    pub offset: Vec<f32>,
    /// The quantised basis: present exactly when the model projects in [`Precision::Int8`]
    /// (see [`PcaModel::precision`]).
    pub int8: Option<QuantBasis>,
}

/// Why a PCA fit failed.
#[derive(Debug, Clone, PartialEq)]
pub enum PcaError {
    /// Fewer than two images.
    TooFewImages(usize),
    /// All images are identical: there is no variance to decompose.
    NoVariance,
    /// The eigen-decomposition did not converge.
    Eigen(String),
}

impl std::fmt::Display for PcaError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PcaError::TooFewImages(n) => write!(f, "PCA needs at least 2 images, got {n}"),
            PcaError::NoVariance => write!(f, "all images are identical: PCA has nothing to fit"),
            PcaError::Eigen(e) => write!(f, "eigen-decomposition failed: {e}"),
        }
    }
}

impl std::error::Error for PcaError {}

/// Result of a fit: the model and, when fewer components than asked for exist, why.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The model.
    pub model: PcaModel,
    /// Set when `n_pc` had to be reduced: n centred images have rank at most n − 1.
    pub warning: Option<String>,
}

/// Converts 8-bit gray pixels to [0, 1] floats (the normalisation of eqs. 1 and 12).
pub fn normalise_pixels(src: &[u8], dst: &mut [f32]) {
    assert_eq!(src.len(), dst.len(), "pixel buffers");
    for (d, s) in dst.iter_mut().zip(src) {
        *d = *s as f32 * (1.0 / 255.0);
    }
}

/// Fits eq. (1) on `n` images of `n_pixel` bytes each (`images` is `n × n_pixel`), keeping at
/// most `n_pc` components. n centred images have rank ≤ n − 1, so when `n_pc` exceeds the rank
/// the fit keeps the rank's worth of components and says so in [`Fit::warning`] (an error would
/// make the paper's own setting — N_PC = 100 from one 100-image demonstration — unusable).
pub fn fit(images: &[u8], n: usize, n_pixel: usize, n_pc: usize) -> Result<Fit, PcaError> {
    assert_eq!(images.len(), n * n_pixel, "images buffer");
    if n < 2 {
        return Err(PcaError::TooFewImages(n));
    }
    // Sequential faer: its parallel routines run on a pool of their own whose idle threads
    // spin and took a core from the rayon pool for the rest of the process (measured: physics
    // fell from 17,400 to 6,300 steps/s at batch 64 after one fit). The fit is a one-time cost.
    faer::set_global_parallelism(Par::Seq);
    // The mean image Ī from exact column sums, and C = X Xᵀ of the centred images
    // X = I/255 − Ī, exact in integers and rounded once (`gram`).
    let mut sums = vec![0u64; n_pixel];
    for img in images.chunks_exact(n_pixel) {
        for (m, &p) in sums.iter_mut().zip(img) {
            *m += p as u64;
        }
    }
    let mean: Vec<f64> = sums.iter().map(|&s| s as f64 / (255.0 * n as f64)).collect();
    let g = gram::centred_gram(images, n, n_pixel);
    let (v, eigenvalues, rank) = axes_of_gram(g, n, n_pc)?;
    // u_i = Xᵀ v_i / √λ_i, in blocks of pixels whose centred f64 rows are made from the bytes.
    let k = eigenvalues.len();
    let mut basis64 = vec![0f64; n_pixel * k];
    const B: usize = 1024;
    basis64.par_chunks_mut(B * k).enumerate().for_each(|(blk, out)| {
        let (q0, q1) = (blk * B, (blk * B + B).min(n_pixel));
        let w = q1 - q0;
        let xb = centred_block(images, n, n_pixel, &mean, q0, q1);
        let xm = MatRef::from_row_major_slice(&xb, n, w);
        matmul(MatMut::from_row_major_slice_mut(out, w, k), Accum::Replace, xm.transpose(), v.as_ref(), 1.0, Par::Seq);
    });
    let basis = signed_basis(basis64, n_pixel, k);
    let k = eigenvalues.len();
    let warning =
        (k < n_pc).then(|| format!("N_PC = {n_pc} requested, but {n} centred images have rank {rank}: using {k} principal components"));
    let mean32: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let mut model = PcaModel { n_pixel, n_pc: k, mean: mean32, basis, eigenvalues, offset: vec![0.0; k], int8: None };
    model.offset = model.compute_offset();
    Ok(Fit { model, warning })
}

/// Pixels `q0..q1` of the `n` images centred by `mean` (I/255 − Ī), as f64 rows (`n × (q1 − q0)`).
fn centred_block(images: &[u8], n: usize, n_pixel: usize, mean: &[f64], q0: usize, q1: usize) -> Vec<f64> {
    let w = q1 - q0;
    let mut xb = vec![0f64; n * w];
    for (i, row) in xb.chunks_exact_mut(w).enumerate() {
        for ((d, &px), m) in row.iter_mut().zip(&images[i * n_pixel + q0..i * n_pixel + q1]).zip(&mean[q0..q1]) {
            *d = px as f64 / 255.0 - m;
        }
    }
    xb
}

/// The top `n_pc` eigenvectors of the Gram matrix `g` (its lower triangle) of `n` centred rows,
/// each divided by √λ (so Xᵀ v is the unit principal axis), their variances λ / (n − 1), and the
/// rank of the rows.
fn axes_of_gram(g: faer::Mat<f64>, n: usize, n_pc: usize) -> Result<(faer::Mat<f64>, Vec<f32>, usize), PcaError> {
    let evd = g.self_adjoint_eigen(Side::Lower).map_err(|e| PcaError::Eigen(format!("{e:?}")))?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let lam_max = (0..n).map(|i| s[i]).fold(0.0f64, f64::max);
    if lam_max <= 1e-12 {
        return Err(PcaError::NoVariance);
    }
    // Eigenvalues come in nondecreasing order: take them from the top.
    let order: Vec<usize> = (0..n).rev().filter(|&i| s[i] > lam_max * 1e-9).collect();
    let rank = order.len().min(n - 1);
    let k = n_pc.min(rank);
    let mut v = faer::Mat::<f64>::zeros(n, k);
    for (c, &i) in order.iter().take(k).enumerate() {
        let inv = 1.0 / s[i].sqrt();
        for r in 0..n {
            v[(r, c)] = u[(r, i)] * inv;
        }
    }
    let eigenvalues: Vec<f32> = order.iter().take(k).map(|&i| (s[i] / (n - 1) as f64) as f32).collect();
    Ok((v, eigenvalues, rank))
}

/// The axes `[n_pixel × k]` (row-major f64) as f32, each component's sign fixed
/// deterministically: its largest-magnitude pixel positive.
fn signed_basis(mut basis64: Vec<f64>, n_pixel: usize, k: usize) -> Vec<f32> {
    for c in 0..k {
        let (mut best, mut arg) = (0.0f64, 0);
        for p in 0..n_pixel {
            let a = basis64[p * k + c].abs();
            if a > best {
                best = a;
                arg = p;
            }
        }
        if basis64[arg * k + c] < 0.0 {
            for p in 0..n_pixel {
                basis64[p * k + c] = -basis64[p * k + c];
            }
        }
    }
    basis64.iter().map(|&b| b as f32).collect()
}

/// Eq. (1)'s basis of `base` extended by up to `extra` components fitted on what `base` cannot
/// represent in `n` more images: each image is centred by `base`'s I_avg, its projection onto
/// `base`'s components is removed, and the top principal axes of these residuals are appended
/// (orthogonal to `base`'s by construction). `base`'s mean, components and eigenvalues are kept
/// as they were, so the factor scores of the original components do not change.
pub fn extend(base: &PcaModel, images: &[u8], n: usize, extra: usize) -> Result<Fit, PcaError> {
    let p = base.n_pixel;
    assert_eq!(images.len(), n * p, "images buffer");
    if n < 2 {
        return Err(PcaError::TooFewImages(n));
    }
    faer::set_global_parallelism(Par::Seq);
    let k0 = base.n_pc;
    // X = I/255 − Ī (Ī `base`'s mean), W = X U its scores, R = X − W Uᵀ the residuals. Their
    // Gram matrix R Rᵀ = X Xᵀ − 2 W Wᵀ + W (UᵀU) Wᵀ, with X Xᵀ_ij = G_ij / 255² − a_i − a_j + Σ Ī²
    // (G the exact byte products of `gram`, a_i = Σ_p I_ip Ī_p / 255): no n × N_pixel f64 copy.
    let mean: Vec<f64> = base.mean.iter().map(|&m| m as f64).collect();
    let u64: Vec<f64> = base.basis.iter().map(|&b| b as f64).collect();
    let um = MatRef::from_row_major_slice(&u64, p, k0);
    // W and a by blocks of pixels, each block's part summed in block order.
    const B: usize = 1024;
    let parts: Vec<(faer::Mat<f64>, Vec<f64>)> = (0..p.div_ceil(B))
        .into_par_iter()
        .map(|blk| {
            let (q0, q1) = (blk * B, (blk * B + B).min(p));
            let xb = centred_block(images, n, p, &mean, q0, q1);
            let mut w = faer::Mat::<f64>::zeros(n, k0);
            let xm = MatRef::from_row_major_slice(&xb, n, q1 - q0);
            matmul(w.as_mut(), Accum::Replace, xm, um.subrows(q0, q1 - q0), 1.0, Par::Seq);
            let a: Vec<f64> = (0..n).map(|i| (q0..q1).map(|q| images[i * p + q] as f64 * mean[q]).sum::<f64>() / 255.0).collect();
            (w, a)
        })
        .collect();
    let mut w = faer::Mat::<f64>::zeros(n, k0);
    let mut a = vec![0f64; n];
    for (wb, ab) in &parts {
        w += wb;
        a.iter_mut().zip(ab).for_each(|(s, v)| *s += v);
    }
    let mm: f64 = mean.iter().map(|m| m * m).sum();
    let g = gram::raw_gram(images, n, p);
    let mut utu = faer::Mat::<f64>::zeros(k0, k0);
    matmul(utu.as_mut(), Accum::Replace, um.transpose(), um, 1.0, Par::Seq);
    // W (UᵀU − 2 I) Wᵀ, added to X Xᵀ.
    let mut m2 = utu;
    for c in 0..k0 {
        m2[(c, c)] -= 2.0;
    }
    let wm = &w * &m2;
    let corr = &wm * w.transpose();
    let mut rr = faer::Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..=i {
            rr[(i, j)] = g[i * n + j] as f64 / (255.0 * 255.0) - a[i] - a[j] + mm + corr[(i, j)];
        }
    }
    let (v, lam, _) = axes_of_gram(rr, n, extra)?;
    // The new axes Rᵀ v = Xᵀ v − U (Wᵀ v), by blocks of pixels.
    let k1 = lam.len();
    let wtv = w.transpose() * &v;
    let mut more64 = vec![0f64; p * k1];
    more64.par_chunks_mut(B * k1.max(1)).enumerate().for_each(|(blk, out)| {
        let (q0, q1) = (blk * B, (blk * B + B).min(p));
        let xb = centred_block(images, n, p, &mean, q0, q1);
        let xm = MatRef::from_row_major_slice(&xb, n, q1 - q0);
        let mut o = MatMut::from_row_major_slice_mut(out, q1 - q0, k1);
        matmul(o.as_mut(), Accum::Replace, xm.transpose(), v.as_ref(), 1.0, Par::Seq);
        matmul(o, Accum::Add, um.subrows(q0, q1 - q0), wtv.as_ref(), -1.0, Par::Seq);
    });
    let more = signed_basis(more64, p, k1);
    let k = k0 + k1;
    let mut basis = vec![0f32; p * k];
    for q in 0..p {
        basis[q * k..q * k + k0].copy_from_slice(&base.basis[q * k0..(q + 1) * k0]);
        basis[q * k + k0..(q + 1) * k].copy_from_slice(&more[q * k1..(q + 1) * k1]);
    }
    let mut eigenvalues = base.eigenvalues.clone();
    eigenvalues.extend_from_slice(&lam);
    let mut model = PcaModel { n_pixel: p, n_pc: k, mean: base.mean.clone(), basis, eigenvalues, offset: vec![0.0; k], int8: None };
    model.offset = model.compute_offset();
    let warning = (k1 < extra).then(|| format!("{extra} extra components requested, the residuals gave {k1}"));
    Ok(Fit { model, warning })
}

impl PcaModel {
    fn compute_offset(&self) -> Vec<f32> {
        let k = self.n_pc;
        let mut off = vec![0f64; k];
        for p in 0..self.n_pixel {
            let m = self.mean[p] as f64;
            for i in 0..k {
                off[i] += m * self.basis[p * k + i] as f64;
            }
        }
        off.iter().map(|&o| o as f32).collect()
    }

    /// Recomputes the f32 offset after loading (the int8 basis is built by [`Self::set_precision`]).
    pub fn refresh_offset(&mut self) {
        self.offset = self.compute_offset();
    }

    /// The arithmetic [`Self::project_frames_u8`] uses.
    pub fn precision(&self) -> Precision {
        if self.int8.is_some() { Precision::Int8 } else { Precision::F32 }
    }

    /// Selects the projection's arithmetic (builds the quantised basis for int8). Errors when
    /// the basis cannot be projected exactly in 8 bits (see [`QuantBasis::new`]).
    pub fn set_precision(&mut self, precision: Precision) -> Result<(), String> {
        self.int8 = match precision {
            Precision::Int8 => Some(QuantBasis::new(&self.basis, &self.mean, self.n_pixel, self.n_pc)?),
            Precision::F32 => None,
        };
        Ok(())
    }

    /// Scratch for projecting up to `b` frames with [`Self::project_frames_u8`].
    pub fn scratch(&self, b: usize) -> Scratch {
        match &self.int8 {
            Some(q) => Scratch { pixels: Vec::new(), acc: vec![0; b * q.lanes()], background: None },
            None => Scratch { pixels: vec![0.0; b * self.n_pixel], acc: Vec::new(), background: None },
        }
    }

    /// Lets `scratch`'s int8 projections take the rows equal to `image` (the camera's static
    /// layer, `width` pixels per row) from precomputed sums: the same scores, fewer rows
    /// projected ([`int8`], "Band projection"). Builds the sums only when `scratch` holds none
    /// for this basis and image (one full projection's work; checking costs one comparison of
    /// the image), so it can run every tick. `None`, the f32 precision or a width that is not a
    /// multiple of 4 clear it (full projection).
    pub fn use_background(&self, scratch: &mut Scratch, image: Option<&[u8]>, width: usize) {
        let (Some(q), Some(image)) = (&self.int8, image) else {
            scratch.background = None;
            return;
        };
        let current = scratch.background.as_ref().is_some_and(|g| g.fingerprint == q.fingerprint && g.width == width && g.image == image);
        if !current {
            scratch.background = Background::new(q, image, width);
        }
    }

    /// Factor scores (eq. 1) of `b` 8-bit frames with the model's [`Precision`]: the one entry
    /// point every caller uses, so demonstrations, training and runs see the same scores (with
    /// or without a background in `scratch`, the same bits).
    pub fn project_frames_u8(&self, frames: &[u8], b: usize, scores: &mut [f32], scratch: &mut Scratch, split: bool) {
        self.project_frames_over(frames, None, b, scores, scratch, split);
    }

    /// [`Self::project_frames_u8`] with, per frame, the rows outside which it equals the
    /// background in `scratch` (`vt_camera::FrameBatch::rows`; any superset of the rows that
    /// differ): the int8 path then does not search for them. The same bits either way.
    pub fn project_frames_over(
        &self,
        frames: &[u8],
        rows: Option<&[Rows]>,
        b: usize,
        scores: &mut [f32],
        scratch: &mut Scratch,
        split: bool,
    ) {
        match &self.int8 {
            Some(q) => q.project_over(scratch.background.as_ref(), rows, frames, b, scores, &mut scratch.acc, split),
            None => {
                let px = &mut scratch.pixels[..b * self.n_pixel];
                if split {
                    px.par_chunks_mut(self.n_pixel).zip(frames.par_chunks(self.n_pixel)).for_each(|(d, s)| normalise_pixels(s, d));
                } else {
                    normalise_pixels(frames, px);
                }
                self.project(px, b, scores, split);
            }
        }
    }

    /// Scores of one 8-bit frame (allocates its scratch; for tools, not the tick).
    pub fn project_image(&self, frame: &[u8]) -> Vec<f32> {
        let mut w = vec![0f32; self.n_pc];
        let mut s = self.scratch(1);
        self.project_frames_u8(frame, 1, &mut w, &mut s, false);
        w
    }

    /// Factor scores of `b` images (`pixels` is `b × n_pixel`, normalised) into `scores`
    /// (`b × n_pc`): w = Uᵀ(I − I_avg), computed as I·U − I_avg·U. With `split` the rows are
    /// spread over the rayon pool in blocks of [`ROW_BLOCK`].
    ///
    /// Each row's scores are summed in a fixed order over the pixels (four at a time), whatever
    /// the batch size, the row's position in it, or the thread count: an episode's factor scores
    /// are bit-identical whether it runs alone or in a batch of 4,096. faer's GEMM, used for the
    /// fit, picks its blocking from the matrix shape, so its row results depend on the batch size
    /// — measured: a 4-episode batch drifted from the same episodes run alone.
    pub fn project(&self, pixels: &[f32], b: usize, scores: &mut [f32], split: bool) {
        let (p, k) = (self.n_pixel, self.n_pc);
        assert_eq!(pixels.len(), b * p, "pixels buffer");
        assert_eq!(scores.len(), b * k, "scores buffer");
        if split && b > ROW_BLOCK {
            scores.par_chunks_mut(ROW_BLOCK * k).zip(pixels.par_chunks(ROW_BLOCK * p)).for_each(|(out, px)| self.project_block(px, out));
        } else {
            for (out, px) in scores.chunks_mut(ROW_BLOCK * k).zip(pixels.chunks(ROW_BLOCK * p)) {
                self.project_block(px, out);
            }
        }
    }

    /// Projects up to [`ROW_BLOCK`] rows, reusing each group of four basis rows across them.
    fn project_block(&self, px: &[f32], out: &mut [f32]) {
        let (p, k) = (self.n_pixel, self.n_pc);
        let rows = out.len() / k;
        out.fill(0.0);
        let basis = &self.basis;
        let mut q = 0;
        while q + 4 <= p {
            let (b0, rest) = basis[q * k..(q + 4) * k].split_at(k);
            let (b1, rest) = rest.split_at(k);
            let (b2, b3) = rest.split_at(k);
            for r in 0..rows {
                let x = &px[r * p + q..r * p + q + 4];
                if x[0] == 0.0 && x[1] == 0.0 && x[2] == 0.0 && x[3] == 0.0 {
                    continue; // exact: black pixels add nothing
                }
                let (x0, x1, x2, x3) = (x[0], x[1], x[2], x[3]);
                let acc = &mut out[r * k..(r + 1) * k];
                for ((((a, &w0), &w1), &w2), &w3) in acc.iter_mut().zip(b0).zip(b1).zip(b2).zip(b3) {
                    *a += x0 * w0 + x1 * w1 + x2 * w2 + x3 * w3;
                }
            }
            q += 4;
        }
        while q < p {
            let bq = &basis[q * k..(q + 1) * k];
            for r in 0..rows {
                let x = px[r * p + q];
                let acc = &mut out[r * k..(r + 1) * k];
                for i in 0..k {
                    acc[i] += x * bq[i];
                }
            }
            q += 1;
        }
        for row in out.chunks_exact_mut(k) {
            for (w, o) in row.iter_mut().zip(&self.offset) {
                *w -= o;
            }
        }
    }

    /// Reference projection of one image, pixel by pixel in f64 (for tests).
    pub fn project_reference(&self, image: &[u8]) -> Vec<f32> {
        let k = self.n_pc;
        let mut w = vec![0f64; k];
        for p in 0..self.n_pixel {
            let d = image[p] as f64 / 255.0 - self.mean[p] as f64;
            for i in 0..k {
                w[i] += d * self.basis[p * k + i] as f64;
            }
        }
        w.iter().map(|&v| v as f32).collect()
    }

    /// Reconstructs an image (eq. 1 truncated to the first `use_pc` components) into `out`
    /// (gray levels 0–255).
    pub fn reconstruct(&self, scores: &[f32], use_pc: usize, out: &mut [u8]) {
        let k = self.n_pc;
        let use_pc = use_pc.min(k);
        for p in 0..self.n_pixel {
            let mut v = self.mean[p];
            for i in 0..use_pc {
                v += scores[i] * self.basis[p * k + i];
            }
            out[p] = (v * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }

    /// Component `i` as an image, scaled to 0–255 around mid-gray (for eigen-image grids).
    pub fn component_image(&self, i: usize) -> Vec<u8> {
        let k = self.n_pc;
        let col: Vec<f32> = (0..self.n_pixel).map(|p| self.basis[p * k + i]).collect();
        let m = col.iter().fold(0f32, |a, v| a.max(v.abs())).max(1e-12);
        col.iter().map(|v| (127.5 + 127.5 * v / m).round().clamp(0.0, 255.0) as u8).collect()
    }
}

/// Every episode's factor scores after the last projection, and the pixel scratch.
#[derive(Resource, Debug, Clone)]
pub struct ScoreBatch {
    /// Components per episode.
    pub n_pc: usize,
    /// `batch × n_pc` factor scores w_t.
    pub scores: Vec<f32>,
    /// Projection scratch, reused every tick.
    pub scratch: Scratch,
}

impl ScoreBatch {
    /// Scores of one episode.
    pub fn row(&self, slot: usize) -> &[f32] {
        &self.scores[slot * self.n_pc..(slot + 1) * self.n_pc]
    }
}

/// Bases of the actors' own (not in the paper): per slot, the basis its network reads when that
/// is not the world's [`PcaModel`], and the scores under it. The reward (eqs. 12–14) and every
/// check keep reading [`ScoreBatch`]; only the actor's input changes. The engine's `vsil`
/// learner uses it when its `iterate` component lets a network fitted in a basis of its own
/// act during the run. Present in a world only when some slot has such a basis.
#[derive(Resource, Debug, Clone)]
pub struct ActorBases {
    bases: Vec<PcaModel>,
    /// Per slot: the index into `bases` its actor reads, or `None` for the world's basis.
    slot_basis: Vec<Option<usize>>,
    /// Scores per slot, `stride` apart (a slot reads the first `n_pc` of its basis).
    scores: Vec<f32>,
    stride: usize,
    scratch: Vec<Scratch>,
    /// One run's scores before they are spread to their slots' rows.
    run: Vec<f32>,
}

impl ActorBases {
    /// `bases` and, per slot of the world, which of them its actor reads.
    pub fn new(bases: Vec<PcaModel>, slot_basis: Vec<Option<usize>>) -> Result<Self, String> {
        if let Some(i) = slot_basis.iter().flatten().find(|&&i| i >= bases.len()) {
            return Err(format!("actor basis {i} of {} bases", bases.len()));
        }
        let stride = bases.iter().map(|m| m.n_pc).max().unwrap_or(0);
        let b = slot_basis.len();
        let scratch = bases.iter().map(|m| m.scratch(b)).collect();
        Ok(ActorBases { bases, scores: vec![0.0; b * stride], slot_basis, stride, scratch, run: vec![0.0; b * stride] })
    }

    /// The scores slot `slot`'s actor reads, when it has a basis of its own.
    pub fn row(&self, slot: usize) -> Option<&[f32]> {
        let i = (*self.slot_basis.get(slot)?)?;
        let start = slot * self.stride;
        Some(&self.scores[start..start + self.bases[i].n_pc])
    }

    /// Projects `frames` (one per slot, `width` pixels per row, drawn over `background` when
    /// given) for every slot with a basis of its own, each run of neighbouring slots with the
    /// same basis in one product.
    pub fn project(&mut self, frames: &[u8], width: usize, background: Option<&[u8]>) {
        let split = rayon::current_num_threads() >= 2;
        let mut s = 0;
        while s < self.slot_basis.len() {
            let Some(i) = self.slot_basis[s] else {
                s += 1;
                continue;
            };
            let mut e = s + 1;
            while e < self.slot_basis.len() && self.slot_basis[e] == Some(i) {
                e += 1;
            }
            let m = &self.bases[i];
            let np = m.n_pixel;
            if frames.len() < e * np {
                break;
            }
            let out = &mut self.run[..(e - s) * m.n_pc];
            m.use_background(&mut self.scratch[i], background, width);
            m.project_frames_u8(&frames[s * np..e * np], e - s, out, &mut self.scratch[i], split);
            for (k, row) in out.chunks_exact(m.n_pc).enumerate() {
                let at = (s + k) * self.stride;
                self.scores[at..at + m.n_pc].copy_from_slice(row);
            }
            s = e;
        }
    }
}

/// Projects the frames of every slot that has a basis of its own ([`ActorBases`]) onto it, each
/// run of neighbouring slots with the same basis in one product (a row's scores do not depend
/// on the batch it is projected in). Reads [`FrameBatch`], [`StaticLayer`]; writes
/// [`ActorBases`]. After [`SimSet::Render`], beside [`project_frames`].
pub fn project_actor_bases(
    actor: Option<ResMut<ActorBases>>,
    frames: Res<FrameBatch>,
    layer: Option<Res<StaticLayer>>,
    clock: Option<ResMut<vt_core::StageClock>>,
) {
    let Some(mut actor) = actor else {
        return;
    };
    let t0 = std::time::Instant::now();
    actor.project(&frames.pixels, frames.width, layer.as_deref().map(|l| l.image.as_slice()));
    if let Some(mut c) = clock {
        c.project += t0.elapsed().as_secs_f64();
    }
}

/// Adds [`project_frames`] in [`SimSet::Project`] with the given model.
pub struct PcaPlugin {
    /// The fitted model.
    pub model: PcaModel,
}

impl Plugin for PcaPlugin {
    fn build(&self, app: &mut App) {
        let n = app.world().resource::<BatchSize>().0;
        let m = self.model.clone();
        app.insert_resource(ScoreBatch { n_pc: m.n_pc, scores: vec![0.0; n * m.n_pc], scratch: m.scratch(n) })
            .insert_resource(m)
            .add_systems(Update, (project_frames, project_actor_bases).in_set(SimSet::Project))
            // A reset episode's first view is projected like every other (vt_core::Reset).
            .add_systems(vt_core::Reset, (project_frames, project_actor_bases).in_set(SimSet::Project));
        let _ = app.world_mut().run_system_cached(project_frames);
    }
}

/// Projects every episode's frame onto the basis (eq. 1) in one batched product. Reads
/// [`FrameBatch`], [`PcaModel`] and, when the camera has one, [`StaticLayer`] (rows of a frame
/// equal to it are taken from precomputed sums, same bits; built on the first run, which
/// [`PcaPlugin`] does, and again only if the model or the layer change); writes [`ScoreBatch`].
/// After [`SimSet::Render`].
pub fn project_frames(
    model: Res<PcaModel>,
    frames: Res<FrameBatch>,
    layer: Option<Res<StaticLayer>>,
    mut batch: ResMut<ScoreBatch>,
    clock: Option<ResMut<vt_core::StageClock>>,
) {
    let t0 = std::time::Instant::now();
    let b = frames.pixels.len() / model.n_pixel;
    let batch = &mut *batch;
    model.use_background(&mut batch.scratch, layer.as_deref().map(|l| l.image.as_slice()), frames.width);
    // The renderer's rows refer to the layer the background was built from (checked by id).
    let rows = layer.as_deref().filter(|l| frames.layer == l.id && frames.rows.len() == b).map(|_| frames.rows.as_slice());
    model.project_frames_over(&frames.pixels, rows, b, &mut batch.scores, &mut batch.scratch, rayon::current_num_threads() >= 2);
    if let Some(mut c) = clock {
        c.project += t0.elapsed().as_secs_f64();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Synthetic images: moving bright squares on a gray background.
    fn images(n: usize, side: usize) -> Vec<u8> {
        let mut v = vec![100u8; n * side * side];
        for k in 0..n {
            let (x0, y0) = (2 + (k * 3) % (side - 10), 3 + (k * 7) % (side - 10));
            for y in y0..y0 + 6 {
                for x in x0..x0 + 6 {
                    v[k * side * side + y * side + x] = 240;
                }
            }
        }
        v
    }

    #[test]
    fn actor_bases_give_each_slot_its_own_bases_scores() {
        let (n, side) = (24, 32);
        let imgs = images(n, side);
        let np = side * side;
        let a = fit(&imgs[..12 * np], 12, np, 5).unwrap().model;
        let b = fit(&imgs[12 * np..], 12, np, 3).unwrap().model;
        // Slots 0, 1: basis 1; slot 2: the world's; slots 3, 4: basis 0.
        let mut ab = ActorBases::new(vec![a.clone(), b.clone()], vec![Some(1), Some(1), None, Some(0), Some(0)]).unwrap();
        ab.project(&imgs[..5 * np], side, None);
        for (slot, m) in [(0, Some(&b)), (1, Some(&b)), (2, None), (3, Some(&a)), (4, Some(&a))] {
            let frame = &imgs[slot * np..(slot + 1) * np];
            match m {
                Some(m) => assert_eq!(ab.row(slot).unwrap(), m.project_image(frame).as_slice(), "slot {slot}"),
                None => assert!(ab.row(slot).is_none()),
            }
        }
        assert!(ActorBases::new(vec![a], vec![Some(1)]).is_err(), "a basis index out of range is refused");
    }

    /// The f64 route the fit and `extend` took before the exact integer Gram matrix: the centred
    /// (or residual) rows in f64, their Gram matrix by faer, the same eigen-decomposition.
    fn reference_axes(x: &[f64], n: usize, n_pixel: usize, n_pc: usize) -> (Vec<f32>, Vec<f32>) {
        let xm = MatRef::from_row_major_slice(x, n, n_pixel);
        let mut g = faer::Mat::<f64>::zeros(n, n);
        matmul(g.as_mut(), Accum::Replace, xm, xm.transpose(), 1.0, Par::Seq);
        let (v, lam, _) = axes_of_gram(g, n, n_pc).unwrap();
        let k = lam.len();
        let mut basis64 = vec![0f64; n_pixel * k];
        matmul(MatMut::from_row_major_slice_mut(&mut basis64, n_pixel, k), Accum::Replace, xm.transpose(), v.as_ref(), 1.0, Par::Seq);
        (signed_basis(basis64, n_pixel, k), lam)
    }

    /// Moving squares plus seeded noise: every image its own.
    fn noisy(n: usize, side: usize) -> Vec<u8> {
        let mut imgs = images(n, side);
        let mut state = 0x9E37_79B9_7F4A_7C15u64 ^ n as u64;
        for v in imgs.iter_mut() {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            *v = v.saturating_add((state >> 60) as u8);
        }
        imgs
    }

    /// The same components (eigenvalues to 1e-6, axes parallel to 1e-6) for the top `k`.
    fn assert_same_axes(
        what: &str,
        basis: &[f32],
        lam: &[f32],
        k_of: usize,
        ref_basis: &[f32],
        ref_lam: &[f32],
        k_ref: usize,
        p: usize,
        top: usize,
    ) {
        for c in 0..top {
            let (a, b) = (lam[c] as f64, ref_lam[c] as f64);
            assert!((a - b).abs() <= 1e-6 * b.abs(), "{what}: eigenvalue {c}: {a} vs {b}");
            let dot: f64 = (0..p).map(|q| basis[q * k_of + c] as f64 * ref_basis[q * k_ref + c] as f64).sum();
            assert!(dot > 1.0 - 1e-6, "{what}: axis {c}: cosine {dot}");
        }
    }

    #[test]
    fn the_exact_integer_routes_give_the_f64_routes_components() {
        for (n, side) in [(13, 128), (91, 128), (257, 96)] {
            let imgs = noisy(n, side);
            let p = side * side;
            let mut mean = vec![0f64; p];
            for img in imgs.chunks_exact(p) {
                for (m, &v) in mean.iter_mut().zip(img) {
                    *m += v as f64 / 255.0;
                }
            }
            mean.iter_mut().for_each(|m| *m /= n as f64);
            let x: Vec<f64> = imgs.chunks_exact(p).flat_map(|img| img.iter().zip(&mean).map(|(&v, m)| v as f64 / 255.0 - m)).collect();
            let (rb, rl) = reference_axes(&x, n, p, 8);
            let f = fit(&imgs, n, p, 8).unwrap().model;
            assert_same_axes(&format!("fit n {n}"), &f.basis, &f.eigenvalues, f.n_pc, &rb, &rl, rl.len(), p, 5);

            // extend: a base fitted on the first third, extended by the residuals of the rest.
            let n0 = n / 3;
            let base = fit(&imgs[..n0 * p], n0, p, 4).unwrap().model;
            let (rest, nr) = (&imgs[n0 * p..], n - n0);
            let k0 = base.n_pc;
            let mut r: Vec<f64> =
                rest.chunks_exact(p).flat_map(|img| img.iter().zip(&base.mean).map(|(&v, &m)| v as f64 / 255.0 - m as f64)).collect();
            for row in r.chunks_exact_mut(p) {
                let w: Vec<f64> = (0..k0).map(|c| (0..p).map(|q| row[q] * base.basis[q * k0 + c] as f64).sum()).collect();
                for q in 0..p {
                    row[q] -= (0..k0).map(|c| w[c] * base.basis[q * k0 + c] as f64).sum::<f64>();
                }
            }
            let (eb, el) = reference_axes(&r, nr, p, 6);
            let e = extend(&base, rest, nr, 6).unwrap().model;
            let k1 = e.n_pc - k0;
            let new_axes: Vec<f32> = (0..p).flat_map(|q| e.basis[q * e.n_pc + k0..(q + 1) * e.n_pc].to_vec()).collect();
            assert_same_axes(&format!("extend n {n}"), &new_axes, &e.eigenvalues[k0..], k1, &eb, &el, el.len(), p, 4);
        }
    }

    #[test]
    fn basis_is_orthonormal_and_reconstructs_the_training_images() {
        let (n, side) = (24, 32);
        let imgs = images(n, side);
        let fit = fit(&imgs, n, side * side, 100).unwrap();
        let m = &fit.model;
        assert!(fit.warning.is_some(), "24 images cannot give 100 components");
        assert!(m.n_pc <= n - 1);
        for i in 0..m.n_pc {
            for j in 0..m.n_pc {
                let dot: f64 = (0..m.n_pixel).map(|p| m.basis[p * m.n_pc + i] as f64 * m.basis[p * m.n_pc + j] as f64).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-4, "u{i}·u{j} = {dot}");
            }
        }
        assert!(m.eigenvalues.windows(2).all(|w| w[0] >= w[1]), "eigenvalues sorted");
        // With all components the training images come back (mean absolute error < 1 gray level).
        let mut px = vec![0f32; m.n_pixel];
        let mut w = vec![0f32; m.n_pc];
        let mut out = vec![0u8; m.n_pixel];
        let mut worst = 0f32;
        for k in 0..n {
            let img = &imgs[k * m.n_pixel..(k + 1) * m.n_pixel];
            normalise_pixels(img, &mut px);
            m.project(&px, 1, &mut w, false);
            m.reconstruct(&w, m.n_pc, &mut out);
            let mae = img.iter().zip(&out).map(|(a, b)| (*a as f32 - *b as f32).abs()).sum::<f32>() / m.n_pixel as f32;
            worst = worst.max(mae);
        }
        assert!(worst < 1.0, "mean absolute reconstruction error {worst} gray levels");
    }

    #[test]
    fn batched_projection_equals_the_per_image_reference() {
        let (n, side) = (20, 32);
        let imgs = images(n, side);
        let m = fit(&imgs, n, side * side, 8).unwrap().model;
        let mut px = vec![0f32; n * m.n_pixel];
        normalise_pixels(&imgs, &mut px);
        for split in [false, true] {
            let mut scores = vec![0f32; n * m.n_pc];
            m.project(&px, n, &mut scores, split);
            for k in 0..n {
                let r = m.project_reference(&imgs[k * m.n_pixel..(k + 1) * m.n_pixel]);
                for i in 0..m.n_pc {
                    assert!((scores[k * m.n_pc + i] - r[i]).abs() < 1e-3, "image {k} score {i}: {} vs {}", scores[k * m.n_pc + i], r[i]);
                }
            }
        }
    }

    #[test]
    fn too_few_or_identical_images_are_errors() {
        assert_eq!(fit(&[1, 2, 3, 4], 1, 4, 2).unwrap_err(), PcaError::TooFewImages(1));
        assert_eq!(fit(&[7; 12], 3, 4, 2).unwrap_err(), PcaError::NoVariance);
    }
}
