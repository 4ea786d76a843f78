//! Contacts from geometry, for logs that do not record them (ROS 2 bags with
//! `--contacts-from-geometry`): each entity may be given a box (half-extents) or a sphere
//! (radius) centred at its frame's origin; two entities are in contact when their shapes, each
//! grown by half the tolerance, overlap (touching counts).
//!
//! Poses are nalgebra isometries (f64); the overlap test is parry3d's `intersection_test`
//! (separating axes for two boxes, closest point for a sphere and a box). parry3d computes in
//! f32, so the pair is first expressed in the first shape's frame in f64: the f32 values are
//! then the shapes' relative offsets (centimetres to metres), not world coordinates.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use parry3d::math::{Pose, Rot3, Vec3};
use parry3d::shape::{Ball, Cuboid};
use serde::{Deserialize, Serialize};

/// A shape in an entity's own frame, centred at its origin.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// Half-extents along the frame's x, y, z axes (metres).
    Box([f64; 3]),
    /// Radius (metres).
    Sphere(f64),
}

/// A shape placed in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    pub shape: Shape,
    /// Shape frame to world.
    pub pose: Isometry3<f64>,
}

/// The isometry of a position and a unit quaternion (w, x, y, z), normalised here.
pub fn isometry(pos: [f64; 3], quat_wxyz: [f64; 4]) -> Isometry3<f64> {
    let [w, x, y, z] = quat_wxyz;
    Isometry3::from_parts(
        Translation3::new(pos[0], pos[1], pos[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

fn grow(s: Shape, by: f64) -> Shape {
    match s {
        Shape::Box(e) => Shape::Box([e[0] + by, e[1] + by, e[2] + by]),
        Shape::Sphere(r) => Shape::Sphere(r + by),
    }
}

fn parry_shape(s: Shape) -> Box<dyn parry3d::shape::Shape> {
    match s {
        Shape::Box(e) => Box::new(Cuboid::new(Vec3::new(
            e[0] as f32,
            e[1] as f32,
            e[2] as f32,
        ))),
        Shape::Sphere(r) => Box::new(Ball::new(r as f32)),
    }
}

/// Whether two placed shapes, each grown by `tolerance / 2`, overlap.
pub fn in_contact(a: &Placed, b: &Placed, tolerance: f64) -> bool {
    let h = tolerance.max(0.0) / 2.0;
    let rel = a.pose.inv_mul(&b.pose);
    let t = rel.translation.vector;
    let q = rel.rotation.quaternion();
    let pos12 = Pose::from_parts(
        Vec3::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    );
    let (ga, gb) = (parry_shape(grow(a.shape, h)), parry_shape(grow(b.shape, h)));
    parry3d::query::intersection_test(&Pose::IDENTITY, &*ga, &pos12, &*gb)
        .is_ok_and(|r| r.intersecting)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn placed(shape: Shape, centre: [f64; 3], q: [f64; 4]) -> Placed {
        Placed {
            shape,
            pose: isometry(centre, q),
        }
    }

    fn at(shape: Shape, centre: [f64; 3]) -> Placed {
        placed(shape, centre, [1.0, 0.0, 0.0, 0.0])
    }

    #[test]
    fn hand_made_cases() {
        let unit = Shape::Box([0.5; 3]);
        let a = at(unit, [0.0; 3]);
        let b = |x: f64| at(unit, [x, 0.0, 0.0]);
        assert!(in_contact(&a, &b(0.99), 0.0));
        assert!(in_contact(&a, &b(1.0), 0.0)); // touching
        assert!(!in_contact(&a, &b(1.01), 0.0));
        assert!(in_contact(&a, &b(1.01), 0.02)); // within tolerance
                                                 // A box turned 45° about z: its corner reaches 0.5 + 0.707 along x.
        let s = (std::f64::consts::FRAC_PI_8).sin();
        let c = (std::f64::consts::FRAC_PI_8).cos();
        let turned = |x: f64| placed(unit, [x, 0.0, 0.0], [c, 0.0, 0.0, s]);
        assert!(in_contact(&a, &turned(1.2), 0.0));
        assert!(!in_contact(&a, &turned(1.21), 0.0));
        // Edge against edge: needs a cross-product axis. Two long thin boxes, crossed and
        // one above the other.
        let rod_x = at(Shape::Box([1.0, 0.05, 0.05]), [0.0; 3]);
        let rod_y = |z: f64| at(Shape::Box([0.05, 1.0, 0.05]), [0.0, 0.0, z]);
        assert!(in_contact(&rod_x, &rod_y(0.1), 0.0));
        assert!(!in_contact(&rod_x, &rod_y(0.11), 0.0));
        // Spheres.
        let ball = |x: f64| at(Shape::Sphere(0.25), [x, 0.0, 0.0]);
        assert!(in_contact(&ball(0.0), &ball(0.5), 0.0));
        assert!(!in_contact(&ball(0.0), &ball(0.51), 0.0));
        assert!(in_contact(&a, &ball(0.75), 0.0));
        assert!(!in_contact(&a, &ball(0.76), 0.0));
        // Near a box corner the sphere must reach the corner itself.
        let corner = at(Shape::Sphere(0.25), [0.7, 0.7, 0.0]);
        assert!(!in_contact(&a, &corner, 0.0)); // distance 0.283 > 0.25
        assert!(in_contact(&corner, &a, 0.07));
    }

    /// Brute force: points sampled inside A that lie inside B prove an overlap, so SAT must
    /// agree; SAT is also symmetric and invariant under moving both boxes together.
    #[test]
    fn random_boxes_agree_with_sampling() {
        let mut seed = 42u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let inside = |p: nalgebra::Point3<f64>, b: &Placed| {
            let Shape::Box(e) = b.shape else { return false };
            let l = b.pose.inverse_transform_point(&p);
            (0..3).all(|i| l[i].abs() <= e[i])
        };
        let mut overlaps = 0;
        for _ in 0..400 {
            let mut rnd_box = |spread: f64| {
                let e = [0.1 + next() * 0.4, 0.1 + next() * 0.4, 0.1 + next() * 0.4];
                let c = [
                    spread * (next() - 0.5),
                    spread * (next() - 0.5),
                    spread * (next() - 0.5),
                ];
                let q = [next() - 0.5, next() - 0.5, next() - 0.5, next() - 0.5];
                placed(Shape::Box(e), c, q)
            };
            let a = rnd_box(1.5);
            let b = rnd_box(1.5);
            let sat = in_contact(&a, &b, 0.0);
            assert_eq!(sat, in_contact(&b, &a, 0.0));
            let Shape::Box(ea) = a.shape else {
                unreachable!()
            };
            let mut found = false;
            let k = 12;
            'outer: for i in 0..=k {
                for j in 0..=k {
                    for l in 0..=k {
                        let f = |n: usize, e: f64| e * (2.0 * n as f64 / k as f64 - 1.0);
                        let local = nalgebra::Point3::new(f(i, ea[0]), f(j, ea[1]), f(l, ea[2]));
                        if inside(a.pose * local, &b) {
                            found = true;
                            break 'outer;
                        }
                    }
                }
            }
            if found {
                overlaps += 1;
                assert!(sat, "sampling found a common point, SAT says apart");
            }
        }
        assert!(overlaps > 20);
    }
}
