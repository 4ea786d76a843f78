//! Writing evwm logs, so that every episode a simulator runs can be checked the same way.
//!
//! - [`McapLogWriter`]: MCAP with channels `/evwm/scene` and `/evwm/frame` (message encoding
//!   `json`), each registered with its `jsonschema` schema (`evwm.scene/1`, `evwm.frame/1`, the
//!   files in `runtime/logs/schema/`, copies of `../shared/schema/`), zstd-compressed chunks, the spec
//!   text as an attachment and a metadata record `evwm` holding the task name. Message log times
//!   are the frames' `t` in nanoseconds. With [`FrameEncoding::Binary`]
//!   ([`McapLogWriter::with_encoding`], `--encoding binary`) the frame channel's messages are
//!   `evwm.frame.bin/1` ([`crate::log::binary`]) and its schema is `evwm.frame.bin/1` (the file
//!   `runtime/logs/schema/evwm.frame.bin.md`, schema encoding `evwm.frame.bin/1`); the scene
//!   stays JSON.
//!   The simulator's expert adds an optional `/evwm/skill` channel ([`crate::skills`]).
//! - [`JsonlLogWriter`]: JSON Lines, the scene record, then one frame record per line.
//!
//! Both write the records exactly as [`crate::log::LogReader`] reads them back.

use crate::log::{binary, FrameEncoding, FRAME_TOPIC, SCENE_TOPIC};
use crate::skills::{SkillChange, SKILL_SCHEMA, SKILL_SCHEMA_NAME, SKILL_TOPIC};
use evwm_stdlib::state::{Frame, Scene};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// The `evwm.scene/1` JSON schema.
pub const SCENE_SCHEMA: &str = include_str!("../schema/evwm.scene.schema.json");
/// The `evwm.frame/1` JSON schema.
pub const FRAME_SCHEMA: &str = include_str!("../schema/evwm.frame.schema.json");
/// The `evwm.frame.bin/1` layout's specification (the binary frame channel's schema data).
pub const FRAME_BIN_SCHEMA: &str = include_str!("../schema/evwm.frame.bin.md");

/// What goes into a log besides its records.
#[derive(Clone, Debug, Default)]
pub struct LogInfo {
    /// The task name (usually the spec's file stem), stored in the metadata record.
    pub task: Option<String>,
    /// Free text: which simulator or robot wrote the log.
    pub source: Option<String>,
    /// The spec as (file name, text), embedded as an attachment.
    pub spec: Option<(String, String)>,
}

/// Writing failed (I/O or encoding).
#[derive(Debug)]
pub struct WriteError(pub String);

impl std::fmt::Display for WriteError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for WriteError {}

fn err(e: impl std::fmt::Display) -> WriteError {
    WriteError(e.to_string())
}

fn nanos(t: f64) -> u64 {
    if t.is_finite() && t > 0.0 {
        (t * 1e9).round().min(u64::MAX as f64) as u64
    } else {
        0
    }
}

/// An MCAP evwm log.
pub struct McapLogWriter<W: Write + Seek> {
    w: mcap::Writer<W>,
    scene: u16,
    frame: u16,
    /// The `/evwm/skill` channel, registered with the first skill change written.
    skill: Option<u16>,
    seq: u32,
    last_time: u64,
    encoding: FrameEncoding,
    /// The binary encoder's output, reused.
    buf: Vec<u8>,
}

impl<W: Write + Seek> McapLogWriter<W> {
    /// A writer of JSON frames.
    pub fn new(out: W, info: &LogInfo) -> Result<Self, WriteError> {
        Self::with_encoding(out, info, FrameEncoding::Json)
    }

