//! Frozen encoders `E`: images → feature vectors.
//!
//! Images are flattened in HWC order (the order of a `u8` RGB buffer); `u8` pixels are read
//! as `p / 255`. An encoder is fitted once (or drawn from a seed) and then frozen: nothing
//! trains it afterwards.
//!
//! Both encoders here are linear, `z = ((x − μ) · Pᵀ) ⊙ s`:
//! - **PCA** (`fit_pca`): `P` holds the top-`d` principal directions of a seeded subsample
//!   of frames, found by randomised PCA (Halko, Martinsson & Tropp 2011: a Gaussian test
//!   matrix, `power_iterations` rounds of subspace iteration with QR re-orthonormalisation,
//!   then a thin SVD of the small `(d + oversample) × D` projected matrix, all through faer).
//!   With `whiten`, `s = 1/√(λ + ε)` gives each feature unit variance on the fitting set.
//!   Each direction's sign is fixed (its largest-magnitude entry positive), so a refit on
//!   the same frames gives the same bits.
//!   With `blur_sigma` σ > 0 (and the frames' `image_shape`), the PCA is fitted on the frames
//!   blurred by a separable Gaussian of σ pixels per channel (zero padding, kernel radius
//!   ⌈3σ⌉), `B`; since `B` is linear and symmetric, `V (B x − B μ) = (V B)(x − μ)`, so the
//!   stored `P = V B` (each direction blurred) encodes raw frames: still one linear map, and
//!   nothing changes for a reader of the file. Why: a small moving blob (PointMaze's ball,
//!   ~10 pixels) has a nearly flat covariance spectrum, so the top directions of the raw
//!   frames are an arbitrary mix of many equally strong ones; blurring makes the spectrum
//!   fall with frequency, so the top directions become the smooth, low-frequency ones that
//!   say where the blob is (`tests/encoder_probe.rs` measures it).
//! - **Random projection** (`random_projection`): `P` is Gaussian with entries `N(0, 1/D)`
//!   from a seed (the control; `μ` is the frames' mean when fitted, else 0).
//!
//! A pretrained encoder (DINOv2 through ONNX or candle) would implement [`Encoder`] too.

use crate::nn::{gemm, Matrix};
use crate::rng::Rng;
use crate::store::{json_usize, Component, Loader, ModelFileError, ParamSet};
use faer::MatRef;

/// An image encoder: `n` images of `input_dim()` values each → `n × dim()` features.
pub trait Encoder {
    /// Values per image (`H·W·C`).
    fn input_dim(&self) -> usize;
    /// Feature dimension `d`.
    fn dim(&self) -> usize;
    /// Encodes `n` images of `f32` pixels (in `[0, 1]` for images), row-major `n × d` out.
    fn encode_batch(&self, pixels: &[f32], n: usize) -> Vec<f32>;
    /// Encodes `n` `u8` images (read as `p / 255`).
    fn encode_batch_u8(&self, pixels: &[u8], n: usize) -> Vec<f32> {
        let f: Vec<f32> = pixels.iter().map(|&p| p as f32 * (1.0 / 255.0)).collect();
        self.encode_batch(&f, n)
    }
}

/// Which linear encoder, with what it was made from.
#[derive(Clone, Debug, PartialEq)]
pub enum LinearKind {
    Pca {
        whiten: bool,
        /// σ of the Gaussian blur the directions were fitted under (0: none).
        blur_sigma: f32,
        /// Variance of the fitting frames along each direction (`σᵢ²/(n−1)`).
        explained_variance: Vec<f32>,
        /// Total variance of the fitting frames (for the fraction explained).
        total_variance: f32,
    },
    RandomProjection {
        seed: u64,
    },
}

