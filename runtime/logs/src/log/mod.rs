//! Reading episode logs: MCAP (channels `/evwm/scene` and `/evwm/frame`, JSON messages; zstd,
//! lz4 or uncompressed chunks) and JSON Lines (a scene record, then frame records).
//!
//! [`LogReader`] streams records with memory bounded by the largest chunk or line (at most
//! [`MAX_RECORD`] bytes). A truncated or corrupt file ends the stream with a [`LogError`] that
//! gives the byte offset where reading failed and how many frames were read before it; nothing
//! here panics on bad input. [`read_episode`] collects a whole episode and, on failure, keeps the
//! frames read so far.
//!
//! [`LogReader::open`] reads an MCAP file with a usable summary through its chunk indexes
//! ([`indexed`]), one chunk at a time; without one (a truncated file, a file written without a
//! summary), or when a chunk or record fails, it reads linearly — in the second case from the
//! start again, skipping the records already delivered — so the records, errors, offsets and
//! partial results are those of the linear pass in every case.
//!
//! [`ProjectedRecords`] decodes frames with the projection decoder ([`project`]): only the
//! values a compiled spec can read, with the full `serde_json` decoder as the fallback that
//! gives every error. [`frames::with_decoded`] is a file's decoded records, sequentially or
//! with decoding on several threads (what the checker reads).

pub mod binary;
pub mod frames;
pub mod indexed;
pub mod json;
pub mod project;

use evwm_compiler::graph::Graph;
use evwm_stdlib::state::{Frame, Record, Scene};
pub use project::Decoded;
use project::Projection;
use std::cell::Cell;
use std::collections::VecDeque;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;

/// Largest record (an MCAP record or chunk, a JSON line) a reader accepts, in bytes.
pub const MAX_RECORD: usize = 256 << 20;
/// The MCAP magic bytes.
pub const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";
pub const SCENE_TOPIC: &str = "/evwm/scene";
pub const FRAME_TOPIC: &str = "/evwm/frame";

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Mcap,
    JsonLines,
}

/// How an MCAP log's frame messages are encoded (its `/evwm/frame` channel's message encoding):
/// `json` (`evwm.frame/1`, the default, and always the scene's) or [`binary::ENCODING`]
/// (`evwm.frame.bin/1`, [`binary`]). JSON Lines logs are JSON.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FrameEncoding {
    #[default]
    Json,
    Binary,
}

impl FrameEncoding {
    /// The MCAP message encoding.
    pub fn name(self) -> &'static str {
        match self {
            FrameEncoding::Json => "json",
            FrameEncoding::Binary => binary::ENCODING,
        }
    }
}

/// Reading failed at byte `offset` (for MCAP: the bytes consumed when the failure was detected;
/// for JSON Lines: the start of the bad line), after `frames_read` frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogError {
    pub offset: u64,
    pub frames_read: usize,
    pub message: String,
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "at byte {}: {} ({} frame{} read before)",
            self.offset,
            self.message,
            self.frames_read,
            if self.frames_read == 1 { "" } else { "s" }
        )
    }
}

impl std::error::Error for LogError {}

/// Counts the bytes pulled from a reader into a shared cell (the MCAP reader owns its source).
struct Counting<R> {
    inner: R,
    count: Rc<Cell<u64>>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.set(self.count.get() + n as u64);
        Ok(n)
    }
}

enum Inner {
    Mcap {
        reader: Box<mcap::io::MessageReader<Counting<Box<dyn BufRead>>>>,
        consumed: Rc<Cell<u64>>,
        /// The encoding of the first frame message (every later one must have it).
        frames: Option<FrameEncoding>,
    },
    Lines {
        source: Box<dyn BufRead>,
        offset: u64,
        buf: Vec<u8>,
    },
    Indexed {
        file: File,
        plan: indexed::ChunkPlan,
        next_chunk: usize,
        pending: VecDeque<RawRecord>,
    },
}

/// A streaming reader of one log's records, in file order.
pub struct LogReader {
    inner: Inner,
    format: Format,
    frames_read: usize,
    done: bool,
    /// The file, when opened by path (to re-read it linearly after an indexed read fails).
    path: Option<PathBuf>,
    /// Records (scene and frame) delivered by `next_raw`.
    delivered: usize,
    /// Whether the last delivered record was a frame.
    last_frame: bool,
    /// Linear pass after an indexed one: records to read and drop (already delivered).
    skip: usize,
    /// An error to give on the next call (re-opening the file failed).
    pending_error: Option<LogError>,
}

