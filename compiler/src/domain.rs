//! Domains: the types and predicate signatures a problem is checked against.
//!
//! A [`DomainSet`] is built from domain *sources* handed in by the caller (the stdlib's files,
//! `--domain FILE`): the compiler never reads files itself. A domain is compiled once, checked
//! (types exist, derived formulas are closed and non-recursive) and then shared by every problem.

use crate::arena::Arena;
use crate::ast::{self, DerivedDecl, FId, Formula, FormulaKind, TypeRef};
use crate::diag::{suggest, Diagnostic};
use crate::intern::Names;
use crate::span::Span;
use crate::syntax;
use std::collections::{BTreeMap, BTreeSet};

/// Types every domain has. Kinds come from the section an entity is declared in.
pub const BUILTIN_TYPES: &[&str] = &[
    "entity", "object", "fixture", "region", "symbol", "category",
];

#[derive(Clone, Debug)]
pub struct Param {
    pub name: String,
    /// `None`: untyped, accepts any entity. Otherwise the entity needs one of these types.
    pub types: Option<Vec<String>>,
}

#[derive(Clone, Debug)]
pub struct PredicateSig {
    pub name: String,
    pub params: Vec<Param>,
    /// Index into [`DomainModel::derived`] for `:derived` predicates.
    pub derived: Option<usize>,
    pub span: Span,
}

#[derive(Clone, Debug)]
pub struct DomainModel {
    pub name: String,
    /// Where the domain came from (shown in messages about it).
    pub origin: String,
    pub source: String,
    /// type -> direct parents
    pub types: BTreeMap<String, Vec<String>>,
    pub predicates: BTreeMap<String, PredicateSig>,
    pub derived: Vec<DerivedDecl>,
    pub formulas: Arena<Formula>,
    /// The text of every name in `derived` and `formulas`.
    pub names: Names,
    /// Named constants of the domain (symbols), with their type.
    pub constants: Vec<(String, String)>,
    /// Ancestors (the type itself included) of every declared type, sorted; computed once.
    closure: BTreeMap<String, Vec<String>>,
    checks_categories: bool,
    /// `(T, T_region)` for every declared type `T_region` whose `T` is a type.
    region_types: Vec<(String, String)>,
}

impl DomainModel {
    /// All ancestors of `t` including `t` itself, sorted (cycles are cut).
    pub fn ancestors_of(&self, t: &str) -> std::borrow::Cow<'_, [String]> {
        match self.closure.get(t) {
            Some(v) => std::borrow::Cow::Borrowed(v.as_slice()),
            None => std::borrow::Cow::Owned(vec![t.to_string()]),
        }
    }

    /// All ancestors of `t` including `t` itself (cycles are cut).
    pub fn ancestors(&self, t: &str) -> BTreeSet<String> {
        self.ancestors_of(t).iter().cloned().collect()
    }

    fn compute_ancestors(&self, t: &str) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        let mut stack = vec![t.to_string()];
        while let Some(x) = stack.pop() {
            if out.insert(x.clone()) {
                if let Some(ps) = self.types.get(&x) {
                    stack.extend(ps.iter().cloned());
                }
            }
        }
        out
    }
    pub fn has_type(&self, t: &str) -> bool {
        BUILTIN_TYPES.contains(&t) || self.types.contains_key(t)
    }
    /// Whether problems of this domain must use declared categories (the domain declares
    /// types under `category`).
    /// `(T, T_region)` pairs: a region on an entity of type `T` also has type `T_region`.
    pub fn region_types(&self) -> &[(String, String)] {
        &self.region_types
    }
    pub fn checks_categories(&self) -> bool {
        self.checks_categories
    }
    pub fn is_category(&self, t: &str) -> bool {
        t != "category" && self.ancestors_of(t).iter().any(|a| a == "category")
    }
    pub fn type_names(&self) -> impl Iterator<Item = &str> {
        BUILTIN_TYPES
            .iter()
            .copied()
            .chain(self.types.keys().map(|s| s.as_str()))
    }
}

