//! The goal compiler's task-independent half: a compiled goal as a disjunction of conjunctions
//! of literals (stdlib atoms, possibly negated), and the plan, refusal and retry records every
//! task's skill planner returns. The skills themselves and their pre/postconditions live with
//! their task (`tabletop/skills.rs`, the navigation tasks' waypoints).

use evwm_compiler::ast::QuantKind;
use evwm_compiler::graph::{AtomId, Graph, Node, NodeId};

/// A goal literal: a stdlib atom of the spec's graph, or its negation. Two literals are equal
/// when their sign, predicate and arguments are (whether or not the spec's graph has the atom).
#[derive(Clone, Debug)]
pub struct Literal {
    pub positive: bool,
    /// The atom in the spec's graph (`None` for a precondition atom the spec never mentions).
    pub atom: Option<AtomId>,
    /// Lower-case predicate.
    pub predicate: String,
    pub args: Vec<String>,
}

impl PartialEq for Literal {
    fn eq(&self, o: &Literal) -> bool {
        self.positive == o.positive && self.predicate == o.predicate && self.args == o.args
    }
}
impl Eq for Literal {}

impl Literal {
    pub fn new(positive: bool, predicate: &str, args: &[&str]) -> Literal {
        Literal {
            positive,
            atom: None,
            predicate: predicate.to_string(),
            args: args.iter().map(|a| a.to_string()).collect(),
        }
    }
    fn of(g: &Graph, a: AtomId, positive: bool) -> Literal {
        let atom = &g.atoms[a];
        Literal {
            positive,
            atom: Some(a),
            predicate: atom.predicate.to_lowercase(),
            args: atom
                .args
                .iter()
                .map(|&e| g.entities[e].name.clone())
                .collect(),
        }
    }
    /// The atom, `(on a b)`.
    pub fn atom_text(&self) -> String {
        format!("({} {})", self.predicate, self.args.join(" "))
    }
    pub fn negate(&self) -> Literal {
        Literal {
            positive: !self.positive,
            ..self.clone()
        }
    }
    /// The same atom, either sign.
    pub fn same_atom(&self, o: &Literal) -> bool {
        self.predicate == o.predicate && self.args == o.args
    }
}

impl std::fmt::Display for Literal {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        if self.positive {
            f.write_str(&self.atom_text())
        } else {
            write!(f, "(not {})", self.atom_text())
        }
    }
}

/// Why a goal cannot be planned: the atom (or literal) and the reason.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanError {
    pub atom: String,
    pub reason: String,
}

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "cannot plan {}: {}", self.atom, self.reason)
    }
}
impl std::error::Error for PlanError {}

pub fn refuse<T>(atom: impl std::fmt::Display, reason: impl Into<String>) -> Result<T, PlanError> {
    Err(PlanError {
        atom: atom.to_string(),
        reason: reason.into(),
    })
}

/// One planned skill.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanStep {
    /// The skill and its arguments, e.g. `pick_place(akita_black_bowl_1 -> plate_1)`.
    pub skill: String,
    /// The goal literal (or precondition) it achieves.
    pub target: String,
    /// Its precondition literals.
    pub pre: Vec<String>,
    /// The environment steps it is budgeted.
    pub budget: usize,
}

/// A skill plan.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    pub steps: Vec<PlanStep>,
    /// The goal's literals already true at the start (no skill needed).
    pub satisfied: Vec<String>,
    /// Which branch of a disjunctive goal was chosen (0 for a conjunction), of how many.
    pub branch: (usize, usize),
    /// Seconds spent planning (ordering the skills and sampling their first parameters).
    pub seconds: f64,
}

impl Plan {
    /// The episode length the plan needs: each skill's budget, plus slack for one retry of
    /// the longest.
    pub fn steps_needed(&self) -> usize {
        let sum: usize = self.steps.iter().map(|s| s.budget).sum();
        let longest = self.steps.iter().map(|s| s.budget).max().unwrap_or(0);
        sum + longest / 3
    }
    /// The `--explain-plan` text.
    pub fn explain(&self) -> String {
        let mut s = String::new();
        if self.branch.1 > 1 {
            s.push_str(&format!(
                "goal branch {} of {} (a disjunction: the branch with the shortest plan)\n",
                self.branch.0 + 1,
                self.branch.1
            ));
        }
        for l in &self.satisfied {
            s.push_str(&format!("  already true: {l}\n"));
        }
        if self.steps.is_empty() {
            s.push_str("  empty plan: the goal holds at the start\n");
        }
        for (i, st) in self.steps.iter().enumerate() {
            s.push_str(&format!(
                "  {}. {}  achieves {}  (budget {} steps)\n",
                i + 1,
                st.skill,
                st.target,
                st.budget
            ));
            if !st.pre.is_empty() {
                s.push_str(&format!("       pre: {}\n", st.pre.join(", ")));
            }
        }
        s
    }
}

