//! PPO's clipped surrogate for one-step episodes (a window is one action; its reward is
//! terminal), with a value baseline and an entropy bonus.
//!
//! For a batch of samples (x_i, Δ_i, log π_old(Δ_i | x_i), r_i) collected with the policy
//! before the update:
//!
//! - **Advantage** Â_i = r_i − V_old(x_i) (one step, so no GAE), then, when
//!   [`PpoConfig::normalise_advantages`], z-scored over the whole batch
//!   ([`normalise_advantages`]: mean 0, population std 1; a batch whose advantages are all
//!   equal gets zeros, so it moves nothing).
//! - **Ratio** ρ_i = exp(log π_φ(Δ_i | x_i) − log π_old(Δ_i | x_i)).
//! - **Objective** (maximised) L = mean_i min(ρ_i Â_i, clip(ρ_i, 1 − ε, 1 + ε) Â_i)
//!   ([`surrogate`]); its derivative in ρ is Â where the unclipped term is the minimum
//!   (always inside [1 − ε, 1 + ε]) and 0 where the clipped one is.
//! - **Loss** (minimised, [`loss_and_grad`]) = −L + c_v · mean_i (V_φ(x_i) − r_i)²
//!   − c_e · H[π_φ] (H: the Gaussian's entropy, [`super::policy::entropy`]).
//! - **Update** ([`Ppo::update`]): `epochs` passes over the batch in shuffled minibatches of
//!   `minibatch` samples; each minibatch's gradient is clipped to global norm
//!   `max_grad_norm` and applied by AdamW (weight decay 0: the residual's scale is the point);
//!   log σ is clamped to its bounds after every step. Everything is seeded by the caller's
//!   [`Rng`].

use super::policy::{entropy, log_prob, log_prob_grad, GaussianPolicy, PolicyParams};
use crate::nn::{AdamW, AdamWConfig, Matrix, MlpCache, Params};
use crate::rng::Rng;

/// PPO's hyper-parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct PpoConfig {
    /// ε of the clipped ratio.
    pub clip_eps: f32,
    /// Passes over each batch.
    pub epochs: usize,
    /// Samples per gradient step.
    pub minibatch: usize,
    /// AdamW's learning rate.
    pub lr: f32,
    /// c_e, the entropy bonus.
    pub entropy_coef: f32,
    /// c_v, the value loss weight.
    pub value_coef: f32,
    pub normalise_advantages: bool,
    /// Global gradient-norm clip per step (∞: none).
    pub max_grad_norm: f32,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            clip_eps: 0.2,
            epochs: 4,
            minibatch: 32,
            lr: 1e-3,
            entropy_coef: 1e-3,
            value_coef: 0.5,
            normalise_advantages: true,
            max_grad_norm: 1.0,
        }
    }
}

impl PpoConfig {
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "clip_eps": self.clip_eps, "epochs": self.epochs, "minibatch": self.minibatch,
            "lr": self.lr, "entropy_coef": self.entropy_coef, "value_coef": self.value_coef,
            "normalise_advantages": self.normalise_advantages,
            "max_grad_norm": self.max_grad_norm,
        })
    }
}

/// One batch of one-step episodes collected with the current policy.
#[derive(Clone, Debug, Default)]
pub struct Rollouts {
    /// Observations (n × obs_dim), raw (the policy normalises them).
    pub obs: Matrix,
    /// Sampled residuals, unclipped (n × H·A).
    pub samples: Matrix,
    /// log π_old of each sample.
    pub log_prob: Vec<f32>,
    /// V_old of each observation.
    pub value: Vec<f32>,
    pub reward: Vec<f32>,
}

impl Rollouts {
    pub fn len(&self) -> usize {
        self.reward.len()
    }
    pub fn is_empty(&self) -> bool {
        self.reward.is_empty()
    }
}

/// z-score advantages in place (population std); all-equal advantages become 0.
pub fn normalise_advantages(adv: &mut [f32]) {
    let n = adv.len();
    if n == 0 {
        return;
    }
    let m = adv.iter().map(|a| *a as f64).sum::<f64>() / n as f64;
    let v = adv.iter().map(|a| (*a as f64 - m).powi(2)).sum::<f64>() / n as f64;
    let s = v.sqrt();
    for a in adv.iter_mut() {
        *a = if s > 1e-8 {
            ((*a as f64 - m) / s) as f32
        } else {
            0.0
        };
    }
}

