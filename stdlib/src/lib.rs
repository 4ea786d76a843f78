//! evwm's standard library: the domains every task can name, written in the DSL itself.
//!
//! The compiler does not depend on this crate. Callers hand these sources to
//! [`evwm_compiler::DomainSet`] (see [`domain_set`] in the runtime), the way jaq hands its
//! standard library, written in jq, to its compiler.

/// `(name, origin, source)` of every built-in domain.
pub const DOMAINS: &[(&str, &str, &str)] = &[
    (
        "robosuite",
        "<stdlib>/robosuite.bddl",
        include_str!("../domains/robosuite.bddl"),
    ),
    (
        "omnigibson",
        "<stdlib>/omnigibson.bddl",
        include_str!("../domains/omnigibson.bddl"),
    ),
    (
        "navigation",
        "<stdlib>/navigation.bddl",
        include_str!("../domains/navigation.bddl"),
    ),
    (
        "deformable",
        "<stdlib>/deformable.bddl",
        include_str!("../domains/deformable.bddl"),
    ),
];

use evwm_compiler::domain::{DomainReport, DomainSet};

/// A [`DomainSet`] holding every stdlib domain, and the reports of compiling them (a stdlib
/// domain with an error is a bug in evwm; tests assert there are none).
pub fn domain_set() -> (DomainSet, Vec<DomainReport>) {
    let mut set = DomainSet::new();
    let reports = DOMAINS
        .iter()
        .map(|(_, origin, src)| set.add_source(origin, src))
        .collect();
    (set, reports)
}

pub mod batch;
pub mod kernels;
pub mod registry;
pub mod state;
pub mod table;
pub mod world;

pub use kernels::{Eval, Primitive, Profile, Truth};
pub use state::{Frame, Label, Pose, Record, Scene, SceneEntity, SceneKind};
pub use world::{Layout, WorldState};
