//! Wall-Single (DINO-WM's wall environment, BENCHMARKS.md): two rooms split by a wall with a door.
//!
//! Kinematic, as the benchmark defines it — position += 2·action — so there is no physics
//! engine here: the wall test is exact segment geometry.
//!
//! - Arena 65 × 65 with border walls at 4 and 60; the wall at x = 32 is 6 wide (faces at 29 and
//!   35) with a door y ∈ [26, 34] (±4 around 30).
//! - A move that would cross a border or a wall face outside the door stops at the wall, pushed
//!   back 0.5; inside the doorway a move towards a jamb stops 0.5 short of it. Actions are
//!   clipped to [−1, 1]², so a step moves at most 2 per axis and never jumps the 6-wide wall.
//! - Start uniform in a random room, the goal uniform in the other (0.5 from every wall).
//! - Frames: the agent, the goal marker, the wall fixture and the spec's region sites;
//!   contacts `[wall, agent]` on a step that a wall stopped. One step is 0.1 s of log time.

use super::render::{palette, Image, View};
use super::rng::{derive, Rng};
use super::{plan, NavGoal, NavNames, Render, Scripted, Task};
use evwm_stdlib::state::{Frame, Scene};

pub const BORDER_LO: f64 = 4.0;
pub const BORDER_HI: f64 = 60.0;
pub const WALL_LO: f64 = 29.0;
pub const WALL_HI: f64 = 35.0;
pub const DOOR_LO: f64 = 26.0;
pub const DOOR_HI: f64 = 34.0;
pub const DOOR_Y: f64 = 30.0;
pub const PUSH_BACK: f64 = 0.5;
/// Position change per unit action.
pub const SCALE: f64 = 2.0;
const VIEW: View = View {
    x0: 0.0,
    y0: 0.0,
    x1: 65.0,
    y1: 65.0,
};

pub struct WallSingle {
    names: NavNames,
}

/// One episode.
#[derive(Clone, Debug, PartialEq)]
pub struct WallState {
    pub pos: [f64; 2],
    pub goal: [f64; 2],
    /// Whether the last step was stopped by a wall.
    pub blocked: bool,
}

fn in_slab(x: f64) -> bool {
    (WALL_LO..=WALL_HI).contains(&x)
}
fn in_door(y: f64) -> bool {
    (DOOR_LO..=DOOR_HI).contains(&y)
}

/// One move from `p` by `d`; returns the new position and whether a wall stopped it.
pub fn advance(p: [f64; 2], d: [f64; 2]) -> ([f64; 2], bool) {
    let mut q = [p[0] + d[0], p[1] + d[1]];
    let mut hit = false;
    for v in &mut q {
        if *v < BORDER_LO {
            *v = BORDER_LO + PUSH_BACK;
            hit = true;
        } else if *v > BORDER_HI {
            *v = BORDER_HI - PUSH_BACK;
            hit = true;
        }
    }
    let inside = in_slab(p[0]);
    if !inside {
        // Crossing a face from a room: where does the segment meet it?
        let face = if p[0] < WALL_LO && q[0] >= WALL_LO {
            Some(WALL_LO)
        } else if p[0] > WALL_HI && q[0] <= WALL_HI {
            Some(WALL_HI)
        } else {
            None
        };
        if let Some(fx) = face {
            let s = (fx - p[0]) / (q[0] - p[0]);
            let yc = p[1] + s * (q[1] - p[1]);
            if !in_door(yc) {
                let back = if fx == WALL_LO { -PUSH_BACK } else { PUSH_BACK };
                return ([fx + back, yc], true);
            }
            if in_slab(q[0]) && !in_door(q[1]) {
                q[1] = q[1].clamp(DOOR_LO + PUSH_BACK, DOOR_HI - PUSH_BACK);
                hit = true;
            }
        }
    } else if !in_door(q[1]) && (in_slab(q[0]) || !in_door(p[1])) {
        // In the doorway: the jambs stop a move along y.
        q[1] = q[1].clamp(DOOR_LO + PUSH_BACK, DOOR_HI - PUSH_BACK);
        hit = true;
    } else if !in_slab(q[0]) {
        // Leaving the doorway: the exit point must be in the door.
        let fx = if q[0] < WALL_LO { WALL_LO } else { WALL_HI };
        let s = (fx - p[0]) / (q[0] - p[0]);
        let yc = p[1] + s * (q[1] - p[1]);
        if !in_door(yc) {
            q[1] = q[1].clamp(DOOR_LO + PUSH_BACK, DOOR_HI - PUSH_BACK);
            hit = true;
        }
    }
    (q, hit)
}

