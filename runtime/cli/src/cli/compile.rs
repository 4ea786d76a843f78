//! `evwm compile`.

use super::{SpecReader, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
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
    /// What to print on stdout for each file (`--emit` is the old spelling).
    #[arg(long = "format", alias = "emit", value_name = "FORMAT", value_enum, default_value_t = Emit::Summary)]
    emit: Emit,
    /// Predicate semantics of the verifier that `--format program` prints.
    #[arg(long, value_enum, default_value_t = super::ProfileArg::Libero)]
    profile: super::ProfileArg,
    /// Threads compiling files (default: the number of CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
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

/// `--format program`: the lowered program of the task's roots, then the verifier's event schema
/// (no scene).
fn program_text(g: &evwm_compiler::Graph, origin: &str, profile: Profile) -> String {
    let program = lower::lower(g, &lower::task_roots(g));
    let v = Verifier::new(g.clone(), None, profile);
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
    // No `stat` for an argument named `*.bddl`: a directory of that name is found by reading
    // it, and expanded where it stands.
    let specs = super::expand_specs_lazily(&args.specs);
    if args.jobs == Some(0) {
        eprintln!("error: --jobs 0: give at least one thread");
        return EXIT_USAGE;
    }
    let how = How {
        emit: args.emit,
        profile: args.profile.profile(),
        color,
    };
    let outcomes = compile_all(&specs, &domains, how, args.jobs);
    let mut files = Vec::new();
    let (mut n, mut n_err_files, mut n_warn) = (0, 0, 0);
    let mut queue: std::collections::VecDeque<FileResult> = outcomes.into();
    while let Some(outcome) = queue.pop_front() {
        let done = match outcome {
            FileResult::Unreadable(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
            FileResult::Directory(dir) => {
                let inner = super::expand_specs(std::slice::from_ref(&dir));
                for r in compile_all(&inner, &domains, how, args.jobs)
                    .into_iter()
                    .rev()
                {
                    queue.push_front(r);
                }
                continue;
            }
            FileResult::Compiled(done) => done,
        };
        n += 1;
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

enum FileResult {
    Unreadable(String),
    /// A `*.bddl` argument that reading found to be a directory: expanded by the caller.
    Directory(PathBuf),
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

/// What to make of each file.
#[derive(Clone, Copy)]
struct How {
    emit: Emit,
    profile: Profile,
    color: bool,
}

fn compile_all(
    specs: &[PathBuf],
    domains: &evwm_compiler::DomainSet,
    how: How,
    jobs: Option<usize>,
) -> Vec<FileResult> {
    use rayon::prelude::*;
    let workers = jobs
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .clamp(1, specs.len().max(1));
    let each = |path: &PathBuf| compile_one(path, domains, how);
    // One worker (`--jobs 1`, one CPU, or one file) runs on this thread: no pool is started.
    if workers == 1 {
        return specs.iter().map(each).collect();
    }
    match rayon::ThreadPoolBuilder::new().num_threads(workers).build() {
        Ok(pool) => pool.install(|| specs.par_iter().map(each).collect()),
        Err(_) => specs.iter().map(each).collect(),
    }
}

fn compile_one(path: &PathBuf, domains: &evwm_compiler::DomainSet, how: How) -> FileResult {
    // One read buffer per worker, reused for every file it compiles; valid UTF-8 (every real
    // task file) is compiled in place, without a copy.
    thread_local! {
        static READER: std::cell::RefCell<SpecReader> = std::cell::RefCell::default();
    }
    READER.with(|reader| {
        let mut reader = reader.borrow_mut();
        let bytes = match reader.read(path) {
            Ok(b) => b,
            Err((_, true)) => return FileResult::Directory(path.clone()),
            Err((e, false)) => return FileResult::Unreadable(e),
        };
        let origin = path.display().to_string();
        match std::str::from_utf8(bytes) {
            Ok(text) => compiled(&origin, text, None, domains, how),
            Err(_) => {
                let (text, bad) = evwm_compiler::decode(bytes);
                compiled(&origin, &text, bad, domains, how)
            }
        }
    })
}

fn compiled(
    origin: &str,
    text: &str,
    decode_error: Option<Diagnostic>,
    domains: &evwm_compiler::DomainSet,
    how: How,
) -> FileResult {
    let How {
        emit,
        profile,
        color,
    } = how;
    // `--format none` prints only diagnostics: the check path reports the same ones without
    // building a graph nobody reads.
    let mut out = if emit == Emit::None {
        evwm_compiler::check(text, domains)
    } else {
        evwm_compiler::compile(text, domains)
    };
    if let Some(d) = decode_error {
        out.diagnostics.insert(0, d);
        out.graph = None;
    }
    let diagnostics: String = out
        .diagnostics
        .iter()
        .map(|d| format!("{}\n\n", d.render(origin, text, color)))
        .collect();
    let errors = out.diagnostics.iter().filter(|d| d.is_error()).count();
    let warnings = out
        .diagnostics
        .iter()
        .filter(|d| d.severity == evwm_compiler::Severity::Warning)
        .count();
    let (stdout, json) = match (emit, &out.graph) {
        (Emit::Summary, Some(g)) => (emit::summary(g, origin), None),
        (Emit::Dot, Some(g)) => (emit::dot(g), None),
        (Emit::Program, Some(g)) => (program_text(g, origin, profile), None),
        (Emit::Json, graph) => (
            String::new(),
            Some(json!({
                "file": origin,
                "errors": errors,
                "warnings": warnings,
                "diagnostics": out.diagnostics.iter().map(|d| diag_json(d, text)).collect::<Vec<_>>(),
                "graph": graph.as_ref().map(|g| emit::json(g, origin, text)),
            })),
        ),
        _ => (String::new(), None),
    };
    FileResult::Compiled(Done {
        diagnostics,
        stdout,
        json,
        errors,
        warnings,
    })
}
