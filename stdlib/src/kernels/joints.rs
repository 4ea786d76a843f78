//! Articulation kernels: `Open`, `Close`, `TurnOn`, `TurnOff`.
//!
//! An entity's joints are its own (a fixture) or the site's (a region on a fixture), tested with
//! the class thresholds of [`crate::table::JOINT_CLASSES`] (a site uses its parent's class).
//! As in LIBERO, `Open` and `TurnOn` hold when **any** joint passes, `Close` and `TurnOff` when
//! **every** joint passes; the tests are strict where LIBERO's are, so q = 0 is neither closed nor
//! off for the cabinets and the stove.
//!
//! Unknowns: no joint list, an empty one, or a class without the asked state give unknown; a
//! joint without a recorded position is unknown and combines by Kleene's any/all (any: true if
//! one passes; all: false if one fails).
//!
//! Margin of one joint test `q cmp c`: `c − q` for `<`, `q − c` for `>`/`≥` (radians or metres);
//! any = max over joints, all = min.

use super::{Eval, Truth};
use crate::table::{Cmp, JointTest};
use crate::world::{Layout, Slot, WorldState};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum State {
    Open,
    Close,
    TurnOn,
    TurnOff,
}

/// One joint test.
pub fn test(t: &JointTest, q: f64) -> Eval {
    match t.cmp {
        Cmp::Lt => Eval::known(q < t.value, t.value - q),
        Cmp::Gt => Eval::known(q > t.value, q - t.value),
        Cmp::Ge => Eval::known(q >= t.value, q - t.value),
    }
}

/// Kleene any (`all = false`) or all (`all = true`) of one test over joint positions.
pub fn quantify(t: &JointTest, qs: impl IntoIterator<Item = Option<f64>>, all: bool) -> Eval {
    let mut truth = if all { Truth::True } else { Truth::False };
    let mut margin = if all {
        f64::INFINITY
    } else {
        f64::NEG_INFINITY
    };
    let mut any_joint = false;
    for q in qs {
        any_joint = true;
        let e = match q {
            Some(q) => test(t, q),
            None => Eval::UNKNOWN,
        };
        if all {
            truth = truth.and(e.truth);
            margin = margin.min(e.margin);
        } else {
            truth = truth.or(e.truth);
            margin = margin.max(e.margin);
        }
    }
    if !any_joint {
        return Eval::UNKNOWN;
    }
    if margin.is_infinite() {
        // Every joint was unknown.
        margin = f64::NAN;
    }
    Eval::new(truth, margin)
}

/// `Open`/`Close`/`TurnOn`/`TurnOff` of entity `x`.
pub fn articulated(layout: &Layout, st: &WorldState, x: Slot, which: State) -> Eval {
    let e = layout.entity(x);
    let (Some(class), Some(joints)) = (e.joint_class, e.joints.as_ref()) else {
        return Eval::UNKNOWN;
    };
    let Some((t, all)) = which.test(&class) else {
        return Eval::UNKNOWN;
    };
    quantify(&t, joints.iter().map(|&j| st.joint(j)), all)
}

impl State {
    /// The class's test for this state and whether every joint must pass it (`Close` and
    /// `TurnOff`: all joints; `Open` and `TurnOn`: any); `None` when the class has no such
    /// state.
    pub fn test(self, class: &crate::table::JointClass) -> Option<(JointTest, bool)> {
        match self {
            State::Open => class.open.map(|t| (t, false)),
            State::Close => class.close.map(|t| (t, true)),
            State::TurnOn => class.turn_on.map(|t| (t, false)),
            State::TurnOff => class.turn_off.map(|t| (t, true)),
        }
    }
}
