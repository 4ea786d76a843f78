//! The fast read path against the reference: the projection decoder (`log::project`) against
//! `serde_json`'s full decode, and the indexed MCAP reader (`log::indexed`) against the linear
//! pass.
//!
//! - every fixture episode checked both ways gives the identical report and per-frame JSON
//!   Lines (with and without `--compare-labels`, one and two decode threads);
//! - every fixture frame: the scanner accepts it, and its projected state gives bit-identical
//!   verdicts and margins for every atom;
//! - random frames (escaped and unicode keys, exponents, integers, nulls, unknown nested fields,
//!   shuffled keys, whitespace) and mutated frames: the scanner accepts only what `serde_json`
//!   accepts, and then gives the same values;
//! - the projection on every kind of spec (tabletop, navigation, rope, LIBERO-90, BEHAVIOR):
//!   random frames give the full decode's verdicts and margins;
//! - malformed frames: an error with the byte position, and `serde_json`'s message through the
//!   fallback;
//! - MCAP files with a summary are read through their chunk indexes, files without one (or with
//!   a corrupt one) linearly, and both give the same records, errors and offsets.

use evwm_logs::check::{CheckOptions, Checker, LogReport};
use evwm_logs::log::indexed;
use evwm_logs::log::project::{decode_state, decode_state_or_full, Projection, StateFrame};
use evwm_logs::log::{Decoded, LogError, LogReader, RecordKind};
use evwm_tests::{episode_logs, fixture_frames, shared, temp_dir, Rng};
use evwm_verify::eval::Interpreter;
use evwm_verify::state::{Frame, Record, Scene};
use evwm_verify::world::WorldState;
use evwm_verify::Profile;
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
    let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
    (g, text)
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

/// A report and its per-frame JSON Lines.
fn check(c: &Checker, path: &Path) -> (String, Vec<u8>) {
    let mut jsonl = Vec::new();
    let r: LogReport = c.check_path(path, "log", &mut |f| f.write_jsonl(&mut jsonl));
    (serde_json::to_string(&r).unwrap(), jsonl)
}

#[test]
fn fixture_reports_are_identical_both_ways() {
    let mut logs = 0;
    for (task, dir) in tasks() {
        let (g, text) = compile(&task);
        for labels in [false, true] {
            for threads in [0, 2] {
                let opts = CheckOptions {
                    compare_labels: labels,
                    decode_threads: threads,
                    ..Default::default()
                };
                let fast = Checker::new(&g, &text, opts.clone());
                let full = Checker::new(&g, &text, opts).with_full_decode(true);
                for log in episode_logs(&dir) {
                    let a = check(&fast, &log);
                    let b = check(&full, &log);
                    assert_eq!(
                        a.0,
                        b.0,
                        "{} labels={labels} threads={threads}",
                        log.display()
                    );
                    assert_eq!(
                        a.1,
                        b.1,
                        "{} labels={labels} threads={threads}",
                        log.display()
                    );
                    if labels {
                        let v: serde_json::Value = serde_json::from_str(&a.0).unwrap();
                        assert_eq!(v["labels"]["disagree"], 0, "{}", log.display());
                        assert!(v["labels"]["compared"].as_u64().unwrap() > 0);
                    }
                    logs += 1;
                }
            }
        }
    }
    assert!(logs >= 4 * 50, "{logs}");
}

/// Raw frame records of a log, with its scene.
fn raw_frames(path: &Path) -> (Option<Scene>, Vec<Vec<u8>>) {
    let mut r = LogReader::open_linear(path).unwrap();
    let (mut scene, mut frames) = (None, Vec::new());
    while let Some(raw) = r.next_raw() {
        let raw = raw.unwrap();
        match raw.kind {
            RecordKind::Scene => {
                if let Ok(Record::Scene(s)) = raw.decode(0) {
                    scene = Some(s);
                }
            }
            RecordKind::Frame => frames.push(raw.data),
        }
    }
    (scene, frames)
}

/// Every atom of the graph on the full frame and the decoded state: identical verdicts and
/// margin bits.
fn same_atoms(it: &Interpreter, g: &evwm_compiler::Graph, a: &Frame, sb: &WorldState) -> bool {
    let sa = it.state(a);
    let sb = sb.clone();
    [Profile::Libero, Profile::Strict].iter().all(|&p| {
        (0..g.atoms.len()).all(|i| {
            let id = evwm_compiler::graph::AtomId::from_index(i);
            let (x, y) = (it.atom(&sa, p, id), it.atom(&sb, p, id));
            x.truth == y.truth && x.margin.to_bits() == y.margin.to_bits()
        }) && {
            let (x, y) = (it.goal(&sa, p), it.goal(&sb, p));
            x.truth == y.truth && x.margin.to_bits() == y.margin.to_bits()
        }
    })
}

