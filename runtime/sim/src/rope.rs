//! The rope (BENCHMARKS.md's deformable task, DINO-WM's PyFlex rope rebuilt on rapier3d): a
//! chain of capsule links on a table, pushed by a kinematic pusher along straight strokes into a
//! target shape.
//!
//! - Rope: [`LINKS`] capsules (radius [`RADIUS`], [`LINK_LEN`] each, [`ROPE_LEN`] = 2.5 in all)
//!   lying on a fixed table (top at z = 0) under gravity, consecutive links joined end to end by
//!   revolute impulse joints about z (no contact between joined links; other links collide).
//!   Each link's x/y rotations are locked so it stays flat; friction with the table and linear
//!   and angular damping make it come to rest after a push.
//! - Action: (x_start, z_start, x_end, z_end) in [−1, 1]⁴, scaled by [`WORKSPACE`]; the
//!   benchmark's horizontal plane is x–z, evwm's table is x–y, so its z is our y. One env step is
//!   one stroke: the pusher (a kinematic ball, radius [`PUSHER_RADIUS`], centred at the links'
//!   height) is placed at the start, moves in a straight line to the end at [`PUSH_SPEED`], is
//!   lifted away, and the rope settles for [`SETTLE_STEPS`] rapier steps of [`PHYSICS_DT`].
//! - Reset: a gently curved rope (constant curvature κ ~ U(−0.6, 0.6) per metre) with a random
//!   heading and its centre at the origin; goal: the reset link centres rotated by U(0°, 90°)
//!   about their centroid and shifted by U(−1, 1) per axis, both from the seed.
//! - Frames: `rope_1` (pose: the links' centroid) and each link `rope_1_link_<i>` (an object
//!   whose scene parent is the rope), the goal entity (pose: the target's centroid) and its
//!   points `rope_1_goal_<i>` (sites whose parent is the goal), the table, the pusher, and the
//!   narrow phase's contacts. The spec's `(shape_matches rope_1 rope_1_goal)` reads exactly
//!   these parts (the deformable kernel, `Layout::parts`); success is decided by the verifier
//!   alone, with the spec's `tau_chamfer`.
//! - Expert: greedy strokes. Each step it takes the link farthest from its goal point (the
//!   link–point correspondence is the reset's, privileged state) whose approach point is clear
//!   of the rest of the rope, and pushes it from behind, along the line to its goal point, so
//!   that it ends there.

use super::physics::Physics;
use super::render::{palette, Image, View};
use super::rng::{derive, Rng};
use super::{Render, Scripted, SimError, Task};
use evwm_compiler::graph::{EntityKind, Graph};
use evwm_stdlib::state::{Frame, Pose, Scene, SceneEntity, SceneKind};
use rapier3d::prelude::*;

/// Number of links.
pub const LINKS: usize = 16;
/// Rope length (the benchmark's 2.5).
pub const ROPE_LEN: f64 = 2.5;
/// Length of one link, joint to joint.
pub const LINK_LEN: f64 = ROPE_LEN / LINKS as f64;
/// Capsule radius.
pub const RADIUS: f64 = 0.04;
/// Pusher ball radius.
pub const PUSHER_RADIUS: f64 = 0.06;
/// Actions in [−1, 1] are scaled by this to table coordinates.
pub const WORKSPACE: f64 = 2.5;
/// Pusher speed along a stroke (m/s).
pub const PUSH_SPEED: f64 = 2.0;
/// Rapier step (s).
pub const PHYSICS_DT: f64 = 0.01;
/// Rapier steps of settling after each stroke.
pub const SETTLE_STEPS: usize = 40;
/// Largest goal rotation (radians) and shift (per axis).
pub const GOAL_MAX_ROTATION: f64 = std::f64::consts::FRAC_PI_2;
pub const GOAL_MAX_SHIFT: f64 = 1.0;
/// Link density, friction with the table, damping.
const DENSITY: f64 = 500.0;
const FRICTION: f64 = 0.6;
const LINEAR_DAMPING: f64 = 2.0;
const ANGULAR_DAMPING: f64 = 2.0;
/// Where the pusher waits between strokes (above the table, out of reach).
const PARK: [f64; 3] = [0.0, 0.0, 2.0];
/// Table half-size (x, y); its top is at z = 0.
const TABLE_HALF: f64 = 4.0;
const VIEW: View = View {
    x0: -3.0,
    y0: -3.0,
    x1: 3.0,
    y1: 3.0,
};

