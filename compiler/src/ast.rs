//! Stage 2: the S-expression tree read as a BDDL problem or domain.
//!
//! This stage knows the shape of each section but nothing about domains or types. Every
//! malformed part is reported and skipped (or replaced by [`FormulaKind::Error`]), so one run
//! reports every structural error a file has. Names are interned here, lower-cased (BDDL is
//! case-insensitive), into the file's [`Names`] table (`Problem::names`, `Domain::names`);
//! spans point at the original text.

use crate::arena::{Arena, Handle};
use crate::diag::{suggest, Diagnostic};
pub use crate::intern::{Names, Sym};
use crate::span::Span;
use crate::syntax::{classify, is_plain_name, AtomClass, SId, SKind, SyntaxTree};

/// A name as written at `span`: its symbol in the file's [`Names`] table, whose text is the
/// lower-cased name (a leading `?` is kept for variables). Read the text with `names[n.sym]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Name {
    pub sym: Sym,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct TypedName {
    pub name: Name,
    /// `None` when the list item had no `- type`.
    pub ty: Option<TypeRef>,
}

/// Names held inline up to `N` (a type has one alternative, an atom one to three arguments),
/// so reading a typed name or an atom allocates nothing. Reads like a slice.
pub type TypeAlts = smallvec::SmallVec<[Name; 1]>;
pub type Args = smallvec::SmallVec<[Name; 3]>;

