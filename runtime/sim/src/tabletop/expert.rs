//! The tabletop's skill controllers: one stateless feedback controller per skill
//! ([`super::skills::Skill`]), parameterised by the atom's arguments (which object, which place,
//! which drawer) and by the parameters the planner sampled (the placement offset), each deciding
//! its phase from the current state. **Privileged**: they read the true state (object poses,
//! joint values, what the grasp holds), as a scripted expert may. docs/SIM.md lists what each
//! does; `skills.rs` composes them into plans.

use super::*;

/// The experts' grip height on the bottle (along its axis, from the base) and the height the
/// gripper carries it at.
pub const NECK_GRASP: f64 = 0.24;
pub const SAFE_Z: f64 = 1.62;

/// The drawer expert's grip, in the cabinet's frame relative to the drawer's level: the
/// gripper's origin `HANDLE_OUT` in front of the cabinet's centre line (the fingers then
/// overlap the handle's end faces by 11 mm and the palm stays 16 mm clear of the drawer
/// fronts) and `HANDLE_DZ` below the handle (so the palm passes under the handle of the drawer
/// above; level with it for the top drawer, whose palm passes over the cabinet's top panel).
/// It pulls to [`DRAWER_PULL`], lets go past [`DRAWER_DONE`] and counts the drawer as open
/// past [`DRAWER_OK`] (LIBERO's open test is q < −0.14).
pub const HANDLE_OUT: f64 = -0.117;
pub const HANDLE_DZ: f64 = -0.02;
pub const DRAWER_PULL: f64 = -0.158;
pub const DRAWER_DONE: f64 = -0.15;
pub const DRAWER_OK: f64 = -0.143;
/// Closing pushes to [`DRAWER_PUSH`] (the joint's stop is at 0.01), lets go past
/// [`CLOSE_DONE`] and counts the drawer as closed past [`CLOSE_OK`] (LIBERO: q > 0).
pub const DRAWER_PUSH: f64 = 0.012;
pub const CLOSE_DONE: f64 = 0.006;
pub const CLOSE_OK: f64 = 0.003;
/// The knob expert turns the knob to [`KNOB_TURN`] rad and lets go past [`KNOB_DONE`]
/// (LIBERO's turn-on test is q ≥ 0.5).
pub const KNOB_TURN: f64 = 1.2;
pub const KNOB_DONE: f64 = 1.0;
/// Turning it off: towards [`KNOB_OFF_TURN`] (past the joint's stop at −0.005), letting go
/// below [`KNOB_OFF_DONE`].
pub const KNOB_OFF_TURN: f64 = -0.05;
pub const KNOB_OFF_DONE: f64 = -0.002;
/// The gripper's origin holds the knob this high over the knob's base.
const KNOB_GRIP_Z: f64 = 0.015;
/// The pushing expert: the gripper's origin over the table while pushing (fingertips 4 mm
/// above it, the open fingers' fronts on the plate's rim).
const PUSH_Z: f64 = TABLE_TOP + 0.014;

/// The bowl expert's grip: the height of the gripper's origin above the bowl's base (the
/// fingers then overlap the wall's upper 19 mm), the wall's radius, and the height it carries
/// the bowl at (gripper z).
pub const BOWL_GRIP: f64 = 0.04;
pub const BOWL_WALL_R: f64 = 0.051;
pub const BOWL_CARRY_Z: f64 = 1.1;
/// The drawer's tray (cabinet frame, relative to the drawer's travel): the inner face of its
/// front panel, the front of its handle bar and the bar's half height (as `Tabletop::build`
/// makes them); the bowl's outer radius across its flat walls (they are turned to face the
/// drawer's axis when it goes into a drawer).
const TRAY_FRONT_IN: f64 = -0.082;
const HANDLE_FRONT: f64 = -0.118;
const HANDLE_HALF: f64 = 0.008;
/// The drawer's front panel's half height over its level.
const DRAWER_FRONT_HALF: f64 = 0.031;
const BOWL_R_OUT: f64 = 0.055;
/// The bowl's rim over its base, and how far over a bowl's rim the fingertips (1 cm under the
/// gripper's origin) let go of what they put in it.
const BOWL_RIM: f64 = 0.044;
const FINGERTIP_CLEAR: f64 = 0.01 + 0.004;
/// The top of the gripper's palm over its origin, and how far its fingertips reach below it.
const PALM_TOP: f64 = 0.07;
const FINGERTIP_BELOW: f64 = 0.01;
/// Hooking a bowl out from under a drawer: the gripper's origin this far out from the bowl's
/// centre and this high over its base (closed fingertips 12 mm over the base, 4 mm over its
/// plate).
const HOOK_R: f64 = 0.032;
const HOOK_Z: f64 = 0.022;

use super::skills::Place;

impl Tabletop {
    /// Where the bottle's base goes (`lift` metres back from its resting place: the expert
    /// releases there), the gripper's goal orientation, and the direction it comes in from.
    /// The rack's tilted region: in the site's frame, against the stop, its side on the back
    /// plate, coming in along the region's normal. A flat place: upright on the place's surface
    /// point, coming down from above.
    pub(super) fn place_target(
        &self,
        s: &TabletopState,
        place: &Place,
        off: [f64; 2],
        lift: f64,
    ) -> (Iso, Q, V3) {
        let (site, local) = match self.rack_site(place) {
            Some(site) => (
                s.iso(s.rack).mul(&site),
                Iso::new(
                    [off[0], 0.005 - 2.0 * lift, BOTTLE[0] + 0.003 + 0.5 * lift],
                    qexp([PI / 2.0, 0.0, 0.0]),
                ),
            ),
            None => {
                let p = self.surface(s, place, off);
                (Iso::at(p), Iso::at([0.0, 0.0, lift]))
            }
        };
        let base = site.mul(&local);
        let axis = qrot(base.q, [0.0, 0.0, 1.0]);
        let normal = qrot(site.q, [0.0, 0.0, 1.0]);
        (base, rotation_between([0.0, 0.0, 1.0], axis), normal)
    }

    /// The bottle experts (rack, cabinet top): grasp the bottle by the neck from above, lift it
    /// to a safe height, carry it over the target while turning it to the target's
    /// orientation, lower it to 10 cm out along the target's normal, come in along the normal,
    /// release just short of the resting place, and back off along the bottle's axis.
    /// Stateless: every phase is decided from the current state.
    pub(super) fn bottle_expert(
        &self,
        s: &TabletopState,
        b: usize,
        place: &Place,
        off: [f64; 2],
    ) -> Vec<f64> {
        let eef = s.eef();
        let bottle = s.object(b);
        let (rest, _, _) = self.place_target(s, place, off, 0.0);
        let axis = qrot(bottle.q, [0.0, 0.0, 1.0]);
        let rest_axis = qrot(rest.q, [0.0, 0.0, 1.0]);
        let aligned = axis[0] * rest_axis[0] + axis[1] * rest_axis[1] + axis[2] * rest_axis[2];
        let placed = norm(sub(bottle.p, rest.p)) < 0.03 && aligned > 0.98;
        // Fingers closing along world x, so they stay clear of the rack beside the bottle.
        let grip = yaw(PI / 2.0);
        let (target, rot, close) = if s.held() == Some(Held::Object(b)) {
            let (drop, q_star, normal) = self.place_target(s, place, off, 0.012);
            let q_star = qmul(q_star, grip);
            // The grasp holds the bottle as it closed on it, a few degrees off the gripper's
            // axis: turn the gripper so that the bottle itself ends up along the rest axis.
            let held_axis = qrot(qconj(eef.q), axis);
            let q_star = qmul(rotation_between(qrot(q_star, held_axis), rest_axis), q_star);
            // The grasp is rigid: put the gripper where it holds the bottle at `drop`, coming
            // in along the normal from `pre`.
            let rel = eef.inverse().mul(&bottle);
            let want = sub(drop.p, qrot(q_star, rel.p));
            let pre = add(want, scale(normal, 0.10));
            let rot_err = norm(qlog(qmul(q_star, qconj(eef.q))));
            let xy_pre = dist_xy(pre, eef.p);
            if segment_distance(eef.p, pre, want) < 0.015 {
                let there = norm(sub(want, eef.p)) < 0.01 && rot_err < 0.05;
                (want, q_star, !there)
            } else if xy_pre < 0.02 && eef.p[2] > pre[2] - 0.01 {
                (pre, q_star, true)
            } else if eef.p[2] < SAFE_Z - 0.03 {
                ([eef.p[0], eef.p[1], SAFE_Z], grip, true)
            } else {
                ([pre[0], pre[1], SAFE_Z], q_star, true)
            }
        } else if placed {
            // Open fully where it let go, then back off along the bottle's axis.
            if s.finger_gap() < FINGER_OPEN - 0.002 {
                (eef.p, eef.q, false)
            } else {
                (bottle.apply([0.0, 0.0, 0.42]), eef.q, false)
            }
        } else {
            let neck = bottle.apply([0.0, 0.0, NECK_GRASP]);
            let above = [neck[0], neck[1], neck[2] + 0.12];
            let xy = dist_xy(neck, eef.p);
            if xy > 0.03 {
                // From afar at the start's height at least, rising first: coming from
                // another skill lower down (the bowl set on the cabinet's top), the straight
                // way at the neck's height crossed the wine rack's corner and stuck there.
                let z = eef.p[2].max(above[2]).max(GRIPPER_START[2]);
                (up_first(eef.p, [above[0], above[1], z]), grip, false)
            } else if xy > 0.01 {
                ([above[0], above[1], eef.p[2].max(above[2])], grip, false)
            } else {
                // Close once centred on the neck (a finger landing first pushes the bottle
                // and tilts it); keep closing once started.
                let started = s.finger_gap() < FINGER_OPEN - 0.001;
                let close = (xy < 0.004 && (neck[2] - eef.p[2]).abs() < 0.012)
                    || (started && norm(sub(neck, eef.p)) < 0.012);
                (neck, grip, close)
            }
        };
        servo_action(s, target, rot, close)
    }