/// The entity names the rope task needs from its spec.
#[derive(Clone, Debug, PartialEq)]
pub struct RopeNames {
    /// The rope (an object of type `deformable`).
    pub rope: String,
    /// The target shape (an entity of type `target_shape`).
    pub goal: String,
    /// `<rope>_link_<i>`.
    pub links: Vec<String>,
    /// `<goal>_<i>`.
    pub goal_points: Vec<String>,
    pub pusher: String,
    pub table: String,
}

impl RopeNames {
    /// Read them from a compiled deformable spec: an object of type `deformable` (the rope)
    /// and an entity of type `target_shape` (the goal).
    pub fn from_graph(g: &Graph) -> Result<RopeNames, SimError> {
        let ents = g.entities.values();
        let rope = ents
            .iter()
            .find(|e| e.kind == EntityKind::Object && e.has_type("deformable"))
            .map(|e| e.name.clone())
            .ok_or_else(|| {
                SimError("a deformable spec needs a rope (an object of type `rope`)".into())
            })?;
        let goal = ents
            .iter()
            .find(|e| e.has_type("target_shape"))
            .map(|e| e.name.clone())
            .ok_or_else(|| {
                SimError(
                    "a deformable spec needs a target shape (an entity of type `target_shape`)"
                        .into(),
                )
            })?;
        let taken = |n: &str| g.entity_by_name(n).is_some();
        // The spec's pusher if it declares one, else `pusher_1` (or `evwm_pusher` when the spec
        // uses that name for something else).
        let pusher = ents
            .iter()
            .find(|e| e.kind == EntityKind::Object && e.has_type("pusher"))
            .map(|e| e.name.clone())
            .unwrap_or_else(|| {
                if taken("pusher_1") {
                    "evwm_pusher"
                } else {
                    "pusher_1"
                }
                .to_string()
            });
        let table = if taken("table") {
            "evwm_table"
        } else {
            "table"
        }
        .to_string();
        Ok(RopeNames {
            links: (0..LINKS).map(|i| format!("{rope}_link_{i}")).collect(),
            goal_points: (0..LINKS).map(|i| format!("{goal}_{i}")).collect(),
            rope,
            goal,
            pusher,
            table,
        })
    }
}

/// The rope task.
pub struct Rope {
    names: RopeNames,
}

/// One episode: the rapier world, the links, the pusher, the goal points.
#[derive(Clone)]
pub struct RopeState {
    physics: Physics,
    links: Vec<RigidBodyHandle>,
    pusher: RigidBodyHandle,
    goal: Vec<[f64; 2]>,
}

