//! ROS 2 bags written by an independent encoder (Python's `mcap-ros2-support`, see
//! `tests/data/ros2/generate.py`) decode to the poses and joint positions that were written,
//! composed through the tf tree; checking the bag gives the verdicts of the LIBERO episode it was
//! made from; broken bags end with an error, never a panic.

use evwm_logs::check::{CheckOptions, Checker, Outcome};
use evwm_logs::log::read_episode;
use evwm_logs::ros2::{decode_joint_state, decode_tf, Clock, Ros2Reader, Ros2Scene};
use evwm_tests::shared;
use evwm_verify::state::{Frame, Record};
use evwm_verify::{Eval, Truth};
use serde_json::Value;
use std::io::Cursor;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("data/ros2")
        .join(name)
}

fn scene() -> Ros2Scene {
    Ros2Scene::from_json(&std::fs::read_to_string(data("drawer.scene.json")).unwrap()).unwrap()
}

fn frames(bytes: Vec<u8>, clock: Clock) -> (Vec<Frame>, Option<evwm_logs::log::LogError>) {
    let mut out = Vec::new();
    for r in Ros2Reader::new(Cursor::new(bytes), &scene(), clock) {
        match r {
            Ok(Record::Frame(f)) => out.push(f),
            Ok(Record::Scene(_)) => {}
            Err(e) => return (out, Some(e)),
        }
    }
    (out, None)
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[test]
fn bag_decodes_to_the_written_poses_and_joints() {
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(data("expected.json")).unwrap()).unwrap();
    let want = expected["frames"].as_array().unwrap();
    let (got, err) = frames(
        std::fs::read(data("drawer.mcap")).unwrap(),
        Clock::Topic("/joint_states".into()),
    );
    assert!(err.is_none(), "{err:?}");
    assert_eq!(got.len(), want.len());
    assert!(got.len() >= 10);
    for (g, w) in got.iter().zip(want) {
        assert!((g.t - num(&w["t"])).abs() < 1e-9, "t {} vs {}", g.t, w["t"]);
        let poses = w["poses"].as_object().unwrap();
        assert_eq!(g.poses.len(), poses.len());
        for (name, p) in poses {
            let gp = &g.poses[name];
            for k in 0..3 {
                assert!((gp.pos[k] - num(&p["pos"][k])).abs() < 1e-12, "{name} pos");
            }
            let q = gp.quat_wxyz.unwrap();
            for k in 0..4 {
                assert!(
                    (q[k] - num(&p["quat_wxyz"][k])).abs() < 1e-12,
                    "{name} quat"
                );
            }
        }
        let joints = w["joints"].as_object().unwrap();
        assert_eq!(g.joints.len(), joints.len());
        for (name, q) in joints {
            assert_eq!(g.joints[name], num(q), "{name}");
        }
        // Contacts are not in ROS 2 bags: unknown, not empty.
        assert!(g.contacts.is_none());
    }
}

fn same(a: &Eval, b: &Eval) -> bool {
    a.truth == b.truth
        && ((a.margin - b.margin).abs() < 1e-9 || (a.margin.is_nan() && b.margin.is_nan()))
}

#[test]
fn checking_the_bag_gives_the_episode_verdicts() {
    let (domains, _) = evwm_stdlib::domain_set();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/check/drawer_constraints.bddl");
    let text = std::fs::read_to_string(spec).unwrap();
    let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let mut bag = Vec::new();
    let r = c.check_ros2(
        &data("drawer.mcap"),
        "bag",
        &scene(),
        Clock::Topic("/joint_states".into()),
        false,
        &mut |f| bag.push((f.goal, f.atoms.to_vec())),
    );
    assert_eq!(r.format, Some("ros2"));
    assert!(r.error.is_none());
    let ep = read_episode(
        shared()
            .join("fixtures/libero-logs/open_the_top_drawer_and_put_the_bowl_inside")
            .join("episode_07_teleport.jsonl"),
    )
    .unwrap();
    let mut orig = Vec::new();
    c.check_episode(
        "orig",
        ep.scene.as_ref(),
        &ep.frames[..bag.len()],
        &mut |f| orig.push((f.goal, f.atoms.to_vec())),
    );
    // Every atom of this spec is decided without contacts (zones without a parent, joints,
    // `In`), so the verdicts and margins are the episode's.
    for (i, (b, o)) in bag.iter().zip(&orig).enumerate() {
        assert!(same(&b.0, &o.0), "frame {i} goal {:?} vs {:?}", b.0, o.0);
        for (k, (x, y)) in b.1.iter().zip(&o.1).enumerate() {
            assert!(same(x, y), "frame {i} atom {k}: {x:?} vs {y:?}");
            assert_ne!(x.truth, Truth::Unknown);
        }
    }
}

