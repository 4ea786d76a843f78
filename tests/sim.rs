//! The simulated tasks (runtime/sim): scripted experts reach the spec's goal as the compiled
//! verifier judges it on the recorded log read back from disk; same seed, same bytes; physics
//! sanity; the renderer.

use evwm_logs::check::{CheckOptions, Checker};
use evwm_sim::policy::PolicyKind;
use evwm_sim::render::{palette, Image};
use evwm_sim::{self as sim, env_for_spec, Env, EnvOptions, GoalMode};
use evwm_tests::{record_mcap, temp_dir};
use std::path::Path;

fn spec(name: &str) -> (String, evwm_compiler::graph::Graph) {
    let path = evwm_tests::repo().join("specs/navigation").join(name);
    let text = std::fs::read_to_string(path).unwrap();
    let out = evwm_compiler::compile(&text, &evwm_tests::stdlib());
    (text, out.graph.expect("spec compiles"))
}

/// Record `seeds` episodes to disk and count those the verifier says satisfy the spec.
fn successes(
    file: &str,
    opts: EnvOptions,
    policy: PolicyKind,
    seeds: std::ops::Range<u64>,
    steps: usize,
) -> (usize, usize) {
    let (text, graph) = spec(file);
    let mut env = env_for_spec(&graph, opts).unwrap();
    let tmp =
        temp_dir(&format!("{file}-{}-{policy:?}", seeds.start).replace([' ', '{', '}', ':'], ""));
    let dir = tmp.path();
    let checker = Checker::new(&graph, &text, CheckOptions::default());
    let mut ok = 0;
    let n = seeds.clone().count();
    for seed in seeds {
        let bytes = record_mcap(env.as_mut(), policy, seed, steps, "spec.bddl", &text);
        let path = dir.join(format!("{seed}.mcap"));
        std::fs::write(&path, &bytes).unwrap();
        let report = checker.check_path(Path::new(&path), "log", &mut |_| {});
        assert!(report.error.is_none(), "{:?}", report.error);
        assert_eq!(report.frames, steps as u64 + 1);
        if report.satisfied() {
            ok += 1;
        }
    }
    eprintln!("{file} {policy:?}: {ok}/{n} satisfy the spec");
    (ok, n)
}

#[test]
fn pointmaze_expert_reaches_dataset_goals() {
    let (ok, n) = successes(
        "pointmaze_umaze.bddl",
        EnvOptions::default(),
        PolicyKind::Expert { noise: 0.1 },
        0..20,
        100,
    );
    assert!(ok * 10 >= n * 9, "{ok}/{n}");
}

#[test]
fn pointmaze_expert_reaches_random_state_goals() {
    let (ok, n) = successes(
        "pointmaze_umaze.bddl",
        EnvOptions {
            goal_mode: GoalMode::RandomState,
        },
        PolicyKind::Expert { noise: 0.1 },
        100..120,
        150,
    );
    assert!(ok * 10 >= n * 9, "{ok}/{n}");
}

#[test]
fn wall_expert_reaches_goals_in_the_other_room() {
    let (ok, n) = successes(
        "wall_single.bddl",
        EnvOptions::default(),
        PolicyKind::Expert { noise: 0.1 },
        0..20,
        60,
    );
    assert!(ok * 10 >= n * 9, "{ok}/{n}");
}

#[test]
fn wall_random_actions_rarely_succeed() {
    let (ok, n) = successes(
        "wall_single.bddl",
        EnvOptions::default(),
        PolicyKind::Random,
        0..10,
        50,
    );
    assert!(ok * 2 < n, "{ok}/{n}");
}

