//! Feature dynamics `F_θ`: the next frame's state from the last `k` states and an action.
//!
//! A frame's *state* is its latent features `z` (from the encoder) followed by its
//! proprioception `p`: `S = latent_dim + proprio_dim` values. Proprioception is predicted
//! with the features, so a rollout needs no outside input besides the actions. An *action*
//! is one model step's: `frameskip` environment actions concatenated (`action_dim` values in
//! all), as DINO-WM does.
//!
//! The model is residual, on z-scored inputs and outputs:
//! `s_{t+1} = s_t + σ_Δ ⊙ MLP([ (s_{t−k+1..t} − μ_s)/σ_s , (a_t − μ_a)/σ_a ]) + μ_Δ`,
//! where `Δ = s_{t+1} − s_t` and the statistics (μ, σ of states, actions and deltas) are
//! fitted on the training windows and stored with the model. The MLP's first layer is where
//! the proprioception and action embeddings of DINO-WM live (a linear embedding followed by
//! concatenation and a linear layer is one linear layer).
//!
//! Training (`loss_and_grad`): the teacher-forced one-step loss, MSE between the MLP's
//! output and the normalised true delta, for every step of every window, plus (with
//! `rollout_weight > 0`) a multi-step rollout loss: the model is rolled out autoregressively
//! from each window's true history over the window's actions, and the error of every
//! predicted state, divided by σ_Δ, is averaged. Gradients of the rollout loss are
//! backpropagated through the whole rollout (each predicted state's gradient flows into the
//! later steps that read it, through both the residual and the MLP's input); nothing is
//! detached. At the first rollout step the two losses coincide.

use crate::nn::{
    mse, prefixed, Activation, AdamW, AdamWConfig, Matrix, Mlp, MlpCache, MlpConfig, Params,
};
use crate::rng::Rng;
use crate::store::{json_usize, Component, Loader, ModelFileError, ParamSet};

#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsConfig {
    pub latent_dim: usize,
    pub proprio_dim: usize,
    /// Values per model step (`frameskip` environment actions concatenated).
    pub action_dim: usize,
    /// Environment steps per model step (recorded; the caller concatenates the actions).
    pub frameskip: usize,
    /// `k`, the frames of history the model reads.
    pub history: usize,
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub layer_norm: bool,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        DynamicsConfig {
            latent_dim: 64,
            proprio_dim: 0,
            action_dim: 2,
            frameskip: 5,
            history: 3,
            hidden: vec![256, 256],
            activation: Activation::Gelu,
            layer_norm: false,
        }
    }
}

impl DynamicsConfig {
    pub fn state_dim(&self) -> usize {
        self.latent_dim + self.proprio_dim
    }
    pub fn input_dim(&self) -> usize {
        self.history * self.state_dim() + self.action_dim
    }
    fn mlp(&self) -> MlpConfig {
        MlpConfig {
            input: self.input_dim(),
            hidden: self.hidden.clone(),
            output: self.state_dim(),
            activation: self.activation,
            layer_norm: self.layer_norm,
        }
    }
}

