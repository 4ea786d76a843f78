//! A log file's records with their frames decoded, sequentially or on several threads: what
//! the checker consumes.
//!
//! [`with_decoded`] opens a file and hands a closure one iterator of [`Decoded`] records (a
//! scene, then frames decoded by the projection decoder or, with [`Decoding::full`], whole by
//! `serde_json`). With [`Decoding::threads`] > 1 the iterator is fed by threads that live as
//! long as the closure runs (hence the closure rather than a returned iterator):
//!
//! - an MCAP file with a usable summary: one thread reads chunk records, the others decompress
//!   and decode whole chunks; when a chunk or a record fails, what was yielded stands and the
//!   rest comes from a linear pass that skips the records already yielded (on one thread, the
//!   same chunk by chunk on the caller's: frames decoded straight from each decompressed chunk);
//! - anything else: one thread reads raw records and batches them, the others decode batches.
//!
//! Both go through one ordered pipeline ([`Ordered`]): at most a window of jobs is in flight
//! and results come back in job order. Records, errors, offsets and partial results are those
//! of the sequential path in every case (`tests/log_fast_decode.rs`, `tests/check_logs.rs`).

use super::project::{decode_state_bin_or_full, decode_state_or_full, Projection};
use super::{
    indexed, Decoded, Format, FrameEncoding, LogError, LogReader, ProjectedRecords, RawRecord,
    RecordKind,
};
use evwm_compiler::graph::Graph;
use evwm_stdlib::state::{Record, Scene};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::Scope;

/// A stream of decoded records; an `Err` ends it.
pub type DecodedIter<'a> = dyn Iterator<Item = Result<Decoded, LogError>> + 'a;

/// How to decode a log's frames.
#[derive(Clone, Copy)]
pub struct Decoding<'g> {
    /// The spec whose atoms the projection decoder serves.
    pub graph: &'g Graph,
    /// Keep every frame's labels (a label may name any atom, so nothing is projected away).
    pub labels: bool,
    /// Decode on this many threads (0 or 1: on the caller's).
    pub threads: usize,
    /// Decode every frame whole with `serde_json` and read MCAP linearly (the reference).
    pub full: bool,
}

/// Records of one batch on the linear parallel path.
const BATCH: usize = 128;

/// Jobs in flight per decoding thread.
const WINDOW_PER_THREAD: usize = 4;

impl<'g> Decoding<'g> {
    /// A reader's records, frames decoded as `self` says (on the caller's thread).
    pub fn records(&self, reader: LogReader) -> Box<DecodedIter<'g>> {
        if self.full {
            Box::new(reader.map(|r| r.map(Decoded::Record)))
        } else {
            Box::new(ProjectedRecords::new(reader, self.graph, self.labels))
        }
    }
}

/// Open `path` (MCAP or JSON Lines, detected from its first bytes) and call `f` with its format
/// (`None` when it could not be opened: the stream then holds the error) and its decoded
/// records.
pub fn with_decoded<R>(
    path: &Path,
    d: &Decoding,
    f: impl FnOnce(Option<Format>, &mut DecodedIter) -> R,
) -> R {
    if !d.full {
        if let Some((file, plan)) = indexed::open_indexed(path) {
            if let Some(proj) = first_projection(d, &file, &plan) {
                // Binary frames decode in about the time the checking thread takes to
                // evaluate them, so with `threads` CPUs one fewer decodes and the caller's
                // thread, evaluating, is the last; with two CPUs, none: on the 2-core machine
                // of docs/PERFORMANCE.md (binary frames), two decoders beside the checking
                // thread and one both checked slower than decoding on the checking thread
                // itself (the hand-off costs more than the decoding it moves).
                let workers = if plan.binary_frames() {
                    if d.threads > 2 {
                        d.threads - 1
                    } else {
                        0
                    }
                } else {
                    d.threads
                };
                if workers >= 1 && d.threads > 1 {
                    let d = &Decoding {
                        threads: workers,
                        ..*d
                    };
                    return chunks_parallel(path, d, &file, &plan, &proj, f);
                }
                return chunks_sequential(path, d, &file, &plan, &proj, f);
            }
        }
    }
    if d.threads > 1 {
        return linear_parallel(path, d, f);
    }
    let opened = if d.full {
        LogReader::open_linear(path)
    } else {
        LogReader::open(path)
    };
    match opened {
        Ok(r) => {
            let format = r.format();
            f(Some(format), &mut d.records(r))
        }
        Err(e) => f(None, &mut std::iter::once(Err(e))),
    }
}

