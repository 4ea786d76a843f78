//! `evwm check` through its library API: the LIBERO fixtures (every label agrees, MCAP and JSON
//! Lines copies give the same report), and broken logs — cut at many offsets, flipped bytes,
//! wrong schemas, empty files — end with an error that names where reading broke and keep the
//! results of the frames read before it, never a panic. Also the writer: write → read → check
//! round trips.

use evwm_logs::check::{CheckOptions, Checker, LogReport, Outcome};
use evwm_logs::log::{read_episode, LogReader};
use evwm_logs::record::{JsonlLogWriter, LogInfo, McapLogWriter};
use evwm_tests::shared;
use evwm_verify::state::{Frame, Scene};
use evwm_verify::{Eval, Profile, Truth};
use std::io::Cursor;
use std::path::{Path, PathBuf};

const TASK: &str = "open_the_top_drawer_and_put_the_bowl_inside";

fn graph(task: &str) -> (evwm_compiler::Graph, String) {
    let (domains, _) = evwm_stdlib::domain_set();
    let path = shared()
        .join("corpus/libero/libero_goal")
        .join(format!("{task}.bddl"));
    let text = std::fs::read_to_string(path).unwrap();
    let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
    (g, text)
}

fn constraints_graph() -> (evwm_compiler::Graph, String) {
    let (domains, _) = evwm_stdlib::domain_set();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/check/drawer_constraints.bddl");
    let text = std::fs::read_to_string(path).unwrap();
    let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
    (g, text)
}

fn fixture(task: &str, file: &str) -> PathBuf {
    shared().join("fixtures/libero-logs").join(task).join(file)
}

/// Per-frame (goal, atoms) verdicts seen by the callback.
type Trace = Vec<(u64, Eval, Vec<Eval>)>;

fn check_bytes(c: &Checker, bytes: Vec<u8>) -> (LogReport, Trace) {
    let mut trace = Vec::new();
    let report = match LogReader::new(Cursor::new(bytes)) {
        Ok(r) => c.check_reader("mem", r, &mut |f| {
            trace.push((f.frame, f.goal, f.atoms.to_vec()))
        }),
        Err(e) => c.check_records("mem", None, std::iter::once(Err(e)), &mut |_| {}),
    };
    (report, trace)
}

fn same_eval(a: &Eval, b: &Eval) -> bool {
    a.truth == b.truth && (a.margin == b.margin || (a.margin.is_nan() && b.margin.is_nan()))
}

fn same_trace(a: &[(u64, Eval, Vec<Eval>)], b: &[(u64, Eval, Vec<Eval>)]) -> bool {
    a.len() <= b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.0 == y.0
                && same_eval(&x.1, &y.1)
                && x.2.len() == y.2.len()
                && x.2.iter().zip(&y.2).all(|(p, q)| same_eval(p, q))
        })
}

#[test]
fn every_fixture_label_agrees_through_the_check_api() {
    let root = shared().join("fixtures/libero-logs");
    let mut tasks: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    tasks.sort();
    let (mut logs, mut labels, mut mcap, mut jsonl) = (0, 0, 0, 0);
    for task in &tasks {
        let name = task.file_name().unwrap().to_str().unwrap();
        let (g, text) = graph(name);
        let c = Checker::new(
            &g,
            &text,
            CheckOptions {
                profile: Profile::Libero,
                compare_labels: true,
                explain: None,
                // Decode on two threads here; the parallel test below shows it is the same.
                decode_threads: 2,
            },
        );
        let mut files: Vec<PathBuf> = std::fs::read_dir(task)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        files.sort();
        for f in files {
            let r = c.check_path(&f, &f.display().to_string(), &mut |_| {});
            let l = r.labels.as_ref().unwrap();
            assert!(r.error.is_none(), "{}: {:?}", f.display(), r.error);
            assert_eq!(l.disagree, 0, "{}: {:?}", f.display(), l.disagreements);
            assert!(l.unevaluable.is_empty(), "{:?}", l.unevaluable);
            assert!(l.compared > 0);
            assert_eq!(r.outcome, Outcome::Pass);
            // `check_success` agrees, so the goal's final verdict is LIBERO's.
            labels += l.compared;
            logs += 1;
            match r.format {
                Some("mcap") => mcap += 1,
                Some("jsonl") => jsonl += 1,
                _ => panic!("format"),
            }
        }
    }
    assert!(
        logs >= 100 && mcap > 0 && jsonl > 0,
        "{logs} {mcap} {jsonl}"
    );
    assert!(labels > 500_000, "{labels}");
}

