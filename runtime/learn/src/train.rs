//! Training a [`SpecModel`] from a dataset: fit the frozen encoder, train the feature
//! dynamics (teacher forcing plus the rollout loss), then the spec's event heads and the
//! state head on the dynamics' own autoregressive rollouts.
//!
//! Windows: a model step is `frameskip` environment steps; an episode of `T + 1` frames is
//! cut into `frameskip` strided sub-episodes (offsets `0..frameskip`), and the dynamics'
//! windows (`history` states, `rollout_horizon` steps) are cut from each. The heads' samples
//! are every start frame `t` with a full history (`t ≥ (history − 1)·frameskip`) and every
//! horizon `h = 1..=hmax` that stays inside the episode: the input is the rollout's ẑ_{t+h}
//! from the true history, the label `labels(s_t, s_{t+h·frameskip})`. The state head learns
//! the dynamic quantities at `t + h·frameskip` from the same ẑ (and from the true z_t, h = 0).
//!
//! Determinism: every random choice (encoder subsample, initialisation, minibatch order,
//! sample subsets) comes from the seed through [`crate::rng::derive_seed`] streams; products
//! run on `threads` threads (bit-identical for a given count), so the same seed, data and
//! configuration give the same file on one machine.

use crate::data::{
    finish_quantities, frame_len, model_action, open_dataset, read_episodes, sample_frames, Cut,
    DataError, EpisodeArrays, InputMode, StateSpec, TaskBinding,
};
use crate::dynamics::{Dynamics, DynamicsConfig, DynamicsTrainer, RolloutWorkspace, Windows};
use crate::encoder::{Blur, Encoder, LinearEncoder, PcaConfig};
use crate::heads::{
    Channel, ChannelKind, EventHead, EventHeadConfig, EventHeadTrainer, InputBlock, RankedScorer,
};
use crate::model::WorldModel;
use crate::nn::{Activation, AdamW, AdamWConfig, Matrix, Params, RankLoss};
use crate::rng::{derive_seed, Rng};
use crate::spec_model::{head_rows, ModelMeta, SpecModel};
use std::path::Path;

/// Everything `evwm train --config FILE` can set (JSON object, every key optional).
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub input: InputMode,
    /// `pca` or `random` (the seeded random projection, the control).
    pub encoder: String,
    pub latent_dim: usize,
    pub whiten: bool,
    /// σ (pixels) of the Gaussian blur the PCA is fitted under (0: none); see `encoder`.
    /// Default 3 with 64 components: on PointMaze's validation episodes (seeds 200000..=200099)
    /// it raised the success AUC from 0.82 / 0.69 (PCA 32, no blur) to 0.93 / 0.75 at H = 1 / 5
    /// (docs/LEARN.md).
    pub blur: f32,
    /// Frames the encoder is fitted on (a seeded subsample).
    pub encoder_samples: usize,
    pub frameskip: usize,
    pub history: usize,
    /// Rollout steps of the dynamics' training windows.
    pub rollout_horizon: usize,
    pub rollout_weight: f32,
    /// The longest horizon (model steps) the event heads are trained for.
    pub hmax: usize,
    pub hidden: Vec<usize>,
    pub head_hidden: Vec<usize>,
    pub state_hidden: Vec<usize>,
    pub ensemble: usize,
    pub epochs: usize,
    pub head_epochs: usize,
    pub batch: usize,
    pub head_batch: usize,
    pub lr: f32,
    pub head_lr: f32,
    pub weight_decay: f32,
    /// At most this many head samples (a seeded subset of start frames).
    pub max_head_samples: usize,
    /// Threads of the matrix products (0: all cores).
    pub threads: usize,
    /// AdamW steps of the ranked success scorer (0: none is trained). It reads the event
    /// heads' input rows and is trained with the pairwise logistic loss on (success, failure)
    /// pairs of the training windows.
    pub ranked_steps: usize,
    /// How many of the dataset's views the encoder reads (1: the first, the top-down one; 2:
    /// the tabletop's top and front), each frame's images one after another.
    pub views: usize,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            input: InputMode::Images,
            encoder: "pca".into(),
            latent_dim: 64,
            whiten: true,
            blur: 3.0,
            encoder_samples: 2048,
            frameskip: 5,
            history: 3,
            rollout_horizon: 3,
            rollout_weight: 1.0,
            hmax: 5,
            hidden: vec![256, 256],
            head_hidden: vec![256, 256],
            state_hidden: vec![256],
            ensemble: 1,
            epochs: 20,
            head_epochs: 15,
            batch: 64,
            head_batch: 256,
            lr: 1e-3,
            head_lr: 1e-3,
            weight_decay: 0.01,
            max_head_samples: 200_000,
            threads: 0,
            ranked_steps: 0,
            views: 1,
        }
    }
}

