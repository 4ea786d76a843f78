//! The binary frame encoding (`evwm.frame.bin/1`, `log::binary`) against JSON:
//!
//! - random frames (any f64 bits: NaN payloads, infinities, -0.0, subnormals; unicode names,
//!   optional fields): encode, decode, encode again gives the same bytes and every number's bits;
//! - every fixture frame and random frames: the binary projection decoder gives exactly the JSON
//!   projection decoder's state (and, keeping everything, `Layout::state` and the labels);
//! - every prefix and random byte changes of a message: no panic, the projection decoder accepts
//!   exactly what the full decoder accepts, and then agrees with it;
//! - the simulator's episodes written binary read back bit for bit;
//! - MCAP logs: a corrupt binary message, a JSON message on the binary channel, a binary
//!   message on a JSON channel, two frame encodings in one log, a truncated file: an error
//!   naming the message and the byte, the frames before it read and checked (indexed and linear
//!   reads, one and two decode threads, full and projection decoding alike).

use evwm_logs::check::{CheckOptions, Checker, LogReport};
use evwm_logs::log::binary;
use evwm_logs::log::project::{decode_state, decode_state_bin, Projection};
use evwm_logs::log::{read_episode, FrameEncoding, LogReader, RecordKind};
use evwm_logs::record::{LogInfo, McapLogWriter};
use evwm_tests::{episode_logs, fixture_frames, shared, temp_dir, Rng};
use evwm_verify::eval::Interpreter;
use evwm_verify::state::{Frame, Label, Pose, Record, Scene};
use proptest::prelude::*;
use std::io::Cursor;
use std::path::{Path, PathBuf};

fn compile(task: &str) -> (evwm_compiler::Graph, String) {
    let text = std::fs::read_to_string(
        shared()
            .join("corpus/libero/libero_goal")
            .join(format!("{task}.bddl")),
    )
    .unwrap();
    let (domains, _) = evwm_stdlib::domain_set();
    (evwm_compiler::compile(&text, &domains).graph.unwrap(), text)
}

fn tasks() -> Vec<(String, PathBuf)> {
    let root = shared().join("fixtures/libero-logs");
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    v.sort();
    assert!(v.len() >= 5);
    v
}

/// Every number of a frame as bits, and everything else as is: equal iff the frames are
/// bit-identical.
fn bits(f: &Frame) -> String {
    let b = |x: &f64| x.to_bits();
    let poses: Vec<_> = f
        .poses
        .iter()
        .map(|(n, p)| {
            (
                n,
                p.pos.iter().map(b).collect::<Vec<_>>(),
                p.quat_wxyz.map(|q| q.iter().map(b).collect::<Vec<_>>()),
                p.rot.map(|q| q.iter().map(b).collect::<Vec<_>>()),
            )
        })
        .collect();
    let joints: Vec<_> = f.joints.iter().map(|(n, q)| (n, b(q))).collect();
    let labels: Vec<_> = f
        .labels
        .iter()
        .map(|(k, v)| match v {
            Label::Number(x) => (k, format!("n{}", x.to_bits())),
            v => (k, format!("{v:?}")),
        })
        .collect();
    format!(
        "{} {:?} {poses:?} {joints:?} {:?} {:?} {:?} {labels:?}",
        f.t.to_bits(),
        f.frame,
        f.contacts,
        f.facts,
        f.action
            .as_ref()
            .map(|a| a.iter().map(b).collect::<Vec<_>>())
    )
}

// ---- random frames ----

const NAMES: &[&str] = &[
    "akita_black_bowl_1",
    "wooden_cabinet_1",
    "wooden_cabinet_1_top_region",
    "plate_1",
    "main_table",
    "flat_stove_1",
    "flat_stove_1_cook_region",
    "unknown_thing",
    "caf\u{e9}_1",
    "\u{1F600}",
    "",
];
const JOINTS: &[&str] = &[
    "wooden_cabinet_1_top_level",
    "wooden_cabinet_1_middle_level",
    "flat_stove_1_button",
    "nope",
];

/// Any f64: mostly ordinary numbers, often any bit pattern.
fn num() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -2.0..2.0f64,
        1 => any::<u64>().prop_map(f64::from_bits),
        1 => prop::sample::select(vec![0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, 5e-324]),
    ]
}

fn name(pool: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop_oneof![
        4 => prop::sample::select(pool).prop_map(String::from),
        1 => "\\PC{0,12}",
    ]
}

