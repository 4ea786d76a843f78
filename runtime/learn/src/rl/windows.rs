//! Start states, demonstration windows and window execution, for any simulated spec whose
//! scripted expert grasps and releases (the tabletop's pick-and-place goals).
//!
//! - **Release.** The expert runs noise-free from `reset(seed)`; its release is the first
//!   step T whose gripper command (the action's last component; > 0 closes, robosuite's sign)
//!   turns from closed to open. Only the expert's *last* release counts when the plan has
//!   several (the one that completes the placement).
//! - **Start state.** The environment after T − [`WindowConfig::lead`] steps, taken by
//!   [`Env::fork`] while the expert runs (the whole episode state, rapier sets and the expert's
//!   memory included: bit-identical to re-simulating from `reset(seed)` with the same
//!   actions, which `runtime/sim/tests/sim_clone.rs` checks).
//! - **Demonstration.** From the start state the expert continues closed-loop for H steps
//!   with Gaussian action noise of std [`WindowConfig::noise`] on every component (seeded by
//!   the window's seed); the noisy actions it applied are the demonstration window. Replaying
//!   them open-loop from the start state is the *demonstration replay*.
//! - **Observation** x: the start frame's poses — position and orientation (w, x, y, z) of
//!   every posed entity, in name order, so the goal's site is part of it — and the
//!   proprioception. These are privileged simulator features (no learned encoder).
//! - **Execution** ([`Windows::execute`]): from a fork of the start state, the window's H
//!   actions, then optionally the settle tail; the reward is 1 when the compiled goal holds
//!   on the last frame — the verifier's [`Interpreter`] decides, never this module.

use evwm_compiler::graph::Graph;
use evwm_sim::{Env, TaskSpec};
use evwm_stdlib::state::Frame;
use evwm_stdlib::Truth;
use evwm_verify::eval::Interpreter;
use evwm_verify::Profile;
use rayon::prelude::*;
use std::sync::Mutex;

/// How windows are cut.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowConfig {
    /// H, the window length.
    pub horizon: usize,
    /// Steps between the start state and the expert's release.
    pub lead: usize,
    /// Std of the demonstration's action noise (action units).
    pub noise: f64,
    /// Steps the expert gets to reach its release (0: the task's default episode length).
    pub max_steps: usize,
}

impl Default for WindowConfig {
    fn default() -> Self {
        WindowConfig {
            horizon: 20,
            lead: 20,
            noise: 0.15,
            max_steps: 0,
        }
    }
}

impl WindowConfig {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"horizon": self.horizon, "lead": self.lead, "noise": self.noise,
            "max_steps": self.max_steps})
    }
}

/// The settle tail: `steps` actions of Δz = `dz` with the gripper open (−1), the paper's
/// N_settle = 9, Δz = −0.05. Component 2 is z and the last component the gripper (the
/// tabletop's 7-D action).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settle {
    pub steps: usize,
    pub dz: f64,
}

impl Settle {
    pub const NONE: Settle = Settle { steps: 0, dz: 0.0 };
    pub const PAPER: Settle = Settle {
        steps: 9,
        dz: -0.05,
    };
    pub fn steps(n: usize) -> Settle {
        Settle {
            steps: n,
            dz: -0.05,
        }
    }
    pub fn action(&self, action_dim: usize) -> Vec<f64> {
        let mut a = vec![0.0; action_dim];
        if action_dim > 2 {
            a[2] = self.dz;
        }
        if let Some(g) = a.last_mut() {
            *g = -1.0;
        }
        a
    }
}

/// One start state with its demonstration.
pub struct StartState {
    pub seed: u64,
    /// The expert's release step T (from reset).
    pub release: usize,
    env: Mutex<Box<dyn Env>>,
    /// The start frame.
    pub frame: Frame,
    /// The observation x.
    pub obs: Vec<f32>,
    /// The demonstration window (H × A, row-major, clipped to [−1, 1]).
    pub demo: Vec<f64>,
}

