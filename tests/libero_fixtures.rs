//! The `libero` profile against LIBERO's own verdicts.
//!
//! For every frame of every episode in `../shared/fixtures/libero-logs/<task>/` (MCAP and JSON
//! Lines alike), the spec `../shared/corpus/libero/libero_goal/<task>.bddl` is compiled with the
//! stdlib domains and evaluated; each label must agree: `check_success` with the goal, every
//! `(pred args...)` key with that atom, and a `null` label (LIBERO raised) with unknown.

use evwm_logs::log::{read_episode, Episode};
use evwm_tests::shared;
use evwm_verify::eval::Interpreter;
use evwm_verify::state::Label;
use evwm_verify::{Eval, Profile, Truth};
use std::path::PathBuf;

fn expected(label: &Label) -> Option<Truth> {
    match label {
        Label::Bool(b) => Some(Truth::from_bool(*b)),
        Label::Null => Some(Truth::Unknown),
        Label::Number(_) => None,
    }
}

struct Mismatch {
    where_: String,
    key: String,
    expected: Truth,
    got: Eval,
}

#[derive(Default)]
struct Tally {
    episodes: usize,
    frames: usize,
    labels: usize,
    mismatches: Vec<Mismatch>,
    errors: Vec<String>,
}

fn check_episode(interp: &Interpreter, ep: &Episode, name: &str, t: &mut Tally, profile: Profile) {
    t.episodes += 1;
    for (i, frame) in ep.frames.iter().enumerate() {
        t.frames += 1;
        let st = interp.state(frame);
        for (key, label) in &frame.labels {
            let Some(want) = expected(label) else {
                continue;
            };
            let got = if key == "check_success" {
                interp.goal(&st, profile)
            } else {
                match interp.atom_text(&st, profile, key) {
                    Ok(e) => e,
                    Err(e) => {
                        t.errors.push(format!("{name} frame {i}: {key}: {e}"));
                        continue;
                    }
                }
            };
            t.labels += 1;
            if got.truth != want {
                t.mismatches.push(Mismatch {
                    where_: format!(
                        "{name} frame {} (t={})",
                        frame.frame.unwrap_or(i as u64),
                        frame.t
                    ),
                    key: key.clone(),
                    expected: want,
                    got,
                });
            }
        }
    }
}

