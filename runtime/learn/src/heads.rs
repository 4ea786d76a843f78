//! The event predictor `G_ψ` and the ranked scorer.
//!
//! **Event heads.** The output layout is data: a list of [`Channel`]s, each binary (an event
//! or success, trained with BCE on a logit, predicted as a probability) or continuous (a
//! distance or margin, z-scored with statistics fitted on the labels, trained with
//! smooth-L1, predicted in the label's units). The input is one row per sample made of named
//! blocks ([`InputBlock`]: e.g. imagined terminal features ẑ_{t+H}, a history summary, the
//! action window, goal features, goal parameters) that the caller concatenates in the
//! declared order; inputs are z-scored with stored statistics. A shared trunk MLP ends in
//! one output per channel.
//!
//! **Masks.** Each label has a mask value (1 known, 0 unknown); the loss of a channel is the
//! mean over its known labels, and the loss of a batch is the mean over channels that have
//! at least one known label, so a channel with few labels is not drowned by the others.
//!
//! **Uncertainty U.** The head is an ensemble of `M` independently initialised members
//! (seeds derived from the head's seed) trained on the same batches. Predictions are the
//! members' mean (of probabilities, for binary channels); `U` for a sample is the mean over
//! channels of the members' standard deviation, measured on probabilities for binary
//! channels and on z-scored values for continuous ones (so each channel counts on a
//! comparable scale). With `M = 1`, `U` is 0: use [`binary_entropy`] of the success
//! probability instead (the paper allows either).
//!
//! **Ranked scorer.** An MLP from the same kind of input row to one score, trained with the
//! pairwise ranking loss so that each positive window scores above its paired negative: the
//! world model's (`TrainConfig::ranked_steps`) on (success, failure) windows of the training
//! set, PPO's hybrid on its labelled windows (`rl::eval::fit_scorer`). `evwm eval-model
//! --contrast` then measures how often it scores a recorded window above Gaussian, zero and
//! shuffled actions from the same start.

use crate::dynamics::Standardiser;
use crate::nn::{
    bce_elem, fast_sigmoid, prefixed, ranking_loss, smooth_l1_elem, Activation, AdamW, AdamWConfig,
    Matrix, Mlp, MlpCache, MlpConfig, Params, RankLoss,
};
use crate::rng::{derive_seed, Rng};
use crate::store::{json_usize, Component, Loader, ModelFileError, ParamSet};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChannelKind {
    Binary,
    Continuous,
}

