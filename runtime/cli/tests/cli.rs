//! CLI golden tests. Each `tests/cli/NAME.cmd` holds one command line for `evwm` (split on
//! whitespace; `$SHARED` is `../shared`; `$TMP` is a scratch directory of the case's own,
//! removed after it whether it passes or fails; a line `stdin: FILE` after it feeds that file),
//! run from the repository root. `NAME.out` beside it holds the expected exit status, stdout and stderr.
//! Set `EVWM_BLESS=1` to rewrite the expectations.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn shared() -> String {
    std::env::var("EVWM_SHARED").unwrap_or_else(|_| "../shared".to_string())
}

fn run_case(cmd: &Path) -> Result<(), String> {
    let spec = std::fs::read_to_string(cmd).unwrap();
    let mut lines = spec.lines();
    let tmp = tempfile::Builder::new()
        .prefix("evwm-cli-")
        .tempdir()
        .unwrap();
    let tmp_path = tmp.path().display().to_string();
    let args: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split_whitespace()
        .map(|a| a.replace("$SHARED", &shared()).replace("$TMP", &tmp_path))
        .collect();
    let stdin_file = lines
        .find_map(|l| l.strip_prefix("stdin:"))
        .map(|f| repo().join(f.trim()));
    let mut child = Command::new(env!("CARGO_BIN_EXE_evwm"))
        .args(&args)
        .current_dir(repo())
        .env("NO_COLOR", "1")
        .stdin(if stdin_file.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(f) = stdin_file {
        use std::io::Write;
        let bytes = std::fs::read(&f).unwrap();
        child.stdin.take().unwrap().write_all(&bytes).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    let norm = |b: &[u8]| {
        String::from_utf8_lossy(b)
            .replace(&shared(), "$SHARED")
            .replace(&tmp_path, "$TMP")
    };
    let actual = format!(
        "status: {}\n--- stdout\n{}--- stderr\n{}",
        out.status
            .code()
            .map(|c| c.to_string())
            .unwrap_or_else(|| "signal".into()),
        norm(&out.stdout),
        norm(&out.stderr)
    );
    let expected_path = cmd.with_extension("out");
    let expected = std::fs::read_to_string(&expected_path).unwrap_or_default();
    if actual == expected {
        return Ok(());
    }
    if std::env::var_os("EVWM_BLESS").is_some() {
        std::fs::write(&expected_path, &actual).unwrap();
        return Ok(());
    }
    Err(format!(
        "{}:\n--- expected\n{expected}\n--- actual\n{actual}",
        cmd.display()
    ))
}

#[test]
fn golden() {
    let dir = repo().join("tests/cli");
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "cmd"))
        .collect();
    cases.sort();
    assert!(
        cases.len() >= 10,
        "expected the CLI cases in {}",
        dir.display()
    );
    let failures: Vec<String> = cases.iter().filter_map(|c| run_case(c).err()).collect();
    assert!(
        failures.is_empty(),
        "{} of {} CLI cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// `evwm ARGS` from the repository root, without colour or standard input.
fn evwm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_evwm"))
        .args(args)
        .current_dir(repo())
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

/// Asserts that `evwm` succeeded; returns its output.
fn ok(out: std::process::Output) -> std::process::Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `evwm dataset SPEC --images DATASET_ARGS -o DIR/data`, then `evwm train` on it with the
/// training configuration `config` (a JSON object): the data directory and the model file.
fn tiny_model(dir: &Path, spec: &str, dataset_args: &[&str], config: &str) -> (PathBuf, PathBuf) {
    let data = dir.join("data");
    let model = dir.join("m.safetensors");
    let cfg = dir.join("m.json");
    std::fs::write(&cfg, config).unwrap();
    let mut args = vec!["dataset", spec, "--images", "--jobs", "1"];
    args.extend_from_slice(dataset_args);
    args.extend_from_slice(&["-o", data.to_str().unwrap()]);
    ok(evwm(&args));
    ok(evwm(&[
        "train",
        spec,
        "--data",
        data.to_str().unwrap(),
        "-o",
        model.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]));
    (data, model)
}

/// `evwm check SPEC DIR` on an `evwm dataset` directory judges each episode's log, not the
/// dataset's `states.jsonl` (every episode back to back); without per-episode logs it says so.
#[test]
fn check_of_a_dataset_directory_reads_its_episode_logs() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-cli-ds-")
        .tempdir()
        .unwrap();
    let spec = "specs/navigation/wall_single.bddl";
    let with = tmp.path().join("with");
    let without = tmp.path().join("without");
    for (dir, mcap) in [(&with, true), (&without, false)] {
        let d = dir.to_str().unwrap();
        let mut a = vec![
            "dataset",
            spec,
            "--episodes",
            "3",
            "--steps",
            "5",
            "--jobs",
            "1",
            "-o",
            d,
        ];
        if mcap {
            a.push("--mcap");
        }
        let out = evwm(&a);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(dir.join("states.jsonl").is_file());
    }
    let out = evwm(&["check", spec, with.to_str().unwrap(), "--format", "jsonl"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let logs: std::collections::BTreeSet<String> = stdout
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| v.get("log").and_then(|l| l.as_str()).map(String::from))
        .collect();
    assert_eq!(logs.len(), 3, "one report per episode log: {logs:?}");
    assert!(logs.iter().all(|l| l.ends_with(".mcap")), "{logs:?}");
    let out = evwm(&["check", spec, without.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("is an evwm dataset without per-episode logs")
            && stderr.contains("states.jsonl"),
        "{stderr}"
    );
}

/// Without a terminal, `evwm train` still shows its progress: one line per phase and epoch.
#[test]
fn train_reports_progress_as_lines_when_stderr_is_not_a_terminal() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-cli-train-")
        .tempdir()
        .unwrap();
    let spec = "specs/navigation/wall_single.bddl";
    let data = tmp.path().join("data");
    let model = tmp.path().join("m.safetensors");
    let out = evwm(&[
        "dataset",
        spec,
        "--policy",
        "random",
        "--images",
        "--episodes",
        "4",
        "--steps",
        "40",
        "--jobs",
        "1",
        "-o",
        data.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = evwm(&[
        "train",
        spec,
        "--data",
        data.to_str().unwrap(),
        "-o",
        model.to_str().unwrap(),
        "--epochs",
        "2",
        "--jobs",
        "1",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(model.is_file());
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("train: "))
        .collect();
    assert!(
        lines.iter().any(|l| l.contains("dynamics epoch 2/2")),
        "no per-epoch progress line:\n{stderr}"
    );
    let unique: std::collections::BTreeSet<&&str> = lines.iter().collect();
    assert_eq!(
        unique.len(),
        lines.len(),
        "a progress line repeated:\n{stderr}"
    );
}

/// The tabletop's H = 20 windows through `evwm bench-plan`: each episode starts `window` steps
/// before the noisy expert meets the goal, the budget counts from there, the hybrid gate is
/// fitted on training windows (`gate_fit`) and written to gates.json, and a gate that never
/// accepts CEM (`gate_margin = inf`) never executes its window.
#[test]
fn bench_plan_runs_tabletop_windows_with_a_fitted_gate() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-cli-goal10-")
        .tempdir()
        .unwrap();
    let spec = "specs/libero_goal/put_the_bowl_on_the_plate.bddl";
    let (_, model) = tiny_model(
        tmp.path(),
        spec,
        &["--episodes", "2"],
        r#"{"input": "images+proprio", "latent_dim": 8, "encoder_samples": 256, "hidden": [32], "head_hidden": [32], "state_hidden": [16], "epochs": 1, "head_epochs": 1, "threads": 1}"#,
    );
    let toml = format!(
        r#"title = "goal10 test"
spec = "{}"
models = ["{}"]
goals = ["dataset"]
episodes = 2
budget = 20
window = 20
seed_base = 1000000
[cem]
samples = 20
elites = 4
iterations = 2
horizon = 4
[[row]]
name = "demonstration replay"
planner = "hybrid"
w_f = 0
gate_margin = inf
[[row]]
name = "hybrid, fitted"
planner = "hybrid"
w_f = 0
gate_fit = 3
"#,
        repo().join(spec).display(),
        model.display()
    );
    let bench = tmp.path().join("g.toml");
    std::fs::write(&bench, toml).unwrap();
    let out_dir = tmp.path().join("out");
    ok(evwm(&[
        "bench-plan",
        bench.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--jobs",
        "1",
    ]));
    let gates: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("gates.json")).unwrap())
            .unwrap();
    assert_eq!(gates["r1_m0"]["windows"], 3);
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("results.json")).unwrap())
            .unwrap();
    assert!(results.to_string().contains("demonstration replay"));
    for e in std::fs::read_dir(out_dir.join("episodes")).unwrap() {
        let p = e.unwrap().path();
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        // the window's budget: one 4-step plan of 5 environment steps each
        assert_eq!(v["env_steps"], 20, "{}", p.display());
        assert!(v["seed"].as_u64().unwrap() > 1_000_000);
        if v["row"] == 0 {
            assert_eq!(v["cem_executed"], 0, "the demo-only gate executed CEM");
        }
    }
}

