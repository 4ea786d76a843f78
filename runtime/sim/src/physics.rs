//! rapier3d with named entities: the one boundary between rapier's glam/f32 types and evwm's
//! `evwm.frame/1` records (f64 poses, entity-name contact pairs). Every physics task builds on
//! it: each collider is tagged (`user_data`) with the entity it belongs to, so the contacts of
//! rapier's narrow phase become the frame's entity-level `contacts`, and a body's pose becomes
//! a [`Pose`] with `quat_wxyz`.

use evwm_stdlib::state::Pose;
use rapier3d::prelude::*;

/// A rapier3d world whose colliders belong to named entities.
pub struct Physics {
    pub world: PhysicsWorld,
    names: Vec<String>,
}

/// A copy of the whole world — bodies, colliders, joints, islands, the broad and narrow
/// phases (with their contact caches and warm-start impulses) and the CCD solver — with fresh
/// pipelines, which hold only per-step workspace. rapier's `PhysicsWorld` is not `Clone`, but
/// every part of its state is, and it is built to be snapshotted: a clone stepped with the same
/// inputs stays bit-identical to the original (tested for every task in `tests/sim_clone.rs`).
impl Clone for Physics {
    fn clone(&self) -> Physics {
        let w = &self.world;
        Physics {
            world: PhysicsWorld {
                gravity: w.gravity,
                integration_parameters: w.integration_parameters,
                physics_pipeline: PhysicsPipeline::new(),
                collision_pipeline: CollisionPipeline::new(),
                islands: w.islands.clone(),
                broad_phase: w.broad_phase.clone(),
                narrow_phase: w.narrow_phase.clone(),
                bodies: w.bodies.clone(),
                colliders: w.colliders.clone(),
                impulse_joints: w.impulse_joints.clone(),
                multibody_joints: w.multibody_joints.clone(),
                soft_bodies: w.soft_bodies.clone(),
                ccd_solver: w.ccd_solver.clone(),
            },
            names: self.names.clone(),
        }
    }
}

impl Physics {
    /// An empty world with this step (seconds) and gravity (m/s²).
    pub fn new(dt: f64, gravity: [f64; 3]) -> Physics {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(gravity[0] as f32, gravity[1] as f32, gravity[2] as f32);
        world.integration_parameters.dt = dt as f32;
        // Rapier 0.36 recycles a pair's contact points while the bodies' relative pose has
        // drifted less than 5 cm (an optimisation): the recycled points are stale, so a gripper
        // 1 cm from a drawer front was pushed back by contacts from where it had been, and the
        // frames reported contacts that were not there. Every pair is recomputed each step.
        world
            .integration_parameters
            .normalized_contact_recycle_distance = 0.001;
        Physics {
            world,
            names: Vec::new(),
        }
    }

    fn entity(&mut self, name: &str) -> u128 {
        match self.names.iter().position(|n| n == name) {
            Some(i) => i as u128,
            None => {
                self.names.push(name.to_string());
                (self.names.len() - 1) as u128
            }
        }
    }

    /// Insert a body with its colliders, all belonging to `entity`.
    pub fn insert(
        &mut self,
        entity: &str,
        body: RigidBodyBuilder,
        colliders: Vec<ColliderBuilder>,
    ) -> (RigidBodyHandle, Vec<ColliderHandle>) {
        let tag = self.entity(entity);
        let b = self.world.insert_body(body);
        let cs = colliders
            .into_iter()
            .map(|c| self.world.insert_collider(c.user_data(tag), Some(b)))
            .collect();
        (b, cs)
    }

    /// One rapier step.
    pub fn step(&mut self) {
        self.world.step();
    }

    /// Update the narrow phase without moving anything (contacts of a fresh world).
    ///
    /// rapier pitfall: `detect_collisions` on a fresh world consumes the "bodies changed" list
    /// before the island manager has seen the new bodies, and they then never integrate
    /// (gravity does nothing) until something changes them (`wake_up_all` is not enough: the
    /// islands do not know them yet); so every body's velocity is set again, which re-registers
    /// it for the next step.
    pub fn detect(&mut self) {
        self.world.detect_collisions(&(), &());
        for (_, b) in self.world.bodies.iter_mut() {
            if b.is_dynamic() {
                let v = b.linvel();
                b.set_linvel(v, true);
            }
        }
    }

