//! PointMaze, the D4RL U-maze as DINO-WM modifies it (BENCHMARKS.md), on rapier3d.
//!
//! The maze is planar, but it runs in rapier3d with the ball's z translation and all rotations
//! locked rather than in rapier2d: rapier2d would bring parry2d, a second collision library
//! next to the parry3d that the tabletop needs, doubling the physics build on two cores; and
//! a 3-D ball gets MuJoCo's sphere mass (ρ·4/3·π·r³ ≈ 4.19) for free.
//!
//! - Walls are fixed cuboids placed so that the free space of the ball's centre (radius 0.1) is
//!   exactly BENCHMARKS.md's: two corridors x ∈ [0.5, 1.1] and [2.5, 3.1], y ∈ [0.5, 3.1],
//!   joined along y ∈ [2.5, 3.1]. Contacts are frictionless (friction 0, combine rule min) and
//!   inelastic; no gravity.
//! - Action: a 2-D force, gear 100, clipped to [−1, 1]². Each env step clips the velocity to
//!   ±5 per axis (as D4RL does before simulating), then runs 5 rapier steps of 0.01 s with the
//!   force applied. MuJoCo's joint damping 1 (a force −v) is rapier's linear damping 1/m.
//! - Start: uniform over free space with a velocity uniform in ±5.2 per axis. Goal: the state
//!   25 uniform-random-action steps later ([`GoalMode::Dataset`], reachable in 25 steps; `n`
//!   steps with [`GoalMode::DatasetSteps`]), an independent uniform free-space point
//!   ([`GoalMode::RandomState`]), or, for a region goal, a start outside the region and the
//!   marker at its free centre ([`GoalMode::Region`]).
//! - Frames: the ball, the goal marker (z = 0), the maze fixture, the spec's region sites, and
//!   the contacts of rapier's narrow phase (`[maze, agent]` while the ball touches a wall).
//!   Success is the spec's goal (`at`: within τ_g = 0.5), decided by the verifier alone.

use super::physics::Physics;
use super::render::{palette, Image, View};
use super::rng::{derive, Rng};
use super::{plan, GoalMode, NavNames, Render, Scripted, Task};
use evwm_stdlib::state::{Frame, Scene};
use rapier3d::prelude::*;

/// Ball radius (m).
pub const RADIUS: f64 = 0.1;
/// Ball density (kg/m³).
pub const DENSITY: f64 = 1000.0;
/// Actuator gear: force = GEAR · action.
pub const GEAR: f64 = 100.0;
/// MuJoCo joint damping (N·s/m).
pub const DAMPING: f64 = 1.0;
/// Physics step (s).
pub const PHYSICS_DT: f64 = 0.01;
/// Physics steps per env step.
pub const SUBSTEPS: usize = 5;
/// Velocity clip per axis (m/s).
pub const MAX_SPEED: f64 = 5.0;
/// Initial velocities are uniform in ±this per axis.
pub const START_SPEED: f64 = 5.2;
/// Dataset goals are this many random steps after the start.
pub const DATASET_HORIZON: usize = 25;

/// Convex pieces of the centre's free space: left corridor, right corridor, top junction.
pub const PIECES: [[f64; 4]; 3] = [
    [0.5, 0.5, 1.1, 3.1],
    [2.5, 0.5, 3.1, 3.1],
    [0.5, 2.5, 3.1, 3.1],
];
/// Wall boxes [xmin, ymin, xmax, ymax]: the outer ring and the inner block.
pub const WALLS: [[f64; 4]; 5] = [
    [0.0, 0.0, 3.6, 0.4],
    [0.0, 3.2, 3.6, 3.6],
    [0.0, 0.0, 0.4, 3.6],
    [3.2, 0.0, 3.6, 3.6],
    [1.2, 0.4, 2.4, 2.4],
];
/// Junction waypoints between the top piece and each corridor.
const JUNCTIONS: [[f64; 2]; 2] = [[0.8, 2.8], [2.8, 2.8]];
const VIEW: View = View {
    x0: 0.0,
    y0: 0.0,
    x1: 3.6,
    y1: 3.6,
};

/// The PointMaze task.
pub struct PointMaze {
    names: NavNames,
    goal_mode: GoalMode,
}

/// One episode: the rapier world, the ball, the goal.
#[derive(Clone)]
pub struct MazeState {
    physics: Physics,
    ball: RigidBodyHandle,
    goal: [f64; 2],
}

impl MazeState {
    pub fn position(&self) -> [f64; 2] {
        let p = self
            .physics
            .pose(self.ball)
            .map_or([f64::NAN; 3], |p| p.pos);
        [p[0], p[1]]
    }
    pub fn velocity(&self) -> [f64; 2] {
        let v = self.physics.linvel(self.ball);
        [v[0], v[1]]
    }
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }
    /// Whether the ball touches a wall (rapier's narrow phase).
    pub fn touching(&self) -> bool {
        self.physics.touching(self.ball)
    }
}