/// The domains a problem can name, by lower-case name.
#[derive(Clone, Debug, Default)]
pub struct DomainSet {
    pub domains: BTreeMap<String, DomainModel>,
}

/// Diagnostics about one domain source.
#[derive(Clone, Debug)]
pub struct DomainReport {
    pub origin: String,
    pub source: String,
    pub diagnostics: Vec<Diagnostic>,
}

impl DomainSet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Compile a domain file and add it, replacing a domain of the same name. Returns the
    /// diagnostics; the domain is added only when it has no errors.
    pub fn add_source(&mut self, origin: &str, text: &str) -> DomainReport {
        let mut diags = Vec::new();
        let tree = syntax::parse(text, &mut diags);
        let file = ast::read_file(&tree, text, &mut diags);
        match file {
            Some(ast::File::Domain(d)) => {
                if let Some(model) = build(d, origin, text, &mut diags) {
                    if !diags.iter().any(|d| d.is_error()) {
                        self.domains.insert(model.name.clone(), model);
                    }
                }
            }
            Some(ast::File::Problem(p)) => diags.push(Diagnostic::error(
                "E0201",
                "expected a domain file, found a problem",
                p.span,
                "this defines a problem",
            )),
            None => {}
        }
        crate::diag::sort_diagnostics(&mut diags);
        DomainReport {
            origin: origin.to_string(),
            source: text.to_string(),
            diagnostics: diags,
        }
    }

    pub fn get(&self, name: &str) -> Option<&DomainModel> {
        self.domains.get(name)
    }
}

fn type_list(names: &Names, r: &Option<TypeRef>) -> Option<Vec<String>> {
    r.as_ref().map(|t| {
        t.alternatives
            .iter()
            .map(|n| names[n.sym].to_string())
            .collect()
    })
}

