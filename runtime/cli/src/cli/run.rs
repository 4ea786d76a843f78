//! `evwm run` and `evwm dataset`: build the simulated task a spec describes, drive it with a
//! policy, record MCAP, and (for `run`) check the log with the compiled verifier, exactly as
//! `evwm check` would.

use super::plan::GoalArg;
use super::{read_source, JudgeArgs, Source, EXIT_FAIL, EXIT_OK, EXIT_USAGE};
use clap::ValueEnum;
use evwm_logs::check::{render, CheckOptions, Checker, Outcome};
use evwm_logs::record::LogInfo;
use evwm_sim::dataset::{collect, Collect, ObsFile};
use evwm_sim::policy::{PolicyKind, BURST_STEPS};
use evwm_sim::render::Image;
use evwm_sim::{env_for_spec, Env, EnvOptions, GoalMode, TaskSpec};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

/// The one default task of every simulating command (`evwm run`, `evwm dataset`): the wine-rack
/// task on the LIBERO-goal tabletop (built in, so the commands work from any directory).
pub const DEFAULT_SPEC: (&str, &str) = (
    "specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl",
    include_str!("../../../../specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
);

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum PolicyArg {
    /// The task's scripted expert with `--noise`: the skill plan compiled from the spec's goal
    /// (tabletop, navigation), or the rope's stroke controller. It reads the true state.
    Expert,
    /// Uniform random actions in [-1, 1].
    Random,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum OutFormat {
    /// The readable table of `evwm check`.
    Table,
    /// `evwm check --format json`'s document (`evwm.check/1`); the summary goes to stderr.
    Json,
}

#[derive(clap::Args)]
pub struct Common {
    /// Policy driving the task.
    #[arg(long, value_enum, default_value_t = PolicyArg::Expert)]
    policy: PolicyArg,
    /// Expert action noise: standard deviation of Gaussian noise added per action component
    /// (default: the task's, 0.1; 0.02 for the rope, whose actions span the table).
    #[arg(long, value_name = "SIGMA")]
    noise: Option<f64>,
    /// Perturb the expert: each step starts, with probability RATE, a burst of 20 uniform
    /// random actions, after which the expert resumes from where the burst left the world
    /// (failure and recovery windows for training a verifier; default 0: none).
    #[arg(long, value_name = "RATE")]
    perturb: Option<f64>,
    /// Goal sampler of the navigation tasks (PointMaze, Wall-Single; default: dataset). Other
    /// tasks take their goal from the spec, and refuse the flag.
    #[arg(long, value_enum)]
    goal: Option<GoalArg>,
    /// Environment steps per episode (default: the task's — what the tabletop's skill plan
    /// needs, 100 for PointMaze (150 for a region goal), 60 for Wall-Single, 40 strokes for the
    /// rope).
    #[arg(long, value_name = "N")]
    steps: Option<usize>,
    #[command(flatten)]
    judge: JudgeArgs,
}

#[derive(clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    common: Common,
    /// Episode seed: the start, the goal and the policy's noise all follow from it.
    #[arg(long, default_value_t = 0, value_name = "N")]
    seed: u64,
    /// Where to write the episode's MCAP log.
    #[arg(
        long,
        short,
        default_value = "evwm-run.mcap",
        value_name = "FILE.mcap",
        alias = "output"
    )]
    out: PathBuf,
    /// How the log's frames are encoded: `json` (`evwm.frame/1`) or `binary` (`evwm.frame.bin/1`).
    // Listed by `--help`, not `-h` (whose short list, a CLI golden, stays as it was).
    #[arg(long, value_enum, default_value_t = super::record::Encoding::Json, hide_short_help = true)]
    encoding: super::record::Encoding,
    /// Also write the last observation (64x64 RGB) as a PPM image.
    #[arg(long, value_name = "FILE.ppm")]
    image: Option<PathBuf>,
    /// The camera view `--image` draws: `top` (every task), `front` (the tabletop).
    #[arg(long, default_value = "top", value_name = "VIEW")]
    view: String,
    /// Print only the verdict line and the totals.
    #[arg(long, short)]
    quiet: bool,
    /// Print the expert's skill plan for this seed (each skill, the goal atom it achieves, its
    /// preconditions and budget) and the planning time, and exit without running.
    #[arg(long)]
    explain_plan: bool,
    /// Report format.
    #[arg(long, value_enum, default_value_t = OutFormat::Table)]
    format: OutFormat,
    /// Task spec: a navigation spec with a `maze` fixture (PointMaze) or a `wall` fixture
    /// (Wall-Single), a deformable spec (the rope, specs/rope/push_rope.bddl), or a robosuite
    /// spec (the LIBERO-goal tabletop; scripted experts for the ten goals in
    /// specs/libero_goal/). Default: the built-in wine-rack spec
    /// (specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl).
    #[arg(value_name = "SPEC")]
    spec: Option<PathBuf>,
}

