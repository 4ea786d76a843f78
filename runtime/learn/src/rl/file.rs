//! The proposer file: the policy, the deployment scorer and the gate's margin in one
//! safetensors file (format `evwm.ppo-proposer/1`).
//!
//! Tensors: `policy.mean.*`, `policy.log_std`, `policy.value.*`, `policy.obs_mean`,
//! `policy.obs_std`, and `scorer.*` when a scorer was fitted. The `__metadata__` key `"evwm"`
//! holds `{"format", "binding": {"problem", "spec_hash", "action_dim", "horizon",
//! "obs_dim"}, "policy": config, "margin" (null: +∞, always the demonstration), "scorer":
//! description or null, "info": the caller's JSON (training configuration, curve, timings)}`.
//!
//! [`Proposer::load_for`] refuses a file bound to another spec, action size, horizon or
//! observation size, naming every field that differs.

use super::policy::{GaussianPolicy, PolicyConfig};
use crate::heads::RankedScorer;
use crate::store::{Component, ModelFileError, ParamSet};
use std::path::Path;

pub const FORMAT: &str = "evwm.ppo-proposer/1";

/// What a proposer is bound to.
#[derive(Clone, Debug, PartialEq)]
pub struct Binding {
    pub problem: String,
    /// FNV-1a of the spec's text, hex.
    pub spec_hash: String,
    pub action_dim: usize,
    pub horizon: usize,
    pub obs_dim: usize,
}

impl Binding {
    pub fn new(
        problem: &str,
        spec_text: &str,
        action_dim: usize,
        horizon: usize,
        obs_dim: usize,
    ) -> Binding {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in spec_text.bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        Binding {
            problem: problem.into(),
            spec_hash: format!("{h:016x}"),
            action_dim,
            horizon,
            obs_dim,
        }
    }
    fn to_json(&self) -> serde_json::Value {
        serde_json::json!({"problem": self.problem, "spec_hash": self.spec_hash,
            "action_dim": self.action_dim, "horizon": self.horizon, "obs_dim": self.obs_dim})
    }
    /// Every field of `self` (the file's) that differs from `want`, as sentences.
    pub fn differences(&self, want: &Binding) -> Vec<String> {
        let mut d = Vec::new();
        if self.problem != want.problem {
            d.push(format!("spec `{}`, not `{}`", self.problem, want.problem));
        } else if self.spec_hash != want.spec_hash {
            d.push(format!(
                "another text of spec `{}` (hash {}, this one {})",
                self.problem, self.spec_hash, want.spec_hash
            ));
        }
        if self.action_dim != want.action_dim {
            d.push(format!(
                "action size {}, not {}",
                self.action_dim, want.action_dim
            ));
        }
        if self.horizon != want.horizon {
            d.push(format!(
                "window length {}, not {}",
                self.horizon, want.horizon
            ));
        }
        if self.obs_dim != want.obs_dim {
            d.push(format!(
                "observation size {}, not {}",
                self.obs_dim, want.obs_dim
            ));
        }
        d
    }
}

/// The policy with its deployment gate.
#[derive(Clone, Debug, PartialEq)]
pub struct Proposer {
    pub binding: Binding,
    pub policy: GaussianPolicy,
    pub scorer: Option<RankedScorer>,
    /// The gate's margin (+∞: always the demonstration).
    pub margin: f64,
    pub info: serde_json::Value,
}

/// Why a proposer file cannot be used.
#[derive(Debug)]
pub enum ProposerError {
    File(ModelFileError),
    /// Bound to something else: the file and what differs.
    Mismatch {
        path: String,
        differences: Vec<String>,
    },
}

impl std::fmt::Display for ProposerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProposerError::File(e) => write!(f, "{e}"),
            ProposerError::Mismatch { path, differences } => {
                write!(f, "`{path}` is a proposer for {}", differences.join(", "))
            }
        }
    }
}
impl std::error::Error for ProposerError {}

impl From<ModelFileError> for ProposerError {
    fn from(e: ModelFileError) -> Self {
        ProposerError::File(e)
    }
}

impl Proposer {
    pub fn to_param_set(&self) -> ParamSet {
        let mut set = ParamSet::new();
        set.insert_module("policy", &self.policy.params);
        let od = self.policy.config.obs_dim;
        set.insert("policy.obs_mean", vec![od], self.policy.obs_mean.clone());
        set.insert("policy.obs_std", vec![od], self.policy.obs_std.clone());
        if let Some(s) = &self.scorer {
            s.write_tensors(&mut set, "scorer");
        }
        let margin = if self.margin.is_finite() {
            serde_json::json!(self.margin)
        } else {
            serde_json::Value::Null
        };
        set.set_json(
            "evwm",
            &serde_json::json!({
                "format": FORMAT,
                "binding": self.binding.to_json(),
                "policy": self.policy.config.to_json(),
                "margin": margin,
                "scorer": self.scorer.as_ref().map(|s| s.describe()),
                "info": self.info,
            }),
        );
        set
    }