#[test]
fn a_rate_clock_holds_the_latest_values() {
    let (got, err) = frames(
        std::fs::read(data("drawer.mcap")).unwrap(),
        Clock::Rate(20.0),
    );
    assert!(err.is_none());
    // Messages span 0 .. 1.05 s (static tf at 0, the episode's frames from 0.5 s): ticks at
    // 0, 0.05, ..., 1.05.
    assert_eq!(
        got.len(),
        22,
        "{:?}",
        got.iter().map(|f| f.t).collect::<Vec<_>>()
    );
    // Before 0.5 s only /tf_static is known: static frames have poses, the bowl and the
    // drawer (on /tf) and the joints do not.
    let early = &got[3];
    assert!(early.poses.contains_key("wooden_cabinet_1"));
    assert!(!early.poses.contains_key("akita_black_bowl_1"));
    assert!(early.joints.is_empty());
    let late = got.last().unwrap();
    assert!(late.poses.contains_key("akita_black_bowl_1") && !late.joints.is_empty());
    for w in got.windows(2) {
        assert!(w[1].t > w[0].t);
    }
}

#[test]
fn broken_bags_end_with_an_error() {
    let bytes = std::fs::read(data("drawer.mcap")).unwrap();
    let (full, _) = frames(bytes.clone(), Clock::Topic("/joint_states".into()));
    for cut in (0..bytes.len()).step_by(13) {
        let (got, err) = frames(bytes[..cut].to_vec(), Clock::Topic("/joint_states".into()));
        assert!(got.len() <= full.len());
        assert_eq!(&full[..got.len()], &got[..]);
        if cut > 0 {
            let e = err.unwrap_or_else(|| panic!("cut {cut}"));
            assert!(e.offset <= cut as u64);
            assert_eq!(e.frames_read, got.len());
        }
    }
    let mut seed = 0x1234_5678_9abc_def0_u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    for _ in 0..300 {
        let mut b = bytes.clone();
        let i = (next() % b.len() as u64) as usize;
        b[i] ^= 1 << (next() % 8);
        let _ = frames(b, Clock::Rate(50.0));
    }
    // The CDR decoders on arbitrary bytes: errors, never panics or huge allocations.
    for n in 0..2000 {
        let len = (next() % 64) as usize;
        let mut b: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        if n % 2 == 0 && b.len() > 1 {
            b[0] = 0;
            b[1] = 1;
        }
        let _ = decode_tf(&b);
        let _ = decode_joint_state(&b);
    }
    assert!(decode_tf(&[0, 1, 0, 0, 255, 255, 255, 255]).is_err());
}

#[test]
fn the_check_cli_path_reports_ros2() {
    let (domains, _) = evwm_stdlib::domain_set();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/check/drawer_constraints.bddl");
    let text = std::fs::read_to_string(spec).unwrap();
    let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let r = c.check_ros2(
        Path::new("no/such.mcap"),
        "missing",
        &scene(),
        Clock::Rate(10.0),
        false,
        &mut |_| {},
    );
    assert_eq!(r.outcome, Outcome::Error);
    assert!(r.error.unwrap().message.contains("cannot open"));
}