/// One re-plan during an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Retry {
    /// The environment step it happened at.
    pub step: u64,
    /// Why (the postcondition that failed, or the skill that ran out of time).
    pub why: String,
}

/// At most this many conjunctions come out of a goal's disjunctive normal form.
pub const MAX_BRANCHES: usize = 16;

/// The goal as a disjunction of conjunctions of literals (negations pushed to the atoms;
/// `forall` is a conjunction, `exists` a disjunction, `imply` ¬a ∨ b, derived predicates their
/// bodies). Goals whose normal form would have more than [`MAX_BRANCHES`] branches, counting
/// quantifiers and temporal operators are refused.
pub fn goal_branches(g: &Graph) -> Result<Vec<Vec<Literal>>, PlanError> {
    let b = dnf(g, g.goal, true, 0)?;
    if b.is_empty() {
        return refuse("(goal)", "the goal is false by construction");
    }
    Ok(b)
}

fn dnf(g: &Graph, n: NodeId, pos: bool, depth: usize) -> Result<Vec<Vec<Literal>>, PlanError> {
    if depth > 64 {
        return refuse("(goal)", "nested too deeply to plan");
    }
    let conj = |kids: &[NodeId]| -> Result<Vec<Vec<Literal>>, PlanError> {
        let mut acc: Vec<Vec<Literal>> = vec![vec![]];
        for &k in kids {
            let sub = dnf(g, k, pos, depth + 1)?;
            let mut next = Vec::new();
            for a in &acc {
                for b in &sub {
                    let mut c = a.clone();
                    for l in b {
                        if !c.contains(l) {
                            c.push(l.clone());
                        }
                    }
                    next.push(c);
                }
            }
            if next.len() > MAX_BRANCHES {
                return refuse(
                    "(goal)",
                    format!("its disjunctive normal form has more than {MAX_BRANCHES} branches"),
                );
            }
            acc = next;
        }
        Ok(acc)
    };
    let disj = |kids: &[NodeId]| -> Result<Vec<Vec<Literal>>, PlanError> {
        let mut out = Vec::new();
        for &k in kids {
            out.extend(dnf(g, k, pos, depth + 1)?);
        }
        if out.len() > MAX_BRANCHES {
            return refuse(
                "(goal)",
                format!("its disjunctive normal form has more than {MAX_BRANCHES} branches"),
            );
        }
        Ok(out)
    };
    match &g.nodes[n] {
        Node::Const { value } => Ok(if *value == pos { vec![vec![]] } else { vec![] }),
        Node::Atom { atom } => Ok(vec![vec![Literal::of(g, *atom, pos)]]),
        Node::Not { arg } => dnf(g, *arg, !pos, depth + 1),
        Node::And { args } => {
            if pos {
                conj(args)
            } else {
                disj(args)
            }
        }
        Node::Or { args } => {
            if pos {
                disj(args)
            } else {
                conj(args)
            }
        }
        Node::Imply {
            antecedent,
            consequent,
        } => {
            // a → b  ≡  ¬a ∨ b;  ¬(a → b)  ≡  a ∧ ¬b.
            if pos {
                let mut out = dnf(g, *antecedent, false, depth + 1)?;
                out.extend(dnf(g, *consequent, true, depth + 1)?);
                Ok(out)
            } else {
                let a = dnf(g, *antecedent, true, depth + 1)?;
                let b = dnf(g, *consequent, false, depth + 1)?;
                let mut out = Vec::new();
                for x in &a {
                    for y in &b {
                        let mut c = x.clone();
                        c.extend(y.iter().cloned());
                        out.push(c);
                    }
                }
                Ok(out)
            }
        }
        Node::Quant { kind, body, .. } => match (kind, pos) {
            (QuantKind::Forall, true) | (QuantKind::Exists, false) => conj(body),
            (QuantKind::Exists, true) | (QuantKind::Forall, false) => disj(body),
            _ => refuse(
                "(goal)",
                "a counting quantifier (forn) has no skill plan; write the atoms it counts",
            ),
        },
        Node::Derived { body, .. } => dnf(g, *body, pos, depth + 1),
        Node::Pairs { .. } => refuse(
            "(goal)",
            "a pairing quantifier (forpairs) has no skill plan; write the atoms it pairs",
        ),
        Node::Temporal { .. } => refuse("(goal)", "a temporal operator has no skill plan"),
    }
}
