//! The optional `/evwm/skill` channel of an MCAP log: which of the simulator expert's skills ran
//! from which frame on (`evwm.skill/1`, `runtime/logs/schema/evwm.skill.schema.json`). The frame
//! readers skip the channel (it carries no world state); [`read_skills`] reads it on its own,
//! for the timeline of `evwm check --timeline`.

use mcap::MessageStream;
use serde::{Deserialize, Serialize};

/// The topic of the skill channel.
pub const SKILL_TOPIC: &str = "/evwm/skill";
/// Its schema's name.
pub const SKILL_SCHEMA_NAME: &str = "evwm.skill/1";
/// The `evwm.skill/1` JSON schema.
pub const SKILL_SCHEMA: &str = include_str!("../schema/evwm.skill.schema.json");

/// From frame `frame` (time `t`) on, skill `skill` runs (`None`: no skill).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SkillChange {
    pub t: f64,
    pub frame: u64,
    pub skill: Option<String>,
}

/// Everything read of a log's skill channel, in log order: the changes, and why reading stopped
/// early (a corrupt or truncated file, a message that is not `evwm.skill/1`), if it did. A file
/// that is not MCAP, or has no skill channel, gives no changes and no error.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skills {
    pub changes: Vec<SkillChange>,
    pub error: Option<String>,
}

/// Reads the skill channel of the log at `path`: a file that is not MCAP (by its magic) is not
/// read further; one that cannot be opened gives no changes.
pub fn read_skills_file(path: &std::path::Path) -> Skills {
    use std::io::Read;
    let mut magic = [0u8; 8];
    let is_mcap = std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut magic))
        .is_ok_and(|()| magic.starts_with(crate::log::MCAP_MAGIC));
    match is_mcap.then(|| std::fs::read(path)) {
        Some(Ok(bytes)) => read_skills(&bytes),
        _ => Skills::default(),
    }
}

/// Reads the skill channel of the MCAP bytes `data`.
pub fn read_skills(data: &[u8]) -> Skills {
    let mut out = Skills::default();
    if !data.starts_with(crate::log::MCAP_MAGIC) {
        return out;
    }
    let stream = match MessageStream::new(data) {
        Ok(s) => s,
        Err(e) => {
            out.error = Some(format!("corrupt or truncated MCAP: {e}"));
            return out;
        }
    };
    for msg in stream {
        let msg = match msg {
            Ok(m) => m,
            Err(e) => {
                out.error = Some(format!("corrupt or truncated MCAP: {e}"));
                break;
            }
        };
        if msg.channel.topic != SKILL_TOPIC {
            continue;
        }
        match serde_json::from_slice::<SkillChange>(&msg.data) {
            Ok(c) => out.changes.push(c),
            Err(e) => {
                out.error = Some(format!(
                    "message {} on {SKILL_TOPIC} is not {SKILL_SCHEMA_NAME}: {e}",
                    msg.sequence
                ));
                break;
            }
        }
    }
    out
}

/// The changes as spans `(t_start, t_end, skill)`: each change lasts until the next one (the
/// last until `t_last`); spans of no skill are left out.
pub fn spans(changes: &[SkillChange], t_last: f64) -> Vec<(f64, f64, String)> {
    let mut out = Vec::new();
    for (k, c) in changes.iter().enumerate() {
        let end = changes.get(k + 1).map_or(t_last, |n| n.t);
        if let Some(s) = &c.skill {
            out.push((c.t, end.max(c.t), s.clone()));
        }
    }
    out
}