    /// The point an object's bottom rests on at `place` (1 mm of clearance included), with
    /// the planner's offset `off` (world x, y) from the place's centre: a plate's top or a
    /// bowl's base plate (its centre), the stove's top at the cook region's centre, the
    /// cabinet's top side, an open drawer's tray 1 cm in front of its centre (the part out of
    /// the cabinet is 14 cm deep, the bowl 11 cm wide), a table zone's centre, a table point.
    pub(super) fn surface(&self, s: &TabletopState, place: &Place, off: [f64; 2]) -> V3 {
        let p = match place {
            Place::OnObject(j) => {
                let p = s.object(*j).p;
                let top = match self.spec.objects[*j].category.as_str() {
                    "cream_cheese" => 0.012,
                    _ => 0.008,
                };
                [p[0], p[1], p[2] + top + 0.001]
            }
            Place::Site(i) => {
                let site = &self.spec.sites[*i];
                match &site.kind {
                    SiteKind::Zone(r) => {
                        [(r[0] + r[2]) / 2.0, (r[1] + r[3]) / 2.0, TABLE_TOP + 0.001]
                    }
                    SiteKind::Fixture { parent, local, .. } => {
                        if *parent == self.spec.stove.0 {
                            let st = s.iso(s.stove);
                            let c = st.mul(local).p;
                            [c[0], c[1], st.p[2] + 0.01 + 0.001]
                        } else if *parent == self.spec.cabinet.0 {
                            let c = s.iso(s.cabinet).mul(local).p;
                            [c[0], c[1], c[2] + 0.0015]
                        } else {
                            s.iso(s.rack).mul(local).p
                        }
                    }
                }
            }
            Place::Drawer(k) => {
                let (y_min, y_max) = self.drawer_window(s, *k);
                let y = if y_min <= y_max {
                    (y_min + y_max) / 2.0
                } else {
                    y_min
                };
                s.cabinet_pose
                    .apply([CAB_C[0], y, LEVELS[*k].1 - 0.027 + 0.001])
            }
            Place::Table(x, y) => [*x, *y, TABLE_TOP + 0.001],
            Place::Away | Place::ClearOf(_) | Place::Edge => {
                let p = s.eef().p;
                [p[0], p[1], TABLE_TOP + 0.001]
            }
        };
        [p[0] + off[0], p[1] + off[1], p[2]]
    }

    /// The span of cabinet-frame y over which a bowl's centre may come straight down into
    /// drawer `k`'s tray: its front wall behind the inner face of the tray's front panel,
    /// its back in front of what overhangs the tray's back part: the handle of the drawer
    /// above (its bar 10 cm over the tray: the bowl cannot pass under it on the way down),
    /// or for the top drawer the cabinet's top panel. Empty (min > max) when the drawer is
    /// not out far enough.
    pub(super) fn drawer_window(&self, s: &TabletopState, k: usize) -> (f64, f64) {
        let q = s.drawer_q()[k];
        let over = if k + 1 < LEVELS.len() {
            CAB_C[1] + s.drawer_q()[k + 1] + HANDLE_FRONT
        } else {
            CAB_C[1] - CAB_HALF[1]
        };
        let r = BOWL_R_OUT + 0.002;
        (CAB_C[1] + q + TRAY_FRONT_IN + r, over - r)
    }

    /// The world height of the top of what overhangs drawer `k`'s tray (see
    /// [`Self::drawer_window`]).
    fn drawer_overhang_top(&self, s: &TabletopState, k: usize) -> f64 {
        let z = if k + 1 < LEVELS.len() {
            LEVELS[k + 1].1 + HANDLE_HALF
        } else {
            CAB_TOP
        };
        s.cabinet_pose.p[2] + z
    }

    /// Where the grasped object's origin rests at `place` (`lift` metres above): the surface
    /// point plus the height of the object's origin over its bottom.
    pub(super) fn rest_point(
        &self,
        s: &TabletopState,
        obj: usize,
        place: &Place,
        off: [f64; 2],
        lift: f64,
    ) -> V3 {
        let base = match self.spec.objects[obj].category.as_str() {
            "cream_cheese" => 0.012,
            "plate" => 0.008,
            _ => 0.0,
        };
        let p = self.surface(s, place, off);
        [p[0], p[1], p[2] + base + lift]
    }

    /// The bowl experts: grasp the bowl's wall nearest world +x from above (the palm then lies
    /// along x, clear of the drawer handles on the cabinet's front and of the cream cheese),
    /// fingers closing across it, lift to [`BOWL_CARRY_Z`] (or 12 cm over where it lets go, if
    /// that is higher: the cabinet's top), carry over
    /// the target, come straight down once within 2 cm of it sideways, release 12 mm
    /// short of it, open fully and back off upwards. Stateless, as the bottle experts. The
    /// cream cheese goes the same way into the bowl, grasped across its 4 cm width.
    pub(super) fn bowl_expert(
        &self,
        s: &TabletopState,
        b: usize,
        place: &Place,
        off: [f64; 2],
    ) -> Vec<f64> {
        let cheese = self.spec.objects[b].category == "cream_cheese";
        // Not holding anything, the gripper never sweeps sideways through an open drawer's
        // front or tray (`sweep_guard`; the drawer expert hands over 7 cm in front of the
        // handle, at its height).
        if !cheese {
            // An open drawer may hang over the bowl (the top drawer, pulled out, covers where
            // LIBERO puts the bowl).
            for k in 0..LEVELS.len() {
                if s.drawer_q()[k] < -0.05 {
                    if let Some(a) = self.bowl_under_drawer(s, b, k) {
                        return a;
                    }
                }
            }
        }
        let eef = s.eef();
        let bowl = s.object(b);
        let rest = self.rest_point(s, b, place, off, 0.0);
        let up = qrot(bowl.q, [0.0, 0.0, 1.0]);
        let xy_rest = dist_xy(bowl.p, rest);
        let dz = bowl.p[2] - rest[2];
        // Set down on a free table point, leaning (its foot on the stove's base or the cheese's
        // edge) is still set down: picked up again there, it would be put back the same way,
        // over and over.
        let upright = if matches!(place, Place::Table(..)) {
            0.9
        } else {
            0.98
        };
        let placed = xy_rest < 0.02 && dz > -0.01 && dz < 0.03 && up[2] > upright;
        let level = |q: Q| {
            let f = qrot(q, [1.0, 0.0, 0.0]);
            yaw(f[1].atan2(f[0]))
        };
        let (target, rot, close) = if s.held() == Some(Held::Object(b)) {
            let mut q_star = level(eef.q);
            if let (Place::Drawer(_), true) = (place, cheese) {
                // The palm (12 cm long, along the gripper's y, the fingers' axis) across the
                // drawer's axis, so it goes down past the front of the drawer above (along it,
                // the palm met the top drawer's front and stood there, 1 cm over the tray).
                let c = yaw_of(s.cabinet_pose.q) + PI / 2.0;
                let cur = yaw_of(eef.q);
                q_star = yaw(cur - half_turn(cur - c));
            } else if let Place::Drawer(_) = place {
                // A flat wall toward the drawer's axis (the bowl's walls stand every π/4).
                let m = PI / 4.0;
                let rel_yaw = yaw_of(bowl.q) - yaw_of(s.cabinet_pose.q);
                let d = rel_yaw - m * (rel_yaw / m).round();
                q_star = yaw(yaw_of(eef.q) - d);
            }
            let rel = eef.inverse().mul(&bowl);
            let held_at = qrot(q_star, rel.p);
            // Released 12 mm over its resting place; into a bowl, high enough that the
            // fingertips clear its rim (opening inside it, the fingers wedge against its
            // walls and lift it off whatever it stands on).
            let lift = match place {
                Place::OnObject(j) if self.spec.objects[*j].category == "akita_black_bowl" => {
                    let rim = s.object(*j).p[2] + BOWL_RIM;
                    (rim + FINGERTIP_CLEAR - rest[2] + held_at[2]).max(0.012)
                }
                _ => 0.012,
            };
            let drop = self.rest_point(s, b, place, off, lift);
            let want = sub(drop, held_at);
            let rot_err = norm(qlog(qmul(q_star, qconj(eef.q))));
            let xy = dist_xy(want, eef.p);
            let carry = BOWL_CARRY_Z.max(want[2] + 0.12);
            // Into a drawer the way down is a narrow window (`drawer_window`): the bowl stays
            // 1 cm over what overhangs the tray until it is lined up within 5 mm.
            let guard = match place {
                Place::Drawer(k) => want[2] + self.drawer_overhang_top(s, *k) + 0.01 - drop[2],
                _ => f64::NEG_INFINITY,
            };
            if xy < 0.02 && (xy < 0.005 || eef.p[2] < guard - 0.005) {
                // Over the target: straight down, release there.
                let there = norm(sub(want, eef.p)) < 0.01 && rot_err < 0.1;
                (want, q_star, !there)
            } else if xy < 0.06 {
                // Close: correct sideways without coming lower.
                let z = eef.p[2].max(want[2] + 0.03).max(guard);
                ([want[0], want[1], z], q_star, true)
            } else if eef.p[2] < carry - 0.03 {
                ([eef.p[0], eef.p[1], carry], q_star, true)
            } else {
                ([want[0], want[1], carry], q_star, true)
            }
        } else if placed {
            // Open fully where it let go, then back off upwards; in a drawer's tray, rising
            // while opening (the outer finger, opening fully, would reach the tray's side
            // wall and wedge the bowl against the gripper).
            let in_tray = matches!(place, Place::Drawer(_));
            let t = if !in_tray && s.finger_gap() < FINGER_OPEN - 0.002 && eef.p[2] < rest[2] + 0.1
            {
                eef.p
            } else {
                [eef.p[0], eef.p[1], rest[2] + 0.3]
            };
            (t, level(eef.q), false)
        } else if cheese {
            // Across the box's 4 cm width (its local y), fingertips 2 mm under its centre.
            let f = qrot(bowl.q, [1.0, 0.0, 0.0]);
            let psi = f[1].atan2(f[0]);
            let grip = yaw(psi - PI * (psi / PI).round());
            let at = add(bowl.p, [0.0, 0.0, 0.008]);
            let xy = dist_xy(at, eef.p);
            if xy > 0.01 {
                ([at[0], at[1], eef.p[2].max(at[2] + 0.10)], grip, false)
            } else {
                let close = norm(sub(at, eef.p)) < 0.012;
                (at, grip, close)
            }
        } else if dist_xy(eef.p, bowl.p) < BOWL_WALL_R - 0.006 && eef.p[2] < bowl.p[2] + 0.07 {
            // Inside the bowl (it was hooked out from under a drawer): straight up with the
            // fingers closed (open, they span 11.4 cm, more than the bowl's 9.4 cm inside, and
            // wedge against its walls), opening only once the fingertips clear the rim.
            let clear = eef.p[2] > bowl.p[2] + BOWL_RIM + FINGERTIP_CLEAR;
            ([eef.p[0], eef.p[1], bowl.p[2] + 0.1], level(eef.q), !clear)
        } else {
            let (a, wall) = bowl_wall(&bowl, 0.0);
            // Fingers close along the gripper's y: turn it so its y is radial.
            let grip = yaw(a + PI / 2.0);
            let above = [wall[0], wall[1], wall[2] + 0.10];
            let xy = dist_xy(wall, eef.p);
            // Turned to the grip before coming down: open fingers turning over the bowl
            // (coming from a drawer's handle, a quarter turn away) can straddle its rim
            // obliquely and close on two walls at once.
            let turned = half_turn(yaw_of(eef.q) - yaw_of(grip)).abs() < 0.1;
            if xy > 0.01 || (!turned && eef.p[2] > wall[2] + 0.03) {
                ([above[0], above[1], eef.p[2].max(above[2])], grip, false)
            } else {
                let close = norm(sub(wall, eef.p)) < 0.012;
                (wall, grip, close)
            }
        };
        let target = if s.held().is_none() {
            self.sweep_guard(s, up_first(eef.p, target))
        } else {
            target
        };
        servo_action(s, target, rot, close)
    }