impl RopeState {
    /// Each link's centre (x, y, z).
    pub fn link_positions(&self) -> Vec<[f64; 3]> {
        self.links
            .iter()
            .map(|&b| self.physics.pose(b).map_or([f64::NAN; 3], |p| p.pos))
            .collect()
    }
    /// Each link's planar centre.
    pub fn points(&self) -> Vec<[f64; 2]> {
        self.link_positions().iter().map(|p| [p[0], p[1]]).collect()
    }
    /// The goal points (one per link).
    pub fn goal(&self) -> &[[f64; 2]] {
        &self.goal
    }
    /// The world positions of the two joint anchors of each link (its −x and +x ends).
    pub fn link_ends(&self) -> Vec<([f64; 3], [f64; 3])> {
        self.links
            .iter()
            .map(|&b| {
                let h = LINK_LEN / 2.0;
                let e = |x: f64| {
                    self.physics
                        .world_point(b, [x, 0.0, 0.0])
                        .unwrap_or([f64::NAN; 3])
                };
                (e(-h), e(h))
            })
            .collect()
    }
    /// The largest link speed (m/s).
    pub fn max_speed(&self) -> f64 {
        self.links
            .iter()
            .map(|&b| {
                let v = self.physics.linvel(b);
                (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
            })
            .fold(0.0, f64::max)
    }
}

/// Link centres of a rope of constant curvature `kappa` with its middle at `centre`, heading
/// `heading` there.
fn curve(centre: [f64; 2], heading: f64, kappa: f64) -> (Vec<[f64; 2]>, Vec<f64>) {
    // Walk from the middle joint both ways, joint to joint, the heading turning by κ·LINK_LEN.
    let turn = kappa * LINK_LEN;
    let half = LINKS / 2;
    let mut joints = vec![[0.0; 2]; LINKS + 1];
    joints[half] = centre;
    for j in half..LINKS {
        let th = heading + turn * (j as f64 - half as f64 + 0.5);
        joints[j + 1] = [
            joints[j][0] + LINK_LEN * th.cos(),
            joints[j][1] + LINK_LEN * th.sin(),
        ];
    }
    for j in (0..half).rev() {
        let th = heading + turn * (j as f64 - half as f64 + 0.5);
        joints[j] = [
            joints[j + 1][0] - LINK_LEN * th.cos(),
            joints[j + 1][1] - LINK_LEN * th.sin(),
        ];
    }
    let centres = (0..LINKS)
        .map(|i| {
            [
                (joints[i][0] + joints[i + 1][0]) / 2.0,
                (joints[i][1] + joints[i + 1][1]) / 2.0,
            ]
        })
        .collect();
    let angles = (0..LINKS)
        .map(|i| (joints[i + 1][1] - joints[i][1]).atan2(joints[i + 1][0] - joints[i][0]))
        .collect();
    (centres, angles)
}

fn centroid(p: &[[f64; 2]]) -> [f64; 2] {
    let n = p.len().max(1) as f64;
    let (sx, sy) = p.iter().fold((0.0, 0.0), |(a, b), q| (a + q[0], b + q[1]));
    [sx / n, sy / n]
}

fn build_world(names: &RopeNames, centres: &[[f64; 2]], angles: &[f64]) -> RopeState {
    // rapier's default 4 solver iterations hold the joints to 2·10⁻⁴ after random strokes
    // (8 gave 2·10⁻⁵ at 1.6× the cost; tests/sim_rope.rs allows 0.01).
    let mut p = Physics::new(PHYSICS_DT, [0.0, 0.0, -9.81]);
    p.insert(
        &names.table,
        RigidBodyBuilder::fixed(),
        vec![
            ColliderBuilder::cuboid(TABLE_HALF as f32, TABLE_HALF as f32, 0.05)
                .translation(Vector::new(0.0, 0.0, -0.05))
                .friction(FRICTION as f32),
        ],
    );
    let hh = (LINK_LEN / 2.0 - RADIUS) as f32;
    let mut links = Vec::with_capacity(LINKS);
    for (i, (c, a)) in centres.iter().zip(angles).enumerate() {
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(c[0] as f32, c[1] as f32, RADIUS as f32))
            .rotation(Vector::new(0.0, 0.0, *a as f32))
            .locked_axes(LockedAxes::ROTATION_LOCKED_X | LockedAxes::ROTATION_LOCKED_Y)
            .linear_damping(LINEAR_DAMPING as f32)
            .angular_damping(ANGULAR_DAMPING as f32)
            .can_sleep(false);
        let col = ColliderBuilder::capsule_x(hh, RADIUS as f32)
            .density(DENSITY as f32)
            .friction(FRICTION as f32)
            .restitution(0.0);
        let (b, _) = p.insert(&names.links[i], body, vec![col]);
        links.push(b);
    }
    let h = (LINK_LEN / 2.0) as f32;
    for w in links.windows(2) {
        let j = RevoluteJointBuilder::new(Vector::Z)
            .local_anchor1(Vector::new(h, 0.0, 0.0))
            .local_anchor2(Vector::new(-h, 0.0, 0.0))
            .contacts_enabled(false);
        p.world.insert_impulse_joint(w[0], w[1], j);
    }
    let (pusher, _) = p.insert(
        &names.pusher,
        RigidBodyBuilder::kinematic_position_based().translation(Vector::new(
            PARK[0] as f32,
            PARK[1] as f32,
            PARK[2] as f32,
        )),
        vec![ColliderBuilder::ball(PUSHER_RADIUS as f32)
            .friction(0.0)
            .friction_combine_rule(CoefficientCombineRule::Min)
            .restitution(0.0)],
    );
    RopeState {
        physics: p,
        links,
        pusher,
        goal: Vec::new(),
    }
}

/// The world stroke of an action: start and end on the table.
pub fn stroke(action: &[f64]) -> ([f64; 2], [f64; 2]) {
    let a = |i: usize| {
        action
            .get(i)
            .copied()
            .filter(|x| x.is_finite())
            .unwrap_or(0.0)
    };
    (
        [WORKSPACE * a(0), WORKSPACE * a(1)],
        [WORKSPACE * a(2), WORKSPACE * a(3)],
    )
}

impl Rope {
    pub fn new(names: RopeNames) -> Rope {
        Rope { names }
    }
    pub fn names(&self) -> &RopeNames {
        &self.names
    }
}

