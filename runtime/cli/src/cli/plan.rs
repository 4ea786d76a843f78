//! `evwm plan`: one simulated episode driven by a planner in the learned feature space
//! (`evwm_learn::plan`), recorded to MCAP and checked by the compiled verifier, as `evwm run`.
//!
//! Planners (the matched rows of the paper's tables: same model, horizon, samples and action
//! parameterisation; only the scoring differs):
//! - `feature`: DINO-WM's CEM on `C_feature` (the terminal features' MSE to the goal
//!   observation's, plus α · the proprioceptive MSE);
//! - `evwm`: CEM on `J = w_f · C_feature − S`, S the verifier's score of the predicted events
//!   (the learned heads; for another spec of the same scene, the state head's decoded states
//!   labelled by the verifier);
//! - `hybrid`: EV-WM's CEM window against a demonstration window (the scripted expert with
//!   action noise, recorded from the current state before executing, as a demonstration
//!   replay is), through the conservative gate ([`evwm_learn::plan::gate`]);
//! - `oracle`: CEM over the true simulator (forked environments) scored by the compiled
//!   verifier on the true states: the ceiling, not deployable.
//!
//! The goal observation of the feature objective: the simulator is forked at the start and
//! driven by the scripted expert onto the goal (privileged, as DINO-WM sets the simulator to
//! the goal state to render it); the frame nearest the goal is rendered and encoded. Its
//! distance to the goal is reported (`goal_image_error`).

use super::{load_domains, read_source, JudgeArgs, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_learn::data::TaskBinding;
use evwm_learn::plan::cem::{self, Archive, CemConfig, Init};
use evwm_learn::plan::gate::{Candidates, Choice, Gate, TrainingWindow};
use evwm_learn::plan::mpc::{self, MpcConfig, Plant};
use evwm_learn::plan::objective::{FeatureGoal, Objective, ObjectiveKind};
use evwm_learn::plan::retrieval::Retrieval;
use evwm_learn::plan::spec_world::{labels_batch, SpecWorld};
use evwm_learn::plan::{Evaluation, PlanWorld};
use evwm_learn::rng::{derive_seed, Rng};
use evwm_learn::spec_model::SpecModel;
use evwm_logs::check::{render, CheckOptions, Checker, Outcome};
use evwm_logs::record::LogInfo;
use evwm_sim::policy::{policy_seed, ScriptedExpert};
use evwm_sim::{Env, EnvOptions, GoalMode, TaskSpec};
use evwm_stdlib::state::Frame;
use evwm_stdlib::world::WorldState;
use evwm_verify::Verifier;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, ValueEnum)]
pub enum PlannerArg {
    /// DINO-WM's feature-only CEM.
    Feature,
    /// EV-WM: w_f · C_feature − S.
    Evwm,
    /// EV-WM's window or the demonstration's, through the conservative gate.
    Hybrid,
    /// CEM over the true simulator scored on true states (not deployable).
    Oracle,
}

impl PlannerArg {
    pub fn name(self) -> &'static str {
        match self {
            PlannerArg::Feature => "feature",
            PlannerArg::Evwm => "evwm",
            PlannerArg::Hybrid => "hybrid",
            PlannerArg::Oracle => "oracle",
        }
    }
    pub fn from_name(s: &str) -> Option<PlannerArg> {
        PlannerArg::value_variants()
            .iter()
            .copied()
            .find(|p| p.name() == s)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, ValueEnum)]
pub enum GoalArg {
    /// The state 25 random steps after the start (reachable in 25 steps).
    Dataset,
    /// Uniform over free space, independent of the start.
    RandomState,
    /// The state 50 random steps after the start (DINO-WM's goal H = 10).
    DatasetH10,
    /// A spec whose goal is a region (PointMaze): the start outside it, the goal marker (what
    /// a goal image shows) at the centre of its free part.
    Region,
}

impl GoalArg {
    pub const NAMES: [&'static str; 4] = ["dataset", "random-state", "dataset-h10", "region"];
    pub fn name(self) -> &'static str {
        match self {
            GoalArg::Dataset => "dataset",
            GoalArg::RandomState => "random-state",
            GoalArg::DatasetH10 => "dataset-h10",
            GoalArg::Region => "region",
        }
    }
    pub fn from_name(s: &str) -> Option<GoalArg> {
        GoalArg::value_variants()
            .iter()
            .copied()
            .find(|g| g.name() == s)
    }
    pub fn mode(self) -> GoalMode {
        match self {
            GoalArg::Dataset => GoalMode::Dataset,
            GoalArg::RandomState => GoalMode::RandomState,
            GoalArg::DatasetH10 => GoalMode::DatasetSteps(50),
            GoalArg::Region => GoalMode::Region,
        }
    }
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    Table,
    Json,
}

