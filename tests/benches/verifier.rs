//! Verifier throughput: atom evaluations per second by the lowered program and by the reference
//! interpreter, and the time to label and score a CEM batch for the wine-rack spec.
//!
//! Run: `cargo bench -p evwm-tests --bench verifier`. Numbers go in docs/PERFORMANCE.md.
//!
//! - `atoms/program/<task>` and `atoms/interpreter/<task>`: the goal and every `:init` literal of
//!   each LIBERO-goal task that has recorded episodes, on every frame of its first episode
//!   (LIBERO's own states, with the log's scene). Throughput elements are atom evaluations
//!   (atoms of the program × frames), so the two rows are directly comparable.
//! - `cem/wine_rack`: 10 iterations of 300 candidates: write the candidates into a batch, label
//!   them against s₀ and score them (what a CEM planner calls per decision).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use evwm_compiler::lower;
use evwm_logs::log::read_episode;
use evwm_tests::*;
use evwm_verify::eval::Interpreter;
use evwm_verify::program::{BoundProgram, Registers};
use evwm_verify::state::{Scene, SceneEntity, SceneKind};
use evwm_verify::verifier::{EventBatch, Verifier};
use evwm_verify::world::{ContactSet, WorldState};
use evwm_verify::{Profile, StateBatch};
use nalgebra::{Matrix3, Vector3};
use std::time::Duration;

fn atoms(c: &mut Criterion) {
    let logs = shared().join("fixtures").join("libero-logs");
    let specs = shared().join("corpus").join("libero").join("libero_goal");
    let domains = stdlib();
    let mut tasks: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    tasks.sort();
    let mut g = c.benchmark_group("atoms");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    for task in tasks {
        let name = task.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(specs.join(format!("{name}.bddl"))).unwrap();
        let graph = evwm_compiler::compile(&text, &domains).graph.unwrap();
        let log = files(&task, "mcap").into_iter().next().unwrap();
        let ep = read_episode(&log).unwrap();
        let interp = Interpreter::new(&graph, ep.scene.as_ref());
        let states: Vec<WorldState> = ep.frames.iter().map(|f| interp.state(f)).collect();
        let roots = lower::task_roots(&graph);
        let program = lower::lower(&graph, &roots);
        let bound = BoundProgram::new(&graph, program, interp.layout().clone());
        let batch = StateBatch::from_states(interp.layout(), &states);
        let evals = (bound.atom_count() * states.len()) as u64;
        g.throughput(Throughput::Elements(evals));
        let mut regs = Registers::new();
        g.bench_function(format!("program/{name}"), |b| {
            b.iter(|| {
                bound.eval_batch(&batch, Profile::Libero, None, &mut regs);
                regs.truth(0)[0]
            })
        });
        // The interpreter evaluates each root on each state; the `:init` roots are single
        // atoms, so it evaluates the same atoms once each.
        let root_nodes: Vec<_> = roots.iter().map(|(_, n)| *n).collect();
        g.bench_function(format!("interpreter/{name}"), |b| {
            b.iter(|| {
                let mut t = 0usize;
                for st in &states {
                    for &r in &root_nodes {
                        t += interp.eval(st, Profile::Libero, r).truth as usize;
                    }
                }
                t
            })
        });
    }
    // All ten LIBERO-goal specs share one tabletop: run each on the frames of one recorded
    // episode (converted through each spec's own layout).
    let first = files(&logs, "mcap").into_iter().next().unwrap();
    let ep = read_episode(&first).unwrap();
    let mut all = Vec::new();
    for spec in files(&specs, "bddl") {
        let text = std::fs::read_to_string(&spec).unwrap();
        let graph = evwm_compiler::compile(&text, &domains).graph.unwrap();
        let interp = Interpreter::new(&graph, ep.scene.as_ref());
        let states: Vec<WorldState> = ep.frames.iter().map(|f| interp.state(f)).collect();
        let roots = lower::task_roots(&graph);
        let program = lower::lower(&graph, &roots);
        let bound = BoundProgram::new(&graph, program, interp.layout().clone());
        let batch = StateBatch::from_states(interp.layout(), &states);
        let root_nodes: Vec<_> = roots.iter().map(|(_, n)| *n).collect();
        all.push((graph.clone(), bound, batch, states, root_nodes));
    }
    let evals: usize = all
        .iter()
        .map(|(_, b, _, s, _)| b.atom_count() * s.len())
        .sum();
    g.throughput(Throughput::Elements(evals as u64));
    let mut regs = Registers::new();
    g.bench_function("program/libero_goal_all_10", |b| {
        b.iter(|| {
            let mut t = 0usize;
            for (_, bound, batch, _, _) in &all {
                bound.eval_batch(batch, Profile::Libero, None, &mut regs);
                t += regs.truth(0)[0] as usize;
            }
            t
        })
    });
    let interps: Vec<_> = all
        .iter()
        .map(|(g, _, _, _, _)| Interpreter::new(g, ep.scene.as_ref()))
        .collect();
    g.bench_function("interpreter/libero_goal_all_10", |b| {
        b.iter(|| {
            let mut t = 0usize;
            for ((_, _, _, states, roots), interp) in all.iter().zip(&interps) {
                for st in states {
                    for &r in roots {
                        t += interp.eval(st, Profile::Libero, r).truth as usize;
                    }
                }
            }
            t
        })
    });
    g.finish();
}

