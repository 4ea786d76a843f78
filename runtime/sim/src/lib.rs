//! The simulated task suite: environments that emit `evwm.frame/1` states, so the verifier that
//! checks recorded logs checks simulated episodes too.
//!
//! Organised like rapier's pipeline: a [`Task`] holds only what does not change during an
//! episode (geometry, entity names, dynamics constants) and its per-episode state is a separate
//! value passed explicitly to [`Task::reset`] and [`Task::step`]. A learned world model slots in
//! as another `Task` whose `State` is its latent (and whose [`Task::frame`] decodes it); a
//! physics task's `State` owns its rapier world. [`Sim`] pairs a task with one state behind the
//! object-safe [`Env`] trait, which the CLI and the collectors use.
//!
//! Every stochastic part takes a seed: [`Task::reset`] samples the start and goal from its seed
//! alone, and the policies ([`policy`]) draw their noise from their own seed, so the same seeds
//! give the same frames, bit for bit, and the same log, byte for byte.
//!
//! Tasks: [`pointmaze::PointMaze`] (U-maze, a point mass in rapier3d locked to the plane),
//! [`wall::WallSingle`] (two rooms and a door; kinematic, as the benchmark defines it) and
//! [`rope::Rope`] (a capsule chain on a table pushed by strokes into a target shape, rapier3d).

pub mod dataset;
pub mod physics;
pub mod plan;
pub mod pointmaze;
pub mod policy;
pub mod render;
pub mod rng;
pub mod rope;
pub mod tabletop;
pub mod wall;

use evwm_compiler::graph::{EntityKind, Graph};
use evwm_stdlib::state::{Frame, Pose, Scene, SceneEntity, SceneKind};
use render::Image;

/// A simulated task's dynamics: static configuration; the episode's state is passed in
/// explicitly. The scripted expert ([`Scripted`]) and the cameras ([`Render`]) are separate
/// traits, as rapier keeps its pipeline, its sets and its debug renderer apart.
pub trait Task: Send + Sync {
    /// Everything that changes during an episode. `Clone` copies the whole episode state (a
    /// physics task's rapier sets and pipeline state included): a clone stepped with the same
    /// actions stays bit-identical to the original (`tests/sim_clone.rs`), which is what skill
    /// planning, CEM oracles and PPO branch from.
    type State: Send + Clone;
    /// A short name (`pointmaze`, `wall_single`).
    fn name(&self) -> &str;
    /// Length of an action vector. Actions are clipped to [−1, 1] per component; non-finite
    /// components count as 0.
    fn action_dim(&self) -> usize;
    /// Length of the proprioceptive state vector ([`Task::proprio`]).
    fn proprio_dim(&self) -> usize;
    /// Seconds of simulated time per [`Task::step`].
    fn dt(&self) -> f64;
    /// The `evwm.scene/1` record of every episode.
    fn scene(&self) -> Scene;
    /// A new episode: start and goal sampled from `seed` alone.
    fn reset(&self, seed: u64) -> Self::State;
    /// Advance one environment step under `action`.
    fn step(&self, state: &mut Self::State, action: &[f64]);
    /// The state as an `evwm.frame/1` record (poses, contacts; `t`, `frame` and `action` are
    /// filled in by [`Sim`]).
    fn frame(&self, state: &Self::State) -> Frame;
    /// The proprioceptive state (PointMaze: x, y, vx, vy; Wall-Single: x, y).
    fn proprio(&self, state: &Self::State) -> Vec<f64>;
    /// The episode length this task's episodes get when none is asked for (environment
    /// steps; for tasks with a skill plan, what the plan needs).
    fn default_steps(&self) -> usize;
    /// The expert's default action noise (standard deviation per action component).
    fn default_noise(&self) -> f64 {
        0.1
    }
}

