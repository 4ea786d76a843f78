//! BEHAVIOR goals evaluated from symbolic facts, checked against an independent evaluator.
//!
//! The independent evaluator below is written from `../shared/SEMANTICS.md` directly over the
//! parsed problem (the compiler's AST, before resolution and grounding): quantifiers range over
//! the instances declared in `:objects` with the named category, `forn` is exactly N,
//! `forpairs`/`fornpairs` are row/column coverage over pairs (a, b) with a ≠ b. It shares no code
//! with the interpreter, which evaluates the grounded, hash-consed graph.
//!
//! Cases: every activity in `../shared/corpus/behavior/*/problem0.bddl` under many random truth
//! assignments of its ground atoms, and randomly generated goals (forn, forpairs, fornpairs,
//! imply, nested and shadowing quantifiers) over small object sets. Seeds are fixed.

use evwm_compiler::arena::Arena;
use evwm_compiler::ast::{self, FId, Formula, FormulaKind, Problem, QuantKind, TypedName};
use evwm_compiler::graph::Graph;
use evwm_compiler::DomainSet;
use evwm_tests::{shared, Rng};
use evwm_verify::eval::Interpreter;
use evwm_verify::state::Frame;
use evwm_verify::{Profile, Truth};
use std::collections::HashSet;
use std::path::PathBuf;

// ---------------------------------------------------------------------------------------------
// The independent evaluator (AST level).

type Fact = Vec<String>;

struct Reference<'a> {
    formulas: &'a Arena<Formula>,
    names: &'a ast::Names,
    /// (instance name, category) from `:objects`.
    objects: Vec<(String, String)>,
    facts: &'a HashSet<Fact>,
}

impl Reference<'_> {
    fn instances(&self, v: &TypedName) -> Vec<String> {
        let names = self.names;
        let mut out: Vec<String> = Vec::new();
        for alt in v.ty.iter().flat_map(|t| t.alternatives.iter()) {
            for (name, cat) in &self.objects {
                if *cat == names[alt.sym] && !out.contains(name) {
                    out.push(name.clone());
                }
            }
        }
        out
    }

    fn lookup(env: &[(String, String)], arg: &str) -> String {
        match env.iter().rev().find(|(v, _)| v == arg) {
            Some((_, e)) => e.clone(),
            None => arg.trim_start_matches('?').to_string(),
        }
    }

    fn eval(&self, f: FId, env: &mut Vec<(String, String)>) -> bool {
        let names = self.names;
        match &self.formulas[f].kind {
            FormulaKind::And(v) => {
                let vals: Vec<bool> = v.iter().map(|&c| self.eval(c, env)).collect();
                vals.iter().all(|&b| b)
            }
            FormulaKind::Or(v) => {
                let vals: Vec<bool> = v.iter().map(|&c| self.eval(c, env)).collect();
                vals.iter().any(|&b| b)
            }
            FormulaKind::Not(a) => !self.eval(*a, env),
            FormulaKind::Imply(a, c) => {
                let a = self.eval(*a, env);
                let c = self.eval(*c, env);
                !a || c
            }
            FormulaKind::Atom { pred, args } => {
                let mut key = vec![names[pred.sym].to_string()];
                key.extend(args.iter().map(|a| Self::lookup(env, &names[a.sym])));
                self.facts.contains(&key)
            }
            FormulaKind::Quant { kind, vars, body } => {
                // Every grounding of the variables, first varying slowest.
                let domains: Vec<Vec<String>> = vars.iter().map(|v| self.instances(v)).collect();
                let mut combos: Vec<Vec<String>> = vec![vec![]];
                for d in &domains {
                    combos = combos
                        .iter()
                        .flat_map(|c| d.iter().map(move |e| [c.clone(), vec![e.clone()]].concat()))
                        .collect();
                }
                let mut count = 0u64;
                let mut total = 0u64;
                for combo in combos {
                    let n = env.len();
                    for (v, e) in vars.iter().zip(combo) {
                        env.push((names[v.name.sym].to_string(), e));
                    }
                    if self.eval(*body, env) {
                        count += 1;
                    }
                    total += 1;
                    env.truncate(n);
                }
                match kind {
                    QuantKind::Forall => count == total,
                    QuantKind::Exists => count > 0,
                    QuantKind::ForN(k) => count == *k,
                }
            }
            FormulaKind::Pairs { n, a, b, body } => {
                let rows = self.instances(a);
                let cols = self.instances(b);
                let mut row_hit = vec![false; rows.len()];
                let mut col_hit = vec![false; cols.len()];
                for (i, r) in rows.iter().enumerate() {
                    for (j, c) in cols.iter().enumerate() {
                        if r == c {
                            continue;
                        }
                        let k = env.len();
                        env.push((names[a.name.sym].to_string(), r.clone()));
                        env.push((names[b.name.sym].to_string(), c.clone()));
                        let v = self.eval(*body, env);
                        env.truncate(k);
                        if v {
                            row_hit[i] = true;
                            col_hit[j] = true;
                        }
                    }
                }
                let need = match n {
                    None => rows.len().min(cols.len()),
                    Some(k) => *k as usize,
                };
                row_hit.iter().filter(|&&h| h).count() >= need
                    && col_hit.iter().filter(|&&h| h).count() >= need
            }
            FormulaKind::Temporal { .. } | FormulaKind::Error => {
                panic!("not a BEHAVIOR state formula")
            }
        }
    }
}

