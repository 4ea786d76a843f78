//! The lowered program against the reference interpreter.
//!
//! Random specs (robosuite: geometric, joint and event atoms under and/or/not/imply and
//! quantifiers including `forn` and `forpairs`; omnigibson: symbolic atoms from facts) are
//! compiled, lowered and bound; random batches of states (positions, orientations, joints and
//! contacts that are sometimes missing and sometimes NaN) are evaluated both ways. Every
//! register must equal the interpreter's value of its node: verdict, and margin bit for bit up
//! to the sign of zero (NaN equals NaN). Scores of the labelled events must be finite.

use evwm_compiler::graph::Graph;
use evwm_compiler::lower;
use evwm_stdlib::kernels::events::Thresholds;
use evwm_tests::Rng;
use evwm_verify::eval::Interpreter;
use evwm_verify::program::{BoundProgram, Registers};
use evwm_verify::state::{Scene, SceneEntity, SceneKind};
use evwm_verify::verifier::Verifier;
use evwm_verify::world::{Layout, Role, WorldState};
use evwm_verify::{Profile, StateBatch, Truth};
use nalgebra::{Matrix3, Rotation3, Vector3};
use proptest::prelude::*;

const OBJECTS: &[&str] = &["akita_black_bowl_1", "plate_1", "wine_bottle_1"];
const TARGETS: &[&str] = &[
    "akita_black_bowl_1",
    "plate_1",
    "wine_bottle_1",
    "main_table_zone",
    "wine_rack_1_top_region",
    "wooden_cabinet_1_top_region",
    "flat_stove_1_cook_region",
    "wooden_cabinet_1",
];

fn geo_atom(r: &mut Rng, var: Option<&str>) -> String {
    let o = |r: &mut Rng| match var {
        Some(v) if r.below(2) == 0 => v.to_string(),
        _ => r.pick(OBJECTS).to_string(),
    };
    match r.below(11) {
        0 | 1 => format!("(On {} {})", o(r), r.pick(TARGETS)),
        2 => format!("(In {} {})", o(r), r.pick(TARGETS)),
        3 => format!("(Up {})", o(r)),
        4 => r
            .pick(&[
                "(Open wooden_cabinet_1_top_region)",
                "(Close wooden_cabinet_1)",
                "(Open wooden_cabinet_1)",
            ])
            .to_string(),
        5 => r
            .pick(&["(TurnOn flat_stove_1)", "(TurnOff flat_stove_1)"])
            .to_string(),
        6 => format!("(moved {})", o(r)),
        7 => format!("(lifted {})", o(r)),
        8 => format!("(near {} {})", o(r), r.pick(TARGETS)),
        9 => format!("(incontact {} {})", o(r), r.pick(OBJECTS)),
        _ => format!("(On {} main_table_zone)", o(r)),
    }
}

fn formula(
    r: &mut Rng,
    depth: u32,
    var: Option<&str>,
    atom: &dyn Fn(&mut Rng, Option<&str>) -> String,
    ty: &str,
) -> String {
    if depth == 0 || r.below(4) == 0 {
        return atom(r, var);
    }
    let d = depth - 1;
    let kids = |r: &mut Rng, k: u64| {
        (0..r.below(k) + 1)
            .map(|_| formula(r, d, var, atom, ty))
            .collect::<Vec<_>>()
            .join(" ")
    };
    match r.below(9) {
        0 | 1 => format!("(and {})", kids(r, 3)),
        2 | 3 => format!("(or {})", kids(r, 3)),
        4 => format!("(not {})", formula(r, d, var, atom, ty)),
        5 => format!(
            "(imply {} {})",
            formula(r, d, var, atom, ty),
            formula(r, d, var, atom, ty)
        ),
        6 => {
            let q = r.pick(&["forall", "exists"]);
            format!("({q} (?x - {ty}) {})", formula(r, d, Some("?x"), atom, ty))
        }
        7 => format!(
            "(forn ({}) (?x - {ty}) {})",
            r.below(4),
            formula(r, d, Some("?x"), atom, ty)
        ),
        _ => {
            let body = formula(r, d, Some("?x"), atom, ty).replace("?x ?x", "?x ?y");
            match r.below(2) {
                0 => format!("(forpairs (?x - {ty}) (?y - {ty}) {body})"),
                _ => format!(
                    "(fornpairs ({}) (?x - {ty}) (?y - {ty}) {body})",
                    r.below(3)
                ),
            }
        }
    }
}

