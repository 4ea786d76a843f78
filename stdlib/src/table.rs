//! The robosuite domain's numbers, in one place: LIBERO's thresholds, joint classes and default
//! site sizes, as `../shared/SEMANTICS.md` records them from LIBERO's released code. Kernels
//! read nothing else; a new articulated class or site is a new row here.

/// `On(a, b)` to an object or fixture: ‖xy_a − xy_b‖ must be below this (metres).
pub const ON_XY_TOLERANCE: f64 = 0.03;
/// `On(a, s)` to a site: d_z must exceed h_z minus this.
pub const ON_SITE_BELOW: f64 = 0.005;
/// `On(a, s)` to a site: d_z must stay below h_z plus this (LIBERO's `other_height`).
pub const ON_SITE_ABOVE: f64 = 0.10;
/// `In(a, s)` to a site: the box's lower z bound is lowered by this.
pub const IN_SITE_Z_SLACK: f64 = 0.01;
/// `Up(x)`: z_x must be at least this (metres, world frame).
pub const UP_HEIGHT: f64 = 1.0;
/// `At(a, g)` (navigation): default goal radius, the `tau_g` of
/// `evwm_compiler::graph::VERIFIER_OPTIONS` (PointMaze's success radius).
pub const GOAL_RADIUS: f64 = 0.5;
/// `ShapeMatches(r, g)` (deformable): default Chamfer threshold, the `tau_chamfer` of
/// `evwm_compiler::graph::VERIFIER_OPTIONS`: a tenth of the benchmark rope's length (2.5), so a
/// rope whose every point lies within about 0.12 of the target (and vice versa) matches.
pub const CHAMFER_THRESHOLD: f64 = 0.25;
/// Workspace zones built from a spec's `:ranges`: half-height of the site box.
pub const ZONE_HALF_HEIGHT: f64 = 0.007;
/// Margin contributed by a required contact that is absent (a nominal gap, metres). A contact
/// that is present contributes nothing, so it never caps a geometric margin.
pub const CONTACT_MARGIN: f64 = 0.01;

/// Table surfaces: declared in specs, but not entities with poses at evaluation time. Any entity
/// whose category is `table` or one of these, or whose name is one of these, is a surface.
pub const TABLE_SURFACES: &[&str] = &[
    "table",
    "main_table",
    "kitchen_table",
    "living_room_table",
    "study_table",
    "coffee_table",
    "floor",
    "countertop",
];

/// How a joint position is compared with a class threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cmp {
    /// q < value
    Lt,
    /// q > value
    Gt,
    /// q ≥ value
    Ge,
}

/// One joint test: `q cmp value`. Margin: `value − q` for `Lt`, `q − value` for `Gt`/`Ge`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointTest {
    pub cmp: Cmp,
    pub value: f64,
}

const fn lt(value: f64) -> Option<JointTest> {
    Some(JointTest {
        cmp: Cmp::Lt,
        value,
    })
}
const fn gt(value: f64) -> Option<JointTest> {
    Some(JointTest {
        cmp: Cmp::Gt,
        value,
    })
}
const fn ge(value: f64) -> Option<JointTest> {
    Some(JointTest {
        cmp: Cmp::Ge,
        value,
    })
}

/// An articulated class: its tests (None where the class has no such state) and the default
/// joints of a fixture of this class, as suffixes of the fixture's name (`{name}_{suffix}`),
/// used when the scene does not list them.
#[derive(Clone, Copy, Debug)]
pub struct JointClass {
    pub category: &'static str,
    pub open: Option<JointTest>,
    pub close: Option<JointTest>,
    pub turn_on: Option<JointTest>,
    pub turn_off: Option<JointTest>,
    pub default_joints: &'static [&'static str],
}

/// LIBERO's class thresholds (strict where LIBERO is strict: q = 0 is neither closed nor off for
/// the cabinets and the stove).
pub const JOINT_CLASSES: &[JointClass] = &[
    JointClass {
        category: "wooden_cabinet",
        open: lt(-0.14),
        close: gt(0.0),
        turn_on: None,
        turn_off: None,
        default_joints: &["top_level", "middle_level", "bottom_level"],
    },
    JointClass {
        category: "white_cabinet",
        open: lt(-0.14),
        close: gt(0.0),
        turn_on: None,
        turn_off: None,
        default_joints: &[],
    },
    JointClass {
        category: "microwave",
        open: lt(-1.3),
        close: gt(-0.005),
        turn_on: None,
        turn_off: None,
        default_joints: &[],
    },
    JointClass {
        category: "short_cabinet",
        open: gt(0.10),
        close: lt(0.0),
        turn_on: None,
        turn_off: None,
        default_joints: &[],
    },
    JointClass {
        category: "short_fridge",
        open: gt(2.0),
        close: lt(0.0),
        turn_on: None,
        turn_off: None,
        default_joints: &[],
    },
    JointClass {
        category: "flat_stove",
        open: None,
        close: None,
        turn_on: ge(0.5),
        turn_off: lt(0.0),
        default_joints: &["button"],
    },
];

pub fn joint_class(category: &str) -> Option<&'static JointClass> {
    JOINT_CLASSES.iter().find(|c| c.category == category)
}

/// Default size and joints of a site on a target of some category, used when the scene does not
/// give them (the LIBERO-goal scene's values). Joints are suffixes of the parent's name.
#[derive(Clone, Copy, Debug)]
pub struct SiteDefault {
    pub target_category: &'static str,
    /// The region's name under `:regions` (`top_region`).
    pub region: &'static str,
    pub half_extents: [f64; 3],
    pub joints: &'static [&'static str],
}

pub const SITE_DEFAULTS: &[SiteDefault] = &[
    SiteDefault {
        target_category: "wooden_cabinet",
        region: "top_region",
        half_extents: [0.02993, 0.07561, 0.10224],
        joints: &["top_level"],
    },
    SiteDefault {
        target_category: "wooden_cabinet",
        region: "middle_region",
        half_extents: [0.02993, 0.07561, 0.10224],
        joints: &["middle_level"],
    },
    SiteDefault {
        target_category: "wooden_cabinet",
        region: "bottom_region",
        half_extents: [0.02993, 0.07561, 0.10224],
        joints: &["bottom_level"],
    },
    SiteDefault {
        target_category: "wooden_cabinet",
        region: "top_side",
        half_extents: [0.12534, 0.09438, 0.00147],
        joints: &[],
    },
    SiteDefault {
        target_category: "flat_stove",
        region: "cook_region",
        half_extents: [0.075, 0.075, 0.0025],
        joints: &[],
    },
    SiteDefault {
        target_category: "wine_rack",
        region: "top_region",
        half_extents: [0.10087, 0.022, 0.00251],
        joints: &[],
    },
];

pub fn site_default(target_category: &str, region: &str) -> Option<&'static SiteDefault> {
    SITE_DEFAULTS
        .iter()
        .find(|s| s.target_category == target_category && s.region == region)
}