/// `evwm plan --retrieval DIR`: every plan starts CEM around the window of the dataset
/// trajectory whose encoded observation is nearest the current one. Planning from the start of
/// a dataset episode (the same seed) retrieves that episode's first window at distance ≈ 0,
/// and plans.json records which window each plan started from. A dataset of another scene is
/// refused before planning, naming its file. `--demo-sigma` starts around the expert's window
/// instead (the paper's demo-local sanity check).
#[test]
fn plan_with_retrieval_starts_from_the_nearest_dataset_window() {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-cli-retrieval-")
        .tempdir()
        .unwrap();
    let spec = "specs/navigation/wall_single.bddl";
    let (steps, seed0) = (30, 40);
    let (data, model) = tiny_model(
        tmp.path(),
        spec,
        &[
            "--policy",
            "random",
            "--episodes",
            "3",
            "--steps",
            "30",
            "--seed",
            "40",
        ],
        r#"{"latent_dim": 8, "encoder_samples": 128, "hidden": [32], "head_hidden": [32], "state_hidden": [16], "hmax": 2, "epochs": 1, "head_epochs": 1, "threads": 1}"#,
    );
    let d = data.to_str().unwrap();
    let log = tmp.path().join("p.mcap");
    // one plan from seed 42 (CEM 8 × 2 × 1, horizon 2) with `extra` flags
    let plan = |budget: &str, extra: &[&str]| {
        let mut a = vec![
            "plan",
            spec,
            "--model",
            model.to_str().unwrap(),
            "--seed",
            "42",
            "--samples",
            "8",
            "--elites",
            "2",
            "--iterations",
            "1",
            "--horizon",
            "2",
            "--budget",
            budget,
            "-q",
            "-o",
            log.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        evwm(&a)
    };
    let plans_json = || -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(log.with_extension("plans.json")).unwrap())
            .unwrap()
    };
    let retrieve = |dir: &str| plan("20", &["--retrieval", dir, "--retrieval-sigma", "0.01"]);
    let out = retrieve(d);
    assert!(
        out.status.code() == Some(0) || out.status.code() == Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc = plans_json();
    let plans = doc["plans"].as_array().unwrap();
    assert_eq!(plans.len(), 2, "20 steps in plans of 2 × 5");
    // episode 2 of the dataset (seed 42), its window at t = 0; windows of 10 steps
    let per_episode = steps - 2 * 5 + 1;
    let r = &plans[0]["retrieved"];
    assert_eq!(
        r["window"].as_u64(),
        Some(((42 - seed0) * per_episode) as u64),
        "{r}"
    );
    assert!(r["distance2"].as_f64().unwrap() < 1e-6, "{r}");
    assert!(plans[1]["retrieved"]["window"].is_u64());
    assert!(plans.iter().all(|p| p["init"] == "retrieval"));
    // demo-local CEM: around the scripted expert's window; retrieval and it exclude each other
    let demo = |extra: &[&str]| plan("10", extra);
    let out = demo(&["--demo-sigma", "0.1"]);
    assert_ne!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc = plans_json();
    assert_eq!(doc["plans"][0]["init"], "demo");
    assert!(doc["plans"][0]["retrieved"].is_null());
    let out = demo(&["--demo-sigma", "0.1", "--retrieval", d]);
    assert_eq!(out.status.code(), Some(2));
    let out = demo(&["--demo-sigma", "0"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be positive"));
    // another scene's dataset: refused before planning
    let pm = tmp.path().join("pm");
    ok(evwm(&[
        "dataset",
        "specs/navigation/pointmaze_umaze.bddl",
        "--policy",
        "random",
        "--images",
        "--episodes",
        "1",
        "--steps",
        "20",
        "--jobs",
        "1",
        "-o",
        pm.to_str().unwrap(),
    ]));
    let out = retrieve(pm.to_str().unwrap());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("dataset.json") && err.contains("scene"),
        "{err}"
    );
}

/// `--explain-plan` prints the episode length `evwm run` with the same flags runs: the plan's
/// need on the tabletop, the task's own length for navigation, `--steps` when given.
#[test]
fn explain_plan_states_the_episode_length_the_run_uses() {
    let steps_of = |line: &str, pat: &str| -> usize {
        let at = line
            .find(pat)
            .unwrap_or_else(|| panic!("`{pat}` in {line}"));
        line[..at]
            .rsplit(|c: char| !c.is_ascii_digit())
            .find(|w| !w.is_empty())
            .unwrap()
            .parse()
            .unwrap()
    };
    let tmp = tempfile::tempdir().unwrap();
    for (spec, extra) in [
        ("specs/goals/pointmaze_reach_the_left_corridor.bddl", vec![]),
        ("specs/goals/wall_reach_the_right_room.bddl", vec![]),
        (
            "specs/goals/put_the_cream_cheese_in_the_bottom_drawer.bddl",
            vec![],
        ),
        (
            "specs/libero_goal/turn_on_the_stove.bddl",
            vec!["--steps", "90"],
        ),
    ] {
        let mut a = vec!["run", spec, "--explain-plan"];
        a.extend(&extra);
        let explained = String::from_utf8(ok(evwm(&a)).stdout).unwrap();
        let first = explained.lines().next().unwrap();
        let log = tmp.path().join("ep.mcap");
        let mut a = vec!["run", spec, "-o", log.to_str().unwrap()];
        a.extend(&extra);
        // (Its exit status says whether the goal was reached; the length is what matters here.)
        let ran = String::from_utf8(evwm(&a).stdout).unwrap();
        let ran = ran.lines().next().unwrap_or_default();
        assert_eq!(
            steps_of(first, " steps, planned"),
            steps_of(ran, " steps ("),
            "{spec}:\n{first}\n{ran}"
        );
    }
}
