//! `evwm check` as a library: evaluate a compiled spec over recorded episodes.
//!
//! A [`Checker`] holds one compiled spec and the options; [`Checker::check_reader`] streams one
//! log through the reference interpreter ([`evwm_verify::eval::Interpreter`], the same evaluation the
//! LIBERO fixture test checks against every label) and returns a [`LogReport`]: per-log
//! summaries of the goal, every ground atom, the goal's top-level conjuncts, the
//! `(:constraints ...)` (see [`temporal`]), label comparisons and an explanation of the goal at
//! one frame. Per-frame verdicts go to a callback as [`FrameView`]s (the JSON Lines form), so
//! nothing per frame is kept unless the spec has constraints (their operand signals, O(frames)).
//!
//! Memory per log is otherwise bounded: timelines are kept as at most [`TIMELINE_BINS`] bins
//! whose width doubles as the log grows, disagreements are kept up to [`MAX_DISAGREEMENTS`]
//! (all are counted).

mod explain;
pub mod render;
mod report;
mod run;
pub mod temporal;

pub use report::*;

use crate::log::frames::{with_decoded, Decoding};
use crate::log::{Decoded, Format, LogError, LogReader};
use evwm_compiler::ast::TemporalOp;
use evwm_compiler::graph::{Graph, Node, NodeId};
use evwm_compiler::span::LineIndex;
use evwm_stdlib::kernels::Profile;
use evwm_stdlib::state::{Frame, Record, Scene};
use std::path::Path;

/// Most bins a timeline keeps (each bin covers a power-of-two number of frames).
pub const TIMELINE_BINS: usize = 512;
/// Most disagreements a report lists per log (all are counted).
pub const MAX_DISAGREEMENTS: usize = 1000;
/// Most lines of an explanation tree.
pub const MAX_EXPLAIN_LINES: usize = 400;

/// What to compute.
#[derive(Clone, Debug, Default)]
pub struct CheckOptions {
    pub profile: Profile,
    /// Compare with each frame's `labels`.
    pub compare_labels: bool,
    /// Explain the goal at this frame number (besides the last frame when the log fails).
    pub explain: Option<u64>,
    /// [`Checker::check_path`]: decode records on this many threads while the calling thread
    /// evaluates (0 or 1: decode on the calling thread). Results are the same either way.
    pub decode_threads: usize,
}

struct ConstraintPlan {
    node: NodeId,
    op: TemporalOp,
    bounds: Vec<f64>,
    args: Vec<NodeId>,
}

/// One compiled spec, ready to check logs.
pub struct Checker<'g> {
    graph: &'g Graph,
    text: String,
    lines: LineIndex,
    opts: CheckOptions,
    keys: Vec<String>,
    conjuncts: Vec<NodeId>,
    constraints: Vec<ConstraintPlan>,
    full_decode: bool,
}

impl<'g> Checker<'g> {
    /// `text` is the spec's source (for `line:col` in reports).
    pub fn new(graph: &'g Graph, text: &str, opts: CheckOptions) -> Self {
        let keys = (0..graph.atoms.len())
            .map(|i| graph.atom_text(evwm_compiler::graph::AtomId::from_index(i)))
            .collect();
        let conjuncts = match &graph.nodes[graph.goal] {
            Node::And { args } => args.clone(),
            _ => vec![graph.goal],
        };
        let constraints = graph
            .constraints
            .iter()
            .map(|&c| match &graph.nodes[c] {
                Node::Temporal {
                    temporal,
                    bounds,
                    args,
                } => ConstraintPlan {
                    node: c,
                    op: *temporal,
                    bounds: bounds.iter().map(|b| b.get()).collect(),
                    args: args.clone(),
                },
                // The compiler only accepts trajectory operators here; evaluate anything else
                // as `always`.
                _ => ConstraintPlan {
                    node: c,
                    op: TemporalOp::Always,
                    bounds: vec![],
                    args: vec![c],
                },
            })
            .collect();
        Checker {
            graph,
            text: text.to_string(),
            lines: LineIndex::new(text),
            opts,
            keys,
            conjuncts,
            constraints,
            full_decode: false,
        }
    }

    /// Decode every frame whole with `serde_json` (the reference decoder) instead of the
    /// projection decoder ([`crate::log::project`]), and read MCAP linearly. Reports are the
    /// same either way; this is the reference the fast path is tested against.
    pub fn with_full_decode(mut self, full: bool) -> Self {
        self.full_decode = full;
        self
    }

