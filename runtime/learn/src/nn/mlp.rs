//! A multilayer perceptron: `Linear → [LayerNorm] → activation` per hidden layer, then a
//! final `Linear`.

use super::{prefixed, Activation, LayerNorm, LayerNormCache, Linear, Matrix, Params};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq)]
pub struct MlpConfig {
    pub input: usize,
    pub hidden: Vec<usize>,
    pub output: usize,
    pub activation: Activation,
    /// A LayerNorm after each hidden linear layer, before the activation.
    pub layer_norm: bool,
}

impl MlpConfig {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "input": self.input,
            "hidden": self.hidden,
            "output": self.output,
            "activation": self.activation.name(),
            "layer_norm": self.layer_norm,
        })
    }

    pub fn from_json(v: &serde_json::Value) -> Result<MlpConfig, String> {
        let num = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_u64())
                .map(|x| x as usize)
                .ok_or_else(|| format!("mlp: `{k}` missing or not a number"))
        };
        let hidden = v
            .get("hidden")
            .and_then(|h| h.as_array())
            .ok_or("mlp: `hidden` missing")?
            .iter()
            .map(|x| {
                x.as_u64()
                    .map(|x| x as usize)
                    .ok_or("mlp: `hidden` holds a non-number")
            })
            .collect::<Result<Vec<_>, _>>()?;
        let act = v
            .get("activation")
            .and_then(|a| a.as_str())
            .ok_or("mlp: `activation` missing")?;
        Ok(MlpConfig {
            input: num("input")?,
            hidden,
            output: num("output")?,
            activation: Activation::from_name(act)
                .ok_or_else(|| format!("mlp: unknown activation `{act}`"))?,
            layer_norm: v
                .get("layer_norm")
                .and_then(|b| b.as_bool())
                .ok_or("mlp: `layer_norm` missing")?,
        })
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    pub config: MlpConfig,
    pub layers: Vec<Linear>,
    pub norms: Vec<LayerNorm>,
}

/// Every intermediate a backward pass needs; reused across calls to avoid allocation.
#[derive(Clone, Debug, Default)]
pub struct MlpCache {
    /// `inputs[l]` is layer `l`'s input (`inputs[0]` the MLP's input).
    pub inputs: Vec<Matrix>,
    /// Hidden layers' linear outputs.
    pub pre: Vec<Matrix>,
    /// Hidden layers' activation inputs (LayerNorm outputs, or `pre` without LayerNorm).
    pub normed: Vec<Matrix>,
    pub ln: Vec<LayerNormCache>,
    /// What each hidden layer's activation keeps for backward
    /// ([`Activation::forward_train_into`]).
    pub aux: Vec<Matrix>,
    pub output: Matrix,
}

impl Mlp {
    pub fn new(config: MlpConfig, rng: &mut Rng) -> Mlp {
        let mut dims = vec![config.input];
        dims.extend(&config.hidden);
        dims.push(config.output);
        let layers = dims
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], rng))
            .collect();
        let norms = if config.layer_norm {
            config.hidden.iter().map(|&h| LayerNorm::new(h)).collect()
        } else {
            Vec::new()
        };
        Mlp {
            config,
            layers,
            norms,
        }
    }

    /// A zeroed MLP of the same shape (a gradient buffer).
    pub fn zeros_like(&self) -> Mlp {
        Mlp {
            config: self.config.clone(),
            layers: self.layers.iter().map(Linear::zeros_like).collect(),
            norms: self.norms.iter().map(LayerNorm::zeros_like).collect(),
        }
    }

    pub fn input_dim(&self) -> usize {
        self.config.input
    }
    pub fn output_dim(&self) -> usize {
        self.config.output
    }

    /// Forward pass keeping what backward needs in `cache`; returns the output.
    pub fn forward_train<'c>(&self, x: &Matrix, cache: &'c mut MlpCache) -> &'c Matrix {
        let nh = self.layers.len() - 1;
        cache.inputs.resize_with(nh + 1, Matrix::default);
        cache.pre.resize_with(nh, Matrix::default);
        cache.normed.resize_with(nh, Matrix::default);
        cache.aux.resize_with(nh, Matrix::default);
        cache.ln.resize_with(
            if self.config.layer_norm { nh } else { 0 },
            LayerNormCache::default,
        );
        cache.inputs[0].clone_from(x);
        for l in 0..nh {
            self.layers[l].forward_into(&cache.inputs[l], &mut cache.pre[l]);
            if self.config.layer_norm {
                self.norms[l].forward_into(&cache.pre[l], &mut cache.normed[l], &mut cache.ln[l]);
            } else {
                cache.normed[l].clone_from(&cache.pre[l]);
            }
            let (head, tail) = cache.inputs.split_at_mut(l + 1);
            let _ = head;
            self.config.activation.forward_train_into(
                &cache.normed[l],
                &mut tail[0],
                &mut cache.aux[l],
            );
        }
        self.layers[nh].forward_into(&cache.inputs[nh], &mut cache.output);
        &cache.output
    }

    /// Forward pass with no cache, ping-ponging between two scratch buffers.
    pub fn forward_into(&self, x: &Matrix, out: &mut Matrix, scratch: &mut [Matrix; 2]) {
        let nh = self.layers.len() - 1;
        if nh == 0 {
            self.layers[0].forward_into(x, out);
            return;
        }
        let [a, b] = scratch;
        let mut ln_cache = LayerNormCache::default();
        self.layers[0].forward_into(x, a);
        for l in 0..nh {
            if self.config.layer_norm {
                self.norms[l].forward_into(a, b, &mut ln_cache);
                std::mem::swap(a, b);
            }
            self.config.activation.apply_in_place(a.data_mut());
            if l + 1 < nh {
                self.layers[l + 1].forward_into(a, b);
                std::mem::swap(a, b);
            }
        }
        self.layers[nh].forward_into(a, out);
    }

    pub fn forward(&self, x: &Matrix) -> Matrix {
        let mut out = Matrix::default();
        self.forward_into(x, &mut out, &mut Default::default());
        out
    }

    /// Adds the parameter gradients of `Σ dy ⊙ output` into `grads`; writes the input
    /// gradient into `dx` when given.
    pub fn backward(
        &self,
        cache: &MlpCache,
        dy: &Matrix,
        grads: &mut Mlp,
        dx: Option<&mut Matrix>,
    ) {
        let nh = self.layers.len() - 1;
        let mut g = Matrix::default();
        if nh == 0 {
            self.layers[0].backward_into(&cache.inputs[0], dy, &mut grads.layers[0], dx);
            return;
        }
        self.layers[nh].backward_into(&cache.inputs[nh], dy, &mut grads.layers[nh], Some(&mut g));
        let mut dx = dx;
        for l in (0..nh).rev() {
            self.config.activation.backward_in_place_aux(
                &cache.normed[l],
                &cache.inputs[l + 1],
                &cache.aux[l],
                &mut g,
            );
            if self.config.layer_norm {
                g = self.norms[l].backward(&cache.ln[l], &g, &mut grads.norms[l]);
            }
            if l == 0 {
                self.layers[0].backward_into(&cache.inputs[0], &g, &mut grads.layers[0], dx.take());
            } else {
                let mut next = Matrix::default();
                self.layers[l].backward_into(
                    &cache.inputs[l],
                    &g,
                    &mut grads.layers[l],
                    Some(&mut next),
                );
                g = next;
            }
        }
    }
}

