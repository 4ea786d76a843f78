//! Planning in the learned feature space: CEM scored by a feature cost, by the verifier, or
//! by both (the EV-WM paper, Sections 3 and 4.4; DINO-WM's planner as the baseline).
//!
//! The pieces, each usable alone:
//!
//! - [`PlanWorld`] — what a planner asks of the world it plans in: roll out `b` candidate
//!   action sequences (normalised units) and return, per candidate, the imagined terminal
//!   state and the event vector the verifier reads. [`model::ModelWorld`] implements it over
//!   a learned [`crate::model::WorldModel`] (dynamics rollout + event heads); the CLI's oracle
//!   implements it over cloned simulator states labelled by the compiled verifier.
//!   [`spec_world::SpecWorld`] implements it over a spec-bound [`crate::spec_model::SpecModel`]
//!   (the event heads, or the state head's decoded states labelled by the verifier).
//! - [`objective`] — the costs: DINO-WM's feature cost `C_feature` (MSE of the terminal
//!   features to the goal's, plus `α`· the proprioceptive MSE) and EV-WM's
//!   `J = w_f·C_feature − S`, where `S` is the verifier's total score of the events
//!   ([`objective::EventScorer`], implemented by [`evwm_verify::Verifier`]). The planner
//!   never computes success or a score itself.
//! - [`cem`] — the cross-entropy method with DINO-WM's defaults (300 samples, 30 elites,
//!   μ₀ = 0, σ₀ = 1, sample 0 = μ, elite mean and unbiased std refit, 10 iterations, horizon
//!   5), seeded; initialisation from a retrieved action sequence with a small σ₀
//!   ("conservative" CEM, [`cem::Init::around`], [`retrieval`]); an archive of the early
//!   iterations' best candidates re-ranked at the end ([`cem::Archive`]).
//! - [`mpc`] — the receding-horizon loop: plan, execute the whole plan (or its first steps),
//!   re-encode, replan, within a fixed environment-step budget.
//! - [`gate`] — the conservative hybrid gate: CEM's window replaces the demonstration's only
//!   when its verifier margin clears a threshold and its predicted uncertainty is low, with
//!   thresholds fitted on training windows.
//! - [`bench`] — statistics for tables (Wilson intervals, bootstrap intervals) and a timed
//!   plan on a PointMaze-sized model.

pub mod bench;
pub mod cem;
pub mod gate;
pub mod model;
pub mod mpc;
pub mod objective;
pub mod retrieval;
pub mod spec_world;

pub use evwm_verify::verifier::EventBatch;

/// The result of evaluating `b` candidates.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    /// Candidates evaluated.
    pub lanes: usize,
    /// Values per terminal state (0 when the world has none, as an oracle without features).
    pub state_dim: usize,
    /// `lanes × state_dim`: each candidate's imagined (or true) terminal state — latent
    /// features followed by proprioception, as [`crate::dynamics`] lays a state out.
    pub terminal: Vec<f32>,
    /// The event vector of each candidate's terminal state, in the verifier's schema order
    /// (channel-major). Empty (`channels == 0`) when the world predicts no events.
    pub events: EventBatch,
}

impl Evaluation {
    /// Takes each of `b` candidates' last state from `states`, a rollout's `b × h` states of
    /// `s` values each (candidate-major), as the terminal states.
    pub fn set_terminals(&mut self, states: &[f32], b: usize, h: usize, s: usize) {
        self.lanes = b;
        self.state_dim = s;
        self.terminal.clear();
        for i in 0..b {
            self.terminal
                .extend_from_slice(&states[(i * h + h - 1) * s..(i * h + h) * s]);
        }
    }
    pub fn terminal(&self, lane: usize) -> &[f32] {
        &self.terminal[lane * self.state_dim..(lane + 1) * self.state_dim]
    }
}

/// What a planner asks of the world it plans in.
pub trait PlanWorld {
    /// Normalised action values per model step (`frameskip` environment actions, z-scored).
    fn action_dim(&self) -> usize;
    /// Evaluate `b` candidates of `h` model steps: `actions` is `b × h × action_dim`
    /// normalised values; fills `out` (reusing its buffers).
    fn evaluate(&mut self, actions: &[f32], b: usize, h: usize, out: &mut Evaluation);
}
