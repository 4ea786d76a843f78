//! One open document, analysed: the compiler's diagnostics, and an index of every name in it.
//!
//! The diagnostics are `evwm_compiler::compile`'s, unchanged. The index is built here from the
//! syntax tree and the AST, which exist even when the file has errors (the typed graph does
//! not), so hover, definition and completion keep working while the user types. Entity types
//! are computed the way `resolve` computes them: the kind, the category and its ancestors in
//! the domain, and for regions the region types of the target.

use crate::domains::Domains;
use crate::line_index::LineIndex;
use evwm_compiler::ast::{self, FId, FormulaKind, Problem, TypedName};
use evwm_compiler::domain::DomainModel;
use evwm_compiler::graph::EntityKind;
use evwm_compiler::syntax::{self, SyntaxTree};
use evwm_compiler::{Diagnostic, Span};
use std::collections::{BTreeSet, HashMap};

#[derive(Clone, Debug)]
pub struct RegionDecl {
    pub local: String,
    pub target: String,
    pub ranges: Vec<[f64; 4]>,
    pub yaw_rotation: Vec<[f64; 2]>,
    pub rgba: Option<[f64; 4]>,
    /// The whole `(name (:target ...) ...)` list.
    pub span: Span,
}

/// A declared object, fixture or region instance.
#[derive(Clone, Debug)]
pub struct Decl {
    pub name: String,
    pub kind: EntityKind,
    pub category: Option<String>,
    /// Sorted, as in the graph: `entity`, the kind, the category's ancestors, region types.
    pub types: Vec<String>,
    /// The name in `:objects`/`:fixtures`, or the region's name under `:regions`.
    pub span: Span,
    pub region: Option<RegionDecl>,
}

impl Decl {
    pub fn has_type(&self, t: &str) -> bool {
        self.types.binary_search_by(|x| x.as_str().cmp(t)).is_ok()
    }
}

/// What a name in the text refers to.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// Index into [`Analysis::decls`].
    Entity(usize),
    Predicate(String),
    /// A quantified variable: the span of its declaration, and its declared types.
    Variable {
        name: String,
        decl: Span,
        types: Vec<String>,
    },
    /// A type or category name.
    Type(String),
    Verifier(String),
    /// A bare name in a `symbol`-typed argument (a BEHAVIOR room), with the parameter's type.
    Symbol {
        name: String,
        ty: String,
    },
    Domain(String),
    /// A name that resolves to nothing (the compiler reports it).
    Unknown(String),
}

#[derive(Clone, Debug)]
pub struct Occ {
    pub span: Span,
    pub target: Target,
    /// This occurrence declares the target.
    pub decl: bool,
}

pub struct Analysis {
    pub text: String,
    pub lines: LineIndex,
    pub tree: SyntaxTree,
    pub problem: Option<Problem>,
    pub diagnostics: Vec<Diagnostic>,
    /// The problem's `(:domain NAME)`, lower case.
    pub domain: Option<String>,
    pub decls: Vec<Decl>,
    /// Sorted by start.
    pub occs: Vec<Occ>,
}

impl Analysis {
    /// Analyse `text`. `decode_error` is the E0103 `evwm compile` would report for the bytes
    /// on disk (the protocol only carries valid text).
    /// `domain_source`: the document is one of the domain files the set is built from; it
    /// is then checked as `--domain FILE` is, any other file as `evwm compile FILE` is (a
    /// domain there is E0201). A panic in the compiler becomes one diagnostic (the server
    /// keeps the document).
    pub fn new(
        text: String,
        domains: &Domains,
        decode_error: Option<Diagnostic>,
        domain_source: bool,
    ) -> Analysis {
        let run = std::panic::AssertUnwindSafe(|| {
            Self::build(text.clone(), domains, decode_error, domain_source)
        });
        std::panic::catch_unwind(run).unwrap_or_else(|panic| {
            let msg = panic_message(&*panic);
            Analysis {
                lines: LineIndex::new(&text),
                tree: SyntaxTree::default(),
                problem: None,
                diagnostics: vec![Diagnostic::error(
                    "E0000",
                    format!("internal error: the compiler panicked on this file: {msg}"),
                    Span::point(0),
                    "please report this with the file",
                )],
                domain: None,
                decls: Vec::new(),
                occs: Vec::new(),
                text,
            }
        })
    }

