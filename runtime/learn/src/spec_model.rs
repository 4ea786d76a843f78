//! A world model bound to a spec: what `evwm train` writes and a planner loads.
//!
//! The file is a [`WorldModel`] safetensors file (encoder, dynamics, event heads) plus a
//! **state head** (tensors under `state_head.`), with the binding in the model's `info`
//! (format `evwm.spec-model/1`): the spec's problem name and text, the profile, a hash of
//! its compiled event schema and the schema itself, the scene's signature (task and entity
//! names), the input mode, frameskip and horizons, the state head's quantities
//! ([`StateSpec`]), the training configuration, seed and dataset.
//!
//! Loading checks, in this order: the file (typed [`crate::store::ModelFileError`]s: truncated,
//! NaN, shapes...), the scene (a model of another scene is refused, naming both), and the
//! schema (heads trained for another schema are refused unless the caller accepts the state
//! head instead: then [`SpecModel::heads_valid`] is false and only the state head predicts).
//!
//! **Head inputs** (one row per candidate and horizon `h`, blocks in this order):
//! `z_pred` (ẑ_{t+h}, S), `z_now` (z_t, S), `goal` (the goal entity's parameters,
//! `StateSpec::goal`), `actions` (the mean of the `h` model-step actions, A) and `horizon`
//! (one-hot of `h`, `hmax`). The state head reads `z` (S) and `goal`.
//!
//! **U** is the ensemble's disagreement when the heads have several members, else the
//! success head's binary entropy in bits.

use crate::data::{
    describe_signature, episode_images, head_channels, open_dataset, DataError, InputMode,
    StateSpec, TaskBinding,
};
use crate::dynamics::RolloutWorkspace;
use crate::encoder::{Encoder, LinearEncoder};
use crate::heads::{binary_entropy, EventHead};
use crate::model::WorldModel;
use crate::nn::Matrix;
use crate::plan::retrieval::Retrieval;
use crate::store::{Component, ModelFileError, ParamSet};
use evwm_stdlib::state::Frame;
use evwm_stdlib::world::WorldState;
use evwm_verify::verifier::Group;
use evwm_verify::{EventBatch, Profile, Score};
use std::path::{Path, PathBuf};

pub const FORMAT: &str = "evwm.spec-model/1";

/// Why a model could not be used: the file and a sentence.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    pub path: PathBuf,
    pub message: String,
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "`{}`: {}", self.path.display(), self.message)
    }
}
impl std::error::Error for ModelError {}

impl From<ModelFileError> for ModelError {
    fn from(e: ModelFileError) -> Self {
        let full = e.to_string();
        let path = e.path.display().to_string();
        // ModelFileError's message names the file already; keep only what is wrong.
        let message = full
            .strip_prefix(&path)
            .or_else(|| full.strip_prefix(&format!("`{path}`")))
            .map(|s| s.trim_start_matches([':', ' ']).to_string())
            .unwrap_or(full);
        ModelError {
            path: e.path,
            message,
        }
    }
}

/// The binding and shape a model file records.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelMeta {
    pub problem: String,
    pub spec_text: String,
    pub profile: Profile,
    pub schema_hash: String,
    pub schema: Vec<String>,
    pub scene: serde_json::Value,
    pub input: InputMode,
    pub frameskip: usize,
    /// Horizons (model steps) the event heads were trained for: 1..=hmax.
    pub hmax: usize,
    /// Environment action dimension (a model step's action is `frameskip` of them).
    pub env_action_dim: usize,
    pub proprio_dim: usize,
    pub config: serde_json::Value,
    pub seed: u64,
    pub training: serde_json::Value,
}

fn profile_name(p: Profile) -> &'static str {
    p.name()
}

fn profile_from(s: &str) -> Option<Profile> {
    [Profile::Libero, Profile::Strict]
        .into_iter()
        .find(|p| p.name() == s)
}