impl ChannelKind {
    fn name(self) -> &'static str {
        match self {
            ChannelKind::Binary => "binary",
            ChannelKind::Continuous => "continuous",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Channel {
    pub name: String,
    pub kind: ChannelKind,
}

impl Channel {
    pub fn binary(name: &str) -> Channel {
        Channel {
            name: name.into(),
            kind: ChannelKind::Binary,
        }
    }
    pub fn continuous(name: &str) -> Channel {
        Channel {
            name: name.into(),
            kind: ChannelKind::Continuous,
        }
    }
}

/// A named block of the input row.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputBlock {
    pub name: String,
    pub dim: usize,
}

impl InputBlock {
    pub fn new(name: &str, dim: usize) -> InputBlock {
        InputBlock {
            name: name.into(),
            dim,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct EventHeadConfig {
    pub channels: Vec<Channel>,
    pub inputs: Vec<InputBlock>,
    pub hidden: Vec<usize>,
    pub activation: Activation,
    pub layer_norm: bool,
    /// Ensemble members `M` (≥ 1).
    pub ensemble: usize,
    /// Smooth-L1 threshold on z-scored continuous labels.
    pub smooth_l1_beta: f32,
}

impl EventHeadConfig {
    pub fn input_dim(&self) -> usize {
        self.inputs.iter().map(|b| b.dim).sum()
    }
}

/// `H(p) = −p ln p − (1−p) ln(1−p)` in nats (an alternative U for a single head).
pub fn binary_entropy(p: f32) -> f32 {
    let p = p.clamp(1e-7, 1.0 - 1e-7);
    -(p * p.ln() + (1.0 - p) * (1.0 - p).ln())
}

/// The event predictor: statistics and `M` ensemble members.
#[derive(Clone, Debug, PartialEq)]
pub struct EventHead {
    pub config: EventHeadConfig,
    pub input_norm: Standardiser,
    /// Per channel; identity for binary channels.
    pub target_norm: Standardiser,
    pub members: Vec<Mlp>,
}

/// Predictions for `n` samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// `n × C`: probabilities (binary) or values in label units (continuous), ensemble means.
    pub values: Matrix,
    /// `n`: the ensemble disagreement U.
    pub uncertainty: Vec<f32>,
}

fn z_score(x: &Matrix, norm: &Standardiser) -> Matrix {
    let mut out = x.clone();
    for i in 0..out.rows() {
        for (j, v) in out.row_mut(i).iter_mut().enumerate() {
            *v = (*v - norm.mean[j]) / norm.std[j];
        }
    }
    out
}

impl EventHead {
    pub fn new(config: EventHeadConfig, seed: u64) -> EventHead {
        assert!(
            config.ensemble >= 1,
            "EventHead: ensemble must be at least 1"
        );
        let mlp = MlpConfig {
            input: config.input_dim(),
            hidden: config.hidden.clone(),
            output: config.channels.len(),
            activation: config.activation,
            layer_norm: config.layer_norm,
        };
        let members = (0..config.ensemble)
            .map(|m| Mlp::new(mlp.clone(), &mut Rng::new(derive_seed(seed, m as u64))))
            .collect();
        EventHead {
            input_norm: Standardiser::identity(config.input_dim()),
            target_norm: Standardiser::identity(config.channels.len()),
            members,
            config,
        }
    }

    pub fn channels(&self) -> &[Channel] {
        &self.config.channels
    }

    /// Refuses a head trained for another channel layout (a changed event schema).
    pub fn check_channels(&self, expected: &[Channel]) -> Result<(), String> {
        if self.config.channels == expected {
            return Ok(());
        }
        let have: Vec<String> = self
            .config
            .channels
            .iter()
            .map(|c| format!("{}:{}", c.name, c.kind.name()))
            .collect();
        let want: Vec<String> = expected
            .iter()
            .map(|c| format!("{}:{}", c.name, c.kind.name()))
            .collect();
        Err(format!(
            "the heads predict [{}] but the schema asks for [{}]",
            have.join(", "),
            want.join(", ")
        ))
    }

    /// Fits the input statistics, and the continuous channels' label statistics over their
    /// known labels.
    pub fn fit_statistics(&mut self, inputs: &Matrix, targets: &Matrix, mask: &Matrix) {
        self.input_norm = Standardiser::fit(inputs.data(), inputs.cols());
        let c = self.config.channels.len();
        let mut norm = Standardiser::identity(c);
        for (j, ch) in self.config.channels.iter().enumerate() {
            if ch.kind == ChannelKind::Continuous {
                let vals: Vec<f32> = (0..targets.rows())
                    .filter(|&i| mask.get(i, j) != 0.0)
                    .map(|i| targets.get(i, j))
                    .collect();
                let s = Standardiser::fit(&vals, 1);
                norm.mean[j] = s.mean[0];
                norm.std[j] = s.std[0];
            }
        }
        self.target_norm = norm;
    }

    /// Per-element loss weights: `mask / (known labels of the channel · channels with any)`.
    fn weights(&self, mask: &Matrix) -> Matrix {
        let (n, c) = mask.shape();
        let counts: Vec<f32> = (0..c)
            .map(|j| (0..n).map(|i| (mask.get(i, j) != 0.0) as u32 as f32).sum())
            .collect();
        let active = counts.iter().filter(|&&k| k > 0.0).count().max(1) as f32;
        Matrix::from_fn(n, c, |i, j| {
            if mask.get(i, j) != 0.0 {
                1.0 / (counts[j] * active)
            } else {
                0.0
            }
        })
    }

    /// Mean loss over the members, adding each member's gradient into `grads[m]`.
    pub fn loss_and_grad(
        &self,
        inputs: &Matrix,
        targets: &Matrix,
        mask: &Matrix,
        grads: &mut [Mlp],
    ) -> f32 {
        let c = self.config.channels.len();
        assert_eq!(
            targets.cols(),
            c,
            "EventHead: targets need one column per channel"
        );
        assert_eq!(
            mask.shape(),
            targets.shape(),
            "EventHead: mask and targets differ in shape"
        );
        assert_eq!(
            inputs.cols(),
            self.config.input_dim(),
            "EventHead: input rows have the wrong width"
        );
        let x = z_score(inputs, &self.input_norm);
        let w = self.weights(mask);
        let m = self.members.len() as f32;
        let mut total = 0f64;
        let mut cache = MlpCache::default();
        for (member, g) in self.members.iter().zip(grads.iter_mut()) {
            let out = member.forward_train(&x, &mut cache);
            let mut dy = Matrix::zeros(out.rows(), c);
            for i in 0..out.rows() {
                for (j, ch) in self.config.channels.iter().enumerate() {
                    let wij = w.get(i, j);
                    if wij == 0.0 {
                        continue;
                    }
                    let (l, d) = match ch.kind {
                        ChannelKind::Binary => bce_elem(out.get(i, j), targets.get(i, j)),
                        ChannelKind::Continuous => {
                            let t = (targets.get(i, j) - self.target_norm.mean[j])
                                / self.target_norm.std[j];
                            smooth_l1_elem(out.get(i, j), t, self.config.smooth_l1_beta)
                        }
                    };
                    total += wij as f64 * l / m as f64;
                    dy.row_mut(i)[j] = wij * d / m;
                }
            }
            member.backward(&cache, &dy, g, None);
        }
        total as f32
    }

    /// Probabilities / values and U for `n` input rows.
    pub fn predict(&self, inputs: &Matrix) -> Prediction {
        let x = z_score(inputs, &self.input_norm);
        let (n, c) = (inputs.rows(), self.config.channels.len());
        let mut sum = Matrix::zeros(n, c);
        let mut sum2 = Matrix::zeros(n, c);
        for member in &self.members {
            let out = member.forward(&x);
            for i in 0..n {
                for (j, ch) in self.config.channels.iter().enumerate() {
                    // binary: probability; continuous: z-scored value (denormalised below)
                    let v = match ch.kind {
                        ChannelKind::Binary => fast_sigmoid(out.get(i, j)),
                        ChannelKind::Continuous => out.get(i, j),
                    };
                    sum.row_mut(i)[j] += v;
                    sum2.row_mut(i)[j] += v * v;
                }
            }
        }
        let m = self.members.len() as f32;
        let mut values = Matrix::zeros(n, c);
        let mut uncertainty = vec![0f32; n];
        for i in 0..n {
            let mut u = 0f32;
            for (j, ch) in self.config.channels.iter().enumerate() {
                let mean = sum.get(i, j) / m;
                u += (sum2.get(i, j) / m - mean * mean).max(0.0).sqrt();
                values.row_mut(i)[j] = match ch.kind {
                    ChannelKind::Binary => mean,
                    ChannelKind::Continuous => {
                        mean * self.target_norm.std[j] + self.target_norm.mean[j]
                    }
                };
            }
            uncertainty[i] = u / c.max(1) as f32;
        }
        Prediction {
            values,
            uncertainty,
        }
    }

    /// Zeroed gradient buffers, one per member.
    pub fn zero_grads(&self) -> Vec<Mlp> {
        self.members.iter().map(Mlp::zeros_like).collect()
    }
}

impl Params for EventHead {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        prefixed("members", self.members.named_tensors())
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        self.members.tensors_mut()
    }
}

/// AdamW over all members of an [`EventHead`].
pub struct EventHeadTrainer {
    pub optimizer: AdamW,
    grads: Vec<Mlp>,
}

impl EventHeadTrainer {
    pub fn new(head: &EventHead, optimizer: AdamWConfig) -> EventHeadTrainer {
        EventHeadTrainer {
            optimizer: AdamW::new(optimizer),
            grads: head.zero_grads(),
        }
    }