/// An `f32` as the JSON number of its shortest decimal form (so the file reads back to the
/// same bits and writes again to the same bytes).
pub fn f32_json(x: f32) -> serde_json::Value {
    if !x.is_finite() {
        return serde_json::Value::Null;
    }
    format!("{x}")
        .parse::<f64>()
        .map_or(serde_json::Value::Null, Into::into)
}

fn usizes(v: &serde_json::Value) -> Option<Vec<usize>> {
    v.as_array()?
        .iter()
        .map(|x| x.as_u64().map(|u| u as usize))
        .collect()
}

impl TrainConfig {
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({
            "input": self.input.name(),
            "encoder": self.encoder,
            "latent_dim": self.latent_dim,
            "whiten": self.whiten,
            "blur": f32_json(self.blur),
            "encoder_samples": self.encoder_samples,
            "frameskip": self.frameskip,
            "history": self.history,
            "rollout_horizon": self.rollout_horizon,
            "rollout_weight": f32_json(self.rollout_weight),
            "hmax": self.hmax,
            "hidden": self.hidden,
            "head_hidden": self.head_hidden,
            "state_hidden": self.state_hidden,
            "ensemble": self.ensemble,
            "epochs": self.epochs,
            "head_epochs": self.head_epochs,
            "batch": self.batch,
            "head_batch": self.head_batch,
            "lr": f32_json(self.lr),
            "head_lr": f32_json(self.head_lr),
            "weight_decay": f32_json(self.weight_decay),
            "max_head_samples": self.max_head_samples,
            "threads": self.threads,
        });
        if self.ranked_steps > 0 {
            v["ranked_steps"] = self.ranked_steps.into();
        }
        if self.views != 1 {
            v["views"] = self.views.into();
        }
        v
    }

    /// Reads a configuration object over the defaults; unknown keys and bad values are errors.
    pub fn from_json(v: &serde_json::Value) -> Result<TrainConfig, String> {
        let mut c = TrainConfig::default();
        let obj = v
            .as_object()
            .ok_or("the configuration is not a JSON object")?;
        for (k, x) in obj {
            let bad = || format!("`{k}`: {x} is not a valid value");
            let uz = || x.as_u64().map(|u| u as usize).ok_or_else(bad);
            let fl = || {
                x.as_f64()
                    .map(|f| f as f32)
                    .filter(|f| f.is_finite())
                    .ok_or_else(bad)
            };
            match k.as_str() {
                "input" => c.input = x.as_str().and_then(InputMode::from_name).ok_or_else(bad)?,
                "encoder" => {
                    c.encoder = x
                        .as_str()
                        .filter(|s| *s == "pca" || *s == "random")
                        .ok_or_else(bad)?
                        .into()
                }
                "latent_dim" => c.latent_dim = uz()?,
                "whiten" => c.whiten = x.as_bool().ok_or_else(bad)?,
                "blur" => c.blur = fl().and_then(|b| if b >= 0.0 { Ok(b) } else { Err(bad()) })?,
                "encoder_samples" => c.encoder_samples = uz()?,
                "frameskip" => c.frameskip = uz()?,
                "history" => c.history = uz()?,
                "rollout_horizon" => c.rollout_horizon = uz()?,
                "rollout_weight" => c.rollout_weight = fl()?,
                "hmax" => c.hmax = uz()?,
                "hidden" => c.hidden = usizes(x).ok_or_else(bad)?,
                "head_hidden" => c.head_hidden = usizes(x).ok_or_else(bad)?,
                "state_hidden" => c.state_hidden = usizes(x).ok_or_else(bad)?,
                "ensemble" => c.ensemble = uz()?,
                "epochs" => c.epochs = uz()?,
                "head_epochs" => c.head_epochs = uz()?,
                "batch" => c.batch = uz()?,
                "head_batch" => c.head_batch = uz()?,
                "lr" => c.lr = fl()?,
                "head_lr" => c.head_lr = fl()?,
                "weight_decay" => c.weight_decay = fl()?,
                "max_head_samples" => c.max_head_samples = uz()?,
                "threads" => c.threads = uz()?,
                "ranked_steps" => c.ranked_steps = uz()?,
                "views" => c.views = uz()?,
                _ => return Err(format!("unknown key `{k}`")),
            }
        }
        c.check()?;
        Ok(c)
    }

    pub fn check(&self) -> Result<(), String> {
        let pos = [
            ("frameskip", self.frameskip),
            ("history", self.history),
            ("rollout_horizon", self.rollout_horizon),
            ("hmax", self.hmax),
            ("ensemble", self.ensemble),
            ("batch", self.batch),
            ("head_batch", self.head_batch),
            ("views", self.views),
        ];
        for (k, v) in pos {
            if v == 0 {
                return Err(format!("`{k}` must be at least 1"));
            }
        }
        if self.input.uses_images() && self.latent_dim == 0 {
            return Err("`latent_dim` must be at least 1 for an image model".into());
        }
        Ok(())
    }
}