/// The everything-projection (`--compare-labels`) gives exactly `Layout::state` and the labels.
fn same_everything(it: &Interpreter, full: &Frame, every: &StateFrame) -> bool {
    format!("{:?}", it.state(full)) == format!("{:?}", every.state)
        && every.labels == full.labels
        && every.frame == full.frame
        && every.t.to_bits() == full.t.to_bits()
}

#[test]
fn every_fixture_frame_projects_to_the_same_verdicts() {
    let mut frames = 0;
    for (task, dir) in tasks() {
        let (g, _) = compile(&task);
        for log in episode_logs(&dir) {
            let (scene, raws) = raw_frames(&log);
            let it = Interpreter::new(&g, scene.as_ref());
            let proj = Projection::new(&g, scene.as_ref(), false);
            let all = Projection::new(&g, scene.as_ref(), true);
            for data in &raws {
                let full: Frame = serde_json::from_slice(data).unwrap();
                let fast = decode_state(data, &proj).expect("the scanner reads real frames");
                assert!(same_atoms(&it, &g, &full, &fast.state), "{}", log.display());
                assert!(fast.labels.is_empty());
                assert_eq!(
                    (fast.frame, fast.t.to_bits()),
                    (full.frame, full.t.to_bits())
                );
                let every = decode_state(data, &all).unwrap();
                assert!(same_everything(&it, &full, &every), "{}", log.display());
                frames += 1;
            }
        }
    }
    assert!(frames > 5000, "{frames}");
}

// ---- random and mutated frames ----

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
];
const JOINTS: &[&str] = &[
    "wooden_cabinet_1_top_level",
    "wooden_cabinet_1_middle_level",
    "flat_stove_1_button",
    "nope",
];

/// A JSON string for `s`, sometimes with every character `\u`-escaped.
fn jstr(r: &mut Rng, s: &str) -> String {
    if r.below(4) == 0 {
        let mut out = String::from("\"");
        for u in s.encode_utf16() {
            out.push_str(&format!("\\u{u:04x}"));
        }
        out.push('"');
        out
    } else {
        serde_json::to_string(s).unwrap()
    }
}

fn jnum(r: &mut Rng) -> String {
    let x = r.range(-2.0, 2.0);
    match r.below(14) {
        // What writers emit most (fixed digits, zero fractions): the scanner's branch-free
        // decimal path.
        12 => format!("{x:.*}", 1 + r.below(7) as usize),
        13 => format!(
            "{}.{}",
            r.below(3) as i64 - 1,
            "0".repeat(1 + r.below(7) as usize)
        ),
        0 => format!("{}", r.below(5)),
        1 => format!("-{}", r.below(5)),
        2 => format!("{x:e}"),
        3 => format!("{:.3}E+{}", x, r.below(3)),
        4 => format!("{}e-{}", (x * 1e6) as i64, r.below(9)),
        5 => "-0".into(),
        6 => "-0.0".into(),
        7 => format!("{:.20}", x),
        8 => "12345678901234567890123".into(),
        9 => format!("{x:.17}"),
        _ => format!("{x}"),
    }
}

fn ws(r: &mut Rng) -> &'static str {
    [" ", "", "", "\n", "\t ", "\r\n  "][r.below(6) as usize]
}

fn jarray(r: &mut Rng, n: usize) -> String {
    let v: Vec<String> = (0..n).map(|_| jnum(r)).collect();
    format!("[{}{}]", ws(r), v.join(&format!(",{}", ws(r))))
}

fn junk(r: &mut Rng, depth: u32) -> String {
    match if depth > 3 { r.below(4) } else { r.below(7) } {
        0 => "null".into(),
        1 => jnum(r),
        2 => jstr(r, "x\"y\\z\n\u{e9}"),
        3 => "true".into(),
        4 => format!("[{}, {}]", junk(r, depth + 1), junk(r, depth + 1)),
        5 => format!(
            "{{\"k\": {}, \"\": {}}}",
            junk(r, depth + 1),
            junk(r, depth + 1)
        ),
        _ => "[]".into(),
    }
}