#[derive(clap::Args)]
pub struct Args {
    /// The task spec (PointMaze, Wall-Single, the tabletop: any simulated spec with a model).
    #[arg(value_name = "SPEC")]
    spec: PathBuf,
    /// The world model (`evwm train`).
    #[arg(long, value_name = "MODEL")]
    model: PathBuf,
    #[arg(long, value_enum, default_value_t = PlannerArg::Evwm)]
    planner: PlannerArg,
    #[arg(long, value_enum, default_value_t = GoalArg::Dataset)]
    goal: GoalArg,
    /// Episode seed (start and goal); CEM's seed derives from it.
    #[arg(long, default_value_t = 0, value_name = "N")]
    seed: u64,
    /// Environment steps (default 250: 10 replans of 25).
    #[arg(long, default_value_t = 250, value_name = "STEPS")]
    budget: usize,
    /// EV-WM's feature weight w_f.
    #[arg(long, default_value_t = 10.0, value_name = "W")]
    w_f: f64,
    /// Weight of the proprioceptive term of C_feature (default: 0 for PointMaze, 1 otherwise,
    /// DINO-WM's).
    #[arg(long, value_name = "ALPHA")]
    alpha: Option<f64>,
    /// CEM samples, elites, iterations, horizon.
    #[arg(long, default_value_t = 300)]
    samples: usize,
    #[arg(long, default_value_t = 30)]
    elites: usize,
    #[arg(long, default_value_t = 10)]
    iterations: usize,
    #[arg(long, default_value_t = 5)]
    horizon: usize,
    /// Archive validation: keep the best `keep` of the first `early` iterations and re-rank
    /// them with the model at the end (`early,keep`, e.g. `10,50`).
    #[arg(long, value_name = "EARLY,KEEP")]
    archive: Option<String>,
    /// Start as a window: this many environment steps before the noisy scripted expert first
    /// meets the goal on this seed (the tabletop's H = 20 windows: `--window 20 --budget 20`).
    #[arg(long, value_name = "STEPS")]
    window: Option<usize>,
    /// Retrieval initialisation: start every plan's CEM around the action window of the
    /// trajectory in this dataset (`evwm dataset` of the model's scene) whose encoded
    /// observation is nearest the current one (the paper's deformable protocol).
    #[arg(long, value_name = "DIR")]
    retrieval: Option<PathBuf>,
    /// σ₀ of the CEM started around a retrieved window (small: "conservative" CEM).
    #[arg(
        long,
        default_value_t = 0.1,
        value_name = "SIGMA",
        requires = "retrieval"
    )]
    retrieval_sigma: f32,
    /// Demo-local CEM (a sanity check, not deployable): start every plan's CEM around the
    /// scripted expert's noisy window from the current state (run on a fork of the simulator),
    /// with this σ₀.
    #[arg(long, value_name = "SIGMA", conflicts_with = "retrieval")]
    demo_sigma: Option<f32>,
    /// The hybrid gate's margin and uncertainty bound.
    #[arg(long, default_value_t = 0.05)]
    gate_margin: f64,
    #[arg(long, default_value_t = 0.2)]
    gate_max_u: f64,
    /// Where to write the episode's MCAP log (the plans go to LOG.plans.json beside it).
    #[arg(short, long, value_name = "LOG.mcap", default_value = "evwm-plan.mcap")]
    out: PathBuf,
    #[arg(short, long)]
    quiet: bool,
    #[arg(long, value_enum, default_value_t = OutFormat::Table)]
    format: OutFormat,
    /// Threads of the oracle's forked simulators (default: all CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    #[command(flatten)]
    judge: JudgeArgs,
}

/// Everything one episode needs besides its seed.
#[derive(Clone, Debug)]
pub struct Settings {
    pub planner: PlannerArg,
    pub cem: CemConfig,
    pub w_f: f64,
    pub alpha: Option<f64>,
    pub budget: usize,
    /// Model steps executed per plan (DINO-WM: the whole plan).
    pub execute: usize,
    pub archive: Option<Archive>,
    pub gate: Gate,
    /// Start the episode as a window: `lead` environment steps before the noisy scripted
    /// expert first meets the goal on this seed (the paper's tabletop H = 20 windows); the
    /// prefix is the expert's, recorded, and the budget counts from the window's start.
    pub window: Option<usize>,
    /// Retrieval initialisation: every plan starts CEM around the window of the dataset
    /// trajectory whose latent is nearest the current one, with σ₀ = `sigma0` ("conservative"
    /// CEM when small); None: μ₀ = 0 (or the previous plan's tail), σ₀ = `cem.sigma0`.
    pub retrieval: Option<Arc<RetrievalInit>>,
    /// Demo-local CEM (the paper's sanity check): every plan starts CEM around the scripted
    /// expert's noisy window from the current state (a fork of the simulator: privileged, not
    /// deployable), with this σ₀.
    pub demo_sigma: Option<f32>,
}

/// A retrieval table and the σ₀ of the CEM started around its windows.
#[derive(Debug)]
pub struct RetrievalInit {
    /// Shared between the rows of a bench that retrieve from the same dataset.
    pub table: Arc<Retrieval>,
    pub sigma0: f32,
}

