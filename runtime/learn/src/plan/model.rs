//! [`PlanWorld`] over a learned model: the dynamics roll the candidates out from the current
//! history, the event heads predict the terminal events, laid out in the verifier's schema.
//!
//! **Actions.** CEM works in normalised units: the dynamics' own action statistics
//! (`a_raw = μ_a + σ_a ⊙ a`), as DINO-WM plans in z-scored action space. The raw actions are
//! clipped to the environment's bounds before the rollout (`bounds`, default [−1, 1]): the
//! model imagines what the environment would execute (DINO-WM leaves them unclipped in
//! imagination; both objectives of a matched pair see the same rule).
//!
//! **Head inputs.** The event head's input row is its declared blocks in order
//! ([`crate::heads::InputBlock`]), each filled by name ([`block_source`]): the imagined
//! terminal state (`terminal`, `z_terminal`, `zhat`), the current state (`current`,
//! `z_current`, `z_t`, `start`), the history (`history`), the normalised action window
//! (`actions`), the goal's state (`goal`, `z_goal`), or a constant vector given by the caller
//! (`extra` blocks, e.g. goal parameters). Unknown block names are an error when the world
//! is built, not at planning time.
//!
//! **Channels.** Each head channel is matched to the schema channel of the same name; schema
//! channels the head does not predict are NaN (the verifier reads them as unknown), and the
//! schema's `uncertainty` channel, unless the head predicts it, is the ensemble
//! disagreement U.

use super::{Evaluation, EventBatch, PlanWorld};
use crate::dynamics::{Dynamics, RolloutWorkspace};
use crate::heads::EventHead;
use crate::nn::Matrix;

/// Where a head input block's values come from.
#[derive(Clone, Debug, PartialEq)]
pub enum BlockSource {
    Terminal,
    Current,
    History,
    Actions,
    Goal,
    Extra(Vec<f32>),
}

/// The source of a block by its name (None: unknown).
pub fn block_source(name: &str) -> Option<BlockSource> {
    Some(match name {
        "terminal" | "z_terminal" | "zhat" | "z_hat" | "imagined" => BlockSource::Terminal,
        "current" | "z_current" | "z_t" | "start" | "z0" => BlockSource::Current,
        "history" | "z_history" => BlockSource::History,
        "actions" | "action" | "action_window" => BlockSource::Actions,
        "goal" | "z_goal" | "goal_state" => BlockSource::Goal,
        _ => return None,
    })
}

/// Why a model cannot plan for a schema.
#[derive(Clone, Debug, PartialEq)]
pub enum ModelWorldError {
    UnknownBlock(String),
    BlockSize {
        name: String,
        want: usize,
        have: usize,
    },
    NoChannelInSchema(String),
}

impl std::fmt::Display for ModelWorldError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            ModelWorldError::UnknownBlock(n) => {
                write!(
                    f,
                    "the event head reads an input block `{n}` the planner cannot fill"
                )
            }
            ModelWorldError::BlockSize { name, want, have } => write!(
                f,
                "the event head's block `{name}` has {want} values, the planner has {have}"
            ),
            ModelWorldError::NoChannelInSchema(c) => write!(
                f,
                "the event head predicts `{c}`, which this spec's event schema does not have \
                 (a model of another spec)"
            ),
        }
    }
}

impl std::error::Error for ModelWorldError {}

/// The learned world a planner plans in.
pub struct ModelWorld<'m> {
    pub dynamics: &'m Dynamics,
    pub heads: Option<&'m EventHead>,
    /// The last `k` states, `k × S`.
    pub history: Vec<f32>,
    pub goal: Option<Vec<f32>>,
    /// Raw action bounds (None: unclipped).
    pub bounds: Option<(f32, f32)>,
    sources: Vec<BlockSource>,
    /// Head channel j → schema channel.
    channel_map: Vec<usize>,
    schema_len: usize,
    uncertainty: Option<usize>,
    ws: RolloutWorkspace,
    raw: Vec<f32>,
    /// Wall time in the dynamics rollout and in the event heads (for the plan's profile).
    pub rollout_time: std::time::Duration,
    pub head_time: std::time::Duration,
}

