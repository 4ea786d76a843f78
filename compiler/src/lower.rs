//! Lowering: the typed predicate graph to a flat program.
//!
//! A [`Program`] is a list of instructions in which instruction `i` writes register `i` and reads
//! only registers below `i`, so evaluation is one forward loop with no stack and no recursion.
//! Each register holds a Kleene verdict and a margin; an evaluator runs the loop once per state,
//! or once per *batch* of states with each register a column (see `evwm_runtime::program`).
//!
//! Lowering is pure: atoms are referenced by [`AtomId`] and resolved to kernels by whoever binds
//! the program to a world layout. Nodes shared in the graph (it is hash-consed) share a register;
//! `Derived` nodes are their body's register (they write nothing); `Quant` and `Pairs` become the
//! connective their rule needs. The semantics of every instruction is the reference
//! interpreter's (`evwm_runtime::eval`), rule for rule:
//!
//! | instruction | from | verdict | margin |
//! |---|---|---|---|
//! | `const` | `true`/`false` | | ±∞ |
//! | `atom` | an atom node | the kernel's | the kernel's |
//! | `not r` | `not` | Kleene not | −m |
//! | `and r…` | `and`, `forall` | Kleene min | min, NaN skipped (empty: true, +∞) |
//! | `or r…` | `or`, `exists` | Kleene max | max, NaN skipped (empty: false, −∞) |
//! | `imply a c` | `imply` | (not a) or c | max(−m(a), m(c)) |
//! | `exactly N r…` | `forn` | exactly N true | min(m₍N₎, −m₍N+1₎) |
//! | `cover L R×C cells` | `forpairs`, `fornpairs` | ≥ L rows and ≥ L columns with a true cell | min(r₍L₎, c₍L₎) |
//! | `unknown` | temporal operators | unknown | NaN |

use crate::ast::QuantKind;
use crate::graph::{AtomId, Graph, Node, NodeId};
use std::fmt::Write;

/// A register: the index of the instruction that writes it.
pub type Reg = u32;

/// A `cover` cell that is absent (the diagonal of a pairs grid): counts as false.
pub const NO_CELL: Reg = Reg::MAX;

/// A range of the program's operand pool.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Operands {
    pub start: u32,
    pub len: u32,
}

/// One instruction; it writes the register of its own index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Instr {
    Const(bool),
    Atom(AtomId),
    Not(Reg),
    And(Operands),
    Or(Operands),
    Imply(Reg, Reg),
    /// `forn N`: exactly `n` of the operands are true.
    Exactly {
        n: u64,
        args: Operands,
    },
    /// `forpairs`/`fornpairs`: a row-major `rows × cols` grid of operands ([`NO_CELL`] for an
    /// absent cell); at least `need` rows and `need` columns with a true cell.
    Cover {
        need: u64,
        rows: u32,
        cols: u32,
        cells: Operands,
    },
    /// A temporal operator: not defined on states.
    Unknown,
}

/// A named register the caller asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Output {
    pub name: String,
    pub node: NodeId,
    pub reg: Reg,
}

/// The flat program of some roots of one graph.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Program {
    pub instrs: Vec<Instr>,
    /// Operand pool addressed by [`Operands`].
    pub operands: Vec<Reg>,
    pub outputs: Vec<Output>,
    /// `(register, atom)` of every `atom` instruction, in register order.
    pub atoms: Vec<(Reg, AtomId)>,
    /// The register of every graph node reached, indexed by node (`None` when not reached).
    pub node_regs: Vec<Option<Reg>>,
}

impl Program {
    pub fn args(&self, o: Operands) -> &[Reg] {
        &self.operands[o.start as usize..(o.start + o.len) as usize]
    }
    pub fn len(&self) -> usize {
        self.instrs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.instrs.is_empty()
    }
    pub fn output(&self, name: &str) -> Option<Reg> {
        self.outputs.iter().find(|o| o.name == name).map(|o| o.reg)
    }
    pub fn node_reg(&self, n: NodeId) -> Option<Reg> {
        self.node_regs.get(n.index()).copied().flatten()
    }

