//! The residual policy π_φ(Δ | x): a diagonal Gaussian over one residual for a whole H × A
//! action window, with a state-independent log standard deviation, and a value baseline V(x).
//!
//! - **Input** x: the caller's observation vector (for the tabletop: the start frame's
//!   poses, the proprioception and the goal site, [`crate::rl::windows`]), z-scored with
//!   statistics stored in the policy (fitted on the training start states).
//! - **Mean** μ(x) = MLP(x) ∈ ℝ^{H·A}. The last layer starts at zero, so the untrained policy's
//!   mean is the demonstration itself (Δ = 0).
//! - **Standard deviation** σ = exp(log σ), one learned log σ per component, kept in
//!   [`PolicyConfig::min_log_std`, `max_log_std`] after every update.
//! - **Bounded residual**: a sample Δ ~ N(μ, σ²) is stored unclipped (its log-probability is
//!   the Gaussian's); what is executed is `clip(Δ, −b, b)` added to the demonstration and the
//!   sum clipped to the action box [−1, 1] ([`clip_residual`], [`apply_residual`]).
//! - **Value** V(x) = MLP(x) ∈ ℝ, the baseline of the advantage r − V(x).
//!
//! log π(Δ) = Σ_i [−½((Δ_i − μ_i)/σ_i)² − log σ_i − ½ log 2π]; its gradients are
//! ∂/∂μ_i = (Δ_i − μ_i)/σ_i² and ∂/∂log σ_i = ((Δ_i − μ_i)/σ_i)² − 1. The entropy is
//! Σ_i (log σ_i + ½ log 2πe), with ∂/∂log σ_i = 1 (checked by finite differences below).

use crate::nn::{prefixed, Activation, Matrix, Mlp, MlpConfig, Params};
use crate::rng::Rng;

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

/// The policy's shape and bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyConfig {
    /// Length of the observation vector x.
    pub obs_dim: usize,
    /// Window length H (steps).
    pub horizon: usize,
    /// Action size A.
    pub action_dim: usize,
    /// Hidden widths of the mean and value MLPs.
    pub hidden: Vec<usize>,
    /// The residual bound b: executed residuals are clipped to [−b, b] per component.
    pub residual_bound: f32,
    /// log σ at initialisation.
    pub init_log_std: f32,
    pub min_log_std: f32,
    pub max_log_std: f32,
}

impl PolicyConfig {
    /// H·A, the length of one residual.
    pub fn dim(&self) -> usize {
        self.horizon * self.action_dim
    }
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "obs_dim": self.obs_dim, "horizon": self.horizon, "action_dim": self.action_dim,
            "hidden": self.hidden, "residual_bound": self.residual_bound,
            "init_log_std": self.init_log_std, "min_log_std": self.min_log_std,
            "max_log_std": self.max_log_std,
        })
    }
    pub fn from_json(v: &serde_json::Value) -> Result<PolicyConfig, String> {
        let u = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_u64())
                .map(|x| x as usize)
                .ok_or_else(|| format!("policy: `{k}` missing or not a whole number"))
        };
        let f = |k: &str| {
            v.get(k)
                .and_then(|x| x.as_f64())
                .map(|x| x as f32)
                .ok_or_else(|| format!("policy: `{k}` missing or not a number"))
        };
        let hidden = v
            .get("hidden")
            .and_then(|h| h.as_array())
            .ok_or("policy: `hidden` missing")?
            .iter()
            .map(|x| {
                x.as_u64()
                    .map(|x| x as usize)
                    .ok_or("policy: `hidden` holds a non-number")
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(PolicyConfig {
            obs_dim: u("obs_dim")?,
            horizon: u("horizon")?,
            action_dim: u("action_dim")?,
            hidden,
            residual_bound: f("residual_bound")?,
            init_log_std: f("init_log_std")?,
            min_log_std: f("min_log_std")?,
            max_log_std: f("max_log_std")?,
        })
    }
}

/// The trainable parameters: mean MLP, log σ, value MLP (one [`Params`] for one optimiser).
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyParams {
    pub mean: Mlp,
    /// `[H·A]`.
    pub log_std: Vec<f32>,
    pub value: Mlp,
}

impl PolicyParams {
    pub fn zeros_like(&self) -> PolicyParams {
        PolicyParams {
            mean: self.mean.zeros_like(),
            log_std: vec![0.0; self.log_std.len()],
            value: self.value.zeros_like(),
        }
    }
}