/// `t` or `(either t1 t2 ...)`.
#[derive(Clone, Debug)]
pub struct TypeRef {
    pub alternatives: TypeAlts,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TemporalOp {
    Always,
    Sometime,
    AtEnd,
    Within,
    SometimeAfter,
    SometimeBefore,
    AlwaysWithin,
    HoldDuring,
    HoldAfter,
    AtMostOnce,
}

impl TemporalOp {
    pub const ALL: [(&'static str, TemporalOp); 10] = [
        ("always", TemporalOp::Always),
        ("sometime", TemporalOp::Sometime),
        ("at-end", TemporalOp::AtEnd),
        ("within", TemporalOp::Within),
        ("sometime-after", TemporalOp::SometimeAfter),
        ("sometime-before", TemporalOp::SometimeBefore),
        ("always-within", TemporalOp::AlwaysWithin),
        ("hold-during", TemporalOp::HoldDuring),
        ("hold-after", TemporalOp::HoldAfter),
        ("at-most-once", TemporalOp::AtMostOnce),
    ];
    /// (number of time bounds, number of formula operands)
    pub fn shape(self) -> (usize, usize) {
        use TemporalOp::*;
        match self {
            Always | Sometime | AtEnd | AtMostOnce => (0, 1),
            Within | HoldAfter => (1, 1),
            SometimeAfter | SometimeBefore => (0, 2),
            AlwaysWithin => (1, 2),
            HoldDuring => (2, 1),
        }
    }
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, o)| *o == self)
            .map(|(n, _)| *n)
            .unwrap_or("?")
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum QuantKind {
    Forall,
    Exists,
    /// `forn (N)`: exactly N groundings hold.
    ForN(u64),
}

pub type FId = Handle<Formula>;

#[derive(Clone, Debug)]
pub struct Formula {
    pub kind: FormulaKind,
}

#[derive(Clone, Debug)]
pub enum FormulaKind {
    And(Vec<FId>),
    Or(Vec<FId>),
    Not(FId),
    Imply(FId, FId),
    Quant {
        kind: QuantKind,
        vars: Vec<TypedName>,
        body: FId,
    },
    /// `forpairs` (n = None) and `fornpairs (N)`.
    Pairs {
        n: Option<u64>,
        a: TypedName,
        b: TypedName,
        body: FId,
    },
    Atom {
        pred: Name,
        args: Args,
    },
    Temporal {
        op: TemporalOp,
        bounds: Vec<(f64, Span)>,
        args: Vec<FId>,
    },
    /// Something malformed that has already been reported.
    Error,
}

#[derive(Clone, Debug)]
pub struct Region {
    /// The name as written under `:regions` (the instance is `<target>_<name>`).
    pub name: Name,
    pub target: Option<Name>,
    pub ranges: Vec<[f64; 4]>,
    pub yaw_rotation: Vec<[f64; 2]>,
    pub rgba: Option<[f64; 4]>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct VerifierOption {
    pub key: Name,
    pub value: f64,
    pub span: Span,
}

#[derive(Clone, Debug, Default)]
pub struct Problem {
    pub name: Option<Name>,
    pub domain: Option<Name>,
    pub language: Option<(String, Span)>,
    pub regions: Vec<Region>,
    pub fixtures: Vec<TypedName>,
    pub objects: Vec<TypedName>,
    pub obj_of_interest: Vec<Name>,
    pub init: Vec<FId>,
    pub goal: Option<FId>,
    pub goal_section: Option<Span>,
    pub constraints: Vec<FId>,
    pub verifier: Vec<VerifierOption>,
    pub formulas: Arena<Formula>,
    /// The text of every [`Name`] above.
    pub names: Names,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct PredicateDecl {
    pub name: Name,
    pub params: Vec<TypedName>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct DerivedDecl {
    pub sig: PredicateDecl,
    pub body: FId,
}

#[derive(Clone, Debug, Default)]
pub struct Domain {
    pub name: Option<Name>,
    pub types: Vec<TypedName>,
    pub constants: Vec<TypedName>,
    pub predicates: Vec<PredicateDecl>,
    pub derived: Vec<DerivedDecl>,
    pub formulas: Arena<Formula>,
    /// The text of every [`Name`] above.
    pub names: Names,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub enum File {
    Problem(Problem),
    Domain(Domain),
}

pub const PROBLEM_SECTIONS: &[&str] = &[
    "domain",
    "language",
    "requirements",
    "scene_properties",
    "regions",
    "fixtures",
    "objects",
    "obj_of_interest",
    "init",
    "goal",
    "constraints",
    "verifier",
];
pub const DOMAIN_SECTIONS: &[&str] = &[
    "requirements",
    "types",
    "constants",
    "predicates",
    "derived",
];

struct Reader<'a> {
    tree: &'a SyntaxTree,
    src: &'a str,
    diags: &'a mut Vec<Diagnostic>,
    names: Names,
}

/// Read a parsed file as a problem or a domain. `None` when it is neither (reported).
pub fn read_file(tree: &SyntaxTree, src: &str, diags: &mut Vec<Diagnostic>) -> Option<File> {
    let mut r = Reader {
        tree,
        src,
        diags,
        // About one distinct name per 40 bytes of a task file.
        names: Names::with_capacity(src.len() / 40 + 16),
    };
    let roots = tree.root_items();
    let Some(&first) = roots.first() else {
        r.diags.push(
            Diagnostic::error(
                "E0104",
                "empty task file",
                Span::point(0),
                "expected `(define (problem ...) ...)`",
            )
            .with_help("a problem starts with `(define (problem NAME) (:domain DOMAIN) ...)`"),
        );
        return None;
    };
    for &extra in &roots[1..] {
        let s = tree.span(extra);
        r.diags.push(Diagnostic::error(
            "E0108",
            "unexpected input after the `define` form",
            s,
            "a file holds exactly one `(define ...)`",
        ));
    }
    r.define(first)
}

impl<'a> Reader<'a> {
    fn text(&self, id: SId) -> &'a str {
        &self.src[self.tree.span(id).range()]
    }
    fn err(
        &mut self,
        code: &'static str,
        msg: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) {
        self.diags.push(Diagnostic::error(code, msg, span, label));
    }
    /// Lower-cased keyword text of an atom (`And` -> `and`), or None for lists.
    fn word(&self, id: SId) -> Option<std::borrow::Cow<'a, str>> {
        if !self.tree.is_atom(id) {
            return None;
        }
        let t = self.text(id);
        Some(if t.bytes().any(|b| b.is_ascii_uppercase()) {
            std::borrow::Cow::Owned(t.to_ascii_lowercase())
        } else {
            std::borrow::Cow::Borrowed(t)
        })
    }
    fn name(&mut self, id: SId, what: &str) -> Option<Name> {
        let span = self.tree.span(id);
        if self.tree.is_error(id) {
            return None;
        }
        if !self.tree.is_atom(id) {
            self.err(
                "E0105",
                format!("expected {what}, found a list"),
                span,
                format!("expected {what}"),
            );
            return None;
        }
        let text = self.text(id);
        // A spelling met before was a name then (the table holds only names read here and
        // their lower-cased forms, and `classify` does not depend on case): no need to
        // classify it again.
        if let Some(sym) = self.names.find_spelling(text) {
            return Some(Name { sym, span });
        }
        if is_plain_name(text) {
            return Some(Name {
                sym: self.names.intern(text),
                span,
            });
        }
        match classify(text) {
            AtomClass::Ident | AtomClass::Variable => Some(Name {
                sym: self.names.intern(text),
                span,
            }),
            AtomClass::Invalid(c) => {
                self.err(
                    "E0109",
                    format!("invalid character {c:?} in {what}"),
                    span,
                    "not a valid name",
                );
                None
            }
            AtomClass::Number(_) => {
                self.err(
                    "E0105",
                    format!("expected {what}, found the number `{text}`"),
                    span,
                    format!("expected {what}"),
                );
                None
            }
            AtomClass::Keyword => {
                self.err(
                    "E0105",
                    format!("expected {what}, found the keyword `{text}`"),
                    span,
                    format!("expected {what}"),
                );
                None
            }
        }
    }
    fn number(&mut self, id: SId, what: &str) -> Option<f64> {
        let span = self.tree.span(id);
        if self.tree.is_error(id) {
            return None;
        }
        if self.tree.is_atom(id) {
            if let AtomClass::Number(n) = classify(self.text(id)) {
                return Some(n);
            }
        }
        self.err("E0106", format!("expected {what}"), span, "not a number");
        None
    }