#[test]
fn mcap_and_jsonl_copies_give_the_same_report() {
    let (g, text) = constraints_graph();
    let c = Checker::new(
        &g,
        &text,
        CheckOptions {
            compare_labels: true,
            explain: Some(3),
            ..Default::default()
        },
    );
    let m = c.check_path(&fixture(TASK, "episode_07_teleport.mcap"), "x", &mut |_| {});
    let j = c.check_path(
        &fixture(TASK, "episode_07_teleport.jsonl"),
        "x",
        &mut |_| {},
    );
    let strip = |mut r: LogReport| {
        r.format = None;
        r
    };
    assert_eq!(strip(m), strip(j));
}

#[test]
fn summaries_follow_the_frames() {
    let (g, text) = constraints_graph();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let ep = read_episode(fixture(TASK, "episode_00_init_scripted.mcap")).unwrap();
    let mut frames = ep.frames.clone();
    // Make the goal true for the middle third: open the drawer and put the bowl in it by
    // copying the pose/joints of a later episode's final frame is overkill; instead flip the
    // drawer joint only, so (open ...) flips twice.
    let n = frames.len();
    for f in &mut frames[n / 3..2 * n / 3] {
        f.joints.insert("wooden_cabinet_1_top_level".into(), -0.15);
    }
    let mut seen = 0;
    let r = c.check_episode("e", ep.scene.as_ref(), &frames, &mut |_| seen += 1);
    assert_eq!(seen, n);
    assert_eq!(r.frames as usize, n);
    let open = r
        .atoms
        .iter()
        .find(|a| a.atom == "(open wooden_cabinet_1_top_region)")
        .unwrap();
    assert_eq!(open.track.flips, 2);
    assert_eq!(open.track.first_true.unwrap().frame, (n / 3) as u64);
    assert!(!open.track.stayed_true);
    assert_eq!(open.track.frames_true as usize, 2 * n / 3 - n / 3);
    assert!(open.track.max_margin.unwrap() > 0.0 && open.track.min_margin.unwrap() < 0.0);
    assert_eq!(
        r.never_reached,
        vec!["(in akita_black_bowl_1 wooden_cabinet_1_top_region)".to_string()]
    );
    assert_eq!(r.outcome, Outcome::Fail);
    // A failing log explains its last frame, each line pointing into the spec.
    let e = r.explain.last().unwrap();
    assert_eq!(e.reason, "final");
    assert_eq!(e.lines[0].text, "and");
    assert_eq!(e.lines[0].at, "27:5");
    assert_eq!(e.lines.len(), 3);
    // within 1.5 s: the drawer opens only after a third of the log (t > 1.5 s).
    let within = r.constraints.iter().find(|k| k.op == "within").unwrap();
    assert_eq!(within.verdict.value, Some(false));
}

fn fixture_mcap() -> Vec<u8> {
    std::fs::read(fixture(TASK, "episode_00_init_scripted.mcap")).unwrap()
}

#[test]
fn mcap_cut_at_many_offsets() {
    let (g, text) = constraints_graph();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let bytes = fixture_mcap();
    let (full, full_trace) = check_bytes(&c, bytes.clone());
    assert!(full.error.is_none() && full.frames > 100);
    let mut partial_with_frames = 0;
    let mut cuts = 0;
    for cut in (0..bytes.len()).step_by(31).chain([bytes.len() - 1]) {
        cuts += 1;
        let (r, trace) = check_bytes(&c, bytes[..cut].to_vec());
        assert_eq!(trace.len() as u64, r.frames);
        assert!(
            same_trace(&trace, &full_trace),
            "cut {cut}: verdicts differ"
        );
        match &r.error {
            Some(e) => {
                assert!(e.offset <= cut as u64, "cut {cut}: offset {}", e.offset);
                assert_eq!(e.frames_read as u64, r.frames);
                assert_eq!(r.outcome, Outcome::Error);
                if r.frames > 0 {
                    partial_with_frames += 1;
                    // The partial report covers what was read.
                    assert_eq!(r.goal.timeline.frames, r.frames);
                }
            }
            // (An empty prefix is an error too: "the log is empty".)
            None => {
                assert_eq!(cut, 0);
                assert_eq!(r.frames, 0);
                assert_eq!(r.outcome, Outcome::Error);
            }
        }
    }
    assert!(cuts > 200);
    assert!(
        partial_with_frames > 0,
        "some cuts keep the frames of complete chunks"
    );
}

