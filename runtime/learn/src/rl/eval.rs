//! Deployment (Algorithm 1's Deploy row) and its evaluation.
//!
//! - **Candidates**: K residuals per start — the mean μ first, then K − 1 draws from
//!   π_φ(· | x) — ordered by the policy's log-likelihood (the mean has the highest density,
//!   so it stays first); draws are seeded from (seed, start seed).
//! - **PPO top-1** executes the first candidate (the mean).
//! - **Top-2 hybrid**: a scorer s(x, window) scores the first two candidates and the
//!   demonstration; the better of the two is executed when `s(best) − s(demo) ≥ margin`, else
//!   the demonstration. The scorer here is the learn crate's [`RankedScorer`] (pairwise
//!   logistic ranking loss) over the start observation and the executed window, trained on
//!   the last PPO iterations' windows labelled by the verifier in the simulator (training
//!   seeds only): at deployment it reads no simulator state after the start. The margin is
//!   fitted on training starts ([`fit_margin`]).
//! - **Oracle@K**: whether any of the K candidates succeeds in the simulator (the selector's
//!   ceiling; not deployable).
//!
//! Every executed window is scored at its end and after the settle tail
//! ([`super::train::WindowTask::run`]).

use super::policy::{apply_residual, log_prob, GaussianPolicy};
use super::train::{Labelled, WindowTask};
use crate::heads::{InputBlock, RankedScorer};
use crate::nn::{Activation, AdamW, AdamWConfig, Matrix, Params, RankLoss};
use crate::rng::{derive_seed, Rng};
use rayon::prelude::*;

/// K residuals for one observation, ordered by log-likelihood (mean first).
pub fn candidates(
    policy: &GaussianPolicy,
    obs: &[f32],
    k: usize,
    seed: u64,
) -> Vec<(Vec<f32>, f64)> {
    let x = Matrix::from_vec(1, obs.len(), obs.to_vec());
    let mu = policy.mean(&x).into_vec();
    let ls = &policy.params.log_std;
    let mut rng = Rng::new(seed);
    let mut out = vec![(mu.clone(), log_prob(&mu, ls, &mu))];
    for _ in 1..k {
        let d = policy.sample(&mu, &mut rng);
        let lp = log_prob(&mu, ls, &d);
        out.push((d, lp));
    }
    out[1..].sort_by(|a, b| b.1.total_cmp(&a.1));
    out.truncate(k.max(1));
    out
}

/// The scorer's input row: observation then window.
pub fn scorer_row(obs: &[f32], window: &[f64]) -> Vec<f32> {
    let mut r = obs.to_vec();
    r.extend(window.iter().map(|v| *v as f32));
    r
}