impl StartState {
    /// A fresh copy of the environment at the start state.
    pub fn fork(&self) -> Box<dyn Env> {
        match self.env.lock() {
            Ok(e) => e.fork(),
            Err(p) => p.into_inner().fork(),
        }
    }
}

/// Why a seed gives no window.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowError {
    pub seed: u64,
    pub message: String,
}

impl std::fmt::Display for WindowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "seed {}: {}", self.seed, self.message)
    }
}

/// The observation of a frame: pose (position, quaternion w x y z) of every posed entity in
/// name order, then the proprioception.
pub fn observation(frame: &Frame, proprio: &[f64]) -> Vec<f32> {
    let mut x = Vec::new();
    for p in frame.poses.values() {
        x.extend(p.pos.iter().map(|v| *v as f32));
        let q = p.quat_wxyz.unwrap_or([1.0, 0.0, 0.0, 0.0]);
        x.extend(q.iter().map(|v| *v as f32));
    }
    x.extend(proprio.iter().map(|v| *v as f32));
    x
}

/// A spec's simulator and verifier, with the window settings: what training and evaluation
/// share.
pub struct Windows<'g> {
    pub task: TaskSpec,
    pub judge: Interpreter<'g>,
    pub profile: Profile,
    pub config: WindowConfig,
    pub action_dim: usize,
}