    pub fn save(&self, path: &Path) -> Result<(), ModelFileError> {
        self.to_param_set().save(path)
    }

    /// Load any proposer file.
    pub fn load(path: &Path) -> Result<Proposer, ModelFileError> {
        let set = ParamSet::load(path)?;
        let doc = set.json("evwm")?;
        let mut ld = set.loader();
        let meta = |m: String| ld_err(&set, m);
        if doc.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(meta(format!("not a {FORMAT} file")));
        }
        let b = doc
            .get("binding")
            .ok_or_else(|| meta("no `binding`".into()))?;
        let s = |k: &str| b.get(k).and_then(|v| v.as_str()).map(String::from);
        let u = |k: &str| b.get(k).and_then(|v| v.as_u64()).map(|v| v as usize);
        let binding = match (
            s("problem"),
            s("spec_hash"),
            u("action_dim"),
            u("horizon"),
            u("obs_dim"),
        ) {
            (Some(problem), Some(spec_hash), Some(action_dim), Some(horizon), Some(obs_dim)) => {
                Binding {
                    problem,
                    spec_hash,
                    action_dim,
                    horizon,
                    obs_dim,
                }
            }
            _ => return Err(meta("`binding` is incomplete".into())),
        };
        let config = PolicyConfig::from_json(doc.get("policy").unwrap_or(&serde_json::Value::Null))
            .map_err(meta)?;
        let mut policy = GaussianPolicy::new(config, 0);
        ld.module("policy", &mut policy.params)?;
        let od = policy.config.obs_dim;
        policy.obs_mean = ld.tensor("policy.obs_mean", &[od])?.data.clone();
        policy.obs_std = ld.tensor("policy.obs_std", &[od])?.data.clone();
        let scorer = match doc.get("scorer") {
            Some(d) if !d.is_null() => Some(RankedScorer::read(&mut ld, "scorer", d)?),
            _ => None,
        };
        ld.finish()?;
        let margin = doc
            .get("margin")
            .and_then(|m| m.as_f64())
            .unwrap_or(f64::INFINITY);
        Ok(Proposer {
            binding,
            policy,
            scorer,
            margin,
            info: doc.get("info").cloned().unwrap_or(serde_json::Value::Null),
        })
    }

    /// Load a proposer that must be bound to `want`.
    pub fn load_for(path: &Path, want: &Binding) -> Result<Proposer, ProposerError> {
        let p = Proposer::load(path)?;
        let differences = p.binding.differences(want);
        if differences.is_empty() {
            Ok(p)
        } else {
            Err(ProposerError::Mismatch {
                path: path.display().to_string(),
                differences,
            })
        }
    }
}

fn ld_err(set: &ParamSet, m: String) -> ModelFileError {
    set.loader().metadata_error(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rl::eval::fit_scorer;
    use crate::rl::train::tests::{toy_policy, Toy};
    use crate::rl::train::{train, TrainConfig};

    #[test]
    fn proposer_files_round_trip_and_refuse_another_binding() {
        let toy = Toy::new(6, 2, 2);
        let mut p = toy_policy(2, 2);
        let cfg = TrainConfig {
            iterations: 3,
            samples_per_start: 8,
            ..TrainConfig::default()
        };
        let (_, lab) = train(&toy, &mut p, &cfg, 3, &mut |_| {}).unwrap();
        let scorer = fit_scorer(&toy, &lab, 10, 4, 0);
        let binding = Binding::new("toy", "(define (problem toy))", 2, 2, 2);
        let prop = Proposer {
            binding: binding.clone(),
            policy: p,
            scorer,
            margin: 0.25,
            info: serde_json::json!({"note": "test"}),
        };
        let path = std::env::temp_dir().join(format!(
            "evwm-rl-proposer-{}.safetensors",
            std::process::id()
        ));
        prop.save(&path).unwrap();
        assert_eq!(Proposer::load_for(&path, &binding).unwrap(), prop);
        let other = Binding::new("other", "(define (problem other))", 9, 2, 2);
        let e = Proposer::load_for(&path, &other).unwrap_err().to_string();
        assert!(
            e.contains("spec `toy`, not `other`") && e.contains("action size 2, not 9"),
            "{e}"
        );
        // The demonstration-only gate survives the file (null margin).
        let demo_only = Proposer {
            margin: f64::INFINITY,
            ..prop
        };
        demo_only.save(&path).unwrap();
        assert_eq!(Proposer::load(&path).unwrap().margin, f64::INFINITY);
        let _ = std::fs::remove_file(&path);
    }
}
