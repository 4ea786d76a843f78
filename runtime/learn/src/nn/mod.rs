//! Hand-written layers on faer: forward on a batch (rows = samples), backward returning the
//! input gradient and accumulating parameter gradients, each checked against finite
//! differences in its tests.
//!
//! Conventions:
//! - A [`Matrix`] is row-major `f32`, `rows` samples × `cols` features.
//! - A layer's gradient has the layer's own type: `backward(&self, .., grads: &mut Self)`
//!   *adds* into `grads` (so a layer used several times, as the dynamics is in a rollout,
//!   accumulates), and returns the gradient with respect to the layer's input.
//! - [`Params`] lists a module's tensors by name in a fixed order; the optimiser and the model
//!   files both use that order and those names.
//! - Matrix products go through faer's `matmul`; a product of at least [`PAR_MIN_FLOPS`]
//!   floating-point operations runs on [`threads()`] rayon threads, smaller ones sequentially.
//!   faer splits a product over output blocks, never over the reduction, so results are
//!   bit-identical for a given thread count.

mod act;
mod linear;
mod loss;
mod mlp;
mod norm;
mod optim;

pub use act::Activation;
pub use act::{fast_exp, fast_sigmoid, fast_tanh};
pub use linear::Linear;
pub(crate) use loss::{bce_elem, smooth_l1_elem};
pub use loss::{bce_with_logits, mse, ranking_loss, sigmoid, smooth_l1, LossGrad, RankLoss};
pub use mlp::{Mlp, MlpCache, MlpConfig};
pub use norm::{LayerNorm, LayerNormCache};
pub use optim::{AdamW, AdamWConfig};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::cell::Cell;

/// Products with fewer floating-point operations than this run on one thread (measured on
/// the 2-core development machine: below about 2 MFLOP, waking a second thread costs more
/// than it saves).
pub const PAR_MIN_FLOPS: usize = 2 << 20;

thread_local! {
    static THREADS: Cell<usize> = const { Cell::new(0) };
}

/// Sets the number of threads that large products started *from the calling thread* use
/// (0: rayon's global pool size, the default). Thread-local, so that two trainings on two
/// threads cannot change each other's results.
pub fn set_threads(n: usize) {
    THREADS.with(|t| t.set(n));
}

/// The number of threads large products started from this thread use.
pub fn threads() -> usize {
    match THREADS.with(|t| t.get()) {
        0 => faer::Par::rayon(0).degree(),
        n => n,
    }
}

fn par_for(m: usize, n: usize, k: usize) -> Par {
    let t = threads();
    if t > 1 && 2 * m * n * k >= PAR_MIN_FLOPS {
        Par::rayon(t)
    } else {
        Par::Seq
    }
}

/// Elementwise passes (the activations, AdamW) over fewer values than this run on the calling
/// thread: below it, waking a second thread costs more than the work it would take over.
const PAR_MIN_ELEMS: usize = 1 << 15;

/// How many pieces an elementwise pass over `n` values is split into: one per thread of
/// [`threads()`], at most one per [`PAR_MIN_ELEMS`] / 2 values. Each value's result is computed
/// by the same scalar code whatever the split, so the split changes no bit.
pub(crate) fn elementwise_pieces(n: usize) -> usize {
    if n < PAR_MIN_ELEMS {
        return 1;
    }
    threads().clamp(1, n / (PAR_MIN_ELEMS / 2))
}

/// A row-major `f32` matrix: `rows` samples × `cols` features.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f32>,
}

impl Matrix {
    pub fn zeros(rows: usize, cols: usize) -> Matrix {
        Matrix {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// Panics if `data.len() != rows * cols` (a programming error, not a data error).
    pub fn from_vec(rows: usize, cols: usize, data: Vec<f32>) -> Matrix {
        assert_eq!(
            data.len(),
            rows * cols,
            "Matrix::from_vec: {rows}x{cols} needs {} values",
            rows * cols
        );
        Matrix { rows, cols, data }
    }

    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> f32) -> Matrix {
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(f(i, j));
            }
        }
        Matrix { rows, cols, data }
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }
    pub fn data(&self) -> &[f32] {
        &self.data
    }
    pub fn data_mut(&mut self) -> &mut [f32] {
        &mut self.data
    }
    pub fn into_vec(self) -> Vec<f32> {
        self.data
    }
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }
    pub fn row_mut(&mut self, i: usize) -> &mut [f32] {
        &mut self.data[i * self.cols..(i + 1) * self.cols]
    }
    pub fn get(&self, i: usize, j: usize) -> f32 {
        self.data[i * self.cols + j]
    }

    /// Reshapes in place keeping the row-major data (panics if the size differs).
    pub fn reshape(&mut self, rows: usize, cols: usize) {
        assert_eq!(rows * cols, self.data.len());
        self.rows = rows;
        self.cols = cols;
    }

    /// Resizes to `rows × cols` (contents unspecified afterwards; reuses the allocation).
    pub fn resize(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, 0.0);
    }

    pub fn fill(&mut self, v: f32) {
        self.data.fill(v);
    }

    /// `self += other` elementwise.
    pub fn add_assign(&mut self, other: &Matrix) {
        assert_eq!(self.shape(), other.shape());
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += b;
        }
    }

    /// Columns `start..start+width` as a new matrix.
    pub fn cols_range(&self, start: usize, width: usize) -> Matrix {
        let mut out = Matrix::zeros(self.rows, width);
        for i in 0..self.rows {
            out.row_mut(i)
                .copy_from_slice(&self.row(i)[start..start + width]);
        }
        out
    }

    /// Concatenates matrices with the same row count side by side.
    pub fn hcat(parts: &[&Matrix]) -> Matrix {
        let rows = parts.first().map_or(0, |m| m.rows);
        let cols = parts.iter().map(|m| m.cols).sum();
        let mut out = Matrix::zeros(rows, cols);
        for i in 0..rows {
            let mut off = 0;
            for p in parts {
                assert_eq!(p.rows, rows, "hcat: row counts differ");
                out.row_mut(i)[off..off + p.cols].copy_from_slice(p.row(i));
                off += p.cols;
            }
        }
        out
    }

    pub fn as_faer(&self) -> MatRef<'_, f32> {
        MatRef::from_row_major_slice(&self.data, self.rows, self.cols)
    }
    pub fn as_faer_mut(&mut self) -> MatMut<'_, f32> {
        MatMut::from_row_major_slice_mut(&mut self.data, self.rows, self.cols)
    }
}

