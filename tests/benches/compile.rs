//! Compile throughput over the whole shared corpus (140 task files), parse to typed graph.
//! Run: `cargo bench -p evwm-tests --bench compile`. Numbers go in docs/PERFORMANCE.md.
//!
//! With `EVWM_BEHAVIOR_BDDL` naming bddl 3.6.0's `activity_definitions` (as `.ci/run` and
//! `tests/benches/compile_vs_bddl.sh` set it), the `behavior_full` group compiles all 1,016
//! BEHAVIOR activities in one thread (`compile_files`; `check_files` is the diagnostics-only
//! path of `evwm compile --format none`; `read_ast_files` tokenizes and reads into the ast, where
//! names are interned), and measures the floor beside it: opening and reading every file into
//! one reused buffer (`read_files`).
//!
//! With `EVWM_COMPILE_LOOP=MODE:N` as well (MODE `compile`, `check`, `read` or `render`), the binary
//! skips criterion and runs that loop N times over the 1,016 activities, for instruction counts
//! that do not depend on the machine's load:
//! `EVWM_COMPILE_LOOP=compile:3 valgrind --tool=callgrind BENCH_BINARY`. `render` is `check`
//! plus rendering every diagnostic (what the CLI prints); `read` is parsing and reading into the
//! ast only (where names are interned).

use criterion::{criterion_group, Criterion, Throughput};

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

/// Tokenize and read one file into the ast (names interned), as `compile` begins.
fn read_ast(text: &str) -> Option<evwm_compiler::ast::File> {
    let mut d = Vec::new();
    let tree = evwm_compiler::syntax::parse(text, &mut d);
    evwm_compiler::ast::read_file(&tree, text, &mut d)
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
    // Parse and read into the ast: the stage where every name is interned (`ast::Names`).
    g.bench_function("read_ast_files", |b| {
        b.iter(|| texts.iter().filter(|t| read_ast(t).is_some()).count())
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

/// The deterministic loop of `EVWM_COMPILE_LOOP` (see the module doc); prints a checksum so
/// the work cannot be optimised away.
fn fixed_loop(spec: &str) {
    let (mode, n) = spec.split_once(':').unwrap_or((spec, "1"));
    let n: usize = n.parse().expect("EVWM_COMPILE_LOOP=MODE:N");
    let paths = full_behavior().expect("EVWM_COMPILE_LOOP needs EVWM_BEHAVIOR_BDDL");
    let texts: Vec<String> = paths
        .iter()
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect();
    let domains = stdlib();
    let mut sum = 0usize;
    for _ in 0..n {
        for t in &texts {
            sum += match mode {
                "compile" => evwm_compiler::compile(t, &domains)
                    .graph
                    .map_or(0, |g| g.nodes.len()),
                "check" => evwm_compiler::check(t, &domains).diagnostics.len(),
                "read" => match read_ast(t) {
                    Some(evwm_compiler::ast::File::Problem(p)) => p.names.len(),
                    _ => 0,
                },
                "render" => evwm_compiler::check(t, &domains)
                    .diagnostics
                    .iter()
                    .map(|d| d.render("f.bddl", t, false).len())
                    .sum(),
                _ => panic!("EVWM_COMPILE_LOOP mode is compile, check, read or render"),
            };
        }
    }
    println!("{mode} x{n}: checksum {sum}");
}

criterion_group!(benches, bench, dialects, behavior_full);

fn main() {
    if let Some(spec) = std::env::var_os("EVWM_COMPILE_LOOP") {
        fixed_loop(&spec.to_string_lossy());
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
