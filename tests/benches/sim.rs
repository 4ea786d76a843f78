//! Simulator throughput: environment steps per second per task (single-threaded), the scripted
//! expert and the renderer, and PointMaze dataset collection (BENCHMARKS.md's 2000 trajectories
//! × 100 steps) on one thread and on every CPU.
//!
//! Run: `cargo bench -p evwm-tests --bench sim`. Numbers go in docs/PERFORMANCE.md.
//!
//! - `step/<task>`: `Env::step` with uniform random actions drawn beforehand; a reset every
//!   episode (100 steps; the rope: 40 strokes; the tabletop: 150 control steps at 20 Hz), so
//!   reset cost is included at its real rate.
//!   Throughput elements are env steps (PointMaze: 5 rapier steps each; the rope: one stroke,
//!   its length / 0.02 m rapier steps plus 40 of settling).
//! - `expert/<task>`: the expert's action plus the step.
//! - `render/<task>`: one 64×64 observation.
//! - `dataset/pointmaze_2000x100/<jobs>`: `sim::dataset::collect` of 2000 × 100 random-action
//!   episodes, arrays in memory, no images or logs.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use evwm_sim::dataset::{collect, Collect};
use evwm_sim::policy::PolicyKind;
use evwm_sim::render::Image;
use evwm_sim::rng::Rng;
use evwm_sim::{EnvOptions, TaskSpec};
use std::time::Duration;

fn task(file: &str) -> TaskSpec {
    let text = std::fs::read_to_string(evwm_tests::repo().join("specs").join(file)).unwrap();
    let g = evwm_compiler::compile(&text, &evwm_tests::stdlib())
        .graph
        .unwrap();
    TaskSpec::from_graph(&g, EnvOptions::default()).unwrap()
}

/// (name, spec under specs/, episode length).
const TASKS: [(&str, &str, u64); 4] = [
    (
        "tabletop",
        "libero_goal/put_the_wine_bottle_on_the_rack.bddl",
        150,
    ),
    ("pointmaze", "navigation/pointmaze_umaze.bddl", 100),
    ("wall_single", "navigation/wall_single.bddl", 100),
    ("rope", "rope/push_rope.bddl", 40),
];

fn steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("step");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .throughput(Throughput::Elements(1));
    for (name, file, len) in TASKS {
        let mut env = task(file).build();
        let mut rng = Rng::new(1);
        let dim = env.action_dim();
        let actions: Vec<Vec<f64>> = (0..1000)
            .map(|_| (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect())
            .collect();
        env.reset(0);
        let (mut i, mut episode) = (0u64, 0u64);
        g.bench_function(name, |b| {
            b.iter(|| {
                i += 1;
                if i == len {
                    i = 0;
                    episode += 1;
                    env.reset(episode);
                }
                env.step(&actions[((episode * len + i) % 1000) as usize])
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("expert");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .throughput(Throughput::Elements(1));
    for (name, file, len) in TASKS {
        let mut env = task(file).build();
        env.reset(0);
        let (mut i, mut episode) = (0u64, 0u64);
        g.bench_function(name, |b| {
            b.iter(|| {
                i += 1;
                if i == len {
                    i = 0;
                    episode += 1;
                    env.reset(episode);
                }
                let a = env.expert_action();
                env.step(&a)
            })
        });
    }
    g.finish();
    let mut g = c.benchmark_group("render");
    g.measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_secs(1));
    for (name, file, _) in TASKS {
        let mut env = task(file).build();
        env.reset(0);
        let mut img = Image::observation();
        g.bench_function(name, |b| b.iter(|| env.render(&mut img)));
        for (k, view) in env.views().iter().enumerate().skip(1) {
            g.bench_function(format!("{name}_{view}"), |b| {
                b.iter(|| env.render_view(k, &mut img))
            });
        }
    }
    g.finish();
}

/// Whole expert episodes (reset, the expert's actions with noise, every frame), collected on
/// one thread and on all CPUs: episodes per second when collecting in parallel.
fn episodes(c: &mut Criterion) {
    let mut g = c.benchmark_group("episodes");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(10))
        .warm_up_time(Duration::from_secs(1));
    for (name, file, len) in TASKS {
        let t = task(file);
        let n: usize = if name == "tabletop" || name == "rope" {
            8
        } else {
            200
        };
        g.throughput(Throughput::Elements(n as u64));
        // The tasks' default expert noise (`evwm run`): 0.02 for the rope.
        let policy = PolicyKind::Expert {
            noise: if name == "rope" { 0.02 } else { 0.1 },
        };
        bench_collect(
            &mut g,
            &t,
            &format!("{name}_{n}x{len}"),
            n,
            len as usize,
            policy,
        );
    }
    g.finish();
}

/// Collect `episodes` × `steps` of `policy` on one thread and on all CPUs, without images or
/// logs: bench `{label}/{threads}`.
fn bench_collect(
    g: &mut criterion::BenchmarkGroup<criterion::measurement::WallTime>,
    t: &TaskSpec,
    label: &str,
    episodes: usize,
    steps: usize,
    policy: PolicyKind,
) {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut jobs = vec![1];
    if cpus > 1 {
        jobs.push(cpus);
    }
    for j in jobs {
        let spec = Collect {
            episodes,
            steps,
            seed: 0,
            policy,
            images: false,
            keep_images: false,
            jobs: j,
        };
        g.bench_function(format!("{label}/{j}"), |b| {
            b.iter(|| collect(&|| t.build(), &spec, false, &|_, _| {}))
        });
    }
}

fn dataset(c: &mut Criterion) {
    let t = task("navigation/pointmaze_umaze.bddl");
    let mut g = c.benchmark_group("dataset");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .warm_up_time(Duration::from_secs(1))
        .throughput(Throughput::Elements(2000 * 100));
    bench_collect(
        &mut g,
        &t,
        "pointmaze_2000x100",
        2000,
        100,
        PolicyKind::Random,
    );
    g.finish();
}

criterion_group!(benches, steps, episodes, dataset);
criterion_main!(benches);