#[derive(clap::Args)]
pub struct DatasetArgs {
    #[command(flatten)]
    common: Common,
    /// Number of episodes; episode i uses seed `--seed` + i.
    #[arg(long, default_value_t = 100, value_name = "N")]
    episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0, value_name = "N")]
    seed: u64,
    /// Also store every frame's 64x64 RGB observation (obs.u8).
    #[arg(long)]
    images: bool,
    /// Also write each episode's MCAP log (DIR/episode_NNNNN.mcap).
    #[arg(long)]
    mcap: bool,
    /// How the MCAP logs' frames are encoded (`--mcap`): `json` or `binary` (`evwm.frame.bin/1`).
    #[arg(long, value_enum, default_value_t = super::record::Encoding::Json)]
    encoding: super::record::Encoding,
    /// Threads (default: the number of CPUs).
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// Output directory (dataset.json, proprio.f32, actions.f32, obs.u8).
    #[arg(long, short, value_name = "DIR", alias = "output")]
    out: PathBuf,
    /// Task spec, as for `evwm run` (default: the built-in wine-rack spec,
    /// specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl).
    #[arg(value_name = "SPEC")]
    spec: Option<PathBuf>,
}

fn load_spec(spec: &Option<PathBuf>, default: (&str, &str)) -> Result<Source, String> {
    match spec {
        Some(p) => read_source(p),
        None => Ok(Source {
            origin: default.0.to_string(),
            text: default.1.to_string(),
            decode_error: None,
        }),
    }
}

/// Compile the spec; diagnostics and a reason on failure.
fn compile(src: &Source, judge: &JudgeArgs, color: bool) -> Option<evwm_compiler::graph::Graph> {
    let (domains, _) = super::load_domains(&judge.domains, color).ok()?;
    super::compile_spec(src, &domains, color, "; nothing run")
        .ok()
        .map(|(g, _)| g)
}

impl Common {
    /// `--noise`, or the task's default.
    fn noise(&self, env: &dyn Env) -> f64 {
        self.noise.unwrap_or_else(|| env.default_noise())
    }
    fn policy(&self, env: &dyn Env) -> Result<PolicyKind, String> {
        self.check_goal(env.name())?;
        let noise = self.noise(env);
        if !(noise.is_finite() && noise >= 0.0) {
            return Err(format!(
                "error: --noise {noise}: a noise level is a non-negative number"
            ));
        }
        Ok(match (self.policy, self.perturb) {
            (PolicyArg::Expert, None) => PolicyKind::Expert { noise },
            (PolicyArg::Expert, Some(r)) if (0.0..=1.0).contains(&r) => PolicyKind::Perturbed {
                noise,
                burst_rate: r,
            },
            (PolicyArg::Expert, Some(r)) => {
                return Err(format!(
                    "error: --perturb {r}: a rate is a probability per step, in [0, 1]"
                ))
            }
            (PolicyArg::Random, Some(_)) => {
                return Err(
                    "error: --perturb perturbs the expert; --policy random has nothing to perturb"
                        .into(),
                )
            }
            (PolicyArg::Random, None) => PolicyKind::Random,
        })
    }
    fn policy_name(&self, env: &dyn Env) -> String {
        match (self.policy, self.perturb) {
            (PolicyArg::Expert, None) => format!("expert (noise {})", self.noise(env)),
            (PolicyArg::Expert, Some(r)) => format!(
                "expert (noise {}, random bursts of {BURST_STEPS} steps at rate {r})",
                self.noise(env)
            ),
            (PolicyArg::Random, _) => "random".into(),
        }
    }
    fn env_options(&self) -> EnvOptions {
        EnvOptions {
            goal_mode: self.goal.map_or(GoalMode::Dataset, GoalArg::mode),
        }
    }
    /// `--goal` means something to the navigation tasks only.
    fn check_goal(&self, task: &str) -> Result<(), String> {
        match (self.goal, task) {
            (Some(_), t) if t != "pointmaze" && t != "wall_single" => Err(format!(
                "error: --goal: the {t} task takes its goal from the spec; \
                 --goal samples goals for PointMaze and Wall-Single only"
            )),
            _ => Ok(()),
        }
    }
    /// The expert's plan must exist: a goal no skill plan reaches is refused before running,
    /// naming the atom and the reason.
    fn check_plan(&self, env: &dyn Env, origin: &str, seed: u64) -> Result<(), String> {
        if self.policy != PolicyArg::Expert {
            return Ok(());
        }
        env.plan(seed)
            .map(drop)
            .map_err(|e| format!("error: `{origin}`: the expert {e}"))
    }
    fn steps(&self, env: &dyn Env) -> Result<usize, String> {
        let n = self.steps.unwrap_or_else(|| env.default_steps());
        if n == 0 || n > 1_000_000 {
            return Err(format!("error: --steps {n}: give 1 to 1000000 steps"));
        }
        Ok(n)
    }
}