/// Mean and standard deviation per feature (σ floored so a constant feature divides by 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Standardiser {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Standardiser {
    pub fn identity(dim: usize) -> Standardiser {
        Standardiser {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }

    /// Fits on `rows` of `dim` values each (f64 sums).
    pub fn fit(data: &[f32], dim: usize) -> Standardiser {
        if dim == 0 {
            return Standardiser::identity(0);
        }
        let n = data.len() / dim;
        let mut s = vec![0f64; dim];
        let mut s2 = vec![0f64; dim];
        for row in data.chunks_exact(dim) {
            for j in 0..dim {
                s[j] += row[j] as f64;
                s2[j] += (row[j] as f64).powi(2);
            }
        }
        let nn = n.max(1) as f64;
        let mean: Vec<f32> = s.iter().map(|v| (v / nn) as f32).collect();
        let std = (0..dim)
            .map(|j| {
                let var = (s2[j] / nn - (s[j] / nn).powi(2)).max(0.0);
                let sd = var.sqrt() as f32;
                if sd > 1e-6 {
                    sd
                } else {
                    1.0
                }
            })
            .collect();
        Standardiser { mean, std }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Adds `prefix.mean` and `prefix.std`.
    pub fn write_to(&self, set: &mut ParamSet, prefix: &str) {
        set.insert(
            format!("{prefix}.mean"),
            vec![self.dim()],
            self.mean.clone(),
        );
        set.insert(format!("{prefix}.std"), vec![self.dim()], self.std.clone());
    }

    /// Reads `prefix.mean` and `prefix.std` (σ must be positive).
    pub fn read_from(
        ld: &mut Loader<'_>,
        prefix: &str,
        dim: usize,
    ) -> Result<Standardiser, ModelFileError> {
        let mean = ld.tensor(&format!("{prefix}.mean"), &[dim])?.data.clone();
        let std = ld.tensor(&format!("{prefix}.std"), &[dim])?.data.clone();
        if let Some(i) = std.iter().position(|s| *s <= 0.0) {
            return Err(ld.metadata_error(format!("`{prefix}.std` is not positive at index {i}")));
        }
        Ok(Standardiser { mean, std })
    }
}

/// Training windows: `n` windows of `history + horizon` consecutive states and the
/// `horizon` actions between them (action `j` leads from state `history − 1 + j` to state
/// `history + j`).
#[derive(Clone, Debug, PartialEq)]
pub struct Windows {
    pub history: usize,
    pub horizon: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    /// `n × ((history + horizon)·state_dim)`, frames in time order.
    pub states: Matrix,
    /// `n × (horizon·action_dim)`.
    pub actions: Matrix,
}

impl Windows {
    pub fn len(&self) -> usize {
        self.states.rows()
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Cuts every window of `history + horizon` frames out of one episode of `t` frames
    /// (`states: t × S`, `actions: (t − 1) × A`, action `i` between frames `i` and `i + 1`),
    /// appending them to `self`.
    pub fn push_episode(&mut self, states: &[f32], actions: &[f32]) {
        let (s, a, k, r) = (self.state_dim, self.action_dim, self.history, self.horizon);
        let t = states.len() / s;
        assert_eq!(states.len(), t * s);
        assert_eq!(
            actions.len(),
            t.saturating_sub(1) * a,
            "push_episode: need one action between consecutive frames"
        );
        if t < k + r {
            return;
        }
        let (sw, aw) = ((k + r) * s, r * a);
        let mut sd = std::mem::take(&mut self.states).into_vec();
        let mut ad = std::mem::take(&mut self.actions).into_vec();
        for start in 0..=(t - k - r) {
            sd.extend_from_slice(&states[start * s..start * s + sw]);
            ad.extend_from_slice(&actions[(start + k - 1) * a..(start + k - 1) * a + aw]);
        }
        let n = sd.len() / sw;
        self.states = Matrix::from_vec(n, sw, sd);
        self.actions = Matrix::from_vec(n, aw, ad);
    }

    pub fn empty(history: usize, horizon: usize, state_dim: usize, action_dim: usize) -> Windows {
        Windows {
            history,
            horizon,
            state_dim,
            action_dim,
            states: Matrix::zeros(0, (history + horizon) * state_dim),
            actions: Matrix::zeros(0, horizon * action_dim),
        }
    }

    /// The windows at `indices` (a minibatch).
    pub fn select(&self, indices: &[usize]) -> Windows {
        let pick = |m: &Matrix| {
            let mut out = Matrix::zeros(indices.len(), m.cols());
            for (r, &i) in indices.iter().enumerate() {
                out.row_mut(r).copy_from_slice(m.row(i));
            }
            out
        };
        Windows {
            states: pick(&self.states),
            actions: pick(&self.actions),
            ..self.clone_shape()
        }
    }

    fn clone_shape(&self) -> Windows {
        Windows::empty(self.history, self.horizon, self.state_dim, self.action_dim)
    }
}

/// The dynamics model: configuration, statistics and the MLP.
#[derive(Clone, Debug, PartialEq)]
pub struct Dynamics {
    pub config: DynamicsConfig,
    pub state_norm: Standardiser,
    pub action_norm: Standardiser,
    pub delta_norm: Standardiser,
    pub mlp: Mlp,
}

/// The two training losses of one batch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DynamicsLosses {
    pub teacher: f32,
    /// 0 when the rollout loss is off.
    pub rollout: f32,
    /// `teacher + rollout_weight · rollout`.
    pub total: f32,
}

/// Reusable buffers for [`Dynamics::rollout`].
#[derive(Default)]
pub struct RolloutWorkspace {
    input: Matrix,
    out: Matrix,
    scratch: [Matrix; 2],
    normed: Vec<f32>,
}

impl Dynamics {
    /// A model with seeded weights and identity statistics (fit them with `fit_statistics`).
    pub fn new(config: DynamicsConfig, seed: u64) -> Dynamics {
        let mlp = Mlp::new(config.mlp(), &mut Rng::new(seed));
        let (s, a) = (config.state_dim(), config.action_dim);
        Dynamics {
            state_norm: Standardiser::identity(s),
            action_norm: Standardiser::identity(a),
            delta_norm: Standardiser::identity(s),
            mlp,
            config,
        }
    }

    /// Fits the state, action and delta statistics on the windows' frames.
    pub fn fit_statistics(&mut self, w: &Windows) {
        let (s, k, r) = (self.config.state_dim(), w.history, w.horizon);
        self.state_norm = Standardiser::fit(w.states.data(), s);
        self.action_norm = Standardiser::fit(w.actions.data(), self.config.action_dim);
        let mut deltas = Vec::with_capacity(w.len() * r * s);
        for i in 0..w.len() {
            let row = w.states.row(i);
            for j in 0..(k + r - 1) {
                for c in 0..s {
                    deltas.push(row[(j + 1) * s + c] - row[j * s + c]);
                }
            }
        }
        self.delta_norm = Standardiser::fit(&deltas, s);
    }

    fn check_windows(&self, w: &Windows) {
        assert_eq!(
            w.history, self.config.history,
            "windows' history differs from the model's"
        );
        assert_eq!(
            w.state_dim,
            self.config.state_dim(),
            "windows' state_dim differs from the model's"
        );
        assert_eq!(
            w.action_dim, self.config.action_dim,
            "windows' action_dim differs from the model's"
        );
    }

    /// Writes one MLP input row: normalised `frames` (k·S raw values) and the action.
    fn input_row(&self, frames: &[f32], action: &[f32], out: &mut [f32]) {
        let s = self.config.state_dim();
        let (sm, ss) = (&self.state_norm.mean, &self.state_norm.std);
        for (f, chunk) in frames.chunks_exact(s).enumerate() {
            for c in 0..s {
                out[f * s + c] = (chunk[c] - sm[c]) / ss[c];
            }
        }
        let off = frames.len();
        for (c, &v) in action.iter().enumerate() {
            out[off + c] = (v - self.action_norm.mean[c]) / self.action_norm.std[c];
        }
    }

    /// Loss of a batch, adding its gradient into `grads` (an MLP of the model's shape).
    pub fn loss_and_grad(
        &self,
        w: &Windows,
        rollout_weight: f32,
        grads: &mut Mlp,
    ) -> DynamicsLosses {
        self.check_windows(w);
        let (s, a, k, r, n) = (
            self.config.state_dim(),
            self.config.action_dim,
            w.history,
            w.horizon,
            w.len(),
        );
        let inp = self.config.input_dim();
        // Teacher forcing: all n·r one-step predictions as one batch.
        let mut x = Matrix::zeros(n * r, inp);
        let mut target = Matrix::zeros(n * r, s);
        for i in 0..n {
            let st = w.states.row(i);
            let ac = w.actions.row(i);
            for j in 0..r {
                let row = i * r + j;
                self.input_row(
                    &st[j * s..(j + k) * s],
                    &ac[j * a..(j + 1) * a],
                    x.row_mut(row),
                );
                let t = target.row_mut(row);
                for c in 0..s {
                    let d = st[(j + k) * s + c] - st[(j + k - 1) * s + c];
                    t[c] = (d - self.delta_norm.mean[c]) / self.delta_norm.std[c];
                }
            }
        }
        let mut cache = MlpCache::default();
        let out = self.mlp.forward_train(&x, &mut cache);
        let tf = mse(out, &target, None);
        self.mlp.backward(&cache, &tf.grad, grads, None);
        let mut losses = DynamicsLosses {
            teacher: tf.loss,
            rollout: 0.0,
            total: tf.loss,
        };
        if rollout_weight > 0.0 && r > 0 {
            let roll = self.rollout_loss_and_grad(w, rollout_weight, grads);
            losses.rollout = roll;
            losses.total += rollout_weight * roll;
        }
        losses
    }

    /// The rollout loss (mean over steps, windows and features of `((ŝ − s)/σ_Δ)²`), adding
    /// `weight ×` its gradient into `grads` by backpropagation through the rollout.
    fn rollout_loss_and_grad(&self, w: &Windows, weight: f32, grads: &mut Mlp) -> f32 {
        let (s, a, k, r, n) = (
            self.config.state_dim(),
            self.config.action_dim,
            w.history,
            w.horizon,
            w.len(),
        );
        let inp = self.config.input_dim();
        let ds = &self.delta_norm.std;
        let dm = &self.delta_norm.mean;
        // seq[i]: n × ((k + r)·S), true history then predictions.
        let mut seq = Matrix::zeros(n, (k + r) * s);
        for i in 0..n {
            seq.row_mut(i)[..k * s].copy_from_slice(&w.states.row(i)[..k * s]);
        }
        let mut caches: Vec<MlpCache> = (0..r).map(|_| MlpCache::default()).collect();
        let mut x = Matrix::zeros(n, inp);
        for j in 0..r {
            for i in 0..n {
                let (frames, action) = (
                    &seq.row(i)[j * s..(j + k) * s],
                    &w.actions.row(i)[j * a..(j + 1) * a],
                );
                let mut row = vec![0f32; inp];
                self.input_row(frames, action, &mut row);
                x.row_mut(i).copy_from_slice(&row);
            }
            let out = self.mlp.forward_train(&x, &mut caches[j]).clone();
            for i in 0..n {
                let row = seq.row_mut(i);
                for c in 0..s {
                    row[(k + j) * s + c] = row[(k + j - 1) * s + c] + ds[c] * out.get(i, c) + dm[c];
                }
            }
        }
        // Loss and ∂L/∂ŝ for the predicted states.
        let count = (n * r * s) as f64;
        let mut total = 0f64;
        let mut g = Matrix::zeros(n, (k + r) * s);
        for i in 0..n {
            for j in 0..r {
                for c in 0..s {
                    let idx = (k + j) * s + c;
                    let e = (seq.get(i, idx) - w.states.get(i, idx)) / ds[c];
                    total += (e as f64).powi(2);
                    g.row_mut(i)[idx] = weight * (2.0 * e / ds[c]) / count as f32;
                }
            }
        }
        // Backward through the rollout, last step first.
        let mut dy = Matrix::zeros(n, s);
        let mut dx = Matrix::default();
        for j in (0..r).rev() {
            for i in 0..n {
                let gi = g.row(i);
                for c in 0..s {
                    dy.row_mut(i)[c] = gi[(k + j) * s + c] * ds[c];
                }
            }
            // residual: ŝ_{k+j} = ŝ_{k+j−1} + …
            if j > 0 {
                for i in 0..n {
                    let row = g.row_mut(i);
                    for c in 0..s {
                        row[(k + j - 1) * s + c] += row[(k + j) * s + c];
                    }
                }
            }
            let need_dx = j > 0;
            self.mlp.backward(
                &caches[j],
                &dy,
                grads,
                if need_dx { Some(&mut dx) } else { None },
            );
            if need_dx {
                // input slot m reads frame j + m; only predicted frames (index ≥ k) get gradients
                for i in 0..n {
                    for m in 0..k {
                        let f = j + m;
                        if f < k {
                            continue;
                        }
                        for c in 0..s {
                            let v = dx.get(i, m * s + c) / self.state_norm.std[c];
                            g.row_mut(i)[f * s + c] += v;
                        }
                    }
                }
            }
        }
        (total / count) as f32
    }

    /// Rolls out `b` candidates for `h` steps.
    ///
    /// `history`: the last `k` states, `k × S` (shared by every candidate) or `b × k × S`;
    /// `actions`: `b × h × A`. Returns the predicted states, `b × h × S`.
    pub fn rollout(
        &self,
        history: &[f32],
        actions: &[f32],
        b: usize,
        h: usize,
        ws: &mut RolloutWorkspace,
    ) -> Vec<f32> {
        let (s, a, k) = (
            self.config.state_dim(),
            self.config.action_dim,
            self.config.history,
        );
        let shared = history.len() == k * s;
        assert!(
            shared || history.len() == b * k * s,
            "rollout: history must be k×S or b×k×S values"
        );
        assert_eq!(
            actions.len(),
            b * h * a,
            "rollout: actions must be b×h×A values"
        );
        let inp = self.config.input_dim();
        let width = (k + h) * s;
        // normalised states per candidate: k history frames then predictions
        ws.normed.resize(b * width, 0.0);
        let (sm, ss) = (&self.state_norm.mean, &self.state_norm.std);
        for i in 0..b {
            let src = if shared {
                history
            } else {
                &history[i * k * s..(i + 1) * k * s]
            };
            let dst = &mut ws.normed[i * width..i * width + k * s];
            for (f, chunk) in src.chunks_exact(s).enumerate() {
                for c in 0..s {
                    dst[f * s + c] = (chunk[c] - sm[c]) / ss[c];
                }
            }
        }
        let mut out = vec![0f32; b * h * s];
        let (dm, ds) = (&self.delta_norm.mean, &self.delta_norm.std);
        ws.input.resize(b, inp);
        for j in 0..h {
            for i in 0..b {
                let row = ws.input.row_mut(i);
                row[..k * s]
                    .copy_from_slice(&ws.normed[i * width + j * s..i * width + (j + k) * s]);
                let act = &actions[(i * h + j) * a..(i * h + j + 1) * a];
                for c in 0..a {
                    row[k * s + c] = (act[c] - self.action_norm.mean[c]) / self.action_norm.std[c];
                }
            }
            self.mlp
                .forward_into(&ws.input, &mut ws.out, &mut ws.scratch);
            for i in 0..b {
                let prev: &[f32] = if j == 0 {
                    let src = if shared {
                        history
                    } else {
                        &history[i * k * s..(i + 1) * k * s]
                    };
                    &src[(k - 1) * s..k * s]
                } else {
                    &out[(i * h + j - 1) * s..(i * h + j) * s]
                };
                let mut next = vec![0f32; s];
                for c in 0..s {
                    next[c] = prev[c] + ds[c] * ws.out.get(i, c) + dm[c];
                }
                out[(i * h + j) * s..(i * h + j + 1) * s].copy_from_slice(&next);
                let nd = &mut ws.normed[i * width + (k + j) * s..i * width + (k + j + 1) * s];
                for c in 0..s {
                    nd[c] = (next[c] - sm[c]) / ss[c];
                }
            }
        }
        out
    }
}

impl Params for Dynamics {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        prefixed("mlp", self.mlp.named_tensors())
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        self.mlp.tensors_mut()
    }
}

