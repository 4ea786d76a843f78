//! The planning objectives, lower is better.
//!
//! - **Feature** (DINO-WM's baseline): `C_feature = mean_j (ẑ_j − z_g,j)² + α · mean_k
//!   ((p̂_k − p_g,k) / σ_k)²` over the terminal state's `latent_dim` features and its
//!   proprioception (DINO-WM's `objective_fn_last`: the MSE of the last predicted frame to the
//!   goal's, visual plus `alpha` times proprio; `α = 0` for PointMaze, 1 for Wall-Single).
//!   DINO-WM compares normalised proprioception; `σ_k` (the caller's, usually the dynamics'
//!   state statistics) plays that part here.
//! - **EV-WM**: `J = w_f · C_feature − S`, where `S = S_task + λ_s S_sem + λ_p S_phys − λ_u U`
//!   is the verifier's total score of the candidate's predicted events
//!   ([`EventScorer::totals`]; weights from the spec's `(:verifier ...)`). With no goal
//!   features (a goal that is a predicate, not an image) `C_feature` is 0 and `J = −S`.
//! - **Verifier** alone: `J = −S` (the oracle's objective on true states; EV-WM with
//!   `w_f = 0`).

use super::{Evaluation, EventBatch};
use std::time::{Duration, Instant};

/// Scores event vectors: the verifier's total S per lane.
pub trait EventScorer {
    fn totals(&self, events: &EventBatch, out: &mut Vec<f64>);
}

impl EventScorer for evwm_verify::Verifier {
    fn totals(&self, events: &EventBatch, out: &mut Vec<f64>) {
        let mut scores = Vec::with_capacity(events.lanes);
        self.score_events(events, &mut scores);
        out.clear();
        out.extend(scores.iter().map(|s| s.total));
    }
}

/// Which cost the planner minimises.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ObjectiveKind {
    /// `C_feature` only (DINO-WM).
    Feature,
    /// `w_f · C_feature − S` (EV-WM).
    EvWm { w_f: f64 },
    /// `−S` only.
    Verifier,
}

impl ObjectiveKind {
    pub fn uses_verifier(self) -> bool {
        !matches!(self, ObjectiveKind::Feature)
    }
}

/// The goal a feature cost compares with.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureGoal {
    /// The goal's state: `latent_dim` features then the proprioception.
    pub state: Vec<f32>,
    pub latent_dim: usize,
    /// Weight of the proprioceptive term (DINO-WM's `alpha`).
    pub alpha: f64,
    /// Per proprioceptive value, the scale it is divided by (`σ_k`); empty = 1.
    pub proprio_scale: Vec<f32>,
}

impl FeatureGoal {
    /// `C_feature` of one terminal state.
    pub fn cost(&self, terminal: &[f32]) -> f64 {
        let d = self.latent_dim.min(terminal.len()).min(self.state.len());
        let mut vis = 0.0f64;
        for j in 0..d {
            let e = (terminal[j] - self.state[j]) as f64;
            vis += e * e;
        }
        let vis = if d > 0 { vis / d as f64 } else { 0.0 };
        if self.alpha == 0.0 {
            return vis;
        }
        let n = terminal.len().min(self.state.len());
        let mut pro = 0.0f64;
        for j in d..n {
            let s = self.proprio_scale.get(j - d).copied().unwrap_or(1.0) as f64;
            let e = (terminal[j] - self.state[j]) as f64 / s;
            pro += e * e;
        }
        let pro = if n > d { pro / (n - d) as f64 } else { 0.0 };
        vis + self.alpha * pro
    }
}

/// The objective: a kind, the goal features (if any) and the scorer's time.
pub struct Objective<'a> {
    pub kind: ObjectiveKind,
    pub goal: Option<FeatureGoal>,
    pub scorer: Option<&'a dyn EventScorer>,
    /// Wall time spent in the scorer (the verifier's share of a plan).
    pub scoring_time: Duration,
    totals: Vec<f64>,
}

/// Why an objective cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum ObjectiveError {
    /// The feature baseline needs goal features (a goal image); a predicate goal has none.
    NoGoalFeatures,
    /// EV-WM and the verifier objective need a scorer.
    NoScorer,
}

impl std::fmt::Display for ObjectiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            ObjectiveError::NoGoalFeatures => f.write_str(
                "the feature objective needs goal features (a goal observation); this goal has \
                 none: plan with the verifier (EV-WM with w_f = 0)",
            ),
            ObjectiveError::NoScorer => f.write_str("this objective needs the verifier"),
        }
    }
}

