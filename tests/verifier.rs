//! The event labeler and the score terms, case by case, and scores finite for any input.

use evwm_verify::state::{Scene, SceneEntity, SceneKind};
use evwm_verify::verifier::Verifier;
use evwm_verify::world::{ContactSet, WorldState};
use evwm_verify::{Profile, StateBatch};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn wine_rack_text() -> String {
    std::fs::read_to_string(
        evwm_tests::repo().join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
    )
    .unwrap()
}

fn agent_scene() -> Scene {
    let mut s = Scene::new();
    s.entities
        .insert("robot0_eef".into(), SceneEntity::new(SceneKind::Agent));
    s
}

/// The wine-rack tabletop at rest (poses as LIBERO records them), contacts known and empty.
fn initial(v: &Verifier) -> WorldState {
    let mut st = v.new_state();
    let set = |st: &mut WorldState, name: &str, p: [f64; 3], r: Option<[f64; 9]>| {
        let s = v.slot(name).unwrap_or_else(|| panic!("{name}"));
        st.set_pose(
            s,
            Vector3::from(p),
            Some(r.map_or(Matrix3::identity(), |r| Matrix3::from_row_slice(&r))),
        );
    };
    set(&mut st, "wine_bottle_1", [-0.2, -0.05, 0.91], None);
    set(&mut st, "akita_black_bowl_1", [-0.09, 0.0, 0.898], None);
    set(&mut st, "plate_1", [0.05, -0.02, 0.9025], None);
    set(&mut st, "cream_cheese_1", [-0.05, 0.13, 0.909], None);
    set(&mut st, "wine_rack_1", [-0.252, -0.2626, 0.92], None);
    set(&mut st, "wooden_cabinet_1", [0.03, -0.24, 0.905], None);
    set(&mut st, "flat_stove_1", [-0.41, 0.21, 0.905], None);
    set(
        &mut st,
        "wine_rack_1_top_region",
        [-0.252069, -0.182619, 1.13745],
        Some([
            -1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749,
        ]),
    );
    for (zone, p) in [
        ("main_table_wine_bottle_region", [-0.2, -0.05, 0.895]),
        ("main_table_akita_black_bowl_region", [-0.09, 0.0, 0.895]),
        ("main_table_plate_region", [0.05, -0.02, 0.895]),
        ("main_table_cream_cheese_region", [-0.05, 0.13, 0.895]),
    ] {
        set(&mut st, zone, p, None);
    }
    if let Some(e) = v.eef() {
        st.set_pose(e, Vector3::new(0.0, 0.0, 1.2), None);
    }
    st.contacts = Some(ContactSet::new(v.layout().len()));
    st
}

fn ch(v: &Verifier, ev: &[f64], name: &str) -> f64 {
    ev[v.schema()
        .index(name)
        .unwrap_or_else(|| panic!("no channel {name}"))]
}

fn place_bottle_on_rack(v: &Verifier, st: &mut WorldState) {
    let bottle = v.slot("wine_bottle_1").unwrap();
    let rack = v.slot("wine_rack_1").unwrap();
    let site = v.slot("wine_rack_1_top_region").unwrap();
    let ps = st.position(site).unwrap();
    let rs = st.rotation(site).unwrap();
    // 1 cm above the site surface along the site's z axis: d = R (p − p_s) = (0, 0, h_z + 0.01).
    let d = Vector3::new(0.0, 0.0, 0.00251 + 0.01);
    st.set_pose(bottle, ps + rs.transpose() * d, Some(Matrix3::identity()));
    st.set_contact(bottle, rack);
}

