//! The cross-entropy method over action sequences, as DINO-WM's `CEMPlanner` runs it.
//!
//! Each iteration draws `samples` sequences `a = μ + σ ⊙ ε`, `ε ~ N(0, I)`, of `horizon`
//! model steps in normalised action units, with sample 0 replaced by `μ` itself
//! (`mean_sample`); evaluates them through a [`PlanWorld`] and an [`Objective`]; keeps the
//! `elites` lowest costs (ties by sample index, so the order is total and the run
//! deterministic); and refits `μ` and `σ` to the elites' mean and standard deviation (the
//! unbiased estimate, as `torch.std`; floored at `min_sigma`). The plan is the final `μ`
//! (DINO-WM returns `mu`), or with [`Select::Best`] the lowest-cost sample seen.
//!
//! All randomness comes from [`CemConfig::seed`]: the same world, objective and seed give the
//! same plan, bit for bit.
//!
//! **Archive validation** ([`Archive`]): the best `keep` candidates of each of the first
//! `early` iterations are kept; at the end they and the final `μ` are evaluated once more by a
//! validator — the same world and objective (*model* validation, deployable: it needs nothing
//! but the model) or a world that reads the true simulator (*simulator* validation, an
//! oracle: not deployable) — and the one with the lowest validated cost is the plan.

use super::objective::Objective;
use super::{Evaluation, PlanWorld};
use crate::rng::Rng;

#[derive(Clone, Debug, PartialEq)]
pub struct CemConfig {
    pub samples: usize,
    pub elites: usize,
    pub iterations: usize,
    /// Model steps per sequence.
    pub horizon: usize,
    /// σ₀ of a zero initialisation (normalised action units).
    pub sigma0: f32,
    /// Replace sample 0 by μ (DINO-WM: "make the first one mu itself").
    pub mean_sample: bool,
    /// Lower bound of σ after a refit (0: none, DINO-WM's).
    pub min_sigma: f32,
    /// Clip samples to ±`clip` normalised units (None: DINO-WM's, no clipping).
    pub clip: Option<f32>,
    pub select: Select,
    pub seed: u64,
}

impl Default for CemConfig {
    fn default() -> Self {
        CemConfig {
            samples: 300,
            elites: 30,
            iterations: 10,
            horizon: 5,
            sigma0: 1.0,
            mean_sample: true,
            min_sigma: 0.0,
            clip: None,
            select: Select::Mean,
            seed: 0,
        }
    }
}

/// Which sequence a CEM run returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Select {
    /// The final mean μ (DINO-WM).
    Mean,
    /// The lowest-cost sample of any iteration.
    Best,
}

/// Where the search starts.
#[derive(Clone, Debug, PartialEq)]
pub struct Init {
    /// `horizon × A`.
    pub mean: Vec<f32>,
    /// `horizon × A`.
    pub sigma: Vec<f32>,
}

impl Init {
    /// μ₀ = 0, σ₀ everywhere.
    pub fn zero(horizon: usize, action_dim: usize, sigma0: f32) -> Init {
        Init {
            mean: vec![0.0; horizon * action_dim],
            sigma: vec![sigma0; horizon * action_dim],
        }
    }
    /// μ₀ = `actions` (a retrieved or demonstrated sequence), σ₀ = `sigma0`: with a small
    /// σ₀, the paper's "conservative" CEM, a local search around the prior.
    pub fn around(actions: &[f32], sigma0: f32) -> Init {
        Init {
            mean: actions.to_vec(),
            sigma: vec![sigma0; actions.len()],
        }
    }
}

/// Archive validation's settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Archive {
    /// Archive the candidates of iterations `0..early`.
    pub early: usize,
    /// Keep at most this many, lowest cost first.
    pub keep: usize,
}

/// What one iteration did.
#[derive(Clone, Debug, PartialEq)]
pub struct IterStats {
    pub best_cost: f64,
    pub elite_mean_cost: f64,
    pub mean_sigma: f32,
}

/// A CEM result.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// `horizon × A` normalised actions.
    pub actions: Vec<f32>,
    /// The objective's cost of `actions`, when it was evaluated (the final μ is evaluated
    /// once more after the last refit; an archive run has the validated cost).
    pub cost: f64,
    /// The lowest cost of any sample.
    pub best_cost: f64,
    pub iterations: Vec<IterStats>,
    /// Candidates evaluated in all (the sampling budget used).
    pub evaluated: usize,
    /// With an archive: which candidate won validation (`None`: the final μ).
    pub archive_pick: Option<usize>,
}

/// Sorts indices by cost, lowest first; NaN last; ties by index.
pub fn argsort(costs: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..costs.len()).collect();
    idx.sort_by(|&a, &b| {
        let (x, y) = (costs[a], costs[b]);
        x.partial_cmp(&y)
            .unwrap_or_else(|| x.is_nan().cmp(&y.is_nan()))
            .then(a.cmp(&b))
    });
    idx
}