fn task_name(src: &Source) -> String {
    Path::new(&src.origin)
        .file_stem()
        .map_or("task".into(), |s| s.to_string_lossy().into_owned())
}

pub fn run(args: RunArgs, color: bool) -> u8 {
    let src = match load_spec(&args.spec, DEFAULT_SPEC) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    let Some(graph) = compile(&src, &args.common.judge, color) else {
        return EXIT_USAGE;
    };
    let mut env = match env_for_spec(&graph, args.common.env_options()) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("error: `{}`: {e}", src.origin);
            return EXIT_USAGE;
        }
    };
    let policy = match args.common.policy(env.as_ref()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    if args.explain_plan {
        // The episode length printed is the one `evwm run` with the same flags runs (the
        // plan's need on the tabletop; the task's own length for navigation, whose plan's
        // budget is that length plus retry slack).
        let steps = match args.common.steps(env.as_ref()) {
            Ok(n) => n,
            Err(e) => {
                eprintln!("{e}");
                return EXIT_USAGE;
            }
        };
        return match env.plan(args.seed) {
            Ok(plan) => {
                println!(
                    "plan for `{}` ({}, seed {}): {} skill{}, {} steps, planned in {:.3} s",
                    src.origin,
                    env.name(),
                    args.seed,
                    plan.steps.len(),
                    if plan.steps.len() == 1 { "" } else { "s" },
                    steps,
                    plan.seconds
                );
                print!("{}", plan.explain());
                EXIT_OK
            }
            Err(e) => {
                eprintln!("error: `{}`: the expert {e}", src.origin);
                EXIT_USAGE
            }
        };
    }
    if let Err(e) = args.common.check_plan(env.as_ref(), &src.origin, args.seed) {
        eprintln!("{e}");
        return EXIT_USAGE;
    }
    let steps = match args.common.steps(env.as_ref()) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    let Some(view) = env.views().iter().position(|v| *v == args.view) else {
        eprintln!(
            "error: --view {}: {} renders {}",
            args.view,
            env.name(),
            env.views().join(", ")
        );
        return EXIT_USAGE;
    };
    let mut p = policy.build();
    let ep = evwm_sim::run_episode(env.as_mut(), p.as_mut(), args.seed, steps);
    let info = LogInfo {
        task: Some(task_name(&src)),
        source: Some(format!(
            "evwm run ({}, {}, seed {})",
            env.name(),
            args.common.policy_name(env.as_ref()),
            args.seed
        )),
        spec: Some((
            Path::new(&src.origin)
                .file_name()
                .map_or("spec.bddl".into(), |n| n.to_string_lossy().into_owned()),
            src.text.clone(),
        )),
    };
    let file = match std::fs::File::create(&args.out) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: cannot write `{}`: {e}", args.out.display());
            return EXIT_USAGE;
        }
    };
    if let Err(e) = evwm_logs::record::write_episode_as(
        std::io::BufWriter::new(file),
        &info,
        args.encoding.frames(),
        &ep.scene,
        &ep.frames,
        &skill_changes(&ep),
    ) {
        eprintln!("error: cannot write `{}`: {e}", args.out.display());
        return EXIT_USAGE;
    }
    if let Some(path) = &args.image {
        let mut img = Image::observation();
        env.render_view(view, &mut img);
        if let Err(e) = std::fs::write(path, img.to_ppm()) {
            eprintln!("error: cannot write `{}`: {e}", path.display());
            return EXIT_USAGE;
        }
    }
    let mut ran = format!(
        "ran {} from `{}`: policy {}, seed {}, {steps} steps ({:.2} s) -> {}",
        env.name(),
        src.origin,
        args.common.policy_name(env.as_ref()),
        args.seed,
        ep.frames.last().map_or(0.0, |f| f.t),
        args.out.display()
    );
    // The expert's re-plans, each with the step it happened at and why.
    for r in &ep.retries {
        ran.push_str(&format!("\n  expert retry at step {}: {}", r.step, r.why));
    }
    let json = args.format == OutFormat::Json;
    if json {
        eprintln!("{ran}");
    } else {
        println!("{ran}");
    }
    // The recorded log, read back from disk and checked as `evwm check` would.
    let opts = CheckOptions {
        profile: args.common.judge.profile.profile(),
        ..CheckOptions::default()
    };
    let checker = Checker::new(&graph, &src.text, opts.clone());
    let name = args.out.display().to_string();
    let report = checker.check_path(&args.out, &name, &mut |_| {});
    if json {
        let doc = evwm_logs::check::run_json(&src.origin, &opts, std::slice::from_ref(&report));
        println!("{}", serde_json::to_string_pretty(&doc).unwrap_or_default());
        eprint!("{}", render::log_quiet(&report));
        eprint!("{}", render::totals(std::slice::from_ref(&report), &opts));
        return match report.outcome {
            Outcome::Error => EXIT_USAGE,
            Outcome::Fail => EXIT_FAIL,
            Outcome::Pass => EXIT_OK,
        };
    }
    let mut s = String::new();
    if args.quiet {
        s.push_str(&render::log_quiet(&report));
    } else {
        s.push_str(&render::log_table(&report, &src.origin));
        if report.frames > 0 {
            s.push_str(render::legend());
        }
    }
    s.push_str(&render::totals(std::slice::from_ref(&report), &opts));
    print!("{s}");
    match report.outcome {
        Outcome::Error => EXIT_USAGE,
        Outcome::Fail => EXIT_FAIL,
        Outcome::Pass => EXIT_OK,
    }
}