fn pose() -> impl Strategy<Value = Pose> {
    (
        prop::array::uniform3(num()),
        prop::option::of(prop::array::uniform4(num())),
        prop::option::of(prop::array::uniform9(num())),
    )
        .prop_map(|(pos, quat_wxyz, rot)| Pose {
            pos,
            quat_wxyz,
            rot,
        })
}

fn label() -> impl Strategy<Value = Label> {
    prop_oneof![
        Just(Label::Null),
        any::<bool>().prop_map(Label::Bool),
        num().prop_map(Label::Number)
    ]
}

fn frame() -> impl Strategy<Value = Frame> {
    (
        num(),
        prop::option::of(any::<u64>()),
        prop::collection::btree_map(name(NAMES), pose(), 0..8),
        prop::collection::btree_map(name(JOINTS), num(), 0..4),
        prop::option::of(prop::collection::vec([name(NAMES), name(NAMES)], 0..4)),
        prop::option::of(prop::collection::vec(
            prop::collection::vec(name(&["open", "cooked", "akita_black_bowl_1", "?x"]), 0..3),
            0..3,
        )),
        prop::option::of(prop::collection::vec(num(), 0..8)),
        prop::collection::btree_map("\\PC{0,10}", label(), 0..3),
    )
        .prop_map(
            |(t, frame, poses, joints, contacts, facts, action, labels)| Frame {
                t,
                frame,
                poses,
                joints,
                contacts,
                facts,
                action,
                labels,
                ..Frame::default()
            },
        )
}

fn drawer_setup() -> (evwm_compiler::Graph, Scene) {
    let task = "open_the_top_drawer_and_put_the_bowl_inside";
    let (g, _) = compile(task);
    let ep = read_episode(
        shared()
            .join("fixtures/libero-logs")
            .join(task)
            .join("episode_07_teleport.jsonl"),
    )
    .unwrap();
    (g, ep.scene.unwrap())
}

/// The binary projection decoders (spec-only and keep-everything) agree with the full binary
/// decode of `data`: both accept or both reject; accepted, the state is `Layout::state`'s (and
/// for the spec-only projection, the JSON projection decoder's of the same frame, when it is
/// JSON-representable).
fn agree(it: &Interpreter, proj: &Projection, all: &Projection, data: &[u8]) -> bool {
    let full = binary::decode(data);
    let fast = decode_state_bin(data, proj);
    let every = decode_state_bin(data, all);
    assert_eq!(
        full.is_ok(),
        fast.is_ok(),
        "{full:?} {:?}",
        fast.as_ref().err()
    );
    assert_eq!(full.is_ok(), every.is_ok());
    let Ok(full) = full else { return false };
    let (fast, every) = (fast.unwrap(), every.unwrap());
    assert_eq!(
        format!("{:?}", it.state(&full)),
        format!("{:?}", every.state)
    );
    assert_eq!(
        bits(&Frame {
            labels: every.labels.clone(),
            ..Frame::default()
        }),
        bits(&Frame {
            labels: full.labels.clone(),
            ..Frame::default()
        })
    );
    assert_eq!(
        (every.frame, every.t.to_bits()),
        (full.frame, full.t.to_bits())
    );
    assert_eq!(
        (fast.frame, fast.t.to_bits()),
        (full.frame, full.t.to_bits())
    );
    assert!(fast.labels.is_empty());
    if let Ok(json) = serde_json::to_vec(&full) {
        if let Ok(js) = decode_state(&json, proj) {
            if serde_json::from_slice::<Frame>(&json).is_ok_and(|f| bits(&f) == bits(&full)) {
                assert_eq!(format!("{:?}", js.state), format!("{:?}", fast.state));
            }
        }
    }
    true
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 3000,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5EED_0B1A),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_frames_round_trip_bit_for_bit(f in frame()) {
        let b = binary::to_vec(&f).unwrap();
        let g = binary::decode(&b).unwrap();
        prop_assert_eq!(bits(&f), bits(&g));
        prop_assert_eq!(binary::to_vec(&g).unwrap(), b);
    }

    #[test]
    fn random_frames_project_as_the_full_decode(f in frame()) {
        let (g, scene) = SETUP.with(|s| s.clone());
        let it = Interpreter::new(&g, Some(&scene));
        let (proj, all) = PROJ.with(|p| p.clone());
        let b = binary::to_vec(&f).unwrap();
        prop_assert!(agree(&it, &proj, &all, &b));
    }

}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 500,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5EED_0B1B),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn every_prefix_and_mutation_is_an_error_or_agrees(f in frame(), edits in prop::collection::vec((any::<bool>(), any::<prop::sample::Index>(), any::<u8>()), 1..4)) {
        let (g, scene) = SETUP.with(|s| s.clone());
        let it = Interpreter::new(&g, Some(&scene));
        let (proj, all) = PROJ.with(|p| p.clone());
        let b = binary::to_vec(&f).unwrap();
        for n in 0..b.len() {
            let e = binary::decode(&b[..n]).unwrap_err();
            prop_assert!(e.at <= n, "{} > {n}", e.at);
            prop_assert!(!agree(&it, &proj, &all, &b[..n]));
        }
        let mut m = b.clone();
        for (head, i, x) in &edits {
            // Half the edits in the fixed part and the layout block's start (counts, lengths).
            let i = i.index(if *head { m.len().min(48) } else { m.len() });
            m[i] = *x;
        }
        // Each projection right after the whole message, so that the mutated one meets a warm
        // layout cache (same layout bytes, other counts or values).
        for p in [&proj, &all] {
            prop_assert!(decode_state_bin(&b, p).is_ok());
            let fast = decode_state_bin(&m, p);
            prop_assert_eq!(fast.is_ok(), binary::decode(&m).is_ok(), "{:?}", fast.err());
        }
        agree(&it, &proj, &all, &m);
        let mut longer = b.clone();
        longer.push(0);
        prop_assert!(binary::decode(&longer).unwrap_err().message.contains("after the end"));
    }
}

