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
//! order is log-time order). [`chunk_records`] walks one zstd chunk by hand from a reused
//! buffer, as strictly as mcap's own linear reader (which it uses for any other compression). A chunk that fails, or a record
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
    match zstd_chunk_records(chunk, plan, &mut each) {
        Walked::Done(r) => r,
        Walked::NotZstd => linear_chunk_records(chunk, plan, each),
    }
}

/// What [`zstd_chunk_records`] made of a chunk.
enum Walked {
    /// It walked the chunk (or found it bad).
    Done(Result<(), BadChunk>),
    /// The chunk is not zstd-compressed (or its decompression buffer is busy): the caller
    /// walks it with mcap's `LinearReader`.
    NotZstd,
}

thread_local! {
    /// One zstd decompressor and its output buffer per thread, reused from chunk to chunk.
    static ZSTD: std::cell::RefCell<Option<(zstd::bulk::Decompressor<'static>, Vec<u8>)>> =
        const { std::cell::RefCell::new(None) };
}

/// [`chunk_records`] for a zstd chunk, by hand: the chunk's header (start and end time,
/// uncompressed size and CRC, compression, records length), its records decompressed into the
/// thread's reused buffer (no zero-fill, no copy of the compressed bytes), then each record
/// (opcode, u64 length, body) walked in place. Messages are cut by hand (channel, sequence,
/// log and publish time, data); schemas and channels go through `mcap::parse_record`, as in
/// the linear reader, and any other record makes the chunk bad. It is at least as strict as the linear reader: a header or record that
/// does not fit, a decompressed size that differs from the header's, or bytes after the last
/// record make the chunk bad (and the caller's linear re-read reports what is wrong). The CRC
/// is not checked, as the linear reader's options here do not check it either.
fn zstd_chunk_records(
    chunk: &[u8],
    plan: &ChunkPlan,
    each: &mut impl FnMut(RecordKind, FrameEncoding, &[u8]) -> bool,
) -> Walked {
    let bad = Walked::Done(Err(BadChunk));
    let u64_at = |b: &[u8], i: usize| -> Option<u64> {
        Some(u64::from_le_bytes(b.get(i..i + 8)?.try_into().ok()?))
    };
    let u32_at = |b: &[u8], i: usize| -> Option<u32> {
        Some(u32::from_le_bytes(b.get(i..i + 4)?.try_into().ok()?))
    };
    // The chunk record: opcode, length, body.
    if chunk.first() != Some(&op::CHUNK) {
        return bad;
    }
    let Some(len) = u64_at(chunk, 1) else {
        return bad;
    };
    let body = &chunk[9..];
    if len != body.len() as u64 {
        return bad;
    }
    let (Some(size), Some(clen)) = (u64_at(body, 16), u32_at(body, 28)) else {
        return bad;
    };
    let c0 = 32usize;
    let Some(compression) = c0
        .checked_add(clen as usize)
        .and_then(|end| body.get(c0..end))
    else {
        return bad;
    };
    if compression != b"zstd" {
        return Walked::NotZstd;
    }
    let r0 = c0 + clen as usize;
    let Some(rlen) = u64_at(body, r0) else {
        return bad;
    };
    let compressed = &body[r0 + 8..];
    if rlen != compressed.len() as u64 || size > MAX_RECORD as u64 {
        return bad;
    }
    let size = size as usize;
    ZSTD.with(|cell| {
        let Ok(mut slot) = cell.try_borrow_mut() else {
            return Walked::NotZstd;
        };
        if slot.is_none() {
            match zstd::bulk::Decompressor::new() {
                Ok(d) => *slot = Some((d, Vec::new())),
                Err(_) => return Walked::NotZstd,
            }
        }
        let Some((dec, out)) = slot.as_mut() else {
            return Walked::NotZstd;
        };
        out.clear();
        out.reserve(size);
        match dec.decompress_to_buffer(compressed, out) {
            Ok(n) if n == size && out.len() == size => {}
            _ => return bad,
        }
        Walked::Done(walk_records(out, plan, each))
    })
}

/// The records of a decompressed chunk, walked in place (see [`zstd_chunk_records`]).
fn walk_records(
    out: &[u8],
    plan: &ChunkPlan,
    each: &mut impl FnMut(RecordKind, FrameEncoding, &[u8]) -> bool,
) -> Result<(), BadChunk> {
    let mut i = 0usize;
    while i < out.len() {
        let head = out.get(i..i + 9).ok_or(BadChunk)?;
        let opcode = head[0];
        let len = u64::from_le_bytes(head[1..9].try_into().map_err(|_| BadChunk)?);
        let start = i + 9;
        let end = usize::try_from(len)
            .ok()
            .filter(|&l| l <= MAX_RECORD)
            .and_then(|l| start.checked_add(l))
            .filter(|&e| e <= out.len())
            .ok_or(BadChunk)?;
        let rec = &out[start..end];
        i = end;
        if opcode == op::MESSAGE {
            // channel u16, sequence u32, log time u64, publish time u64, then the data
            if rec.len() < 22 {
                return Err(BadChunk);
            }
            let channel = u16::from_le_bytes([rec[0], rec[1]]);
            match plan.channels.get(&channel) {
                Some(Chan::Evwm(kind, enc)) => {
                    if !each(*kind, *enc, &rec[22..]) {
                        return Ok(());
                    }
                }
                Some(Chan::Other) => {}
                None => return Err(BadChunk),
            }
        } else if opcode == op::SCHEMA || opcode == op::CHANNEL {
            // Every record parses, as the linear pass requires.
            mcap::parse_record(opcode, rec).map_err(|_| BadChunk)?;
        } else {
            // Nothing else belongs in a chunk: the linear re-read says what it makes of it.
            return Err(BadChunk);
        }
    }
    Ok(())
}

/// [`chunk_records`] through mcap's `LinearReader` (any compression it reads).
fn linear_chunk_records(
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every message of `chunk` as `chunk_records`'s two walks see it, or `None` if bad.
    fn walk(chunk: &[u8], plan: &ChunkPlan, by_hand: bool) -> Option<Vec<Vec<u8>>> {
        let mut got = Vec::new();
        let mut each = |_: RecordKind, _: FrameEncoding, d: &[u8]| {
            got.push(d.to_vec());
            true
        };
        let r = if by_hand {
            match zstd_chunk_records(chunk, plan, &mut each) {
                Walked::Done(r) => r,
                Walked::NotZstd => panic!("a zstd chunk"),
            }
        } else {
            linear_chunk_records(chunk, plan, each)
        };
        r.ok().map(|_| got)
    }

    /// A chunk record holding `records` (already-framed inner records), zstd-compressed.
    fn zstd_chunk(records: &[u8], size: Option<u64>) -> Vec<u8> {
        let comp = zstd::bulk::compress(records, 3).unwrap();
        let mut body = Vec::new();
        body.extend(0u64.to_le_bytes());
        body.extend(0u64.to_le_bytes());
        body.extend(size.unwrap_or(records.len() as u64).to_le_bytes());
        body.extend(0u32.to_le_bytes());
        body.extend(4u32.to_le_bytes());
        body.extend(b"zstd");
        body.extend((comp.len() as u64).to_le_bytes());
        body.extend(comp);
        let mut c = vec![op::CHUNK];
        c.extend((body.len() as u64).to_le_bytes());
        c.extend(body);
        c
    }

    /// The hand walk of a zstd chunk gives the linear reader's messages, or calls the chunk
    /// bad (the caller then re-reads linearly, so a stricter walk costs time, never a
    /// different answer): on every chunk of a fixture log as written, and on its records
    /// mutated byte by byte and re-compressed (lengths, opcodes, channel ids, truncations),
    /// and on a chunk whose header misstates the decompressed size.
    #[test]
    fn the_hand_walk_agrees_with_the_linear_reader() {
        let dir =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/libero-logs");
        let mut logs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .flat_map(|e| std::fs::read_dir(e.unwrap().path()).unwrap())
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        logs.sort();
        assert!(!logs.is_empty());
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        let (mut chunks, mut mutated, mut bad) = (0, 0, 0);
        for log in logs.iter().take(4) {
            let file = File::open(log).unwrap();
            let Some(plan) = plan(&file) else { continue };
            for i in 0..plan.chunks.len() {
                let chunk = read_chunk(&file, &plan, i).unwrap();
                let want = walk(&chunk, &plan, false);
                assert!(want.is_some(), "{} chunk {i}", log.display());
                assert_eq!(
                    walk(&chunk, &plan, true),
                    want,
                    "{} chunk {i}",
                    log.display()
                );
                chunks += 1;
                // The decompressed records, mutated and re-compressed.
                let clen = u32::from_le_bytes(chunk[9 + 28..9 + 32].try_into().unwrap()) as usize;
                let comp = &chunk[9 + 32 + clen + 8..];
                let records = zstd::stream::decode_all(comp).unwrap();
                assert_eq!(walk(&zstd_chunk(&records, None), &plan, true), want);
                for _ in 0..12 {
                    let mut m = records.clone();
                    // Half the edits among the first 64 bytes (the first records' heads).
                    let span = if next() % 2 == 0 {
                        m.len().min(64)
                    } else {
                        m.len()
                    };
                    let at = (next() % span as u64) as usize;
                    match next() % 3 {
                        0 => m[at] ^= 1 << (next() % 8),
                        1 => m[at] = next() as u8,
                        _ => m.truncate(at),
                    }
                    let c = zstd_chunk(&m, None);
                    let (hand, linear) = (walk(&c, &plan, true), walk(&c, &plan, false));
                    if hand.is_some() {
                        assert_eq!(hand, linear, "{} chunk {i}", log.display());
                    } else {
                        bad += 1;
                    }
                    mutated += 1;
                }
                let wrong = zstd_chunk(&records, Some(records.len() as u64 + 1));
                assert_eq!(walk(&wrong, &plan, true), None);
            }
        }
        assert!(
            chunks >= 4 && mutated >= 48,
            "{chunks} chunks, {mutated} mutations"
        );
        assert!(bad > 0, "no mutation made a chunk bad");
    }
}
