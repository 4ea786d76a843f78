//! `evwm check` throughput and memory on generated LIBERO-sized logs.
//!
//! `cargo bench -p evwm-tests --bench check` writes logs of 100 000 and 1 000 000 frames (set
//! `EVWM_BENCH_FRAMES=N,M,...` for other sizes) into `target/tmp/`, MCAP (zstd) and JSON Lines,
//! by cycling the frames of a LIBERO fixture episode (21 poses, cabinet and stove joints,
//! contacts, the action; the producer's label grid is dropped) with fresh times and frame
//! numbers. For each file it runs, each in a fresh child process so that peak memory (VmHWM)
//! is that run's alone:
//!
//! - `floor`: read and decode every record whole with `serde_json` (`LogReader`, typed
//!   `Frame`s) — the least a check that decodes every value must do;
//! - `check-serde`: `Checker::check_path` with the task's LIBERO spec decoding every frame
//!   whole with `serde_json` and reading MCAP linearly (`with_full_decode`, the reference the
//!   fast path is tested against; what `check` did before the projection decoder);
//! - `check`: `Checker::check_path` with the task's LIBERO spec (goal, init and their atoms,
//!   summaries, timelines), the library path `evwm check` runs: MCAP through the chunk indexes,
//!   frames with the projection decoder (`log::project`), decoding on the checking thread;
//! - `check-par`: `check` with decoding on two threads (`decode_threads: 2`; for MCAP, whole
//!   chunks decompressed and decoded in parallel), what `evwm check` does for one log on two
//!   CPUs;
//! - `check+constraints`: `check` with `tests/data/check/drawer_constraints.bddl`, whose five
//!   trajectory constraints keep their operand signals (O(frames) memory by design);
//! - `scan-floor` and `scan-floor-2` (MCAP only): the *scan floor*, the least any reader of
//!   the file must do — walk the data section's records, decompress every zstd chunk (into one
//!   reused buffer per thread), walk the records inside it and scan each message's bytes forward to
//!   its last `}` (memchr's vectorised search over the whole message), nothing else: no JSON
//!   grammar, no number, no check. `scan-floor` on one thread, `scan-floor-2` with the chunks
//!   split between two threads. `evwm check` is reported as a fraction of it.
//!
//! With `bin` in `EVWM_BENCH_FORMATS` (not by default) it also writes and times
//! `evwm-check-bench-N.bin.mcap`: the same frames in the binary frame encoding
//! `evwm.frame.bin/1` (`runtime/logs/schema/evwm.frame.bin.md`); its scan floor finds each
//! message by its record length and checks its magic (a binary message's end is its record's
//! end, so there is no byte scan), and `floor` decodes every frame whole.
//!
//! `EVWM_BENCH_MODES=scan-floor,check,...` runs only those modes; `EVWM_BENCH_FORMATS=mcap`
//! only the MCAP file.
//!
//! Output: one line per run with frames/s and peak RSS (`EVWM_BENCH_REPEAT=N`: the fastest of N
//! runs of each, the one least disturbed by other work on the machine). Deterministic input; wall-clock numbers
//! are what this machine gave (see docs/PERFORMANCE.md, `## Check`).

use evwm_logs::check::{CheckOptions, Checker};

/// The allocator the `evwm` binary uses.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;
use evwm_logs::log::FrameEncoding;
use evwm_logs::log::LogReader;
use evwm_logs::record::{JsonlLogWriter, LogInfo, McapLogWriter};
use evwm_tests::{cycled_frame, fixture_episode, shared};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const TASK: &str = "open_the_top_drawer_and_put_the_bowl_inside";

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn generate(n: usize, mcap: &Path, jsonl: &Path) {
    let ep = fixture_episode();
    let scene = ep.scene.clone().expect("scene");
    let info = LogInfo {
        task: Some(TASK.into()),
        source: Some("evwm check bench (fixture frames cycled)".into()),
        spec: None,
    };
    let m = std::io::BufWriter::new(std::fs::File::create(mcap).unwrap());
    let j = std::io::BufWriter::new(std::fs::File::create(jsonl).unwrap());
    let mut mw = McapLogWriter::new(m, &info).unwrap();
    let mut jw = JsonlLogWriter::new(j);
    mw.scene(&scene).unwrap();
    jw.scene(&scene).unwrap();
    for i in 0..n {
        let mut f = cycled_frame(&ep, i);
        f.labels.clear();
        mw.frame(&f).unwrap();
        jw.frame(&f).unwrap();
    }
    mw.finish().unwrap();
    jw.finish().unwrap();
}

