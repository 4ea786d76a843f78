//! A whole world model in one file: encoder, dynamics, event heads and optionally the
//! ranked scorer, with a caller-supplied `info` document (the spec's problem name, the
//! event schema's hash, the scene, the training configuration and seed: whatever the
//! caller needs to refuse a model that belongs elsewhere).
//!
//! The file's `__metadata__` has one key, `"evwm"`, whose JSON value is
//! `{"format": "evwm.model/1", "info": …, "encoder": …, "dynamics": …, "heads": …,
//! "ranked": … (optional)}`; tensors are under `encoder.`, `dynamics.`, `heads.`, `ranked.`.

use crate::dynamics::Dynamics;
use crate::encoder::{Encoder, LinearEncoder};
use crate::heads::{EventHead, RankedScorer};
use crate::store::{Component, ModelErrorKind, ModelFileError, ParamSet};
use std::path::Path;

pub const FORMAT: &str = "evwm.model/1";

#[derive(Clone, Debug, PartialEq)]
pub struct WorldModel {
    pub info: serde_json::Value,
    pub encoder: LinearEncoder,
    pub dynamics: Dynamics,
    pub heads: EventHead,
    pub ranked: Option<RankedScorer>,
}

impl WorldModel {
    pub fn to_param_set(&self) -> ParamSet {
        let mut set = ParamSet::new();
        self.encoder.write_tensors(&mut set, "encoder");
        self.dynamics.write_tensors(&mut set, "dynamics");
        self.heads.write_tensors(&mut set, "heads");
        let mut doc = serde_json::json!({
            "format": FORMAT,
            "info": self.info,
            "encoder": self.encoder.describe(),
            "dynamics": self.dynamics.describe(),
            "heads": self.heads.describe(),
        });
        if let Some(r) = &self.ranked {
            r.write_tensors(&mut set, "ranked");
            doc["ranked"] = r.describe();
        }
        set.set_json("evwm", &doc);
        set
    }

    /// Writes atomically (temporary sibling, then rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelFileError> {
        self.to_param_set().save(path)
    }

    pub fn from_param_set(set: &ParamSet) -> Result<WorldModel, ModelFileError> {
        let doc = set.json("evwm")?;
        let mut ld = set.loader();
        match doc.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            other => {
                return Err(ld.metadata_error(format!("format is {other:?}, expected \"{FORMAT}\"")))
            }
        }
        let part = |k: &str| {
            doc.get(k).cloned().ok_or_else(|| {
                ModelFileError::new(
                    set.source.clone().unwrap_or_else(|| "<memory>".into()),
                    ModelErrorKind::Metadata(format!("no `{k}` description")),
                )
            })
        };
        let encoder = LinearEncoder::read(&mut ld, "encoder", &part("encoder")?)?;
        let dynamics = Dynamics::read(&mut ld, "dynamics", &part("dynamics")?)?;
        let heads = EventHead::read(&mut ld, "heads", &part("heads")?)?;
        let ranked = match doc.get("ranked") {
            Some(d) => Some(RankedScorer::read(&mut ld, "ranked", d)?),
            None => None,
        };
        if encoder.dim() != dynamics.config.latent_dim {
            return Err(ld.metadata_error(format!(
                "the encoder gives {} features but the dynamics reads {}",
                encoder.dim(),
                dynamics.config.latent_dim
            )));
        }
        ld.finish()?;
        Ok(WorldModel {
            info: doc.get("info").cloned().unwrap_or(serde_json::Value::Null),
            encoder,
            dynamics,
            heads,
            ranked,
        })
    }

    pub fn load(path: &Path) -> Result<WorldModel, ModelFileError> {
        WorldModel::from_param_set(&ParamSet::load(path)?)
    }
}