#[test]
fn same_seed_same_bytes() {
    for file in ["pointmaze_umaze.bddl", "wall_single.bddl"] {
        let (text, graph) = spec(file);
        for policy in [PolicyKind::Expert { noise: 0.2 }, PolicyKind::Random] {
            let mut a = env_for_spec(&graph, EnvOptions::default()).unwrap();
            let mut b = env_for_spec(&graph, EnvOptions::default()).unwrap();
            let x = record_mcap(a.as_mut(), policy, 7, 40, "spec.bddl", &text);
            // A different episode in between must not leak into the next one.
            let _ = record_mcap(b.as_mut(), policy, 8, 10, "spec.bddl", &text);
            let y = record_mcap(b.as_mut(), policy, 7, 40, "spec.bddl", &text);
            assert!(x == y, "{file} {policy:?}: logs differ");
            let z = record_mcap(b.as_mut(), policy, 9, 40, "spec.bddl", &text);
            assert!(x != z, "{file}: another seed, the same log");
        }
    }
}

#[test]
fn pointmaze_physics_stays_in_free_space() {
    use evwm_sim::pointmaze::PointMaze;
    let (_, graph) = spec("pointmaze_umaze.bddl");
    let names = sim::NavNames::from_graph(&graph, "maze").unwrap();
    let mut env = sim::Sim::new(PointMaze::new(names, GoalMode::RandomState));
    let mut touched = 0;
    for seed in 0..5 {
        env.reset(seed);
        let mut p = PolicyKind::Random.build();
        p.reset(seed);
        for _ in 0..200 {
            // Full force along a diagonal often pins the ball to a wall.
            let a = p.act(&mut env);
            let f = env.step(&[a[0].signum(), a[1]]);
            let s = env.proprio();
            assert!(
                evwm_sim::pointmaze::PIECES
                    .iter()
                    .any(|r| s[0] >= r[0] - 0.02
                        && s[0] <= r[2] + 0.02
                        && s[1] >= r[1] - 0.02
                        && s[1] <= r[3] + 0.02),
                "seed {seed}: left the maze at {s:?}"
            );
            // Inside the inner block means it passed through a wall.
            assert!(!(s[0] > 1.25 && s[0] < 2.35 && s[1] < 2.35), "{s:?}");
            // Clipped to ±5 before each step, then at most F/m·0.05 ≈ 1.19 more.
            assert!(s[2].abs() < 6.25 && s[3].abs() < 6.25, "{s:?}");
            touched += f.contacts.as_ref().map_or(0, |c| c.len());
        }
    }
    assert!(
        touched > 0,
        "rapier's narrow phase never reported a wall contact"
    );
}

#[test]
fn pointmaze_force_accelerates_the_ball() {
    use evwm_sim::pointmaze::PointMaze;
    use evwm_sim::Task;
    let (_, graph) = spec("pointmaze_umaze.bddl");
    let names = sim::NavNames::from_graph(&graph, "maze").unwrap();
    let task = PointMaze::new(names, GoalMode::RandomState);
    let mut s = task.reset(0);
    // Stop it first (max force against the velocity), then push +y from rest.
    for _ in 0..20 {
        let v = task.proprio(&s);
        task.step(
            &mut s,
            &[(-v[2]).clamp(-1.0, 1.0), (-v[3]).clamp(-1.0, 1.0)],
        );
    }
    let v0 = task.proprio(&s);
    task.step(&mut s, &[0.0, 1.0]);
    let v1 = task.proprio(&s);
    // a = F/m = 100 / 4.19 ≈ 23.9 m/s² for 0.05 s: Δv ≈ 1.19 (less damping); seed 0 starts
    // clear of the walls (seed 3 sits against one, where Δv is 0).
    let dv = v1[3] - v0[3];
    assert!((1.0..1.3).contains(&dv), "{v0:?} -> {v1:?}");
}