/// Distance from point `q` to the segment `a`–`b`.
fn seg_dist(q: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((q[0] - a[0] - t * dx).powi(2) + (q[1] - a[1] - t * dy).powi(2)).sqrt()
}

impl Task for Rope {
    type State = RopeState;
    fn name(&self) -> &str {
        "rope"
    }
    fn action_dim(&self) -> usize {
        4
    }
    fn proprio_dim(&self) -> usize {
        2 * LINKS
    }
    fn dt(&self) -> f64 {
        1.0
    }
    fn scene(&self) -> Scene {
        let n = &self.names;
        let mut s = Scene::new();
        s.task = Some("push_rope".into());
        s.source = Some(concat!("evwm ", env!("CARGO_PKG_VERSION"), " sim").to_string());
        let mut r = SceneEntity::new(SceneKind::Object);
        r.category = Some("rope".into());
        s.entities.insert(n.rope.clone(), r);
        for l in &n.links {
            let mut e = SceneEntity::new(SceneKind::Object);
            e.category = Some("rope_link".into());
            e.parent = Some(Some(n.rope.clone()));
            s.entities.insert(l.clone(), e);
        }
        let mut g = SceneEntity::new(SceneKind::Fixture);
        g.category = Some("target_shape".into());
        s.entities.insert(n.goal.clone(), g);
        for q in &n.goal_points {
            let mut e = SceneEntity::new(SceneKind::Site);
            e.parent = Some(Some(n.goal.clone()));
            e.half_extents = Some([RADIUS; 3]);
            s.entities.insert(q.clone(), e);
        }
        let mut t = SceneEntity::new(SceneKind::Fixture);
        t.category = Some("table".into());
        s.entities.insert(n.table.clone(), t);
        let mut p = SceneEntity::new(SceneKind::Object);
        p.category = Some("pusher".into());
        s.entities.insert(n.pusher.clone(), p);
        s
    }
    fn reset(&self, seed: u64) -> RopeState {
        let mut rng = Rng::new(derive(seed, 0));
        let heading = rng.uniform(0.0, std::f64::consts::TAU);
        let kappa = rng.uniform(-0.6, 0.6);
        let (centres, angles) = curve([0.0, 0.0], heading, kappa);
        let theta = rng.uniform(0.0, GOAL_MAX_ROTATION);
        let shift = [
            rng.uniform(-GOAL_MAX_SHIFT, GOAL_MAX_SHIFT),
            rng.uniform(-GOAL_MAX_SHIFT, GOAL_MAX_SHIFT),
        ];
        let c = centroid(&centres);
        let (sn, cs) = theta.sin_cos();
        let goal = centres
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
                [
                    c[0] + cs * dx - sn * dy + shift[0],
                    c[1] + sn * dx + cs * dy + shift[1],
                ]
            })
            .collect();
        let mut s = build_world(&self.names, &centres, &angles);
        s.goal = goal;
        s.physics.detect();
        s
    }
    fn step(&self, s: &mut RopeState, action: &[f64]) {
        let (a, b) = stroke(action);
        let z = RADIUS as f32;
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let n = (len / (PUSH_SPEED * PHYSICS_DT)).ceil() as usize;
        if let Some(body) = s.physics.world.bodies.get_mut(s.pusher) {
            body.set_translation(Vector::new(a[0] as f32, a[1] as f32, z), true);
        }
        for k in 1..=n {
            let t = k as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            if let Some(body) = s.physics.world.bodies.get_mut(s.pusher) {
                body.set_next_kinematic_translation(Vector::new(p[0] as f32, p[1] as f32, z));
            }
            s.physics.step();
        }
        if let Some(body) = s.physics.world.bodies.get_mut(s.pusher) {
            body.set_translation(
                Vector::new(PARK[0] as f32, PARK[1] as f32, PARK[2] as f32),
                true,
            );
        }
        for _ in 0..SETTLE_STEPS {
            s.physics.step();
        }
    }
    fn frame(&self, s: &RopeState) -> Frame {
        let n = &self.names;
        let mut f = Frame::new(0.0);
        let flat = |x: f64, y: f64, z: f64| Pose {
            pos: [x, y, z],
            quat_wxyz: Some([1.0, 0.0, 0.0, 0.0]),
            rot: None,
        };
        let pts = s.points();
        let c = centroid(&pts);
        f.poses.insert(n.rope.clone(), flat(c[0], c[1], RADIUS));
        for (name, &b) in n.links.iter().zip(&s.links) {
            if let Some(p) = s.physics.pose(b) {
                f.poses.insert(name.clone(), p);
            }
        }
        let gc = centroid(&s.goal);
        f.poses.insert(n.goal.clone(), flat(gc[0], gc[1], RADIUS));
        for (name, g) in n.goal_points.iter().zip(&s.goal) {
            f.poses.insert(name.clone(), flat(g[0], g[1], RADIUS));
        }
        f.poses.insert(n.table.clone(), flat(0.0, 0.0, 0.0));
        if let Some(p) = s.physics.pose(s.pusher) {
            f.poses.insert(n.pusher.clone(), p);
        }
        f.contacts = Some(s.physics.contacts());
        f
    }
    fn proprio(&self, s: &RopeState) -> Vec<f64> {
        s.points().iter().flat_map(|p| [p[0], p[1]]).collect()
    }
    fn default_steps(&self) -> usize {
        40
    }
    fn default_noise(&self) -> f64 {
        0.02
    }
}