/// The scripted expert of a task: the one controller that reads the true (privileged) state.
/// Its per-episode memory (the skill plan, the current skill, retries) is [`Scripted::Expert`],
/// started from the state after reset.
pub trait Scripted: Task {
    type Expert: Send + Clone;
    /// Plan from the start state (`seed`: the episode's planning stream, for sampled skill
    /// parameters).
    fn expert(&self, state: &Self::State, seed: u64) -> Self::Expert;
    /// The expert's next action, noise-free (privileged: reads `state`).
    fn expert_act(&self, expert: &mut Self::Expert, state: &Self::State) -> Vec<f64>;
    /// The skill running now (what the log records per frame), if the expert runs skills.
    fn skill(&self, expert: &Self::Expert) -> Option<String> {
        let _ = expert;
        None
    }
    /// Re-plans so far (each with the step it happened at and why).
    fn retries(&self, expert: &Self::Expert) -> Vec<plan::Retry> {
        let _ = expert;
        Vec::new()
    }
    /// The skill plan for the episode of `seed`, from its start state, before executing (what
    /// `evwm run --explain-plan` prints); an error names the goal atom that cannot be planned
    /// and why. Tasks without skill plans return an empty plan.
    fn plan(&self, seed: u64) -> Result<plan::Plan, plan::PlanError> {
        let _ = seed;
        Ok(plan::Plan::default())
    }
}

/// A task's cameras.
pub trait Render: Task {
    /// Draw the observation image (top-down) into `img`.
    fn render(&self, state: &Self::State, img: &mut Image);
    /// The camera views this task renders ([`Render::render_view`]); the first is
    /// [`Render::render`]'s top-down view.
    fn views(&self) -> &'static [&'static str] {
        &["top"]
    }
    /// Draw view `view` (an index into [`Render::views`]) into `img`.
    fn render_view(&self, state: &Self::State, view: usize, img: &mut Image) {
        let _ = view;
        self.render(state, img);
    }
}

/// A running environment, object-safe: what the CLI and the collectors drive.
pub trait Env: Send {
    fn name(&self) -> &str;
    fn action_dim(&self) -> usize;
    fn proprio_dim(&self) -> usize;
    fn scene(&self) -> Scene;
    /// Start an episode; returns frame 0 (no action).
    fn reset(&mut self, seed: u64) -> Frame;
    /// One step; returns the frame after it, carrying the action applied (clipped).
    fn step(&mut self, action: &[f64]) -> Frame;
    fn proprio(&self) -> Vec<f64>;
    /// [`Task::default_steps`].
    fn default_steps(&self) -> usize;
    /// [`Task::default_noise`].
    fn default_noise(&self) -> f64;
    /// **Privileged**: the scripted expert's action, read from the true state (only
    /// [`policy::ScriptedExpert`] calls it; a [`policy::Policy`] sees observations only).
    fn expert_action(&mut self) -> Vec<f64>;
    /// The expert's current skill ([`Scripted::skill`]).
    fn skill(&self) -> Option<String>;
    /// The expert's re-plans this episode ([`Scripted::retries`]).
    fn retries(&self) -> Vec<plan::Retry>;
    /// The skill plan for `seed`'s episode ([`Scripted::plan`]).
    fn plan(&self, seed: u64) -> Result<plan::Plan, plan::PlanError>;
    fn render(&self, img: &mut Image);
    fn views(&self) -> &'static [&'static str];
    fn render_view(&self, view: usize, img: &mut Image);
    /// A copy of this environment with its current episode (state, expert memory, step
    /// count): stepping both with the same actions gives the same frames, bit for bit.
    fn fork(&self) -> Box<dyn Env>;
}

/// A task with its current episode.
pub struct Sim<T: Task + Scripted> {
    pub task: std::sync::Arc<T>,
    pub state: Option<T::State>,
    expert: Option<T::Expert>,
    seed: u64,
    step: u64,
}

impl<T: Task + Scripted> Sim<T> {
    pub fn new(task: T) -> Self {
        Sim {
            task: std::sync::Arc::new(task),
            state: None,
            expert: None,
            seed: 0,
            step: 0,
        }
    }
    fn current(&self) -> Frame {
        let mut f = match &self.state {
            Some(s) => self.task.frame(s),
            None => Frame::new(0.0),
        };
        f.t = self.step as f64 * self.task.dt();
        f.frame = Some(self.step);
        f
    }
}

