//! Layer normalisation over the feature axis: `y = (x − μ)/√(σ² + ε) · γ + β`.

use super::{Matrix, Params};

#[derive(Clone, Debug, PartialEq)]
pub struct LayerNorm {
    /// γ, `[d]`.
    pub weight: Vec<f32>,
    /// β, `[d]`.
    pub bias: Vec<f32>,
    pub eps: f32,
}

/// What backward needs: the normalised input and each row's 1/σ.
#[derive(Clone, Debug, Default)]
pub struct LayerNormCache {
    pub xhat: Matrix,
    pub rstd: Vec<f32>,
}

impl LayerNorm {
    /// γ = 1, β = 0, ε = 1e-5 (PyTorch's defaults).
    pub fn new(dim: usize) -> LayerNorm {
        LayerNorm {
            weight: vec![1.0; dim],
            bias: vec![0.0; dim],
            eps: 1e-5,
        }
    }

    pub fn zeros_like(&self) -> LayerNorm {
        LayerNorm {
            weight: vec![0.0; self.dim()],
            bias: vec![0.0; self.dim()],
            eps: self.eps,
        }
    }

    pub fn dim(&self) -> usize {
        self.weight.len()
    }

    pub fn forward_into(&self, x: &Matrix, out: &mut Matrix, cache: &mut LayerNormCache) {
        let d = self.dim();
        assert_eq!(x.cols(), d);
        out.resize(x.rows(), d);
        cache.xhat.resize(x.rows(), d);
        cache.rstd.resize(x.rows(), 0.0);
        for i in 0..x.rows() {
            let row = x.row(i);
            let mean = row.iter().map(|&v| v as f64).sum::<f64>() / d as f64;
            let var = row.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / d as f64;
            let rstd = (1.0 / (var + self.eps as f64).sqrt()) as f32;
            cache.rstd[i] = rstd;
            let mean = mean as f32;
            let xh = cache.xhat.row_mut(i);
            for j in 0..d {
                xh[j] = (row[j] - mean) * rstd;
            }
            let o = out.row_mut(i);
            for j in 0..d {
                o[j] = xh[j] * self.weight[j] + self.bias[j];
            }
        }
    }

    pub fn forward(&self, x: &Matrix) -> (Matrix, LayerNormCache) {
        let mut out = Matrix::default();
        let mut cache = LayerNormCache::default();
        self.forward_into(x, &mut out, &mut cache);
        (out, cache)
    }

    /// Adds dγ, dβ into `grads`; returns dx.
    pub fn backward(&self, cache: &LayerNormCache, dy: &Matrix, grads: &mut LayerNorm) -> Matrix {
        let d = self.dim();
        let mut dx = Matrix::zeros(dy.rows(), d);
        let mut dxhat = vec![0f32; d];
        for i in 0..dy.rows() {
            let g = dy.row(i);
            let xh = cache.xhat.row(i);
            let (mut m1, mut m2) = (0f64, 0f64);
            for j in 0..d {
                grads.weight[j] += g[j] * xh[j];
                grads.bias[j] += g[j];
                dxhat[j] = g[j] * self.weight[j];
                m1 += dxhat[j] as f64;
                m2 += (dxhat[j] * xh[j]) as f64;
            }
            let (m1, m2) = ((m1 / d as f64) as f32, (m2 / d as f64) as f32);
            let rstd = cache.rstd[i];
            let o = dx.row_mut(i);
            for j in 0..d {
                o[j] = rstd * (dxhat[j] - m1 - xh[j] * m2);
            }
        }
        dx
    }
}

impl Params for LayerNorm {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        vec![
            ("weight".into(), vec![self.dim()], &self.weight),
            ("bias".into(), vec![self.dim()], &self.bias),
        ]
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        vec![&mut self.weight, &mut self.bias]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, dot, random};
    use crate::rng::Rng;
    use std::cell::RefCell;

    #[test]
    fn layer_norm_gradients_match_finite_differences() {
        let mut ln = LayerNorm::new(6);
        let mut rng = Rng::new(9);
        rng.fill_normal(&mut ln.weight, 1.0);
        rng.fill_normal(&mut ln.bias, 1.0);
        let x = random(4, 6, 1);
        let r = random(4, 6, 2);
        let (_, cache) = ln.forward(&x);
        let mut g = ln.zeros_like();
        let dx = ln.backward(&cache, &r, &mut g);
        let lx = RefCell::new(x.clone());
        check(
            "dx",
            dx.data(),
            24,
            |i, d| lx.borrow_mut().data_mut()[i] += d,
            || dot(&ln.forward(&lx.borrow()).0, &r),
        );
        let l = RefCell::new(ln.clone());
        check(
            "dgamma",
            &g.weight,
            6,
            |i, d| l.borrow_mut().weight[i] += d,
            || dot(&l.borrow().forward(&x).0, &r),
        );
        check(
            "dbeta",
            &g.bias,
            6,
            |i, d| l.borrow_mut().bias[i] += d,
            || dot(&l.borrow().forward(&x).0, &r),
        );
    }

    #[test]
    fn output_is_normalised() {
        let ln = LayerNorm::new(8);
        let x = random(3, 8, 4);
        let (y, _) = ln.forward(&x);
        for i in 0..3 {
            let m: f32 = y.row(i).iter().sum::<f32>() / 8.0;
            let v: f32 = y.row(i).iter().map(|a| (a - m) * (a - m)).sum::<f32>() / 8.0;
            assert!(m.abs() < 1e-5 && (v - 1.0).abs() < 1e-3);
        }
    }
}