    fn build(
        text: String,
        domains: &Domains,
        decode_error: Option<Diagnostic>,
        domain_source: bool,
    ) -> Analysis {
        let mut scratch = Vec::new();
        let tree = syntax::parse(&text, &mut scratch);
        let file = ast::read_file(&tree, &text, &mut scratch);
        let (is_domain, problem) = match file {
            Some(ast::File::Domain(_)) => (true, None),
            Some(ast::File::Problem(p)) => (false, Some(p)),
            None => (false, None),
        };
        let mut diagnostics = if is_domain && domain_source {
            // What `evwm compile --domain FILE` reports for it.
            evwm_compiler::DomainSet::new()
                .add_source("", &text)
                .diagnostics
        } else {
            evwm_compiler::compile(&text, &domains.set).diagnostics
        };
        diagnostics.splice(0..0, decode_error);
        let mut a = Analysis {
            lines: LineIndex::new(&text),
            tree,
            problem: None,
            diagnostics,
            domain: None,
            decls: Vec::new(),
            occs: Vec::new(),
            text,
        };
        if let Some(p) = problem {
            a.index(&p, domains);
            a.problem = Some(p);
        }
        a.occs.sort_by_key(|o| (o.span.start, o.span.end));
        a
    }

    pub fn model<'d>(&self, domains: &'d Domains) -> Option<&'d DomainModel> {
        domains.set.get(self.domain.as_deref()?)
    }

    pub fn decl_by_name(&self, name: &str) -> Option<usize> {
        self.decls.iter().position(|d| d.name == name)
    }

    /// The occurrence under a byte offset: one that contains it, or else one that ends there
    /// (the cursor just after a name).
    pub fn occ_at(&self, offset: usize) -> Option<&Occ> {
        let off = offset as u32;
        let i = self.occs.partition_point(|o| o.span.start <= off);
        let before = &self.occs[..i];
        before
            .iter()
            .rev()
            .find(|o| off < o.span.end)
            .or_else(|| before.iter().rev().find(|o| off == o.span.end))
    }

    fn index(&mut self, p: &Problem, domains: &Domains) {
        let names = &p.names;
        self.domain = p.domain.as_ref().map(|d| names[d.sym].to_string());
        let model = self.domain.as_deref().and_then(|d| domains.set.get(d));
        if let Some(d) = &p.domain {
            self.occs.push(Occ {
                span: d.span,
                target: Target::Domain(names[d.sym].to_string()),
                decl: false,
            });
        }
        let types_of = |kind: &str, category: Option<&str>| {
            let mut v: BTreeSet<String> = ["entity".to_string(), kind.to_string()].into();
            if let Some(c) = category {
                match model {
                    Some(m) => v.extend(m.ancestors_of(c).iter().cloned()),
                    None => {
                        v.insert(c.to_string());
                    }
                }
            }
            v.into_iter().collect::<Vec<_>>()
        };
        let mut by_name: HashMap<String, usize> = HashMap::new();
        for (list, kind, ekind) in [
            (&p.fixtures, "fixture", EntityKind::Fixture),
            (&p.objects, "object", EntityKind::Object),
        ] {
            for tn in list {
                let category = tn
                    .ty
                    .as_ref()
                    .and_then(|t| t.alternatives.first())
                    .map(|n| names[n.sym].to_string());
                self.type_occs(names, tn);
                let i = self.decls.len();
                self.decls.push(Decl {
                    name: names[tn.name.sym].to_string(),
                    kind: ekind,
                    types: types_of(kind, category.as_deref()),
                    category,
                    span: tn.name.span,
                    region: None,
                });
                let first = *by_name.entry(names[tn.name.sym].to_string()).or_insert(i);
                self.occs.push(Occ {
                    span: tn.name.span,
                    target: Target::Entity(first),
                    decl: true,
                });
            }
        }
        for reg in &p.regions {
            let Some(target) = &reg.target else { continue };
            let name = format!("{}_{}", &names[target.sym], &names[reg.name.sym]);
            let mut types: BTreeSet<String> = ["entity".to_string(), "region".to_string()].into();
            let target_decl = by_name.get(&names[target.sym]).copied();
            if let (Some(t), Some(m)) = (target_decl, model) {
                for (base, rt) in m.region_types() {
                    if self.decls[t].has_type(base) {
                        types.extend(m.ancestors_of(rt).iter().cloned());
                    }
                }
            }
            self.occs.push(Occ {
                span: target.span,
                target: match target_decl {
                    Some(t) => Target::Entity(t),
                    None => Target::Unknown(names[target.sym].to_string()),
                },
                decl: false,
            });
            let i = self.decls.len();
            self.decls.push(Decl {
                name: name.clone(),
                kind: EntityKind::Region,
                category: None,
                types: types.into_iter().collect(),
                span: reg.name.span,
                region: Some(RegionDecl {
                    local: names[reg.name.sym].to_string(),
                    target: names[target.sym].to_string(),
                    ranges: reg.ranges.clone(),
                    yaw_rotation: reg.yaw_rotation.clone(),
                    rgba: reg.rgba,
                    span: reg.span,
                }),
            });
            let first = *by_name.entry(name).or_insert(i);
            self.occs.push(Occ {
                span: reg.name.span,
                target: Target::Entity(first),
                decl: true,
            });
        }
        for n in &p.obj_of_interest {
            let target = match by_name.get(&names[n.sym]) {
                Some(&i) => Target::Entity(i),
                None => Target::Unknown(names[n.sym].to_string()),
            };
            self.occs.push(Occ {
                span: n.span,
                target,
                decl: false,
            });
        }
        for opt in &p.verifier {
            self.occs.push(Occ {
                span: opt.key.span,
                target: Target::Verifier(names[opt.key.sym].to_string()),
                decl: false,
            });
        }
        let mut w = Walker {
            p,
            model,
            by_name: &by_name,
            occs: Vec::new(),
            scope: Vec::new(),
        };
        for &f in p.init.iter().chain(&p.goal).chain(&p.constraints) {
            w.formula(f);
        }
        let occs = w.occs;
        self.occs.extend(occs);
    }

    fn type_occs(&mut self, names: &ast::Names, tn: &TypedName) {
        if let Some(t) = &tn.ty {
            for alt in &t.alternatives {
                self.occs.push(Occ {
                    span: alt.span,
                    target: Target::Type(names[alt.sym].to_string()),
                    decl: false,
                });
            }
        }
    }
}