thread_local! {
    static SETUP: (evwm_compiler::Graph, Scene) = drawer_setup();
    static PROJ: (Projection, Projection) = SETUP.with(|(g, s)| {
        (Projection::new(g, Some(s), false), Projection::new(g, Some(s), true))
    });
}

#[test]
fn every_fixture_frame_projects_as_its_json() {
    let mut frames = 0;
    for (task, dir) in tasks() {
        let (g, _) = compile(&task);
        for log in episode_logs(&dir) {
            let mut r = LogReader::open_linear(&log).unwrap();
            let mut scene = None;
            let mut raws = Vec::new();
            while let Some(raw) = r.next_raw() {
                let raw = raw.unwrap();
                match raw.kind {
                    RecordKind::Scene => {
                        if let Ok(Record::Scene(s)) = raw.decode(0) {
                            scene = Some(s);
                        }
                    }
                    RecordKind::Frame => raws.push(raw.data),
                }
            }
            let it = Interpreter::new(&g, scene.as_ref());
            let proj = Projection::new(&g, scene.as_ref(), false);
            let all = Projection::new(&g, scene.as_ref(), true);
            for data in &raws {
                let full: Frame = serde_json::from_slice(data).unwrap();
                let b = binary::to_vec(&full).unwrap();
                assert_eq!(bits(&binary::decode(&b).unwrap()), bits(&full));
                let (bin, json) = (
                    decode_state_bin(&b, &proj).unwrap(),
                    decode_state(data, &proj).unwrap(),
                );
                assert_eq!(
                    format!("{:?}", bin.state),
                    format!("{:?}", json.state),
                    "{}",
                    log.display()
                );
                assert_eq!((bin.frame, bin.t.to_bits()), (json.frame, json.t.to_bits()));
                let (bin, json) = (
                    decode_state_bin(&b, &all).unwrap(),
                    decode_state(data, &all).unwrap(),
                );
                assert_eq!(format!("{:?}", bin.state), format!("{:?}", json.state));
                assert_eq!(bin.labels, json.labels);
                assert!(agree(&it, &proj, &all, &b));
                frames += 1;
            }
        }
    }
    assert!(frames > 5000, "{frames}");
}