#[test]
fn wine_rack_success_and_object_events() {
    let v =
        Verifier::from_spec_in(&wine_rack_text(), Some(&agent_scene()), Profile::Libero).unwrap();
    assert!(v.eef().is_some());
    let s0 = initial(&v);
    let ev0 = v.labels(&s0, &s0);
    assert_eq!(ch(&v, &ev0, "success"), 0.0);
    assert_eq!(ch(&v, &ev0, "moved(wine_bottle_1)"), 0.0);
    assert_eq!(ch(&v, &ev0, "near_eef(wine_bottle_1)"), 0.0);
    assert_eq!(ch(&v, &ev0, "uncertainty"), 0.0, "everything is known");
    assert_eq!(
        ch(&v, &ev0, "progress(wine_bottle_1, wine_rack_1_top_region)"),
        0.0
    );

    let mut st = s0.clone();
    place_bottle_on_rack(&v, &mut st);
    let eef = v.eef().unwrap();
    st.set_pose(
        eef,
        st.position(v.slot("wine_bottle_1").unwrap()).unwrap(),
        None,
    );
    let ev = v.labels(&s0, &st);
    assert_eq!(ch(&v, &ev, "success"), 1.0);
    assert_eq!(
        ch(&v, &ev, "(on wine_bottle_1 wine_rack_1_top_region)"),
        1.0
    );
    assert_eq!(ch(&v, &ev, "subgoal[0]"), 1.0);
    assert_eq!(ch(&v, &ev, "moved(wine_bottle_1)"), 1.0);
    assert_eq!(ch(&v, &ev, "lifted(wine_bottle_1)"), 1.0);
    assert_eq!(ch(&v, &ev, "near_eef(wine_bottle_1)"), 1.0);
    assert_eq!(
        ch(&v, &ev, "placed(wine_bottle_1, wine_rack_1_top_region)"),
        1.0
    );
    assert_eq!(ch(&v, &ev, "composite"), 1.0);
    assert_eq!(ch(&v, &ev, "contact(wine_bottle_1, wine_rack_1)"), 1.0);
    assert_eq!(ch(&v, &ev, "moved(plate_1)"), 0.0);
    let d = ch(&v, &ev, "dist(wine_bottle_1, wine_rack_1_top_region)");
    assert!((d - 0.01251).abs() < 1e-6, "{d}");
    let rho = ch(&v, &ev, "progress(wine_bottle_1, wine_rack_1_top_region)");
    assert!(rho > 0.9 && rho < 1.0, "{rho}");
    assert!(ch(&v, &ev, "margin(goal)") > 0.0);

    let (a, b) = (v.score(&ev0), v.score(&ev));
    assert!(b.task > a.task && b.total > a.total, "{a:?} {b:?}");
    assert!(
        b.task > 0.99,
        "success, every subgoal, distance 1 cm: {b:?}"
    );
    // Without the contact the atom fails (LIBERO needs contact with the rack).
    let mut nc = st.clone();
    nc.contacts = Some(ContactSet::new(v.layout().len()));
    let evn = v.labels(&s0, &nc);
    assert_eq!(ch(&v, &evn, "success"), 0.0);
    assert_eq!(
        ch(&v, &evn, "placed(wine_bottle_1, wine_rack_1_top_region)"),
        1.0
    );
    assert!(v.score(&evn).total < b.total);
    // Contacts not recorded: unknown, and counted as uncertainty.
    nc.contacts = None;
    let evu = v.labels(&s0, &nc);
    assert_eq!(ch(&v, &evu, "success"), 0.5);
    assert!(ch(&v, &evu, "uncertainty") > 0.0);
}

#[test]
fn thresholds_and_their_defaults() {
    let v = Verifier::from_spec(&wine_rack_text(), Profile::Libero).unwrap();
    assert_eq!(v.thresholds().tau_move, 0.02);
    assert_eq!(v.weights().lambda_s, 0.5);
    assert_eq!(v.weights().lambda_p, 0.25);
    assert_eq!(v.weights().lambda_u, 0.1);
    assert!(v.eef().is_none());
    let s0 = initial(&v);
    let plate = v.slot("plate_1").unwrap();
    let mut st = s0.clone();
    let p = st.position(plate).unwrap();
    st.set_pose(plate, p + Vector3::new(0.015, 0.0, 0.0), None);
    let ev = v.labels(&s0, &st);
    assert_eq!(ch(&v, &ev, "moved(plate_1)"), 0.0, "1.5 cm < τ_move");
    st.set_pose(plate, p + Vector3::new(0.025, 0.0, 0.0), None);
    let ev = v.labels(&s0, &st);
    assert_eq!(ch(&v, &ev, "moved(plate_1)"), 1.0, "2.5 cm > τ_move");
    assert!((ch(&v, &ev, "move_dist(plate_1)") - 0.025).abs() < 1e-12);
    // No end-effector: near_eef is unknown and eef_dist NaN.
    assert_eq!(ch(&v, &ev, "near_eef(plate_1)"), 0.5);
    assert!(ch(&v, &ev, "eef_dist(plate_1)").is_nan());
    // A distractor moved lowers S_semantic.
    let still = v.score(&v.labels(&s0, &s0));
    assert!(v.score(&ev).semantic < still.semantic);

    // τ_move from the spec.
    let text = wine_rack_text().replace("(lambda_u 0.1)", "(lambda_u 0.1)\n    (tau_move 0.03)");
    let v = Verifier::from_spec(&text, Profile::Libero).unwrap();
    assert_eq!(v.thresholds().tau_move, 0.03);
    let s0 = initial(&v);
    let mut st = s0.clone();
    st.set_pose(plate, p + Vector3::new(0.025, 0.0, 0.0), None);
    assert_eq!(ch(&v, &v.labels(&s0, &st), "moved(plate_1)"), 0.0);
}