/// The per-sample clipped surrogate min(ρÂ, clip(ρ, 1−ε, 1+ε)Â) and its derivative in ρ.
pub fn surrogate(ratio: f64, adv: f64, eps: f64) -> (f64, f64) {
    let unclipped = ratio * adv;
    let clipped = ratio.clamp(1.0 - eps, 1.0 + eps) * adv;
    if unclipped <= clipped {
        (unclipped, adv)
    } else {
        (clipped, 0.0)
    }
}

/// What one loss evaluation measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossParts {
    /// The surrogate objective L (maximised).
    pub surrogate: f64,
    pub value_loss: f64,
    pub entropy: f64,
    /// The total loss −L + c_v·value − c_e·entropy.
    pub loss: f64,
    /// mean(log π_old − log π): an estimate of KL(old ‖ new).
    pub approx_kl: f64,
    /// Fraction of samples whose ratio is outside [1 − ε, 1 + ε].
    pub clip_fraction: f64,
}

/// The loss over the samples `idx` of `r` with advantages `adv` (indexed like `r`), adding its
/// gradient into `grads`.
pub fn loss_and_grad(
    policy: &GaussianPolicy,
    r: &Rollouts,
    adv: &[f32],
    idx: &[usize],
    cfg: &PpoConfig,
    grads: &mut PolicyParams,
) -> LossParts {
    let m = idx.len();
    let d = policy.config.dim();
    let od = policy.config.obs_dim;
    let obs = Matrix::from_fn(m, od, |i, j| r.obs.get(idx[i], j));
    let x = policy.normalise(&obs);
    let mut mc = MlpCache::default();
    let mu = policy.params.mean.forward_train(&x, &mut mc).clone();
    let mut vc = MlpCache::default();
    let v = policy.params.value.forward_train(&x, &mut vc).clone();
    let ls = &policy.params.log_std;
    let mut d_mu = Matrix::zeros(m, d);
    let mut d_v = Matrix::zeros(m, 1);
    let mut out = LossParts::default();
    let eps = cfg.clip_eps as f64;
    let inv = 1.0 / m.max(1) as f64;
    for (i, &k) in idx.iter().enumerate() {
        let sample = r.samples.row(k);
        let lp = log_prob(mu.row(i), ls, sample);
        let ratio = (lp - r.log_prob[k] as f64).exp();
        let (s, ds) = surrogate(ratio, adv[k] as f64, eps);
        out.surrogate += s * inv;
        out.approx_kl += (r.log_prob[k] as f64 - lp) * inv;
        if (ratio - 1.0).abs() > eps {
            out.clip_fraction += inv;
        }
        // ∂(−s/m)/∂ log π = −ds·ρ/m.
        let g = -ds * ratio * inv;
        if g != 0.0 {
            log_prob_grad(
                mu.row(i),
                ls,
                sample,
                g,
                d_mu.row_mut(i),
                &mut grads.log_std,
            );
        }
        let e = v.get(i, 0) as f64 - r.reward[k] as f64;
        out.value_loss += e * e * inv;
        d_v.row_mut(i)[0] = (2.0 * cfg.value_coef as f64 * e * inv) as f32;
    }
    out.entropy = entropy(ls);
    for g in &mut grads.log_std {
        *g -= cfg.entropy_coef;
    }
    out.loss = -out.surrogate + cfg.value_coef as f64 * out.value_loss
        - cfg.entropy_coef as f64 * out.entropy;
    policy
        .params
        .mean
        .backward(&mc, &d_mu, &mut grads.mean, None);
    policy
        .params
        .value
        .backward(&vc, &d_v, &mut grads.value, None);
    out
}

/// Statistics of one [`Ppo::update`] (means over its gradient steps).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub steps: usize,
    pub surrogate: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
}