#[test]
fn simulated_episodes_read_back_bit_for_bit() {
    let path = evwm_tests::repo().join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl");
    let text = std::fs::read_to_string(path).unwrap();
    let graph = evwm_compiler::compile(&text, &evwm_tests::stdlib())
        .graph
        .unwrap();
    let mut env = evwm_sim::env_for_spec(&graph, evwm_sim::EnvOptions::default()).unwrap();
    for seed in [0, 5] {
        let mut p = evwm_sim::policy::PolicyKind::Expert { noise: 0.1 }.build();
        let ep = evwm_sim::run_episode(env.as_mut(), p.as_mut(), seed, 60);
        let bytes = evwm_logs::record::write_episode_as(
            Cursor::new(Vec::new()),
            &LogInfo::default(),
            FrameEncoding::Binary,
            &ep.scene,
            &ep.frames,
            &[],
        )
        .unwrap()
        .into_inner();
        let back = evwm_logs::log::collect(LogReader::new(Cursor::new(bytes)).unwrap()).unwrap();
        // The scene is JSON: compared as JSON reads it back.
        let scene: Scene = serde_json::from_slice(&serde_json::to_vec(&ep.scene).unwrap()).unwrap();
        assert_eq!(back.scene.as_ref(), Some(&scene));
        assert_eq!(back.frames.len(), ep.frames.len());
        for (a, b) in ep.frames.iter().zip(&back.frames) {
            assert_eq!(bits(a), bits(b));
        }
    }
}

// ---- MCAP logs with bad binary messages ----