/// Clip an action to [−1, 1]ⁿ, padding or truncating to `n`; non-finite components become 0.
pub fn clip_action(a: &[f64], n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| match a.get(i) {
            Some(x) if x.is_finite() => x.clamp(-1.0, 1.0),
            _ => 0.0,
        })
        .collect()
}

impl<T: Task + Scripted + Render + 'static> Env for Sim<T> {
    fn name(&self) -> &str {
        self.task.name()
    }
    fn action_dim(&self) -> usize {
        self.task.action_dim()
    }
    fn proprio_dim(&self) -> usize {
        self.task.proprio_dim()
    }
    fn scene(&self) -> Scene {
        self.task.scene()
    }
    fn reset(&mut self, seed: u64) -> Frame {
        self.state = Some(self.task.reset(seed));
        self.expert = None;
        self.seed = seed;
        self.step = 0;
        self.current()
    }
    fn step(&mut self, action: &[f64]) -> Frame {
        let a = clip_action(action, self.task.action_dim());
        if self.state.is_none() {
            self.state = Some(self.task.reset(0));
        }
        if let Some(s) = self.state.as_mut() {
            self.task.step(s, &a);
        }
        self.step += 1;
        let mut f = self.current();
        f.action = Some(a);
        f
    }
    fn proprio(&self) -> Vec<f64> {
        self.state
            .as_ref()
            .map_or_else(Vec::new, |s| self.task.proprio(s))
    }
    fn default_steps(&self) -> usize {
        self.task.default_steps()
    }
    fn default_noise(&self) -> f64 {
        self.task.default_noise()
    }
    fn expert_action(&mut self) -> Vec<f64> {
        let Some(s) = self.state.as_ref() else {
            return vec![0.0; self.task.action_dim()];
        };
        let task = &self.task;
        let seed = rng::derive(self.seed, 3);
        let e = self.expert.get_or_insert_with(|| task.expert(s, seed));
        task.expert_act(e, s)
    }
    fn skill(&self) -> Option<String> {
        self.expert.as_ref().and_then(|e| self.task.skill(e))
    }
    fn retries(&self) -> Vec<plan::Retry> {
        self.expert
            .as_ref()
            .map_or_else(Vec::new, |e| self.task.retries(e))
    }
    fn plan(&self, seed: u64) -> Result<plan::Plan, plan::PlanError> {
        self.task.plan(seed)
    }
    fn render(&self, img: &mut Image) {
        if let Some(s) = &self.state {
            self.task.render(s, img);
        }
    }
    fn views(&self) -> &'static [&'static str] {
        self.task.views()
    }
    fn render_view(&self, view: usize, img: &mut Image) {
        if let Some(s) = &self.state {
            self.task.render_view(s, view, img);
        }
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(Sim {
            task: self.task.clone(),
            state: self.state.clone(),
            expert: self.expert.clone(),
            seed: self.seed,
            step: self.step,
        })
    }
}

/// Why a spec cannot be simulated.
#[derive(Debug, Clone, PartialEq)]
pub struct SimError(pub String);

impl std::fmt::Display for SimError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for SimError {}

/// How PointMaze picks its goal (BENCHMARKS.md).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GoalMode {
    /// The state 25 random-action steps after the start: reachable in 25 steps.
    #[default]
    Dataset,
    /// Start and goal drawn independently, uniform over free space.
    RandomState,
    /// The state `n` random-action steps after the start (`Dataset` is `n` = 25; DINO-WM's
    /// goal H = 10 is 50).
    DatasetSteps(usize),
    /// For a spec whose goal is a region (`(in AGENT REGION)`): the start uniform over the
    /// free space outside the goal's region box, the goal marker at the centre of the box's
    /// largest free part (the marker is only what a goal image shows; the spec's goal is the
    /// region). PointMaze only.
    Region,
}

