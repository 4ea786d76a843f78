//! `evwm ppo train` and `evwm ppo eval`: residual PPO proposals around demonstration windows
//! (`evwm_learn::rl`), on the simulated task a spec describes.
//!
//! Seeds: training start states come from seeds 1000, 1001, … (`--starts` of them); the
//! held-out evaluation windows from 1 000 000 + 100 000·`--seed` + i, so the two never meet.
//! `--model` (a world model from `evwm train`) is optional and not read yet: the hybrid's
//! scorer is the proposer's own ranked scorer (see `evwm_learn::rl::eval`).

use super::{read_source, JudgeArgs, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::{Subcommand, ValueEnum};
use evwm_learn::nn::Matrix;
use evwm_learn::rl::eval::{evaluate, fit_gate, fit_scorer, summarise, Summary};
use evwm_learn::rl::file::{Binding, Proposer};
use evwm_learn::rl::policy::{GaussianPolicy, PolicyConfig};
use evwm_learn::rl::ppo::PpoConfig;
use evwm_learn::rl::train::{curve_svg, train, IterRecord, TrainConfig};
use evwm_learn::rl::{Settle, SimTask, StartState, WindowConfig, Windows};
use evwm_sim::{EnvOptions, TaskSpec};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train a residual policy around the expert's demonstration windows.
    Train(TrainArgs),
    /// Evaluate a proposer on held-out windows: demonstration replay, PPO top-1, the top-2
    /// hybrid and Oracle@K, each without and with the settle tail.
    Eval(EvalArgs),
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    Table,
    Json,
}

/// What both commands share.
#[derive(clap::Args)]
struct Common {
    #[command(flatten)]
    judge: JudgeArgs,
    /// A world model from `evwm train` (optional; not read yet: the hybrid uses the
    /// proposer's ranked scorer).
    #[arg(long, value_name = "MODEL")]
    model: Option<PathBuf>,
    /// Std of the demonstration's action noise (train: default 0.15, where the wine rack's
    /// demonstration replay succeeds in about 90% of windows, the paper's regime; eval:
    /// default the proposer's).
    #[arg(long)]
    noise: Option<f64>,
    /// Window length H.
    #[arg(long, default_value_t = 20)]
    horizon: usize,
    /// Settle-tail steps (Δz = −0.05, gripper open; 0: no tail).
    #[arg(long, default_value_t = 9)]
    settle: usize,
    /// Candidates per window (K).
    #[arg(long, default_value_t = 32)]
    k: usize,
    /// Threads (default: the number of CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Output format of the summary.
    #[arg(long, value_enum, default_value_t = OutFormat::Table)]
    format: OutFormat,
    /// The task spec.
    #[arg(value_name = "SPEC")]
    spec: PathBuf,
}

#[derive(clap::Args)]
struct TrainArgs {
    #[command(flatten)]
    common: Common,
    /// The proposer file to write (safetensors); the curve goes beside it
    /// (`<out>.curve.svg`, `<out>.curve.json`).
    #[arg(short, long = "out", value_name = "PROPOSER")]
    out: PathBuf,
    /// PPO iterations.
    #[arg(long, default_value_t = 30)]
    iterations: usize,
    /// Policy seed (initialisation and sampling).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Training start states.
    #[arg(long, default_value_t = 32)]
    starts: usize,
    /// Sampled windows per start state and iteration.
    #[arg(long, default_value_t = 4)]
    samples: usize,
    /// Residual bound b.
    #[arg(long, default_value_t = 0.5)]
    bound: f32,
    /// Initial σ of the residual.
    #[arg(long, default_value_t = 0.1)]
    init_std: f32,
    /// AdamW's learning rate (3e-3 degraded the wine-rack policy at 2 560 windows; docs/PPO.md).
    #[arg(long, default_value_t = 3e-4)]
    lr: f32,
    #[arg(long, default_value_t = 0.2)]
    clip: f32,
    #[arg(long, default_value_t = 4)]
    epochs: usize,
    #[arg(long, default_value_t = 32)]
    minibatch: usize,
    #[arg(long, default_value_t = 1e-3)]
    entropy: f32,
}

#[derive(clap::Args)]
struct EvalArgs {
    #[command(flatten)]
    common: Common,
    /// The proposer file from `evwm ppo train`.
    #[arg(long, value_name = "PROPOSER")]
    proposer: PathBuf,
    /// Held-out windows.
    #[arg(long, default_value_t = 100)]
    windows: usize,
    /// Selects the held-out seeds (1 000 000 + 100 000·seed + i) and the candidates' draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(args: Args, color: bool) -> u8 {
    match args.command {
        Cmd::Train(a) => run_train(a, color),
        Cmd::Eval(a) => run_eval(a, color),
    }
}

