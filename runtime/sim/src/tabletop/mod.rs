//! The LIBERO-goal tabletop on rapier3d: a table, a wooden cabinet with three prismatic
//! drawers and a top side, a flat stove with a revolute knob, a wine rack with a tilted top
//! region, the plate, bowl, cream cheese and wine bottle as dynamic bodies, and a floating
//! gripper driven by 7-D actions at 20 Hz.
//!
//! Layout follows the real LIBERO scene (`../shared/fixtures/libero-logs`): the table top is
//! at z = [`TABLE_TOP`]; fixtures and objects stand where the spec's `:init` puts them, each
//! site sits where LIBERO's does relative to its fixture (drawer regions ride on their drawers),
//! and the scene lists kinds, categories, parents, half-extents and joints by LIBERO's names
//! (`wooden_cabinet_1_top_level`, `flat_stove_1_button`), so the compiled LIBERO goal evaluates
//! on the frames with the `libero` profile.
//!
//! - **Placement** (`reset`): each object and fixture with an `:init` literal `(On x zone)`
//!   on a table zone is placed uniformly in the zone's first `:ranges` rectangle with a yaw
//!   uniform in its first `:yaw_rotation` pair (0 without one), as LIBERO's region sampler
//!   does; `Open`/`Close`/`Turnon`/`Turnoff` literals place the joints uniformly in LIBERO's
//!   init ranges (`SEMANTICS.md`), other joints start at 0 as in LIBERO. Then the world settles
//!   for [`SETTLE_STEPS`] physics steps before frame 0.
//! - **Drawers** are dynamic trays on prismatic joints over [−0.16, 0.01] (q < 0 pulls the
//!   drawer out of the cabinet's front); the **knob** a revolute joint over [−0.005, 2.1]
//!   about the stove's z axis. Both joints carry a velocity motor with target 0 as friction, so
//!   they stay where they are unless pushed. Joint values are read from the bodies' relative
//!   poses.
//! - **Gripper**: a dynamic body without gravity (so fixed geometry stops it: it cannot pass
//!   through the cabinet), servoed each physics step towards a goal pose. An action is
//!   (Δx, Δy, Δz, Δrx, Δry, Δrz, g) in [−1, 1]: the goal moves by [`POS_SCALE`] m and rotates by
//!   [`ROT_SCALE`] rad (world axes) per unit per step, and is kept within [`GOAL_LEASH`] of
//!   the gripper so it never winds up against an obstacle; g > 0 closes the fingers, g ≤ 0
//!   opens them (robosuite's sign).
//! - **Grasp model**: a grasp constraint. Two finger colliders close towards each other by
//!   [`FINGER_SPEED`] per physics step, each on its own: a finger whose inner face touches a
//!   movable body stops there while the other comes up to it (it may pass the gripper's
//!   axis, not the other finger), so a grasp off centre does not press into the object. When
//!   both touch the same dynamic object (rapier's narrow phase reports an active contact of
//!   each finger with it) a fixed joint between the gripper and the object at their current
//!   relative pose engages and the fingers stop. Opening removes the joint; a finger whose
//!   back is against something opens no further. Without both contacts there is no grasp,
//!   whatever the command. The observed finger value is half the gap between the fingers.
//! - **Frames**: poses of the objects, fixtures, the gripper (`robot0_eef`, scene kind
//!   `agent`) and every site the spec's regions name (with `rot`), the four joints, contacts
//!   from the narrow phase as entity pairs, the action.

//!
//! The module is the scene, its physics and its rendering; [`spec`] reads what a robosuite spec
//! asks for ([`TabletopSpec`]), [`expert`] holds the scripted experts.

use super::physics::Physics;
use super::render::{palette, Image, View};
use super::rng::{derive, Rng};
use super::{Render, SimError, Task};
use evwm_compiler::graph::{EntityKind, Graph, Node};
use evwm_stdlib::kernels::table;
use evwm_stdlib::state::{Frame, Pose, Scene, SceneEntity, SceneKind};
use rapier3d::prelude::*;
use std::f64::consts::PI;

pub mod expert;
pub mod skills;
pub mod spec;
pub use expert::*;
pub use skills::*;
pub use spec::*;

/// Height of the table top (m).
pub const TABLE_TOP: f64 = 0.9;
/// The table top's half-sizes along world x and y (centred on the origin).
pub const TABLE_HALF: [f64; 2] = [0.5, 0.6];
/// Height of the workspace zones' site centres (LIBERO's: 5 mm under the top).
pub const ZONE_Z: f64 = 0.895;
/// Physics step (s).
pub const PHYSICS_DT: f64 = 0.005;
/// Physics steps per control step (20 Hz control).
pub const SUBSTEPS: usize = 10;
/// Physics steps run at reset before frame 0.
pub const SETTLE_STEPS: usize = 40;
/// Goal translation per unit action per step (m), as robosuite's OSC_POSE.
pub const POS_SCALE: f64 = 0.05;
/// Goal rotation per unit action per step (rad).
pub const ROT_SCALE: f64 = 0.5;
/// The goal position stays within this of the gripper (m).
pub const GOAL_LEASH: f64 = 0.06;
/// Gripper servo gains (1/s) and speed limits (m/s, rad/s).
const K_LIN: f64 = 30.0;
const K_ANG: f64 = 20.0;
const MAX_LIN: f64 = 1.0;
const MAX_ANG: f64 = 4.0;
/// The gripper's mass (kg) and rotational inertia (kg·m², about each axis): a wrist stiff
/// enough that a bottle held by the neck does not swing it.
const GRIPPER_INERTIA: f64 = 0.5;
/// Actuator limits: the most the servo changes the velocity per second (m/s², rad/s²).
const MAX_ACC: f64 = 20.0;
const MAX_ANG_ACC: f64 = 2000.0;
/// Fingers: half the open gap (m), closing speed per physics step (m), half-sizes.
pub const FINGER_OPEN: f64 = 0.045;
pub const FINGER_SPEED: f64 = 0.0015;
const FINGER_HALF: [f64; 3] = [0.01, 0.006, 0.03];
/// Which side of the gripper's axis each finger is on, along the gripper's y (the +y finger
/// first).
const FINGER_SIDE: [f64; 2] = [1.0, -1.0];
/// The least half finger gap at which the fingers can hold something between them (m): the
/// thinnest thing grasped is the bowl's 8 mm wall (half gap 4 mm).
pub const PINCH_MIN_GAP: f64 = 0.001;
/// Drawer joint range (m) and knob range (rad).
pub const DRAWER_RANGE: [f64; 2] = [-0.16, 0.01];
pub const KNOB_RANGE: [f64; 2] = [-0.005, 2.1];
/// Where the gripper starts.
pub const GRIPPER_START: [f64; 3] = [-0.1, 0.05, 1.3];
/// The gripper's entity name.
pub const EEF: &str = "robot0_eef";

