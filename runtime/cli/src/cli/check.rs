//! `evwm check`: the argv and terminal side; the checking itself is `evwm_logs::check`.

use super::{read_source, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_logs::check::{self, render, CheckOptions, Checker, Outcome};
use evwm_verify::Profile;
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(clap::Args)]
pub struct Args {
    /// Predicate semantics: `libero` reproduces LIBERO's check_success, `strict` repairs it.
    #[arg(long, value_enum, default_value_t = ProfileArg::Libero)]
    profile: ProfileArg,
    /// Compare evwm's verdicts with each frame's `labels`; the exit status then says whether
    /// every label agrees.
    #[arg(long)]
    compare_labels: bool,
    /// Output: a readable table, one JSON document, or one JSON object per frame.
    #[arg(long, value_enum, default_value_t = OutFormat::Table)]
    format: OutFormat,
    /// Print the goal's verdict tree at this frame number (always done for the last frame of
    /// a log that fails).
    #[arg(long, value_name = "FRAME")]
    explain: Option<u64>,
    /// Add a domain file, or override a stdlib domain of the same name (repeatable).
    #[arg(long = "domain", value_name = "FILE")]
    domains: Vec<PathBuf>,
    /// Table format: print only errors, disagreements, failing logs and the totals.
    #[arg(long, short)]
    quiet: bool,
    /// Also draw every log's per-atom timeline into this SVG file.
    #[arg(long, value_name = "FILE.svg")]
    timeline: Option<PathBuf>,
    /// Read the logs as ROS 2 bags (tf and joint states, CDR), with this scene file mapping
    /// tf frame ids and joint names to the spec's entities.
    #[arg(long, value_name = "FILE")]
    ros2_scene: Option<PathBuf>,
    /// ROS 2 bags: form a frame after every message on this topic.
    #[arg(
        long,
        value_name = "TOPIC",
        requires = "ros2_scene",
        conflicts_with = "rate"
    )]
    clock: Option<String>,
    /// ROS 2 bags: form frames at this rate (Hz) of log time (default 10).
    #[arg(long, value_name = "HZ", requires = "ros2_scene")]
    rate: Option<f64>,
    /// ROS 2 bags: decide contacts from the scene file's `shapes` (otherwise unknown).
    #[arg(long, requires = "ros2_scene")]
    contacts_from_geometry: bool,
    /// Threads (default: the number of CPUs): logs are checked in parallel, and threads left
    /// over decode each log's JSON in parallel.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// The task spec.
    #[arg(value_name = "SPEC")]
    spec: PathBuf,
    /// Logs (MCAP or JSON Lines); a directory stands for its `.mcap` and `.jsonl` files (an
    /// `evwm dataset` directory for its per-episode logs), `-` for standard input.
    #[arg(required = true, value_name = "LOG")]
    logs: Vec<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProfileArg {
    Libero,
    Strict,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    Table,
    Json,
    Jsonl,
}

/// The file an `evwm dataset` directory keeps every episode's states in, back to back
/// (`dataset.json`'s `states.file`): not one episode's log, so a directory does not stand for it.
fn dataset_states_file(dir: &Path) -> Option<PathBuf> {
    let text = std::fs::read_to_string(dir.join("dataset.json")).ok()?;
    let manifest: serde_json::Value = serde_json::from_str(&text).ok()?;
    let format = manifest.get("format")?.as_str()?;
    if !format.starts_with("evwm.dataset/") {
        return None;
    }
    let file = manifest.get("states")?.get("file")?.as_str()?;
    Some(dir.join(file))
}