impl RetrievalInit {
    /// The table of `dir` (an `evwm dataset` directory of the model's scene) for plans of
    /// `horizon` model steps.
    pub fn load(
        model: &SpecModel,
        dir: &Path,
        horizon: usize,
        sigma0: f32,
    ) -> Result<RetrievalInit, String> {
        let table = model.retrieval(dir, horizon).map_err(|e| e.to_string())?;
        RetrievalInit::new(Arc::new(table), sigma0)
    }
    pub fn new(table: Arc<Retrieval>, sigma0: f32) -> Result<RetrievalInit, String> {
        if !(sigma0.is_finite() && sigma0 > 0.0) {
            return Err(format!("the retrieval σ₀ is {sigma0}; it must be positive"));
        }
        Ok(RetrievalInit { table, sigma0 })
    }
}

/// One plan of an episode.
#[derive(Clone, Debug, Default)]
pub struct PlanRecord {
    pub replan: usize,
    pub env_step: usize,
    pub cost: f64,
    pub best_cost: f64,
    /// The verifier's S of the chosen window's predicted events (NaN for `feature`).
    pub score: f64,
    pub seconds: f64,
    pub scoring_seconds: f64,
    /// Hybrid: whether the CEM window was executed.
    pub cem_executed: Option<bool>,
    pub archive_pick: Option<usize>,
    /// Retrieval initialisation: the retrieved window's index in the table and its key's
    /// squared distance to the current latent.
    pub retrieved: Option<(usize, f32)>,
    /// Where CEM started: "zero", "tail" (the previous plan's unexecuted tail), "retrieval"
    /// or "demo".
    pub init: &'static str,
}

impl PlanRecord {
    fn to_json(&self) -> serde_json::Value {
        let f = |x: f64| {
            if x.is_finite() {
                serde_json::json!(x)
            } else {
                serde_json::Value::Null
            }
        };
        serde_json::json!({
            "replan": self.replan, "env_step": self.env_step, "cost": f(self.cost),
            "best_cost": f(self.best_cost), "score": f(self.score), "seconds": self.seconds,
            "scoring_seconds": self.scoring_seconds, "cem_executed": self.cem_executed,
            "archive_pick": self.archive_pick,
            "init": self.init,
            "retrieved": self.retrieved.map(|(i, d)| serde_json::json!({"window": i, "distance2": d})),
        })
    }
}

/// One episode's outcome.
#[derive(Clone, Debug, Default)]
pub struct EpisodeResult {
    pub seed: u64,
    pub success: bool,
    pub success_any_boundary: bool,
    pub final_distance: f64,
    pub goal_image_error: Option<f64>,
    pub replans: usize,
    pub env_steps: usize,
    pub plan_seconds: f64,
    pub scoring_seconds: f64,
    pub plans: Vec<PlanRecord>,
    pub frames: Vec<Frame>,
    /// The goal's verdict at each replanning boundary.
    pub boundaries: Vec<bool>,
}

impl EpisodeResult {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "seed": self.seed,
            "success": self.success,
            "success_any_boundary": self.success_any_boundary,
            "final_distance": if self.final_distance.is_finite() { serde_json::json!(self.final_distance) } else { serde_json::Value::Null },
            "goal_image_error": self.goal_image_error,
            "replans": self.replans,
            "env_steps": self.env_steps,
            "plan_seconds": self.plan_seconds,
            "scoring_seconds": self.scoring_seconds,
            "cem_executed": self.plans.iter().any(|p| p.cem_executed.is_some()).then(|| {
                self.plans.iter().filter(|p| p.cem_executed == Some(true)).count()
            }),
        })
    }
}

/// The spec, its task and the model, validated once.
pub struct Setup {
    pub binding: TaskBinding,
    pub model: SpecModel,
    pub task: TaskSpec,
    pub origin: String,
    pub text: String,
}

pub fn setup(
    spec: &Path,
    model: &Path,
    goal: GoalArg,
    judge: &JudgeArgs,
    color: bool,
) -> Result<Setup, String> {
    let src = read_source(&spec.to_path_buf())
        .map_err(|e| e.trim_start_matches("error: ").to_string())?;
    let (domains, bad) = load_domains(&judge.domains, color)
        .map_err(|_| "cannot read a --domain file".to_string())?;
    if bad {
        return Err("a --domain file has errors".into());
    }
    let binding = TaskBinding::from_spec(&src.text, &domains, judge.profile.profile())
        .map_err(|e| format!("`{}`: {e}", src.origin))?;
    // a model of another scene is refused here, before any planning
    let model = SpecModel::load_for(model, binding.clone(), true).map_err(|e| e.to_string())?;
    let task = TaskSpec::from_graph(
        binding.verifier.graph(),
        EnvOptions {
            goal_mode: goal.mode(),
            ..EnvOptions::default()
        },
    )
    .map_err(|e| format!("`{}`: {e}", src.origin))?;
    Ok(Setup {
        binding,
        model,
        task,
        origin: src.origin,
        text: src.text,
    })
}