#[test]
fn event_predicates_in_a_goal() {
    let text = wine_rack_text().replace(
        "(And (On wine_bottle_1 wine_rack_1_top_region))",
        "(And (moved wine_bottle_1) (lifted wine_bottle_1) (not (moved plate_1)) (near wine_bottle_1 wine_rack_1_top_region))",
    );
    let v = Verifier::from_spec(&text, Profile::Libero).unwrap();
    let s0 = initial(&v);
    // On one state the event atoms are unknown; on (s0, s0) nothing moved.
    let ev = v.labels(&s0, &s0);
    assert_eq!(ch(&v, &ev, "(moved wine_bottle_1)"), 0.0);
    assert_eq!(ch(&v, &ev, "success"), 0.0);
    let mut st = s0.clone();
    place_bottle_on_rack(&v, &mut st);
    let ev = v.labels(&s0, &st);
    assert_eq!(ch(&v, &ev, "(moved wine_bottle_1)"), 1.0);
    assert_eq!(ch(&v, &ev, "(lifted wine_bottle_1)"), 1.0);
    assert_eq!(
        ch(&v, &ev, "(near wine_bottle_1 wine_rack_1_top_region)"),
        1.0
    );
    assert_eq!(ch(&v, &ev, "subgoal[2]"), 1.0);
    assert_eq!(ch(&v, &ev, "success"), 1.0);
    assert_eq!(ch(&v, &ev, "composite"), 1.0);
    assert_eq!(ch(&v, &ev, "subgoal_fraction"), 1.0);
}

#[test]
fn joint_events_follow_the_goal_direction() {
    let text = std::fs::read_to_string(
        evwm_tests::shared()
            .join("corpus/libero/libero_goal/open_the_middle_drawer_of_the_cabinet.bddl"),
    )
    .unwrap();
    let v = Verifier::from_spec(&text, Profile::Libero).unwrap();
    let name = "joint(open wooden_cabinet_1_middle_region)";
    let prog = "joint_progress(open wooden_cabinet_1_middle_region)";
    assert!(v.schema().index(name).is_some(), "{}", v.schema().render());
    let l = v.layout();
    let j = l.joint_slot("wooden_cabinet_1_middle_level").unwrap();
    let mut s0 = v.new_state();
    for q in 0..l.joint_names().len() {
        s0.set_joint(q as u32, 0.0);
    }
    let at = |q: f64| {
        let mut st = s0.clone();
        st.set_joint(j, q);
        v.labels(&s0, &st)
    };
    // Opening is q < −0.14: σ = −1, so the event is −(q − q0) > τ_j = 0.05.
    assert_eq!(ch(&v, &at(-0.03), name), 0.0);
    assert_eq!(ch(&v, &at(-0.07), name), 1.0);
    assert_eq!(ch(&v, &at(0.07), name), 0.0, "the wrong direction");
    assert!((ch(&v, &at(-0.07), prog) - 0.5).abs() < 1e-12);
    assert_eq!(ch(&v, &at(-0.15), prog), 1.0);
    assert_eq!(ch(&v, &at(0.05), prog), 0.0);
    assert_eq!(ch(&v, &at(-0.15), "success"), 1.0);
    assert!(v.score(&at(-0.15)).physical > v.score(&at(-0.03)).physical);
    // Joint not recorded: unknown.
    let mut st = s0.clone();
    st.joints[j as usize] = None;
    assert_eq!(ch(&v, &v.labels(&s0, &st), name), 0.5);
    assert!(ch(&v, &v.labels(&s0, &st), prog).is_nan());
}

