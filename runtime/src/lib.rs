//! evwm's runtime library: world state (re-exported from the stdlib), log readers and the
//! reference interpreter that evaluates a compiled spec on states.

pub mod check;
pub mod eval;
pub mod geometry;
pub mod log;
pub mod program;
pub mod record;
pub mod ros2;
pub mod sim;
pub mod verifier;

pub use eval::Interpreter;
pub use evwm_stdlib::batch::StateBatch;
pub use evwm_stdlib::kernels::{Eval, Profile, Truth};
pub use evwm_stdlib::state;
pub use evwm_stdlib::world;
pub use program::{BoundProgram, Registers};
pub use verifier::{EventBatch, EventSchema, Group, Score, Verifier};