#[test]
fn contacts_from_geometry() {
    use evwm_logs::geometry::Shape;
    let run = |scene: &Ros2Scene| -> Vec<Frame> {
        Ros2Reader::new(
            Cursor::new(std::fs::read(data("drawer.mcap")).unwrap()),
            scene,
            Clock::Topic("/joint_states".into()),
        )
        .with_contacts_from_geometry(scene)
        .filter_map(|r| match r.unwrap() {
            Record::Frame(f) => Some(f),
            Record::Scene(_) => None,
        })
        .collect()
    };
    // The bowl (a 4 cm ball) sits in the top drawer's region box; the stove is far away.
    let mut s = scene();
    s.shapes
        .insert("akita_black_bowl_1".into(), Shape::Sphere(0.04));
    s.shapes.insert(
        "wooden_cabinet_1_top_region".into(),
        Shape::Box([0.02993, 0.07561, 0.10224]),
    );
    s.shapes
        .insert("flat_stove_1".into(), Shape::Box([0.1, 0.1, 0.02]));
    let frames = run(&s);
    assert_eq!(frames.len(), 12);
    for f in &frames {
        assert_eq!(
            f.contacts.as_deref(),
            Some(
                &[[
                    "akita_black_bowl_1".to_string(),
                    "wooden_cabinet_1_top_region".to_string()
                ]][..]
            )
        );
    }
    // Far apart: contacts are known and empty.
    let mut far = scene();
    far.shapes
        .insert("akita_black_bowl_1".into(), Shape::Sphere(0.01));
    far.shapes
        .insert("flat_stove_1".into(), Shape::Sphere(0.01));
    assert!(run(&far)
        .iter()
        .all(|f| f.contacts.as_ref().is_some_and(|c| c.is_empty())));
    // A shaped entity without a pose leaves contacts unknown.
    let mut missing = far.clone();
    missing.shapes.insert("plate_1".into(), Shape::Sphere(0.1));
    assert!(run(&missing).iter().all(|f| f.contacts.is_none()));
    // The scene file accepts shapes as JSON.
    let text = r#"{"frames": {}, "scene": {"type": "scene", "schema": "evwm.scene/1", "entities": {}},
                  "shapes": {"a": {"box": [0.1, 0.2, 0.3]}, "b": {"sphere": 0.5}}, "contact_tolerance": 0.01}"#;
    let s = Ros2Scene::from_json(text).unwrap();
    assert_eq!(s.shapes["a"], Shape::Box([0.1, 0.2, 0.3]));
    assert_eq!(s.shapes["b"], Shape::Sphere(0.5));
    assert_eq!(s.world_frame, "world");
}

fn drawer_checker() -> (evwm_compiler::Graph, String) {
    let (domains, _) = evwm_stdlib::domain_set();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/check/drawer_constraints.bddl");
    let text = std::fs::read_to_string(spec).unwrap();
    (evwm_compiler::compile(&text, &domains).graph.unwrap(), text)
}

/// Frames formed by a 4 Hz clock before the first joint state leave the joint atoms, and so the
/// goal, unknown (as the `check_ros2_contacts` golden shows); their margins are then null
/// (JSON Lines, the table), never a number.
#[test]
fn unknown_verdicts_have_no_margin() {
    let (g, text) = drawer_checker();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let mut lines = Vec::new();
    let r = c.check_ros2(
        &data("drawer.mcap"),
        "bag",
        &scene(),
        Clock::Rate(4.0),
        false,
        &mut |f| f.write_jsonl(&mut lines),
    );
    let mut unknown = 0;
    for line in String::from_utf8(lines).unwrap().lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        let vs = std::iter::once(&v["goal"]).chain(v["atoms"].as_object().unwrap().values());
        for x in vs {
            if x["value"].is_null() {
                unknown += 1;
                assert!(x["margin"].is_null(), "{line}");
            }
        }
    }
    assert!(unknown > 0);
    // The last frame's goal is known (the joints arrived), so it carries its margin.
    assert_eq!(r.goal.last.value, Some(true));
    assert!(r.goal.last.margin.is_some());
    let table = evwm_logs::check::render::log_table(&r, "spec");
    assert!(!table.contains("unknown (margin"), "{table}");
    // The SVG timeline shades the unknown spans.
    let svg = evwm_logs::check::render::timeline_svg(std::slice::from_ref(&r));
    assert!(svg.contains("#D9B300"), "unknown spans shaded: {svg}");
}