#[test]
fn score_terms_by_hand() {
    let v = Verifier::from_spec(&wine_rack_text(), Profile::Libero).unwrap();
    let n = v.schema().len();
    // All-zero vector: s = 0, p = 0, d = 0 → S_task = 0.20.
    let zero = vec![0.0; n];
    let s = v.score(&zero);
    assert!((s.task - 0.20).abs() < 1e-12, "{s:?}");
    // d = d_max → exp(−1).
    let mut e = zero.clone();
    e[v.schema()
        .index("dist(wine_bottle_1, wine_rack_1_top_region)")
        .unwrap()] = 1.0;
    e[v.schema().index("success").unwrap()] = 1.0;
    e[v.schema().index("subgoal[0]").unwrap()] = 1.0;
    let s = v.score(&e);
    assert!((s.task - (0.45 + 0.35 + 0.20 * (-1.0f64).exp())).abs() < 1e-12);
    let want = s.task + 0.5 * s.semantic + 0.25 * s.physical - 0.1 * s.uncertainty;
    assert!((s.total - want).abs() < 1e-12);
    // A short or empty vector still scores (as unknown).
    assert!(v.score(&[]).total.is_finite());
}

#[test]
fn batch_and_single_state_agree() {
    let v =
        Verifier::from_spec_in(&wine_rack_text(), Some(&agent_scene()), Profile::Strict).unwrap();
    let s0 = initial(&v);
    let mut st = s0.clone();
    place_bottle_on_rack(&v, &mut st);
    let batch = StateBatch::from_states(v.layout(), &[s0.clone(), st.clone()]);
    let scores = v.score_batch(&s0, &batch);
    assert_eq!(scores[0], v.score(&v.labels(&s0, &s0)));
    assert_eq!(scores[1], v.score(&v.labels(&s0, &st)));
}

#[test]
fn unknown_spec_is_an_error_not_a_panic() {
    let e =
        Verifier::from_spec("(define (problem x) (:domain nowhere))", Profile::Libero).unwrap_err();
    assert!(e.to_string().contains("does not compile"));
    assert!(Verifier::from_spec("(((", Profile::Libero).is_err());
}

proptest! {
    /// Any event vector, finite or not, of any length, scores finite.
    #[test]
    fn scores_are_finite(values in proptest::collection::vec(
        prop_oneof![any::<f64>(), -10.0f64..10.0, Just(f64::NAN), Just(f64::INFINITY)], 0..40)) {
        let v = Verifier::from_spec(&wine_rack_text(), Profile::Libero).unwrap();
        let s = v.score(&values);
        for x in [s.task, s.semantic, s.physical, s.uncertainty, s.total] {
            prop_assert!(x.is_finite(), "{s:?} from {values:?}");
        }
    }

    /// Labels of finite random states score finite, in both profiles.
    #[test]
    fn labelled_scores_are_finite(seed in any::<u64>(), strict in any::<bool>()) {
        let profile = if strict { Profile::Strict } else { Profile::Libero };
        let v = Verifier::from_spec_in(&wine_rack_text(), Some(&agent_scene()), profile).unwrap();
        let s0 = initial(&v);
        let mut x = seed | 1;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let mut st = s0.clone();
        for s in 0..v.layout().len() as u32 {
            if let Some(p) = st.position(s) {
                st.set_pose(s, p + Vector3::new(next(), next(), next()) * 0.2, st.rotation(s));
            }
        }
        let s = v.score(&v.labels(&s0, &st));
        for x in [s.task, s.semantic, s.physical, s.uncertainty, s.total] {
            prop_assert!(x.is_finite(), "{s:?}");
        }
    }
}