/// `z = ((x − μ) · Pᵀ) ⊙ s`.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearEncoder {
    pub kind: LinearKind,
    /// μ, `[D]`.
    pub mean: Vec<f32>,
    /// P, `[d, D]`.
    pub components: Matrix,
    /// s, `[d]`.
    pub scale: Vec<f32>,
    /// `μ · Pᵀ ⊙ s`, cached.
    offset: Vec<f32>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PcaConfig {
    pub dim: usize,
    /// Extra random directions beyond `dim` (Halko et al. suggest 5–10).
    pub oversample: usize,
    pub power_iterations: usize,
    pub whiten: bool,
    /// Fit on at most this many frames, drawn without replacement from the seed.
    pub max_samples: usize,
    pub seed: u64,
}

/// The Gaussian blur a PCA is fitted under ([`LinearEncoder::fit_pca_blurred`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blur {
    /// σ in pixels (0: none).
    pub sigma: f32,
    /// `(height, width, channels)` of the HWC frames.
    pub shape: (usize, usize, usize),
}

impl Default for PcaConfig {
    fn default() -> Self {
        PcaConfig {
            dim: 64,
            oversample: 10,
            power_iterations: 2,
            whiten: false,
            max_samples: 2048,
            seed: 0,
        }
    }
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq)]
pub enum FitError {
    /// Fewer frames than features asked for, or no pixels.
    TooFewFrames { frames: usize, dim: usize },
    /// `pixels.len()` is not `n × input_dim`.
    BadInput(String),
    /// The small SVD did not converge.
    Svd,
}

impl std::fmt::Display for FitError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FitError::TooFewFrames { frames, dim } => write!(
                f,
                "PCA needs more than {dim} frames for {dim} features, got {frames}"
            ),
            FitError::BadInput(m) => write!(f, "{m}"),
            FitError::Svd => write!(f, "the SVD of the projected frames did not converge"),
        }
    }
}

impl std::error::Error for FitError {}

/// Blurs HWC images in place by a separable Gaussian of `sigma` pixels (zero padding; the
/// kernel is normalised over its full support, so the operator is symmetric).
pub fn gaussian_blur(img: &mut [f32], shape: (usize, usize, usize), sigma: f32) {
    let (h, w, c) = shape;
    let n = h * w * c;
    assert_eq!(img.len() % n.max(1), 0, "gaussian_blur: not whole images");
    if sigma <= 0.0 || n == 0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-0.5 * (i as f32 / sigma).powi(2)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let mut tmp = vec![0f32; n];
    for im in img.chunks_mut(n) {
        // along x (width: neighbours `c` apart), then along y (height: `w * c` apart)
        blur_pass(im, &mut tmp, (h, w, c), &k, r, false);
        blur_pass(&tmp, im, (h, w, c), &k, r, true);
    }
}

/// One 1-D pass of [`gaussian_blur`] from `src` into `dst` (zero padding), along y when
/// `along_y`, else along x.
fn blur_pass(
    src: &[f32],
    dst: &mut [f32],
    (h, w, c): (usize, usize, usize),
    k: &[f32],
    r: isize,
    along_y: bool,
) {
    for y in 0..h {
        for x in 0..w {
            let (at, len) = if along_y { (y, h) } else { (x, w) };
            for ch in 0..c {
                let mut acc = 0f32;
                for (t, kv) in k.iter().enumerate() {
                    let q = at as isize + t as isize - r;
                    if q >= 0 && (q as usize) < len {
                        let (yy, xx) = if along_y {
                            (q as usize, x)
                        } else {
                            (y, q as usize)
                        };
                        acc += kv * src[(yy * w + xx) * c + ch];
                    }
                }
                dst[(y * w + x) * c + ch] = acc;
            }
        }
    }
}

fn orthonormal_columns(m: MatRef<'_, f32>) -> faer::Mat<f32> {
    m.qr().compute_thin_Q()
}

impl LinearEncoder {
    fn build(
        kind: LinearKind,
        mean: Vec<f32>,
        components: Matrix,
        scale: Vec<f32>,
    ) -> LinearEncoder {
        let d = components.rows();
        let mut offset = vec![0f32; d];
        for (i, o) in offset.iter_mut().enumerate() {
            let dot: f64 = components
                .row(i)
                .iter()
                .zip(&mean)
                .map(|(p, m)| *p as f64 * *m as f64)
                .sum();
            *o = dot as f32 * scale[i];
        }
        LinearEncoder {
            kind,
            mean,
            components,
            scale,
            offset,
        }
    }