fn build(
    d: ast::Domain,
    origin: &str,
    text: &str,
    diags: &mut Vec<Diagnostic>,
) -> Option<DomainModel> {
    let names = &d.names;
    let name = names[d.name.as_ref()?.sym].to_string();
    let mut types: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for t in &d.types {
        let parents = type_list(names, &t.ty).unwrap_or_else(|| vec!["entity".to_string()]);
        let tname = &names[t.name.sym];
        if BUILTIN_TYPES.contains(&tname) {
            diags.push(Diagnostic::error(
                "E0304",
                format!("`{tname}` is a built-in type"),
                t.name.span,
                "cannot be redeclared",
            ));
            continue;
        }
        types.entry(tname.to_string()).or_default().extend(parents);
    }
    let mut model = DomainModel {
        name,
        origin: origin.to_string(),
        source: text.to_string(),
        types,
        predicates: BTreeMap::new(),
        derived: Vec::new(),
        formulas: d.formulas,
        names: d.names,
        constants: Vec::new(),
        closure: BTreeMap::new(),
        checks_categories: false,
        region_types: Vec::new(),
    };
    model.closure = model
        .types
        .keys()
        .map(|t| (t.clone(), model.compute_ancestors(t).into_iter().collect()))
        .collect();
    model.region_types = model
        .types
        .keys()
        .filter_map(|rt| {
            let base = rt.strip_suffix("_region")?;
            model.has_type(base).then(|| (base.to_string(), rt.clone()))
        })
        .collect();
    model.checks_categories = model
        .types
        .values()
        .any(|ps| ps.iter().any(|p| p == "category"));
    // Every parent type must exist.
    for t in &d.types {
        if let Some(ty) = &t.ty {
            for alt in &ty.alternatives {
                let alt_text = &model.names[alt.sym];
                if !model.has_type(alt_text) {
                    diags.push(unknown_type(&model, alt_text, alt.span));
                }
            }
        }
    }
    for c in &d.constants {
        let ty = type_list(&model.names, &c.ty)
            .and_then(|v| v.into_iter().next())
            .unwrap_or_else(|| "symbol".into());
        model
            .constants
            .push((model.names[c.name.sym].to_string(), ty));
    }
    let add = |model: &mut DomainModel,
               sig: &ast::PredicateDecl,
               derived: Option<usize>,
               diags: &mut Vec<Diagnostic>| {
        let params: Vec<Param> = sig
            .params
            .iter()
            .map(|p| Param {
                name: model.names[p.name.sym].to_string(),
                types: type_list(&model.names, &p.ty),
            })
            .collect();
        for p in &sig.params {
            if let Some(ty) = &p.ty {
                for alt in &ty.alternatives {
                    let alt_text = &model.names[alt.sym];
                    if !model.has_type(alt_text) {
                        diags.push(unknown_type(model, alt_text, alt.span));
                    }
                }
            }
        }
        let pname = model.names[sig.name.sym].to_string();
        if let Some(prev) = model.predicates.get(&pname) {
            diags.push(
                Diagnostic::error(
                    "E0304",
                    format!("predicate `{pname}` is declared twice"),
                    sig.name.span,
                    "second declaration",
                )
                .with_secondary(prev.span, "first declaration"),
            );
            return;
        }
        model.predicates.insert(
            pname.clone(),
            PredicateSig {
                name: pname,
                params,
                derived,
                span: sig.name.span,
            },
        );
    };
    for p in &d.predicates {
        add(&mut model, p, None, diags);
    }
    for (i, dd) in d.derived.iter().enumerate() {
        add(&mut model, &dd.sig, Some(i), diags);
    }
    model.derived = d.derived;
    // Derived bodies: closed over their parameters, predicates exist with the right arity.
    for dd in &model.derived {
        let mut bound: Vec<String> = dd
            .sig
            .params
            .iter()
            .map(|p| model.names[p.name.sym].to_string())
            .collect();
        check_closed(&model, dd.body, &mut bound, diags);
    }
    // No recursion among derived predicates.
    for (i, dd) in model.derived.iter().enumerate() {
        let mut stack = vec![i];
        if derived_cycle(&model, i, &mut stack) {
            let names: Vec<&str> = stack
                .iter()
                .map(|&k| &model.names[model.derived[k].sig.name.sym])
                .collect();
            diags.push(
                Diagnostic::error(
                    "E0310",
                    format!(
                        "derived predicate `{}` is recursive",
                        &model.names[dd.sig.name.sym]
                    ),
                    dd.sig.name.span,
                    "defined in terms of itself",
                )
                .with_note(format!("cycle: {}", names.join(" -> "))),
            );
        }
    }
    Some(model)
}

fn unknown_type(model: &DomainModel, t: &str, span: Span) -> Diagnostic {
    let mut d = Diagnostic::error(
        "E0305",
        format!("unknown type `{t}`"),
        span,
        "not declared in `:types`",
    );
    if let Some(s) = suggest(t, model.type_names()) {
        d = d.with_help(format!("did you mean `{s}`?"));
    }
    d
}

fn derived_uses(model: &DomainModel, f: FId, out: &mut Vec<usize>) {
    match &model.formulas[f].kind {
        FormulaKind::And(v) | FormulaKind::Or(v) => {
            v.iter().for_each(|&c| derived_uses(model, c, out))
        }
        FormulaKind::Temporal { args, .. } => {
            args.iter().for_each(|&c| derived_uses(model, c, out))
        }
        FormulaKind::Not(a) => derived_uses(model, *a, out),
        FormulaKind::Imply(a, b) => {
            derived_uses(model, *a, out);
            derived_uses(model, *b, out);
        }
        FormulaKind::Quant { body, .. } | FormulaKind::Pairs { body, .. } => {
            derived_uses(model, *body, out)
        }
        FormulaKind::Atom { pred, .. } => {
            if let Some(i) = model
                .predicates
                .get(&model.names[pred.sym])
                .and_then(|p| p.derived)
            {
                out.push(i);
            }
        }
        FormulaKind::Error => {}
    }
}