/// Directories expand to their `.mcap` and `.jsonl` files, sorted; in a dataset directory
/// (`evwm dataset -o DIR`), to its per-episode logs only.
fn expand(paths: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let rd = std::fs::read_dir(p)
                .map_err(|e| format!("error: cannot read directory `{}`: {e}", p.display()))?;
            let states = dataset_states_file(p);
            let mut files: Vec<PathBuf> = rd
                .flatten()
                .map(|e| e.path())
                .filter(|f| {
                    f.is_file()
                        && f.extension().is_some_and(|e| e == "mcap" || e == "jsonl")
                        && states.as_deref() != Some(f.as_path())
                })
                .collect();
            files.sort();
            if files.is_empty() {
                if let Some(states) = states {
                    return Err(format!(
                        "error: `{}` is an evwm dataset without per-episode logs: `{}` holds every episode's states back to back, not one log; record them with `evwm dataset ... --mcap`, or name that file to check it as one log",
                        p.display(),
                        states.display()
                    ));
                }
                return Err(format!(
                    "error: directory `{}` holds no .mcap or .jsonl files",
                    p.display()
                ));
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// JSON Lines output in log order while logs are checked in parallel: the log at the head of
/// the order writes straight through; the others buffer until their turn.
struct Ordered {
    head: AtomicUsize,
    state: Mutex<(usize, BTreeMap<usize, Vec<u8>>)>,
}

impl Ordered {
    fn flush_head(&self, i: usize, buf: &mut Vec<u8>) {
        if self.head.load(Ordering::Acquire) == i {
            if let Ok(_g) = self.state.lock() {
                let _ = std::io::stdout().lock().write_all(buf);
                buf.clear();
            }
        }
    }
    fn finish(&self, i: usize, buf: Vec<u8>) {
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        st.1.insert(i, buf);
        let mut out = std::io::stdout().lock();
        loop {
            let next = st.0;
            let Some(b) = st.1.remove(&next) else { break };
            let _ = out.write_all(&b);
            st.0 += 1;
            self.head.store(st.0, Ordering::Release);
        }
        let _ = out.flush();
    }
}

/// `f` over `0..n` on a rayon pool of `jobs` threads, results in index order. Indexes are
/// taken in order as threads come free (`par_bridge`), so JSON Lines of the logs after the
/// head buffer for at most about `jobs` logs at a time.
fn in_order<T: Send>(n: usize, jobs: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    use rayon::iter::{ParallelBridge, ParallelIterator};
    let pool = match rayon::ThreadPoolBuilder::new().num_threads(jobs).build() {
        Ok(p) if jobs > 1 => p,
        _ => return (0..n).map(f).collect(),
    };
    let mut out: Vec<(usize, T)> =
        pool.install(|| (0..n).par_bridge().map(|i| (i, f(i))).collect());
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, t)| t).collect()
}

