//! The PPO loop over action windows (Algorithm 1's Train and Update rows).
//!
//! Each iteration, for every training start state i and each of `samples_per_start` draws:
//! Δ ~ π_φ(· | x_i), the executed window is `demo_i + clip(Δ, −b, b)` (clipped to the action
//! box), its reward r ∈ {0, 1} is the task's verdict ([`WindowTask::run`]); the draws are
//! executed in parallel (rayon), then one [`Ppo::update`]. Every draw is seeded from
//! (`seed`, iteration, start, draw), so a run is reproducible whatever the thread count.
//!
//! **Bad numbers** stop training: a non-finite residual or reward names the iteration and the
//! window (start index and seed) that produced it; the policy is left as it was before that
//! iteration (the last good one). An update that makes a parameter non-finite is undone the
//! same way.

use super::policy::{apply_residual, log_prob, GaussianPolicy};
use super::ppo::{Ppo, PpoConfig, Rollouts, UpdateStats};
use crate::nn::{Matrix, Params};
use crate::rng::{derive_seed, Rng};
use rayon::prelude::*;

/// What PPO trains on: start states with observations and demonstrations, and an executor.
pub trait WindowTask: Sync {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The observation x of start `i`.
    fn obs(&self, i: usize) -> &[f32];
    /// The demonstration window of start `i` (H × A).
    fn demo(&self, i: usize) -> &[f64];
    /// A name for start `i` in messages (its seed).
    fn seed(&self, i: usize) -> u64;
    /// Execute `window` from start `i`: the rewards (1: the goal holds, 0: it does not) at
    /// the window's end and after the settle tail. Without a tail both are the same.
    fn run(&self, i: usize, window: &[f64]) -> (f32, f32);
}

/// Training budget and hyper-parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub iterations: usize,
    /// Windows per iteration = starts × `samples_per_start`.
    pub samples_per_start: usize,
    pub ppo: PpoConfig,
    /// Reward after the settle tail (true) or at the window's end.
    pub reward_with_tail: bool,
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            iterations: 30,
            samples_per_start: 4,
            ppo: PpoConfig::default(),
            reward_with_tail: true,
            seed: 0,
        }
    }
}

impl TrainConfig {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"iterations": self.iterations,
            "samples_per_start": self.samples_per_start, "ppo": self.ppo.to_json(),
            "reward_with_tail": self.reward_with_tail, "seed": self.seed})
    }
}

/// One iteration of the training curve.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IterRecord {
    pub iteration: usize,
    /// Fraction of this iteration's sampled windows that succeeded.
    pub success: f64,
    pub windows: usize,
    /// Seconds of simulation (parallel) and of the update.
    pub sim_seconds: f64,
    pub update_seconds: f64,
    pub update: UpdateStats,
    /// Mean σ of the policy after the update.
    pub mean_std: f64,
}

impl IterRecord {
    pub fn windows_per_second(&self) -> f64 {
        self.windows as f64 / self.sim_seconds.max(1e-9)
    }
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"iteration": self.iteration, "success": self.success,
            "windows": self.windows, "sim_seconds": self.sim_seconds,
            "update_seconds": self.update_seconds, "windows_per_second": self.windows_per_second(),
            "surrogate": self.update.surrogate, "value_loss": self.update.value_loss,
            "entropy": self.update.entropy, "approx_kl": self.update.approx_kl,
            "clip_fraction": self.update.clip_fraction, "mean_std": self.mean_std})
    }
}

/// Why training stopped early.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainError {
    pub iteration: usize,
    /// (start index, its seed, draw), when one window is to blame.
    pub window: Option<(usize, u64, usize)>,
    pub message: String,
    /// The curve up to the last good iteration.
    pub curve: Vec<IterRecord>,
}

impl std::fmt::Display for TrainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "iteration {}", self.iteration)?;
        if let Some((i, seed, k)) = self.window {
            write!(f, ", window {i} (seed {seed}, draw {k})")?;
        }
        write!(
            f,
            ": {}; the policy of the last good iteration is kept",
            self.message
        )
    }
}
impl std::error::Error for TrainError {}