    /// A writer whose frame channel has `encoding` (the scene is JSON either way).
    pub fn with_encoding(
        out: W,
        info: &LogInfo,
        encoding: FrameEncoding,
    ) -> Result<Self, WriteError> {
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("evwm ", env!("CARGO_PKG_VERSION")));
        let mut w = opts.create(out).map_err(err)?;
        let scene_schema = w
            .add_schema("evwm.scene/1", "jsonschema", SCENE_SCHEMA.as_bytes())
            .map_err(err)?;
        let frame_schema = match encoding {
            FrameEncoding::Json => {
                w.add_schema("evwm.frame/1", "jsonschema", FRAME_SCHEMA.as_bytes())
            }
            FrameEncoding::Binary => w.add_schema(
                binary::ENCODING,
                binary::ENCODING,
                FRAME_BIN_SCHEMA.as_bytes(),
            ),
        }
        .map_err(err)?;
        let none = BTreeMap::new();
        let scene = w
            .add_channel(scene_schema, SCENE_TOPIC, "json", &none)
            .map_err(err)?;
        let frame = w
            .add_channel(frame_schema, FRAME_TOPIC, encoding.name(), &none)
            .map_err(err)?;
        let mut meta = BTreeMap::new();
        if let Some(t) = &info.task {
            meta.insert("task".to_string(), t.clone());
        }
        if let Some(s) = &info.source {
            meta.insert("source".to_string(), s.clone());
        }
        if let Some((name, _)) = &info.spec {
            meta.insert("spec".to_string(), name.clone());
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "evwm".into(),
            metadata: meta,
        })
        .map_err(err)?;
        if let Some((name, text)) = &info.spec {
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.clone(),
                media_type: "text/x-bddl".into(),
                data: Cow::Borrowed(text.as_bytes()),
            })
            .map_err(err)?;
        }
        Ok(McapLogWriter {
            w,
            scene,
            frame,
            skill: None,
            seq: 0,
            last_time: 0,
            encoding,
            buf: Vec::new(),
        })
    }

    fn message(&mut self, channel: u16, time: u64, data: &[u8]) -> Result<(), WriteError> {
        self.seq = self.seq.wrapping_add(1);
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.seq,
                    log_time: time,
                    publish_time: time,
                },
                data,
            )
            .map_err(err)
    }

    /// The scene record (before the first frame), at the time of the last frame written.
    pub fn scene(&mut self, s: &Scene) -> Result<(), WriteError> {
        let data = serde_json::to_vec(s).map_err(err)?;
        let t = self.last_time;
        self.message(self.scene, t, &data)
    }

    pub fn frame(&mut self, f: &Frame) -> Result<(), WriteError> {
        let t = nanos(f.t);
        self.last_time = t;
        let mut data = std::mem::take(&mut self.buf);
        data.clear();
        match self.encoding {
            FrameEncoding::Json => serde_json::to_writer(&mut data, f).map_err(err)?,
            FrameEncoding::Binary => binary::encode(f, &mut data).map_err(WriteError)?,
        }
        let r = self.message(self.frame, t, &data);
        self.buf = data;
        r
    }

    /// A skill change (`evwm.skill/1` on `/evwm/skill`): from `frame` on, `skill` runs (`None`:
    /// none). Written where the skill changes, interleaved with the frames in time order.
    pub fn skill(&mut self, change: &SkillChange) -> Result<(), WriteError> {
        let channel = match self.skill {
            Some(c) => c,
            None => {
                let schema = self
                    .w
                    .add_schema(SKILL_SCHEMA_NAME, "jsonschema", SKILL_SCHEMA.as_bytes())
                    .map_err(err)?;
                let c = self
                    .w
                    .add_channel(schema, SKILL_TOPIC, "json", &BTreeMap::new())
                    .map_err(err)?;
                self.skill = Some(c);
                c
            }
        };
        let data = serde_json::to_vec(change).map_err(err)?;
        self.message(channel, nanos(change.t), &data)
    }

    /// Write the summary and footer; returns the output.
    pub fn finish(mut self) -> Result<W, WriteError> {
        self.w.finish().map_err(err)?;
        Ok(self.w.into_inner())
    }
}

/// Write one episode (its scene, then its frames in order) as an MCAP evwm log: zstd chunks, the
/// spec attached. The simulator hands its frames here rather than writing MCAP itself.
pub fn write_episode<W: Write + Seek>(
    out: W,
    info: &LogInfo,
    scene: &Scene,
    frames: &[Frame],
) -> Result<W, WriteError> {
    write_episode_with_skills(out, info, scene, frames, &[])
}

/// [`write_episode`] with the expert's skill changes on `/evwm/skill`: each change is written
/// just before the first frame it covers (by frame number).
pub fn write_episode_with_skills<W: Write + Seek>(
    out: W,
    info: &LogInfo,
    scene: &Scene,
    frames: &[Frame],
    skills: &[SkillChange],
) -> Result<W, WriteError> {
    write_episode_as(out, info, FrameEncoding::Json, scene, frames, skills)
}

/// [`write_episode_with_skills`] with the frames in `encoding`.
pub fn write_episode_as<W: Write + Seek>(
    out: W,
    info: &LogInfo,
    encoding: FrameEncoding,
    scene: &Scene,
    frames: &[Frame],
    skills: &[SkillChange],
) -> Result<W, WriteError> {
    let mut w = McapLogWriter::with_encoding(out, info, encoding)?;
    w.scene(scene)?;
    let mut next = skills.iter().peekable();
    for f in frames {
        while let Some(c) = next.next_if(|c| f.frame.is_none_or(|n| c.frame <= n)) {
            w.skill(c)?;
        }
        w.frame(f)?;
    }
    for c in next {
        w.skill(c)?;
    }
    w.finish()
}

/// A JSON Lines evwm log.
pub struct JsonlLogWriter<W: Write> {
    w: W,
}

impl<W: Write> JsonlLogWriter<W> {
    pub fn new(w: W) -> Self {
        JsonlLogWriter { w }
    }
    pub fn scene(&mut self, s: &Scene) -> Result<(), WriteError> {
        serde_json::to_writer(&mut self.w, s).map_err(err)?;
        self.w.write_all(b"\n").map_err(err)
    }
    pub fn frame(&mut self, f: &Frame) -> Result<(), WriteError> {
        serde_json::to_writer(&mut self.w, f).map_err(err)?;
        self.w.write_all(b"\n").map_err(err)
    }
    pub fn finish(mut self) -> Result<W, WriteError> {
        self.w.flush().map_err(err)?;
        Ok(self.w)
    }
}