/// Where training is (for a progress bar).
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// `encoder`, `read`, `dynamics`, `heads`, `state head`.
    pub phase: &'static str,
    /// Of the whole training, in [0, 1] (phases weighted by their expected cost).
    pub fraction: f64,
    /// The phase's latest loss (NaN when none).
    pub loss: f32,
    pub epoch: usize,
    pub epochs: usize,
}

/// What the trainer measured.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TrainReport {
    pub episodes: usize,
    pub windows: usize,
    pub head_samples: usize,
    pub seconds: serde_json::Map<String, serde_json::Value>,
    pub dynamics_loss: (f32, f32),
    pub head_loss: (f32, f32),
    pub state_loss: (f32, f32),
}

impl TrainReport {
    /// Everything but the times (what the model file keeps, so the same seed gives the same
    /// file).
    pub fn to_json_stable(&self) -> serde_json::Value {
        let mut v = self.to_json();
        if let Some(o) = v.as_object_mut() {
            o.remove("seconds");
        }
        v
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "episodes": self.episodes,
            "windows": self.windows,
            "head_samples": self.head_samples,
            "seconds": self.seconds,
            "dynamics_loss": [f32_json(self.dynamics_loss.0), f32_json(self.dynamics_loss.1)],
            "head_loss": [f32_json(self.head_loss.0), f32_json(self.head_loss.1)],
            "state_loss": [f32_json(self.state_loss.0), f32_json(self.state_loss.1)],
        })
    }
}

struct Tracker<'a> {
    cb: &'a mut dyn FnMut(&Progress),
    start: f64,
    width: f64,
}

impl Tracker<'_> {
    fn phase(&mut self, start: f64, width: f64) {
        self.start = start;
        self.width = width;
    }
    fn report(&mut self, phase: &'static str, done: f64, loss: f32, epoch: usize, epochs: usize) {
        (self.cb)(&Progress {
            phase,
            fraction: (self.start + self.width * done.clamp(0.0, 1.0)).min(1.0),
            loss,
            epoch,
            epochs,
        });
    }
}

/// The dynamics' windows of a set of episodes: each episode's `frameskip` strided
/// sub-episodes.
pub fn dynamics_windows(
    eps: &[EpisodeArrays],
    s: usize,
    a_env: usize,
    frameskip: usize,
    history: usize,
    horizon: usize,
) -> Windows {
    let mut w = Windows::empty(history, horizon, s, a_env * frameskip);
    for ep in eps {
        let n = ep.frames(s);
        for o in 0..frameskip.min(n) {
            let idx: Vec<usize> = (o..n).step_by(frameskip).collect();
            let states: Vec<f32> = idx
                .iter()
                .flat_map(|&f| ep.states[f * s..(f + 1) * s].iter().copied())
                .collect();
            let mut acts = Vec::new();
            for &f in &idx[..idx.len().saturating_sub(1)] {
                model_action(&ep.actions, a_env, f, 0, frameskip, &mut acts);
            }
            w.push_episode(&states, &acts);
        }
    }
    w
}

/// A head-training or evaluation start: episode and frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Start {
    pub episode: usize,
    pub t: usize,
}

/// Every start with a full history and at least one model step of future.
pub fn starts(
    eps: &[EpisodeArrays],
    s: usize,
    frameskip: usize,
    history: usize,
    min_h: usize,
) -> Vec<Start> {
    let mut out = Vec::new();
    for (e, ep) in eps.iter().enumerate() {
        let n = ep.frames(s);
        let first = (history - 1) * frameskip;
        let need = min_h.max(1) * frameskip;
        if n <= first + need {
            continue;
        }
        for t in first..n - need {
            out.push(Start { episode: e, t });
        }
    }
    out
}