/// `dst (+)= a · b` through faer, threaded when the product is large enough.
pub fn gemm(dst: MatMut<'_, f32>, accumulate: bool, a: MatRef<'_, f32>, b: MatRef<'_, f32>) {
    let par = par_for(a.nrows(), b.ncols(), a.ncols());
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, accum, a, b, 1.0f32, par);
}

/// `out = x · wᵀ` for `x: n×i`, `w: o×i` (the forward product of a linear layer).
pub fn matmul_xwt(out: &mut Matrix, x: &Matrix, w: &Matrix) {
    out.resize(x.rows, w.rows);
    gemm(
        out.as_faer_mut(),
        false,
        x.as_faer(),
        w.as_faer().transpose(),
    );
}

/// A module's parameter tensors, by name, in a fixed order.
///
/// Names are dot-separated paths (`trunk.layers.0.weight`); shapes follow PyTorch's
/// (`Linear.weight` is `[out, in]`).
pub trait Params {
    /// Every tensor with its name and shape, in a fixed order.
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])>;
    /// The same tensors, mutably, in the same order.
    fn tensors_mut(&mut self) -> Vec<&mut [f32]>;

    /// Number of scalar parameters.
    fn num_params(&self) -> usize {
        self.named_tensors().iter().map(|t| t.2.len()).sum()
    }

    /// Sets every parameter to zero (to reuse a gradient buffer).
    fn zero(&mut self) {
        for t in self.tensors_mut() {
            t.fill(0.0);
        }
    }
}

/// Prefixes a child module's tensor names with `prefix.`.
pub fn prefixed<'a>(
    prefix: &str,
    tensors: Vec<(String, Vec<usize>, &'a [f32])>,
) -> Vec<(String, Vec<usize>, &'a [f32])> {
    tensors
        .into_iter()
        .map(|(n, s, d)| (format!("{prefix}.{n}"), s, d))
        .collect()
}

impl<P: Params> Params for Vec<P> {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out = Vec::new();
        for (i, p) in self.iter().enumerate() {
            out.extend(prefixed(&i.to_string(), p.named_tensors()));
        }
        out
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        self.iter_mut().flat_map(|p| p.tensors_mut()).collect()
    }
}

#[cfg(test)]
pub(crate) mod gradcheck {
    //! Central finite differences of `L(θ) = Σ y(θ) ⊙ R` for a fixed random `R`, summed in
    //! f64. Inputs are O(1), ε = 1e-2 in f32: truncation error O(ε²) and rounding error
    //! O(1e-7/ε) both stay far below the 2% relative tolerance, and every input is fixed by a
    //! seed, so the checks are deterministic, not flaky.
    use super::*;
    use crate::rng::Rng;

    pub const EPS: f32 = 1e-2;

    pub fn random(rows: usize, cols: usize, seed: u64) -> Matrix {
        let mut r = Rng::new(seed);
        let mut m = Matrix::zeros(rows, cols);
        r.fill_normal(m.data_mut(), 1.0);
        m
    }

    pub fn dot(a: &Matrix, b: &Matrix) -> f64 {
        a.data()
            .iter()
            .zip(b.data())
            .map(|(x, y)| *x as f64 * *y as f64)
            .sum()
    }