#[derive(serde::Deserialize)]
struct Probe<'a> {
    #[serde(rename = "type", borrow)]
    kind: Option<std::borrow::Cow<'a, str>>,
}

/// Which evwm record a raw message holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordKind {
    Scene,
    Frame,
}

/// One record as read but not yet decoded: its kind, its JSON bytes and where it was read, so
/// that decoding can happen elsewhere (e.g. on other threads) with the same errors as
/// [`LogReader`]'s own iterator.
#[derive(Clone, Debug)]
pub struct RawRecord {
    pub kind: RecordKind,
    pub data: Vec<u8>,
    /// How `data` is encoded (a scene is always JSON).
    pub encoding: FrameEncoding,
    offset: u64,
    /// MCAP: `message N on /topic`, prefixed to decode errors.
    context: Option<String>,
    /// JSON Lines: the type was read from the line's first bytes; a decode failure is
    /// reported as the full probe would have reported it.
    unprobed: bool,
    /// Read through the chunk indexes: a decode failure is reported by re-reading the file
    /// linearly ([`LogReader::relinearize_last`]), so that its offset is the linear pass's.
    indexed: bool,
}

/// `{"type": "frame"` or `{"type":"scene"` (with or without the space) at the start of a line.
fn fast_kind(line: &[u8]) -> Option<RecordKind> {
    let rest = line.strip_prefix(b"{\"type\":")?;
    let rest = rest.strip_prefix(b" ").unwrap_or(rest);
    if rest.starts_with(b"\"frame\"") {
        Some(RecordKind::Frame)
    } else if rest.starts_with(b"\"scene\"") {
        Some(RecordKind::Scene)
    } else {
        None
    }
}

/// A JSON Lines record's `type`, or the error for a line that is not a typed JSON record.
fn probe(line: &[u8]) -> Result<Option<String>, String> {
    match serde_json::from_slice::<Probe>(line) {
        Ok(p) => match p.kind {
            Some(k) => Ok(Some(k.into_owned())),
            None => Err("a record without a \"type\" field".to_string()),
        },
        Err(e) => {
            let what = if e.is_eof() {
                "truncated JSON record"
            } else {
                "bad JSON record"
            };
            Err(format!("{what}: {e}"))
        }
    }
}

impl RawRecord {
    /// Whether it was read through the chunk indexes (see [`LogReader::relinearize_last`]).
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// Decode the JSON; on failure the error says `frames_read` frames were read before it.
    pub fn decode(&self, frames_read: usize) -> Result<Record, LogError> {
        self.decode_full(frames_read)
    }

    /// [`RawRecord::decode`], a frame with the projection decoder into a state of `proj`'s
    /// layout when `proj` is given (the full decoder when the scanner declines, so errors are
    /// the same).
    pub fn decode_with(
        &self,
        frames_read: usize,
        proj: Option<&Projection>,
    ) -> Result<Decoded, LogError> {
        if let (RecordKind::Frame, Some(p)) = (self.kind, proj) {
            let f = match self.encoding {
                FrameEncoding::Json => project::decode_state(&self.data, p).ok(),
                FrameEncoding::Binary => project::decode_state_bin(&self.data, p).ok(),
            };
            if let Some(f) = f {
                return Ok(Decoded::State(f));
            }
        }
        self.decode_full(frames_read).map(Decoded::Record)
    }

    fn decode_full(&self, frames_read: usize) -> Result<Record, LogError> {
        let kind = match self.kind {
            RecordKind::Scene => "scene",
            RecordKind::Frame => "frame",
        };
        let decoded = LogReader::decode(kind, self.encoding, &self.data);
        if let (Err(_), true) = (&decoded, self.unprobed) {
            if let Err(e) = probe(&self.data) {
                return Err(LogError {
                    offset: self.offset,
                    frames_read,
                    message: e,
                });
            }
        }
        match decoded {
            Ok(Some(r)) => Ok(r),
            Ok(None) => Err(LogError {
                offset: self.offset,
                frames_read,
                message: "not an evwm record".into(),
            }),
            Err(e) => Err(LogError {
                offset: self.offset,
                frames_read,
                message: match &self.context {
                    Some(c) => format!("{c}: {e}"),
                    None => e,
                },
            }),
        }
    }
}