fn robosuite_spec(r: &mut Rng) -> String {
    let goal = formula(r, 4, None, &geo_atom, "graspable");
    format!(
        "(define (problem random_geo)
  (:domain robosuite)
  (:regions
    (zone (:target main_table) (:ranges ((-0.1 -0.1 0.1 0.1))))
    (top_region (:target wine_rack_1))
    (top_region (:target wooden_cabinet_1))
    (cook_region (:target flat_stove_1)))
  (:fixtures
    main_table - table
    wine_rack_1 - wine_rack
    wooden_cabinet_1 - wooden_cabinet
    flat_stove_1 - flat_stove)
  (:objects
    akita_black_bowl_1 - akita_black_bowl
    plate_1 - plate
    wine_bottle_1 - wine_bottle)
  (:init (On plate_1 main_table_zone) {})
  (:goal {goal}))",
        geo_atom(r, None)
    )
}

const BEH_OBJECTS: &[&str] = &["apple.n.01_1", "apple.n.01_2", "apple.n.01_3"];

fn sym_atom(r: &mut Rng, var: Option<&str>) -> String {
    let o = |r: &mut Rng| match var {
        Some(v) if r.below(2) == 0 => v.to_string(),
        _ => r.pick(BEH_OBJECTS).to_string(),
    };
    match r.below(3) {
        0 => format!("(cooked {})", o(r)),
        1 => format!(
            "(ontop {} {})",
            o(r),
            r.pick(&["table.n.02_1", "apple.n.01_1"])
        ),
        _ => format!("(inside {} {})", o(r), o(r)),
    }
}

fn behavior_spec(r: &mut Rng) -> String {
    let goal = formula(r, 4, None, &sym_atom, "apple.n.01");
    format!(
        "(define (problem random_sym)
  (:domain omnigibson)
  (:objects apple.n.01_1 apple.n.01_2 apple.n.01_3 - apple.n.01 table.n.02_1 - table.n.02)
  (:init (ontop apple.n.01_1 table.n.02_1))
  (:goal {goal}))"
    )
}

fn compile(text: &str) -> Option<Graph> {
    let (domains, _) = evwm_stdlib::domain_set();
    evwm_compiler::compile(text, &domains).graph
}

/// A random value, sometimes NaN.
fn coord(r: &mut Rng, lo: f64, hi: f64) -> f64 {
    if r.below(40) == 0 {
        f64::NAN
    } else {
        r.range(lo, hi)
    }
}

/// A random state: entities near one another so that atoms are sometimes true.
fn random_state(r: &mut Rng, layout: &Layout, anchor: &[Vector3<f64>]) -> WorldState {
    let mut st = WorldState::new(layout);
    for s in 0..layout.len() {
        if r.below(12) == 0 {
            continue;
        }
        let base = anchor[s % anchor.len().max(1)];
        let a = anchor[r.below(anchor.len() as u64) as usize];
        let b = if r.below(2) == 0 { a } else { base };
        let p = Vector3::new(
            b.x + coord(r, -0.04, 0.04),
            b.y + coord(r, -0.04, 0.04),
            b.z + coord(r, -0.03, 0.12),
        );
        let rot = match r.below(6) {
            0 => None,
            1 | 2 => Some(
                Rotation3::from_euler_angles(
                    r.range(-0.3, 0.3),
                    r.range(-0.3, 0.3),
                    r.range(-3.2, 3.2),
                )
                .into_inner(),
            ),
            _ => Some(Matrix3::identity()),
        };
        st.set_pose(s as u32, p, rot);
    }
    for j in 0..layout.joint_names().len() {
        if r.below(10) != 0 {
            st.set_joint(
                j as u32,
                coord(r, -1.6, 2.2) * if r.below(2) == 0 { 0.1 } else { 1.0 },
            );
        }
    }
    if r.below(4) != 0 {
        st.contacts = Some(evwm_verify::world::ContactSet::new(layout.len()));
        for _ in 0..r.below(8) {
            let a = r.below(layout.len() as u64) as u32;
            let b = r.below(layout.len() as u64) as u32;
            st.set_contact(a, b);
        }
    }
    st
}