    /// `target`, unless the gripper (holding nothing) would sweep sideways through an open
    /// drawer on the way: the straight path's footprint (the palm's half width and a
    /// centimetre around the drawer's box, handle to back wall) crosses the drawer while the
    /// gripper, fingertips to palm, is at the height of its tray or front. Then it goes up
    /// first until the fingertips are 2 cm over the front, or on at its height if it is
    /// already up there. A gripper already over or under the drawer's box (sliding under the
    /// top drawer, hooking a bowl beside the middle one) and a move straight up or down are
    /// left alone.
    pub(super) fn sweep_guard(&self, s: &TabletopState, target: V3) -> V3 {
        let eef = s.eef().p;
        if dist_xy(eef, target) < 0.01 {
            return target;
        }
        let m = 0.03;
        let mut rise = f64::NEG_INFINITY;
        for k in 0..LEVELS.len() {
            if s.drawer_q()[k] > -0.02 {
                continue;
            }
            let (bx, under_z) = self.drawer_box(s, k);
            let inside = |p: V3| {
                p[0] > bx[0] - m && p[0] < bx[2] + m && p[1] > bx[1] - m && p[1] < bx[3] + m
            };
            if inside(eef) {
                continue;
            }
            let front_top = s.cabinet_pose.p[2] + LEVELS[k].1 + DRAWER_FRONT_HALF;
            let low = eef[2].min(target[2]) - FINGERTIP_BELOW;
            let high = eef[2].max(target[2]) + PALM_TOP;
            if low > front_top + 0.01 || high < under_z {
                continue;
            }
            let crosses = (0..=12).any(|i| {
                let t = i as f64 / 12.0;
                inside(add(eef, scale(sub(target, eef), t)))
            });
            if crosses {
                rise = rise.max(front_top + FINGERTIP_BELOW + 0.02);
            }
        }
        if rise == f64::NEG_INFINITY {
            target
        } else if eef[2] < rise - 0.005 {
            [eef[0], eef[1], rise]
        } else {
            [target[0], target[1], eef[2]]
        }
    }

    /// `target`, unless the empty gripper's open fingers still reach down beside an object
    /// it is moving away from (the bowl or the cheese it just set down: the next skill starts
    /// 7 cm from it, fingertips at its rim) and the move is sideways: then straight up first
    /// until the fingertips are 2 cm over the object's top. Moving sideways from there, a
    /// finger caught the rim and knocked the bowl over.
    pub(super) fn leave_up(&self, s: &TabletopState, target: V3) -> V3 {
        let eef = s.eef().p;
        if dist_xy(eef, target) < 0.03 {
            return target;
        }
        let mut rise = f64::NEG_INFINITY;
        for (i, o) in self.spec.objects.iter().enumerate() {
            let (r, h) = match o.category.as_str() {
                "akita_black_bowl" => (0.056, 0.05),
                "cream_cheese" => (0.036, 0.03),
                _ => continue,
            };
            let p = s.object(i).p;
            let reach = r + FINGER_OPEN + 0.01;
            let top = p[2] + h;
            if dist_xy(eef, p) < reach
                && dist_xy(target, p) > dist_xy(eef, p)
                && eef[2] - FINGERTIP_BELOW < top + 0.02
            {
                rise = rise.max(top + FINGERTIP_BELOW + 0.02);
            }
        }
        if eef[2] < rise - 0.005 {
            [eef[0], eef[1], rise]
        } else {
            target
        }
    }

    /// Drawer `k`'s footprint on the table (world x0, y0, x1, y1), handle to back wall, and
    /// the height of its tray's underside.
    fn drawer_box(&self, s: &TabletopState, k: usize) -> ([f64; 4], f64) {
        self.drawer_box_at(s, k, s.drawer_q()[k])
    }

    /// [`Self::drawer_box`] with the drawer at `q`.
    pub(super) fn drawer_box_at(&self, s: &TabletopState, k: usize, q: f64) -> ([f64; 4], f64) {
        let cab = s.cabinet_pose;
        let (cx, cy) = (CAB_C[0], CAB_C[1]);
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for x in [cx - 0.115, cx + 0.115] {
            for y in [cy - 0.118 + q, cy + 0.084 + q] {
                let p = cab.apply([x, y, 0.0]);
                b = [
                    b[0].min(p[0]),
                    b[1].min(p[1]),
                    b[2].max(p[0]),
                    b[3].max(p[1]),
                ];
            }
        }
        (b, cab.p[2] + LEVELS[k].1 - 0.033)
    }

