//! `evwm bench-plan CONFIG.toml -o DIR`: a whole planning table — rows (planner and its
//! settings) × goal sources × model seeds × episodes — run in parallel (rayon), resumable
//! (each finished episode is a file under `DIR/episodes/`; a rerun skips them), summarised
//! as `DIR/results.json`, `DIR/results.md` (95% Wilson intervals for rates over the pooled
//! episodes, the seed-to-seed spread beside them, percentile-bootstrap intervals for mean
//! distances) and `DIR/success_vs_budget.svg` (success when the budget ends at each
//! replanning boundary).
//!
//! Episodes use DINO-WM's evaluation seeds 99·n + 1. A config error (an unknown key, a wrong
//! type, an impossible value) is reported with the file, the line and the nearest known key.

use super::plan::{
    run_episode, setup, training_window, GoalArg, PlannerArg, RetrievalInit, Settings,
};
use super::{JudgeArgs, EXIT_OK, EXIT_USAGE};
use evwm_learn::plan::bench::{bootstrap_mean, mean_std, wilson};
use evwm_learn::plan::cem::{Archive, CemConfig};
use evwm_learn::plan::gate::{self, Choice, Gate, TrainingWindow};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// The bench configuration (bench/plan/*.toml).
    #[arg(value_name = "CONFIG.toml")]
    config: PathBuf,
    /// Output directory (resumed when it holds episodes of the same configuration).
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Parallel episodes (default: the config's `jobs`, else all CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    #[command(flatten)]
    judge: JudgeArgs,
}

const TOP_KEYS: &[&str] = &[
    "title",
    "spec",
    "models",
    "goals",
    "episodes",
    "budget",
    "jobs",
    "cem",
    "row",
    "paper_note",
    "window",
    "seed_base",
];
const CEM_KEYS: &[&str] = &["samples", "elites", "iterations", "horizon", "sigma0"];
const ROW_KEYS: &[&str] = &[
    "name",
    "planner",
    "w_f",
    "alpha",
    "archive",
    "episodes",
    "gate_margin",
    "gate_max_u",
    "gate_fit",
    "retrieval",
    "retrieval_sigma",
    "demo_sigma",
    "paper",
];
const PAPER_KEYS: &[&str] = &[
    "dataset",
    "random-state",
    "dataset-h10",
    "region",
    "dataset_distance",
    "random-state_distance",
    "dataset-h10_distance",
    "region_distance",
];

/// A config error: where and what.
#[derive(Debug)]
pub struct ConfigError {
    pub file: String,
    pub line: usize,
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}:{}: {}", self.file, self.line, self.message)
    }
}

#[derive(Clone, Debug)]
pub struct Row {
    pub name: String,
    pub planner: PlannerArg,
    pub w_f: f64,
    pub alpha: Option<f64>,
    pub archive: Option<Archive>,
    pub episodes: Option<usize>,
    pub gate: Gate,
    /// Fit the hybrid gate on this many training windows (seeds 0..N, the model's training
    /// set's) instead of taking `gate_margin` / `gate_max_u`.
    pub gate_fit: Option<usize>,
    /// Retrieval initialisation: the dataset directory and the σ₀ of the CEM around the
    /// retrieved window.
    pub retrieval: Option<(PathBuf, f32)>,
    /// Demo-local CEM: σ₀ around the scripted expert's window (a sanity check).
    pub demo_sigma: Option<f32>,
    /// The paper's numbers by goal source (rates) and `<goal>_distance`.
    pub paper: BTreeMap<String, f64>,
}

#[derive(Clone, Debug)]
pub struct Config {
    pub title: String,
    pub spec: PathBuf,
    pub models: Vec<PathBuf>,
    pub goals: Vec<GoalArg>,
    pub episodes: usize,
    pub budget: usize,
    pub jobs: Option<usize>,
    pub cem: CemConfig,
    pub rows: Vec<Row>,
    pub paper_note: String,
    /// Episodes start as windows this many steps before the expert meets the goal.
    pub window: Option<usize>,
    /// Added to every evaluation seed (99·n + 1), to keep them off a training set's seeds.
    pub seed_base: u64,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

fn nearest<'a>(key: &str, known: &[&'a str]) -> Option<&'a str> {
    known
        .iter()
        .map(|k| {
            let s =
                strsim::jaro_winkler(key, k).max(strsim::normalized_damerau_levenshtein(key, k));
            (s, *k)
        })
        .filter(|(s, _)| *s >= 0.6)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, k)| k)
}