/// The entity names a navigation task needs from its spec.
#[derive(Clone, Debug, PartialEq)]
pub struct NavNames {
    pub agent: String,
    pub goal: String,
    pub fixture: String,
    /// Region sites declared on the fixture: (name, [xmin, ymin, xmax, ymax]).
    pub regions: Vec<(String, [f64; 4])>,
    /// What the expert navigates to, compiled from the spec's goal (or why it cannot).
    pub goal_plan: Result<NavGoal, plan::PlanError>,
}

/// A navigation goal the expert reaches by waypoints: the goal marker, or a box (the
/// intersection of the goal's regions), with the literals it achieves.
#[derive(Clone, Debug, PartialEq)]
pub enum NavGoal {
    Marker {
        literal: String,
    },
    Region {
        literals: Vec<String>,
        rect: [f64; 4],
    },
}

impl NavGoal {
    /// The point the expert heads for: the marker, or the centre of the largest part of the
    /// goal box inside `free` (the task's free space as rectangles); None when the box holds
    /// no free space.
    pub fn target(&self, marker: [f64; 2], free: &[[f64; 4]]) -> Option<[f64; 2]> {
        match self {
            NavGoal::Marker { .. } => Some(marker),
            NavGoal::Region { rect, .. } => {
                let mut best: Option<([f64; 2], f64)> = None;
                for f in free {
                    let r = [
                        rect[0].max(f[0]),
                        rect[1].max(f[1]),
                        rect[2].min(f[2]),
                        rect[3].min(f[3]),
                    ];
                    let area = (r[2] - r[0]) * (r[3] - r[1]);
                    if r[2] >= r[0] && r[3] >= r[1] && best.is_none_or(|(_, a)| area > a) {
                        best = Some(([(r[0] + r[2]) / 2.0, (r[1] + r[3]) / 2.0], area));
                    }
                }
                best.map(|(p, _)| p)
            }
        }
    }
    /// The one-line plan.
    pub fn plan(&self, budget: usize) -> plan::Plan {
        let (skill, target) = match self {
            NavGoal::Marker { literal } => ("navigate(goal marker)".to_string(), literal.clone()),
            NavGoal::Region { literals, rect } => (
                format!(
                    "navigate(box x {:.2}..{:.2}, y {:.2}..{:.2})",
                    rect[0], rect[2], rect[1], rect[3]
                ),
                literals.join(" "),
            ),
        };
        plan::Plan {
            steps: vec![plan::PlanStep {
                skill,
                target,
                pre: vec![],
                budget,
            }],
            branch: (0, 1),
            ..plan::Plan::default()
        }
    }
}