    /// The bowl while an open drawer hangs over it (the top drawer, pulled out, covers where
    /// LIBERO puts the bowl): grasp the wall facing away from the drawer, coming down 8 cm
    /// further out and sliding in under the drawer at grip height, then slide the bowl out
    /// from under it before lifting. None once the bowl is clear (or in the drawer): the
    /// bowl expert's usual phases take over.
    fn bowl_under_drawer(&self, s: &TabletopState, b: usize, k: usize) -> Option<Vec<f64>> {
        let bowl = s.object(b);
        let (bx, under_z) = self.drawer_box(s, k);
        let r = 0.056 + 0.01;
        let near_x = bowl.p[0].clamp(bx[0], bx[2]);
        let near_y = bowl.p[1].clamp(bx[1], bx[3]);
        let covered = (bowl.p[0] - near_x).powi(2) + (bowl.p[1] - near_y).powi(2) < r * r;
        if !covered || bowl.p[2] > under_z - 0.01 {
            return None;
        }
        let centre = [(bx[0] + bx[2]) / 2.0, (bx[1] + bx[3]) / 2.0];
        let eef = s.eef();
        // The palm (its top `PALM_TOP` over the gripper's origin) slides in under the drawer
        // at `slide_z` only if it clears the tray's underside; under a lower drawer (the
        // middle one's tray is 4.5 cm over the bowl's rim, the palm rides 9 cm over the
        // grip) it would ram the drawer's front and push it shut. There the bowl is hooked
        // instead: out along the normal of the footprint's nearest edge, the palm turned
        // along that edge so its footprint stays outside the drawer's.
        let slide_z = bowl.p[2] + BOWL_GRIP + 0.025;
        // (Over a drawer whose front stays below the palm at grip height, the bottom one,
        // the usual slide in works: the palm passes over it.)
        let drawer_top = under_z + 0.033 + DRAWER_FRONT_HALF;
        let palm_bottom = bowl.p[2] + BOWL_GRIP + PALM_TOP - 0.02;
        let hook = !self.palm_slides_under(s, bowl.p[2], k) && palm_bottom < drawer_top + 0.005;
        let away = if hook && (bowl.p[0] - near_x).hypot(bowl.p[1] - near_y) > 1e-6 {
            (bowl.p[1] - near_y).atan2(bowl.p[0] - near_x)
        } else {
            (bowl.p[1] - centre[1]).atan2(bowl.p[0] - centre[0])
        };
        let out = [away.cos(), away.sin(), 0.0];
        if s.held() == Some(Held::Object(b)) {
            // Slide it out, level, along `away`.
            let t = add(eef.p, scale(out, 0.05));
            return Some(servo_action(s, t, yaw(yaw_of(eef.q)), true));
        }
        if hook {
            // Closed fingers down inside the bowl, `HOOK_R` out from its centre (the wall's
            // inner face is at 47 mm), then drag it out along `away` until it is clear.
            let rot = yaw(half_turn(away));
            let h = add(bowl.p, add(scale(out, HOOK_R), [0.0, 0.0, HOOK_Z]));
            let turned = half_turn(yaw_of(eef.q) - away).abs() < 0.1;
            let target = if dist_xy(h, eef.p) < 0.012 && eef.p[2] < h[2] + 0.012 {
                add(h, scale(out, 0.09))
            } else if dist_xy(h, eef.p) < 0.01 && turned {
                h
            } else {
                [h[0], h[1], eef.p[2].max(h[2] + 0.08)]
            };
            let target = self.sweep_guard(s, target);
            return Some(servo_action(s, target, rot, true));
        }
        let (a, wall) = bowl_wall(&bowl, away);
        let radial = [a.cos(), a.sin(), 0.0];
        let grip = yaw(half_turn(a + PI / 2.0));
        let pre = add([wall[0], wall[1], slide_z], scale(radial, 0.08));
        let over = [wall[0], wall[1], slide_z];
        let xy = |p: V3| dist_xy(p, eef.p);
        // Turned to the grip before coming down or sliding in (the palm is 12 cm long).
        let turned = half_turn(yaw_of(eef.q) - yaw_of(grip)).abs() < 0.1;
        let (target, close) = if xy(wall) < 0.008 && eef.p[2] < slide_z + 0.01 {
            (wall, norm(sub(wall, eef.p)) < 0.012)
        } else if turned && segment_distance(eef.p, pre, over) < 0.012 {
            (over, false)
        } else if xy(pre) < 0.01 {
            let z = if turned { pre[2] } else { eef.p[2] };
            ([pre[0], pre[1], z], false)
        } else {
            ([pre[0], pre[1], eef.p[2].max(slide_z + 0.05)], false)
        };
        let target = self.sweep_guard(s, target);
        Some(servo_action(s, target, grip, close))
    }

    /// Whether the palm, gripping a bowl whose base is at `bowl_z` and sliding it out at
    /// grip height, passes under drawer `k`'s tray (it does under the top drawer; under the
    /// middle one it would ram the drawer's front).
    fn palm_slides_under(&self, s: &TabletopState, bowl_z: f64, k: usize) -> bool {
        let (_, under_z) = self.drawer_box(s, k);
        bowl_z + BOWL_GRIP + 0.025 + PALM_TOP + 0.005 <= under_z
    }

    /// Whether the bowl `b`, where it rests, is taken out from under drawer `k` pulled out by
    /// sliding it (`bowl_under_drawer`): its rim is under the drawer's tray (the opening
    /// drawer passes over it, as the top drawer does over where LIBERO puts the bowl) and the
    /// palm slides in under the tray. Elsewhere in the drawer's way (the bottom drawer's
    /// front meets the bowl; under the middle one it would have to be hooked out) it is set
    /// down clear of the drawer before the drawer is opened (`Place::ClearOf`).
    pub(super) fn bowl_slides_out_under(&self, s: &TabletopState, b: usize, k: usize) -> bool {
        if self.spec.objects[b].category != "akita_black_bowl" {
            return false;
        }
        let z = s.object(b).p[2];
        let (_, under_z) = self.drawer_box(s, k);
        z + BOWL_RIM < under_z && self.palm_slides_under(s, z, k)
    }

    /// Where the gripper's origin holds drawer `k`'s handle when the drawer is at `q`.
    pub(super) fn handle_grip(&self, s: &TabletopState, k: usize, q: f64) -> V3 {
        // The top drawer has no handle above it but the cabinet's top panel: the palm passes
        // over that, level with the handle.
        let dz = if k + 1 == LEVELS.len() {
            0.0
        } else {
            HANDLE_DZ
        };
        s.cabinet_pose
            .apply([CAB_C[0], CAB_C[1] + HANDLE_OUT + q, LEVELS[k].1 + dz])
    }

    /// The drawer expert: turn the gripper so its fingers close along the handle, go to a
    /// point 8 cm in front of the grip, come in along the drawer's axis, close on the handle's
    /// ends (the grasp constraint holds the drawer), pull it out 2 cm per step to
    /// [`DRAWER_PULL`], let go past [`DRAWER_DONE`], and back off: out along the axis, then
    /// up. Stateless, as the others; a drawer left short of [`DRAWER_OK`] is grasped again.
    pub(super) fn drawer_expert(&self, s: &TabletopState, k: usize, open: bool) -> Vec<f64> {
        // Opening pulls to DRAWER_PULL and lets go past DRAWER_DONE; closing pushes to
        // DRAWER_PUSH and lets go past CLOSE_DONE (LIBERO's closed test is q > 0).
        let released = |q: f64| {
            if open {
                q < DRAWER_DONE
            } else {
                q > CLOSE_DONE
            }
        };
        let done = |q: f64| if open { q < DRAWER_OK } else { q > CLOSE_OK };
        let next = |q: f64| {
            if open {
                (q - 0.02).max(DRAWER_PULL)
            } else {
                (q + 0.02).min(DRAWER_PUSH)
            }
        };
        let cab = s.cabinet_pose;
        let q = s.drawer_q()[k];
        let out = qrot(cab.q, [0.0, -1.0, 0.0]);
        let across = qrot(cab.q, [1.0, 0.0, 0.0]);
        let grip = yaw(half_turn(yaw_of(cab.q) + PI / 2.0));
        let eef = s.eef();
        let at = self.handle_grip(s, k, q);
        let rel = sub(eef.p, at);
        let along = dot(rel, out);
        let (lat, up) = (dot(rel, across).abs(), rel[2].abs());
        let closing = s.finger_gap() < FINGER_OPEN - 0.0005;
        let (target, close) = if s.held() == Some(Held::Drawer(k)) {
            if released(q) {
                (eef.p, false)
            } else {
                (self.handle_grip(s, k, next(q)), true)
            }
        } else if done(q) {
            if closing && along < 0.03 {
                (eef.p, false)
            } else if along < 0.07 {
                (add(at, scale(out, 0.08)), false)
            } else {
                (add(add(at, scale(out, 0.08)), [0.0, 0.0, 0.10]), false)
            }
        } else if closing && s.finger_gap() < FINGER_OPEN - 0.012 {
            // Closed past the handle's ends without holding it: open and try again.
            (eef.p, false)
        } else if (along > -0.01 && along < 0.10 && lat < 0.004 && up < 0.008)
            || (along > -0.01 && along < 0.065 && lat < 0.012 && up < 0.012)
            || (closing && along < 0.012 && lat < 0.012)
        {
            // In line with the handle (entering the lane takes 4 mm, staying in it 12 mm):
            // in along the axis, 1.5 cm per step; close once there.
            let there = along.abs() < 0.008 && lat < 0.008;
            (
                add(at, scale(out, (along - 0.015).max(0.0))),
                there || closing,
            )
        } else if along > 0.06 {
            // In front: line up first.
            (add(at, scale(out, along.min(0.08))), false)
        } else {
            (add(at, scale(out, 0.08)), false)
        };
        // Coming from an object just set down (the bowl on the table beside the gripper),
        // up clear of it before going over to the handle.
        let target = if s.held().is_none() {
            self.leave_up(s, up_first(eef.p, target))
        } else {
            target
        };
        servo_action(s, target, grip, close)
    }