/// Rollouts from `starts` for `h` model steps: (history-end states `n × S`, predictions
/// `n × h × S`, actions `n × h × A`), in chunks so memory stays bounded by the caller's set.
pub fn rollouts(
    dynamics: &Dynamics,
    eps: &[EpisodeArrays],
    st: &[Start],
    a_env: usize,
    frameskip: usize,
    h: usize,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let (s, k) = (dynamics.config.state_dim(), dynamics.config.history);
    let a = a_env * frameskip;
    let mut now = Vec::with_capacity(st.len() * s);
    let mut preds = Vec::with_capacity(st.len() * h * s);
    let mut acts_all = Vec::with_capacity(st.len() * h * a);
    let mut ws = RolloutWorkspace::default();
    for chunk in st.chunks(1024) {
        let mut hist = Vec::with_capacity(chunk.len() * k * s);
        let mut acts = Vec::with_capacity(chunk.len() * h * a);
        for p in chunk {
            let ep = &eps[p.episode];
            for j in 0..k {
                let f = p.t - (k - 1 - j) * frameskip;
                hist.extend_from_slice(&ep.states[f * s..(f + 1) * s]);
            }
            now.extend_from_slice(&ep.states[p.t * s..(p.t + 1) * s]);
            for j in 0..h {
                model_action(&ep.actions, a_env, p.t, j, frameskip, &mut acts);
            }
        }
        preds.extend(dynamics.rollout(&hist, &acts, chunk.len(), h, &mut ws));
        acts_all.extend(acts);
    }
    (now, preds, acts_all)
}

/// Head samples (inputs, targets, mask) for every start and horizon 1..=hmax inside the
/// episode; also the state head's samples (h = 0..=hmax).
#[allow(clippy::type_complexity)]
fn head_samples(
    model: &SpecModel,
    eps: &[EpisodeArrays],
    st: &[Start],
    a_env: usize,
) -> ((Matrix, Matrix, Matrix), (Matrix, Matrix, Matrix)) {
    let (s, a, hm, fs) = (
        model.state_dim(),
        model.action_dim(),
        model.meta.hmax,
        model.meta.frameskip,
    );
    let channels = model.model.heads.channels().to_vec();
    let c = channels.len();
    let q = model.state_spec.dynamic.len();
    let g = model.state_spec.goal.len();
    let (now, preds, acts) = rollouts(&model.model.dynamics, eps, st, a_env, fs, hm);
    let (mut xi, mut yt, mut mk) = (Vec::new(), Vec::new(), Vec::new());
    let (mut sx, mut sy, mut sm) = (Vec::new(), Vec::new(), Vec::new());
    let mut rows = 0usize;
    let mut srows = 0usize;
    for (i, p) in st.iter().enumerate() {
        let ep = &eps[p.episode];
        let n = ep.frames(s);
        for h in 0..=hm {
            let f = p.t + h * fs;
            if f >= n {
                break;
            }
            let z: &[f32] = if h == 0 {
                &now[i * s..(i + 1) * s]
            } else {
                &preds[(i * hm + h - 1) * s..(i * hm + h) * s]
            };
            // state head sample
            sx.extend_from_slice(z);
            sx.extend_from_slice(&ep.goal);
            for j in 0..q {
                let v = ep.quantities[f * q + j];
                sy.push(if v.is_finite() { v } else { 0.0 });
                sm.push(v.is_finite() as u32 as f32);
            }
            srows += 1;
            if h == 0 {
                continue;
            }
            let x = head_rows(
                &now[i * s..(i + 1) * s],
                &preds[i * hm * s..(i + 1) * hm * s],
                &acts[i * hm * a..(i + 1) * hm * a],
                1,
                hm,
                h,
                &ep.goal,
                s,
                a,
                hm,
                true,
            );
            xi.extend_from_slice(x.row(0));
            let l = ep
                .label(p.t, h, hm, c)
                .map(|l| l.to_vec())
                .unwrap_or_else(|| vec![f32::NAN; c]);
            for (j, ch) in channels.iter().enumerate() {
                let v = l[j];
                let known = match ch.kind {
                    ChannelKind::Binary => v == 0.0 || v == 1.0,
                    ChannelKind::Continuous => v.is_finite(),
                };
                yt.push(if known { v } else { 0.0 });
                mk.push(known as u32 as f32);
            }
            rows += 1;
        }
    }
    let w = 2 * s + g + a + hm;
    (
        (
            Matrix::from_vec(rows, w, xi),
            Matrix::from_vec(rows, c, yt),
            Matrix::from_vec(rows, c, mk),
        ),
        (
            Matrix::from_vec(srows, s + g, sx),
            Matrix::from_vec(srows, q, sy),
            Matrix::from_vec(srows, q, sm),
        ),
    )
}

fn select_rows(m: &Matrix, idx: &[usize]) -> Matrix {
    let mut out = Matrix::zeros(idx.len(), m.cols());
    for (r, &i) in idx.iter().enumerate() {
        out.row_mut(r).copy_from_slice(m.row(i));
    }
    out
}

