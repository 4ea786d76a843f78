//! The learned world a planner plans in: a [`SpecModel`]'s dynamics rolled out from an
//! encoded history, the imagined terminal states, and the events the verifier reads — from
//! the event heads, or, for another spec of the model's scene (heads that do not match its
//! schema), from the state head's decoded states labelled by the spec's compiled verifier.

use super::{Evaluation, EventBatch, PlanWorld};
use crate::dynamics::RolloutWorkspace;
use crate::spec_model::SpecModel;
use evwm_stdlib::world::WorldState;
use evwm_verify::Verifier;

/// One planning start: the model, the encoded history (`k × S`), the current state (`S`) and
/// the goal inputs. Candidates are normalised actions ([`SpecModel::normalise_actions`]).
pub struct SpecWorld<'m> {
    pub model: &'m SpecModel,
    pub history: Vec<f32>,
    pub now: Vec<f32>,
    pub goal: Vec<f32>,
    /// Whether [`PlanWorld::evaluate`] predicts events (the feature objective needs none).
    pub events: bool,
    ws: RolloutWorkspace,
    raw: Vec<f32>,
}

impl<'m> SpecWorld<'m> {
    pub fn new(
        model: &'m SpecModel,
        history: Vec<f32>,
        now: Vec<f32>,
        goal: Vec<f32>,
        events: bool,
    ) -> SpecWorld<'m> {
        SpecWorld {
            model,
            history,
            now,
            goal,
            events,
            ws: RolloutWorkspace::default(),
            raw: Vec::new(),
        }
    }
}

impl PlanWorld for SpecWorld<'_> {
    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }
    fn evaluate(&mut self, actions: &[f32], b: usize, h: usize, out: &mut Evaluation) {
        let s = self.model.state_dim();
        let mut raw = std::mem::take(&mut self.raw);
        self.model.raw_actions(actions, &mut raw);
        let preds = self.model.rollout(&self.history, &raw, b, h, &mut self.ws);
        out.set_terminals(&preds, b, h, s);
        out.events = EventBatch::default();
        if self.events {
            let hh = h.min(self.model.hmax());
            out.events = if self.model.heads_valid {
                self.model
                    .predict_events(&self.now, &preds, &raw, b, h, hh, &self.goal)
                    .unwrap_or_default()
            } else {
                // another spec of the scene: decode the states, let the verifier label them
                let v = &self.model.binding.verifier;
                let s0 = self.model.decode_states(&self.now, 1, &self.goal).remove(0);
                let sts = self.model.decode_states(&out.terminal, b, &self.goal);
                labels_batch(v, &s0, &sts)
            };
        }
        self.raw = raw;
    }
}

/// The compiled verifier's labels of `sts` from `s0`, as an event batch (channel-major).
pub fn labels_batch(v: &Verifier, s0: &WorldState, sts: &[WorldState]) -> EventBatch {
    let n = sts.len();
    let c = v.schema().len();
    let mut ev = EventBatch {
        lanes: n,
        channels: c,
        values: vec![f64::NAN; n * c],
    };
    for (i, st) in sts.iter().enumerate() {
        for (j, x) in v.labels(s0, st).into_iter().enumerate() {
            ev.values[j * n + i] = x;
        }
    }
    ev
}