/// Parses and validates a config (`file` names it in errors; relative paths are resolved
/// against `base`).
pub fn parse_config(text: &str, file: &str, base: &Path) -> Result<Config, ConfigError> {
    let err = |span: Option<std::ops::Range<usize>>, message: String| ConfigError {
        file: file.to_string(),
        line: span.map_or(1, |s| line_of(text, s.start)),
        message,
    };
    let doc: toml::Spanned<toml::Table> =
        toml::from_str(text).map_err(|e| err(e.span(), e.message().to_string()))?;
    // spans of keys: re-parse with the document API for positions
    let de = toml::de::DeTable::parse(text).map_err(|e| err(e.span(), e.message().to_string()))?;
    let key_span = |path: &[&str]| -> Option<std::ops::Range<usize>> {
        let mut t = de.get_ref();
        let mut span = None;
        for (i, p) in path.iter().enumerate() {
            let (k, v) = t.get_key_value(*p)?;
            span = Some(k.span());
            if i + 1 < path.len() {
                match v.get_ref() {
                    toml::de::DeValue::Table(tt) => t = tt,
                    _ => return span,
                }
            }
        }
        span
    };
    let check_keys = |table: &toml::Table,
                      known: &[&str],
                      path: &[&str],
                      what: &str,
                      row_span: Option<std::ops::Range<usize>>|
     -> Result<(), ConfigError> {
        for k in table.keys() {
            if !known.contains(&k.as_str()) {
                let mut p = path.to_vec();
                p.push(k);
                let span = key_span(&p).or(row_span.clone());
                let hint =
                    nearest(k, known).map_or(String::new(), |n| format!("; did you mean `{n}`?"));
                return Err(err(
                    span,
                    format!(
                        "unknown key `{k}` in {what}{hint} (known: {})",
                        known.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    };
    let root = doc.get_ref();
    check_keys(root, TOP_KEYS, &[], "the configuration", None)?;
    let ty = |path: &[&str], want: &str| {
        err(
            key_span(path),
            format!("`{}` must be {want}", path.join(".")),
        )
    };
    let get_str =
        |t: &toml::Table, k: &str, path: &[&str]| -> Result<Option<String>, ConfigError> {
            match t.get(k) {
                None => Ok(None),
                Some(toml::Value::String(s)) => Ok(Some(s.clone())),
                Some(_) => Err(ty(path, "a string")),
            }
        };
    let get_num = |t: &toml::Table, k: &str, path: &[&str]| -> Result<Option<f64>, ConfigError> {
        match t.get(k) {
            None => Ok(None),
            Some(toml::Value::Float(x)) => Ok(Some(*x)),
            Some(toml::Value::Integer(i)) => Ok(Some(*i as f64)),
            Some(_) => Err(ty(path, "a number")),
        }
    };
    let get_count =
        |t: &toml::Table, k: &str, path: &[&str], min: i64| -> Result<Option<usize>, ConfigError> {
            match t.get(k) {
                None => Ok(None),
                Some(toml::Value::Integer(i)) if *i >= min => Ok(Some(*i as usize)),
                Some(toml::Value::Integer(i)) => Err(err(
                    key_span(path),
                    format!("`{}` is {i}; it must be at least {min}", path.join(".")),
                )),
                Some(_) => Err(ty(path, "a whole number")),
            }
        };
    let spec = get_str(root, "spec", &["spec"])?.ok_or_else(|| {
        err(
            None,
            "the configuration needs `spec` (the task spec file)".into(),
        )
    })?;
    let models = match root.get("models") {
        Some(toml::Value::Array(a)) if !a.is_empty() => a
            .iter()
            .map(|v| {
                v.as_str()
                    .map(|s| base.join(s))
                    .ok_or_else(|| ty(&["models"], "a list of model file names"))
            })
            .collect::<Result<Vec<_>, _>>()?,
        Some(toml::Value::Array(_)) => {
            return Err(err(
                key_span(&["models"]),
                "`models` is empty: name at least one model file".into(),
            ))
        }
        Some(_) => return Err(ty(&["models"], "a list of model file names")),
        None => {
            return Err(err(
                None,
                "the configuration needs `models` (one model file per training seed)".into(),
            ))
        }
    };
    let goals = match root.get("goals") {
        None => vec![GoalArg::Dataset, GoalArg::RandomState],
        Some(toml::Value::Array(a)) => a
            .iter()
            .map(|v| match v.as_str().map(|s| (s, GoalArg::from_name(s))) {
                Some((_, Some(g))) => Ok(g),
                Some((s, None)) => Err(err(
                    key_span(&["goals"]),
                    format!(
                        "unknown goal source `{s}`{}; known: {}",
                        nearest(s, &GoalArg::NAMES)
                            .map_or(String::new(), |n| format!(" (did you mean `{n}`?)")),
                        GoalArg::NAMES.join(", ")
                    ),
                )),
                None => Err(ty(&["goals"], "a list of strings")),
            })
            .collect::<Result<Vec<_>, _>>()?,
        Some(_) => return Err(ty(&["goals"], "a list of strings")),
    };
    let mut cem = CemConfig::default();
    if let Some(v) = root.get("cem") {
        let Some(t) = v.as_table() else {
            return Err(ty(&["cem"], "a table"));
        };
        check_keys(t, CEM_KEYS, &["cem"], "[cem]", key_span(&["cem"]))?;
        if let Some(n) = get_count(t, "samples", &["cem", "samples"], 1)? {
            cem.samples = n;
        }
        if let Some(n) = get_count(t, "elites", &["cem", "elites"], 1)? {
            cem.elites = n;
        }
        if let Some(n) = get_count(t, "iterations", &["cem", "iterations"], 1)? {
            cem.iterations = n;
        }
        if let Some(n) = get_count(t, "horizon", &["cem", "horizon"], 1)? {
            cem.horizon = n;
        }
        if let Some(x) = get_num(t, "sigma0", &["cem", "sigma0"])? {
            if x <= 0.0 {
                return Err(err(
                    key_span(&["cem", "sigma0"]),
                    format!("`cem.sigma0` is {x}; it must be positive"),
                ));
            }
            cem.sigma0 = x as f32;
        }
        if cem.elites > cem.samples {
            return Err(err(
                key_span(&["cem", "elites"]),
                format!(
                    "`cem.elites` ({}) is more than `cem.samples` ({})",
                    cem.elites, cem.samples
                ),
            ));
        }
    }
    let rows_v = match root.get("row") {
        Some(toml::Value::Array(a)) if !a.is_empty() => a,
        Some(_) => return Err(ty(&["row"], "an array of [[row]] tables")),
        None => {
            return Err(err(
                None,
                "the configuration needs at least one [[row]]".into(),
            ))
        }
    };
    // spans of each [[row]]: the key spans inside the document API's array
    let row_spans: Vec<Option<std::ops::Range<usize>>> =
        match de.get_ref().get("row").map(|v| v.get_ref()) {
            Some(toml::de::DeValue::Array(a)) => a.iter().map(|v| Some(v.span())).collect(),
            _ => vec![],
        };
    let mut rows = Vec::new();
    for (i, rv) in rows_v.iter().enumerate() {
        let span = row_spans.get(i).cloned().flatten();
        let rerr = |m: String| err(span.clone(), format!("[[row]] {}: {m}", i + 1));
        let Some(t) = rv.as_table() else {
            return Err(rerr("must be a table".into()));
        };
        for k in t.keys() {
            if !ROW_KEYS.contains(&k.as_str()) {
                let ks = match de.get_ref().get("row").map(|v| v.get_ref()) {
                    Some(toml::de::DeValue::Array(a)) => a.get(i).and_then(|r| match r.get_ref() {
                        toml::de::DeValue::Table(tt) => {
                            tt.get_key_value(k.as_str()).map(|(kk, _)| kk.span())
                        }
                        _ => None,
                    }),
                    _ => None,
                };
                let hint = nearest(k, ROW_KEYS)
                    .map_or(String::new(), |n| format!("; did you mean `{n}`?"));
                return Err(err(
                    ks.or(span.clone()),
                    format!(
                        "[[row]] {}: unknown key `{k}`{hint} (known: {})",
                        i + 1,
                        ROW_KEYS.join(", ")
                    ),
                ));
            }
        }
        let planner_name =
            get_str(t, "planner", &["row"])?.ok_or_else(|| rerr("needs `planner`".into()))?;
        let planner = PlannerArg::from_name(&planner_name).ok_or_else(|| {
            let names = ["feature", "evwm", "hybrid", "oracle"];
            rerr(format!(
                "unknown planner `{planner_name}`{}; known: {}",
                nearest(&planner_name, &names)
                    .map_or(String::new(), |n| format!(" (did you mean `{n}`?)")),
                names.join(", ")
            ))
        })?;
        let num = |k: &str| -> Result<Option<f64>, ConfigError> {
            match t.get(k) {
                None => Ok(None),
                Some(toml::Value::Float(x)) => Ok(Some(*x)),
                Some(toml::Value::Integer(x)) => Ok(Some(*x as f64)),
                Some(_) => Err(rerr(format!("`{k}` must be a number"))),
            }
        };
        let w_f = num("w_f")?.unwrap_or(10.0);
        if w_f < 0.0 {
            return Err(rerr(format!("`w_f` is {w_f}; it must be at least 0")));
        }
        let archive = match t.get("archive") {
            None => None,
            Some(toml::Value::Array(a))
                if a.len() == 2 && a.iter().all(|x| x.as_integer().is_some_and(|i| i >= 1)) =>
            {
                Some(Archive {
                    early: a[0].as_integer().unwrap_or(1) as usize,
                    keep: a[1].as_integer().unwrap_or(1) as usize,
                })
            }
            Some(_) => {
                return Err(rerr(
                    "`archive` must be [EARLY, KEEP], two whole numbers ≥ 1".into(),
                ))
            }
        };
        if let Some(a) = archive {
            if a.early > cem.iterations {
                return Err(rerr(format!(
                    "`archive` keeps the first {} iterations of {}",
                    a.early, cem.iterations
                )));
            }
        }
        let episodes = match t.get("episodes") {
            None => None,
            Some(toml::Value::Integer(n)) if *n >= 1 => Some(*n as usize),
            Some(_) => return Err(rerr("`episodes` must be a whole number ≥ 1".into())),
        };
        let mut paper = BTreeMap::new();
        if let Some(p) = t.get("paper") {
            let Some(pt) = p.as_table() else {
                return Err(rerr("`paper` must be a table".into()));
            };
            for (k, v) in pt {
                if !PAPER_KEYS.contains(&k.as_str()) {
                    let hint = nearest(k, PAPER_KEYS)
                        .map_or(String::new(), |n| format!("; did you mean `{n}`?"));
                    return Err(rerr(format!("unknown key `paper.{k}`{hint}")));
                }
                let x = v
                    .as_float()
                    .or(v.as_integer().map(|i| i as f64))
                    .ok_or_else(|| rerr(format!("`paper.{k}` must be a number")))?;
                paper.insert(k.clone(), x);
            }
        }
        rows.push(Row {
            name: get_str(t, "name", &["row"])?.unwrap_or_else(|| planner.name().to_string()),
            planner,
            w_f,
            alpha: num("alpha")?,
            archive,
            episodes,
            gate: Gate {
                margin: num("gate_margin")?.unwrap_or(0.05),
                max_uncertainty: num("gate_max_u")?.unwrap_or(0.2),
            },
            gate_fit: match t.get("gate_fit") {
                None => None,
                Some(toml::Value::Integer(n)) if *n >= 1 && planner == PlannerArg::Hybrid => {
                    Some(*n as usize)
                }
                Some(toml::Value::Integer(n)) if *n >= 1 => {
                    return Err(rerr("`gate_fit` fits the hybrid planner's gate".into()))
                }
                Some(_) => return Err(rerr("`gate_fit` must be a whole number ≥ 1".into())),
            },
            retrieval: match (get_str(t, "retrieval", &["row"])?, num("retrieval_sigma")?) {
                (None, None) => None,
                (None, Some(_)) => {
                    return Err(rerr(
                        "`retrieval_sigma` is the σ₀ around a retrieved window: name the \
                         dataset with `retrieval`"
                            .into(),
                    ))
                }
                (Some(_), Some(x)) if !(x > 0.0 && x.is_finite()) => {
                    return Err(rerr(format!(
                        "`retrieval_sigma` is {x}; it must be positive"
                    )))
                }
                (Some(d), x) => {
                    if planner == PlannerArg::Hybrid {
                        return Err(rerr(
                            "`retrieval` initialises CEM; the hybrid planner's alternative is \
                             the demonstration"
                                .into(),
                        ));
                    }
                    Some((base.join(d), x.unwrap_or(0.1) as f32))
                }
            },
            demo_sigma: match num("demo_sigma")? {
                None => None,
                Some(x) if !(x > 0.0 && x.is_finite()) => {
                    return Err(rerr(format!("`demo_sigma` is {x}; it must be positive")))
                }
                Some(_) if t.contains_key("retrieval") => {
                    return Err(rerr(
                        "`demo_sigma` and `retrieval` are two initialisations: choose one".into(),
                    ))
                }
                Some(_) if planner == PlannerArg::Hybrid => {
                    return Err(rerr(
                        "`demo_sigma` initialises CEM; the hybrid planner's alternative is \
                         the demonstration"
                            .into(),
                    ))
                }
                Some(x) => Some(x as f32),
            },
            paper,
        });
    }
    Ok(Config {
        title: get_str(root, "title", &["title"])?.unwrap_or_else(|| "planning".into()),
        spec: base.join(spec),
        models,
        goals,
        episodes: get_count(root, "episodes", &["episodes"], 1)?.unwrap_or(50),
        budget: get_count(root, "budget", &["budget"], 1)?.unwrap_or(250),
        jobs: get_count(root, "jobs", &["jobs"], 1)?,
        cem,
        rows,
        paper_note: get_str(root, "paper_note", &["paper_note"])?.unwrap_or_default(),
        window: get_count(root, "window", &["window"], 0)?,
        seed_base: get_count(root, "seed_base", &["seed_base"], 0)?.unwrap_or(0) as u64,
    })
}

/// Refuses, before any planning, a row whose objective reads the event heads at a horizon
/// they were not trained for (`hmax[m]`: model m's heads cover 1..=hmax). Without this the
/// heads would score the imagined state after `hmax` model steps, not the plan's end — as
/// `evwm plan --horizon` refuses it. The feature baseline and the oracle read no heads.
pub fn check_horizons(cfg: &Config, hmax: &[usize]) -> Result<(), String> {
    for row in &cfg.rows {
        if !matches!(row.planner, PlannerArg::Evwm | PlannerArg::Hybrid) {
            continue;
        }
        for (m, &hm) in cfg.models.iter().zip(hmax) {
            if cfg.cem.horizon > hm {
                return Err(format!(
                    "row `{}`: `cem.horizon` is {}, but the event heads of `{}` were trained \
                     for horizons 1..={hm} (train with `\"hmax\": {}`)",
                    row.name,
                    cfg.cem.horizon,
                    m.display(),
                    cfg.cem.horizon
                ));
            }
        }
    }
    Ok(())
}

/// DINO-WM's evaluation seed of episode n.
pub fn eval_seed(n: usize) -> u64 {
    99 * n as u64 + 1
}

fn cell_name(row: usize, goal: GoalArg, model: usize, n: usize) -> String {
    format!("r{row}_{}_m{model}_e{n:03}.json", goal.name())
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
    let text = std::fs::read_to_string(&args.config)
        .map_err(|e| format!("cannot read `{}`: {e}", args.config.display()))?;
    // paths in the config are relative to the working directory (the repository root)
    let cfg = parse_config(&text, &args.config.display().to_string(), Path::new("."))
        .map_err(|e| e.to_string())?;
    let eps_dir = args.out.join("episodes");
    std::fs::create_dir_all(&eps_dir)
        .map_err(|e| format!("cannot create `{}`: {e}", eps_dir.display()))?;
    // a resumed directory must hold the same configuration
    let cfg_copy = args.out.join("config.toml");
    match std::fs::read_to_string(&cfg_copy) {
        Ok(old) if old != text => {
            return Err(format!(
                "`{}` holds the results of another configuration (its config.toml differs): use another -o",
                args.out.display()
            ))
        }
        Ok(_) => {}
        Err(_) => std::fs::write(&cfg_copy, &text).map_err(|e| format!("cannot write `{}`: {e}", cfg_copy.display()))?,
    }
    // every model and goal source validated before any planning
    let mut setups = BTreeMap::new();
    for (mi, m) in cfg.models.iter().enumerate() {
        for &g in &cfg.goals {
            let s = setup(&cfg.spec, m, g, &args.judge, color)?;
            setups.insert((mi, g.name()), s);
        }
    }
    let hmax: Vec<usize> = (0..cfg.models.len())
        .map(|mi| setups[&(mi, cfg.goals[0].name())].model.hmax())
        .collect();
    check_horizons(&cfg, &hmax)?;
    // retrieval tables, one per row and model, built once before any planning
    // (rows that retrieve from the same dataset share its table)
    let mut tables = BTreeMap::new();
    let mut by_dir = BTreeMap::new();
    for (ri, row) in cfg.rows.iter().enumerate() {
        let Some((dir, sigma)) = &row.retrieval else {
            continue;
        };
        for mi in 0..cfg.models.len() {
            let key = (dir.clone(), mi);
            if !by_dir.contains_key(&key) {
                let s = &setups[&(mi, cfg.goals[0].name())];
                let t = s
                    .model
                    .retrieval(dir, cfg.cem.horizon)
                    .map_err(|e| format!("row `{}`: {e}", row.name))?;
                eprintln!(
                    "model {mi}: {} retrieval windows from `{}`",
                    t.len(),
                    dir.display()
                );
                by_dir.insert(key.clone(), Arc::new(t));
            }
            let r = RetrievalInit::new(by_dir[&key].clone(), *sigma)
                .map_err(|e| format!("row `{}`: {e}", row.name))?;
            tables.insert((ri, mi), Arc::new(r));
        }
    }
    let mut cells = Vec::new();
    for (ri, row) in cfg.rows.iter().enumerate() {
        for &g in &cfg.goals {
            for mi in 0..cfg.models.len() {
                for n in 0..row.episodes.unwrap_or(cfg.episodes) {
                    cells.push((ri, g, mi, n));
                }
            }
        }
    }
    let mut todo: Vec<_> = cells
        .iter()
        .copied()
        .filter(|&(r, g, m, n)| !eps_dir.join(cell_name(r, g, m, n)).exists())
        .collect();
    // episode-major, so that an interrupted run has every row, goal and model equally far
    let gi = |g: GoalArg| cfg.goals.iter().position(|x| *x == g).unwrap_or(0);
    todo.sort_by_key(|&(r, g, m, n)| (n, m, gi(g), r));
    let jobs = args
        .jobs
        .or(cfg.jobs)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| format!("thread pool: {e}"))?;
    eprintln!(
        "{}: {} episodes ({} already in `{}`), {} at a time",
        cfg.title,
        cells.len(),
        cells.len() - todo.len(),
        args.out.display(),
        jobs
    );
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(todo.len() as u64);
        if let Ok(s) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} {msg} (eta {eta})",
        ) {
            b.set_style(s.progress_chars("=> "));
        }
        b
    });
    let started = Instant::now();
    let gates = fit_gates(&cfg, &setups, &pool, &args.out)?;
    let done = AtomicUsize::new(0);
    let failures: Vec<String> = pool.install(|| {
        todo.par_iter()
            .filter_map(|&(ri, g, mi, n)| {
                let row = &cfg.rows[ri];
                let s = &setups[&(mi, g.name())];
                let mut settings =
                    row_settings(&cfg, row, gates.get(&(ri, mi)).copied().unwrap_or(row.gate));
                settings.retrieval = tables.get(&(ri, mi)).cloned();
                evwm_learn::nn::set_threads(1);
                let res = run_episode(s, &settings, cfg.seed_base + eval_seed(n));
                let k = done.fetch_add(1, Ordering::Relaxed) + 1;
                if let Some(b) = &bar {
                    b.set_position(k as u64);
                } else if k % 10 == 0 || k == todo.len() {
                    eprintln!(
                        "  {k}/{} episodes ({:.0} s)",
                        todo.len(),
                        started.elapsed().as_secs_f64()
                    );
                }
                match res {
                    Ok(r) => {
                        let mut doc = r.to_json();
                        doc["row"] = ri.into();
                        doc["goal"] = g.name().into();
                        doc["model"] = mi.into();
                        doc["n"] = n.into();
                        doc["boundaries"] = r.boundaries.clone().into();
                        let path = eps_dir.join(cell_name(ri, g, mi, n));
                        let tmp = path.with_extension("tmp");
                        let ok = std::fs::write(&tmp, doc.to_string())
                            .and_then(|_| std::fs::rename(&tmp, &path));
                        ok.err().map(|e| format!("{}: {e}", path.display()))
                    }
                    Err(e) => Some(format!(
                        "row {ri} goal {} model {mi} episode {n}: {e}",
                        g.name()
                    )),
                }
            })
            .collect()
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if let Some(f) = failures.first() {
        return Err(format!(
            "{} episodes failed; the first: {f}",
            failures.len()
        ));
    }
    let wall = started.elapsed().as_secs_f64();
    summarise(&cfg, &cells, &eps_dir, &args.out, wall)
}

/// One row's episode settings under `gate`.
fn row_settings(cfg: &Config, row: &Row, gate: Gate) -> Settings {
    Settings {
        planner: row.planner,
        cem: cfg.cem.clone(),
        w_f: row.w_f,
        alpha: row.alpha,
        budget: cfg.budget,
        execute: cfg.cem.horizon,
        archive: row.archive,
        gate,
        window: cfg.window,
        retrieval: None,
        demo_sigma: row.demo_sigma,
    }
}

/// The fitted gate of every `gate_fit` row and model: `DIR/gates.json` when an earlier run
/// wrote it, else fitted now on training windows (seeds 0..N) and written there.
fn fit_gates(
    cfg: &Config,
    setups: &BTreeMap<(usize, &'static str), super::plan::Setup>,
    pool: &rayon::ThreadPool,
    out: &Path,
) -> Result<BTreeMap<(usize, usize), Gate>, String> {
    let mut gates = BTreeMap::new();
    let path = out.join("gates.json");
    let saved: serde_json::Value = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    let mut doc = serde_json::Map::new();
    for (ri, row) in cfg.rows.iter().enumerate() {
        let Some(n) = row.gate_fit else { continue };
        for mi in 0..cfg.models.len() {
            let key = format!("r{ri}_m{mi}");
            let old = &saved[&key];
            // an earlier run's fit for the same count (null: the infinite demo-only bounds)
            if old["windows"].as_u64() == Some(n as u64) {
                let gate = Gate {
                    margin: old["margin"].as_f64().unwrap_or(f64::INFINITY),
                    max_uncertainty: old["max_uncertainty"].as_f64().unwrap_or(f64::NEG_INFINITY),
                };
                gates.insert((ri, mi), gate);
                doc.insert(key, old.clone());
                continue;
            }
            let g = cfg.goals[0];
            let s = &setups[&(mi, g.name())];
            let settings = row_settings(cfg, row, row.gate);
            eprintln!(
                "row `{}`, model {mi}: fitting the gate on {n} training windows (seeds 0..{n})",
                row.name
            );
            let windows: Vec<TrainingWindow> = pool.install(|| {
                (0..n as u64)
                    .into_par_iter()
                    .map(|seed| {
                        evwm_learn::nn::set_threads(1);
                        training_window(s, &settings, seed)
                    })
                    .collect::<Result<Vec<_>, String>>()
            })?;
            let gate = gate::fit(&windows);
            let count =
                |f: &dyn Fn(&TrainingWindow) -> bool| windows.iter().filter(|w| f(w)).count();
            let finite = |x: f64| {
                if x.is_finite() {
                    serde_json::json!(x)
                } else {
                    serde_json::Value::Null
                }
            };
            doc.insert(
                key,
                serde_json::json!({
                    "windows": n,
                    "margin": finite(gate.margin),
                    "max_uncertainty": finite(gate.max_uncertainty),
                    "demo_success": count(&|w| w.demo_success),
                    "cem_success": count(&|w| w.cem_success),
                    "gated_success": count(&|w| match gate.decide(&w.candidates) {
                        Choice::Cem => w.cem_success,
                        Choice::Demo => w.demo_success,
                    }),
                }),
            );
            gates.insert((ri, mi), gate);
        }
    }
    if !doc.is_empty() {
        std::fs::write(
            &path,
            serde_json::to_string_pretty(&doc).unwrap_or_default(),
        )
        .map_err(|e| format!("cannot write `{}`: {e}", path.display()))?;
    }
    Ok(gates)
}

/// Reads every episode file and writes results.json, results.md and the SVG.
fn summarise(
    cfg: &Config,
    cells: &[(usize, GoalArg, usize, usize)],
    eps_dir: &Path,
    out: &Path,
    wall: f64,
) -> Result<(), String> {
    let mut groups: BTreeMap<(usize, &'static str), Vec<serde_json::Value>> = BTreeMap::new();
    for &(r, g, m, n) in cells {
        let p = eps_dir.join(cell_name(r, g, m, n));
        let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        let v: serde_json::Value =
            serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))?;
        groups.entry((r, g.name())).or_default().push(v);
    }
    let mut rows_json = Vec::new();
    let mut md = format!(
        "# {}\n\n{} model seeds × episodes (seeds {}99·n + 1), budget {} env steps, CEM {}×{} (top {}), {} iterations, horizon {}.\n\
         Success = the compiled goal at the end of the budget (headline); DINO-WM's any-boundary rule beside it.\n\
         95% Wilson intervals over the pooled episodes; ± = the seed-to-seed standard deviation of the per-model rates; distances: mean with a 95% bootstrap interval.\n\n\
         | method | goal | episodes | success [95% CI] | ± seeds | any-boundary | mean distance [95% CI] | paper success | paper distance | plan s/replan | verifier share |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
        cfg.title,
        cfg.models.len(),
        if cfg.seed_base > 0 { format!("{} + ", cfg.seed_base) } else { String::new() },
        cfg.budget,
        cfg.cem.samples,
        cfg.cem.horizon,
        cfg.cem.elites,
        cfg.cem.iterations,
        cfg.cem.horizon
    );
    let mut curves = Vec::new();
    for ((r, g), eps) in &groups {
        let row = &cfg.rows[*r];
        let n = eps.len();
        let b =
            |v: &serde_json::Value, k: &str| v.get(k).and_then(|x| x.as_bool()).unwrap_or(false);
        let k = eps.iter().filter(|v| b(v, "success")).count();
        let ka = eps.iter().filter(|v| b(v, "success_any_boundary")).count();
        let (lo, hi) = wilson(k, n);
        let per_model: Vec<f64> = (0..cfg.models.len())
            .map(|m| {
                let e: Vec<_> = eps
                    .iter()
                    .filter(|v| v["model"].as_u64() == Some(m as u64))
                    .collect();
                e.iter().filter(|v| b(v, "success")).count() as f64 / e.len().max(1) as f64
            })
            .collect();
        let (_, spread) = mean_std(&per_model);
        let d: Vec<f64> = eps
            .iter()
            .filter_map(|v| v["final_distance"].as_f64())
            .collect();
        let (dm, dlo, dhi) = bootstrap_mean(&d, 2000, 12);
        let plan_s: f64 = eps
            .iter()
            .filter_map(|v| v["plan_seconds"].as_f64())
            .sum::<f64>();
        let score_s: f64 = eps
            .iter()
            .filter_map(|v| v["scoring_seconds"].as_f64())
            .sum::<f64>();
        let replans: f64 = eps
            .iter()
            .filter_map(|v| v["replans"].as_f64())
            .sum::<f64>();
        let paper_s = row
            .paper
            .get(*g)
            .map_or("—".to_string(), |x| format!("{x:.2}"));
        let paper_d = row
            .paper
            .get(&format!("{g}_distance"))
            .map_or("—".to_string(), |x| format!("{x:.3}"));
        md.push_str(&format!(
            "| {} | {g} | {n} | {:.2} [{lo:.2}, {hi:.2}] | {spread:.2} | {:.2} | {dm:.3} [{dlo:.3}, {dhi:.3}] | {paper_s} | {paper_d} | {:.2} | {:.1}% |\n",
            row.name,
            k as f64 / n.max(1) as f64,
            ka as f64 / n.max(1) as f64,
            plan_s / replans.max(1.0),
            100.0 * score_s / plan_s.max(1e-12),
        ));
        // success if the budget ended at boundary j
        let nb = eps
            .iter()
            .filter_map(|v| v["boundaries"].as_array().map(|a| a.len()))
            .max()
            .unwrap_or(0);
        let curve: Vec<(f64, f64)> = (0..nb)
            .map(|j| {
                let s = eps
                    .iter()
                    .filter(|v| {
                        v["boundaries"]
                            .as_array()
                            .and_then(|a| a.get(j).or(a.last()))
                            .and_then(|x| x.as_bool())
                            .unwrap_or(false)
                    })
                    .count();
                (
                    ((j + 1) * cfg.cem.horizon * 5).min(cfg.budget) as f64,
                    s as f64 / n.max(1) as f64,
                )
            })
            .collect();
        curves.push((format!("{} / {g}", row.name), curve.clone()));
        rows_json.push(serde_json::json!({
            "row": row.name, "planner": row.planner.name(), "w_f": row.w_f, "goal": g,
            "episodes": n, "success": k, "rate": k as f64 / n.max(1) as f64, "wilson95": [lo, hi],
            "per_model_rates": per_model, "seed_spread": spread,
            "success_any_boundary": ka, "mean_distance": dm, "distance_bootstrap95": [dlo, dhi],
            "paper": row.paper, "plan_seconds_per_replan": plan_s / replans.max(1.0),
            "verifier_share": score_s / plan_s.max(1e-12), "success_vs_budget": curve,
        }));
    }
    md.push_str(&format!(
        "\nWall time of this run: {wall:.0} s (resumed episodes excluded).\n"
    ));
    for ((r, g), eps) in &groups {
        let n: Vec<u64> = eps
            .iter()
            .filter_map(|e| e["cem_executed"].as_u64())
            .collect();
        if !n.is_empty() {
            md.push_str(&format!(
                "\n`{}` ({g}): the gate executed CEM's window in {} of {} episodes' plans.\n",
                cfg.rows[*r].name,
                n.iter().sum::<u64>(),
                eps.iter()
                    .map(|e| e["replans"].as_u64().unwrap_or(0))
                    .sum::<u64>()
            ));
        }
    }
    if let Some(g) = std::fs::read_to_string(out.join("gates.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.as_object().cloned())
    {
        md.push_str("\nGates fitted on training windows (`gate_fit`; seeds 0..N, simulator verdicts of both windows):\n\n");
        for (k, v) in g {
            let num = |x: &serde_json::Value, inf: &str| {
                x.as_f64().map_or(inf.to_string(), |f| format!("{f:.4}"))
            };
            md.push_str(&format!(
                "- {k}: margin {}, max U {}; on its {} training windows demo {} / CEM {} / gated {} succeed\n",
                num(&v["margin"], "+∞ (never CEM)"),
                num(&v["max_uncertainty"], "−∞"),
                v["windows"], v["demo_success"], v["cem_success"], v["gated_success"]
            ));
        }
    }
    if !cfg.paper_note.is_empty() {
        md.push_str(&format!("\n{}\n", cfg.paper_note));
    }
    let doc = serde_json::json!({"format": "evwm.bench-plan/1", "title": cfg.title, "wall_seconds": wall, "rows": rows_json});
    let w = |name: &str, s: String| {
        std::fs::write(out.join(name), s)
            .map_err(|e| format!("cannot write `{}`: {e}", out.join(name).display()))
    };
    w(
        "results.json",
        serde_json::to_string_pretty(&doc).unwrap_or_default(),
    )?;
    w("results.md", md.clone())?;
    w(
        "success_vs_budget.svg",
        svg(&cfg.title, &curves, cfg.budget)?,
    )?;
    print!("{md}");
    println!(
        "wrote {}/results.json, results.md, success_vs_budget.svg",
        out.display()
    );
    Ok(())
}

/// Success against budget, one line per row and goal source (plotters' SVG backend).
fn svg(title: &str, curves: &[(String, Vec<(f64, f64)>)], budget: usize) -> Result<String, String> {
    use plotters::prelude::*;
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (720, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("{title}: success vs budget"), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..budget as f64, 0f64..1.02f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("success rate")
            .draw()
            .map_err(|e| e.to_string())?;
        for (i, (name, pts)) in curves.iter().enumerate() {
            let c = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                .map_err(|e| e.to_string())?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(t: &str) -> Result<Config, ConfigError> {
        parse_config(t, "bench.toml", Path::new("."))
    }

    const OK: &str = "spec = \"s.bddl\"\nmodels = [\"m.safetensors\"]\n[cem]\nsamples = 30\nelites = 3\n[[row]]\nplanner = \"feature\"\n[[row]]\nplanner = \"evwm\"\nw_f = 10\n";

    #[test]
    fn a_valid_config_parses() {
        let c = parse(OK).unwrap();
        assert_eq!(c.rows.len(), 2);
        assert_eq!(c.cem.samples, 30);
        assert_eq!(c.rows[1].w_f, 10.0);
        assert_eq!(c.goals.len(), 2);
    }

    /// The tabletop window keys: `window` and `seed_base` at the top, `gate_fit` on a hybrid
    /// row only, the goal sources by name.
    #[test]
    fn window_seed_base_and_gate_fit_parse() {
        let t = OK.replace(
            "[cem]",
            "window = 20\nseed_base = 1000000\ngoals = [\"region\", \"dataset-h10\"]\n[cem]",
        ) + "[[row]]\nplanner = \"hybrid\"\ngate_fit = 20\ngate_margin = inf\n";
        let c = parse(&t).unwrap();
        assert_eq!((c.window, c.seed_base), (Some(20), 1_000_000));
        assert_eq!(c.goals, vec![GoalArg::Region, GoalArg::DatasetH10]);
        assert_eq!(c.rows[2].gate_fit, Some(20));
        assert_eq!(c.rows[2].gate.margin, f64::INFINITY);
        assert_eq!(c.rows[0].gate_fit, None);
        let e = parse(&(OK.to_string() + "gate_fit = 5\n")).unwrap_err();
        assert!(e.message.contains("hybrid"), "{e}");
        let e = parse(&OK.replace("[cem]", "goals = [\"regoin\"]\n[cem]")).unwrap_err();
        assert!(e.message.contains("did you mean `region`"), "{e}");
    }

    /// `retrieval` names a dataset per row (relative to the base), `retrieval_sigma` its σ₀
    /// (0.1 when left out); a σ₀ without a dataset, a σ₀ ≤ 0 and retrieval on the hybrid
    /// planner are refused.
    #[test]
    fn retrieval_rows_parse() {
        let t = OK.to_string() + "[[row]]\nplanner = \"evwm\"\nretrieval = \"data/r\"\nretrieval_sigma = 0.05\n[[row]]\nplanner = \"evwm\"\nretrieval = \"data/r\"\n";
        let c = parse(&t).unwrap();
        assert_eq!(c.rows[0].retrieval, None);
        assert_eq!(c.rows[2].retrieval, Some((PathBuf::from("./data/r"), 0.05)));
        assert_eq!(c.rows[3].retrieval.as_ref().map(|r| r.1), Some(0.1));
        let e = parse(&(OK.to_string() + "retrieval_sigma = 0.1\n")).unwrap_err();
        assert!(e.message.contains("name the dataset"), "{e}");
        let e = parse(&(OK.to_string() + "retrieval = \"d\"\nretrieval_sigma = 0\n")).unwrap_err();
        assert!(e.message.contains("must be positive"), "{e}");
        let e = parse(&(OK.to_string() + "[[row]]\nplanner = \"hybrid\"\nretrieval = \"d\"\n"))
            .unwrap_err();
        assert!(e.message.contains("hybrid"), "{e}");
        let c = parse(&(OK.to_string() + "demo_sigma = 0.1\n")).unwrap();
        assert_eq!(c.rows[1].demo_sigma, Some(0.1));
        let e = parse(&(OK.to_string() + "retrieval = \"d\"\ndemo_sigma = 0.1\n")).unwrap_err();
        assert!(e.message.contains("choose one"), "{e}");
        let e = parse(&(OK.to_string() + "retreival = \"d\"\n")).unwrap_err();
        assert!(e.message.contains("did you mean `retrieval`"), "{e}");
    }

    #[test]
    fn errors_name_the_file_the_line_and_the_nearest_key() {
        let e = parse(&OK.replace("elites = 3", "elites = 3\nsamles = 4")).unwrap_err();
        assert_eq!((e.file.as_str(), e.line), ("bench.toml", 6), "{e}");
        assert!(
            e.message.contains("`samles`") && e.message.contains("did you mean `samples`"),
            "{e}"
        );
        let e = parse(&OK.replace("w_f = 10", "wf = 10")).unwrap_err();
        assert_eq!(e.line, 10, "{e}");
        assert!(e.message.contains("did you mean `w_f`"), "{e}");
        let e = parse(&OK.replace("samples = 30", "samples = \"30\"")).unwrap_err();
        assert_eq!(e.line, 4, "{e}");
        assert!(e.message.contains("whole number"), "{e}");
        let e = parse(&OK.replace("elites = 3", "elites = 300")).unwrap_err();
        assert!(e.message.contains("more than"), "{e}");
        let e = parse(&OK.replace("\"feature\"", "\"featur\"")).unwrap_err();
        assert!(e.message.contains("did you mean `feature`"), "{e}");
        let e = parse("spec = \"s\"\nmodels = [\"m\"]\n[[row]]\nplanner = \"evwm\"\nw_f = -1\n")
            .unwrap_err();
        assert!(e.message.contains("at least 0"), "{e}");
        let e = parse("spec = \n").unwrap_err();
        assert_eq!(e.line, 1, "{e}");
        let e = parse(&format!("modle = 1\n{OK}")).unwrap_err();
        assert!(e.message.contains("did you mean `models`"), "{e}");
    }

    /// Every committed table parses, and the Wall-Single one is the paper's protocol: 50
    /// random-state goals per model seed, three seeds, 250 steps, DINO-WM's CEM, w_f = 5 and
    /// the early-10 / top-50 archive on the last row.
    #[test]
    fn the_committed_bench_configs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../bench/plan");
        let mut n = 0;
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().and_then(|x| x.to_str()) != Some("toml") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            parse_config(&text, &p.display().to_string(), Path::new("."))
                .unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
        assert!(n >= 8, "{n} configs under {}", dir.display());
        let text = std::fs::read_to_string(dir.join("wall_single.toml")).unwrap();
        let c = parse(&text).unwrap();
        assert_eq!(c.spec, Path::new("./specs/navigation/wall_single.bddl"));
        assert_eq!((c.models.len(), c.episodes, c.budget), (3, 50, 250));
        assert_eq!(c.goals, vec![GoalArg::RandomState]);
        assert_eq!(
            (c.cem.samples, c.cem.elites, c.cem.iterations, c.cem.horizon),
            (300, 30, 10, 5)
        );
        let planners: Vec<_> = c.rows.iter().map(|r| (r.planner, r.archive)).collect();
        assert_eq!(
            planners,
            vec![
                (PlannerArg::Feature, None),
                (PlannerArg::Evwm, None),
                (
                    PlannerArg::Evwm,
                    Some(Archive {
                        early: 10,
                        keep: 50
                    })
                ),
            ]
        );
        assert!(c.rows[1..].iter().all(|r| r.w_f == 5.0));
        // an unknown key in a committed table is still refused, with its line
        let bad = text.replace("archive = [10, 50]", "archiv = [10, 50]");
        let e = parse(&bad).unwrap_err();
        assert!(e.message.contains("did you mean `archive`"), "{e}");
        assert_eq!(
            e.line,
            1 + text[..text.find("archive = [10, 50]").unwrap()]
                .matches('\n')
                .count()
        );
    }

    #[test]
    fn a_horizon_beyond_the_heads_is_refused_for_the_rows_that_read_them() {
        let c = parse(&OK.replace("elites = 3", "elites = 3\nhorizon = 10")).unwrap();
        let e = check_horizons(&c, &[5]).unwrap_err();
        assert!(
            e.contains("row `evwm`") && e.contains("1..=5") && e.contains("m.safetensors"),
            "{e}"
        );
        assert!(check_horizons(&c, &[10]).is_ok());
        // the feature baseline alone reads no heads
        let feature_only = parse(
            "spec = \"s\"\nmodels = [\"m\"]\n[cem]\nhorizon = 10\n[[row]]\nplanner = \"feature\"\n",
        )
        .unwrap();
        assert!(check_horizons(&feature_only, &[5]).is_ok());
        // the default horizon 5 fits heads of hmax 5
        assert!(check_horizons(&parse(OK).unwrap(), &[5]).is_ok());
    }

    #[test]
    fn eval_seeds_are_dino_wms() {
        assert_eq!((eval_seed(0), eval_seed(1), eval_seed(49)), (1, 100, 4852));
    }
}