/// Train the ranked scorer on labelled windows: pairs (success, failure) of the same start
/// (at most `pairs_per_start` each), `steps` AdamW steps on minibatches of 64 pairs.
pub fn fit_scorer(
    task: &dyn WindowTask,
    labelled: &[Labelled],
    steps: usize,
    pairs_per_start: usize,
    seed: u64,
) -> Option<RankedScorer> {
    let mut by_start: std::collections::BTreeMap<usize, (Vec<&Labelled>, Vec<&Labelled>)> =
        Default::default();
    for l in labelled {
        let e = by_start.entry(l.start).or_default();
        if l.success {
            e.0.push(l);
        } else {
            e.1.push(l);
        }
    }
    let mut rng = Rng::new(derive_seed(seed, 11));
    let mut pos = Vec::new();
    let mut neg = Vec::new();
    for (_, (p, n)) in by_start {
        if p.is_empty() || n.is_empty() {
            continue;
        }
        for _ in 0..pairs_per_start.min(p.len() * n.len()) {
            let a = p[rng.below(p.len())];
            let b = n[rng.below(n.len())];
            pos.push(scorer_row(task.obs(a.start), &a.window));
            neg.push(scorer_row(task.obs(b.start), &b.window));
        }
    }
    if pos.is_empty() {
        return None;
    }
    let dim = pos[0].len();
    let obs_dim = task.obs(0).len();
    let np = pos.len();
    let pm = Matrix::from_vec(np, dim, pos.concat());
    let nm = Matrix::from_vec(np, dim, neg.concat());
    let mut s = RankedScorer::new(
        vec![
            InputBlock::new("obs", obs_dim),
            InputBlock::new("window", dim - obs_dim),
        ],
        vec![64],
        Activation::Tanh,
        RankLoss::Logistic,
        derive_seed(seed, 12),
    );
    s.fit_statistics(&pm, &nm);
    let mut opt = AdamW::new(AdamWConfig {
        lr: 1e-3,
        weight_decay: 1e-2,
        ..AdamWConfig::default()
    });
    let mut grads = s.mlp.zeros_like();
    for _ in 0..steps {
        let idx: Vec<usize> = (0..64.min(np)).map(|_| rng.below(np)).collect();
        let p = Matrix::from_fn(idx.len(), dim, |i, j| pm.get(idx[i], j));
        let n = Matrix::from_fn(idx.len(), dim, |i, j| nm.get(idx[i], j));
        grads.zero();
        s.loss_and_grad(&p, &n, &mut grads);
        opt.step(&mut s.mlp, &grads);
    }
    Some(s)
}

/// One training start's gate inputs: the best of the first two candidates' score minus the
/// demonstration's, and whether each succeeded (simulator, training only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GateSample {
    pub advantage: f64,
    pub candidate_success: bool,
    pub demo_success: bool,
}

/// The margin that maximises training success of the gated choice, among the observed
/// advantages (and +∞: always the demonstration); ties go to the larger margin.
pub fn fit_margin(samples: &[GateSample]) -> f64 {
    let success = |m: f64| {
        samples
            .iter()
            .filter(|s| {
                if s.advantage >= m {
                    s.candidate_success
                } else {
                    s.demo_success
                }
            })
            .count()
    };
    let mut best = (success(f64::INFINITY), f64::INFINITY);
    for s in samples {
        let k = success(s.advantage);
        if k > best.0 || (k == best.0 && s.advantage > best.1) {
            best = (k, s.advantage);
        }
    }
    best.1
}

/// Which window the hybrid executed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Choice {
    Demo,
    First,
    Second,
}

/// The hybrid's choice for one start.
pub fn hybrid_choice(
    scorer: &RankedScorer,
    obs: &[f32],
    demo: &[f64],
    c0: &[f64],
    c1: Option<&[f64]>,
    margin: f64,
) -> (Choice, f64) {
    let mut rows = vec![scorer_row(obs, demo), scorer_row(obs, c0)];
    if let Some(c1) = c1 {
        rows.push(scorer_row(obs, c1));
    }
    let m = Matrix::from_vec(rows.len(), rows[0].len(), rows.concat());
    let s = scorer.score(&m);
    let (best, sb) = if s.len() > 2 && s[2] > s[1] {
        (Choice::Second, s[2])
    } else {
        (Choice::First, s[1])
    };
    let adv = sb as f64 - s[0] as f64;
    // NaN fails the test: the demonstration.
    if adv >= margin {
        (best, adv)
    } else {
        (Choice::Demo, adv)
    }
}