impl LogReader {
    /// Read from any source; the format is detected from the first bytes (MCAP magic or not).
    /// An empty source is an error (it is neither format, whatever its name says).
    pub fn new(source: impl Read + 'static) -> Result<LogReader, LogError> {
        let mut source: Box<dyn BufRead> = Box::new(BufReader::with_capacity(1 << 16, source));
        let head = source.fill_buf().map_err(|e| LogError {
            offset: 0,
            frames_read: 0,
            message: format!("cannot read: {e}"),
        })?;
        if head.is_empty() {
            return Err(LogError {
                offset: 0,
                frames_read: 0,
                message: "the log is empty (0 bytes)".into(),
            });
        }
        let format = if head.starts_with(MCAP_MAGIC) {
            Format::Mcap
        } else {
            Format::JsonLines
        };
        Ok(Self::with_format(source, format))
    }

    /// Open a file (format detected from its first bytes). An MCAP file with a usable summary
    /// is read through its chunk indexes, any other linearly (see the module documentation).
    pub fn open(path: impl AsRef<Path>) -> Result<LogReader, LogError> {
        let path = path.as_ref();
        if let Some((file, plan)) = indexed::open_indexed(path) {
            let mut r = Self::with_format(Box::new(io::empty()), Format::Mcap);
            r.inner = Inner::Indexed {
                file,
                plan,
                next_chunk: 0,
                pending: VecDeque::new(),
            };
            r.path = Some(path.to_path_buf());
            return Ok(r);
        }
        Self::open_linear(path)
    }

    /// Open a file and read it linearly, ignoring any summary.
    pub fn open_linear(path: impl AsRef<Path>) -> Result<LogReader, LogError> {
        let path = path.as_ref();
        let mut r = LogReader::new(Self::open_file(path)?)?;
        r.path = Some(path.to_path_buf());
        Ok(r)
    }

    /// Whether records come through the chunk indexes (false once it fell back to a linear
    /// pass).
    pub fn is_indexed(&self) -> bool {
        matches!(self.inner, Inner::Indexed { .. })
    }

    fn open_file(path: &Path) -> Result<File, LogError> {
        File::open(path).map_err(|e| LogError {
            offset: 0,
            frames_read: 0,
            message: format!("cannot open {}: {e}", path.display()),
        })
    }

    /// Stop reading through the chunk indexes: re-read the file linearly from the start,
    /// dropping the records already delivered. With `redo_last`, the last delivered record is
    /// delivered again (its decode failed; the linear pass reports the failure at its offset).
    fn relinearize(&mut self, redo_last: bool) {
        let Some(path) = self.path.clone() else {
            return;
        };
        if redo_last && self.delivered > 0 {
            self.delivered -= 1;
            if self.last_frame {
                self.frames_read -= 1;
            }
        }
        match Self::open_file(&path) {
            Ok(f) => {
                let source: Box<dyn BufRead> = Box::new(BufReader::with_capacity(1 << 16, f));
                let r = Self::with_format(source, Format::Mcap);
                self.inner = r.inner;
                self.skip = self.delivered;
            }
            Err(e) => {
                self.inner = Inner::Lines {
                    source: Box::new(io::empty()),
                    offset: 0,
                    buf: Vec::new(),
                };
                self.done = true;
                self.pending_error = Some(e);
            }
        }
    }

    /// The last record from [`LogReader::next_raw`] was read through the chunk indexes and did
    /// not decode: re-read the file linearly up to it, so that the next `next_raw` gives it
    /// again as the linear pass reads it (decode it again for the linear pass's error).
    pub fn relinearize_last(&mut self) {
        self.relinearize(true);
    }