/// The frames of [`generate`] in the binary frame encoding, into `bin`.
fn generate_binary(n: usize, bin: &Path) {
    let ep = fixture_episode();
    let scene = ep.scene.clone().expect("scene");
    let info = LogInfo {
        task: Some(TASK.into()),
        source: Some("evwm check bench (fixture frames cycled, binary frames)".into()),
        spec: None,
    };
    let out = std::io::BufWriter::new(std::fs::File::create(bin).unwrap());
    let mut w = McapLogWriter::with_encoding(out, &info, FrameEncoding::Binary).unwrap();
    w.scene(&scene).unwrap();
    for i in 0..n {
        let mut f = cycled_frame(&ep, i);
        f.labels.clear();
        w.frame(&f).unwrap();
    }
    w.finish().unwrap();
}

fn vm_hwm_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

fn child(mode: &str, file: &Path) {
    let spec = match mode {
        "check+constraints" => repo().join("tests/data/check/drawer_constraints.bddl"),
        _ => shared()
            .join("corpus/libero/libero_goal")
            .join(format!("{TASK}.bddl")),
    };
    let text = std::fs::read_to_string(spec).unwrap();
    let (domains, _) = evwm_stdlib::domain_set();
    let graph = evwm_compiler::compile(&text, &domains).graph.unwrap();
    let start = Instant::now();
    let frames = if let Some(threads) = match mode {
        "scan-floor" => Some(1),
        "scan-floor-2" => Some(2),
        _ => None,
    } {
        scan_floor(file, threads)
    } else if mode == "floor" {
        let mut n = 0u64;
        for r in LogReader::open(file).unwrap() {
            if let evwm_verify::state::Record::Frame(_) = r.unwrap() {
                n += 1;
            }
        }
        n
    } else {
        let c = Checker::new(
            &graph,
            &text,
            CheckOptions {
                decode_threads: if mode == "check-par" { 2 } else { 0 },
                ..Default::default()
            },
        )
        .with_full_decode(mode == "check-serde");
        let r = c.check_path(file, "bench", &mut |_| {});
        assert!(r.error.is_none());
        r.frames
    };
    let secs = start.elapsed().as_secs_f64();
    println!("{frames} {secs} {}", vm_hwm_kib());
}