    pub fn step(
        &mut self,
        head: &mut EventHead,
        inputs: &Matrix,
        targets: &Matrix,
        mask: &Matrix,
    ) -> f32 {
        self.grads.zero();
        let loss = head.loss_and_grad(inputs, targets, mask, &mut self.grads);
        self.optimizer.step(&mut head.members, &self.grads);
        loss
    }
}

fn describe_common(inputs: &[InputBlock], mlp: &MlpConfig) -> serde_json::Value {
    serde_json::json!({
        "inputs": inputs.iter().map(|b| serde_json::json!({"name": b.name, "dim": b.dim})).collect::<Vec<_>>(),
        "mlp": mlp.to_json(),
    })
}

fn read_inputs(ld: &Loader<'_>, d: &serde_json::Value) -> Result<Vec<InputBlock>, ModelFileError> {
    d.get("inputs")
        .and_then(|v| v.as_array())
        .ok_or_else(|| ld.metadata_error("heads: `inputs` missing"))?
        .iter()
        .map(|b| {
            Ok(InputBlock {
                name: b
                    .get("name")
                    .and_then(|n| n.as_str())
                    .ok_or_else(|| ld.metadata_error("heads: an input block has no name"))?
                    .into(),
                dim: json_usize(ld, b, "dim")?,
            })
        })
        .collect()
}

impl Component for EventHead {
    fn describe(&self) -> serde_json::Value {
        let mut d = describe_common(&self.config.inputs, &self.members[0].config);
        d["channels"] = self
            .config
            .channels
            .iter()
            .map(|c| serde_json::json!({"name": c.name, "kind": c.kind.name()}))
            .collect();
        d["ensemble"] = self.config.ensemble.into();
        d["smooth_l1_beta"] = (self.config.smooth_l1_beta as f64).into();
        d
    }