/// Results of jobs decoded on scoped threads, in job order, with at most `window` jobs between
/// the producer taking one and [`Ordered::next`] handing its result back.
struct Ordered<O> {
    tokens: Option<SyncSender<()>>,
    results: Option<Receiver<(usize, O)>>,
    pending: BTreeMap<usize, O>,
    next: usize,
}

impl<O: Send> Ordered<O> {
    /// Start one producer thread iterating what `make` returns (called on that thread) and
    /// `threads` workers applying `decode` to each job.
    fn start<'s, 'e, J, I>(
        s: &'s Scope<'s, 'e>,
        threads: usize,
        make: impl FnOnce() -> I + Send + 's,
        decode: &'s (impl Fn(J) -> O + Sync),
    ) -> Self
    where
        J: Send + 's,
        I: Iterator<Item = J>,
        O: 's,
    {
        let window = threads * WINDOW_PER_THREAD;
        let (tok_tx, tok_rx) = sync_channel::<()>(window);
        for _ in 0..window {
            let _ = tok_tx.send(());
        }
        let (job_tx, job_rx) = sync_channel::<(usize, J)>(window);
        let (out_tx, out_rx) = sync_channel::<(usize, O)>(window);
        s.spawn(move || {
            for (i, job) in make().enumerate() {
                if tok_rx.recv().is_err() || job_tx.send((i, job)).is_err() {
                    return;
                }
            }
        });
        let job_rx = Arc::new(Mutex::new(job_rx));
        for _ in 0..threads {
            let rx = job_rx.clone();
            let tx = out_tx.clone();
            s.spawn(move || loop {
                let msg = match rx.lock() {
                    Ok(g) => g.recv(),
                    Err(_) => return,
                };
                let Ok((i, job)) = msg else { return };
                if tx.send((i, decode(job))).is_err() {
                    return;
                }
            });
        }
        Ordered {
            tokens: Some(tok_tx),
            results: Some(out_rx),
            pending: BTreeMap::new(),
            next: 0,
        }
    }

    /// The next job's result; `None` once every job's result was handed back (or a thread
    /// stopped early, which only a panic does).
    fn next(&mut self) -> Option<O> {
        loop {
            if let Some(o) = self.pending.remove(&self.next) {
                self.next += 1;
                if let Some(t) = &self.tokens {
                    let _ = t.send(());
                }
                return Some(o);
            }
            let (i, o) = self.results.as_ref()?.recv().ok()?;
            self.pending.insert(i, o);
        }
    }

    /// Stop the pipeline (its threads finish their current job and end).
    fn stop(&mut self) {
        self.tokens = None;
        self.results = None;
        self.pending.clear();
    }
}