impl Params for PolicyParams {
    fn named_tensors(&self) -> Vec<(String, Vec<usize>, &[f32])> {
        let mut out = prefixed("mean", self.mean.named_tensors());
        out.push((
            "log_std".into(),
            vec![self.log_std.len()],
            &self.log_std[..],
        ));
        out.extend(prefixed("value", self.value.named_tensors()));
        out
    }
    fn tensors_mut(&mut self) -> Vec<&mut [f32]> {
        let mut out = self.mean.tensors_mut();
        out.push(&mut self.log_std[..]);
        out.extend(self.value.tensors_mut());
        out
    }
}

/// The policy: configuration, input statistics and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianPolicy {
    pub config: PolicyConfig,
    /// z-score statistics of x (`obs_dim` each; std floored at 1e-6).
    pub obs_mean: Vec<f32>,
    pub obs_std: Vec<f32>,
    pub params: PolicyParams,
}

impl GaussianPolicy {
    /// A fresh policy: mean MLP with a zero last layer (μ = 0), log σ = `init_log_std`,
    /// identity input statistics.
    pub fn new(config: PolicyConfig, seed: u64) -> GaussianPolicy {
        let mut rng = Rng::new(seed);
        let mlp = |out: usize, rng: &mut Rng| {
            Mlp::new(
                MlpConfig {
                    input: config.obs_dim,
                    hidden: config.hidden.clone(),
                    output: out,
                    activation: Activation::Tanh,
                    layer_norm: false,
                },
                rng,
            )
        };
        let mut mean = mlp(config.dim(), &mut rng);
        if let Some(last) = mean.layers.last_mut() {
            last.weight.fill(0.0);
            last.bias.fill(0.0);
        }
        let value = mlp(1, &mut rng);
        GaussianPolicy {
            obs_mean: vec![0.0; config.obs_dim],
            obs_std: vec![1.0; config.obs_dim],
            params: PolicyParams {
                mean,
                log_std: vec![config.init_log_std; config.dim()],
                value,
            },
            config,
        }
    }

    /// Fit the input statistics on observations (rows).
    pub fn fit_statistics(&mut self, obs: &Matrix) {
        let (n, d) = obs.shape();
        assert_eq!(d, self.config.obs_dim);
        for j in 0..d {
            let m = (0..n).map(|i| obs.get(i, j) as f64).sum::<f64>() / n.max(1) as f64;
            let v = (0..n)
                .map(|i| (obs.get(i, j) as f64 - m).powi(2))
                .sum::<f64>()
                / n.max(1) as f64;
            self.obs_mean[j] = m as f32;
            self.obs_std[j] = (v.sqrt() as f32).max(1e-6);
        }
    }

    /// z-scored inputs.
    pub fn normalise(&self, obs: &Matrix) -> Matrix {
        let (n, d) = obs.shape();
        Matrix::from_fn(n, d, |i, j| {
            (obs.get(i, j) - self.obs_mean[j]) / self.obs_std[j]
        })
    }

    /// μ(x) per row (n × H·A).
    pub fn mean(&self, obs: &Matrix) -> Matrix {
        self.params.mean.forward(&self.normalise(obs))
    }

    /// V(x) per row.
    pub fn value(&self, obs: &Matrix) -> Vec<f32> {
        self.params.value.forward(&self.normalise(obs)).into_vec()
    }

    pub fn std(&self) -> Vec<f32> {
        self.params.log_std.iter().map(|l| l.exp()).collect()
    }

    /// One sample Δ = μ + σ·ε (unclipped) for the mean `mu` of one row.
    pub fn sample(&self, mu: &[f32], rng: &mut Rng) -> Vec<f32> {
        mu.iter()
            .zip(&self.params.log_std)
            .map(|(m, l)| m + l.exp() * rng.normal() as f32)
            .collect()
    }

    /// Keep log σ inside its bounds.
    pub fn clamp_log_std(&mut self) {
        let (lo, hi) = (self.config.min_log_std, self.config.max_log_std);
        for l in &mut self.params.log_std {
            *l = l.clamp(lo, hi);
        }
    }
}

/// log N(x; μ, σ²) summed over components.
pub fn log_prob(mu: &[f32], log_std: &[f32], x: &[f32]) -> f64 {
    let mut s = 0.0;
    for i in 0..mu.len() {
        let z = (x[i] as f64 - mu[i] as f64) / (log_std[i] as f64).exp();
        s += -0.5 * z * z - log_std[i] as f64 - 0.5 * LOG_2PI;
    }
    s
}

/// ∂ log π / ∂μ and ∂ log π / ∂ log σ, added into `d_mu` and `d_log_std` times `scale`.
pub fn log_prob_grad(
    mu: &[f32],
    log_std: &[f32],
    x: &[f32],
    scale: f64,
    d_mu: &mut [f32],
    d_log_std: &mut [f32],
) {
    for i in 0..mu.len() {
        let s = (log_std[i] as f64).exp();
        let z = (x[i] as f64 - mu[i] as f64) / s;
        d_mu[i] += (scale * z / s) as f32;
        d_log_std[i] += (scale * (z * z - 1.0)) as f32;
    }
}

