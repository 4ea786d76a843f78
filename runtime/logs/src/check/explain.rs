//! Explanations: the goal's verdict tree at one frame, from that frame's memo of node values.

use super::run::Run;
use super::*;
use evwm_stdlib::kernels::Eval;

impl Run<'_, '_> {
    pub(super) fn explain_at(&self, memo: &[Option<Eval>], at: At, reason: &str) -> Explain {
        let g = self.c.graph;
        let mut lines = Vec::new();
        let mut truncated = 0;
        // (node, depth, label prefix)
        let mut stack: Vec<(NodeId, usize, String)> = vec![(g.goal, 0, String::new())];
        while let Some((n, depth, prefix)) = stack.pop() {
            if lines.len() >= MAX_EXPLAIN_LINES {
                truncated += 1;
                continue;
            }
            let e = memo
                .get(n.index())
                .copied()
                .flatten()
                .unwrap_or(Eval::UNKNOWN);
            let node = &g.nodes[n];
            let head = match node {
                Node::Atom { .. } | Node::Const { .. } | Node::Derived { .. } => g.node_text(n),
                Node::Not { .. } => "not".into(),
                Node::And { .. } => "and".into(),
                Node::Or { .. } => "or".into(),
                Node::Imply { .. } => "imply".into(),
                Node::Quant { kind, vars, .. } => match kind {
                    evwm_compiler::ast::QuantKind::Forall => format!("forall {}", vars.join(" ")),
                    evwm_compiler::ast::QuantKind::Exists => format!("exists {}", vars.join(" ")),
                    evwm_compiler::ast::QuantKind::ForN(k) => {
                        format!("forn {k} {}", vars.join(" "))
                    }
                },
                Node::Pairs { n: k, vars, .. } => match k {
                    None => format!("forpairs {} {}", vars[0], vars[1]),
                    Some(k) => format!("fornpairs {k} {} {}", vars[0], vars[1]),
                },
                Node::Temporal { temporal, .. } => temporal.name().to_string(),
            };
            lines.push(ExplainLine {
                depth,
                text: format!("{prefix}{head}"),
                verdict: e.into(),
                at: self.c.at(n),
            });
            let mut kids: Vec<(NodeId, String)> = match node {
                Node::Quant {
                    vars,
                    bindings,
                    body,
                    ..
                } => body
                    .iter()
                    .zip(bindings)
                    .map(|(&b, bind)| {
                        let names: Vec<String> = vars
                            .iter()
                            .zip(bind)
                            .map(|(v, &e)| format!("{v}={}", g.entities[e].name))
                            .collect();
                        (b, format!("[{}] ", names.join(" ")))
                    })
                    .collect(),
                Node::Derived { .. } | Node::Atom { .. } | Node::Const { .. } => vec![],
                _ => node
                    .children()
                    .into_iter()
                    .map(|k| (k, String::new()))
                    .collect(),
            };
            kids.reverse();
            stack.extend(kids.into_iter().map(|(k, p)| (k, depth + 1, p)));
        }
        Explain {
            frame: at.frame,
            t: at.t,
            reason: reason.into(),
            lines,
            truncated,
        }
    }
}
