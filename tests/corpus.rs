//! Every task file of the shared corpus compiles with zero errors; formatting each one is
//! idempotent and leaves its graph unchanged.

use evwm_tests::*;

fn corpus(sub: &str) -> Vec<std::path::PathBuf> {
    let dir = shared().join("corpus").join(sub);
    let files = files(&dir, "bddl")
        .into_iter()
        .filter(|p| {
            !p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("domain_")
        })
        .collect::<Vec<_>>();
    assert!(
        !files.is_empty(),
        "no task files under {} (is ../shared beside the checkout?)",
        dir.display()
    );
    files
}

fn compile_all(sub: &str, expect: usize) {
    let domains = stdlib();
    let files = corpus(sub);
    assert_eq!(files.len(), expect, "corpus size changed");
    let mut failures = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let out = evwm_compiler::compile(&text, &domains);
        if out.has_errors() || out.graph.is_none() {
            failures.push(render_all(
                &f.display().to_string(),
                &text,
                &out.diagnostics,
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} files failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}

#[test]
fn all_libero_files_compile() {
    compile_all("libero", 100);
}

#[test]
fn all_behavior_activities_compile() {
    compile_all("behavior", 40);
}

#[test]
fn libero_goal_files_warn_only_about_bowl_drainer() {
    let domains = stdlib();
    for f in corpus("libero/libero_goal") {
        let text = std::fs::read_to_string(&f).unwrap();
        let out = evwm_compiler::compile(&text, &domains);
        let codes: Vec<&str> = out.diagnostics.iter().map(|d| d.code).collect();
        assert_eq!(codes, ["W0306", "W0306"], "{}", f.display());
        assert!(out
            .diagnostics
            .iter()
            .all(|d| d.message.contains("bowl_drainer_1")));
    }
}

#[test]
fn behavior_domain_files_are_valid_domains() {
    for name in ["domain_omnigibson.bddl", "domain_igibson.bddl"] {
        let path = shared().join("corpus/behavior").join(name);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut set = evwm_compiler::DomainSet::new();
        let report = set.add_source(name, &text);
        assert!(
            report.diagnostics.is_empty(),
            "{name}: {:?}",
            report.diagnostics
        );
        assert_eq!(set.domains.len(), 1);
    }
    // BEHAVIOR's own domain leaves `inroom` untyped, so room names are unknown objects there;
    // the error says what to do instead.
    let mut set = stdlib();
    let text =
        std::fs::read_to_string(shared().join("corpus/behavior/domain_omnigibson.bddl")).unwrap();
    set.add_source("domain_omnigibson.bddl", &text);
    let spec =
        std::fs::read_to_string(shared().join("corpus/behavior/bringing_water/problem0.bddl"))
            .unwrap();
    let out = evwm_compiler::compile(&spec, &set);
    let e = out
        .diagnostics
        .iter()
        .find(|d| d.code == "E0303")
        .expect("room names are unknown under the untyped domain");
    assert!(e.help.as_deref().unwrap_or("").contains("room"));
}

#[test]
fn formatting_the_corpus_is_idempotent_and_keeps_the_graph() {
    let domains = stdlib();
    let mut files = corpus("libero");
    files.extend(corpus("behavior"));
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let once =
            evwm_compiler::fmt::format(&text).unwrap_or_else(|d| panic!("{}: {d:?}", f.display()));
        let twice = evwm_compiler::fmt::format(&once).unwrap();
        assert_eq!(once, twice, "fmt is not idempotent on {}", f.display());
        let a = evwm_compiler::compile(&text, &domains).graph.unwrap();
        let b = evwm_compiler::compile(&once, &domains).graph.unwrap();
        assert_eq!(
            structure(&a),
            structure(&b),
            "fmt changed the graph of {}",
            f.display()
        );
    }
}

#[test]
fn project_specs_compile_cleanly() {
    let domains = stdlib();
    let specs = files(&repo().join("specs"), "bddl");
    assert!(!specs.is_empty());
    for f in specs {
        let text = std::fs::read_to_string(&f).unwrap();
        let out = evwm_compiler::compile(&text, &domains);
        assert!(
            out.diagnostics.is_empty(),
            "{}:\n{}",
            f.display(),
            render_all(&f.display().to_string(), &text, &out.diagnostics)
        );
        assert_eq!(
            evwm_compiler::fmt::format(&text).unwrap(),
            text,
            "{} is not in canonical format (run evwm fmt)",
            f.display()
        );
    }
}

/// The whole of both benchmarks, not just the files in `../shared`: LIBERO's 130 task files and
/// BEHAVIOR's 1016 activities, in folders named by `EVWM_LIBERO_BDDL` and `EVWM_BEHAVIOR_BDDL`.
/// `.ci/run` fetches them from PyPI (the `libero` and `bddl` packages) before the tests; without
/// the variables this test says it is skipped.
#[test]
fn full_benchmarks_compile_when_fetched() {
    let domains = stdlib();
    for (var, expect) in [("EVWM_LIBERO_BDDL", 130), ("EVWM_BEHAVIOR_BDDL", 1016)] {
        let Some(dir) = std::env::var_os(var) else {
            eprintln!("skipped: {var} is not set (.ci/run sets it)");
            continue;
        };
        let files: Vec<_> = files(std::path::Path::new(&dir), "bddl")
            .into_iter()
            .filter(|p| {
                !p.file_name()
                    .unwrap()
                    .to_string_lossy()
                    .starts_with("domain_")
            })
            .collect();
        assert_eq!(
            files.len(),
            expect,
            "{var}={}",
            std::path::Path::new(&dir).display()
        );
        let mut failures = Vec::new();
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            let out = evwm_compiler::compile(&text, &domains);
            if out.has_errors() {
                failures.push(render_all(
                    &f.display().to_string(),
                    &text,
                    &out.diagnostics,
                ));
            }
        }
        assert!(
            failures.is_empty(),
            "{} of {expect} failed:\n{}",
            failures.len(),
            failures.join("\n")
        );
    }
}
