//! Reading an MCAP log through its summary: the chunk indexes locate every chunk, so chunks can
//! be read one at a time (or handed to other threads) without a pass over the data section's
//! bytes, and memory stays bounded by the chunks in flight.
//!
//! [`plan`] reads the footer and the summary section record by record (keeping 16 bytes per
//! chunk, so a log of any length is planned in little memory) and checks the chunk indexes
//! against the file: the data section must be exactly the indexed chunks and
//! records between them that are not messages or chunks, each of which parses (the same checks
//! a linear pass makes on them). Anything else — no summary (a truncated file), a corrupt one,
//! an index that does not match the file, loose messages outside chunks, a chunk longer than
//! [`super::MAX_RECORD`] — gives `None`, and the caller reads the file linearly.
//!
//! Chunks are read in file order and their messages in stored order: the order of a linear
//! pass, so both paths give the same records (for evwm's writer and for LIBERO's logs, file
//! order is log-time order). [`chunk_records`] decodes one chunk with mcap's own linear reader
//! (the same decompression and options as the linear pass). A chunk that fails, or a record
//! that does not decode, is not reported from here: the caller re-reads the file linearly from
//! the start, skipping the records already delivered, so errors, their byte offsets and partial
//! results are exactly those of the linear pass.

use super::{binary, FrameEncoding, RecordKind, FRAME_TOPIC, MAX_RECORD, MCAP_MAGIC, SCENE_TOPIC};
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

/// How messages on one channel are treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Chan {
    /// `/evwm/scene` (JSON messages) or `/evwm/frame` (JSON or `evwm.frame.bin/1`).
    Evwm(RecordKind, FrameEncoding),
    /// Another topic: skipped.
    Other,
}

impl ChunkPlan {
    /// Whether the log's frames are in the binary encoding (`evwm.frame.bin/1`).
    pub fn binary_frames(&self) -> bool {
        self.channels
            .values()
            .any(|c| *c == Chan::Evwm(RecordKind::Frame, FrameEncoding::Binary))
    }
}

/// Where every chunk of a log lies, and what its channels carry.
#[derive(Clone, Debug)]
pub struct ChunkPlan {
    /// `(offset, length)` of each chunk record, in file order.
    pub chunks: Vec<(u64, u64)>,
    channels: HashMap<u16, Chan>,
}

const FOOTER_AND_MAGIC: u64 = 1 + 8 + 8 + 8 + 4 + 8;

fn read_at(f: &mut BufReader<&File>, pos: &mut u64, at: u64, buf: &mut [u8]) -> Option<()> {
    if *pos != at {
        let delta = at as i128 - *pos as i128;
        if let Ok(d) = i64::try_from(delta) {
            f.seek_relative(d).ok()?;
        } else {
            f.seek(SeekFrom::Start(at)).ok()?;
        }
    }
    f.read_exact(buf).ok()?;
    *pos = at + buf.len() as u64;
    Some(())
}

/// Open `path` if it is an MCAP file (it starts with the magic) with a usable summary: the
/// file and its chunk plan. `None` for anything else, which is read linearly.
pub fn open_indexed(path: &Path) -> Option<(File, ChunkPlan)> {
    let mut f = File::open(path).ok()?;
    let mut head = [0u8; 8];
    f.read_exact(&mut head).ok()?;
    if head != MCAP_MAGIC {
        return None;
    }
    let plan = plan(&f)?;
    Some((f, plan))
}