fn random_frame(r: &mut Rng) -> String {
    let mut fields: Vec<String> = vec![
        format!("{}:{}", jstr(r, "type"), jstr(r, "frame")),
        format!("\"t\":{}", jnum(r)),
    ];
    if r.below(3) > 0 {
        fields.push(if r.below(5) == 0 {
            "\"frame\":null".into()
        } else {
            format!("\"frame\":{}", r.below(1000))
        });
    }
    if r.below(4) > 0 {
        let mut poses = Vec::new();
        for _ in 0..r.below(6) {
            let name = r.pick(NAMES).to_string();
            let mut p = vec![format!("{}:{}", jstr(r, "pos"), jarray(r, 3))];
            match r.below(4) {
                0 => p.push(format!("{}:{}", jstr(r, "quat_wxyz"), jarray(r, 4))),
                1 => p.push(format!("{}:{}", jstr(r, "rot"), jarray(r, 9))),
                2 => p.push(format!("{}:null", jstr(r, "quat_wxyz"))),
                _ => {}
            }
            if r.below(4) == 0 {
                p.push(format!("\"extra\":{}", junk(r, 0)));
            }
            if r.below(2) == 0 {
                p.reverse();
            }
            poses.push(format!("{}:{{{}}}", jstr(r, &name), p.join(",")));
        }
        fields.push(format!(
            "\"poses\":{{{}}}",
            poses.join(&format!(",{}", ws(r)))
        ));
    }
    if r.below(3) > 0 {
        let j: Vec<String> = (0..r.below(4))
            .map(|_| {
                let n = r.pick(JOINTS);
                format!("{}:{}", jstr(r, n), jnum(r))
            })
            .collect();
        fields.push(format!("\"joints\":{{{}}}", j.join(",")));
    }
    match r.below(4) {
        0 => fields.push("\"contacts\":null".into()),
        1 => {
            let c: Vec<String> = (0..r.below(4))
                .map(|_| {
                    let (a, b) = (r.pick(NAMES), r.pick(NAMES));
                    format!("[{}, {}]", jstr(r, a), jstr(r, b))
                })
                .collect();
            fields.push(format!("\"contacts\":[{}]", c.join(",")));
        }
        _ => {}
    }
    if r.below(3) == 0 {
        let n = r.below(8) as usize;
        fields.push(format!("\"action\":{}", jarray(r, n)));
    }
    if r.below(3) == 0 {
        let l: Vec<String> = (0..r.below(4))
            .map(|k| {
                let v = ["true", "false", "null", "0.5", "3", "1e2"][r.below(6) as usize];
                format!("\"(on plate_{k} main_table)\":{v}")
            })
            .collect();
        fields.push(format!("\"labels\":{{{}}}", l.join(",")));
    }
    if r.below(4) == 0 {
        fields.push("\"facts\":[[\"cooked\",\"egg_1\"],[]]".into());
    }
    if r.below(3) == 0 {
        fields.push(format!("\"unknown_field\":{}", junk(r, 0)));
    }
    // Shuffle.
    for i in (1..fields.len()).rev() {
        let j = r.below(i as u64 + 1) as usize;
        fields.swap(i, j);
    }
    format!(
        "{}{{{}}}{}",
        ws(r),
        fields.join(&format!(",{}", ws(r))),
        ws(r)
    )
}

/// The scanner's answer agrees with the full decoder's: it never accepts what serde rejects,
/// and what it accepts has the full decode's values (verdicts for the projection; the whole
/// state and labels for the everything-projection).
fn agree(
    it: &Interpreter,
    g: &evwm_compiler::Graph,
    proj: &Projection,
    all: &Projection,
    data: &[u8],
) -> (bool, bool) {
    let full = serde_json::from_slice::<Frame>(data);
    let fast = decode_state(data, proj);
    let every = decode_state(data, all);
    for r in [&fast, &every] {
        if let (Err(e), Ok(_)) = (&full, r) {
            panic!(
                "scanner accepted what serde rejects ({e}): {}",
                String::from_utf8_lossy(data)
            );
        }
    }
    if let (Ok(f), Ok(p)) = (&full, &fast) {
        assert!(
            same_atoms(it, g, f, &p.state),
            "{}",
            String::from_utf8_lossy(data)
        );
        assert_eq!((p.frame, p.t.to_bits()), (f.frame, f.t.to_bits()));
    }
    if let (Ok(f), Ok(e)) = (&full, &every) {
        assert!(
            same_everything(it, f, e),
            "{}",
            String::from_utf8_lossy(data)
        );
    }
    // The fallback gives serde's answer exactly.
    match (decode_state_or_full(data, proj), full) {
        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
        (Ok(_), Ok(_)) => {}
        (a, b) => panic!("{a:?} vs {b:?}"),
    }
    (fast.is_ok(), every.is_ok())
}

fn drawer_setup() -> (evwm_compiler::Graph, Scene) {
    let task = "open_the_top_drawer_and_put_the_bowl_inside";
    let (g, _) = compile(task);
    let log = shared()
        .join("fixtures/libero-logs")
        .join(task)
        .join("episode_07_teleport.jsonl");
    let (scene, _) = raw_frames(&log);
    (g, scene.unwrap())
}