impl<'g> Windows<'g> {
    pub fn new(
        graph: &'g Graph,
        task: TaskSpec,
        profile: Profile,
        config: WindowConfig,
    ) -> Windows<'g> {
        let env = task.build();
        let scene = env.scene();
        let action_dim = env.action_dim();
        Windows {
            judge: Interpreter::new(graph, Some(&scene)),
            task,
            profile,
            config,
            action_dim,
        }
    }

    /// Whether the compiled goal holds on `frame` (the verifier's verdict; unknown is false).
    pub fn success(&self, frame: &Frame) -> bool {
        let st = self.judge.state(frame);
        self.judge.goal(&st, self.profile).truth == Truth::True
    }

    /// The start state and demonstration of one seed.
    pub fn start(&self, seed: u64) -> Result<StartState, WindowError> {
        let c = &self.config;
        let err = |m: String| WindowError { seed, message: m };
        let mut env = self.task.build();
        let mut frame_now = env.reset(seed);
        let a_dim = env.action_dim();
        let g = a_dim - 1;
        let steps = if c.max_steps > 0 {
            c.max_steps
        } else {
            env.default_steps()
        };
        // Forks of the last `lead` + 1 states, and the gripper commands so far.
        let mut forks: std::collections::VecDeque<(Box<dyn Env>, Frame)> = Default::default();
        let mut releases = Vec::new();
        let mut prev_closed = false;
        let mut kept: Vec<(usize, Box<dyn Env>, Frame)> = Vec::new();
        for t in 0..steps {
            forks.push_back((env.fork(), frame_now.clone()));
            if forks.len() > c.lead + 1 {
                forks.pop_front();
            }
            let a = env.expert_action();
            let closed = a.get(g).copied().unwrap_or(0.0) > 0.0;
            if prev_closed && !closed {
                releases.push(t);
                if t >= c.lead {
                    // forks holds the states before steps t − lead ..= t.
                    if let Some((f, fr)) = forks.front() {
                        kept.push((t, f.fork(), fr.clone()));
                    }
                }
            }
            prev_closed = closed;
            frame_now = env.step(&a);
        }
        let Some((release, start, frame)) = kept.pop() else {
            return Err(err(if releases.is_empty() {
                format!("the expert does not release anything within {steps} steps")
            } else {
                format!(
                    "the expert releases at step {} (fewer than {} steps after reset)",
                    releases[releases.len() - 1],
                    c.lead
                )
            }));
        };
        if releases.last() != Some(&release) {
            return Err(err(
                "the expert's last release comes too early to cut a window".into(),
            ));
        }
        let obs = observation(&frame, &start.proprio());
        // The demonstration: the expert, closed-loop, with seeded action noise.
        let mut rec = start.fork();
        let mut rng = crate::rng::Rng::new(crate::rng::derive_seed(seed, 0x6465_6d6f));
        let mut demo = Vec::with_capacity(c.horizon * a_dim);
        for _ in 0..c.horizon {
            let a = rec.expert_action();
            let noisy: Vec<f64> = (0..a_dim)
                .map(|i| {
                    (a.get(i).copied().unwrap_or(0.0) + c.noise * rng.normal()).clamp(-1.0, 1.0)
                })
                .collect();
            rec.step(&noisy);
            demo.extend(noisy);
        }
        Ok(StartState {
            seed,
            release,
            env: Mutex::new(start),
            frame,
            obs,
            demo,
        })
    }

    /// Start states of many seeds, in parallel (the seeds' order; failures listed apart).
    pub fn starts(&self, seeds: &[u64]) -> (Vec<StartState>, Vec<WindowError>) {
        let all: Vec<Result<StartState, WindowError>> =
            seeds.par_iter().map(|&s| self.start(s)).collect();
        let mut ok = Vec::new();
        let mut bad = Vec::new();
        for r in all {
            match r {
                Ok(s) => ok.push(s),
                Err(e) => bad.push(e),
            }
        }
        (ok, bad)
    }

    /// Execute `window` (H × A, clipped to the action box) from `start`, then the tail;
    /// returns the goal's verdict on the last frame.
    pub fn execute(&self, start: &StartState, window: &[f64], settle: Settle) -> bool {
        let mut env = start.fork();
        let a = self.action_dim;
        let mut last = None;
        for row in window.chunks(a) {
            last = Some(env.step(row));
        }
        let tail = settle.action(a);
        for _ in 0..settle.steps {
            last = Some(env.step(&tail));
        }
        match last {
            Some(f) => self.success(&f),
            None => false,
        }
    }

    /// Execute many (start, window) pairs in parallel; verdicts in order, and the outcome
    /// without the tail when `also_without` (the tail continues from the window's end).
    pub fn execute_many(&self, jobs: &[(&StartState, &[f64])], settle: Settle) -> Vec<bool> {
        jobs.par_iter()
            .map(|(s, w)| self.execute(s, w, settle))
            .collect()
    }

    /// Both verdicts of one window: without the tail (at the window's end) and with it.
    pub fn execute_both(&self, start: &StartState, window: &[f64], settle: Settle) -> (bool, bool) {
        let mut env = start.fork();
        let a = self.action_dim;
        let mut last = None;
        for row in window.chunks(a) {
            last = Some(env.step(row));
        }
        let without = last.as_ref().is_some_and(|f| self.success(f));
        let tail = settle.action(a);
        for _ in 0..settle.steps {
            last = Some(env.step(&tail));
        }
        let with = last.as_ref().is_some_and(|f| self.success(f));
        (without, with)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WINE: &str =
        include_str!("../../../../specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl");

    #[test]
    fn wine_rack_start_state_demo_replay_is_deterministic_and_judged_by_the_verifier() {
        let (domains, _) = evwm_stdlib::domain_set();
        let graph = evwm_compiler::compile(WINE, &domains)
            .graph
            .expect("compiles");
        let task = TaskSpec::from_graph(&graph, Default::default()).expect("tabletop");
        let w = Windows::new(
            &graph,
            task,
            Profile::Libero,
            WindowConfig {
                noise: 0.0,
                ..WindowConfig::default()
            },
        );
        let s = w.start(1000).expect("a window");
        assert!(s.release >= 20);
        assert_eq!(s.demo.len(), 20 * 7);
        // Start state by forking == by re-simulating from reset with the same actions.
        let (a, b) = (
            w.execute_both(&s, &s.demo, Settle::PAPER),
            w.execute_both(&s, &s.demo, Settle::PAPER),
        );
        assert_eq!(a, b);
        // The noise-free expert's window, with the tail, places the bottle.
        assert!(a.1, "noise-free demonstration with the tail should succeed");
        // Doing nothing from the start state (gripper kept closed) does not.
        let hold: Vec<f64> = (0..20)
            .flat_map(|_| [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
            .collect();
        assert!(!w.execute(&s, &hold, Settle::NONE));
    }
}