fn channel(v: &Verifier, prefix: &str) -> Option<usize> {
    v.schema()
        .channels
        .iter()
        .position(|c| c.name.starts_with(prefix))
}

/// The goal's distance channel: a navigation goal's `dist(agent, goal)`, the rope's
/// `chamfer(rope, target)`.
fn distance_channel(v: &Verifier) -> Option<usize> {
    channel(v, "dist(").or_else(|| channel(v, "chamfer("))
}

/// The hybrid gate's inputs: the verifier's S of the CEM window's and the demonstration's
/// predicted events, and the CEM window's predicted uncertainty.
fn score_pair(
    w: &mut SpecWorld<'_>,
    obj: &mut Objective<'_>,
    v: &Verifier,
    cem: &[f32],
    demo: &[f32],
    horizon: usize,
) -> Candidates {
    let both = [cem, demo].concat();
    let mut ev = Evaluation::default();
    w.events = true;
    w.evaluate(&both, 2, horizon, &mut ev);
    let mut s = Vec::new();
    obj.scores(&ev, &mut s);
    let u = channel(v, "uncertainty").map_or(0.0, |c| ev.events.get(c, 0));
    Candidates {
        cem_score: s[0],
        demo_score: s[1],
        cem_uncertainty: u,
    }
}

/// The oracle's world: forked simulators stepped with the candidates' raw actions, labelled
/// by the compiled verifier on the true states.
struct OracleWorld<'a> {
    model: &'a SpecModel,
    env: &'a dyn Env,
    verifier: &'a Verifier,
    s0: WorldState,
}

impl PlanWorld for OracleWorld<'_> {
    fn action_dim(&self) -> usize {
        self.model.action_dim()
    }
    fn evaluate(&mut self, actions: &[f32], b: usize, h: usize, out: &mut Evaluation) {
        let mut raw = Vec::new();
        self.model.raw_actions(actions, &mut raw);
        let (a, ea) = (self.model.action_dim(), self.model.meta.env_action_dim);
        let mut forks: Vec<Box<dyn Env>> = (0..b).map(|_| self.env.fork()).collect();
        let v = self.verifier;
        let finals: Vec<WorldState> = forks
            .par_iter_mut()
            .enumerate()
            .map(|(i, e)| {
                let mut last = None;
                for step in raw[i * h * a..(i + 1) * h * a].chunks_exact(ea) {
                    let act: Vec<f64> = step.iter().map(|&x| x as f64).collect();
                    last = Some(e.step(&act));
                }
                match last {
                    Some(f) => v.state(&f),
                    None => self.s0.clone(),
                }
            })
            .collect();
        out.lanes = b;
        out.state_dim = 0;
        out.terminal.clear();
        out.events = labels_batch(v, &self.s0, &finals);
    }
}

/// The episode an MPC loop drives.
struct Run<'a> {
    setup: &'a Setup,
    settings: &'a Settings,
    seed: u64,
    env: Box<dyn Env>,
    frames: Vec<Frame>,
    /// Encoded states at model-step boundaries.
    boundary: Vec<Vec<f32>>,
    goal_vec: Vec<f32>,
    goal_state: Option<FeatureGoal>,
    plans: Vec<PlanRecord>,
    env_steps: usize,
    /// The last hybrid decision's inputs and both windows (for fitting the gate).
    last_candidates: Option<(Candidates, Vec<f32>, Vec<f32>)>,
}