proptest! {
    /// The event kernels' margins are positive exactly when they are true (away from ties).
    #[test]
    fn event_margins_agree_with_verdicts(
        a in proptest::array::uniform3(-1.0f64..1.0),
        b in proptest::array::uniform3(-1.0f64..1.0),
        tau in 0.001f64..0.5,
    ) {
        use evwm_stdlib::kernels::events::{lifted, moved, near};
        let (a, b) = (Vector3::from(a), Vector3::from(b));
        for e in [moved(&a, &b, tau), lifted(&a, &b, tau), near(&a, &b, tau)] {
            prop_assume!(e.margin.abs() > 1e-12);
            prop_assert_eq!(e.truth == evwm_verify::Truth::True, e.margin > 0.0);
        }
    }
}

#[test]
fn progress_is_bounded() {
    let v = Verifier::from_spec(&wine_rack_text(), Profile::Libero).unwrap();
    let mut s0 = initial(&v);
    let bottle = v.slot("wine_bottle_1").unwrap();
    let site = v.slot("wine_rack_1_top_region").unwrap();
    // The bottle starts at the site's centre and moves 1 cm away.
    let ps = s0.position(site).unwrap();
    s0.set_pose(bottle, ps, None);
    let mut st = s0.clone();
    st.set_pose(bottle, ps + Vector3::new(0.01, 0.0, 0.0), None);
    let name = "progress(wine_bottle_1, wine_rack_1_top_region)";
    assert_eq!(ch(&v, &v.labels(&s0, &st), name), -1.0);
    let back = ch(&v, &v.labels(&st, &s0), name);
    assert!((back - 0.01 / (0.01 + 1e-6)).abs() < 1e-9, "{back}");
}

#[test]
fn navigation_task_score() {
    let text =
        std::fs::read_to_string(evwm_tests::repo().join("specs/navigation/pointmaze_umaze.bddl"))
            .unwrap();
    let v = Verifier::from_spec(&text, Profile::Libero).unwrap();
    assert!(v.terms().navigation);
    assert_eq!(v.layout().tau_g, 0.5);
    let (agent, goal) = (v.slot("point_mass_1").unwrap(), v.slot("goal_1").unwrap());
    let state = |x: f64| {
        let mut st = v.new_state();
        st.set_pose(agent, Vector3::new(x, 0.8, 0.0), None);
        st.set_pose(goal, Vector3::new(0.8, 0.8, 0.0), None);
        st
    };
    let (s0, st) = (state(2.8), state(1.1));
    let ev = v.labels(&s0, &st);
    assert_eq!(ch(&v, &ev, "(at point_mass_1 goal_1)"), 1.0);
    assert_eq!(ch(&v, &ev, "success"), 1.0);
    let d = ch(&v, &ev, "dist(point_mass_1, goal_1)");
    assert!((d - 0.3).abs() < 1e-12);
    let rho = ch(&v, &ev, "progress(point_mass_1, goal_1)");
    assert!((rho - 1.7 / (2.0 + 1e-6)).abs() < 1e-12, "{rho}");
    assert!((ch(&v, &ev, "margin(goal)") - 0.2).abs() < 1e-12);
    // S_task = 0.45 s + 0.35 ρ + 0.20 exp(−d/d_max).
    let s = v.score(&ev);
    let want = 0.45 + 0.35 * rho + 0.20 * (-0.3f64).exp();
    assert!((s.task - want).abs() < 1e-12, "{s:?}");
    // Moving away: not at the goal, negative progress, lower score.
    let away = v.labels(&s0, &state(3.0));
    assert_eq!(ch(&v, &away, "success"), 0.0);
    assert!(ch(&v, &away, "progress(point_mass_1, goal_1)") < 0.0);
    assert!(v.score(&away).total < s.total);
    // The goal marker is not an object that should stay put.
    assert!(v.schema().index("moved(goal_1)").is_none());
}

#[test]
fn predicted_event_batches_score_like_vectors() {
    use evwm_verify::verifier::EventBatch;
    let v = Verifier::from_spec(&wine_rack_text(), Profile::Libero).unwrap();
    let n = v.schema().len();
    // Two predicted lanes: probabilities, one lane claiming success.
    let mut ev = EventBatch {
        lanes: 2,
        channels: n,
        values: vec![0.3; 2 * n],
    };
    let s = v.schema().index("success").unwrap();
    ev.values[s * 2 + 1] = 0.9;
    let mut out = Vec::new();
    v.score_events(&ev, &mut out);
    assert_eq!(out[0], v.score(&ev.lane(0)));
    assert_eq!(out[1], v.score(&ev.lane(1)));
    assert!(out[1].task > out[0].task);
    // A malformed batch (too few values) scores as unknown, without panicking.
    ev.values.truncate(3);
    v.score_events(&ev, &mut out);
    assert!(out.iter().all(|s| s.total.is_finite()));
}