/// The greedy stroke expert (privileged: the reset's link-to-point correspondence; stateless).
impl Scripted for Rope {
    type Expert = ();
    fn expert(&self, _: &RopeState, _: u64) {}
    fn expert_act(&self, _: &mut (), s: &RopeState) -> Vec<f64> {
        expert_action(&s.points(), &s.goal)
    }
    fn skill(&self, _: &()) -> Option<String> {
        Some("push_stroke".into())
    }
}

impl Render for Rope {
    fn render(&self, s: &RopeState, img: &mut Image) {
        img.fill(palette::FLOOR);
        for g in &s.goal {
            img.fill_disc(&VIEW, g[0], g[1], RADIUS * 1.5, 1.0, palette::GOAL);
        }
        for (a, b) in s.link_ends() {
            // A capsule as discs along its axis.
            for k in 0..=4 {
                let t = k as f64 / 4.0;
                let x = a[0] + t * (b[0] - a[0]);
                let y = a[1] + t * (b[1] - a[1]);
                img.fill_disc(&VIEW, x, y, RADIUS * 1.5, 1.0, palette::AGENT);
            }
        }
    }
}

/// Links closer than this to their goal points count as placed.
pub const EXPERT_DONE: f64 = 0.03;
/// The expert stops (null strokes) once the Chamfer distance to the goal is below this, well
/// inside the spec's threshold (0.25), so that it does not disturb a matched rope.
pub const EXPERT_STOP: f64 = 0.1;
/// The expert's clearance behind a link before it starts a stroke.
const EXPERT_CLEAR: f64 = 0.05;

/// The expert's stroke for link points `p` and goal points `g` (one per link), as an action.
pub fn expert_action(p: &[[f64; 2]], g: &[[f64; 2]]) -> Vec<f64> {
    // A zero-length stroke in the table's corner, away from any rope or goal point.
    let null = vec![1.0, 1.0, 1.0, 1.0];
    if chamfer2(p, g) < EXPERT_STOP {
        return null;
    }
    let mut order: Vec<(f64, usize)> = p
        .iter()
        .zip(g)
        .enumerate()
        .map(|(i, (a, b))| (((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt(), i))
        .filter(|(d, _)| d.is_finite())
        .collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let back = RADIUS + PUSHER_RADIUS + EXPERT_CLEAR;
    for &(d, i) in &order {
        if d < EXPERT_DONE {
            break;
        }
        let u = [(g[i][0] - p[i][0]) / d, (g[i][1] - p[i][1]) / d];
        let start = [p[i][0] - back * u[0], p[i][1] - back * u[1]];
        // The approach point must be clear of every link (the link pushed included).
        let clear = (0..p.len().saturating_sub(1))
            .all(|j| seg_dist(start, p[j], p[j + 1]) > RADIUS + PUSHER_RADIUS + 0.01);
        if !clear {
            continue;
        }
        let reach = RADIUS + PUSHER_RADIUS;
        let end = [g[i][0] - reach * u[0], g[i][1] - reach * u[1]];
        return [start[0], start[1], end[0], end[1]]
            .iter()
            .map(|x| (x / WORKSPACE).clamp(-1.0, 1.0))
            .collect();
    }
    null
}

/// The symmetric Chamfer distance of two planar point sets (the deformable kernel's, in 2-D);
/// NaN when either is empty.
pub fn chamfer2(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    let one = |a: &[[f64; 2]], b: &[[f64; 2]]| {
        a.iter()
            .map(|p| {
                b.iter()
                    .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / a.len() as f64
    };
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    one(a, b) + one(b, a)
}