/// Whether a centre position lies in the free space.
pub fn is_free(p: [f64; 2]) -> bool {
    PIECES.iter().any(|r| in_box(p, r, 0.0))
}

fn in_box(p: [f64; 2], r: &[f64; 4], tol: f64) -> bool {
    p[0] >= r[0] - tol && p[0] <= r[2] + tol && p[1] >= r[1] - tol && p[1] <= r[3] + tol
}

/// A point uniform over the free space (the union of the pieces).
pub fn sample_free(rng: &mut Rng) -> [f64; 2] {
    loop {
        let p = [rng.uniform(0.5, 3.1), rng.uniform(0.5, 3.1)];
        if is_free(p) {
            return p;
        }
    }
}

fn build_world(names: &NavNames, pos: [f64; 2], vel: [f64; 2]) -> (Physics, RigidBodyHandle) {
    let mut p = Physics::new(PHYSICS_DT, [0.0; 3]);
    let mass = DENSITY * 4.0 / 3.0 * std::f64::consts::PI * RADIUS.powi(3);
    let body = RigidBodyBuilder::dynamic()
        .translation(Vector::new(pos[0] as f32, pos[1] as f32, 0.0))
        .linvel(Vector::new(vel[0] as f32, vel[1] as f32, 0.0))
        .linear_damping((DAMPING / mass) as f32)
        .locked_axes(LockedAxes::TRANSLATION_LOCKED_Z | LockedAxes::ROTATION_LOCKED)
        .can_sleep(false);
    let ball = ColliderBuilder::ball(RADIUS as f32)
        .density(DENSITY as f32)
        .friction(0.0)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .restitution(0.0)
        .restitution_combine_rule(CoefficientCombineRule::Min);
    let (b, _) = p.insert(&names.agent, body, vec![ball]);
    let walls = WALLS
        .iter()
        .map(|&[x0, y0, x1, y1]| {
            ColliderBuilder::cuboid(((x1 - x0) / 2.0) as f32, ((y1 - y0) / 2.0) as f32, 0.5)
                .translation(Vector::new(
                    ((x0 + x1) / 2.0) as f32,
                    ((y0 + y1) / 2.0) as f32,
                    0.0,
                ))
                .friction(0.0)
                .restitution(0.0)
        })
        .collect();
    p.insert(&names.fixture, RigidBodyBuilder::fixed(), walls);
    (p, b)
}

fn physics_step(p: &mut Physics, ball: RigidBodyHandle, a: &[f64]) {
    let fx = a.first().copied().unwrap_or(0.0);
    let fy = a.get(1).copied().unwrap_or(0.0);
    let body = &mut p.world.bodies[ball];
    let v = body.linvel();
    let clip = MAX_SPEED as f32;
    body.set_linvel(
        Vector::new(v.x.clamp(-clip, clip), v.y.clamp(-clip, clip), 0.0),
        true,
    );
    body.reset_forces(true);
    body.add_force(
        Vector::new((GEAR * fx) as f32, (GEAR * fy) as f32, 0.0),
        true,
    );
    for _ in 0..SUBSTEPS {
        p.step();
    }
}

impl PointMaze {
    pub fn new(names: NavNames, goal_mode: GoalMode) -> PointMaze {
        PointMaze { names, goal_mode }
    }
    pub fn names(&self) -> &NavNames {
        &self.names
    }
    pub fn goal_mode(&self) -> GoalMode {
        self.goal_mode
    }
}

/// The waypoint the expert steers to: the goal when the ball shares a convex piece with it,
/// else the junction into the next piece on the way.
pub fn waypoint(p: [f64; 2], goal: [f64; 2]) -> [f64; 2] {
    let pieces = |q: [f64; 2], tol: f64| -> [bool; 3] {
        [
            in_box(q, &PIECES[0], tol),
            in_box(q, &PIECES[1], tol),
            in_box(q, &PIECES[2], tol),
        ]
    };
    // A little slack so a ball touching a wall still counts as inside its piece.
    let (a, g) = (pieces(p, 0.05), pieces(goal, 0.05));
    if (0..3).any(|i| a[i] && g[i]) {
        return goal;
    }
    if a[2] {
        // In the top piece: go to the junction of the goal's corridor.
        return if g[0] { JUNCTIONS[0] } else { JUNCTIONS[1] };
    }
    // In a corridor, the goal elsewhere: up to this corridor's junction.
    if a[0] {
        JUNCTIONS[0]
    } else if a[1] {
        JUNCTIONS[1]
    } else {
        goal
    }
}