impl<'a> Run<'a> {
    /// An episode at its start: frame 0 encoded, then the window's prefix when
    /// `settings.window` asks for one.
    fn start(
        setup: &'a Setup,
        settings: &'a Settings,
        seed: u64,
        env: Box<dyn Env>,
        first: Frame,
        goal_state: Option<FeatureGoal>,
    ) -> Run<'a> {
        let mut run = Run {
            setup,
            settings,
            seed,
            env,
            goal_vec: setup.model.goal_from_frame(&first),
            frames: vec![first],
            boundary: Vec::new(),
            goal_state,
            plans: Vec::new(),
            env_steps: 0,
            last_candidates: None,
        };
        let z0 = run.encode_now();
        run.boundary.push(z0);
        if let Some(lead) = settings.window {
            run.window_prefix(lead);
        }
        run
    }

    /// Replays the noisy expert up to the window's start (`lead` steps before it first meets
    /// the goal on a fork; when it never does, `lead` steps before its plan's end), recording
    /// the frames and encoding the model-step boundaries that end at the start.
    fn window_prefix(&mut self, lead: usize) {
        let mut probe = self.env.fork();
        let mut expert = ScriptedExpert::new(probe.default_noise());
        expert.reset(policy_seed(self.seed));
        let steps = probe.default_steps();
        let mut actions = Vec::new();
        let mut first = None;
        for t in 0..steps {
            let a = expert.act(probe.as_mut());
            let f = probe.step(&a);
            actions.push(a);
            if self.holds_at(&f) {
                first = Some(t + 1);
                break;
            }
        }
        let start = first.unwrap_or(steps).saturating_sub(lead);
        let fs = self.setup.model.frameskip();
        self.boundary.clear();
        if start % fs == 0 {
            let z = self.encode_now();
            self.boundary.push(z);
        }
        for (j, a) in actions[..start].iter().enumerate() {
            self.frames.push(self.env.step(a));
            if (start - (j + 1)) % fs == 0 {
                let z = self.encode_now();
                self.boundary.push(z);
            }
        }
    }

    /// Executes `plan` (normalised) on a fork of the environment for at most `limit`
    /// environment steps and says whether the goal then holds (fitting the gate: training
    /// windows only).
    fn succeeds_on_fork(&self, plan: &[f32], limit: usize) -> bool {
        let m = &self.setup.model;
        let (a, ea) = (m.action_dim(), m.meta.env_action_dim);
        let mut raw = Vec::new();
        m.raw_actions(plan, &mut raw);
        let mut e = self.env.fork();
        let mut last = None;
        for step in raw
            .chunks_exact(ea)
            .take(limit.min(plan.len() / a * m.frameskip()))
        {
            let act: Vec<f64> = step.iter().map(|&x| x as f64).collect();
            last = Some(e.step(&act));
        }
        last.is_some_and(|f| self.holds_at(&f))
    }

    /// Whether the compiled goal holds at `frame` of this episode (its events labelled from
    /// the episode's first frame).
    fn holds_at(&self, frame: &Frame) -> bool {
        let v = &self.setup.binding.verifier;
        let ev = v.labels(&v.state(&self.frames[0]), &v.state(frame));
        channel(v, "success").is_some_and(|c| ev[c] >= 1.0)
    }

    fn encode_now(&mut self) -> Vec<f32> {
        self.setup.model.encode_env(self.env.as_ref())
    }
    fn history(&self) -> Vec<f32> {
        let k = self.setup.model.history();
        let n = self.boundary.len();
        (0..k)
            .flat_map(|j| {
                let idx = (n + j).saturating_sub(k);
                self.boundary[idx].iter().copied()
            })
            .collect()
    }
    fn true_state(&self) -> WorldState {
        self.setup
            .binding
            .verifier
            .state(self.frames.last().expect("a frame"))
    }
    /// The scripted expert's window from a fork (noisy, recorded before executing).
    fn demo_window(&self, replan: usize) -> Vec<f32> {
        let m = &self.setup.model;
        let (h, fs) = (self.settings.cem.horizon, m.frameskip());
        let mut e = self.env.fork();
        let sigma = e.default_noise();
        let mut rng = Rng::new(derive_seed(self.seed, 1000 + replan as u64));
        let mut raw = Vec::new();
        for _ in 0..h * fs {
            let mut a = e.expert_action();
            for x in a.iter_mut() {
                *x = (*x + sigma * rng.normal()).clamp(-1.0, 1.0);
            }
            e.step(&a);
            raw.extend(a.iter().map(|&x| x as f32));
        }
        m.normalise_actions(&raw)
    }
}

