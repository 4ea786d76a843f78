//! The LIBERO-goal tabletop (runtime/sim/src/tabletop/): physics sanity (objects rest, closed
//! drawers stay closed, a released bottle falls, the gripper cannot pass through the cabinet),
//! the spec's `:init` atoms hold at reset as the compiled interpreter judges them, and seeds
//! decide everything.

use evwm_logs::check::{CheckOptions, Checker};
use evwm_logs::record::LogInfo;
use evwm_sim::policy::PolicyKind;
use evwm_sim::tabletop::{Held, Tabletop, TabletopSpec, TabletopState, EEF, POS_SCALE};
use evwm_sim::{self as sim, Env, Render, Scripted, Sim, Task};
use evwm_stdlib::{Profile, Truth};
use evwm_verify::eval::Interpreter;

const WINE_RACK: &str = "specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl";

fn spec(path: &str) -> (String, evwm_compiler::graph::Graph) {
    let text = std::fs::read_to_string(evwm_tests::repo().join(path)).unwrap();
    let out = evwm_compiler::compile(&text, &evwm_tests::stdlib());
    (text, out.graph.expect("spec compiles"))
}

fn task() -> (evwm_compiler::graph::Graph, Tabletop) {
    let (_, g) = spec(WINE_RACK);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).expect("a tabletop spec"));
    (g, t)
}

fn index(t: &Tabletop, name: &str) -> usize {
    t.spec()
        .objects
        .iter()
        .position(|o| o.name == name)
        .unwrap()
}

/// An action that moves the gripper towards `p` (open or closed fingers).
fn towards(s: &TabletopState, p: [f64; 3], close: bool) -> Vec<f64> {
    let e = s.eef().p;
    let mut a: Vec<f64> = (0..3)
        .map(|i| ((p[i] - e[i]) / POS_SCALE).clamp(-1.0, 1.0))
        .collect();
    a.extend([0.0, 0.0, 0.0, if close { 1.0 } else { -1.0 }]);
    a
}

/// As `towards`, turning the gripper to yaw π/2 (fingers closing along world x, clear of the
/// rack beside the bottle), as the experts grasp.
fn turned(s: &TabletopState, p: [f64; 3], close: bool) -> Vec<f64> {
    let mut a = towards(s, p, close);
    let q = s.eef().q;
    let yaw = 2.0 * q.k.atan2(q.w);
    a[5] = ((std::f64::consts::FRAC_PI_2 - yaw) / 0.5).clamp(-1.0, 1.0);
    a
}