#[test]
fn renderer_is_deterministic_and_draws_the_scene() {
    for file in ["pointmaze_umaze.bddl", "wall_single.bddl"] {
        let (_, graph) = spec(file);
        let mut env = env_for_spec(&graph, EnvOptions::default()).unwrap();
        let f = env.reset(5);
        let (mut a, mut b) = (Image::observation(), Image::observation());
        env.render(&mut a);
        env.render(&mut b);
        assert_eq!((a.width, a.height, a.rgb.len()), (64, 64, 64 * 64 * 3));
        assert!(a == b);
        let count = |c: [u8; 3]| a.rgb.chunks_exact(3).filter(|p| *p == c).count();
        assert!(count(palette::AGENT) > 0, "{file}: no agent pixels");
        assert!(count(palette::WALL) > 100, "{file}: no walls");
        assert!(count(palette::FLOOR) > 100, "{file}: no floor");
        // The agent's pixel is where its pose is.
        let p = &f.poses["point_mass_1"].pos;
        let (x1, y1) = if file.starts_with("wall") {
            (65.0, 65.0)
        } else {
            (3.6, 3.6)
        };
        let col = (p[0] / x1 * 64.0) as usize;
        let row = ((y1 - p[1]) / y1 * 64.0) as usize;
        assert_eq!(a.pixel(col, row), palette::AGENT, "{file} at {p:?}");
        env.step(&[1.0, 1.0]);
        env.render(&mut b);
        assert!(a != b, "{file}: moving changed nothing");
        assert_eq!(&a.to_ppm()[..11], b"P6\n64 64\n25");
    }
}

/// A robosuite spec is the LIBERO-goal tabletop (tests/sim_tabletop.rs tests it); one whose
/// scene the tabletop does not have is refused with a reason.
#[test]
fn a_tabletop_spec_builds_the_tabletop() {
    let text = std::fs::read_to_string(
        evwm_tests::repo().join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
    )
    .unwrap();
    let g = evwm_compiler::compile(&text, &evwm_tests::stdlib())
        .graph
        .unwrap();
    let env = env_for_spec(&g, EnvOptions::default()).unwrap();
    assert_eq!(env.name(), "tabletop");
    assert_eq!(env.action_dim(), 7);
    let other = text.replace("flat_stove_1 - flat_stove", "flat_stove_1 - microwave");
    let g = evwm_compiler::compile(&other, &evwm_tests::stdlib())
        .graph
        .unwrap();
    let e = env_for_spec(&g, EnvOptions::default()).err().unwrap();
    assert!(e.0.contains("no fixture of category `microwave`"), "{e}");
}

#[test]
fn dataset_is_the_same_on_any_number_of_threads() {
    use evwm_sim::dataset::{collect, Collect};
    let (_, graph) = spec("pointmaze_umaze.bddl");
    let make = || env_for_spec(&graph, EnvOptions::default()).unwrap();
    let mut c = Collect {
        episodes: 6,
        steps: 20,
        seed: 11,
        policy: PolicyKind::Random,
        images: true,
        keep_images: true,
        jobs: 1,
    };
    let one = collect(&make, &c, false, &|_, _| {});
    c.jobs = 3;
    let three = collect(&make, &c, false, &|_, _| {});
    assert_eq!(one.proprio, three.proprio);
    assert_eq!(one.actions, three.actions);
    assert_eq!(one.images, three.images);
    assert_eq!(one.proprio.len(), 6 * 21 * 4);
    assert_eq!(one.actions.len(), 6 * 20 * 2);
    assert_eq!(one.images.as_ref().unwrap().len(), 6 * 21 * 64 * 64 * 3);
}

#[test]
fn streamed_observations_equal_the_in_memory_ones() {
    use evwm_sim::dataset::{collect, Collect, ObsFile};
    let (_, graph) = spec("wall_single.bddl");
    let make = || env_for_spec(&graph, EnvOptions::default()).unwrap();
    let mut c = Collect {
        episodes: 5,
        steps: 8,
        seed: 3,
        policy: PolicyKind::Expert { noise: 0.3 },
        images: true,
        keep_images: true,
        jobs: 2,
    };
    let held = collect(&make, &c, false, &|_, _| {});
    let tmp = temp_dir("obs");
    let dir = tmp.path();
    let path = dir.join("obs.u8");
    let obs = ObsFile::create(&path, 5, 8).unwrap();
    c.keep_images = false;
    let streamed = collect(&make, &c, false, &|i, r| obs.write(i, &r.images).unwrap());
    assert!(streamed.images.is_none());
    drop(obs);
    assert!(std::fs::read(&path).unwrap() == held.images.unwrap());
}

