//! Argument parsing and the subcommands.

mod bench_plan;
mod check;
mod compile;
mod eval_model;
mod fmt;
mod label;
mod lsp;
mod plan;
mod ppo;
mod record;
mod run;
mod train;

use clap::{Parser, Subcommand, ValueEnum};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

/// Exit statuses shared by every subcommand.
pub const EXIT_OK: u8 = 0;
/// Some input has an error (a spec that does not compile, a goal that does not hold).
pub const EXIT_FAIL: u8 = 1;
/// Usage or I/O error: nothing could be evaluated.
pub const EXIT_USAGE: u8 = 2;

#[derive(Parser)]
#[command(
    name = "evwm",
    version,
    about = "Compile BDDL task specs into verifiers and check them",
    propagate_version = true
)]
struct Cli {
    /// Colour diagnostics: auto (when stderr is a terminal and NO_COLOR is unset), always, never.
    #[arg(long, global = true, value_enum, default_value_t = Color::Auto)]
    color: Color,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Color {
    Auto,
    Always,
    Never,
}

#[derive(Subcommand)]
enum Command {
    /// Type-check task specs and print their typed predicate graphs.
    Compile(compile::Args),
    /// Rewrite task specs in the canonical layout (or check that they are).
    Fmt(fmt::Args),
    /// Evaluate a spec over recorded episodes (MCAP, JSON Lines) and report verdicts.
    Check(check::Args),
    /// Write an evwm log (MCAP or JSON Lines) from another log or from JSON Lines on stdin.
    Record(record::Args),
    /// Simulate a spec's task (LIBERO-goal tabletop, PointMaze, Wall-Single or the rope; default:
    /// the wine-rack task) with a policy, record the episode to MCAP and check it with the
    /// compiled verifier.
    Run(run::RunArgs),
    /// Collect many simulated episodes (states, actions, optional images and MCAP logs).
    Dataset(run::DatasetArgs),
    /// Serve the Language Server Protocol over stdio: diagnostics as you type, hover,
    /// definitions, completion and formatting for task files.
    Lsp(lsp::Args),
    /// Print the verifier's event vector and score terms on every frame of recorded logs.
    Label(label::Args),
    /// Residual PPO proposals around demonstration windows: `ppo train`, `ppo eval`.
    Ppo(ppo::Args),
    /// Plan one simulated episode in a learned model's feature space (feature, EV-WM, hybrid or
    /// oracle CEM), record it and check it with the compiled verifier.
    Plan(plan::Args),
    /// Run a planning table from a TOML config: planners × goals × model seeds × episodes.
    BenchPlan(bench_plan::Args),
    /// Train a world model (encoder, feature dynamics, the spec's event heads) on a dataset.
    Train(train::Args),
    /// Evaluate a trained world model on held-out episodes (AUC / MAE per event channel).
    EvalModel(eval_model::Args),
}

pub fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { EXIT_USAGE } else { EXIT_OK });
        }
    };
    let color = match cli.color {
        Color::Always => true,
        Color::Never => false,
        Color::Auto => std::env::var_os("NO_COLOR").is_none() && std::io::stderr().is_terminal(),
    };
    let code = match cli.command {
        Command::Compile(a) => compile::run(a, color),
        Command::Fmt(a) => fmt::run(a, color),
        Command::Check(a) => check::run(a, color),
        Command::Record(a) => record::run(a),
        Command::Run(a) => run::run(a, color),
        Command::Dataset(a) => run::dataset(a, color),
        Command::Lsp(a) => lsp::run(a),
        Command::Label(a) => label::run(a, color),
        Command::Ppo(a) => ppo::run(a, color),
        Command::Plan(a) => plan::run(a, color),
        Command::BenchPlan(a) => bench_plan::run(a, color),
        Command::Train(a) => train::run(a, color),
        Command::EvalModel(a) => eval_model::run(a, color),
    };
    ExitCode::from(code)
}