impl<'m> ModelWorld<'m> {
    /// `schema`: the verifier's channel names in order (empty with no heads).
    /// `extra`: values of caller-filled blocks by name.
    pub fn new(
        dynamics: &'m Dynamics,
        heads: Option<&'m EventHead>,
        schema: &[String],
        extra: &[(String, Vec<f32>)],
    ) -> Result<ModelWorld<'m>, ModelWorldError> {
        let mut sources = Vec::new();
        let mut channel_map = Vec::new();
        if let Some(h) = heads {
            for b in &h.config.inputs {
                let src = match extra.iter().find(|(n, _)| *n == b.name) {
                    Some((_, v)) => BlockSource::Extra(v.clone()),
                    None => block_source(&b.name)
                        .ok_or_else(|| ModelWorldError::UnknownBlock(b.name.clone()))?,
                };
                sources.push(src);
            }
            for c in h.channels() {
                let i = schema
                    .iter()
                    .position(|s| *s == c.name)
                    .ok_or_else(|| ModelWorldError::NoChannelInSchema(c.name.clone()))?;
                channel_map.push(i);
            }
        }
        let uncertainty = schema
            .iter()
            .position(|s| s == "uncertainty")
            .filter(|u| heads.is_some() && !channel_map.contains(u));
        Ok(ModelWorld {
            dynamics,
            heads,
            history: Vec::new(),
            goal: None,
            bounds: Some((-1.0, 1.0)),
            sources,
            channel_map,
            schema_len: if heads.is_some() { schema.len() } else { 0 },
            uncertainty,
            ws: RolloutWorkspace::default(),
            raw: Vec::new(),
            rollout_time: std::time::Duration::ZERO,
            head_time: std::time::Duration::ZERO,
        })
    }

    fn state_dim(&self) -> usize {
        self.dynamics.config.state_dim()
    }

    /// Checks that every block has the size the head declares (call after setting the
    /// history and goal).
    pub fn check_blocks(&self, h: usize) -> Result<(), ModelWorldError> {
        let Some(head) = self.heads else {
            return Ok(());
        };
        let s = self.state_dim();
        let k = self.dynamics.config.history;
        for (b, src) in head.config.inputs.iter().zip(&self.sources) {
            let have = match src {
                BlockSource::Terminal | BlockSource::Current => s,
                BlockSource::History => k * s,
                BlockSource::Actions => h * self.action_dim(),
                BlockSource::Goal => self.goal.as_ref().map_or(0, |g| g.len()),
                BlockSource::Extra(v) => v.len(),
            };
            if have != b.dim {
                return Err(ModelWorldError::BlockSize {
                    name: b.name.clone(),
                    want: b.dim,
                    have,
                });
            }
        }
        Ok(())
    }

    /// Normalised actions to the raw (clipped) actions the dynamics read.
    pub fn to_raw(&self, actions: &[f32], out: &mut Vec<f32>) {
        let an = &self.dynamics.action_norm;
        let a = self.action_dim();
        out.clear();
        out.extend(actions.iter().enumerate().map(|(i, v)| {
            let r = an.mean[i % a] + an.std[i % a] * v;
            match self.bounds {
                Some((lo, hi)) => r.clamp(lo, hi),
                None => r,
            }
        }));
    }

    /// Raw actions to normalised units.
    pub fn to_normalised(&self, raw: &[f32]) -> Vec<f32> {
        let an = &self.dynamics.action_norm;
        let a = self.action_dim();
        raw.iter()
            .enumerate()
            .map(|(i, r)| (r - an.mean[i % a]) / an.std[i % a])
            .collect()
    }

    fn head_rows(&self, terminal: &[f32], actions: &[f32], b: usize, h: usize) -> Matrix {
        let head = self.heads.expect("head rows without heads");
        let s = self.state_dim();
        let k = self.dynamics.config.history;
        let a = self.action_dim();
        let dim = head.config.input_dim();
        let mut m = Matrix::zeros(b, dim);
        let cur = &self.history[(k - 1) * s..k * s];
        for i in 0..b {
            let row = m.row_mut(i);
            let mut o = 0;
            for src in &self.sources {
                let vals: &[f32] = match src {
                    BlockSource::Terminal => &terminal[i * s..(i + 1) * s],
                    BlockSource::Current => cur,
                    BlockSource::History => &self.history,
                    BlockSource::Actions => &actions[i * h * a..(i + 1) * h * a],
                    BlockSource::Goal => self.goal.as_deref().unwrap_or(&[]),
                    BlockSource::Extra(v) => v,
                };
                row[o..o + vals.len()].copy_from_slice(vals);
                o += vals.len();
            }
        }
        m
    }
}

impl PlanWorld for ModelWorld<'_> {
    fn action_dim(&self) -> usize {
        self.dynamics.config.action_dim
    }

    fn evaluate(&mut self, actions: &[f32], b: usize, h: usize, out: &mut Evaluation) {
        let s = self.state_dim();
        let t0 = std::time::Instant::now();
        let mut raw = std::mem::take(&mut self.raw);
        self.to_raw(actions, &mut raw);
        let states = self
            .dynamics
            .rollout(&self.history, &raw, b, h, &mut self.ws);
        self.raw = raw;
        self.rollout_time += t0.elapsed();
        out.set_terminals(&states, b, h, s);
        let c = self.schema_len;
        out.events = EventBatch {
            lanes: b,
            channels: c,
            values: std::mem::take(&mut out.events.values),
        };
        out.events.values.clear();
        out.events.values.resize(b * c, f64::NAN);
        if let Some(head) = self.heads {
            let t1 = std::time::Instant::now();
            let rows = self.head_rows(&out.terminal, actions, b, h);
            let p = head.predict(&rows);
            for (j, &sc) in self.channel_map.iter().enumerate() {
                for i in 0..b {
                    out.events.values[sc * b + i] = p.values.get(i, j) as f64;
                }
            }
            if let Some(u) = self.uncertainty {
                for i in 0..b {
                    out.events.values[u * b + i] = p.uncertainty[i] as f64;
                }
            }
            self.head_time += t1.elapsed();
        }
    }
}
