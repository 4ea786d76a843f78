//! Policies that drive an [`Env`]: the scripted expert (the task's feedback controller plus
//! seeded Gaussian action noise) and uniform random actions. Each draws only from its own seed.

use super::rng::{derive, Rng};
use super::Env;

/// A policy: reset with a seed at the start of each episode, then asked for one action a step.
pub trait Policy: Send {
    fn reset(&mut self, seed: u64);
    fn act(&mut self, env: &dyn Env) -> Vec<f64>;
}

/// The policy seed of an episode seed (a separate stream from the task's).
pub fn policy_seed(episode_seed: u64) -> u64 {
    derive(episode_seed, 2)
}

/// The task's scripted controller, plus N(0, noise²) per action component (then clipped).
pub struct Expert {
    pub noise: f64,
    rng: Rng,
}

impl Expert {
    pub fn new(noise: f64) -> Expert {
        Expert {
            noise: if noise.is_finite() { noise.abs() } else { 0.0 },
            rng: Rng::new(0),
        }
    }
}

impl Policy for Expert {
    fn reset(&mut self, seed: u64) {
        self.rng = Rng::new(seed);
    }
    fn act(&mut self, env: &dyn Env) -> Vec<f64> {
        let mut a = env.expert();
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
    fn act(&mut self, env: &dyn Env) -> Vec<f64> {
        (0..env.action_dim())
            .map(|_| self.rng.uniform(-1.0, 1.0))
            .collect()
    }
}

/// Which policy, by name (the CLI's `--policy`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PolicyKind {
    Expert { noise: f64 },
    Random,
}

impl PolicyKind {
    pub fn build(self) -> Box<dyn Policy> {
        match self {
            PolicyKind::Expert { noise } => Box::new(Expert::new(noise)),
            PolicyKind::Random => Box::new(Random::new()),
        }
    }
}
