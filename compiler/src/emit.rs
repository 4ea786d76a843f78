//! Renderings of a [`Graph`]: a one-screen summary, versioned JSON and Graphviz DOT.

use crate::graph::{Graph, Node};
use crate::span::LineIndex;
use serde::Serialize;
use std::fmt::Write;

/// Version tag of the JSON form; bump on any incompatible change (see docs/GRAPH_JSON.md).
pub const JSON_FORMAT: &str = "evwm.graph/1";

/// A short human summary.
pub fn summary(g: &Graph, origin: &str) -> String {
    let mut s = String::new();
    let count = |k| g.entities.values().iter().filter(|e| e.kind == k).count();
    use crate::graph::EntityKind::*;
    let _ = writeln!(s, "{origin}: problem `{}` (domain {})", g.problem, g.domain);
    if let Some(l) = &g.language {
        let _ = writeln!(s, "  language:    {l}");
    }
    let _ = writeln!(
        s,
        "  entities:    {} ({} objects, {} fixtures, {} regions, {} symbols)",
        g.entities.len(),
        count(Object),
        count(Fixture),
        count(Region),
        count(Symbol)
    );
    let _ = writeln!(s, "  atoms:       {} unique ground atoms", g.atoms.len());
    let _ = writeln!(s, "  nodes:       {} (hash-consed)", g.nodes.len());
    let _ = writeln!(s, "  init:        {} literals", g.init.len());
    if !g.constraints.is_empty() {
        let _ = writeln!(s, "  constraints: {}", g.constraints.len());
    }
    let goal = g.node_text(g.goal);
    let goal = if goal.len() > 200 {
        format!(
            "{}...",
            &goal[..goal
                .char_indices()
                .take_while(|(i, _)| *i < 200)
                .last()
                .map(|(i, c)| i + c.len_utf8())
                .unwrap_or(0)]
        )
    } else {
        goal
    };
    let _ = writeln!(s, "  goal:        {goal}");
    s
}

#[derive(Serialize)]
struct JsonSpan {
    start: u32,
    end: u32,
    line: usize,
    col: usize,
}

#[derive(Serialize)]
struct JsonEntity<'a> {
    id: usize,
    #[serde(flatten)]
    entity: &'a crate::graph::Entity,
    span: JsonSpan,
}

#[derive(Serialize)]
struct JsonAtom<'a> {
    id: usize,
    text: String,
    predicate: &'a str,
    args: Vec<usize>,
    span: JsonSpan,
}

#[derive(Serialize)]
struct JsonNode<'a> {
    id: usize,
    #[serde(flatten)]
    node: &'a Node,
    span: JsonSpan,
}

#[derive(Serialize)]
struct JsonGraph<'a> {
    format: &'static str,
    file: &'a str,
    problem: &'a str,
    domain: &'a str,
    language: &'a Option<String>,
    entities: Vec<JsonEntity<'a>>,
    atoms: Vec<JsonAtom<'a>>,
    nodes: Vec<JsonNode<'a>>,
    init: &'a [crate::graph::NodeId],
    goal: crate::graph::NodeId,
    constraints: &'a [crate::graph::NodeId],
    obj_of_interest: &'a [crate::graph::EntityId],
    verifier: &'a crate::graph::VerifierConfig,
}

/// The graph as a JSON value in the `evwm.graph/1` form.
pub fn json(g: &Graph, origin: &str, src: &str) -> serde_json::Value {
    let idx = LineIndex::new(src);
    let span = |s: crate::span::Span| {
        let (line, col) = idx.line_col(src, s.start as usize);
        JsonSpan {
            start: s.start,
            end: s.end,
            line,
            col,
        }
    };
    let doc = JsonGraph {
        format: JSON_FORMAT,
        file: origin,
        problem: &g.problem,
        domain: &g.domain,
        language: &g.language,
        entities: g
            .entities
            .iter()
            .map(|(h, e)| JsonEntity {
                id: h.index(),
                entity: e,
                span: span(g.entities.span(h)),
            })
            .collect(),
        atoms: g
            .atoms
            .iter()
            .map(|(h, a)| JsonAtom {
                id: h.index(),
                text: g.atom_text(h),
                predicate: &a.predicate,
                args: a.args.iter().map(|e| e.index()).collect(),
                span: span(g.atoms.span(h)),
            })
            .collect(),
        nodes: g
            .nodes
            .iter()
            .map(|(h, n)| JsonNode {
                id: h.index(),
                node: n,
                span: span(g.nodes.span(h)),
            })
            .collect(),
        init: &g.init,
        goal: g.goal,
        constraints: &g.constraints,
        obj_of_interest: &g.obj_of_interest,
        verifier: &g.verifier,
    };
    serde_json::to_value(doc).unwrap_or(serde_json::Value::Null)
}

fn dot_escape(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// The DAG in Graphviz DOT: connective nodes as boxes, atoms as ellipses.
pub fn dot(g: &Graph) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "digraph \"{}\" {{", dot_escape(&g.problem));
    let _ = writeln!(s, "  rankdir=TB; node [fontname=\"monospace\"];");
    let _ = writeln!(s, "  goal [shape=doublecircle, label=\"goal\"];");
    let _ = writeln!(s, "  goal -> n{};", g.goal.index());
    for (i, c) in g.constraints.iter().enumerate() {
        let _ = writeln!(
            s,
            "  c{i} [shape=doublecircle, label=\"constraint {i}\"];\n  c{i} -> n{};",
            c.index()
        );
    }
    for (h, n) in g.nodes.iter() {
        let (label, shape) = match n {
            Node::Const { value } => (value.to_string(), "plaintext"),
            Node::Atom { atom } => (g.atom_text(*atom), "ellipse"),
            Node::Not { .. } => ("not".into(), "box"),
            Node::And { .. } => ("and".into(), "box"),
            Node::Or { .. } => ("or".into(), "box"),
            Node::Imply { .. } => ("imply".into(), "box"),
            Node::Quant { kind, vars, .. } => (
                format!("{kind:?} {}", vars.join(" ")).to_lowercase(),
                "hexagon",
            ),
            Node::Pairs { n, vars, .. } => (
                match n {
                    None => format!("forpairs {} {}", vars[0], vars[1]),
                    Some(k) => format!("fornpairs {k} {} {}", vars[0], vars[1]),
                },
                "hexagon",
            ),
            Node::Derived { predicate, .. } => (format!("derived {predicate}"), "component"),
            Node::Temporal {
                temporal, bounds, ..
            } => {
                let b: Vec<String> = bounds.iter().map(|b| b.get().to_string()).collect();
                (
                    format!("{} {}", temporal.name(), b.join(" "))
                        .trim()
                        .to_string(),
                    "octagon",
                )
            }
        };
        let _ = writeln!(
            s,
            "  n{} [shape={shape}, label=\"{}\"];",
            h.index(),
            dot_escape(&label)
        );
        for c in n.children() {
            let _ = writeln!(s, "  n{} -> n{};", h.index(), c.index());
        }
    }
    s.push_str("}\n");
    s
}
