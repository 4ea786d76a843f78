//! `evwm_compiler::check` (what `evwm compile --format none` runs: the graph is not built where
//! building it cannot report anything) reports exactly what `compile` reports, on every task file
//! the repository and ../shared hold, on the full LIBERO and BEHAVIOR sets when `.ci/run` fetched
//! them, and where grounding itself fails (E0405). Random inputs: tests/properties.rs checks the
//! same equality on every generated case.

use evwm_tests::*;

fn same_diagnostics(origin: &str, text: &str, domains: &evwm_compiler::DomainSet) {
    let full = evwm_compiler::compile(text, domains);
    let fast = evwm_compiler::check(text, domains);
    assert!(fast.graph.is_none());
    assert_eq!(
        fast.diagnostics,
        full.diagnostics,
        "{origin}: check and compile disagree\ncompile:\n{}\ncheck:\n{}",
        render_all(origin, text, &full.diagnostics),
        render_all(origin, text, &fast.diagnostics)
    );
}

fn task_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    files(dir, "bddl")
        .into_iter()
        .filter(|p| {
            !p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("domain")
        })
        .collect()
}

#[test]
fn check_reports_what_compile_reports_on_every_fixture() {
    let domains = stdlib();
    let mut dirs = vec![
        shared().join("corpus"),
        repo().join("tests/data"),
        repo().join("specs"),
        repo().join("examples"),
    ];
    for var in ["EVWM_LIBERO_BDDL", "EVWM_BEHAVIOR_BDDL"] {
        match std::env::var_os(var) {
            Some(d) => dirs.push(d.into()),
            None => eprintln!("note: {var} is not set (.ci/run sets it): that set is not compared"),
        }
    }
    let mut n = 0;
    let mut with_errors = 0;
    for dir in &dirs {
        for path in task_files(dir) {
            let (text, _) = evwm_compiler::decode(&std::fs::read(&path).unwrap());
            same_diagnostics(&path.display().to_string(), &text, &domains);
            n += 1;
            with_errors += evwm_compiler::compile(&text, &domains).has_errors() as usize;
        }
    }
    // The corpus alone has 140 task files; tests/data holds the error cases.
    assert!(n >= 250, "only {n} task files found");
    assert!(with_errors >= 50, "only {with_errors} files with errors");
}

/// A problem whose goal grounds to more than MAX_NODES nodes: `check` must ground it too, to
/// report E0405 as `compile` does.
#[test]
fn check_grounds_when_the_graph_may_be_too_big() {
    let domains = stdlib();
    let base =
        std::fs::read_to_string(repo().join("tests/data/compile/ok/libero_minimal.bddl")).unwrap();
    let plates: String = (2..=40).map(|i| format!(" plate_{i} - plate")).collect();
    let text = base
        .replace("plate_1 - plate)", &format!("plate_1 - plate{plates})"))
        .replace(
            "(And (On wine_bottle_1 wine_rack_1_top_region))",
            "(forall (?a - plate ?b - plate ?c - plate ?d - plate) \
             (or (On ?a ?b) (On ?c ?d)))",
        );
    let full = evwm_compiler::compile(&text, &domains);
    assert!(
        full.diagnostics.iter().any(|d| d.code == "E0405"),
        "{}",
        render_all("big.bddl", &text, &full.diagnostics)
    );
    same_diagnostics("big.bddl", &text, &domains);
    // Just under the bound (20 plates: 160,000 groundings) is not an error either way.
    let small: String = (2..=20).map(|i| format!(" plate_{i} - plate")).collect();
    let text = text.replace(&plates, &small);
    assert!(!evwm_compiler::compile(&text, &domains).has_errors());
    same_diagnostics("small.bddl", &text, &domains);
}
