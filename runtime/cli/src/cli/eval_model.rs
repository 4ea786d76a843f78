//! `evwm eval-model`: a trained model on held-out episodes: per channel AUC or MAE at a
//! horizon, on the model's own autoregressive rollouts; the state head; the feature rollout
//! error against horizon beside copy-last and linear extrapolation (`--plot` draws it).

use super::{load_domains, read_source, JudgeArgs, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_learn::data::TaskBinding;
use evwm_learn::eval::{evaluate, rollout_svg, EvalOptions};
use evwm_learn::spec_model::SpecModel;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The model file (`evwm train`).
    #[arg(value_name = "MODEL")]
    model: PathBuf,
    /// The held-out dataset directory (other seeds than the training set's).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Horizon in model steps (each `frameskip` environment steps).
    #[arg(long, value_name = "H", default_value_t = 1)]
    horizon: usize,
    /// Longest horizon of the rollout-error curve (model steps).
    #[arg(long, value_name = "H", default_value_t = 10)]
    curve_horizon: usize,
    /// Output: a readable table or the `evwm.model-eval/1` JSON document.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    format: Format,
    /// Evaluate for another spec of the model's scene (the state head, when its schema
    /// differs from the one the heads were trained for).
    #[arg(long, value_name = "SPEC")]
    spec: Option<PathBuf>,
    /// Write the rollout-error curve as an SVG plot.
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Compare each window's recorded actions with Gaussian, zero and shuffled actions from the
    /// same start (how often the verifier scores the recording higher), on N windows (a seeded
    /// subset; 0: not at all).
    #[arg(long, value_name = "N", default_value_t = 0)]
    contrast: usize,
    /// Of the contrast windows, the first N also against the window CEM plans from the same
    /// start in the model, maximising the verifier's S (the paper's offline "CEM > demo").
    #[arg(long, value_name = "N", default_value_t = 0, requires = "contrast")]
    contrast_cem: usize,
    #[command(flatten)]
    judge: JudgeArgs,
    /// Threads of the matrix products (default: all CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Format {
    Table,
    Json,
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

fn num(v: &serde_json::Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.4}"))
}

fn run_inner(args: Args, color: bool) -> Result<(), String> {
    if let Some(j) = args.jobs {
        evwm_learn::nn::set_threads(j.max(1));
    }
    let mut model = SpecModel::load(&args.model).map_err(|e| e.to_string())?;
    if let Some(spec) = &args.spec {
        let src = read_source(spec).map_err(|e| e.trim_start_matches("error: ").to_string())?;
        let (domains, bad) = load_domains(&args.judge.domains, color)
            .map_err(|_| "cannot read a --domain file".to_string())?;
        if bad {
            return Err("a --domain file has errors".into());
        }
        let binding = TaskBinding::from_spec(&src.text, &domains, args.judge.profile.profile())
            .map_err(|e| format!("`{}`: {e}", src.origin))?;
        model = model
            .rebind(&args.model, binding, true)
            .map_err(|e| e.to_string())?;
    }
    let opts = EvalOptions {
        horizon: args.horizon,
        curve_horizon: args.curve_horizon,
        contrast: args.contrast,
        contrast_cem: args.contrast_cem,
    };
    let report = evaluate(&model, &args.data, opts, &mut |_| {}).map_err(|e| e.to_string())?;
    if let Some(p) = &args.plot {
        let title = format!(
            "{}: feature rollout error ({} input)",
            model.meta.problem,
            model.meta.input.name()
        );
        let svg = rollout_svg(&report, &title)?;
        std::fs::write(p, svg).map_err(|e| format!("`{}`: cannot write: {e}", p.display()))?;
    }
    match args.format {
        Format::Json => println!(
            "{}",
            serde_json::to_string_pretty(&report).unwrap_or_default()
        ),
        Format::Table => print!("{}", table(&report)),
    }
    Ok(())
}

fn table(r: &serde_json::Value) -> String {
    let mut s = format!(
        "{} ({} input) at H = {} model steps ({} environment steps), {} windows of {} episodes\n",
        r["problem"].as_str().unwrap_or(""),
        r["input"].as_str().unwrap_or(""),
        r["horizon"],
        r["environment_steps"],
        r["windows"],
        r["dataset"]["episodes"]
    );
    s.push_str(&format!("heads: {}\n", r["heads"].as_str().unwrap_or("")));
    s.push_str(&format!(
        "{:<40} {:>8} {:>8} {:>10}\n",
        "channel", "AUC", "MAE", "state head"
    ));
    let state = &r["state_head"]["channels"];
    let names: Vec<String> = match state.as_object() {
        Some(o) => o.keys().cloned().collect(),
        None => vec![],
    };
    for name in names {
        let c = &r["channels"][&name];
        let sh = &state[&name];
        let shv = if sh.get("mae").is_some() {
            format!("mae {}", num(&sh["mae"]))
        } else {
            format!("acc {}", num(&sh["accuracy"]))
        };
        s.push_str(&format!(
            "{:<40} {:>8} {:>8} {:>10}\n",
            name,
            num(&c["auc"]),
            num(&c["mae"]),
            shv
        ));
    }
    s.push_str(&format!(
        "success AUC, goal false at the start: {} ({} windows)\n",
        num(&r["success_goal_false_at_start"]["auc"]),
        r["success_goal_false_at_start"]["windows"]
    ));
    s.push_str(&format!(
        "success AUC on the encoded true future: {}; state head (decoded goal margin): {}\n",
        num(&r["success_on_encoded_future"]["auc"]),
        num(&r["state_head"]["success_auc_from_margin"])
    ));
    let vs = &r["verifier_score"];
    s.push_str(&format!(
        "success AUC of the verifier's S on the predicted events: {} (gap {})",
        num(&vs["success_auc"]),
        num(&vs["gap"])
    ));
    if r["ranked"].is_object() {
        s.push_str(&format!(
            "; of the ranked scorer: {} (gap {})",
            num(&r["ranked"]["success_auc"]),
            num(&r["ranked"]["gap"])
        ));
    }
    s.push('\n');
    let c = &r["contrast"];
    if c.is_object() {
        for side in ["verifier_score", "ranked"] {
            if !c[side].is_object() {
                continue;
            }
            s.push_str(&format!(
                "{}: the recorded window scores higher than gaussian {} / zero {} / shuffled {} ({} windows)\n",
                if side == "ranked" { "ranked scorer" } else { "verifier S" },
                num(&c[side]["gaussian"]["demo_higher"]),
                num(&c[side]["zero"]["demo_higher"]),
                num(&c[side]["shuffled"]["demo_higher"]),
                c["windows"]
            ));
            let cem = &c[side]["cem"];
            if cem.is_object() {
                s.push_str(&format!(
                    "{}: CEM's window scores higher than the recorded one in {} of {} windows (mean gap recorded − CEM {})\n",
                    if side == "ranked" { "ranked scorer" } else { "verifier S" },
                    num(&cem["cem_higher"]),
                    cem["windows"],
                    num(&cem["mean_gap"])
                ));
            }
        }
    }
    let re = &r["rollout_error"];
    s.push_str("rollout error (normalised MSE) by horizon: h model copy-last linear\n");
    if let Some(hs) = re["horizons"].as_array() {
        for (i, h) in hs.iter().enumerate() {
            s.push_str(&format!(
                "  {:>2} {:>10} {:>10} {:>10}\n",
                h,
                num(&re["model"][i]),
                num(&re["copy_last"][i]),
                num(&re["linear"][i])
            ));
        }
    }
    s
}
