//! The reference interpreter: evaluates the compiler's typed predicate graph on one world state.
//!
//! It is written to be obviously correct, not fast: every node reachable from the root is
//! evaluated once (the graph is a DAG; results are memoised per call), children before parents,
//! with an explicit stack (no recursion, so deep formulas cannot overflow it). Every child is
//! evaluated; nothing short-circuits.
//!
//! Truth values follow Kleene's three-valued logic. Margins (signed robustness, positive iff
//! true) combine as in STL:
//!
//! | node | verdict | margin |
//! |---|---|---|
//! | atom | the kernel's ([`evwm_stdlib::kernels`]) | the kernel's |
//! | `true` / `false` | | +∞ / −∞ |
//! | `not a` | Kleene not | −m(a) |
//! | `and` / `forall` | Kleene min | min (empty: +∞) |
//! | `or` / `exists` | Kleene max | max (empty: −∞) |
//! | `imply a c` | (not a) or c | max(−m(a), m(c)) |
//! | `forn N` | exactly N of the K groundings | min(m₍N₎, −m₍N+1₎), m₍i₎ the i-th largest margin, m₍0₎ = +∞, m₍K+1₎ = −∞; −∞ if N > K |
//! | `forpairs` | rows with a true cell ≥ L and columns with a true cell ≥ L, L = min(M, N) | min(r₍L₎, c₍L₎): r₍L₎ the L-th largest row margin (a row's margin is the max of its cells), likewise columns; +∞ if L = 0 |
//! | `fornpairs N` | as `forpairs` with L = N | as `forpairs` with L = N; −∞ if N exceeds the rows or the columns |
//! | derived | its body's | its body's |
//! | temporal | unknown (evaluated over logs, not states) | NaN |
//!
//! The event predicates `moved`, `lifted`, `near` compare with the episode's first state: they
//! are unknown on one state, and [`Interpreter::eval_all_events`] evaluates them on a pair
//! (s₀, s_t) with the labeler's thresholds ([`evwm_stdlib::kernels::events`]).
//!
//! Margins of unknown children are NaN when nothing about them is known; `min`/`max` skip NaN, and
//! counting quantifiers sort only the non-NaN margins, so an unknown verdict still carries the
//! robustness of what is known. For a known verdict the margin's sign agrees with it (up to ties
//! at zero).

use evwm_compiler::ast::QuantKind;
use evwm_compiler::graph::{AtomId, Graph, Node, NodeId};
use evwm_stdlib::kernels::events::{eval_event, EventPred, Thresholds};
use evwm_stdlib::kernels::{Eval, Primitive, Profile, Truth};
use evwm_stdlib::registry::eval_atom;
use evwm_stdlib::state::{Frame, Scene};
use evwm_stdlib::world::{Layout, Slot, WorldState};
use std::fmt;

/// Why an atom given by name cannot be evaluated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum AtomError {
    /// Not of the form `(pred arg ...)`.
    Syntax(String),
    UnknownPredicate(String),
    UnknownEntity(String),
    Arity {
        predicate: String,
        expected: usize,
        found: usize,
    },
}

impl fmt::Display for AtomError {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            AtomError::Syntax(s) => {
                write!(f, "`{s}` is not an atom of the form `(predicate arg ...)`")
            }
            AtomError::UnknownPredicate(p) => write!(f, "no kernel for predicate `{p}`"),
            AtomError::UnknownEntity(e) => {
                write!(f, "`{e}` is neither in the spec nor in the scene")
            }
            AtomError::Arity {
                predicate,
                expected,
                found,
            } => write!(f, "`{predicate}` takes {expected} arguments, found {found}"),
        }
    }
}

impl std::error::Error for AtomError {}

/// Split `(on a b)` into `("on", ["a", "b"])` (lower-casing the predicate).
pub fn parse_atom_text(text: &str) -> Result<(String, Vec<String>), AtomError> {
    let t = text.trim();
    let inner = t
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(|| AtomError::Syntax(text.to_string()))?;
    let mut words = inner.split_whitespace();
    let pred = words
        .next()
        .ok_or_else(|| AtomError::Syntax(text.to_string()))?;
    if pred.contains(['(', ')']) {
        return Err(AtomError::Syntax(text.to_string()));
    }
    Ok((pred.to_lowercase(), words.map(str::to_string).collect()))
}