/// States that clone: for every task, an episode forked mid-way (`Env::fork`: the rapier sets,
/// the pipeline state and the expert's memory) and stepped with the same actions as the
/// original stays bit-identical to it for 200 steps.
#[test]
fn forked_episodes_stay_bit_identical_for_every_task() {
    let specs = [
        "specs/navigation/pointmaze_umaze.bddl",
        "specs/navigation/wall_single.bddl",
        "specs/rope/push_rope.bddl",
        "specs/libero_goal/open_the_top_drawer_and_put_the_bowl_inside.bddl",
    ];
    for file in specs {
        let text = std::fs::read_to_string(evwm_tests::repo().join(file)).unwrap();
        let g = evwm_compiler::compile(&text, &evwm_tests::stdlib())
            .graph
            .unwrap();
        let mut a = env_for_spec(&g, EnvOptions::default()).unwrap();
        a.reset(5);
        let mut p = PolicyKind::Expert { noise: 0.1 }.build();
        p.reset(11);
        for _ in 0..20 {
            let act = p.act(a.as_mut());
            a.step(&act);
        }
        let mut b = a.fork();
        let steps = if a.name() == "rope" { 60 } else { 200 };
        for k in 0..steps {
            // The expert's own actions (its plan and memory were forked too), plus noise.
            let act = p.act(a.as_mut());
            // The fork's expert memory advances in step (its action is the original's, noise-free).
            let _ = b.expert_action();
            let fa = a.step(&act);
            let fb = b.step(&act);
            assert!(
                serde_json::to_string(&fa).unwrap() == serde_json::to_string(&fb).unwrap(),
                "{file}: step {k}: the fork diverged"
            );
            assert_eq!(a.proprio(), b.proprio(), "{file}: step {k}");
        }
    }
}

/// Navigation goals as regions: PointMaze's goal a corridor of the maze, Wall-Single's the
/// other room, reached by waypoints through the free space.
#[test]
fn navigation_region_goals_are_reached() {
    for (file, steps) in [
        ("specs/goals/pointmaze_reach_the_left_corridor.bddl", 0),
        ("specs/goals/wall_reach_the_right_room.bddl", 0),
    ] {
        let text = std::fs::read_to_string(evwm_tests::repo().join(file)).unwrap();
        let g = evwm_compiler::compile(&text, &evwm_tests::stdlib())
            .graph
            .unwrap();
        let mut env = env_for_spec(&g, EnvOptions::default()).unwrap();
        assert!(env.plan(0).is_ok());
        let n = if steps == 0 {
            env.default_steps()
        } else {
            steps
        };
        let judge = evwm_verify::eval::Interpreter::new(&g, Some(&env.scene()));
        let mut ok = 0;
        for seed in 0..10 {
            let ep = sim::run_episode(
                env.as_mut(),
                PolicyKind::Expert { noise: 0.1 }.build().as_mut(),
                seed,
                n,
            );
            let e = judge.goal(
                &judge.state(ep.frames.last().unwrap()),
                evwm_stdlib::Profile::Libero,
            );
            ok += usize::from(e.truth == evwm_stdlib::Truth::True);
        }
        assert!(ok >= 9, "{file}: {ok}/10");
    }
}