/// Wine bottle: body radius, body height, neck radius, total height (origin at the base).
pub const BOTTLE: [f64; 4] = [0.035, 0.18, 0.014, 0.28];
/// Drawer levels: local z of each drawer region's centre (bottom, middle, top).
const LEVELS: [(&str, f64); 3] = [("bottom", 0.04701), ("middle", 0.1169), ("top", 0.18563)];
/// The knob's base on the stove (stove frame).
const KNOB_LOCAL: [f64; 3] = [-0.03, 0.07, 0.01];
/// Cabinet shell centre in its frame (xy) and outer half-sizes.
const CAB_C: [f64; 2] = [0.0035, 0.013];
const CAB_HALF: [f64; 2] = [0.125, 0.095];
const CAB_TOP: f64 = 0.2215;
/// The plate: a flat disc, radius and half thickness.
const PLATE_R: f64 = 0.07;
const PLATE_HALF_H: f64 = 0.008;
/// The stove's plate in its frame (xy): centre and half-sizes; the rack's footprint half-size.
const STOVE_C: [f64; 2] = [0.10, 0.0];
const STOVE_HALF: [f64; 2] = [0.16, 0.11];
const RACK_HALF: [f64; 2] = [0.12, 0.12];
/// The wine rack's top-region site in the rack frame: position and tilt about x (rad).
const RACK_SITE: [f64; 3] = [0.0, -0.08003, 0.21745];
const RACK_TILT: f64 = -1.091_383; // atan2(−0.887011, 0.461749)

// ---- f64 rigid motions: nalgebra's `UnitQuaternion` and `Isometry3` (re-exported by rapier) ----

use na::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
pub use rapier3d::na;

pub type V3 = [f64; 3];
/// A rotation (nalgebra's unit quaternion).
pub type Q = UnitQuaternion<f64>;

fn v3(a: V3) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}
fn arr(v: Vector3<f64>) -> V3 {
    [v.x, v.y, v.z]
}
fn add(a: V3, b: V3) -> V3 {
    arr(v3(a) + v3(b))
}
fn sub(a: V3, b: V3) -> V3 {
    arr(v3(a) - v3(b))
}
fn scale(a: V3, s: f64) -> V3 {
    arr(v3(a) * s)
}
fn norm(a: V3) -> f64 {
    v3(a).norm()
}
fn qmul(a: Q, b: Q) -> Q {
    a * b
}
fn qconj(q: Q) -> Q {
    q.inverse()
}
/// Rotation by a scaled axis (axis · angle).
pub fn qexp(w: V3) -> Q {
    UnitQuaternion::from_scaled_axis(v3(w))
}
/// The scaled axis of a rotation (shortest way).
pub fn qlog(q: Q) -> V3 {
    arr(q.scaled_axis())
}
fn qrot(q: Q, v: V3) -> V3 {
    arr(q * v3(v))
}
fn yaw(a: f64) -> Q {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}
/// A rotation's quaternion as w, x, y, z.
pub fn wxyz(q: &Q) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}
/// A unit quaternion from w, x, y, z (normalised; identity when degenerate).
pub fn from_wxyz(q: [f64; 4]) -> Q {
    let u = Quaternion::new(q[0], q[1], q[2], q[3]);
    if u.norm() > 0.0 && u.norm().is_finite() {
        UnitQuaternion::from_quaternion(u)
    } else {
        UnitQuaternion::identity()
    }
}
/// Row-major rotation matrix (frame to world).
fn qmat(q: Q) -> [f64; 9] {
    let m = q.to_rotation_matrix();
    let m = m.matrix();
    [
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ]
}

/// A rigid transform in f64: position and rotation, composed as nalgebra's `Isometry3`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iso {
    pub p: V3,
    pub q: Q,
}

impl Iso {
    pub fn id() -> Iso {
        Iso::new([0.0; 3], UnitQuaternion::identity())
    }
    pub fn new(p: V3, q: Q) -> Iso {
        Iso { p, q }
    }
    pub fn at(p: V3) -> Iso {
        Iso::new(p, UnitQuaternion::identity())
    }
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(self.p[0], self.p[1], self.p[2]), self.q)
    }
    pub fn from_isometry(i: Isometry3<f64>) -> Iso {
        Iso::new(arr(i.translation.vector), i.rotation)
    }
    pub fn mul(&self, o: &Iso) -> Iso {
        Iso::from_isometry(self.isometry() * o.isometry())
    }
    pub fn inverse(&self) -> Iso {
        Iso::from_isometry(self.isometry().inverse())
    }
    pub fn apply(&self, v: V3) -> V3 {
        let p = self.isometry() * na::Point3::new(v[0], v[1], v[2]);
        [p.x, p.y, p.z]
    }
    fn from_pose(p: &Pose) -> Iso {
        Iso::new(
            p.pos,
            from_wxyz(p.quat_wxyz.unwrap_or([1.0, 0.0, 0.0, 0.0])),
        )
    }
    fn body_pose(&self) -> Pose {
        Pose {
            pos: self.p,
            quat_wxyz: Some(wxyz(&self.q)),
            rot: None,
        }
    }
    fn site_pose(&self) -> Pose {
        Pose {
            pos: self.p,
            quat_wxyz: None,
            rot: Some(qmat(self.q)),
        }
    }
}

