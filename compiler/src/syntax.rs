//! Stage 1: bytes to an S-expression tree with byte spans.
//!
//! The tree is an arena of nodes addressed by [`SId`]; lists hold the ids of their children,
//! so dropping a tree never recurses. Comments are kept as nodes (the formatter needs them;
//! later stages skip them). Parsing never panics and never recurses: nesting deeper than
//! [`MAX_DEPTH`] is reported (E0102) and the deep part is replaced by an error node, which
//! bounds the depth of every tree that later stages walk.

use crate::diag::Diagnostic;
use crate::span::Span;

/// Deepest list nesting accepted. Real task files nest fewer than 15 levels.
pub const MAX_DEPTH: usize = 200;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SId(pub u32);

#[derive(Clone, Debug, PartialEq)]
pub enum SKind {
    /// A bare token: identifier, keyword, variable or number.
    Atom,
    /// `( ... )`; `closed` is false when input ended before the `)`.
    List { children: Vec<SId>, closed: bool },
    /// `; ...` up to the end of the line (span excludes the newline).
    Comment,
    /// Input that was skipped after an error (e.g. nesting too deep).
    Error,
    /// A stray token (reported as W0107): skipped like a comment, kept for the formatter.
    Stray,
}

#[derive(Clone, Debug)]
pub struct SNode {
    pub kind: SKind,
    pub span: Span,
}

#[derive(Clone, Debug, Default)]
pub struct SyntaxTree {
    pub nodes: Vec<SNode>,
    /// Top-level nodes in source order (comments included).
    pub roots: Vec<SId>,
}

impl SyntaxTree {
    pub fn node(&self, id: SId) -> &SNode {
        &self.nodes[id.0 as usize]
    }
    pub fn span(&self, id: SId) -> Span {
        self.node(id).span
    }
    /// The children of a list, comments excluded (error nodes stay, so that arity checks see
    /// them); empty for non-lists.
    pub fn items(&self, id: SId) -> std::borrow::Cow<'_, [SId]> {
        match &self.node(id).kind {
            SKind::List { children, .. } => {
                let comment = |c: &SId| matches!(self.node(*c).kind, SKind::Comment | SKind::Stray);
                if children.iter().any(comment) {
                    children.iter().copied().filter(|c| !comment(c)).collect()
                } else {
                    std::borrow::Cow::Borrowed(children.as_slice())
                }
            }
            _ => std::borrow::Cow::Borrowed(&[]),
        }
    }
    pub fn is_list(&self, id: SId) -> bool {
        matches!(self.node(id).kind, SKind::List { .. })
    }
    pub fn is_atom(&self, id: SId) -> bool {
        matches!(self.node(id).kind, SKind::Atom)
    }
    /// Input skipped after an error that has been reported already.
    pub fn is_error(&self, id: SId) -> bool {
        matches!(self.node(id).kind, SKind::Error)
    }
    /// Top-level items, comments excluded.
    pub fn root_items(&self) -> Vec<SId> {
        self.roots
            .iter()
            .copied()
            .filter(|c| matches!(self.node(*c).kind, SKind::Atom | SKind::List { .. }))
            .collect()
    }
    fn push(&mut self, kind: SKind, span: Span) -> SId {
        self.nodes.push(SNode { kind, span });
        SId(self.nodes.len() as u32 - 1)
    }
}

fn is_space(b: u8) -> bool {
    BYTE_CLASS[b as usize] == SPACE
}

// What each byte is to the tokenizer: one table load per byte instead of a chain of compares
// (task files are mostly indentation and names).
const TOKEN: u8 = 0;
const SPACE: u8 = 1;
const DELIM: u8 = 2;
static BYTE_CLASS: [u8; 256] = {
    let mut t = [TOKEN; 256];
    t[b' ' as usize] = SPACE;
    t[b'\t' as usize] = SPACE;
    t[b'\r' as usize] = SPACE;
    t[b'\n' as usize] = SPACE;
    t[0x0b] = SPACE;
    t[0x0c] = SPACE;
    t[b'(' as usize] = DELIM;
    t[b')' as usize] = DELIM;
    t[b';' as usize] = DELIM;
    t
};

/// Bytes an identifier may hold (`is_ident_char` for ASCII), as a table.
static IDENT_BYTE: [bool; 256] = {
    let mut t = [false; 256];
    let mut b = 0;
    while b < 128 {
        let c = b as u8;
        t[b] = c.is_ascii_alphanumeric()
            || matches!(c, b'_' | b'-' | b'.' | b'*' | b'+' | b'/' | b'\'');
        b += 1;
    }
    t
};

/// True for an atom made only of characters that never belong in a task file token
/// (BEHAVIOR's released files carry one stray `\`): it is dropped with a warning.
fn is_stray(text: &str) -> bool {
    !text.is_empty() && text.chars().all(|c| c == '\\')
}