/// The reference interpreter of one compiled spec, bound to one scene.
pub struct Interpreter<'g> {
    graph: &'g Graph,
    layout: Layout,
    /// The kernel and argument slots of every graph atom (`None`: no kernel, always unknown).
    atoms: Vec<Option<(Primitive, Vec<Slot>)>>,
    /// Which event predicate each graph atom is, if any.
    events: Vec<Option<EventPred>>,
}

impl<'g> Interpreter<'g> {
    pub fn new(graph: &'g Graph, scene: Option<&Scene>) -> Self {
        let layout = Layout::new(Some(graph), scene);
        let atoms = graph
            .atoms
            .values()
            .iter()
            .map(|a| {
                let prim = Primitive::resolve(&layout, &a.predicate)?;
                if prim.arity().is_some_and(|n| n != a.args.len()) {
                    return None;
                }
                Some((prim, a.args.iter().map(|&e| layout.graph_slot(e)).collect()))
            })
            .collect();
        let events = graph
            .atoms
            .values()
            .iter()
            .map(|a| EventPred::from_name(&a.predicate))
            .collect();
        Interpreter {
            graph,
            layout,
            atoms,
            events,
        }
    }

    pub fn graph(&self) -> &'g Graph {
        self.graph
    }
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Convert a frame into this interpreter's layout.
    pub fn state(&self, frame: &Frame) -> WorldState {
        self.layout.state(frame)
    }

    /// One graph atom.
    pub fn atom(&self, st: &WorldState, profile: Profile, a: AtomId) -> Eval {
        match &self.atoms[a.index()] {
            Some((prim, args)) => eval_atom(&self.layout, st, profile, *prim, args),
            None => Eval::UNKNOWN,
        }
    }

    /// An arbitrary atom given by predicate and entity names (the spec's or the scene's),
    /// whether or not the spec mentions it.
    pub fn atom_by_names(
        &self,
        st: &WorldState,
        profile: Profile,
        predicate: &str,
        args: &[&str],
    ) -> Result<Eval, AtomError> {
        let pred = predicate.to_lowercase();
        let prim = Primitive::resolve(&self.layout, &pred)
            .ok_or_else(|| AtomError::UnknownPredicate(pred.clone()))?;
        if let Some(n) = prim.arity() {
            if n != args.len() {
                return Err(AtomError::Arity {
                    predicate: pred,
                    expected: n,
                    found: args.len(),
                });
            }
        }
        let slots = args
            .iter()
            .map(|a| {
                self.layout
                    .slot(a.trim_start_matches('?'))
                    .ok_or_else(|| AtomError::UnknownEntity(a.to_string()))
            })
            .collect::<Result<Vec<Slot>, _>>()?;
        Ok(eval_atom(&self.layout, st, profile, prim, &slots))
    }

    /// An atom written as text, e.g. `(on wine_bottle_1 wine_rack_1_top_region)`.
    pub fn atom_text(
        &self,
        st: &WorldState,
        profile: Profile,
        text: &str,
    ) -> Result<Eval, AtomError> {
        let (p, args) = parse_atom_text(text)?;
        let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        self.atom_by_names(st, profile, &p, &args)
    }

    /// The goal.
    pub fn goal(&self, st: &WorldState, profile: Profile) -> Eval {
        self.eval(st, profile, self.graph.goal)
    }

    /// The goal's top-level conjuncts (the goal itself when it is not an `and`) and their values.
    pub fn conjuncts(&self, st: &WorldState, profile: Profile) -> Vec<(NodeId, Eval)> {
        let memo = self.eval_all(st, profile, self.graph.goal);
        let kids = match &self.graph.nodes[self.graph.goal] {
            Node::And { args } => args.clone(),
            _ => vec![self.graph.goal],
        };
        kids.into_iter()
            .map(|k| (k, memo[k.index()].unwrap_or(Eval::UNKNOWN)))
            .collect()
    }

    /// One node.
    pub fn eval(&self, st: &WorldState, profile: Profile, root: NodeId) -> Eval {
        self.eval_all(st, profile, root)[root.index()].unwrap_or(Eval::UNKNOWN)
    }

    /// Every node reachable from `root`, indexed by node (`None` for nodes not reached).
    pub fn eval_all(&self, st: &WorldState, profile: Profile, root: NodeId) -> Vec<Option<Eval>> {
        self.eval_all_ctx(st, profile, root, None)
    }

    /// Like [`Interpreter::eval_all`] on the pair (`s0`, `st`): event atoms (`moved`, `lifted`,
    /// `near`) are evaluated with thresholds `th` instead of being unknown.
    pub fn eval_all_events(
        &self,
        s0: &WorldState,
        st: &WorldState,
        profile: Profile,
        th: &Thresholds,
        root: NodeId,
    ) -> Vec<Option<Eval>> {
        self.eval_all_ctx(st, profile, root, Some((s0, th)))
    }

    /// One graph atom on the pair (`s0`, `st`).
    pub fn atom_events(
        &self,
        s0: &WorldState,
        st: &WorldState,
        profile: Profile,
        th: &Thresholds,
        a: AtomId,
    ) -> Eval {
        match (&self.atoms[a.index()], self.events[a.index()]) {
            (Some((Primitive::Event, args)), Some(ev)) => {
                eval_event(&self.layout, s0, st, ev, args, th)
            }
            _ => self.atom(st, profile, a),
        }
    }

    fn eval_all_ctx(
        &self,
        st: &WorldState,
        profile: Profile,
        root: NodeId,
        ctx: Option<(&WorldState, &Thresholds)>,
    ) -> Vec<Option<Eval>> {
        let nodes = &self.graph.nodes;
        let mut memo: Vec<Option<Eval>> = vec![None; nodes.len()];
        // (node, children pushed?)
        let mut stack: Vec<(NodeId, bool)> = vec![(root, false)];
        while let Some((n, expanded)) = stack.pop() {
            if memo[n.index()].is_some() {
                continue;
            }
            if !expanded {
                stack.push((n, true));
                for c in nodes[n].children() {
                    if memo[c.index()].is_none() {
                        stack.push((c, false));
                    }
                }
                continue;
            }
            let v = |c: NodeId| memo[c.index()].unwrap_or(Eval::UNKNOWN);
            let e = match &nodes[n] {
                Node::Const { value } => Eval::known(
                    *value,
                    if *value {
                        f64::INFINITY
                    } else {
                        f64::NEG_INFINITY
                    },
                ),
                Node::Atom { atom } => match ctx {
                    Some((s0, th)) => self.atom_events(s0, st, profile, th, *atom),
                    None => self.atom(st, profile, *atom),
                },
                Node::Not { arg } => not(v(*arg)),
                Node::And { args } => and(args.iter().map(|&c| v(c))),
                Node::Or { args } => or(args.iter().map(|&c| v(c))),
                Node::Imply {
                    antecedent,
                    consequent,
                } => or([not(v(*antecedent)), v(*consequent)]),
                Node::Quant { kind, body, .. } => {
                    let vals = body.iter().map(|&c| v(c));
                    match kind {
                        QuantKind::Forall => and(vals),
                        QuantKind::Exists => or(vals),
                        QuantKind::ForN(k) => exactly(*k, &vals.collect::<Vec<_>>()),
                    }
                }
                Node::Pairs {
                    n: k,
                    rows,
                    cols,
                    cells,
                    ..
                } => {
                    let grid: Vec<Option<Eval>> = cells.iter().map(|c| c.map(v)).collect();
                    let need = match k {
                        None => rows.len().min(cols.len()) as u64,
                        Some(k) => *k,
                    };
                    coverage(need, rows.len(), cols.len(), &grid)
                }
                Node::Derived { body, .. } => v(*body),
                Node::Temporal { .. } => Eval::UNKNOWN,
            };
            memo[n.index()] = Some(e);
        }
        memo
    }
}