// ---- conversions to rapier's f32 types (builders only; state is read back via Physics) ----

fn rv(v: V3) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}
fn rpose(i: &Iso) -> rapier3d::math::Pose {
    let q = i.q;
    rapier3d::math::Pose::from_parts(
        rv(i.p),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}
fn cuboid(half: V3, at: Iso) -> ColliderBuilder {
    ColliderBuilder::cuboid(half[0] as f32, half[1] as f32, half[2] as f32).position(rpose(&at))
}
/// A cylinder along the local z axis (rapier's are along y), centred at `at`.
fn zcyl(half_height: f64, radius: f64, at: V3) -> ColliderBuilder {
    let q = qexp([PI / 2.0, 0.0, 0.0]);
    ColliderBuilder::cylinder(half_height as f32, radius as f32).position(rpose(&Iso::new(at, q)))
}

/// Distance from `p` to the segment [a, b].
fn segment_distance(p: V3, a: V3, b: V3) -> f64 {
    let ab = sub(b, a);
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 {
        let ap = sub(p, a);
        ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(p, add(a, scale(ab, t))))
}

/// The shortest rotation taking unit vector `a` to unit vector `b`.
fn rotation_between(a: V3, b: V3) -> Q {
    UnitQuaternion::rotation_between(&v3(a), &v3(b)).unwrap_or_else(UnitQuaternion::identity)
}

/// What the grasp constraint holds: an object (index in spec order), a drawer (0 bottom,
/// 1 middle, 2 top) by its handle, or the stove's knob.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Held {
    Object(usize),
    Drawer(usize),
    Knob,
}

/// A fixture site's pose in its fixture's frame (or its drawer's, with the drawer index), as
/// LIBERO's scene has them.
fn fixture_site(cat: &str, region: &str) -> (Iso, Option<usize>) {
    match (cat, region) {
        ("wooden_cabinet", "top_side") => (Iso::at([0.00354, 0.01567, 0.22152]), None),
        ("wooden_cabinet", r) => {
            let i = LEVELS
                .iter()
                .position(|(l, _)| r == format!("{l}_region"))
                .unwrap_or(0);
            (
                Iso::new([0.00328, 0.01128, LEVELS[i].1], qexp([0.0, PI / 2.0, 0.0])),
                Some(i),
            )
        }
        ("flat_stove", _) => (Iso::at([0.15, 0.0, 0.0]), None),
        _ => (Iso::new(RACK_SITE, qexp([RACK_TILT, 0.0, 0.0])), None),
    }
}

/// The objects' colours in the observation images, in [`OBJECT_CATEGORIES`] order.
const OBJECT_COLOURS: [[u8; 3]; 4] = [
    [230, 230, 230],
    [20, 20, 20],
    [250, 240, 200],
    [30, 110, 50],
];

// ---- the task ----

/// The LIBERO-goal tabletop task.
pub struct Tabletop {
    spec: TabletopSpec,
    /// The compiled goal's verifier, for the skills' pre/postconditions and the planner's
    /// scores.
    judge: skills::Judge,
}

/// One episode: the rapier world and the handles the frames need.
#[derive(Clone)]
pub struct TabletopState {
    pub physics: Physics,
    objects: Vec<RigidBodyHandle>,
    cabinet: RigidBodyHandle,
    drawers: Vec<RigidBodyHandle>,
    stove: RigidBodyHandle,
    knob: RigidBodyHandle,
    rack: RigidBodyHandle,
    gripper: RigidBodyHandle,
    fingers: [ColliderHandle; 2],
    /// Each finger's inner face's distance from the gripper's axis (m, negative past it),
    /// the +y finger first: each stops closing once its inner face touches a movable body,
    /// and their sum (the gap) never goes below 0.
    gaps: [f64; 2],
    /// What the grasp constraint holds, and its joint.
    grasp: Option<(Held, ImpulseJointHandle)>,
    goal: Iso,
    /// Cabinet pose at reset (drawer joint values are measured in it).
    cabinet_pose: Iso,
    stove_pose: Iso,
}

fn sample(rng: &mut Rng, p: &Placement) -> (f64, f64, f64) {
    let x = rng.uniform(p.rect[0], p.rect[2]);
    let y = rng.uniform(p.rect[1], p.rect[3]);
    let a = rng.uniform(p.yaw[0], p.yaw[1]);
    (x, y, a)
}

/// An object's colliders (body frame; origin at the base for the bottle and the bowl, at the
/// centre for the plate and the cream cheese) and the height of its origin above its bottom.
fn object_shape(cat: &str) -> (Vec<ColliderBuilder>, f64) {
    let fr = |c: ColliderBuilder, d: f64| c.density(d as f32).friction(1.0);
    match cat {
        "wine_bottle" => {
            let [r, h, nr, total] = BOTTLE;
            let nh = total - h;
            (
                vec![
                    fr(zcyl(h / 2.0, r, [0.0, 0.0, h / 2.0]), 700.0),
                    fr(zcyl(nh / 2.0, nr, [0.0, 0.0, h + nh / 2.0]), 700.0),
                ],
                0.0,
            )
        }
        "akita_black_bowl" => {
            let mut v = vec![fr(zcyl(0.004, 0.05, [0.0, 0.0, 0.004]), 600.0)];
            for k in 0..8 {
                let a = k as f64 * PI / 4.0;
                v.push(fr(
                    cuboid(
                        [0.004, 0.021, 0.018],
                        Iso::new([0.051 * a.cos(), 0.051 * a.sin(), 0.026], yaw(a)),
                    ),
                    600.0,
                ));
            }
            (v, 0.0)
        }
        "plate" => (
            vec![fr(zcyl(PLATE_HALF_H, PLATE_R, [0.0; 3]), 800.0)],
            PLATE_HALF_H,
        ),
        _ => (
            vec![fr(cuboid([0.03, 0.02, 0.012], Iso::id()), 500.0)],
            0.012,
        ),
    }
}

