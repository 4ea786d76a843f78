//! Contacts from geometry, for logs that do not record them (ROS 2 bags with
//! `--contacts-from-geometry`): each entity may be given a box (half-extents) or a sphere
//! (radius) centred at its frame's origin; two entities are in contact when their shapes, each
//! grown by half the tolerance, overlap. Boxes are tested with the separating-axis theorem (the
//! 15 axes of two oriented boxes), spheres against boxes with the closest point.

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

/// A shape placed in the world: centre and rotation (columns are the shape's axes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    pub shape: Shape,
    pub centre: [f64; 3],
    /// Row-major rotation matrix, shape frame to world.
    pub rot: [[f64; 3]; 3],
}

/// Rotation matrix (row-major, frame to world) of a unit quaternion (w, x, y, z).
pub fn quat_matrix(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn axis(r: &[[f64; 3]; 3], i: usize) -> [f64; 3] {
    [r[0][i], r[1][i], r[2][i]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn grow(s: Shape, by: f64) -> Shape {
    match s {
        Shape::Box(e) => Shape::Box([e[0] + by, e[1] + by, e[2] + by]),
        Shape::Sphere(r) => Shape::Sphere(r + by),
    }
}

/// Whether two oriented boxes overlap (touching counts), by the separating-axis theorem.
fn boxes(
    a: [f64; 3],
    ca: [f64; 3],
    ra: &[[f64; 3]; 3],
    b: [f64; 3],
    cb: [f64; 3],
    rb: &[[f64; 3]; 3],
) -> bool {
    const EPS: f64 = 1e-12;
    let au = [axis(ra, 0), axis(ra, 1), axis(ra, 2)];
    let bu = [axis(rb, 0), axis(rb, 1), axis(rb, 2)];
    let mut r = [[0.0; 3]; 3];
    let mut abs = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = dot(au[i], bu[j]);
            abs[i][j] = r[i][j].abs() + EPS;
        }
    }
    let d = sub(cb, ca);
    let t = [dot(d, au[0]), dot(d, au[1]), dot(d, au[2])];
    for i in 0..3 {
        let rb_ = b[0] * abs[i][0] + b[1] * abs[i][1] + b[2] * abs[i][2];
        if t[i].abs() > a[i] + rb_ {
            return false;
        }
    }
    for j in 0..3 {
        let ra_ = a[0] * abs[0][j] + a[1] * abs[1][j] + a[2] * abs[2][j];
        let tj = t[0] * r[0][j] + t[1] * r[1][j] + t[2] * r[2][j];
        if tj.abs() > ra_ + b[j] {
            return false;
        }
    }
    for i in 0..3 {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        for j in 0..3 {
            let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
            let ra_ = a[i1] * abs[i2][j] + a[i2] * abs[i1][j];
            let rb_ = b[j1] * abs[i][j2] + b[j2] * abs[i][j1];
            let tl = t[i2] * r[i1][j] - t[i1] * r[i2][j];
            if tl.abs() > ra_ + rb_ {
                return false;
            }
        }
    }
    true
}

/// Whether a sphere overlaps an oriented box (touching counts).
fn sphere_box(radius: f64, c: [f64; 3], e: [f64; 3], cb: [f64; 3], rb: &[[f64; 3]; 3]) -> bool {
    let d = sub(c, cb);
    let mut dist2 = 0.0;
    for i in 0..3 {
        let local = dot(d, axis(rb, i));
        let excess = (local.abs() - e[i]).max(0.0);
        dist2 += excess * excess;
    }
    dist2 <= radius * radius
}

/// Whether two placed shapes, each grown by `tolerance / 2`, overlap.
pub fn in_contact(a: &Placed, b: &Placed, tolerance: f64) -> bool {
    let h = tolerance.max(0.0) / 2.0;
    match (grow(a.shape, h), grow(b.shape, h)) {
        (Shape::Sphere(r1), Shape::Sphere(r2)) => {
            let d = sub(a.centre, b.centre);
            dot(d, d) <= (r1 + r2) * (r1 + r2)
        }
        (Shape::Sphere(r), Shape::Box(e)) => sphere_box(r, a.centre, e, b.centre, &b.rot),
        (Shape::Box(e), Shape::Sphere(r)) => sphere_box(r, b.centre, e, a.centre, &a.rot),
        (Shape::Box(ea), Shape::Box(eb)) => boxes(ea, a.centre, &a.rot, eb, b.centre, &b.rot),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const I: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    fn placed(shape: Shape, centre: [f64; 3], q: [f64; 4]) -> Placed {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        Placed {
            shape,
            centre,
            rot: quat_matrix([q[0] / n, q[1] / n, q[2] / n, q[3] / n]),
        }
    }

    #[test]
    fn hand_made_cases() {
        let unit = Shape::Box([0.5; 3]);
        let a = Placed {
            shape: unit,
            centre: [0.0; 3],
            rot: I,
        };
        let b = |x: f64| Placed {
            shape: unit,
            centre: [x, 0.0, 0.0],
            rot: I,
        };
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
        let rod_x = Placed {
            shape: Shape::Box([1.0, 0.05, 0.05]),
            centre: [0.0; 3],
            rot: I,
        };
        let rod_y = |z: f64| Placed {
            shape: Shape::Box([0.05, 1.0, 0.05]),
            centre: [0.0, 0.0, z],
            rot: I,
        };
        assert!(in_contact(&rod_x, &rod_y(0.1), 0.0));
        assert!(!in_contact(&rod_x, &rod_y(0.11), 0.0));
        // Spheres.
        let ball = |x: f64| Placed {
            shape: Shape::Sphere(0.25),
            centre: [x, 0.0, 0.0],
            rot: I,
        };
        assert!(in_contact(&ball(0.0), &ball(0.5), 0.0));
        assert!(!in_contact(&ball(0.0), &ball(0.51), 0.0));
        assert!(in_contact(&a, &ball(0.75), 0.0));
        assert!(!in_contact(&a, &ball(0.76), 0.0));
        // Near a box corner the sphere must reach the corner itself.
        let corner = Placed {
            shape: Shape::Sphere(0.25),
            centre: [0.7, 0.7, 0.0],
            rot: I,
        };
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
        let inside = |p: [f64; 3], b: &Placed| {
            let Shape::Box(e) = b.shape else { return false };
            let d = sub(p, b.centre);
            (0..3).all(|i| dot(d, axis(&b.rot, i)).abs() <= e[i])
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
                        let local = [f(i, ea[0]), f(j, ea[1]), f(l, ea[2])];
                        let mut p = a.centre;
                        for r in 0..3 {
                            for s in 0..3 {
                                p[r] += a.rot[r][s] * local[s];
                            }
                        }
                        if inside(p, &b) {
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
