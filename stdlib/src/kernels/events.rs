//! Event kernels: predicates defined on a pair of states (s₀, s_t) and the labeler's thresholds.
//!
//! `moved`, `lifted` and `near` are declared in `robosuite.bddl` and resolve to
//! [`super::Primitive::Event`]; on one state they are unknown ([`crate::registry::eval_atom`]). Given the
//! episode's first state s₀ and the thresholds of the spec's `(:verifier ...)` section
//! ([`Thresholds`]) they are:
//!
//! | atom | true iff | margin |
//! |---|---|---|
//! | `moved(o)` | ‖p_o(t) − p_o(0)‖ > τ_move | ‖p_o(t) − p_o(0)‖ − τ_move |
//! | `lifted(o)` | z_o(t) − z_o(0) > τ_lift | z_o(t) − z_o(0) − τ_lift |
//! | `near(a, b)` | ‖p_a(t) − p_b(t)‖ < τ_place | τ_place − ‖p_a(t) − p_b(t)‖ |
//!
//! Positions are the same as the geometric kernels' (body origins, site centres); a position
//! missing from either state makes the atom unknown (margin NaN). `near(a, b)` between two
//! entities of the spec uses τ_place (an object at its target); nearness to the end-effector,
//! which the spec cannot name, is the labeler's `near_eef(o)` channel and uses τ_eef.

use super::Eval;
use crate::world::{Layout, Slot, WorldState};
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Which event predicate an [`super::Primitive::Event`] atom is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EventPred {
    Moved,
    Lifted,
    Near,
}

impl EventPred {
    pub fn from_name(name: &str) -> Option<EventPred> {
        match name {
            "moved" => Some(EventPred::Moved),
            "lifted" => Some(EventPred::Lifted),
            "near" => Some(EventPred::Near),
            _ => None,
        }
    }
    pub fn arity(self) -> usize {
        match self {
            EventPred::Moved | EventPred::Lifted => 1,
            EventPred::Near => 2,
        }
    }
}

/// The labeler's thresholds (metres, radians for revolute joints).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thresholds {
    pub tau_move: f64,
    pub tau_eef: f64,
    pub tau_place: f64,
    pub tau_lift: f64,
    pub tau_j: f64,
}

impl Default for Thresholds {
    /// The defaults of `evwm_compiler::graph::VERIFIER_OPTIONS`.
    fn default() -> Self {
        Thresholds::from_options(&std::collections::BTreeMap::new())
    }
}

impl Thresholds {
    /// From a `(:verifier ...)` map; options not set take the documented defaults.
    pub fn from_options(cfg: &evwm_compiler::graph::VerifierConfig) -> Self {
        let get = |k: &str| evwm_compiler::graph::verifier_option(cfg, k);
        Thresholds {
            tau_move: get("tau_move"),
            tau_eef: get("tau_eef"),
            tau_place: get("tau_place"),
            tau_lift: get("tau_lift"),
            tau_j: get("tau_j"),
        }
    }
}

/// `moved`: displacement from s₀ above τ.
pub fn moved(p0: &V3, pt: &V3, tau: f64) -> Eval {
    let d = (pt - p0).norm();
    Eval::known(d > tau, d - tau)
}

/// `lifted`: rise above the initial height beyond τ.
pub fn lifted(p0: &V3, pt: &V3, tau: f64) -> Eval {
    let dz = pt.z - p0.z;
    Eval::known(dz > tau, dz - tau)
}

/// `near`: distance below τ.
pub fn near(pa: &V3, pb: &V3, tau: f64) -> Eval {
    let d = (pa - pb).norm();
    Eval::known(d < tau, tau - d)
}

/// An event atom on (s₀, s_t). A wrong arity or a slot outside `layout` gives unknown.
pub fn eval_event(
    layout: &Layout,
    s0: &WorldState,
    st: &WorldState,
    pred: EventPred,
    args: &[Slot],
    th: &Thresholds,
) -> Eval {
    if args.len() != pred.arity() || args.iter().any(|&a| a as usize >= layout.len()) {
        return Eval::UNKNOWN;
    }
    match pred {
        EventPred::Moved => match (s0.position(args[0]), st.position(args[0])) {
            (Some(p0), Some(pt)) => moved(&p0, &pt, th.tau_move),
            _ => Eval::UNKNOWN,
        },
        EventPred::Lifted => match (s0.position(args[0]), st.position(args[0])) {
            (Some(p0), Some(pt)) => lifted(&p0, &pt, th.tau_lift),
            _ => Eval::UNKNOWN,
        },
        EventPred::Near => match (st.position(args[0]), st.position(args[1])) {
            (Some(a), Some(b)) => near(&a, &b, th.tau_place),
            _ => Eval::UNKNOWN,
        },
    }
}
