//! Predicate kernels: each primitive predicate's verdict **and** margin on one state.
//!
//! A verdict is three-valued ([`Truth`]): a kernel says [`Truth::Unknown`] when an input it needs
//! is missing (no pose, contacts not recorded, no joints, facts absent). A margin is a signed
//! distance to the decision boundary, positive iff the verdict is true (up to ties at exactly
//! zero); it is `NaN` when nothing it needs is known, and otherwise computed from whatever is
//! known, so an unknown verdict may still carry a usable margin. Verdicts are computed with the
//! reference's own comparisons (not from the margin's sign), so they match LIBERO bit for bit.
//!
//! - [`geom`]: On, In, Up and contact (robosuite); At (navigation).
//! - [`shape`]: ShapeMatches by Chamfer distance between part sets (deformable).
//! - [`joints`]: Open, Close, TurnOn, TurnOff with the class thresholds of [`table`].
//! - symbolic atoms (omnigibson): read from the state's `facts`, closed world; margin ±1.
//!
//! [`Profile::Libero`] reproduces LIBERO's `check_success`, quirks included;
//! [`Profile::Strict`] repairs its weak spots (see [`geom`]).

pub mod events;
pub mod geom;
pub mod joints;
pub mod shape;

use crate::world::{Layout, PredSlot, Role, Slot, WorldState};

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

