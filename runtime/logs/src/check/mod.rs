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

pub mod render;
pub mod temporal;

use crate::log::project::Projection;
use crate::log::project::StateFrame;
use crate::log::{
    indexed, Decoded, Format, LogError, LogReader, ProjectedRecords, RawRecord, RecordKind,
};
use evwm_compiler::ast::TemporalOp;
use evwm_compiler::graph::{Graph, Node, NodeId};
use evwm_compiler::span::LineIndex;
use evwm_stdlib::kernels::{Eval, Profile, Truth};
use evwm_stdlib::state::{Frame, Label, Record, Scene};
use evwm_stdlib::world::WorldState;
use evwm_verify::eval::Interpreter;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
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

/// The outcome of one log, or of a run (the worst of its logs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The goal holds at the end and every constraint holds (with `--compare-labels`: every
    /// label agrees).
    Pass,
    /// Some of that does not.
    Fail,
    /// Something could not be evaluated: the log could not be read whole, had no frames, or a
    /// label could not be evaluated.
    Error,
}

/// A verdict and margin as reports write them: `value` true/false/null (unknown), `margin` a
/// finite number or null.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verdict {
    pub value: Option<bool>,
    pub margin: Option<f64>,
}

impl From<Eval> for Verdict {
    fn from(e: Eval) -> Verdict {
        Verdict {
            value: e.truth.known(),
            margin: e.margin.is_finite().then_some(e.margin),
        }
    }
}

/// A frame number and its log time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct At {
    pub frame: u64,
    pub t: f64,
}

/// The verdicts of one frame, handed to the per-frame callback.
pub struct FrameView<'a> {
    pub log: &'a str,
    pub frame: u64,
    pub t: f64,
    pub goal: Eval,
    /// Canonical atom texts, parallel to `atoms`.
    pub keys: &'a [String],
    pub atoms: &'a [Eval],
}

impl FrameView<'_> {
    /// Append this frame as one JSON Lines record (with the newline):
    /// `{"log","frame","t","goal":{"value","margin"},"atoms":{KEY:{"value","margin"},...}}`.
    pub fn write_jsonl(&self, out: &mut Vec<u8>) {
        let v = |out: &mut Vec<u8>, e: Eval| {
            let _ = serde_json::to_writer(&mut *out, &Verdict::from(e));
        };
        out.extend_from_slice(b"{\"log\":");
        let _ = serde_json::to_writer(&mut *out, self.log);
        let _ = write!(out, ",\"frame\":{},\"t\":", self.frame);
        let _ = serde_json::to_writer(&mut *out, &finite(self.t));
        out.extend_from_slice(b",\"goal\":");
        v(out, self.goal);
        out.extend_from_slice(b",\"atoms\":{");
        for (i, (k, &e)) in self.keys.iter().zip(self.atoms).enumerate() {
            if i > 0 {
                out.push(b',');
            }
            let _ = serde_json::to_writer(&mut *out, k);
            out.push(b':');
            v(out, e);
        }
        out.extend_from_slice(b"}}\n");
    }
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// A timeline of truth values with bounded memory: each bin records which values occurred in
/// its frames (bit 0 false, 1 unknown, 2 true); when the bins run out, neighbours merge and
/// each bin covers twice as many frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Timeline {
    pub frames: u64,
    pub frames_per_bin: u64,
    pub bins: Vec<u8>,
}

impl Timeline {
    pub const FALSE: u8 = 1;
    pub const UNKNOWN: u8 = 2;
    pub const TRUE: u8 = 4;

    fn new() -> Self {
        Timeline {
            frames: 0,
            frames_per_bin: 1,
            bins: Vec::new(),
        }
    }

    fn push(&mut self, t: Truth) {
        let mut idx = (self.frames / self.frames_per_bin) as usize;
        if idx >= TIMELINE_BINS {
            self.bins = self
                .bins
                .chunks(2)
                .map(|c| c.iter().fold(0, |a, b| a | b))
                .collect();
            self.frames_per_bin *= 2;
            idx = (self.frames / self.frames_per_bin) as usize;
        }
        if idx >= self.bins.len() {
            self.bins.resize(idx + 1, 0);
        }
        self.bins[idx] |= Self::bit(t);
        self.frames += 1;
    }

    pub fn bit(t: Truth) -> u8 {
        match t {
            Truth::False => Self::FALSE,
            Truth::Unknown => Self::UNKNOWN,
            Truth::True => Self::TRUE,
        }
    }

    /// The bins as characters: `#` true, `.` false, `?` unknown, `+` mixed.
    pub fn text(&self) -> String {
        self.bins.iter().map(|&m| Self::char(m)).collect()
    }

    /// The character of one bin or cell mask.
    pub fn char(m: u8) -> char {
        match m {
            Self::TRUE => '#',
            Self::FALSE => '.',
            Self::UNKNOWN => '?',
            0 => ' ',
            _ => '+',
        }
    }