/// AdamW over a [`Dynamics`] with a reusable gradient buffer.
pub struct DynamicsTrainer {
    pub optimizer: AdamW,
    pub rollout_weight: f32,
    grads: Mlp,
}

impl DynamicsTrainer {
    pub fn new(model: &Dynamics, optimizer: AdamWConfig, rollout_weight: f32) -> DynamicsTrainer {
        DynamicsTrainer {
            optimizer: AdamW::new(optimizer),
            rollout_weight,
            grads: model.mlp.zeros_like(),
        }
    }

    /// One optimiser step on one batch.
    pub fn step(&mut self, model: &mut Dynamics, batch: &Windows) -> DynamicsLosses {
        self.grads.zero();
        let losses = model.loss_and_grad(batch, self.rollout_weight, &mut self.grads);
        self.optimizer.step(&mut model.mlp, &self.grads);
        losses
    }
}

impl Component for Dynamics {
    fn describe(&self) -> serde_json::Value {
        let c = &self.config;
        serde_json::json!({
            "latent_dim": c.latent_dim,
            "proprio_dim": c.proprio_dim,
            "action_dim": c.action_dim,
            "frameskip": c.frameskip,
            "history": c.history,
            "mlp": self.mlp.config.to_json(),
        })
    }

    fn write_tensors(&self, set: &mut ParamSet, prefix: &str) {
        set.insert_module(&format!("{prefix}.mlp"), &self.mlp);
        self.state_norm
            .write_to(set, &format!("{prefix}.state_norm"));
        self.action_norm
            .write_to(set, &format!("{prefix}.action_norm"));
        self.delta_norm
            .write_to(set, &format!("{prefix}.delta_norm"));
    }