    /// Fits a PCA encoder on `n` frames of `input_dim` values each.
    pub fn fit_pca(
        pixels: &[f32],
        n: usize,
        input_dim: usize,
        cfg: &PcaConfig,
    ) -> Result<LinearEncoder, FitError> {
        Self::fit_pca_blurred(pixels, n, input_dim, cfg, None)
    }

    /// [`fit_pca`](Self::fit_pca) on the frames blurred by `blur` (the module docs say how
    /// the blur is folded into the stored directions); `None` or σ = 0 is plain PCA.
    pub fn fit_pca_blurred(
        pixels: &[f32],
        n: usize,
        input_dim: usize,
        cfg: &PcaConfig,
        blur: Option<Blur>,
    ) -> Result<LinearEncoder, FitError> {
        if input_dim == 0 || pixels.len() != n * input_dim {
            return Err(FitError::BadInput(format!(
                "{} values is not {n} frames of {input_dim}",
                pixels.len()
            )));
        }
        let mut rng = Rng::new(cfg.seed);
        // Seeded subsample without replacement, kept in frame order.
        let mut idx: Vec<usize> = (0..n).collect();
        if n > cfg.max_samples {
            for i in 0..cfg.max_samples {
                let j = i + rng.below(n - i);
                idx.swap(i, j);
            }
            idx.truncate(cfg.max_samples);
            idx.sort_unstable();
        }
        let m = idx.len();
        let k = cfg.dim;
        if k == 0 || m <= k || k > input_dim {
            return Err(FitError::TooFewFrames { frames: m, dim: k });
        }
        let dd = input_dim;
        // Mean (f64 accumulation) and the centred subsample.
        let mut mean64 = vec![0f64; dd];
        for &i in &idx {
            for (a, &v) in mean64.iter_mut().zip(&pixels[i * dd..(i + 1) * dd]) {
                *a += v as f64;
            }
        }
        let mean: Vec<f32> = mean64.iter().map(|s| (s / m as f64) as f32).collect();
        let mut x = Matrix::zeros(m, dd);
        let mut total = 0f64;
        for (r, &i) in idx.iter().enumerate() {
            let row = x.row_mut(r);
            for j in 0..dd {
                row[j] = pixels[i * dd + j] - mean[j];
                total += (row[j] as f64).powi(2);
            }
        }
        let blur = match blur {
            Some(b) if b.sigma > 0.0 => {
                // a frame of several views is blurred view by view
                let view = b.shape.0 * b.shape.1 * b.shape.2;
                if view == 0 || dd % view != 0 {
                    return Err(FitError::BadInput(format!(
                        "a blur over {:?} images is not {dd} values per frame",
                        b.shape
                    )));
                }
                Some(b)
            }
            _ => None,
        };
        if let Some(b) = blur {
            // B(x − μ); the variances below are the blurred frames'.
            gaussian_blur(x.data_mut(), b.shape, b.sigma);
            total = x.data().iter().map(|v| (*v as f64).powi(2)).sum();
        }
        let total_variance = (total / (m - 1) as f64) as f32;
        let l = (k + cfg.oversample).min(m).min(dd);
        // Range finder: Y = X Ω, Q = orth(Y), then power iterations.
        let mut omega = Matrix::zeros(dd, l);
        rng.fill_normal(omega.data_mut(), 1.0);
        let mut y = faer::Mat::<f32>::zeros(m, l);
        gemm(y.as_mut(), false, x.as_faer(), omega.as_faer());
        let mut q = orthonormal_columns(y.as_ref());
        for _ in 0..cfg.power_iterations {
            let mut z = faer::Mat::<f32>::zeros(dd, l);
            gemm(z.as_mut(), false, x.as_faer().transpose(), q.as_ref());
            let qz = orthonormal_columns(z.as_ref());
            gemm(y.as_mut(), false, x.as_faer(), qz.as_ref());
            q = orthonormal_columns(y.as_ref());
        }
        // B = Qᵀ X (l × D) and its thin SVD B = U Σ Vᵀ: X's top directions are V's columns.
        let mut b = faer::Mat::<f32>::zeros(l, dd);
        gemm(b.as_mut(), false, q.as_ref().transpose(), x.as_faer());
        let svd = b.thin_svd().map_err(|_| FitError::Svd)?;
        let v = svd.V();
        let s = svd.S().column_vector();
        let mut components = Matrix::zeros(k, dd);
        let mut explained_variance = Vec::with_capacity(k);
        for c in 0..k {
            let row = components.row_mut(c);
            let mut big = 0usize;
            for j in 0..dd {
                row[j] = v[(j, c)];
                if row[j].abs() > row[big].abs() {
                    big = j;
                }
            }
            if row[big] < 0.0 {
                row.iter_mut().for_each(|a| *a = -*a);
            }
            let sv = s[c] as f64;
            explained_variance.push((sv * sv / (m - 1) as f64) as f32);
        }
        if let Some(b) = blur {
            // P = V B (B symmetric): the directions applied to raw frames.
            gaussian_blur(components.data_mut(), b.shape, b.sigma);
        }
        let scale = if cfg.whiten {
            let eps = 1e-6 * explained_variance[0].max(f32::MIN_POSITIVE);
            explained_variance
                .iter()
                .map(|v| 1.0 / (v + eps).sqrt())
                .collect()
        } else {
            vec![1.0; k]
        };
        Ok(LinearEncoder::build(
            LinearKind::Pca {
                whiten: cfg.whiten,
                blur_sigma: blur.map_or(0.0, |b| b.sigma),
                explained_variance,
                total_variance,
            },
            mean,
            components,
            scale,
        ))
    }