#[test]
fn jsonl_cut_at_many_offsets() {
    let (g, text) = constraints_graph();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let bytes = std::fs::read(fixture(TASK, "episode_07_teleport.jsonl")).unwrap();
    let (full, full_trace) = check_bytes(&c, bytes.clone());
    assert!(full.error.is_none());
    let line_ends: Vec<usize> = bytes
        .iter()
        .enumerate()
        .filter(|(_, &b)| b == b'\n')
        .map(|(i, _)| i + 1)
        .collect();
    for cut in (0..bytes.len()).step_by(97) {
        let (r, trace) = check_bytes(&c, bytes[..cut].to_vec());
        assert!(same_trace(&trace, &full_trace));
        // Frames: every complete line after the scene line.
        let complete = line_ends.iter().filter(|&&e| e <= cut).count();
        let at_boundary = line_ends.contains(&cut);
        if cut == 0 {
            // An empty file is an error of its own.
            let e = r.error.as_ref().expect("cut 0");
            assert!(e.message.contains("empty"), "{}", e.message);
        } else if at_boundary {
            assert!(r.error.is_none(), "cut {cut}");
            assert_eq!(r.frames as usize, complete.saturating_sub(1));
        } else {
            let e = r.error.as_ref().unwrap_or_else(|| panic!("cut {cut}"));
            // The error points at the start of the broken line.
            let start = line_ends
                .iter()
                .rev()
                .find(|&&s| s <= cut)
                .copied()
                .unwrap_or(0);
            assert_eq!(e.offset as usize, start, "cut {cut}");
            assert!(e.message.contains("JSON record"), "{}", e.message);
            assert_eq!(r.frames as usize, complete.saturating_sub(1));
            assert_eq!(r.outcome, Outcome::Error);
        }
    }
}

#[test]
fn flipped_bytes_never_panic() {
    let (g, text) = constraints_graph();
    let c = Checker::new(
        &g,
        &text,
        CheckOptions {
            compare_labels: true,
            ..Default::default()
        },
    );
    let bytes = fixture_mcap();
    let jsonl = std::fs::read(fixture(TASK, "episode_07_teleport.jsonl")).unwrap();
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut errors = 0;
    for round in 0..300 {
        let mut b = if round % 2 == 0 {
            bytes.clone()
        } else {
            jsonl.clone()
        };
        for _ in 0..1 + next() % 4 {
            let i = (next() % b.len() as u64) as usize;
            b[i] ^= 1 << (next() % 8);
        }
        let (r, trace) = check_bytes(&c, b);
        assert_eq!(trace.len() as u64, r.frames);
        if let Some(e) = &r.error {
            errors += 1;
            assert_eq!(e.frames_read as u64, r.frames);
            assert!(!e.message.is_empty());
        }
    }
    assert!(errors > 50, "flips are detected ({errors})");
}