fn fixed_body(at: &Iso) -> RigidBodyBuilder {
    RigidBodyBuilder::fixed().pose(rpose(at))
}

impl Tabletop {
    pub fn new(spec: TabletopSpec) -> Tabletop {
        let mut t = Tabletop {
            judge: skills::Judge::empty(),
            spec,
        };
        t.judge = skills::Judge::new(t.spec.graph.0, &t.scene());
        t
    }
    pub fn spec(&self) -> &TabletopSpec {
        &self.spec
    }

    /// An entity's colour in the observation images (objects by category, as the top view).
    fn colour(&self, entity: &str) -> [u8; 3] {
        let sp = &self.spec;
        if entity == sp.table {
            [165, 125, 85]
        } else if entity == sp.cabinet.0 {
            palette::WALL
        } else if entity == sp.stove.0 {
            [60, 60, 60]
        } else if entity == sp.rack.0 {
            [140, 90, 40]
        } else if entity == EEF {
            palette::AGENT
        } else {
            let k = sp
                .objects
                .iter()
                .find(|o| o.name == entity)
                .and_then(|o| OBJECT_CATEGORIES.iter().position(|c| *c == o.category))
                .unwrap_or(0);
            OBJECT_COLOURS[k]
        }
    }

    /// The front view: an orthographic camera on the robot's side (−x) looking along +x, world
    /// −y to the right and z up, over y ∈ [−0.5, 0.4], z ∈ [0.8, 1.7]. Every collider is drawn
    /// as its world bounding box, far to near (painter's order by the box's centre x, ties in
    /// insertion order), so drawers sliding out, a turned knob, lifted objects and the gripper
    /// all show. Deterministic: the same state gives the same bytes.
    pub fn render_front(&self, s: &TabletopState, img: &mut Image) {
        let view = View {
            x0: -0.4,
            y0: 0.8,
            x1: 0.5,
            y1: 1.7,
        };
        img.fill(palette::FLOOR);
        let mut boxes = s.physics.boxes();
        boxes.sort_by(|a, b| {
            let (ka, kb) = (a.1[0] + a.2[0], b.1[0] + b.2[0]);
            kb.partial_cmp(&ka).unwrap_or(std::cmp::Ordering::Equal)
        });
        for (entity, lo, hi) in boxes {
            let c = self.colour(entity);
            img.fill_rect(&view, [-hi[1], lo[2], -lo[1], hi[2]], c);
        }
        // a lit burner shows a flame above the stove's top, as LIBERO's stove does
        if let Some(c) = s.flame_centre() {
            let top = TABLE_TOP + 0.02;
            img.fill_rect(
                &view,
                [-c[1] - 0.04, top, -c[1] + 0.04, top + 0.03],
                palette::FLAME,
            );
        }
    }