/// Which room a point is in: -1 left, +1 right, 0 in the doorway.
pub fn room(p: [f64; 2]) -> i32 {
    if p[0] < WALL_LO {
        -1
    } else if p[0] > WALL_HI {
        1
    } else {
        0
    }
}

fn sample_room(rng: &mut Rng, side: i32) -> [f64; 2] {
    let (x0, x1) = if side < 0 {
        (BORDER_LO + PUSH_BACK, WALL_LO - PUSH_BACK)
    } else {
        (WALL_HI + PUSH_BACK, BORDER_HI - PUSH_BACK)
    };
    [
        rng.uniform(x0, x1),
        rng.uniform(BORDER_LO + PUSH_BACK, BORDER_HI - PUSH_BACK),
    ]
}

/// The expert's waypoint: the goal in the same room, else the door.
pub fn waypoint(p: [f64; 2], goal: [f64; 2]) -> [f64; 2] {
    let (ra, rg) = (room(p), room(goal));
    if rg == 0 {
        // A goal in the doorway: straight there from the doorway, else from the approach
        // point of the agent's room once aligned with the door.
        if ra == 0 {
            return goal;
        }
        let approach = [if ra < 0 { WALL_LO - 3.0 } else { WALL_HI + 3.0 }, DOOR_Y];
        let aligned = (p[1] - DOOR_Y).abs() < 1.0 && (p[0] - approach[0]) * f64::from(ra) < 1.5;
        return if aligned { goal } else { approach };
    }
    if ra == rg && ra != 0 {
        return goal;
    }
    // The point 3 beyond the wall on the goal's side, at the door's centre line.
    let exit = [if rg < 0 { WALL_LO - 3.0 } else { WALL_HI + 3.0 }, DOOR_Y];
    if ra == 0 {
        return exit;
    }
    let approach = [if ra < 0 { WALL_LO - 3.0 } else { WALL_HI + 3.0 }, DOOR_Y];
    // Aligned with the door and between the approach point and the wall: go through.
    let aligned = (p[1] - DOOR_Y).abs() < 1.0 && (p[0] - approach[0]) * f64::from(ra) < 1.5;
    if aligned {
        exit
    } else {
        approach
    }
}

impl WallSingle {
    pub fn new(names: NavNames) -> WallSingle {
        WallSingle { names }
    }
}