struct Loaded {
    text: String,
    graph: evwm_compiler::graph::Graph,
    task: TaskSpec,
}

fn load(c: &Common, color: bool) -> Result<Loaded, u8> {
    if let Some(j) = c.jobs {
        // The global pool runs the windows; ignore a second initialisation.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(j.max(1))
            .build_global();
    }
    if let Some(m) = &c.model {
        if !m.exists() {
            eprintln!("error: cannot read `{}`: no such file", m.display());
            return Err(EXIT_USAGE);
        }
        eprintln!(
            "note: `--model {}` is not read yet: the hybrid scores candidates with the \
             proposer's ranked scorer",
            m.display()
        );
    }
    let domains = match super::load_domains(&c.judge.domains, color) {
        Ok((_, true)) => return Err(EXIT_USAGE),
        Ok((d, false)) => d,
        Err(code) => return Err(code),
    };
    let src = read_source(&c.spec).map_err(|e| {
        eprintln!("{e}");
        EXIT_USAGE
    })?;
    let (graph, _) = super::compile_spec(&src, &domains, color, "")?;
    let task = TaskSpec::from_graph(&graph, EnvOptions::default()).map_err(|e| {
        eprintln!("error: `{}`: {e}", src.origin);
        EXIT_USAGE
    })?;
    Ok(Loaded {
        text: src.text,
        graph,
        task,
    })
}

fn window_config(c: &Common, noise: f64) -> WindowConfig {
    WindowConfig {
        horizon: c.horizon,
        noise,
        ..WindowConfig::default()
    }
}

fn starts(w: &Windows, seeds: &[u64]) -> Result<Vec<StartState>, u8> {
    let (ok, bad) = w.starts(seeds);
    for e in bad.iter().take(5) {
        eprintln!("warning: no window for {e}");
    }
    if bad.len() > 5 {
        eprintln!(
            "warning: … and {} more seeds without a window",
            bad.len() - 5
        );
    }
    if ok.is_empty() {
        eprintln!("error: no seed gave a start state");
        return Err(EXIT_USAGE);
    }
    Ok(ok)
}

fn sidecar(out: &Path, ext: &str) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(ext);
    PathBuf::from(s)
}