#[test]
fn verifier_is_shareable_across_threads() {
    fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<Verifier>();
}

/// The rope scene: `links` links of rope_1 (objects) and as many target points of rope_1_goal
/// (sites), each with its scene parent.
fn rope_scene(links: usize) -> Scene {
    let mut s = Scene::new();
    for k in 0..links {
        for (name, kind, parent) in [
            (format!("rope_1_link_{k}"), SceneKind::Object, "rope_1"),
            (format!("rope_1_goal_{k}"), SceneKind::Site, "rope_1_goal"),
        ] {
            s.entities.insert(
                name,
                SceneEntity {
                    parent: Some(Some(parent.into())),
                    ..SceneEntity::new(kind)
                },
            );
        }
    }
    s.entities
        .insert("pusher".into(), SceneEntity::new(SceneKind::Agent));
    s
}

/// Brute-force symmetric Chamfer distance, written out independently of the kernel.
fn chamfer_brute(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> f64 {
    let nn = |p: &Vector3<f64>, set: &[Vector3<f64>]| {
        set.iter()
            .map(|q| (p - q).norm())
            .fold(f64::INFINITY, f64::min)
    };
    a.iter().map(|p| nn(p, b)).sum::<f64>() / a.len() as f64
        + b.iter().map(|q| nn(q, a)).sum::<f64>() / b.len() as f64
}

#[test]
fn rope_task_labels_and_score() {
    let text =
        std::fs::read_to_string(evwm_tests::repo().join("specs/rope/push_rope.bddl")).unwrap();
    let n = 8;
    let scene = rope_scene(n);
    let v = Verifier::from_spec_in(&text, Some(&scene), Profile::Libero).unwrap();
    assert!(v.terms().deformable && !v.terms().navigation);
    assert_eq!(v.layout().tau_chamfer, 0.25);
    let rope = v.slot("rope_1").unwrap();
    let goal = v.slot("rope_1_goal").unwrap();
    assert_eq!(v.layout().parts(rope).len(), n);
    assert_eq!(v.layout().parts(goal).len(), n);
    // The target: a straight rope of length 2.5 along x; the rope: the same line rotated by
    // `angle` about its first point and shifted by `dy`.
    let target: Vec<Vector3<f64>> = (0..n)
        .map(|k| Vector3::new(2.5 * k as f64 / (n - 1) as f64, 0.0, 0.0))
        .collect();
    let rope_at = |angle: f64, dy: f64| -> Vec<Vector3<f64>> {
        target
            .iter()
            .map(|p| Vector3::new(p.x * angle.cos(), p.x * angle.sin() + dy, 0.0))
            .collect()
    };
    let state = |pts: &[Vector3<f64>]| {
        let mut st = v.new_state();
        for k in 0..n {
            let l = v.slot(&format!("rope_1_link_{k}")).unwrap();
            let g = v.slot(&format!("rope_1_goal_{k}")).unwrap();
            st.set_pose(l, pts[k], None);
            st.set_pose(g, target[k], None);
        }
        st
    };
    let (p0, pt) = (rope_at(0.6, 0.5), rope_at(0.02, 0.01));
    let (s0, st) = (state(&p0), state(&pt));
    let ev = v.labels(&s0, &st);
    let (c0, ct) = (chamfer_brute(&p0, &target), chamfer_brute(&pt, &target));
    assert!(c0 > 0.25 && ct < 0.25, "{c0} {ct}");
    let c = ch(&v, &ev, "chamfer(rope_1, rope_1_goal)");
    assert!((c - ct).abs() < 1e-12, "{c} vs {ct}");
    assert_eq!(ch(&v, &ev, "(shape_matches rope_1 rope_1_goal)"), 1.0);
    assert_eq!(ch(&v, &ev, "success"), 1.0);
    assert!((ch(&v, &ev, "margin(goal)") - (0.25 - ct)).abs() < 1e-12);
    let rho = ch(&v, &ev, "chamfer_progress(rope_1, rope_1_goal)");
    assert!((rho - (c0 - ct) / (c0 + 1e-6)).abs() < 1e-12, "{rho}");
    assert_eq!(ch(&v, &ev, "uncertainty"), 0.0);
    // S_task = 0.45 s + 0.35 ρ + 0.20 exp(−CD/d_max).
    let s = v.score(&ev);
    let want = 0.45 + 0.35 * rho + 0.20 * (-ct).exp();
    assert!((s.task - want).abs() < 1e-12, "{s:?} want {want}");
    // Back to the start: no match, negative progress, lower score.
    let back = v.labels(&st, &s0);
    assert_eq!(ch(&v, &back, "success"), 0.0);
    assert!(ch(&v, &back, "chamfer_progress(rope_1, rope_1_goal)") < 0.0);
    assert!(v.score(&back).total < s.total);
    // The rope and the target are not per-object channels.
    assert!(v.schema().index("moved(rope_1)").is_none());
    assert!(v.schema().index("moved(rope_1_goal)").is_none());
    // One link's pose missing: unknown, the distance NaN.
    let mut partial = st.clone();
    partial.pos[v.slot("rope_1_link_3").unwrap() as usize] = None;
    let ev = v.labels(&s0, &partial);
    assert_eq!(ch(&v, &ev, "success"), 0.5);
    assert!(ch(&v, &ev, "chamfer(rope_1, rope_1_goal)").is_nan());
    assert!(ch(&v, &ev, "uncertainty") > 0.0);
    assert!(v.score(&ev).total.is_finite());
    // A batch labels each lane as one state does.
    let batch = StateBatch::from_states(v.layout(), &[st.clone(), s0.clone(), partial]);
    let eb = v.labels_batch(&s0, &batch);
    for (i, one) in [&st, &s0].into_iter().enumerate() {
        let a = v.labels(&s0, one);
        assert!(eb
            .lane(i)
            .iter()
            .zip(&a)
            .all(|(x, y)| x == y || (x.is_nan() && y.is_nan())));
    }
    // Without a scene the rope has no parts: the atom is unknown, never a panic.
    let bare = Verifier::from_spec(&text, Profile::Libero).unwrap();
    let ev = bare.labels(&bare.new_state(), &bare.new_state());
    assert_eq!(ch(&bare, &ev, "success"), 0.5);
}

/// Parts may also be declared in the spec, as regions on the rope and on the target.
#[test]
fn rope_parts_declared_as_regions() {
    let text = "(define (problem rr)
  (:domain deformable)
  (:regions
    (link_0 (:target rope_1))
    (link_1 (:target rope_1))
    (point_0 (:target rope_1_goal)))
  (:fixtures rope_1_goal - target_shape)
  (:objects rope_1 - rope)
  (:goal (shape_matches rope_1 rope_1_goal))
  (:verifier (tau_chamfer 0.5)))";
    let v = Verifier::from_spec(text, Profile::Libero).unwrap();
    let parts = |n: &str| v.layout().parts(v.slot(n).unwrap()).to_vec();
    assert_eq!(
        parts("rope_1"),
        vec![
            v.slot("rope_1_link_0").unwrap(),
            v.slot("rope_1_link_1").unwrap()
        ]
    );
    assert_eq!(
        parts("rope_1_goal"),
        vec![v.slot("rope_1_goal_point_0").unwrap()]
    );
    let mut st = v.new_state();
    let set = |st: &mut WorldState, n: &str, x: f64| {
        st.set_pose(v.slot(n).unwrap(), Vector3::new(x, 0.0, 0.0), None)
    };
    set(&mut st, "rope_1_link_0", 0.0);
    set(&mut st, "rope_1_link_1", 0.4);
    set(&mut st, "rope_1_goal_point_0", 0.1);
    // CD = (0.1 + 0.3) / 2 + 0.1 = 0.3 < 0.5.
    let ev = v.labels(&st, &st);
    assert!((ch(&v, &ev, "chamfer(rope_1, rope_1_goal)") - 0.3).abs() < 1e-12);
    assert_eq!(ch(&v, &ev, "success"), 1.0);
    assert!((ch(&v, &ev, "margin(goal)") - 0.2).abs() < 1e-12);
}