/// Parse a whole source text. Always returns a tree; problems are pushed to `diags`.
pub fn parse(src: &str, diags: &mut Vec<Diagnostic>) -> SyntaxTree {
    let bytes = src.as_bytes();
    let mut tree = SyntaxTree {
        nodes: Vec::with_capacity(src.len() / 6),
        roots: Vec::new(),
    };
    // Open lists: (start offset, where its children begin in `scratch`). Children of all open
    // lists share one buffer, so each list's child vector is allocated once, at its exact size.
    let mut stack: Vec<(usize, usize)> = Vec::new();
    let mut scratch: Vec<SId> = Vec::new();
    let mut i = 0;
    let mut reported_depth = false;
    fn attach(tree: &mut SyntaxTree, stack: &[(usize, usize)], scratch: &mut Vec<SId>, id: SId) {
        if stack.is_empty() {
            tree.roots.push(id);
        } else {
            scratch.push(id);
        }
    }
    while i < bytes.len() {
        let b = bytes[i];
        if is_space(b) {
            i += 1;
            while i < bytes.len() && BYTE_CLASS[bytes[i] as usize] == SPACE {
                i += 1;
            }
        } else if b == b';' {
            let start = i;
            while i < bytes.len() && bytes[i] != b'\n' {
                i += 1;
            }
            let mut end = i;
            // Trailing whitespace (a CR before the newline, spaces) is not part of the comment,
            // so formatting it is idempotent.
            while end > start + 1 && matches!(bytes[end - 1], b'\r' | b' ' | b'\t' | 0x0b | 0x0c) {
                end -= 1;
            }
            let id = tree.push(SKind::Comment, Span::new(start, end));
            attach(&mut tree, &stack, &mut scratch, id);
        } else if b == b'(' {
            if stack.len() >= MAX_DEPTH {
                // Skip to the matching `)` (or the end) and leave one error node.
                let start = i;
                let mut depth = 0usize;
                while i < bytes.len() {
                    match bytes[i] {
                        b'(' => depth += 1,
                        b')' => {
                            depth -= 1;
                            if depth == 0 {
                                i += 1;
                                break;
                            }
                        }
                        b';' => {
                            while i < bytes.len() && bytes[i] != b'\n' {
                                i += 1;
                            }
                            continue;
                        }
                        _ => {}
                    }
                    i += 1;
                }
                if !reported_depth {
                    reported_depth = true;
                    diags.push(
                        Diagnostic::error(
                            "E0102",
                            format!("lists nest deeper than {MAX_DEPTH} levels"),
                            Span::new(start, start + 1),
                            "this list is too deep",
                        )
                        .with_note("the deep part is skipped; no task needs this much nesting"),
                    );
                }
                let id = tree.push(SKind::Error, Span::new(start, i));
                attach(&mut tree, &stack, &mut scratch, id);
            } else {
                stack.push((i, scratch.len()));
                i += 1;
            }
        } else if b == b')' {
            match stack.pop() {
                Some((start, first)) => {
                    let children = scratch.split_off(first);
                    let id = tree.push(
                        SKind::List {
                            children,
                            closed: true,
                        },
                        Span::new(start, i + 1),
                    );
                    attach(&mut tree, &stack, &mut scratch, id);
                }
                None => {
                    // One diagnostic for a run of stray `)`.
                    let start = i;
                    while i + 1 < bytes.len() && bytes[i + 1] == b')' {
                        i += 1;
                    }
                    let n = i + 1 - start;
                    diags.push(
                        Diagnostic::error(
                            "E0101",
                            if n == 1 {
                                "unexpected `)`".to_string()
                            } else {
                                format!("{n} unexpected `)`")
                            },
                            Span::new(start, i + 1),
                            "nothing is open here",
                        )
                        .with_help("remove this parenthesis, or add the `(` it should close"),
                    );
                }
            }
            i += 1;
        } else {
            let start = i;
            while i < bytes.len() && BYTE_CLASS[bytes[i] as usize] == TOKEN {
                i += 1;
            }
            let text = &src[start..i];
            if is_stray(text) {
                diags.push(Diagnostic::warning(
                    "W0107",
                    format!("stray token `{text}` ignored"),
                    Span::new(start, i),
                    "not part of any name or formula",
                ));
                let id = tree.push(SKind::Stray, Span::new(start, i));
                attach(&mut tree, &stack, &mut scratch, id);
            } else {
                let id = tree.push(SKind::Atom, Span::new(start, i));
                attach(&mut tree, &stack, &mut scratch, id);
            }
        }
    }
    // Close what was left open at the end of input, innermost first.
    let mut first_unclosed = None;
    while let Some((start, first)) = stack.pop() {
        first_unclosed = Some(start);
        let children = scratch.split_off(first);
        let id = tree.push(
            SKind::List {
                children,
                closed: false,
            },
            Span::new(start, src.len()),
        );
        attach(&mut tree, &stack, &mut scratch, id);
    }
    if let Some(start) = first_unclosed {
        diags.push(
            Diagnostic::error(
                "E0100",
                "unclosed `(`",
                Span::new(start, start + 1),
                "this `(` is never closed",
            )
            .with_secondary(Span::point(src.len()), "input ends here")
            .with_help("add the missing `)`"),
        );
    }
    tree
}

