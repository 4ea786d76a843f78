//! `y = x · Wᵀ + b` with `W: [out, in]` (PyTorch's layout).

use super::{gemm, matmul_xwt, Matrix, Params};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: Matrix,
    /// `[out]`.
    pub bias: Vec<f32>,
}

impl Linear {
    /// PyTorch's default initialisation: weight and bias uniform in ±1/√in.
    pub fn new(input: usize, output: usize, rng: &mut Rng) -> Linear {
        let bound = 1.0 / (input.max(1) as f32).sqrt();
        let mut weight = Matrix::zeros(output, input);
        rng.fill_uniform(weight.data_mut(), -bound, bound);
        let mut bias = vec![0.0; output];
        rng.fill_uniform(&mut bias, -bound, bound);
        Linear { weight, bias }
    }

    pub fn zeros(input: usize, output: usize) -> Linear {
        Linear {
            weight: Matrix::zeros(output, input),
            bias: vec![0.0; output],
        }
    }

    /// A zeroed layer of the same shape (a gradient buffer).
    pub fn zeros_like(&self) -> Linear {
        Linear::zeros(self.input_dim(), self.output_dim())
    }

    pub fn input_dim(&self) -> usize {
        self.weight.cols()
    }
    pub fn output_dim(&self) -> usize {
        self.weight.rows()
    }

    pub fn forward_into(&self, x: &Matrix, out: &mut Matrix) {
        assert_eq!(
            x.cols(),
            self.input_dim(),
            "Linear: input has {} features, layer wants {}",
            x.cols(),
            self.input_dim()
        );
        matmul_xwt(out, x, &self.weight);
        let o = self.output_dim();
        for i in 0..out.rows() {
            for (v, b) in out.row_mut(i)[..o].iter_mut().zip(&self.bias) {
                *v += b;
            }
        }
    }

    pub fn forward(&self, x: &Matrix) -> Matrix {
        let mut out = Matrix::default();
        self.forward_into(x, &mut out);
        out
    }

    /// Adds `dyᵀ·x` and `Σ dy` into `grads`; returns `dx = dy·W`.
    pub fn backward(&self, x: &Matrix, dy: &Matrix, grads: &mut Linear) -> Matrix {
        let mut dx = Matrix::default();
        self.backward_into(x, dy, grads, Some(&mut dx));
        dx
    }

    /// As [`Linear::backward`], writing `dx` only when asked (the first layer's input
    /// gradient is often not needed).
    pub fn backward_into(
        &self,
        x: &Matrix,
        dy: &Matrix,
        grads: &mut Linear,
        dx: Option<&mut Matrix>,
    ) {
        assert_eq!(dy.cols(), self.output_dim());
        assert_eq!(dy.rows(), x.rows());
        gemm(
            grads.weight.as_faer_mut(),
            true,
            dy.as_faer().transpose(),
            x.as_faer(),
        );
        for i in 0..dy.rows() {
            for (g, d) in grads.bias.iter_mut().zip(dy.row(i)) {
                *g += d;
            }
        }
        if let Some(dx) = dx {
            dx.resize(dy.rows(), self.input_dim());
            gemm(dx.as_faer_mut(), false, dy.as_faer(), self.weight.as_faer());
        }
    }
}

impl Params for Linear {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        vec![
            (
                "weight".into(),
                vec![self.output_dim(), self.input_dim()],
                self.weight.data(),
            ),
            ("bias".into(), vec![self.output_dim()], &self.bias),
        ]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![self.weight.data_mut(), &mut self.bias]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, dot, random};
    use std::cell::RefCell;

    #[test]
    fn linear_gradients_match_finite_differences() {
        let mut rng = Rng::new(5);
        let layer = Linear::new(6, 4, &mut rng);
        let x = random(3, 6, 1);
        let r = random(3, 4, 2);
        let mut g = layer.zeros_like();
        let dx = layer.backward(&x, &r, &mut g);

        let lx = RefCell::new(x.clone());
        check(
            "dx",
            dx.data(),
            18,
            |i, d| lx.borrow_mut().data_mut()[i] += d,
            || dot(&layer.forward(&lx.borrow()), &r),
        );
        let l = RefCell::new(layer.clone());
        check(
            "dW",
            g.weight.data(),
            24,
            |i, d| l.borrow_mut().weight.data_mut()[i] += d,
            || dot(&l.borrow().forward(&x), &r),
        );
        check(
            "db",
            &g.bias,
            4,
            |i, d| l.borrow_mut().bias[i] += d,
            || dot(&l.borrow().forward(&x), &r),
        );
    }

    #[test]
    fn gradients_accumulate() {
        let mut rng = Rng::new(5);
        let layer = Linear::new(3, 2, &mut rng);
        let x = random(4, 3, 1);
        let dy = random(4, 2, 2);
        let mut g1 = layer.zeros_like();
        layer.backward(&x, &dy, &mut g1);
        let mut g2 = layer.zeros_like();
        layer.backward(&x, &dy, &mut g2);
        layer.backward(&x, &dy, &mut g2);
        for (a, b) in g1.weight.data().iter().zip(g2.weight.data()) {
            assert!((2.0 * a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn same_seed_same_bits() {
        let a = Linear::new(10, 7, &mut Rng::new(3));
        let b = Linear::new(10, 7, &mut Rng::new(3));
        assert_eq!(a, b);
        assert_ne!(a, Linear::new(10, 7, &mut Rng::new(4)));
    }
}
