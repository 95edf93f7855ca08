//! PCA plugin: view-based image compression (paper §V, eq. 1).
//!
//! Owns: [`PcaModel`] (mean image I_avg, principal components u_i, eigenvalues) and
//! [`ScoreBatch`] (every episode's factor scores w_t, plus the f32 pixel scratch the projection
//! reads). Reads [`vt_camera::FrameBatch`]. The projection runs once per tick for all episodes
//! as one batched matrix product.
//!
//! Layout: the basis is stored **[N_pixel × N_PC] row-major** (each pixel's N_PC weights
//! contiguous): on this machine that was 1.7–7× faster than the usual [N_PC × N_pixel] at
//! batch ≤ 64, and two sequential faer products on half batches inside `rayon::join` beat
//! faer's own `Par::rayon(2)` by 1.3–1.8× (`../shared/MEASURED.md`).
//!
//! Fitting uses the eigen-decomposition of the small Gram matrix X Xᵀ (n × n for n images)
//! rather than an SVD of the n × 65,536 data matrix: n ≪ N_pixel, so the Gram route costs one
//! n × 65,536 × n product plus an n × n eigenproblem, computed in f64.

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par, Side};
use rayon::prelude::*;
use vt_camera::FrameBatch;
use vt_core::{BatchSize, SimSet};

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
    // Centred data X (n × P), f64.
    let mut mean = vec![0f64; n_pixel];
    for img in images.chunks_exact(n_pixel) {
        for (m, &p) in mean.iter_mut().zip(img) {
            *m += p as f64 / 255.0;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let mut x = vec![0f64; n * n_pixel];
    x.par_chunks_mut(n_pixel).zip(images.par_chunks_exact(n_pixel)).for_each(|(row, img)| {
        for ((d, &p), m) in row.iter_mut().zip(img).zip(&mean) {
            *d = p as f64 / 255.0 - m;
        }
    });
    let xm = MatRef::from_row_major_slice(&x, n, n_pixel);
    // Gram matrix G = X Xᵀ (n × n).
    let mut g = faer::Mat::<f64>::zeros(n, n);
    matmul(g.as_mut(), Accum::Replace, xm, xm.transpose(), 1.0, Par::rayon(0));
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
    let warning = (k < n_pc).then(|| {
        format!("N_PC = {n_pc} requested, but {n} centred images have rank {rank}: using {k} principal components")
    });
    // u_i = Xᵀ v_i / sqrt(λ_i), laid out [P × k] row-major.
    let mut v = faer::Mat::<f64>::zeros(n, k);
    for (c, &i) in order.iter().take(k).enumerate() {
        let inv = 1.0 / s[i].sqrt();
        for r in 0..n {
            v[(r, c)] = u[(r, i)] * inv;
        }
    }
    let mut basis64 = vec![0f64; n_pixel * k];
    matmul(MatMut::from_row_major_slice_mut(&mut basis64, n_pixel, k), Accum::Replace, xm.transpose(), v.as_ref(), 1.0, Par::rayon(0));
    // Fix each component's sign deterministically (largest-magnitude pixel positive).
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
    let basis: Vec<f32> = basis64.iter().map(|&b| b as f32).collect();
    let eigenvalues: Vec<f32> = order.iter().take(k).map(|&i| (s[i] / (n - 1) as f64) as f32).collect();
    let mean32: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let mut model = PcaModel { n_pixel, n_pc: k, mean: mean32, basis, eigenvalues, offset: vec![0.0; k] };
    model.offset = model.compute_offset();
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

    /// Recomputes derived fields after loading.
    pub fn refresh_offset(&mut self) {
        self.offset = self.compute_offset();
    }

    /// Factor scores of `b` images (`pixels` is `b × n_pixel`, normalised) into `scores`
    /// (`b × n_pc`): w = Uᵀ(I − I_avg), computed as I·U − I_avg·U. With `split` the batch is
    /// halved across two threads (`rayon::join`), each half one sequential faer product.
    pub fn project(&self, pixels: &[f32], b: usize, scores: &mut [f32], split: bool) {
        let (p, k) = (self.n_pixel, self.n_pc);
        assert_eq!(pixels.len(), b * p, "pixels buffer");
        assert_eq!(scores.len(), b * k, "scores buffer");
        let basis = MatRef::from_row_major_slice(&self.basis, p, k);
        let run = |px: &[f32], out: &mut [f32], rows: usize| {
            if rows == 0 {
                return;
            }
            let lhs = MatRef::from_row_major_slice(px, rows, p);
            matmul(MatMut::from_row_major_slice_mut(out, rows, k), Accum::Replace, lhs, basis, 1.0f32, Par::Seq);
            for row in out.chunks_exact_mut(k) {
                for (w, o) in row.iter_mut().zip(&self.offset) {
                    *w -= o;
                }
            }
        };
        if split && b >= 2 {
            let h = b / 2;
            let (pa, pb) = pixels.split_at(h * p);
            let (sa, sb) = scores.split_at_mut(h * k);
            rayon::join(|| run(pa, sa, h), || run(pb, sb, b - h));
        } else {
            run(pixels, scores, b);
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
    /// `batch × n_pixel` normalised pixels (scratch, reused every tick).
    pub pixels: Vec<f32>,
}

impl ScoreBatch {
    /// Scores of one episode.
    pub fn row(&self, slot: usize) -> &[f32] {
        &self.scores[slot * self.n_pc..(slot + 1) * self.n_pc]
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
        app.insert_resource(ScoreBatch { n_pc: m.n_pc, scores: vec![0.0; n * m.n_pc], pixels: vec![0.0; n * m.n_pixel] })
            .insert_resource(m)
            .add_systems(Update, project_frames.in_set(SimSet::Project));
        let _ = app.world_mut().run_system_cached(project_frames);
    }
}

/// Projects every episode's frame onto the basis (eq. 1) in one batched product. Reads
/// [`FrameBatch`], [`PcaModel`]; writes [`ScoreBatch`]. After [`SimSet::Render`].
pub fn project_frames(model: Res<PcaModel>, frames: Res<FrameBatch>, mut batch: ResMut<ScoreBatch>) {
    let b = frames.pixels.len() / model.n_pixel;
    let batch = &mut *batch;
    batch.pixels.par_chunks_mut(model.n_pixel).zip(frames.pixels.par_chunks(model.n_pixel)).for_each(|(d, s)| normalise_pixels(s, d));
    model.project(&batch.pixels, b, &mut batch.scores, rayon::current_num_threads() >= 2);
}
