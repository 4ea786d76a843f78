//! Property tests of the front end: the parser and compiler never panic, whatever the input;
//! `fmt` is idempotent; formatting never changes the compiled graph.

use evwm_tests::*;
use proptest::prelude::*;

fn compile_bytes(bytes: &[u8]) -> evwm_compiler::Compiled {
    let (text, _) = evwm_compiler::decode(bytes);
    let domains = stdlib();
    let out = evwm_compiler::compile(&text, &domains);
    // The check path (`evwm compile --format none`) reports exactly the same diagnostics.
    assert_eq!(
        evwm_compiler::check(&text, &domains).diagnostics,
        out.diagnostics
    );
    // Every diagnostic renders, and points inside the text.
    for d in &out.diagnostics {
        assert!(d.span().start as usize <= text.len());
        let _ = d.render("prop.bddl", &text, false);
    }
    let _ = evwm_compiler::fmt::format(&text);
    out
}

/// Tokens that appear in task files, plus some that should not.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("define".to_string()),
        Just("problem".to_string()),
        Just(":domain".to_string()),
        Just("robosuite".to_string()),
        Just("omnigibson".to_string()),
        Just(":objects".to_string()),
        Just(":fixtures".to_string()),
        Just(":regions".to_string()),
        Just(":target".to_string()),
        Just(":ranges".to_string()),
        Just(":init".to_string()),
        Just(":goal".to_string()),
        Just(":constraints".to_string()),
        Just(":verifier".to_string()),
        Just("and".to_string()),
        Just("Or".to_string()),
        Just("not".to_string()),
        Just("imply".to_string()),
        Just("forall".to_string()),
        Just("exists".to_string()),
        Just("forn".to_string()),
        Just("forpairs".to_string()),
        Just("fornpairs".to_string()),
        Just("within".to_string()),
        Just("always".to_string()),
        Just("On".to_string()),
        Just("open".to_string()),
        Just("-".to_string()),
        Just("plate".to_string()),
        Just("plate_1".to_string()),
        Just("wooden_cabinet_1".to_string()),
        Just("?x".to_string()),
        Just("\\".to_string()),
        Just(";c\n".to_string()),
        "[a-z_.]{1,8}",
        "-?[0-9]{1,3}(\\.[0-9]{1,5})?(e-?[0-9])?",
        "[^()\\s;]{1,4}",
    ]
}

fn tree() -> impl Strategy<Value = String> {
    let leaf = token();
    leaf.prop_recursive(8, 64, 6, |inner| {
        prop::collection::vec(inner, 0..6).prop_map(|v| format!("({})", v.join(" ")))
    })
}

/// Random well-typed goals over the wine-rack scene of `ok/libero_minimal.bddl`.
fn goal() -> impl Strategy<Value = String> {
    let atom = prop_oneof![
        Just("(On wine_bottle_1 wine_rack_1_top_region)".to_string()),
        Just("(On plate_1 wooden_cabinet_1_top_region)".to_string()),
        Just("(In wine_bottle_1 wooden_cabinet_1_top_region)".to_string()),
        Just("(Open wooden_cabinet_1_top_region)".to_string()),
        Just("(Close wooden_cabinet_1)".to_string()),
        Just("(TurnOn flat_stove_1)".to_string()),
        Just("(Up ?o)".to_string()),
        Just("(On ?o main_table_bottle_init_region)".to_string()),
    ];
    atom.prop_recursive(5, 40, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4)
                .prop_map(|v| format!("(and {})", v.join(" "))),
            prop::collection::vec(inner.clone(), 1..4)
                .prop_map(|v| format!("(Or {})", v.join("\n  "))),
            inner.clone().prop_map(|a| format!("(not {a})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("(imply {a} ; why\n {b})")),
            inner
                .clone()
                .prop_map(|a| format!("(forall (?o - graspable) {a})")),
            inner
                .clone()
                .prop_map(|a| format!("(exists (?o - object)\t{a})")),
            (0u8..3, inner.clone()).prop_map(|(n, a)| format!("(forn ({n}) (?o - object) {a})")),
        ]
    })
}

