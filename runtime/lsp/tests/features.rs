//! Requests checked by property rather than by transcript: what completion offers where, extra
//! domain files from the initialization options, the settings and the editor, and a server
//! that keeps serving after bad requests.

mod common;
use common::*;
use serde_json::{json, Value};

const URI: &str = "file:///evwm-test/t.bddl";

fn pos(text: &str, needle: &str, delta: usize) -> Value {
    let i = text.find(needle).unwrap_or_else(|| panic!("{needle}")) + delta;
    let before = &text[..i];
    let line = before.matches('\n').count();
    let start = before.rfind('\n').map(|i| i + 1).unwrap_or(0);
    json!({"line": line, "character": text[start..i].encode_utf16().count()})
}

fn labels(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|i| i["label"].as_str().unwrap().to_string())
        .collect()
}

fn virtual_client() -> Client {
    let mut c = Client::start(evwm_lsp::Config::default());
    c.initialize(json!({"stdlibUris": "virtual"}));
    c
}

const LIBERO: &str = "(define (problem p)
  (:domain robosuite)
  (:regions
    (top_region (:target wooden_cabinet_1))
    (cook_region (:target flat_stove_1)))
  (:fixtures
    wooden_cabinet_1 - wooden_cabinet
    flat_stove_1 - flat_stove
    main_table - table)
  (:objects
    bowl_1 - akita_black_bowl)
  (:init
    (On bowl_1 main_table))
  (:goal
    (and (Open wooden_cabinet_1) (TurnOn flat_stove_1) (forall (?b - akita_black_bowl) (On ?b ))))
  (:constraints
    (always (On bowl_1 main_table))))
";

#[test]
fn completion_by_position() {
    let mut c = virtual_client();
    c.open(URI, LIBERO);
    let at = |c: &mut Client, p: Value| {
        labels(&c.request(
            1,
            "textDocument/completion",
            json!({"textDocument": {"uri": URI}, "position": p}),
        ))
    };
    // Argument of `open`: only the openable fixture and the region on it.
    let open = at(&mut c, pos(LIBERO, "(Open wooden", 6));
    assert_eq!(open, ["wooden_cabinet_1", "wooden_cabinet_1_top_region"]);
    // Argument of `turnon`: only the switchable ones.
    let on = at(&mut c, pos(LIBERO, "(TurnOn flat", 8));
    assert_eq!(on, ["flat_stove_1", "flat_stove_1_cook_region"]);
    // Inside a quantifier: the variable first, then every entity `on` accepts.
    let var = at(&mut c, pos(LIBERO, "(On ?b )", 7));
    assert_eq!(var[0], "?b");
    assert!(var.contains(&"main_table".to_string()) && var.contains(&"bowl_1".to_string()));
    // Formula position: predicates and connectives; trajectory operators only under
    // `:constraints`.
    let head = at(&mut c, pos(LIBERO, "(Open wooden", 1));
    for p in ["on", "open", "turnon", "moved", "and", "forall"] {
        assert!(head.contains(&p.to_string()), "{p} in {head:?}");
    }
    assert!(!head.contains(&"always".to_string()));
    let constraint = at(&mut c, pos(LIBERO, "(On bowl_1 main_table))))", 1));
    assert!(constraint.contains(&"always".to_string()));
    // A category after `-`.
    let cat = at(&mut c, pos(LIBERO, "akita_black_bowl)\n", 0));
    assert!(
        cat.contains(&"akita_black_bowl".to_string())
            && cat.contains(&"wooden_cabinet".to_string())
    );
    // A section keyword at the top level: only those not present yet.
    let text = "(define (problem p)\n  (:domain robosuite)\n  (:\n";
    c.send(&json!({"method": "textDocument/didChange", "params": {
        "textDocument": {"uri": URI, "version": 2}, "contentChanges": [{"text": text}]}}));
    let kw = at(&mut c, pos(text, "(:\n", 2));
    assert!(kw.contains(&":objects".to_string()) && kw.contains(&":verifier".to_string()));
    assert!(!kw.contains(&":domain".to_string()));
    c.shutdown();
}