    /// A readable listing: one line per instruction, then the outputs.
    pub fn render(&self, g: &Graph) -> String {
        let mut s = String::new();
        let regs = |s: &mut String, rs: &[Reg]| {
            for r in rs {
                if *r == NO_CELL {
                    s.push_str(" _");
                } else {
                    let _ = write!(s, " r{r}");
                }
            }
        };
        for (i, ins) in self.instrs.iter().enumerate() {
            let _ = write!(s, "r{i} = ");
            match *ins {
                Instr::Const(b) => s.push_str(if b { "const true" } else { "const false" }),
                Instr::Atom(a) => {
                    let _ = write!(s, "atom {}", g.atom_text(a));
                }
                Instr::Not(r) => {
                    let _ = write!(s, "not r{r}");
                }
                Instr::And(o) => {
                    s.push_str("and");
                    regs(&mut s, self.args(o));
                }
                Instr::Or(o) => {
                    s.push_str("or");
                    regs(&mut s, self.args(o));
                }
                Instr::Imply(a, c) => {
                    let _ = write!(s, "imply r{a} r{c}");
                }
                Instr::Exactly { n, args } => {
                    let _ = write!(s, "exactly {n}");
                    regs(&mut s, self.args(args));
                }
                Instr::Cover {
                    need,
                    rows,
                    cols,
                    cells,
                } => {
                    let _ = write!(s, "cover {need} {rows}x{cols}");
                    regs(&mut s, self.args(cells));
                }
                Instr::Unknown => s.push_str("unknown"),
            }
            s.push('\n');
        }
        for o in &self.outputs {
            let _ = writeln!(s, "out {} = r{}", o.name, o.reg);
        }
        s
    }
}

/// Lower the nodes reachable from `roots` (each named) into one program.
pub fn lower(g: &Graph, roots: &[(String, NodeId)]) -> Program {
    let n = g.nodes.len();
    let mut reached = vec![false; n];
    let mut stack: Vec<NodeId> = roots.iter().map(|(_, r)| *r).collect();
    while let Some(x) = stack.pop() {
        if std::mem::replace(&mut reached[x.index()], true) {
            continue;
        }
        stack.extend(g.nodes[x].children());
    }
    let mut p = Program {
        node_regs: vec![None; n],
        ..Program::default()
    };
    // Children have smaller handles than their parents: ascending handle order is topological.
    for (id, node) in g.nodes.iter() {
        if !reached[id.index()] {
            continue;
        }
        let r = |c: NodeId, p: &Program| p.node_regs[c.index()].expect("child lowered first");
        let ins = match node {
            Node::Derived { body, .. } => {
                p.node_regs[id.index()] = Some(r(*body, &p));
                continue;
            }
            Node::Const { value } => Instr::Const(*value),
            Node::Atom { atom } => Instr::Atom(*atom),
            Node::Not { arg } => Instr::Not(r(*arg, &p)),
            Node::And { args } => Instr::And(push_ops(&mut p, args)),
            Node::Or { args } => Instr::Or(push_ops(&mut p, args)),
            Node::Imply {
                antecedent,
                consequent,
            } => Instr::Imply(r(*antecedent, &p), r(*consequent, &p)),
            Node::Quant { kind, body, .. } => {
                let ops = push_ops(&mut p, body);
                match kind {
                    QuantKind::Forall => Instr::And(ops),
                    QuantKind::Exists => Instr::Or(ops),
                    QuantKind::ForN(k) => Instr::Exactly { n: *k, args: ops },
                }
            }
            Node::Pairs {
                n: k,
                rows,
                cols,
                cells,
                ..
            } => {
                let start = p.operands.len() as u32;
                for c in cells {
                    let reg = c.map_or(NO_CELL, |c| r(c, &p));
                    p.operands.push(reg);
                }
                let need = match k {
                    None => rows.len().min(cols.len()) as u64,
                    Some(k) => *k,
                };
                Instr::Cover {
                    need,
                    rows: rows.len() as u32,
                    cols: cols.len() as u32,
                    cells: Operands {
                        start,
                        len: cells.len() as u32,
                    },
                }
            }
            Node::Temporal { .. } => Instr::Unknown,
        };
        let reg = p.instrs.len() as Reg;
        if let Instr::Atom(a) = ins {
            p.atoms.push((reg, a));
        }
        p.instrs.push(ins);
        p.node_regs[id.index()] = Some(reg);
    }
    p.outputs = roots
        .iter()
        .map(|(name, node)| Output {
            name: name.clone(),
            node: *node,
            reg: p.node_regs[node.index()].expect("root lowered"),
        })
        .collect();
    p
}