    /// The stove expert: over the knob's axis, down until the fingers are level with the
    /// knob, close on it (the grasp constraint holds it), turn the gripper about the axis to
    /// [`KNOB_TURN`], let go past [`KNOB_DONE`] and lift away.
    pub(super) fn knob_expert(&self, s: &TabletopState, on: bool) -> Vec<f64> {
        // On: turn to KNOB_TURN, let go past KNOB_DONE; off: turn to KNOB_OFF_TURN (past
        // the joint's stop), let go below KNOB_OFF_DONE (LIBERO's off test is q < 0).
        let (turn, released) = if on {
            (KNOB_TURN, s.knob_q() > KNOB_DONE)
        } else {
            (KNOB_OFF_TURN, s.knob_q() < KNOB_OFF_DONE)
        };
        let stove = s.stove_pose;
        let axis = stove.apply(KNOB_LOCAL);
        let at = add(axis, [0.0, 0.0, KNOB_GRIP_Z]);
        let eef = s.eef();
        let q = s.knob_q();
        let level = yaw(yaw_of(eef.q));
        let xy = dist_xy(at, eef.p);
        let (target, rot, close) = if s.held() == Some(Held::Knob) {
            if released {
                (eef.p, level, false)
            } else {
                // Turn about the axis by what is left (the action scales it to a step).
                (at, yaw(yaw_of(eef.q) + (turn - q)), true)
            }
        } else if released {
            if s.finger_gap() < FINGER_OPEN - 0.002 && eef.p[2] < at[2] + 0.03 {
                (eef.p, level, false)
            } else {
                ([eef.p[0], eef.p[1], at[2] + 0.15], level, false)
            }
        } else if xy > 0.012 || (xy > 0.006 && eef.p[2] > at[2] + 0.05) {
            // Over the axis first (the open fingers straddle the knob's 36 mm with 2.7 cm to
            // spare on each side); once low, stay low while correcting.
            ([at[0], at[1], eef.p[2].max(at[2] + 0.06)], level, false)
        } else {
            (at, level, xy < 0.008 && (eef.p[2] - at[2]).abs() < 0.006)
        };
        servo_action(s, target, rot, close)
    }

    /// The pushing expert: the plate is pushed along straight legs to `centre`, the next one
    /// chosen each step ([`Tabletop::push_waypoint`]: straight there when the plate's and the
    /// pusher's footprints keep clear of everything else on the way, else through the
    /// shortest clear waypoint). The gripper, fingers open and turned so they lie across the
    /// push, stands behind the plate with both fingertips on its rim (the plate nests between
    /// them) and moves on along the line to the waypoint; off the line it lifts (over whatever
    /// stands on the way, [`Tabletop::travel_z`]), goes round and comes down behind it again.
    /// Done inside the zone with a centimetre to spare (or `settled`: the plan is done and its
    /// literal holds): it backs off level, away from the plate, and lifts away. `precise` (out
    /// over the table's edge, where a plate sliding on would fall): the last few centimetres
    /// slowly enough that the plate, let go, slides less than what is left to go.
    pub(super) fn push_expert(
        &self,
        s: &TabletopState,
        plate: usize,
        centre: [f64; 2],
        rect: [f64; 4],
        precise: bool,
        settled: bool,
    ) -> Vec<f64> {
        let eef = s.eef();
        let p = s.object(plate).p;
        let inside = settled
            || p[0] > rect[0] + 0.01
                && p[0] < rect[2] - 0.01
                && p[1] > rect[1] + 0.01
                && p[1] < rect[3] - 0.01;
        // Pushed slowly, the plate can stall with the fingertips on its rim short of the box
        // (without noise to unstick it): within 1.5 cm of the centre and at rest is done.
        let still = norm(s.physics.linvel(s.objects[plate])) < 0.005;
        let inside =
            inside || (precise && still && (centre[0] - p[0]).hypot(centre[1] - p[1]) < 0.015);
        let high = PUSH_Z + 0.08;
        let level = yaw(yaw_of(eef.q));
        if precise && p[2] < TABLE_TOP {
            // Off the table: nothing left to push.
            return servo_action(s, [eef.p[0], eef.p[1], high + 0.1], level, false);
        }
        if inside {
            if eef.p[2] < PUSH_Z + 0.02 && dist_xy(eef.p, p) < PLATE_R + 0.02 {
                // Back off level first: lifting straight from the rim, the fingertips (still
                // pressing it) drag that side up: over the table's edge the plate tips over,
                // against something beside it the plate rides up onto it.
                let away = [eef.p[0] - p[0], eef.p[1] - p[1]];
                let n = away[0].hypot(away[1]).max(1e-9);
                let t = [
                    p[0] + away[0] / n * (PLATE_R + 0.03),
                    p[1] + away[1] / n * (PLATE_R + 0.03),
                    eef.p[2],
                ];
                return servo_action(s, t, level, false);
            }
            return servo_action(s, [eef.p[0], eef.p[1], high + 0.1], level, false);
        }
        let way = self.push_waypoint(s, plate, centre);
        let (dx, dy) = (way[0] - p[0], way[1] - p[1]);
        let dist = (dx * dx + dy * dy).sqrt().max(1e-9);
        let d = [dx / dist, dy / dist, 0.0];
        let n = [-d[1], d[0], 0.0];
        let grip = yaw(d[1].atan2(d[0]));
        let rel = sub(eef.p, [p[0], p[1], eef.p[2]]);
        let (along, lat) = (dot(rel, d), dot(rel, n));
        // Where the fingertips touch the rim: 6.4 cm behind the plate's centre.
        let contact = -(PLATE_R.powi(2) - 0.045f64.powi(2)).sqrt() - 0.01;
        let low = eef.p[2] < PUSH_Z + 0.02;
        let rot_err = half_turn(yaw_of(eef.q) - d[1].atan2(d[0])).abs();
        // Where it comes down: 4 mm further back (between the plate and the cabinet's
        // handles there are 3 to 4 cm, and the palm is 4 cm deep).
        let behind = add([p[0], p[1], PUSH_Z], scale(d, contact - 0.004));
        let target = if low && along < contact + 0.01 && along > contact - 0.03 && lat.abs() < 0.012
        {
            // On the line behind the plate: push on, no further than the waypoint.
            // The gripper leads the plate by `step` (at most 2.5 cm: leading by 4 cm, the
            // fingers on the rim, moved down by the noise, pressed it up to 6 mm into the
            // table more often) and moves at up to 30 times that per second; a plate let go at
            // v slides v² / 2μg (μ = 1) further.
            let step = if precise {
                dist.min(0.025).min(0.1 * dist.sqrt())
            } else {
                dist.min(0.025)
            };
            // Slower where the plate passes within 3 cm of something (the noise's sideways
            // error then has time to be corrected, and a touch does not shove).
            let ahead = [p[0] + d[0] * 0.03, p[1] + d[1] * 0.03];
            let near = self.push_clearance(s, ahead, plate) - PLATE_R < 0.03
                || self.pusher_clearance(s, plate, ahead, [d[0], d[1]]) < 0.02;
            let step = if near { step.min(0.015) } else { step };
            let t = add([p[0], p[1], PUSH_Z], scale(d, contact + step));
            add(t, scale(n, -lat * 0.5))
        } else if low && norm(sub(eef.p, behind)) > 0.015 {
            [eef.p[0], eef.p[1], high]
        } else if !low && (dist_xy(eef.p, behind) > 0.01 || rot_err > 0.1) {
            // Round to behind the plate, over what stands on the way (straight up first).
            let z = self.travel_z(s, plate, eef.p, behind, high);
            up_first(eef.p, [behind[0], behind[1], z])
        } else {
            behind
        };
        servo_action(s, target, grip, false)
    }

