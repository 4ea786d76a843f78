//! Compile throughput over the whole shared corpus (140 task files), parse to typed graph.
//! Run: `cargo bench -p evwm-tests --bench compile`. Numbers go in docs/PERFORMANCE.md.
//!
//! With `EVWM_BEHAVIOR_BDDL` naming bddl 3.6.0's `activity_definitions` (as `.ci/run` and
//! `tests/benches/compile_vs_bddl.sh` set it), the `behavior_full` group compiles all 1,016
//! BEHAVIOR activities in one thread (`compile_files`; `check_files` is the diagnostics-only
//! path of `evwm compile --format none`), and measures the floor beside it:
//! opening and reading every file into one reused buffer (`read_files`).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;
use evwm_tests::*;

fn corpus_of(sub: &str) -> Vec<String> {
    let mut files = files(&shared().join("corpus").join(sub), "bddl");
    files.retain(|p| {
        !p.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("domain_")
    });
    files
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect()
}

fn dialects(c: &mut Criterion) {
    let domains = stdlib();
    for sub in ["libero", "behavior"] {
        let texts = corpus_of(sub);
        let mut g = c.benchmark_group(sub);
        g.throughput(Throughput::Elements(texts.len() as u64));
        g.bench_function("compile_files", |b| {
            b.iter(|| {
                texts
                    .iter()
                    .filter(|t| evwm_compiler::compile(t, &domains).graph.is_some())
                    .count()
            })
        });
        g.finish();
    }
}

fn bench(c: &mut Criterion) {
    let texts = corpus_of("");
    let bytes: usize = texts.iter().map(|t| t.len()).sum();
    let domains = stdlib();
    let mut g = c.benchmark_group("corpus");
    g.throughput(Throughput::Elements(texts.len() as u64));
    g.bench_function("compile_files", |b| {
        b.iter(|| {
            for t in &texts {
                let out = evwm_compiler::compile(t, &domains);
                assert!(out.graph.is_some());
            }
        })
    });
    g.throughput(Throughput::Bytes(bytes as u64));
    g.bench_function("compile_bytes", |b| {
        b.iter(|| {
            texts
                .iter()
                .filter(|t| evwm_compiler::compile(t, &domains).graph.is_some())
                .count()
        })
    });
    g.bench_function("parse_only_bytes", |b| {
        b.iter(|| {
            let mut n = 0;
            for t in &texts {
                let mut d = Vec::new();
                n += evwm_compiler::syntax::parse(t, &mut d).nodes.len();
            }
            n
        })
    });
    g.bench_function("fmt_bytes", |b| {
        b.iter(|| {
            texts
                .iter()
                .map(|t| evwm_compiler::fmt::format(t).map(|s| s.len()).unwrap_or(0))
                .sum::<usize>()
        })
    });
    g.finish();
}

/// Every `problem*.bddl` below `EVWM_BEHAVIOR_BDDL`, sorted.
fn full_behavior() -> Option<Vec<std::path::PathBuf>> {
    let dir = std::env::var_os("EVWM_BEHAVIOR_BDDL")?;
    let mut paths = files(std::path::Path::new(&dir), "bddl");
    paths.retain(|p| {
        !p.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("domain")
    });
    Some(paths)
}

fn behavior_full(c: &mut Criterion) {
    let Some(paths) = full_behavior() else {
        eprintln!("behavior_full: skipped (EVWM_BEHAVIOR_BDDL is not set)");
        return;
    };
    let texts: Vec<String> = paths
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    let domains = stdlib();
    let mut g = c.benchmark_group("behavior_full");
    g.throughput(Throughput::Elements(texts.len() as u64));
    g.bench_function("compile_files", |b| {
        b.iter(|| {
            texts
                .iter()
                .filter(|t| evwm_compiler::compile(t, &domains).graph.is_some())
                .count()
        })
    });
    // The check path (`evwm compile --format none`): the same diagnostics, no graph built.
    g.bench_function("check_files", |b| {
        b.iter(|| {
            texts
                .iter()
                .filter(|t| !evwm_compiler::check(t, &domains).has_errors())
                .count()
        })
    });
    // The floor: what any tool pays to get the bytes (open, read to end, close), warm cache.
    let mut buf = vec![0u8; 1 << 16];
    g.bench_function("read_files", |b| {
        b.iter(|| {
            use std::io::Read;
            let mut total = 0;
            for p in &paths {
                let mut f = std::fs::File::open(p).unwrap();
                loop {
                    match f.read(&mut buf).unwrap() {
                        0 => break,
                        n => total += n,
                    }
                }
            }
            total
        })
    });
    g.finish();
}

criterion_group!(benches, bench, dialects, behavior_full);
criterion_main!(benches);