    /// The values seen in frames `[a, b)` (OR of the bins they touch).
    pub fn mask(&self, a: u64, b: u64) -> u8 {
        if self.frames == 0 || b <= a {
            return 0;
        }
        let first = (a / self.frames_per_bin) as usize;
        let last = ((b - 1) / self.frames_per_bin) as usize;
        self.bins
            .iter()
            .skip(first)
            .take(last + 1 - first)
            .fold(0, |m, x| m | x)
    }

    /// Resampled to `width` cells (fewer when there are fewer frames).
    pub fn cells(&self, width: usize) -> Vec<u8> {
        let n = self.frames;
        let w = (width as u64).min(n).max(if n > 0 { 1 } else { 0 });
        (0..w)
            .map(|c| self.mask(c * n / w, ((c + 1) * n / w).max(c * n / w + 1)))
            .collect()
    }
}

/// Serialized compactly: `{"frames", "frames_per_bin", "bins": "##..+"}`.
impl Serialize for Timeline {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let mut st = s.serialize_struct("Timeline", 3)?;
        st.serialize_field("frames", &self.frames)?;
        st.serialize_field("frames_per_bin", &self.frames_per_bin)?;
        st.serialize_field("bins", &self.text())?;
        st.end()
    }
}

/// The summary of one formula's (an atom's, the goal's, a conjunct's) per-frame verdicts.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Track {
    /// Its verdict at the last frame.
    #[serde(rename = "final")]
    pub last: Verdict,
    /// The first frame where it was true.
    pub first_true: Option<At>,
    /// Whether, once true, it stayed true to the end (false when never true).
    pub stayed_true: bool,
    /// Frames where the verdict differs from the previous frame's (true/false/unknown).
    pub flips: u64,
    pub frames_true: u64,
    pub frames_false: u64,
    pub frames_unknown: u64,
    /// Smallest and largest finite margins.
    pub min_margin: Option<f64>,
    pub max_margin: Option<f64>,
    pub timeline: Timeline,
    #[serde(skip)]
    prev: Option<Truth>,
}

impl Track {
    fn new() -> Self {
        Track {
            last: Verdict::from(Eval::UNKNOWN),
            first_true: None,
            stayed_true: false,
            flips: 0,
            frames_true: 0,
            frames_false: 0,
            frames_unknown: 0,
            min_margin: None,
            max_margin: None,
            timeline: Timeline::new(),
            prev: None,
        }
    }

    fn push(&mut self, at: At, e: Eval) {
        if let Some(p) = self.prev {
            if p != e.truth {
                self.flips += 1;
            }
        }
        self.prev = Some(e.truth);
        match e.truth {
            Truth::True => {
                self.frames_true += 1;
                if self.first_true.is_none() {
                    self.first_true = Some(at);
                    self.stayed_true = true;
                }
            }
            Truth::False => {
                self.frames_false += 1;
                self.stayed_true = false;
            }
            Truth::Unknown => {
                self.frames_unknown += 1;
                self.stayed_true = false;
            }
        }
        if e.margin.is_finite() {
            self.min_margin = Some(self.min_margin.map_or(e.margin, |m| m.min(e.margin)));
            self.max_margin = Some(self.max_margin.map_or(e.margin, |m| m.max(e.margin)));
        }
        self.last = e.into();
        self.timeline.push(e.truth);
    }

    /// The last verdict as a truth value.
    pub fn final_truth(&self) -> Truth {
        self.last.value.into()
    }
}

/// One ground atom's summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AtomReport {
    /// Canonical text, e.g. `(on wine_bottle_1 wine_rack_1_top_region)`.
    pub atom: String,
    #[serde(flatten)]
    pub track: Track,
}

/// One top-level conjunct of the goal.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SubgoalReport {
    pub text: String,
    /// `line:col` in the spec.
    pub at: String,
    pub reached: bool,
    #[serde(flatten)]
    pub track: Track,
}

/// One `(:constraints ...)` formula over the episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConstraintReport {
    pub text: String,
    pub at: String,
    pub op: String,
    #[serde(flatten)]
    pub verdict: Verdict,
    /// A bounded window ran past the last frame and was clipped to the frames that exist.
    pub clipped: bool,
}

/// One label that disagrees with evwm's verdict.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disagreement {
    pub frame: u64,
    pub t: f64,
    /// `check_success` or an atom's text as the log spells it.
    pub label: String,
    /// The log's value (null: the producer could not decide).
    pub expected: Option<bool>,
    /// evwm's verdict and margin.
    pub got: Option<bool>,
    pub margin: Option<f64>,
}

/// The label comparison of one log.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LabelReport {
    /// Labels compared (booleans and nulls; numeric labels are not verdicts and are skipped).
    pub compared: u64,
    pub agree: u64,
    pub disagree: u64,
    /// The first [`MAX_DISAGREEMENTS`] disagreements, in frame order.
    pub disagreements: Vec<Disagreement>,
    /// Labels skipped because they are numbers.
    pub numeric_skipped: u64,
    /// Label keys that could not be evaluated (not an atom, unknown name or predicate), with
    /// the reason, each once.
    pub unevaluable: BTreeMap<String, String>,
}