fn run_train(a: TrainArgs, color: bool) -> u8 {
    let c = &a.common;
    let l = match load(c, color) {
        Ok(l) => l,
        Err(code) => return code,
    };
    let profile = c.judge.profile.profile();
    let noise = c.noise.unwrap_or(0.15);
    let w = Windows::new(&l.graph, l.task.clone(), profile, window_config(c, noise));
    let t_start = Instant::now();
    let seeds: Vec<u64> = (0..a.starts as u64).map(|i| 1000 + i).collect();
    let st = match starts(&w, &seeds) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let start_seconds = t_start.elapsed().as_secs_f64();
    let settle = Settle::steps(c.settle);
    let task = SimTask {
        windows: &w,
        starts: &st,
        settle,
    };
    let od = st[0].obs.len();
    let mut policy = GaussianPolicy::new(
        PolicyConfig {
            obs_dim: od,
            horizon: c.horizon,
            action_dim: w.action_dim,
            hidden: vec![64],
            residual_bound: a.bound,
            init_log_std: a.init_std.max(1e-4).ln(),
            min_log_std: (1e-3f32).ln(),
            max_log_std: a.bound.max(1e-3).ln(),
        },
        evwm_learn::rng::derive_seed(a.seed, 7),
    );
    policy.fit_statistics(&Matrix::from_fn(st.len(), od, |i, j| st[i].obs[j]));
    let cfg = TrainConfig {
        iterations: a.iterations,
        samples_per_start: a.samples,
        ppo: PpoConfig {
            clip_eps: a.clip,
            epochs: a.epochs,
            minibatch: a.minibatch,
            lr: a.lr,
            entropy_coef: a.entropy,
            ..PpoConfig::default()
        },
        reward_with_tail: c.settle > 0,
        seed: a.seed,
    };
    // The demonstration's own training success, the curve's reference line.
    let demo_ok: Vec<(f32, f32)> = {
        use rayon::prelude::*;
        (0..st.len())
            .into_par_iter()
            .map(|i| evwm_learn::rl::train::WindowTask::run(&task, i, &st[i].demo))
            .collect()
    };
    let demo_rate = demo_ok
        .iter()
        .map(|r| if c.settle > 0 { r.1 } else { r.0 } as f64)
        .sum::<f64>()
        / st.len() as f64;
    eprintln!(
        "{} training windows (seeds 1000..{}), demonstration replay {:.2}; {} iterations × {} windows",
        st.len(),
        1000 + a.starts,
        demo_rate,
        a.iterations,
        st.len() * a.samples
    );
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(a.iterations as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} iterations {msg}",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b
    });
    let mut on_iter = |r: &IterRecord| {
        let msg = format!(
            "success {:.3}, σ {:.3}, {:.1} windows/s",
            r.success,
            r.mean_std,
            r.windows_per_second()
        );
        match &bar {
            Some(b) => {
                b.set_message(msg);
                b.inc(1);
            }
            None => eprintln!("iteration {}: {msg}", r.iteration),
        }
    };
    let t_train = Instant::now();
    let keep = (a.iterations / 3).max(1);
    let (curve, labelled, error) = match train(&task, &mut policy, &cfg, keep, &mut on_iter) {
        Ok((c, l)) => (c, l, None),
        Err(e) => (e.curve.clone(), Vec::new(), Some(e)),
    };
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let train_seconds = t_train.elapsed().as_secs_f64();
    let t_fit = Instant::now();
    let scorer = fit_scorer(&task, &labelled, 400, 16, a.seed);
    let (margin, gate) = match &scorer {
        Some(s) => fit_gate(
            &task,
            &policy,
            s,
            c.k,
            evwm_learn::rng::derive_seed(a.seed, 9),
        ),
        None => (f64::INFINITY, Vec::new()),
    };
    let fit_seconds = t_fit.elapsed().as_secs_f64();
    let windows_total: usize = curve.iter().map(|r| r.windows).sum();
    let sim_total: f64 = curve.iter().map(|r| r.sim_seconds).sum();
    let info = serde_json::json!({
        "train": cfg.to_json(),
        "windows": window_config(c, noise).to_json(),
        "settle": c.settle,
        "training_seeds": [1000, 1000 + a.starts],
        "training_starts": st.len(),
        "demo_training_success": demo_rate,
        "gate_training_windows": gate.len(),
        // What the margin was fitted on: per training start, the scorer's best-of-two minus
        // the demonstration's score and both windows' success (with the tail).
        "gate": {
            "margin": if margin.is_finite() { serde_json::json!(margin) } else { serde_json::Value::Null },
            "samples": gate.iter().zip(&st).map(|(g, s)| serde_json::json!({
                "seed": s.seed, "advantage": g.advantage,
                "candidate_success": g.candidate_success, "demo_success": g.demo_success,
            })).collect::<Vec<_>>(),
        },
        "timing": {
            "start_states_seconds": start_seconds,
            "train_seconds": train_seconds,
            "sim_windows": windows_total,
            "sim_seconds": sim_total,
            "windows_per_second": windows_total as f64 / sim_total.max(1e-9),
            "scorer_and_gate_seconds": fit_seconds,
            "threads": rayon::current_num_threads(),
        },
        "error": error.as_ref().map(|e| e.to_string()),
    });
    let binding = Binding::new(&l.graph.problem, &l.text, w.action_dim, c.horizon, od);
    let prop = Proposer {
        binding,
        policy,
        scorer,
        margin,
        info: info.clone(),
    };
    if let Err(e) = prop.save(&a.out) {
        eprintln!("error: {e}");
        return EXIT_USAGE;
    }
    let curve_json = serde_json::json!({
        "spec": l.graph.problem,
        "demo_training_success": demo_rate,
        "iterations": curve.iter().map(|r| r.to_json()).collect::<Vec<_>>(),
        "info": info,
    });
    let jpath = sidecar(&a.out, ".curve.json");
    if let Err(e) = std::fs::write(&jpath, format!("{curve_json:#}\n")) {
        eprintln!("error: cannot write `{}`: {e}", jpath.display());
        return EXIT_USAGE;
    }
    if !curve.is_empty() {
        match curve_svg(
            &curve,
            Some(demo_rate),
            &format!("PPO on {}", l.graph.problem),
        ) {
            Ok(svg) => {
                let spath = sidecar(&a.out, ".curve.svg");
                if let Err(e) = std::fs::write(&spath, svg) {
                    eprintln!("error: cannot write `{}`: {e}", spath.display());
                    return EXIT_USAGE;
                }
            }
            Err(e) => eprintln!("warning: no curve plotted: {e}"),
        }
    }
    let last = curve.last().map_or(0.0, |r| r.success);
    match c.format {
        OutFormat::Json => println!("{info:#}"),
        OutFormat::Table => {
            println!("wrote {}", a.out.display());
            println!(
                "training: {} iterations, {} windows in {:.1} s ({:.1} windows/s), last iteration success {:.3} (demonstration {:.3})",
                curve.len(),
                windows_total,
                train_seconds,
                windows_total as f64 / sim_total.max(1e-9),
                last,
                demo_rate
            );
            println!(
                "gate margin {} (fitted on {} training windows)",
                if margin.is_finite() {
                    format!("{margin:.3}")
                } else {
                    "+inf (demonstration only)".into()
                },
                gate.len()
            );
        }
    }
    if let Some(e) = error {
        eprintln!("error: training stopped at {e}");
        return EXIT_FAIL;
    }
    EXIT_OK
}