    fn with_format(source: Box<dyn BufRead>, format: Format) -> LogReader {
        let inner = match format {
            Format::Mcap => {
                let opts = mcap::sans_io::LinearReaderOptions::default()
                    .with_record_length_limit(MAX_RECORD);
                let consumed = Rc::new(Cell::new(0));
                let reader = mcap::io::MessageReader::new_with_options(
                    Counting {
                        inner: source,
                        count: consumed.clone(),
                    },
                    opts,
                );
                Inner::Mcap {
                    reader: Box::new(reader),
                    consumed,
                    frames: None,
                }
            }
            Format::JsonLines => Inner::Lines {
                source,
                offset: 0,
                buf: Vec::new(),
            },
        };
        LogReader {
            inner,
            format,
            frames_read: 0,
            done: false,
            path: None,
            delivered: 0,
            last_frame: false,
            skip: 0,
            pending_error: None,
        }
    }

    pub fn format(&self) -> Format {
        self.format
    }
    pub fn frames_read(&self) -> usize {
        self.frames_read
    }

    fn fail<T>(&mut self, offset: u64, message: String) -> Option<Result<T, LogError>> {
        self.done = true;
        Some(Err(LogError {
            offset,
            frames_read: self.frames_read,
            message,
        }))
    }

    fn decode(kind: &str, enc: FrameEncoding, data: &[u8]) -> Result<Option<Record>, String> {
        if enc == FrameEncoding::Binary && kind == "frame" {
            return binary::decode(data)
                .map(|f| Some(Record::Frame(f)))
                .map_err(|e| e.to_string());
        }
        if kind == "frame" && binary::looks_binary(data) {
            return Err(format!(
                "bad frame record: an {} message on a `json` channel",
                binary::ENCODING
            ));
        }
        match kind {
            "scene" => serde_json::from_slice::<Scene>(data)
                .map(|s| Some(Record::Scene(s)))
                .map_err(|e| format!("bad scene record: {e}")),
            "frame" => serde_json::from_slice::<Frame>(data)
                .map(|f| Some(Record::Frame(f)))
                .map_err(|e| format!("bad frame record: {e}")),
            _ => Ok(None),
        }
    }

    fn next_mcap(&mut self) -> Option<Result<RawRecord, LogError>> {
        loop {
            let Inner::Mcap {
                reader,
                consumed,
                frames,
            } = &mut self.inner
            else {
                return None;
            };
            let msg = reader.next()?;
            // Bytes consumed so far: a failure lies at or before this offset.
            let consumed = consumed.get();
            let msg = match msg {
                Ok(m) => m,
                Err(e) => return self.fail(consumed, format!("corrupt or truncated MCAP: {e}")),
            };
            let kind = match msg.channel.topic.as_str() {
                SCENE_TOPIC => RecordKind::Scene,
                FRAME_TOPIC => RecordKind::Frame,
                _ => continue,
            };
            let encoding = match (kind, msg.channel.message_encoding.as_str()) {
                (_, "json") => FrameEncoding::Json,
                (RecordKind::Frame, binary::ENCODING) => FrameEncoding::Binary,
                (_, other) => {
                    let also = match kind {
                        RecordKind::Frame => format!(" or `{}`", binary::ENCODING),
                        RecordKind::Scene => String::new(),
                    };
                    return self.fail(
                        consumed,
                        format!(
                            "channel {} has message encoding `{other}`; evwm reads `json`{also}",
                            msg.channel.topic
                        ),
                    );
                }
            };
            if kind == RecordKind::Frame {
                match *frames {
                    None => *frames = Some(encoding),
                    Some(first) if first != encoding => {
                        let seq = msg.sequence;
                        return self.fail(
                            consumed,
                            format!(
                                "message {seq} on {FRAME_TOPIC} is `{}` but the frames before it \
                                 are `{}`: a log mixes frame encodings",
                                encoding.name(),
                                first.name()
                            ),
                        );
                    }
                    Some(_) => {}
                }
            }
            return Some(Ok(RawRecord {
                kind,
                data: msg.data.into_owned(),
                encoding,
                offset: consumed,
                context: Some(format!("message {} on {}", msg.sequence, msg.channel.topic)),
                unprobed: false,
                indexed: false,
            }));
        }
    }