/// A world model bound to a spec.
#[derive(Clone, Debug)]
pub struct SpecModel {
    pub model: WorldModel,
    pub state_head: EventHead,
    pub state_spec: StateSpec,
    pub meta: ModelMeta,
    /// The spec this model is used with (its own, or another spec of the same scene).
    pub binding: TaskBinding,
    /// Whether the learned event heads match `binding`'s schema.
    pub heads_valid: bool,
}

impl SpecModel {
    pub fn encoder(&self) -> &LinearEncoder {
        &self.model.encoder
    }
    /// S: values per model state (features, then proprioception per the input mode).
    pub fn state_dim(&self) -> usize {
        self.model.dynamics.config.state_dim()
    }
    /// A: values per model-step action (`frameskip` environment actions concatenated).
    pub fn action_dim(&self) -> usize {
        self.model.dynamics.config.action_dim
    }
    /// k: model states of history a rollout starts from.
    pub fn history(&self) -> usize {
        self.model.dynamics.config.history
    }
    pub fn frameskip(&self) -> usize {
        self.meta.frameskip
    }
    pub fn hmax(&self) -> usize {
        self.meta.hmax
    }
    /// How many of the task's views the encoder reads, each frame's images one after another
    /// (1 for a model trained before views were configurable).
    pub fn views(&self) -> usize {
        self.meta
            .config
            .get("views")
            .and_then(|v| v.as_u64())
            .map_or(1, |v| v as usize)
    }

    /// Raw environment actions (`n × A`, A = frameskip actions concatenated) z-scored by the
    /// dynamics' action statistics: the units a planner searches in.
    pub fn normalise_actions(&self, raw: &[f32]) -> Vec<f32> {
        let an = &self.model.dynamics.action_norm;
        let a = self.action_dim();
        raw.iter()
            .enumerate()
            .map(|(i, r)| (r - an.mean[i % a]) / an.std[i % a])
            .collect()
    }

    /// Normalised actions back to raw environment actions, clipped to [−1, 1] (the inverse of
    /// [`Self::normalise_actions`] inside the action box).
    pub fn raw_actions(&self, normalised: &[f32], out: &mut Vec<f32>) {
        let an = &self.model.dynamics.action_norm;
        let a = self.action_dim();
        out.clear();
        out.extend(
            normalised
                .iter()
                .enumerate()
                .map(|(i, v)| (an.mean[i % a] + an.std[i % a] * v).clamp(-1.0, 1.0)),
        );
    }

    /// The retrieval table of a dataset of this model's scene (the paper's nearest-latent
    /// initialisation): for every start `t` of every episode with `horizon` model steps of
    /// recorded actions after it, the key is the encoded observation at `t` and the value the
    /// recorded window's actions, normalised ([`Self::normalise_actions`]). A dataset of
    /// another scene, without the images the model reads, or too short for one window is
    /// refused, naming the file.
    pub fn retrieval(&self, dir: &Path, horizon: usize) -> Result<Retrieval, DataError> {
        let reader = open_dataset(dir, &self.binding, self.meta.input.uses_images())?;
        let m = reader.meta().clone();
        let (fs, ea) = (self.frameskip(), self.meta.env_action_dim);
        if m.action_dim != ea {
            return Err(DataError(format!(
                "`{}`: actions of {} values, the model's have {ea}",
                dir.join("dataset.json").display(),
                m.action_dim
            )));
        }
        let span = horizon * fs;
        if horizon == 0 || m.steps < span {
            return Err(DataError(format!(
                "`{}`: episodes of {} steps hold no window of {horizon} model steps ({span} \
                 environment steps)",
                dir.join("dataset.json").display(),
                m.steps
            )));
        }
        let mut table = Retrieval::new(self.state_dim(), span * ea);
        for e in 0..m.episodes {
            let images = if self.meta.input.uses_images() {
                episode_images(&reader, e, self.views())?
            } else {
                Vec::new()
            };
            let (proprio, actions) = (reader.proprio(e)?, reader.actions(e)?);
            let z = self.encode(&images, &proprio, m.frames());
            let s = self.state_dim();
            for t in 0..=m.steps - span {
                let window = self.normalise_actions(&actions[t * ea..(t + span) * ea]);
                table.push(&z[t * s..(t + 1) * s], &window);
            }
        }
        Ok(table)
    }

