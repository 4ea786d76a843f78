//! Data-driven compiler tests. Each `data/compile/{ok,err}/NAME.bddl` is compiled with the
//! stdlib domains (plus `; domain: FILE` headers naming files in `data/compile/domains/`), and
//! its rendered diagnostics are compared with `NAME.stderr` beside it; `ok/` cases also compare
//! the graph summary with `NAME.summary`. Files under `err/` start with `; code: EXXXX`, the
//! diagnostic the case exists for. Set `EVWM_BLESS=1` to rewrite the snapshots.

use evwm_tests::*;
use std::path::Path;

fn domains_for(text: &str, base: &Path) -> evwm_compiler::DomainSet {
    let mut set = stdlib();
    for line in text.lines().take_while(|l| l.starts_with(';')) {
        if let Some(f) = line.strip_prefix("; domain:") {
            let path = base.join("domains").join(f.trim());
            let src = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            set.add_source(&format!("domains/{}", f.trim()), &src);
        }
    }
    set
}

fn check_snapshot(path: &Path, actual: &str, failures: &mut Vec<String>) {
    let bless = std::env::var_os("EVWM_BLESS").is_some();
    let expected = std::fs::read_to_string(path).unwrap_or_default();
    if expected != actual {
        if bless {
            std::fs::write(path, actual).unwrap();
        } else {
            failures.push(format!(
                "{} differs:\n--- expected\n{expected}\n--- actual\n{actual}",
                path.display()
            ));
        }
    }
}

fn run(kind: &str) -> usize {
    let base = repo().join("tests/data/compile");
    let cases = files(&base.join(kind), "bddl");
    let mut failures = Vec::new();
    for case in &cases {
        let bytes = std::fs::read(case).unwrap();
        let (text, decode_error) = evwm_compiler::decode(&bytes);
        let origin = format!("{kind}/{}", case.file_name().unwrap().to_string_lossy());
        let domains = domains_for(&text, &base);
        let mut out = evwm_compiler::compile(&text, &domains);
        out.diagnostics.splice(0..0, decode_error);
        for d in &out.diagnostics {
            assert!(
                d.span().start as usize <= text.len(),
                "{origin}: span past the end: {d:?}"
            );
        }
        let rendered = render_all(&origin, &text, &out.diagnostics);
        check_snapshot(&case.with_extension("stderr"), &rendered, &mut failures);
        if kind == "ok" {
            if out.has_errors() {
                failures.push(format!("{origin}: expected no errors:\n{rendered}"));
            }
            match &out.graph {
                Some(g) => check_snapshot(
                    &case.with_extension("summary"),
                    &evwm_compiler::emit::summary(g, &origin),
                    &mut failures,
                ),
                None => failures.push(format!("{origin}: no graph")),
            }
        } else {
            let want = text
                .lines()
                .next()
                .and_then(|l| l.strip_prefix("; code:"))
                .map(str::trim);
            let Some(want) = want else {
                failures.push(format!("{origin}: first line must be `; code: EXXXX`"));
                continue;
            };
            if !out.diagnostics.iter().any(|d| d.code == want) {
                failures.push(format!(
                    "{origin}: expected a {want} diagnostic, got:\n{rendered}"
                ));
            }
            if !out.has_errors() {
                failures.push(format!("{origin}: expected an error"));
            }
            if out.graph.is_some() {
                failures.push(format!(
                    "{origin}: a file with errors must not produce a graph"
                ));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failure(s):\n{}",
        failures.len(),
        failures.join("\n\n")
    );
    cases.len()
}

#[test]
fn ok_cases() {
    assert!(run("ok") >= 8);
}

#[test]
fn err_cases() {
    assert!(run("err") >= 40);
}

/// Domain files with errors, compiled on their own.
#[test]
fn domain_err_cases() {
    let base = repo().join("tests/data/compile/domain_err");
    let cases = files(&base, "bddl");
    assert!(cases.len() >= 4);
    let mut failures = Vec::new();
    for case in &cases {
        let text = std::fs::read_to_string(case).unwrap();
        let origin = format!("domain_err/{}", case.file_name().unwrap().to_string_lossy());
        let mut set = evwm_compiler::DomainSet::new();
        let report = set.add_source(&origin, &text);
        let want = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("; code:"))
            .map(str::trim)
            .expect("`; code:` header");
        if !report
            .diagnostics
            .iter()
            .any(|d| d.code == want && d.is_error())
        {
            failures.push(format!(
                "{origin}: expected {want}, got {:?}",
                report.diagnostics
            ));
        }
        assert!(
            set.domains.is_empty(),
            "{origin}: a domain with errors must not be added"
        );
        check_snapshot(
            &case.with_extension("stderr"),
            &render_all(&origin, &text, &report.diagnostics),
            &mut failures,
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