impl Plant for Run<'_> {
    fn horizon(&self) -> usize {
        self.settings.cem.horizon
    }
    fn frameskip(&self) -> usize {
        self.setup.model.frameskip()
    }
    fn plan(&mut self, replan: usize, warm: &[f32]) -> Vec<f32> {
        let t = Instant::now();
        let st = self.settings;
        let m = &self.setup.model;
        let v = &self.setup.binding.verifier;
        let mut cfg = st.cem.clone();
        cfg.seed = derive_seed(st.cem.seed ^ self.seed, replan as u64);
        let a = m.action_dim();
        let mut retrieved = None;
        let (init_name, init) = if let Some(sigma0) = st.demo_sigma {
            (
                "demo",
                Some(Init::around(&self.demo_window(replan), sigma0)),
            )
        } else if let Some(r) = &st.retrieval {
            // the nearest dataset latent's window, replacing the previous plan's tail
            let now = self.boundary.last().cloned().unwrap_or_default();
            retrieved = r.table.nearest(&now);
            let init = retrieved.map(|(i, _)| Init::around(r.table.window(i), r.sigma0));
            ("retrieval", init)
        } else if !warm.is_empty() {
            let mut mean = warm.to_vec();
            mean.resize(cfg.horizon * a, 0.0);
            let sigma = vec![cfg.sigma0; cfg.horizon * a];
            ("tail", Some(Init { mean, sigma }))
        } else {
            ("zero", None)
        };
        let kind = match st.planner {
            PlannerArg::Feature => ObjectiveKind::Feature,
            PlannerArg::Evwm | PlannerArg::Hybrid => ObjectiveKind::EvWm { w_f: st.w_f },
            PlannerArg::Oracle => ObjectiveKind::Verifier,
        };
        let mut rec = PlanRecord {
            replan,
            env_step: self.env_steps,
            retrieved,
            init: init_name,
            ..PlanRecord::default()
        };
        let plan = if st.planner == PlannerArg::Oracle {
            let mut w = OracleWorld {
                model: m,
                env: self.env.as_ref(),
                verifier: v,
                s0: self.true_state(),
            };
            let mut obj = Objective::new(kind, None, Some(v)).expect("the verifier objective");
            let p = cem::plan(&mut w, &mut obj, &cfg, init.as_ref());
            rec.scoring_seconds = obj.scoring_time.as_secs_f64();
            rec.score = -p.cost;
            p
        } else {
            let now = self.boundary.last().cloned().unwrap_or_default();
            let mut w = SpecWorld::new(
                m,
                self.history(),
                now,
                self.goal_vec.clone(),
                kind.uses_verifier(),
            );
            let goal = self.goal_state.clone();
            let mut obj = Objective::new(kind, goal, Some(v)).expect("checked before planning");
            let p = cem::plan_with_archive(&mut w, &mut obj, &cfg, init.as_ref(), st.archive, None);
            rec.scoring_seconds = obj.scoring_time.as_secs_f64();
            rec.archive_pick = p.archive_pick;
            if st.planner == PlannerArg::Hybrid {
                let demo = self.demo_window(replan);
                let cands = score_pair(&mut w, &mut obj, v, &p.actions, &demo, cfg.horizon);
                self.last_candidates = Some((cands, p.actions.clone(), demo.clone()));
                let (choice, _) = st.gate.select(&cands, &p.actions, &demo);
                rec.cem_executed = Some(choice == Choice::Cem);
                rec.score = if choice == Choice::Cem {
                    cands.cem_score
                } else {
                    cands.demo_score
                };
                rec.cost = p.cost;
                rec.best_cost = p.best_cost;
                rec.seconds = t.elapsed().as_secs_f64();
                self.plans.push(rec);
                return if choice == Choice::Cem {
                    p.actions
                } else {
                    demo
                };
            }
            // the executed candidate's S: after archive validation, the validated batch holds
            // the final μ first and the archived candidates after it
            let picked = p.archive_pick.map_or(0, |i| i + 1);
            rec.score = obj.last_scores().get(picked).copied().unwrap_or(f64::NAN);
            p
        };
        if st.planner == PlannerArg::Feature {
            rec.score = f64::NAN;
        }
        rec.cost = plan.cost;
        rec.best_cost = plan.best_cost;
        rec.seconds = t.elapsed().as_secs_f64();
        self.plans.push(rec);
        plan.actions
    }
    fn execute(&mut self, plan: &[f32], steps: usize, limit: usize) -> usize {
        let m = &self.setup.model;
        let (a, fs, ea) = (m.action_dim(), m.frameskip(), m.meta.env_action_dim);
        let mut raw = Vec::new();
        m.raw_actions(plan, &mut raw);
        let mut taken = 0;
        'outer: for j in 0..steps.min(plan.len() / a) {
            for f in 0..fs {
                if taken >= limit {
                    break 'outer;
                }
                let act: Vec<f64> = raw[j * a + f * ea..j * a + (f + 1) * ea]
                    .iter()
                    .map(|&x| x as f64)
                    .collect();
                self.frames.push(self.env.step(&act));
                taken += 1;
                self.env_steps += 1;
            }
            let z = self.encode_now();
            self.boundary.push(z);
        }
        taken
    }
    fn goal_holds(&mut self) -> bool {
        self.frames.last().is_some_and(|f| self.holds_at(f))
    }
}

/// Drives a fork onto the goal with the scripted expert and encodes the nearest frame:
/// the goal observation (features, proprio) and its distance to the goal.
///
/// With `settle` (a region goal), the expert heads for the centre of the region's free part,
/// and the goal observation is where it comes to rest inside the region (its first frame inside
/// would put the goal image on the region's edge).
fn goal_observation(
    setup: &Setup,
    env: &dyn Env,
    first: &Frame,
    settle: bool,
) -> Option<(Vec<f32>, f64)> {
    let v = &setup.binding.verifier;
    let dist_c = distance_channel(v)?;
    let s0 = v.state(first);
    let mut e = env.fork();
    let mut best: Option<(f64, Vec<f32>)> = None;
    let mut cur = first.clone();
    if settle {
        let pos = |e: &dyn Env| {
            let p = e.proprio();
            [
                p.first().copied().unwrap_or(0.0),
                p.get(1).copied().unwrap_or(0.0),
            ]
        };
        let mut last = pos(e.as_ref());
        for _ in 0..400 {
            let a = e.expert_action();
            cur = e.step(&a);
            let p = pos(e.as_ref());
            let moved = (p[0] - last[0]).hypot(p[1] - last[1]);
            last = p;
            if v.labels(&s0, &v.state(&cur))[dist_c] < 0.01 && moved < 1e-3 {
                break;
            }
        }
        let d = v.labels(&s0, &v.state(&cur))[dist_c];
        return Some((setup.model.encode_env(e.as_ref()), d));
    }
    for _ in 0..400 {
        let d = v.labels(&s0, &v.state(&cur))[dist_c];
        if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
            best = Some((d, setup.model.encode_env(e.as_ref())));
        }
        if d < 0.01 {
            break;
        }
        let a = e.expert_action();
        cur = e.step(&a);
    }
    best.map(|(d, z)| (z, d))
}