    fn build(&self, seed: u64) -> TabletopState {
        let mut rng = Rng::new(derive(seed, 0));
        let s = &self.spec;
        let mut p = Physics::new(PHYSICS_DT, [0.0, 0.0, -9.81]);
        p.insert(
            &s.table,
            RigidBodyBuilder::fixed(),
            vec![cuboid(
                [TABLE_HALF[0], TABLE_HALF[1], 0.025],
                Iso::at([0.0, 0.0, TABLE_TOP - 0.025]),
            )
            .friction(1.0)],
        );
        let place = |rng: &mut Rng, pl: &Placement, z: f64| {
            let (x, y, a) = sample(rng, pl);
            Iso::new([x, y, z], yaw(a))
        };
        // Fixtures first, in a fixed order, then the objects in declaration order.
        let cab = place(&mut rng, &s.cabinet.1, TABLE_TOP + 0.005);
        let stove_at = place(&mut rng, &s.stove.1, TABLE_TOP + 0.005);
        let rack_at = place(&mut rng, &s.rack.1, TABLE_TOP + 0.02);
        let q0 = |rng: &mut Rng, joint: &str| -> f64 {
            match s.joint_init.iter().find(|(j, _)| j == joint) {
                Some((_, [lo, hi])) => rng.uniform(*lo, *hi),
                None => 0.0,
            }
        };

        // Cabinet shell.
        let cx = CAB_C[0];
        let cy = CAB_C[1];
        let [hx, hy] = CAB_HALF;
        let inner = (CAB_TOP - 0.01 - 0.005) / 2.0;
        let zc = 0.005 + inner;
        let mut shell = vec![
            cuboid([hx, hy, 0.005], Iso::at([cx, cy, 0.0])),
            cuboid([hx, hy, 0.005], Iso::at([cx, cy, CAB_TOP - 0.005])),
            cuboid([0.005, hy, inner], Iso::at([cx - hx + 0.005, cy, zc])),
            cuboid([0.005, hy, inner], Iso::at([cx + hx - 0.005, cy, zc])),
            cuboid(
                [hx - 0.01, 0.005, inner],
                Iso::at([cx, cy + hy - 0.005, zc]),
            ),
        ];
        for z in [0.082, 0.151] {
            shell.push(cuboid(
                [hx - 0.01, hy - 0.015, 0.003],
                Iso::at([cx, cy + 0.01, z]),
            ));
        }
        let (cabinet, _) = p.insert(
            &s.cabinet.0,
            fixed_body(&cab),
            shell.into_iter().map(|c| c.friction(0.8)).collect(),
        );
        // Drawers never touch one another (their gaps are millimetres; in rapier a fast drawer
        // dragged its neighbours along), only everything else.
        let drawer_groups = InteractionGroups::new(
            Group::GROUP_2,
            Group::ALL.difference(Group::GROUP_2),
            InteractionTestMode::And,
        );
        let mut drawers = Vec::new();
        for (level, z) in LEVELS {
            let joint = format!("{}_{level}_level", s.cabinet.0);
            let q = q0(&mut rng, &joint).clamp(DRAWER_RANGE[0], DRAWER_RANGE[1]);
            let tray = vec![
                cuboid([0.10, 0.08, 0.003], Iso::at([cx, cy, z - 0.030])),
                cuboid([0.004, 0.08, 0.025], Iso::at([cx - 0.105, cy, z - 0.005])),
                cuboid([0.004, 0.08, 0.025], Iso::at([cx + 0.105, cy, z - 0.005])),
                cuboid([0.10, 0.004, 0.025], Iso::at([cx, cy + 0.08, z - 0.005])),
                cuboid([hx - 0.01, 0.006, 0.031], Iso::at([cx, cy - 0.088, z])),
                cuboid([0.04, 0.008, 0.008], Iso::at([cx, cy - 0.11, z])),
                cuboid([0.005, 0.006, 0.005], Iso::at([cx - 0.035, cy - 0.098, z])),
                cuboid([0.005, 0.006, 0.005], Iso::at([cx + 0.035, cy - 0.098, z])),
            ];
            let at = cab.mul(&Iso::at([0.0, q, 0.0]));
            let (d, _) = p.insert(
                &s.cabinet.0,
                RigidBodyBuilder::dynamic()
                    .pose(rpose(&at))
                    .can_sleep(false),
                tray.into_iter()
                    .map(|c| {
                        c.density(400.0)
                            .friction(0.8)
                            .collision_groups(drawer_groups)
                    })
                    .collect(),
            );
            let j = PrismaticJointBuilder::new(Vector::Y)
                .local_anchor1(Vector::ZERO)
                .local_anchor2(Vector::ZERO)
                .limits([DRAWER_RANGE[0] as f32, DRAWER_RANGE[1] as f32])
                .motor_velocity(0.0, 50.0)
                .contacts_enabled(false);
            p.world.insert_impulse_joint(cabinet, d, j);
            drawers.push(d);
        }

        // Stove and knob.
        let (stove, _) = p.insert(
            &s.stove.0,
            fixed_body(&stove_at),
            vec![cuboid(
                [STOVE_HALF[0], STOVE_HALF[1], 0.0075],
                Iso::at([STOVE_C[0], STOVE_C[1], 0.0025]),
            )
            .friction(1.0)],
        );
        let kq = q0(&mut rng, &format!("{}_button", s.stove.0)).clamp(KNOB_RANGE[0], KNOB_RANGE[1]);
        let knob_at = stove_at.mul(&Iso::new(KNOB_LOCAL, yaw(kq)));
        let (knob, _) = p.insert(
            &s.stove.0,
            RigidBodyBuilder::dynamic()
                .pose(rpose(&knob_at))
                .can_sleep(false),
            vec![
                zcyl(0.01, 0.018, [0.0, 0.0, 0.01]).density(500.0),
                cuboid([0.016, 0.004, 0.006], Iso::at([0.0, 0.0, 0.026])).density(500.0),
            ],
        );
        let kj = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(rv(KNOB_LOCAL))
            .local_anchor2(Vector::ZERO)
            .limits([KNOB_RANGE[0] as f32, KNOB_RANGE[1] as f32])
            .motor_velocity(0.0, 50.0)
            .contacts_enabled(false);
        p.world.insert_impulse_joint(stove, knob, kj);

        // Wine rack: a base, a post, a back plate in the tilted site's plane and a stop at its
        // lower edge (in the site frame: the plate's front face is the site's z = 0 plane, the
        // stop's upper face is y = 0.005, so a bottle resting in it has its base in the region).
        let site = Iso::new(RACK_SITE, qexp([RACK_TILT, 0.0, 0.0]));
        let (rack, _) = p.insert(
            &s.rack.0,
            fixed_body(&rack_at),
            vec![
                cuboid([0.12, 0.12, 0.01], Iso::at([0.0, 0.0, -0.01])),
                cuboid([0.10, 0.02, 0.09], Iso::at([0.0, -0.09, 0.09])),
                cuboid(
                    [0.11, 0.08, 0.005],
                    site.mul(&Iso::at([0.0, -0.05, -0.005])),
                ),
                cuboid([0.11, 0.008, 0.04], site.mul(&Iso::at([0.0, 0.013, 0.04]))),
            ]
            .into_iter()
            .map(|c| c.friction(0.6))
            .collect(),
        );

        // Objects.
        let mut objects = Vec::new();
        for o in &s.objects {
            let (shape, lift) = object_shape(&o.category);
            let at = place(&mut rng, &o.place, TABLE_TOP + lift + 0.001);
            let (b, _) = p.insert(
                &o.name,
                RigidBodyBuilder::dynamic()
                    .pose(rpose(&at))
                    .angular_damping(2.0)
                    .linear_damping(0.1),
                shape,
            );
            objects.push(b);
        }

        // Gripper: palm and two fingers, no gravity, servoed.
        let start = Iso::at(GRIPPER_START);
        let (gripper, cs) = p.insert(
            EEF,
            RigidBodyBuilder::dynamic()
                .pose(rpose(&start))
                .gravity_scale(0.0)
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    2.0,
                    Vector::splat(GRIPPER_INERTIA as f32),
                ))
                .ccd_enabled(true)
                .can_sleep(false),
            vec![
                cuboid([0.02, 0.06, 0.01], Iso::at([0.0, 0.0, 0.06])).friction(1.0),
                finger_collider(1.0, FINGER_OPEN),
                finger_collider(-1.0, FINGER_OPEN),
            ],
        );
        TabletopState {
            physics: p,
            objects,
            cabinet,
            drawers,
            stove,
            knob,
            rack,
            gripper,
            fingers: [cs[1], cs[2]],
            gaps: [FINGER_OPEN; 2],
            grasp: None,
            goal: start,
            cabinet_pose: cab,
            stove_pose: stove_at,
        }
    }
}