/// An MCAP log (small chunks, with a summary) whose frame `i` is `data(i)` on the channel of
/// encoding `enc(i)` (`json` or binary; a channel per encoding used).
fn write_raw(
    scene: &Scene,
    n: usize,
    enc: impl Fn(usize) -> &'static str,
    data: impl Fn(usize) -> Vec<u8>,
) -> Vec<u8> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(4096));
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    let s = w.add_schema("evwm.scene/1", "jsonschema", b"{}").unwrap();
    let none = Default::default();
    let sc = w.add_channel(s, "/evwm/scene", "json", &none).unwrap();
    let mut channels = std::collections::HashMap::new();
    let mut seq = 0;
    let mut msg = |w: &mut mcap::Writer<_>, ch, data: &[u8], t: u64| {
        seq += 1;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: seq,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .unwrap();
    };
    msg(&mut w, sc, &serde_json::to_vec(scene).unwrap(), 0);
    for i in 0..n {
        let e = enc(i);
        let ch = *channels.entry(e).or_insert_with(|| {
            let f = w.add_schema(e, e, b"").unwrap();
            w.add_channel(f, "/evwm/frame", e, &none).unwrap()
        });
        msg(&mut w, ch, &data(i), i as u64);
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// What every reader makes of `bytes`: the frames read and the error, as (frames, offset,
/// message); every path must give the same.
fn every_reader(dir: &Path, name: &str, bytes: &[u8]) -> (usize, u64, String) {
    let (g, text) = compile("open_the_top_drawer_and_put_the_bowl_inside");
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    let mut seen: Vec<(String, (usize, u64, String))> = Vec::new();
    for (how, r) in [
        ("indexed", LogReader::open(&path).unwrap()),
        ("linear", LogReader::open_linear(&path).unwrap()),
        (
            "bytes",
            LogReader::new(Cursor::new(bytes.to_vec())).unwrap(),
        ),
    ] {
        let e = *evwm_logs::log::collect(r).expect_err(how);
        seen.push((
            how.into(),
            (
                e.episode.frames.len(),
                e.error.offset,
                e.error.message.clone(),
            ),
        ));
        assert_eq!(e.error.frames_read, e.episode.frames.len(), "{how}");
    }
    for threads in [0, 2] {
        for full in [false, true] {
            let c = Checker::new(
                &g,
                &text,
                CheckOptions {
                    decode_threads: threads,
                    ..Default::default()
                },
            )
            .with_full_decode(full);
            let mut per_frame = 0;
            let r: LogReport = c.check_path(&path, "log", &mut |_| per_frame += 1);
            let e = r.error.clone().unwrap_or_else(|| {
                panic!(
                    "{name}: threads={threads} full={full}: no error, {} frames; {seen:?}",
                    r.frames
                )
            });
            assert_eq!(r.frames as usize, e.frames_read);
            seen.push((
                format!("check threads={threads} full={full}"),
                (r.frames as usize, e.offset, e.message.clone()),
            ));
        }
    }
    for (how, x) in &seen {
        assert_eq!(x, &seen[0].1, "{how} vs {}", seen[0].0);
    }
    seen[0].1.clone()
}

#[test]
fn bad_binary_messages_are_positioned_errors() {
    let tmp = temp_dir("log-binary-bad");
    let (scene, frames) = fixture_frames(400);
    let good = |i: usize| binary::to_vec(&frames[i]).unwrap();
    let bin = |_| binary::ENCODING;
    // A message cut short at frame 250 (sequence 252: the scene is message 1).
    let bytes = write_raw(&scene, 400, bin, |i| {
        let b = good(i);
        if i == 250 {
            b[..b.len() - 11].to_vec()
        } else {
            b
        }
    });
    let (n, off, msg) = every_reader(tmp.path(), "cut.mcap", &bytes);
    assert_eq!(n, 250);
    assert!(off > 0 && off < bytes.len() as u64);
    assert!(
        msg.starts_with("message 252 on /evwm/frame: bad evwm.frame.bin/1 record at byte"),
        "{msg}"
    );
    assert!(msg.contains("truncated"), "{msg}");
    // A count that does not fit, at frame 10.
    let bytes = write_raw(&scene, 400, bin, |i| {
        let mut b = good(i);
        if i == 10 {
            // The pose count (after magic, version, flags, reserved, t, frame).
            b[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
        }
        b
    });
    let (n, _, msg) = every_reader(tmp.path(), "count.mcap", &bytes);
    assert_eq!(n, 10);
    assert!(
        msg.starts_with("message 12 on /evwm/frame: bad evwm.frame.bin/1"),
        "{msg}"
    );
    // A JSON record on the binary channel.
    let bytes = write_raw(&scene, 100, bin, |i| {
        if i == 70 {
            serde_json::to_vec(&frames[i]).unwrap()
        } else {
            good(i)
        }
    });
    let (n, _, msg) = every_reader(tmp.path(), "json-in-bin.mcap", &bytes);
    assert_eq!(n, 70);
    assert!(
        msg.contains("byte 0 of the message") && msg.contains("JSON record on a binary channel"),
        "{msg}"
    );
    // A binary record on a JSON channel.
    let bytes = write_raw(
        &scene,
        100,
        |_| "json",
        |i| {
            if i == 30 {
                good(i)
            } else {
                serde_json::to_vec(&frames[i]).unwrap()
            }
        },
    );
    let (n, _, msg) = every_reader(tmp.path(), "bin-in-json.mcap", &bytes);
    assert_eq!(n, 30);
    assert!(
        msg.contains("message 32 on /evwm/frame")
            && msg.contains("an evwm.frame.bin/1 message on a `json` channel"),
        "{msg}"
    );
    // Frames in two encodings (two channels on /evwm/frame).
    let bytes = write_raw(
        &scene,
        100,
        |i| if i < 60 { "json" } else { binary::ENCODING },
        |i| {
            if i < 60 {
                serde_json::to_vec(&frames[i]).unwrap()
            } else {
                good(i)
            }
        },
    );
    let (n, _, msg) = every_reader(tmp.path(), "mixed.mcap", &bytes);
    assert_eq!(n, 60);
    assert!(
        msg.contains("message 62 on /evwm/frame is `evwm.frame.bin/1`")
            && msg.contains("mixes frame encodings"),
        "{msg}"
    );
}

#[test]
fn truncated_binary_files_keep_what_was_read() {
    let tmp = temp_dir("log-binary-trunc");
    let (scene, frames) = fixture_frames(300);
    let mut w = McapLogWriter::with_encoding(
        Cursor::new(Vec::new()),
        &LogInfo::default(),
        FrameEncoding::Binary,
    )
    .unwrap();
    w.scene(&scene).unwrap();
    for f in &frames {
        w.frame(f).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    let whole = read_episode({
        let p = tmp.path().join("whole.mcap");
        std::fs::write(&p, &bytes).unwrap();
        p
    })
    .unwrap();
    assert_eq!(whole.frames.len(), 300);
    for (a, b) in frames.iter().zip(&whole.frames) {
        assert_eq!(bits(a), bits(b));
    }
    let mut r = Rng::new(11);
    for _ in 0..25 {
        let cut = 200 + r.below(bytes.len() as u64 - 300) as usize;
        let (n, off, msg) = every_reader(tmp.path(), "cut.mcap", &bytes[..cut]);
        assert!(off <= cut as u64, "{off} > {cut}");
        assert!(n <= 300 && msg.contains("truncated"), "{msg}");
        // What was read is the file's first frames, exactly.
        let part = *read_episode(tmp.path().join("cut.mcap")).unwrap_err();
        for (a, b) in frames.iter().zip(&part.episode.frames) {
            assert_eq!(bits(a), bits(b));
        }
    }
}
