//! `evwm dataset` judges every episode it collects (the compiled goal at the last frame) and
//! writes the verdicts into `dataset.json`. Those verdicts must be what `evwm check` says of the
//! same episodes' recorded MCAP logs, read back from disk: for an expert that mostly succeeds and
//! a random policy that mostly fails.

use evwm_logs::check::{CheckOptions, Checker};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn verdicts_agree(spec: &str, policy: &str, episodes: usize) -> Vec<bool> {
    let tmp = tempfile::Builder::new()
        .prefix("evwm-dataset-verdicts-")
        .tempdir()
        .unwrap();
    let dir = tmp.path().join("dataset");
    let out = Command::new(env!("CARGO_BIN_EXE_evwm"))
        .current_dir(repo())
        .args(["dataset", spec, "--policy", policy, "--mcap", "--jobs", "2"])
        .args(["--episodes", &episodes.to_string(), "-o"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dataset.json")).unwrap()).unwrap();
    let listed: Vec<bool> = doc["success"]["episodes"]
        .as_array()
        .expect("dataset.json lists the verdicts")
        .iter()
        .map(|v| v.as_bool().unwrap())
        .collect();
    assert_eq!(listed.len(), episodes);
    assert_eq!(
        doc["success"]["count"].as_u64().unwrap() as usize,
        listed.iter().filter(|&&x| x).count()
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let count = listed.iter().filter(|&&x| x).count();
    assert!(
        stdout.contains(&format!(
            "goal reached at the last frame in {count}/{episodes}"
        )),
        "{stdout}"
    );

    let text = std::fs::read_to_string(repo().join(spec)).unwrap();
    let (set, _) = evwm_stdlib::domain_set();
    let graph = evwm_compiler::compile(&text, &set).graph.unwrap();
    let checker = Checker::new(&graph, &text, CheckOptions::default());
    for (i, &ok) in listed.iter().enumerate() {
        let log = dir.join(format!("episode_{i:05}.mcap"));
        let report = checker.check_path(&log, "log", &mut |_| {});
        assert!(report.error.is_none(), "{:?}", report.error);
        assert_eq!(report.satisfied(), ok, "episode {i} of {spec} ({policy})");
    }
    listed
}

#[test]
fn dataset_verdicts_are_what_check_says_of_the_logs() {
    let spec = "specs/libero_goal/turn_on_the_stove.bddl";
    let expert = verdicts_agree(spec, "expert", 4);
    assert!(expert.iter().filter(|&&x| x).count() >= 3, "{expert:?}");
    let random = verdicts_agree(spec, "random", 3);
    assert!(random.iter().filter(|&&x| x).count() <= 1, "{random:?}");
    // A navigation task as well (a different scene and checker path).
    let maze = verdicts_agree("specs/navigation/wall_single.bddl", "expert", 3);
    assert!(maze.iter().all(|&x| x), "{maze:?}");
}