/// A (start, draw) sample of one iteration.
struct Draw {
    start: usize,
    k: usize,
    delta: Vec<f32>,
    log_prob: f32,
}

/// One labelled window (for the deployment scorer): start index, executed window, reward.
#[derive(Clone, Debug, PartialEq)]
pub struct Labelled {
    pub start: usize,
    pub window: Vec<f64>,
    pub success: bool,
}

/// Train `policy` on `task`; `on_iter` sees every iteration's record (a progress bar).
/// Returns the curve and the last `keep` iterations' executed windows with their rewards.
pub fn train(
    task: &dyn WindowTask,
    policy: &mut GaussianPolicy,
    cfg: &TrainConfig,
    keep: usize,
    on_iter: &mut dyn FnMut(&IterRecord),
) -> Result<(Vec<IterRecord>, Vec<Labelled>), TrainError> {
    let n = task.len();
    let od = policy.config.obs_dim;
    let dim = policy.config.dim();
    let bound = policy.config.residual_bound;
    let obs = Matrix::from_fn(n, od, |i, j| task.obs(i)[j]);
    let mut ppo = Ppo::new(cfg.ppo.clone());
    let mut rng = Rng::new(derive_seed(cfg.seed, 1));
    let mut curve = Vec::new();
    let mut labelled = Vec::new();
    for it in 0..cfg.iterations {
        let fail = |window, message: String, curve: &Vec<IterRecord>| TrainError {
            iteration: it,
            window,
            message,
            curve: curve.clone(),
        };
        let mu = policy.mean(&obs);
        let value = policy.value(&obs);
        let mut draws = Vec::with_capacity(n * cfg.samples_per_start);
        for i in 0..n {
            for k in 0..cfg.samples_per_start {
                let mut r = Rng::new(derive_seed(
                    derive_seed(derive_seed(cfg.seed, 2 + it as u64), i as u64),
                    k as u64,
                ));
                let delta = policy.sample(mu.row(i), &mut r);
                if let Some(j) = delta.iter().position(|d| !d.is_finite()) {
                    return Err(fail(
                        Some((i, task.seed(i), k)),
                        format!("the policy sampled a non-finite residual (component {j})"),
                        &curve,
                    ));
                }
                let lp = log_prob(mu.row(i), &policy.params.log_std, &delta) as f32;
                draws.push(Draw {
                    start: i,
                    k,
                    delta,
                    log_prob: lp,
                });
            }
        }
        let t0 = std::time::Instant::now();
        let windows: Vec<Vec<f64>> = draws
            .iter()
            .map(|d| apply_residual(task.demo(d.start), &d.delta, bound))
            .collect();
        let rewards: Vec<f32> = draws
            .par_iter()
            .zip(&windows)
            .map(|(d, w)| {
                let (end, tail) = task.run(d.start, w);
                if cfg.reward_with_tail {
                    tail
                } else {
                    end
                }
            })
            .collect();
        let sim_seconds = t0.elapsed().as_secs_f64();
        if let Some(j) = rewards.iter().position(|r| !r.is_finite()) {
            let d = &draws[j];
            return Err(fail(
                Some((d.start, task.seed(d.start), d.k)),
                format!("non-finite reward {}", rewards[j]),
                &curve,
            ));
        }
        let m = draws.len();
        let rollouts = Rollouts {
            obs: Matrix::from_fn(m, od, |r, j| obs.get(draws[r].start, j)),
            samples: Matrix::from_fn(m, dim, |r, j| draws[r].delta[j]),
            log_prob: draws.iter().map(|d| d.log_prob).collect(),
            value: draws.iter().map(|d| value[d.start]).collect(),
            reward: rewards.clone(),
        };
        let before = policy.clone();
        let t1 = std::time::Instant::now();
        let update = ppo.update(policy, &rollouts, &mut rng);
        let update_seconds = t1.elapsed().as_secs_f64();
        if policy
            .params
            .named_tensors()
            .iter()
            .any(|t| t.2.iter().any(|v| !v.is_finite()))
        {
            *policy = before;
            return Err(fail(
                None,
                "the update made a parameter non-finite".into(),
                &curve,
            ));
        }
        if it + keep >= cfg.iterations {
            for (d, (w, r)) in draws.iter().zip(windows.into_iter().zip(&rewards)) {
                labelled.push(Labelled {
                    start: d.start,
                    window: w,
                    success: *r > 0.5,
                });
            }
        }
        let std = policy.std();
        let rec = IterRecord {
            iteration: it,
            success: rewards.iter().map(|r| *r as f64).sum::<f64>() / m.max(1) as f64,
            windows: m,
            sim_seconds,
            update_seconds,
            update,
            mean_std: std.iter().map(|s| *s as f64).sum::<f64>() / std.len().max(1) as f64,
        };
        on_iter(&rec);
        curve.push(rec);
    }
    Ok((curve, labelled))
}

