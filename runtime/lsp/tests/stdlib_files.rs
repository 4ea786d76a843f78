//! The default stdlib URIs: the sources written read-only under `$XDG_CACHE_HOME/evwm/`, and
//! definition lands in that file at the predicate's line. (Its own test binary: it sets an
//! environment variable.)

mod common;
use common::*;
use serde_json::json;

#[test]
fn definition_opens_a_cached_stdlib_file() {
    let cache = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("lsp-cache");
    std::env::set_var("XDG_CACHE_HOME", &cache);
    let mut c = Client::start(evwm_lsp::Config::default());
    c.initialize(json!({}));
    let text = "(define (problem p)\n  (:domain robosuite)\n  (:objects bowl_1 - white_bowl)\n  (:init (up bowl_1))\n  (:goal (lifted bowl_1)))\n";
    let uri = "file:///evwm-test/p.bddl";
    assert_eq!(c.open(uri, text), Vec::<serde_json::Value>::new());
    let def = c.request(
        1,
        "textDocument/definition",
        json!({"textDocument": {"uri": uri},
        "position": {"line": 4, "character": 10}}),
    );
    let target = def["uri"].as_str().unwrap();
    let path = target.strip_prefix("file://").unwrap();
    assert!(
        path.starts_with(cache.canonicalize().unwrap().to_str().unwrap()),
        "{path}"
    );
    let src = std::fs::read_to_string(path).unwrap();
    let robosuite = evwm_stdlib::DOMAINS
        .iter()
        .find(|d| d.0 == "robosuite")
        .unwrap()
        .2;
    assert_eq!(src, robosuite);
    assert!(std::fs::metadata(path).unwrap().permissions().readonly());
    let line = src
        .lines()
        .nth(def["range"]["start"]["line"].as_u64().unwrap() as usize)
        .unwrap();
    assert!(line.trim_start().starts_with("(lifted ?x"), "{line}");
    // Opened in the editor, the stdlib file is a domain source: no E0201 on it.
    assert_eq!(c.open(target, &src), Vec::<serde_json::Value>::new());
    c.shutdown();
}