fn parse_problem(text: &str) -> Problem {
    let mut diags = Vec::new();
    let tree = evwm_compiler::syntax::parse(text, &mut diags);
    match ast::read_file(&tree, text, &mut diags) {
        Some(ast::File::Problem(p)) => p,
        _ => panic!("not a problem: {diags:?}"),
    }
}

fn objects_of(p: &Problem) -> Vec<(String, String)> {
    p.objects
        .iter()
        .filter_map(|tn| {
            Some((
                p.names[tn.name.sym].to_string(),
                p.names[tn.ty.as_ref()?.alternatives.first()?.sym].to_string(),
            ))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Driving both.

struct Case<'a> {
    name: String,
    graph: &'a Graph,
    problem: &'a Problem,
}

/// Evaluate `trials` random assignments of the graph's ground atoms; return (checked, mismatches).
fn check_case(case: &Case, trials: usize, rng: &mut Rng, report: &mut Vec<String>) -> usize {
    let interp = Interpreter::new(case.graph, None);
    let goal = case.problem.goal.expect("a goal");
    let objects = objects_of(case.problem);
    let atoms: Vec<Fact> = case
        .graph
        .atoms
        .values()
        .iter()
        .map(|a| {
            let mut f = vec![a.predicate.clone()];
            f.extend(a.args.iter().map(|&e| case.graph.entities[e].name.clone()));
            f
        })
        .collect();

    // No facts: symbolic atoms are unknown, so a goal with atoms cannot be known true.
    let st = interp.state(&Frame::new(0.0));
    let g = interp.goal(&st, Profile::Libero);
    assert!(
        atoms.is_empty() || g.truth != Truth::True || !g.margin.is_nan(),
        "{}: goal known without facts",
        case.name
    );

    let mut mismatches = 0;
    for trial in 0..trials {
        // Vary the density so that sparse and dense assignments both occur.
        let p = [0.1, 0.3, 0.5, 0.7, 0.9][trial % 5];
        let facts: Vec<Fact> = atoms.iter().filter(|_| rng.unit() < p).cloned().collect();
        let set: HashSet<Fact> = facts.iter().cloned().collect();
        let mut frame = Frame::new(trial as f64);
        frame.facts = Some(facts);
        let st = interp.state(&frame);
        let got = interp.goal(&st, Profile::Libero);
        let want = Reference {
            formulas: &case.problem.formulas,
            names: &case.problem.names,
            objects: objects.clone(),
            facts: &set,
        }
        .eval(goal, &mut Vec::new());
        if got.truth != Truth::from_bool(want) {
            mismatches += 1;
            if report.len() < 10 {
                report.push(format!(
                    "{} trial {trial}: reference {want}, interpreter {:?} (margin {})",
                    case.name, got.truth, got.margin
                ));
            }
        } else if got.margin.is_finite() && got.margin != 0.0 && (got.margin > 0.0) != want {
            mismatches += 1;
            if report.len() < 10 {
                report.push(format!(
                    "{} trial {trial}: verdict {want} but margin {}",
                    case.name, got.margin
                ));
            }
        }
    }
    mismatches
}

fn domains() -> DomainSet {
    evwm_stdlib::domain_set().0
}

fn compile(text: &str, domains: &DomainSet, what: &str) -> Graph {
    let c = evwm_compiler::compile(text, domains);
    c.graph
        .unwrap_or_else(|| panic!("{what} does not compile: {:?}", c.diagnostics))
}

#[test]
fn corpus_activities_match_the_reference() {
    let dir = shared().join("corpus").join("behavior");
    let domains = domains();
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("corpus/behavior")
        .map(|e| e.unwrap().path().join("problem0.bddl"))
        .filter(|p| p.exists())
        .collect();
    paths.sort();
    assert!(paths.len() >= 40, "found {} activities", paths.len());
    let mut rng = Rng::new(0xB3_4A_71_02);
    let (mut checked, mut bad, mut report) = (0, 0, Vec::new());
    for path in &paths {
        let text = std::fs::read_to_string(path).unwrap();
        let graph = compile(&text, &domains, &path.display().to_string());
        let problem = parse_problem(&text);
        let name = path
            .parent()
            .unwrap()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .to_string();
        bad += check_case(
            &Case {
                name,
                graph: &graph,
                problem: &problem,
            },
            300,
            &mut rng,
            &mut report,
        );
        checked += 300;
    }
    println!(
        "{} activities, {checked} assignments, {bad} mismatches",
        paths.len()
    );
    for r in &report {
        println!("MISMATCH {r}");
    }
    assert_eq!(bad, 0);
}

// ---------------------------------------------------------------------------------------------
// Random goals over small object sets.

const CATEGORIES: &[(&str, usize)] = &[("apple.n.01", 3), ("bowl.n.01", 2), ("table.n.02", 1)];
const UNARY: &[&str] = &["cooked", "open", "broken"];
const BINARY: &[&str] = &["ontop", "inside", "nextto"];

fn constants() -> Vec<String> {
    CATEGORIES
        .iter()
        .flat_map(|(c, n)| (1..=*n).map(move |i| format!("{c}_{i}")))
        .collect()
}

fn term(rng: &mut Rng, scope: &[String]) -> String {
    if !scope.is_empty() && rng.below(4) != 0 {
        scope[rng.below(scope.len() as u64) as usize].clone()
    } else {
        let cs = constants();
        let c = &cs[rng.below(cs.len() as u64) as usize];
        if rng.below(2) == 0 {
            format!("?{c}")
        } else {
            c.clone()
        }
    }
}

fn gen(rng: &mut Rng, depth: u32, scope: &mut Vec<String>, fresh: &mut u32) -> String {
    let leaf = depth == 0 || rng.below(5) == 0;
    if leaf {
        return if rng.below(2) == 0 {
            format!("({} {})", UNARY[rng.below(3) as usize], term(rng, scope))
        } else {
            format!(
                "({} {} {})",
                BINARY[rng.below(3) as usize],
                term(rng, scope),
                term(rng, scope)
            )
        };
    }
    let cat = |rng: &mut Rng| CATEGORIES[rng.below(CATEGORIES.len() as u64) as usize].0;
    // Mostly fresh variables; now and then reuse one in scope (shadowing).
    let var = |rng: &mut Rng, scope: &Vec<String>, fresh: &mut u32| {
        if !scope.is_empty() && rng.below(6) == 0 {
            scope[rng.below(scope.len() as u64) as usize].clone()
        } else {
            *fresh += 1;
            format!("?v{fresh}")
        }
    };
    match rng.below(10) {
        0 => {
            let n = 1 + rng.below(3);
            let kids: Vec<String> = (0..n).map(|_| gen(rng, depth - 1, scope, fresh)).collect();
            format!("(and {})", kids.join(" "))
        }
        1 => {
            let n = 1 + rng.below(3);
            let kids: Vec<String> = (0..n).map(|_| gen(rng, depth - 1, scope, fresh)).collect();
            format!("(or {})", kids.join(" "))
        }
        2 => format!("(not {})", gen(rng, depth - 1, scope, fresh)),
        3 => {
            let a = gen(rng, depth - 1, scope, fresh);
            let c = gen(rng, depth - 1, scope, fresh);
            format!("(imply {a} {c})")
        }
        4..=6 => {
            let v = var(rng, scope, fresh);
            let c = cat(rng);
            scope.push(v.clone());
            let body = gen(rng, depth - 1, scope, fresh);
            scope.pop();
            match rng.below(3) {
                0 => format!("(forall ({v} - {c}) {body})"),
                1 => format!("(exists ({v} - {c}) {body})"),
                _ => format!("(forn ({}) ({v} - {c}) {body})", rng.below(4)),
            }
        }
        _ => {
            let v1 = var(rng, scope, fresh);
            *fresh += 1;
            let v2 = format!("?v{fresh}");
            let (c1, c2) = (cat(rng), cat(rng));
            scope.push(v1.clone());
            scope.push(v2.clone());
            // The body mentions both pair variables, so rows and columns both matter.
            let body = format!(
                "(and ({} {v1} {v2}) {})",
                BINARY[rng.below(3) as usize],
                gen(rng, depth - 1, scope, fresh)
            );
            scope.pop();
            scope.pop();
            if rng.below(2) == 0 {
                format!("(forpairs ({v1} - {c1}) ({v2} - {c2}) {body})")
            } else {
                format!(
                    "(fornpairs ({}) ({v1} - {c1}) ({v2} - {c2}) {body})",
                    rng.below(4)
                )
            }
        }
    }
}

fn synthetic_problem(i: usize, goal: &str) -> String {
    let mut objects = String::new();
    for (c, n) in CATEGORIES {
        if *n > 0 {
            let names: Vec<String> = (1..=*n).map(|k| format!("{c}_{k}")).collect();
            objects.push_str(&format!("    {} - {c}\n", names.join(" ")));
        }
    }
    format!("(define (problem synthetic_{i})\n  (:domain omnigibson)\n  (:objects\n{objects}  )\n  (:init (ontop apple.n.01_1 table.n.02_1))\n  (:goal (and {goal}))\n)\n")
}

#[test]
fn random_goals_match_the_reference() {
    let domains = domains();
    let mut rng = Rng::new(20_240_611);
    let (mut bad, mut report) = (0, Vec::new());
    let mut kinds = [0usize; 3];
    let cases = 400;
    for i in 0..cases {
        let mut fresh = 0;
        let goal = gen(&mut rng, 4, &mut Vec::new(), &mut fresh);
        kinds[0] += goal.matches("(forn ").count();
        kinds[1] += goal.matches("(forpairs ").count();
        kinds[2] += goal.matches("(fornpairs ").count();
        let text = synthetic_problem(i, &goal);
        let graph = compile(&text, &domains, &format!("synthetic problem {i}:\n{text}"));
        let problem = parse_problem(&text);
        bad += check_case(
            &Case {
                name: format!("synthetic {i} {goal}"),
                graph: &graph,
                problem: &problem,
            },
            60,
            &mut rng,
            &mut report,
        );
    }
    println!(
        "{cases} random goals ({} forn, {} forpairs, {} fornpairs), {bad} mismatches",
        kinds[0], kinds[1], kinds[2]
    );
    for r in &report {
        println!("MISMATCH {r}");
    }
    assert!(
        kinds.iter().all(|&k| k > 20),
        "the generator must exercise every counting quantifier: {kinds:?}"
    );
    assert_eq!(bad, 0);
}

/// SEMANTICS.md's example: a 3 × 3 forpairs with no perfect matching is still true.
#[test]
fn forpairs_is_coverage_not_matching() {
    let domains = domains();
    let text = "(define (problem cover) (:domain omnigibson)
      (:objects a.n.01_1 a.n.01_2 a.n.01_3 - a.n.01 b.n.01_1 b.n.01_2 b.n.01_3 - b.n.01)
      (:init (cooked a.n.01_1))
      (:goal (forpairs (?a - a.n.01) (?b - b.n.01) (ontop ?a ?b))))";
    let graph = compile(text, &domains, "cover");
    let interp = Interpreter::new(&graph, None);
    // Rows 1 and 2 only reach column 1; row 3 reaches columns 2 and 3. Every row and every
    // column is covered, yet no perfect matching exists (rows 1 and 2 compete for column 1).
    let facts = [
        ("a.n.01_1", "b.n.01_1"),
        ("a.n.01_2", "b.n.01_1"),
        ("a.n.01_3", "b.n.01_2"),
        ("a.n.01_3", "b.n.01_3"),
    ];
    let mut frame = Frame::new(0.0);
    frame.facts = Some(
        facts
            .iter()
            .map(|(a, b)| vec!["ontop".to_string(), a.to_string(), b.to_string()])
            .collect(),
    );
    let e = interp.goal(&interp.state(&frame), Profile::Libero);
    assert_eq!(e.truth, Truth::True);
    assert!(e.margin > 0.0);
    // Drop the only fact reaching column 3: that column is uncovered.
    frame.facts.as_mut().unwrap().pop();
    let e = interp.goal(&interp.state(&frame), Profile::Libero);
    assert_eq!(e.truth, Truth::False);
    assert!(e.margin <= 0.0);
    // No facts at all: unknown.
    frame.facts = None;
    assert_eq!(
        interp.goal(&interp.state(&frame), Profile::Libero).truth,
        Truth::Unknown
    );
}