/// The optimiser state of one training run.
#[derive(Clone, Debug)]
pub struct Ppo {
    pub config: PpoConfig,
    opt: AdamW,
}

impl Ppo {
    pub fn new(config: PpoConfig) -> Ppo {
        let opt = AdamW::new(AdamWConfig {
            lr: config.lr,
            weight_decay: 0.0,
            ..AdamWConfig::default()
        });
        Ppo { config, opt }
    }

    /// The advantages of a batch: r − V_old, normalised when configured.
    pub fn advantages(&self, r: &Rollouts) -> Vec<f32> {
        let mut adv: Vec<f32> = r.reward.iter().zip(&r.value).map(|(r, v)| r - v).collect();
        if self.config.normalise_advantages {
            normalise_advantages(&mut adv);
        }
        adv
    }

    /// `epochs` passes of minibatch steps over `r`.
    pub fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        r: &Rollouts,
        rng: &mut Rng,
    ) -> UpdateStats {
        let adv = self.advantages(r);
        let n = r.len();
        let mb = self.config.minibatch.max(1);
        let mut grads = policy.params.zeros_like();
        let mut st = UpdateStats::default();
        let mut order: Vec<usize> = (0..n).collect();
        for _ in 0..self.config.epochs {
            rng.shuffle(&mut order);
            for chunk in order.chunks(mb) {
                grads.zero();
                let p = loss_and_grad(policy, r, &adv, chunk, &self.config, &mut grads);
                clip_grad_norm(&mut grads, self.config.max_grad_norm);
                self.opt.step(&mut policy.params, &grads);
                policy.clamp_log_std();
                st.steps += 1;
                st.surrogate += p.surrogate;
                st.value_loss += p.value_loss;
                st.entropy += p.entropy;
                st.approx_kl += p.approx_kl;
                st.clip_fraction += p.clip_fraction;
            }
        }
        let k = st.steps.max(1) as f64;
        st.surrogate /= k;
        st.value_loss /= k;
        st.entropy /= k;
        st.approx_kl /= k;
        st.clip_fraction /= k;
        st
    }
}

