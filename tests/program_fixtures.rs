//! The lowered program and the verifier on LIBERO's recorded episodes.
//!
//! For every episode in `../shared/fixtures/libero-logs/<task>/` (MCAP and JSON Lines), all
//! frames are put in one [`StateBatch`] and the spec's lowered program runs once over it. On
//! every frame, the goal register must equal LIBERO's `check_success` label and the
//! interpreter's goal, and every goal and init atom register the label of that atom (null:
//! unknown). The verifier's `success` channel must equal `check_success` too, and its scores must
//! be finite.

use evwm_compiler::lower;
use evwm_logs::log::{read_episode, Episode};
use evwm_verify::eval::Interpreter;
use evwm_verify::program::{BoundProgram, Registers};
use evwm_verify::state::Label;
use evwm_verify::verifier::Verifier;
use evwm_verify::{Profile, StateBatch, Truth};
use std::path::PathBuf;

fn expected(label: &Label) -> Option<Truth> {
    match label {
        Label::Bool(b) => Some(Truth::from_bool(*b)),
        Label::Null => Some(Truth::Unknown),
        Label::Number(_) => None,
    }
}

/// A task's name, its spec's text and its named episodes.
type Task = (String, String, Vec<(String, Episode)>);

/// Every fixture episode with its spec (as `tests/libero_fixtures.rs` reads them).
fn episodes() -> Vec<Task> {
    let shared = evwm_tests::shared();
    let logs = shared.join("fixtures").join("libero-logs");
    let specs = shared.join("corpus").join("libero").join("libero_goal");
    let mut tasks: Vec<PathBuf> = std::fs::read_dir(&logs)
        .expect("fixtures/libero-logs exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    tasks.sort();
    assert!(!tasks.is_empty());
    let mut out = Vec::new();
    for task in &tasks {
        let name = task.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(specs.join(format!("{name}.bddl"))).unwrap();
        let mut eps = Vec::new();
        for f in evwm_tests::episode_logs(task) {
            let ep = read_episode(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            eps.push((
                format!("{name}/{}", f.file_name().unwrap().to_string_lossy()),
                ep,
            ));
        }
        out.push((name, text, eps));
    }
    out
}

#[test]
fn program_matches_labels_on_every_fixture_frame() {
    let (domains, _) = evwm_stdlib::domain_set();
    let (mut frames, mut checked, mut mismatches) = (0usize, 0usize, Vec::new());
    for (task, text, eps) in episodes() {
        let g = evwm_compiler::compile(&text, &domains).graph.unwrap();
        let roots = lower::task_roots(&g);
        let program = lower::lower(&g, &roots);
        // Atom text -> register, for goal and init atoms.
        let mut atom_regs = std::collections::HashMap::new();
        for &(reg, a) in &program.atoms {
            atom_regs.insert(g.atom_text(a), reg);
        }
        let goal = program.output("goal").unwrap();
        for with_scene in [true, false] {
            for (name, ep) in &eps {
                let scene = if with_scene { ep.scene.as_ref() } else { None };
                let interp = Interpreter::new(&g, scene);
                let bound = BoundProgram::new(&g, program.clone(), interp.layout().clone());
                let states: Vec<_> = ep.frames.iter().map(|f| interp.state(f)).collect();
                let batch = StateBatch::from_states(interp.layout(), &states);
                let mut regs = Registers::new();
                bound.eval_batch(&batch, Profile::Libero, None, &mut regs);
                for (i, frame) in ep.frames.iter().enumerate() {
                    frames += 1;
                    let want_goal = interp.goal(&states[i], Profile::Libero);
                    let got_goal = regs.get(goal, i);
                    if got_goal.truth != want_goal.truth
                        || !(got_goal.margin == want_goal.margin
                            || got_goal.margin.is_nan() && want_goal.margin.is_nan())
                    {
                        mismatches.push(format!("{name} frame {i}: goal differs from interpreter"));
                    }
                    for (key, label) in &frame.labels {
                        let Some(want) = expected(label) else {
                            continue;
                        };
                        let reg = if key == "check_success" {
                            Some(goal)
                        } else {
                            atom_regs.get(key.as_str()).copied()
                        };
                        let Some(reg) = reg else { continue };
                        checked += 1;
                        if regs.get(reg, i).truth != want {
                            mismatches.push(format!(
                                "{name} frame {i} scene={with_scene}: {key} expected {want:?}, got {:?}",
                                regs.get(reg, i).truth
                            ));
                        }
                    }
                }
            }
        }
        println!("{task}: ok so far");
    }
    println!(
        "{frames} frames, {checked} goal/init labels checked, {} mismatches",
        mismatches.len()
    );
    for m in mismatches.iter().take(20) {
        println!("MISMATCH {m}");
    }
    assert!(checked > 1000);
    assert!(mismatches.is_empty());
}

#[test]
fn verifier_success_channel_is_check_success() {
    let (mut frames, mut successes, mut improved) = (0usize, 0usize, 0usize);
    for (task, text, eps) in episodes() {
        for (name, ep) in &eps {
            let v = Verifier::from_spec_in(&text, ep.scene.as_ref(), Profile::Libero).unwrap();
            let s_idx = v.schema().index("success").unwrap();
            let states: Vec<_> = ep.frames.iter().map(|f| v.state(f)).collect();
            let batch = StateBatch::from_states(v.layout(), &states);
            let events = v.labels_batch(&states[0], &batch);
            let scores = v.score_batch(&states[0], &batch);
            for (i, frame) in ep.frames.iter().enumerate() {
                frames += 1;
                if let Some(Label::Bool(b)) = frame.labels.get("check_success") {
                    let got = events.get(s_idx, i);
                    assert_eq!(got, if *b { 1.0 } else { 0.0 }, "{name} frame {i}");
                    successes += *b as usize;
                }
                let s = scores[i];
                assert!(
                    [s.task, s.semantic, s.physical, s.uncertainty, s.total]
                        .iter()
                        .all(|x| x.is_finite()),
                    "{name} frame {i}: {s:?}"
                );
            }
            // Episodes that end in success (and did not start in it) score higher at the end.
            let last = ep.frames.len() - 1;
            if events.get(s_idx, last) == 1.0 && events.get(s_idx, 0) == 0.0 {
                assert!(
                    scores[last].total > scores[0].total,
                    "{task}: final score {:?} vs initial {:?}",
                    scores[last],
                    scores[0]
                );
                improved += 1;
            }
        }
    }
    println!("{frames} frames, {successes} labelled successful, {improved} episodes reach success");
    assert!(successes > 0 && improved > 0);
}