    /// Where the pushed object `obj` goes next on its way to `goal` (x, y): `goal` itself when
    /// the straight leg there is clear, else the waypoint whose two legs are the shortest clear
    /// way. A leg is clear when, all along it, the object's footprint keeps 1 cm from
    /// everything else standing on the table ([`Tabletop::push_clearance`]; less only where an
    /// end of the leg is closer already) and so does the pusher behind it
    /// ([`Tabletop::pusher_clearance`]), and the pusher has room to come down behind the object
    /// at the leg's start (unless it is pushing along that leg already). Turning to a new
    /// direction costs 5 cm (the gripper lifts and goes round), so a push in progress keeps
    /// its line.
    pub(super) fn push_waypoint(&self, s: &TabletopState, obj: usize, goal: [f64; 2]) -> [f64; 2] {
        let o = s.object(obj).p;
        let p = [o[0], o[1]];
        let r = self.footprint_radius(obj);
        let eef = s.eef().p;
        // The direction the gripper pushes in now, if it is on the rim pushing.
        let back = [o[0] - eef[0], o[1] - eef[1]];
        let bn = back[0].hypot(back[1]);
        let pushing =
            (eef[2] < PUSH_Z + 0.02 && bn > PUSH_BEHIND - 0.02 && bn < PUSH_BEHIND + 0.03)
                .then(|| [back[0] / bn, back[1] / bn]);
        let unit = |a: [f64; 2], b: [f64; 2]| {
            let l = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-9);
            ([(b[0] - a[0]) / l, (b[1] - a[1]) / l], l)
        };
        // The cost of starting a leg along `d` from `p`.
        let start = |d: [f64; 2]| {
            let on = pushing.is_some_and(|c| c[0] * d[0] + c[1] * d[1] > 0.98);
            if on {
                0.0
            } else {
                let c = self.pusher_clearance(s, obj, p, d);
                0.05 + if c < 0.005 {
                    10.0 + 100.0 * (0.005 - c)
                } else {
                    0.0
                }
            }
        };
        let leg = |a: [f64; 2], b: [f64; 2]| -> f64 {
            let (d, len) = unit(a, b);
            if len < 1e-4 {
                return 0.0;
            }
            // What the leg must keep clear, `t` of the way along it: the margin, or less near
            // an end that is closer already (the clearance growing by half the distance
            // travelled from there).
            let (oa, ob) = (
                self.push_clearance(s, a, obj),
                self.push_clearance(s, b, obj),
            );
            let (ga, gb) = (
                self.pusher_clearance(s, obj, a, d),
                self.pusher_clearance(s, obj, b, d),
            );
            let need = |m: f64, ca: f64, cb: f64, t: f64| {
                m.min(ca + 0.5 * t * len).min(cb + 0.5 * (1.0 - t) * len) - 0.002
            };
            let n = ((len / 0.02).ceil() as usize).clamp(2, 12);
            let short = (1..n)
                .map(|k| {
                    let t = k as f64 / n as f64;
                    let q = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                    (need(r + 0.01, oa, ob, t) - self.push_clearance(s, q, obj))
                        .max(need(0.01, ga, gb, t) - self.pusher_clearance(s, obj, q, d))
                })
                .fold(0.0f64, f64::max);
            // A blocked leg costs 10, and more the deeper it cuts in (when every way is
            // blocked, the one that cuts in least).
            len + if short > 0.0 {
                10.0 + 100.0 * short
            } else {
                0.0
            }
        };
        let (d0, _) = unit(p, goal);
        let direct = leg(p, goal) + start(d0);
        if direct < 1.0 || (goal[0] - p[0]).hypot(goal[1] - p[1]) < 0.015 {
            return goal;
        }
        let mut best = (direct, goal);
        let lim = [TABLE_HALF[0] - r - 0.02, TABLE_HALF[1] - r - 0.02];
        // Waypoints round the goal and round the object: every 22.5°, and a little off the
        // straight line (an object just behind it then sits between the pusher's fingers).
        let a0 = d0[1].atan2(d0[0]);
        let angles: Vec<f64> = (0..16)
            .map(|k| k as f64 * PI / 8.0)
            .chain([-0.4, -0.25, -0.15, -0.08, 0.08, 0.15, 0.25, 0.4].map(|x| a0 + x))
            .collect();
        for (c, radii) in [
            (goal, [0.06, 0.10, 0.14, 0.18]),
            (p, [0.06, 0.10, 0.14, 0.18]),
        ] {
            for rad in radii {
                for &a in &angles {
                    let w = [c[0] + rad * a.cos(), c[1] + rad * a.sin()];
                    if w[0].abs() > lim[0] || w[1].abs() > lim[1] {
                        continue;
                    }
                    let (d1, l1) = unit(p, w);
                    if l1 < 0.015 {
                        continue;
                    }
                    let (d2, _) = unit(w, goal);
                    // The pusher comes down behind the object at the waypoint too.
                    let c = self.pusher_clearance(s, obj, w, d2);
                    let turn = if c < 0.005 {
                        10.0 + 100.0 * (0.005 - c)
                    } else {
                        0.05
                    };
                    let cost = start(d1);
                    if cost >= best.0 {
                        continue;
                    }
                    let cost = cost + turn + leg(p, w);
                    if cost >= best.0 {
                        continue;
                    }
                    let cost = cost + leg(w, goal);
                    if cost < best.0 {
                        best = (cost, w);
                    }
                }
            }
        }
        best.1
    }

    /// How much a pushed object `obj` resting at `q` (x, y) would crowd what stands by it: 0
    /// with its footprint 5 mm clear of everything else ([`Tabletop::push_clearance`]), else
    /// 0.5 plus the shortfall.
    pub(super) fn push_crowding(&self, s: &TabletopState, obj: usize, q: [f64; 2]) -> f64 {
        let c = self.push_clearance(s, q, obj) - self.footprint_radius(obj);
        if c < 0.005 {
            0.5 + (0.005 - c)
        } else {
            0.0
        }
    }

    /// How far the point `p` (x, y) lies from everything standing on the table but object
    /// `skip`, as [`Tabletop::clearance`] but with the cream cheese's box as it lies (not its
    /// circumscribed circle): what a push path keeps clear of.
    pub(super) fn push_clearance(&self, s: &TabletopState, p: [f64; 2], skip: usize) -> f64 {
        self.clearance_of(s, p, skip, true)
    }

    /// How far the pusher (the gripper behind object `obj` at `q`, pushing it along the unit
    /// vector `d`) lies from everything standing on the table but `obj`: its two fingers
    /// (2 by 1.2 cm, 10.2 cm apart, reaching down to 4 mm over the table) from everything, its
    /// palm (4 by 12 cm, 5 to 7 cm over its origin) from what stands taller than that.
    pub(super) fn pusher_clearance(
        &self,
        s: &TabletopState,
        obj: usize,
        q: [f64; 2],
        d: [f64; 2],
    ) -> f64 {
        let c = [q[0] - d[0] * PUSH_BEHIND, q[1] - d[1] * PUSH_BEHIND];
        let n = [-d[1], d[0]];
        let at = |t: f64| [c[0] + n[0] * t, c[1] + n[1] * t];
        let fingers = [-1.0, 1.0]
            .iter()
            .map(|side| self.push_clearance(s, at(side * (FINGER_OPEN + 0.006)), obj) - 0.012)
            .fold(f64::INFINITY, f64::min);
        let palm_z = PUSH_Z + 0.05;
        let mut palm = f64::INFINITY;
        for t in [-0.06, -0.03, 0.0, 0.03, 0.06] {
            let x = at(t);
            palm = palm.min(box_distance(&s.cabinet_pose, CAB_C, CAB_HALF, x));
            palm = palm.min(box_distance(&s.iso(s.rack), [0.0, 0.0], RACK_HALF, x));
            for i in 0..self.spec.objects.len() {
                if i != obj && self.object_top(s, i) > palm_z {
                    let o = s.object(i).p;
                    palm = palm.min((o[0] - x[0]).hypot(o[1] - x[1]) - self.footprint_radius(i));
                }
            }
        }
        fingers.min(palm - 0.02)
    }

    /// The height the empty gripper travels at from `from` to `to` beside object `skip`: at
    /// least `low`, and with its fingertips 2 cm over every other object whose footprint comes
    /// within 7 cm of the way (the bottle stands 28 cm tall).
    pub(super) fn travel_z(
        &self,
        s: &TabletopState,
        skip: usize,
        from: V3,
        to: V3,
        low: f64,
    ) -> f64 {
        let mut z = low;
        for i in 0..self.spec.objects.len() {
            if i == skip {
                continue;
            }
            let o = s.object(i).p;
            let near = segment_distance(
                [o[0], o[1], 0.0],
                [from[0], from[1], 0.0],
                [to[0], to[1], 0.0],
            );
            if near < self.footprint_radius(i) + 0.07 {
                z = z.max(self.object_top(s, i) + FINGERTIP_BELOW + 0.02);
            }
        }
        z.min(SAFE_Z)
    }

    /// The height of object `i`'s top.
    pub(super) fn object_top(&self, s: &TabletopState, i: usize) -> f64 {
        let z = s.object(i).p[2];
        match self.cat(i) {
            "wine_bottle" => z + BOTTLE[3],
            "akita_black_bowl" => z + 0.05,
            "plate" => z + PLATE_HALF_H,
            _ => z + 0.012,
        }
    }
}

/// How far behind the pushed plate's centre the gripper's origin comes down: where the
/// fingertips touch its rim (6.4 cm), 4 mm further back.
const PUSH_BEHIND: f64 = 0.0636 + 0.004;

/// Lifting a flat disc wider than the gripper's opening (the plate, 14 cm across, 1.6 cm
/// thick) by its rim: the disc's centre this far inside the table's edge when it is pushed
/// out over it ([`Tabletop::edge_target`]), the least overhang the pinch needs (the gripper's
/// origin then 4 mm inside the rim, the fingertips 1.4 cm over it, the lower finger's tip
/// 1.2 cm clear of the table's edge), how far
/// the rim overhangs the fixture top's edge where it is set down (the lower finger passes
/// down beside that edge), how far inside the rim the gripper's origin closes at most, and
/// how high over its resting place it lets go.
pub const EDGE_INSET: f64 = 0.025;
pub const OVERHANG_MIN: f64 = 0.026;
const TOP_OVERHANG: f64 = 0.045;
const RIM_GRIP_IN: f64 = 0.015;
const RIM_RELEASE: f64 = 0.005;

/// The gripper's orientation for pinching a flat rim from the side: rolled a quarter turn so
/// that the fingers close along world z (its y axis up), coming in along the horizontal unit
/// vector `d` (its z axis along −d: the fingertips point along `d`).
pub(super) fn rim_grip(d: V3) -> Q {
    let z = v3(scale(d, -1.0));
    let y = v3([0.0, 0.0, 1.0]);
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&na::Rotation3::from_basis_unchecked(&[x, y, z]))
}

/// The horizontal unit vector along `v` (world x when `v` is vertical).
fn horizontal(v: V3) -> V3 {
    let n = v[0].hypot(v[1]);
    if n < 1e-6 {
        [1.0, 0.0, 0.0]
    } else {
        [v[0] / n, v[1] / n, 0.0]
    }
}

/// How far the point `p` (x, y) lies outside the rectangle `half` around `c` in `frame`'s
/// x–y plane (negative inside).
fn box_distance(frame: &Iso, c: [f64; 2], half: [f64; 2], p: [f64; 2]) -> f64 {
    let l = frame.inverse().apply([p[0], p[1], frame.p[2]]);
    let dx = (l[0] - c[0]).abs() - half[0];
    let dy = (l[1] - c[1]).abs() - half[1];
    if dx > 0.0 || dy > 0.0 {
        dx.max(0.0).hypot(dy.max(0.0))
    } else {
        dx.max(dy)
    }
}