    /// The entity a collider belongs to.
    pub fn entity_of(&self, c: ColliderHandle) -> Option<&str> {
        let tag = self.world.colliders.get(c)?.user_data;
        self.names
            .get(usize::try_from(tag).ok()?)
            .map(String::as_str)
    }

    /// Pairs of distinct entities in contact (within [`CONTACT_SLOP`]), each pair sorted
    /// by name, the list sorted and without duplicates.
    pub fn contacts(&self) -> Vec<[String; 2]> {
        let mut out: Vec<[String; 2]> = Vec::new();
        for pair in self.world.contact_pairs() {
            if !touches(pair) {
                continue;
            }
            let (Some(a), Some(b)) = (
                self.entity_of(pair.collider1),
                self.entity_of(pair.collider2),
            ) else {
                continue;
            };
            if a == b {
                continue;
            }
            let p = if a < b { [a, b] } else { [b, a] };
            out.push([p[0].to_string(), p[1].to_string()]);
        }
        out.sort();
        out.dedup();
        out
    }

    /// The deepest penetration among active contacts between different bodies (metres, ≥ 0),
    /// with the two entities: what a physical-sanity check bounds.
    pub fn max_penetration(&self) -> (f64, Option<[String; 2]>) {
        self.max_penetration_without(None)
    }

    /// [`Physics::max_penetration`] among the contacts that do not involve entity `skip` (the
    /// gripper, say: what the world's objects and fixtures do to one another).
    pub fn max_penetration_without(&self, skip: Option<&str>) -> (f64, Option<[String; 2]>) {
        let mut worst = (0.0f64, None);
        for pair in self.world.contact_pairs() {
            if !pair.has_any_active_contact() {
                continue;
            }
            let parent = |c| self.world.colliders.get(c).and_then(|c| c.parent());
            if parent(pair.collider1) == parent(pair.collider2) {
                continue;
            }
            if skip.is_some()
                && (self.entity_of(pair.collider1) == skip
                    || self.entity_of(pair.collider2) == skip)
            {
                continue;
            }
            for m in pair.manifolds() {
                for q in &m.points {
                    let d = -(q.dist as f64);
                    if d > worst.0 {
                        let n = |c| self.entity_of(c).unwrap_or("?").to_string();
                        worst = (d, Some([n(pair.collider1), n(pair.collider2)]));
                    }
                }
            }
        }
        worst
    }

    /// Whether some collider of `body` touches something.
    pub fn touching(&self, body: RigidBodyHandle) -> bool {
        let Some(b) = self.world.bodies.get(body) else {
            return false;
        };
        b.colliders()
            .iter()
            .any(|&c| self.world.contact_pairs_with(c).any(touches))
    }

    /// Every collider's entity and world axis-aligned bounding box (mins, maxs), in insertion
    /// order: what a renderer draws.
    pub fn boxes(&self) -> Vec<(&str, [f64; 3], [f64; 3])> {
        self.world
            .colliders
            .iter()
            .filter_map(|(h, c)| {
                let b = c.compute_aabb();
                let v = |p: Vector| [p.x as f64, p.y as f64, p.z as f64];
                Some((self.entity_of(h)?, v(b.mins), v(b.maxs)))
            })
            .collect()
    }

    /// A body's world pose (position and unit quaternion w, x, y, z).
    pub fn pose(&self, body: RigidBodyHandle) -> Option<Pose> {
        let b = self.world.bodies.get(body)?;
        let t = b.translation();
        let q = b.rotation();
        Some(Pose {
            pos: [t.x as f64, t.y as f64, t.z as f64],
            quat_wxyz: Some([q.w as f64, q.x as f64, q.y as f64, q.z as f64]),
            rot: None,
        })
    }

    /// A point given in a body's local frame, in world coordinates (e.g. a joint anchor).
    pub fn world_point(&self, body: RigidBodyHandle, local: [f64; 3]) -> Option<[f64; 3]> {
        let b = self.world.bodies.get(body)?;
        let v = b.position() * Vector::new(local[0] as f32, local[1] as f32, local[2] as f32);
        Some([v.x as f64, v.y as f64, v.z as f64])
    }