#[test]
fn random_frames_agree_with_serde() {
    let (g, scene) = drawer_setup();
    let it = Interpreter::new(&g, Some(&scene));
    let proj = Projection::new(&g, Some(&scene), false);
    let all = Projection::new(&g, Some(&scene), true);
    let mut r = Rng::new(7);
    let (mut accepted, mut n) = (0, 0);
    for _ in 0..20_000 {
        let s = random_frame(&mut r);
        let (a, _) = agree(&it, &g, &proj, &all, s.as_bytes());
        accepted += usize::from(a);
        n += 1;
    }
    // Most are valid and read by the scanner itself, not the fallback.
    assert!(accepted * 10 > n * 8, "{accepted} of {n}");
}

/// The raw frame records of the drawer task's first fixture episode.
fn drawer_episode_frames() -> Vec<Vec<u8>> {
    let task = "open_the_top_drawer_and_put_the_bowl_inside";
    let path = shared()
        .join("fixtures/libero-logs")
        .join(task)
        .join("episode_00_init_scripted.mcap");
    raw_frames(&path).1
}

#[test]
fn mutated_frames_agree_with_serde() {
    let (g, scene) = drawer_setup();
    let it = Interpreter::new(&g, Some(&scene));
    let proj = Projection::new(&g, Some(&scene), false);
    let all = Projection::new(&g, Some(&scene), true);
    let raws = drawer_episode_frames();
    let mut r = Rng::new(11);
    let alphabet = b"{}[]:,\"\\ 0123456789.eE+-tfnulrsa\x00\xff\xc3\xa9";
    let (mut rejected, mut n) = (0, 0);
    for k in 0..30_000 {
        let mut b = if k % 3 == 0 {
            random_frame(&mut r).into_bytes()
        } else {
            raws[r.below(raws.len() as u64) as usize].clone()
        };
        for _ in 0..1 + r.below(3) {
            if b.is_empty() {
                break;
            }
            let i = r.below(b.len() as u64) as usize;
            match r.below(4) {
                0 => b[i] = alphabet[r.below(alphabet.len() as u64) as usize],
                1 => {
                    b.remove(i);
                }
                2 => b.insert(i, alphabet[r.below(alphabet.len() as u64) as usize]),
                _ => b.truncate(i),
            }
        }
        let (a, _) = agree(&it, &g, &proj, &all, &b);
        rejected += usize::from(!a);
        n += 1;
    }
    assert!(rejected * 4 > n, "mutations are caught ({rejected} of {n})");
}

/// Frames exactly as our writer writes them (`serde_json`, no whitespace: the form the
/// scanner's whole-pose and whole-array fast paths read), from the fixture episode, as they
/// are and mutated: the scanner agrees with serde on every one.
#[test]
fn writer_form_frames_agree_with_serde() {
    let (g, scene) = drawer_setup();
    let it = Interpreter::new(&g, Some(&scene));
    let proj = Projection::new(&g, Some(&scene), false);
    let all = Projection::new(&g, Some(&scene), true);
    let raws = drawer_episode_frames();
    let written: Vec<Vec<u8>> = raws
        .iter()
        .map(|b| serde_json::to_vec(&serde_json::from_slice::<Frame>(b).unwrap()).unwrap())
        .collect();
    for b in &written {
        let (a, e) = agree(&it, &g, &proj, &all, b);
        assert!(a && e, "{}", String::from_utf8_lossy(b));
    }
    let mut r = Rng::new(23);
    let alphabet = b"{}[]:,\"0123456789.-eE ";
    let (mut rejected, mut n) = (0, 0);
    for _ in 0..20_000 {
        let mut b = written[r.below(written.len() as u64) as usize].clone();
        for _ in 0..1 + r.below(2) {
            // Mostly inside the poses, where the fast paths are.
            let end = b.len().min(2000);
            let i = r.below(end as u64) as usize;
            match r.below(3) {
                0 => b[i] = alphabet[r.below(alphabet.len() as u64) as usize],
                1 => {
                    b.remove(i);
                }
                _ => b.insert(i, alphabet[r.below(alphabet.len() as u64) as usize]),
            }
        }
        let (a, _) = agree(&it, &g, &proj, &all, &b);
        rejected += usize::from(!a);
        n += 1;
    }
    assert!(rejected * 4 > n, "mutations are caught ({rejected} of {n})");
}