fn mcap_with(encoding: &str, frame_json: &[u8]) -> Vec<u8> {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let s = w.add_schema("evwm.frame/1", "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(s, "/evwm/frame", encoding, &Default::default())
        .unwrap();
    for i in 0..3u32 {
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i,
                log_time: i as u64,
                publish_time: i as u64,
            },
            if i == 2 {
                frame_json
            } else {
                br#"{"type":"frame","t":0.5}"#
            },
        )
        .unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn wrong_schemas_and_empty_files() {
    let (g, text) = constraints_graph();
    let c = Checker::new(&g, &text, CheckOptions::default());
    // A frame channel that is not JSON.
    let (r, _) = check_bytes(&c, mcap_with("cbor", br#"{"type":"frame","t":1}"#));
    let e = r.error.unwrap();
    assert!(e.message.contains("cbor"), "{}", e.message);
    assert_eq!(r.frames, 0);
    // A JSON frame that breaks evwm.frame/1 after two good frames.
    let (r, trace) = check_bytes(&c, mcap_with("json", br#"{"type":"frame","t":"soon"}"#));
    let e = r.error.unwrap();
    assert!(e.message.contains("bad frame record"), "{}", e.message);
    assert_eq!((e.frames_read, r.frames, trace.len()), (2, 2, 2));
    assert_eq!(r.goal.timeline.frames, 2);
    // JSON Lines: a record without "type", then a wrong value.
    let (r, _) = check_bytes(&c, b"{\"t\": 0}\n".to_vec());
    assert!(r.error.unwrap().message.contains("\"type\""));
    let bad = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/check/drawer_bad_frame.jsonl");
    let r = c.check_path(&bad, "bad", &mut |_| {});
    let e = r.error.as_ref().unwrap();
    assert_eq!((e.frames_read, r.frames), (1, 1));
    assert!(e.message.contains("expected a map"), "{}", e.message);
    assert_eq!(r.outcome, Outcome::Error);
    // Empty file and garbage.
    let (r, _) = check_bytes(&c, Vec::new());
    assert_eq!((r.frames, r.outcome), (0, Outcome::Error));
    let e = r.error.as_ref().expect("an empty file is an error");
    assert_eq!((e.offset, e.frames_read), (0, 0));
    assert!(e.message.contains("empty"), "{}", e.message);
    let (r, _) = check_bytes(&c, b"\x00\x01garbage".to_vec());
    assert_eq!(r.error.unwrap().offset, 0);
    // A file that does not exist.
    let r = c.check_path(Path::new("no/such/file.mcap"), "missing", &mut |_| {});
    assert!(r.error.unwrap().message.contains("cannot open"));
}

#[test]
fn written_logs_read_back_and_check_the_same() {
    let (g, text) = constraints_graph();
    let c = Checker::new(
        &g,
        &text,
        CheckOptions {
            compare_labels: true,
            ..Default::default()
        },
    );
    let ep = read_episode(fixture(TASK, "episode_00_init_scripted.mcap")).unwrap();
    let scene: Scene = ep.scene.clone().unwrap();
    let info = LogInfo {
        task: Some(TASK.into()),
        source: Some("test".into()),
        spec: Some(("drawer_constraints.bddl".into(), text.clone())),
    };
    let mut w = McapLogWriter::new(Cursor::new(Vec::new()), &info).unwrap();
    w.scene(&scene).unwrap();
    for f in &ep.frames {
        w.frame(f).unwrap();
    }
    let mcap_bytes = w.finish().unwrap().into_inner();
    let mut j = JsonlLogWriter::new(Vec::new());
    j.scene(&scene).unwrap();
    for f in &ep.frames {
        j.frame(f).unwrap();
    }
    let jsonl_bytes = j.finish().unwrap();
    for bytes in [mcap_bytes.clone(), jsonl_bytes] {
        let back =
            evwm_logs::log::collect(LogReader::new(Cursor::new(bytes.clone())).unwrap()).unwrap();
        assert_eq!(back.scene.as_ref(), Some(&scene));
        assert_eq!(back.frames, ep.frames);
        let (a, _) = check_bytes(&c, bytes);
        let b = c.check_episode("mem", Some(&scene), &ep.frames, &mut |_| {});
        let strip = |mut r: LogReport| {
            r.format = None;
            r
        };
        assert_eq!(strip(a), strip(b));
    }
    // The MCAP carries zstd chunks, both schemas, the spec attachment and the task metadata.
    let summary = mcap::Summary::read(&mcap_bytes).unwrap().unwrap();
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));
    let schemas: Vec<(String, String)> = summary
        .schemas
        .values()
        .map(|s| (s.name.clone(), s.encoding.clone()))
        .collect();
    assert!(schemas.contains(&("evwm.frame/1".into(), "jsonschema".into())));
    assert!(schemas.contains(&("evwm.scene/1".into(), "jsonschema".into())));
    let att = &summary.attachment_indexes[0];
    let a = mcap::read::attachment(&mcap_bytes, att).unwrap();
    assert_eq!(a.data.as_ref(), text.as_bytes());
    let m = mcap::read::metadata(&mcap_bytes, &summary.metadata_indexes[0]).unwrap();
    assert_eq!(m.metadata.get("task").map(String::as_str), Some(TASK));
    // The schemas written are the shared ones.
    for name in ["evwm.frame.schema.json", "evwm.scene.schema.json"] {
        if let Ok(shared_text) = std::fs::read_to_string(shared().join("schema").join(name)) {
            let ours = std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../runtime/logs/schema")
                    .join(name),
            )
            .unwrap();
            assert_eq!(
                ours, shared_text,
                "runtime/logs/schema/{name} is a copy of ../shared"
            );
        }
    }
}

#[test]
fn frames_without_a_scene_use_the_spec() {
    let (g, text) = graph(TASK);
    let c = Checker::new(
        &g,
        &text,
        CheckOptions {
            compare_labels: true,
            ..Default::default()
        },
    );
    let ep = read_episode(fixture(TASK, "episode_07_teleport.jsonl")).unwrap();
    let frames: Vec<Frame> = ep.frames.clone();
    let r = c.check_episode("noscene", None, &frames, &mut |_| {});
    assert!(r.notes.iter().any(|n| n.contains("no scene record")));
    assert_eq!(r.labels.unwrap().disagree, 0);
    assert_eq!(r.goal.final_truth(), Truth::True);
}

#[test]
fn long_logs_keep_bounded_timelines_and_draw_svg() {
    let (g, text) = constraints_graph();
    let c = Checker::new(&g, &text, CheckOptions::default());
    let ep = read_episode(fixture(TASK, "episode_00_init_scripted.mcap")).unwrap();
    // 5000 frames: the drawer is open for frames 1600..3199 (bin and cell boundaries).
    let frames: Vec<Frame> = (0..5000)
        .map(|i| {
            let mut f = ep.frames[i % ep.frames.len()].clone();
            f.t = i as f64 * 0.05;
            f.frame = Some(i as u64);
            let q = if (1600..3200).contains(&i) {
                -0.15
            } else {
                0.0
            };
            f.joints.insert("wooden_cabinet_1_top_level".into(), q);
            f
        })
        .collect();
    let r = c.check_episode("long", ep.scene.as_ref(), &frames, &mut |_| {});
    let open = &r
        .atoms
        .iter()
        .find(|a| a.atom == "(open wooden_cabinet_1_top_region)")
        .unwrap()
        .track;
    assert!(open.timeline.bins.len() <= evwm_logs::check::TIMELINE_BINS);
    assert_eq!(open.timeline.frames, 5000);
    assert_eq!(open.timeline.frames_per_bin, 16);
    assert_eq!(open.flips, 2);
    let strip = evwm_logs::check::render::strip(&open.timeline, 50);
    assert_eq!(
        strip,
        format!("{}{}{}", ".".repeat(16), "#".repeat(16), ".".repeat(18))
    );
    // The bins keep each bin's time span and margin range for the SVG.
    assert_eq!(open.timeline.times.len(), open.timeline.bins.len());
    assert_eq!(open.timeline.margins.len(), open.timeline.bins.len());
    let svg = evwm_logs::check::render::timeline_svg(&[r]);
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert!(svg.contains("(open wooden_cabinet_1_top_region)"));
    // A labelled time axis and margin axis on every panel, and the zero line in red.
    assert!(svg.contains("t (s)") && svg.contains("margin"), "{svg}");
    assert!(svg.contains("#FF0000"), "the zero line");
    assert!(!svg.contains("could not draw"), "{svg}");
}

#[test]
fn parallel_decoding_gives_the_same_reports() {
    let (g, text) = constraints_graph();
    let opts = |threads| CheckOptions {
        compare_labels: true,
        explain: Some(5),
        decode_threads: threads,
        ..Default::default()
    };
    let seq = Checker::new(&g, &text, opts(0));
    let par = Checker::new(&g, &text, opts(3));
    let tmp = evwm_tests::temp_dir("check-par");
    let dir = tmp.path();
    let mcap = fixture_mcap();
    let jsonl = std::fs::read(fixture(TASK, "episode_07_teleport.jsonl")).unwrap();
    let mut cases: Vec<Vec<u8>> = vec![mcap.clone(), jsonl.clone(), Vec::new()];
    for cut in (0..mcap.len()).step_by(997) {
        cases.push(mcap[..cut].to_vec());
    }
    for cut in (0..jsonl.len()).step_by(1999) {
        cases.push(jsonl[..cut].to_vec());
    }
    let mut bad = jsonl.clone();
    let third_line = bad
        .iter()
        .enumerate()
        .filter(|(_, &b)| b == b'\n')
        .nth(3)
        .unwrap()
        .0;
    bad[third_line + 10] = b'#';
    cases.push(bad);
    for (i, bytes) in cases.iter().enumerate() {
        let path = dir.join(format!("case{i}.log"));
        std::fs::write(&path, bytes).unwrap();
        let (mut a_frames, mut b_frames) = (Vec::new(), Vec::new());
        let a = seq.check_path(&path, "x", &mut |f| a_frames.push((f.frame, f.goal.truth)));
        let b = par.check_path(&path, "x", &mut |f| b_frames.push((f.frame, f.goal.truth)));
        assert_eq!(a, b, "case {i}");
        assert_eq!(a_frames, b_frames, "case {i}");
    }
    let missing = dir.join("missing.mcap");
    assert_eq!(
        seq.check_path(&missing, "m", &mut |_| {}),
        par.check_path(&missing, "m", &mut |_| {})
    );
}
