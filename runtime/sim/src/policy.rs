//! What drives an [`Env`]. A [`Policy`] sees what a robot would: an [`Observation`]
//! (proprioception and the action size) — never the true state. The task's scripted expert is
//! the one controller that reads privileged state, and it says so: [`ScriptedExpert`] calls
//! [`Env::expert_action`] explicitly. [`Agent`] is either, as the CLI and the collectors drive
//! them; each draws only from its own seed.

use super::rng::{derive, Rng};
use super::Env;

/// What a policy is shown each step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// [`Env::proprio`].
    pub proprio: Vec<f64>,
    /// [`Env::action_dim`].
    pub action_dim: usize,
}

impl Observation {
    pub fn of(env: &dyn Env) -> Observation {
        Observation {
            proprio: env.proprio(),
            action_dim: env.action_dim(),
        }
    }
}

/// A policy: reset with a seed at the start of each episode, then asked for one action a step
/// from an observation.
pub trait Policy: Send {
    fn reset(&mut self, seed: u64);
    fn act(&mut self, obs: &Observation) -> Vec<f64>;
}

/// The policy seed of an episode seed (a separate stream from the task's).
pub fn policy_seed(episode_seed: u64) -> u64 {
    derive(episode_seed, 2)
}

/// Steps of uniform random actions in one perturbation burst ([`ScriptedExpert::perturbed`]).
pub const BURST_STEPS: usize = 20;

/// The task's scripted controller, plus N(0, noise²) per action component (then clipped).
/// **Privileged**: it reads the true state through [`Env::expert_action`].
///
/// Perturbed ([`ScriptedExpert::perturbed`]): each step not already in a burst starts, with
/// probability `burst_rate`, a burst of [`BURST_STEPS`] uniform random actions in [−1, 1]ⁿ; the
/// expert (a feedback controller) then resumes from wherever the burst left the world, so an
/// episode holds windows that knock objects, drop grasps or stall, and recoveries from them.
pub struct ScriptedExpert {
    pub noise: f64,
    pub burst_rate: f64,
    burst_left: usize,
    rng: Rng,
}

impl ScriptedExpert {
    pub fn new(noise: f64) -> ScriptedExpert {
        ScriptedExpert::perturbed(noise, 0.0)
    }
    /// The expert with random-action bursts started with probability `burst_rate` per step.
    pub fn perturbed(noise: f64, burst_rate: f64) -> ScriptedExpert {
        let clean = |x: f64| if x.is_finite() { x.abs() } else { 0.0 };
        ScriptedExpert {
            noise: clean(noise),
            burst_rate: clean(burst_rate).min(1.0),
            burst_left: 0,
            rng: Rng::new(0),
        }
    }
    pub fn reset(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
        self.burst_left = 0;
    }
    /// The expert's action on `env`'s true state, with noise (or a burst's random action).
    pub fn act(&mut self, env: &mut dyn Env) -> Vec<f64> {
        if self.burst_rate > 0.0 {
            if self.burst_left == 0 && self.rng.uniform(0.0, 1.0) < self.burst_rate {
                self.burst_left = BURST_STEPS;
            }
            if self.burst_left > 0 {
                self.burst_left -= 1;
                // the expert still observes the true state (its skill and re-plans follow it)
                let _ = env.expert_action();
                return (0..env.action_dim())
                    .map(|_| self.rng.uniform(-1.0, 1.0))
                    .collect();
            }
        }
        let mut a = env.expert_action();
        if self.noise > 0.0 {
            for x in &mut a {
                *x = (*x + self.noise * self.rng.normal()).clamp(-1.0, 1.0);
            }
        }
        a
    }
}

/// Uniform random actions in [−1, 1]ⁿ.
pub struct Random {
    rng: Rng,
}

impl Random {
    pub fn new() -> Random {
        Random { rng: Rng::new(0) }
    }
}

impl Default for Random {
    fn default() -> Self {
        Random::new()
    }
}

impl Policy for Random {
    fn reset(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
    }
    fn act(&mut self, obs: &Observation) -> Vec<f64> {
        (0..obs.action_dim)
            .map(|_| self.rng.uniform(-1.0, 1.0))
            .collect()
    }
}

/// What drives an episode: the scripted expert (privileged) or a policy (observations only).
pub enum Agent {
    Expert(ScriptedExpert),
    Policy(Box<dyn Policy>),
}

impl Agent {
    pub fn reset(&mut self, seed: u64) {
        match self {
            Agent::Expert(e) => e.reset(seed),
            Agent::Policy(p) => p.reset(seed),
        }
    }
    /// One action: the expert reads the true state; a policy gets [`Observation::of`] only.
    pub fn act(&mut self, env: &mut dyn Env) -> Vec<f64> {
        match self {
            Agent::Expert(e) => e.act(env),
            Agent::Policy(p) => p.act(&Observation::of(env)),
        }
    }
}

/// Which policy, by name (the CLI's `--policy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PolicyKind {
    Expert {
        noise: f64,
    },
    /// The expert with random-action bursts ([`ScriptedExpert::perturbed`]).
    Perturbed {
        noise: f64,
        burst_rate: f64,
    },
    Random,
}

impl PolicyKind {
    pub fn build(self) -> Box<Agent> {
        Box::new(match self {
            PolicyKind::Expert { noise } => Agent::Expert(ScriptedExpert::new(noise)),
            PolicyKind::Perturbed { noise, burst_rate } => {
                Agent::Expert(ScriptedExpert::perturbed(noise, burst_rate))
            }
            PolicyKind::Random => Agent::Policy(Box::new(Random::new())),
        })
    }
}