/// Compile a navigation goal: every branch of its normal form is a conjunction of
/// `(at agent marker)` and `(in agent region)` literals; the first branch with a non-empty
/// region intersection is taken.
fn nav_goal(
    g: &Graph,
    agent: &str,
    goal: &str,
    regions: &[(String, [f64; 4])],
) -> Result<NavGoal, plan::PlanError> {
    let branches = plan::goal_branches(g)?;
    let mut first_err = None;
    'branch: for b in &branches {
        let mut marker = None;
        let mut rect: Option<[f64; 4]> = None;
        let mut lits = Vec::new();
        for l in b {
            let text = l.to_string();
            let err = |reason: &str| plan::PlanError {
                atom: text.clone(),
                reason: reason.to_string(),
            };
            if !l.positive {
                first_err.get_or_insert(err(
                    "navigation skills reach places; no skill keeps the agent out of one",
                ));
                continue 'branch;
            }
            match (l.predicate.as_str(), l.args.as_slice()) {
                ("at", [a, m]) if a == agent && m == goal => marker = Some(text.clone()),
                ("in", [a, r]) if a == agent => {
                    let Some((_, box_)) = regions.iter().find(|(n, _)| n == r) else {
                        first_err.get_or_insert(err("the region has no `:ranges` box"));
                        continue 'branch;
                    };
                    let cur = rect.unwrap_or(*box_);
                    let next = [
                        cur[0].max(box_[0]),
                        cur[1].max(box_[1]),
                        cur[2].min(box_[2]),
                        cur[3].min(box_[3]),
                    ];
                    if next[0] > next[2] || next[1] > next[3] {
                        first_err.get_or_insert(err(
                            "contradictory: its region does not overlap the goal's other regions",
                        ));
                        continue 'branch;
                    }
                    rect = Some(next);
                    lits.push(text.clone());
                }
                _ => {
                    first_err.get_or_insert(err(&format!(
                        "no navigation skill achieves `{}`: the skills are `(at {agent} {goal})`                          and `(in {agent} <region>)`",
                        l.predicate
                    )));
                    continue 'branch;
                }
            }
        }
        return Ok(match (marker, rect) {
            (Some(m), _) => NavGoal::Marker { literal: m },
            (m, Some(r)) => {
                lits.extend(m);
                NavGoal::Region {
                    literals: lits,
                    rect: r,
                }
            }
            (None, None) => NavGoal::Region {
                literals: vec![],
                rect: [
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::INFINITY,
                ],
            },
        });
    }
    Err(first_err.unwrap_or(plan::PlanError {
        atom: "(goal)".into(),
        reason: "no branch of the goal can be planned".into(),
    }))
}

impl NavNames {
    /// The goal's region box when the goal is a bounded region (`(in AGENT REGION)`).
    pub fn goal_region(&self) -> Option<[f64; 4]> {
        match &self.goal_plan {
            Ok(NavGoal::Region { rect, .. }) if rect.iter().all(|v| v.is_finite()) => Some(*rect),
            _ => None,
        }
    }
    /// Read them from a compiled navigation spec: the agent (an object of type `agent`), the
    /// goal marker (a `landmark` object) and the fixture of type `fixture_type`.
    pub fn from_graph(g: &Graph, fixture_type: &str) -> Result<NavNames, SimError> {
        let ents: Vec<_> = g.entities.values().iter().collect();
        let find = |what: &str, ok: &dyn Fn(&evwm_compiler::graph::Entity) -> bool| {
            ents.iter()
                .find(|e| ok(e))
                .map(|e| e.name.clone())
                .ok_or_else(|| SimError(format!("the spec declares no {what}")))
        };
        let agent = find("agent object (type `agent`)", &|e| {
            e.kind == EntityKind::Object && e.has_type("agent")
        })?;
        let goal = find("goal marker (an object of type `landmark`)", &|e| {
            e.kind == EntityKind::Object && e.has_type("landmark")
        })?;
        let fixture = find(&format!("`{fixture_type}` fixture"), &|e| {
            e.kind == EntityKind::Fixture && e.has_type(fixture_type)
        })?;
        let regions: Vec<(String, [f64; 4])> = ents
            .iter()
            .filter(|e| e.kind == EntityKind::Region)
            .filter_map(|e| Some((e.name.clone(), *e.region.as_ref()?.ranges.first()?)))
            .collect();
        let goal_plan = nav_goal(g, &agent, &goal, &regions);
        Ok(NavNames {
            agent,
            goal,
            fixture,
            regions,
            goal_plan,
        })
    }

    /// The scene record: the agent and the goal marker (kind `object`, as the spec declares
    /// them: the geometric kernels take the agent as a body; kind `agent` is the tabletop's
    /// end-effector), the fixture and the region sites with their box half-sizes (z half-height
    /// 0.5).
    pub fn scene(&self, task: &str, agent_category: &str, fixture_category: &str) -> Scene {
        let mut s = Scene::new();
        s.task = Some(task.to_string());
        s.source = Some(concat!("evwm ", env!("CARGO_PKG_VERSION"), " sim").to_string());
        let mut a = SceneEntity::new(SceneKind::Object);
        a.category = Some(agent_category.into());
        s.entities.insert(self.agent.clone(), a);
        let mut gl = SceneEntity::new(SceneKind::Object);
        gl.category = Some("landmark".into());
        s.entities.insert(self.goal.clone(), gl);
        let mut fx = SceneEntity::new(SceneKind::Fixture);
        fx.category = Some(fixture_category.into());
        s.entities.insert(self.fixture.clone(), fx);
        for (name, [x0, y0, x1, y1]) in &self.regions {
            let mut site = SceneEntity::new(SceneKind::Site);
            site.parent = Some(Some(self.fixture.clone()));
            site.half_extents = Some([(x1 - x0) / 2.0, (y1 - y0) / 2.0, 0.5]);
            s.entities.insert(name.clone(), site);
        }
        s
    }

