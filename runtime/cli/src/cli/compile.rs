//! `evwm compile`.

use super::{read_source, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_compiler::{emit, lower, Diagnostic};
use evwm_verify::verifier::Verifier;
use evwm_verify::Profile;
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
    /// Task specs to compile: files, directories (every `.bddl` below them, domain files left
    /// out) or `-` for standard input.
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
    let (domains, failed) = match super::load_domains(&args.domains, color) {
        Ok(d) => d,
        Err(code) => return code,
    };
    // Files compile in parallel (one worker per CPU); output keeps argument order.
    let specs = super::expand_specs(&args.specs);
    let outcomes = compile_all(&specs, &domains, args.emit, color);
    let mut files = Vec::new();
    let (mut n_err_files, mut n_warn) = (0, 0);
    for outcome in outcomes {
        let done = match outcome {
            Outcome::Unreadable(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
            Outcome::Compiled(done) => done,
        };
        eprint!("{}", done.diagnostics);
        print!("{}", done.stdout);
        n_warn += done.warnings;
        if done.errors > 0 {
            n_err_files += 1;
        }
        files.extend(done.json);
    }
    if args.emit == Emit::Json {
        let doc = json!({ "format": "evwm.compile/1", "files": files });
        println!("{}", serde_json::to_string_pretty(&doc).unwrap_or_default());
    }
    let n = specs.len();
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

enum Outcome {
    Unreadable(String),
    Compiled(Done),
}

/// One file's results, rendered.
struct Done {
    diagnostics: String,
    stdout: String,
    json: Option<serde_json::Value>,
    errors: usize,
    warnings: usize,
}

fn compile_all(
    specs: &[PathBuf],
    domains: &evwm_compiler::DomainSet,
    emit: Emit,
    color: bool,
) -> Vec<Outcome> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .clamp(1, specs.len().max(1));
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Outcome>>> = specs.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(path) = specs.get(i) else { break };
                let outcome = compile_one(path, domains, emit, color);
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(outcome);
            });
        }
    });
    slots
        .into_iter()
        .map(|m| {
            m.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .unwrap_or_else(|| {
                    Outcome::Unreadable("error: internal: a file was not compiled".into())
                })
        })
        .collect()
}

fn compile_one(
    path: &PathBuf,
    domains: &evwm_compiler::DomainSet,
    emit: Emit,
    color: bool,
) -> Outcome {
    let src = match read_source(path) {
        Ok(s) => s,
        Err(e) => return Outcome::Unreadable(e),
    };
    let mut out = evwm_compiler::compile(&src.text, domains);
    if let Some(d) = src.decode_error.clone() {
        out.diagnostics.insert(0, d);
        out.graph = None;
    }
    let diagnostics: String = out
        .diagnostics
        .iter()
        .map(|d| format!("{}\n\n", d.render(&src.origin, &src.text, color)))
        .collect();
    let errors = out.diagnostics.iter().filter(|d| d.is_error()).count();
    let warnings = out
        .diagnostics
        .iter()
        .filter(|d| d.severity == evwm_compiler::Severity::Warning)
        .count();
    let (stdout, json) = match (emit, &out.graph) {
        (Emit::Summary, Some(g)) => (emit::summary(g, &src.origin), None),
        (Emit::Dot, Some(g)) => (emit::dot(g), None),
        (Emit::Program, Some(g)) => (program_text(g, &src.origin), None),
        (Emit::Json, graph) => (
            String::new(),
            Some(json!({
                "file": src.origin,
                "errors": errors,
                "warnings": warnings,
                "diagnostics": out.diagnostics.iter().map(|d| diag_json(d, &src.text)).collect::<Vec<_>>(),
                "graph": graph.as_ref().map(|g| emit::json(g, &src.origin, &src.text)),
            })),
        ),
        _ => (String::new(), None),
    };
    Outcome::Compiled(Done {
        diagnostics,
        stdout,
        json,
        errors,
        warnings,
    })
}