/// The wine-rack tabletop at rest.
fn initial(v: &Verifier) -> WorldState {
    let mut st = v.new_state();
    let mut set = |name: &str, p: [f64; 3], r: Option<[f64; 9]>| {
        let s = v.slot(name).unwrap();
        let r = r.map_or(Matrix3::identity(), |r| Matrix3::from_row_slice(&r));
        st.set_pose(s, Vector3::from(p), Some(r));
    };
    set("wine_bottle_1", [-0.2, -0.05, 0.91], None);
    set("akita_black_bowl_1", [-0.09, 0.0, 0.898], None);
    set("plate_1", [0.05, -0.02, 0.9025], None);
    set("cream_cheese_1", [-0.05, 0.13, 0.909], None);
    set("wine_rack_1", [-0.252, -0.2626, 0.92], None);
    set(
        "wine_rack_1_top_region",
        [-0.252069, -0.182619, 1.13745],
        Some([
            -1.0, 0.0, 0.0, 0.0, -0.461749, -0.887011, 0.0, -0.887011, 0.461749,
        ]),
    );
    set("robot0_eef", [-0.1, -0.1, 1.2], None);
    st.contacts = Some(ContactSet::new(v.layout().len()));
    st
}

fn cem(c: &mut Criterion) {
    let text = std::fs::read_to_string(
        repo().join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
    )
    .unwrap();
    let mut scene = Scene::new();
    scene
        .entities
        .insert("robot0_eef".into(), SceneEntity::new(SceneKind::Agent));
    let v = Verifier::from_spec_in(&text, Some(&scene), Profile::Libero).unwrap();
    let s0 = initial(&v);
    let (bottle, rack, eef) = (
        v.slot("wine_bottle_1").unwrap(),
        v.slot("wine_rack_1").unwrap(),
        v.slot("robot0_eef").unwrap(),
    );
    const CANDIDATES: usize = 300;
    const ITERATIONS: usize = 10;
    // Candidate bottle positions for every iteration, drawn once (a fixed xorshift stream).
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut unit = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let draws: Vec<Vector3<f64>> = (0..CANDIDATES * ITERATIONS)
        .map(|_| {
            Vector3::new(
                -0.35 + 0.35 * unit(),
                -0.3 + 0.3 * unit(),
                0.9 + 0.35 * unit(),
            )
        })
        .collect();
    let mut batch = v.new_batch(CANDIDATES);
    for i in 0..CANDIDATES {
        batch.set_state(i, &s0);
    }
    let (mut regs, mut ev, mut scores) = (Registers::new(), EventBatch::default(), Vec::new());
    let mut g = c.benchmark_group("cem");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements((CANDIDATES * ITERATIONS) as u64));
    g.bench_function("wine_rack_300x10", |b| {
        b.iter(|| {
            let mut best = f64::NEG_INFINITY;
            for it in 0..ITERATIONS {
                for i in 0..CANDIDATES {
                    let p = draws[it * CANDIDATES + i];
                    batch.set_position(i, bottle, p);
                    batch.set_position(i, eef, p + Vector3::new(0.0, 0.0, 0.05));
                    if i % 2 == 0 {
                        batch.set_contact(i, bottle, rack);
                    }
                }
                v.score_batch_into(&s0, &batch, &mut regs, &mut ev, &mut scores);
                best = scores.iter().map(|s| s.total).fold(best, f64::max);
            }
            best
        })
    });
    g.finish();
}

criterion_group!(benches, atoms, cem);
criterion_main!(benches);
