//! `evwm compile`.

use super::{print_diagnostics, read_source, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_compiler::{emit, lower, Diagnostic};
use evwm_runtime::verifier::Verifier;
use evwm_runtime::Profile;
use serde_json::json;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Add a domain file, or override a stdlib domain of the same name (repeatable).
    #[arg(long = "domain", value_name = "FILE")]
    domains: Vec<PathBuf>,
    /// What to print on stdout for each file.
    #[arg(long, value_enum, default_value_t = Emit::Summary)]
    emit: Emit,
    /// Task specs to compile (`-` reads standard input).
    #[arg(required = true, value_name = "SPEC")]
    specs: Vec<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Emit {
    /// A few lines per file: counts of entities, atoms and nodes, and the goal.
    Summary,
    /// One JSON document (`evwm.compile/1`) holding each file's diagnostics and graph.
    Json,
    /// Graphviz DOT, one digraph per file.
    Dot,
    /// The lowered flat program (goal, subgoals, init literals) and the event schema.
    Program,
    /// Nothing: diagnostics only.
    None,
}

fn diag_json(d: &Diagnostic, text: &str) -> serde_json::Value {
    let (line, col) = d.line_col(text);
    json!({
        "severity": d.severity,
        "code": d.code,
        "message": d.message,
        "line": line,
        "col": col,
        "span": d.span(),
        "labels": d.labels,
        "help": d.help,
        "notes": d.notes,
    })
}

/// `--emit program`: the lowered program of the task's roots, then the verifier's event schema
/// (profile `libero`, no scene).
fn program_text(g: &evwm_compiler::Graph, origin: &str) -> String {
    let program = lower::lower(g, &lower::task_roots(g));
    let v = Verifier::new(g.clone(), None, Profile::Libero);
    format!(
        "{origin}: program {} ({} instructions, {} atoms)\n{}event schema: {} channels\n{}",
        g.problem,
        program.len(),
        program.atoms.len(),
        program.render(g),
        v.schema().len(),
        v.schema().render()
    )
}

pub fn run(args: Args, color: bool) -> u8 {
    let (mut domains, reports) = evwm_stdlib::domain_set();
    let mut failed = false;
    for r in &reports {
        // Stdlib domains are part of evwm; show anything they report.
        print_diagnostics(&r.origin, &r.source, &r.diagnostics, color);
    }
    for path in &args.domains {
        let src = match read_source(path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
        };
        let mut report = domains.add_source(&src.origin, &src.text);
        report.diagnostics.splice(0..0, src.decode_error.clone());
        print_diagnostics(&src.origin, &src.text, &report.diagnostics, color);
        if report.diagnostics.iter().any(|d| d.is_error()) {
            failed = true;
        }
    }
    let mut files = Vec::new();
    let (mut n_err_files, mut n_warn) = (0, 0);
    for path in &args.specs {
        let src = match read_source(path) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
        };
        let mut out = evwm_compiler::compile(&src.text, &domains);
        if let Some(d) = src.decode_error.clone() {
            out.diagnostics.insert(0, d);
            out.graph = None;
        }
        print_diagnostics(&src.origin, &src.text, &out.diagnostics, color);
        let errors = out.diagnostics.iter().filter(|d| d.is_error()).count();
        let warnings = out
            .diagnostics
            .iter()
            .filter(|d| d.severity == evwm_compiler::Severity::Warning)
            .count();
        n_warn += warnings;
        if errors > 0 {
            n_err_files += 1;
        }
        match args.emit {
            Emit::Summary => {
                if let Some(g) = &out.graph {
                    print!("{}", emit::summary(g, &src.origin));
                }
            }
            Emit::Dot => {
                if let Some(g) = &out.graph {
                    print!("{}", emit::dot(g));
                }
            }
            Emit::Program => {
                if let Some(g) = &out.graph {
                    print!("{}", program_text(g, &src.origin));
                }
            }
            Emit::Json => files.push(json!({
                "file": src.origin,
                "errors": errors,
                "warnings": warnings,
                "diagnostics": out.diagnostics.iter().map(|d| diag_json(d, &src.text)).collect::<Vec<_>>(),
                "graph": out.graph.as_ref().map(|g| emit::json(g, &src.origin, &src.text)),
            })),
            Emit::None => {}
        }
    }
    if args.emit == Emit::Json {
        let doc = json!({ "format": "evwm.compile/1", "files": files });
        println!("{}", serde_json::to_string_pretty(&doc).unwrap_or_default());
    }
    let n = args.specs.len();
    eprintln!(
        "compiled {n} file{}: {} ok, {n_err_files} with errors, {n_warn} warning{}",
        if n == 1 { "" } else { "s" },
        n - n_err_files,
        if n_warn == 1 { "" } else { "s" }
    );
    if failed || n_err_files > 0 {
        EXIT_FAIL
    } else {
        EXIT_OK
    }
}