/// The yaw of a pose's x axis.
fn yaw_of(q: Q) -> f64 {
    let f = qrot(q, [1.0, 0.0, 0.0]);
    f[1].atan2(f[0])
}

/// `a` wrapped into [−π/2, π/2] (a gripper turned by π grips the same way).
fn half_turn(a: f64) -> f64 {
    a - PI * (a / PI).round()
}

fn dot(a: V3, b: V3) -> f64 {
    v3(a).dot(&v3(b))
}

fn finger_local(side: f64, half_gap: f64) -> Iso {
    Iso::at([0.0, side * (half_gap + FINGER_HALF[1]), 0.02])
}
fn finger_collider(side: f64, half_gap: f64) -> ColliderBuilder {
    cuboid(FINGER_HALF, finger_local(side, half_gap))
        .friction(1.5)
        .density(1000.0)
}

impl TabletopState {
    fn iso(&self, b: RigidBodyHandle) -> Iso {
        self.physics
            .pose(b)
            .map_or(Iso::id(), |p| Iso::from_pose(&p))
    }
    /// The gripper's pose.
    pub fn eef(&self) -> Iso {
        self.iso(self.gripper)
    }
    /// The pose of object `i` (spec order).
    pub fn object(&self, i: usize) -> Iso {
        self.objects.get(i).map_or(Iso::id(), |&b| self.iso(b))
    }
    /// Half the finger gap (m): the mean of the two fingers' distances from the gripper's
    /// axis.
    pub fn finger_gap(&self) -> f64 {
        (self.gaps[0] + self.gaps[1]) / 2.0
    }
    /// The grasped object's index (spec order), if any.
    pub fn grasped(&self) -> Option<usize> {
        match self.held() {
            Some(Held::Object(i)) => Some(i),
            _ => None,
        }
    }
    /// What the grasp constraint holds, if anything.
    pub fn held(&self) -> Option<Held> {
        self.grasp.map(|(h, _)| h)
    }
    fn held_body(&self, h: Held) -> RigidBodyHandle {
        match h {
            Held::Object(i) => self.objects[i],
            Held::Drawer(k) => self.drawers[k],
            Held::Knob => self.knob,
        }
    }
    /// Drawer joint values (bottom, middle, top), metres.
    pub fn drawer_q(&self) -> [f64; 3] {
        let inv = self.cabinet_pose.inverse();
        let mut q = [0.0; 3];
        for (k, &d) in self.drawers.iter().enumerate() {
            q[k] = inv.mul(&self.iso(d)).p[1];
        }
        q
    }
    /// Where a lit burner's flame is drawn (world x, y: the stove's centre), when the knob is
    /// past the flat stove's `TurnOn` threshold; None while it is off.
    pub fn flame_centre(&self) -> Option<[f64; 2]> {
        let on = table::joint_class("flat_stove").and_then(|c| c.turn_on)?;
        let lit = evwm_stdlib::kernels::joints::test(&on, self.knob_q()).truth
            == evwm_stdlib::Truth::True;
        lit.then(|| {
            let p = self.iso(self.stove).apply([STOVE_C[0], STOVE_C[1], 0.0]);
            [p[0], p[1]]
        })
    }

    /// The knob angle (rad).
    pub fn knob_q(&self) -> f64 {
        let rel = self.stove_pose.inverse().mul(&self.iso(self.knob)).q;
        2.0 * rel.k.atan2(rel.w)
    }
    /// The gripper's goal pose (where the servo is taking it).
    pub fn goal(&self) -> Iso {
        self.goal
    }

    /// The movable body both fingers touch, if any: an object, a drawer (its handle or
    /// front) or the knob. Fingers closed onto each other (gap under [`PINCH_MIN_GAP`]) hold
    /// nothing between them, whatever their outer faces touch: closed fingers pressed against
    /// a bowl's wall from inside it are not a grasp.
    fn pinched(&self) -> Option<Held> {
        if self.finger_gap() < PINCH_MIN_GAP {
            return None;
        }
        let which = |body: RigidBodyHandle| -> Option<Held> {
            if let Some(i) = self.objects.iter().position(|&b| b == body) {
                Some(Held::Object(i))
            } else if let Some(k) = self.drawers.iter().position(|&b| b == body) {
                Some(Held::Drawer(k))
            } else {
                (body == self.knob).then_some(Held::Knob)
            }
        };
        let touching = |f: ColliderHandle| -> Vec<Held> {
            self.physics
                .touching_bodies(f)
                .into_iter()
                .filter_map(which)
                .collect()
        };
        let a = touching(self.fingers[0]);
        let b = touching(self.fingers[1]);
        a.into_iter().find(|h| b.contains(h))
    }

    fn set_fingers(&mut self, gaps: [f64; 2]) {
        self.gaps = gaps;
        for (k, side) in FINGER_SIDE.into_iter().enumerate() {
            let at = finger_local(side, gaps[k]);
            self.physics
                .set_collider_offset(self.fingers[k], at.p, wxyz(&at.q));
        }
    }