#[test]
fn extra_domains_from_options_settings_and_editor() {
    let root = repo().join("tests/data/compile").canonicalize().unwrap();
    let root_uri = format!("file://{}", root.display());
    let problem = std::fs::read_to_string(root.join("ok/derived_predicate.bddl")).unwrap();
    let domain_path = root.join("domains/stacking.bddl");
    let domain_uri = format!("file://{}", domain_path.display());
    let domain = std::fs::read_to_string(&domain_path).unwrap();

    let mut c = Client::start(evwm_lsp::Config::default());
    c.request(
        0,
        "initialize",
        json!({"capabilities": {}, "rootUri": root_uri,
        "initializationOptions": {"stdlibUris": "virtual", "domains": ["domains/stacking.bddl"]}}),
    );
    c.send(&json!({"method": "initialized", "params": {}}));
    assert_eq!(c.open(URI, &problem), Vec::<Value>::new());
    // Definition of a derived predicate lands in the domain file.
    let def = c.request(
        1,
        "textDocument/definition",
        json!({"textDocument": {"uri": URI},
        "position": pos(&problem, "(tower", 1)}),
    );
    assert_eq!(def["uri"], domain_uri.as_str());
    assert_eq!(def["range"]["start"], pos(&domain, "tower ?a", 0));
    let hover = c.request(
        2,
        "textDocument/hover",
        json!({"textDocument": {"uri": URI},
        "position": pos(&problem, "(tower", 1)}),
    );
    let hover = hover["contents"]["value"].as_str().unwrap();
    assert!(
        hover.contains("derived predicate") && hover.contains("(stacked ?a ?b)"),
        "{hover}"
    );

    // The domain opened in the editor and changed there: problems see the edit at once.
    let renamed = domain.replace("(tower ?a", "(towers ?a");
    c.send(
        &json!({"method": "textDocument/didOpen", "params": {"textDocument": {
        "uri": domain_uri, "languageId": "bddl", "version": 1, "text": domain}}}),
    );
    let got = c.send(&json!({"method": "textDocument/didChange", "params": {
        "textDocument": {"uri": domain_uri, "version": 2}, "contentChanges": [{"text": renamed}]}}));
    assert_eq!(
        published(&got, &domain_uri),
        Vec::<Value>::new(),
        "the domain file itself is fine"
    );
    let d = published(&got, URI);
    assert_eq!(d.len(), 1, "{d:?}");
    assert_eq!(d[0]["code"], "E0301");
    assert!(d[0]["message"]
        .as_str()
        .unwrap()
        .contains("did you mean `towers`?"));
    c.send(&json!({"method": "textDocument/didClose", "params": {"textDocument": {"uri": domain_uri}}}));

    // The setting emptied: the domain is gone.
    let got = c.send(&json!({"method": "workspace/didChangeConfiguration",
        "params": {"settings": {"evwm": {"domains": []}}}}));
    let d = published(&got, URI);
    assert_eq!(d[0]["code"], "E0300");
    // A setting naming a missing file: a warning for the user, and the server goes on.
    let got = c.send(&json!({"method": "workspace/didChangeConfiguration",
        "params": {"settings": {"evwm": {"domains": ["no/such.bddl"]}}}}));
    assert!(
        got.iter().any(|m| m["method"] == "window/showMessage"
            && m["params"]["message"]
                .as_str()
                .unwrap()
                .contains("no/such.bddl")),
        "{got:?}"
    );
    c.shutdown();
}

#[test]
fn keeps_serving_after_bad_requests() {
    let mut c = virtual_client();
    c.open(URI, LIBERO);
    let bad =
        c.send(&json!({"id": 1, "method": "textDocument/hover", "params": {"nonsense": true}}));
    assert_eq!(bad[0]["error"]["code"], -32602);
    let closed = c.send(&json!({"id": 2, "method": "textDocument/hover", "params": {
        "textDocument": {"uri": "file:///not/open.bddl"}, "position": {"line": 0, "character": 0}}}));
    assert_eq!(closed[0]["error"]["code"], -32602);
    let unknown = c.send(&json!({"id": 3, "method": "textDocument/rename", "params": {}}));
    assert_eq!(unknown[0]["error"]["code"], -32601);
    let panic = c.send(&json!({"id": 4, "method": "evwm/internalPanic"}));
    assert_eq!(panic[0]["error"]["code"], -32603);
    // Positions past the end of a line or the file are clamped, not a crash.
    for (line, character) in [(0, 999), (999, 0), (3, 5)] {
        for m in [
            "textDocument/hover",
            "textDocument/definition",
            "textDocument/completion",
        ] {
            c.request(5, m, json!({"textDocument": {"uri": URI}, "position": {"line": line, "character": character}}));
        }
    }
    // Garbage and half-typed text still gets diagnostics.
    for (v, text) in [
        "",
        "(",
        ")",
        "(define",
        "(define (problem",
        "\u{FEFF}(😀 é",
        "(:goal (and (On ?",
    ]
    .iter()
    .enumerate()
    {
        let got = c.send(&json!({"method": "textDocument/didChange", "params": {
            "textDocument": {"uri": URI, "version": v + 2}, "contentChanges": [{"text": text}]}}));
        assert!(!published(&got, URI).is_empty(), "{text:?}");
        let p = json!({"textDocument": {"uri": URI}, "position": {"line": 0, "character": 3}});
        c.request(6, "textDocument/completion", p.clone());
        c.request(7, "textDocument/hover", p.clone());
        c.request(
            8,
            "textDocument/documentSymbol",
            json!({"textDocument": {"uri": URI}}),
        );
        c.request(
            9,
            "textDocument/formatting",
            json!({"textDocument": {"uri": URI}, "options": {"tabSize": 2, "insertSpaces": true}}),
        );
    }
    let hover = c.request(
        10,
        "textDocument/hover",
        json!({"textDocument": {"uri": URI}, "position": {"line": 0, "character": 0}}),
    );
    assert_eq!(hover, Value::Null);
    c.shutdown();
}
