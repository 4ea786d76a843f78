//! Stage 3 output: the typed predicate graph.
//!
//! Entities, ground atoms and connective nodes live in arenas addressed by typed handles, each
//! with the span of the source text it came from. Atoms are unique (one entry per distinct
//! predicate and argument tuple) and nodes are hash-consed: structurally equal sub-formulas share
//! one node, so the graph is a DAG. Quantifiers are grounded over the declared instances, but the
//! quantifier node is kept so that reports can name it. A graph that exists has passed
//! resolution and type checking: every handle in it is valid, every atom's predicate exists in
//! its domain with that arity and accepts those arguments.

use crate::arena::{Arena, Handle};
use crate::ast::{QuantKind, TemporalOp};
use serde::Serialize;
use std::collections::HashMap;
use std::fmt::Write;

pub type EntityId = Handle<Entity>;
pub type AtomId = Handle<Atom>;
pub type NodeId = Handle<Node>;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EntityKind {
    Object,
    Fixture,
    /// A region instance `<target>_<region>` (a site).
    Region,
    /// A bare symbol accepted by a `symbol`-typed parameter, e.g. BEHAVIOR room names.
    Symbol,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RegionInfo {
    /// The region's name under `:regions` (`top_region`).
    pub local_name: String,
    /// The target as written, declared or not.
    pub target: String,
    pub ranges: Vec<[f64; 4]>,
    pub yaw_rotation: Vec<[f64; 2]>,
    pub rgba: Option<[f64; 4]>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Entity {
    pub name: String,
    pub kind: EntityKind,
    /// The declared category (`wine_bottle`, `bottle.n.01`); `None` for regions and symbols.
    pub category: Option<String>,
    /// Every type the entity has: its kind, its category and the category's ancestors, and for
    /// regions the region types derived from the target. Sorted.
    pub types: Vec<String>,
    /// Regions: the entity the site is attached to; `None` for workspace zones.
    pub parent: Option<EntityId>,
    pub region: Option<RegionInfo>,
}

impl Entity {
    pub fn has_type(&self, t: &str) -> bool {
        self.types.binary_search_by(|x| x.as_str().cmp(t)).is_ok()
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Atom {
    /// Lower-case predicate name.
    pub predicate: String,
    pub args: Vec<EntityId>,
}

/// A time bound in seconds, stored by bits so nodes can be hashed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Seconds(u64);
impl Seconds {
    pub fn new(v: f64) -> Self {
        Seconds(v.to_bits())
    }
    pub fn get(self) -> f64 {
        f64::from_bits(self.0)
    }
}
impl Serialize for Seconds {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(self.get())
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(tag = "op", rename_all = "lowercase")]
pub enum Node {
    Const {
        value: bool,
    },
    Atom {
        atom: AtomId,
    },
    Not {
        arg: NodeId,
    },
    And {
        args: Vec<NodeId>,
    },
    Or {
        args: Vec<NodeId>,
    },
    Imply {
        antecedent: NodeId,
        consequent: NodeId,
    },
    /// `forall`/`exists`/`forn`: `body[i]` is the body grounded with `bindings[i]`.
    Quant {
        kind: QuantKind,
        vars: Vec<String>,
        bindings: Vec<Vec<EntityId>>,
        body: Vec<NodeId>,
    },
    /// `forpairs`/`fornpairs` over `rows × cols`, row-major; a cell is `None` where row = col
    /// (pairs of one entity with itself are not counted).
    Pairs {
        n: Option<u64>,
        vars: [String; 2],
        rows: Vec<EntityId>,
        cols: Vec<EntityId>,
        cells: Vec<Option<NodeId>>,
    },
    /// A use of a `:derived` predicate, expanded: `body` is its formula with the arguments
    /// substituted.
    Derived {
        predicate: String,
        args: Vec<EntityId>,
        body: NodeId,
    },
    /// A PDDL3 trajectory operator (only under `:constraints`).
    Temporal {
        temporal: TemporalOp,
        bounds: Vec<Seconds>,
        args: Vec<NodeId>,
    },
}

impl Node {
    /// Direct children, in order.
    pub fn children(&self) -> Vec<NodeId> {
        match self {
            Node::Const { .. } | Node::Atom { .. } => vec![],
            Node::Not { arg } => vec![*arg],
            Node::And { args } | Node::Or { args } | Node::Temporal { args, .. } => args.clone(),
            Node::Imply {
                antecedent,
                consequent,
            } => vec![*antecedent, *consequent],
            Node::Quant { body, .. } => body.clone(),
            Node::Pairs { cells, .. } => cells.iter().flatten().copied().collect(),
            Node::Derived { body, .. } => vec![*body],
        }
    }
}

/// Verifier options set in `(:verifier ...)`, with defaults filled in.
pub type VerifierConfig = std::collections::BTreeMap<&'static str, f64>;

/// Options `(:verifier ...)` accepts, their defaults and meaning.
pub const VERIFIER_OPTIONS: &[(&str, f64, &str)] = &[
    ("lambda_s", 0.5, "weight of S_semantic in S"),
    ("lambda_p", 0.25, "weight of S_physical in S"),
    ("lambda_u", 0.1, "weight of the uncertainty penalty U in S"),
    (
        "tau_move",
        0.02,
        "metres an object must move from its initial position for moved(o)",
    ),
    (
        "tau_eef",
        0.05,
        "metres within which an object is near the end-effector",
    ),
    (
        "tau_place",
        0.05,
        "metres within which an object is at its target",
    ),
    (
        "tau_lift",
        0.05,
        "metres an object must rise above its initial height for lifted(o)",
    ),
    (
        "tau_j",
        0.05,
        "joint displacement (m or rad) in the goal direction for a joint event",
    ),
    ("tau_g", 0.5, "navigation: success radius around the goal"),
    (
        "d_max",
        1.0,
        "navigation: distance scale of exp(-d/d_max) in S_task",
    ),
    (
        "horizon",
        1.0,
        "navigation: horizon H (steps) of the progress rho",
    ),
    (
        "tau_chamfer",
        0.25,
        "deformable: Chamfer distance below which a shape matches its target",
    ),
];

/// The value of verifier option `key` in `cfg`, or its documented default (0 for a key that is
/// not an option). A compiled graph has every option filled in; this serves maps built by hand.
pub fn verifier_option(cfg: &VerifierConfig, key: &str) -> f64 {
    cfg.get(key).copied().unwrap_or_else(|| {
        VERIFIER_OPTIONS
            .iter()
            .find(|(name, _, _)| *name == key)
            .map_or(0.0, |(_, default, _)| *default)
    })
}

/// The typed predicate graph of one problem.
#[derive(Clone, Debug)]
pub struct Graph {
    pub problem: String,
    pub domain: String,
    pub language: Option<String>,
    pub entities: Arena<Entity>,
    pub atoms: Arena<Atom>,
    pub nodes: Arena<Node>,
    /// One node per `:init` literal, in source order.
    pub init: Vec<NodeId>,
    pub goal: NodeId,
    /// One node per `:constraints` formula.
    pub constraints: Vec<NodeId>,
    pub obj_of_interest: Vec<EntityId>,
    pub verifier: VerifierConfig,
}

impl Graph {
    pub fn entity_by_name(&self, name: &str) -> Option<EntityId> {
        self.entities
            .iter()
            .find(|(_, e)| e.name == name)
            .map(|(h, _)| h)
    }

    /// The canonical text of an atom: lower case, single spaces, e.g. `(on a b)`.
    pub fn atom_text(&self, a: AtomId) -> String {
        let atom = &self.atoms[a];
        let mut s = format!("({}", atom.predicate);
        for &e in &atom.args {
            s.push(' ');
            s.push_str(&self.entities[e].name);
        }
        s.push(')');
        s
    }

    /// The canonical S-expression of a node (quantifiers shown with their groundings).
    pub fn node_text(&self, n: NodeId) -> String {
        let mut s = String::new();
        self.write_node(&mut s, n);
        s
    }

    fn write_node(&self, s: &mut String, n: NodeId) {
        let list = |g: &Self, s: &mut String, head: &str, kids: &[NodeId]| {
            s.push('(');
            s.push_str(head);
            for &k in kids {
                s.push(' ');
                g.write_node(s, k);
            }
            s.push(')');
        };
        match &self.nodes[n] {
            Node::Const { value } => s.push_str(if *value { "(true)" } else { "(false)" }),
            Node::Atom { atom } => s.push_str(&self.atom_text(*atom)),
            Node::Not { arg } => list(self, s, "not", &[*arg]),
            Node::And { args } => list(self, s, "and", args),
            Node::Or { args } => list(self, s, "or", args),
            Node::Imply {
                antecedent,
                consequent,
            } => list(self, s, "imply", &[*antecedent, *consequent]),
            Node::Quant {
                kind, vars, body, ..
            } => {
                let head = match kind {
                    QuantKind::Forall => format!("forall[{}]", vars.join(" ")),
                    QuantKind::Exists => format!("exists[{}]", vars.join(" ")),
                    QuantKind::ForN(k) => format!("forn {k}[{}]", vars.join(" ")),
                };
                list(self, s, &head, body)
            }
            Node::Pairs { n, vars, cells, .. } => {
                let head = match n {
                    None => format!("forpairs[{} {}]", vars[0], vars[1]),
                    Some(k) => format!("fornpairs {k}[{} {}]", vars[0], vars[1]),
                };
                let kids: Vec<NodeId> = cells.iter().flatten().copied().collect();
                list(self, s, &head, &kids)
            }
            Node::Derived {
                predicate, args, ..
            } => {
                let _ = write!(s, "({predicate}");
                for &e in args {
                    let _ = write!(s, " {}", self.entities[e].name);
                }
                s.push(')');
            }
            Node::Temporal {
                temporal,
                bounds,
                args,
            } => {
                let _ = write!(s, "({}", temporal.name());
                for b in bounds {
                    let _ = write!(s, " {}", b.get());
                }
                for &k in args {
                    s.push(' ');
                    self.write_node(s, k);
                }
                s.push(')');
            }
        }
    }

    /// Atoms reachable from the goal, in first-use order.
    pub fn atoms_under(&self, root: NodeId) -> Vec<AtomId> {
        let mut seen = vec![false; self.nodes.len()];
        let mut out = Vec::new();
        let mut seen_atoms = HashMap::new();
        let mut stack = vec![root];
        while let Some(n) = stack.pop() {
            if std::mem::replace(&mut seen[n.index()], true) {
                continue;
            }
            if let Node::Atom { atom } = &self.nodes[n] {
                if seen_atoms.insert(*atom, ()).is_none() {
                    out.push(*atom);
                }
            }
            let mut kids = self.nodes[n].children();
            kids.reverse();
            stack.extend(kids);
        }
        out
    }
}