/// What kind of token an atom is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AtomClass {
    Number(f64),
    /// `?name`
    Variable,
    /// `:name`
    Keyword,
    Ident,
    /// Contains characters no identifier may hold.
    Invalid(char),
}

/// True when [`classify`] says `Ident` or `Variable` and `text` starts with a letter (or `?`
/// then more): the common case, decided in one pass over the bytes without trying the text
/// as a number.
#[inline]
pub fn is_plain_name(text: &str) -> bool {
    let b = text.as_bytes();
    let rest = match b.first() {
        Some(c) if c.is_ascii_alphabetic() => &b[1..],
        Some(b'?') if b.len() > 1 => &b[1..],
        _ => return false,
    };
    rest.iter().all(|&c| IDENT_BYTE[c as usize])
}

pub fn classify(text: &str) -> AtomClass {
    let first = text.as_bytes().first().copied().unwrap_or(b'?');
    if first.is_ascii_digit() || matches!(first, b'-' | b'+' | b'.') {
        if let Some(n) = parse_number(text) {
            return AtomClass::Number(n);
        }
    }
    let (class, rest) = if let Some(r) = text.strip_prefix('?') {
        (AtomClass::Variable, r)
    } else if let Some(r) = text.strip_prefix(':') {
        (AtomClass::Keyword, r)
    } else {
        (AtomClass::Ident, text)
    };
    if rest.is_empty() {
        return AtomClass::Invalid(text.chars().next().unwrap_or('?'));
    }
    // Identifier characters are ASCII: check bytes, and decode only to name a bad character.
    if rest.bytes().all(|b| IDENT_BYTE[b as usize]) {
        return class;
    }
    match rest.chars().find(|c| !is_ident_char(*c)) {
        Some(c) => AtomClass::Invalid(c),
        None => class,
    }
}

pub fn is_ident_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '*' | '+' | '/' | '\'')
}

/// Numbers as BDDL writes them: `-0.09999999999999999`, `2`, `1e-3`, `.5`.
pub fn parse_number(text: &str) -> Option<f64> {
    let b = text.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
        i += 1;
    }
    let int_start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    let mut digits = i - int_start;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let frac_start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        digits += i - frac_start;
    }
    if digits == 0 {
        return None;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
            i += 1;
        }
        let exp_start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i == exp_start {
            return None;
        }
    }
    if i != b.len() {
        return None;
    }
    text.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `classify` does not depend on ASCII case (the name table's fast path in the ast reader
    /// relies on it: a lower-cased name is still a name).
    #[test]
    fn classify_ignores_ascii_case() {
        for t in [
            "Bowl_1", "?X", "1E3", "1e3", "-1E-3", "1Ex", "INF", "-INF", "NaN", "-Nan", ".5E1",
            ":GOAL", "A(B", "?", "Ab\\", "X-Y*Z", "1.E", "+1e+", "É", "?É1",
        ] {
            let (a, b) = (classify(t), classify(&t.to_ascii_lowercase()));
            assert_eq!(
                std::mem::discriminant(&a),
                std::mem::discriminant(&b),
                "{t:?}"
            );
            if let (AtomClass::Number(x), AtomClass::Number(y)) = (a, b) {
                assert_eq!(x.to_bits(), y.to_bits(), "{t:?}");
            }
        }
    }

    /// The fast path agrees with `classify`: a plain name is an `Ident` or a `Variable`.
    #[test]
    fn plain_names_are_classified_names() {
        for t in [
            "bowl_1",
            "?x",
            "?1",
            "Bowl.n.01_1",
            "a",
            "?",
            ":goal",
            "1e3",
            "-",
            "-x",
            ".5",
            "x\\",
            "é",
            "a(b",
            "?é",
            "",
            "_a",
            "+1",
            "a-b*c/d'e",
            "?-1",
        ] {
            if is_plain_name(t) {
                assert!(
                    matches!(classify(t), AtomClass::Ident | AtomClass::Variable),
                    "{t:?}"
                );
            }
        }
        assert!(is_plain_name("bottle.n.01_1") && is_plain_name("?x") && !is_plain_name("?"));
    }

    /// The byte tables say what the predicates they replace say, for every byte.
    #[test]
    fn byte_tables_match_the_predicates() {
        for b in 0..=255u8 {
            let space = matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c);
            let delim = matches!(b, b'(' | b')' | b';');
            assert_eq!(is_space(b), space, "byte {b:#04x}");
            assert_eq!(BYTE_CLASS[b as usize] == DELIM, delim, "byte {b:#04x}");
            assert_eq!(
                BYTE_CLASS[b as usize] == TOKEN,
                !space && !delim,
                "byte {b:#04x}"
            );
            assert_eq!(
                IDENT_BYTE[b as usize],
                b.is_ascii() && is_ident_char(b as char),
                "byte {b:#04x}"
            );
        }
    }
}