    /// A seeded Gaussian projection to `dim` features, centred on `mean` (zeros if `None`).
    pub fn random_projection(
        input_dim: usize,
        dim: usize,
        seed: u64,
        mean: Option<Vec<f32>>,
    ) -> LinearEncoder {
        let mut rng = Rng::new(seed);
        let mut p = Matrix::zeros(dim, input_dim);
        rng.fill_normal(p.data_mut(), 1.0 / (input_dim.max(1) as f32).sqrt());
        let mean = mean.unwrap_or_else(|| vec![0.0; input_dim]);
        assert_eq!(mean.len(), input_dim);
        LinearEncoder::build(
            LinearKind::RandomProjection { seed },
            mean,
            p,
            vec![1.0; dim],
        )
    }

    /// The per-pixel mean of `n` frames (to centre a random projection like PCA).
    pub fn frame_mean(pixels: &[f32], n: usize, input_dim: usize) -> Vec<f32> {
        let mut s = vec![0f64; input_dim];
        for i in 0..n {
            for (a, &v) in s
                .iter_mut()
                .zip(&pixels[i * input_dim..(i + 1) * input_dim])
            {
                *a += v as f64;
            }
        }
        s.iter().map(|v| (v / n.max(1) as f64) as f32).collect()
    }

    /// Fraction of the fitting frames' variance the PCA directions keep (None for others).
    pub fn explained_fraction(&self) -> Option<f32> {
        match &self.kind {
            LinearKind::Pca {
                explained_variance,
                total_variance,
                ..
            } => {
                Some(explained_variance.iter().sum::<f32>() / total_variance.max(f32::MIN_POSITIVE))
            }
            LinearKind::RandomProjection { .. } => None,
        }
    }
}

impl Encoder for LinearEncoder {
    fn input_dim(&self) -> usize {
        self.components.cols()
    }
    fn dim(&self) -> usize {
        self.components.rows()
    }
    fn encode_batch(&self, pixels: &[f32], n: usize) -> Vec<f32> {
        let (d, dd) = (self.dim(), self.input_dim());
        assert_eq!(
            pixels.len(),
            n * dd,
            "encode_batch: {} values is not {n} images of {dd}",
            pixels.len()
        );
        let mut out = Matrix::zeros(n, d);
        gemm(
            out.as_faer_mut(),
            false,
            MatRef::from_row_major_slice(pixels, n, dd),
            self.components.as_faer().transpose(),
        );
        for i in 0..n {
            for ((z, s), o) in out.row_mut(i).iter_mut().zip(&self.scale).zip(&self.offset) {
                *z = *z * s - o;
            }
        }
        out.into_vec()
    }
}

