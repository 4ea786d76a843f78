//! The deformable domain's kernel: a shape against a target shape by Chamfer distance.
//!
//! A deformable object is the set of its parts' positions (the entities whose parent is the
//! object, [`Layout::parts`]); a target shape is the set of its own parts' positions. The
//! distance is the **symmetric Chamfer distance** the rope benchmark reports: the mean, over the
//! points of each set, of the Euclidean (not squared) distance to the nearest point of the other
//! set, the two means summed:
//!
//! CD(A, B) = (1/|A|) Σ_{a∈A} min_{b∈B} ‖a − b‖ + (1/|B|) Σ_{b∈B} min_{a∈A} ‖a − b‖.
//!
//! It is 0 iff the sets coincide as sets, symmetric, and in the scene's length unit; a uniform
//! offset δ of every point gives at most 2δ. Nearest neighbours are found by brute force
//! (|A|·|B| distances), exact and cheap for ropes of tens of links.
//!
//! | atom | true iff | margin |
//! |---|---|---|
//! | `ShapeMatches(r, g)` | CD(parts(r), parts(g)) < τ_c (the spec's `tau_chamfer`, default 0.25) | τ_c − CD |
//!
//! Unknown (margin NaN) when either entity has no parts or a part's position is missing.

use super::Eval;
use crate::world::{Layout, Slot};
use nalgebra::Vector3;

type V3 = Vector3<f64>;

/// Mean over `a` of the distance to the nearest point of `b` (`b` non-empty).
fn one_way(a: &[V3], b: &[V3]) -> f64 {
    let mut sum = 0.0;
    for p in a {
        let mut best = f64::INFINITY;
        for q in b {
            best = best.min((p - q).norm());
        }
        sum += best;
    }
    sum / a.len() as f64
}

/// The symmetric Chamfer distance of two point sets (see the module docs); NaN when either is
/// empty.
pub fn chamfer(a: &[V3], b: &[V3]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::NAN;
    }
    one_way(a, b) + one_way(b, a)
}

/// `ShapeMatches` on two gathered point sets: CD < τ, margin τ − CD; unknown when either set
/// is empty.
pub fn shape_matches(a: &[V3], b: &[V3], tau: f64) -> Eval {
    if a.is_empty() || b.is_empty() {
        return Eval::UNKNOWN;
    }
    let c = chamfer(a, b);
    Eval::known(c < tau, tau - c)
}

/// Collect the positions of `parts` into `out` (cleared first); `false` when one is missing.
pub fn gather(parts: &[Slot], pos: impl Fn(Slot) -> Option<V3>, out: &mut Vec<V3>) -> bool {
    out.clear();
    for &s in parts {
        match pos(s) {
            Some(p) => out.push(p),
            None => return false,
        }
    }
    true
}

/// `ShapeMatches(r, g)` with positions read through `pos`, using `a` and `b` as scratch.
pub fn eval(
    layout: &Layout,
    pos: impl Fn(Slot) -> Option<V3>,
    r: Slot,
    g: Slot,
    a: &mut Vec<V3>,
    b: &mut Vec<V3>,
) -> Eval {
    if !gather(layout.parts(r), &pos, a) || !gather(layout.parts(g), &pos, b) {
        return Eval::UNKNOWN;
    }
    shape_matches(a, b, layout.tau_chamfer)
}

