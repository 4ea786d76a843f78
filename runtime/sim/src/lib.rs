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

/// A simulated task: static configuration; the episode's state is passed in explicitly.
pub trait Task: Send + Sync {
    /// Everything that changes during an episode.
    type State: Send;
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
    /// The scripted expert's action (a feedback controller on the true state), noise-free.
    fn expert(&self, state: &Self::State) -> Vec<f64>;
    /// Draw the observation image (top-down) into `img`.
    fn render(&self, state: &Self::State, img: &mut Image);
    /// The camera views this task renders ([`Task::render_view`]); the first is
    /// [`Task::render`]'s top-down view.
    fn views(&self) -> &'static [&'static str] {
        &["top"]
    }
    /// Draw view `view` (an index into [`Task::views`]) into `img`.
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
    fn expert(&self) -> Vec<f64>;
    fn render(&self, img: &mut Image);
    fn views(&self) -> &'static [&'static str];
    fn render_view(&self, view: usize, img: &mut Image);
}

/// A task with its current episode.
pub struct Sim<T: Task> {
    pub task: T,
    pub state: Option<T::State>,
    step: u64,
}

impl<T: Task> Sim<T> {
    pub fn new(task: T) -> Self {
        Sim {
            task,
            state: None,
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

impl<T: Task> Env for Sim<T> {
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
    fn expert(&self) -> Vec<f64> {
        self.state.as_ref().map_or_else(
            || vec![0.0; self.task.action_dim()],
            |s| self.task.expert(s),
        )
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
}

/// The entity names a navigation task needs from its spec.
#[derive(Clone, Debug, PartialEq)]
pub struct NavNames {
    pub agent: String,
    pub goal: String,
    pub fixture: String,
    /// Region sites declared on the fixture: (name, [xmin, ymin, xmax, ymax]).
    pub regions: Vec<(String, [f64; 4])>,
}

impl NavNames {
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
        let regions = ents
            .iter()
            .filter(|e| e.kind == EntityKind::Region)
            .filter_map(|e| Some((e.name.clone(), *e.region.as_ref()?.ranges.first()?)))
            .collect();
        Ok(NavNames {
            agent,
            goal,
            fixture,
            regions,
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
        if has("maze") {
            Ok(TaskSpec::PointMaze(
                NavNames::from_graph(g, "maze")?,
                opts.goal_mode,
            ))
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
pub struct Episode {
    pub scene: Scene,
    /// Frame 0 (after reset) and one per step.
    pub frames: Vec<Frame>,
    /// Proprioceptive state per frame.
    pub proprio: Vec<Vec<f64>>,
    /// The action of each step (clipped), `steps` of them.
    pub actions: Vec<Vec<f64>>,
}

/// Run `policy` for `steps` steps from `reset(seed)`.
pub fn run_episode(
    env: &mut dyn Env,
    policy: &mut dyn policy::Policy,
    seed: u64,
    steps: usize,
) -> Episode {
    let mut ep = Episode {
        scene: env.scene(),
        ..Episode::default()
    };
    ep.frames.push(env.reset(seed));
    ep.proprio.push(env.proprio());
    policy.reset(policy::policy_seed(seed));
    for _ in 0..steps {
        let a = policy.act(env);
        let f = env.step(&a);
        ep.actions.push(f.action.clone().unwrap_or_default());
        ep.frames.push(f);
        ep.proprio.push(env.proprio());
    }
    ep
}