/// The scan floor: every zstd chunk of an MCAP file decompressed and every message's end found
/// (see the module documentation); the number of messages. On `threads` threads, chunk `i` on
/// thread `i % threads`, each with its own reused output buffer and decompressor.
fn scan_floor(file: &Path, threads: usize) -> u64 {
    use std::os::unix::fs::FileExt;
    let f = std::fs::File::open(file).unwrap();
    let size = f.metadata().unwrap().len();
    // The data section's records (opcode, u64 length, body) up to the data end record: where
    // each chunk lies.
    let mut chunks: Vec<(u64, u64)> = Vec::new();
    let mut at = 8u64;
    let mut head = [0u8; 9];
    while at + 9 <= size {
        f.read_exact_at(&mut head, at).unwrap();
        let len = u64::from_le_bytes(head[1..9].try_into().unwrap());
        match head[0] {
            0x06 => chunks.push((at + 9, len)),
            0x0F => break,
            _ => {}
        }
        at += 9 + len;
    }
    let le64 = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap());
    let work = |t: usize| -> u64 {
        let mut dec = zstd::bulk::Decompressor::new().unwrap();
        let (mut body, mut out) = (Vec::new(), Vec::new());
        let mut messages = 0u64;
        for &(offset, len) in chunks.iter().skip(t).step_by(threads) {
            body.resize(len as usize, 0);
            f.read_exact_at(&mut body, offset).unwrap();
            // Chunk: start and end time, uncompressed size, crc, compression, records.
            let usize_ = le64(&body, 16) as usize;
            let clen = u32::from_le_bytes(body[28..32].try_into().unwrap()) as usize;
            assert_eq!(&body[32..32 + clen], b"zstd", "the floor reads zstd chunks");
            let r0 = 32 + clen + 8;
            out.clear();
            out.reserve(usize_);
            dec.decompress_to_buffer(&body[r0..], &mut out).unwrap();
            let mut i = 0;
            while i + 9 <= out.len() {
                let len = le64(&out, i + 1) as usize;
                let rec = &out[i + 9..i + 9 + len];
                if out[i] == 0x05 {
                    // Message: channel, sequence, log and publish time, then the data.
                    let data = &rec[22..];
                    if data.starts_with(b"EVWF") {
                        // A binary frame ends where its record does.
                        messages += 1;
                    } else {
                        // Forward over every byte (not `memrchr`, which would stop at once):
                        // the last `}` is the JSON text's end.
                        let end = memchr::memchr_iter(b'}', data).fold(None, |_, e| Some(e));
                        assert!(end.is_some(), "a message without `}}`");
                        messages += 1;
                    }
                }
                i += 9 + len;
            }
        }
        messages
    };
    if threads <= 1 {
        return work(0);
    }
    std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads).map(|t| s.spawn(move || work(t))).collect();
        hs.into_iter().map(|h| h.join().unwrap()).sum()
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() >= 4 && args[1] == "--child" {
        child(&args[2], Path::new(&args[3]));
        return;
    }
    let sizes: Vec<usize> = std::env::var("EVWM_BENCH_FRAMES")
        .unwrap_or_else(|_| "100000,1000000".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let repeat: usize = std::env::var("EVWM_BENCH_REPEAT")
        .ok()
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or(1)
        .max(1);
    let dir = repo().join("target/tmp");
    std::fs::create_dir_all(&dir).unwrap();
    let exe = std::env::current_exe().unwrap();
    println!(
        "{:<34} {:>9} {:>10} {:>8} {:>12} {:>10}",
        "file", "size MB", "mode", "secs", "frames/s", "peak MiB"
    );
    for n in sizes {
        let mcap = dir.join(format!("evwm-check-bench-{n}.mcap"));
        let jsonl = dir.join(format!("evwm-check-bench-{n}.jsonl"));
        // `EVWM_BENCH_FORMATS=mcap` (or `jsonl`): that format only (the 1 M-frame JSON Lines
        // file is 2.5 GB), generated only if missing.
        let formats = std::env::var("EVWM_BENCH_FORMATS").unwrap_or_else(|_| "mcap,jsonl".into());
        let bin = dir.join(format!("evwm-check-bench-{n}.bin.mcap"));
        let want = |x: &str| formats.split(',').any(|f| f.trim() == x);
        let files: Vec<&PathBuf> = [(&mcap, "mcap"), (&jsonl, "jsonl"), (&bin, "bin")]
            .into_iter()
            .filter(|(_, x)| want(x))
            .map(|(f, _)| f)
            .collect();
        if (want("mcap") && !mcap.exists()) || (want("jsonl") && !jsonl.exists()) {
            let t = Instant::now();
            generate(n, &mcap, &jsonl);
            eprintln!("generated {n} frames in {:.1} s", t.elapsed().as_secs_f64());
        }
        if want("bin") && !bin.exists() {
            let t = Instant::now();
            generate_binary(n, &bin);
            eprintln!(
                "generated {n} binary frames in {:.1} s",
                t.elapsed().as_secs_f64()
            );
        }
        for file in files {
            let size = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
            let is_mcap = file.extension().is_some_and(|e| e == "mcap");
            let only: Option<Vec<String>> = std::env::var("EVWM_BENCH_MODES")
                .ok()
                .map(|s| s.split(',').map(|m| m.trim().to_string()).collect());
            for mode in [
                "scan-floor",
                "scan-floor-2",
                "floor",
                "check-serde",
                "check",
                "check-par",
                "check+constraints",
            ] {
                if mode.starts_with("scan-floor") && !is_mcap
                    || only.as_ref().is_some_and(|o| !o.iter().any(|m| m == mode))
                {
                    continue;
                }
                // Best of `repeat` runs (the fastest is the least disturbed by other work on
                // the machine); its peak memory.
                let mut best: Option<Vec<f64>> = None;
                for _ in 0..repeat {
                    let out = Command::new(&exe)
                        .args(["--child", mode])
                        .arg(file)
                        .output()
                        .unwrap();
                    let text = String::from_utf8_lossy(&out.stdout);
                    let v: Vec<f64> = text
                        .split_whitespace()
                        .filter_map(|x| x.parse().ok())
                        .collect();
                    if v.len() != 3 {
                        eprintln!("{mode} failed: {}", String::from_utf8_lossy(&out.stderr));
                        continue;
                    }
                    if best.as_ref().is_none_or(|b| v[1] < b[1]) {
                        best = Some(v);
                    }
                }
                let Some(v) = best else { continue };
                println!(
                    "{:<34} {:>9.1} {:>10} {:>8.2} {:>12.0} {:>10.1}",
                    file.file_name().unwrap().to_string_lossy(),
                    size,
                    mode,
                    v[1],
                    v[0] / v[1],
                    v[2] / 1024.0
                );
            }
        }
    }
}