    pub fn graph(&self) -> &'g Graph {
        self.graph
    }
    pub fn options(&self) -> &CheckOptions {
        &self.opts
    }
    /// The canonical text of every ground atom, in the graph's order (the JSON Lines keys).
    pub fn atom_keys(&self) -> &[String] {
        &self.keys
    }

    fn at(&self, n: NodeId) -> String {
        let span = self.graph.nodes.span(n);
        let (l, c) = self.lines.line_col(&self.text, span.start as usize);
        format!("{l}:{c}")
    }

    /// How this checker decodes a log's frames on `threads` threads.
    fn decoding(&self, threads: usize) -> Decoding<'g> {
        Decoding {
            graph: self.graph,
            labels: self.opts.compare_labels,
            threads,
            full: self.full_decode,
        }
    }

    /// Check one log file (MCAP or JSON Lines, detected from its first bytes). An MCAP file
    /// with a usable summary is read through its chunk indexes (with `decode_threads` > 1,
    /// chunks are decompressed and decoded on that many threads); otherwise linearly. See
    /// [`crate::log::frames`].
    pub fn check_path(
        &self,
        path: &Path,
        name: &str,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let d = self.decoding(self.opts.decode_threads);
        with_decoded(path, &d, |format, records| {
            self.check_decoded(name, format, records, on_frame)
        })
    }

    /// Check a ROS 2 bag (`tf2_msgs/msg/TFMessage`, `sensor_msgs/msg/JointState`) with its
    /// scene file, frames formed on `clock` (see [`crate::ros2`]). Contacts are unknown unless
    /// `contacts_from_geometry` decides them from the scene file's shapes.
    pub fn check_ros2(
        &self,
        path: &Path,
        name: &str,
        scene: &crate::ros2::Ros2Scene,
        clock: crate::ros2::Clock,
        contacts_from_geometry: bool,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let mut reader = match crate::ros2::Ros2Reader::open(path, scene, clock) {
            Ok(reader) if contacts_from_geometry => reader.with_contacts_from_geometry(scene),
            Ok(reader) => reader,
            Err(e) => return self.check_records(name, None, std::iter::once(Err(e)), on_frame),
        };
        let mut r = self.check_records(name, None, reader.by_ref(), on_frame);
        r.format = Some("ros2");
        // Mapping mistakes leave atoms unknown on every frame: name each once.
        let mut args: Vec<&str> = Vec::new();
        for (_, atom) in self.graph.atoms.iter() {
            for &e in &atom.args {
                let n = self.graph.entities[e].name.as_str();
                if !args.contains(&n) {
                    args.push(n);
                }
            }
        }
        for n in args {
            if !scene.frames.contains_key(n) {
                r.warnings.push(format!(
                    "`{n}` is not in the scene file's `frames`: atoms that need its pose are unknown"
                ));
            }
        }
        for (entity, id) in reader.unpublished() {
            r.warnings.push(format!(
                "`{entity}` is mapped to tf frame `{id}`, which the bag never publishes: atoms that need its pose are unknown"
            ));
        }
        r.notes.push(if contacts_from_geometry {
            "ROS 2 log: contacts from the scene file's shapes (entities without one are never in contact)".into()
        } else {
            "ROS 2 log: contacts are not recorded, so atoms that need them are unknown".into()
        });
        r
    }

    /// Check one log from a reader.
    pub fn check_reader(
        &self,
        name: &str,
        reader: LogReader,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let format = reader.format();
        let records = self.decoding(0).records(reader);
        self.check_decoded(name, Some(format), records, on_frame)
    }

    /// Check an episode already in memory.
    pub fn check_episode(
        &self,
        name: &str,
        scene: Option<&Scene>,
        frames: &[Frame],
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let recs = scene
            .cloned()
            .map(Record::Scene)
            .into_iter()
            .chain(frames.iter().cloned().map(Record::Frame))
            .map(Ok);
        self.check_records(name, None, recs, on_frame)
    }

    /// Check a stream of records (a scene, then frames); an `Err` ends the stream.
    pub fn check_records(
        &self,
        name: &str,
        format: Option<Format>,
        records: impl IntoIterator<Item = Result<Record, LogError>>,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let items = records.into_iter().map(|r| r.map(Decoded::Record));
        self.check_decoded(name, format, items, on_frame)
    }
}
