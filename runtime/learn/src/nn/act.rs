//! Elementwise activations. Backward reads the pre-activation `x` and the output `y`.

use super::{elementwise_pieces as pieces, Matrix};

/// An elementwise activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    Identity,
    Relu,
    /// GELU, tanh approximation (PyTorch's `GELU(approximate="tanh")`).
    Gelu,
    /// SiLU / swish: `x · σ(x)`.
    Silu,
    Tanh,
    Sigmoid,
}

const SQRT_2_OVER_PI: f32 = 0.797_884_6;

/// `eˣ` to about 2 ulp by Cephes' `expf` (range reduction by ln 2, degree-6 polynomial),
/// written with plain arithmetic only (rounding by the 1.5·2²³ trick rather than `floor`),
/// so that loops over it vectorise; `f32::exp` is a libm call per element and made GELU
/// cost as much as the matrix products around it. Inputs are clamped to ±87.
#[inline(always)]
pub fn fast_exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const C1: f32 = 0.693_359_4;
    const C2: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2²³
    let x = x.clamp(-87.0, 87.0);
    let n = (x * LOG2E + ROUND) - ROUND;
    let r = x - n * C1 - n * C2;
    let mut p = 1.987_569_2e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let y = p * r * r + r + 1.0;
    y * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

/// `tanh` through [`fast_exp`]: `1 − 2/(e^{2u} + 1)` (absolute error below 1e-7).
#[inline(always)]
pub fn fast_tanh(u: f32) -> f32 {
    1.0 - 2.0 / (fast_exp(2.0 * u) + 1.0)
}

/// `σ(x) = 1/(1 + e^{−x})` through [`fast_exp`].
#[inline(always)]
pub fn fast_sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + fast_exp(-x))
}
const GELU_C: f32 = 0.044_715;

/// GELU's `tanh(√(2/π)·(x + 0.044715·x³))`.
#[inline(always)]
fn gelu_tanh(x: f32) -> f32 {
    fast_tanh(SQRT_2_OVER_PI * (x + GELU_C * x * x * x))
}

/// GELU's derivative at `x` given `t = gelu_tanh(x)`.
#[inline(always)]
fn gelu_derivative_from_tanh(x: f32, t: f32) -> f32 {
    let du = SQRT_2_OVER_PI * (1.0 + 3.0 * GELU_C * x * x);
    0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * du
}

