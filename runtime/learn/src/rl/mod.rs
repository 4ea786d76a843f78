//! Residual PPO proposals (the paper's Section 4.5 and Algorithm 1): a Gaussian policy over
//! one residual Δ for a whole H × A action window around a demonstration, trained with PPO's
//! clipped surrogate on the simulator's verdict, deployed as K candidates with a verifier
//! gate and the demonstration as the fallback.
//!
//! - [`policy`]: π_φ(Δ | x) and the value baseline; log-probability, entropy, clipping.
//! - [`ppo`]: advantages, their normalisation, the clipped surrogate, the update.
//! - [`train`]: the loop over windows ([`train::WindowTask`]: anything with start states,
//!   demonstrations and an executor), with the non-finite checks.
//! - [`windows`]: start states, demonstrations and execution on a simulated spec
//!   (the tabletop), judged by the compiled goal ([`evwm_verify::eval::Interpreter`]).
//! - [`eval`]: candidates, the ranked scorer, the gate's margin, PPO top-1, the top-2
//!   hybrid and Oracle@K.
//! - [`file`]: the proposer file (policy, scorer, margin and what they are bound to).
//!
//! Task-agnostic: nothing here names the wine rack; a spec is usable when its simulated
//! expert grasps and releases an object (the tabletop's placement goals).

pub mod eval;
pub mod file;
pub mod policy;
pub mod ppo;
pub mod train;
pub mod windows;

pub use windows::{Settle, StartState, WindowConfig, Windows};

/// Start states on a simulator: a [`train::WindowTask`] whose executor runs the window and
/// then the settle tail, judged by the verifier.
pub struct SimTask<'a, 'g> {
    pub windows: &'a Windows<'g>,
    pub starts: &'a [StartState],
    pub settle: Settle,
}

impl train::WindowTask for SimTask<'_, '_> {
    fn len(&self) -> usize {
        self.starts.len()
    }
    fn obs(&self, i: usize) -> &[f32] {
        &self.starts[i].obs
    }
    fn demo(&self, i: usize) -> &[f64] {
        &self.starts[i].demo
    }
    fn seed(&self, i: usize) -> u64 {
        self.starts[i].seed
    }
    fn run(&self, i: usize, window: &[f64]) -> (f32, f32) {
        let (a, b) = self
            .windows
            .execute_both(&self.starts[i], window, self.settle);
        (f32::from(u8::from(a)), f32::from(u8::from(b)))
    }
}