    /// A body's linear velocity.
    pub fn linvel(&self, body: RigidBodyHandle) -> [f64; 3] {
        self.world.bodies.get(body).map_or([0.0; 3], |b| {
            let v = b.linvel();
            [v.x as f64, v.y as f64, v.z as f64]
        })
    }

    /// A body's angular velocity (rad/s, world axes).
    pub fn angvel(&self, body: RigidBodyHandle) -> [f64; 3] {
        self.world.bodies.get(body).map_or([0.0; 3], |b| {
            let v = b.angvel();
            [v.x as f64, v.y as f64, v.z as f64]
        })
    }

    /// Set a body's linear and angular velocities (waking it).
    pub fn set_velocity(&mut self, body: RigidBodyHandle, lin: [f64; 3], ang: [f64; 3]) {
        let v = |a: [f64; 3]| Vector::new(a[0] as f32, a[1] as f32, a[2] as f32);
        if let Some(b) = self.world.bodies.get_mut(body) {
            b.set_linvel(v(lin), true);
            b.set_angvel(v(ang), true);
        }
    }

    /// Put a body at a pose (position, unit quaternion w, x, y, z) at rest (zero velocities),
    /// waking it: what a planner does to a cloned world to try a placement.
    pub fn set_pose(&mut self, body: RigidBodyHandle, pos: [f64; 3], quat_wxyz: [f64; 4]) {
        let q = quat_wxyz;
        let pose = rapier3d::math::Pose::from_parts(
            Vector::new(pos[0] as f32, pos[1] as f32, pos[2] as f32),
            Rotation::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32),
        );
        if let Some(b) = self.world.bodies.get_mut(body) {
            b.set_position(pose, true);
            b.set_linvel(Vector::ZERO, true);
            b.set_angvel(Vector::ZERO, true);
        }
    }

    /// Move a collider relative to its body (position, unit quaternion w, x, y, z).
    pub fn set_collider_offset(&mut self, c: ColliderHandle, pos: [f64; 3], quat_wxyz: [f64; 4]) {
        let q = quat_wxyz;
        let pose = rapier3d::math::Pose::from_parts(
            Vector::new(pos[0] as f32, pos[1] as f32, pos[2] as f32),
            Rotation::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32),
        );
        if let Some(c) = self.world.colliders.get_mut(c) {
            c.set_position_wrt_parent(pose);
        }
    }

    /// The bodies a collider touches (a contact point within [`CONTACT_SLOP`]), in pair order.
    pub fn touching_bodies(&self, c: ColliderHandle) -> Vec<RigidBodyHandle> {
        self.world
            .contact_pairs_with(c)
            .filter(|p| touches(p))
            .filter_map(|p| {
                let other = if p.collider1 == c {
                    p.collider2
                } else {
                    p.collider1
                };
                self.world.colliders.get(other)?.parent()
            })
            .collect()
    }

    /// The bodies collider `c` touches (as [`Physics::touching_bodies`]) on its face towards
    /// `dir`, in `c`'s own frame ([`FACE_COS`]; a finger's inner face: what it closes on, not
    /// what its back rests against).
    pub fn touching_bodies_on(
        &self,
        c: ColliderHandle,
        dir: [f64; 3],
    ) -> impl Iterator<Item = RigidBodyHandle> + '_ {
        self.touching_on(c, dir, FACE_COS)
            .filter_map(|other| self.world.colliders.get(other)?.parent())
    }

    /// Whether collider `c` touches anything, fixed geometry included, on its side towards
    /// `dir` (in `c`'s frame, an edge included: [`EDGE_COS`]).
    pub fn touches_on(&self, c: ColliderHandle, dir: [f64; 3]) -> bool {
        self.touching_on(c, dir, EDGE_COS).next().is_some()
    }

    /// The colliders `c` touches on its face towards `dir` (its own frame).
    fn touching_on(
        &self,
        c: ColliderHandle,
        dir: [f64; 3],
        min_cos: f32,
    ) -> impl Iterator<Item = ColliderHandle> + '_ {
        let d = Vector::new(dir[0] as f32, dir[1] as f32, dir[2] as f32);
        self.world
            .contact_pairs_with(c)
            .filter(|p| p.has_any_active_contact())
            .filter_map(move |p| {
                let first = p.collider1 == c;
                let faces = p.manifolds().iter().any(|m| {
                    let n = if first { m.local_n1 } else { m.local_n2 };
                    n.dot(d) > min_cos && m.points.iter().any(|q| q.dist <= CONTACT_SLOP)
                });
                faces.then_some(if first { p.collider2 } else { p.collider1 })
            })
    }
}