/// Kleene not; margin negated.
pub fn not(e: Eval) -> Eval {
    Eval::new(!e.truth, -e.margin)
}

/// Kleene and; margin min (NaN skipped); empty: true, +∞.
pub fn and(it: impl IntoIterator<Item = Eval>) -> Eval {
    it.into_iter()
        .fold(Eval::new(Truth::True, f64::INFINITY), |acc, e| {
            Eval::new(acc.truth.and(e.truth), acc.margin.min(e.margin))
        })
}

/// Kleene or; margin max (NaN skipped); empty: false, −∞.
pub fn or(it: impl IntoIterator<Item = Eval>) -> Eval {
    it.into_iter()
        .fold(Eval::new(Truth::False, f64::NEG_INFINITY), |acc, e| {
            Eval::new(acc.truth.or(e.truth), acc.margin.max(e.margin))
        })
}

/// The i-th largest (1-based) of the non-NaN margins; +∞ for i = 0, −∞ past the end.
fn kth_largest(sorted_desc: &[f64], i: usize) -> f64 {
    if i == 0 {
        f64::INFINITY
    } else {
        sorted_desc.get(i - 1).copied().unwrap_or(f64::NEG_INFINITY)
    }
}

fn sorted_margins(vals: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut m: Vec<f64> = vals.filter(|x| !x.is_nan()).collect();
    m.sort_by(|a, b| b.total_cmp(a));
    m
}