    fn next_line(&mut self) -> Option<Result<RawRecord, LogError>> {
        loop {
            let Inner::Lines {
                source,
                offset,
                buf,
            } = &mut self.inner
            else {
                return None;
            };
            buf.clear();
            let start = *offset;
            let n = match source
                .by_ref()
                .take(MAX_RECORD as u64 + 1)
                .read_until(b'\n', buf)
            {
                Ok(n) => n,
                Err(e) => return self.fail(start, format!("cannot read: {e}")),
            };
            if n == 0 {
                return None;
            }
            *offset += n as u64;
            if buf.len() > MAX_RECORD {
                return self.fail(start, format!("a line longer than {MAX_RECORD} bytes"));
            }
            let line = trim_ascii(buf);
            if line.is_empty() {
                continue;
            }
            // Fast path: a record whose first key is its type (as evwm's writer and Python's
            // json.dumps write them) is not parsed twice; a decode failure re-probes it, so
            // errors are the same either way.
            if let Some(kind) = fast_kind(line) {
                return Some(Ok(RawRecord {
                    kind,
                    data: line.to_vec(),
                    encoding: FrameEncoding::Json,
                    offset: start,
                    context: None,
                    unprobed: true,
                    indexed: false,
                }));
            }
            let kind = match probe(line) {
                Ok(k) => k,
                Err(e) => return self.fail(start, e),
            };
            let Some(kind) = kind else { continue };
            let kind = match kind.as_str() {
                "scene" => RecordKind::Scene,
                "frame" => RecordKind::Frame,
                _ => continue,
            };
            return Some(Ok(RawRecord {
                kind,
                data: line.to_vec(),
                encoding: FrameEncoding::Json,
                offset: start,
                context: None,
                unprobed: false,
                indexed: false,
            }));
        }
    }
}

fn trim_ascii(b: &[u8]) -> &[u8] {
    let start = b
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(b.len());
    let end = b
        .iter()
        .rposition(|c| !c.is_ascii_whitespace())
        .map_or(start, |i| i + 1);
    &b[start..end.max(start)]
}

impl LogReader {
    /// The next record without decoding its JSON (JSON Lines records are probed for their
    /// `type` only). Counts frame records as read; [`RawRecord::decode`] gives the same record
    /// or error as the iterator would.
    pub fn next_raw(&mut self) -> Option<Result<RawRecord, LogError>> {
        if let Some(mut e) = self.pending_error.take() {
            e.frames_read = self.frames_read;
            return Some(Err(e));
        }
        if self.done {
            return None;
        }
        let r = loop {
            let r = match (&self.inner, self.format) {
                (Inner::Indexed { .. }, _) => self.next_indexed(),
                (_, Format::Mcap) => self.next_mcap(),
                (_, Format::JsonLines) => self.next_line(),
            };
            if self.skip > 0 {
                if let Some(Ok(_)) = r {
                    self.skip -= 1;
                    continue;
                }
                self.skip = 0;
            }
            break r;
        };
        match &r {
            Some(Ok(raw)) => {
                self.delivered += 1;
                self.last_frame = raw.kind == RecordKind::Frame;
                if self.last_frame {
                    self.frames_read += 1;
                }
            }
            None => self.done = true,
            _ => {}
        }
        r
    }

    fn next_indexed(&mut self) -> Option<Result<RawRecord, LogError>> {
        loop {
            let Inner::Indexed {
                file,
                plan,
                next_chunk,
                pending,
            } = &mut self.inner
            else {
                return self.next_mcap();
            };
            if let Some(r) = pending.pop_front() {
                return Some(Ok(r));
            }
            if *next_chunk >= plan.chunks.len() {
                return None;
            }
            let i = *next_chunk;
            *next_chunk += 1;
            let offset = plan.chunks[i].0;
            let ok = indexed::read_chunk(file, plan, i).is_some_and(|chunk| {
                indexed::chunk_records(&chunk, plan, |kind, encoding, data| {
                    pending.push_back(RawRecord {
                        kind,
                        data: data.to_vec(),
                        encoding,
                        offset,
                        context: None,
                        unprobed: false,
                        indexed: true,
                    });
                    true
                })
                .is_ok()
            });
            if !ok {
                self.relinearize(false);
                if let Some(mut e) = self.pending_error.take() {
                    e.frames_read = self.frames_read;
                    return Some(Err(e));
                }
                return self.next_mcap();
            }
        }
    }
}