    fn read(
        ld: &mut Loader<'_>,
        prefix: &str,
        d: &serde_json::Value,
    ) -> Result<Self, ModelFileError> {
        let mlp_cfg = MlpConfig::from_json(d.get("mlp").unwrap_or(&serde_json::Value::Null))
            .map_err(|e| ld.metadata_error(format!("dynamics: {e}")))?;
        let config = DynamicsConfig {
            latent_dim: json_usize(ld, d, "latent_dim")?,
            proprio_dim: json_usize(ld, d, "proprio_dim")?,
            action_dim: json_usize(ld, d, "action_dim")?,
            frameskip: json_usize(ld, d, "frameskip")?,
            history: json_usize(ld, d, "history")?,
            hidden: mlp_cfg.hidden.clone(),
            activation: mlp_cfg.activation,
            layer_norm: mlp_cfg.layer_norm,
        };
        if config.mlp() != mlp_cfg {
            return Err(ld.metadata_error(format!(
                "dynamics: the MLP's input/output ({}, {}) do not match history·state + action ({}) and state ({})",
                mlp_cfg.input, mlp_cfg.output, config.input_dim(), config.state_dim()
            )));
        }
        let mut model = Dynamics::new(config, 0);
        ld.module(&format!("{prefix}.mlp"), &mut model.mlp)?;
        let (s, a) = (model.config.state_dim(), model.config.action_dim);
        model.state_norm = Standardiser::read_from(ld, &format!("{prefix}.state_norm"), s)?;
        model.action_norm = Standardiser::read_from(ld, &format!("{prefix}.action_norm"), a)?;
        model.delta_norm = Standardiser::read_from(ld, &format!("{prefix}.delta_norm"), s)?;
        Ok(model)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::check;
    use std::cell::RefCell;

    fn tiny() -> (Dynamics, Windows) {
        let cfg = DynamicsConfig {
            latent_dim: 2,
            proprio_dim: 1,
            action_dim: 2,
            frameskip: 1,
            history: 2,
            hidden: vec![6],
            activation: Activation::Tanh,
            layer_norm: false,
        };
        let mut m = Dynamics::new(cfg, 3);
        let mut w = Windows::empty(2, 3, 3, 2);
        let mut rng = Rng::new(4);
        for _ in 0..2 {
            let mut st = vec![0f32; 7 * 3];
            let mut ac = vec![0f32; 6 * 2];
            rng.fill_normal(&mut st, 1.0);
            rng.fill_normal(&mut ac, 1.0);
            w.push_episode(&st, &ac);
        }
        assert_eq!(w.len(), 6);
        m.fit_statistics(&w);
        // make the statistics non-trivial but O(1)
        m.delta_norm
            .std
            .iter_mut()
            .for_each(|s| *s = 0.5 + *s * 0.1);
        (m, w)
    }

    #[test]
    fn loss_gradients_including_backprop_through_the_rollout_match_finite_differences() {
        let (m, w) = tiny();
        for weight in [0.0, 1.0] {
            let mut g = m.mlp.zeros_like();
            m.loss_and_grad(&w, weight, &mut g);
            let mm = RefCell::new(m.clone());
            let grads: Vec<Vec<f32>> = g.named_tensors().iter().map(|t| t.2.to_vec()).collect();
            for (t, an) in grads.iter().enumerate() {
                check(
                    &format!("w={weight} tensor {t}"),
                    an,
                    an.len(),
                    |i, d| mm.borrow_mut().mlp.tensors_mut()[t][i] += d,
                    || {
                        let mut scratch = mm.borrow().mlp.zeros_like();
                        mm.borrow().loss_and_grad(&w, weight, &mut scratch).total as f64
                    },
                );
            }
        }
    }

    #[test]
    fn rollout_matches_the_training_rollout_and_first_step_equals_teacher_forcing() {
        let (m, w) = tiny();
        let mut g = m.mlp.zeros_like();
        // horizon-1 windows: the rollout loss is the teacher-forced loss
        let w1 = Windows {
            states: w.states.cols_range(0, 9),
            actions: w.actions.cols_range(0, 2),
            ..Windows::empty(2, 1, 3, 2)
        };
        let l = m.loss_and_grad(&w1, 1.0, &mut g);
        assert!(
            (l.teacher - l.rollout).abs() < 1e-5 * l.teacher.max(1.0),
            "{l:?}"
        );
        // rollout() on window 0 reproduces a step-by-step prediction
        let mut ws = RolloutWorkspace::default();
        let hist = &w.states.row(0)[..6];
        let acts = w.actions.row(0);
        let out = m.rollout(hist, acts, 1, 3, &mut ws);
        let mut frames = hist.to_vec();
        for j in 0..3 {
            let mut row = vec![0f32; m.config.input_dim()];
            m.input_row(
                &frames[frames.len() - 6..],
                &acts[j * 2..j * 2 + 2],
                &mut row,
            );
            let y = m.mlp.forward(&Matrix::from_vec(1, row.len(), row));
            let last = frames[frames.len() - 3..].to_vec();
            for c in 0..3 {
                let v = last[c] + m.delta_norm.std[c] * y.get(0, c) + m.delta_norm.mean[c];
                assert!((v - out[j * 3 + c]).abs() < 1e-5);
                frames.push(v);
            }
        }
        // batched = one at a time, with shared or per-candidate history
        let mut rng = Rng::new(1);
        let mut acts = vec![0f32; 5 * 3 * 2];
        rng.fill_normal(&mut acts, 1.0);
        let all = m.rollout(hist, &acts, 5, 3, &mut ws);
        let hist5: Vec<f32> = (0..5).flat_map(|_| hist.to_vec()).collect();
        assert_eq!(m.rollout(&hist5, &acts, 5, 3, &mut ws), all);
        for i in 0..5 {
            let one = m.rollout(hist, &acts[i * 6..(i + 1) * 6], 1, 3, &mut ws);
            assert!(one
                .iter()
                .zip(&all[i * 9..(i + 1) * 9])
                .all(|(a, b)| (a - b).abs() < 1e-5));
        }
    }

    #[test]
    fn dynamics_round_trip_through_a_model_file() {
        let (m, _) = tiny();
        let mut set = ParamSet::new();
        m.write_tensors(&mut set, "dynamics");
        set.set_json("evwm", &serde_json::json!({ "dynamics": m.describe() }));
        let back = ParamSet::from_bytes(&set.to_bytes(), std::path::Path::new("m")).unwrap();
        let doc = back.json("evwm").unwrap();
        let mut ld = back.loader();
        let m2 = Dynamics::read(&mut ld, "dynamics", &doc["dynamics"]).unwrap();
        ld.finish().unwrap();
        assert_eq!(m2, m);
        // a description that disagrees with the tensors is refused
        let mut bad = doc["dynamics"].clone();
        bad["history"] = 3.into();
        let e = Dynamics::read(&mut back.loader(), "dynamics", &bad).unwrap_err();
        assert!(e.to_string().contains("metadata"), "{e}");
    }
}