fn derived_cycle(model: &DomainModel, i: usize, stack: &mut Vec<usize>) -> bool {
    if stack.len() > model.derived.len() + 1 {
        return false;
    }
    let mut uses = Vec::new();
    derived_uses(model, model.derived[i].body, &mut uses);
    for u in uses {
        if u == stack[0] {
            stack.push(u);
            return true;
        }
        if stack.contains(&u) {
            continue;
        }
        stack.push(u);
        if derived_cycle(model, u, stack) {
            return true;
        }
        stack.pop();
    }
    false
}

fn check_closed(model: &DomainModel, f: FId, bound: &mut Vec<String>, diags: &mut Vec<Diagnostic>) {
    let span = model.formulas.span(f);
    match &model.formulas[f].kind {
        FormulaKind::And(v) | FormulaKind::Or(v) => {
            v.iter().for_each(|&c| check_closed(model, c, bound, diags))
        }
        FormulaKind::Temporal { .. } => diags.push(Diagnostic::error(
            "E0401",
            "trajectory operators belong in a problem's `:constraints`",
            span,
            "not allowed in a derived predicate",
        )),
        FormulaKind::Not(a) => check_closed(model, *a, bound, diags),
        FormulaKind::Imply(a, b) => {
            check_closed(model, *a, bound, diags);
            check_closed(model, *b, bound, diags);
        }
        FormulaKind::Quant { vars, body, .. } => {
            let n = bound.len();
            for v in vars {
                check_var_type(model, v, diags);
                bound.push(model.names[v.name.sym].to_string());
            }
            check_closed(model, *body, bound, diags);
            bound.truncate(n);
        }
        FormulaKind::Pairs { a, b, body, .. } => {
            let n = bound.len();
            for v in [a, b] {
                check_var_type(model, v, diags);
                bound.push(model.names[v.name.sym].to_string());
            }
            check_closed(model, *body, bound, diags);
            bound.truncate(n);
        }
        FormulaKind::Atom { pred, args } => {
            let ptext = &model.names[pred.sym];
            match model.predicates.get(ptext) {
                None => {
                    let mut d = Diagnostic::error(
                        "E0301",
                        format!("unknown predicate `{ptext}`"),
                        pred.span,
                        "not declared in this domain",
                    );
                    if let Some(s) = suggest(ptext, model.predicates.keys().map(|k| k.as_str())) {
                        d = d.with_help(format!("did you mean `{s}`?"));
                    }
                    diags.push(d);
                }
                Some(sig) if sig.params.len() != args.len() => diags.push(Diagnostic::error(
                    "E0302",
                    format!(
                        "`{}` takes {} argument(s), found {}",
                        ptext,
                        sig.params.len(),
                        args.len()
                    ),
                    span,
                    "wrong number of arguments",
                )),
                Some(_) => {}
            }
            for a in args {
                let atext = &model.names[a.sym];
                let is_const = model.constants.iter().any(|(c, _)| c == atext);
                if !bound.iter().any(|b| b == atext) && !is_const {
                    diags.push(Diagnostic::error(
                        "E0307",
                        format!(
                            "`{}` is not a parameter or bound variable of this derived predicate",
                            atext
                        ),
                        a.span,
                        "unbound",
                    ));
                }
            }
        }
        FormulaKind::Error => {}
    }
}

fn check_var_type(model: &DomainModel, v: &ast::TypedName, diags: &mut Vec<Diagnostic>) {
    if let Some(t) = &v.ty {
        for alt in &t.alternatives {
            let alt_text = &model.names[alt.sym];
            if !model.has_type(alt_text) {
                diags.push(unknown_type(model, alt_text, alt.span));
            }
        }
    }
}