fn random_facts(r: &mut Rng, layout: &Layout, st: &mut WorldState) {
    if r.below(6) == 0 {
        return;
    }
    let mut f = evwm_verify::world::FactSet::default();
    let n = layout.len() as u64;
    for p in 0..layout.predicates().len() {
        for _ in 0..r.below(6) {
            let args: Vec<u32> = (0..r.below(2) + 1).map(|_| r.below(n) as u32).collect();
            f.insert(p as u32, &args);
        }
    }
    st.facts = Some(f);
}

fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

/// Evaluate both ways on `lanes` random states; return the number of registers compared.
fn check(g: &Graph, r: &mut Rng, lanes: usize, symbolic: bool) -> Result<usize, String> {
    check_in(g, None, r, lanes, symbolic)
}

/// [`check`] in a scene (which may add entities, e.g. a rope's links).
fn check_in(
    g: &Graph,
    scene: Option<&Scene>,
    r: &mut Rng,
    lanes: usize,
    symbolic: bool,
) -> Result<usize, String> {
    let interp = Interpreter::new(g, scene);
    let layout = interp.layout().clone();
    let roots = lower::task_roots(g);
    let program = lower::lower(g, &roots);
    let bound = BoundProgram::new(g, program.clone(), layout.clone());
    let anchor: Vec<Vector3<f64>> = (0..4)
        .map(|_| Vector3::new(r.range(-0.2, 0.2), r.range(-0.2, 0.2), r.range(0.85, 1.05)))
        .collect();
    let mut states: Vec<WorldState> = (0..lanes)
        .map(|_| random_state(r, &layout, &anchor))
        .collect();
    let mut s0 = random_state(r, &layout, &anchor);
    if symbolic {
        for st in &mut states {
            random_facts(r, &layout, st);
        }
        random_facts(r, &layout, &mut s0);
    }
    let th = Thresholds {
        tau_move: r.range(0.01, 0.1),
        tau_eef: 0.05,
        tau_place: r.range(0.01, 0.1),
        tau_lift: r.range(0.01, 0.1),
        tau_j: 0.05,
    };
    let batch = StateBatch::from_states(&layout, &states);
    let mut compared = 0;
    for profile in [Profile::Libero, Profile::Strict] {
        for events in [false, true] {
            let mut regs = Registers::new();
            bound.eval_batch(&batch, profile, events.then_some((&s0, &th)), &mut regs);
            for (i, st) in states.iter().enumerate() {
                // The batch must hold the state it was given.
                let back = batch.lane(&layout, i);
                for s in 0..layout.len() as u32 {
                    let (a, b) = (back.position(s), st.position(s));
                    let ok = match (a, b) {
                        (Some(a), Some(b)) => (0..3).all(|k| same(a[k], b[k])),
                        (None, None) => true,
                        _ => false,
                    };
                    if !ok {
                        return Err(format!("lane {i} slot {s}: position not kept"));
                    }
                }
                for (_, root) in &roots {
                    let memo = if events {
                        interp.eval_all_events(&s0, st, profile, &th, *root)
                    } else {
                        interp.eval_all(st, profile, *root)
                    };
                    for (n, m) in memo.iter().enumerate() {
                        let Some(want) = m else { continue };
                        let reg = program.node_regs[n].expect("reached nodes are lowered");
                        let got = regs.get(reg, i);
                        compared += 1;
                        if got.truth != want.truth || !same(got.margin, want.margin) {
                            return Err(format!(
                                "{profile:?} events={events} lane {i} node {}: program {:?} {}, interpreter {:?} {}",
                                g.node_text(evwm_compiler::arena::Handle::from_index(n)),
                                got.truth,
                                got.margin,
                                want.truth,
                                want.margin
                            ));
                        }
                    }
                }
            }
        }
    }
    // Scores are finite for finite inputs, and labels are deterministic.
    let v = Verifier::new(g.clone(), scene, Profile::Libero);
    let scores = v.score_batch(&s0, &batch);
    for (i, s) in scores.iter().enumerate() {
        for x in [s.task, s.semantic, s.physical, s.uncertainty, s.total] {
            if !x.is_finite() {
                return Err(format!("lane {i}: score {s:?} not finite"));
            }
        }
        let again = v.labels(&s0, &states[i]);
        let batch_lane = v.labels_batch(&s0, &batch).lane(i);
        if !again.iter().zip(&batch_lane).all(|(a, b)| same(*a, *b)) {
            return Err(format!(
                "lane {i}: labels differ between batch and single state"
            ));
        }
    }
    Ok(compared)
}