/// The Chamfer distance between the parts of `r` and of `g`; NaN when a position is missing
/// or either has no parts.
pub fn distance(layout: &Layout, pos: impl Fn(Slot) -> Option<V3>, r: Slot, g: Slot) -> f64 {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    if !gather(layout.parts(r), &pos, &mut a) || !gather(layout.parts(g), &pos, &mut b) {
        return f64::NAN;
    }
    chamfer(&a, &b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Truth;

    /// xorshift64*.
    struct Rng(u64);
    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn points(&mut self, n: usize, scale: f64) -> Vec<V3> {
            (0..n)
                .map(|_| {
                    V3::new(
                        scale * (self.unit() - 0.5),
                        scale * (self.unit() - 0.5),
                        0.1 * scale * self.unit(),
                    )
                })
                .collect()
        }
    }

    /// An independent brute force: every pairwise distance in a matrix, row and column minima
    /// taken with explicit index loops and sqrt of summed squares.
    fn brute(a: &[V3], b: &[V3]) -> f64 {
        let d: Vec<Vec<f64>> = a
            .iter()
            .map(|p| {
                b.iter()
                    .map(|q| {
                        ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)).sqrt()
                    })
                    .collect()
            })
            .collect();
        let rows: f64 = d
            .iter()
            .map(|r| r.iter().cloned().fold(f64::INFINITY, f64::min))
            .sum::<f64>()
            / a.len() as f64;
        let cols: f64 = (0..b.len())
            .map(|j| (0..a.len()).map(|i| d[i][j]).fold(f64::INFINITY, f64::min))
            .sum::<f64>()
            / b.len() as f64;
        rows + cols
    }

    #[test]
    fn chamfer_matches_brute_force() {
        let mut r = Rng(0x9E37_79B9_7F4A_7C15);
        for k in 0..200 {
            let (n, m) = (1 + k % 13, 1 + (k * 7) % 17);
            let a = r.points(n, 2.5);
            let b = r.points(m, 2.5);
            let (c, want) = (chamfer(&a, &b), brute(&a, &b));
            assert!((c - want).abs() <= 1e-12 * (1.0 + want), "{c} vs {want}");
            // Symmetric.
            assert!((c - chamfer(&b, &a)).abs() <= 1e-12 * (1.0 + want));
        }
    }

    #[test]
    fn chamfer_known_values() {
        let line = |dx: f64, dy: f64| -> Vec<V3> {
            (0..5)
                .map(|i| V3::new(i as f64 * 0.5 + dx, dy, 0.0))
                .collect()
        };
        // Identical sets: 0; a uniform sideways shift δ: δ each way, 2δ in all.
        assert_eq!(chamfer(&line(0.0, 0.0), &line(0.0, 0.0)), 0.0);
        assert!((chamfer(&line(0.0, 0.0), &line(0.0, 0.1)) - 0.2).abs() < 1e-12);
        // One point against a segment of points: mean of the distances, plus the nearest.
        let p = [V3::new(0.0, 0.0, 0.0)];
        let want = (0.0 + 0.5 + 1.0 + 1.5 + 2.0) / 5.0 + 0.0;
        assert!((chamfer(&p, &line(0.0, 0.0)) - want).abs() < 1e-12);
        // Order of the points does not matter.
        let mut rev = line(0.0, 0.1);
        rev.reverse();
        assert_eq!(
            chamfer(&line(0.0, 0.0), &rev),
            chamfer(&line(0.0, 0.0), &line(0.0, 0.1))
        );
        assert!(chamfer(&[], &p).is_nan());
    }

    #[test]
    fn margin_sign_agrees_with_verdict() {
        let mut r = Rng(12345);
        let mut seen = [0usize; 2];
        for k in 0..500 {
            let a = r.points(2 + k % 9, 1.0);
            let b = r.points(2 + k % 5, 1.0);
            let tau = 0.05 + r.unit();
            let e = shape_matches(&a, &b, tau);
            assert_ne!(e.truth, Truth::Unknown);
            let c = brute(&a, &b);
            if (c - tau).abs() > 1e-9 {
                assert_eq!(
                    e.truth == Truth::True,
                    e.margin > 0.0,
                    "{e:?} cd {c} tau {tau}"
                );
                assert_eq!(e.truth == Truth::True, c < tau);
                seen[(e.truth == Truth::True) as usize] += 1;
            }
            assert!((e.margin - (tau - c)).abs() < 1e-12);
        }
        assert!(seen[0] > 50 && seen[1] > 50, "{seen:?}");
        assert_eq!(
            shape_matches(&[], &[V3::zeros()], 1.0).truth,
            Truth::Unknown
        );
    }
}