/// One training window for fitting the hybrid gate ([`evwm_learn::plan::gate::fit`]): the
/// episode's first plan as the hybrid planner makes it (both predicted scores, the CEM
/// window's U), then each window executed on its own fork of the simulator for the budget and
/// judged by the compiled goal. Only for seeds of the model's training set: the simulator's
/// verdicts are what a deployable gate must not see at test time.
pub fn training_window(
    setup: &Setup,
    settings: &Settings,
    seed: u64,
) -> Result<TrainingWindow, String> {
    if settings.planner != PlannerArg::Hybrid {
        return Err("fitting the gate needs the hybrid planner".into());
    }
    let mut env = setup.task.build();
    let first = env.reset(seed);
    let mut run = Run::start(setup, settings, seed, env, first, None);
    run.plan(0, &[]);
    let (candidates, cem, demo) = run
        .last_candidates
        .take()
        .ok_or("the hybrid planner made no decision")?;
    Ok(TrainingWindow {
        candidates,
        cem_success: run.succeeds_on_fork(&cem, settings.budget),
        demo_success: run.succeeds_on_fork(&demo, settings.budget),
    })
}

/// Runs one episode.
pub fn run_episode(setup: &Setup, settings: &Settings, seed: u64) -> Result<EpisodeResult, String> {
    let m = &setup.model;
    let mut env = setup.task.build();
    let first = env.reset(seed);
    let v = &setup.binding.verifier;
    let uses_features = matches!(settings.planner, PlannerArg::Feature)
        || matches!(settings.planner, PlannerArg::Evwm | PlannerArg::Hybrid) && settings.w_f != 0.0;
    let (goal_state, goal_err) = if uses_features {
        let settle = matches!(setup.task, TaskSpec::PointMaze(_, GoalMode::Region));
        let (z, d) = goal_observation(setup, env.as_ref(), &first, settle).ok_or_else(|| {
            "the feature objective needs a goal observation, and this spec's goal has no \
             distance channel to reach one by (plan with --planner evwm --w-f 0)"
                .to_string()
        })?;
        let pd = if m.meta.input.uses_proprio() {
            m.meta.proprio_dim
        } else {
            0
        };
        let latent = m.state_dim() - pd;
        let default_alpha = if setup.task_name() == "pointmaze" {
            0.0
        } else {
            1.0
        };
        let alpha = settings
            .alpha
            .unwrap_or(if latent == 0 { 1.0 } else { default_alpha });
        let std = &m.model.dynamics.state_norm.std;
        (
            Some(FeatureGoal {
                state: z,
                latent_dim: latent,
                alpha,
                proprio_scale: std[latent..].to_vec(),
            }),
            Some(d),
        )
    } else {
        (None, None)
    };
    let mut run = Run::start(setup, settings, seed, env, first, goal_state);
    let report = mpc::run(
        &mut run,
        &MpcConfig {
            budget: settings.budget,
            execute: settings.execute,
        },
    );
    let s0 = v.state(&run.frames[0]);
    let ev = v.labels(&s0, &run.true_state());
    let final_distance = distance_channel(v).map_or(f64::NAN, |c| ev[c]);
    Ok(EpisodeResult {
        seed,
        success: report.success,
        success_any_boundary: report.success_any_boundary,
        final_distance,
        goal_image_error: goal_err,
        replans: report.replans,
        env_steps: report.env_steps,
        plan_seconds: run.plans.iter().map(|p| p.seconds).sum(),
        scoring_seconds: run.plans.iter().map(|p| p.scoring_seconds).sum(),
        plans: run.plans,
        frames: run.frames,
        boundaries: report.boundaries,
    })
}

impl Setup {
    pub fn task_name(&self) -> &'static str {
        match self.task {
            TaskSpec::PointMaze(..) => "pointmaze",
            TaskSpec::WallSingle(..) => "wall_single",
            TaskSpec::Rope(..) => "rope",
            TaskSpec::Tabletop(..) => "tabletop",
        }
    }
}

pub fn parse_archive(s: &str) -> Result<Archive, String> {
    let (e, k) = s
        .split_once(',')
        .ok_or_else(|| format!("--archive {s}: expected EARLY,KEEP (e.g. 10,50)"))?;
    let early = e
        .trim()
        .parse()
        .map_err(|_| format!("--archive {s}: EARLY is not a whole number"))?;
    let keep = k
        .trim()
        .parse()
        .map_err(|_| format!("--archive {s}: KEEP is not a whole number"))?;
    Ok(Archive { early, keep })
}

pub fn run(args: Args, color: bool) -> u8 {
    match run_inner(args, color) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_USAGE
        }
    }
}

