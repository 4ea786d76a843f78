//! What a check reports: per-log [`LogReport`]s (tracks of the goal, atoms and subgoals with
//! bounded [`Timeline`]s, constraints, label comparisons, explanations), the per-frame
//! [`FrameView`] and the run's JSON document. Data only: [`super::run`] fills them.

use super::{CheckOptions, TIMELINE_BINS};
#[allow(unused_imports)] // for the documentation links
use super::{MAX_DISAGREEMENTS, MAX_EXPLAIN_LINES};
use crate::log::LogError;
use evwm_stdlib::kernels::{Eval, Truth};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;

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
/// finite number, or null when the verdict is unknown or the margin is not finite (a margin is
/// a signed distance to a decision that was made: positive iff true).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verdict {
    pub value: Option<bool>,
    pub margin: Option<f64>,
}

impl From<Eval> for Verdict {
    fn from(e: Eval) -> Verdict {
        Verdict {
            value: e.truth.known(),
            margin: known_margin(e),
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

/// The margin of a known verdict, if finite (unknown verdicts have none).
pub(crate) fn known_margin(e: Eval) -> Option<f64> {
    (e.truth != Truth::Unknown)
        .then_some(e.margin)
        .and_then(finite)
}

pub(crate) fn finite(x: f64) -> Option<f64> {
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
    /// Per bin: the log times of its first and last frame.
    pub times: Vec<[f64; 2]>,
    /// Per bin: the least and greatest margin of its frames with a known verdict (`None` when
    /// every frame of the bin is unknown or has no finite margin).
    pub margins: Vec<Option<[f64; 2]>>,
}

impl Timeline {
    pub const FALSE: u8 = 1;
    pub const UNKNOWN: u8 = 2;
    pub const TRUE: u8 = 4;

    pub(crate) fn new() -> Self {
        Timeline {
            frames: 0,
            frames_per_bin: 1,
            bins: Vec::new(),
            times: Vec::new(),
            margins: Vec::new(),
        }
    }

    /// One frame at log time `time`: its verdict and, when the verdict is known, its margin.
    pub(crate) fn push(&mut self, t: Truth, time: f64, margin: Option<f64>) {
        let mut idx = (self.frames / self.frames_per_bin) as usize;
        if idx >= TIMELINE_BINS {
            self.bins = self
                .bins
                .chunks(2)
                .map(|c| c.iter().fold(0, |a, b| a | b))
                .collect();
            self.times = self
                .times
                .chunks(2)
                .map(|c| [c[0][0], c[c.len() - 1][1]])
                .collect();
            self.margins = self
                .margins
                .chunks(2)
                .map(|c| c.iter().fold(None, |a, &b| merge_range(a, b)))
                .collect();
            self.frames_per_bin *= 2;
            idx = (self.frames / self.frames_per_bin) as usize;
        }
        if idx >= self.bins.len() {
            self.bins.resize(idx + 1, 0);
            self.times.resize(idx + 1, [time, time]);
            self.margins.resize(idx + 1, None);
        }
        self.bins[idx] |= Self::bit(t);
        self.times[idx][1] = time;
        let m = margin.filter(|m| m.is_finite() && t != Truth::Unknown);
        self.margins[idx] = merge_range(self.margins[idx], m.map(|m| [m, m]));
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

fn merge_range(a: Option<[f64; 2]>, b: Option<[f64; 2]>) -> Option<[f64; 2]> {
    match (a, b) {
        (Some(a), Some(b)) => Some([a[0].min(b[0]), a[1].max(b[1])]),
        (a, None) => a,
        (None, b) => b,
    }
}

/// Serialized compactly: `{"frames", "frames_per_bin", "bins": "##..+"}` (the per-bin times and
/// margins are for the SVG timeline and are not serialized).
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
    /// Smallest and largest finite margins of the frames with a known verdict.
    pub min_margin: Option<f64>,
    pub max_margin: Option<f64>,
    pub timeline: Timeline,
    #[serde(skip)]
    prev: Option<Truth>,
}

impl Track {
    pub(crate) fn new() -> Self {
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

    pub(crate) fn push(&mut self, at: At, e: Eval) {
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
        if e.truth != Truth::Unknown && e.margin.is_finite() {
            self.min_margin = Some(self.min_margin.map_or(e.margin, |m| m.min(e.margin)));
            self.max_margin = Some(self.max_margin.map_or(e.margin, |m| m.max(e.margin)));
        }
        self.last = e.into();
        self.timeline.push(e.truth, at.t, Some(e.margin));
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
    /// Likely mistakes in the input that leave verdicts unknown (e.g. a ROS 2 scene file's
    /// mapping naming a tf frame the bag never publishes), each once. Left out of the JSON
    /// when empty.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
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