/// Every fixture episode with its compiled spec.
fn episodes() -> Vec<(String, evwm_compiler::Graph, Vec<(String, Episode)>)> {
    let logs = shared().join("fixtures").join("libero-logs");
    let specs = shared().join("corpus").join("libero").join("libero_goal");
    let (domains, _) = evwm_stdlib::domain_set();
    let mut tasks: Vec<PathBuf> = std::fs::read_dir(&logs)
        .expect("fixtures/libero-logs exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    tasks.sort();
    assert!(!tasks.is_empty());
    let mut out = Vec::new();
    for task in &tasks {
        let task_name = task.file_name().unwrap().to_string_lossy().to_string();
        let spec_path = specs.join(format!("{task_name}.bddl"));
        let text = std::fs::read_to_string(&spec_path)
            .unwrap_or_else(|e| panic!("{}: {e}", spec_path.display()));
        let compiled = evwm_compiler::compile(&text, &domains);
        let graph = compiled
            .graph
            .unwrap_or_else(|| panic!("{task_name} does not compile: {:?}", compiled.diagnostics));
        let mut eps = Vec::new();
        for f in evwm_tests::episode_logs(task) {
            let ep = read_episode(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            assert!(ep.scene.is_some(), "{} has no scene", f.display());
            assert!(!ep.frames.is_empty(), "{} has no frames", f.display());
            eps.push((
                format!("{task_name}/{}", f.file_name().unwrap().to_string_lossy()),
                ep,
            ));
        }
        out.push((task_name, graph, eps));
    }
    out
}

fn report(t: &Tally, what: &str) {
    println!(
        "{what}: {} episodes, {} frames, {} labels checked, {} mismatches, {} unevaluable",
        t.episodes,
        t.frames,
        t.labels,
        t.mismatches.len(),
        t.errors.len()
    );
    for m in t.mismatches.iter().take(20) {
        println!(
            "MISMATCH {}: {} expected {:?}, got {:?} (margin {})",
            m.where_, m.key, m.expected, m.got.truth, m.got.margin
        );
    }
    for e in t.errors.iter().take(10) {
        println!("ERROR {e}");
    }
}

#[test]
fn libero_profile_matches_every_label() {
    let all = episodes();
    let mut t = Tally::default();
    let (mut mcaps, mut jsonls) = (0, 0);
    for (_, graph, eps) in &all {
        for (name, ep) in eps {
            if name.ends_with(".mcap") {
                mcaps += 1;
            } else {
                jsonls += 1;
            }
            let interp = Interpreter::new(graph, ep.scene.as_ref());
            check_episode(&interp, ep, name, &mut t, Profile::Libero);
        }
    }
    println!(
        "{} tasks, {mcaps} MCAP and {jsonls} JSON Lines episodes",
        all.len()
    );
    report(&t, "libero profile, scene from the log");
    assert!(mcaps > 0 && jsonls > 0, "both formats must be exercised");
    assert!(
        t.errors.is_empty(),
        "{} labels could not be evaluated",
        t.errors.len()
    );
    assert_eq!(
        t.mismatches.len(),
        0,
        "{} of {} labels disagree with LIBERO",
        t.mismatches.len(),
        t.labels
    );
}

/// Without the log's scene, site sizes come from the spec's `:ranges` and the stdlib defaults,
/// and joints from the stdlib's joint classes: the verdicts must still be LIBERO's.
#[test]
fn libero_profile_matches_without_the_scene() {
    let mut t = Tally::default();
    for (_, graph, eps) in &episodes() {
        let interp = Interpreter::new(graph, None);
        for (name, ep) in eps {
            check_episode(&interp, ep, name, &mut t, Profile::Libero);
        }
    }
    report(&t, "libero profile, spec and stdlib defaults only");
    assert!(t.errors.is_empty());
    assert_eq!(
        t.mismatches.len(),
        0,
        "{} of {} labels disagree with LIBERO",
        t.mismatches.len(),
        t.labels
    );
}

/// `strict` departs from LIBERO only where it repairs it: an object `On` a table zone must touch
/// the table (LIBERO counts one hovering up to ~0.107 m above it). `In` to an object stays unknown
/// here as in LIBERO, because the fixture scenes give objects no box. Every difference must be a
/// retracted table-zone `On` (or the goal that contains one).
#[test]
fn strict_differs_only_where_it_repairs() {
    let mut t = Tally::default();
    for (_, graph, eps) in &episodes() {
        for (name, ep) in eps {
            let interp = Interpreter::new(graph, ep.scene.as_ref());
            check_episode(&interp, ep, name, &mut t, Profile::Strict);
        }
    }
    report(&t, "strict profile against LIBERO's labels");
    assert!(
        !t.mismatches.is_empty(),
        "the fixtures include objects resting on table zones before contact settles"
    );
    for m in &t.mismatches {
        let zone = m.key.starts_with("(on ")
            && m.key.contains(" main_table_")
            && !m.key.contains("wooden_cabinet_1 ")
            && !m.key.contains("flat_stove_1 ")
            && !m.key.contains("wine_rack_1 ");
        let goal = m.key == "check_success";
        assert!(
            zone || goal,
            "strict differs outside table zones: {} {} expected {:?} got {:?}",
            m.where_,
            m.key,
            m.expected,
            m.got.truth
        );
        // Repairs only ever retract a hovering `On`, never invent one.
        assert!(
            m.expected == Truth::True && m.got.truth == Truth::False,
            "{} {}",
            m.where_,
            m.key
        );
    }
}