impl Tabletop {
    /// Whether object `obj` is lifted by its rim: a flat disc wider than the gripper's opening
    /// (the plate: 14 cm across, the fingers open to 9 cm), which no grip from above closes
    /// across.
    pub(super) fn lifted_by_rim(&self, obj: usize) -> bool {
        self.spec.objects[obj].category == "plate"
    }

    /// Whether a rim-lifted object can be set down at `place`: a fixture's flat top with free
    /// sides below its edge, where the lower finger passes down beside the edge (the cabinet's
    /// top side). Not the stove (its top stands 1.5 cm over the table: no room for the lower
    /// finger under the rim), a drawer's tray (walls), the rack, or another object.
    pub(super) fn rim_top(&self, place: &Place) -> bool {
        match place {
            Place::Site(i) => matches!(
                &self.spec.sites[*i].kind,
                SiteKind::Fixture { parent, drawer: None, .. } if *parent == self.spec.cabinet.0
            ),
            _ => false,
        }
    }

    /// How far the point `p` (x, y) lies from everything standing on the table but object
    /// `skip`: the other objects' footprints, the cabinet (its drawers as they are), the
    /// stove and the rack.
    fn clearance(&self, s: &TabletopState, p: [f64; 2], skip: usize) -> f64 {
        self.clearance_of(s, p, skip, false)
    }

    /// [`Tabletop::clearance`] (`cheese_box` false: every object by its footprint's circle) and
    /// [`Tabletop::push_clearance`] (true: the cream cheese by its box as it lies).
    fn clearance_of(&self, s: &TabletopState, p: [f64; 2], skip: usize, cheese_box: bool) -> f64 {
        let mut d = self.fixture_clearance(s, p);
        for i in 0..self.spec.objects.len() {
            if i == skip {
                continue;
            }
            let o = s.object(i);
            d = d.min(if cheese_box && self.cat(i) == "cream_cheese" {
                box_distance(&o, [0.0, 0.0], [0.03, 0.02], p)
            } else {
                (o.p[0] - p[0]).hypot(o.p[1] - p[1]) - self.footprint_radius(i)
            });
        }
        d
    }

    /// How far the point `p` (x, y) lies from the fixtures standing on the table: the cabinet
    /// (its drawers as they are), the stove and the rack.
    fn fixture_clearance(&self, s: &TabletopState, p: [f64; 2]) -> f64 {
        let mut d = box_distance(&s.cabinet_pose, CAB_C, CAB_HALF, p);
        for k in 0..LEVELS.len() {
            let (b, _) = self.drawer_box(s, k);
            let c = [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0];
            let h = [(b[2] - b[0]) / 2.0, (b[3] - b[1]) / 2.0];
            d = d.min(box_distance(&Iso::id(), c, h, p));
        }
        d = d.min(box_distance(&s.stove_pose, STOVE_C, STOVE_HALF, p));
        d.min(box_distance(&s.iso(s.rack), [0.0, 0.0], RACK_HALF, p))
    }

