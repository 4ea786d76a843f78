//! Predicate kernels: each primitive predicate's verdict **and** margin on one state.
//!
//! A verdict is three-valued ([`Truth`]): a kernel says [`Truth::Unknown`] when an input it needs
//! is missing (no pose, contacts not recorded, no joints, facts absent). A margin is a signed
//! distance to the decision boundary, positive iff the verdict is true (up to ties at exactly
//! zero); it is `NaN` when nothing it needs is known, and otherwise computed from whatever is
//! known, so an unknown verdict may still carry a usable margin. Verdicts are computed with the
//! reference's own comparisons (not from the margin's sign), so they match LIBERO bit for bit.
//!
//! - [`geom`]: On, In, Up and contact (robosuite).
//! - [`joints`]: Open, Close, TurnOn, TurnOff with the class thresholds of [`table`].
//! - symbolic atoms (omnigibson): read from the state's `facts`, closed world; margin ±1.
//!
//! [`Profile::Libero`] reproduces LIBERO's `check_success`, quirks included;
//! [`Profile::Strict`] repairs its weak spots (see [`geom`]).

pub mod geom;
pub mod joints;
pub mod table;

use crate::world::{DomainKind, Layout, PredSlot, Role, Slot, WorldState};

/// Kleene's three truth values, ordered False < Unknown < True so that `and` is `min` and `or`
/// is `max`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Truth {
    False,
    Unknown,
    True,
}

impl Truth {
    pub fn from_bool(b: bool) -> Truth {
        if b {
            Truth::True
        } else {
            Truth::False
        }
    }
    pub fn not(self) -> Truth {
        match self {
            Truth::False => Truth::True,
            Truth::Unknown => Truth::Unknown,
            Truth::True => Truth::False,
        }
    }
    pub fn and(self, o: Truth) -> Truth {
        self.min(o)
    }
    pub fn or(self, o: Truth) -> Truth {
        self.max(o)
    }
    /// `Some(b)` when known.
    pub fn known(self) -> Option<bool> {
        match self {
            Truth::False => Some(false),
            Truth::Unknown => None,
            Truth::True => Some(true),
        }
    }
}

impl From<Option<bool>> for Truth {
    fn from(b: Option<bool>) -> Truth {
        match b {
            Some(b) => Truth::from_bool(b),
            None => Truth::Unknown,
        }
    }
}

/// A verdict and its margin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eval {
    pub truth: Truth,
    pub margin: f64,
}

impl Eval {
    pub const UNKNOWN: Eval = Eval { truth: Truth::Unknown, margin: f64::NAN };
    pub fn new(truth: Truth, margin: f64) -> Eval {
        Eval { truth, margin }
    }
    pub fn known(b: bool, margin: f64) -> Eval {
        Eval { truth: Truth::from_bool(b), margin }
    }
    pub fn unknown(margin: f64) -> Eval {
        Eval { truth: Truth::Unknown, margin }
    }
}

/// `min` ignoring NaN (an unknown margin), NaN only when both are.
pub fn min_margin(a: f64, b: f64) -> f64 {
    a.min(b)
}
/// `max` ignoring NaN, NaN only when both are.
pub fn max_margin(a: f64, b: f64) -> f64 {
    a.max(b)
}

/// Which semantics the geometric kernels follow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Profile {
    /// LIBERO's `check_success`, bit for bit, weaknesses included.
    #[default]
    Libero,
    /// LIBERO with its weak spots repaired: `On` to a table zone also needs contact with the
    /// table; `In` to an object is containment in the object's box (with contact).
    Strict,
}

impl Profile {
    pub fn name(self) -> &'static str {
        match self {
            Profile::Libero => "libero",
            Profile::Strict => "strict",
        }
    }
    pub fn from_name(s: &str) -> Option<Profile> {
        match s {
            "libero" => Some(Profile::Libero),
            "strict" => Some(Profile::Strict),
            _ => None,
        }
    }
}

/// A predicate resolved to its kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Primitive {
    On,
    In,
    Open,
    Close,
    TurnOn,
    TurnOff,
    Up,
    InContact,
    /// Event predicates that compare with the episode's first state (`moved`, `lifted`) or need
    /// the labeler's thresholds (`near`): not defined on one state, always unknown here.
    Event,
    /// Read from `facts`.
    Symbolic(PredSlot),
}

impl Primitive {
    /// The kernel for predicate `name` in `layout`'s domain; `None` when there is none (a
    /// symbolic predicate the layout has not registered, or an unknown geometric one).
    pub fn resolve(layout: &Layout, name: &str) -> Option<Primitive> {
        match layout.domain {
            DomainKind::Symbolic => layout.predicate_slot(name).map(Primitive::Symbolic),
            DomainKind::Geometric => Some(match name {
                "on" => Primitive::On,
                "in" => Primitive::In,
                "open" => Primitive::Open,
                "close" => Primitive::Close,
                "turnon" => Primitive::TurnOn,
                "turnoff" => Primitive::TurnOff,
                "up" => Primitive::Up,
                "incontact" => Primitive::InContact,
                "moved" | "lifted" | "near" => Primitive::Event,
                _ => return None,
            }),
        }
    }

    /// The number of arguments, `None` for symbolic predicates (any).
    pub fn arity(self) -> Option<usize> {
        use Primitive::*;
        match self {
            On | In | InContact => Some(2),
            Open | Close | TurnOn | TurnOff | Up => Some(1),
            Event | Symbolic(_) => None,
        }
    }
}

/// Evaluate one atom. `args` must have the primitive's arity (a wrong arity is unknown).
pub fn eval_atom(layout: &Layout, st: &WorldState, profile: Profile, prim: Primitive, args: &[Slot]) -> Eval {
    use Primitive::*;
    match (prim, args) {
        (On, &[a, b]) => geom::on(layout, st, profile, a, b),
        (In, &[a, b]) => geom::inside(layout, st, profile, a, b),
        (Up, &[a]) => match (layout.entity(a).role, st.position(a)) {
            (Role::Body, Some(p)) => geom::up(&p),
            _ => Eval::UNKNOWN,
        },
        (InContact, &[a, b]) => geom::contact_term(st.in_contact(a, b)),
        (Open, &[x]) => joints::articulated(layout, st, x, joints::State::Open),
        (Close, &[x]) => joints::articulated(layout, st, x, joints::State::Close),
        (TurnOn, &[x]) => joints::articulated(layout, st, x, joints::State::TurnOn),
        (TurnOff, &[x]) => joints::articulated(layout, st, x, joints::State::TurnOff),
        (Symbolic(p), args) => symbolic(st, p, args),
        _ => Eval::UNKNOWN,
    }
}

/// A symbolic atom: true iff listed in `facts`; unknown when `facts` is absent. Margin +1 / −1
/// (a symbolic atom has no distance; the unit keeps signs meaningful through connectives).
pub fn symbolic(st: &WorldState, pred: PredSlot, args: &[Slot]) -> Eval {
    match &st.facts {
        None => Eval::UNKNOWN,
        Some(f) => {
            let b = f.contains(pred, args);
            Eval::known(b, if b { 1.0 } else { -1.0 })
        }
    }
}