/// Trains `head` for `epochs` on (x, y, mask); returns (first epoch's mean loss, last's).
#[allow(clippy::too_many_arguments)]
fn train_head(
    head: &mut EventHead,
    data: &(Matrix, Matrix, Matrix),
    epochs: usize,
    batch: usize,
    opt: AdamWConfig,
    seed: u64,
    tr: &mut Tracker<'_>,
    phase: &'static str,
) -> (f32, f32) {
    let (x, y, m) = data;
    head.fit_statistics(x, y, m);
    let mut trainer = EventHeadTrainer::new(head, opt);
    let n = x.rows();
    let mut rng = Rng::new(seed);
    let mut idx: Vec<usize> = (0..n).collect();
    let (mut first, mut last) = (f32::NAN, f32::NAN);
    let steps = n.div_ceil(batch).max(1);
    for ep in 0..epochs {
        rng.shuffle(&mut idx);
        let mut sum = 0f64;
        for (b, chunk) in idx.chunks(batch).enumerate() {
            let l = trainer.step(
                head,
                &select_rows(x, chunk),
                &select_rows(y, chunk),
                &select_rows(m, chunk),
            );
            sum += l as f64;
            if b % 16 == 0 {
                tr.report(
                    phase,
                    (ep as f64 + b as f64 / steps as f64) / epochs as f64,
                    l,
                    ep + 1,
                    epochs,
                );
            }
        }
        last = (sum / steps as f64) as f32;
        if ep == 0 {
            first = last;
        }
        tr.report(phase, (ep + 1) as f64 / epochs as f64, last, ep + 1, epochs);
    }
    (first, last)
}

fn head_config(
    channels: Vec<Channel>,
    inputs: Vec<InputBlock>,
    hidden: &[usize],
    ensemble: usize,
) -> EventHeadConfig {
    EventHeadConfig {
        channels,
        inputs,
        hidden: hidden.to_vec(),
        activation: Activation::Gelu,
        layer_norm: false,
        ensemble,
        smooth_l1_beta: 1.0,
    }
}

fn event_inputs(s: usize, g: usize, a: usize, hmax: usize) -> Vec<InputBlock> {
    vec![
        InputBlock::new("z_pred", s),
        InputBlock::new("z_now", s),
        InputBlock::new("goal", g),
        InputBlock::new("actions", a),
        InputBlock::new("horizon", hmax),
    ]
}

fn seconds(t: std::time::Instant) -> serde_json::Value {
    ((t.elapsed().as_secs_f64() * 100.0).round() / 100.0).into()
}

/// Reads every episode of `data` for `binding` (labels for hmax horizons).
fn read_all(
    reader: &evwm_sim::dataset::read::DatasetReader,
    binding: &TaskBinding,
    encoder: Option<&LinearEncoder>,
    mode: InputMode,
    cut: Cut,
    tr: &mut Tracker<'_>,
) -> Result<Vec<EpisodeArrays>, DataError> {
    let n = reader.meta().episodes;
    read_episodes(reader, binding, encoder, mode, cut, 0..n, &mut |e| {
        if e % 8 == 0 {
            tr.report("read", (e + 1) as f64 / n as f64, f32::NAN, 0, 0);
        }
    })
}

fn subsample_starts(mut st: Vec<Start>, cap: usize, hmax: usize, seed: u64) -> Vec<Start> {
    let per = hmax + 1;
    if st.len() * per > cap {
        let keep = (cap / per).max(1);
        let mut rng = Rng::new(seed);
        rng.shuffle(&mut st);
        st.truncate(keep);
        st.sort_by_key(|p| (p.episode, p.t));
    }
    st
}