impl Activation {
    /// The name used in model metadata.
    pub fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Gelu => "gelu_tanh",
            Activation::Silu => "silu",
            Activation::Tanh => "tanh",
            Activation::Sigmoid => "sigmoid",
        }
    }

    pub fn from_name(name: &str) -> Option<Activation> {
        Some(match name {
            "identity" => Activation::Identity,
            "relu" => Activation::Relu,
            "gelu_tanh" => Activation::Gelu,
            "silu" => Activation::Silu,
            "tanh" => Activation::Tanh,
            "sigmoid" => Activation::Sigmoid,
            _ => return None,
        })
    }

    #[inline]
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Activation::Identity => x,
            Activation::Relu => x.max(0.0),
            Activation::Gelu => 0.5 * x * (1.0 + gelu_tanh(x)),
            Activation::Silu => x * fast_sigmoid(x),
            Activation::Tanh => fast_tanh(x),
            Activation::Sigmoid => fast_sigmoid(x),
        }
    }

    /// dy/dx at pre-activation `x` with output `y`.
    #[inline]
    pub fn derivative(self, x: f32, y: f32) -> f32 {
        match self {
            Activation::Identity => 1.0,
            Activation::Relu => {
                if x > 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            Activation::Gelu => gelu_derivative_from_tanh(x, gelu_tanh(x)),
            Activation::Silu => {
                let s = fast_sigmoid(x);
                s * (1.0 + x * (1.0 - s))
            }
            Activation::Tanh => 1.0 - y * y,
            Activation::Sigmoid => y * (1.0 - y),
        }
    }

    /// `out = act(x)`.
    pub fn forward_into(self, x: &Matrix, out: &mut Matrix) {
        out.resize(x.rows(), x.cols());
        let (o, x) = (out.data_mut(), x.data());
        match self {
            Activation::Identity => o.copy_from_slice(x),
            Activation::Relu => map_from(o, x, |v| Activation::Relu.apply(v)),
            Activation::Gelu => map_from(o, x, |v| Activation::Gelu.apply(v)),
            Activation::Silu => map_from(o, x, |v| Activation::Silu.apply(v)),
            Activation::Tanh => map_from(o, x, |v| Activation::Tanh.apply(v)),
            Activation::Sigmoid => map_from(o, x, |v| Activation::Sigmoid.apply(v)),
        }
    }

    /// [`Activation::forward_into`] for training: also keeps in `aux` what the backward pass
    /// would otherwise compute again (GELU's `tanh(u)`; empty for the others), for
    /// [`Activation::backward_in_place_aux`]. The outputs are the same bits.
    pub fn forward_train_into(self, x: &Matrix, out: &mut Matrix, aux: &mut Matrix) {
        if self != Activation::Gelu {
            aux.resize(0, 0);
            return self.forward_into(x, out);
        }
        out.resize(x.rows(), x.cols());
        aux.resize(x.rows(), x.cols());
        let run = |o: &mut [f32], t: &mut [f32], x: &[f32]| {
            for ((o, t), &v) in o.iter_mut().zip(t.iter_mut()).zip(x) {
                let th = gelu_tanh(v);
                *t = th;
                *o = 0.5 * v * (1.0 + th);
            }
        };
        let (o, t, x) = (out.data_mut(), aux.data_mut(), x.data());
        let p = pieces(o.len());
        if p == 1 {
            return run(o, t, x);
        }
        use rayon::prelude::*;
        let c = o.len().div_ceil(p);
        o.par_chunks_mut(c)
            .zip(t.par_chunks_mut(c))
            .zip(x.par_chunks(c))
            .for_each(|((o, t), x)| run(o, t, x));
    }

    /// [`Activation::backward_in_place`] reading what [`Activation::forward_train_into`] kept
    /// in `aux`: the same bits, without GELU's second `tanh`.
    pub fn backward_in_place_aux(self, x: &Matrix, y: &Matrix, aux: &Matrix, dy: &mut Matrix) {
        if self != Activation::Gelu || aux.data().len() != x.data().len() {
            return self.backward_in_place(x, y, dy);
        }
        scale_by(
            dy.data_mut(),
            x.data(),
            aux.data(),
            gelu_derivative_from_tanh,
        );
    }

    /// `xs = act(xs)`, in place.
    pub fn apply_in_place(self, xs: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Relu => map_in_place(xs, |v| Activation::Relu.apply(v)),
            Activation::Gelu => map_in_place(xs, |v| Activation::Gelu.apply(v)),
            Activation::Silu => map_in_place(xs, |v| Activation::Silu.apply(v)),
            Activation::Tanh => map_in_place(xs, |v| Activation::Tanh.apply(v)),
            Activation::Sigmoid => map_in_place(xs, |v| Activation::Sigmoid.apply(v)),
        }
    }

    pub fn forward(self, x: &Matrix) -> Matrix {
        let mut out = Matrix::default();
        self.forward_into(x, &mut out);
        out
    }

    /// `dx = dy ⊙ act'(x)`, in place on `dy`.
    pub fn backward_in_place(self, x: &Matrix, y: &Matrix, dy: &mut Matrix) {
        let (x, y, d) = (x.data(), y.data(), dy.data_mut());
        match self {
            Activation::Identity => {}
            Activation::Relu => scale_by(d, x, y, |a, b| Activation::Relu.derivative(a, b)),
            Activation::Gelu => scale_by(d, x, y, |a, b| Activation::Gelu.derivative(a, b)),
            Activation::Silu => scale_by(d, x, y, |a, b| Activation::Silu.derivative(a, b)),
            Activation::Tanh => scale_by(d, x, y, |a, b| Activation::Tanh.derivative(a, b)),
            Activation::Sigmoid => scale_by(d, x, y, |a, b| Activation::Sigmoid.derivative(a, b)),
        }
    }

    pub fn backward(self, x: &Matrix, y: &Matrix, dy: &Matrix) -> Matrix {
        let mut dx = dy.clone();
        self.backward_in_place(x, y, &mut dx);
        dx
    }
}