    fn info(&self) -> serde_json::Value {
        let m = &self.meta;
        serde_json::json!({
            "format": FORMAT,
            "problem": m.problem,
            "spec": m.spec_text,
            "profile": profile_name(m.profile),
            "schema_hash": m.schema_hash,
            "schema": m.schema,
            "scene": m.scene,
            "input": m.input.name(),
            "frameskip": m.frameskip,
            "hmax": m.hmax,
            "env_action_dim": m.env_action_dim,
            "proprio_dim": m.proprio_dim,
            "state_spec": self.state_spec.to_json(),
            "state_head": self.state_head.describe(),
            "config": m.config,
            "seed": m.seed,
            "training": m.training,
        })
    }

    /// The whole file's tensors and metadata.
    pub fn to_param_set(&self) -> ParamSet {
        let mut wm = self.model.clone();
        wm.info = self.info();
        let mut set = wm.to_param_set();
        self.state_head.write_tensors(&mut set, "state_head");
        set
    }

    /// Writes atomically (a temporary sibling, then a rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        Ok(self.to_param_set().save(path)?)
    }

    /// Loads a model for its own spec (recompiled from the text it stores, with the stdlib).
    pub fn load(path: &Path) -> Result<SpecModel, ModelError> {
        let (model, state_head, state_spec, meta) = read_parts(path)?;
        let (domains, _) = evwm_stdlib::domain_set();
        let binding =
            TaskBinding::from_spec(&meta.spec_text, &domains, meta.profile).map_err(|e| {
                ModelError {
                    path: path.into(),
                    message: format!("the spec stored in the model: {e}"),
                }
            })?;
        let mut m = SpecModel {
            model,
            state_head,
            state_spec,
            meta,
            binding,
            heads_valid: true,
        };
        m.check_binding(path, false)?;
        Ok(m)
    }

    /// Loads a model for `binding`'s spec. A model of another scene is refused; one whose
    /// heads were trained for another event schema is refused unless `state_head_ok`, in
    /// which case the learned heads are marked invalid and only the state head predicts.
    pub fn load_for(
        path: &Path,
        binding: TaskBinding,
        state_head_ok: bool,
    ) -> Result<SpecModel, ModelError> {
        let (model, state_head, state_spec, meta) = read_parts(path)?;
        let mut m = SpecModel {
            model,
            state_head,
            state_spec,
            meta,
            binding,
            heads_valid: true,
        };
        m.check_binding(path, state_head_ok)?;
        Ok(m)
    }

    /// Rebinds a loaded model to another spec (same checks as [`SpecModel::load_for`]).
    pub fn rebind(
        mut self,
        path: &Path,
        binding: TaskBinding,
        state_head_ok: bool,
    ) -> Result<SpecModel, ModelError> {
        self.binding = binding;
        self.heads_valid = true;
        self.check_binding(path, state_head_ok)?;
        Ok(self)
    }

    fn check_binding(&mut self, path: &Path, state_head_ok: bool) -> Result<(), ModelError> {
        let err = |message: String| ModelError {
            path: path.into(),
            message,
        };
        let want = self.binding.scene_signature();
        if self.meta.scene != want {
            return Err(err(format!(
                "the model is of scene {} (spec `{}`), not of the scene {} that spec `{}` describes",
                describe_signature(&self.meta.scene),
                self.meta.problem,
                describe_signature(&want),
                self.binding.problem
            )));
        }
        let hash = self.binding.schema_hash();
        let channels = head_channels(&self.binding.verifier);
        let mismatch = if hash != self.meta.schema_hash {
            Some(format!(
                "the model's event heads were trained for event schema {} (spec `{}`, {} channels) \
                 but spec `{}` compiles to schema {} ({} channels)",
                self.meta.schema_hash,
                self.meta.problem,
                self.meta.schema.len(),
                self.binding.problem,
                hash,
                self.binding.verifier.schema().len()
            ))
        } else {
            self.model.heads.check_channels(&channels).err()
        };
        if let Some(m) = mismatch {
            if !state_head_ok {
                return Err(err(format!(
                    "{m}; retrain the heads (`evwm train SPEC --heads-only --init MODEL --data DIR`) \
                     or use the state head"
                )));
            }
            self.heads_valid = false;
        }
        Ok(())
    }

    /// Encodes `n` observations into model states: `images` (`n` HWC `u8` images of the
    /// first view; ignored by a proprioception model) and `proprio` (`n × proprio_dim`;
    /// ignored by an images-only model). Returns `n × S`.
    pub fn encode(&self, images: &[u8], proprio: &[f32], n: usize) -> Vec<f32> {
        let mode = self.meta.input;
        let z = if mode.uses_images() {
            self.model.encoder.encode_batch_u8(images, n)
        } else {
            Vec::new()
        };
        let (d, pd) = (z.len() / n.max(1), self.meta.proprio_dim);
        let mut out = Vec::with_capacity(n * self.state_dim());
        for t in 0..n {
            out.extend_from_slice(&z[t * d..(t + 1) * d]);
            if mode.uses_proprio() {
                out.extend_from_slice(&proprio[t * pd..(t + 1) * pd]);
            }
        }
        out
    }

    /// Encodes `env`'s current observation: its first [`Self::views`] views rendered (each
    /// frame's images one after another, as the datasets store them) and its proprioception.
    pub fn encode_env(&self, env: &dyn evwm_sim::Env) -> Vec<f32> {
        let mut rgb = Vec::new();
        if self.meta.input.uses_images() {
            let mut img = evwm_sim::render::Image::observation();
            for v in 0..self.views() {
                env.render_view(v, &mut img);
                rgb.extend_from_slice(&img.rgb);
            }
        }
        let p: Vec<f32> = env.proprio().iter().map(|&x| x as f32).collect();
        self.encode(&rgb, &p, 1)
    }

    /// Rolls out `b` candidates for `h` model steps from `history` (`k × S`, shared, or
    /// `b × k × S`) under `actions` (`b × h × A`). Returns `b × h × S`.
    pub fn rollout(
        &self,
        history: &[f32],
        actions: &[f32],
        b: usize,
        h: usize,
        ws: &mut RolloutWorkspace,
    ) -> Vec<f32> {
        self.model.dynamics.rollout(history, actions, b, h, ws)
    }

    /// The goal inputs read from a frame (the goal entity's parameters).
    pub fn goal_from_frame(&self, frame: &Frame) -> Vec<f32> {
        let v = &self.binding.verifier;
        self.state_spec.goal_vector(v.layout(), &v.state(frame))
    }

    /// The goal inputs read from a state of the binding's layout.
    pub fn goal_from_state(&self, st: &WorldState) -> Vec<f32> {
        self.state_spec
            .goal_vector(self.binding.verifier.layout(), st)
    }

    /// Head input rows for horizon `h` (1..=hmax): `now` (S), `preds` (`b × h_all × S`, the
    /// rollout; row `h − 1` of each candidate is read), `actions` (`b × h_all × A`).
    pub fn head_inputs(
        &self,
        now: &[f32],
        preds: &[f32],
        actions: &[f32],
        b: usize,
        h_all: usize,
        h: usize,
        goal: &[f32],
    ) -> Matrix {
        let (s, a, hm) = (self.state_dim(), self.action_dim(), self.meta.hmax);
        head_rows(now, preds, actions, b, h_all, h, goal, s, a, hm, true)
    }

    /// Predicted events at horizon `h` for `b` candidates, in the binding's full schema order
    /// (U filled in), channel-major as [`Verifier::score_events`] reads them.
    ///
    /// [`Verifier::score_events`]: evwm_verify::Verifier::score_events
    #[allow(clippy::too_many_arguments)]
    pub fn predict_events(
        &self,
        now: &[f32],
        preds: &[f32],
        actions: &[f32],
        b: usize,
        h_all: usize,
        h: usize,
        goal: &[f32],
    ) -> Result<EventBatch, String> {
        if !self.heads_valid {
            return Err(format!(
                "the learned heads do not match spec `{}`'s event schema: use the state head \
                 (decode_states + the verifier)",
                self.binding.problem
            ));
        }
        if h == 0 || h > self.meta.hmax {
            return Err(format!(
                "the heads were trained for horizons 1..={}, not {h}",
                self.meta.hmax
            ));
        }
        let x = self.head_inputs(now, preds, actions, b, h_all, h, goal);
        let pred = self.model.heads.predict(&x);
        Ok(self.to_event_batch(&pred.values, &pred.uncertainty))
    }

    /// Head predictions (`n × C` over the head channels, U per row) as an event batch in the
    /// schema's order.
    pub fn to_event_batch(&self, values: &Matrix, uncertainty: &[f32]) -> EventBatch {
        let schema = self.binding.verifier.schema();
        let n = values.rows();
        let mut out = EventBatch {
            lanes: n,
            channels: schema.len(),
            values: vec![f64::NAN; n * schema.len()],
        };
        let success = self
            .model
            .heads
            .channels()
            .iter()
            .position(|c| c.name == "success");
        let ensemble = self.model.heads.members.len() > 1;
        let mut k = 0;
        for (ci, c) in schema.channels.iter().enumerate() {
            if c.group == Group::U {
                for i in 0..n {
                    let u = if ensemble {
                        uncertainty[i]
                    } else {
                        success.map_or(0.0, |s| {
                            binary_entropy(values.get(i, s)) / std::f32::consts::LN_2
                        })
                    };
                    out.values[ci * n + i] = u.clamp(0.0, 1.0) as f64;
                }
                continue;
            }
            for i in 0..n {
                out.values[ci * n + i] = values.get(i, k) as f64;
            }
            k += 1;
        }
        out
    }

    /// The verifier's score terms of predicted (or labelled) events.
    pub fn score_events(&self, ev: &EventBatch) -> Vec<Score> {
        let mut out = Vec::new();
        self.binding.verifier.score_events(ev, &mut out);
        out
    }

    /// Decodes `n` model states (`n × S`) into world states of the binding's layout with the
    /// state head (dynamic quantities), the goal inputs and the stored constants, so the
    /// compiled program of any spec of the scene evaluates them.
    pub fn decode_states(&self, states: &[f32], n: usize, goal: &[f32]) -> Vec<WorldState> {
        let s = self.state_dim();
        let g = goal.len();
        let mut x = Matrix::zeros(n, s + g);
        for i in 0..n {
            let row = x.row_mut(i);
            row[..s].copy_from_slice(&states[i * s..(i + 1) * s]);
            row[s..].copy_from_slice(goal);
        }
        let pred = self.state_head.predict(&x);
        let layout = self.binding.verifier.layout();
        (0..n)
            .map(|i| self.state_spec.compose(layout, pred.values.row(i), goal))
            .collect()
    }
}