    /// Where object `obj` is pushed so that it overhangs the table's edge: of the four edges,
    /// the nearest one whose straight push path keeps the object's footprint 1 cm clear of
    /// everything else (closer than it starts), the centre [`EDGE_INSET`] inside the edge
    /// (the rim 4.5 cm over it), level with where the object is along the edge; and the box the
    /// push must end in (2 cm either way across the edge, 3 cm along it).
    pub(super) fn edge_target(&self, s: &TabletopState, obj: usize) -> ([f64; 2], [f64; 4]) {
        let p = s.object(obj).p;
        let r = self.footprint_radius(obj);
        let start = self.clearance(s, [p[0], p[1]], obj);
        let mut best = (f64::INFINITY, [p[0], p[1]], [0.02; 2]);
        for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
            let other = 1 - axis;
            let lim = TABLE_HALF[other] - r - 0.05;
            let mut c = [0.0; 2];
            c[axis] = sign * (TABLE_HALF[axis] - EDGE_INSET);
            c[other] = p[other].clamp(-lim, lim);
            let len = (c[0] - p[0]).hypot(c[1] - p[1]);
            let blocked = (1..=16).any(|k| {
                let t = k as f64 / 16.0;
                let q = [p[0] + t * (c[0] - p[0]), p[1] + t * (c[1] - p[1])];
                let d = self.clearance(s, q, obj);
                d < r + 0.01 && d < start - 0.002
            });
            let cost = len + if blocked { 10.0 } else { 0.0 };
            if cost < best.0 {
                let mut half = [0.03; 2];
                half[axis] = 0.02;
                best = (cost, c, half);
            }
        }
        let (_, c, h) = best;
        (c, [c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1]])
    }

    /// The outward normal of the table edge object `obj` overhangs by at least
    /// [`OVERHANG_MIN`] while it rests level on the table (its centre still over it), and by
    /// how much.
    pub(super) fn table_overhang(&self, s: &TabletopState, obj: usize) -> Option<(V3, f64)> {
        if s.held() == Some(Held::Object(obj)) {
            return None;
        }
        let o = s.object(obj);
        let up = qrot(o.q, [0.0, 0.0, 1.0]);
        if (o.p[2] - (TABLE_TOP + PLATE_HALF_H)).abs() > 0.006 || up[2] < 0.98 {
            return None;
        }
        let r = self.footprint_radius(obj);
        let mut best: Option<(V3, f64)> = None;
        for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
            let out = sign * o.p[axis] + r - TABLE_HALF[axis];
            if out >= OVERHANG_MIN && out < r && best.is_none_or(|b| out > b.1) {
                let mut n = [0.0; 3];
                n[axis] = sign;
                best = Some((n, out));
            }
        }
        best
    }

    /// Where a rim-lifted object's centre rests on the fixture top `place`, and the outward
    /// normal of the side it is set down at: of the top's free sides (the cabinet's two sides
    /// and its back; its front carries the drawers), the one needing the least turn from the
    /// gripper's approach `d` whose outside is clear for the gripper (3 cm from everything),
    /// the rim [`TOP_OVERHANG`] over that edge, the centre kept 2 cm inside the site's box.
    fn rim_place(&self, s: &TabletopState, obj: usize, place: &Place, d: V3) -> (V3, V3) {
        let cab = s.cabinet_pose;
        let r = self.footprint_radius(obj);
        let z = self.rest_point(s, obj, place, [0.0; 2], 0.0)[2];
        let (site_c, site_h) = match place {
            Place::Site(i) => match &self.spec.sites[*i].kind {
                SiteKind::Fixture { local, half, .. } => ([local.p[0], local.p[1]], *half),
                _ => (CAB_C, [CAB_HALF[0], CAB_HALF[1], 0.0]),
            },
            _ => (CAB_C, [CAB_HALF[0], CAB_HALF[1], 0.0]),
        };
        let mut best = (f64::INFINITY, [0.0; 3], [1.0, 0.0, 0.0]);
        for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0)] {
            let mut l = CAB_C;
            l[axis] += sign * (CAB_HALF[axis] - (r - TOP_OVERHANG));
            for k in 0..2 {
                let m = site_h[k] - 0.02;
                l[k] = l[k].clamp(site_c[k] - m, site_c[k] + m);
            }
            let c = cab.apply([l[0], l[1], 0.0]);
            let mut nl = [0.0; 3];
            nl[axis] = sign;
            let n = qrot(cab.q, nl);
            let turn = (-dot(d, n)).clamp(-1.0, 1.0).acos();
            let blocked = [0.0, 0.04, 0.08, 0.12].iter().any(|t| {
                let q = add(c, scale(n, r + t));
                self.clearance(s, [q[0], q[1]], obj) < 0.03
            });
            let cost = turn + if blocked { 10.0 } else { 0.0 };
            if cost < best.0 {
                best = (cost, [c[0], c[1], z], n);
            }
        }
        (best.1, best.2)
    }

    /// Whether rim-lifted object `obj` rests on the fixture top `place`: level, at its resting
    /// height, its centre over the top.
    fn rests_on_top(&self, s: &TabletopState, obj: usize, place: &Place) -> bool {
        let o = s.object(obj);
        let z = self.rest_point(s, obj, place, [0.0; 2], 0.0)[2];
        let l = s.cabinet_pose.inverse().apply(o.p);
        (o.p[2] - z).abs() < 0.012
            && qrot(o.q, [0.0, 0.0, 1.0])[2] > 0.98
            && (l[0] - CAB_C[0]).abs() < CAB_HALF[0]
            && (l[1] - CAB_C[1]).abs() < CAB_HALF[1]
    }

    /// The rim expert: a flat disc wider than the gripper (the plate) onto a fixture top.
    /// Resting on the table without overhanging its edge, it is pushed out over the nearest
    /// clear edge ([`Tabletop::edge_target`], the push expert); overhanging it, the gripper,
    /// rolled so its fingers close along world z ([`rim_grip`]), goes over a point 4.5 cm
    /// outside the rim, comes down level with the disc, comes in along the edge's normal
    /// until its origin is up to [`RIM_GRIP_IN`] inside the rim (the lower finger's tip 1.2 cm
    /// clear of the table's edge) and closes on the rim, top and bottom. Held, it rises
    /// 9 cm over where it lets go, turns (only up there) to the side of the top it is set
    /// down at ([`Tabletop::rim_place`]: the rim overhangs that edge and the lower finger
    /// passes down beside it), keeping the disc level, comes straight down once within 6 mm
    /// sideways and lets go [`RIM_RELEASE`] over its resting place; then it opens, backs off
    /// horizontally away from the disc, and rises. Stateless, as the other experts.
    pub(super) fn rim_expert(
        &self,
        s: &TabletopState,
        obj: usize,
        place: &Place,
        off: [f64; 2],
    ) -> Vec<f64> {
        let eef = s.eef();
        let o = s.object(obj);
        let r = self.footprint_radius(obj);
        let rot_err = |q: Q| norm(qlog(qmul(q, qconj(eef.q))));
        // The gripper's approach: where its fingertips point, horizontally.
        let d_now = horizontal(qrot(eef.q, [0.0, 0.0, -1.0]));
        if s.held() == Some(Held::Object(obj)) {
            let (c, n) = self.rim_place(s, obj, place, d_now);
            let mut q_star = rim_grip(scale(n, -1.0));
            // Keep the disc level as held (a finger landing first tilts it a few degrees).
            let held_axis = qrot(qconj(eef.q), qrot(o.q, [0.0, 0.0, 1.0]));
            q_star = qmul(
                rotation_between(qrot(q_star, held_axis), [0.0, 0.0, 1.0]),
                q_star,
            );
            let rel = eef.inverse().mul(&o);
            let drop = [c[0] + off[0], c[1] + off[1], c[2] + RIM_RELEASE];
            let want = sub(drop, qrot(q_star, rel.p));
            let carry = want[2] + 0.09;
            let xy = dist_xy(want, eef.p);
            let low = eef.p[2] < carry - 0.01;
            let (target, rot, close) = if (xy < 0.006 || (low && xy < 0.012))
                && rot_err(q_star) < 0.15
                && eef.p[2] < carry + 0.02
            {
                // Over the place: straight down (the lower finger beside the top's edge),
                // let go there, or once the disc sits on the top.
                let there = norm(sub(want, eef.p)) < 0.006 || o.p[2] < c[2] + 0.002;
                (want, q_star, !there)
            } else if xy < 0.05 && eef.p[2] < carry + 0.02 && eef.p[2] > want[2] - 0.005 {
                // Close: correct sideways without coming lower.
                ([want[0], want[1], eef.p[2]], q_star, true)
            } else if eef.p[2] < carry - 0.03 {
                // Straight up first, as held (beside the table's edge, the disc still over
                // the table).
                ([eef.p[0], eef.p[1], carry], rim_grip(d_now), true)
            } else {
                ([want[0], want[1], carry], q_star, true)
            };
            return servo_action(s, target, rot, close);
        }
        if self.rests_on_top(s, obj, place) {
            // Open where it let go, back off horizontally away from the disc, then rise.
            let out = horizontal(sub(eef.p, o.p));
            let along = dot(sub(eef.p, o.p), out);
            let q = rim_grip(scale(out, -1.0));
            let target = if s.finger_gap() < FINGER_OPEN - 0.002 && along < r + 0.03 {
                eef.p
            } else if along < r + 0.10 {
                let t = add(o.p, scale(out, r + 0.12));
                [t[0], t[1], eef.p[2]]
            } else {
                [eef.p[0], eef.p[1], eef.p[2].max(o.p[2] + 0.15)]
            };
            return servo_action(s, target, q, false);
        }
        if o.p[2] > TABLE_TOP + 0.03 || o.p[2] < TABLE_TOP - 0.02 {
            // Neither on the table nor on the top (leaning, fallen): nothing to pinch; wait
            // above, open.
            let t = [eef.p[0], eef.p[1], eef.p[2].max(o.p[2] + 0.15)];
            return servo_action(s, t, eef.q, false);
        }
        let Some((n, overhang)) = self.table_overhang(s, obj) else {
            if qrot(eef.q, [0.0, 0.0, 1.0])[2] < 0.95 {
                // Rolled from a pinch: up and level first, then push.
                let t = [eef.p[0], eef.p[1], eef.p[2].max(o.p[2] + 0.12)];
                return servo_action(s, t, yaw(yaw_of(eef.q)), false);
            }
            let (c, rect) = self.edge_target(s, obj);
            return self.push_expert(s, obj, c, rect, true, false);
        };
        let q = rim_grip(scale(n, -1.0));
        let t = [-n[1], n[0], 0.0];
        let rim = add(o.p, scale(n, r));
        let grip_in = (overhang - 0.022).clamp(0.004, RIM_GRIP_IN);
        let grip = sub(rim, scale(n, grip_in));
        let pre = add(rim, scale(n, 0.045));
        let rel = sub(eef.p, grip);
        let (along, lat, up) = (dot(rel, n), dot(rel, t).abs(), rel[2].abs());
        let closing = s.finger_gap() < FINGER_OPEN - 0.0005;
        let (target, close) = if closing && s.finger_gap() < PLATE_HALF_H - 0.003 {
            // Closed past the rim without holding it: open and try again.
            (eef.p, false)
        } else if (along > -0.01 && along < 0.10 && lat < 0.005 && up < 0.005 && rot_err(q) < 0.15)
            || (along > -0.01 && along < 0.065 && lat < 0.012 && up < 0.012)
            || (closing && along < 0.012 && lat < 0.012 && up < 0.012)
        {
            // In line with the rim (entering the lane takes 5 mm of alignment, staying in it
            // 12 mm: the open fingers clear the disc by 2.5 cm each side): in along the normal,
            // 1.5 cm per step; close once there.
            let there = along.abs() < 0.005 && lat < 0.006 && up < 0.003;
            (
                add(grip, scale(n, (along - 0.015).max(0.0))),
                there || closing,
            )
        } else if along > -0.03 && along < 0.08 && lat < 0.06 && up < 0.04 {
            // The open fingers around the rim but out of line: back out along the normal,
            // level with the disc (going up, the lower finger would lift the rim).
            ([pre[0], pre[1], grip[2]], false)
        } else if dist_xy(pre, eef.p) < 0.01 && (rot_err(q) < 0.15 || eef.p[2] < o.p[2] + 0.1) {
            // Outside the rim: down level with the disc (the fingers straddle it).
            (pre, false)
        } else if eef.p[2] < o.p[2] + 0.10 && dist_xy(pre, eef.p) > 0.03 {
            // Low beside the disc (where the push left it): straight up first, not turning
            // (rolling there, a finger would swing down onto the rim).
            let t = [eef.p[0], eef.p[1], o.p[2] + 0.12];
            return servo_action(s, t, eef.q, false);
        } else {
            // Over the point outside the rim, high enough that the rolled fingers clear the
            // disc and what stands by it.
            ([pre[0], pre[1], eef.p[2].max(o.p[2] + 0.12)], false)
        };
        servo_action(s, target, q, close)
    }
}

/// The bowl's wall nearest the world direction `toward` (radians; walls stand every π/4 about
/// the bowl's axis): its direction from the bowl's centre and the grip point on it
/// ([`BOWL_GRIP`] over the base).
fn bowl_wall(bowl: &Iso, toward: f64) -> (f64, V3) {
    let psi = yaw_of(bowl.q);
    let a = psi + ((toward - psi) / (PI / 4.0)).round() * PI / 4.0;
    let wall = if qrot(bowl.q, [0.0, 0.0, 1.0])[2] > 0.999 {
        [
            bowl.p[0] + BOWL_WALL_R * a.cos(),
            bowl.p[1] + BOWL_WALL_R * a.sin(),
            bowl.p[2] + BOWL_GRIP,
        ]
    } else {
        // A tilted bowl (set down on another's edge, or leaning on a fixture): the point on
        // its own wall, so that the fingers straddle the wall where it is, not where an upright
        // bowl's would be (on the low side, that is at the fingertips' height, and they closed
        // over its rim on nothing).
        let l = a - psi;
        bowl.apply([BOWL_WALL_R * l.cos(), BOWL_WALL_R * l.sin(), BOWL_GRIP])
    };
    (a, wall)
}

/// `target`, or straight up to its height first when it is higher and more than 3 cm away
/// sideways: an empty gripper leaving what it just set down (the next skill starts once it is
/// 7 cm from it, fingertips still at a bowl's rim) goes up before it goes over, so that its
/// fingers do not sweep sideways through the rim and drag the bowl off the plate, or knock it
/// over on the way to a drawer's handle.
fn up_first(eef: V3, target: V3) -> V3 {
    if target[2] > eef[2] + 0.01 && dist_xy(eef, target) > 0.03 {
        [eef[0], eef[1], target[2]]
    } else {
        target
    }
}

/// The horizontal distance between two points.
fn dist_xy(a: V3, b: V3) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The action that moves the gripper's goal pose to (`target`, `rot`), with the fingers
/// closing or opening. Scaled as a whole (not clipped per component), so the gripper moves
/// straight at its target: backing off along a tilted bottle must not drag a finger across it.
fn servo_action(s: &TabletopState, target: V3, rot: Q, close: bool) -> Vec<f64> {
    let unit = |v: V3, per: f64| {
        let v = scale(v, 1.0 / per);
        let m = v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if m > 1.0 {
            scale(v, 1.0 / m)
        } else {
            v
        }
    };
    let g = s.goal;
    let mut a: Vec<f64> = unit(sub(target, g.p), POS_SCALE).to_vec();
    a.extend(unit(qlog(qmul(rot, qconj(g.q))), ROT_SCALE));
    a.push(if close { 1.0 } else { -1.0 });
    a
}