/// `o[i] = f(x[i])`. The closure is one activation's scalar code, known at compile time, so
/// the loop is monomorphic and vectorises (a `match` per element kept it scalar).
#[inline(always)]
fn map_from(o: &mut [f32], x: &[f32], f: impl Fn(f32) -> f32 + Sync) {
    let run = |o: &mut [f32], x: &[f32]| {
        for (o, &v) in o.iter_mut().zip(x) {
            *o = f(v);
        }
    };
    let p = pieces(o.len());
    if p == 1 {
        return run(o, x);
    }
    let c = o.len().div_ceil(p);
    use rayon::prelude::*;
    o.par_chunks_mut(c)
        .zip(x.par_chunks(c))
        .for_each(|(o, x)| run(o, x));
}

/// `xs[i] = f(xs[i])`.
#[inline(always)]
fn map_in_place(xs: &mut [f32], f: impl Fn(f32) -> f32 + Sync) {
    let run = |xs: &mut [f32]| {
        for v in xs.iter_mut() {
            *v = f(*v);
        }
    };
    let p = pieces(xs.len());
    if p == 1 {
        return run(xs);
    }
    use rayon::prelude::*;
    let c = xs.len().div_ceil(p);
    xs.par_chunks_mut(c).for_each(run);
}

/// `d[i] *= f(x[i], y[i])`.
#[inline(always)]
fn scale_by(d: &mut [f32], x: &[f32], y: &[f32], f: impl Fn(f32, f32) -> f32 + Sync) {
    let run = |d: &mut [f32], x: &[f32], y: &[f32]| {
        for ((d, &a), &b) in d.iter_mut().zip(x).zip(y) {
            *d *= f(a, b);
        }
    };
    let p = pieces(d.len());
    if p == 1 {
        return run(d, x, y);
    }
    use rayon::prelude::*;
    let c = d.len().div_ceil(p);
    d.par_chunks_mut(c)
        .zip(x.par_chunks(c))
        .zip(y.par_chunks(c))
        .for_each(|((d, x), y)| run(d, x, y));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, dot, random};

    #[test]
    fn every_activation_matches_finite_differences() {
        for act in [
            Activation::Identity,
            Activation::Relu,
            Activation::Gelu,
            Activation::Silu,
            Activation::Tanh,
            Activation::Sigmoid,
        ] {
            let mut x = random(5, 7, 11);
            // keep ReLU's inputs away from its kink
            for v in x.data_mut() {
                if v.abs() < 0.05 {
                    *v += 0.1;
                }
            }
            let r = random(5, 7, 12);
            let y = act.forward(&x);
            let dx = act.backward(&x, &y, &r);
            let n = x.data().len();
            let cell = std::cell::RefCell::new(x);
            check(
                act.name(),
                dx.data(),
                n,
                |i, d| cell.borrow_mut().data_mut()[i] += d,
                || dot(&act.forward(&cell.borrow()), &r),
            );
            assert_eq!(Activation::from_name(act.name()), Some(act));
        }
    }

    #[test]
    fn fast_exp_is_accurate() {
        let mut x = -87.0f32;
        while x < 87.0 {
            let (a, b) = (fast_exp(x), (x as f64).exp());
            assert!(
                ((a as f64 - b) / b).abs() < 5e-7,
                "exp({x}) = {a}, want {b}"
            );
            assert!((fast_tanh(x / 10.0) as f64 - (x as f64 / 10.0).tanh()).abs() < 2e-7);
            x += 0.0137;
        }
    }

    #[test]
    fn gelu_values() {
        // PyTorch GELU(approximate='tanh')(1.0) = 0.8411920
        assert!((Activation::Gelu.apply(1.0) - 0.841_192).abs() < 1e-5);
        assert!((Activation::Silu.apply(1.0) - 0.731_058_6).abs() < 1e-6);
    }
}