impl Component for LinearEncoder {
    fn describe(&self) -> serde_json::Value {
        let mut v = serde_json::json!({ "input_dim": self.input_dim(), "dim": self.dim() });
        match &self.kind {
            LinearKind::Pca {
                whiten,
                blur_sigma,
                total_variance,
                ..
            } => {
                v["kind"] = "pca".into();
                v["whiten"] = (*whiten).into();
                if *blur_sigma > 0.0 {
                    v["blur_sigma"] = (*blur_sigma as f64).into();
                }
                v["total_variance"] = (*total_variance as f64).into();
            }
            LinearKind::RandomProjection { seed } => {
                v["kind"] = "random_projection".into();
                v["seed"] = (*seed).into();
            }
        }
        v
    }

    fn write_tensors(&self, set: &mut ParamSet, prefix: &str) {
        let (d, dd) = (self.dim(), self.input_dim());
        set.insert(format!("{prefix}.mean"), vec![dd], self.mean.clone());
        set.insert(
            format!("{prefix}.components"),
            vec![d, dd],
            self.components.data().to_vec(),
        );
        set.insert(format!("{prefix}.scale"), vec![d], self.scale.clone());
        if let LinearKind::Pca {
            explained_variance, ..
        } = &self.kind
        {
            set.insert(
                format!("{prefix}.explained_variance"),
                vec![d],
                explained_variance.clone(),
            );
        }
    }