/// Trains a model of `binding`'s spec on the dataset in `data`.
pub fn train(
    binding: TaskBinding,
    data: &Path,
    cfg: &TrainConfig,
    seed: u64,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(SpecModel, TrainReport), DataError> {
    cfg.check().map_err(DataError)?;
    crate::nn::set_threads(cfg.threads);
    let mut tr = Tracker {
        cb: progress,
        start: 0.0,
        width: 0.0,
    };
    let mut report = TrainReport::default();
    let reader = open_dataset(data, &binding, cfg.input.uses_images())?;
    let meta = reader.meta().clone();
    let a_env = meta.action_dim;
    let image_dim = if cfg.input.uses_images() {
        frame_len(&reader, cfg.views)?
    } else {
        1
    };

    // 1. the frozen encoder
    let t0 = std::time::Instant::now();
    tr.phase(0.0, 0.05);
    tr.report("encoder", 0.0, f32::NAN, 0, 0);
    let encoder = if cfg.input.uses_images() {
        let (pixels, n) = sample_frames(
            &reader,
            cfg.encoder_samples,
            cfg.views,
            derive_seed(seed, 1),
        )?;
        if cfg.encoder == "random" {
            let mean = LinearEncoder::frame_mean(&pixels, n, image_dim);
            LinearEncoder::random_projection(
                image_dim,
                cfg.latent_dim,
                derive_seed(seed, 2),
                Some(mean),
            )
        } else {
            let pca = PcaConfig {
                dim: cfg.latent_dim,
                oversample: 10,
                power_iterations: 2,
                whiten: cfg.whiten,
                max_samples: n,
                seed: derive_seed(seed, 2),
            };
            let blur = meta.views.first().map(|v| Blur {
                sigma: cfg.blur,
                shape: (v.height, v.width, v.channels),
            });
            LinearEncoder::fit_pca_blurred(&pixels, n, image_dim, &pca, blur)
                .map_err(|e| DataError(format!("`{}`: fitting the encoder: {e}", data.display())))?
        }
    } else {
        LinearEncoder::random_projection(image_dim, 0, derive_seed(seed, 2), None)
    };
    report.seconds.insert("encoder".into(), seconds(t0));

    // 2. read, encode and label every episode
    let t1 = std::time::Instant::now();
    tr.phase(0.05, 0.10);
    let cut = Cut {
        frameskip: cfg.frameskip,
        hmax: cfg.hmax,
    };
    let enc = cfg.input.uses_images().then_some(&encoder);
    let mut eps = read_all(&reader, &binding, enc, cfg.input, cut, &mut tr)?;
    let layout = binding.verifier.layout().clone();
    let worlds: Vec<Vec<evwm_stdlib::world::WorldState>> = eps
        .iter_mut()
        .map(|e| std::mem::take(&mut e.world))
        .collect();
    let state_spec = StateSpec::fit(&layout, &worlds);
    for (e, w) in eps.iter_mut().zip(worlds) {
        e.world = w;
    }
    finish_quantities(&mut eps, &state_spec, &layout);
    report.episodes = eps.len();
    report.seconds.insert("read".into(), seconds(t1));

    // 3. the dynamics
    let t2 = std::time::Instant::now();
    tr.phase(0.15, 0.55);
    let s = encoder.dim()
        + if cfg.input.uses_proprio() {
            meta.proprio_dim
        } else {
            0
        };
    let windows = dynamics_windows(
        &eps,
        s,
        a_env,
        cfg.frameskip,
        cfg.history,
        cfg.rollout_horizon,
    );
    if windows.is_empty() {
        return Err(DataError(format!(
            "`{}`: episodes of {} steps are too short for windows of {} + {} model steps of {} environment steps",
            data.display(),
            meta.steps,
            cfg.history,
            cfg.rollout_horizon,
            cfg.frameskip
        )));
    }
    report.windows = windows.len();
    let dcfg = DynamicsConfig {
        latent_dim: encoder.dim(),
        proprio_dim: s - encoder.dim(),
        action_dim: a_env * cfg.frameskip,
        frameskip: cfg.frameskip,
        history: cfg.history,
        hidden: cfg.hidden.clone(),
        activation: Activation::Gelu,
        layer_norm: false,
    };
    let mut dynamics = Dynamics::new(dcfg, derive_seed(seed, 3));
    dynamics.fit_statistics(&windows);
    let opt = AdamWConfig {
        lr: cfg.lr,
        weight_decay: cfg.weight_decay,
        ..AdamWConfig::default()
    };
    let mut dtr = DynamicsTrainer::new(&dynamics, opt, cfg.rollout_weight);
    let mut rng = Rng::new(derive_seed(seed, 4));
    let mut idx: Vec<usize> = (0..windows.len()).collect();
    let steps = windows.len().div_ceil(cfg.batch).max(1);
    for ep in 0..cfg.epochs {
        rng.shuffle(&mut idx);
        let mut sum = 0f64;
        for (b, chunk) in idx.chunks(cfg.batch).enumerate() {
            let l = dtr.step(&mut dynamics, &windows.select(chunk));
            sum += l.total as f64;
            if b % 16 == 0 {
                tr.report(
                    "dynamics",
                    (ep as f64 + b as f64 / steps as f64) / cfg.epochs as f64,
                    l.total,
                    ep + 1,
                    cfg.epochs,
                );
            }
        }
        let mean = (sum / steps as f64) as f32;
        if ep == 0 {
            report.dynamics_loss.0 = mean;
        }
        report.dynamics_loss.1 = mean;
    }
    drop(windows);
    report.seconds.insert("dynamics".into(), seconds(t2));

    // 4. heads on the dynamics' rollouts
    let g = state_spec.goal.len();
    let a = a_env * cfg.frameskip;
    let channels = binding.head_channels();
    let heads = EventHead::new(
        head_config(
            channels,
            event_inputs(s, g, a, cfg.hmax),
            &cfg.head_hidden,
            cfg.ensemble,
        ),
        derive_seed(seed, 5),
    );
    let state_head = EventHead::new(
        head_config(
            state_spec
                .dynamic
                .iter()
                .map(|q| Channel::continuous(&q.name()))
                .collect(),
            vec![InputBlock::new("z", s), InputBlock::new("goal", g)],
            &cfg.state_hidden,
            1,
        ),
        derive_seed(seed, 6),
    );
    let mut model = SpecModel {
        model: WorldModel {
            info: serde_json::Value::Null,
            encoder,
            dynamics,
            heads,
            ranked: None,
        },
        state_head,
        meta: ModelMeta {
            problem: binding.problem.clone(),
            spec_text: binding.spec_text.clone(),
            profile: binding.verifier.profile(),
            schema_hash: binding.schema_hash(),
            schema: binding
                .verifier
                .schema()
                .channels
                .iter()
                .map(|c| format!("{} {}", c.group.name(), c.name))
                .collect(),
            scene: binding.scene_signature(),
            input: cfg.input,
            frameskip: cfg.frameskip,
            hmax: cfg.hmax,
            env_action_dim: a_env,
            proprio_dim: meta.proprio_dim,
            config: cfg.to_json(),
            seed,
            training: serde_json::Value::Null,
        },
        state_spec,
        binding,
        heads_valid: true,
    };
    let t3 = std::time::Instant::now();
    train_heads_on(&mut model, &eps, cfg, seed, &mut tr, &mut report, true);
    report.seconds.insert("heads".into(), seconds(t3));
    report.seconds.insert("total".into(), seconds(t0));
    model.meta.training = serde_json::json!({
        "dataset": dataset_json(&meta),
        "report": report.to_json_stable(),
    });
    tr.phase(1.0, 0.0);
    tr.report("done", 1.0, f32::NAN, 0, 0);
    Ok((model, report))
}

fn dataset_json(m: &evwm_sim::dataset::read::DatasetMeta) -> serde_json::Value {
    serde_json::json!({
        "task": m.task,
        "policy": m.policy,
        "episodes": m.episodes,
        "steps": m.steps,
        "seeds": [m.seed, m.episode_seed(m.episodes.saturating_sub(1))],
    })
}

fn train_heads_on(
    model: &mut SpecModel,
    eps: &[EpisodeArrays],
    cfg: &TrainConfig,
    seed: u64,
    tr: &mut Tracker<'_>,
    report: &mut TrainReport,
    with_state_head: bool,
) {
    let (s, fs, k, hm) = (
        model.state_dim(),
        model.meta.frameskip,
        model.history(),
        model.meta.hmax,
    );
    let a_env = model.meta.env_action_dim;
    let st = subsample_starts(
        starts(eps, s, fs, k, 1),
        cfg.max_head_samples,
        hm,
        derive_seed(seed, 7),
    );
    let (ev, sd) = head_samples(model, eps, &st, a_env);
    report.head_samples = ev.0.rows();
    let opt = AdamWConfig {
        lr: cfg.head_lr,
        weight_decay: cfg.weight_decay,
        ..AdamWConfig::default()
    };
    let (w0, w1) = if with_state_head {
        (0.70, 0.20)
    } else {
        (0.0, 1.0)
    };
    tr.phase(w0, w1);
    report.head_loss = train_head(
        &mut model.model.heads,
        &ev,
        cfg.head_epochs,
        cfg.head_batch,
        opt.clone(),
        derive_seed(seed, 8),
        tr,
        "heads",
    );
    model.model.ranked = fit_ranked(model, &ev, cfg, derive_seed(seed, 10));
    if with_state_head {
        tr.phase(0.90, 0.10);
        if !model.state_spec.dynamic.is_empty() {
            report.state_loss = train_head(
                &mut model.state_head,
                &sd,
                cfg.head_epochs,
                cfg.head_batch,
                opt,
                derive_seed(seed, 9),
                tr,
                "state head",
            );
        }
    }
}

/// The ranked success scorer over the event heads' input rows: `ranked_steps` AdamW steps of
/// the pairwise logistic loss on minibatches of 256 (success, failure) pairs drawn uniformly
/// from the training rows whose success label is known. None when `ranked_steps` is 0 or the
/// rows hold no pair.
fn fit_ranked(
    model: &SpecModel,
    ev: &(Matrix, Matrix, Matrix),
    cfg: &TrainConfig,
    seed: u64,
) -> Option<RankedScorer> {
    let (x, y, m) = ev;
    let j = model
        .model
        .heads
        .channels()
        .iter()
        .position(|c| c.name == "success")?;
    if cfg.ranked_steps == 0 {
        return None;
    }
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    for r in 0..x.rows() {
        if m.get(r, j) == 1.0 {
            if y.get(r, j) == 1.0 {
                pos.push(r);
            } else {
                neg.push(r);
            }
        }
    }
    if pos.is_empty() || neg.is_empty() {
        return None;
    }
    let (s, g, a, hm) = (
        model.state_dim(),
        model.state_spec.goal.len(),
        model.action_dim(),
        model.meta.hmax,
    );
    let mut scorer = RankedScorer::new(
        event_inputs(s, g, a, hm),
        cfg.head_hidden.clone(),
        Activation::Gelu,
        RankLoss::Logistic,
        seed,
    );
    scorer.fit_statistics(&select_rows(x, &pos), &select_rows(x, &neg));
    let mut opt = AdamW::new(AdamWConfig {
        lr: cfg.head_lr,
        weight_decay: cfg.weight_decay,
        ..AdamWConfig::default()
    });
    let mut grads = scorer.mlp.zeros_like();
    let mut rng = Rng::new(derive_seed(seed, 1));
    for _ in 0..cfg.ranked_steps {
        let pi: Vec<usize> = (0..256).map(|_| pos[rng.below(pos.len())]).collect();
        let ni: Vec<usize> = (0..256).map(|_| neg[rng.below(neg.len())]).collect();
        grads.zero();
        scorer.loss_and_grad(&select_rows(x, &pi), &select_rows(x, &ni), &mut grads);
        opt.step(&mut scorer.mlp, &grads);
    }
    Some(scorer)
}

/// `--heads-only`: keeps `init`'s encoder, dynamics and state head, relabels the dataset
/// with `binding`'s labeler and trains fresh event heads for its schema. The scene must be
/// the model's.
pub fn train_heads_only(
    init: SpecModel,
    binding: TaskBinding,
    data: &Path,
    cfg: &TrainConfig,
    seed: u64,
    progress: &mut dyn FnMut(&Progress),
) -> Result<(SpecModel, TrainReport), DataError> {
    crate::nn::set_threads(cfg.threads);
    let t0 = std::time::Instant::now();
    let mut tr = Tracker {
        cb: progress,
        start: 0.0,
        width: 0.2,
    };
    let mut report = TrainReport::default();
    let mut model = init;
    let reader = open_dataset(data, &binding, model.meta.input.uses_images())?;
    let meta = reader.meta().clone();
    if meta.action_dim != model.meta.env_action_dim {
        return Err(DataError(format!(
            "`{}`: actions of {} values, the model's are {}",
            data.join("dataset.json").display(),
            meta.action_dim,
            model.meta.env_action_dim
        )));
    }
    let cut = Cut {
        frameskip: model.meta.frameskip,
        hmax: model.meta.hmax,
    };
    let enc = model
        .meta
        .input
        .uses_images()
        .then_some(&model.model.encoder);
    let mut eps = read_all(&reader, &binding, enc, model.meta.input, cut, &mut tr)?;
    let layout = binding.verifier.layout().clone();
    finish_quantities(&mut eps, &model.state_spec, &layout);
    report.episodes = eps.len();
    let (s, g, a, hm) = (
        model.state_dim(),
        model.state_spec.goal.len(),
        model.action_dim(),
        model.meta.hmax,
    );
    let mut cfg = cfg.clone();
    cfg.hmax = hm;
    model.model.heads = EventHead::new(
        head_config(
            binding.head_channels(),
            event_inputs(s, g, a, hm),
            &cfg.head_hidden,
            cfg.ensemble,
        ),
        derive_seed(seed, 5),
    );
    model.meta.problem = binding.problem.clone();
    model.meta.spec_text = binding.spec_text.clone();
    model.meta.profile = binding.verifier.profile();
    model.meta.schema_hash = binding.schema_hash();
    model.meta.schema = binding
        .verifier
        .schema()
        .channels
        .iter()
        .map(|c| format!("{} {}", c.group.name(), c.name))
        .collect();
    model.binding = binding;
    model.heads_valid = true;
    train_heads_on(&mut model, &eps, &cfg, seed, &mut tr, &mut report, false);
    report.seconds.insert("total".into(), seconds(t0));
    let mut training = model.meta.training.clone();
    if !training.is_object() {
        training = serde_json::json!({});
    }
    training["heads_only"] = serde_json::json!({
        "dataset": dataset_json(&meta),
        "report": report.to_json_stable(),
        "seed": seed,
    });
    model.meta.training = training;
    tr.phase(1.0, 0.0);
    tr.report("done", 1.0, f32::NAN, 0, 0);
    Ok((model, report))
}