impl std::error::Error for ObjectiveError {}

impl<'a> Objective<'a> {
    pub fn new(
        kind: ObjectiveKind,
        goal: Option<FeatureGoal>,
        scorer: Option<&'a dyn EventScorer>,
    ) -> Result<Objective<'a>, ObjectiveError> {
        if kind == ObjectiveKind::Feature && goal.is_none() {
            return Err(ObjectiveError::NoGoalFeatures);
        }
        if kind.uses_verifier() && scorer.is_none() {
            return Err(ObjectiveError::NoScorer);
        }
        Ok(Objective {
            kind,
            goal,
            scorer,
            scoring_time: Duration::ZERO,
            totals: Vec::new(),
        })
    }

    /// The feature cost of every lane (0 without goal features).
    pub fn feature_costs(&self, ev: &Evaluation, out: &mut Vec<f64>) {
        out.clear();
        for i in 0..ev.lanes {
            out.push(match &self.goal {
                Some(g) if ev.state_dim > 0 => g.cost(ev.terminal(i)),
                _ => 0.0,
            });
        }
    }

    /// The verifier's S of every lane (timed).
    pub fn scores(&mut self, ev: &Evaluation, out: &mut Vec<f64>) {
        let t = Instant::now();
        match self.scorer {
            Some(s) => s.totals(&ev.events, out),
            None => {
                out.clear();
                out.resize(ev.lanes, 0.0);
            }
        }
        self.scoring_time += t.elapsed();
    }

    /// `J` of every lane into `out`; non-finite costs become +∞ (never an elite).
    pub fn costs(&mut self, ev: &Evaluation, out: &mut Vec<f64>) {
        match self.kind {
            ObjectiveKind::Feature => self.feature_costs(ev, out),
            ObjectiveKind::EvWm { w_f } => {
                let mut s = std::mem::take(&mut self.totals);
                self.scores(ev, &mut s);
                if w_f != 0.0 {
                    self.feature_costs(ev, out);
                } else {
                    out.clear();
                    out.resize(ev.lanes, 0.0);
                }
                for (c, s) in out.iter_mut().zip(&s) {
                    *c = w_f * *c - s;
                }
                self.totals = s;
            }
            ObjectiveKind::Verifier => {
                self.scores(ev, out);
                for c in out.iter_mut() {
                    *c = -*c;
                }
            }
        }
        for c in out.iter_mut() {
            if !c.is_finite() {
                *c = f64::INFINITY;
            }
        }
    }

    /// The last S of every lane computed by [`Objective::costs`] (EV-WM only).
    pub fn last_scores(&self) -> &[f64] {
        &self.totals
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use evwm_verify::{Profile, Verifier};

    const POINTMAZE: &str = include_str!("../../../../specs/navigation/pointmaze_umaze.bddl");

    fn eval(terminal: Vec<f32>, state_dim: usize, events: EventBatch) -> Evaluation {
        Evaluation {
            lanes: terminal.len() / state_dim,
            state_dim,
            terminal,
            events,
        }
    }

    #[test]
    fn feature_cost_is_the_mse_plus_alpha_proprio() {
        // latent (1, 2) vs goal (0, 0): (1 + 4) / 2 = 2.5; proprio (3) vs 1 scaled by 2:
        // ((3 − 1)/2)² = 1; α = 0.5 → 2.5 + 0.5 = 3.0.
        let g = FeatureGoal {
            state: vec![0.0, 0.0, 1.0],
            latent_dim: 2,
            alpha: 0.5,
            proprio_scale: vec![2.0],
        };
        assert!((g.cost(&[1.0, 2.0, 3.0]) - 3.0).abs() < 1e-12);
        let g0 = FeatureGoal { alpha: 0.0, ..g };
        assert!((g0.cost(&[1.0, 2.0, 3.0]) - 2.5).abs() < 1e-12);
        let mut obj = Objective::new(ObjectiveKind::Feature, Some(g0), None).unwrap();
        let ev = eval(vec![1.0, 2.0, 3.0, 0.0, 0.0, 9.0], 3, EventBatch::default());
        let mut c = Vec::new();
        obj.costs(&ev, &mut c);
        assert_eq!(c.len(), 2);
        assert!((c[0] - 2.5).abs() < 1e-12 && c[1] == 0.0);
    }

    /// The PointMaze verifier's S by hand: S_task = 0.45 s + 0.35 ρ + 0.20 exp(−d/d_max),
    /// S_sem = 1 − |s − subgoal|, S_phys = 0.5 + 0.5 tanh(m/τ_g) of the goal margins,
    /// S = S_task + 0.5 S_sem + 0.25 S_phys − 0.1 U.
    fn by_hand(v: &Verifier, ev: &[f64]) -> f64 {
        let sch = v.schema();
        let at = |n: &str| ev[sch.index(n).unwrap_or_else(|| panic!("no channel {n}"))];
        let s = at("success");
        let sub = at("subgoal[0]");
        let rho = at("progress(point_mass_1, goal_1)");
        let d = at("dist(point_mass_1, goal_1)");
        let u = at("uncertainty");
        let task = 0.45 * s + 0.35 * rho + 0.20 * (-d / 1.0).exp();
        let sem = 1.0 - (s - sub).abs();
        let margins: Vec<f64> = sch
            .channels
            .iter()
            .enumerate()
            .filter(|(_, c)| c.name.starts_with("margin("))
            .map(|(i, _)| 0.5 + 0.5 * (ev[i] / 0.5).tanh())
            .collect();
        let phys = margins.iter().sum::<f64>() / margins.len() as f64;
        task + 0.5 * sem + 0.25 * phys - 0.1 * u
    }

    #[test]
    fn evwm_objective_is_wf_feature_minus_the_verifier_score() {
        let v = Verifier::from_spec(POINTMAZE, Profile::Libero).unwrap();
        let sch = v.schema();
        let n = sch.len();
        // two candidates: near the goal and far from it
        let mut lanes = vec![vec![0.0f64; n], vec![0.0f64; n]];
        for (lane, (s, d, rho, u)) in [(0.9, 0.2, 0.6, 0.05), (0.1, 2.0, -0.3, 0.2)]
            .into_iter()
            .enumerate()
        {
            for (i, c) in sch.channels.iter().enumerate() {
                lanes[lane][i] = match c.name.as_str() {
                    "success" => s,
                    "uncertainty" => u,
                    x if x.starts_with("dist(") => d,
                    x if x.starts_with("progress(") => rho,
                    x if x.starts_with("margin(") => 0.5 - d,
                    x if x.starts_with("subgoal[") => s,
                    _ => 0.5,
                };
            }
        }
        let events = EventBatch {
            lanes: 2,
            channels: n,
            values: (0..n).flat_map(|c| [lanes[0][c], lanes[1][c]]).collect(),
        };
        let goal = FeatureGoal {
            state: vec![0.0, 0.0],
            latent_dim: 2,
            alpha: 0.0,
            proprio_scale: vec![],
        };
        // terminal features: C = (1 + 1)/2 = 1 and (4 + 0)/2 = 2
        let ev = eval(vec![1.0, -1.0, 2.0, 0.0], 2, events);
        for w_f in [0.0, 1.0, 10.0] {
            let mut obj =
                Objective::new(ObjectiveKind::EvWm { w_f }, Some(goal.clone()), Some(&v)).unwrap();
            let mut c = Vec::new();
            obj.costs(&ev, &mut c);
            for (lane, cf) in [1.0, 2.0].into_iter().enumerate() {
                let want = w_f * cf - by_hand(&v, &lanes[lane]);
                assert!(
                    (c[lane] - want).abs() < 1e-9,
                    "w_f {w_f} lane {lane}: {} vs {want}",
                    c[lane]
                );
            }
            assert!(c[0] < c[1] || w_f > 0.0);
        }
        let mut obj = Objective::new(ObjectiveKind::Verifier, None, Some(&v)).unwrap();
        let mut c = Vec::new();
        obj.costs(&ev, &mut c);
        assert!((c[0] + by_hand(&v, &lanes[0])).abs() < 1e-9);
    }

    #[test]
    fn a_feature_objective_without_goal_features_is_refused() {
        assert_eq!(
            Objective::new(ObjectiveKind::Feature, None, None).err(),
            Some(ObjectiveError::NoGoalFeatures)
        );
        assert_eq!(
            Objective::new(ObjectiveKind::EvWm { w_f: 1.0 }, None, None).err(),
            Some(ObjectiveError::NoScorer)
        );
    }
}
