//! Property tests of the predicate kernels: on random poses, the margin's sign agrees with the
//! verdict. A true verdict has margin ≥ 0, a false one margin ≤ 0, and away from ties (margin ≠ 0)
//! margin > 0 exactly when the verdict is true. Also: the interpreter's connectives keep that
//! agreement, and margins are finite for finite inputs.

use evwm_stdlib::kernels::geom::{in_body_strict, in_site, on_body, on_site, up, with_contact};
use evwm_stdlib::kernels::joints::{quantify, test as joint_test};
use evwm_stdlib::kernels::shape::{chamfer, shape_matches};
use evwm_stdlib::kernels::table::{Cmp, JointTest, JOINT_CLASSES};
use evwm_stdlib::{Eval, Truth};
use evwm_verify::eval::{and, coverage, exactly, not, or};
use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn agrees(e: Eval) -> bool {
    match e.truth {
        Truth::True => e.margin >= 0.0,
        Truth::False => e.margin <= 0.0,
        Truth::Unknown => true,
    }
}

fn v3(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn rotation() -> impl Strategy<Value = Matrix3<f64>> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-zero quaternion", |(w, x, y, z)| {
            w * w + x * x + y * y + z * z > 1e-3
        })
        .prop_map(|(w, x, y, z)| {
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z))
                .to_rotation_matrix()
                .into_inner()
        })
}

fn half() -> impl Strategy<Value = Vector3<f64>> {
    (0.001..0.2f64, 0.001..0.2f64, 0.001..0.2f64).prop_map(|(x, y, z)| Vector3::new(x, y, z))
}

fn contact() -> impl Strategy<Value = Option<bool>> {
    prop_oneof![Just(Some(true)), Just(Some(false)), Just(None)]
}

fn eval() -> impl Strategy<Value = Eval> {
    prop_oneof![
        (-1.0..1.0f64).prop_map(|m| Eval::known(m > 0.0, m)),
        (-1.0..1.0f64).prop_map(Eval::unknown),
        Just(Eval::UNKNOWN),
    ]
}

