//! AdamW as in PyTorch (`torch.optim.AdamW`, `amsgrad=False`): decoupled weight decay
//! `θ ← θ − lr·λ·θ`, then the bias-corrected Adam step `θ ← θ − lr·m̂/(√v̂ + ε)`.

use super::Params;

#[derive(Clone, Debug, PartialEq)]
pub struct AdamWConfig {
    pub lr: f32,
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    pub weight_decay: f32,
    /// Decay only matrices (tensors of rank ≥ 2): biases and LayerNorm gains are left
    /// undecayed, as is usual (PyTorch decays whatever it is given; pass `false` for that).
    pub decay_matrices_only: bool,
}

impl Default for AdamWConfig {
    /// PyTorch's defaults except `lr` (DINO-WM's predictor uses 5e-4).
    fn default() -> Self {
        AdamWConfig {
            lr: 5e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
            decay_matrices_only: true,
        }
    }
}

impl AdamWConfig {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "lr": self.lr, "beta1": self.beta1, "beta2": self.beta2, "eps": self.eps,
            "weight_decay": self.weight_decay, "decay_matrices_only": self.decay_matrices_only,
        })
    }
}

#[derive(Clone, Debug)]
pub struct AdamW {
    pub config: AdamWConfig,
    step: u64,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl AdamW {
    pub fn new(config: AdamWConfig) -> AdamW {
        AdamW {
            config,
            step: 0,
            m: Vec::new(),
            v: Vec::new(),
        }
    }

    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One update of `params` from `grads` (a module of the same shape, same tensor order).
    pub fn step(&mut self, params: &mut dyn Params, grads: &dyn Params) {
        let g = grads.named_tensors();
        let ranks: Vec<usize> = g.iter().map(|t| t.1.len()).collect();
        let mut p = params.tensors_mut();
        assert_eq!(
            p.len(),
            g.len(),
            "AdamW: parameters and gradients differ in tensor count"
        );
        if self.m.is_empty() {
            self.m = g.iter().map(|t| vec![0.0; t.2.len()]).collect();
            self.v = self.m.clone();
        }
        assert_eq!(
            self.m.len(),
            g.len(),
            "AdamW: a different module than the first step's"
        );
        self.step += 1;
        let c = &self.config;
        let bc1 = 1.0 - (c.beta1 as f64).powi(self.step as i32);
        let bc2 = 1.0 - (c.beta2 as f64).powi(self.step as i32);
        let step_size = (c.lr as f64 / bc1) as f32;
        let bc2_sqrt = bc2.sqrt() as f32;
        for (k, ((pt, (_, _, gt)), (mt, vt))) in p
            .iter_mut()
            .zip(g.iter())
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            .enumerate()
        {
            assert_eq!(pt.len(), gt.len());
            let decay = if !c.decay_matrices_only || ranks[k] >= 2 {
                1.0 - c.lr * c.weight_decay
            } else {
                1.0
            };
            let (b1, b2, eps) = (c.beta1, c.beta2, c.eps);
            let update = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
                for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                    *m = b1 * *m + (1.0 - b1) * g;
                    *v = b2 * *v + (1.0 - b2) * g * g;
                    let denom = v.sqrt() / bc2_sqrt + eps;
                    *p = *p * decay - step_size * *m / denom;
                }
            };
            // Each value's update is the same scalar code however the tensor is split, so the
            // split over threads changes no bit.
            let t = super::elementwise_pieces(pt.len());
            if t > 1 {
                use rayon::prelude::*;
                let ch = pt.len().div_ceil(t);
                pt.par_chunks_mut(ch)
                    .zip(gt.par_chunks(ch))
                    .zip(mt.par_chunks_mut(ch))
                    .zip(vt.par_chunks_mut(ch))
                    .for_each(|(((p, g), m), v)| update(p, g, m, v));
            } else {
                update(pt, gt, mt, vt);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{Linear, Matrix};

    #[test]
    fn first_steps_match_pytorch_formula() {
        // One Linear(1 -> 1): weight decayed, bias not.
        let mut p = Linear {
            weight: Matrix::from_vec(1, 1, vec![1.0]),
            bias: vec![0.5],
        };
        let g = Linear {
            weight: Matrix::from_vec(1, 1, vec![0.2]),
            bias: vec![-0.1],
        };
        let cfg = AdamWConfig {
            lr: 0.1,
            weight_decay: 0.5,
            ..AdamWConfig::default()
        };
        let mut opt = AdamW::new(cfg);
        opt.step(&mut p, &g);
        // step 1: m̂ = g, v̂ = g², so θ ← θ(1 − lr·λ) − lr·g/(|g| + ε)
        let w1 = 1.0f64 * (1.0 - 0.05) - 0.1 * 0.2 / (0.2 + 1e-8);
        let b1 = 0.5f64 + 0.1 * 0.1 / (0.1 + 1e-8);
        assert!((p.weight.data()[0] as f64 - w1).abs() < 1e-6);
        assert!((p.bias[0] as f64 - b1).abs() < 1e-6);
        // step 2 with gradient 0.4, computed in f64 from PyTorch's update rule
        let g2 = Linear {
            weight: Matrix::from_vec(1, 1, vec![0.4]),
            bias: vec![0.0],
        };
        opt.step(&mut p, &g2);
        let m = 0.9 * (0.1 * 0.2) + 0.1 * 0.4;
        let v: f64 = 0.999 * (0.001 * 0.04) + 0.001 * 0.16;
        let (bc1, bc2) = (1.0 - 0.81f64, 1.0 - 0.999f64 * 0.999);
        let w2 = w1 * 0.95 - 0.1 / bc1 * m / (v.sqrt() / bc2.sqrt() + 1e-8);
        assert!(
            (p.weight.data()[0] as f64 - w2).abs() < 1e-5,
            "{} vs {w2}",
            p.weight.data()[0]
        );
    }

    #[test]
    fn minimises_a_quadratic() {
        let mut p = Linear {
            weight: Matrix::from_vec(1, 2, vec![3.0, -2.0]),
            bias: vec![1.0],
        };
        let mut opt = AdamW::new(AdamWConfig {
            lr: 0.05,
            weight_decay: 0.0,
            ..Default::default()
        });
        for _ in 0..500 {
            let g = Linear {
                weight: Matrix::from_vec(1, 2, p.weight.data().iter().map(|w| 2.0 * w).collect()),
                bias: vec![2.0 * p.bias[0]],
            };
            opt.step(&mut p, &g);
        }
        assert!(p
            .weight
            .data()
            .iter()
            .chain(&p.bias)
            .all(|w| w.abs() < 0.05));
    }
}