    /// A frame with the agent and goal at these planar positions, the fixture at the origin
    /// and each region site at its box centre (identity orientations, z = 0).
    pub fn frame(&self, agent: [f64; 2], goal: [f64; 2], contacts: Vec<[String; 2]>) -> Frame {
        let mut f = Frame::new(0.0);
        let pose = |x: f64, y: f64| Pose {
            pos: [x, y, 0.0],
            quat_wxyz: Some([1.0, 0.0, 0.0, 0.0]),
            rot: None,
        };
        f.poses.insert(self.agent.clone(), pose(agent[0], agent[1]));
        f.poses.insert(self.goal.clone(), pose(goal[0], goal[1]));
        f.poses.insert(self.fixture.clone(), pose(0.0, 0.0));
        for (name, [x0, y0, x1, y1]) in &self.regions {
            f.poses
                .insert(name.clone(), pose((x0 + x1) / 2.0, (y0 + y1) / 2.0));
        }
        f.contacts = Some(contacts);
        f
    }
}

/// Options for building an environment from a spec.
#[derive(Clone, Copy, Debug, Default)]
pub struct EnvOptions {
    pub goal_mode: GoalMode,
}

/// Which simulator a spec asks for, with the names it needs: validated once, then
/// [`TaskSpec::build`] makes as many environments as wanted (one per thread) and cannot fail.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskSpec {
    PointMaze(NavNames, GoalMode),
    WallSingle(NavNames),
    Rope(rope::RopeNames),
    /// The LIBERO-goal tabletop (`robosuite` domain).
    Tabletop(Box<tabletop::TabletopSpec>),
}

impl TaskSpec {
    /// A navigation spec with a `maze` fixture is PointMaze, one with a `wall` fixture is
    /// Wall-Single; a `deformable` spec is the rope, a `robosuite` spec the LIBERO-goal tabletop.
    pub fn from_graph(g: &Graph, opts: EnvOptions) -> Result<TaskSpec, SimError> {
        if g.domain == "deformable" {
            return Ok(TaskSpec::Rope(rope::RopeNames::from_graph(g)?));
        }
        if g.domain == "robosuite" {
            return Ok(TaskSpec::Tabletop(Box::new(
                tabletop::TabletopSpec::from_graph(g)?,
            )));
        }
        if g.domain != "navigation" {
            return Err(SimError(format!(
                "no simulator for domain `{}` yet: evwm simulates navigation specs with a \
                 `maze` fixture (PointMaze) or a `wall` fixture (Wall-Single)",
                g.domain
            )));
        }
        let has = |t: &str| {
            g.entities
                .values()
                .iter()
                .any(|e| e.kind == EntityKind::Fixture && e.has_type(t))
        };
        if opts.goal_mode == GoalMode::Region && !has("maze") {
            return Err(SimError(
                "goal mode `region` places the start outside a goal region of PointMaze; \
                 this spec has no `maze` fixture"
                    .into(),
            ));
        }
        if has("maze") {
            let names = NavNames::from_graph(g, "maze")?;
            if opts.goal_mode == GoalMode::Region && names.goal_region().is_none() {
                return Err(SimError(
                    "goal mode `region` needs a spec whose goal is a region of the maze \
                     (`(in AGENT REGION)` with a `:ranges` box); this spec's goal is the marker \
                     or cannot be planned"
                        .into(),
                ));
            }
            Ok(TaskSpec::PointMaze(names, opts.goal_mode))
        } else if has("wall") {
            Ok(TaskSpec::WallSingle(NavNames::from_graph(g, "wall")?))
        } else {
            Err(SimError(
                "a navigation spec needs a `maze` fixture (PointMaze) or a `wall` fixture \
                 (Wall-Single) to be simulated"
                    .into(),
            ))
        }
    }