#[test]
fn wine_rack_spec_agrees() {
    let text = std::fs::read_to_string(
        evwm_tests::repo().join("specs/libero_goal/put_the_wine_bottle_on_the_rack.bddl"),
    )
    .unwrap();
    let g = compile(&text).unwrap();
    let mut r = Rng::new(7);
    for _ in 0..20 {
        check(&g, &mut r, 32, false).unwrap();
    }
}

#[test]
fn navigation_spec_agrees() {
    let text =
        std::fs::read_to_string(evwm_tests::repo().join("specs/navigation/pointmaze_umaze.bddl"))
            .unwrap();
    let g = compile(&text).unwrap();
    let mut r = Rng::new(11);
    for _ in 0..20 {
        check(&g, &mut r, 32, false).unwrap();
    }
}

/// Two ropes and two target shapes, each a different number of parts (objects and sites).
fn rope_scene() -> Scene {
    let mut s = Scene::new();
    for (parent, kind, n) in [
        ("rope_1", SceneKind::Object, 6),
        ("rope_2", SceneKind::Site, 4),
        ("rope_1_goal", SceneKind::Site, 5),
        ("rope_2_goal", SceneKind::Site, 3),
    ] {
        for k in 0..n {
            s.entities.insert(
                format!("{parent}_part_{k}"),
                SceneEntity {
                    parent: Some(Some(parent.into())),
                    ..SceneEntity::new(kind)
                },
            );
        }
    }
    s
}

fn rope_atom(r: &mut Rng, var: Option<&str>) -> String {
    let rope = |r: &mut Rng| match var {
        Some(v) if r.below(2) == 0 => v.to_string(),
        _ => r.pick(&["rope_1", "rope_2"]).to_string(),
    };
    let goal = |r: &mut Rng| {
        r.pick(&["rope_1_goal", "rope_2_goal", "rope_1"])
            .to_string()
    };
    match r.below(6) {
        0..=3 => format!("(shape_matches {} {})", rope(r), goal(r)),
        4 => format!("(moved {})", rope(r)),
        _ => format!("(near {} {})", rope(r), goal(r)),
    }
}

/// A random deformable spec: shape atoms (and events) under connectives and quantifiers over
/// the ropes, with a random Chamfer threshold.
fn rope_spec(r: &mut Rng) -> String {
    let goal = formula(r, 3, None, &rope_atom, "deformable");
    format!(
        "(define (problem p) (:domain deformable)
  (:fixtures rope_1_goal rope_2_goal - target_shape)
  (:objects rope_1 rope_2 - rope)
  (:goal {goal})
  (:verifier (tau_chamfer {})))",
        r.range(0.02, 0.5)
    )
}

#[test]
fn rope_spec_agrees() {
    let text =
        std::fs::read_to_string(evwm_tests::repo().join("specs/rope/push_rope.bddl")).unwrap();
    let g = compile(&text).unwrap();
    let mut scene = Scene::new();
    for (parent, kind) in [
        ("rope_1", SceneKind::Object),
        ("rope_1_goal", SceneKind::Site),
    ] {
        for k in 0..7 {
            scene.entities.insert(
                format!("{parent}_{k}"),
                SceneEntity {
                    parent: Some(Some(parent.into())),
                    ..SceneEntity::new(kind)
                },
            );
        }
    }
    let mut r = Rng::new(13);
    for _ in 0..20 {
        check_in(&g, Some(&scene), &mut r, 32, false).unwrap();
        check(&g, &mut r, 8, false).unwrap();
    }
}