    fn define(&mut self, root: SId) -> Option<File> {
        let span = self.tree.span(root);
        let items = self.tree.items(root);
        if !self.tree.is_list(root)
            || items.first().and_then(|&h| self.word(h)).as_deref() != Some("define")
        {
            self.diags.push(
                Diagnostic::error(
                    "E0200",
                    "expected `(define ...)`",
                    Span::new(span.start as usize, span.start as usize + 1),
                    "a task file starts with `(define`",
                )
                .with_help("a problem starts with `(define (problem NAME) (:domain DOMAIN) ...)`"),
            );
            return None;
        }
        let Some(&header) = items.get(1) else {
            self.err(
                "E0201",
                "`define` needs `(problem NAME)` or `(domain NAME)`",
                span,
                "missing header",
            );
            return None;
        };
        let hitems = self.tree.items(header);
        let kind = hitems.first().and_then(|&h| self.word(h));
        let name = match (self.tree.is_list(header), hitems.len()) {
            (true, 2) => self.name(hitems[1], "a name"),
            _ => None,
        };
        let sections = &items[2..];
        match kind.as_deref() {
            Some("problem") if name.is_some() => {
                Some(File::Problem(self.problem(name, sections, span)))
            }
            Some("domain") if name.is_some() => {
                Some(File::Domain(self.domain(name, sections, span)))
            }
            _ => {
                self.err(
                    "E0201",
                    "expected `(problem NAME)` or `(domain NAME)`",
                    self.tree.span(header),
                    "malformed header",
                );
                None
            }
        }
    }