/// Fit the gate's margin on training starts: candidates drawn as at deployment.
pub fn fit_gate(
    task: &dyn WindowTask,
    policy: &GaussianPolicy,
    scorer: &RankedScorer,
    k: usize,
    seed: u64,
) -> (f64, Vec<GateSample>) {
    let b = policy.config.residual_bound;
    let samples: Vec<GateSample> = (0..task.len())
        .into_par_iter()
        .map(|i| {
            let c = candidates(
                policy,
                task.obs(i),
                k.clamp(1, 2),
                derive_seed(seed, task.seed(i)),
            );
            let demo = task.demo(i);
            let w0 = apply_residual(demo, &c[0].0, b);
            let w1 = c.get(1).map(|c| apply_residual(demo, &c.0, b));
            let (choice, adv) = hybrid_choice(
                scorer,
                task.obs(i),
                demo,
                &w0,
                w1.as_deref(),
                f64::NEG_INFINITY,
            );
            let w = if choice == Choice::Second {
                w1.unwrap_or(w0)
            } else {
                w0
            };
            GateSample {
                advantage: adv,
                candidate_success: task.run(i, &w).1 > 0.5,
                demo_success: task.run(i, demo).1 > 0.5,
            }
        })
        .collect();
    (fit_margin(&samples), samples)
}

/// The outcomes of one evaluation window: (at the window's end, after the tail).
#[derive(Clone, Debug, PartialEq)]
pub struct WindowOutcome {
    pub seed: u64,
    pub demo: (bool, bool),
    pub top1: (bool, bool),
    pub hybrid: (bool, bool),
    pub choice: Choice,
    /// Any of the K candidates (end, tail).
    pub oracle: (bool, bool),
    /// The scorer's best-of-two minus the demonstration's score, the quantity the gate
    /// compares with its margin (`None` without a scorer).
    pub advantage: Option<f64>,
}

/// Evaluate every start of `task`.
pub fn evaluate(
    task: &dyn WindowTask,
    policy: &GaussianPolicy,
    scorer: Option<&RankedScorer>,
    margin: f64,
    k: usize,
    seed: u64,
) -> Vec<WindowOutcome> {
    let b = policy.config.residual_bound;
    let ok = |r: (f32, f32)| (r.0 > 0.5, r.1 > 0.5);
    (0..task.len())
        .into_par_iter()
        .map(|i| {
            let demo = task.demo(i);
            let c = candidates(policy, task.obs(i), k, derive_seed(seed, task.seed(i)));
            let windows: Vec<Vec<f64>> =
                c.iter().map(|(d, _)| apply_residual(demo, d, b)).collect();
            let res: Vec<(bool, bool)> = windows.iter().map(|w| ok(task.run(i, w))).collect();
            let demo_r = ok(task.run(i, demo));
            let (choice, advantage) = match scorer {
                Some(s) => {
                    let (c, a) = hybrid_choice(
                        s,
                        task.obs(i),
                        demo,
                        &windows[0],
                        windows.get(1).map(|w| &w[..]),
                        margin,
                    );
                    (c, Some(a))
                }
                None => (Choice::Demo, None),
            };
            let hybrid = match choice {
                Choice::Demo => demo_r,
                Choice::First => res[0],
                Choice::Second => res[1],
            };
            WindowOutcome {
                seed: task.seed(i),
                demo: demo_r,
                top1: res[0],
                hybrid,
                choice,
                oracle: (res.iter().any(|r| r.0), res.iter().any(|r| r.1)),
                advantage,
            }
        })
        .collect()
}

/// Success counts of an evaluation, per row.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Summary {
    pub windows: usize,
    pub demo: (usize, usize),
    pub top1: (usize, usize),
    pub hybrid: (usize, usize),
    pub oracle: (usize, usize),
    /// How often the hybrid executed a PPO candidate.
    pub hybrid_accepted: usize,
}

pub fn summarise(out: &[WindowOutcome]) -> Summary {
    let c = |f: &dyn Fn(&WindowOutcome) -> (bool, bool)| {
        (
            out.iter().filter(|o| f(o).0).count(),
            out.iter().filter(|o| f(o).1).count(),
        )
    };
    Summary {
        windows: out.len(),
        demo: c(&|o| o.demo),
        top1: c(&|o| o.top1),
        hybrid: c(&|o| o.hybrid),
        oracle: c(&|o| o.oracle),
        hybrid_accepted: out.iter().filter(|o| o.choice != Choice::Demo).count(),
    }
}