/// The Gaussian's entropy Σ (log σ + ½ log 2πe); its gradient w.r.t. each log σ is 1.
pub fn entropy(log_std: &[f32]) -> f64 {
    log_std
        .iter()
        .map(|l| *l as f64 + 0.5 * (LOG_2PI + 1.0))
        .sum()
}

/// Clip a residual to [−b, b]; non-finite components become 0.
pub fn clip_residual(delta: &[f32], bound: f32) -> Vec<f32> {
    delta
        .iter()
        .map(|d| {
            if d.is_finite() {
                d.clamp(-bound, bound)
            } else {
                0.0
            }
        })
        .collect()
}

/// The executed window: demonstration + clipped residual, clipped to the action box [−1, 1].
pub fn apply_residual(demo: &[f64], delta: &[f32], bound: f32) -> Vec<f64> {
    demo.iter()
        .zip(clip_residual(delta, bound))
        .map(|(a, d)| (a + d as f64).clamp(-1.0, 1.0))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fd(f: impl Fn(f32) -> f64, x: f32) -> f64 {
        let e = 1e-3f32;
        (f(x + e) - f(x - e)) / (2.0 * e as f64)
    }

    #[test]
    fn log_prob_matches_the_closed_form_and_its_gradients_finite_differences() {
        let mu = [0.3f32, -0.7, 1.2];
        let ls = [-0.5f32, 0.1, 0.4];
        let x = [0.1f32, -0.2, 2.0];
        // One component by hand: N(0.1; 0.3, e^{-1}).
        let s0 = (-0.5f64).exp();
        let z0 = (0.1f64 - 0.3) / s0;
        let lp0 = -0.5 * z0 * z0 + 0.5 - 0.5 * LOG_2PI;
        assert!((log_prob(&mu[..1], &ls[..1], &x[..1]) - lp0).abs() < 1e-6);
        let mut dm = [0f32; 3];
        let mut dl = [0f32; 3];
        log_prob_grad(&mu, &ls, &x, 1.0, &mut dm, &mut dl);
        for i in 0..3 {
            let gm = fd(
                |v| {
                    let mut m = mu;
                    m[i] = v;
                    log_prob(&m, &ls, &x)
                },
                mu[i],
            );
            let gl = fd(
                |v| {
                    let mut l = ls;
                    l[i] = v;
                    log_prob(&mu, &l, &x)
                },
                ls[i],
            );
            assert!(
                (gm - dm[i] as f64).abs() < 1e-3 * gm.abs().max(1.0),
                "dμ[{i}] {gm} vs {}",
                dm[i]
            );
            assert!(
                (gl - dl[i] as f64).abs() < 1e-3 * gl.abs().max(1.0),
                "dlogσ[{i}] {gl} vs {}",
                dl[i]
            );
        }
    }

    #[test]
    fn entropy_gradient_is_one_per_log_std_and_does_not_depend_on_the_mean() {
        let ls = [-1.0f32, 0.0, 0.5];
        for i in 0..3 {
            let g = fd(
                |v| {
                    let mut l = ls;
                    l[i] = v;
                    entropy(&l)
                },
                ls[i],
            );
            assert!((g - 1.0).abs() < 1e-3, "{g}");
        }
        // Unit Gaussian: ½ log 2πe ≈ 1.4189 per component.
        assert!((entropy(&[0.0]) - 1.418_938_5).abs() < 1e-6);
    }

    #[test]
    fn residuals_are_clipped_to_the_bound_and_the_action_box() {
        assert_eq!(
            clip_residual(&[0.5, -0.9, f32::NAN, 0.1], 0.3),
            vec![0.3, -0.3, 0.0, 0.1]
        );
        let a = apply_residual(&[0.9, -0.9, 0.0], &[0.3, -0.3, f32::INFINITY], 0.5);
        assert_eq!(a, vec![1.0, -1.0, 0.0]);
    }

    #[test]
    fn a_new_policy_proposes_the_demonstration_and_config_round_trips() {
        let cfg = PolicyConfig {
            obs_dim: 4,
            horizon: 3,
            action_dim: 2,
            hidden: vec![8],
            residual_bound: 0.3,
            init_log_std: -2.0,
            min_log_std: -5.0,
            max_log_std: 0.0,
        };
        let p = GaussianPolicy::new(cfg.clone(), 1);
        let mu = p.mean(&Matrix::from_fn(2, 4, |i, j| (i + j) as f32));
        assert!(mu.data().iter().all(|v| *v == 0.0));
        assert_eq!(PolicyConfig::from_json(&cfg.to_json()).unwrap(), cfg);
    }
}