fn run_eval(a: EvalArgs, color: bool) -> u8 {
    let c = &a.common;
    let l = match load(c, color) {
        Ok(l) => l,
        Err(code) => return code,
    };
    let profile = c.judge.profile.profile();
    // The demonstration noise the proposer was trained with, unless asked otherwise.
    let trained_noise = Proposer::load(&a.proposer)
        .ok()
        .and_then(|p| p.info["windows"]["noise"].as_f64());
    let noise = c.noise.or(trained_noise).unwrap_or(0.15);
    let w = Windows::new(&l.graph, l.task.clone(), profile, window_config(c, noise));
    // The binding's observation size is checked on the first start state.
    let t0 = Instant::now();
    let seeds: Vec<u64> = (0..a.windows as u64)
        .map(|i| 1_000_000 + 100_000 * a.seed + i)
        .collect();
    let st = match starts(&w, &seeds) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let start_seconds = t0.elapsed().as_secs_f64();
    let want = Binding::new(
        &l.graph.problem,
        &l.text,
        w.action_dim,
        c.horizon,
        st[0].obs.len(),
    );
    let prop = match Proposer::load_for(&a.proposer, &want) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return EXIT_USAGE;
        }
    };
    let task = SimTask {
        windows: &w,
        starts: &st,
        settle: Settle::steps(c.settle),
    };
    let t1 = Instant::now();
    let out = evaluate(
        &task,
        &prop.policy,
        prop.scorer.as_ref(),
        prop.margin,
        c.k,
        evwm_learn::rng::derive_seed(a.seed, 21),
    );
    let eval_seconds = t1.elapsed().as_secs_f64();
    let s = summarise(&out);
    match c.format {
        OutFormat::Json => {
            let mut v = s.to_json();
            v["spec"] = serde_json::json!(l.graph.problem);
            v["k"] = serde_json::json!(c.k);
            v["settle"] = serde_json::json!(c.settle);
            v["noise"] = serde_json::json!(noise);
            v["margin"] = if prop.margin.is_finite() {
                serde_json::json!(prop.margin)
            } else {
                serde_json::Value::Null
            };
            v["seeds"] = serde_json::json!([seeds.first(), seeds.last()]);
            v["start_states_seconds"] = serde_json::json!(start_seconds);
            v["eval_seconds"] = serde_json::json!(eval_seconds);
            v["per_window"] = serde_json::json!(out
                .iter()
                .map(
                    |o| serde_json::json!({"seed": o.seed, "demo": [o.demo.0, o.demo.1],
                    "top1": [o.top1.0, o.top1.1], "hybrid": [o.hybrid.0, o.hybrid.1],
                    "choice": format!("{:?}", o.choice).to_lowercase(), "advantage": o.advantage,
                    "oracle": [o.oracle.0, o.oracle.1]})
                )
                .collect::<Vec<_>>());
            println!("{v:#}");
        }
        OutFormat::Table => print_table(&s, c.k, c.settle, eval_seconds, start_seconds),
    }
    EXIT_OK
}

fn print_table(s: &Summary, k: usize, settle: usize, secs: f64, start_secs: f64) {
    let n = s.windows;
    let pct = |x: usize| 100.0 * x as f64 / n.max(1) as f64;
    println!(
        "{:<34} {:>14} {:>14}",
        "row",
        "without tail",
        format!("with tail ({settle})")
    );
    let row = |name: &str, p: (usize, usize)| {
        println!(
            "{:<34} {:>6}/{:<3} {:>3.0}% {:>6}/{:<3} {:>3.0}%",
            name,
            p.0,
            n,
            pct(p.0),
            p.1,
            n,
            pct(p.1)
        );
    };
    row("demonstration replay", s.demo);
    row("PPO top-1", s.top1);
    row("top-2 hybrid (ranked scorer gate)", s.hybrid);
    row(&format!("Oracle@{k}"), s.oracle);
    println!(
        "hybrid executed a PPO candidate in {}/{} windows; start states {:.1} s, evaluation {:.1} s",
        s.hybrid_accepted, n, start_secs, secs
    );
}