/// The training curve as SVG (plotters' SVG backend): success rate of the sampled windows per
/// iteration, with the demonstration's rate as a dashed reference when given.
pub fn curve_svg(
    curve: &[IterRecord],
    demo_rate: Option<f64>,
    title: &str,
) -> Result<String, String> {
    use plotters::prelude::*;
    if curve.is_empty() {
        return Err("no iterations to plot".into());
    }
    let pts: Vec<(f64, f64)> = curve
        .iter()
        .map(|r| (r.iteration as f64, r.success))
        .collect();
    let xmax = (curve.len() as f64 - 1.0).max(1.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(50)
            .build_cartesian_2d(0f64..xmax, 0f64..1.02f64)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .x_desc("PPO iteration")
            .y_desc("success of sampled windows")
            .draw()
            .map_err(|e| e.to_string())?;
        chart
            .draw_series(LineSeries::new(pts, RGBColor(31, 119, 180).stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("PPO samples")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(31, 119, 180)));
        if let Some(d) = demo_rate {
            let c = RGBColor(255, 127, 14);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, d), (xmax, d)],
                    6,
                    4,
                    c.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label("demonstration replay")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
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
    Ok(svg)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rl::policy::PolicyConfig;

    /// A synthetic window task: success when the executed window's mean over each action
    /// component is within 0.1 of a per-start target; the demonstration is off by 0.15.
    pub struct Toy {
        pub obs: Vec<Vec<f32>>,
        pub demo: Vec<Vec<f64>>,
        pub target: Vec<Vec<f64>>,
        pub h: usize,
        pub a: usize,
    }

    impl Toy {
        pub fn new(n: usize, h: usize, a: usize) -> Toy {
            let mut rng = Rng::new(5);
            let mut t = Toy {
                obs: vec![],
                demo: vec![],
                target: vec![],
                h,
                a,
            };
            for _ in 0..n {
                let o: Vec<f32> = (0..2).map(|_| rng.normal() as f32).collect();
                // The target depends on the observation: 0.15 + 0.1·o0 per component.
                let tg: Vec<f64> = (0..a).map(|_| 0.15 + 0.1 * o[0] as f64).collect();
                t.demo.push(vec![0.0; h * a]);
                t.target.push(tg);
                t.obs.push(o);
            }
            t
        }
    }

    impl WindowTask for Toy {
        fn len(&self) -> usize {
            self.obs.len()
        }
        fn obs(&self, i: usize) -> &[f32] {
            &self.obs[i]
        }
        fn demo(&self, i: usize) -> &[f64] {
            &self.demo[i]
        }
        fn seed(&self, i: usize) -> u64 {
            100 + i as u64
        }
        fn run(&self, i: usize, w: &[f64]) -> (f32, f32) {
            let ok = (0..self.a).all(|c| {
                let m = (0..self.h).map(|t| w[t * self.a + c]).sum::<f64>() / self.h as f64;
                (m - self.target[i][c]).abs() < 0.1
            });
            let r = f32::from(u8::from(ok));
            (r, r)
        }
    }

    pub fn toy_policy(h: usize, a: usize) -> GaussianPolicy {
        GaussianPolicy::new(
            PolicyConfig {
                obs_dim: 2,
                horizon: h,
                action_dim: a,
                hidden: vec![16],
                residual_bound: 0.5,
                init_log_std: (0.15f32).ln(),
                min_log_std: -4.0,
                max_log_std: 0.0,
            },
            3,
        )
    }

    #[test]
    fn ppo_on_windows_raises_the_success_rate() {
        let toy = Toy::new(16, 4, 2);
        let mut p = toy_policy(4, 2);
        let cfg = TrainConfig {
            iterations: 25,
            samples_per_start: 8,
            ppo: PpoConfig {
                lr: 3e-3,
                ..PpoConfig::default()
            },
            reward_with_tail: true,
            seed: 1,
        };
        let (curve, lab) = train(&toy, &mut p, &cfg, 2, &mut |_| {}).unwrap();
        let first = curve[..3].iter().map(|r| r.success).sum::<f64>() / 3.0;
        let last = curve[22..].iter().map(|r| r.success).sum::<f64>() / 3.0;
        assert!(last > first + 0.3, "{first} → {last}");
        assert_eq!(lab.len(), 2 * 16 * 8);
        let svg = curve_svg(&curve, Some(0.0), "toy").unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("polyline"));
        // Same seed, same policy, bit for bit.
        let mut q = toy_policy(4, 2);
        train(&toy, &mut q, &cfg, 0, &mut |_| {}).unwrap();
        assert_eq!(p, q);
    }

    #[test]
    fn a_non_finite_residual_stops_training_naming_the_window_and_keeps_the_policy() {
        let toy = Toy::new(4, 2, 2);
        let mut p = toy_policy(2, 2);
        let cfg = TrainConfig {
            iterations: 3,
            samples_per_start: 2,
            ..TrainConfig::default()
        };
        // A NaN in the mean's output bias for component 1.
        let bias = &mut p.params.mean.layers.last_mut().unwrap().bias;
        bias[1] = f32::NAN;
        let kept = p.clone();
        let e = train(&toy, &mut p, &cfg, 0, &mut |_| {}).unwrap_err();
        assert_eq!(e.iteration, 0);
        assert_eq!(e.window, Some((0, 100, 0)));
        assert!(
            e.to_string()
                .contains("iteration 0, window 0 (seed 100, draw 0)"),
            "{e}"
        );
        assert!(format!("{:?}", p.params.log_std) == format!("{:?}", kept.params.log_std));
    }

    struct NanReward(Toy);
    impl WindowTask for NanReward {
        fn len(&self) -> usize {
            self.0.len()
        }
        fn obs(&self, i: usize) -> &[f32] {
            self.0.obs(i)
        }
        fn demo(&self, i: usize) -> &[f64] {
            self.0.demo(i)
        }
        fn seed(&self, i: usize) -> u64 {
            self.0.seed(i)
        }
        fn run(&self, i: usize, w: &[f64]) -> (f32, f32) {
            if i == 2 {
                (f32::NAN, f32::NAN)
            } else {
                self.0.run(i, w)
            }
        }
    }

    #[test]
    fn a_nan_reward_stops_training_naming_the_window() {
        let toy = NanReward(Toy::new(4, 2, 2));
        let mut p = toy_policy(2, 2);
        let cfg = TrainConfig {
            iterations: 2,
            samples_per_start: 2,
            ..TrainConfig::default()
        };
        let kept = p.clone();
        let e = train(&toy, &mut p, &cfg, 0, &mut |_| {}).unwrap_err();
        assert_eq!((e.iteration, e.window), (0, Some((2, 102, 0))));
        assert!(e.message.contains("non-finite reward NaN"), "{}", e.message);
        assert_eq!(p, kept);
    }

    #[test]
    fn a_nan_update_is_undone() {
        let toy = Toy::new(4, 2, 2);
        let mut p = toy_policy(2, 2);
        let cfg = TrainConfig {
            iterations: 2,
            samples_per_start: 2,
            ppo: PpoConfig {
                lr: f32::NAN,
                ..PpoConfig::default()
            },
            ..TrainConfig::default()
        };
        let kept = p.clone();
        let e = train(&toy, &mut p, &cfg, 0, &mut |_| {}).unwrap_err();
        assert_eq!((e.iteration, e.window), (0, None));
        assert_eq!(p, kept);
    }
}