    /// Compares `analytic` with finite differences of `f` over the values `get_mut` exposes.
    pub fn check(
        name: &str,
        analytic: &[f32],
        n: usize,
        mut perturb: impl FnMut(usize, f32),
        mut f: impl FnMut() -> f64,
    ) {
        assert_eq!(analytic.len(), n);
        let scale = analytic.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-3);
        for i in 0..n {
            perturb(i, EPS);
            let lp = f();
            perturb(i, -2.0 * EPS);
            let lm = f();
            perturb(i, EPS);
            let numeric = ((lp - lm) / (2.0 * EPS as f64)) as f32;
            let err = (numeric - analytic[i]).abs();
            assert!(
                err <= 2e-2 * scale.max(numeric.abs()),
                "{name}[{i}]: analytic {} numeric {numeric} (scale {scale})",
                analytic[i]
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The elementwise passes (activations forward and backward, AdamW) split large slices
    /// over threads; each value must come out bit for bit as the one-thread scalar code gives
    /// it, on sizes above the split threshold and odd ones that leave a ragged last piece.
    #[test]
    fn threaded_elementwise_passes_equal_the_scalar_code() {
        for (rows, cols) in [(256, 256), (301, 129), (3, 5)] {
            let x = gradcheck::random(rows, cols, 7);
            let dy = gradcheck::random(rows, cols, 8);
            for act in [
                Activation::Relu,
                Activation::Gelu,
                Activation::Silu,
                Activation::Tanh,
                Activation::Sigmoid,
            ] {
                let run = |t: usize| {
                    set_threads(t);
                    let y = act.forward(&x);
                    let mut inplace = x.clone();
                    act.apply_in_place(inplace.data_mut());
                    let dx = act.backward(&x, &y, &dy);
                    // the training pair: forward keeping `aux`, backward reading it
                    let (mut yt, mut aux) = (Matrix::default(), Matrix::default());
                    act.forward_train_into(&x, &mut yt, &mut aux);
                    let mut dt = dy.clone();
                    act.backward_in_place_aux(&x, &yt, &aux, &mut dt);
                    set_threads(0);
                    assert_eq!(yt, y, "{}: forward_train_into's output", act.name());
                    (y, inplace, dx, dt)
                };
                let (y1, i1, d1, t1) = run(1);
                let (y2, i2, d2, t2) = run(2);
                let scalar_y: Vec<u32> = x.data().iter().map(|&v| act.apply(v).to_bits()).collect();
                let scalar_d: Vec<u32> = (0..x.data().len())
                    .map(|i| (dy.data()[i] * act.derivative(x.data()[i], y1.data()[i])).to_bits())
                    .collect();
                let bits = |m: &Matrix| m.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                for (what, got) in [("forward", &y1), ("forward, 2 threads", &y2)]
                    .into_iter()
                    .chain([("in place", &i1), ("in place, 2 threads", &i2)])
                {
                    assert_eq!(bits(got), scalar_y, "{} {what} {rows}x{cols}", act.name());
                }
                for (what, got) in [
                    ("backward", &d1),
                    ("backward, 2 threads", &d2),
                    ("backward from aux", &t1),
                    ("backward from aux, 2 threads", &t2),
                ] {
                    assert_eq!(bits(got), scalar_d, "{} {what} {rows}x{cols}", act.name());
                }
            }
        }
        // AdamW: three steps of a 256×256 linear (split) and its bias (not), one and two threads.
        let steps = |t: usize| {
            set_threads(t);
            let mut p = Linear::new(256, 256, &mut crate::rng::Rng::new(3));
            let mut opt = AdamW::new(AdamWConfig::default());
            for s in 0..3 {
                let g = Linear {
                    weight: gradcheck::random(256, 256, 20 + s),
                    bias: gradcheck::random(1, 256, 30 + s).into_vec(),
                };
                opt.step(&mut p, &g);
            }
            set_threads(0);
            p
        };
        assert_eq!(
            steps(1),
            steps(2),
            "AdamW's update differs between one and two threads"
        );
    }

    #[test]
    fn threaded_products_are_deterministic_and_match_sequential() {
        let a = gradcheck::random(300, 256, 1);
        let w = gradcheck::random(512, 256, 2);
        let mut seq = Matrix::default();
        set_threads(1);
        matmul_xwt(&mut seq, &a, &w);
        set_threads(2);
        let mut p1 = Matrix::default();
        let mut p2 = Matrix::default();
        matmul_xwt(&mut p1, &a, &w);
        matmul_xwt(&mut p2, &a, &w);
        set_threads(0);
        assert_eq!(p1, p2, "same thread count, same bits");
        for (x, y) in seq.data().iter().zip(p1.data()) {
            assert!((x - y).abs() <= 1e-4 * x.abs().max(1.0));
        }
        // and against a plain loop
        let naive: f64 = (0..256)
            .map(|k| a.get(3, k) as f64 * w.get(5, k) as f64)
            .sum();
        assert!((seq.get(3, 5) as f64 - naive).abs() < 1e-3);
    }

    #[test]
    fn hcat_and_cols_range_invert() {
        let a = gradcheck::random(4, 3, 1);
        let b = gradcheck::random(4, 2, 2);
        let c = Matrix::hcat(&[&a, &b]);
        assert_eq!(c.cols_range(0, 3), a);
        assert_eq!(c.cols_range(3, 2), b);
    }
}