/// Predicate semantics, the same flag on every command that compiles or judges.
#[derive(Clone, Copy, PartialEq, ValueEnum, Default)]
pub enum ProfileArg {
    /// Reproduce the reference benchmark (LIBERO's `check_success`, bddl's evaluation).
    #[default]
    Libero,
    /// Repair its weak spots (table zones need contact; `In` an object is containment).
    Strict,
}

impl ProfileArg {
    pub fn profile(self) -> evwm_verify::Profile {
        match self {
            ProfileArg::Libero => evwm_verify::Profile::Libero,
            ProfileArg::Strict => evwm_verify::Profile::Strict,
        }
    }
}

/// `--profile` and `--domain`, flattened into every command that compiles a spec and judges it.
#[derive(clap::Args, Default)]
pub struct JudgeArgs {
    /// Predicate semantics: `libero` reproduces LIBERO's check_success, `strict` repairs it.
    #[arg(long, value_enum, default_value_t = ProfileArg::Libero)]
    pub profile: ProfileArg,
    /// Add a domain file, or override a stdlib domain of the same name (repeatable).
    #[arg(long = "domain", value_name = "FILE")]
    pub domains: Vec<PathBuf>,
}

/// A source file read from disk (or `-` for standard input).
pub struct Source {
    pub origin: String,
    pub text: String,
    /// Set when the bytes were not valid UTF-8.
    pub decode_error: Option<evwm_compiler::Diagnostic>,
}

pub fn read_source(path: &PathBuf) -> Result<Source, String> {
    let bytes = if path.as_os_str() == "-" {
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut std::io::stdin(), &mut b)
            .map_err(|e| format!("error: cannot read standard input: {e}"))?;
        b
    } else {
        std::fs::read(path).map_err(|e| format!("error: cannot read `{}`: {e}", path.display()))?
    };
    let (text, decode_error) = evwm_compiler::decode(&bytes);
    Ok(Source {
        origin: path.display().to_string(),
        text,
        decode_error,
    })
}

/// Compile a spec for a command that needs its graph. The source's decoding error comes first;
/// when it does not compile, the diagnostics are printed with
/// ``error: `ORIGIN` does not compile{suffix}`` and `Err` holds the exit status. `Ok` carries
/// the graph and the (warning) diagnostics.
pub fn compile_spec(
    src: &Source,
    domains: &evwm_compiler::DomainSet,
    color: bool,
    suffix: &str,
) -> Result<(evwm_compiler::graph::Graph, Vec<evwm_compiler::Diagnostic>), u8> {
    let mut out = evwm_compiler::compile(&src.text, domains);
    if let Some(d) = src.decode_error.clone() {
        out.diagnostics.insert(0, d);
        out.graph = None;
    }
    match out.graph {
        Some(g) => Ok((g, out.diagnostics)),
        None => {
            print_diagnostics(&src.origin, &src.text, &out.diagnostics, color);
            eprintln!("error: `{}` does not compile{suffix}", src.origin);
            Err(EXIT_USAGE)
        }
    }
}

/// Reads spec files one after another into one buffer, so its allocation (and the zeroing of
/// it) is paid once, not per file. Unlike `std::fs::read`, which asks `fstat` and `lseek` for a
/// size hint, a file costs `open`, `read`s until end of file, and `close`; `read` reports a
/// directory (EISDIR) as `fs::read` does, with the same message.
#[derive(Default)]
pub struct SpecReader {
    /// Always full length; `read` fills a prefix of it.
    buf: Vec<u8>,
}

impl SpecReader {
    /// The bytes of `path` (standard input for `-`); the error is the message to print, and
    /// whether `path` is a directory (which only reading it told).
    pub fn read(&mut self, path: &PathBuf) -> Result<&[u8], (String, bool)> {
        self.read_inner(path).map_err(|(msg, e)| {
            let dir = e.is_some_and(|e| e.kind() == std::io::ErrorKind::IsADirectory);
            (msg, dir)
        })
    }