impl Summary {
    pub fn to_json(&self) -> serde_json::Value {
        let pair = |p: (usize, usize)| serde_json::json!({"without_tail": p.0, "with_tail": p.1});
        serde_json::json!({"windows": self.windows, "demo": pair(self.demo),
            "ppo_top1": pair(self.top1), "hybrid_top2": pair(self.hybrid),
            "oracle": pair(self.oracle), "hybrid_accepted": self.hybrid_accepted})
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::train::tests::{toy_policy, Toy};
    use crate::rl::train::{train, TrainConfig};

    #[test]
    fn candidates_put_the_mean_first_and_are_ordered_by_likelihood() {
        let p = toy_policy(3, 2);
        let c = candidates(&p, &[0.1, 0.2], 8, 4);
        assert_eq!(c.len(), 8);
        assert!(c[0].0.iter().all(|v| *v == 0.0));
        for w in c.windows(2) {
            assert!(w[0].1 >= w[1].1);
        }
        assert_eq!(c, candidates(&p, &[0.1, 0.2], 8, 4));
    }

    #[test]
    fn the_margin_is_fitted_conservatively() {
        let s = |a, c, d| GateSample {
            advantage: a,
            candidate_success: c,
            demo_success: d,
        };
        // Accepting above 0.5 gains one window; below that the candidate loses.
        let w = [
            s(1.0, true, false),
            s(0.6, true, true),
            s(0.2, false, true),
            s(-1.0, false, true),
        ];
        assert_eq!(fit_margin(&w), 1.0);
        // Nothing to gain: the demonstration always.
        assert_eq!(fit_margin(&[s(0.3, false, true)]), f64::INFINITY);
        assert_eq!(fit_margin(&[]), f64::INFINITY);
    }

    #[test]
    fn the_hybrid_evaluation_runs_end_to_end_on_a_toy_task() {
        let toy = Toy::new(12, 4, 2);
        let mut p = toy_policy(4, 2);
        let cfg = TrainConfig {
            iterations: 12,
            samples_per_start: 8,
            ..TrainConfig::default()
        };
        let (_, lab) = train(&toy, &mut p, &cfg, 4, &mut |_| {}).unwrap();
        let scorer = fit_scorer(&toy, &lab, 200, 16, 1).expect("pairs");
        let (margin, gs) = fit_gate(&toy, &p, &scorer, 32, 7);
        assert_eq!(gs.len(), 12);
        let out = evaluate(&toy, &p, Some(&scorer), margin, 32, 9);
        let s = summarise(&out);
        assert_eq!(s.windows, 12);
        // The oracle is at least top-1 and at least the hybrid when it picks a candidate;
        // the hybrid executes exactly what it chose, so its outcome is that window's.
        assert!(s.oracle.1 >= s.top1.1);
        for o in &out {
            match o.choice {
                Choice::Demo => assert_eq!(o.hybrid, o.demo, "{o:?}"),
                Choice::First => assert_eq!(o.hybrid, o.top1, "{o:?}"),
                Choice::Second => {}
            }
            if o.choice != Choice::Demo {
                assert!(!o.hybrid.0 || o.oracle.0, "{o:?}");
                assert!(!o.hybrid.1 || o.oracle.1, "{o:?}");
            }
        }
        let either = out.iter().filter(|o| o.oracle.1 || o.demo.1).count();
        assert!(s.hybrid.1 <= either, "{s:?}");
        // The reported advantage is what the gate compared with the margin.
        for o in &out {
            let a = o.advantage.expect("a scorer gives an advantage");
            assert_eq!(
                o.choice != Choice::Demo,
                a >= margin,
                "{o:?} margin {margin}"
            );
        }
        let plain = evaluate(&toy, &p, None, margin, 32, 9);
        assert!(plain
            .iter()
            .all(|o| o.advantage.is_none() && o.choice == Choice::Demo));
    }
}