/// The chunk plan of an MCAP file, or `None` when it has no usable summary (see the module
/// documentation). Reads only the footer, the summary and the records between chunks.
pub fn plan(file: &File) -> Option<ChunkPlan> {
    let mut f: &File = file;
    let size = f.seek(SeekFrom::End(0)).ok()?;
    if size < MCAP_MAGIC.len() as u64 + FOOTER_AND_MAGIC {
        return None;
    }
    // The footer: where the summary starts, which is where the data section ends.
    let mut footer = [0u8; FOOTER_AND_MAGIC as usize];
    f.seek(SeekFrom::Start(size - FOOTER_AND_MAGIC)).ok()?;
    f.read_exact(&mut footer).ok()?;
    if footer[0] != op::FOOTER || footer[1..9] != 20u64.to_le_bytes() || &footer[29..] != MCAP_MAGIC
    {
        return None;
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().ok()?);
    if summary_start == 0 || summary_start > size - FOOTER_AND_MAGIC {
        return None;
    }
    // The summary section, record by record (each must parse, as on a linear pass), keeping
    // only where each chunk lies (16 bytes a chunk) and what each channel carries.
    let footer_start = size - FOOTER_AND_MAGIC;
    let mut r = BufReader::with_capacity(1 << 16, file);
    let mut pos = r.seek(SeekFrom::Start(summary_start)).ok()?;
    let mut at = summary_start;
    let mut chunks: Vec<(u64, u64)> = Vec::new();
    let mut channels: HashMap<u16, Chan> = HashMap::new();
    let mut frame_encoding: Option<FrameEncoding> = None;
    let mut body = Vec::new();
    while at < footer_start {
        let mut head = [0u8; 9];
        read_at(&mut r, &mut pos, at, &mut head)?;
        let len = u64::from_le_bytes(head[1..9].try_into().ok()?);
        let end = at.checked_add(9)?.checked_add(len)?;
        if end > footer_start || len > MAX_RECORD as u64 {
            return None;
        }
        body.resize(len as usize, 0);
        read_at(&mut r, &mut pos, at + 9, &mut body)?;
        match mcap::parse_record(head[0], &body).ok()? {
            Record::ChunkIndex(c) => chunks.push((c.chunk_start_offset, c.chunk_length)),
            Record::Channel(ch) => {
                let enc = match ch.message_encoding.as_str() {
                    "json" => Some(FrameEncoding::Json),
                    binary::ENCODING => Some(FrameEncoding::Binary),
                    _ => None,
                };
                // An evwm channel in another encoding (a binary scene), or frame channels in two
                // encodings, is an error the linear pass reports.
                let kind = match (ch.topic.as_str(), enc) {
                    (SCENE_TOPIC, Some(FrameEncoding::Json)) => {
                        Chan::Evwm(RecordKind::Scene, FrameEncoding::Json)
                    }
                    (FRAME_TOPIC, Some(e)) => {
                        if frame_encoding.is_some_and(|f| f != e) {
                            return None;
                        }
                        frame_encoding = Some(e);
                        Chan::Evwm(RecordKind::Frame, e)
                    }
                    (SCENE_TOPIC | FRAME_TOPIC, _) => return None,
                    _ => Chan::Other,
                };
                channels.insert(ch.id, kind);
            }
            Record::Message { .. } | Record::Chunk { .. } => return None,
            _ => {}
        }
        at = end;
    }
    if at != footer_start || chunks.is_empty() {
        return None;
    }
    chunks.sort_unstable();
    // The data section: the indexed chunks, and between them only records that are neither
    // messages nor chunks and that parse.
    let mut magic = [0u8; 8];
    read_at(&mut r, &mut pos, 0, &mut magic)?;
    if magic != MCAP_MAGIC {
        return None;
    }
    let mut at = MCAP_MAGIC.len() as u64;
    let mut next = 0;
    while at < summary_start {
        let mut head = [0u8; 9];
        read_at(&mut r, &mut pos, at, &mut head)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().ok()?);
        let end = at.checked_add(9)?.checked_add(len)?;
        if end > summary_start || len > MAX_RECORD as u64 {
            return None;
        }
        if let Some(&(offset, length)) = chunks.get(next) {
            if at == offset {
                if opcode != op::CHUNK || length != len + 9 {
                    return None;
                }
                next += 1;
                at = end;
                continue;
            }
            if at > offset {
                return None;
            }
        }
        if opcode == op::CHUNK || opcode == op::MESSAGE {
            return None;
        }
        body.resize(len as usize, 0);
        read_at(&mut r, &mut pos, at + 9, &mut body)?;
        mcap::parse_record(opcode, &body).ok()?;
        at = end;
    }
    if next != chunks.len() || at != summary_start {
        return None;
    }
    Some(ChunkPlan { chunks, channels })
}

/// Read chunk `i`'s whole record (opcode, length, body).
pub fn read_chunk(file: &File, plan: &ChunkPlan, i: usize) -> Option<Vec<u8>> {
    let (offset, length) = *plan.chunks.get(i)?;
    let mut f: &File = file;
    f.seek(SeekFrom::Start(offset)).ok()?;
    let mut buf = vec![0u8; usize::try_from(length).ok()?];
    f.read_exact(&mut buf).ok()?;
    Some(buf)
}

/// A chunk that does not decompress or parse, or names a channel the summary lacks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadChunk;

/// The evwm messages of one chunk record, in stored order, handed to `each` (which returns
/// false to stop). [`BadChunk`] when the chunk does not decompress or parse, or a message names
/// a channel the summary lacks: the caller then falls back to the linear pass.
pub fn chunk_records(
    chunk: &[u8],
    plan: &ChunkPlan,
    mut each: impl FnMut(RecordKind, FrameEncoding, &[u8]) -> bool,
) -> Result<(), BadChunk> {
    let mut lr = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(MAX_RECORD),
    );
    let mut rest = chunk;
    while let Some(ev) = lr.next_event() {
        match ev.map_err(|_| BadChunk)? {
            LinearReadEvent::ReadRequest(n) => {
                let k = n.min(rest.len());
                lr.insert(k).copy_from_slice(&rest[..k]);
                lr.notify_read(k);
                rest = &rest[k..];
            }
            LinearReadEvent::Record { data, opcode } => {
                // Every record parses, as the linear pass requires.
                let rec = mcap::parse_record(opcode, data).map_err(|_| BadChunk)?;
                let mcap::records::Record::Message { header, data } = rec else {
                    continue;
                };
                match plan.channels.get(&header.channel_id) {
                    Some(Chan::Evwm(kind, enc)) => {
                        if !each(*kind, *enc, &data) {
                            return Ok(());
                        }
                    }
                    Some(Chan::Other) => {}
                    None => return Err(BadChunk),
                }
            }
        }
    }
    Ok(())
}
