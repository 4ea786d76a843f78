//! `evwm train`: fit a world model (frozen encoder, feature dynamics, the spec's event heads
//! and a state head) on a dataset, labelled by the spec's compiled labeler.
//!
//! `--heads-only --init MODEL` keeps MODEL's encoder, dynamics and state head and trains new
//! event heads for SPEC's schema (another spec of the same scene), relabelling the dataset.
//! The model is written atomically (a temporary sibling, then a rename): an interrupted run
//! leaves nothing under the output name.

use super::{load_domains, read_source, JudgeArgs, EXIT_OK, EXIT_USAGE};
use evwm_learn::data::TaskBinding;
use evwm_learn::spec_model::SpecModel;
use evwm_learn::train::{train, train_heads_only, Progress, TrainConfig};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The task spec whose labeler labels the data and whose event schema the heads predict.
    #[arg(value_name = "SPEC")]
    spec: PathBuf,
    /// The dataset directory (`evwm dataset ... --images`, format evwm.dataset/2).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// The model file to write (safetensors).
    #[arg(short, long = "out", value_name = "MODEL")]
    out: PathBuf,
    /// Seed of every random choice (the same seed, data and configuration give the same file).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Epochs of the dynamics (overrides the configuration's `epochs`).
    #[arg(long, value_name = "N")]
    epochs: Option<usize>,
    /// A JSON object of training settings (see docs/LEARN.md; every key optional).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Train only the event heads for SPEC, keeping --init's encoder, dynamics and state head.
    #[arg(long, requires = "init")]
    heads_only: bool,
    /// The model whose encoder and dynamics --heads-only keeps.
    #[arg(long, value_name = "MODEL", requires = "heads_only")]
    init: Option<PathBuf>,
    #[command(flatten)]
    judge: JudgeArgs,
    /// Threads of the matrix products (default: the configuration's, else all CPUs). The
    /// model is bit-identical for a given number of threads.
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
}

fn bar() -> Option<indicatif::ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(1000);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {msg} (eta {eta})",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b
    })
}

/// Progress: the bar on a terminal; elsewhere (a log file, CI) one plain line on stderr each
/// time the phase or the epoch changes, so long trainings still show where they are.
fn on_progress(bar: &Option<indicatif::ProgressBar>) -> impl FnMut(&Progress) + '_ {
    let start = std::time::Instant::now();
    let mut last: Option<(&'static str, usize)> = None;
    move |p: &Progress| {
        let mut msg = p.phase.to_string();
        if p.epochs > 0 {
            msg.push_str(&format!(" epoch {}/{}", p.epoch, p.epochs));
        }
        if p.loss.is_finite() {
            msg.push_str(&format!(" loss {:.4}", p.loss));
        }
        match bar {
            Some(b) => {
                b.set_position((p.fraction * 1000.0) as u64);
                b.set_message(msg);
            }
            None => {
                if last != Some((p.phase, p.epoch)) {
                    last = Some((p.phase, p.epoch));
                    eprintln!(
                        "train: {msg} ({:.0}% after {:.1} s)",
                        (p.fraction * 100.0).clamp(0.0, 100.0),
                        start.elapsed().as_secs_f64()
                    );
                }
            }
        }
    }
}

pub fn run(args: Args, color: bool) -> u8 {
    match run_inner(args, color) {
        Ok(()) => EXIT_OK,
        Err(e) => {
            eprintln!("error: {e}");
            EXIT_USAGE
        }
    }
}

fn run_inner(args: Args, color: bool) -> Result<(), String> {
    let src = read_source(&args.spec).map_err(|e| e.trim_start_matches("error: ").to_string())?;
    let (domains, bad) = load_domains(&args.judge.domains, color)
        .map_err(|_| "cannot read a --domain file".to_string())?;
    if bad {
        return Err("a --domain file has errors".into());
    }
    let binding = TaskBinding::from_spec(&src.text, &domains, args.judge.profile.profile())
        .map_err(|e| format!("`{}`: {e}", src.origin))?;
    let mut cfg = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("`{}`: cannot read: {e}", p.display()))?;
            let v: serde_json::Value = serde_json::from_str(&text)
                .map_err(|e| format!("`{}`: not JSON: {e}", p.display()))?;
            TrainConfig::from_json(&v).map_err(|e| format!("`{}`: {e}", p.display()))?
        }
        None => TrainConfig::default(),
    };
    if let Some(e) = args.epochs {
        cfg.epochs = e;
    }
    if let Some(j) = args.jobs {
        cfg.threads = j.max(1);
    }
    if args.out.is_dir() {
        return Err(format!(
            "`{}` is a directory; -o names the model file",
            args.out.display()
        ));
    }
    let b = bar();
    let started = std::time::Instant::now();
    let (model, report) = if args.heads_only {
        let init = args.init.clone().unwrap_or_default();
        let m = SpecModel::load(&init).map_err(|e| e.to_string())?;
        // Another spec of the same scene is the point; another scene is refused.
        let m = m
            .rebind(&init, binding.clone(), true)
            .map_err(|e| e.to_string())?;
        train_heads_only(
            m,
            binding,
            &args.data,
            &cfg,
            args.seed,
            &mut on_progress(&b),
        )
    } else {
        train(binding, &args.data, &cfg, args.seed, &mut on_progress(&b))
    }
    .map_err(|e| e.to_string())?;
    if let Some(b) = &b {
        b.finish_and_clear();
    }
    model.save(&args.out).map_err(|e| e.to_string())?;
    println!(
        "wrote {}: {} ({} input, {} episodes, {} dynamics windows, {} head samples)",
        args.out.display(),
        model.meta.problem,
        model.meta.input.name(),
        report.episodes,
        report.windows,
        report.head_samples
    );
    if !args.heads_only {
        println!(
            "dynamics loss {:.4} -> {:.4}; state head loss {:.4} -> {:.4}",
            report.dynamics_loss.0,
            report.dynamics_loss.1,
            report.state_loss.0,
            report.state_loss.1
        );
    }
    println!(
        "event heads loss {:.4} -> {:.4} ({} channels, schema {})",
        report.head_loss.0,
        report.head_loss.1,
        model.model.heads.channels().len(),
        model.meta.schema_hash
    );
    eprintln!("trained in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