impl Task for WallSingle {
    type State = WallState;
    fn name(&self) -> &str {
        "wall_single"
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn proprio_dim(&self) -> usize {
        2
    }
    fn dt(&self) -> f64 {
        0.1
    }
    fn scene(&self) -> Scene {
        self.names.scene("wall_single", "point_mass", "wall")
    }
    fn reset(&self, seed: u64) -> WallState {
        let mut rng = Rng::new(derive(seed, 0));
        let side = if rng.below(2) == 0 { -1 } else { 1 };
        let pos = sample_room(&mut rng, side);
        let goal = sample_room(&mut rng, -side);
        WallState {
            pos,
            goal,
            blocked: false,
        }
    }
    fn step(&self, s: &mut WallState, action: &[f64]) {
        let d = [
            SCALE * action.first().copied().unwrap_or(0.0),
            SCALE * action.get(1).copied().unwrap_or(0.0),
        ];
        let (q, hit) = advance(s.pos, d);
        s.pos = q;
        s.blocked = hit;
    }
    fn frame(&self, s: &WallState) -> Frame {
        let contacts = if s.blocked {
            vec![[self.names.agent.clone(), self.names.fixture.clone()]]
        } else {
            vec![]
        };
        self.names.frame(s.pos, s.goal, contacts)
    }
    fn proprio(&self, s: &WallState) -> Vec<f64> {
        s.pos.to_vec()
    }
    fn default_steps(&self) -> usize {
        60
    }
}

/// Free space of the agent's position: the two rooms and the doorway.
pub const FREE: [[f64; 4]; 3] = [
    [
        BORDER_LO + PUSH_BACK,
        BORDER_LO + PUSH_BACK,
        WALL_LO - PUSH_BACK,
        BORDER_HI - PUSH_BACK,
    ],
    [
        WALL_HI + PUSH_BACK,
        BORDER_LO + PUSH_BACK,
        BORDER_HI - PUSH_BACK,
        BORDER_HI - PUSH_BACK,
    ],
    [WALL_LO, DOOR_LO + PUSH_BACK, WALL_HI, DOOR_HI - PUSH_BACK],
];

impl WallSingle {
    /// Where the expert heads: the goal marker, or the goal region's free part.
    pub fn target(&self, s: &WallState) -> [f64; 2] {
        match &self.names.goal_plan {
            Ok(g) => g.target(s.goal, &FREE).unwrap_or(s.goal),
            Err(_) => s.pos,
        }
    }
}

/// The expert: waypoints through the door to [`WallSingle::target`] (privileged; stateless).
impl Scripted for WallSingle {
    type Expert = ();
    fn expert(&self, _: &WallState, _: u64) {}
    fn expert_act(&self, _: &mut (), s: &WallState) -> Vec<f64> {
        let w = waypoint(s.pos, self.target(s));
        (0..2)
            .map(|i| ((w[i] - s.pos[i]) / SCALE).clamp(-1.0, 1.0))
            .collect()
    }
    fn skill(&self, _: &()) -> Option<String> {
        Some("navigate".into())
    }
    fn plan(&self, _seed: u64) -> Result<plan::Plan, plan::PlanError> {
        let g = self.names.goal_plan.clone()?;
        if let NavGoal::Region { literals, .. } = &g {
            if g.target([0.0; 2], &FREE).is_none() {
                return plan::refuse(
                    literals.join(" "),
                    "the region holds no free space of the arena: outside the agent's reach",
                );
            }
        }
        Ok(g.plan(self.default_steps()))
    }
}

impl Render for WallSingle {
    fn render(&self, s: &WallState, img: &mut Image) {
        img.fill(palette::FLOOR);
        let walls = [
            [0.0, 0.0, 65.0, BORDER_LO],
            [0.0, BORDER_HI, 65.0, 65.0],
            [0.0, 0.0, BORDER_LO, 65.0],
            [BORDER_HI, 0.0, 65.0, 65.0],
            [WALL_LO, BORDER_LO, WALL_HI, DOOR_LO],
            [WALL_LO, DOOR_HI, WALL_HI, BORDER_HI],
        ];
        for r in walls {
            img.fill_rect(&VIEW, r, palette::WALL);
        }
        img.fill_disc(&VIEW, s.goal[0], s.goal[1], 1.5, 1.5, palette::GOAL);
        img.fill_disc(&VIEW, s.pos[0], s.pos[1], 1.0, 1.5, palette::AGENT);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_stops_outside_the_door_and_passes_through_it() {
        let (q, hit) = advance([28.0, 10.0], [2.0, 0.0]);
        assert!(hit && q == [28.5, 10.0], "{q:?}");
        let (q, hit) = advance([28.0, 30.0], [2.0, 0.0]);
        assert!(!hit && q == [30.0, 30.0]);
        let (q, hit) = advance([30.0, 33.0], [0.0, 2.0]);
        assert!(hit && q == [30.0, 33.5]);
        let (q, hit) = advance([36.0, 40.0], [-2.0, 0.0]);
        assert!(hit && q == [35.5, 40.0]);
        let (q, hit) = advance([5.0, 5.0], [-2.0, -2.0]);
        assert!(hit && q == [4.5, 4.5]);
    }

    /// Random moves from random free points never end inside a wall or outside the arena, and
    /// never cross from one room to the other except through the door.
    #[test]
    fn random_moves_stay_out_of_the_walls() {
        let mut rng = Rng::new(11);
        let free = |p: [f64; 2]| {
            (BORDER_LO..=BORDER_HI).contains(&p[0])
                && (BORDER_LO..=BORDER_HI).contains(&p[1])
                && (!in_slab(p[0]) || in_door(p[1]))
        };
        let mut p = [10.0, 10.0];
        let mut crossings = 0;
        for i in 0..200_000 {
            if i % 1000 == 999 {
                // Start some walks right at the door, where the jambs are.
                p = [rng.uniform(26.0, 38.0), rng.uniform(22.0, 38.0)];
                if !free(p) {
                    p = [20.0, 30.0];
                }
            }
            let d = [rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0)];
            let (q, _) = advance(p, d);
            assert!(free(q), "{p:?} + {d:?} -> {q:?}");
            if room(p) * room(q) < 0 {
                // Jumping the 6-wide wall in one step is impossible with |d| <= 2 per axis.
                panic!("{p:?} -> {q:?} jumped the wall");
            }
            if room(p) != room(q) {
                crossings += 1;
            }
            p = q;
        }
        assert!(crossings > 100, "the door was hardly used: {crossings}");
    }
}