/// Head input rows (shared by training, evaluation and [`SpecModel::head_inputs`]).
#[allow(clippy::too_many_arguments)]
pub(crate) fn head_rows(
    now: &[f32],
    preds: &[f32],
    actions: &[f32],
    b: usize,
    h_all: usize,
    h: usize,
    goal: &[f32],
    s: usize,
    a: usize,
    hmax: usize,
    shared_now: bool,
) -> Matrix {
    let g = goal.len();
    let width = 2 * s + g + a + hmax;
    let mut x = Matrix::zeros(b, width);
    for i in 0..b {
        let row = x.row_mut(i);
        let p = &preds[(i * h_all + h - 1) * s..(i * h_all + h) * s];
        row[..s].copy_from_slice(p);
        let nw = if shared_now {
            &now[..s]
        } else {
            &now[i * s..(i + 1) * s]
        };
        row[s..2 * s].copy_from_slice(nw);
        row[2 * s..2 * s + g].copy_from_slice(goal);
        let off = 2 * s + g;
        for j in 0..h {
            let act = &actions[(i * h_all + j) * a..(i * h_all + j + 1) * a];
            for c in 0..a {
                row[off + c] += act[c] / h as f32;
            }
        }
        row[off + a + h - 1] = 1.0;
    }
    x
}

