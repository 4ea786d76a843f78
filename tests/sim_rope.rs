//! The rope task (runtime/sim/src/rope.rs): the scripted expert pushes the rope into its target
//! shape as the compiled verifier (`shape_matches`, Chamfer below the spec's `tau_chamfer`)
//! judges it on the recorded log read back from disk; random strokes mostly do not; physics
//! sanity (links rest on the table, the chain stays connected); same seed, same bytes; frames
//! carry the parts the deformable kernel reads; the renderer.

use evwm_logs::check::{CheckOptions, Checker};
use evwm_sim::policy::PolicyKind;
use evwm_sim::render::{palette, Image};
use evwm_sim::rope::{self, Rope, RopeNames};
use evwm_sim::{self as sim, env_for_spec, EnvOptions, Render, Scripted, Task, TaskSpec};
use evwm_stdlib::kernels::shape::chamfer;
use evwm_stdlib::state::SceneKind;
use evwm_tests::{record_mcap, temp_dir};
use nalgebra::Vector3;

fn spec() -> (String, evwm_compiler::graph::Graph) {
    let path = evwm_tests::repo().join("specs/rope/push_rope.bddl");
    let text = std::fs::read_to_string(path).unwrap();
    let out = evwm_compiler::compile(&text, &evwm_tests::stdlib());
    (text, out.graph.expect("spec compiles"))
}

fn task() -> Rope {
    let (_, g) = spec();
    Rope::new(RopeNames::from_graph(&g).unwrap())
}

