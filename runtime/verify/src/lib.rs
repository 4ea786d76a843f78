//! evwm's verifier crate: the reference interpreter ([`eval`]), the lowered program's batch
//! evaluator ([`program`]) and the verifier a planner calls ([`verifier`]: event schema,
//! labeler, score terms). No I/O, no physics, no terminal.

pub mod eval;
pub mod program;
pub mod verifier;

pub use eval::Interpreter;
pub use evwm_stdlib::batch::StateBatch;
pub use evwm_stdlib::kernels::{Eval, Profile, Truth};
pub use evwm_stdlib::state;
pub use evwm_stdlib::world;
pub use program::{BoundProgram, Registers};
pub use verifier::{EventBatch, EventSchema, Group, Score, Verifier};