/// Random deformable specs: program and interpreter agree, and shape atoms take every verdict.
#[test]
fn random_rope_specs_agree() {
    let scene = rope_scene();
    let mut r = Rng::new(17);
    let mut compiled = 0;
    let mut tally = [0usize; 3];
    for _ in 0..150 {
        let text = rope_spec(&mut r);
        let Some(g) = compile(&text) else { continue };
        compiled += 1;
        check_in(&g, Some(&scene), &mut r, 16, false)
            .unwrap_or_else(|e| panic!("{e}\nspec:\n{text}"));
        let layout = Layout::new(Some(&g), Some(&scene));
        let anchor = vec![Vector3::new(0.0, 0.0, 0.9), Vector3::new(0.1, -0.1, 0.95)];
        for _ in 0..8 {
            let st = random_state(&mut r, &layout, &anchor);
            for a in g.atoms.values() {
                if a.predicate == "shape_matches" {
                    let prim = evwm_stdlib::Primitive::resolve(&layout, &a.predicate).unwrap();
                    let args: Vec<u32> = a.args.iter().map(|&e| layout.graph_slot(e)).collect();
                    let e = evwm_stdlib::registry::eval_atom(
                        &layout,
                        &st,
                        Profile::Libero,
                        prim,
                        &args,
                    );
                    tally[e.truth as usize] += 1;
                }
            }
        }
    }
    assert!(compiled > 100, "compiled {compiled}/150");
    assert!(
        tally.iter().all(|&c| c > 20),
        "[false, unknown, true] {tally:?}"
    );
}

#[test]
fn handle_layout_roles() {
    // Sanity for the generators: the random robosuite spec has sites, bodies and a surface.
    let mut r = Rng::new(1);
    let g = (0..50)
        .find_map(|_| compile(&robosuite_spec(&mut r)))
        .expect("some random spec compiles");
    let l = Layout::new(Some(&g), None);
    let roles: Vec<Role> = l.entities().iter().map(|e| e.role).collect();
    assert!(
        roles.contains(&Role::Site)
            && roles.contains(&Role::Body)
            && roles.contains(&Role::Surface)
    );
}

fn run_random(seed: u64, symbolic: bool) -> Result<(), TestCaseError> {
    let mut r = Rng::new(seed);
    let text = if symbolic {
        behavior_spec(&mut r)
    } else {
        robosuite_spec(&mut r)
    };
    let Some(g) = compile(&text) else {
        // Some random goals are ill-typed (e.g. `near` of a fixture); only graphs are checked.
        return Ok(());
    };
    check(&g, &mut r, 8, symbolic)
        .map_err(|e| TestCaseError::fail(format!("{e}\nspec:\n{text}")))?;
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn program_agrees_with_interpreter_geometric(seed in any::<u64>()) {
        run_random(seed, false)?;
    }

    #[test]
    fn program_agrees_with_interpreter_symbolic(seed in any::<u64>()) {
        run_random(seed, true)?;
    }
}

/// Enough random specs compile for the property tests to mean something.
#[test]
fn random_specs_mostly_compile() {
    let mut r = Rng::new(42);
    let (mut geo, mut sym) = (0, 0);
    for _ in 0..200 {
        geo += compile(&robosuite_spec(&mut r)).is_some() as usize;
        sym += compile(&behavior_spec(&mut r)).is_some() as usize;
    }
    assert!(
        geo > 100 && sym > 100,
        "compiled {geo}/200 geometric, {sym}/200 symbolic"
    );
    let _ = Truth::Unknown;
}

/// The generators exercise every verdict: true, false and unknown registers all occur, for
/// atoms and for connectives.
#[test]
fn random_cases_cover_every_verdict() {
    let mut r = Rng::new(3);
    let mut tally = [[0usize; 3]; 2];
    for k in 0..120 {
        let symbolic = k % 2 == 1;
        let text = if symbolic {
            behavior_spec(&mut r)
        } else {
            robosuite_spec(&mut r)
        };
        let Some(g) = compile(&text) else { continue };
        let layout = Layout::new(Some(&g), None);
        let program = lower::lower(&g, &lower::task_roots(&g));
        let bound = BoundProgram::new(&g, program.clone(), layout.clone());
        let anchor = vec![Vector3::new(0.0, 0.0, 0.9); 2];
        let mut states: Vec<WorldState> = (0..8)
            .map(|_| random_state(&mut r, &layout, &anchor))
            .collect();
        if symbolic {
            for st in &mut states {
                random_facts(&mut r, &layout, st);
            }
        }
        let s0 = random_state(&mut r, &layout, &anchor);
        let batch = StateBatch::from_states(&layout, &states);
        let mut regs = Registers::new();
        bound.eval_batch(
            &batch,
            Profile::Libero,
            Some((&s0, &Thresholds::default())),
            &mut regs,
        );
        for (reg, ins) in program.instrs.iter().enumerate() {
            let atom = matches!(ins, lower::Instr::Atom(_)) as usize;
            for t in regs.truth(reg as u32) {
                tally[atom][*t as usize] += 1;
            }
        }
    }
    println!(
        "connectives [false, unknown, true]: {:?}; atoms: {:?}",
        tally[0], tally[1]
    );
    for row in tally {
        assert!(row.iter().all(|&c| c > 50), "{tally:?}");
    }
}