/// `at_least(need)` of Kleene values: true if `t ≥ need`, false if `t + u < need`.
fn at_least(need: u64, t: u64, u: u64) -> Truth {
    if t >= need {
        Truth::True
    } else if t + u < need {
        Truth::False
    } else {
        Truth::Unknown
    }
}

/// `forn (n)`: exactly `n` of `vals` are true.
pub fn exactly(n: u64, vals: &[Eval]) -> Eval {
    let t = vals.iter().filter(|e| e.truth == Truth::True).count() as u64;
    let u = vals.iter().filter(|e| e.truth == Truth::Unknown).count() as u64;
    let truth = if t > n || t + u < n {
        Truth::False
    } else if u == 0 {
        Truth::True
    } else {
        Truth::Unknown
    };
    let m = sorted_margins(vals.iter().map(|e| e.margin));
    let margin = if n as usize > vals.len() {
        f64::NEG_INFINITY
    } else {
        let n = n as usize;
        kth_largest(&m, n).min(-kth_largest(&m, n + 1))
    };
    Eval::new(truth, margin)
}

/// BEHAVIOR's row/column coverage over a row-major `rows × cols` grid (`None` cells, the
/// diagonal, count as false): at least `need` rows with a true cell and at least `need` columns
/// with a true cell. Not a one-to-one matching.
pub fn coverage(need: u64, rows: usize, cols: usize, grid: &[Option<Eval>]) -> Eval {
    let cell = |r: usize, c: usize| {
        grid.get(r * cols + c)
            .copied()
            .flatten()
            .unwrap_or(Eval::new(Truth::False, f64::NEG_INFINITY))
    };
    let row_vals: Vec<Eval> = (0..rows)
        .map(|r| or((0..cols).map(|c| cell(r, c))))
        .collect();
    let col_vals: Vec<Eval> = (0..cols)
        .map(|c| or((0..rows).map(|r| cell(r, c))))
        .collect();
    let side = |vals: &[Eval]| {
        let t = vals.iter().filter(|e| e.truth == Truth::True).count() as u64;
        let u = vals.iter().filter(|e| e.truth == Truth::Unknown).count() as u64;
        let m = sorted_margins(vals.iter().map(|e| e.margin));
        let margin = if need as usize > vals.len() {
            f64::NEG_INFINITY
        } else {
            kth_largest(&m, need as usize)
        };
        Eval::new(at_least(need, t, u), margin)
    };
    and([side(&row_vals), side(&col_vals)])
}