    fn read_inner(&mut self, path: &PathBuf) -> Result<&[u8], (String, Option<std::io::Error>)> {
        use std::io::Read;
        if path.as_os_str() == "-" {
            let mut b = Vec::new();
            std::io::stdin()
                .read_to_end(&mut b)
                .map_err(|e| (format!("error: cannot read standard input: {e}"), None))?;
            self.buf = b;
            return Ok(&self.buf);
        }
        let what = |e: std::io::Error| {
            (
                format!("error: cannot read `{}`: {e}", path.display()),
                Some(e),
            )
        };
        let mut f = std::fs::File::open(path).map_err(what)?;
        let mut n = 0;
        loop {
            if n == self.buf.len() {
                let grow = self.buf.len().max(64 * 1024);
                self.buf.resize(self.buf.len() + grow, 0);
            }
            match f.read(&mut self.buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(what(e)),
            }
        }
        Ok(&self.buf[..n])
    }
}

/// Print diagnostics for one source to stderr.
pub fn print_diagnostics(
    origin: &str,
    text: &str,
    diags: &[evwm_compiler::Diagnostic],
    color: bool,
) {
    for d in diags {
        eprintln!("{}\n", d.render(origin, text, color));
    }
}

/// [`expand_specs`] for a command that reads its specs with a [`SpecReader`]: an argument
/// named `*.bddl` is taken for a file without a `stat`; if reading it finds a directory, the
/// caller expands it then (with `expand_specs`), in the same place. Other arguments are
/// expanded now.
pub fn expand_specs_lazily(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = Vec::with_capacity(paths.len());
    for p in paths {
        if p.extension().is_some_and(|e| e == "bddl") {
            out.push(p.clone());
        } else {
            out.extend(expand_specs(std::slice::from_ref(p)));
        }
    }
    out
}

/// Spec arguments with every directory replaced by the `.bddl` files below it (sorted,
/// recursively; files starting with `domain` are domain files and are left out). Plain files
/// and `-` pass through as given.
pub fn expand_specs(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for p in paths {
        if !p.is_dir() {
            out.push(p.clone());
            continue;
        }
        let mut found = Vec::new();
        let mut stack = vec![p.clone()];
        while let Some(d) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&d) else {
                // Unreadable: pass it on so that reading it reports the error.
                found.push(d);
                continue;
            };
            for e in entries.flatten() {
                let path = e.path();
                let name = e.file_name();
                let name = name.to_string_lossy();
                // The entry's type comes with the directory listing (no `stat`); only a
                // symbolic link (or a file system that does not report types) needs one.
                let is_dir = match e.file_type() {
                    Ok(t) if !t.is_symlink() => t.is_dir(),
                    _ => path.is_dir(),
                };
                if is_dir {
                    stack.push(path);
                } else if name.ends_with(".bddl") && !name.starts_with("domain") {
                    found.push(path);
                }
            }
        }
        found.sort();
        out.extend(found);
    }
    out
}

/// The stdlib's domains plus the `--domain FILE`s (each adds a domain or replaces a stdlib one of
/// the same name), printing what they report. `Err` holds the exit status when a file cannot be
/// read; the flag says whether a domain file had errors (such a domain is not added).
pub fn load_domains(
    files: &[PathBuf],
    color: bool,
) -> Result<(evwm_compiler::DomainSet, bool), u8> {
    let (mut domains, reports) = evwm_stdlib::domain_set();
    for r in &reports {
        // Stdlib domains are part of evwm; show anything they report.
        print_diagnostics(&r.origin, &r.source, &r.diagnostics, color);
    }
    let mut had_errors = false;
    for path in files {
        let src = read_source(path).map_err(|e| {
            eprintln!("{e}");
            EXIT_USAGE
        })?;
        let mut report = domains.add_source(&src.origin, &src.text);
        report.diagnostics.splice(0..0, src.decode_error.clone());
        print_diagnostics(&src.origin, &src.text, &report.diagnostics, color);
        if report.diagnostics.iter().any(|d| d.is_error()) {
            had_errors = true;
            eprintln!(
                "error: domain `{}` has errors and was not added",
                src.origin
            );
        }
    }
    Ok((domains, had_errors))
}