/// Kleene not.
impl std::ops::Not for Truth {
    type Output = Truth;
    fn not(self) -> Truth {
        match self {
            Truth::False => Truth::True,
            Truth::Unknown => Truth::Unknown,
            Truth::True => Truth::False,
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
    pub const UNKNOWN: Eval = Eval {
        truth: Truth::Unknown,
        margin: f64::NAN,
    };
    pub fn new(truth: Truth, margin: f64) -> Eval {
        Eval { truth, margin }
    }
    pub fn known(b: bool, margin: f64) -> Eval {
        Eval {
            truth: Truth::from_bool(b),
            margin,
        }
    }
    pub fn unknown(margin: f64) -> Eval {
        Eval {
            truth: Truth::Unknown,
            margin,
        }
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
    /// LIBERO with its weak spots repaired: `On` of an object to a table zone also needs contact
    /// with the table; `In` to an object is containment in the object's box (with contact).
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

/// The threshold table moved to the crate root ([`crate::table`]); this path is kept for callers.
pub use crate::table;

/// A predicate resolved to its kernel: its row in [`crate::registry::PRIMITIVES`] (resolution,
/// evaluation and the dispatch on one state or a batch live there).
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
    /// Navigation: the agent within the goal radius of the goal.
    At,
    /// Deformable: the Chamfer distance between an object's parts and a target's parts below
    /// `tau_chamfer`.
    ShapeMatches,
    /// Event predicates that compare with the episode's first state (`moved`, `lifted`) or need
    /// the labeler's thresholds (`near`): not defined on one state, always unknown here.
    Event,
    /// Read from `facts`.
    Symbolic(PredSlot),
}

/// `Up(a)` on a state: a body's height.
pub(crate) fn up_atom(layout: &Layout, st: &WorldState, a: Slot) -> Eval {
    match (layout.entity(a).role, st.position(a)) {
        (Role::Body, Some(p)) => geom::up(&p),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registry::eval_atom;
    use crate::state::{Frame, Pose, Scene, SceneEntity, SceneKind};

    fn ent(kind: SceneKind, category: Option<&str>) -> SceneEntity {
        SceneEntity {
            category: category.map(str::to_string),
            ..SceneEntity::new(kind)
        }
    }

    /// A scene without a spec: a table with a zone, two objects, a cabinet with a drawer site.
    fn layout() -> Layout {
        let mut s = Scene::new();
        let e = &mut s.entities;
        e.insert("main_table".into(), ent(SceneKind::Fixture, Some("table")));
        e.insert(
            "bowl_1".into(),
            ent(SceneKind::Object, Some("akita_black_bowl")),
        );
        e.insert(
            "plate_1".into(),
            SceneEntity {
                half_extents: Some([0.05, 0.05, 0.01]),
                ..ent(SceneKind::Object, Some("plate"))
            },
        );
        e.insert(
            "main_table_zone".into(),
            SceneEntity {
                parent: Some(None),
                half_extents: Some([0.1, 0.1, 0.007]),
                ..ent(SceneKind::Site, None)
            },
        );
        e.insert(
            "cab_1".into(),
            SceneEntity {
                joints: Some(vec!["cab_1_a".into(), "cab_1_b".into()]),
                ..ent(SceneKind::Fixture, Some("wooden_cabinet"))
            },
        );
        e.insert(
            "cab_1_top_region".into(),
            SceneEntity {
                parent: Some(Some("cab_1".into())),
                half_extents: Some([0.1, 0.1, 0.1]),
                joints: Some(vec!["cab_1_a".into()]),
                ..ent(SceneKind::Site, None)
            },
        );
        Layout::new(None, Some(&s))
    }

    fn frame(bowl_z: f64, contacts: Option<Vec<[&str; 2]>>, joints: [f64; 2]) -> Frame {
        let mut f = Frame::new(0.0);
        f.poses
            .insert("bowl_1".into(), Pose::at([0.0, 0.0, bowl_z]));
        f.poses.insert(
            "plate_1".into(),
            Pose {
                pos: [0.0, 0.0, 0.9],
                quat_wxyz: Some([1.0, 0.0, 0.0, 0.0]),
                rot: None,
            },
        );
        f.poses.insert(
            "main_table_zone".into(),
            Pose {
                pos: [0.0, 0.0, 0.9],
                quat_wxyz: None,
                rot: Some([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
            },
        );
        f.joints.insert("cab_1_a".into(), joints[0]);
        f.joints.insert("cab_1_b".into(), joints[1]);
        f.contacts = contacts.map(|v| {
            v.into_iter()
                .map(|[a, b]| [a.to_string(), b.to_string()])
                .collect()
        });
        f
    }

    fn atom(l: &Layout, st: &WorldState, p: Profile, pred: &str, args: &[&str]) -> Truth {
        let prim = Primitive::resolve(l, pred).unwrap();
        let slots: Vec<_> = args.iter().map(|a| l.slot(a).unwrap()).collect();
        eval_atom(l, st, p, prim, &slots).truth
    }

    #[test]
    fn hovering_over_a_zone_is_on_for_libero_only() {
        let l = layout();
        assert_eq!(
            l.entity(l.slot("main_table_zone").unwrap()).target,
            l.slot("main_table")
        );
        // 5 cm above the zone, touching nothing.
        let st = l.state(&frame(0.95, Some(vec![]), [0.0, 0.0]));
        assert_eq!(
            atom(
                &l,
                &st,
                Profile::Libero,
                "on",
                &["bowl_1", "main_table_zone"]
            ),
            Truth::True
        );
        assert_eq!(
            atom(
                &l,
                &st,
                Profile::Strict,
                "on",
                &["bowl_1", "main_table_zone"]
            ),
            Truth::False
        );
        let st = l.state(&frame(
            0.95,
            Some(vec![["main_table", "bowl_1"]]),
            [0.0, 0.0],
        ));
        assert_eq!(
            atom(
                &l,
                &st,
                Profile::Strict,
                "on",
                &["bowl_1", "main_table_zone"]
            ),
            Truth::True
        );
        // Contacts not recorded: strict cannot tell.
        let st = l.state(&frame(0.95, None, [0.0, 0.0]));
        assert_eq!(
            atom(
                &l,
                &st,
                Profile::Strict,
                "on",
                &["bowl_1", "main_table_zone"]
            ),
            Truth::Unknown
        );
        assert_eq!(
            atom(
                &l,
                &st,
                Profile::Libero,
                "on",
                &["bowl_1", "main_table_zone"]
            ),
            Truth::True
        );
    }

    #[test]
    fn in_an_object() {
        let l = layout();
        let st = l.state(&frame(0.905, Some(vec![]), [0.0, 0.0]));
        assert_eq!(
            atom(&l, &st, Profile::Libero, "in", &["bowl_1", "plate_1"]),
            Truth::False
        );
        assert_eq!(
            atom(&l, &st, Profile::Strict, "in", &["bowl_1", "plate_1"]),
            Truth::False
        );
        let st = l.state(&frame(0.905, Some(vec![["bowl_1", "plate_1"]]), [0.0, 0.0]));
        // LIBERO raises here; strict tests containment in the plate's box.
        assert_eq!(
            atom(&l, &st, Profile::Libero, "in", &["bowl_1", "plate_1"]),
            Truth::Unknown
        );
        assert_eq!(
            atom(&l, &st, Profile::Strict, "in", &["bowl_1", "plate_1"]),
            Truth::True
        );
        let st = l.state(&frame(0.95, Some(vec![["bowl_1", "plate_1"]]), [0.0, 0.0]));
        assert_eq!(
            atom(&l, &st, Profile::Strict, "in", &["bowl_1", "plate_1"]),
            Truth::False
        );
        // On to an object needs contact; unknown when contacts were not recorded.
        let st = l.state(&frame(0.95, None, [0.0, 0.0]));
        assert_eq!(
            atom(&l, &st, Profile::Libero, "on", &["bowl_1", "plate_1"]),
            Truth::Unknown
        );
        assert_eq!(
            atom(&l, &st, Profile::Libero, "on", &["plate_1", "bowl_1"]),
            Truth::False
        );
    }

    #[test]
    fn joints_any_and_all() {
        let l = layout();
        let t = |q: [f64; 2], pred: &str, x: &str| {
            atom(
                &l,
                &l.state(&frame(0.9, None, q)),
                Profile::Libero,
                pred,
                &[x],
            )
        };
        assert_eq!(t([-0.15, 0.0], "open", "cab_1"), Truth::True);
        assert_eq!(t([-0.15, 0.0], "close", "cab_1"), Truth::False);
        assert_eq!(
            t([0.0, 0.0], "close", "cab_1"),
            Truth::False,
            "q = 0 is not closed"
        );
        assert_eq!(t([0.001, 0.002], "close", "cab_1"), Truth::True);
        assert_eq!(
            t([0.001, -0.15], "open", "cab_1_top_region"),
            Truth::False,
            "the site has only joint a"
        );
        assert_eq!(t([-0.15, 0.0], "open", "cab_1_top_region"), Truth::True);
        // A joint without a recorded position: Kleene.
        let mut f = frame(0.9, None, [-0.15, 0.0]);
        f.joints.remove("cab_1_b");
        let st = l.state(&f);
        assert_eq!(
            atom(&l, &st, Profile::Libero, "open", &["cab_1"]),
            Truth::True
        );
        assert_eq!(
            atom(&l, &st, Profile::Libero, "close", &["cab_1"]),
            Truth::False
        );
        f.joints.insert("cab_1_a".into(), 0.003);
        assert_eq!(
            atom(&l, &l.state(&f), Profile::Libero, "close", &["cab_1"]),
            Truth::Unknown
        );
        // Not articulated: unknown.
        assert_eq!(
            atom(&l, &st, Profile::Libero, "open", &["plate_1"]),
            Truth::Unknown
        );
    }

    #[test]
    fn a_planner_state_without_json() {
        let l = layout();
        let (bowl, zone) = (
            l.slot("bowl_1").unwrap(),
            l.slot("main_table_zone").unwrap(),
        );
        let mut st = WorldState::new(&l);
        assert_eq!(
            eval_atom(&l, &st, Profile::Libero, Primitive::On, &[bowl, zone]).truth,
            Truth::Unknown
        );
        st.set_pose(bowl, nalgebra::Vector3::new(0.01, 0.0, 0.91), None);
        st.set_pose(
            zone,
            nalgebra::Vector3::new(0.0, 0.0, 0.9),
            Some(nalgebra::Matrix3::identity()),
        );
        let e = eval_atom(&l, &st, Profile::Libero, Primitive::On, &[bowl, zone]);
        assert_eq!(e.truth, Truth::True);
        // d = (0.01, 0, 0.01): the tightest bound is d_z − (h_z − 0.005) = 0.01 − 0.002.
        assert!((e.margin - 0.008).abs() < 1e-12, "margin {}", e.margin);
        st.set_contact(bowl, l.slot("main_table").unwrap());
        assert_eq!(
            eval_atom(&l, &st, Profile::Strict, Primitive::On, &[bowl, zone]).truth,
            Truth::True
        );
    }
}
