//! `evwm label`: the verifier's event vector and score terms on every frame of recorded logs.
//!
//! For each log the verifier is built for the log's scene (the last scene record before the first
//! frame, as `evwm check` does), s₀ is the first frame, and every frame t gets
//! `labels(s₀, s_t)` and `score(events)`. This is what the Python bindings' tests compare
//! against (`runtime/python/tests`), and what a learned event predictor trains on.

use super::{read_source, JudgeArgs, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_logs::log::LogReader;
use evwm_stdlib::state::{Record, Scene};
use evwm_verify::{Profile, Score, Verifier};
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    judge: JudgeArgs,
    /// Output: one JSON object per line (a `schema` record, then one `frame` record per frame,
    /// for each log), or a readable table of the score terms.
    #[arg(long, value_enum, default_value_t = OutFormat::Jsonl)]
    format: OutFormat,
    /// Write the output to this file instead of standard output.
    #[arg(short, long = "out", value_name = "FILE")]
    out: Option<PathBuf>,
    /// Threads (default: the number of CPUs): logs are labelled in parallel; output keeps
    /// argument order.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// The task spec.
    #[arg(value_name = "SPEC")]
    spec: PathBuf,
    /// Logs (MCAP or JSON Lines); a directory stands for its `.mcap` and `.jsonl` files.
    #[arg(required = true, value_name = "LOG")]
    logs: Vec<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    Jsonl,
    Table,
}

/// Directories expand to their `.mcap` and `.jsonl` files, sorted.
fn expand(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for p in paths {
        match std::fs::read_dir(p) {
            Ok(rd) if p.is_dir() => {
                let mut files: Vec<PathBuf> = rd
                    .flatten()
                    .map(|e| e.path())
                    .filter(|f| {
                        f.is_file() && f.extension().is_some_and(|e| e == "mcap" || e == "jsonl")
                    })
                    .collect();
                files.sort();
                out.extend(files);
            }
            _ => out.push(p.clone()),
        }
    }
    out
}

/// `f(0..n)` on `jobs` threads, results in index order.
fn parallel_map<T: Send>(n: usize, jobs: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, T)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..jobs.clamp(1, n.max(1)))
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if i >= n {
                            break mine;
                        }
                        mine.push((i, f(i)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, t)| t).collect()
}

/// JSON has no NaN: unknown values are `null`.
fn num(out: &mut Vec<u8>, x: f64) {
    if x.is_finite() {
        let _ = serde_json::to_writer(&mut *out, &x);
    } else {
        out.extend_from_slice(b"null");
    }
}

fn score_json(out: &mut Vec<u8>, s: &Score) {
    for (i, (k, v)) in [
        ("task", s.task),
        ("semantic", s.semantic),
        ("physical", s.physical),
        ("uncertainty", s.uncertainty),
        ("total", s.total),
    ]
    .into_iter()
    .enumerate()
    {
        out.extend_from_slice(if i == 0 { b"{\"" } else { b",\"" });
        out.extend_from_slice(k.as_bytes());
        out.extend_from_slice(b"\":");
        num(out, v);
    }
    out.push(b'}');
}