#[test]
fn clear_contact_removes_one_pair_and_keeps_the_lane_known() {
    // A lane edited with set_contact / clear_contact reads back as the state built the same
    // way, and a state with the contact set then cleared equals one that never had it.
    let mut r = Rng::new(7);
    let g = (0..50)
        .find_map(|_| compile(&robosuite_spec(&mut r)))
        .expect("some random spec compiles");
    let layout = Layout::new(Some(&g), None);
    assert!(layout.len() >= 3);
    let mut st = WorldState::new(&layout);
    st.contacts = Some(evwm_verify::world::ContactSet::new(layout.len()));
    st.set_contact(0, 1);
    st.set_contact(1, 2);
    let mut batch = StateBatch::from_states(&layout, &[st.clone(), st.clone()]);
    batch.clear_contact(0, 2, 1);
    assert_eq!(batch.in_contact(0, 1, 2), Some(false));
    assert_eq!(batch.in_contact(0, 0, 1), Some(true));
    assert_eq!(
        batch.in_contact(1, 1, 2),
        Some(true),
        "other lanes untouched"
    );
    // A pair no lane records, and a lane out of range: no-ops.
    batch.clear_contact(0, 0, 2);
    batch.clear_contact(9, 0, 1);
    assert_eq!(batch.in_contact(0, 0, 2), Some(false));
    let mut want = WorldState::new(&layout);
    want.contacts = Some(evwm_verify::world::ContactSet::new(layout.len()));
    want.set_contact(0, 1);
    let lane = batch.lane(&layout, 0);
    for a in 0..layout.len() {
        for b in 0..layout.len() {
            assert_eq!(
                lane.in_contact(a as _, b as _),
                want.in_contact(a as _, b as _)
            );
        }
    }
    // Unknown contacts stay unknown: clearing does not make them recorded.
    let bare = WorldState::new(&layout);
    let mut batch = StateBatch::from_states(&layout, &[bare]);
    batch.clear_contact(0, 0, 1);
    assert_eq!(batch.in_contact(0, 0, 1), None);
    // The column writer equals lane-by-lane set/clear, including a pair no lane recorded yet.
    let mut st = WorldState::new(&layout);
    st.contacts = Some(evwm_verify::world::ContactSet::new(layout.len()));
    st.set_contact(0, 1);
    let unknown = WorldState::new(&layout);
    let states = [st.clone(), unknown.clone(), st, unknown];
    let mut by_lane = StateBatch::from_states(&layout, &states);
    let mut by_col = by_lane.clone();
    let want = [false, true, true, false];
    for (i, &w) in want.iter().enumerate() {
        for (a, b) in [(0, 1), (1, 2)] {
            if w {
                by_lane.set_contact(i, a, b);
            } else {
                by_lane.clear_contact(i, a, b);
            }
        }
    }
    by_col.set_contact_lanes(0, 1, |i| want[i]);
    by_col.set_contact_lanes(1, 2, |i| want[i]);
    for i in 0..states.len() {
        for a in 0..layout.len() {
            for b in 0..layout.len() {
                let (a, b) = (a as _, b as _);
                assert_eq!(
                    by_col.in_contact(i, a, b),
                    by_lane.in_contact(i, a, b),
                    "lane {i} ({a}, {b})"
                );
            }
        }
    }
    assert_eq!(
        by_col.in_contact(3, 0, 1),
        None,
        "a cleared unknown lane stays unknown"
    );
    assert_eq!(
        by_col.in_contact(1, 1, 2),
        Some(true),
        "a lane set in contact becomes known"
    );
}