    /// Whether finger `k` (0: the +y one) has its inner face on a movable body (an object,
    /// a drawer, the knob): it closes no further, so it does not press into what it will
    /// hold while the other finger comes up to it.
    fn finger_stopped(&self, k: usize) -> bool {
        self.physics
            .touching_bodies_on(self.fingers[k], [0.0, -FINGER_SIDE[k], 0.0])
            .any(|b| self.objects.contains(&b) || self.drawers.contains(&b) || b == self.knob)
    }

    fn servo(&mut self) {
        let now = self.eef();
        let e = sub(self.goal.p, now.p);
        let mut v = scale(e, K_LIN);
        let n = norm(v);
        if n > MAX_LIN {
            v = scale(v, MAX_LIN / n);
        }
        let mut w = scale(qlog(qmul(self.goal.q, qconj(now.q))), K_ANG);
        let n = norm(w);
        if n > MAX_ANG {
            w = scale(w, MAX_ANG / n);
        }
        // A force-limited actuator: the velocity moves towards the command by at most
        // `MAX_ACC · dt` per step, so contacts hold the gripper where it pushes.
        let limit = |cur: V3, cmd: V3, max: f64| {
            let d = sub(cmd, cur);
            let n = norm(d);
            if n > max {
                add(cur, scale(d, max / n))
            } else {
                cmd
            }
        };
        let lv = self.physics.linvel(self.gripper);
        let av = self.physics.angvel(self.gripper);
        self.physics.set_velocity(
            self.gripper,
            limit(lv, v, MAX_ACC * PHYSICS_DT),
            limit(av, w, MAX_ANG_ACC * PHYSICS_DT),
        );
    }
}

impl Task for Tabletop {
    type State = TabletopState;
    fn name(&self) -> &str {
        "tabletop"
    }
    fn action_dim(&self) -> usize {
        7
    }
    /// Gripper position (3), orientation quaternion w, x, y, z (4), half finger gap (1).
    fn proprio_dim(&self) -> usize {
        8
    }
    fn dt(&self) -> f64 {
        PHYSICS_DT * SUBSTEPS as f64
    }
    fn scene(&self) -> Scene {
        let s = &self.spec;
        let mut sc = Scene::new();
        sc.task = Some(s.problem.clone());
        sc.source = Some(concat!("evwm ", env!("CARGO_PKG_VERSION"), " sim (tabletop)").into());
        let ent = |kind, cat: &str| {
            let mut e = SceneEntity::new(kind);
            e.category = Some(cat.to_string());
            e
        };
        sc.entities
            .insert(s.table.clone(), ent(SceneKind::Fixture, "table"));
        let mut cab = ent(SceneKind::Fixture, "wooden_cabinet");
        cab.joints = Some(
            ["top", "middle", "bottom"]
                .iter()
                .map(|l| format!("{}_{l}_level", s.cabinet.0))
                .collect(),
        );
        sc.entities.insert(s.cabinet.0.clone(), cab);
        let mut st = ent(SceneKind::Fixture, "flat_stove");
        st.joints = Some(vec![format!("{}_button", s.stove.0)]);
        sc.entities.insert(s.stove.0.clone(), st);
        sc.entities
            .insert(s.rack.0.clone(), ent(SceneKind::Fixture, "wine_rack"));
        for o in &s.objects {
            sc.entities
                .insert(o.name.clone(), ent(SceneKind::Object, &o.category));
        }
        for site in &s.sites {
            let mut e = SceneEntity::new(SceneKind::Site);
            match &site.kind {
                SiteKind::Zone([x0, y0, x1, y1]) => {
                    e.parent = Some(None);
                    e.half_extents =
                        Some([(x1 - x0) / 2.0, (y1 - y0) / 2.0, table::ZONE_HALF_HEIGHT]);
                }
                SiteKind::Fixture {
                    parent,
                    half,
                    joints,
                    ..
                } => {
                    e.parent = Some(Some(parent.clone()));
                    e.half_extents = Some(*half);
                    if !joints.is_empty() {
                        e.joints = Some(joints.clone());
                    }
                }
            }
            sc.entities.insert(site.name.clone(), e);
        }
        sc.entities
            .insert(EEF.to_string(), SceneEntity::new(SceneKind::Agent));
        sc
    }
    fn reset(&self, seed: u64) -> TabletopState {
        let mut s = self.build(seed);
        for _ in 0..SETTLE_STEPS {
            s.servo();
            s.physics.step();
        }
        s
    }
    fn step(&self, s: &mut TabletopState, a: &[f64]) {
        let g = |i: usize| a.get(i).copied().filter(|x| x.is_finite()).unwrap_or(0.0);
        // Move the goal, keep it on a leash.
        let now = s.eef();
        let mut gp = add(s.goal.p, scale([g(0), g(1), g(2)], POS_SCALE));
        let off = sub(gp, now.p);
        let d = norm(off);
        if d > GOAL_LEASH {
            gp = add(now.p, scale(off, GOAL_LEASH / d));
        }
        let gq = qmul(qexp(scale([g(3), g(4), g(5)], ROT_SCALE)), s.goal.q);
        s.goal = Iso::new(gp, gq);
        let close = g(6) > 0.0;
        if !close {
            // Removing the joint wakes both bodies (rapier's `remove_impulse_joint`).
            if let Some((_, j)) = s.grasp.take() {
                s.physics.world.remove_impulse_joint(j);
            }
        }
        for _ in 0..SUBSTEPS {
            if close && s.grasp.is_none() {
                if let Some(held) = s.pinched() {
                    let body = s.held_body(held);
                    let rel = s.eef().inverse().mul(&s.iso(body));
                    let j = FixedJointBuilder::new()
                        .local_frame1(rpose(&rel))
                        .local_frame2(rpose(&Iso::id()))
                        .contacts_enabled(false);
                    let h = s.physics.world.insert_impulse_joint(s.gripper, body, j);
                    s.grasp = Some((held, h));
                } else if s.gaps[0] + s.gaps[1] > 0.0 {
                    // A finger may pass the gripper's axis (a grasp off the object's centre),
                    // but not the other finger.
                    let mut gaps = s.gaps;
                    for k in 0..2 {
                        if !s.finger_stopped(k) {
                            gaps[k] = (gaps[k] - FINGER_SPEED).max(-gaps[1 - k]);
                        }
                    }
                    s.set_fingers(gaps);
                }
            } else if !close && s.gaps.iter().any(|&g| g < FINGER_OPEN) {
                // Opening, a finger whose back is against something (a drawer tray's side
                // wall) opens no further until the gripper has moved off it.
                let mut gaps = s.gaps;
                for (k, g) in gaps.iter_mut().enumerate() {
                    if !s
                        .physics
                        .touches_on(s.fingers[k], [0.0, FINGER_SIDE[k], 0.0])
                    {
                        *g = (*g + 2.0 * FINGER_SPEED).min(FINGER_OPEN);
                    }
                }
                s.set_fingers(gaps);
            }
            s.servo();
            s.physics.step();
        }
    }
    fn frame(&self, s: &TabletopState) -> Frame {
        let sp = &self.spec;
        let mut f = Frame::new(0.0);
        for (o, &b) in sp.objects.iter().zip(&s.objects) {
            f.poses.insert(o.name.clone(), s.iso(b).body_pose());
        }
        let cab = s.iso(s.cabinet);
        let stove = s.iso(s.stove);
        let rack = s.iso(s.rack);
        f.poses.insert(sp.cabinet.0.clone(), cab.body_pose());
        f.poses.insert(sp.stove.0.clone(), stove.body_pose());
        f.poses.insert(sp.rack.0.clone(), rack.body_pose());
        f.poses.insert(EEF.to_string(), s.eef().body_pose());
        for site in &sp.sites {
            let at = match &site.kind {
                SiteKind::Zone([x0, y0, x1, y1]) => {
                    Iso::at([(x0 + x1) / 2.0, (y0 + y1) / 2.0, ZONE_Z])
                }
                SiteKind::Fixture {
                    parent,
                    local,
                    drawer,
                    ..
                } => {
                    let base = match drawer {
                        Some(k) => s.drawers.get(*k).map_or(cab, |&d| s.iso(d)),
                        None if *parent == sp.cabinet.0 => cab,
                        None if *parent == sp.stove.0 => stove,
                        None => rack,
                    };
                    base.mul(local)
                }
            };
            f.poses.insert(site.name.clone(), at.site_pose());
        }
        let q = s.drawer_q();
        for (k, (level, _)) in LEVELS.iter().enumerate() {
            f.joints
                .insert(format!("{}_{level}_level", sp.cabinet.0), q[k]);
        }
        f.joints
            .insert(format!("{}_button", sp.stove.0), s.knob_q());
        f.contacts = Some(s.physics.contacts());
        f
    }
    fn proprio(&self, s: &TabletopState) -> Vec<f64> {
        let e = s.eef();
        vec![
            e.p[0],
            e.p[1],
            e.p[2],
            e.q.w,
            e.q.i,
            e.q.j,
            e.q.k,
            s.finger_gap(),
        ]
    }
    fn default_steps(&self) -> usize {
        self.default_steps_from_plan()
    }
}