impl Params for Mlp {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out = prefixed("layers", self.layers.named_tensors());
        out.extend(prefixed("norms", self.norms.named_tensors()));
        out
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let mut out = self.layers.tensors_mut();
        out.extend(self.norms.tensors_mut());
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, dot, random};
    use std::cell::RefCell;

    fn configs() -> Vec<MlpConfig> {
        let mut v = Vec::new();
        for (act, ln) in [
            (Activation::Tanh, false),
            (Activation::Gelu, true),
            (Activation::Silu, true),
            (Activation::Sigmoid, false),
        ] {
            v.push(MlpConfig {
                input: 5,
                hidden: vec![7, 6],
                output: 3,
                activation: act,
                layer_norm: ln,
            });
        }
        v.push(MlpConfig {
            input: 5,
            hidden: vec![],
            output: 3,
            activation: Activation::Relu,
            layer_norm: false,
        });
        v
    }

    #[test]
    fn mlp_gradients_match_finite_differences() {
        for cfg in configs() {
            let mlp = Mlp::new(cfg.clone(), &mut Rng::new(21));
            let x = random(4, 5, 1);
            let r = random(4, 3, 2);
            let mut cache = MlpCache::default();
            let y = mlp.forward_train(&x, &mut cache).clone();
            assert!(y
                .data()
                .iter()
                .zip(mlp.forward(&x).data())
                .all(|(a, b)| (a - b).abs() < 1e-6));
            let mut g = mlp.zeros_like();
            let mut dx = Matrix::default();
            mlp.backward(&cache, &r, &mut g, Some(&mut dx));
            let lx = RefCell::new(x.clone());
            check(
                "dx",
                dx.data(),
                20,
                |i, d| lx.borrow_mut().data_mut()[i] += d,
                || dot(&mlp.forward(&lx.borrow()), &r),
            );
            let m = RefCell::new(mlp.clone());
            let grads: Vec<Vec<f32>> = g.named_tensors().iter().map(|t| t.2.to_vec()).collect();
            let names: Vec<String> = g.named_tensors().iter().map(|t| t.0.clone()).collect();
            for (k, an) in grads.iter().enumerate() {
                check(
                    &format!("{:?} {}", cfg.activation, names[k]),
                    an,
                    an.len(),
                    |i, d| m.borrow_mut().tensors_mut()[k][i] += d,
                    || dot(&m.borrow().forward(&x), &r),
                );
            }
        }
    }

    #[test]
    fn names_and_config_round_trip() {
        let cfg = configs()[1].clone();
        let mlp = Mlp::new(cfg.clone(), &mut Rng::new(1));
        let names: Vec<String> = mlp.named_tensors().into_iter().map(|t| t.0).collect();
        assert_eq!(names[0], "layers.0.weight");
        assert!(names.contains(&"norms.1.bias".to_string()));
        assert_eq!(MlpConfig::from_json(&cfg.to_json()).unwrap(), cfg);
    }
}