pub fn run(args: Args, color: bool) -> u8 {
    let domains = match super::load_domains(&args.domains, color) {
        Ok((_, true)) => {
            eprintln!("error: nothing checked");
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
    let (graph, diagnostics) = match super::compile_spec(&src, &domains, color, "; nothing checked")
    {
        Ok(c) => c,
        Err(code) => return code,
    };
    let graph = &graph;
    let warnings = diagnostics.len();
    if warnings > 0 {
        eprintln!(
            "warning: `{}` compiles with {warnings} warning{} (`evwm compile {}` shows them)",
            src.origin,
            if warnings == 1 { "" } else { "s" },
            src.origin
        );
    }
    let logs = match expand(&args.logs) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    let ros2 = match &args.ros2_scene {
        None => None,
        Some(p) => {
            let scene = std::fs::read_to_string(p)
                .map_err(|e| format!("error: cannot read `{}`: {e}", p.display()))
                .and_then(|t| {
                    evwm_logs::ros2::Ros2Scene::from_json(&t)
                        .map_err(|e| format!("error: {}: {e}", p.display()))
                });
            let scene = match scene {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{e}");
                    return EXIT_USAGE;
                }
            };
            if args.contacts_from_geometry && scene.shapes.is_empty() {
                eprintln!(
                    "warning: --contacts-from-geometry: `{}` gives no entity a shape (`shapes`), so no two entities are ever in contact",
                    p.display()
                );
            }
            let clock = match (&args.clock, args.rate) {
                (Some(t), _) => evwm_logs::ros2::Clock::Topic(t.clone()),
                (None, Some(hz)) if hz.is_finite() && hz > 0.0 && hz <= 1e6 => {
                    evwm_logs::ros2::Clock::Rate(hz)
                }
                (None, Some(hz)) => {
                    eprintln!("error: --rate {hz}: a rate is a positive number of Hz, at most 1e6");
                    return EXIT_USAGE;
                }
                (None, None) => evwm_logs::ros2::Clock::Rate(10.0),
            };
            Some((scene, clock))
        }
    };
    let opts = CheckOptions {
        profile: match args.profile {
            ProfileArg::Libero => Profile::Libero,
            ProfileArg::Strict => Profile::Strict,
        },
        compare_labels: args.compare_labels,
        explain: args.explain,
        decode_threads: 0,
    };
    let threads = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    // Logs in parallel; threads left over decode JSON for each log.
    let jobs = threads.min(logs.len()).max(1);
    let checker = Checker::new(
        graph,
        &src.text,
        CheckOptions {
            decode_threads: threads / jobs,
            ..opts.clone()
        },
    );
    let progress = std::io::stderr().is_terminal();
    let done = AtomicUsize::new(0);
    let ordered = Ordered {
        head: AtomicUsize::new(0),
        state: Mutex::new((0, BTreeMap::new())),
    };
    let jsonl = args.format == OutFormat::Jsonl;
    let check_one = |i: usize| {
        let path: &Path = &logs[i];
        let name = path.display().to_string();
        let mut buf = Vec::new();
        let mut on_frame = |f: &check::FrameView| {
            if jsonl {
                f.write_jsonl(&mut buf);
                if buf.len() >= 1 << 16 {
                    ordered.flush_head(i, &mut buf);
                }
            }
        };
        let report = match &ros2 {
            Some((scene, clock)) => checker.check_ros2(
                path,
                &name,
                scene,
                clock.clone(),
                args.contacts_from_geometry,
                &mut on_frame,
            ),
            None if path.as_os_str() == "-" => {
                match evwm_logs::log::LogReader::new(std::io::stdin()) {
                    Ok(r) => checker.check_reader("-", r, &mut on_frame),
                    Err(e) => {
                        checker.check_records("-", None, std::iter::once(Err(e)), &mut on_frame)
                    }
                }
            }
            None => checker.check_path(path, &name, &mut on_frame),
        };
        if jsonl {
            ordered.finish(i, buf);
        }
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if progress {
            eprint!("\rchecked {n}/{} logs", logs.len());
        }
        report
    };
    let reports = in_order(logs.len(), jobs, check_one);
    if progress {
        eprint!("\r\x1b[K");
    }
    let origin = &src.origin;
    match args.format {
        OutFormat::Table => {
            let mut s = String::new();
            for r in &reports {
                if args.quiet {
                    s.push_str(&render::log_quiet(r));
                } else {
                    s.push_str(&render::log_table(r, origin));
                }
            }
            if !args.quiet && reports.iter().any(|r| r.frames > 0) {
                s.push_str(render::legend());
            }
            s.push_str(&render::totals(&reports, &opts));
            print!("{s}");
        }
        OutFormat::Json => {
            let doc = check::run_json(origin, &opts, &reports);
            println!("{}", serde_json::to_string_pretty(&doc).unwrap_or_default());
            for r in &reports {
                eprint!("{}", render::log_quiet(r));
            }
            eprint!("{}", render::totals(&reports, &opts));
        }
        OutFormat::Jsonl => {
            for r in &reports {
                eprint!("{}", render::log_quiet(r));
            }
            eprint!("{}", render::totals(&reports, &opts));
        }
    }
    if let Some(path) = &args.timeline {
        // The simulator expert's skills, where a log records them (MCAP `/evwm/skill`).
        let skills: Vec<_> = reports
            .iter()
            .map(|r| {
                let read = evwm_logs::skills::read_skills_file(Path::new(&r.log));
                // A log that could not be read whole is reported above already.
                if let (Some(e), false) = (&read.error, r.outcome == Outcome::Error) {
                    eprintln!("warning: {}: skill channel: {e}", r.log);
                }
                evwm_logs::skills::spans(&read.changes, r.t_last.unwrap_or(0.0))
            })
            .collect();
        let svg = render::timeline_svg_with_skills(&reports, &skills);
        if let Err(e) = std::fs::write(path, svg) {
            eprintln!("error: cannot write `{}`: {e}", path.display());
            return EXIT_USAGE;
        }
    }
    match reports.iter().map(|r| r.outcome).max() {
        Some(Outcome::Error) => EXIT_USAGE,
        Some(Outcome::Fail) => EXIT_FAIL,
        _ => EXIT_OK,
    }
}
