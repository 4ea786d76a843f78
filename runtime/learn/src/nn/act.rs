//! Elementwise activations. Backward reads the pre-activation `x` and the output `y`.

use super::Matrix;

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
const GELU_C: f32 = 0.044_715;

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
            Activation::Gelu => {
                0.5 * x * (1.0 + (SQRT_2_OVER_PI * (x + GELU_C * x * x * x)).tanh())
            }
            Activation::Silu => x * super::sigmoid(x),
            Activation::Tanh => x.tanh(),
            Activation::Sigmoid => super::sigmoid(x),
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
            Activation::Gelu => {
                let u = SQRT_2_OVER_PI * (x + GELU_C * x * x * x);
                let t = u.tanh();
                let du = SQRT_2_OVER_PI * (1.0 + 3.0 * GELU_C * x * x);
                0.5 * (1.0 + t) + 0.5 * x * (1.0 - t * t) * du
            }
            Activation::Silu => {
                let s = super::sigmoid(x);
                s * (1.0 + x * (1.0 - s))
            }
            Activation::Tanh => 1.0 - y * y,
            Activation::Sigmoid => y * (1.0 - y),
        }
    }

    /// `out = act(x)`.
    pub fn forward_into(self, x: &Matrix, out: &mut Matrix) {
        out.resize(x.rows(), x.cols());
        for (o, &v) in out.data_mut().iter_mut().zip(x.data()) {
            *o = self.apply(v);
        }
    }

    pub fn forward(self, x: &Matrix) -> Matrix {
        let mut out = Matrix::default();
        self.forward_into(x, &mut out);
        out
    }

    /// `dx = dy ⊙ act'(x)`, in place on `dy`.
    pub fn backward_in_place(self, x: &Matrix, y: &Matrix, dy: &mut Matrix) {
        if self == Activation::Identity {
            return;
        }
        for ((d, &xv), &yv) in dy.data_mut().iter_mut().zip(x.data()).zip(y.data()) {
            *d *= self.derivative(xv, yv);
        }
    }

    pub fn backward(self, x: &Matrix, y: &Matrix, dy: &Matrix) -> Matrix {
        let mut dx = dy.clone();
        self.backward_in_place(x, y, &mut dx);
        dx
    }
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
    fn gelu_values() {
        // PyTorch GELU(approximate='tanh')(1.0) = 0.8411920
        assert!((Activation::Gelu.apply(1.0) - 0.841_192).abs() < 1e-5);
        assert!((Activation::Silu.apply(1.0) - 0.731_058_6).abs() < 1e-6);
    }
}
