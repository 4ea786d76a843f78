//! `--encoding binary` (`evwm.frame.bin/1`) end to end: a log converted with `evwm record
//! --encoding binary` checks exactly as the same log in JSON — every fixture under
//! `../shared/fixtures`, every `--format`, one and two jobs, `--compare-labels`, `--explain`,
//! `--timeline` — and so do the simulator's episodes written by `evwm run` and `evwm dataset
//! --mcap` with `--encoding binary`. A corrupt binary log gives the positioned diagnostic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared() -> PathBuf {
    repo().join("../shared")
}

fn evwm(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_evwm"))
        .current_dir(repo())
        .env("NO_COLOR", "1")
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> &Output {
    assert!(
        out.status.code().is_some_and(|c| c <= 1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Stdout and stderr of `evwm check ARGS... LOGS`, with `from` replaced by `to`.
fn check(args: &[&str], logs: &Path, from: &str, to: &str) -> (Option<i32>, String, String) {
    let mut a = vec!["check"];
    a.extend_from_slice(args);
    a.push(s(logs));
    let out = evwm(&a);
    let norm = |b: &[u8]| String::from_utf8_lossy(b).replace(from, to);
    (out.status.code(), norm(&out.stdout), norm(&out.stderr))
}

fn fixture_tasks() -> Vec<(String, PathBuf)> {
    let root = shared().join("fixtures/libero-logs");
    let mut v: Vec<(String, PathBuf)> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    v.sort();
    assert!(v.len() >= 5, "{}", root.display());
    v
}

/// Convert every log of `dir` into `json/` (`evwm record`, JSON frames) and `bin/` (`--encoding
/// binary`), same names (`.jsonl` logs become `NAME.jsonl.mcap`); how many.
fn convert(spec: &Path, dir: &Path, out: &Path) -> usize {
    let (json, bin) = (out.join("json"), out.join("bin"));
    std::fs::create_dir_all(&json).unwrap();
    std::fs::create_dir_all(&bin).unwrap();
    let mut n = 0;
    let mut logs: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            matches!(
                p.extension().and_then(|e| e.to_str()),
                Some("mcap" | "jsonl")
            )
        })
        .collect();
    logs.sort();
    for log in logs {
        let mut name = log.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with(".mcap") {
            name.push_str(".mcap");
        }
        for (d, enc) in [(&json, "json"), (&bin, "binary")] {
            let o = d.join(&name);
            ok(&evwm(&[
                "record",
                s(spec),
                s(&log),
                "-o",
                s(&o),
                "--encoding",
                enc,
            ]));
        }
        n += 1;
    }
    n
}

#[test]
fn every_fixture_checks_the_same_in_binary() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-bin-fix-")
        .tempdir()
        .unwrap();
    let mut logs = 0;
    for (task, dir) in fixture_tasks() {
        let spec = shared()
            .join("corpus/libero/libero_goal")
            .join(format!("{task}.bddl"));
        let out = tmp.path().join(&task);
        logs += convert(&spec, &dir, &out);
        let (json, bin) = (out.join("json"), out.join("bin"));
        // The converted files really are binary (and the JSON ones JSON).
        let first = std::fs::read_dir(&bin)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let bytes = std::fs::read(&first).unwrap();
        assert!(bytes.windows(16).any(|w| w == b"evwm.frame.bin/1"));
        let (bs, js) = (s(&bin).to_string(), s(&json).to_string());
        let svg_j = out.join("json.svg");
        let svg_b = out.join("bin.svg");
        let cases: Vec<Vec<&str>> = vec![
            vec![],
            vec!["-q"],
            vec!["--format", "json"],
            vec!["--format", "jsonl"],
            vec!["--compare-labels"],
            vec!["--compare-labels", "--format", "json"],
            vec!["--explain", "10"],
            vec!["--profile", "strict", "--format", "json"],
        ];
        for case in &cases {
            for jobs in ["1", "2"] {
                let mut args = vec![s(&spec), "--jobs", jobs];
                args.extend_from_slice(case);
                let a = check(&args, &json, "", "");
                let b = check(&args, &bin, &bs, &js);
                assert_eq!(a, b, "{task} {case:?} --jobs {jobs}");
                assert!(a.1.len() > 100, "{task} {case:?}: {}", a.1);
            }
        }
        let a = check(&[s(&spec), "-q", "--timeline", s(&svg_j)], &json, "", "");
        let b = check(&[s(&spec), "-q", "--timeline", s(&svg_b)], &bin, &bs, &js);
        assert_eq!(a.0, b.0);
        let (tj, tb) = (
            std::fs::read_to_string(&svg_j).unwrap(),
            std::fs::read_to_string(&svg_b).unwrap().replace(&bs, &js),
        );
        assert_eq!(tj, tb, "{task} --timeline");
    }
    assert!(logs >= 115, "{logs}");
}

/// Two `evwm check --format json` documents agree: the same verdicts, frames, flips, timelines
/// and texts, and numbers within `1e-9` (relative).
fn close(a: &serde_json::Value, b: &serde_json::Value, path: &str) {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * x.abs().max(1.0),
                "{path}: {x} vs {y}"
            );
        }
        (V::Array(x), V::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}");
            for (k, (x, y)) in x.iter().zip(y).enumerate() {
                close(x, y, &format!("{path}[{k}]"));
            }
        }
        (V::Object(x), V::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{path}"
            );
            for (k, x) in x {
                close(x, &y[k], &format!("{path}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

/// The simulator's episodes, written by `evwm run` / `evwm dataset --mcap` in each encoding.
/// The binary log holds the simulator's numbers exactly; the JSON log holds them as decimal
/// text, which `serde_json` (without `float_roundtrip`) reads back within an ulp or so, so the
/// two logs check to the same verdicts, frames, flips and timelines with margins equal to
/// about 1e-15 (compared at 1e-9 here); and the JSON log converted to binary with `evwm
/// record` checks byte for byte as the JSON log (the same numbers).
/// `tests/log_binary.rs` checks the binary log against the simulator's frames bit for bit.
#[test]
fn simulated_episodes_check_the_same_in_binary() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-bin-sim-")
        .tempdir()
        .unwrap();
    let t = tmp.path();
    let spec = "specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl";
    for seed in ["0", "3"] {
        let j = t.join(format!("run{seed}.mcap"));
        let b = t.join(format!("run{seed}b.mcap"));
        let c = t.join(format!("run{seed}c.mcap"));
        ok(&evwm(&["run", spec, "--seed", seed, "-q", "-o", s(&j)]));
        ok(&evwm(&[
            "run",
            spec,
            "--seed",
            seed,
            "-q",
            "--encoding",
            "binary",
            "-o",
            s(&b),
        ]));
        ok(&evwm(&[
            "record",
            spec,
            s(&j),
            "-o",
            s(&c),
            "--encoding",
            "binary",
        ]));
        let jb = std::fs::read(&j).unwrap();
        let bb = std::fs::read(&b).unwrap();
        assert!(bb.windows(16).any(|w| w == b"evwm.frame.bin/1"));
        assert!(!jb.windows(16).any(|w| w == b"evwm.frame.bin/1"));
        for args in [
            vec![spec, "--format", "json"],
            vec![
                spec,
                "--format",
                "json",
                "--jobs",
                "2",
                "--profile",
                "strict",
            ],
        ] {
            let a = check(&args, &j, "", "");
            let bin = check(&args, &b, s(&b), s(&j));
            assert_eq!((a.0, &a.2), (bin.0, &bin.2));
            let (x, y) = (
                serde_json::from_str(&a.1).unwrap(),
                serde_json::from_str(&bin.1).unwrap(),
            );
            close(&x, &y, "report");
            let conv = check(&args, &c, s(&c), s(&j));
            assert_eq!(a, conv, "run --seed {seed} {args:?}, converted");
        }
        for args in [
            vec![spec, "--format", "jsonl"],
            vec![spec, "--explain", "5"],
        ] {
            let a = check(&args, &j, "", "");
            let conv = check(&args, &c, s(&c), s(&j));
            assert_eq!(a, conv, "run --seed {seed} {args:?}, converted");
        }
        // `--timeline` draws the skill channel, which the binary log keeps.
        let (sj, sb) = (t.join("j.svg"), t.join("b.svg"));
        check(&[spec, "--timeline", s(&sj)], &j, "", "");
        check(&[spec, "--timeline", s(&sb)], &b, "", "");
        let (tj, tb) = (
            std::fs::read_to_string(&sj).unwrap(),
            std::fs::read_to_string(&sb).unwrap(),
        );
        let skills = |svg: &str| svg.matches("skill").count();
        assert!(
            skills(&tj) > 0 && skills(&tj) == skills(&tb),
            "run --seed {seed}"
        );
    }
    // `evwm dataset --mcap`: the same episodes each way.
    let (dj, db) = (t.join("dj"), t.join("db"));
    for (d, enc) in [(&dj, "json"), (&db, "binary")] {
        ok(&evwm(&[
            "dataset",
            spec,
            "--episodes",
            "3",
            "--mcap",
            "--jobs",
            "2",
            "--encoding",
            enc,
            "-o",
            s(d),
        ]));
    }
    let bb = std::fs::read(db.join("episode_00000.mcap")).unwrap();
    assert!(bb.windows(16).any(|w| w == b"evwm.frame.bin/1"));
    let args = [spec, "--format", "json"];
    let a = check(&args, &dj, "", "");
    let b = check(&args, &db, s(&db), s(&dj));
    assert_eq!((a.0, &a.2), (b.0, &b.2));
    close(
        &serde_json::from_str(&a.1).unwrap(),
        &serde_json::from_str(&b.1).unwrap(),
        "dataset",
    );
}

#[test]
fn record_refuses_binary_json_lines() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-bin-jsonl-")
        .tempdir()
        .unwrap();
    let task = "open_the_top_drawer_and_put_the_bowl_inside";
    let log = shared()
        .join("fixtures/libero-logs")
        .join(task)
        .join("episode_00_init_scripted.mcap");
    let o = tmp.path().join("x.jsonl");
    let out = evwm(&["record", s(&log), "-o", s(&o), "--encoding", "binary"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("JSON Lines logs are JSON"));
}

#[test]
fn a_truncated_binary_log_reports_where_and_what_was_read() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-bin-trunc-")
        .tempdir()
        .unwrap();
    let task = "open_the_top_drawer_and_put_the_bowl_inside";
    let spec = shared()
        .join("corpus/libero/libero_goal")
        .join(format!("{task}.bddl"));
    let log = shared()
        .join("fixtures/libero-logs")
        .join(task)
        .join("episode_00_init_scripted.mcap");
    let b = tmp.path().join("b.mcap");
    ok(&evwm(&[
        "record",
        s(&log),
        "-o",
        s(&b),
        "--encoding",
        "binary",
    ]));
    let bytes = std::fs::read(&b).unwrap();
    let cut = tmp.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (code, out, err) = check(&[s(&spec), "--format", "json"], &cut, "", "");
    assert_eq!(code, Some(2), "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let e = &v["logs"][0]["error"];
    let at = e["offset"].as_u64().unwrap_or_else(|| panic!("{out}"));
    assert!(at > 0 && at <= bytes.len() as u64 * 2 / 3, "{out}");
    assert!(
        e["message"].as_str().unwrap().contains("truncated"),
        "{out}"
    );
    let frames = v["logs"][0]["frames"].as_u64().unwrap();
    assert!(
        frames > 0 && frames == e["frames_read"].as_u64().unwrap(),
        "{out}"
    );
}