impl Render for Tabletop {
    fn views(&self) -> &'static [&'static str] {
        &["top", "front"]
    }
    fn render_view(&self, s: &TabletopState, view: usize, img: &mut Image) {
        if view == 1 {
            self.render_front(s, img);
        } else {
            self.render(s, img);
        }
    }
    fn render(&self, s: &TabletopState, img: &mut Image) {
        let view = View {
            x0: -0.5,
            y0: -0.5,
            x1: 0.3,
            y1: 0.3,
        };
        img.fill(palette::FLOOR);
        let rect = |img: &mut Image, at: &Iso, half: [f64; 2], off: [f64; 2], c| {
            let p = at.apply([off[0], off[1], 0.0]);
            img.fill_rect(
                &view,
                [
                    p[0] - half[0],
                    p[1] - half[1],
                    p[0] + half[0],
                    p[1] + half[1],
                ],
                c,
            );
        };
        rect(img, &s.iso(s.cabinet), CAB_HALF, CAB_C, palette::WALL);
        rect(img, &s.iso(s.stove), STOVE_HALF, STOVE_C, [60, 60, 60]);
        rect(img, &s.iso(s.rack), RACK_HALF, [0.0, 0.0], [140, 90, 40]);
        // a lit burner shows a flame (LIBERO's stove shows one while it is on)
        if let Some(c) = s.flame_centre() {
            img.fill_disc(&view, c[0], c[1], 0.04, 1.5, palette::FLAME);
        }
        // objects from the lowest to the highest, so what lies on or in another (the cheese in
        // the bowl, the bowl on the plate) is drawn over it
        let mut order: Vec<usize> = (0..s.objects.len()).collect();
        order.sort_by(|&i, &j| {
            let (zi, zj) = (s.iso(s.objects[i]).p[2], s.iso(s.objects[j]).p[2]);
            zi.partial_cmp(&zj).unwrap_or(std::cmp::Ordering::Equal)
        });
        for i in order {
            let (o, b) = (&self.spec.objects[i], s.objects[i]);
            let at = s.iso(b);
            let k = OBJECT_CATEGORIES
                .iter()
                .position(|c| *c == o.category)
                .unwrap_or(0);
            let r = match o.category.as_str() {
                "plate" => PLATE_R,
                "akita_black_bowl" => 0.055,
                "wine_bottle" => BOTTLE[0],
                _ => 0.025,
            };
            img.fill_disc(&view, at.p[0], at.p[1], r, 1.5, OBJECT_COLOURS[k]);
        }
        let e = s.eef();
        img.fill_disc(&view, e.p[0], e.p[1], 0.02, 1.5, palette::AGENT);
    }
}