pub fn dataset(args: DatasetArgs, color: bool) -> u8 {
    let src = match load_spec(&args.spec, DEFAULT_SPEC) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    let Some(graph) = compile(&src, &args.common.judge, color) else {
        return EXIT_USAGE;
    };
    let opts = args.common.env_options();
    let task = match TaskSpec::from_graph(&graph, opts) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: `{}`: {e}", src.origin);
            return EXIT_USAGE;
        }
    };
    let probe = task.build();
    let policy = match args.common.policy(probe.as_ref()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    if let Err(e) = args
        .common
        .check_plan(probe.as_ref(), &src.origin, args.seed)
    {
        eprintln!("{e}");
        return EXIT_USAGE;
    }
    let policy_name = args.common.policy_name(probe.as_ref());
    let steps = match args.common.steps(probe.as_ref()) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{e}");
            return EXIT_USAGE;
        }
    };
    if args.episodes == 0 || args.episodes > 10_000_000 {
        eprintln!(
            "error: --episodes {}: collect 1 to 10000000 episodes",
            args.episodes
        );
        return EXIT_USAGE;
    }
    // The state and action arrays are held in memory: refuse what would not fit comfortably.
    let floats = args.episodes as u128
        * (steps as u128 + 1)
        * (probe.proprio_dim() + probe.action_dim()) as u128;
    if floats > 1 << 29 {
        eprintln!(
            "error: {} episodes x {steps} steps would hold {:.1} GB of states and actions in \
             memory; collect fewer at a time (--seed moves the seeds on)",
            args.episodes,
            floats as f64 * 4.0 / 1e9
        );
        return EXIT_USAGE;
    }
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        eprintln!("error: cannot create `{}`: {e}", args.out.display());
        return EXIT_USAGE;
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let c = Collect {
        episodes: args.episodes,
        steps,
        seed: args.seed,
        policy,
        images: args.images,
        keep_images: false,
        jobs,
    };
    // One observation file per camera view (obs.u8, then obs_<view>.u8).
    let view_names: Vec<&'static str> = probe.views().to_vec();
    let mut obs = Vec::new();
    if args.images {
        for (k, v) in view_names.iter().enumerate() {
            let path = args.out.join(evwm_sim::dataset::view_file(k, v));
            match ObsFile::create(&path, args.episodes, steps) {
                Ok(f) => obs.push(f),
                Err(e) => {
                    eprintln!("error: cannot write `{}`: {e}", path.display());
                    return EXIT_USAGE;
                }
            }
        }
    }
    let bar = std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(args.episodes as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} episodes ({per_sec}, eta {eta})",
        ) {
            b.set_style(style.progress_chars("=> "));
        }
        b
    });
    let info = LogInfo {
        task: Some(task_name(&src)),
        source: Some(format!("evwm dataset ({policy_name})")),
        spec: Some(("spec.bddl".into(), src.text.clone())),
    };
    let write_error = std::sync::Mutex::new(None::<String>);
    // Each episode judged as `evwm run` judges one: the compiled goal at its last frame.
    let profile = args.common.judge.profile.profile();
    let scene = probe.scene();
    let judge = evwm_verify::eval::Interpreter::new(&graph, Some(&scene));
    let verdicts = std::sync::Mutex::new(vec![false; args.episodes]);
    let started = std::time::Instant::now();
    let make = || task.build();
    let mut d = collect(&make, &c, args.mcap, &|i, r| {
        let st = judge.state(&r.last);
        let ok = judge.goal(&st, profile).truth == evwm_stdlib::Truth::True;
        if let Ok(mut v) = verdicts.lock() {
            v[i] = ok;
        }
        let views = std::iter::once(&r.images).chain(&r.views);
        for (k, (f, images)) in obs.iter().zip(views).enumerate() {
            if let Err(e) = f.write(i, images) {
                if let Ok(mut w) = write_error.lock() {
                    let v = view_names.get(k).copied().unwrap_or("top");
                    let name = evwm_sim::dataset::view_file(k, v);
                    w.get_or_insert(format!("error: cannot write {name}: {e}"));
                }
            }
        }
        if let Some(ep) = &r.episode {
            let path = args.out.join(format!("episode_{i:05}.mcap"));
            let res = std::fs::File::create(&path)
                .map_err(|e| e.to_string())
                .and_then(|f| {
                    evwm_logs::record::write_episode_as(
                        std::io::BufWriter::new(f),
                        &info,
                        args.encoding.frames(),
                        &ep.scene,
                        &ep.frames,
                        &skill_changes(ep),
                    )
                    .map(drop)
                    .map_err(|e| e.to_string())
                });
            if let Err(e) = res {
                if let Ok(mut w) = write_error.lock() {
                    w.get_or_insert(format!("error: cannot write `{}`: {e}", path.display()));
                }
            }
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    if let Some(e) = write_error.into_inner().ok().flatten() {
        eprintln!("{e}");
        return EXIT_USAGE;
    }
    let verdicts = verdicts.into_inner().unwrap_or_default();
    let reached = verdicts.iter().filter(|&&x| x).count();
    let failed = args.episodes - reached;
    // Name the exceptions: the seeds that failed, or (when most failed) those that reached it.
    let seeds = |ok: bool| -> String {
        let v: Vec<String> = (verdicts.iter().enumerate())
            .filter(|&(_, &x)| x == ok)
            .map(|(i, _)| args.seed.wrapping_add(i as u64).to_string())
            .collect();
        v.join(", ")
    };
    let note = if failed == 0 || reached == 0 {
        String::new()
    } else if failed <= 10 {
        format!(" (failed seeds: {})", seeds(false))
    } else if reached <= 10 {
        format!(" (reached in seeds: {})", seeds(true))
    } else {
        String::new()
    };
    d.success = Some((
        format!("the goal at the last frame, profile {}", profile.name()),
        verdicts,
    ));
    if let Err(e) = d.write(&args.out, &policy_name, args.images) {
        eprintln!("error: cannot write into `{}`: {e}", args.out.display());
        return EXIT_USAGE;
    }
    println!(
        "wrote {}/dataset.json: {} episode{} x {steps} steps of {} ({}, seeds {}..={}){}",
        args.out.display(),
        args.episodes,
        if args.episodes == 1 { "" } else { "s" },
        d.task,
        policy_name,
        args.seed,
        args.seed.wrapping_add(args.episodes as u64 - 1),
        if args.mcap {
            format!(", and {} MCAP logs", args.episodes)
        } else {
            String::new()
        }
    );
    println!(
        "goal reached at the last frame in {reached}/{} episodes{note}",
        args.episodes
    );
    // Timing only on a terminal, so the output is the same on every run otherwise.
    if bar.is_some() {
        eprintln!(
            "collected in {:.2} s on {jobs} thread{}",
            started.elapsed().as_secs_f64(),
            if jobs == 1 { "" } else { "s" }
        );
    }
    EXIT_OK
}

/// The rollout's skill changes for the log's `/evwm/skill` channel.
fn skill_changes(ep: &evwm_sim::Rollout) -> Vec<evwm_logs::skills::SkillChange> {
    ep.skill_changes()
        .into_iter()
        .map(|(t, frame, skill)| evwm_logs::skills::SkillChange { t, frame, skill })
        .collect()
}