struct Walker<'a> {
    p: &'a Problem,
    model: Option<&'a DomainModel>,
    by_name: &'a HashMap<String, usize>,
    occs: Vec<Occ>,
    /// (name, declaration span, types), innermost last.
    scope: Vec<(String, Span, Vec<String>)>,
}

impl Walker<'_> {
    fn declare(&mut self, v: &TypedName) {
        let names = &self.p.names;
        let types: Vec<String> =
            v.ty.as_ref()
                .map(|t| {
                    t.alternatives
                        .iter()
                        .map(|n| names[n.sym].to_string())
                        .collect()
                })
                .unwrap_or_default();
        for (alt, t) in v.ty.iter().flat_map(|t| &t.alternatives).zip(&types) {
            self.occs.push(Occ {
                span: alt.span,
                target: Target::Type(t.clone()),
                decl: false,
            });
        }
        self.occs.push(Occ {
            span: v.name.span,
            target: Target::Variable {
                name: names[v.name.sym].to_string(),
                decl: v.name.span,
                types: types.clone(),
            },
            decl: true,
        });
        self.scope
            .push((names[v.name.sym].to_string(), v.name.span, types));
    }

    /// Formulas nest at most `syntax::MAX_DEPTH` deep, so this recursion is bounded.
    fn formula(&mut self, f: FId) {
        let names = &self.p.names;
        match &self.p.formulas[f].kind {
            FormulaKind::And(v) | FormulaKind::Or(v) => {
                for &c in v {
                    self.formula(c);
                }
            }
            FormulaKind::Not(a) => self.formula(*a),
            FormulaKind::Imply(a, c) => {
                self.formula(*a);
                self.formula(*c);
            }
            FormulaKind::Quant { vars, body, .. } => {
                let n = self.scope.len();
                for v in vars {
                    self.declare(v);
                }
                self.formula(*body);
                self.scope.truncate(n);
            }
            FormulaKind::Pairs { a, b, body, .. } => {
                let n = self.scope.len();
                self.declare(a);
                self.declare(b);
                self.formula(*body);
                self.scope.truncate(n);
            }
            FormulaKind::Temporal { args, .. } => {
                for &c in args {
                    self.formula(c);
                }
            }
            FormulaKind::Atom { pred, args } => {
                self.occs.push(Occ {
                    span: pred.span,
                    target: Target::Predicate(names[pred.sym].to_string()),
                    decl: false,
                });
                let sig = self.model.and_then(|m| m.predicates.get(&names[pred.sym]));
                for (i, arg) in args.iter().enumerate() {
                    let target = if let Some((name, decl, types)) =
                        self.scope.iter().rev().find(|s| s.0 == names[arg.sym])
                    {
                        Target::Variable {
                            name: name.clone(),
                            decl: *decl,
                            types: types.clone(),
                        }
                    } else if let Some(&e) =
                        self.by_name.get(names[arg.sym].trim_start_matches('?'))
                    {
                        Target::Entity(e)
                    } else if let Some(ty) = sig
                        .and_then(|s| s.params.get(i))
                        .and_then(|p| symbol_type(self.model?, p.types.as_deref()?))
                    {
                        Target::Symbol {
                            name: names[arg.sym].to_string(),
                            ty,
                        }
                    } else {
                        Target::Unknown(names[arg.sym].to_string())
                    };
                    self.occs.push(Occ {
                        span: arg.span,
                        target,
                        decl: false,
                    });
                }
            }
            FormulaKind::Error => {}
        }
    }
}

/// The first of `types` below `symbol`, as `resolve` picks it.
pub fn symbol_type(model: &DomainModel, types: &[String]) -> Option<String> {
    types
        .iter()
        .find(|t| model.ancestors_of(t).iter().any(|a| a == "symbol"))
        .cloned()
}

/// The text of a caught panic (a request's or the compiler's).
pub fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".to_string())
}