fn problem(goal: &str) -> String {
    let base =
        std::fs::read_to_string(repo().join("tests/data/compile/ok/libero_minimal.bddl")).unwrap();
    // Close over ?o so atoms outside quantifiers stay well-formed.
    base.replace(
        "(And (On wine_bottle_1 wine_rack_1_top_region))",
        &format!("(forall (?o - plate) {goal})"),
    )
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        // A fixed seed: the same cases on every run and machine; failures are reported, not
        // persisted to files.
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x65766d),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..1500)) {
        compile_bytes(&bytes);
    }

    #[test]
    fn never_panics_on_token_trees(t in tree(), wrap in any::<bool>()) {
        let text = if wrap { format!("(define (problem p) (:domain robosuite) {t})") } else { t };
        compile_bytes(text.as_bytes());
    }

    #[test]
    fn fmt_is_idempotent_on_token_trees(t in tree()) {
        if let Ok(once) = evwm_compiler::fmt::format(&t) {
            let twice = evwm_compiler::fmt::format(&once).expect("formatted text parses");
            prop_assert_eq!(once, twice);
        }
    }

    #[test]
    fn check_reports_what_compile_reports_on_goals(g in goal()) {
        compile_bytes(problem(&g).as_bytes());
    }

    #[test]
    fn fmt_keeps_the_graph(g in goal()) {
        let text = problem(&g);
        let domains = stdlib();
        let a = evwm_compiler::compile(&text, &domains);
        prop_assert!(!a.has_errors(), "{}", render_all("p.bddl", &text, &a.diagnostics));
        let once = evwm_compiler::fmt::format(&text).unwrap();
        let twice = evwm_compiler::fmt::format(&once).unwrap();
        prop_assert_eq!(&once, &twice);
        let b = evwm_compiler::compile(&once, &domains);
        prop_assert_eq!(structure(a.graph.as_ref().unwrap()), structure(b.graph.as_ref().unwrap()));
    }
}

#[test]
fn deep_nesting_does_not_overflow_the_stack() {
    for text in [
        "(".repeat(200_000),
        format!("{}{}", "(not ".repeat(100_000), ")".repeat(100_000)),
        ")".repeat(100_000),
    ] {
        let out = compile_bytes(text.as_bytes());
        assert!(out.has_errors());
    }
}

#[test]
fn hash_consing_shares_equal_subformulas() {
    let text = problem("(and (Up ?o) (not (Up ?o)) (Up ?o) (or (Up ?o) (not (Up ?o))))");
    let g = evwm_compiler::compile(&text, &stdlib()).graph.unwrap();
    // One `(up plate_1)` atom node and one `not` over it, whatever the repetition.
    let ups = g
        .nodes
        .values()
        .iter()
        .filter(|n| matches!(n, evwm_compiler::graph::Node::Atom { .. }))
        .count();
    assert_eq!(ups, g.atoms.len());
    let nots = g
        .nodes
        .values()
        .iter()
        .filter(|n| matches!(n, evwm_compiler::graph::Node::Not { .. }))
        .count();
    assert_eq!(nots, 1);
}

/// Inputs the fuzzer (compiler/fuzz) found; each once broke an invariant.
#[test]
fn fuzzer_regressions() {
    let cases: &[&[u8]] = &[
        // A comment ending in several CRs was trimmed by one CR per formatting pass.
        &[
            48, 180, 151, 151, 151, 151, 151, 151, 151, 151, 151, 59, 0, 13, 13,
        ],
        // Tab-indented lines with invalid UTF-8 overflowed annotate-snippets' margin arithmetic
        // (caught by `catch_unwind` in a release build; a panic under debug assertions).
        &[
            9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 255, 255, 255, 255, 255, 255, 255, 255, 255,
            255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255,
            255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 9,
            9, 9, 9, 250, 242, 129, 167, 129, 242, 129, 167, 93, 129, 250, 41, 250, 33, 250, 41,
            251, 41,
        ],
        // A typed-list `-` followed by a comment took the comment as its type, so the closing
        // parentheses were printed inside the comment (found by fmt_is_idempotent_on_token_trees).
        b"(((problem - ;c\n)))",
    ];
    for bytes in cases {
        let (text, _) = evwm_compiler::decode(bytes);
        compile_bytes(bytes);
        if let Ok(once) = evwm_compiler::fmt::format(&text) {
            assert_eq!(
                evwm_compiler::fmt::format(&once).unwrap(),
                once,
                "{bytes:?}"
            );
        }
    }
}