type Parts = (WorldModel, EventHead, StateSpec, ModelMeta);

fn read_parts(path: &Path) -> Result<Parts, ModelError> {
    let err = |message: String| ModelError {
        path: path.into(),
        message,
    };
    let set = ParamSet::load(path)?;
    let (mut rest, mut sh) = (set.clone(), ParamSet::new());
    rest.tensors.clear();
    sh.source = set.source.clone();
    for (k, t) in &set.tensors {
        if k.starts_with("state_head.") {
            sh.tensors.insert(k.clone(), t.clone());
        } else {
            rest.tensors.insert(k.clone(), t.clone());
        }
    }
    let model = WorldModel::from_param_set(&rest)?;
    let info = &model.info;
    match info.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        other => {
            return Err(err(format!(
                "a world model but not one bound to a spec (info format {other:?}, expected \"{FORMAT}\")"
            )))
        }
    }
    let s = |k: &str| -> Result<String, ModelError> {
        info.get(k)
            .and_then(|v| v.as_str())
            .map(str::to_string)
            .ok_or_else(|| err(format!("metadata: `{k}` missing")))
    };
    let u = |k: &str| -> Result<usize, ModelError> {
        info.get(k)
            .and_then(|v| v.as_u64())
            .map(|v| v as usize)
            .ok_or_else(|| err(format!("metadata: `{k}` missing or not a whole number")))
    };
    let profile =
        profile_from(&s("profile")?).ok_or_else(|| err("metadata: unknown profile".into()))?;
    let input = InputMode::from_name(&s("input")?)
        .ok_or_else(|| err("metadata: unknown input mode".into()))?;
    let state_spec =
        StateSpec::from_json(info.get("state_spec").unwrap_or(&serde_json::Value::Null))
            .map_err(|e| err(format!("metadata: {e}")))?;
    let desc = info
        .get("state_head")
        .cloned()
        .ok_or_else(|| err("metadata: no `state_head` description".into()))?;
    let mut ld = sh.loader();
    let state_head = EventHead::read(&mut ld, "state_head", &desc)?;
    ld.finish()?;
    let meta = ModelMeta {
        problem: s("problem")?,
        spec_text: s("spec")?,
        profile,
        schema_hash: s("schema_hash")?,
        schema: info
            .get("schema")
            .and_then(|v| v.as_array())
            .map(|a| {
                a.iter()
                    .filter_map(|x| x.as_str().map(str::to_string))
                    .collect()
            })
            .unwrap_or_default(),
        scene: info.get("scene").cloned().unwrap_or_default(),
        input,
        frameskip: u("frameskip")?,
        hmax: u("hmax")?,
        env_action_dim: u("env_action_dim")?,
        proprio_dim: u("proprio_dim")?,
        config: info.get("config").cloned().unwrap_or_default(),
        seed: info.get("seed").and_then(|v| v.as_u64()).unwrap_or(0),
        training: info.get("training").cloned().unwrap_or_default(),
    };
    let (s_dim, a_dim) = (
        model.dynamics.config.state_dim(),
        model.dynamics.config.action_dim,
    );
    let g = state_spec.goal.len();
    let head_in = 2 * s_dim + g + a_dim + meta.hmax;
    if meta.frameskip == 0
        || meta.hmax == 0
        || a_dim != meta.frameskip * meta.env_action_dim
        || model.heads.config.input_dim() != head_in
        || state_head.config.input_dim() != s_dim + g
        || state_head.channels().len() != state_spec.dynamic.len()
    {
        return Err(err(
            "metadata: the heads' and dynamics' shapes do not match the recorded dimensions".into(),
        ));
    }
    Ok((model, state_head, state_spec, meta))
}