/// One line of an explanation tree.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ExplainLine {
    pub depth: usize,
    pub text: String,
    #[serde(flatten)]
    pub verdict: Verdict,
    /// `line:col` in the spec.
    pub at: String,
}

/// The goal's verdict tree at one frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Explain {
    pub frame: u64,
    pub t: f64,
    /// Why it was made: `requested` (`--explain`) or `final` (the log failed).
    pub reason: String,
    pub lines: Vec<ExplainLine>,
    /// Lines left out past [`MAX_EXPLAIN_LINES`].
    pub truncated: usize,
}

/// Where reading a log broke.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReadError {
    pub offset: u64,
    pub frames_read: usize,
    pub message: String,
}

impl From<LogError> for ReadError {
    fn from(e: LogError) -> Self {
        ReadError {
            offset: e.offset,
            frames_read: e.frames_read,
            message: e.message,
        }
    }
}

/// Everything `check` found in one log. When reading failed part way, `error` says where and
/// the rest covers the frames read before it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LogReport {
    pub log: String,
    pub format: Option<&'static str>,
    pub outcome: Outcome,
    pub frames: u64,
    pub t_first: Option<f64>,
    pub t_last: Option<f64>,
    pub error: Option<ReadError>,
    pub goal: Track,
    pub atoms: Vec<AtomReport>,
    pub subgoals: Vec<SubgoalReport>,
    /// Top-level conjuncts never true in any frame.
    pub never_reached: Vec<String>,
    pub constraints: Vec<ConstraintReport>,
    pub labels: Option<LabelReport>,
    pub explain: Vec<Explain>,
    pub notes: Vec<String>,
}

impl LogReport {
    /// Whether the goal holds at the last frame and every constraint holds.
    pub fn satisfied(&self) -> bool {
        self.frames > 0
            && self.goal.last.value == Some(true)
            && self
                .constraints
                .iter()
                .all(|c| c.verdict.value == Some(true))
    }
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

    /// Check one log file (MCAP or JSON Lines, detected from its first bytes). An MCAP file
    /// with a usable summary is read through its chunk indexes (with `decode_threads` > 1,
    /// chunks are decompressed and decoded on that many threads); otherwise linearly.
    pub fn check_path(
        &self,
        path: &Path,
        name: &str,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        if self.opts.decode_threads > 1 {
            return self.check_path_parallel(path, name, self.opts.decode_threads, on_frame);
        }
        let opened = if self.full_decode {
            LogReader::open_linear(path)
        } else {
            LogReader::open(path)
        };
        match opened {
            Ok(r) => self.check_reader(name, r, on_frame),
            Err(e) => self.check_records(name, None, std::iter::once(Err(e)), on_frame),
        }
    }