fn push_ops(p: &mut Program, nodes: &[NodeId]) -> Operands {
    let start = p.operands.len() as u32;
    for c in nodes {
        let reg = p.node_regs[c.index()].expect("child lowered first");
        p.operands.push(reg);
    }
    Operands {
        start,
        len: nodes.len() as u32,
    }
}

/// The goal's top-level conjuncts: the arguments of an `and` goal, else the goal itself (as
/// `Interpreter::conjuncts` has them).
pub fn goal_conjuncts(g: &Graph) -> Vec<NodeId> {
    match &g.nodes[g.goal] {
        Node::And { args } => args.clone(),
        _ => vec![g.goal],
    }
}

/// The task's standard roots: `goal`, one `subgoal[k]` per top-level goal conjunct, one
/// `init[i]` per `:init` literal.
pub fn task_roots(g: &Graph) -> Vec<(String, NodeId)> {
    let mut roots = vec![("goal".to_string(), g.goal)];
    for (k, c) in goal_conjuncts(g).into_iter().enumerate() {
        roots.push((format!("subgoal[{k}]"), c));
    }
    for (i, &n) in g.init.iter().enumerate() {
        roots.push((format!("init[{i}]"), n));
    }
    roots
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DomainSet;

    const DOMAIN: &str = "(define (domain toy)
  (:requirements :typing)
  (:types thing - category)
  (:predicates (hot ?x - thing) (near ?a - thing ?b - thing))
  (:derived (warm ?x - thing) (or (hot ?x) (exists (?y - thing) (near ?x ?y)))))";

    const PROBLEM: &str = "(define (problem p)
  (:domain toy)
  (:objects a b c - thing)
  (:init (hot a))
  (:goal (and (warm a) (not (warm a)) (forn (2) (?x - thing) (hot ?x))
              (forpairs (?x - thing) (?y - thing) (near ?x ?y))
              (imply (hot b) (hot c)))))";

    fn graph() -> Graph {
        let mut set = DomainSet::new();
        let r = set.add_source("toy.bddl", DOMAIN);
        assert!(r.diagnostics.is_empty(), "{:?}", r.diagnostics);
        let out = crate::compile(PROBLEM, &set);
        out.graph.unwrap_or_else(|| panic!("{:?}", out.diagnostics))
    }

    #[test]
    fn registers_read_only_lower_registers() {
        let g = graph();
        let p = lower(&g, &task_roots(&g));
        for (i, ins) in p.instrs.iter().enumerate() {
            let reads: Vec<Reg> = match *ins {
                Instr::Not(r) => vec![r],
                Instr::Imply(a, c) => vec![a, c],
                Instr::And(o) | Instr::Or(o) | Instr::Exactly { args: o, .. } => p.args(o).to_vec(),
                Instr::Cover { cells, .. } => p
                    .args(cells)
                    .iter()
                    .copied()
                    .filter(|&r| r != NO_CELL)
                    .collect(),
                _ => vec![],
            };
            assert!(reads.iter().all(|&r| (r as usize) < i), "r{i} = {ins:?}");
        }
        // One `atom` instruction per distinct atom; the derived predicate is its body's
        // register, shared by `(warm a)` and `(not (warm a))`.
        let atoms: std::collections::HashSet<_> = p.atoms.iter().map(|(_, a)| *a).collect();
        assert_eq!(atoms.len(), p.atoms.len());
        assert!(p
            .instrs
            .iter()
            .any(|i| matches!(i, Instr::Exactly { n: 2, .. })));
        assert!(p.instrs.iter().any(|i| matches!(
            i,
            Instr::Cover {
                need: 3,
                rows: 3,
                cols: 3,
                ..
            }
        )));
        let text = p.render(&g);
        assert!(text.contains("out goal = r"), "{text}");
        assert_eq!(p.outputs.len(), 1 + goal_conjuncts(&g).len() + g.init.len());
        for (n, node) in g.nodes.iter() {
            if let (Node::Derived { body, .. }, Some(r)) = (node, p.node_reg(n)) {
                assert_eq!(Some(r), p.node_reg(*body));
            }
        }
    }
}