fn run_inner(args: Args, color: bool) -> Result<u8, String> {
    if args.samples == 0 || args.elites == 0 || args.elites > args.samples || args.horizon == 0 {
        return Err("CEM needs samples ≥ elites ≥ 1 and a horizon ≥ 1".into());
    }
    if let Some(j) = args.jobs {
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(j.max(1))
            .build_global();
    }
    let setup = setup(&args.spec, &args.model, args.goal, &args.judge, color)?;
    if args.horizon > setup.model.hmax() && args.planner != PlannerArg::Feature {
        return Err(format!(
            "--horizon {}: the model's event heads were trained for horizons 1..={}",
            args.horizon,
            setup.model.hmax()
        ));
    }
    let settings = Settings {
        planner: args.planner,
        cem: CemConfig {
            samples: args.samples,
            elites: args.elites,
            iterations: args.iterations,
            horizon: args.horizon,
            seed: 0,
            ..CemConfig::default()
        },
        w_f: args.w_f,
        alpha: args.alpha,
        budget: args.budget,
        execute: args.horizon,
        archive: args.archive.as_deref().map(parse_archive).transpose()?,
        gate: Gate {
            margin: args.gate_margin,
            max_uncertainty: args.gate_max_u,
        },
        window: args.window,
        retrieval: args
            .retrieval
            .as_deref()
            .map(|d| RetrievalInit::load(&setup.model, d, args.horizon, args.retrieval_sigma))
            .transpose()?
            .map(Arc::new),
        demo_sigma: match args.demo_sigma {
            Some(x) if !(x.is_finite() && x > 0.0) => {
                return Err(format!("--demo-sigma {x}: σ₀ must be positive"))
            }
            x => x,
        },
    };
    let started = Instant::now();
    let r = run_episode(&setup, &settings, args.seed)?;
    let wall = started.elapsed().as_secs_f64();
    let env = setup.task.build();
    let info = LogInfo {
        task: Some(setup.binding.problem.clone()),
        source: Some(format!(
            "evwm plan ({}, planner {}, goal {}, seed {})",
            setup.task_name(),
            args.planner.name(),
            args.goal.name(),
            args.seed
        )),
        spec: Some((
            Path::new(&setup.origin)
                .file_name()
                .map_or("spec.bddl".into(), |n| n.to_string_lossy().into_owned()),
            setup.text.clone(),
        )),
    };
    let file = std::fs::File::create(&args.out)
        .map_err(|e| format!("cannot write `{}`: {e}", args.out.display()))?;
    evwm_logs::record::write_episode(
        std::io::BufWriter::new(file),
        &info,
        &env.scene(),
        &r.frames,
    )
    .map_err(|e| format!("cannot write `{}`: {e}", args.out.display()))?;
    let side = args.out.with_extension("plans.json");
    let doc = serde_json::json!({
        "format": "evwm.plans/1",
        "planner": args.planner.name(),
        "goal": args.goal.name(),
        "episode": r.to_json(),
        "plans": r.plans.iter().map(PlanRecord::to_json).collect::<Vec<_>>(),
    });
    std::fs::write(
        &side,
        serde_json::to_string_pretty(&doc).unwrap_or_default(),
    )
    .map_err(|e| format!("cannot write `{}`: {e}", side.display()))?;
    let line = format!(
        "planned {} from `{}`: {} planner, {} goal, seed {}, {} steps in {} plans ({:.2} s, {:.2} s planning) -> {}",
        setup.task_name(),
        setup.origin,
        args.planner.name(),
        args.goal.name(),
        args.seed,
        r.env_steps,
        r.replans,
        wall,
        r.plan_seconds,
        args.out.display()
    );
    let json = args.format == OutFormat::Json;
    // the recorded log, read back and checked as `evwm check` would
    let opts = CheckOptions {
        profile: args.judge.profile.profile(),
        ..CheckOptions::default()
    };
    let checker = Checker::new(setup.binding.verifier.graph(), &setup.text, opts.clone());
    let name = args.out.display().to_string();
    let report = checker.check_path(&args.out, &name, &mut |_| {});
    if json {
        eprintln!("{line}");
        let mut out = doc;
        out["check"] =
            evwm_logs::check::run_json(&setup.origin, &opts, std::slice::from_ref(&report));
        println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    } else {
        println!("{line}");
        println!(
            "final distance {:.3}; goal at the end: {}; at some replanning boundary (DINO-WM's rule): {}",
            r.final_distance,
            if r.success { "holds" } else { "does not hold" },
            if r.success_any_boundary { "yes" } else { "no" }
        );
        let mut s = String::new();
        if args.quiet {
            s.push_str(&render::log_quiet(&report));
        } else {
            s.push_str(&render::log_table(&report, &setup.origin));
        }
        s.push_str(&render::totals(std::slice::from_ref(&report), &opts));
        print!("{s}");
    }
    Ok(match report.outcome {
        Outcome::Error => EXIT_USAGE,
        Outcome::Fail => EXIT_FAIL,
        Outcome::Pass => EXIT_OK,
    })
}
