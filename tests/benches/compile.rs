//! Compile throughput over the whole shared corpus (140 task files), parse to typed graph.
//! Run: `cargo bench -p evwm-tests --bench compile`. Numbers go in docs/PERFORMANCE.md.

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

criterion_group!(benches, bench, dialects);
criterion_main!(benches);