/// Record episodes to disk and count those the compiled verifier says satisfy the spec.
fn successes(policy: PolicyKind, seeds: std::ops::Range<u64>, steps: usize) -> (usize, usize) {
    let (text, graph) = spec();
    let mut env = env_for_spec(&graph, EnvOptions::default()).unwrap();
    let tag = match policy {
        PolicyKind::Random => "random".to_string(),
        PolicyKind::Expert { .. } | PolicyKind::Perturbed { .. } => {
            format!("expert{}", seeds.start)
        }
    };
    let tmp = temp_dir(&format!("rope-{tag}"));
    let dir = tmp.path();
    let checker = Checker::new(&graph, &text, CheckOptions::default());
    let (mut ok, n) = (0, seeds.clone().count());
    for seed in seeds {
        let bytes = record_mcap(env.as_mut(), policy, seed, steps, "push_rope.bddl", &text);
        let path = dir.join(format!("{seed}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        let report = checker.check_path(&path, "log", &mut |_| {});
        assert!(report.error.is_none(), "{:?}", report.error);
        assert_eq!(report.frames, steps as u64 + 1);
        // The goal is decided at every frame (never unknown: every part has a pose).
        assert!(
            report.goal.last.value.is_some(),
            "seed {seed}: goal unknown"
        );
        if report.satisfied() {
            ok += 1;
        }
    }
    eprintln!("rope {policy:?}: {ok}/{n} satisfy the spec");
    (ok, n)
}

#[test]
fn the_rope_spec_is_the_rope_task() {
    let (_, g) = spec();
    let t = TaskSpec::from_graph(&g, EnvOptions::default()).unwrap();
    assert!(matches!(t, TaskSpec::Rope(_)));
    let env = t.build();
    assert_eq!(env.name(), "rope");
    assert_eq!(env.action_dim(), 4);
    assert_eq!(env.proprio_dim(), 2 * rope::LINKS);
    // A deformable spec without a target shape is refused, not a panic.
    let text = "(define (problem p) (:domain deformable) (:objects rope_1 - rope) \
                (:goal (moved rope_1)))";
    let g = evwm_compiler::compile(text, &evwm_tests::stdlib())
        .graph
        .expect("compiles");
    let e = TaskSpec::from_graph(&g, EnvOptions::default()).unwrap_err();
    assert!(e.0.contains("target shape"), "{e}");
    // A spec that declares its pusher (and other names) gets them in the frames.
    let text = "(define (problem p) (:domain deformable) (:fixtures shape_2 - target_shape) \
                (:objects cord - rope stick - pusher) (:goal (shape_matches cord shape_2)))";
    let g = evwm_compiler::compile(text, &evwm_tests::stdlib())
        .graph
        .expect("compiles");
    let names = RopeNames::from_graph(&g).unwrap();
    assert_eq!(
        (
            names.rope.as_str(),
            names.goal.as_str(),
            names.pusher.as_str()
        ),
        ("cord", "shape_2", "stick")
    );
    let t = Rope::new(names);
    let f = t.frame(&t.reset(0));
    for n in [
        "cord",
        "cord_link_0",
        "cord_link_15",
        "shape_2",
        "shape_2_15",
        "stick",
    ] {
        assert!(f.poses.contains_key(n), "{n} has no pose");
    }
}

#[test]
fn expert_pushes_the_rope_into_the_goal_shape() {
    let (ok, n) = successes(PolicyKind::Expert { noise: 0.02 }, 0..20, 40);
    assert!(ok * 10 >= n * 9, "{ok}/{n}");
}

#[test]
fn random_strokes_mostly_do_not() {
    let (ok, n) = successes(PolicyKind::Random, 0..10, 40);
    assert!(ok * 2 < n, "{ok}/{n}");
}

#[test]
fn same_seed_same_bytes() {
    let (text, graph) = spec();
    for policy in [PolicyKind::Expert { noise: 0.05 }, PolicyKind::Random] {
        let mut a = env_for_spec(&graph, EnvOptions::default()).unwrap();
        let mut b = env_for_spec(&graph, EnvOptions::default()).unwrap();
        let x = record_mcap(a.as_mut(), policy, 7, 12, "push_rope.bddl", &text);
        // A different episode in between must not leak into the next one.
        let _ = record_mcap(b.as_mut(), policy, 8, 5, "push_rope.bddl", &text);
        let y = record_mcap(b.as_mut(), policy, 7, 12, "push_rope.bddl", &text);
        assert!(x == y, "{policy:?}: logs differ");
        let z = record_mcap(b.as_mut(), policy, 9, 12, "push_rope.bddl", &text);
        assert!(x != z, "{policy:?}: another seed, the same log");
    }
}

/// The largest gap between the joint anchors of consecutive links.
fn max_gap(s: &rope::RopeState) -> f64 {
    let ends = s.link_ends();
    ends.windows(2)
        .map(|w| {
            let (a, b) = (w[0].1, w[1].0);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .fold(0.0, f64::max)
}

#[test]
fn links_rest_on_the_table_and_stay_connected() {
    let t = task();
    // A zero-length stroke in the corner touches nothing: the rope just settles.
    let null = [1.0, 1.0, 1.0, 1.0];
    for seed in 0..5 {
        let mut s = t.reset(seed);
        let start = s.link_positions();
        t.step(&mut s, &null);
        let rest = s.link_positions();
        for (p, q) in start.iter().zip(&rest) {
            assert!(
                (q[2] - rope::RADIUS).abs() < 0.005,
                "seed {seed}: z {}",
                q[2]
            );
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            assert!(d < 0.005, "seed {seed}: a link moved {d} untouched");
        }
        for _ in 0..10 {
            t.step(&mut s, &null);
        }
        for (p, q) in rest.iter().zip(s.link_positions()) {
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt();
            assert!(d < 1e-3, "seed {seed}: drift {d} over 10 idle strokes");
        }
        assert!(s.max_speed() < 0.01, "seed {seed}: {}", s.max_speed());
        // Every link is in contact with the table (the narrow phase says so).
        let f = t.frame(&s);
        let contacts = f.contacts.unwrap();
        for l in &t.names().links {
            assert!(
                contacts.contains(&[l.clone(), t.names().table.clone()]),
                "seed {seed}: {l} not on the table"
            );
        }
    }
    // Vigorous random strokes: the chain stays connected, the links stay on the table, flat.
    let mut rng = sim::rng::Rng::new(3);
    for seed in 0..3 {
        let mut s = t.reset(seed);
        for _ in 0..30 {
            let a: Vec<f64> = (0..4).map(|_| rng.uniform(-1.0, 1.0)).collect();
            t.step(&mut s, &a);
            let gap = max_gap(&s);
            assert!(gap < 0.01, "seed {seed}: joint gap {gap}");
            for p in s.link_positions() {
                assert!(
                    (p[2] - rope::RADIUS).abs() < 0.01,
                    "seed {seed}: z {}",
                    p[2]
                );
                assert!(p[0].abs() < 4.0 && p[1].abs() < 4.0, "off the table: {p:?}");
            }
        }
        assert!(
            s.max_speed() < 0.05,
            "seed {seed}: not settled {}",
            s.max_speed()
        );
    }
}

#[test]
fn frames_carry_the_parts_the_kernel_reads() {
    let t = task();
    let n = t.names().clone();
    let scene = t.scene();
    for l in &n.links {
        let e = &scene.entities[l];
        assert_eq!(e.kind, SceneKind::Object);
        assert_eq!(e.parent, Some(Some(n.rope.clone())));
    }
    for q in &n.goal_points {
        let e = &scene.entities[q];
        assert_eq!(e.kind, SceneKind::Site);
        assert_eq!(e.parent, Some(Some(n.goal.clone())));
    }
    let v3 = |p: [f64; 3]| Vector3::new(p[0], p[1], p[2]);
    for seed in 0..10 {
        let s = t.reset(seed);
        let f = t.frame(&s);
        let links: Vec<_> = n.links.iter().map(|l| v3(f.poses[l].pos)).collect();
        let goal: Vec<_> = n.goal_points.iter().map(|q| v3(f.poses[q].pos)).collect();
        assert_eq!(links.len(), rope::LINKS);
        // The goal is the reset shape moved rigidly: the same pairwise distances.
        for i in 0..rope::LINKS {
            for j in 0..rope::LINKS {
                let (a, b) = ((links[i] - links[j]).norm(), (goal[i] - goal[j]).norm());
                assert!((a - b).abs() < 1e-4, "seed {seed}: {a} vs {b}");
            }
        }
        // Rotated by at most 90 degrees: the end-to-end direction turns by [0, 90].
        let (d0, d1) = (
            links[rope::LINKS - 1] - links[0],
            goal[rope::LINKS - 1] - goal[0],
        );
        let turn = (d0.x * d1.y - d0.y * d1.x).atan2(d0.dot(&d1)).to_degrees();
        assert!(
            (-0.01..=90.01).contains(&turn),
            "seed {seed}: turned {turn}"
        );
        // The task's own planar Chamfer is the kernel's.
        let c = chamfer(&links, &goal);
        assert!((c - rope::chamfer2(&s.points(), s.goal())).abs() < 1e-9);
    }
}

#[test]
fn the_renderer_draws_rope_and_goal_deterministically() {
    let t = task();
    let mut s = t.reset(4);
    let draw = |s: &rope::RopeState| {
        let mut img = Image::observation();
        t.render(s, &mut img);
        img
    };
    let a = draw(&s);
    assert_eq!((a.width, a.height), (64, 64));
    assert!(a == draw(&t.reset(4)), "same state, different pixels");
    let count = |img: &Image, c: [u8; 3]| {
        (0..64)
            .flat_map(|r| (0..64).map(move |k| (k, r)))
            .filter(|&(k, r)| img.pixel(k, r) == c)
            .count()
    };
    assert!(count(&a, palette::AGENT) > 20, "rope not drawn");
    assert!(count(&a, palette::GOAL) > 10, "goal not drawn");
    let e = t.expert_act(&mut (), &s);
    t.step(&mut s, &e);
    assert!(draw(&s) != a, "a stroke changed nothing in the image");
}

#[test]
fn bad_actions_do_not_panic() {
    let (_, graph) = spec();
    let mut env = env_for_spec(&graph, EnvOptions::default()).unwrap();
    env.reset(1);
    for a in [
        vec![f64::NAN; 4],
        vec![f64::INFINITY, -1e300, 0.5],
        vec![],
        vec![1.0, 1.0, -1.0, -1.0, 7.0],
    ] {
        let f = env.step(&a);
        assert_eq!(f.action.as_ref().map(Vec::len), Some(4));
        assert!(env.proprio().iter().all(|x| x.is_finite()));
    }
}