/// Label one log into `out`: the frames labelled, and the message when the log could not be
/// read whole (the frames before the break are in `out`).
fn label_log(
    graph: &evwm_compiler::Graph,
    profile: Profile,
    path: &std::path::Path,
    format: OutFormat,
    out: &mut Vec<u8>,
) -> (usize, Option<String>) {
    let name = path.display().to_string();
    let reader = match LogReader::open(path) {
        Ok(r) => r,
        Err(e) => return (0, Some(format!("{name}: {e}"))),
    };
    let mut scene: Option<Scene> = None;
    let mut v: Option<(Verifier, evwm_verify::world::WorldState)> = None;
    let mut frames = 0usize;
    for rec in reader {
        let f = match rec {
            Ok(Record::Scene(s)) => {
                if v.is_none() {
                    scene = Some(s);
                }
                continue;
            }
            Ok(Record::Frame(f)) => f,
            Err(e) => return (frames, Some(format!("{name}: {e}"))),
        };
        let (ver, s0) = v.get_or_insert_with(|| {
            let ver = Verifier::new(graph.clone(), scene.as_ref(), profile);
            let s0 = ver.state(&f);
            if format == OutFormat::Jsonl {
                out.extend_from_slice(b"{\"type\":\"schema\",\"log\":");
                let _ = serde_json::to_writer(&mut *out, &name);
                out.extend_from_slice(b",\"channels\":[");
                for (i, c) in ver.schema().channels.iter().enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    let _ = write!(out, "{{\"name\":");
                    let _ = serde_json::to_writer(&mut *out, &c.name);
                    let _ = write!(out, ",\"group\":\"{}\"}}", c.group.name());
                }
                out.extend_from_slice(b"]}\n");
            } else {
                let _ = writeln!(
                    out,
                    "{name}: {} channels\n{:>6} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}",
                    ver.schema().len(),
                    "frame",
                    "t",
                    "S",
                    "task",
                    "semantic",
                    "physical",
                    "U",
                    "success"
                );
            }
            (ver, s0)
        });
        let st = ver.state(&f);
        let events = ver.labels(s0, &st);
        let score = ver.score(&events);
        let frame = f.frame.unwrap_or(frames as u64);
        match format {
            OutFormat::Jsonl => {
                out.extend_from_slice(b"{\"type\":\"frame\",\"log\":");
                let _ = serde_json::to_writer(&mut *out, &name);
                let _ = write!(out, ",\"frame\":{frame},\"t\":");
                num(out, f.t);
                out.extend_from_slice(b",\"events\":[");
                for (i, &x) in events.iter().enumerate() {
                    if i > 0 {
                        out.push(b',');
                    }
                    num(out, x);
                }
                out.extend_from_slice(b"],\"score\":");
                score_json(out, &score);
                out.extend_from_slice(b"}\n");
            }
            OutFormat::Table => {
                let success = events[ver.terms().success];
                let _ = writeln!(
                    out,
                    "{frame:>6} {:>9.3} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>8.4} {:>7}",
                    f.t,
                    score.total,
                    score.task,
                    score.semantic,
                    score.physical,
                    score.uncertainty,
                    success
                );
            }
        }
        frames += 1;
    }
    (frames, None)
}

pub fn run(args: Args, color: bool) -> u8 {
    let domains = match super::load_domains(&args.judge.domains, color) {
        Ok((_, true)) => {
            eprintln!("error: nothing labelled");
            return EXIT_USAGE;
        }
        Ok((d, false)) => d,
        Err(code) => return code,
    };
    let src = match read_source(&args.spec) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    let graph = match super::compile_spec(&src, &domains, color, "; nothing labelled") {
        Ok((g, _)) => g,
        Err(code) => return code,
    };
    let graph = &graph;
    let profile = args.judge.profile.profile();
    let logs = expand(&args.logs);
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, logs.len().max(1));
    let results = parallel_map(logs.len(), jobs, |i| {
        let mut buf = Vec::new();
        let r = label_log(graph, profile, &logs[i], args.format, &mut buf);
        (buf, r)
    });
    let mut sink: Box<dyn Write> = match &args.out {
        Some(p) => match std::fs::File::create(p) {
            Ok(f) => Box::new(std::io::BufWriter::new(f)),
            Err(e) => {
                eprintln!("error: cannot write `{}`: {e}", p.display());
                return EXIT_USAGE;
            }
        },
        None => Box::new(std::io::stdout().lock()),
    };
    let (mut code, mut frames) = (EXIT_OK, 0usize);
    for (buf, (n, err)) in &results {
        if let Err(e) = sink.write_all(buf) {
            eprintln!("error: cannot write the output: {e}");
            return EXIT_USAGE;
        }
        frames += n;
        if let Some(e) = err {
            eprintln!("error: {e}");
            code = EXIT_USAGE;
        }
    }
    if let Err(e) = sink.flush() {
        eprintln!("error: cannot write the output: {e}");
        return EXIT_USAGE;
    }
    let failed = results.iter().filter(|(_, (_, e))| e.is_some()).count();
    eprintln!(
        "labelled {} log{} ({frames} frames, profile {}){}",
        results.len(),
        if results.len() == 1 { "" } else { "s" },
        profile.name(),
        if failed > 0 {
            format!(", {failed} could not be read whole")
        } else {
            String::new()
        }
    );
    code
}