proptest! {
    // A fixed seed: every run draws the same cases.
    #![proptest_config(ProptestConfig { cases: 2000, rng_seed: proptest::test_runner::RngSeed::Fixed(0x5EED_0003), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn on_body_margin_agrees(pa in v3(0.06), pb in v3(0.06), c in contact()) {
        let e = on_body(&pa, &pb, c);
        prop_assert!(agrees(e), "{e:?}");
        prop_assert!(e.margin.is_finite());
        if c == Some(true) {
            prop_assert_eq!(e.truth, Truth::from_bool(pb.z <= pa.z && ((pa.x - pb.x).powi(2) + (pa.y - pb.y).powi(2)).sqrt() < 0.03));
        }
    }

    #[test]
    fn on_site_margin_agrees(pa in v3(0.3), ps in v3(0.3), r in rotation(), h in half(), c in contact()) {
        let e = on_site(&pa, &ps, &r, &h, c);
        prop_assert!(agrees(e), "{e:?}");
        prop_assert!(e.margin.is_finite());
        if c == Some(true) && e.margin != 0.0 {
            prop_assert_eq!(e.margin > 0.0, e.truth == Truth::True);
        }
    }

    #[test]
    fn in_site_margin_agrees(pa in v3(0.3), ps in v3(0.3), r in rotation(), h in half()) {
        let e = in_site(&pa, &ps, &r, &h);
        prop_assert!(agrees(e), "{e:?}");
        prop_assert!(e.truth != Truth::Unknown);
        if e.margin != 0.0 {
            prop_assert_eq!(e.margin > 0.0, e.truth == Truth::True);
        }
    }

    #[test]
    fn in_body_strict_margin_agrees(pa in v3(0.3), pb in v3(0.3), r in rotation(), h in half(), c in contact()) {
        let e = in_body_strict(&pa, &pb, &r, &h, c);
        prop_assert!(agrees(e), "{e:?}");
    }

    #[test]
    fn shape_matches_margin_agrees(a in proptest::collection::vec(v3(0.5), 1..12), b in proptest::collection::vec(v3(0.5), 1..12), tau in 0.01..1.0f64) {
        let e = shape_matches(&a, &b, tau);
        prop_assert!(agrees(e));
        prop_assert!(e.margin.is_finite());
        if e.margin != 0.0 {
            prop_assert_eq!(e.truth == Truth::True, e.margin > 0.0);
        }
        prop_assert_eq!(e.truth == Truth::True, chamfer(&a, &b) < tau);
    }

    #[test]
    fn up_margin_agrees(z in 0.5..1.5f64) {
        let e = up(&Vector3::new(0.0, 0.0, z));
        prop_assert!(agrees(e));
        prop_assert_eq!(e.truth == Truth::True, z >= 1.0);
    }

    #[test]
    fn joint_margins_agree(qs in proptest::collection::vec(proptest::option::weighted(0.8, -2.5..2.5f64), 1..4), class in 0..JOINT_CLASSES.len(), all in any::<bool>()) {
        let c = &JOINT_CLASSES[class];
        for t in [c.open, c.close, c.turn_on, c.turn_off].into_iter().flatten() {
            for &q in qs.iter().flatten() {
                let e = joint_test(&t, q);
                prop_assert!(agrees(e));
                if e.margin != 0.0 {
                    prop_assert_eq!(e.margin > 0.0, e.truth == Truth::True);
                }
            }
            let e = quantify(&t, qs.iter().copied(), all);
            prop_assert!(agrees(e), "{e:?}");
            if qs.iter().all(|q| q.is_some()) {
                prop_assert!(e.truth != Truth::Unknown);
            }
        }
    }

    #[test]
    fn connectives_keep_agreement(xs in proptest::collection::vec(eval(), 0..6), n in 0u64..5, rows in 1usize..4, cols in 1usize..4) {
        let xs: Vec<Eval> = xs;
        for e in [and(xs.iter().copied()), or(xs.iter().copied()), exactly(n, &xs)] {
            prop_assert!(agrees(e), "{e:?} from {xs:?}");
            prop_assert!(agrees(not(e)));
        }
        let grid: Vec<Option<Eval>> = (0..rows * cols).map(|i| xs.get(i % xs.len().max(1)).copied().filter(|_| i % (cols + 1) != 0)).collect();
        let need = rows.min(cols) as u64;
        for k in [need, n] {
            let e = coverage(k, rows, cols, &grid);
            prop_assert!(agrees(e), "{e:?}");
        }
    }
}

#[test]
fn contact_requirement_is_kleene() {
    // A failed geometric test is false whatever the contact; a passed one takes the contact's value.
    assert_eq!(with_contact(false, -0.1, None).truth, Truth::False);
    assert_eq!(with_contact(true, 0.1, None).truth, Truth::Unknown);
    assert_eq!(with_contact(true, 0.1, Some(false)).truth, Truth::False);
    assert!(with_contact(true, 0.1, Some(false)).margin < 0.0);
    assert_eq!(with_contact(true, 0.1, Some(true)), Eval::known(true, 0.1));
}

#[test]
fn strict_thresholds_at_zero() {
    // q = 0 is neither closed (cabinet: q > 0) nor off (stove: q < 0).
    let closed = JointTest {
        cmp: Cmp::Gt,
        value: 0.0,
    };
    let off = JointTest {
        cmp: Cmp::Lt,
        value: 0.0,
    };
    assert_eq!(joint_test(&closed, 0.0).truth, Truth::False);
    assert_eq!(joint_test(&off, 0.0).truth, Truth::False);
    let on = JointTest {
        cmp: Cmp::Ge,
        value: 0.5,
    };
    assert_eq!(joint_test(&on, 0.5).truth, Truth::True);
}