impl Iterator for LogReader {
    type Item = Result<Record, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        let raw = match self.next_raw()? {
            Ok(raw) => raw,
            Err(e) => return Some(Err(e)),
        };
        let is_frame = raw.kind == RecordKind::Frame;
        let before = self.frames_read - usize::from(is_frame);
        match raw.decode(before) {
            Ok(rec) => Some(Ok(rec)),
            Err(_) if raw.indexed => {
                self.relinearize_last();
                self.next()
            }
            Err(e) => {
                self.frames_read = before;
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

/// A whole episode: its scene (if the log has one) and its frames in order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    pub scene: Option<Scene>,
    pub frames: Vec<Frame>,
}

/// A read that failed part way: the error and everything read before it.
#[derive(Clone, Debug)]
pub struct PartialRead {
    pub error: LogError,
    pub episode: Episode,
}

impl fmt::Display for PartialRead {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        self.error.fmt(f)
    }
}

impl std::error::Error for PartialRead {}

/// Collect every record of a reader. A second scene record replaces the first.
pub fn collect(reader: LogReader) -> Result<Episode, Box<PartialRead>> {
    let mut ep = Episode::default();
    for rec in reader {
        match rec {
            Ok(Record::Scene(s)) => ep.scene = Some(s),
            Ok(Record::Frame(f)) => ep.frames.push(f),
            Err(error) => return Err(Box::new(PartialRead { error, episode: ep })),
        }
    }
    Ok(ep)
}

/// Read a whole log file (MCAP or JSON Lines).
pub fn read_episode(path: impl AsRef<Path>) -> Result<Episode, Box<PartialRead>> {
    let reader = LogReader::open(path).map_err(|error| {
        Box::new(PartialRead {
            error,
            episode: Episode::default(),
        })
    })?;
    collect(reader)
}

/// The records of a [`LogReader`], frames decoded with the projection decoder into states of
/// the layout of `graph` and the last scene record before the first frame (the layout the
/// checker's interpreter builds), keeping everything when `labels` (a label may name any atom).
/// Records, errors and partial results are the plain iterator's.
pub struct ProjectedRecords<'g> {
    reader: LogReader,
    graph: &'g Graph,
    labels: bool,
    scene: Option<Scene>,
    proj: Option<Arc<Projection>>,
    /// Records to read (scenes still seen, for the projection) and not yield.
    skip: usize,
    done: bool,
}

impl<'g> ProjectedRecords<'g> {
    pub fn new(reader: LogReader, graph: &'g Graph, labels: bool) -> Self {
        ProjectedRecords {
            reader,
            graph,
            labels,
            scene: None,
            proj: None,
            skip: 0,
            done: false,
        }
    }

    /// Read and drop the first `n` records (they were delivered by someone else).
    pub fn skipping(mut self, n: usize) -> Self {
        self.skip = n;
        self
    }

    pub fn format(&self) -> Format {
        self.reader.format()
    }

    /// The projection, once the first frame fixed it.
    pub fn projection(&self) -> Option<&Arc<Projection>> {
        self.proj.as_ref()
    }
}

impl Iterator for ProjectedRecords<'_> {
    type Item = Result<Decoded, LogError>;
    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if self.done {
                return None;
            }
            let raw = match self.reader.next_raw()? {
                Ok(raw) => raw,
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            };
            let is_frame = raw.kind == RecordKind::Frame;
            if is_frame && self.proj.is_none() {
                self.proj = Some(Arc::new(Projection::new(
                    self.graph,
                    self.scene.as_ref(),
                    self.labels,
                )));
            }
            let skipping = self.skip > 0;
            if skipping {
                self.skip -= 1;
                // A skipped frame needs no decoding; a skipped scene before the first frame
                // still decides the projection.
                if is_frame || self.proj.is_some() {
                    continue;
                }
            }
            let before = self.reader.frames_read() - usize::from(is_frame);
            match raw.decode_with(before, self.proj.as_deref()) {
                Ok(rec) => {
                    if let (Decoded::Record(Record::Scene(s)), None) = (&rec, &self.proj) {
                        self.scene = Some(s.clone());
                    }
                    if skipping {
                        continue;
                    }
                    return Some(Ok(rec));
                }
                Err(_) if raw.is_indexed() => {
                    self.reader.relinearize_last();
                    if skipping {
                        self.skip += 1;
                    }
                }
                Err(e) => {
                    self.done = true;
                    return Some(Err(e));
                }
            }
        }
    }
}
