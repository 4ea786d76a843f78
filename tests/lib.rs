//! Helpers shared by the cross-crate tests: where `../shared` is, the stdlib domains, and a
//! span-free rendering of a graph for comparing two compilations.

use evwm_compiler::{DomainSet, Graph};
use std::path::{Path, PathBuf};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// `../shared` beside the checkout (override with `EVWM_SHARED`).
pub fn shared() -> PathBuf {
    std::env::var_os("EVWM_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("..").join("shared"))
}

/// The stdlib domains, asserting they compile cleanly.
pub fn stdlib() -> DomainSet {
    let (set, reports) = evwm_stdlib::domain_set();
    for r in reports {
        assert!(
            r.diagnostics.is_empty(),
            "stdlib domain {} has diagnostics: {:?}",
            r.origin,
            r.diagnostics
        );
    }
    set
}

/// Files under `dir` with extension `ext`, sorted, recursively.
pub fn files(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == ext) {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Everything in a graph except spans, so two compilations can be compared for equality.
pub fn structure(g: &Graph) -> String {
    format!(
        "{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}\n{:?}",
        g.problem,
        g.domain,
        g.language,
        g.entities.values(),
        g.atoms.values(),
        g.nodes.values(),
        g.init,
        g.goal,
        g.constraints,
        g.obj_of_interest,
        g.verifier
    )
}

/// Every diagnostic rendered without colour, as the CLI prints it.
pub fn render_all(origin: &str, text: &str, diags: &[evwm_compiler::Diagnostic]) -> String {
    diags
        .iter()
        .map(|d| format!("{}\n", d.render(origin, text, false)))
        .collect()
}