/// Runs CEM from `init` (`None`: μ₀ = 0, σ₀ = `sigma0`).
pub fn plan(
    world: &mut dyn PlanWorld,
    objective: &mut Objective,
    cfg: &CemConfig,
    init: Option<&Init>,
) -> Plan {
    plan_with_archive(world, objective, cfg, init, None, None)
}

/// [`plan`] with archive validation: `archive` keeps early candidates; `validator` (None:
/// `world` and `objective` again, model validation) re-ranks them with the final μ.
pub fn plan_with_archive(
    world: &mut dyn PlanWorld,
    objective: &mut Objective,
    cfg: &CemConfig,
    init: Option<&Init>,
    archive: Option<Archive>,
    mut validator: Option<(&mut dyn PlanWorld, &mut Objective)>,
) -> Plan {
    let a = world.action_dim();
    let h = cfg.horizon;
    let n = h * a;
    let b = cfg.samples.max(1);
    let k = cfg.elites.clamp(1, b);
    let zero = Init::zero(h, a, cfg.sigma0);
    let init = init.unwrap_or(&zero);
    assert_eq!(
        init.mean.len(),
        n,
        "cem: init mean must be horizon × action_dim"
    );
    assert_eq!(
        init.sigma.len(),
        n,
        "cem: init sigma must be horizon × action_dim"
    );
    let mut mu = init.mean.clone();
    let mut sigma = init.sigma.clone();
    let mut rng = Rng::new(cfg.seed);
    let mut actions = vec![0f32; b * n];
    let mut eval = Evaluation::default();
    let mut costs = Vec::with_capacity(b);
    let mut stats = Vec::with_capacity(cfg.iterations);
    let mut best = (f64::INFINITY, mu.clone());
    let mut kept: Vec<(f64, Vec<f32>)> = Vec::new();
    let mut evaluated = 0usize;
    let mut noise = vec![0f32; n];
    for it in 0..cfg.iterations {
        for i in 0..b {
            let row = &mut actions[i * n..(i + 1) * n];
            if i == 0 && cfg.mean_sample {
                row.copy_from_slice(&mu);
            } else {
                rng.fill_normal(&mut noise, 1.0);
                for j in 0..n {
                    row[j] = mu[j] + sigma[j] * noise[j];
                }
            }
            if let Some(c) = cfg.clip {
                for v in row.iter_mut() {
                    *v = v.clamp(-c, c);
                }
            }
        }
        world.evaluate(&actions, b, h, &mut eval);
        objective.costs(&eval, &mut costs);
        evaluated += b;
        let order = argsort(&costs);
        let elites = &order[..k];
        if costs[order[0]] < best.0 {
            best = (
                costs[order[0]],
                actions[order[0] * n..(order[0] + 1) * n].to_vec(),
            );
        }
        if let Some(ar) = archive {
            if it < ar.early {
                for &e in order.iter().take(ar.keep) {
                    kept.push((costs[e], actions[e * n..(e + 1) * n].to_vec()));
                }
                kept.sort_by(|x, y| x.0.total_cmp(&y.0));
                kept.truncate(ar.keep);
            }
        }
        // refit: elite mean and unbiased std
        for j in 0..n {
            let m = elites
                .iter()
                .map(|&e| actions[e * n + j] as f64)
                .sum::<f64>()
                / k as f64;
            let var = if k > 1 {
                elites
                    .iter()
                    .map(|&e| (actions[e * n + j] as f64 - m).powi(2))
                    .sum::<f64>()
                    / (k - 1) as f64
            } else {
                0.0
            };
            mu[j] = m as f32;
            sigma[j] = (var.sqrt() as f32).max(cfg.min_sigma);
        }
        stats.push(IterStats {
            best_cost: costs[order[0]],
            elite_mean_cost: elites.iter().map(|&e| costs[e]).sum::<f64>() / k as f64,
            mean_sigma: sigma.iter().sum::<f32>() / n.max(1) as f32,
        });
    }
    let chosen = match cfg.select {
        Select::Mean => mu.clone(),
        Select::Best => best.1.clone(),
    };
    // the chosen sequence and, with an archive, the archived candidates: one more evaluation
    let mut cands = vec![chosen];
    cands.extend(kept.into_iter().map(|(_, c)| c));
    let flat: Vec<f32> = cands.concat();
    let vcosts = match validator.as_mut() {
        Some((w, o)) => {
            let mut ev = Evaluation::default();
            w.evaluate(&flat, cands.len(), h, &mut ev);
            let mut c = Vec::new();
            o.costs(&ev, &mut c);
            c
        }
        None => {
            world.evaluate(&flat, cands.len(), h, &mut eval);
            let mut c = Vec::new();
            objective.costs(&eval, &mut c);
            c
        }
    };
    evaluated += cands.len();
    let pick = if archive.is_some() {
        argsort(&vcosts)[0]
    } else {
        0
    };
    Plan {
        actions: cands[pick].clone(),
        cost: vcosts[pick],
        best_cost: best.0.min(vcosts[0]),
        iterations: stats,
        evaluated,
        archive_pick: (pick > 0).then(|| pick - 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::objective::{FeatureGoal, ObjectiveKind};

    /// A "world" whose terminal state is the action sequence itself: the feature cost is then
    /// a quadratic in the actions with its minimum at the goal.
    pub(crate) struct Identity {
        pub a: usize,
        pub calls: usize,
    }

    impl PlanWorld for Identity {
        fn action_dim(&self) -> usize {
            self.a
        }
        fn evaluate(&mut self, actions: &[f32], b: usize, h: usize, out: &mut Evaluation) {
            self.calls += 1;
            out.lanes = b;
            out.state_dim = h * self.a;
            out.terminal.clear();
            out.terminal.extend_from_slice(actions);
            out.events = Default::default();
        }
    }

    fn quadratic(target: &[f32]) -> Objective<'static> {
        Objective::new(
            ObjectiveKind::Feature,
            Some(FeatureGoal {
                state: target.to_vec(),
                latent_dim: target.len(),
                alpha: 0.0,
                proprio_scale: vec![],
            }),
            None,
        )
        .unwrap()
    }

    #[test]
    fn converges_to_the_minimum_of_a_quadratic() {
        let target: Vec<f32> = (0..10).map(|i| 0.7 * ((i as f32) * 0.9).sin()).collect();
        let mut w = Identity { a: 2, calls: 0 };
        let mut obj = quadratic(&target);
        let cfg = CemConfig {
            iterations: 20,
            seed: 7,
            ..CemConfig::default()
        };
        let p = plan(&mut w, &mut obj, &cfg, None);
        let err = p
            .actions
            .iter()
            .zip(&target)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(err < 0.02, "max error {err}");
        assert!(p.cost < 1e-4, "cost {}", p.cost);
        // costs fall: the elite mean of the last iteration is far below the first's
        assert!(p.iterations[19].elite_mean_cost < 0.01 * p.iterations[0].elite_mean_cost);
        assert_eq!(p.evaluated, 20 * 300 + 1);
        assert_eq!(w.calls, 21);
    }

    #[test]
    fn seeded_runs_repeat_exactly_and_seeds_differ() {
        let target = vec![0.3f32; 10];
        let run = |seed| {
            let mut w = Identity { a: 2, calls: 0 };
            let mut obj = quadratic(&target);
            plan(
                &mut w,
                &mut obj,
                &CemConfig {
                    seed,
                    ..CemConfig::default()
                },
                None,
            )
        };
        let (a, b, c) = (run(3), run(3), run(4));
        assert_eq!(a, b);
        assert_ne!(a.actions, c.actions);
    }

    #[test]
    fn the_mean_is_sample_zero_so_a_perfect_init_is_kept() {
        let target = vec![0.5f32, -0.25, 0.0, 1.0];
        let mut w = Identity { a: 2, calls: 0 };
        let mut obj = quadratic(&target);
        let cfg = CemConfig {
            horizon: 2,
            iterations: 1,
            select: Select::Best,
            ..CemConfig::default()
        };
        let p = plan(&mut w, &mut obj, &cfg, Some(&Init::around(&target, 1.0)));
        assert_eq!(p.best_cost, 0.0);
        assert_eq!(p.actions, target);
    }

    #[test]
    fn archive_validation_picks_the_lowest_validated_cost() {
        // A validator that disagrees with the planning objective: the validated target is
        // the origin, so among the archive the candidate nearest 0 wins, not the final μ.
        let target = vec![1.0f32; 4];
        let mut w = Identity { a: 2, calls: 0 };
        let mut obj = quadratic(&target);
        let mut vw = Identity { a: 2, calls: 0 };
        let mut vobj = quadratic(&[0.0; 4]);
        let cfg = CemConfig {
            horizon: 2,
            iterations: 8,
            seed: 1,
            ..CemConfig::default()
        };
        let p = plan_with_archive(
            &mut w,
            &mut obj,
            &cfg,
            None,
            Some(Archive { early: 2, keep: 50 }),
            Some((&mut vw, &mut vobj)),
        );
        assert_eq!(vw.calls, 1);
        let norm = |x: &[f32]| x.iter().map(|v| v * v).sum::<f32>();
        assert!(p.archive_pick.is_some());
        assert!(norm(&p.actions) < norm(&[1.0; 4]));
        // model validation with the planning objective keeps the converged μ
        let mut w2 = Identity { a: 2, calls: 0 };
        let mut obj2 = quadratic(&target);
        let p2 = plan_with_archive(
            &mut w2,
            &mut obj2,
            &cfg,
            None,
            Some(Archive { early: 2, keep: 50 }),
            None,
        );
        assert!(p2.cost <= p2.iterations[1].best_cost);
    }

    #[test]
    fn argsort_is_total() {
        assert_eq!(
            argsort(&[2.0, f64::NAN, 1.0, 1.0, f64::INFINITY]),
            vec![2, 3, 0, 4, 1]
        );
    }
}
