//! Statistics for planning tables, and the plan timing.
//!
//! - [`wilson`]: the Wilson score interval of a success rate (z = 1.96 for 95%), which stays
//!   inside [0, 1] and is not degenerate at 0/n or n/n (a rate of 50/50 has the interval
//!   [0.929, 1]).
//! - [`bootstrap_mean`]: a seeded percentile bootstrap interval of a mean (distances).
//!
//! The timing (`cargo test -p evwm-learn --release plan_timing -- --ignored --nocapture`)
//! plans once, 10 iterations of 300 × 5, with a PointMaze-sized model (d = 64 features +
//! 4 proprio, k = 3, frameskip 5 → 10 action values, hidden 256×2 GELU; a 3-member event
//! head over the PointMaze schema) scored by the compiled PointMaze verifier, and reports the
//! wall time and the share spent in the verifier's score terms.

use crate::rng::Rng;

/// Wilson's 95% interval of `k` successes out of `n` (`(0, 1)` when `n = 0`).
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    wilson_z(k, n, 1.959_963_984_540_054)
}

pub fn wilson_z(k: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let den = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / den;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / den;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The mean of `xs` and its 95% percentile bootstrap interval (`resamples` draws, seeded).
/// Non-finite values are left out; empty input gives NaNs.
pub fn bootstrap_mean(xs: &[f64], resamples: usize, seed: u64) -> (f64, f64, f64) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let mut rng = Rng::new(seed);
    let mut means: Vec<f64> = (0..resamples.max(1))
        .map(|_| (0..n).map(|_| v[rng.below(n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| means[((p * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    (mean, q(0.025), q(0.975))
}

/// Mean and sample standard deviation (the seed-to-seed spread).
pub fn mean_std(xs: &[f64]) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let s = if xs.len() > 1 {
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{Dynamics, DynamicsConfig};
    use crate::heads::{Channel, EventHead, EventHeadConfig, InputBlock};
    use crate::nn::Activation;
    use crate::plan::cem::{plan, CemConfig};
    use crate::plan::model::ModelWorld;
    use crate::plan::objective::{FeatureGoal, Objective, ObjectiveKind};
    use evwm_verify::{Group, Profile, Verifier};
    use std::time::Instant;

    const POINTMAZE: &str = include_str!("../../../../specs/navigation/pointmaze_umaze.bddl");

    #[test]
    fn wilson_matches_known_values() {
        // 50/50 → [0.9287, 1]; 45/50 → [0.7864, 0.9565]; 0/10 → [0, 0.2775]
        let (lo, hi) = wilson(50, 50);
        assert!((lo - 0.92865).abs() < 1e-4 && hi == 1.0);
        let (lo, hi) = wilson(45, 50);
        assert!(
            (lo - 0.78641).abs() < 1e-4 && (hi - 0.95652).abs() < 1e-4,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 10);
        assert!(lo == 0.0 && (hi - 0.27753).abs() < 1e-4);
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    #[test]
    fn bootstrap_brackets_the_mean_and_repeats() {
        let xs: Vec<f64> = (0..100).map(|i| (i % 10) as f64).collect();
        let (m, lo, hi) = bootstrap_mean(&xs, 2000, 1);
        assert!((m - 4.5).abs() < 1e-12 && lo < m && m < hi);
        assert!(hi - lo < 1.5 && hi - lo > 0.5);
        assert_eq!(bootstrap_mean(&xs, 2000, 1), (m, lo, hi));
        assert!(bootstrap_mean(&[], 10, 1).0.is_nan());
    }

    /// A PointMaze-sized model with random weights: the timing does not depend on the weights.
    pub(crate) fn pointmaze_sized(v: &Verifier) -> (Dynamics, EventHead) {
        let cfg = DynamicsConfig {
            latent_dim: 64,
            proprio_dim: 4,
            action_dim: 10,
            frameskip: 5,
            history: 3,
            hidden: vec![256, 256],
            activation: Activation::Gelu,
            layer_norm: false,
        };
        let dy = Dynamics::new(cfg, 1);
        let channels = v
            .schema()
            .channels
            .iter()
            .filter(|c| c.group != Group::U)
            .map(|c| match c.group {
                Group::B | Group::S => Channel::binary(&c.name),
                _ => Channel::continuous(&c.name),
            })
            .collect();
        let head = EventHead::new(
            EventHeadConfig {
                channels,
                inputs: vec![
                    InputBlock::new("terminal", 68),
                    InputBlock::new("current", 68),
                ],
                hidden: vec![128, 128],
                activation: Activation::Gelu,
                layer_norm: false,
                ensemble: 3,
                smooth_l1_beta: 1.0,
            },
            2,
        );
        (dy, head)
    }

    #[test]
    #[ignore = "timing; run with --release --ignored --nocapture"]
    fn plan_timing() {
        let v = Verifier::from_spec(POINTMAZE, Profile::Libero).unwrap();
        let (dy, head) = pointmaze_sized(&v);
        let names: Vec<String> = v.schema().channels.iter().map(|c| c.name.clone()).collect();
        for threads in [1usize, 2] {
            crate::nn::set_threads(threads);
            let mut times = Vec::new();
            let mut shares = Vec::new();
            let mut parts = Vec::new();
            for rep in 0..11 {
                let mut w = ModelWorld::new(&dy, Some(&head), &names, &[]).unwrap();
                w.history = vec![0.1; 3 * 68];
                let goal = FeatureGoal {
                    state: vec![0.3; 68],
                    latent_dim: 64,
                    alpha: 0.0,
                    proprio_scale: vec![],
                };
                let mut obj =
                    Objective::new(ObjectiveKind::EvWm { w_f: 10.0 }, Some(goal), Some(&v))
                        .unwrap();
                let t = Instant::now();
                let p = plan(
                    &mut w,
                    &mut obj,
                    &CemConfig {
                        seed: rep,
                        ..Default::default()
                    },
                    None,
                );
                let el = t.elapsed().as_secs_f64();
                assert_eq!(p.evaluated, 3001);
                times.push(el);
                shares.push(obj.scoring_time.as_secs_f64() / el);
                parts.push((
                    w.rollout_time.as_secs_f64() / el,
                    w.head_time.as_secs_f64() / el,
                ));
            }
            times.sort_by(|a, b| a.total_cmp(b));
            shares.sort_by(|a, b| a.total_cmp(b));
            println!(
                "plan 10 × 300 × 5, {threads} thread(s): median {:.4} s (min {:.4}, max {:.4}); \
                 verifier scoring {:.1}% of plan time (rollout {:.0}%, event heads {:.0}%)",
                times[5],
                times[0],
                times[10],
                100.0 * shares[5],
                100.0 * parts.iter().map(|p| p.0).sum::<f64>() / 11.0,
                100.0 * parts.iter().map(|p| p.1).sum::<f64>() / 11.0
            );
        }
    }
}
