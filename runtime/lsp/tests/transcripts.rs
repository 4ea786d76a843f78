//! Sessions as a client drives them, recorded as data: each `tests/data/*.json` transcript
//! holds the client's messages in order and, for each, every message the server sends in
//! answer (compared after `common::normalise`). `EVWM_BLESS=1` rewrites the answers.

mod common;
use common::*;
use serde_json::Value;

fn run(name: &str) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut t: Value = serde_json::from_str(&text).unwrap();
    let bless = std::env::var_os("EVWM_BLESS").is_some();
    let mut c = Client::start(evwm_lsp::Config::default());
    let mut failures = Vec::new();
    for (i, step) in t["steps"].as_array_mut().unwrap().iter_mut().enumerate() {
        let got: Vec<Value> = c.send(&step["send"]).into_iter().map(normalise).collect();
        let got = Value::Array(got);
        if step["expect"] != got {
            if bless {
                step["expect"] = got;
            } else {
                failures.push(format!(
                    "{name} step {i} ({}):\n--- expected\n{}\n--- actual\n{}",
                    step["send"]["method"],
                    serde_json::to_string_pretty(&step["expect"]).unwrap(),
                    serde_json::to_string_pretty(&got).unwrap()
                ));
            }
        }
    }
    assert_eq!(
        c.join(),
        Ok(()),
        "{name}: the server ends cleanly after `exit`"
    );
    if bless {
        std::fs::write(&path, serde_json::to_string_pretty(&t).unwrap() + "\n").unwrap();
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn libero_session() {
    run("libero_session.json");
}

#[test]
fn behavior_session() {
    run("behavior_session.json");
}