impl Task for PointMaze {
    type State = MazeState;
    fn name(&self) -> &str {
        "pointmaze"
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn proprio_dim(&self) -> usize {
        4
    }
    fn dt(&self) -> f64 {
        PHYSICS_DT * SUBSTEPS as f64
    }
    fn scene(&self) -> Scene {
        self.names.scene("pointmaze_umaze", "point_mass", "maze")
    }
    fn reset(&self, seed: u64) -> MazeState {
        let mut rng = Rng::new(derive(seed, 0));
        let mut start = sample_free(&mut rng);
        let region = match self.goal_mode {
            GoalMode::Region => self.names.goal_region(),
            _ => None,
        };
        if let Some(r) = region {
            // outside the goal's box (a box covering all free space keeps the last draw)
            for _ in 0..1000 {
                if !in_box(start, &r, 0.0) {
                    break;
                }
                start = sample_free(&mut rng);
            }
        }
        let vel = [
            rng.uniform(-START_SPEED, START_SPEED),
            rng.uniform(-START_SPEED, START_SPEED),
        ];
        let goal = match self.goal_mode {
            GoalMode::RandomState => sample_free(&mut rng),
            GoalMode::Region => {
                let free_centre = self
                    .names
                    .goal_plan
                    .as_ref()
                    .ok()
                    .and_then(|g| g.target(start, &PIECES));
                free_centre.unwrap_or(start)
            }
            GoalMode::Dataset | GoalMode::DatasetSteps(_) => {
                let n = match self.goal_mode {
                    GoalMode::DatasetSteps(n) => n,
                    _ => DATASET_HORIZON,
                };
                let (mut w, b) = build_world(&self.names, start, vel);
                let mut arng = Rng::new(derive(seed, 1));
                for _ in 0..n {
                    let a = [arng.uniform(-1.0, 1.0), arng.uniform(-1.0, 1.0)];
                    physics_step(&mut w, b, &a);
                }
                let p = w.pose(b).map_or([f64::NAN; 3], |p| p.pos);
                [p[0], p[1]]
            }
        };
        let (physics, ball) = build_world(&self.names, start, vel);
        let mut s = MazeState {
            physics,
            ball,
            goal,
        };
        // Let the narrow phase see the start configuration (contacts of frame 0).
        s.physics.detect();
        s
    }
    fn step(&self, s: &mut MazeState, action: &[f64]) {
        physics_step(&mut s.physics, s.ball, action);
    }
    fn frame(&self, s: &MazeState) -> Frame {
        self.names.frame(s.position(), s.goal, s.physics.contacts())
    }
    fn proprio(&self, s: &MazeState) -> Vec<f64> {
        let (p, v) = (s.position(), s.velocity());
        vec![p[0], p[1], v[0], v[1]]
    }
    fn default_steps(&self) -> usize {
        match &self.names.goal_plan {
            Ok(super::NavGoal::Region { .. }) => 150,
            _ => 100,
        }
    }
}

impl PointMaze {
    /// Where the expert heads: the goal marker, or the goal region's free part.
    pub fn target(&self, s: &MazeState) -> [f64; 2] {
        match &self.names.goal_plan {
            Ok(g) => g.target(s.goal, &PIECES).unwrap_or(s.goal),
            Err(_) => s.position(),
        }
    }
}

/// The expert: waypoints through the U to [`PointMaze::target`], PD feedback (privileged:
/// position and velocity from the true state; stateless).
impl Scripted for PointMaze {
    type Expert = ();
    fn expert(&self, _: &MazeState, _: u64) {}
    fn expert_act(&self, _: &mut (), s: &MazeState) -> Vec<f64> {
        let (p, v) = (s.position(), s.velocity());
        let w = waypoint(p, self.target(s));
        let (kp, kd) = (EXPERT_KP, EXPERT_KD);
        (0..2)
            .map(|i| (kp * (w[i] - p[i]) - kd * v[i]).clamp(-1.0, 1.0))
            .collect()
    }
    fn skill(&self, _: &()) -> Option<String> {
        Some("navigate".into())
    }
    fn plan(&self, _seed: u64) -> Result<plan::Plan, plan::PlanError> {
        let g = self.names.goal_plan.clone()?;
        if let super::NavGoal::Region { literals, rect } = &g {
            if g.target([0.0; 2], &PIECES).is_none() {
                return plan::refuse(
                    literals.join(" "),
                    format!(
                        "the region (x {:.2}..{:.2}, y {:.2}..{:.2}) holds no free space of the maze: \
                         outside the ball's reach",
                        rect[0], rect[2], rect[1], rect[3]
                    ),
                );
            }
        }
        Ok(g.plan(self.default_steps()))
    }
}

impl Render for PointMaze {
    fn render(&self, s: &MazeState, img: &mut Image) {
        img.fill(palette::FLOOR);
        for r in WALLS {
            img.fill_rect(&VIEW, r, palette::WALL);
        }
        let g = s.goal;
        img.fill_disc(&VIEW, g[0], g[1], 0.12, 1.5, palette::GOAL);
        let p = s.position();
        img.fill_disc(&VIEW, p[0], p[1], RADIUS, 1.5, palette::AGENT);
    }
}

/// The expert's PD gains (action units per metre, per m/s).
pub const EXPERT_KP: f64 = 3.0;
pub const EXPERT_KD: f64 = 0.6;