    fn read(
        ld: &mut Loader<'_>,
        prefix: &str,
        desc: &serde_json::Value,
    ) -> Result<Self, ModelFileError> {
        let d = json_usize(ld, desc, "dim")?;
        let dd = json_usize(ld, desc, "input_dim")?;
        let kind = match desc.get("kind").and_then(|k| k.as_str()) {
            Some("pca") => LinearKind::Pca {
                whiten: desc
                    .get("whiten")
                    .and_then(|w| w.as_bool())
                    .ok_or_else(|| ld.metadata_error("encoder: `whiten` missing"))?,
                blur_sigma: desc
                    .get("blur_sigma")
                    .and_then(|b| b.as_f64())
                    .unwrap_or(0.0) as f32,
                explained_variance: ld
                    .tensor(&format!("{prefix}.explained_variance"), &[d])?
                    .data
                    .clone(),
                total_variance: desc
                    .get("total_variance")
                    .and_then(|t| t.as_f64())
                    .unwrap_or(0.0) as f32,
            },
            Some("random_projection") => LinearKind::RandomProjection {
                seed: desc
                    .get("seed")
                    .and_then(|s| s.as_u64())
                    .ok_or_else(|| ld.metadata_error("encoder: `seed` missing"))?,
            },
            other => return Err(ld.metadata_error(format!("encoder: unknown kind {other:?}"))),
        };
        let mean = ld.tensor(&format!("{prefix}.mean"), &[dd])?.data.clone();
        let components = Matrix::from_vec(
            d,
            dd,
            ld.tensor(&format!("{prefix}.components"), &[d, dd])?
                .data
                .clone(),
        );
        let scale = ld.tensor(&format!("{prefix}.scale"), &[d])?.data.clone();
        Ok(LinearEncoder::build(kind, mean, components, scale))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A frame of two views is blurred view by view: a blob at the first view's last row does
    /// not bleed into the second view's first row (they are not neighbours on any camera), so
    /// the fitted directions of a blob that lives only in view 0 are zero over view 1.
    #[test]
    fn blur_of_a_two_view_frame_stays_in_each_view() {
        let (h, w) = (8usize, 8usize);
        let view = h * w;
        let n = 40;
        let mut rng = Rng::new(5);
        let mut pixels = vec![0f32; n * 2 * view];
        for f in 0..n {
            // a bright pixel on view 0's last row, at a random column
            let x = rng.below(w);
            pixels[f * 2 * view + (h - 1) * w + x] = 1.0;
        }
        let cfg = PcaConfig {
            dim: 4,
            whiten: false,
            max_samples: n,
            ..PcaConfig::default()
        };
        let blur = Blur {
            sigma: 1.5,
            shape: (h, w, 1),
        };
        let e = LinearEncoder::fit_pca_blurred(&pixels, n, 2 * view, &cfg, Some(blur)).unwrap();
        for c in 0..4 {
            let row = e.components.row(c);
            assert!(row[..view].iter().any(|v| v.abs() > 1e-3), "component {c}");
            assert!(
                row[view..].iter().all(|v| *v == 0.0),
                "component {c} bleeds into view 1"
            );
        }
        // the same frame read as one tall image does bleed: the check above can fail
        let tall = Blur {
            sigma: 1.5,
            shape: (2 * h, w, 1),
        };
        let e = LinearEncoder::fit_pca_blurred(&pixels, n, 2 * view, &cfg, Some(tall)).unwrap();
        assert!(e.components.row(0)[view..].iter().any(|v| v.abs() > 1e-3));
    }

    /// `n` frames in `D` dims: mean + Σ_r c_r·σ_r·b_r + noise, `b` orthonormal.
    fn planted(n: usize, dd: usize, sigmas: &[f32], noise: f32, seed: u64) -> (Vec<f32>, Matrix) {
        let mut rng = Rng::new(seed);
        let r = sigmas.len();
        let mut g = faer::Mat::<f32>::zeros(dd, r);
        for j in 0..r {
            for i in 0..dd {
                g[(i, j)] = rng.normal() as f32;
            }
        }
        let qb = g.qr().compute_thin_Q();
        let basis = Matrix::from_fn(r, dd, |i, j| qb[(j, i)]);
        let mean: Vec<f32> = (0..dd).map(|j| 0.3 + 0.001 * j as f32).collect();
        let mut x = vec![0f32; n * dd];
        for s in 0..n {
            let c: Vec<f32> = sigmas.iter().map(|sg| sg * rng.normal() as f32).collect();
            for j in 0..dd {
                let mut v = mean[j] + noise * rng.normal() as f32;
                for k in 0..r {
                    v += c[k] * basis.get(k, j);
                }
                x[s * dd + j] = v;
            }
        }
        (x, basis)
    }

    #[test]
    fn pca_recovers_a_planted_subspace() {
        let sigmas = [5.0, 4.0, 3.0, 2.0, 1.0];
        let (x, basis) = planted(400, 300, &sigmas, 0.01, 1);
        let cfg = PcaConfig {
            dim: 5,
            max_samples: 300,
            seed: 3,
            ..Default::default()
        };
        let enc = LinearEncoder::fit_pca(&x, 400, 300, &cfg).unwrap();
        // ‖P Bᵀ‖²_F = Σ cos² of the principal angles = 5 when the subspaces agree.
        let mut frob = 0f64;
        for a in 0..5 {
            for b in 0..5 {
                let dot: f64 = (0..300)
                    .map(|j| enc.components.get(a, j) as f64 * basis.get(b, j) as f64)
                    .sum();
                frob += dot * dot;
            }
        }
        assert!((frob - 5.0).abs() < 1e-3, "{frob}");
        // variances in decreasing order near σ²
        if let LinearKind::Pca {
            explained_variance, ..
        } = &enc.kind
        {
            for (v, s) in explained_variance.iter().zip(sigmas) {
                assert!((v.sqrt() / s - 1.0).abs() < 0.2, "{v} vs {s}²");
            }
            assert!(explained_variance.windows(2).all(|w| w[0] >= w[1]));
        }
        assert!(enc.explained_fraction().unwrap() > 0.99);
        // the mean frame encodes to zero
        let z = enc.encode_batch(&enc.mean, 1);
        assert!(z.iter().all(|v| v.abs() < 1e-4), "{z:?}");
    }

    #[test]
    fn whitened_features_have_unit_variance() {
        let (x, _) = planted(300, 64, &[4.0, 2.0, 1.0], 0.01, 2);
        let cfg = PcaConfig {
            dim: 3,
            whiten: true,
            ..Default::default()
        };
        let enc = LinearEncoder::fit_pca(&x, 300, 64, &cfg).unwrap();
        let z = enc.encode_batch(&x, 300);
        for c in 0..3 {
            let var: f64 = (0..300).map(|i| (z[i * 3 + c] as f64).powi(2)).sum::<f64>() / 299.0;
            assert!((var - 1.0).abs() < 1e-2, "{c}: {var}");
        }
    }

    #[test]
    fn fitting_and_encoding_are_deterministic() {
        let (x, _) = planted(500, 120, &[3.0, 2.0, 1.0, 0.5], 0.05, 4);
        let cfg = PcaConfig {
            dim: 4,
            max_samples: 200,
            seed: 9,
            ..Default::default()
        };
        let a = LinearEncoder::fit_pca(&x, 500, 120, &cfg).unwrap();
        let b = LinearEncoder::fit_pca(&x, 500, 120, &cfg).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.encode_batch(&x, 500), b.encode_batch(&x, 500));
        let r1 = LinearEncoder::random_projection(120, 8, 5, None);
        let r2 = LinearEncoder::random_projection(120, 8, 5, None);
        assert_eq!(r1, r2);
        assert_ne!(r1, LinearEncoder::random_projection(120, 8, 6, None));
        assert_eq!(r1.encode_batch(&x[..120], 1).len(), 8);
    }