    fn write_tensors(&self, set: &mut ParamSet, prefix: &str) {
        set.insert_module(prefix, self);
        self.input_norm
            .write_to(set, &format!("{prefix}.input_norm"));
        self.target_norm
            .write_to(set, &format!("{prefix}.target_norm"));
    }

    fn read(
        ld: &mut Loader<'_>,
        prefix: &str,
        d: &serde_json::Value,
    ) -> Result<Self, ModelFileError> {
        let inputs = read_inputs(ld, d)?;
        let mlp = MlpConfig::from_json(d.get("mlp").unwrap_or(&serde_json::Value::Null))
            .map_err(|e| ld.metadata_error(format!("heads: {e}")))?;
        let channels = d
            .get("channels")
            .and_then(|v| v.as_array())
            .ok_or_else(|| ld.metadata_error("heads: `channels` missing"))?
            .iter()
            .map(|c| {
                let name = c
                    .get("name")
                    .and_then(|n| n.as_str())
                    .ok_or_else(|| ld.metadata_error("heads: a channel has no name"))?;
                let kind = match c.get("kind").and_then(|k| k.as_str()) {
                    Some("binary") => ChannelKind::Binary,
                    Some("continuous") => ChannelKind::Continuous,
                    other => {
                        return Err(ld
                            .metadata_error(format!("heads: channel `{name}` has kind {other:?}")))
                    }
                };
                Ok(Channel {
                    name: name.into(),
                    kind,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let config = EventHeadConfig {
            channels,
            inputs,
            hidden: mlp.hidden.clone(),
            activation: mlp.activation,
            layer_norm: mlp.layer_norm,
            ensemble: json_usize(ld, d, "ensemble")?,
            smooth_l1_beta: d
                .get("smooth_l1_beta")
                .and_then(|b| b.as_f64())
                .ok_or_else(|| ld.metadata_error("heads: `smooth_l1_beta` missing"))?
                as f32,
        };
        if config.ensemble == 0
            || mlp.input != config.input_dim()
            || mlp.output != config.channels.len()
        {
            return Err(
                ld.metadata_error("heads: the MLP's shape does not match the inputs and channels")
            );
        }
        let mut head = EventHead::new(config, 0);
        ld.module(prefix, &mut head)?;
        head.input_norm =
            Standardiser::read_from(ld, &format!("{prefix}.input_norm"), head.config.input_dim())?;
        head.target_norm = Standardiser::read_from(
            ld,
            &format!("{prefix}.target_norm"),
            head.config.channels.len(),
        )?;
        Ok(head)
    }
}

/// The ranked scorer: input row → one score, trained with the pairwise ranking loss.
#[derive(Clone, Debug, PartialEq)]
pub struct RankedScorer {
    pub inputs: Vec<InputBlock>,
    pub input_norm: Standardiser,
    pub mlp: Mlp,
    pub loss: RankLoss,
}

impl RankedScorer {
    pub fn new(
        inputs: Vec<InputBlock>,
        hidden: Vec<usize>,
        activation: Activation,
        loss: RankLoss,
        seed: u64,
    ) -> RankedScorer {
        let dim = inputs.iter().map(|b| b.dim).sum();
        let mlp = Mlp::new(
            MlpConfig {
                input: dim,
                hidden,
                output: 1,
                activation,
                layer_norm: false,
            },
            &mut Rng::new(seed),
        );
        RankedScorer {
            inputs,
            input_norm: Standardiser::identity(dim),
            mlp,
            loss,
        }
    }

    /// Fits the input statistics on both sides of the pairs.
    pub fn fit_statistics(&mut self, pos: &Matrix, neg: &Matrix) {
        let mut all = pos.data().to_vec();
        all.extend_from_slice(neg.data());
        self.input_norm = Standardiser::fit(&all, pos.cols());
    }

    pub fn score(&self, inputs: &Matrix) -> Vec<f32> {
        self.mlp
            .forward(&z_score(inputs, &self.input_norm))
            .into_vec()
    }

    /// Mean ranking loss of pairs `(pos[i], neg[i])`, adding its gradient into `grads`.
    pub fn loss_and_grad(&self, pos: &Matrix, neg: &Matrix, grads: &mut Mlp) -> f32 {
        assert_eq!(
            pos.shape(),
            neg.shape(),
            "RankedScorer: pair matrices differ in shape"
        );
        let n = pos.rows();
        // one forward over both sides
        let both = z_score(
            &Matrix::from_vec(2 * n, pos.cols(), [pos.data(), neg.data()].concat()),
            &self.input_norm,
        );
        let mut cache = MlpCache::default();
        let s = self.mlp.forward_train(&both, &mut cache).clone();
        let (l, gp, gn) = ranking_loss(&s.data()[..n], &s.data()[n..], self.loss);
        let dy = Matrix::from_vec(2 * n, 1, [gp, gn].concat());
        self.mlp.backward(&cache, &dy, grads, None);
        l
    }

    /// Fraction of pairs ordered correctly (`score(pos) > score(neg)`).
    pub fn pair_accuracy(&self, pos: &Matrix, neg: &Matrix) -> f32 {
        let (a, b) = (self.score(pos), self.score(neg));
        a.iter().zip(&b).filter(|(x, y)| x > y).count() as f32 / a.len().max(1) as f32
    }
}

impl Component for RankedScorer {
    fn describe(&self) -> serde_json::Value {
        let mut d = describe_common(&self.inputs, &self.mlp.config);
        d["loss"] = match self.loss {
            RankLoss::Logistic => serde_json::json!({"kind": "logistic"}),
            RankLoss::Margin(m) => serde_json::json!({"kind": "margin", "margin": m as f64}),
        };
        d
    }

    fn write_tensors(&self, set: &mut ParamSet, prefix: &str) {
        set.insert_module(&format!("{prefix}.mlp"), &self.mlp);
        self.input_norm
            .write_to(set, &format!("{prefix}.input_norm"));
    }

    fn read(
        ld: &mut Loader<'_>,
        prefix: &str,
        d: &serde_json::Value,
    ) -> Result<Self, ModelFileError> {
        let inputs = read_inputs(ld, d)?;
        let cfg = MlpConfig::from_json(d.get("mlp").unwrap_or(&serde_json::Value::Null))
            .map_err(|e| ld.metadata_error(format!("ranked: {e}")))?;
        let dim: usize = inputs.iter().map(|b| b.dim).sum();
        if cfg.input != dim || cfg.output != 1 {
            return Err(ld.metadata_error("ranked: the MLP's shape does not match the inputs"));
        }
        let loss = match d
            .get("loss")
            .and_then(|l| l.get("kind"))
            .and_then(|k| k.as_str())
        {
            Some("logistic") => RankLoss::Logistic,
            Some("margin") => RankLoss::Margin(
                d["loss"]
                    .get("margin")
                    .and_then(|m| m.as_f64())
                    .ok_or_else(|| ld.metadata_error("ranked: margin missing"))?
                    as f32,
            ),
            other => return Err(ld.metadata_error(format!("ranked: unknown loss {other:?}"))),
        };
        let mut mlp = Mlp::new(cfg, &mut Rng::new(0));
        ld.module(&format!("{prefix}.mlp"), &mut mlp)?;
        let input_norm = Standardiser::read_from(ld, &format!("{prefix}.input_norm"), dim)?;
        Ok(RankedScorer {
            inputs,
            input_norm,
            mlp,
            loss,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::gradcheck::{check, random};
    use std::cell::RefCell;

    fn config(ensemble: usize) -> EventHeadConfig {
        EventHeadConfig {
            channels: vec![
                Channel::binary("success"),
                Channel::continuous("goal_distance"),
                Channel::binary("moved"),
            ],
            inputs: vec![InputBlock::new("terminal", 3), InputBlock::new("goal", 2)],
            hidden: vec![8],
            activation: Activation::Tanh,
            layer_norm: true,
            ensemble,
            smooth_l1_beta: 1.0,
        }
    }

    fn data(n: usize, seed: u64) -> (Matrix, Matrix, Matrix) {
        let x = random(n, 5, seed);
        let targets = Matrix::from_fn(n, 3, |i, j| match j {
            0 => (x.get(i, 0) > x.get(i, 3)) as u32 as f32,
            1 => 3.0 + 2.0 * (x.get(i, 1) - x.get(i, 4)).abs(),
            _ => (x.get(i, 2) > 0.0) as u32 as f32,
        });
        let mask = Matrix::from_fn(n, 3, |i, j| if j == 2 && i % 3 == 0 { 0.0 } else { 1.0 });
        (x, targets, mask)
    }

    #[test]
    fn head_gradients_with_masks_match_finite_differences() {
        let mut head = EventHead::new(config(2), 1);
        let (x, t, mut mask) = data(6, 2);
        head.fit_statistics(&x, &t, &mask);
        mask.row_mut(1)[1] = 0.0;
        let mut g = head.zero_grads();
        head.loss_and_grad(&x, &t, &mask, &mut g);
        let h = RefCell::new(head.clone());
        let grads: Vec<Vec<f32>> = g.named_tensors().iter().map(|t| t.2.to_vec()).collect();
        for (k, an) in grads.iter().enumerate() {
            check(
                &format!("head tensor {k}"),
                an,
                an.len(),
                |i, d| h.borrow_mut().tensors_mut()[k][i] += d,
                || {
                    let hh = h.borrow();
                    hh.loss_and_grad(&x, &t, &mask, &mut hh.zero_grads()) as f64
                },
            );
        }
        // an unknown label does not matter
        let mut t2 = t.clone();
        t2.row_mut(1)[1] = 1e6;
        assert_eq!(
            head.loss_and_grad(&x, &t2, &mask, &mut head.zero_grads()),
            head.loss_and_grad(&x, &t, &mask, &mut head.zero_grads())
        );
    }

    #[test]
    fn head_learns_and_reports_disagreement() {
        let mut head = EventHead::new(
            EventHeadConfig {
                hidden: vec![32],
                ..config(3)
            },
            7,
        );
        let (x, t, mask) = data(128, 3);
        head.fit_statistics(&x, &t, &mask);
        let mut tr = EventHeadTrainer::new(
            &head,
            AdamWConfig {
                lr: 1e-2,
                ..Default::default()
            },
        );
        let first = tr.step(&mut head, &x, &t, &mask);
        let mut last = first;
        for _ in 0..300 {
            last = tr.step(&mut head, &x, &t, &mask);
        }
        assert!(last < first / 4.0, "{first} -> {last}");
        let p = head.predict(&x);
        assert_eq!(p.values.shape(), (128, 3));
        let acc = (0..128)
            .filter(|&i| (p.values.get(i, 0) > 0.5) == (t.get(i, 0) > 0.5))
            .count();
        assert!(acc > 115, "{acc}/128");
        let mae: f32 = (0..128)
            .map(|i| (p.values.get(i, 1) - t.get(i, 1)).abs())
            .sum::<f32>()
            / 128.0;
        assert!(mae < 0.4, "{mae}"); // labels span about 3..11
        assert!(p.values.data().iter().all(|v| v.is_finite()));
        assert!(p.uncertainty.iter().all(|u| *u >= 0.0));
        // off the training distribution the members disagree more
        let far = Matrix::from_fn(16, 5, |i, j| 6.0 * (((i * 5 + j) % 7) as f32 - 3.0));
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        assert!(mean(&head.predict(&far).uncertainty) > mean(&p.uncertainty));
        // a single head has no disagreement
        assert!(EventHead::new(config(1), 7)
            .predict(&x)
            .uncertainty
            .iter()
            .all(|u| *u == 0.0));
        assert!((binary_entropy(0.5) - std::f32::consts::LN_2).abs() < 1e-6);
    }

    #[test]
    fn heads_round_trip_and_refuse_another_schema() {
        let mut head = EventHead::new(config(2), 1);
        let (x, t, mask) = data(10, 2);
        head.fit_statistics(&x, &t, &mask);
        let scorer = RankedScorer::new(
            config(1).inputs,
            vec![4],
            Activation::Relu,
            RankLoss::Margin(0.5),
            3,
        );
        let mut set = ParamSet::new();
        head.write_tensors(&mut set, "heads");
        scorer.write_tensors(&mut set, "ranked");
        set.set_json(
            "evwm",
            &serde_json::json!({"heads": head.describe(), "ranked": scorer.describe()}),
        );
        let back = ParamSet::from_bytes(&set.to_bytes(), std::path::Path::new("m")).unwrap();
        let doc = back.json("evwm").unwrap();
        let mut ld = back.loader();
        let h2 = EventHead::read(&mut ld, "heads", &doc["heads"]).unwrap();
        let s2 = RankedScorer::read(&mut ld, "ranked", &doc["ranked"]).unwrap();
        ld.finish().unwrap();
        assert_eq!(h2, head);
        assert_eq!(s2, scorer);
        assert_eq!(h2.predict(&x), head.predict(&x));
        assert!(h2.check_channels(&config(1).channels).is_ok());
        let mut other = config(1).channels;
        other[1] = Channel::binary("goal_distance");
        let e = h2.check_channels(&other).unwrap_err();
        assert!(
            e.contains("goal_distance:continuous") && e.contains("goal_distance:binary"),
            "{e}"
        );
    }

    #[test]
    fn ranked_scorer_gradients_and_training() {
        for loss in [RankLoss::Logistic, RankLoss::Margin(1.0)] {
            let mut sc = RankedScorer::new(
                vec![InputBlock::new("window", 4)],
                vec![6],
                Activation::Tanh,
                loss,
                2,
            );
            let pos = random(5, 4, 1);
            let neg = random(5, 4, 2);
            sc.fit_statistics(&pos, &neg);
            let mut g = sc.mlp.zeros_like();
            sc.loss_and_grad(&pos, &neg, &mut g);
            let s = RefCell::new(sc.clone());
            let grads: Vec<Vec<f32>> = g.named_tensors().iter().map(|t| t.2.to_vec()).collect();
            for (k, an) in grads.iter().enumerate() {
                check(
                    &format!("{loss:?} tensor {k}"),
                    an,
                    an.len(),
                    |i, d| s.borrow_mut().mlp.tensors_mut()[k][i] += d,
                    || {
                        let ss = s.borrow();
                        ss.loss_and_grad(&pos, &neg, &mut ss.mlp.zeros_like()) as f64
                    },
                );
            }
        }
        // demonstrations (smooth) above noise
        let mut rng = Rng::new(5);
        let pos = Matrix::from_fn(64, 4, |i, j| ((i + j) as f32 * 0.1).sin());
        let mut neg = Matrix::zeros(64, 4);
        rng.fill_normal(neg.data_mut(), 1.0);
        let mut sc = RankedScorer::new(
            vec![InputBlock::new("window", 4)],
            vec![16],
            Activation::Relu,
            RankLoss::Logistic,
            2,
        );
        sc.fit_statistics(&pos, &neg);
        let mut opt = AdamW::new(AdamWConfig {
            lr: 1e-2,
            ..Default::default()
        });
        let mut g = sc.mlp.zeros_like();
        for _ in 0..200 {
            g.zero();
            sc.loss_and_grad(&pos, &neg, &mut g);
            opt.step(&mut sc.mlp, &g);
        }
        assert!(sc.pair_accuracy(&pos, &neg) > 0.95);
    }
}