/// `GoalMode::Region` (PointMaze, a region goal): every start lies outside the goal's region,
/// the goal marker inside it, and the expert still reaches the region; a marker goal and
/// Wall-Single refuse the mode.
#[test]
fn region_goal_mode_starts_outside_the_region() {
    let compile = |file: &str| {
        let text = std::fs::read_to_string(evwm_tests::repo().join(file)).unwrap();
        evwm_compiler::compile(&text, &evwm_tests::stdlib())
            .graph
            .unwrap()
    };
    let region = EnvOptions {
        goal_mode: GoalMode::Region,
    };
    let g = compile("specs/goals/pointmaze_reach_the_left_corridor.bddl");
    let mut env = env_for_spec(&g, region).unwrap();
    let judge = evwm_verify::eval::Interpreter::new(&g, Some(&env.scene()));
    let holds = |f: &evwm_stdlib::Frame| {
        judge
            .goal(&judge.state(f), evwm_stdlib::Profile::Libero)
            .truth
            == evwm_stdlib::Truth::True
    };
    let (mut reached, mut markers_inside) = (0, 0);
    let steps = env.default_steps();
    for seed in 0..30 {
        let ep = sim::run_episode(
            env.as_mut(),
            PolicyKind::Expert { noise: 0.1 }.build().as_mut(),
            seed,
            steps,
        );
        assert!(
            !holds(&ep.frames[0]),
            "seed {seed}: the start is inside the goal region"
        );
        // the marker (goal_1) inside the region's box x 0.5..1.1, y 0.5..3.1
        let m = ep.frames[0]
            .poses
            .get("goal_1")
            .expect("the goal marker")
            .pos;
        markers_inside += usize::from((0.5..=1.1).contains(&m[0]) && (0.5..=3.1).contains(&m[1]));
        reached += usize::from(holds(ep.frames.last().unwrap()));
    }
    assert_eq!(markers_inside, 30);
    assert!(reached >= 27, "{reached}/30");
    // the same seed without the mode may start inside the region: the mode is what moved it
    let mut plain = env_for_spec(&g, EnvOptions::default()).unwrap();
    let inside = (0..30).filter(|&s| holds(&plain.reset(s))).count();
    assert!(
        inside > 0,
        "no default start inside the region: the test shows nothing"
    );
    for file in [
        "specs/navigation/pointmaze_umaze.bddl",
        "specs/goals/wall_reach_the_right_room.bddl",
    ] {
        let e = env_for_spec(&compile(file), region).err().expect("refused");
        assert!(e.to_string().contains("goal mode `region`"), "{file}: {e}");
    }
}

/// `--perturb`: rate 0 is the plain expert, step for step; a positive rate replaces whole
/// bursts of [`sim::policy::BURST_STEPS`] actions by random ones, and the same seed repeats them.
#[test]
fn perturbation_bursts_replace_whole_runs_of_expert_actions() {
    let (_, graph) = spec("pointmaze_umaze.bddl");
    let mut env = env_for_spec(&graph, EnvOptions::default()).unwrap();
    let mut actions =
        |kind: PolicyKind| sim::run_episode(env.as_mut(), kind.build().as_mut(), 7, 200).actions;
    let plain = actions(PolicyKind::Expert { noise: 0.0 });
    let zero = actions(PolicyKind::Perturbed {
        noise: 0.0,
        burst_rate: 0.0,
    });
    assert_eq!(plain, zero);
    let kind = PolicyKind::Perturbed {
        noise: 0.0,
        burst_rate: 0.02,
    };
    let burst = actions(kind);
    assert_eq!(burst, actions(kind), "the same seed gives the same bursts");
    // the noiseless expert's PD actions, replayed on the perturbed episode's states, differ
    // from the recorded actions exactly in the bursts: runs of BURST_STEPS (the last may be cut)
    let mut e = env_for_spec(&graph, EnvOptions::default()).unwrap();
    e.reset(7);
    let mut random = Vec::new();
    for a in &burst {
        let x = e.expert_action();
        random.push(x != *a);
        e.step(a);
    }
    let mut runs = Vec::new();
    let mut k = 0;
    for (i, &r) in random.iter().enumerate() {
        if r {
            k += 1;
        }
        if (!r || i + 1 == random.len()) && k > 0 {
            runs.push((k, i + 1 == random.len() && r));
            k = 0;
        }
    }
    assert!(!runs.is_empty(), "no burst in 200 steps at rate 0.02");
    for (len, at_end) in runs {
        assert!(
            len % sim::policy::BURST_STEPS == 0 || at_end,
            "a burst of {len} steps"
        );
    }
}