    #[test]
    fn u8_images_and_bad_inputs() {
        let enc = LinearEncoder::random_projection(12, 3, 1, Some(vec![0.5; 12]));
        let img: Vec<u8> = (0..24).map(|i| (i * 10) as u8).collect();
        let f: Vec<f32> = img.iter().map(|&p| p as f32 / 255.0).collect();
        let a = enc.encode_batch_u8(&img, 2);
        let b = enc.encode_batch(&f, 2);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
        assert!(matches!(
            LinearEncoder::fit_pca(
                &f,
                2,
                12,
                &PcaConfig {
                    dim: 3,
                    ..Default::default()
                }
            ),
            Err(FitError::TooFewFrames { .. })
        ));
        assert!(matches!(
            LinearEncoder::fit_pca(&f, 3, 12, &PcaConfig::default()),
            Err(FitError::BadInput(_))
        ));
    }

    #[test]
    fn encoders_round_trip_through_a_model_file() {
        let (x, _) = planted(100, 50, &[2.0, 1.0], 0.01, 5);
        let pca = LinearEncoder::fit_pca(
            &x,
            100,
            50,
            &PcaConfig {
                dim: 2,
                whiten: true,
                ..Default::default()
            },
        )
        .unwrap();
        let rp = LinearEncoder::random_projection(
            50,
            4,
            7,
            Some(LinearEncoder::frame_mean(&x, 100, 50)),
        );
        let mut set = ParamSet::new();
        pca.write_tensors(&mut set, "pca");
        rp.write_tensors(&mut set, "rp");
        set.set_json(
            "evwm",
            &serde_json::json!({"pca": pca.describe(), "rp": rp.describe()}),
        );
        let back = ParamSet::from_bytes(&set.to_bytes(), std::path::Path::new("m")).unwrap();
        let doc = back.json("evwm").unwrap();
        let mut ld = back.loader();
        let pca2 = LinearEncoder::read(&mut ld, "pca", &doc["pca"]).unwrap();
        let rp2 = LinearEncoder::read(&mut ld, "rp", &doc["rp"]).unwrap();
        ld.finish().unwrap();
        assert_eq!(pca2, pca);
        assert_eq!(rp2, rp);
        assert_eq!(pca2.encode_batch(&x, 100), pca.encode_batch(&x, 100));
    }
}