    /// A reader's records, frames decoded as this checker decodes them.
    fn records(
        &self,
        reader: LogReader,
    ) -> Box<dyn Iterator<Item = Result<Decoded, LogError>> + '_> {
        if self.full_decode {
            Box::new(reader.map(|r| r.map(Decoded::Record)))
        } else {
            Box::new(ProjectedRecords::new(
                reader,
                self.graph,
                self.opts.compare_labels,
            ))
        }
    }

    /// [`Checker::check_path`] with decoding on `threads` threads. An indexed MCAP file goes
    /// through [`Checker::check_chunks_parallel`]; anything else is read by one thread, raw
    /// records are decoded in batches by the others, and this thread evaluates them in file
    /// order. Channels are bounded, so memory stays bounded by a few batches.
    fn check_path_parallel(
        &self,
        path: &Path,
        name: &str,
        threads: usize,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        if !self.full_decode {
            if let Ok(mut f) = std::fs::File::open(path) {
                let mut head = [0u8; 8];
                if std::io::Read::read_exact(&mut f, &mut head).is_ok()
                    && head == crate::log::MCAP_MAGIC
                {
                    if let Some(plan) = indexed::plan(&f) {
                        return self.check_chunks_parallel(path, name, f, plan, threads, on_frame);
                    }
                }
            }
        }
        self.check_path_parallel_linear(path, name, threads, on_frame)
    }

    /// The projection for the records before the first frame of an indexed file: the last
    /// scene before it (decoded here; the workers decode it again in order). `None` when the
    /// first chunks do not read or a scene does not decode (the workers then meet the same
    /// failure and the linear fallback decides).
    fn first_projection(&self, f: &std::fs::File, plan: &indexed::ChunkPlan) -> Option<Projection> {
        let mut scene: Option<Scene> = None;
        for i in 0..plan.chunks.len() {
            let chunk = indexed::read_chunk(f, plan, i)?;
            let mut found = false;
            let mut bad = false;
            indexed::chunk_records(&chunk, plan, |kind, data| match kind {
                RecordKind::Frame => {
                    found = true;
                    false
                }
                RecordKind::Scene => match serde_json::from_slice::<Scene>(data) {
                    Ok(s) => {
                        scene = Some(s);
                        true
                    }
                    Err(_) => {
                        bad = true;
                        false
                    }
                },
            })
            .ok()?;
            if bad {
                return None;
            }
            if found {
                break;
            }
        }
        Some(Projection::new(
            self.graph,
            scene.as_ref(),
            self.opts.compare_labels,
        ))
    }

    /// An indexed MCAP file on `threads` threads: one reads chunk records (at most a window of
    /// chunks is in flight), the workers decompress and decode whole chunks (frames with the
    /// projection decoder), and this thread evaluates the chunks' records in file order. When a
    /// chunk or a record fails, what was evaluated stands and the rest is read by a linear
    /// pass that skips the records already evaluated, so errors and partial results are the
    /// linear pass's.
    fn check_chunks_parallel(
        &self,
        path: &Path,
        name: &str,
        file: std::fs::File,
        plan: indexed::ChunkPlan,
        threads: usize,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        use std::sync::mpsc::{sync_channel, Receiver};
        use std::sync::{Arc, Mutex};
        let Some(proj) = self.first_projection(&file, &plan) else {
            return self.check_path_parallel_linear(path, name, threads, on_frame);
        };
        let window = threads * 4;
        type Chunk = (usize, Option<Vec<Decoded>>);
        type RawChunk = (usize, Option<Vec<u8>>);
        let plan = &plan;
        let file = &file;
        let proj = &proj;
        std::thread::scope(|s| {
            let (tok_tx, tok_rx) = sync_channel::<()>(window);
            for _ in 0..window {
                let _ = tok_tx.send(());
            }
            let (raw_tx, raw_rx) = sync_channel::<RawChunk>(window);
            let (dec_tx, dec_rx) = sync_channel::<Chunk>(window);
            s.spawn(move || {
                for i in 0..plan.chunks.len() {
                    if tok_rx.recv().is_err() {
                        return;
                    }
                    let chunk = indexed::read_chunk(file, plan, i);
                    let failed = chunk.is_none();
                    if raw_tx.send((i, chunk)).is_err() || failed {
                        return;
                    }
                }
            });
            let raw_rx: Arc<Mutex<Receiver<RawChunk>>> = Arc::new(Mutex::new(raw_rx));
            for _ in 0..threads {
                let rx = raw_rx.clone();
                let tx = dec_tx.clone();
                s.spawn(move || loop {
                    let msg = match rx.lock() {
                        Ok(g) => g.recv(),
                        Err(_) => return,
                    };
                    let Ok((i, chunk)) = msg else { return };
                    let out = chunk.and_then(|chunk| {
                        let mut recs = Vec::new();
                        let mut ok = true;
                        let r = indexed::chunk_records(&chunk, plan, |kind, data| {
                            let rec = match kind {
                                RecordKind::Scene => serde_json::from_slice::<Scene>(data)
                                    .map(|s| Decoded::Record(Record::Scene(s))),
                                RecordKind::Frame => {
                                    crate::log::project::decode_state_or_full(data, proj)
                                }
                            };
                            match rec {
                                Ok(r) => {
                                    recs.push(r);
                                    true
                                }
                                Err(_) => {
                                    ok = false;
                                    false
                                }
                            }
                        });
                        (r.is_ok() && ok).then_some(recs)
                    });
                    if tx.send((i, out)).is_err() {
                        return;
                    }
                });
            }
            drop(raw_rx);
            drop(dec_tx);
            let mut pending: BTreeMap<usize, Option<Vec<Decoded>>> = BTreeMap::new();
            let mut current = std::collections::VecDeque::new();
            let mut next = 0;
            let mut delivered = 0usize;
            let mut frames = 0usize;
            let mut fallback: Option<Box<dyn Iterator<Item = Result<Decoded, LogError>>>> = None;
            let mut dec_rx = Some(dec_rx);
            let mut tok_tx = Some(tok_tx);
            let graph = self.graph;
            let labels = self.opts.compare_labels;
            let records = std::iter::from_fn(move || loop {
                if let Some(fb) = fallback.as_mut() {
                    return fb.next().map(|r| match r {
                        Ok(rec) => Ok(rec),
                        Err(mut e) => {
                            if e.frames_read < frames {
                                e.frames_read = frames;
                            }
                            Err(e)
                        }
                    });
                }
                if let Some(rec) = current.pop_front() {
                    delivered += 1;
                    if Decoded::is_frame(&rec) {
                        frames += 1;
                    }
                    return Some(Ok(rec));
                }
                if next == plan.chunks.len() {
                    return None;
                }
                if let Some(b) = pending.remove(&next) {
                    match b {
                        Some(recs) => {
                            current.extend(recs);
                            next += 1;
                            if let Some(t) = &tok_tx {
                                let _ = t.send(());
                            }
                            continue;
                        }
                        None => {
                            // Stop the pipeline; a linear pass reads the rest.
                            dec_rx = None;
                            tok_tx = None;
                            pending.clear();
                            fallback = Some(match LogReader::open_linear(path) {
                                Ok(r) => Box::new(
                                    ProjectedRecords::new(r, graph, labels).skipping(delivered),
                                ),
                                Err(e) => Box::new(std::iter::once(Err(e))),
                            });
                            continue;
                        }
                    }
                }
                match dec_rx.as_ref().map(|rx| rx.recv()) {
                    Some(Ok((i, b))) => {
                        pending.insert(i, b);
                    }
                    // The workers stopped early (cannot happen unless a thread panicked):
                    // treat the chunk as failed.
                    _ => {
                        pending.insert(next, None);
                    }
                }
            });
            self.check_decoded(name, Some(Format::Mcap), records, on_frame)
        })
    }

    /// The linear form of [`Checker::check_path_parallel`].
    fn check_path_parallel_linear(
        &self,
        path: &Path,
        name: &str,
        threads: usize,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        use std::collections::VecDeque;
        use std::sync::mpsc::sync_channel;
        use std::sync::{Arc, Mutex};
        const BATCH: usize = 128;
        type RawBatch = (
            usize,
            Vec<RawRecord>,
            Option<LogError>,
            Option<Arc<Projection>>,
        );
        type Batch = (usize, Vec<Result<Decoded, LogError>>);
        let graph = self.graph;
        let labels = self.opts.compare_labels;
        let full = self.full_decode;
        std::thread::scope(|s| {
            let (raw_tx, raw_rx) = sync_channel::<RawBatch>(threads * 2);
            let (dec_tx, dec_rx) = sync_channel::<Batch>(threads * 2);
            let (fmt_tx, fmt_rx) = sync_channel::<Option<Format>>(1);
            s.spawn(move || {
                let mut reader = match LogReader::open_linear(path) {
                    Ok(r) => {
                        let _ = fmt_tx.send(Some(r.format()));
                        r
                    }
                    Err(e) => {
                        let _ = fmt_tx.send(None);
                        let _ = raw_tx.send((0, Vec::new(), Some(e), None));
                        return;
                    }
                };
                let mut idx = 0;
                let mut batch = Vec::with_capacity(BATCH);
                // The projection: fixed by the last scene before the first frame (decoded
                // here too, so a batch's frames can be decoded anywhere).
                let mut scene: Option<Scene> = None;
                let mut proj: Option<Arc<Projection>> = None;
                loop {
                    match reader.next_raw() {
                        Some(Ok(r)) => {
                            if !full && proj.is_none() {
                                match r.kind {
                                    RecordKind::Scene => {
                                        if let Ok(Record::Scene(sc)) = r.decode(0) {
                                            scene = Some(sc);
                                        }
                                    }
                                    RecordKind::Frame => {
                                        // Frames decoded before: none. The batch so far holds
                                        // only scenes.
                                        proj = Some(Arc::new(Projection::new(
                                            graph,
                                            scene.as_ref(),
                                            labels,
                                        )));
                                    }
                                }
                            }
                            batch.push(r);
                            if batch.len() == BATCH {
                                let b = std::mem::replace(&mut batch, Vec::with_capacity(BATCH));
                                if raw_tx.send((idx, b, None, proj.clone())).is_err() {
                                    return;
                                }
                                idx += 1;
                            }
                        }
                        Some(Err(e)) => {
                            let _ = raw_tx.send((idx, batch, Some(e), proj.clone()));
                            return;
                        }
                        None => {
                            if !batch.is_empty() {
                                let _ = raw_tx.send((idx, batch, None, proj.clone()));
                            }
                            return;
                        }
                    }
                }
            });
            let raw_rx = Arc::new(Mutex::new(raw_rx));
            for _ in 0..threads {
                let rx = raw_rx.clone();
                let tx = dec_tx.clone();
                s.spawn(move || loop {
                    let msg = match rx.lock() {
                        Ok(g) => g.recv(),
                        Err(_) => return,
                    };
                    let Ok((idx, raws, err, proj)) = msg else {
                        return;
                    };
                    let mut out = Vec::with_capacity(raws.len() + 1);
                    let mut failed = false;
                    for r in &raws {
                        match r.decode_with(0, proj.as_deref()) {
                            Ok(rec) => out.push(Ok(rec)),
                            Err(e) => {
                                out.push(Err(e));
                                failed = true;
                                break;
                            }
                        }
                    }
                    if let (Some(e), false) = (err, failed) {
                        out.push(Err(e));
                    }
                    if tx.send((idx, out)).is_err() {
                        return;
                    }
                });
            }
            drop(raw_rx);
            drop(dec_tx);
            let format = fmt_rx.recv().ok().flatten();
            let mut pending: BTreeMap<usize, Vec<Result<Decoded, LogError>>> = BTreeMap::new();
            let mut current: VecDeque<Result<Decoded, LogError>> = VecDeque::new();
            let mut next = 0;
            let mut frames = 0usize;
            let records = std::iter::from_fn(move || loop {
                if let Some(r) = current.pop_front() {
                    return Some(match r {
                        Ok(rec) => {
                            if rec.is_frame() {
                                frames += 1;
                            }
                            Ok(rec)
                        }
                        Err(mut e) => {
                            e.frames_read = frames;
                            Err(e)
                        }
                    });
                }
                if let Some(b) = pending.remove(&next) {
                    current.extend(b);
                    next += 1;
                    continue;
                }
                match dec_rx.recv() {
                    Ok((i, b)) => {
                        pending.insert(i, b);
                    }
                    Err(_) => return None,
                }
            });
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
        let mut r = match crate::ros2::Ros2Reader::open(path, scene, clock) {
            Ok(reader) if contacts_from_geometry => self.check_records(
                name,
                None,
                reader.with_contacts_from_geometry(scene),
                on_frame,
            ),
            Ok(reader) => self.check_records(name, None, reader, on_frame),
            Err(e) => return self.check_records(name, None, std::iter::once(Err(e)), on_frame),
        };
        r.format = Some("ros2");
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
        self.check_decoded(name, Some(format), self.records(reader), on_frame)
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

    /// [`Checker::check_records`] over records some of whose frames are already states (of the
    /// layout the interpreter builds for the same scene: see [`crate::log::project`]).
    fn check_decoded(
        &self,
        name: &str,
        format: Option<Format>,
        records: impl IntoIterator<Item = Result<Decoded, LogError>>,
        on_frame: &mut dyn FnMut(&FrameView),
    ) -> LogReport {
        let mut run = Run::new(self, name);
        let mut scene: Option<Scene> = None;
        let mut interp: Option<Interpreter> = None;
        let mut error = None;
        for rec in records {
            let rec = match rec {
                Ok(r) => r,
                Err(e) => {
                    error = Some(e);
                    break;
                }
            };
            if let Decoded::Record(Record::Scene(s)) = rec {
                if interp.is_some() {
                    run.note(format!(
                        "a scene record after frame {} was ignored (the first frame fixes the scene)",
                        run.frames
                    ));
                } else {
                    scene = Some(s);
                }
                continue;
            }
            let it = interp.get_or_insert_with(|| {
                if scene.is_none() {
                    run.note(
                        "no scene record before the first frame: site sizes and joints come from the spec and the stdlib defaults".into(),
                    );
                }
                Interpreter::new(self.graph, scene.as_ref())
            });
            match rec {
                Decoded::Record(Record::Frame(f)) => {
                    let st = it.state(&f);
                    run.frame(it, f.frame, f.t, &st, &f.labels, on_frame);
                }
                Decoded::State(StateFrame {
                    frame,
                    t,
                    state,
                    labels,
                }) => run.frame(it, frame, t, &state, &labels, on_frame),
                Decoded::Record(Record::Scene(_)) => {}
            }
        }
        run.finish(format, error.map(ReadError::from))
    }
}

struct Run<'c, 'g> {
    c: &'c Checker<'g>,
    name: String,
    frames: u64,
    t_first: Option<f64>,
    t_last: Option<f64>,
    goal: Track,
    atoms: Vec<Track>,
    atom_vals: Vec<Eval>,
    subgoals: Vec<Track>,
    times: Vec<f64>,
    signals: Vec<Vec<Vec<Eval>>>,
    labels: Option<LabelReport>,
    explain: Vec<Explain>,
    last_memo: Vec<Option<Eval>>,
    last_at: Option<At>,
    notes: Vec<String>,
}

impl<'c, 'g> Run<'c, 'g> {
    fn new(c: &'c Checker<'g>, name: &str) -> Self {
        Run {
            c,
            name: name.to_string(),
            frames: 0,
            t_first: None,
            t_last: None,
            goal: Track::new(),
            atoms: vec![Track::new(); c.keys.len()],
            atom_vals: vec![Eval::UNKNOWN; c.keys.len()],
            subgoals: vec![Track::new(); c.conjuncts.len()],
            times: Vec::new(),
            signals: c
                .constraints
                .iter()
                .map(|p| vec![Vec::new(); p.args.len()])
                .collect(),
            labels: c.opts.compare_labels.then(LabelReport::default),
            explain: Vec::new(),
            last_memo: Vec::new(),
            last_at: None,
            notes: Vec::new(),
        }
    }

    fn note(&mut self, s: String) {
        if !self.notes.contains(&s) {
            self.notes.push(s);
        }
    }

    /// One frame: its `frame` field, time, state (in the interpreter's layout) and labels.
    fn frame(
        &mut self,
        it: &Interpreter,
        frame: Option<u64>,
        t: f64,
        st: &WorldState,
        labels: &BTreeMap<String, Label>,
        on_frame: &mut dyn FnMut(&FrameView),
    ) {
        let c = self.c;
        let profile = c.opts.profile;
        let number = frame.unwrap_or(self.frames);
        let at = At { frame: number, t };
        if let Some(prev) = self.t_last {
            if t < prev {
                self.note(format!(
                    "log time goes backwards at frame {number} (t={t} after t={prev}); windows use the larger time",
                ));
            }
        }
        self.frames += 1;
        self.t_first.get_or_insert(t);
        self.t_last = Some(t);
        for (i, v) in self.atom_vals.iter_mut().enumerate() {
            *v = it.atom(st, profile, evwm_compiler::graph::AtomId::from_index(i));
        }
        for (track, &v) in self.atoms.iter_mut().zip(&self.atom_vals) {
            track.push(at, v);
        }
        let memo = it.eval_all(st, profile, c.graph.goal);
        let get = |memo: &[Option<Eval>], n: NodeId| memo[n.index()].unwrap_or(Eval::UNKNOWN);
        let goal = get(&memo, c.graph.goal);
        self.goal.push(at, goal);
        for (track, &k) in self.subgoals.iter_mut().zip(&c.conjuncts) {
            track.push(at, get(&memo, k));
        }
        if !c.constraints.is_empty() {
            self.times.push(t);
            for (plan, sig) in c.constraints.iter().zip(self.signals.iter_mut()) {
                for (&a, s) in plan.args.iter().zip(sig.iter_mut()) {
                    s.push(it.eval(st, profile, a));
                }
            }
        }
        if let Some(lr) = self.labels.as_mut() {
            for (key, label) in labels {
                let want = match label {
                    Label::Bool(b) => Truth::from_bool(*b),
                    Label::Null => Truth::Unknown,
                    Label::Number(_) => {
                        lr.numeric_skipped += 1;
                        continue;
                    }
                };
                let got = if key == "check_success" {
                    goal
                } else {
                    match it.atom_text(st, profile, key) {
                        Ok(e) => e,
                        Err(e) => {
                            if !lr.unevaluable.contains_key(key) {
                                lr.unevaluable.insert(key.clone(), e.to_string());
                            }
                            continue;
                        }
                    }
                };
                lr.compared += 1;
                if got.truth == want {
                    lr.agree += 1;
                } else {
                    lr.disagree += 1;
                    if lr.disagreements.len() < MAX_DISAGREEMENTS {
                        lr.disagreements.push(Disagreement {
                            frame: number,
                            t,
                            label: key.clone(),
                            expected: want.known(),
                            got: got.truth.known(),
                            margin: finite(got.margin),
                        });
                    }
                }
            }
        }
        if c.opts.explain == Some(number) && !self.explain.iter().any(|e| e.frame == number) {
            self.explain.push(self.explain_at(&memo, at, "requested"));
        }
        on_frame(&FrameView {
            log: &self.name,
            frame: number,
            t,
            goal,
            keys: &c.keys,
            atoms: &self.atom_vals,
        });
        self.last_memo = memo;
        self.last_at = Some(at);
    }

    fn explain_at(&self, memo: &[Option<Eval>], at: At, reason: &str) -> Explain {
        let g = self.c.graph;
        let mut lines = Vec::new();
        let mut truncated = 0;
        // (node, depth, label prefix)
        let mut stack: Vec<(NodeId, usize, String)> = vec![(g.goal, 0, String::new())];
        while let Some((n, depth, prefix)) = stack.pop() {
            if lines.len() >= MAX_EXPLAIN_LINES {
                truncated += 1;
                continue;
            }
            let e = memo
                .get(n.index())
                .copied()
                .flatten()
                .unwrap_or(Eval::UNKNOWN);
            let node = &g.nodes[n];
            let head = match node {
                Node::Atom { .. } | Node::Const { .. } | Node::Derived { .. } => g.node_text(n),
                Node::Not { .. } => "not".into(),
                Node::And { .. } => "and".into(),
                Node::Or { .. } => "or".into(),
                Node::Imply { .. } => "imply".into(),
                Node::Quant { kind, vars, .. } => match kind {
                    evwm_compiler::ast::QuantKind::Forall => format!("forall {}", vars.join(" ")),
                    evwm_compiler::ast::QuantKind::Exists => format!("exists {}", vars.join(" ")),
                    evwm_compiler::ast::QuantKind::ForN(k) => {
                        format!("forn {k} {}", vars.join(" "))
                    }
                },
                Node::Pairs { n: k, vars, .. } => match k {
                    None => format!("forpairs {} {}", vars[0], vars[1]),
                    Some(k) => format!("fornpairs {k} {} {}", vars[0], vars[1]),
                },
                Node::Temporal { temporal, .. } => temporal.name().to_string(),
            };
            lines.push(ExplainLine {
                depth,
                text: format!("{prefix}{head}"),
                verdict: e.into(),
                at: self.c.at(n),
            });
            let mut kids: Vec<(NodeId, String)> = match node {
                Node::Quant {
                    vars,
                    bindings,
                    body,
                    ..
                } => body
                    .iter()
                    .zip(bindings)
                    .map(|(&b, bind)| {
                        let names: Vec<String> = vars
                            .iter()
                            .zip(bind)
                            .map(|(v, &e)| format!("{v}={}", g.entities[e].name))
                            .collect();
                        (b, format!("[{}] ", names.join(" ")))
                    })
                    .collect(),
                Node::Derived { .. } | Node::Atom { .. } | Node::Const { .. } => vec![],
                _ => node
                    .children()
                    .into_iter()
                    .map(|k| (k, String::new()))
                    .collect(),
            };
            kids.reverse();
            stack.extend(kids.into_iter().map(|(k, p)| (k, depth + 1, p)));
        }
        Explain {
            frame: at.frame,
            t: at.t,
            reason: reason.into(),
            lines,
            truncated,
        }
    }

    fn finish(mut self, format: Option<Format>, error: Option<ReadError>) -> LogReport {
        let c = self.c;
        let constraints: Vec<ConstraintReport> = c
            .constraints
            .iter()
            .zip(&self.signals)
            .map(|(plan, sig)| {
                let args: Vec<&[Eval]> = sig.iter().map(|s| s.as_slice()).collect();
                let v = temporal::evaluate(plan.op, &plan.bounds, &self.times, &args);
                ConstraintReport {
                    text: c.graph.node_text(plan.node),
                    at: c.at(plan.node),
                    op: plan.op.name().to_string(),
                    verdict: v.value.into(),
                    clipped: v.clipped,
                }
            })
            .collect();
        let subgoals: Vec<SubgoalReport> = c
            .conjuncts
            .iter()
            .zip(std::mem::take(&mut self.subgoals))
            .map(|(&k, track)| SubgoalReport {
                text: c.graph.node_text(k),
                at: c.at(k),
                reached: track.first_true.is_some(),
                track,
            })
            .collect();
        let never_reached = subgoals
            .iter()
            .filter(|s| !s.reached)
            .map(|s| s.text.clone())
            .collect();
        let mut report = LogReport {
            log: self.name.clone(),
            format: format.map(|f| match f {
                Format::Mcap => "mcap",
                Format::JsonLines => "jsonl",
            }),
            outcome: Outcome::Pass,
            frames: self.frames,
            t_first: self.t_first,
            t_last: self.t_last,
            error,
            goal: self.goal.clone(),
            atoms: c
                .keys
                .iter()
                .zip(std::mem::take(&mut self.atoms))
                .map(|(k, track)| AtomReport {
                    atom: k.clone(),
                    track,
                })
                .collect(),
            subgoals,
            never_reached,
            constraints,
            labels: self.labels.take(),
            explain: std::mem::take(&mut self.explain),
            notes: std::mem::take(&mut self.notes),
        };
        if let Some(n) = c.opts.explain {
            if self.frames > 0 && !report.explain.iter().any(|e| e.frame == n) {
                report
                    .notes
                    .push(format!("--explain {n}: the log has no frame {n}"));
            }
        }
        let satisfied = report.satisfied();
        if !satisfied {
            if let Some(at) = self.last_at {
                if !report.explain.iter().any(|e| e.frame == at.frame) {
                    let memo = std::mem::take(&mut self.last_memo);
                    report.explain.push(self.explain_at(&memo, at, "final"));
                }
            }
        }
        if report
            .labels
            .as_ref()
            .is_some_and(|l| l.compared == 0 && l.unevaluable.is_empty())
            && report.frames > 0
        {
            report
                .notes
                .push("--compare-labels: the log has no boolean or null labels to compare".into());
        }
        if report.frames == 0 && report.error.is_none() {
            report.notes.push("the log has no frames".into());
        }
        report.outcome = if report.error.is_some()
            || report.frames == 0
            || report
                .labels
                .as_ref()
                .is_some_and(|l| !l.unevaluable.is_empty())
        {
            Outcome::Error
        } else if match &report.labels {
            Some(l) => l.disagree > 0,
            None => !satisfied,
        } {
            Outcome::Fail
        } else {
            Outcome::Pass
        };
        report
    }
}

/// Run `f` over `0..n` on up to `jobs` threads; results in index order. `f` is called once per
/// index, by whichever thread takes it next.
pub fn parallel_map<T: Send>(n: usize, jobs: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Mutex;
    let next = AtomicUsize::new(0);
    let out: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(i);
                if let Ok(mut o) = out.lock() {
                    o[i] = Some(r);
                }
            });
        }
    });
    out.into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}

/// The JSON document of a run (`evwm.check/1`).
pub fn run_json(spec: &str, opts: &CheckOptions, reports: &[LogReport]) -> serde_json::Value {
    serde_json::json!({
        "format": "evwm.check/1",
        "spec": spec,
        "profile": opts.profile.name(),
        "compare_labels": opts.compare_labels,
        "outcome": reports.iter().map(|r| r.outcome).max().unwrap_or(Outcome::Pass),
        "logs": reports,
    })
}