    pub fn build(&self) -> Box<dyn Env> {
        match self {
            TaskSpec::PointMaze(n, mode) => {
                Box::new(Sim::new(pointmaze::PointMaze::new(n.clone(), *mode)))
            }
            TaskSpec::WallSingle(n) => Box::new(Sim::new(wall::WallSingle::new(n.clone()))),
            TaskSpec::Rope(n) => Box::new(Sim::new(rope::Rope::new(n.clone()))),
            TaskSpec::Tabletop(t) => Box::new(Sim::new(tabletop::Tabletop::new((**t).clone()))),
        }
    }
}

/// Build the environment a compiled spec describes ([`TaskSpec::from_graph`]).
pub fn env_for_spec(g: &Graph, opts: EnvOptions) -> Result<Box<dyn Env>, SimError> {
    TaskSpec::from_graph(g, opts).map(|t| t.build())
}

/// One recorded episode.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    pub scene: Scene,
    /// Frame 0 (after reset) and one per step.
    pub frames: Vec<Frame>,
    /// Proprioceptive state per frame.
    pub proprio: Vec<Vec<f64>>,
    /// The action of each step (clipped), `steps` of them.
    pub actions: Vec<Vec<f64>>,
    /// The expert's skill at each frame (the skill whose action led to it; frame 0 and frames
    /// of policies without skills: `None`). Written to MCAP as the `/evwm/skill` channel
    /// ([`Rollout::skill_changes`]).
    pub skills: Vec<Option<String>>,
    /// The expert's re-plans (step and reason).
    pub retries: Vec<plan::Retry>,
}

impl Rollout {
    /// Where the skill changes: `(t, frame, skill)` at the first frame of each run of frames
    /// with the same skill (`None`: no skill), for the logs' `/evwm/skill` channel.
    pub fn skill_changes(&self) -> Vec<(f64, u64, Option<String>)> {
        let mut out = Vec::new();
        let mut last: Option<&Option<String>> = None;
        for (k, (f, sk)) in self.frames.iter().zip(&self.skills).enumerate() {
            if last != Some(sk) {
                out.push((f.t, f.frame.unwrap_or(k as u64), sk.clone()));
                last = Some(sk);
            }
        }
        out
    }
}

/// Run `policy` for `steps` steps from `reset(seed)`.
pub fn run_episode(
    env: &mut dyn Env,
    policy: &mut policy::Agent,
    seed: u64,
    steps: usize,
) -> Rollout {
    run_episode_with(env, policy, seed, steps, |_| {})
}

/// [`run_episode`], calling `on_frame(env)` after the reset and after every step (to render the
/// frame the environment now holds, for instance).
pub fn run_episode_with(
    env: &mut dyn Env,
    policy: &mut policy::Agent,
    seed: u64,
    steps: usize,
    mut on_frame: impl FnMut(&dyn Env),
) -> Rollout {
    let mut ep = Rollout {
        scene: env.scene(),
        ..Rollout::default()
    };
    ep.frames.push(env.reset(seed));
    ep.proprio.push(env.proprio());
    ep.skills.push(None);
    on_frame(env);
    policy.reset(policy::policy_seed(seed));
    for _ in 0..steps {
        let a = policy.act(env);
        let skill = env.skill();
        let f = env.step(&a);
        ep.actions.push(f.action.clone().unwrap_or_default());
        ep.frames.push(f);
        ep.proprio.push(env.proprio());
        ep.skills.push(skill);
        on_frame(env);
    }
    ep.retries = env.retries();
    ep
}