/// Open and turned as [`turned`], over `p` (10 cm above it) and then down to it.
fn come_down_to(t: &Tabletop, s: &mut TabletopState, p: [f64; 3]) {
    for _ in 0..40 {
        let a = turned(s, [p[0], p[1], p[2] + 0.1], false);
        t.step(s, &a);
    }
    for _ in 0..30 {
        let a = turned(s, p, false);
        t.step(s, &a);
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn objects_rest_on_the_table_without_drifting() {
    let (_, t) = task();
    for seed in 0..3 {
        let mut s = t.reset(seed);
        let start: Vec<_> = (0..t.spec().objects.len()).map(|i| s.object(i)).collect();
        for _ in 0..100 {
            t.step(&mut s, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
        }
        for (i, o) in t.spec().objects.iter().enumerate() {
            let (a, b) = (start[i], s.object(i));
            assert!(
                dist(a.p, b.p) < 2e-3,
                "seed {seed}: {} drifted {:?} -> {:?}",
                o.name,
                a.p,
                b.p
            );
            let dot: f64 = a.q.coords.dot(&b.q.coords);
            assert!(dot.abs() > 0.9999, "seed {seed}: {} turned", o.name);
            assert!(a.p[2] > 0.89 && a.p[2] < 0.93, "{} at {:?}", o.name, a.p);
        }
        let f = t.frame(&s);
        let contacts = f.contacts.unwrap();
        for o in &t.spec().objects {
            let pair = [o.name.clone(), "main_table".to_string()];
            let mut sorted = pair.clone();
            sorted.sort();
            assert!(
                contacts.contains(&sorted),
                "{} not on the table: {contacts:?}",
                o.name
            );
        }
    }
}

#[test]
fn closed_drawers_stay_closed_and_the_knob_stays_off() {
    let (_, t) = task();
    let mut s = t.reset(4);
    let q0 = s.drawer_q();
    let k0 = s.knob_q();
    for q in q0 {
        assert!(q.abs() < 1e-3, "{q0:?}");
    }
    for _ in 0..100 {
        t.step(&mut s, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
    }
    let q1 = s.drawer_q();
    for k in 0..3 {
        assert!((q1[k] - q0[k]).abs() < 1e-3, "{q0:?} -> {q1:?}");
    }
    assert!((s.knob_q() - k0).abs() < 1e-3, "{k0} -> {}", s.knob_q());
}

/// Grasp the bottle by its neck, lift it 10 cm, open: it falls back to the table.
#[test]
fn a_grasped_bottle_lifts_and_a_released_bottle_falls() {
    let (_, t) = task();
    let b = index(&t, "wine_bottle_1");
    let mut s = t.reset(1);
    let base = s.object(b).p;
    let neck = [base[0], base[1], base[2] + 0.24];
    come_down_to(&t, &mut s, neck);
    assert!(dist(s.eef().p, neck) < 0.01, "{:?} vs {neck:?}", s.eef().p);
    for _ in 0..15 {
        let a = turned(&s, neck, true);
        t.step(&mut s, &a);
    }
    assert_eq!(
        s.grasped(),
        Some(b),
        "no grasp; fingers at {}",
        s.finger_gap()
    );
    let lift = [neck[0], neck[1], neck[2] + 0.1];
    for _ in 0..30 {
        let a = turned(&s, lift, true);
        t.step(&mut s, &a);
    }
    let up = s.object(b).p;
    assert!(up[2] > base[2] + 0.08, "not lifted: {base:?} -> {up:?}");
    let frame = t.frame(&s);
    let c = frame.contacts.unwrap();
    assert!(
        !c.contains(&["main_table".into(), "wine_bottle_1".into()]),
        "{c:?}"
    );
    // Release: the bottle falls.
    let mut zs = Vec::new();
    for _ in 0..20 {
        let a = turned(&s, lift, false);
        t.step(&mut s, &a);
        zs.push(s.object(b).p[2]);
    }
    assert_eq!(s.grasped(), None);
    assert!(zs[3] < up[2] - 0.01, "did not fall: {up:?} {zs:?}");
    assert!(s.object(b).p[2] < base[2] + 0.05, "{zs:?}");
}

/// A grasp off the object's centre: the finger that touches first stops there (it does not
/// press into the neck while the other comes up), the other closes until it touches too, and
/// the grasp holds. The fingers closing together, as they once did, pressed 15 mm into the
/// neck here.
#[test]
fn the_finger_that_touches_first_waits_for_the_other() {
    let (_, t) = task();
    let b = index(&t, "wine_bottle_1");
    let mut s = t.reset(1);
    let base = s.object(b).p;
    // 2 cm off the neck along the closing axis (world x at yaw π/2).
    let at = [base[0] + 0.02, base[1], base[2] + 0.24];
    come_down_to(&t, &mut s, at);
    let mut worst = 0.0f64;
    for _ in 0..20 {
        let a = turned(&s, at, true);
        t.step(&mut s, &a);
        worst = worst.max(s.physics.max_penetration().0);
    }
    assert_eq!(
        s.grasped(),
        Some(b),
        "no grasp; fingers at {}",
        s.finger_gap()
    );
    assert!(
        worst < 0.003,
        "the fingers pressed {worst:.4} m into the neck"
    );
    let moved = dist(s.object(b).p, base);
    assert!(
        moved < 0.01,
        "the first finger shoved the bottle {moved:.4} m"
    );
    // Both fingers on the neck's 14 mm radius: their mean distance from the axis is the
    // neck's radius, not the offset's.
    assert!(
        (s.finger_gap() - 0.014).abs() < 0.004,
        "half gap {} for a 14 mm neck",
        s.finger_gap()
    );
}

/// Closed fingers inside a bowl, pressed against its wall from inside, touch it with their
/// outer faces but hold nothing between them: no grasp, and lifting leaves the bowl on the
/// table (the hook that drags a bowl out from under a drawer must not lift it).
#[test]
fn closed_fingers_pressed_inside_a_bowl_do_not_grasp_it() {
    let (_, t) = task();
    let b = index(&t, "akita_black_bowl_1");
    let mut s = t.reset(1);
    let base = s.object(b).p;
    let above = [base[0], base[1], base[2] + 0.12];
    for _ in 0..40 {
        let a = towards(&s, above, true);
        t.step(&mut s, &a);
    }
    assert!(s.finger_gap() < 0.001, "fingers at {}", s.finger_gap());
    let inside = [base[0], base[1], base[2] + 0.022];
    for _ in 0..30 {
        let a = towards(&s, inside, true);
        t.step(&mut s, &a);
    }
    // Press towards +x, across the fingers (they close along the gripper's y): both fingers'
    // sides meet the wall.
    let press = [base[0] + 0.06, base[1], base[2] + 0.022];
    for _ in 0..20 {
        let a = towards(&s, press, true);
        t.step(&mut s, &a);
        assert_eq!(
            s.grasped(),
            None,
            "a grasp with fingers at {}",
            s.finger_gap()
        );
    }
    let pushed = s.object(b).p;
    assert!(
        pushed[0] > base[0] + 0.005,
        "the fingers did not press the wall: {base:?} -> {pushed:?}"
    );
    let lift = [s.eef().p[0], s.eef().p[1], base[2] + 0.15];
    for _ in 0..30 {
        let a = towards(&s, lift, true);
        t.step(&mut s, &a);
    }
    assert_eq!(s.grasped(), None);
    assert!(
        s.object(b).p[2] < base[2] + 0.01,
        "the bowl came up with the fingers: {:?}",
        s.object(b).p
    );
}

/// Driving the gripper into the cabinet's side: it stops at the wall.
#[test]
fn the_gripper_cannot_pass_through_the_cabinet() {
    let (_, t) = task();
    let mut s = t.reset(2);
    let f0 = t.frame(&s);
    let cab = f0.poses["wooden_cabinet_1"].pos;
    // Start beside the cabinet (+x side, away from the rack), at its middle height, then push
    // towards −x through it.
    let side = [cab[0] + 0.25, cab[1], cab[2] + 0.15];
    for _ in 0..40 {
        let a = towards(&s, [side[0], side[1], 1.3], false);
        t.step(&mut s, &a);
    }
    for _ in 0..40 {
        let a = towards(&s, side, false);
        t.step(&mut s, &a);
    }
    assert!(dist(s.eef().p, side) < 0.01, "{:?}", s.eef().p);
    let mut touched = false;
    let mut closest = f64::INFINITY;
    for _ in 0..80 {
        t.step(&mut s, &[-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]);
        let x = s.eef().p[0];
        closest = closest.min(x);
        // The shell's +x outer face is at cab.x + 0.1215 (yaw π). The gripper's origin lies
        // between its fingers (1 cm half-width, the palm 2 cm), so an origin within 5 mm of the
        // face would mean the fingers are at least 5 mm deep in the wall.
        let face = cab[0] + 0.1215;
        assert!(
            x > face + 0.005,
            "through the wall: x = {x}, face at {face}"
        );
        let c = t.frame(&s).contacts.unwrap();
        touched |= c.contains(&[EEF.to_string(), "wooden_cabinet_1".to_string()]);
    }
    assert!(
        closest < cab[0] + 0.1215 + 0.03,
        "never reached the wall: {closest}"
    );
    // Still pushing after 80 steps (4 s), it has not crept in.
    assert!(
        s.eef().p[0] > closest - 0.002,
        "{} after {closest}",
        s.eef().p[0]
    );
    assert!(touched, "the gripper never touched the cabinet");
}

#[test]
fn init_atoms_hold_at_reset() {
    let (g, t) = task();
    let scene = t.scene();
    let interp = Interpreter::new(&g, Some(&scene));
    for seed in 0..5 {
        let mut env = Sim::new(Tabletop::new(t.spec().clone()));
        let f = env.reset(seed);
        let st = interp.state(&f);
        for &n in &g.init {
            let e = interp.eval(&st, Profile::Libero, n);
            assert_eq!(
                e.truth,
                Truth::True,
                "seed {seed}: {} is {:?} (margin {})",
                g.node_text(n),
                e.truth,
                e.margin
            );
        }
        // Nothing is on the rack yet.
        assert_eq!(interp.goal(&st, Profile::Libero).truth, Truth::False);
    }
}

#[test]
fn the_scene_names_what_libero_names() {
    let (_, t) = task();
    let sc = t.scene();
    let cab = &sc.entities["wooden_cabinet_1"];
    assert_eq!(
        cab.joints.as_deref().unwrap(),
        [
            "wooden_cabinet_1_top_level",
            "wooden_cabinet_1_middle_level",
            "wooden_cabinet_1_bottom_level"
        ]
    );
    assert_eq!(
        sc.entities["flat_stove_1"].joints.as_deref().unwrap(),
        ["flat_stove_1_button"]
    );
    let top = &sc.entities["wine_rack_1_top_region"];
    assert_eq!(top.parent, Some(Some("wine_rack_1".to_string())));
    assert_eq!(top.half_extents, Some([0.10087, 0.022, 0.00251]));
    let s = t.reset(0);
    let f = t.frame(&s);
    // The rack's tilted region as LIBERO's (rack at yaw π): its rotation matrix.
    let rot = f.poses["wine_rack_1_top_region"].rot.unwrap();
    let want = [
        -1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749,
    ];
    for k in 0..9 {
        assert!((rot[k] - want[k]).abs() < 1e-3, "{rot:?}");
    }
    for j in [
        "wooden_cabinet_1_top_level",
        "wooden_cabinet_1_middle_level",
        "wooden_cabinet_1_bottom_level",
        "flat_stove_1_button",
    ] {
        assert!(f.joints.contains_key(j), "{j}");
    }
    for site in [
        "wooden_cabinet_1_top_region",
        "wooden_cabinet_1_top_side",
        "flat_stove_1_cook_region",
        "main_table_wine_bottle_region",
    ] {
        assert!(f.poses[site].rot.is_some(), "{site}");
    }
}

#[test]
fn same_seed_same_frames() {
    let (_, t) = task();
    let run = |seed| {
        let mut env = Sim::new(Tabletop::new(t.spec().clone()));
        let mut frames = vec![env.reset(seed)];
        for k in 0..20 {
            let x = ((k as f64) * 0.7).sin();
            frames.push(env.step(&[x, -x, 0.5 * x, 0.1, 0.0, -0.1, x]));
        }
        serde_json::to_string(&frames).unwrap()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

/// Record `seeds` episodes of `policy`, write each MCAP log to disk, and count those the
/// compiled verifier (the log checker) says satisfy the spec.
fn successes(
    path: &str,
    policy: PolicyKind,
    seeds: std::ops::Range<u64>,
    steps: usize,
) -> (usize, Vec<u64>) {
    let (text, g) = spec(path);
    let stem = std::path::Path::new(path)
        .file_stem()
        .unwrap()
        .to_string_lossy();
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let mut env = Sim::new(t);
    let steps = if steps == 0 {
        env.default_steps()
    } else {
        steps
    };
    let tmp = evwm_tests::temp_dir("sim-tabletop");
    let dir = tmp.path();
    let checker = Checker::new(&g, &text, CheckOptions::default());
    let mut ok = 0;
    let mut failed = Vec::new();
    for seed in seeds {
        let mut p = policy.build();
        let ep = sim::run_episode(&mut env, p.as_mut(), seed, steps);
        let info = LogInfo {
            task: Some(stem.to_string()),
            source: Some("evwm sim_tabletop test".into()),
            spec: Some(("spec.bddl".into(), text.clone())),
        };
        let path =
            dir.join(format!("{stem}-{seed}-{policy:?}.mcap").replace([' ', '{', '}', ':'], ""));
        let file = std::fs::File::create(&path).unwrap();
        evwm_logs::record::write_episode(
            std::io::BufWriter::new(file),
            &info,
            &ep.scene,
            &ep.frames,
        )
        .unwrap();
        let report = checker.check_path(&path, "log", &mut |_| {});
        assert!(report.error.is_none(), "{:?}", report.error);
        assert_eq!(report.frames, steps as u64 + 1);
        if report.satisfied() {
            ok += 1;
        } else {
            failed.push(seed);
        }
    }
    (ok, failed)
}

/// The wine-rack expert (action noise 0.1) puts the bottle on the rack's tilted top region,
/// judged by the compiled goal on the recorded log read back from disk.
#[test]
fn the_wine_rack_expert_reaches_the_goal() {
    let (ok, failed) = successes(WINE_RACK, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
}

#[test]
fn random_actions_do_not_put_the_bottle_on_the_rack() {
    let (ok, _) = successes(WINE_RACK, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

const CABINET_TOP: &str = "specs/libero_goal/put_the_wine_bottle_on_top_of_the_cabinet.bddl";

/// The same expert, placing the bottle upright on the cabinet's top side.
#[test]
fn the_cabinet_top_expert_reaches_the_goal() {
    let (ok, failed) = successes(CABINET_TOP, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(CABINET_TOP, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

const BOWL_PLATE: &str = "specs/libero_goal/put_the_bowl_on_the_plate.bddl";

/// The bowl expert: grasp the bowl's wall, carry it over the plate and set it down on it
/// (LIBERO's On to an object: above it, in contact, centres within 3 cm).
#[test]
fn the_bowl_on_the_plate_expert_reaches_the_goal() {
    let (ok, failed) = successes(BOWL_PLATE, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(BOWL_PLATE, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

const BOWL_STOVE: &str = "specs/libero_goal/put_the_bowl_on_the_stove.bddl";

/// The same bowl expert, setting the bowl down on the stove's cook region (LIBERO's On to a
/// site: inside its box, up to 10 cm above it, touching the stove).
#[test]
fn the_bowl_on_the_stove_expert_reaches_the_goal() {
    let (ok, failed) = successes(BOWL_STOVE, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(BOWL_STOVE, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

const BOWL_CABINET: &str = "specs/libero_goal/put_the_bowl_on_top_of_the_cabinet.bddl";

/// The same bowl expert, carrying the bowl higher and setting it down on the cabinet's top side.
#[test]
fn the_bowl_on_the_cabinet_expert_reaches_the_goal() {
    let (ok, failed) = successes(BOWL_CABINET, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(BOWL_CABINET, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

const CHEESE_BOWL: &str = "specs/libero_goal/put_the_cream_cheese_in_the_bowl.bddl";

/// The same expert, grasping the cream cheese across its width and setting it in the bowl
/// (LIBERO's goal is `(On cream_cheese_1 akita_black_bowl_1)`).
#[test]
fn the_cream_cheese_in_the_bowl_expert_reaches_the_goal() {
    let (ok, failed) = successes(CHEESE_BOWL, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(CHEESE_BOWL, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

/// Grasp the top drawer's handle (gripper turned 90° so the fingers close on the handle's
/// ends; the grasp constraint then holds the drawer) and pull: the drawer slides out past LIBERO's open threshold (q < −0.14), the other
/// drawers stay closed, and the drawer region rides with it.
#[test]
fn the_gripper_pulls_a_drawer_open() {
    let (_, t) = task();
    let mut s = t.reset(3);
    let f0 = t.frame(&s);
    let cab = f0.poses["wooden_cabinet_1"].pos;
    let region0 = f0.poses["wooden_cabinet_1_top_region"].pos;
    // The handle of the top drawer, in the world (cabinet at yaw π: its front faces +y).
    let handle = [cab[0] - 0.0035, cab[1] + 0.097, cab[2] + 0.18563];
    let act = |s: &TabletopState, p: [f64; 3], close: bool| {
        let mut a = towards(s, p, close);
        let q = s.eef().q;
        let yaw = 2.0 * q.k.atan2(q.w);
        a[5] = ((std::f64::consts::FRAC_PI_2 - yaw) / 0.5).clamp(-1.0, 1.0);
        a
    };
    let front = [handle[0], handle[1] + 0.08, handle[2] + 0.1];
    for _ in 0..40 {
        let a = act(&s, front, false);
        t.step(&mut s, &a);
    }
    for target in [[handle[0], handle[1] + 0.08, handle[2]], handle] {
        for _ in 0..30 {
            let a = act(&s, target, false);
            t.step(&mut s, &a);
        }
    }
    assert!(
        dist(s.eef().p, handle) < 0.01,
        "{:?} vs {handle:?}",
        s.eef().p
    );
    for _ in 0..10 {
        let a = act(&s, handle, true);
        t.step(&mut s, &a);
    }
    assert!(s.grasped().is_none(), "the handle is not an object");
    assert_eq!(
        s.held(),
        Some(Held::Drawer(2)),
        "the grasp holds the top drawer"
    );
    assert!(s.finger_gap() < 0.045, "fingers did not close");
    let out = [handle[0], handle[1] + 0.17, handle[2]];
    for _ in 0..60 {
        let a = act(&s, out, true);
        t.step(&mut s, &a);
    }
    let q = s.drawer_q();
    assert!(q[2] < -0.14, "top drawer at {q:?}");
    assert!(q[0].abs() < 2e-3 && q[1].abs() < 2e-3, "{q:?}");
    let region = t.frame(&s).poses["wooden_cabinet_1_top_region"].pos;
    assert!(
        (region[1] - region0[1] + q[2]).abs() < 2e-3,
        "{region0:?} -> {region:?}"
    );
}

/// The same seed gives a byte-identical MCAP log (expert with noise: the task's and the
/// policy's streams both follow from the seed).
#[test]
fn same_seed_same_log_bytes() {
    let (text, g) = spec(WINE_RACK);
    let record = |seed| {
        let mut env = Sim::new(Tabletop::new(TabletopSpec::from_graph(&g).unwrap()));
        let mut p = PolicyKind::Expert { noise: 0.1 }.build();
        let ep = sim::run_episode(&mut env, p.as_mut(), seed, 60);
        let info = LogInfo {
            task: Some("t".into()),
            source: Some("s".into()),
            spec: Some(("spec.bddl".into(), text.clone())),
        };
        evwm_logs::record::write_episode(
            std::io::Cursor::new(Vec::new()),
            &info,
            &ep.scene,
            &ep.frames,
        )
        .unwrap()
        .into_inner()
    };
    assert_eq!(record(5), record(5));
    assert_ne!(record(5), record(6));
}

const MIDDLE_DRAWER: &str = "specs/libero_goal/open_the_middle_drawer_of_the_cabinet.bddl";
const TOP_DRAWER_BOWL: &str = "specs/libero_goal/open_the_top_drawer_and_put_the_bowl_inside.bddl";
const STOVE_ON: &str = "specs/libero_goal/turn_on_the_stove.bddl";
const PLATE_PUSH: &str = "specs/libero_goal/push_the_plate_to_the_front_of_the_stove.bddl";

/// The drawer expert grasps the middle drawer's handle (the grasp constraint holds the drawer,
/// not an object) and pulls it past LIBERO's open threshold; random actions do not open it.
#[test]
fn the_middle_drawer_expert_opens_it() {
    let (ok, failed) = successes(MIDDLE_DRAWER, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(MIDDLE_DRAWER, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

/// Open the top drawer, then take the bowl from under it (the open drawer covers where the
/// bowl stands) and set it inside: LIBERO's `(In bowl top_region)` on the recorded log.
#[test]
fn the_top_drawer_expert_puts_the_bowl_inside() {
    let (ok, failed) = successes(
        TOP_DRAWER_BOWL,
        PolicyKind::Expert { noise: 0.1 },
        0..10,
        150,
    );
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(TOP_DRAWER_BOWL, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

/// The stove expert closes on the knob and turns it past LIBERO's turn-on test (q ≥ 0.5).
#[test]
fn the_stove_expert_turns_the_knob_on() {
    let (ok, failed) = successes(STOVE_ON, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(STOVE_ON, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

/// The pushing expert moves the plate into the zone in front of the stove without lifting it:
/// the plate's height stays on the table all episode.
#[test]
fn the_push_expert_pushes_the_plate_to_the_stove_front() {
    let (ok, failed) = successes(PLATE_PUSH, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(PLATE_PUSH, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
    let (_, g) = spec(PLATE_PUSH);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let plate = index(&t, "plate_1");
    let mut s = t.reset(4);
    let mut e = t.expert(&s, 4);
    let z0 = s.object(plate).p[2];
    for _ in 0..150 {
        let a = t.expert_act(&mut e, &s);
        t.step(&mut s, &a);
        assert!(
            (s.object(plate).p[2] - z0).abs() < 0.005,
            "the plate left the table"
        );
        assert_eq!(s.grasped(), None, "pushing never grasps");
    }
}

const PLATE_CABINET: &str = "specs/goals/put_the_plate_on_top_of_the_cabinet.bddl";

/// The plate (14 cm across, wider than the gripper's 9 cm opening) onto the cabinet's top:
/// the plan pushes it out over the table's edge, then lifts it by its rim. Run on a clone,
/// the push ends with the plate overhanging the edge, resting level on the table, never
/// grasped; the lift holds it (the grasp constraint) well clear of the table and ends with it
/// let go on the cabinet's top as the verifier judges (LIBERO's On for a fixture's site: the
/// centre inside the site's box, touching the cabinet); the original state is untouched.
#[test]
fn the_plate_is_pushed_over_the_edge_then_lifted_by_its_rim_onto_the_cabinet() {
    use evwm_sim::tabletop::{TABLE_HALF, TABLE_TOP};
    let (_, g) = spec(PLATE_CABINET);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let plan = t.plan(5).unwrap();
    assert_eq!(
        skills(&plan),
        [
            "push(plate_1 -> an overhang off the table's edge)",
            "pick_place(plate_1 -> wooden_cabinet_1_top_side)"
        ],
        "{}",
        plan.explain()
    );
    assert!(
        plan.steps[1]
            .pre
            .iter()
            .any(|p| p == "(not (on plate_1 wooden_cabinet_1_top_side))"),
        "the lift waits for the push: {}",
        plan.explain()
    );
    let plate = index(&t, "plate_1");
    let judge = Interpreter::new(&g, Some(&t.scene()));
    let on_top = |s: &TabletopState| {
        judge
            .atom_text(
                &judge.state(&t.frame(s)),
                Profile::Libero,
                "(on plate_1 wooden_cabinet_1_top_side)",
            )
            .unwrap()
            .truth
    };
    let s = t.reset(5);
    let mut c = s.clone();
    let mut e = t.expert(&c, 5);
    let mut k = 0;
    while t.skill(&e).as_deref() != Some("pick_place(plate_1 -> wooden_cabinet_1_top_side)") {
        assert!(k < 150, "the push did not end");
        let a = t.expert_act(&mut e, &c);
        t.step(&mut c, &a);
        k += 1;
        assert_eq!(c.grasped(), None, "pushing never grasps");
    }
    let p = c.object(plate).p;
    let overhang = (p[0].abs() + 0.07 - TABLE_HALF[0]).max(p[1].abs() + 0.07 - TABLE_HALF[1]);
    assert!(
        overhang > 0.026 && overhang < 0.07,
        "after the push the rim overhangs the edge by {overhang:.3} (centre {p:?})"
    );
    assert!(
        (p[2] - (TABLE_TOP + 0.008)).abs() < 0.003,
        "the plate rests on the table"
    );
    let mut lifted = f64::NEG_INFINITY;
    for _ in k..t.default_steps() {
        let a = t.expert_act(&mut e, &c);
        t.step(&mut c, &a);
        if c.grasped() == Some(plate) {
            lifted = lifted.max(c.object(plate).p[2]);
        }
    }
    assert!(
        lifted > TABLE_TOP + 0.2,
        "held by its rim, the plate rose to {lifted:.3}"
    );
    assert_eq!(
        on_top(&c),
        Truth::True,
        "the lift's postcondition on the clone"
    );
    assert_eq!(c.grasped(), None, "let go");
    assert_eq!(on_top(&s), Truth::False, "the original is untouched");
    assert_eq!(t.frame(&s), t.frame(&t.reset(5)));
}

/// The same plan over seeds, judged by the compiled goal on the recorded logs; random
/// actions never do it.
#[test]
fn the_plate_on_the_cabinet_plan_reaches_the_goal() {
    let (ok, failed) = successes(PLATE_CABINET, PolicyKind::Expert { noise: 0.1 }, 0..10, 0);
    assert!(ok >= 9, "{ok}/10 (failed seeds {failed:?})");
    let (ok, _) = successes(PLATE_CABINET, PolicyKind::Random, 0..3, 150);
    assert_eq!(ok, 0);
}

/// The tabletop renders two views; the front one (robot side, −y to the right, z up) is
/// deterministic, differs from the top-down one, and shows what moves: the gripper rising moves
/// its pixels up, a drawer pulled out changes the pixels in front of the cabinet.
#[test]
fn the_front_view_shows_the_gripper_and_the_drawers() {
    use evwm_sim::render::{palette, Image};
    let (_, t) = task();
    assert_eq!(t.views(), &["top", "front"]);
    let mut s = t.reset(2);
    let draw = |s: &TabletopState, view: usize| {
        let mut img = Image::observation();
        t.render_view(s, view, &mut img);
        img
    };
    let front = draw(&s, 1);
    assert_eq!(front, draw(&s, 1), "deterministic");
    assert_ne!(front, draw(&s, 0), "not the top view");
    let agent_row = |img: &Image| -> f64 {
        let mut rows = Vec::new();
        for r in 0..img.height {
            for c in 0..img.width {
                if img.pixel(c, r) == palette::AGENT {
                    rows.push(r as f64);
                }
            }
        }
        assert!(!rows.is_empty(), "the gripper is in view");
        rows.iter().sum::<f64>() / rows.len() as f64
    };
    let before = agent_row(&front);
    let up = [s.eef().p[0], s.eef().p[1], s.eef().p[2] + 0.15];
    for _ in 0..15 {
        let a = towards(&s, up, false);
        t.step(&mut s, &a);
    }
    let after = agent_row(&draw(&s, 1));
    assert!(after < before - 5.0, "gripper row {before} -> {after}");

    // The middle drawer, pulled out by its expert: the front view changes.
    let (_, g) = spec(MIDDLE_DRAWER);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let mut s = t.reset(0);
    let mut img0 = Image::observation();
    t.render_view(&s, 1, &mut img0);
    let mut e = t.expert(&s, 0);
    for _ in 0..60 {
        let a = t.expert_act(&mut e, &s);
        t.step(&mut s, &a);
    }
    assert!(s.drawer_q()[1] < -0.14);
    let mut img1 = Image::observation();
    t.render_view(&s, 1, &mut img1);
    let changed = img0
        .rgb
        .chunks(3)
        .zip(img1.rgb.chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    assert!(changed > 40, "{changed} pixels changed");
}

/// What the goals of the stove and of the cheese in the bowl need is in the images: a lit
/// burner shows a flame in both views (none while the knob is off; LIBERO's stove shows one),
/// and the top view draws objects from the lowest up, so the cheese lying in the bowl is drawn
/// over the bowl, not hidden under it.
#[test]
fn the_images_show_a_lit_stove_and_the_cheese_in_the_bowl() {
    use evwm_sim::render::{palette, Image};
    let count = |t: &Tabletop, s: &TabletopState, view: usize, c: [u8; 3]| {
        let mut img = Image::observation();
        t.render_view(s, view, &mut img);
        img.rgb.chunks(3).filter(|p| *p == c).count()
    };
    let (_, g) = spec(STOVE_ON);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let mut s = t.reset(1);
    assert!(s.flame_centre().is_none());
    assert_eq!(
        (
            count(&t, &s, 0, palette::FLAME),
            count(&t, &s, 1, palette::FLAME)
        ),
        (0, 0)
    );
    let mut e = t.expert(&s, 1);
    for _ in 0..t.default_steps() {
        let a = t.expert_act(&mut e, &s);
        t.step(&mut s, &a);
    }
    assert!(s.knob_q() >= 0.5, "the expert turned the knob on");
    assert!(count(&t, &s, 0, palette::FLAME) > 10, "no flame from above");
    assert!(
        count(&t, &s, 1, palette::FLAME) > 5,
        "no flame from the front"
    );

    let (_, g) = spec(CHEESE_BOWL);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let cheese = index(&t, "cream_cheese_1");
    let colour = {
        // the cheese's colour: the pixels that appear where it stands at reset
        let s = t.reset(2);
        let mut img = Image::observation();
        t.render_view(&s, 0, &mut img);
        let p = s.object(cheese).p;
        let (c, r) = img_pixel(p[0], p[1]);
        img.pixel(c, r)
    };
    let mut s = t.reset(2);
    let before = count(&t, &s, 0, colour);
    let mut e = t.expert(&s, 2);
    for _ in 0..t.default_steps() {
        let a = t.expert_act(&mut e, &s);
        t.step(&mut s, &a);
    }
    let after = count(&t, &s, 0, colour);
    // (the gripper, drawn last, still covers part of it after the release)
    assert!(
        before > 0 && after > 0,
        "the cheese in the bowl: {before} -> {after} pixels"
    );
}

/// The top view's pixel (column, row) of world (x, y): the view spans x, y ∈ [−0.5, 0.3].
fn img_pixel(x: f64, y: f64) -> (usize, usize) {
    let n = evwm_sim::render::SIZE as f64;
    let c = ((x + 0.5) / 0.8 * n).clamp(0.0, n - 1.0) as usize;
    let r = ((0.3 - y) / 0.8 * n).clamp(0.0, n - 1.0) as usize;
    (c, r)
}

/// `--images` datasets of the tabletop hold both views, the front one in `obs_front.u8`,
/// the same whether held in memory or streamed by episode.
#[test]
fn tabletop_datasets_hold_both_views() {
    use evwm_sim::dataset::{collect, Collect, ObsFile};
    let (_, g) = spec(STOVE_ON);
    let spec = TabletopSpec::from_graph(&g).unwrap();
    let make = || -> Box<dyn Env> { Box::new(Sim::new(Tabletop::new(spec.clone()))) };
    let mut c = Collect {
        episodes: 2,
        steps: 6,
        seed: 1,
        policy: PolicyKind::Expert { noise: 0.1 },
        images: true,
        keep_images: true,
        jobs: 2,
    };
    let held = collect(&make, &c, false, &|_, _| {});
    assert_eq!(held.views, ["top", "front"]);
    let per = 2 * 7 * 64 * 64 * 3;
    assert_eq!(held.images.as_ref().unwrap().len(), per);
    assert_eq!(held.view_images.len(), 1);
    assert_eq!(held.view_images[0].len(), per);
    assert_ne!(held.images.as_ref().unwrap(), &held.view_images[0]);
    let tmp = evwm_tests::temp_dir("tabletop-views");
    let dir = tmp.path();
    let obs = ObsFile::create(&dir.join("obs_front.u8"), 2, 6).unwrap();
    c.keep_images = false;
    collect(&make, &c, false, &|i, r| obs.write(i, &r.views[0]).unwrap());
    drop(obs);
    assert!(std::fs::read(dir.join("obs_front.u8")).unwrap() == held.view_images[0]);
    held.write(&dir, "expert", true).unwrap();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(doc["views"][1]["file"], "obs_front.u8");
}

// ---- skills and the goal compiler (runtime/sim/src/tabletop/skills.rs) ----

/// A libero_goal scene with another goal (the push spec declares every zone).
fn with_goal(goal: &str, init_extra: &str) -> (String, evwm_compiler::graph::Graph) {
    let text = std::fs::read_to_string(evwm_tests::repo().join(PLATE_PUSH)).unwrap();
    let text = text
        .replace("(And (On plate_1 main_table_stove_front_region))", goal)
        .replace(
            "    (On wine_rack_1 main_table_wine_rack_region))",
            &format!("    (On wine_rack_1 main_table_wine_rack_region){init_extra})"),
        );
    let out = evwm_compiler::compile(&text, &evwm_tests::stdlib());
    (text, out.graph.expect("spec compiles"))
}

fn plan_of(goal: &str, init_extra: &str) -> Result<sim::plan::Plan, sim::plan::PlanError> {
    let (_, g) = with_goal(goal, init_extra);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    t.plan(0)
}

fn skills(p: &sim::plan::Plan) -> Vec<String> {
    p.steps.iter().map(|s| s.skill.clone()).collect()
}

/// Multi-atom goals are ordered by preconditions: the support before the supported, the
/// drawer open before the bowl goes in, the lower drawer before the one above it.
#[test]
fn plans_order_skills_by_their_preconditions() {
    let p = plan_of(
        "(And (On cream_cheese_1 akita_black_bowl_1) (On akita_black_bowl_1 plate_1))",
        "",
    )
    .unwrap();
    assert_eq!(
        skills(&p),
        [
            "pick_place(akita_black_bowl_1 -> plate_1)",
            "pick_place(cream_cheese_1 -> akita_black_bowl_1)"
        ]
    );
    // The bowl stands where the middle drawer, pulled out, hangs over it too low for the palm
    // to slide in under it, and where the bottom drawer's front would push it: it is first set
    // down clear of the drawer. The top drawer passes over it and the palm slides in under
    // that drawer's tray: no extra step.
    for (level, clear) in [("middle", true), ("bottom", true), ("top", false)] {
        let p = plan_of(
            &format!("(In akita_black_bowl_1 wooden_cabinet_1_{level}_region)"),
            "",
        )
        .unwrap();
        let mut want = vec![
            format!("open_drawer(wooden_cabinet_1_{level})"),
            format!("pick_place(akita_black_bowl_1 -> wooden_cabinet_1_{level}_drawer)"),
        ];
        if clear {
            want.insert(
                0,
                format!(
                    "pick_place(akita_black_bowl_1 -> a table point clear of wooden_cabinet_1_{level}_drawer)"
                ),
            );
        }
        assert_eq!(skills(&p), want, "{}", p.explain());
    }
    // A bystander too: the cheese goes into the bottom drawer, and the bowl, standing where
    // that drawer's front would shove it, is first set down clear of it. The middle drawer
    // passes over the bowl (its tray's bottom is above the bowl's rim): no extra step.
    let p = plan_of("(In cream_cheese_1 wooden_cabinet_1_bottom_region)", "").unwrap();
    assert_eq!(
        skills(&p),
        [
            "pick_place(akita_black_bowl_1 -> a table point clear of wooden_cabinet_1_bottom_drawer)",
            "open_drawer(wooden_cabinet_1_bottom)",
            "pick_place(cream_cheese_1 -> wooden_cabinet_1_bottom_drawer)"
        ],
        "{}",
        p.explain()
    );
    let p = plan_of("(Open wooden_cabinet_1_middle_region)", "").unwrap();
    assert_eq!(skills(&p), ["open_drawer(wooden_cabinet_1_middle)"]);
    let p = plan_of(
        "(And (Open wooden_cabinet_1_top_region) (Open wooden_cabinet_1_middle_region))",
        "",
    )
    .unwrap();
    assert_eq!(
        skills(&p),
        [
            "open_drawer(wooden_cabinet_1_middle)",
            "open_drawer(wooden_cabinet_1_top)"
        ]
    );
    // A precondition false at the start gets its own skill: the top drawer starts open and
    // hangs over the middle one.
    let p = plan_of(
        "(In akita_black_bowl_1 wooden_cabinet_1_middle_region)",
        "\n    (Open wooden_cabinet_1_top_region)",
    )
    .unwrap();
    assert_eq!(
        skills(&p)[0],
        "close_drawer(wooden_cabinet_1_top)",
        "{}",
        p.explain()
    );
    assert!(
        p.steps_needed() > 300,
        "three skills get the steps they need"
    );
}

/// Goals no skill plan reaches are refused before running, naming the atom and the reason.
#[test]
fn unplannable_goals_are_refused_with_the_atom_and_the_reason() {
    let cases = [
        ("(On plate_1 flat_stove_1_cook_region)", "(on plate_1 flat_stove_1_cook_region)", "lifted by its rim"),
        ("(On plate_1 akita_black_bowl_1)", "(on plate_1 akita_black_bowl_1)", "no skill sets it on"),
        (
            "(And (On akita_black_bowl_1 plate_1) (Not (On akita_black_bowl_1 plate_1)))",
            "(on akita_black_bowl_1 plate_1)",
            "contradictory",
        ),
        (
            "(And (Open wooden_cabinet_1_top_region) (Close wooden_cabinet_1_top_region))",
            "(open wooden_cabinet_1_top_region)",
            "contradictory",
        ),
        (
            "(And (On akita_black_bowl_1 flat_stove_1_cook_region) (On akita_black_bowl_1 wooden_cabinet_1_top_side))",
            "(on akita_black_bowl_1 flat_stove_1_cook_region)",
            "one object, two places",
        ),
        ("(Up akita_black_bowl_1)", "(up akita_black_bowl_1)", "no skill achieves `up`"),
        ("(On akita_black_bowl_1 wine_rack_1_top_region)", "(on akita_black_bowl_1 wine_rack_1_top_region)", "only the wine bottle"),
    ];
    for (goal, atom, why) in cases {
        let e = plan_of(goal, "").expect_err(goal);
        assert_eq!(e.atom, atom, "{goal}: {e}");
        assert!(e.reason.contains(why), "{goal}: {e}");
    }
}

/// A `Not` goal whose atom holds at reset gets a plan that undoes it (and reaches it); one
/// already satisfied gets the empty plan and stays satisfied.
#[test]
fn not_goals_true_at_reset_are_undone_and_satisfied_ones_need_nothing() {
    let p = plan_of("(Not (On plate_1 main_table_plate_region))", "").unwrap();
    assert_eq!(skills(&p), ["push(plate_1 -> a free table point)"]);
    let p = plan_of("(Not (On plate_1 main_table_stove_front_region))", "").unwrap();
    assert!(
        p.steps.is_empty() && p.satisfied.len() == 1,
        "{}",
        p.explain()
    );
    for goal in [
        "(Not (On plate_1 main_table_plate_region))",
        "(Not (On plate_1 main_table_stove_front_region))",
    ] {
        let (text, g) = with_goal(goal, "");
        let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
        let mut env = Sim::new(t);
        let steps = env.default_steps();
        let ep = sim::run_episode(
            &mut env,
            PolicyKind::Expert { noise: 0.1 }.build().as_mut(),
            1,
            steps,
        );
        let judge = Interpreter::new(&g, Some(&ep.scene));
        let last = judge.goal(&judge.state(ep.frames.last().unwrap()), Profile::Libero);
        assert_eq!(last.truth, Truth::True, "{goal}: {last:?} {}", text.len());
    }
}

/// Skill pre/postconditions judged on cloned states: the bowl-in-drawer skill's
/// precondition (the drawer open) is false at reset; the drawer skill, run on a clone, makes
/// its postcondition true there while the original is untouched.
#[test]
fn skill_conditions_on_cloned_states() {
    let (_, g) = with_goal("(In akita_black_bowl_1 wooden_cabinet_1_top_region)", "");
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let s = t.reset(2);
    let plan = t.plan(2).unwrap();
    assert!(
        plan.steps[1]
            .pre
            .iter()
            .any(|p| p == "(open wooden_cabinet_1_top_region)"),
        "{}",
        plan.explain()
    );
    let judge = Interpreter::new(&g, Some(&t.scene()));
    let open = |s: &TabletopState| {
        judge
            .atom_text(
                &judge.state(&t.frame(s)),
                Profile::Libero,
                "(open wooden_cabinet_1_top_region)",
            )
            .unwrap()
            .truth
    };
    assert_eq!(open(&s), Truth::False);
    let mut c = s.clone();
    let mut e = t.expert(&c, 7);
    for _ in 0..110 {
        let a = t.expert_act(&mut e, &c);
        t.step(&mut c, &a);
    }
    assert_eq!(
        open(&c),
        Truth::True,
        "the drawer skill's postcondition on the clone"
    );
    assert_eq!(open(&s), Truth::False, "the original is untouched");
    assert_eq!(t.frame(&s), t.frame(&t.reset(2)));
}

/// Every skill leaves the world physically sane: over whole plans (pick-and-place of each
/// object kind, drawers, the knob, pushes off a region, to a zone beside the cream cheese and
/// out over the table's edge, the bowl set on the plate), no contact penetrates deeper than
/// 5 mm and no object goes through the table. Each goal's noise-free plan from seed 3's
/// start; then as `evwm run` runs the expert (its memory and noise seeded from the episode's
/// seed): noise-free over seeds 0..10, and with the expert's default noise (0.1) over seeds
/// 0..10 for the goals the survey (`penetration_survey`, seeds 0..50, docs/SIM.md) finds sane
/// on every one of its 50 seeds at that noise (the bowl into the top drawer and the bottle on
/// the rack among them: the fingers that stop at contact took their 27 and 9 of 50 noisy
/// episodes over 5 mm to none). Left out of the noisy runs, with what the
/// survey measured: the bowl into the middle drawer (the bowl set down on the cream cheese's
/// edge presses it into the table, 9.8 mm, 5 of 50 seeds), the cheese on the plate with the
/// stove on (the gripper against the stove's knob, 7.3 mm, 1 of 50) and the push to the
/// stove's front (the plate pressed into the table under the fingers on its rim as the noise
/// moves them: 6.4 mm, 7 of 50).
#[test]
fn every_skill_leaves_the_world_physically_sane() {
    let goals = sanity_goals();
    for (name, g) in &goals {
        let t = Tabletop::new(TabletopSpec::from_graph(g).unwrap());
        let mut s = t.reset(3);
        let mut e = t.expert(&s, 3);
        let mut worst = (0.0, None);
        for _ in 0..t.default_steps() {
            let a = t.expert_act(&mut e, &s);
            t.step(&mut s, &a);
            let p = s.physics.max_penetration();
            if p.0 > worst.0 {
                worst = p;
            }
            for (i, o) in t.spec().objects.iter().enumerate() {
                let z = s.object(i).p[2];
                assert!(z > 0.89, "{name}: {} at z {z} (through the table)", o.name);
            }
        }
        assert!(
            worst.0 < 0.005,
            "{name}: penetration {:.4} m between {:?}",
            worst.0,
            worst.1
        );
    }
    let noisy = [
        "(And (On wine_bottle_1 wine_rack_1_top_region) (On akita_black_bowl_1 flat_stove_1_cook_region) (Open wooden_cabinet_1_middle_region))",
        "(Not (On plate_1 main_table_plate_region))",
        "(On plate_1 wooden_cabinet_1_top_side)",
        "(Close wooden_cabinet_1_top_region)",
        BOWL_PLATE,
        TOP_DRAWER_BOWL,
        WINE_RACK,
    ];
    for (name, g) in &goals {
        let mut runs: Vec<(u64, f64)> = (0..10).map(|seed| (seed, 0.0)).collect();
        if noisy.contains(&name.as_str()) {
            runs.extend((0..10).map(|seed| (seed, 0.1)));
        }
        for (seed, noise) in runs {
            let (depth, pair, skill, step, _, low, _) = sanity_episode(g, seed, noise);
            assert!(
                depth < 0.005,
                "{name}, seed {seed}, noise {noise}: penetration {depth:.4} m between {pair:?} \
                 at step {step} ({skill:?})"
            );
            assert!(
                low > 0.89,
                "{name}, seed {seed}, noise {noise}: an object at z {low} (through the table)"
            );
        }
    }
}

/// The expert's skills travel with the log: `/evwm/skill` holds exactly the rollout's skill
/// changes, the frame readers see the same frames as a log written without it, and
/// `evwm check --timeline` labels each skill's span.
#[test]
fn the_skill_channel_records_which_skill_ran_at_each_frame() {
    use evwm_logs::skills::{read_skills, spans, SkillChange};
    let path = "specs/goals/open_the_top_drawer_and_turn_on_the_stove.bddl";
    let (text, g) = spec(path);
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let mut env = Sim::new(t);
    let steps = env.default_steps();
    let mut p = PolicyKind::Expert { noise: 0.0 }.build();
    let ep = sim::run_episode(&mut env, p.as_mut(), 3, steps);
    let changes: Vec<SkillChange> = ep
        .skill_changes()
        .into_iter()
        .map(|(t, frame, skill)| SkillChange { t, frame, skill })
        .collect();
    let named: Vec<&str> = changes.iter().filter_map(|c| c.skill.as_deref()).collect();
    assert!(
        named.len() >= 2,
        "two atoms, two skills at least: {changes:?}"
    );
    let info = LogInfo {
        task: Some("two-skills".into()),
        source: None,
        spec: Some(("spec.bddl".into(), text.clone())),
    };
    let write = |skills: &[SkillChange]| {
        evwm_logs::record::write_episode_with_skills(
            std::io::Cursor::new(Vec::new()),
            &info,
            &ep.scene,
            &ep.frames,
            skills,
        )
        .unwrap()
        .into_inner()
    };
    let (with, without) = (write(&changes), write(&[]));
    let read = read_skills(&with);
    assert_eq!(read.error, None);
    assert_eq!(read.changes, changes);
    assert_eq!(read_skills(&without).changes, vec![]);
    let tmp = evwm_tests::temp_dir("skill-channel");
    let (log, bare) = (tmp.path().join("ep.mcap"), tmp.path().join("bare.mcap"));
    std::fs::write(&log, &with).unwrap();
    std::fs::write(&bare, &without).unwrap();
    let frames = |p: &std::path::Path| evwm_logs::log::read_episode(p).unwrap();
    assert_eq!(frames(&log), frames(&bare));
    // The timeline names every skill that ran.
    let checker = Checker::new(&g, &text, CheckOptions::default());
    let report = checker.check_path(&log, &log.display().to_string(), &mut |_| {});
    let t_last = report.t_last.unwrap();
    let sp = spans(&read.changes, t_last);
    assert_eq!(sp.len(), named.len());
    assert!(
        sp.windows(2).all(|w| w[0].1 <= w[1].0),
        "spans in order: {sp:?}"
    );
    let svg = evwm_logs::check::render::timeline_svg_with_skills(&[report], &[sp]);
    for name in named {
        let escaped = name.replace('>', "&gt;");
        assert!(svg.contains(&escaped), "`{name}` in the timeline");
    }
}

/// The goals the physical-sanity survey and test run: the sanity test's goals (on the push
/// spec's scene, [`with_goal`]) and four libero_goal specs (the push to the stove's front, the
/// bowl on the plate, the bowl into the top drawer, the bottle on the rack).
fn sanity_goals() -> Vec<(String, evwm_compiler::graph::Graph)> {
    let mut v: Vec<(String, evwm_compiler::graph::Graph)> = [
        (
            "(And (On wine_bottle_1 wine_rack_1_top_region) (On akita_black_bowl_1 flat_stove_1_cook_region) (Open wooden_cabinet_1_middle_region))",
            "",
        ),
        ("(And (On cream_cheese_1 plate_1) (Turnon flat_stove_1))", ""),
        ("(Not (On plate_1 main_table_plate_region))", ""),
        ("(On plate_1 wooden_cabinet_1_top_side)", ""),
        ("(Close wooden_cabinet_1_top_region)", "\n    (Open wooden_cabinet_1_top_region)"),
        ("(In akita_black_bowl_1 wooden_cabinet_1_middle_region)", ""),
    ]
    .iter()
    .map(|(goal, init)| (goal.to_string(), with_goal(goal, init).1))
    .collect();
    for path in [PLATE_PUSH, BOWL_PLATE, TOP_DRAWER_BOWL, WINE_RACK] {
        v.push((path.to_string(), spec(path).1));
    }
    v
}

/// One expert episode as `evwm run`/`dataset` run it (the policy's noise seeded from the
/// episode's seed): the deepest contact over the episode (metres, the pair, the skill running,
/// the step), and whether the compiled goal holds (the log checker on the frames).
fn sanity_episode(
    g: &evwm_compiler::graph::Graph,
    seed: u64,
    noise: f64,
) -> (
    f64,
    Option<[String; 2]>,
    Option<String>,
    usize,
    bool,
    f64,
    (f64, Option<[String; 2]>),
) {
    let t = Tabletop::new(TabletopSpec::from_graph(g).unwrap());
    let mut env = Sim::new(t);
    let steps = env.default_steps();
    let mut p = PolicyKind::Expert { noise }.build();
    let mut frames = vec![env.reset(seed)];
    p.reset(sim::policy::policy_seed(seed));
    let mut worst = (0.0, None, None, 0);
    let mut low = f64::INFINITY;
    let mut world = (0.0, None);
    for k in 0..steps {
        let a = p.act(&mut env);
        let skill = env.skill();
        frames.push(env.step(&a));
        let s = env.state.as_ref().unwrap();
        let (d, pair) = s.physics.max_penetration();
        if d > worst.0 {
            worst = (d, pair, skill, k);
        }
        let w = s.physics.max_penetration_without(Some(EEF));
        if w.0 > world.0 {
            world = w;
        }
        for i in 0..env.task.spec().objects.len() {
            low = low.min(s.object(i).p[2]);
        }
    }
    let text = String::new();
    let checker = Checker::new(g, &text, CheckOptions::default());
    let ok = checker
        .check_episode("survey", Some(&env.scene()), &frames, &mut |_| {})
        .satisfied();
    (worst.0, worst.1, worst.2, worst.3, ok, low, world)
}

/// The survey behind `every_skill_leaves_the_world_physically_sane`: for each of its goals,
/// the expert over seeds 0..SURVEY_SEEDS (default 20) at each noise of SURVEY_NOISE (default
/// "0.1 0": 0.1 is the expert's default, what `evwm run`/`dataset` use), the worst contact
/// penetration (its seed, pair, skill), the episodes over 5 mm, and the successes. Run:
/// `SURVEY_JOBS=2 cargo test --release -p evwm-tests --test sim_tabletop penetration_survey
/// -- --ignored --nocapture`. SURVEY_SPECS=all surveys instead every tabletop spec of
/// specs/goals/ and specs/libero_goal/ (success over the seeds, and the worst contact).
#[test]
#[ignore]
fn penetration_survey() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let seeds: u64 = env("SURVEY_SEEDS", "20").parse().unwrap();
    let noises: Vec<f64> = env("SURVEY_NOISE", "0.1 0")
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let jobs: usize = env("SURVEY_JOBS", "1").parse().unwrap();
    let filter = env("SURVEY_FILTER", "");
    let goals = if env("SURVEY_SPECS", "") == "all" {
        let mut v = Vec::new();
        for dir in ["specs/goals", "specs/libero_goal"] {
            let mut paths: Vec<_> = std::fs::read_dir(evwm_tests::repo().join(dir))
                .unwrap()
                .map(|e| e.unwrap().path())
                .collect();
            paths.sort();
            for p in paths {
                let rel = format!("{dir}/{}", p.file_name().unwrap().to_string_lossy());
                let (_, g) = spec(&rel);
                if TabletopSpec::from_graph(&g).is_ok() {
                    v.push((rel, g));
                }
            }
        }
        v
    } else {
        sanity_goals()
    };
    let goals: Vec<_> = goals
        .into_iter()
        .filter(|(n, _)| n.contains(&filter))
        .collect();
    for &noise in &noises {
        println!("noise {noise}, seeds 0..{seeds}");
        for (name, g) in &goals {
            let t0 = std::time::Instant::now();
            let next = std::sync::atomic::AtomicU64::new(0);
            let out = std::sync::Mutex::new(Vec::new());
            std::thread::scope(|sc| {
                for _ in 0..jobs.max(1) {
                    sc.spawn(|| loop {
                        let seed = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                        if seed >= seeds {
                            break;
                        }
                        let r = sanity_episode(g, seed, noise);
                        out.lock().unwrap().push((seed, r));
                    });
                }
            });
            let mut out = out.into_inner().unwrap();
            out.sort_by_key(|x| x.0);
            let ok = out.iter().filter(|x| x.1 .4).count();
            let over = out.iter().filter(|x| x.1 .0 >= 0.005).count();
            let through = out.iter().filter(|x| x.1 .5 <= 0.89).count();
            let w = out.iter().max_by(|a, b| a.1 .0.total_cmp(&b.1 .0)).unwrap();
            let deep: Vec<String> = out
                .iter()
                .filter(|x| x.1 .0 >= 0.005)
                .map(|x| format!("{}:{:.1}", x.0, x.1 .0 * 1000.0))
                .collect();
            let ww = out
                .iter()
                .max_by(|a, b| a.1 .6 .0.total_cmp(&b.1 .6 .0))
                .unwrap();
            let wover = out.iter().filter(|x| x.1 .6 .0 >= 0.005).count();
            println!(
                "  {name}\n    success {ok}/{seeds}, worst {:.1} mm (seed {}, step {}, {:?}, {:?}), \
                 {over} over 5 mm [{}], {through} through the table, {:.1} s\n    \
                 without the gripper: worst {:.1} mm (seed {}, {:?}), {wover} over 5 mm",
                w.1 .0 * 1000.0,
                w.0,
                w.1 .3,
                w.1 .1,
                w.1 .2,
                deep.join(" "),
                t0.elapsed().as_secs_f64(),
                ww.1 .6 .0 * 1000.0,
                ww.0,
                ww.1 .6 .1,
            );
        }
    }
}

/// One survey episode step by step (SURVEY_FILTER picks the goal, TRACE_SEED the seed,
/// SURVEY_NOISE the noise): every step whose deepest contact exceeds TRACE_MM (default 2).
#[test]
#[ignore]
fn penetration_trace() {
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let seed: u64 = env("TRACE_SEED", "0").parse().unwrap();
    let noise: f64 = env("SURVEY_NOISE", "0.1").parse().unwrap();
    let mm: f64 = env("TRACE_MM", "2").parse().unwrap();
    let filter = env("SURVEY_FILTER", "");
    let (name, g) = sanity_goals()
        .into_iter()
        .find(|(n, _)| n.contains(&filter))
        .unwrap();
    println!("{name} seed {seed} noise {noise}");
    let t = Tabletop::new(TabletopSpec::from_graph(&g).unwrap());
    let names: Vec<String> = t.spec().objects.iter().map(|o| o.name.clone()).collect();
    let mut env = Sim::new(t);
    let steps = env.default_steps();
    let mut p = PolicyKind::Expert { noise }.build();
    env.reset(seed);
    p.reset(sim::policy::policy_seed(seed));
    let mut last = None;
    for k in 0..steps {
        let a = p.act(&mut env);
        let skill = env.skill();
        if skill != last {
            println!("{k}: skill {skill:?}");
            last = skill.clone();
        }
        env.step(&a);
        let s = env.state.as_ref().unwrap();
        let (d, pair) = s.physics.max_penetration();
        if d * 1000.0 > mm {
            let e = s.eef().p;
            let objs: Vec<String> = names
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let p = s.object(i).p;
                    format!("{n}({:.3},{:.3},{:.3})", p[0], p[1], p[2])
                })
                .collect();
            println!(
                "{k}: {:.1} mm {:?} eef ({:.3},{:.3},{:.3}) held {:?} a [{}] {}",
                d * 1000.0,
                pair,
                e[0],
                e[1],
                e[2],
                s.held(),
                a.iter()
                    .map(|x| format!("{x:.2}"))
                    .collect::<Vec<_>>()
                    .join(","),
                objs.join(" ")
            );
            if std::env::var("TRACE_CONTACTS").is_ok() {
                println!(
                    "    contacts {:?} eef yaw {:.3}",
                    s.physics.contacts(),
                    2.0 * s.eef().q.k.atan2(s.eef().q.w)
                );
            }
        }
    }
}