/// Scale `grads` so its global L2 norm is at most `max` (no-op for ∞ or a smaller norm).
pub fn clip_grad_norm(grads: &mut PolicyParams, max: f32) {
    if !max.is_finite() {
        return;
    }
    let n2: f64 = grads
        .named_tensors()
        .iter()
        .flat_map(|t| t.2.iter())
        .map(|g| (*g as f64) * (*g as f64))
        .sum();
    let n = n2.sqrt();
    if n > max as f64 {
        let s = (max as f64 / n) as f32;
        for t in grads.tensors_mut() {
            for g in t.iter_mut() {
                *g *= s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::policy::PolicyConfig;

    #[test]
    fn surrogate_by_hand() {
        // (ratio, Â) → (value, ∂/∂ρ) with ε = 0.2.
        let cases = [
            (1.1, 2.0, 2.2, 2.0),    // inside the clip range: ρÂ
            (1.5, 1.0, 1.2, 0.0),    // Â > 0, ρ above 1+ε: clipped, no gradient
            (0.5, 1.0, 0.5, 1.0),    // Â > 0, ρ below 1−ε: unclipped is smaller
            (0.5, -1.0, -0.8, 0.0),  // Â < 0, ρ below 1−ε: clipped
            (1.5, -1.0, -1.5, -1.0), // Â < 0, ρ above 1+ε: unclipped is smaller
        ];
        for (r, a, v, g) in cases {
            let (sv, sg) = surrogate(r, a, 0.2);
            assert!(
                (sv - v).abs() < 1e-12 && (sg - g).abs() < 1e-12,
                "{r} {a}: {sv} {sg}"
            );
        }
    }

    #[test]
    fn advantage_normalisation() {
        let mut a = vec![1.0, 2.0, 3.0, 4.0];
        normalise_advantages(&mut a);
        let m: f32 = a.iter().sum::<f32>() / 4.0;
        let v: f32 = a.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / 4.0;
        assert!(m.abs() < 1e-6 && (v - 1.0).abs() < 1e-5);
        assert!((a[0] + 1.341_640_8).abs() < 1e-5);
        let mut same = vec![0.7; 5];
        normalise_advantages(&mut same);
        assert!(same.iter().all(|x| *x == 0.0));
        let mut empty: Vec<f32> = vec![];
        normalise_advantages(&mut empty);
    }

    #[test]
    fn gradient_clipping_bounds_the_global_norm() {
        let p = GaussianPolicy::new(cfg(1, 1, 2, vec![]), 0);
        let mut g = p.params.zeros_like();
        g.log_std = vec![3.0, 4.0];
        clip_grad_norm(&mut g, 1.0);
        assert!((g.log_std[0] - 0.6).abs() < 1e-6 && (g.log_std[1] - 0.8).abs() < 1e-6);
        clip_grad_norm(&mut g, f32::INFINITY);
        assert!((g.log_std[1] - 0.8).abs() < 1e-6);
    }

    fn cfg(obs: usize, h: usize, a: usize, hidden: Vec<usize>) -> PolicyConfig {
        PolicyConfig {
            obs_dim: obs,
            horizon: h,
            action_dim: a,
            hidden,
            residual_bound: 1.0,
            init_log_std: 0.0,
            min_log_std: -5.0,
            max_log_std: 1.0,
        }
    }

    fn one_sample(ratio: f64, adv: f32) -> (GaussianPolicy, Rollouts) {
        let p = GaussianPolicy::new(cfg(1, 1, 1, vec![]), 0);
        // μ = 0, σ = 1, Δ = 0.5: log π = −0.125 − ½ log 2π; old log π chosen for `ratio`.
        let lp = log_prob(&[0.0], &[0.0], &[0.5]);
        let r = Rollouts {
            obs: Matrix::from_vec(1, 1, vec![0.0]),
            samples: Matrix::from_vec(1, 1, vec![0.5]),
            log_prob: vec![(lp - ratio.ln()) as f32],
            value: vec![0.0],
            reward: vec![adv],
        };
        (p, r)
    }

    #[test]
    fn clipped_objective_and_gradient_match_a_hand_computed_case() {
        let c = PpoConfig {
            entropy_coef: 0.0,
            value_coef: 0.0,
            normalise_advantages: false,
            ..PpoConfig::default()
        };
        // ρ = 1.1, Â = 1: L = 1.1; ∂L/∂μ = ρÂ(Δ−μ)/σ² = 0.55; ∂L/∂log σ = ρÂ(z² − 1) = −0.825.
        let (p, r) = one_sample(1.1, 1.0);
        let mut g = p.params.zeros_like();
        let parts = loss_and_grad(&p, &r, &[1.0], &[0], &c, &mut g);
        assert!((parts.surrogate - 1.1).abs() < 1e-5, "{parts:?}");
        // The mean is the output layer's bias (no hidden layer): the loss gradient is −∂L/∂μ.
        let db = g.mean.layers[0].bias[0];
        assert!((db + 0.55).abs() < 1e-5, "{db}");
        assert!((g.log_std[0] - 0.825).abs() < 1e-5, "{}", g.log_std[0]);
        // ρ = 1.5 with Â > 0: clipped at 1.2, no gradient.
        let (p, r) = one_sample(1.5, 1.0);
        let mut g = p.params.zeros_like();
        let parts = loss_and_grad(&p, &r, &[1.0], &[0], &c, &mut g);
        assert!((parts.surrogate - 1.2).abs() < 1e-5 && parts.clip_fraction == 1.0);
        assert_eq!(g.mean.layers[0].bias[0], 0.0);
        assert_eq!(g.log_std[0], 0.0);
    }

    #[test]
    fn full_loss_gradient_matches_finite_differences() {
        let mut p = GaussianPolicy::new(cfg(3, 2, 2, vec![5]), 4);
        let mut rng = Rng::new(9);
        // Non-zero last layer so the mean depends on every weight.
        for t in p.params.tensors_mut() {
            for v in t.iter_mut() {
                *v += 0.3 * rng.normal() as f32;
            }
        }
        let n = 6;
        let obs = Matrix::from_fn(n, 3, |_, _| rng.normal() as f32);
        let mu = p.mean(&obs);
        let samples = Matrix::from_fn(n, 4, |i, j| mu.get(i, j) + 0.8 * rng.normal() as f32);
        // Old log-probs near the current ones so some ratios are clipped and some are not.
        let log_prob = (0..n)
            .map(|i| {
                (log_prob(mu.row(i), &p.params.log_std, samples.row(i)) + 0.3 * rng.normal()) as f32
            })
            .collect();
        let r = Rollouts {
            obs,
            samples,
            log_prob,
            value: vec![0.0; n],
            reward: (0..n).map(|i| (i % 2) as f32).collect(),
        };
        let adv: Vec<f32> = (0..n).map(|_| rng.normal() as f32).collect();
        let c = PpoConfig::default();
        let idx: Vec<usize> = (0..n).collect();
        let mut g = p.params.zeros_like();
        loss_and_grad(&p, &r, &adv, &idx, &c, &mut g);
        let analytic: Vec<f32> = g
            .named_tensors()
            .iter()
            .flat_map(|t| t.2.to_vec())
            .collect();
        let eps = 1e-3f32;
        let mut k = 0;
        let total = analytic.len();
        for pos in 0..total {
            let set = |p: &mut GaussianPolicy, d: f32| {
                let mut t = p.params.tensors_mut();
                let mut off = pos;
                for s in t.iter_mut() {
                    if off < s.len() {
                        s[off] += d;
                        return;
                    }
                    off -= s.len();
                }
            };
            let mut q = p.clone();
            set(&mut q, eps);
            let mut z = q.params.zeros_like();
            let lp = loss_and_grad(&q, &r, &adv, &idx, &c, &mut z).loss;
            set(&mut q, -2.0 * eps);
            let lm = loss_and_grad(&q, &r, &adv, &idx, &c, &mut z).loss;
            let num = (lp - lm) / (2.0 * eps as f64);
            // The clip's kinks are measure-zero; skip a parameter whose step crosses one.
            let a = analytic[pos] as f64;
            if (num - a).abs() > 2e-2 * a.abs().max(1e-2) {
                k += 1;
            }
        }
        assert!(
            k == 0,
            "{k} of {total} parameters disagree with finite differences"
        );
    }

    #[test]
    fn finds_the_optimum_of_a_one_step_continuous_bandit() {
        // Reward −‖Δ − a*‖² with a* = (0.4, −0.3): the mean must move to a*.
        let target = [0.4f32, -0.3];
        let mut p = GaussianPolicy::new(
            PolicyConfig {
                init_log_std: -1.0,
                ..cfg(1, 1, 2, vec![16])
            },
            1,
        );
        let mut ppo = Ppo::new(PpoConfig {
            lr: 1e-2,
            minibatch: 32,
            entropy_coef: 0.0,
            ..PpoConfig::default()
        });
        let mut rng = Rng::new(2);
        let n = 64;
        let obs = Matrix::from_vec(n, 1, vec![1.0; n]);
        for _ in 0..120 {
            let mu = p.mean(&obs);
            let value = p.value(&obs);
            let mut samples = Matrix::zeros(n, 2);
            let mut lps = Vec::new();
            let mut rewards = Vec::new();
            for i in 0..n {
                let s = p.sample(mu.row(i), &mut rng);
                lps.push(log_prob(mu.row(i), &p.params.log_std, &s) as f32);
                rewards.push(-((s[0] - target[0]).powi(2) + (s[1] - target[1]).powi(2)));
                samples.row_mut(i).copy_from_slice(&s);
            }
            let r = Rollouts {
                obs: obs.clone(),
                samples,
                log_prob: lps,
                value,
                reward: rewards,
            };
            ppo.update(&mut p, &r, &mut rng);
        }
        let mu = p.mean(&obs);
        let (m0, m1) = (mu.get(0, 0), mu.get(0, 1));
        assert!(
            (m0 - target[0]).abs() < 0.05 && (m1 - target[1]).abs() < 0.05,
            "{m0} {m1}"
        );
        // And the policy narrowed around it.
        assert!(
            p.std().iter().all(|s| *s < (-1.0f32).exp()),
            "{:?}",
            p.std()
        );
    }
}