#[test]
fn malformed_frames_report_the_byte_position() {
    let (g, scene) = drawer_setup();
    let proj = Projection::new(&g, Some(&scene), false);
    let cases: &[(&str, usize)] = &[
        (r#"{"type":"frame","t":1,}"#, 22),
        (r#"{"type":"frame","t":01}"#, 21),
        (r#"{"type":"frame","t":1.}"#, 22),
        (r#"{"type":"frame","t":1e}"#, 22),
        (r#"{"type":"frame","t":1e999}"#, 25),
        (r#"{"type":"frame","t":"1"}"#, 20),
        (r#"{"type":"frame","t":1,"t":2}"#, 26),
        (r#"{"type":"frame"}"#, 16),
        (r#"{"type":"scene","t":1}"#, 15),
        (r#"{"type":"frame","t":1} x"#, 23),
        (r#"{"type":"frame","t":1,"poses":{"a":{"pos":[1,2]}}}"#, 46),
        (
            r#"{"type":"frame","t":1,"poses":{"a":{"pos":[1,2,3,4]}}}"#,
            48,
        ),
        (
            r#"{"type":"frame","t":1,"poses":{"a":{"quat_wxyz":[1,2,3,4]}}}"#,
            58,
        ),
        (r#"{"type":"frame","t":1,"poses":null}"#, 30),
        (r#"{"type":"frame","t":1,"frame":-1}"#, 30),
        (r#"{"type":"frame","t":1,"frame":1.5}"#, 30),
        (r#"{"type":"frame","t":1,"action":[1,"x"]}"#, 34),
        (r#"{"type":"frame","t":1,"labels":{"a":"yes"}}"#, 36),
        (r#"{"type":"frame","t":1,"contacts":[["a"]]}"#, 38),
        (r#"{"type":"frame","t":1,"x":[1,2}"#, 30),
        (r#"{"type":"frame","t":1,"x":"\q"}"#, 28),
        ("{\"type\":\"frame\",\"t\":1,\"x\":\"a\u{1}\"}", 28),
        (r#"{"type":"frame","t":1,"x":tru}"#, 26),
        (r#"{"type":"frame","t":1"#, 21),
    ];
    let mut wrong = Vec::new();
    for &(text, pos) in cases {
        let e = decode_state(text.as_bytes(), &proj).expect_err(text);
        if e.pos != pos {
            wrong.push(format!("{text}: {e} (want {pos})"));
        }
        let serde = serde_json::from_str::<Frame>(text).expect_err(text);
        let ours = decode_state_or_full(text.as_bytes(), &proj).expect_err(text);
        assert_eq!(ours.to_string(), serde.to_string());
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    let bad_utf8 = b"{\"type\":\"frame\",\"t\":1,\"poses\":{\"\xff\":{\"pos\":[1,2,3]}}}";
    assert_eq!(decode_state(bad_utf8, &proj).unwrap_err().pos, 32);
    // Shapes serde reads and the scanner leaves to it: the fallback reads them (a lone
    // surrogate in an ignored string, which serde skips unchecked; a pose as an array).
    let lone = r#"{"type":"frame","t":1,"x":"\ud800"}"#;
    assert_eq!(decode_state(lone.as_bytes(), &proj).unwrap_err().pos, 33);
    let Ok(Decoded::Record(Record::Frame(f))) = decode_state_or_full(lone.as_bytes(), &proj) else {
        panic!("the fallback reads it")
    };
    assert_eq!(f.t, 1.0);
    let arr = r#"{"type":"frame","t":1,"poses":{"plate_1":[[1,2,3]]}}"#;
    assert!(decode_state(arr.as_bytes(), &proj).is_err());
    let Ok(Decoded::Record(Record::Frame(f))) = decode_state_or_full(arr.as_bytes(), &proj) else {
        panic!("the fallback reads it")
    };
    assert_eq!(f.poses["plate_1"].pos, [1.0, 2.0, 3.0]);
}

// ---- the indexed MCAP path ----

/// An evwm MCAP log with small chunks (so there are many), with or without a summary.
fn write_mcap(scene: &Scene, frames: &[Frame], chunk: u64, summary: bool) -> Vec<u8> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(chunk))
        .emit_summary_records(summary)
        .emit_summary_offsets(summary)
        .emit_chunk_indexes(summary)
        .emit_statistics(summary);
    let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
    let s = w.add_schema("evwm.scene/1", "jsonschema", b"{}").unwrap();
    let f = w.add_schema("evwm.frame/1", "jsonschema", b"{}").unwrap();
    let none = Default::default();
    let sc = w.add_channel(s, "/evwm/scene", "json", &none).unwrap();
    let fc = w.add_channel(f, "/evwm/frame", "json", &none).unwrap();
    let other = w.add_channel(f, "/other", "cbor", &none).unwrap();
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
    for (i, fr) in frames.iter().enumerate() {
        msg(&mut w, fc, &serde_json::to_vec(fr).unwrap(), i as u64);
        if i % 50 == 0 {
            msg(&mut w, other, b"\x00\x01", i as u64);
        }
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// All records of a reader, and its error.
fn read_all(mut r: LogReader) -> (Vec<Record>, Option<LogError>, usize) {
    let mut out = Vec::new();
    let mut err = None;
    for rec in r.by_ref() {
        match rec {
            Ok(x) => out.push(x),
            Err(e) => {
                err = Some(e);
                break;
            }
        }
    }
    (out, err, r.frames_read())
}

fn file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn indexed_and_linear_reads_agree() {
    let tmp = temp_dir("fast-decode-indexed");
    let dir = tmp.path();
    let (scene, frames) = fixture_frames(1200);
    let with = write_mcap(&scene, &frames, 32 << 10, true);
    let without = write_mcap(&scene, &frames, 32 << 10, false);
    let p_with = file(dir, "with.mcap", &with);
    let p_without = file(dir, "without.mcap", &without);
    let plan = indexed::plan(&std::fs::File::open(&p_with).unwrap()).expect("a summary");
    assert!(plan.chunks.len() > 20, "{} chunks", plan.chunks.len());
    assert!(indexed::plan(&std::fs::File::open(&p_without).unwrap()).is_none());
    let r = LogReader::open(&p_with).unwrap();
    assert!(r.is_indexed());
    let (a, e, n) = read_all(r);
    assert!(e.is_none());
    assert_eq!(n, 1200);
    assert_eq!(a.len(), 1201);
    let r = LogReader::open(&p_without).unwrap();
    assert!(!r.is_indexed());
    assert_eq!(read_all(r).0, a);
    assert_eq!(read_all(LogReader::open_linear(&p_with).unwrap()).0, a);
    // Our own writer's files have a summary too.
    let ours = dir.join("ours.mcap");
    {
        let info = evwm_logs::record::LogInfo::default();
        let out = std::io::BufWriter::new(std::fs::File::create(&ours).unwrap());
        let mut w = evwm_logs::record::McapLogWriter::new(out, &info).unwrap();
        w.scene(&scene).unwrap();
        for f in &frames {
            w.frame(f).unwrap();
        }
        w.finish().unwrap();
    }
    assert!(LogReader::open(&ours).unwrap().is_indexed());
    assert_eq!(read_all(LogReader::open(&ours).unwrap()).0, a);

    // Without its footer the file is read linearly, up to the break.
    let cut = file(dir, "cut.mcap", &with[..with.len() - 1]);
    let r = LogReader::open(&cut).unwrap();
    assert!(!r.is_indexed());
    let (rc, ec, nc) = read_all(r);
    assert_eq!((rc.len(), nc), (1201, 1200), "every chunk is whole");
    assert!(ec.unwrap().message.contains("MCAP"));
    assert_eq!(rc, a);

    // Cut anywhere (the summary is gone or broken), flip bytes anywhere (in a chunk, between
    // chunks, in the summary), or break one frame's JSON: the indexed reader gives exactly the
    // linear pass's records, error, offset and frame count.
    let mut rng = Rng::new(5);
    let mut cases: Vec<Vec<u8>> = Vec::new();
    for k in 0..40 {
        cases.push(with[..with.len() * k / 40].to_vec());
    }
    for _ in 0..60 {
        let mut b = with.clone();
        let i = rng.below(b.len() as u64) as usize;
        b[i] ^= 1 << rng.below(8);
        cases.push(b);
    }
    // A frame that does not decode, in a later chunk (uncompressed chunks, so the JSON can be
    // edited in place).
    let mut plain = {
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(32 << 10));
        let mut w = opts.create(Cursor::new(Vec::new())).unwrap();
        let f = w.add_schema("evwm.frame/1", "jsonschema", b"{}").unwrap();
        let fc = w
            .add_channel(f, "/evwm/frame", "json", &Default::default())
            .unwrap();
        for (i, fr) in frames.iter().enumerate() {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: fc,
                    sequence: i as u32,
                    log_time: i as u64,
                    publish_time: i as u64,
                },
                &serde_json::to_vec(fr).unwrap(),
            )
            .unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    };
    let needle = b"\"frame\":900,";
    let at = plain
        .windows(needle.len())
        .position(|w| w == needle)
        .unwrap();
    plain[at + 8] = b'x';
    cases.push(plain);
    let mut differ = 0;
    for (k, bytes) in cases.iter().enumerate() {
        let p = file(dir, &format!("case{k}.mcap"), bytes);
        let (Ok(a), Ok(b)) = (LogReader::open(&p), LogReader::open_linear(&p)) else {
            continue;
        };
        let indexed = a.is_indexed();
        let (ra, ea, na) = read_all(a);
        let (rb, eb, nb) = read_all(b);
        assert_eq!(ea, eb, "case {k} (indexed: {indexed})");
        assert_eq!((ra.len(), na), (rb.len(), nb), "case {k}");
        assert!(ra == rb, "case {k}");
        differ += usize::from(ea.is_some());
    }
    assert!(differ > 20, "{differ} cases with errors");
    let last = dir.join(format!("case{}.mcap", cases.len() - 1));
    let e = read_all(LogReader::open(&last).unwrap()).1.unwrap();
    assert!(e.message.contains("bad frame record"), "{}", e.message);
    assert_eq!(e.frames_read, 900);

    // The checker gives the same report on every case, sequential and on two threads, as the
    // reference (linear, full decode).
    let (g, text) = compile("open_the_top_drawer_and_put_the_bowl_inside");
    for labels in [false, true] {
        let opts = |t| CheckOptions {
            compare_labels: labels,
            decode_threads: t,
            explain: Some(7),
            ..Default::default()
        };
        let reference = Checker::new(&g, &text, opts(0)).with_full_decode(true);
        let seq = Checker::new(&g, &text, opts(0));
        let par = Checker::new(&g, &text, opts(2));
        // Every third case, and the last (the bad frame).
        for k in (0..cases.len()).filter(|k| k % 3 == 0 || k + 1 == cases.len()) {
            let p = dir.join(format!("case{k}.mcap"));
            let want = check(&reference, &p);
            assert_eq!(check(&seq, &p), want, "case {k}");
            assert_eq!(check(&par, &p), want, "case {k}");
        }
        for p in [&p_with, &p_without, &ours] {
            let want = check(&reference, p);
            assert_eq!(check(&seq, p), want);
            assert_eq!(check(&par, p), want);
        }
    }
}

#[test]
fn python_fixtures_read_the_same_either_way() {
    let (mut indexed_files, mut mcaps) = (0, 0);
    for (_, dir) in tasks() {
        for log in episode_logs(&dir) {
            if log.extension().and_then(|e| e.to_str()) != Some("mcap") {
                continue;
            }
            mcaps += 1;
            let a = LogReader::open(&log).unwrap();
            indexed_files += usize::from(a.is_indexed());
            let b = LogReader::open_linear(&log).unwrap();
            let (ra, ea, _) = read_all(a);
            let (rb, eb, _) = read_all(b);
            assert!(ea.is_none() && eb.is_none());
            assert!(ra == rb, "{}", log.display());
        }
    }
    assert!(mcaps > 40);
    eprintln!("{indexed_files} of {mcaps} Python-written fixtures have a usable summary");
}

/// The projection's reading of the kernels, on every kind of spec: the project's own specs
/// (LIBERO tabletop, navigation, the deformable rope), LIBERO-90 and BEHAVIOR (symbolic, read
/// from facts). Random frames over each layout's entities, joints and predicates: the projected
/// state gives the full decode's verdicts and margins for every atom and the goal.
#[test]
fn projection_agrees_on_every_kind_of_spec() {
    let domains = evwm_tests::stdlib();
    let mut specs = evwm_tests::files(&evwm_tests::repo().join("specs"), "bddl");
    let mut libero90 = evwm_tests::files(&shared().join("corpus/libero/libero_90"), "bddl");
    libero90.sort();
    specs.extend(libero90.into_iter().step_by(9));
    let mut behavior = evwm_tests::files(&shared().join("corpus/behavior"), "bddl");
    behavior.sort();
    specs.extend(behavior.into_iter().step_by(4));
    // LIBERO-goal specs without their `:init`: the regions' parents (cabinet, stove, rack)
    // are then no atom's argument, only read through contacts.
    let mut variants: Vec<(PathBuf, String)> = specs
        .iter()
        .map(|p| (p.clone(), std::fs::read_to_string(p).unwrap()))
        .collect();
    for p in evwm_tests::files(&shared().join("corpus/libero/libero_goal"), "bddl") {
        let text = std::fs::read_to_string(&p).unwrap();
        if let Some(a) = text.find("(:init") {
            let mut depth = 0;
            let end = text[a..]
                .char_indices()
                .find_map(|(i, c)| {
                    match c {
                        '(' => depth += 1,
                        ')' => depth -= 1,
                        _ => {}
                    }
                    (depth == 0).then_some(a + i + 1)
                })
                .unwrap();
            variants.push((p, format!("{}{}", &text[..a], &text[end..])));
        }
    }
    let mut r = Rng::new(23);
    let (mut checked, mut kinds) = (0, std::collections::BTreeSet::new());
    let mut without_init = 0;
    for (spec, text) in &variants {
        let Some(g) = evwm_compiler::compile(text, &domains).graph else {
            continue;
        };
        without_init += usize::from(g.init.is_empty());
        kinds.insert(g.domain.clone());
        // The rope's links and the target's points are scene entities (parts of the rope and
        // of the goal), as the rope simulator writes them.
        let mut scenes = vec![None];
        if g.domain == "deformable" {
            use evwm_verify::state::{SceneEntity, SceneKind};
            let mut sc = Scene::new();
            sc.entities
                .insert("rope_1".into(), SceneEntity::new(SceneKind::Object));
            sc.entities
                .insert("rope_1_goal".into(), SceneEntity::new(SceneKind::Fixture));
            for i in 0..6 {
                let mut link = SceneEntity::new(SceneKind::Object);
                link.parent = Some(Some("rope_1".into()));
                sc.entities.insert(format!("rope_1_link_{i}"), link);
                let mut pt = SceneEntity::new(SceneKind::Site);
                pt.parent = Some(Some("rope_1_goal".into()));
                sc.entities.insert(format!("rope_1_goal_{i}"), pt);
            }
            scenes.push(Some(sc));
        }
        for scene in &scenes {
            let it = Interpreter::new(&g, scene.as_ref());
            let proj = Projection::new(&g, scene.as_ref(), false);
            let layout = Projection::new(&g, scene.as_ref(), true).layout().clone();
            let names: Vec<String> = layout
                .entities()
                .iter()
                .map(|e| e.name.clone())
                .chain(["not_in_the_spec".to_string()])
                .collect();
            for _ in 0..60 {
                let mut poses = Vec::new();
                for n in &names {
                    if r.below(5) == 0 {
                        continue;
                    }
                    // Mostly close together and upright, so that on/in decisions and contacts matter
                    // (margins near zero), sometimes anywhere.
                    let pos = if r.below(4) > 0 {
                        format!(
                            "[{:.4},{:.4},{:.4}]",
                            r.range(-0.02, 0.02),
                            r.range(-0.02, 0.02),
                            r.range(0.0, 0.12)
                        )
                    } else {
                        jarray(&mut r, 3)
                    };
                    let mut p = format!("\"pos\":{pos}");
                    match r.below(5) {
                        0 => p.push_str(&format!(",\"quat_wxyz\":{}", jarray(&mut r, 4))),
                        1 => p.push_str(&format!(",\"rot\":{}", jarray(&mut r, 9))),
                        2 => p.push_str(",\"quat_wxyz\":[1,0,0,0]"),
                        3 => p.push_str(",\"rot\":[1,0,0,0,1,0,0,0,1]"),
                        _ => {}
                    }
                    poses.push(format!("{}:{{{p}}}", serde_json::to_string(n).unwrap()));
                }
                let mut joints: Vec<String> = Vec::new();
                for j in layout.joint_names() {
                    if r.below(4) > 0 {
                        let q = jnum(&mut r);
                        joints.push(format!("{}:{q}", serde_json::to_string(j).unwrap()));
                    }
                }
                let contacts: Vec<String> = (0..r.below(12))
                    .map(|_| {
                        let a = &names[r.below(names.len() as u64) as usize];
                        let b = &names[r.below(names.len() as u64) as usize];
                        format!(
                            "[{},{}]",
                            serde_json::to_string(a).unwrap(),
                            serde_json::to_string(b).unwrap()
                        )
                    })
                    .collect();
                let facts: Vec<String> = (0..r.below(12))
                    .filter_map(|_| {
                        let preds = layout.predicates();
                        if preds.is_empty() {
                            return None;
                        }
                        let p = &preds[r.below(preds.len() as u64) as usize];
                        let args: Vec<String> = (0..1 + r.below(2))
                            .map(|_| {
                                serde_json::to_string(&names[r.below(names.len() as u64) as usize])
                                    .unwrap()
                            })
                            .collect();
                        Some(format!(
                            "[{},{}]",
                            serde_json::to_string(p).unwrap(),
                            args.join(",")
                        ))
                    })
                    .collect();
                let mut fields = vec![
                    "\"type\":\"frame\"".to_string(),
                    format!("\"t\":{}", r.below(100)),
                    format!("\"poses\":{{{}}}", poses.join(",")),
                    format!("\"joints\":{{{}}}", joints.join(",")),
                ];
                if r.below(4) > 0 {
                    fields.push(format!("\"contacts\":[{}]", contacts.join(",")));
                }
                if r.below(4) > 0 {
                    fields.push(format!("\"facts\":[{}]", facts.join(",")));
                }
                let text = format!("{{{}}}", fields.join(","));
                let full: Frame = serde_json::from_str(&text).unwrap();
                let fast = decode_state(text.as_bytes(), &proj).expect("the scanner reads it");
                assert!(
                    same_atoms(&it, &g, &full, &fast.state),
                    "{}: {text}",
                    spec.display()
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked}");
    assert!(without_init >= 10, "{without_init}");
    for k in ["robosuite", "navigation", "deformable", "omnigibson"] {
        assert!(kinds.contains(k), "{kinds:?}");
    }
}
