//! `evwm fmt`: the canonical layout of a task file.
//!
//! The formatter works on the syntax tree, so it keeps every token and comment and only
//! changes whitespace: the compiled graph of the output equals that of the input. The layout
//! depends on the tree alone (plus where the source had blank lines, which are kept as one), so
//! formatting formatted text changes nothing.
//!
//! Rules: a list that fits in [`WIDTH`] columns and holds no comment stays on one line;
//! otherwise its head (and, for quantifiers, the declarations) stay on the first line and every
//! other item goes on its own line, indented two spaces; the closing parenthesis ends the last
//! line. Top-level sections of `define` are always broken, except those holding only plain names
//! such as `(:domain robosuite)`, and `(:language ...)`. Typed lists (`a b - t`) put one group
//! per line.

use crate::diag::Diagnostic;
use crate::syntax::{self, SId, SKind, SyntaxTree};

pub const WIDTH: usize = 100;

/// Format a source text; `Err` with the syntax diagnostics when it does not parse.
pub fn format(src: &str) -> Result<String, Vec<Diagnostic>> {
    let mut diags = Vec::new();
    let tree = syntax::parse(src, &mut diags);
    if diags.iter().any(|d| d.is_error()) {
        return Err(diags);
    }
    let f = Formatter { tree: &tree, src };
    let mut out = String::new();
    let mut prev: Option<SId> = None;
    for &r in &tree.roots {
        if let Some(p) = prev {
            out.push('\n');
            if f.blank_between(p, r) {
                out.push('\n');
            }
        }
        f.node(r, 0, false, &mut out);
        prev = Some(r);
    }
    if !out.is_empty() {
        out.push('\n');
    }
    Ok(out)
}

struct Formatter<'a> {
    tree: &'a SyntaxTree,
    src: &'a str,
}

impl<'a> Formatter<'a> {
    fn text(&self, id: SId) -> &'a str {
        &self.src[self.tree.span(id).range()]
    }
    fn children(&self, id: SId) -> &'a [SId] {
        match &self.tree.node(id).kind {
            SKind::List { children, .. } => children,
            _ => &[],
        }
    }
    fn head_word(&self, id: SId) -> Option<String> {
        let c = self.children(id).first()?;
        self.tree
            .is_atom(*c)
            .then(|| self.text(*c).to_ascii_lowercase())
    }
    fn has_comment(&self, id: SId) -> bool {
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            match &self.tree.node(n).kind {
                SKind::Comment => return true,
                SKind::List { children, .. } => stack.extend(children.iter().copied()),
                _ => {}
            }
        }
        false
    }
    fn blank_between(&self, a: SId, b: SId) -> bool {
        let gap = &self.src[self.tree.span(a).end as usize..self.tree.span(b).start as usize];
        gap.matches('\n').count() >= 2
    }

    /// One-line form, or None when it would exceed `limit` columns.
    fn flat(&self, id: SId, limit: usize) -> Option<String> {
        match &self.tree.node(id).kind {
            SKind::List { children, .. } => {
                let mut s = String::from("(");
                for (i, &c) in children.iter().enumerate() {
                    if i > 0 {
                        s.push(' ');
                    }
                    s.push_str(&self.flat(c, limit.checked_sub(s.len())?)?);
                    if s.len() > limit {
                        return None;
                    }
                }
                s.push(')');
                (s.len() <= limit).then_some(s)
            }
            SKind::Comment => None,
            _ => {
                let t = self.text(id);
                (t.len() <= limit).then(|| t.to_string())
            }
        }
    }

    fn node(&self, id: SId, indent: usize, in_define: bool, out: &mut String) {
        match &self.tree.node(id).kind {
            SKind::List { .. } => self.list(id, indent, in_define, out),
            _ => out.push_str(self.text(id)),
        }
    }

    fn list(&self, id: SId, indent: usize, is_section: bool, out: &mut String) {
        let kids = self.children(id);
        let head = self.head_word(id);
        let comment = self.has_comment(id);
        let is_comment = |k: SId| matches!(self.tree.node(k).kind, SKind::Comment);
        let atoms_only = kids.iter().all(|&k| self.tree.is_atom(k) || is_comment(k));
        let force = match head.as_deref() {
            Some("define") => true,
            Some(":language") => false,
            Some(h) if is_section && h.starts_with(':') => {
                !atoms_only || kids.iter().any(|&k| self.text(k) == "-")
            }
            _ => false,
        };
        if !comment && !force {
            if let Some(s) = self.flat(id, WIDTH.saturating_sub(indent)) {
                out.push_str(&s);
                return;
            }
        }
        if head.as_deref() == Some(":language") && !comment {
            out.push_str(&self.flat(id, usize::MAX).unwrap_or_default());
            return;
        }
        // How many leading children stay on the first line.
        let keep = match head.as_deref() {
            Some("define") => 2.min(kids.len()),
            Some("forall" | "exists") => 2,
            Some("forn" | "forpairs") => 3,
            Some("fornpairs") => 4,
            _ => 1,
        }
        .min(kids.len());
        let keep = kids[..keep]
            .iter()
            .position(|&k| matches!(self.tree.node(k).kind, SKind::Comment))
            .unwrap_or(keep);
        out.push('(');
        for (i, &k) in kids[..keep].iter().enumerate() {
            if i > 0 {
                out.push(' ');
            }
            self.node(k, indent + 1, false, out);
        }
        let rest = &kids[keep..];
        let child_indent = indent + 2;
        let typed = atoms_only && rest.iter().any(|&k| self.text(k) == "-");
        let mut prev: Option<SId> = kids[..keep].last().copied();
        let mut i = 0;
        let mut last_was_comment = false;
        while i < rest.len() {
            let k = rest[i];
            let newline = |out: &mut String, prev: Option<SId>| {
                if keep == 0 && prev.is_none() {
                    return;
                }
                out.push('\n');
                if let Some(p) = prev {
                    if self.blank_between(p, k) {
                        out.push('\n');
                    }
                }
                out.push_str(&" ".repeat(child_indent));
            };
            newline(out, prev);
            if typed && !is_comment(k) {
                // One `names - type` group per line.
                let mut j = i;
                let mut line = String::new();
                while j < rest.len() && !is_comment(rest[j]) {
                    if !line.is_empty() {
                        line.push(' ');
                    }
                    line.push_str(self.text(rest[j]));
                    if self.text(rest[j]) == "-" && j + 1 < rest.len() && !is_comment(rest[j + 1]) {
                        line.push(' ');
                        line.push_str(self.text(rest[j + 1]));
                        j += 2;
                        break;
                    }
                    j += 1;
                }
                out.push_str(&line);
                prev = Some(rest[j - 1]);
                i = j;
                last_was_comment = false;
                continue;
            }
            let section = head.as_deref() == Some("define");
            self.node(k, child_indent, section, out);
            last_was_comment = is_comment(k);
            prev = Some(k);
            i += 1;
        }
        if last_was_comment {
            out.push('\n');
            out.push_str(&" ".repeat(indent));
        }
        out.push(')');
    }
}