/// A contact is on a collider's face towards a direction when its normal (out of the
/// collider) is within about 45° of it ([`Physics::touching_bodies_on`]: a finger's inner face,
/// what it closes on).
const FACE_COS: f32 = 0.7;

/// [`Physics::touches_on`] takes a contact towards a direction when its normal leans that way
/// by at least this cosine (about 72°): an edge or corner contact, whose normal is between two
/// faces, counts too (a finger opening against a tray's edge met it with a normal 48° off its
/// back, and went 15 mm into it).
const EDGE_COS: f32 = 0.3;

/// Colliders at most this far apart count as touching (metres): resting bodies settle about
/// 1 mm apart in rapier, plus a margin.
pub const CONTACT_SLOP: f32 = 0.0025;

/// Whether a narrow-phase pair is a contact: an active contact with a point at most
/// [`CONTACT_SLOP`] apart. Rapier's active manifolds also hold speculative points up to its
/// prediction distance (2 cm by default): a finger 1.3 cm from a drawer front is not touching
/// it, and LIBERO's contact means touching.
fn touches(p: &ContactPair) -> bool {
    p.has_any_active_contact()
        && p.manifolds()
            .iter()
            .any(|m| m.points.iter().any(|q| q.dist <= CONTACT_SLOP))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table_and_box(drop_from: f32) -> (Physics, RigidBodyHandle) {
        let mut p = Physics::new(0.01, [0.0, 0.0, -9.81]);
        p.insert(
            "table",
            RigidBodyBuilder::fixed(),
            vec![ColliderBuilder::cuboid(1.0, 1.0, 0.05).translation(Vector::new(0.0, 0.0, -0.05))],
        );
        let (b, _) = p.insert(
            "box",
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.1, -0.2, drop_from))
                .can_sleep(false),
            vec![ColliderBuilder::cuboid(0.02, 0.02, 0.02).density(500.0)],
        );
        (p, b)
    }

    /// A released box falls, lands, and then rests on the table without drifting; the narrow
    /// phase reports the contact by entity name.
    #[test]
    fn a_released_box_falls_and_rests() {
        let (mut p, b) = table_and_box(0.3);
        p.detect();
        assert!(p.contacts().is_empty());
        let z0 = p.pose(b).unwrap().pos[2];
        for _ in 0..20 {
            p.step();
        }
        assert!(
            p.pose(b).unwrap().pos[2] < z0 - 0.01,
            "it did not fall: {z0} {:?} {:?} {:?}",
            p.pose(b),
            p.linvel(b),
            p.world.gravity
        );
        for _ in 0..200 {
            p.step();
        }
        let rest = p.pose(b).unwrap().pos;
        assert!((rest[2] - 0.02).abs() < 0.005, "{rest:?}");
        assert_eq!(p.contacts(), vec![["box".to_string(), "table".to_string()]]);
        assert!(p.touching(b));
        for _ in 0..300 {
            p.step();
        }
        let later = p.pose(b).unwrap().pos;
        let drift = ((later[0] - rest[0]).powi(2) + (later[1] - rest[1]).powi(2)).sqrt();
        assert!(
            drift < 1e-3 && (later[2] - rest[2]).abs() < 1e-3,
            "{rest:?} -> {later:?}"
        );
        let q = p.pose(b).unwrap().quat_wxyz.unwrap();
        assert!((q[0].abs() - 1.0).abs() < 1e-3, "{q:?}");
    }

    #[test]
    fn same_steps_same_states() {
        let run = || {
            let (mut p, b) = table_and_box(0.25);
            for _ in 0..150 {
                p.step();
            }
            p.pose(b).unwrap()
        };
        assert_eq!(run(), run());
    }
}