/// The projection for the records before the first frame of an indexed file: the last scene
/// before it (decoded here; the workers decode it again in order). `None` when the first chunks
/// do not read or a scene does not decode (the workers then meet the same failure and the
/// linear fallback decides).
fn first_projection(
    d: &Decoding,
    f: &std::fs::File,
    plan: &indexed::ChunkPlan,
) -> Option<Projection> {
    let mut scene: Option<Scene> = None;
    for i in 0..plan.chunks.len() {
        let chunk = indexed::read_chunk(f, plan, i)?;
        let mut found = false;
        let mut bad = false;
        indexed::chunk_records(&chunk, plan, |kind, _, data| match kind {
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
    Some(Projection::new(d.graph, scene.as_ref(), d.labels))
}

/// Decode one chunk's records; `None` when the chunk or a record fails.
fn decode_chunk(
    chunk: Option<Vec<u8>>,
    plan: &indexed::ChunkPlan,
    proj: &Projection,
) -> Option<Vec<Decoded>> {
    let chunk = chunk?;
    let mut recs = Vec::new();
    let mut ok = true;
    let r = indexed::chunk_records(&chunk, plan, |kind, enc, data| {
        let rec = match (kind, enc) {
            (RecordKind::Scene, _) => serde_json::from_slice::<Scene>(data)
                .map(|s| Decoded::Record(Record::Scene(s)))
                .ok(),
            (RecordKind::Frame, FrameEncoding::Json) => decode_state_or_full(data, proj).ok(),
            (RecordKind::Frame, FrameEncoding::Binary) => decode_state_bin_or_full(data, proj).ok(),
        };
        match rec {
            Some(r) => {
                recs.push(r);
                true
            }
            None => {
                ok = false;
                false
            }
        }
    });
    (r.is_ok() && ok).then_some(recs)
}

/// The records of decoded chunks (`next` gives each chunk's records in file order, `None`
/// for one that failed, and `None` itself after the last), then, after a chunk failed, a linear
/// pass that skips the records already yielded (`stop` is called first).
fn chunk_stream<'a>(
    path: &'a Path,
    d: &Decoding<'a>,
    mut next: impl FnMut() -> Option<Option<Vec<Decoded>>> + 'a,
    mut stop: impl FnMut() + 'a,
) -> impl Iterator<Item = Result<Decoded, LogError>> + 'a {
    let mut current = VecDeque::new();
    let mut delivered = 0usize;
    let mut frames = 0usize;
    let mut fallback: Option<Box<DecodedIter>> = None;
    let (graph, labels) = (d.graph, d.labels);
    std::iter::from_fn(move || loop {
        if let Some(fb) = fallback.as_mut() {
            return fb.next().map(|r| {
                r.map_err(|mut e| {
                    e.frames_read = e.frames_read.max(frames);
                    e
                })
            });
        }
        if let Some(rec) = current.pop_front() {
            delivered += 1;
            if Decoded::is_frame(&rec) {
                frames += 1;
            }
            return Some(Ok(rec));
        }
        match next() {
            Some(Some(recs)) => current.extend(recs),
            // No chunk left.
            None => return None,
            // A chunk failed: a linear pass reads the rest.
            Some(None) => {
                stop();
                fallback = Some(match LogReader::open_linear(path) {
                    Ok(r) => Box::new(ProjectedRecords::new(r, graph, labels).skipping(delivered)),
                    Err(e) => Box::new(std::iter::once(Err(e))),
                });
            }
        }
    })
}

/// An indexed MCAP file, chunk by chunk on the caller's thread: each chunk is decompressed
/// once and its frames are decoded straight from the decompressed bytes (no copy of each
/// record, as [`LogReader`]'s record-at-a-time iterator makes); what [`chunks_parallel`] does
/// on one thread, with the same fallback.
fn chunks_sequential<R>(
    path: &Path,
    d: &Decoding,
    file: &std::fs::File,
    plan: &indexed::ChunkPlan,
    proj: &Projection,
    f: impl FnOnce(Option<Format>, &mut DecodedIter) -> R,
) -> R {
    let mut i = 0;
    let next = move || {
        if i >= plan.chunks.len() {
            return None;
        }
        let chunk = indexed::read_chunk(file, plan, i);
        i += 1;
        Some(decode_chunk(chunk, plan, proj))
    };
    let mut records = chunk_stream(path, d, next, || {});
    f(Some(Format::Mcap), &mut records)
}

/// An indexed MCAP file, chunks decoded on `d.threads` threads and yielded in file order.
fn chunks_parallel<R>(
    path: &Path,
    d: &Decoding,
    file: &std::fs::File,
    plan: &indexed::ChunkPlan,
    proj: &Projection,
    f: impl FnOnce(Option<Format>, &mut DecodedIter) -> R,
) -> R {
    let n = plan.chunks.len();
    let decode = |chunk: Option<Vec<u8>>| decode_chunk(chunk, plan, proj);
    std::thread::scope(|s| {
        // Chunks in file order, stopping after the first that does not read.
        let make = move || {
            let mut failed = false;
            (0..n).map_while(move |i| {
                if failed {
                    return None;
                }
                let chunk = indexed::read_chunk(file, plan, i);
                failed = chunk.is_none();
                Some(chunk)
            })
        };
        let pipe = std::cell::RefCell::new(Ordered::start(s, d.threads, make, &decode));
        let next = || {
            let mut p = pipe.borrow_mut();
            if p.next == n {
                return None;
            }
            // `None` from the pipeline (it stopped early, which only a panic does) is a
            // failed chunk too.
            Some(p.next().flatten())
        };
        let mut records = chunk_stream(path, d, next, || pipe.borrow_mut().stop());
        f(Some(Format::Mcap), &mut records)
    })
}

/// One batch of raw records read linearly: the records, the error that ended the file (if
/// any), and the projection their frames decode with (once the first frame fixed it).
type RawBatch = (Vec<RawRecord>, Option<LogError>, Option<Arc<Projection>>);

fn decode_batch((raws, err, proj): RawBatch) -> Vec<Result<Decoded, LogError>> {
    let mut out = Vec::with_capacity(raws.len() + 1);
    for r in &raws {
        match r.decode_with(0, proj.as_deref()) {
            Ok(rec) => out.push(Ok(rec)),
            Err(e) => {
                out.push(Err(e));
                return out;
            }
        }
    }
    out.extend(err.map(Err));
    out
}

/// Any log read linearly by one thread, batches of raw records decoded on `d.threads` threads
/// and yielded in file order.
fn linear_parallel<R>(
    path: &Path,
    d: &Decoding,
    f: impl FnOnce(Option<Format>, &mut DecodedIter) -> R,
) -> R {
    let (graph, labels, full) = (d.graph, d.labels, d.full);
    std::thread::scope(|s| {
        let (fmt_tx, fmt_rx) = sync_channel::<Option<Format>>(1);
        let make = move || {
            let mut reader = match LogReader::open_linear(path) {
                Ok(r) => {
                    let _ = fmt_tx.send(Some(r.format()));
                    Some(r)
                }
                Err(e) => {
                    let _ = fmt_tx.send(None);
                    let mut once = Some((Vec::new(), Some(e), None));
                    return Box::new(std::iter::from_fn(move || once.take()))
                        as Box<dyn Iterator<Item = RawBatch>>;
                }
            };
            // The projection: fixed by the last scene before the first frame (decoded here
            // too, so a batch's frames can be decoded anywhere).
            let mut scene: Option<Scene> = None;
            let mut proj: Option<Arc<Projection>> = None;
            Box::new(std::iter::from_fn(move || {
                let r = reader.as_mut()?;
                let mut batch = Vec::with_capacity(BATCH);
                loop {
                    match r.next_raw() {
                        Some(Ok(raw)) => {
                            if !full && proj.is_none() {
                                match raw.kind {
                                    RecordKind::Scene => {
                                        if let Ok(Record::Scene(sc)) = raw.decode(0) {
                                            scene = Some(sc);
                                        }
                                    }
                                    RecordKind::Frame => {
                                        proj = Some(Arc::new(Projection::new(
                                            graph,
                                            scene.as_ref(),
                                            labels,
                                        )));
                                    }
                                }
                            }
                            batch.push(raw);
                            if batch.len() == BATCH {
                                return Some((batch, None, proj.clone()));
                            }
                        }
                        Some(Err(e)) => {
                            reader = None;
                            return Some((batch, Some(e), proj.clone()));
                        }
                        None => {
                            reader = None;
                            return (!batch.is_empty()).then(|| (batch, None, proj.clone()));
                        }
                    }
                }
            }))
        };
        let mut pipe = Ordered::start(s, d.threads, make, &decode_batch);
        let format = fmt_rx.recv().ok().flatten();
        let mut current: VecDeque<Result<Decoded, LogError>> = VecDeque::new();
        let mut frames = 0usize;
        let mut records = std::iter::from_fn(move || loop {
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
            current.extend(pipe.next()?);
        });
        f(format, &mut records)
    })
}
