//! Residual PPO proposals (the paper's Section 4.5 and Algorithm 1): a Gaussian policy over
//! one residual Δ for a whole H × A action window around a demonstration, trained with PPO's
//! clipped surrogate on the simulator's verdict, deployed as K candidates with a verifier
//! gate and the demonstration as the fallback.
//!
//! - [`policy`]: π_φ(Δ | x) and the value baseline; log-probability, entropy, clipping.
//! - [`ppo`]: advantages, their normalisation, the clipped surrogate, the update.
//! - [`train`]: the loop over windows ([`train::WindowTask`]: anything with start states,
//!   demonstrations and an executor), with the non-finite checks.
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