    /// Split `(:name ...)` into (lower-cased name without `:`, head span, rest items).
    fn section(
        &mut self,
        id: SId,
        allowed: &[&'static str],
    ) -> Option<(&'static str, Span, std::borrow::Cow<'a, [SId]>)> {
        if self.tree.is_error(id) {
            return None;
        }
        let span = self.tree.span(id);
        let items = self.tree.items(id);
        let head = items.first().copied();
        let word = head.and_then(|h| self.word(h));
        match word.as_deref().and_then(|w| w.strip_prefix(':')) {
            Some(w) if allowed.contains(&w) => {
                let name = allowed.iter().copied().find(|a| *a == w).unwrap_or("");
                // The items after the head, borrowed from the tree when it holds no comments.
                let rest = match items {
                    std::borrow::Cow::Borrowed(s) => std::borrow::Cow::Borrowed(&s[1..]),
                    std::borrow::Cow::Owned(v) => std::borrow::Cow::Owned(v[1..].to_vec()),
                };
                Some((name, self.tree.span(head.unwrap()), rest))
            }
            Some(w) => {
                let mut d = Diagnostic::error(
                    "E0202",
                    format!("unknown section `:{w}`"),
                    self.tree.span(head.unwrap()),
                    "not a section of this file kind",
                );
                if let Some(s) = suggest(w, allowed.iter().copied()) {
                    d = d.with_help(format!("did you mean `:{s}`?"));
                } else {
                    d = d.with_note(format!(
                        "sections here: {}",
                        allowed
                            .iter()
                            .map(|s| format!(":{s}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    ));
                }
                self.diags.push(d);
                None
            }
            None => {
                self.err(
                    "E0207",
                    "expected a section such as `(:objects ...)`",
                    span,
                    "not a section",
                );
                None
            }
        }
    }

    fn problem(&mut self, name: Option<Name>, sections: &[SId], span: Span) -> Problem {
        let mut p = Problem {
            name,
            span,
            ..Default::default()
        };
        let mut seen: Vec<(&str, Span)> = Vec::new();
        for &s in sections {
            let Some((sec, head, rest)) = self.section(s, PROBLEM_SECTIONS) else {
                continue;
            };
            if let Some((_, first)) = seen.iter().find(|(n, _)| *n == sec) {
                let first = *first;
                self.diags.push(
                    Diagnostic::error(
                        "E0203",
                        format!("section `:{sec}` appears twice"),
                        head,
                        "second occurrence",
                    )
                    .with_secondary(first, "first occurrence"),
                );
                continue;
            }
            seen.push((sec, head));
            let sspan = self.tree.span(s);
            match sec {
                "domain" => {
                    if rest.len() == 1 {
                        p.domain = self.name(rest[0], "a domain name");
                    } else {
                        self.err(
                            "E0207",
                            "`:domain` takes one name",
                            sspan,
                            "expected `(:domain NAME)`",
                        );
                    }
                }
                "language" => {
                    // Free text: keep it as written, from the first item to the last.
                    if let (Some(&a), Some(&b)) = (rest.first(), rest.last()) {
                        let lspan = self.tree.span(a).join(self.tree.span(b));
                        p.language = Some((
                            self.src[lspan.range()]
                                .split_whitespace()
                                .collect::<Vec<_>>()
                                .join(" "),
                            lspan,
                        ));
                    } else {
                        p.language = Some((String::new(), sspan));
                    }
                }
                "requirements" | "scene_properties" => {}
                "regions" => {
                    for &r in rest.iter() {
                        if let Some(reg) = self.region(r) {
                            p.regions.push(reg);
                        }
                    }
                }
                "fixtures" => p.fixtures = self.typed_list(&rest, true, "a fixture name"),
                "objects" => p.objects = self.typed_list(&rest, true, "an object name"),
                "obj_of_interest" => {
                    p.obj_of_interest = rest
                        .iter()
                        .filter_map(|&r| self.name(r, "an entity name"))
                        .collect()
                }
                "init" => {
                    for &r in rest.iter() {
                        let f = self.literal(&mut p.formulas, r);
                        p.init.push(f);
                    }
                }
                "goal" => {
                    p.goal_section = Some(head);
                    if rest.is_empty() {
                        self.err("E0204", "`:goal` is empty", sspan, "expected a formula");
                    }
                    for (k, &r) in rest.iter().enumerate() {
                        let f = self.formula(&mut p.formulas, r);
                        if k == 0 {
                            p.goal = Some(f);
                        } else {
                            self.diags.push(
                                Diagnostic::warning("W0206", "`:goal` holds more than one formula; only the first is the goal", self.tree.span(r), "ignored")
                                    .with_secondary(self.tree.span(rest[0]), "this is the goal")
                                    .with_help("wrap the formulas in `(and ...)` if all of them are meant"),
                            );
                        }
                    }
                }
                "constraints" => {
                    for &r in rest.iter() {
                        let f = self.formula(&mut p.formulas, r);
                        p.constraints.push(f);
                    }
                }
                "verifier" => {
                    for &r in rest.iter() {
                        let items = self.tree.items(r);
                        if self.tree.is_list(r) && items.len() == 2 {
                            if let (Some(key), Some(value)) = (
                                self.name(items[0], "an option name"),
                                self.number(items[1], "a number"),
                            ) {
                                p.verifier.push(VerifierOption {
                                    key,
                                    value,
                                    span: self.tree.span(r),
                                });
                            }
                        } else {
                            self.err(
                                "E0207",
                                "a verifier option is `(name value)`",
                                self.tree.span(r),
                                "e.g. `(lambda_s 0.5)`",
                            );
                        }
                    }
                }
                _ => unreachable!("section names are checked against PROBLEM_SECTIONS"),
            }
        }
        if p.domain.is_none() && !seen.iter().any(|(n, _)| *n == "domain") {
            self.err(
                "E0205",
                "missing `(:domain ...)`",
                Span::new(span.start as usize, span.start as usize + 1),
                "this problem names no domain",
            );
        }
        if !seen.iter().any(|(n, _)| *n == "goal") {
            self.diags.push(
                Diagnostic::error(
                    "E0204",
                    "missing `(:goal ...)`",
                    Span::new(span.start as usize, span.start as usize + 1),
                    "this problem has no goal",
                )
                .with_help("add `(:goal (and ...))`"),
            );
        }
        p.names = std::mem::take(&mut self.names);
        p
    }

    fn domain(&mut self, name: Option<Name>, sections: &[SId], span: Span) -> Domain {
        let mut d = Domain {
            name,
            span,
            ..Default::default()
        };
        let mut seen: Vec<&str> = Vec::new();
        for &s in sections {
            let Some((sec, head, rest)) = self.section(s, DOMAIN_SECTIONS) else {
                continue;
            };
            if sec != "derived" {
                if seen.contains(&sec) {
                    self.err(
                        "E0203",
                        format!("section `:{sec}` appears twice"),
                        head,
                        "second occurrence",
                    );
                    continue;
                }
                seen.push(sec);
            }
            match sec {
                "requirements" => {}
                "types" => d.types = self.typed_list(&rest, false, "a type name"),
                "constants" => d.constants = self.typed_list(&rest, false, "a constant name"),
                "predicates" => {
                    for &r in rest.iter() {
                        if let Some(p) = self.predicate_decl(r) {
                            d.predicates.push(p);
                        }
                    }
                }
                "derived" => {
                    if rest.len() != 2 {
                        self.err(
                            "E0207",
                            "`:derived` is `(:derived (name ?x - type ...) formula)`",
                            self.tree.span(s),
                            "malformed derived predicate",
                        );
                        continue;
                    }
                    if let Some(sig) = self.predicate_decl(rest[0]) {
                        let body = self.formula(&mut d.formulas, rest[1]);
                        d.derived.push(DerivedDecl { sig, body });
                    }
                }
                _ => unreachable!("section names are checked against DOMAIN_SECTIONS"),
            }
        }
        d.names = std::mem::take(&mut self.names);
        d
    }

    /// `(NAME rest...)`: a non-empty list headed by a name; reports `code` otherwise.
    fn headed_list(
        &mut self,
        id: SId,
        code: &'static str,
        expected: &str,
        label: &str,
        what: &str,
    ) -> Option<(Span, Name, Vec<SId>)> {
        if self.tree.is_error(id) {
            return None;
        }
        let span = self.tree.span(id);
        let items = self.tree.items(id);
        if !self.tree.is_list(id) || items.is_empty() {
            self.err(code, format!("expected {expected}"), span, label);
            return None;
        }
        let name = self.name(items[0], what)?;
        Some((span, name, items[1..].to_vec()))
    }

    fn predicate_decl(&mut self, id: SId) -> Option<PredicateDecl> {
        let (span, name, rest) = self.headed_list(
            id,
            "E0207",
            "a predicate signature `(name ?x ...)`",
            "malformed signature",
            "a predicate name",
        )?;
        let params = self.typed_list(&rest, false, "a parameter");
        for p in &params {
            if !self.names[p.name.sym].starts_with('?') {
                self.err(
                    "E0213",
                    "parameters are variables written `?name`",
                    p.name.span,
                    "expected `?name`",
                );
            }
        }
        Some(PredicateDecl { name, params, span })
    }

    /// `a b - t c - (either u v) d` as BDDL writes typed lists.
    fn typed_list(&mut self, items: &[SId], require_type: bool, what: &str) -> Vec<TypedName> {
        let mut out = Vec::new();
        let mut pending: Vec<Name> = Vec::new();
        let mut i = 0;
        while i < items.len() {
            let id = items[i];
            if self.tree.is_atom(id) && self.text(id) == "-" {
                let Some(&tid) = items.get(i + 1) else {
                    self.err(
                        "E0208",
                        "`-` must be followed by a type",
                        self.tree.span(id),
                        "missing type",
                    );
                    break;
                };
                if pending.is_empty() {
                    self.err(
                        "E0208",
                        "`-` with no names before it",
                        self.tree.span(id),
                        "nothing to type",
                    );
                }
                let ty = self.type_ref(tid);
                for n in pending.drain(..) {
                    out.push(TypedName {
                        name: n,
                        ty: ty.clone(),
                    });
                }
                i += 2;
                continue;
            }
            if let Some(n) = self.name(id, what) {
                pending.push(n);
            }
            i += 1;
        }
        for n in pending {
            if require_type {
                self.diags.push(
                    Diagnostic::error(
                        "E0208",
                        format!("`{}` has no category", &self.names[n.sym]),
                        n.span,
                        "missing `- category`",
                    )
                    .with_help(format!("write `{} - CATEGORY`", &self.names[n.sym])),
                );
            }
            out.push(TypedName { name: n, ty: None });
        }
        out
    }

    fn type_ref(&mut self, id: SId) -> Option<TypeRef> {
        let span = self.tree.span(id);
        if self.tree.is_atom(id) {
            return self.name(id, "a type name").map(|n| TypeRef {
                alternatives: smallvec::smallvec![n],
                span,
            });
        }
        let items = self.tree.items(id);
        if items.first().and_then(|&h| self.word(h)).as_deref() == Some("either")
            && items.len() >= 2
        {
            let alternatives: TypeAlts = items[1..]
                .iter()
                .filter_map(|&t| self.name(t, "a type name"))
                .collect();
            return Some(TypeRef { alternatives, span });
        }
        self.err(
            "E0208",
            "expected a type name or `(either ...)`",
            span,
            "malformed type",
        );
        None
    }

    fn region(&mut self, id: SId) -> Option<Region> {
        let (span, name, props) = self.headed_list(
            id,
            "E0209",
            "a region `(name (:target ...) ...)`",
            "malformed region",
            "a region name",
        )?;
        let mut reg = Region {
            name,
            target: None,
            ranges: Vec::new(),
            yaw_rotation: Vec::new(),
            rgba: None,
            span,
        };
        const PROPS: &[&str] = &["target", "ranges", "yaw_rotation", "rgba"];
        for &prop in &props {
            let pitems = self.tree.items(prop);
            let key = pitems.first().and_then(|&h| self.word(h));
            let pspan = self.tree.span(prop);
            match key.as_deref().and_then(|k| k.strip_prefix(':')) {
                Some("target") if pitems.len() == 2 => {
                    reg.target = self.name(pitems[1], "a target name")
                }
                Some("ranges") => {
                    for v in
                        self.number_rows(&pitems[1..], 4, pspan, "a range `(xmin ymin xmax ymax)`")
                    {
                        reg.ranges.push([v[0], v[1], v[2], v[3]]);
                    }
                }
                Some("yaw_rotation") => {
                    for v in self.number_rows(&pitems[1..], 2, pspan, "a yaw interval `(lo hi)`") {
                        reg.yaw_rotation.push([v[0], v[1]]);
                    }
                }
                Some("rgba") => {
                    let rows = self.number_rows(&pitems[1..], 4, pspan, "a colour `(r g b a)`");
                    if let Some(v) = rows.first() {
                        reg.rgba = Some([v[0], v[1], v[2], v[3]]);
                    }
                }
                Some("target") => self.err(
                    "E0209",
                    "`:target` takes one name",
                    pspan,
                    "expected `(:target NAME)`",
                ),
                Some(k) => {
                    let mut d = Diagnostic::error(
                        "E0210",
                        format!("unknown region property `:{k}`"),
                        pspan,
                        "not a region property",
                    );
                    if let Some(s) = suggest(k, PROPS.iter().copied()) {
                        d = d.with_help(format!("did you mean `:{s}`?"));
                    }
                    self.diags.push(d);
                }
                None => self.err(
                    "E0209",
                    "expected a region property such as `(:target NAME)`",
                    pspan,
                    "malformed region property",
                ),
            }
        }
        Some(reg)
    }

    /// Rows of `n` numbers: `((a b c d) (e f g h))` or a bare row `(a b c d)`.
    fn number_rows(&mut self, items: &[SId], n: usize, span: Span, what: &str) -> Vec<Vec<f64>> {
        let mut out = Vec::new();
        let rows: Vec<SId> = if items.len() == 1
            && self.tree.is_list(items[0])
            && self
                .tree
                .items(items[0])
                .iter()
                .all(|&c| self.tree.is_list(c))
        {
            self.tree.items(items[0]).into_owned()
        } else if items.len() == 1 && self.tree.is_list(items[0]) {
            vec![items[0]]
        } else {
            self.err(
                "E0211",
                format!("expected {what}"),
                span,
                "malformed numbers",
            );
            return out;
        };
        for r in rows {
            let cells = self.tree.items(r);
            if cells.len() != n {
                self.err(
                    "E0211",
                    format!("expected {what}: {n} numbers, found {}", cells.len()),
                    self.tree.span(r),
                    format!("needs {n} numbers"),
                );
                continue;
            }
            let vals: Vec<Option<f64>> =
                cells.iter().map(|&c| self.number(c, "a number")).collect();
            if vals.iter().all(|v| v.is_some()) {
                out.push(vals.into_iter().flatten().collect());
            }
        }
        out
    }

    /// An `:init` item: an atom or `(not atom)`.
    fn literal(&mut self, arena: &mut Arena<Formula>, id: SId) -> FId {
        let span = self.tree.span(id);
        let items = self.tree.items(id);
        let head = items.first().and_then(|&h| self.word(h));
        let is_connective = matches!(
            head.as_deref(),
            Some("and" | "or" | "imply" | "forall" | "exists" | "forn" | "forpairs" | "fornpairs")
        );
        if is_connective {
            self.err(
                "E0212",
                "`:init` holds ground literals only",
                span,
                "not a literal",
            );
            return arena.append(
                Formula {
                    kind: FormulaKind::Error,
                },
                span,
            );
        }
        if head.as_deref() == Some("not") && items.len() == 2 {
            let inner_head = self
                .tree
                .items(items[1])
                .first()
                .and_then(|&h| self.word(h));
            if matches!(inner_head.as_deref(), Some("not" | "and" | "or")) {
                self.err(
                    "E0212",
                    "`:init` holds ground literals only",
                    span,
                    "not a literal",
                );
                return arena.append(
                    Formula {
                        kind: FormulaKind::Error,
                    },
                    span,
                );
            }
        }
        self.formula(arena, id)
    }

    fn formula(&mut self, arena: &mut Arena<Formula>, id: SId) -> FId {
        let span = self.tree.span(id);
        let kind = self.formula_kind(arena, id);
        arena.append(Formula { kind }, span)
    }

    fn formula_kind(&mut self, arena: &mut Arena<Formula>, id: SId) -> FormulaKind {
        let span = self.tree.span(id);
        if matches!(self.tree.node(id).kind, SKind::Error) {
            return FormulaKind::Error;
        }
        if !self.tree.is_list(id) {
            self.err(
                "E0212",
                format!("expected a formula, found `{}`", self.text(id)),
                span,
                "expected `(predicate args...)`",
            );
            return FormulaKind::Error;
        }
        let items = self.tree.items(id);
        let Some(&head) = items.first() else {
            self.err(
                "E0212",
                "empty formula `()`",
                span,
                "expected `(predicate args...)`",
            );
            return FormulaKind::Error;
        };
        let Some(word) = self.word(head) else {
            self.err(
                "E0212",
                "a formula starts with a predicate or connective",
                self.tree.span(head),
                "found a list",
            );
            return FormulaKind::Error;
        };
        let args = &items[1..];
        let arity = |r: &mut Self, n: usize| -> bool {
            if args.len() != n {
                r.err(
                    "E0212",
                    format!(
                        "`{word}` takes {n} operand{}, found {}",
                        if n == 1 { "" } else { "s" },
                        args.len()
                    ),
                    span,
                    format!("expected {n}"),
                );
                false
            } else {
                true
            }
        };
        match &*word {
            "and" | "or" => {
                let kids = args.iter().map(|&a| self.formula(arena, a)).collect();
                if word == "and" {
                    FormulaKind::And(kids)
                } else {
                    FormulaKind::Or(kids)
                }
            }
            "not" => {
                if !arity(self, 1) {
                    return FormulaKind::Error;
                }
                FormulaKind::Not(self.formula(arena, args[0]))
            }
            "imply" => {
                if !arity(self, 2) {
                    return FormulaKind::Error;
                }
                FormulaKind::Imply(self.formula(arena, args[0]), self.formula(arena, args[1]))
            }
            "forall" | "exists" | "forn" => {
                let counted = word == "forn";
                let need = if counted { 3 } else { 2 };
                if !arity(self, need) {
                    return FormulaKind::Error;
                }
                let kind = if counted {
                    match self.count(args[0]) {
                        Some(n) => QuantKind::ForN(n),
                        None => return FormulaKind::Error,
                    }
                } else if word == "forall" {
                    QuantKind::Forall
                } else {
                    QuantKind::Exists
                };
                let decl = args[need - 2];
                let Some(vars) = self.var_decls(decl) else {
                    return FormulaKind::Error;
                };
                let body = self.formula(arena, args[need - 1]);
                FormulaKind::Quant { kind, vars, body }
            }
            "forpairs" | "fornpairs" => {
                let counted = word == "fornpairs";
                let need = if counted { 4 } else { 3 };
                if !arity(self, need) {
                    return FormulaKind::Error;
                }
                let n = if counted {
                    match self.count(args[0]) {
                        Some(n) => Some(n),
                        None => return FormulaKind::Error,
                    }
                } else {
                    None
                };
                let a = self.var_decls(args[need - 3]);
                let b = self.var_decls(args[need - 2]);
                let body = self.formula(arena, args[need - 1]);
                match (a, b) {
                    (Some(mut a), Some(mut b)) if a.len() == 1 && b.len() == 1 => {
                        FormulaKind::Pairs {
                            n,
                            a: a.remove(0),
                            b: b.remove(0),
                            body,
                        }
                    }
                    (Some(_), Some(_)) => {
                        self.err(
                            "E0213",
                            format!("`{word}` declares one variable in each list"),
                            span,
                            "expected `(?a - t1) (?b - t2)`",
                        );
                        FormulaKind::Error
                    }
                    _ => FormulaKind::Error,
                }
            }
            _ => {
                if let Some((_, op)) = TemporalOp::ALL.iter().find(|(n, _)| *n == word) {
                    return self.temporal(arena, *op, args, span);
                }
                if word.starts_with(':') || word.starts_with('?') {
                    self.err(
                        "E0212",
                        format!("`{word}` cannot start a formula"),
                        self.tree.span(head),
                        "expected a predicate name",
                    );
                    return FormulaKind::Error;
                }
                let Some(pred) = self.name(head, "a predicate name") else {
                    return FormulaKind::Error;
                };
                let mut names = Args::new();
                let mut ok = true;
                for &a in args {
                    if self.tree.is_list(a) {
                        self.err(
                            "E0212",
                            format!(
                                "arguments of `{}` are names, found a formula",
                                &self.names[pred.sym]
                            ),
                            self.tree.span(a),
                            "nested formula in an atom",
                        );
                        ok = false;
                    } else if let Some(n) = self.name(a, "an argument") {
                        names.push(n);
                    } else {
                        ok = false;
                    }
                }
                if ok {
                    FormulaKind::Atom { pred, args: names }
                } else {
                    FormulaKind::Error
                }
            }
        }
    }

    fn temporal(
        &mut self,
        arena: &mut Arena<Formula>,
        op: TemporalOp,
        args: &[SId],
        span: Span,
    ) -> FormulaKind {
        let (nb, nf) = op.shape();
        if args.len() != nb + nf {
            let what = match nb {
                0 => format!("{nf} formula{}", if nf == 1 { "" } else { "s" }),
                _ => format!(
                    "{nb} time bound{} then {nf} formula{}",
                    if nb == 1 { "" } else { "s" },
                    if nf == 1 { "" } else { "s" }
                ),
            };
            self.err(
                "E0212",
                format!(
                    "`{}` takes {what}, found {} operands",
                    op.name(),
                    args.len()
                ),
                span,
                "wrong number of operands",
            );
            return FormulaKind::Error;
        }
        let mut bounds = Vec::new();
        for &b in &args[..nb] {
            let s = self.tree.span(b);
            match self.number(b, "a time bound in seconds") {
                Some(v) if v >= 0.0 => bounds.push((v, s)),
                Some(_) => {
                    self.err(
                        "E0402",
                        "time bounds are non-negative seconds",
                        s,
                        "negative bound",
                    );
                    return FormulaKind::Error;
                }
                None => return FormulaKind::Error,
            }
        }
        let fs = args[nb..].iter().map(|&a| self.formula(arena, a)).collect();
        FormulaKind::Temporal {
            op,
            bounds,
            args: fs,
        }
    }

    /// `(N)` or `N` for forn/fornpairs.
    fn count(&mut self, id: SId) -> Option<u64> {
        if self.tree.is_error(id) {
            return None;
        }
        let span = self.tree.span(id);
        let target = if self.tree.is_list(id) {
            let items = self.tree.items(id);
            if items.len() != 1 {
                self.err("E0214", "expected a count `(N)`", span, "malformed count");
                return None;
            }
            items[0]
        } else {
            id
        };
        match self
            .tree
            .is_atom(target)
            .then(|| classify(self.text(target)))
        {
            Some(AtomClass::Number(n)) if n >= 0.0 && n.fract() == 0.0 && n < 1e15 => {
                Some(n as u64)
            }
            _ => {
                self.err(
                    "E0214",
                    "a count is a non-negative integer",
                    self.tree.span(target),
                    "not a count",
                );
                None
            }
        }
    }

    /// `(?x - t)` or `(?x ?y - t)`.
    fn var_decls(&mut self, id: SId) -> Option<Vec<TypedName>> {
        if self.tree.is_error(id) {
            return None;
        }
        let span = self.tree.span(id);
        if !self.tree.is_list(id) {
            self.err(
                "E0213",
                "expected a variable declaration `(?x - type)`",
                span,
                "malformed declaration",
            );
            return None;
        }
        let items = self.tree.items(id);
        let vars = self.typed_list(&items, false, "a variable");
        if vars.is_empty() {
            self.err(
                "E0213",
                "a quantifier declares at least one variable",
                span,
                "expected `(?x - type)`",
            );
            return None;
        }
        let mut ok = true;
        for v in &vars {
            let text = &self.names[v.name.sym];
            if !text.starts_with('?') {
                self.diags.push(Diagnostic::error(
                    "E0213",
                    format!("quantified variables are written `?name`, found `{text}`"),
                    v.name.span,
                    "expected `?name`",
                ));
                ok = false;
            } else if v.ty.is_none() {
                self.diags.push(
                    Diagnostic::error(
                        "E0213",
                        format!("variable `{text}` has no type"),
                        v.name.span,
                        "missing `- type`",
                    )
                    .with_help(format!("write `({text} - CATEGORY)`")),
                );
                ok = false;
            }
        }
        ok.then_some(vars)
    }
}
