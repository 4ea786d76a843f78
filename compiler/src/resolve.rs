//! Stage 3: resolve names against the problem's declarations and its domain, type-check every
//! atom, then ground quantifiers and hash-cons the result into a [`Graph`].
//!
//! Checking and grounding are separate passes. The check pass walks each formula once with
//! variables standing for their whole instance sets, so an error inside a quantifier is
//! reported once (and even when the quantifier has no instances). Grounding runs only when
//! checking found no error, and so never meets an unresolved name.

use crate::arena::Arena;
use crate::ast::{FId, Formula, FormulaKind, Name, Names, Problem, Sym, TypedName};
use crate::diag::{suggest, Diagnostic};
use crate::domain::{DomainModel, DomainSet, Param, PredicateSig};
use crate::graph::*;
use crate::span::Span;
use rustc_hash::FxHashMap as HashMap;
use std::collections::BTreeSet;

/// Upper bound on graph nodes, so a quantifier over huge sets cannot exhaust memory.
pub const MAX_NODES: usize = 1 << 21;

struct Builder {
    entities: Arena<Entity>,
    by_name: HashMap<String, EntityId>,
    atoms: Arena<Atom>,
    /// Hash-consing: the latest atom with each hash; `atom_next[a]` is the one before it with
    /// the same hash (a chain through the arena, so a table entry allocates nothing).
    atom_map: HashMap<u64, AtomId>,
    atom_next: Vec<Option<AtomId>>,
    nodes: Arena<Node>,
    node_map: HashMap<u64, NodeId>,
    node_next: Vec<Option<NodeId>>,
}

impl Builder {
    // Hash-consing tables map a value's hash to the handles with that hash, so values are
    // stored once (in the arena) rather than cloned as map keys.
    fn intern_atom(&mut self, predicate: &str, args: Vec<EntityId>, span: Span) -> AtomId {
        // Hashes like `Atom` (a str, then a slice), so the predicate is copied only when new.
        #[derive(Hash)]
        struct Key<'k> {
            predicate: &'k str,
            args: &'k [EntityId],
        }
        let key = hash_of(&Key {
            predicate,
            args: &args,
        });
        let first = self.atom_map.get(&key).copied();
        let mut at = first;
        while let Some(h) = at {
            if self.atoms[h].predicate == predicate && self.atoms[h].args == args {
                return h;
            }
            at = self.atom_next[h.index()];
        }
        let atom = Atom {
            predicate: predicate.to_string(),
            args,
        };
        debug_assert_eq!(hash_of(&atom), key);
        let h = self.atoms.append(atom, span);
        self.atom_next.push(first);
        self.atom_map.insert(key, h);
        h
    }
    fn intern(&mut self, node: Node, span: Span) -> Option<NodeId> {
        let key = hash_of(&node);
        let first = self.node_map.get(&key).copied();
        let mut at = first;
        while let Some(h) = at {
            if self.nodes[h] == node {
                return Some(h);
            }
            at = self.node_next[h.index()];
        }
        if self.nodes.len() >= MAX_NODES {
            return None;
        }
        let h = self.nodes.append(node, span);
        self.node_next.push(first);
        self.node_map.insert(key, h);
        Some(h)
    }
}

/// A variable in scope during checking: its name and the instances it ranges over.
struct Scope {
    name: Sym,
    instances: Vec<EntityId>,
}

#[derive(Clone, Copy, Default)]
struct Ctx {
    in_constraints: bool,
    in_temporal: bool,
}

struct Resolver<'a> {
    dom: &'a DomainModel,
    /// The problem's names (its formulas' symbols index this table).
    names: &'a Names,
    diags: &'a mut Vec<Diagnostic>,
    b: Builder,
    /// `by_name[names[s]]` for every problem symbol `s`, kept in step with `by_name`.
    entity_of: Vec<Option<EntityId>>,
    /// The domain's signature for problem symbol `s`, looked up the first time `s` is a
    /// predicate (`None`: not looked up yet; `Some(None)`: not a predicate of the domain).
    sig_of: Vec<Option<Option<&'a PredicateSig>>>,
    too_big: bool,
    /// Instances of each type asked about so far. Every object, fixture and region is declared
    /// before any formula is read, and symbols are never instances, so entries stay valid.
    instances: std::cell::RefCell<HashMap<String, std::rc::Rc<[EntityId]>>>,
}

pub fn resolve(p: &Problem, domains: &DomainSet, diags: &mut Vec<Diagnostic>) -> Option<Graph> {
    resolve_with(p, domains, diags, true)
}

/// [`resolve`] with `build` false reports the same diagnostics without building the graph
/// (and returns `None`) whenever building it cannot fail: grounding reports only E0405 (too
/// many nodes), so the quantifiers are ground only when an upper bound on the nodes they make
/// exceeds [`MAX_NODES`].
pub fn resolve_with(
    p: &Problem,
    domains: &DomainSet,
    diags: &mut Vec<Diagnostic>,
    build: bool,
) -> Option<Graph> {
    let dname = p.domain.as_ref()?;
    let dtext = &p.names[dname.sym];
    let Some(dom) = domains.get(dtext) else {
        let mut d = Diagnostic::error(
            "E0300",
            format!("unknown domain `{dtext}`"),
            dname.span,
            "no such domain",
        );
        if let Some(s) = suggest(dtext, domains.domains.keys().map(|k| k.as_str())) {
            d = d.with_help(format!("did you mean `{s}`?"));
        } else {
            let known: Vec<&str> = domains.domains.keys().map(|k| k.as_str()).collect();
            d = d.with_help(format!(
                "known domains: {}; add one with `--domain FILE`",
                known.join(", ")
            ));
        }
        diags.push(d);
        return None;
    };
    let mut r = Resolver {
        dom,
        names: &p.names,
        entity_of: vec![None; p.names.len()],
        sig_of: vec![None; p.names.len()],
        diags,
        b: Builder {
            entities: Arena::default(),
            by_name: HashMap::with_capacity_and_hasher(
                p.objects.len() + p.fixtures.len() + p.regions.len(),
                Default::default(),
            ),
            atoms: Arena::default(),
            atom_map: HashMap::default(),
            atom_next: Vec::new(),
            nodes: Arena::default(),
            node_map: HashMap::default(),
            node_next: Vec::new(),
        },
        too_big: false,
        instances: Default::default(),
    };
    r.declare(p);
    let obj_of_interest: Vec<EntityId> = p
        .obj_of_interest
        .iter()
        .filter_map(|n| {
            let e = r.entity_of[n.sym.index()];
            if e.is_none() {
                r.unknown_entity(n, "not declared in this problem");
            }
            e
        })
        .collect();
    let verifier = r.verifier(p);

    // Check pass.
    let errors_before = r.diags.iter().filter(|d| d.is_error()).count();
    let mut scope = Vec::new();
    for &f in &p.init {
        r.check(&p.formulas, f, &mut scope, Ctx::default());
    }
    if let Some(g) = p.goal {
        r.check(&p.formulas, g, &mut scope, Ctx::default());
    }
    for &c in &p.constraints {
        if !matches!(
            p.formulas[c].kind,
            FormulaKind::Temporal { .. } | FormulaKind::Error
        ) {
            r.diags.push(
                Diagnostic::error(
                    "E0401",
                    "a constraint needs a trajectory operator",
                    p.formulas.span(c),
                    "a state formula",
                )
                .with_help("wrap it, e.g. `(always ...)` or `(sometime ...)`"),
            );
        }
        r.check(
            &p.formulas,
            c,
            &mut scope,
            Ctx {
                in_constraints: true,
                in_temporal: false,
            },
        );
    }
    let goal = p.goal?;
    if r.diags.iter().filter(|d| d.is_error()).count() > errors_before
        || r.diags.iter().any(|d| d.is_error())
    {
        return None;
    }

    if !build {
        let bound = p
            .init
            .iter()
            .chain(&p.constraints)
            .chain([&goal])
            .fold(0u64, |n, &f| {
                n.saturating_add(r.ground_bound(&p.formulas, &p.names, f))
            });
        if bound <= MAX_NODES as u64 {
            return None;
        }
    }

    // Ground pass.
    let mut env = Vec::new();
    let init: Vec<NodeId> = p
        .init
        .iter()
        .filter_map(|&f| r.ground(&p.formulas, &p.names, f, &mut env, None))
        .collect();
    let goal = r.ground(&p.formulas, &p.names, goal, &mut env, None);
    let constraints: Vec<NodeId> = p
        .constraints
        .iter()
        .filter_map(|&f| r.ground(&p.formulas, &p.names, f, &mut env, None))
        .collect();
    if r.too_big {
        r.diags.push(Diagnostic::error(
            "E0405",
            format!("grounding the quantifiers makes more than {MAX_NODES} nodes"),
            p.goal_section.unwrap_or(p.span),
            "too large to ground",
        ));
        return None;
    }
    let goal = goal?;
    Some(Graph {
        problem: p
            .name
            .as_ref()
            .map(|n| p.names[n.sym].to_string())
            .unwrap_or_default(),
        domain: dom.name.clone(),
        language: p.language.as_ref().map(|l| l.0.clone()),
        entities: r.b.entities,
        atoms: r.b.atoms,
        nodes: r.b.nodes,
        init,
        goal,
        constraints,
        obj_of_interest,
        verifier,
    })
}

impl<'a> Resolver<'a> {
    fn types_of(&self, kind: &str, category: Option<&str>) -> Vec<String> {
        let ancestors = category.map(|c| self.dom.ancestors_of(c));
        let mut v = Vec::with_capacity(2 + ancestors.as_ref().map_or(0, |a| a.len()));
        v.push("entity".to_string());
        v.push(kind.to_string());
        if let Some(a) = ancestors {
            v.extend(a.iter().cloned());
        }
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Declare `e`. `sym` is the problem symbol spelled like its name, when the caller knows it
    /// (a declared or symbol name); otherwise the table is asked (a region's instance name may
    /// also be written in the problem).
    fn add_entity(&mut self, e: Entity, span: Span, sym: Option<Sym>) -> Option<EntityId> {
        if let Some(&prev) = self.b.by_name.get(&e.name) {
            let prev_span = self.b.entities.span(prev);
            let earlier = &self.b.entities[prev];
            if e.kind != EntityKind::Region
                && earlier.kind == e.kind
                && earlier.category == e.category
            {
                // The same declaration twice (one released BEHAVIOR activity lists an instance
                // twice): harmless, so a warning; the repeat is dropped.
                self.diags.push(
                    Diagnostic::warning(
                        "W0311",
                        format!("`{}` is declared twice with the same category", e.name),
                        span,
                        "repeated here",
                    )
                    .with_secondary(prev_span, "first declaration")
                    .with_note("the repeat is ignored: quantifiers count the instance once"),
                );
                return Some(prev);
            }
            self.diags.push(
                Diagnostic::error(
                    "E0304",
                    format!("`{}` is declared twice", e.name),
                    span,
                    "second declaration",
                )
                .with_secondary(prev_span, "first declaration"),
            );
            return None;
        }
        let h = self.b.entities.append(e, span);
        let name = &self.b.entities[h].name;
        if let Some(s) = sym.or_else(|| self.names.find_spelling(name)) {
            self.entity_of[s.index()] = Some(h);
        }
        self.b.by_name.insert(name.clone(), h);
        Some(h)
    }

    fn declare(&mut self, p: &Problem) {
        for (list, kind, ekind) in [
            (&p.fixtures, "fixture", EntityKind::Fixture),
            (&p.objects, "object", EntityKind::Object),
        ] {
            for tn in list {
                let category = tn
                    .ty
                    .as_ref()
                    .and_then(|t| t.alternatives.first())
                    .map(|n| self.names[n.sym].to_string());
                if let (Some(c), Some(t)) = (&category, &tn.ty) {
                    if self.dom.checks_categories() && !self.dom.is_category(c) {
                        let mut d = Diagnostic::warning("W0309", format!("unknown category `{c}`"), t.span, format!("not a category of domain `{}`", self.dom.name))
                            .with_note("it is treated as a plain category: predicates that need joints or sites will reject it");
                        let cats = self
                            .dom
                            .types
                            .keys()
                            .filter(|k| self.dom.is_category(k))
                            .map(|k| k.as_str());
                        if let Some(s) = suggest(c, cats) {
                            d = d.with_help(format!("did you mean `{s}`?"));
                        }
                        self.diags.push(d);
                    }
                }
                let types = self.types_of(kind, category.as_deref());
                self.add_entity(
                    Entity {
                        name: self.names[tn.name.sym].to_string(),
                        kind: ekind,
                        category,
                        types,
                        parent: None,
                        region: None,
                    },
                    tn.name.span,
                    Some(tn.name.sym),
                );
            }
        }
        for reg in &p.regions {
            let Some(target) = &reg.target else {
                self.diags.push(
                    Diagnostic::error("E0209", format!("region `{}` has no `:target`", &self.names[reg.name.sym]), reg.name.span, "missing `(:target NAME)`")
                        .with_help("regions are named `<target>_<region>`; say which object or fixture the region belongs to"),
                );
                continue;
            };
            let names = self.names;
            let (ttext, rtext) = (&names[target.sym], &names[reg.name.sym]);
            let instance = format!("{ttext}_{rtext}");
            let target_entity = self.entity_of[target.sym.index()];
            let mut types: BTreeSet<String> = ["entity".to_string(), "region".to_string()]
                .into_iter()
                .collect();
            match target_entity {
                Some(t) => {
                    for (base, rt) in self.dom.region_types() {
                        if self.b.entities[t].has_type(base) {
                            types.extend(self.dom.ancestors_of(rt).iter().cloned());
                        }
                    }
                }
                None => {
                    let mut d = Diagnostic::warning(
                        "W0306",
                        format!(
                            "region `{instance}` targets `{}`, which is not declared",
                            ttext
                        ),
                        target.span,
                        "not in `:fixtures` or `:objects`",
                    );
                    let names: Vec<String> = self
                        .b
                        .entities
                        .values()
                        .iter()
                        .filter(|e| e.kind != EntityKind::Region)
                        .map(|e| e.name.clone())
                        .collect();
                    if let Some(s) = suggest(ttext, names.iter().map(|s| s.as_str())) {
                        d = d.with_help(format!("did you mean `{s}`?"));
                    }
                    self.diags.push(d);
                }
            }
            // Workspace zones (built from `:ranges`) have no parent; sites on a target do.
            let parent = if reg.ranges.is_empty() {
                target_entity
            } else {
                None
            };
            let info = RegionInfo {
                local_name: rtext.to_string(),
                target: ttext.to_string(),
                ranges: reg.ranges.clone(),
                yaw_rotation: reg.yaw_rotation.clone(),
                rgba: reg.rgba,
            };
            self.add_entity(
                Entity {
                    name: instance,
                    kind: EntityKind::Region,
                    category: None,
                    types: types.into_iter().collect(),
                    parent,
                    region: Some(info),
                },
                reg.name.span,
                None,
            );
        }
    }

    fn verifier(&mut self, p: &Problem) -> VerifierConfig {
        // The defaults, built (collected and sorted) once per process and cloned per file.
        static DEFAULTS: std::sync::OnceLock<VerifierConfig> = std::sync::OnceLock::new();
        let mut cfg: VerifierConfig = DEFAULTS
            .get_or_init(|| VERIFIER_OPTIONS.iter().map(|(k, v, _)| (*k, *v)).collect())
            .clone();
        let mut seen: HashMap<String, Span> = HashMap::default();
        for opt in &p.verifier {
            let key = &self.names[opt.key.sym];
            if !cfg.contains_key(key) {
                let mut d = Diagnostic::error(
                    "E0403",
                    format!("unknown verifier option `{key}`"),
                    opt.key.span,
                    "not an option",
                );
                d = match suggest(key, VERIFIER_OPTIONS.iter().map(|o| o.0)) {
                    Some(s) => d.with_help(format!("did you mean `{s}`?")),
                    None => d.with_note(format!(
                        "options: {}",
                        VERIFIER_OPTIONS
                            .iter()
                            .map(|o| o.0)
                            .collect::<Vec<_>>()
                            .join(", ")
                    )),
                };
                self.diags.push(d);
                continue;
            }
            if let Some(prev) = seen.insert(key.to_string(), opt.span) {
                self.diags.push(
                    Diagnostic::error(
                        "E0304",
                        format!("verifier option `{key}` is set twice"),
                        opt.span,
                        "second setting",
                    )
                    .with_secondary(prev, "first setting"),
                );
                continue;
            }
            if opt.value < 0.0
                || (key.starts_with("tau") && opt.value == 0.0)
                || (key == "d_max" && opt.value == 0.0)
            {
                self.diags.push(Diagnostic::error(
                    "E0404",
                    format!(
                        "verifier option `{key}` must be {}",
                        if key.starts_with("lambda") {
                            "non-negative"
                        } else {
                            "positive"
                        }
                    ),
                    opt.span,
                    format!("found {}", opt.value),
                ));
                continue;
            }
            if let Some((k, _, _)) = VERIFIER_OPTIONS.iter().find(|(k, _, _)| *k == key) {
                cfg.insert(k, opt.value);
            }
        }
        cfg
    }

    fn unknown_entity(&mut self, n: &Name, label: &str) {
        let text = &self.names[n.sym];
        let mut d = Diagnostic::error("E0303", format!("unknown name `{text}`"), n.span, label);
        let bare = text.trim_start_matches('?');
        let names: Vec<String> = self.b.by_name.keys().cloned().collect();
        if let Some(s) = suggest(bare, names.iter().map(|s| s.as_str())) {
            d = d.with_help(format!("did you mean `{s}`?"));
        }
        self.diags.push(d);
    }

    fn instances_of(&self, t: &str) -> std::rc::Rc<[EntityId]> {
        if let Some(v) = self.instances.borrow().get(t) {
            return v.clone();
        }
        let v: std::rc::Rc<[EntityId]> = self
            .b
            .entities
            .iter()
            .filter(|(_, e)| e.kind != EntityKind::Symbol && e.has_type(t))
            .map(|(h, _)| h)
            .collect();
        self.instances.borrow_mut().insert(t.to_string(), v.clone());
        v
    }

    fn type_exists(&self, t: &str) -> bool {
        // A type some declared entity has is its category or an ancestor of it, a kind, or a
        // region type: all of them exist.
        self.dom.has_type(t) || !self.instances_of(t).is_empty()
    }

    fn declare_vars(&mut self, vars: &[&TypedName], scope: &mut Vec<Scope>) {
        for v in vars {
            let mut instances = Vec::new();
            if let Some(t) = &v.ty {
                for alt in &t.alternatives {
                    let alt_text = &self.names[alt.sym];
                    if !self.type_exists(alt_text) {
                        let cats: Vec<String> = self
                            .dom
                            .type_names()
                            .map(|s| s.to_string())
                            .chain(
                                self.b
                                    .entities
                                    .values()
                                    .iter()
                                    .filter_map(|e| e.category.clone()),
                            )
                            .collect();
                        let mut d = Diagnostic::error(
                            "E0305",
                            format!("unknown type `{alt_text}`"),
                            alt.span,
                            "no declared instance has this category",
                        );
                        if let Some(s) = suggest(alt_text, cats.iter().map(|s| s.as_str())) {
                            d = d.with_help(format!("did you mean `{s}`?"));
                        }
                        self.diags.push(d);
                    }
                    for &e in self.instances_of(alt_text).iter() {
                        if !instances.contains(&e) {
                            instances.push(e);
                        }
                    }
                }
            }
            if scope.iter().any(|s| s.name == v.name.sym) {
                self.diags.push(
                    Diagnostic::warning(
                        "W0308",
                        format!(
                            "`{}` shadows a variable of the same name",
                            &self.names[v.name.sym]
                        ),
                        v.name.span,
                        "shadows the outer variable",
                    )
                    .with_note("inside this quantifier the name refers to the inner variable"),
                );
            }
            scope.push(Scope {
                name: v.name.sym,
                instances,
            });
        }
    }

    fn accepts(&self, param: &Param, e: &Entity) -> bool {
        match &param.types {
            None => true,
            Some(alts) => alts.iter().any(|t| e.has_type(t)),
        }
    }

    fn symbol_param(&self, param: &Param) -> Option<String> {
        param
            .types
            .as_ref()?
            .iter()
            .find(|t| self.dom.ancestors_of(t).iter().any(|a| a == "symbol"))
            .cloned()
    }

    fn describe(&self, e: &Entity) -> String {
        let kind = match e.kind {
            EntityKind::Object => "an object",
            EntityKind::Fixture => "a fixture",
            EntityKind::Region => "a region",
            EntityKind::Symbol => "a symbol",
        };
        match (&e.category, &e.region) {
            (Some(c), _) => format!("{kind} of category `{c}`"),
            (None, Some(r)) => format!("{kind} of `{}`", r.target),
            _ => kind.to_string(),
        }
    }

    fn type_error(
        &mut self,
        pred: &str,
        i: usize,
        param: &Param,
        arg: &Name,
        e: EntityId,
        via: Option<&str>,
    ) {
        let ent = &self.b.entities[e];
        let want = param
            .types
            .as_ref()
            .map(|v| {
                v.iter()
                    .map(|t| format!("`{t}`"))
                    .collect::<Vec<_>>()
                    .join(" or ")
            })
            .unwrap_or_default();
        let what = match via {
            Some(var) => format!("`{var}` ranges over `{}`, {}", ent.name, self.describe(ent)),
            None => format!("`{}` is {}", ent.name, self.describe(ent)),
        };
        let mut d = Diagnostic::error(
            "E0400",
            format!("argument {} of `{pred}` must be {want}", i + 1),
            arg.span,
            what,
        )
        .with_note(format!(
            "`{}` has types: {}",
            ent.name,
            ent.types.join(", ")
        ));
        if pred == "open" || pred == "close" {
            d = d.with_help("`open`/`close` need an articulated fixture (a cabinet, microwave, fridge) or a region on one");
        } else if pred == "turnon" || pred == "turnoff" {
            d = d.with_help(
                "`turnon`/`turnoff` need a switchable fixture such as a stove, or a region on one",
            );
        }
        self.diags.push(d);
    }

    fn check(&mut self, arena: &Arena<Formula>, f: FId, scope: &mut Vec<Scope>, ctx: Ctx) {
        let span = arena.span(f);
        match &arena[f].kind {
            FormulaKind::Error => {}
            FormulaKind::And(v) | FormulaKind::Or(v) => {
                for &c in v {
                    self.check(arena, c, scope, ctx);
                }
            }
            FormulaKind::Not(a) => self.check(arena, *a, scope, ctx),
            FormulaKind::Imply(a, c) => {
                self.check(arena, *a, scope, ctx);
                self.check(arena, *c, scope, ctx);
            }
            FormulaKind::Quant { vars, body, .. } => {
                let n = scope.len();
                let vs: Vec<&TypedName> = vars.iter().collect();
                self.declare_vars(&vs, scope);
                self.check(arena, *body, scope, ctx);
                scope.truncate(n);
            }
            FormulaKind::Pairs {
                n: count,
                a,
                b,
                body,
            } => {
                let (op, rule) = match count {
                    None => ("forpairs", "min(rows, columns)".to_string()),
                    Some(k) => ("fornpairs", format!("{k}")),
                };
                self.diags.push(
                    Diagnostic::note(
                        "N0501",
                        format!("`{op}` is a coverage test, not a one-to-one matching"),
                        span,
                        format!("true when at least {rule} rows and as many columns each have a true cell"),
                    )
                    .with_note(
                        "this is how BEHAVIOR's bddl computes it: a 3x3 grid can be true with no perfect matching, \
                         e.g. when one row relates to all three columns and the other two rows only to the same one",
                    ),
                );
                let n = scope.len();
                self.declare_vars(&[a, b], scope);
                self.check(arena, *body, scope, ctx);
                scope.truncate(n);
            }
            FormulaKind::Temporal { op, args, .. } => {
                if !ctx.in_constraints {
                    self.diags.push(
                        Diagnostic::error(
                            "E0401",
                            format!("`{}` is a trajectory operator", op.name()),
                            span,
                            "only allowed under `:constraints`",
                        )
                        .with_help("move this formula to `(:constraints ...)`"),
                    );
                } else if ctx.in_temporal {
                    self.diags.push(Diagnostic::error(
                        "E0401",
                        "trajectory operators cannot be nested",
                        span,
                        "inside another trajectory operator",
                    ));
                }
                let inner = Ctx {
                    in_temporal: true,
                    ..ctx
                };
                for &c in args {
                    self.check(arena, c, scope, inner);
                }
            }
            FormulaKind::Atom { pred, args } => self.check_atom(pred, args, span, scope),
        }
    }

    /// The domain's signature of problem predicate `pred`, looked up once per symbol.
    fn sig(&mut self, pred: Sym) -> Option<&'a PredicateSig> {
        if let Some(s) = self.sig_of[pred.index()] {
            return s;
        }
        let s = self.dom.predicates.get(&self.names[pred]);
        self.sig_of[pred.index()] = Some(s);
        s
    }

    /// The domain's signature of predicate `pred` of the formulas whose names are `names`: from
    /// the cache that checking filled when they are the problem's, else looked up by text.
    fn known_sig(&self, names: &Names, pred: Sym) -> Option<&'a PredicateSig> {
        if std::ptr::eq(names, self.names) {
            if let Some(Some(s)) = self.sig_of.get(pred.index()) {
                return *s;
            }
        }
        self.dom.predicates.get(&names[pred])
    }

    /// What problem symbol `arg` names when no variable in scope has that name: the entity
    /// declared under it, or under its name without the `?`.
    fn entity_named(&self, arg: Sym) -> Option<EntityId> {
        let text = &self.names[arg];
        if text.starts_with('?') {
            self.b.by_name.get(text.trim_start_matches('?')).copied()
        } else {
            self.entity_of[arg.index()]
        }
    }

    fn check_atom(&mut self, pred: &Name, args: &[Name], span: Span, scope: &mut [Scope]) {
        let names = self.names;
        let ptext = &names[pred.sym];
        let Some(sig) = self.sig(pred.sym) else {
            let mut d = Diagnostic::error(
                "E0301",
                format!("unknown predicate `{ptext}`"),
                pred.span,
                format!("not a predicate of domain `{}`", self.dom.name),
            );
            if let Some(s) = suggest(ptext, self.dom.predicates.keys().map(|k| k.as_str())) {
                d = d.with_help(format!("did you mean `{s}`?"));
            }
            self.diags.push(d);
            return;
        };
        if sig.params.len() != args.len() {
            let want: Vec<String> = sig.params.iter().map(|p| p.name.clone()).collect();
            self.diags.push(
                Diagnostic::error(
                    "E0302",
                    format!(
                        "`{}` takes {} argument{}, found {}",
                        ptext,
                        sig.params.len(),
                        if sig.params.len() == 1 { "" } else { "s" },
                        args.len()
                    ),
                    span,
                    "wrong number of arguments",
                )
                .with_note(format!("signature: ({} {})", ptext, want.join(" "))),
            );
            return;
        }
        let params = &sig.params;
        let pname = ptext;
        for (i, (param, arg)) in params.iter().zip(args).enumerate() {
            // A bound variable (innermost first).
            if let Some(s) = scope.iter().rev().find(|s| s.name == arg.sym) {
                let bad = s
                    .instances
                    .iter()
                    .copied()
                    .find(|&e| !self.accepts(param, &self.b.entities[e]));
                if let Some(e) = bad {
                    let var = &names[s.name];
                    self.type_error(pname, i, param, arg, e, Some(var));
                }
                continue;
            }
            let atext = &names[arg.sym];
            match self.entity_named(arg.sym) {
                Some(e) => {
                    if !self.accepts(param, &self.b.entities[e]) {
                        self.type_error(pname, i, param, arg, e, None);
                    }
                }
                None if atext.starts_with('?') => {
                    let mut d = Diagnostic::error(
                        "E0307",
                        format!("`{atext}` is not bound"),
                        arg.span,
                        "no quantifier declares it and no instance has this name",
                    );
                    let names: Vec<String> = scope
                        .iter()
                        .map(|s| names[s.name].to_string())
                        .chain(self.b.by_name.keys().map(|k| format!("?{k}")))
                        .collect();
                    if let Some(s) = suggest(atext, names.iter().map(|s| s.as_str())) {
                        d = d.with_help(format!("did you mean `{s}`?"));
                    }
                    self.diags.push(d);
                }
                None => match self.symbol_param(param) {
                    Some(ty) => {
                        let mut types: BTreeSet<String> = self.dom.ancestors(&ty);
                        types.insert("symbol".into());
                        let e = Entity {
                            name: atext.to_string(),
                            kind: EntityKind::Symbol,
                            category: None,
                            types: types.into_iter().collect(),
                            parent: None,
                            region: None,
                        };
                        self.add_entity(e, arg.span, Some(arg.sym));
                    }
                    None => {
                        self.unknown_entity(
                            arg,
                            "not declared in `:objects`, `:fixtures` or `:regions`",
                        );
                        if pname == "inroom" && i == 1 {
                            if let Some(d) = self.diags.last_mut() {
                                d.help.get_or_insert_with(|| {
                                    "this looks like a room name: BEHAVIOR's own domain file leaves `inroom` untyped; use the \
                                     stdlib's omnigibson domain (drop `--domain`), or declare `(:types room - symbol)` and \
                                     `(inroom ?obj - entity ?room - room)`"
                                        .to_string()
                                });
                            }
                        }
                    }
                },
            }
        }
    }

    /// Ground a checked formula. `at` replaces node spans for formulas that come from a domain
    /// (derived predicates), so every span in the graph points into the problem's text; it is
    /// `Some` exactly for a domain's formulas, whose names are in the domain's table (`names`).
    fn ground(
        &mut self,
        arena: &Arena<Formula>,
        names: &Names,
        f: FId,
        env: &mut Vec<(Sym, EntityId)>,
        at: Option<Span>,
    ) -> Option<NodeId> {
        let span = at.unwrap_or_else(|| arena.span(f));
        let node = match &arena[f].kind {
            FormulaKind::Error => return None,
            FormulaKind::And(v) => Node::And {
                args: self.ground_all(arena, names, v, env, at)?,
            },
            FormulaKind::Or(v) => Node::Or {
                args: self.ground_all(arena, names, v, env, at)?,
            },
            FormulaKind::Not(a) => Node::Not {
                arg: self.ground(arena, names, *a, env, at)?,
            },
            FormulaKind::Imply(a, c) => {
                let antecedent = self.ground(arena, names, *a, env, at)?;
                let consequent = self.ground(arena, names, *c, env, at)?;
                Node::Imply {
                    antecedent,
                    consequent,
                }
            }
            FormulaKind::Quant { kind, vars, body } => {
                let domains: Vec<Vec<EntityId>> =
                    vars.iter().map(|v| self.var_instances(names, v)).collect();
                let mut bindings = Vec::new();
                let mut bodies = Vec::new();
                for combo in cartesian(&domains) {
                    let n = env.len();
                    for (v, &e) in vars.iter().zip(&combo) {
                        env.push((v.name.sym, e));
                    }
                    let b = self.ground(arena, names, *body, env, at);
                    env.truncate(n);
                    bodies.push(b?);
                    bindings.push(combo);
                    if self.too_big {
                        return None;
                    }
                }
                Node::Quant {
                    kind: *kind,
                    vars: vars.iter().map(|v| names[v.name.sym].to_string()).collect(),
                    bindings,
                    body: bodies,
                }
            }
            FormulaKind::Pairs { n, a, b, body } => {
                let rows = self.var_instances(names, a);
                let cols = self.var_instances(names, b);
                let mut cells = Vec::with_capacity(rows.len() * cols.len());
                for &r in &rows {
                    for &c in &cols {
                        if r == c {
                            cells.push(None);
                            continue;
                        }
                        let k = env.len();
                        env.push((a.name.sym, r));
                        env.push((b.name.sym, c));
                        let g = self.ground(arena, names, *body, env, at);
                        env.truncate(k);
                        cells.push(Some(g?));
                    }
                }
                Node::Pairs {
                    n: *n,
                    vars: [names[a.name.sym].to_string(), names[b.name.sym].to_string()],
                    rows,
                    cols,
                    cells,
                }
            }
            FormulaKind::Temporal { op, bounds, args } => Node::Temporal {
                temporal: *op,
                bounds: bounds.iter().map(|(v, _)| Seconds::new(*v)).collect(),
                args: self.ground_all(arena, names, args, env, at)?,
            },
            FormulaKind::Atom { pred, args } => {
                let mut ents = Vec::with_capacity(args.len());
                let from_domain = at.is_some();
                for a in args {
                    let e = match env.iter().rev().find(|(n, _)| *n == a.sym) {
                        Some(&(_, e)) => Some(e),
                        None if from_domain => self
                            .b
                            .by_name
                            .get(names[a.sym].trim_start_matches('?'))
                            .copied(),
                        None => self.entity_named(a.sym),
                    };
                    ents.push(e?);
                }
                let sig = if from_domain {
                    self.dom.predicates.get(&names[pred.sym])?
                } else {
                    self.sig(pred.sym)?
                };
                if let Some(di) = sig.derived {
                    let dom = self.dom;
                    let dd = &dom.derived[di];
                    let mut inner: Vec<(Sym, EntityId)> = dd
                        .sig
                        .params
                        .iter()
                        .map(|p| p.name.sym)
                        .zip(ents.iter().copied())
                        .collect();
                    let body =
                        self.ground(&dom.formulas, &dom.names, dd.body, &mut inner, Some(span))?;
                    Node::Derived {
                        predicate: names[pred.sym].to_string(),
                        args: ents,
                        body,
                    }
                } else {
                    let atom = self.b.intern_atom(&names[pred.sym], ents, span);
                    Node::Atom { atom }
                }
            }
        };
        let h = self.b.intern(node, span);
        if h.is_none() {
            self.too_big = true;
        }
        h
    }

    /// An upper bound on the graph nodes grounding `f` appends: every node it would make,
    /// before hash-consing merges equal ones (saturating).
    fn ground_bound(&self, arena: &Arena<Formula>, names: &Names, f: FId) -> u64 {
        let sum = |v: &[FId]| {
            v.iter().fold(1u64, |n, &c| {
                n.saturating_add(self.ground_bound(arena, names, c))
            })
        };
        match &arena[f].kind {
            FormulaKind::Error => 1,
            FormulaKind::And(v) | FormulaKind::Or(v) => sum(v),
            FormulaKind::Temporal { args, .. } => sum(args),
            FormulaKind::Not(a) => 1 + self.ground_bound(arena, names, *a),
            FormulaKind::Imply(a, c) => sum(&[*a, *c]),
            FormulaKind::Quant { vars, body, .. } => {
                let combos = vars
                    .iter()
                    .fold(1u64, |n, v| n.saturating_mul(self.var_count(names, v)));
                combos
                    .saturating_mul(self.ground_bound(arena, names, *body))
                    .saturating_add(1)
            }
            FormulaKind::Pairs { a, b, body, .. } => {
                let cells = self
                    .var_count(names, a)
                    .saturating_mul(self.var_count(names, b));
                cells
                    .saturating_mul(self.ground_bound(arena, names, *body))
                    .saturating_add(1)
            }
            FormulaKind::Atom { pred, .. } => match self.known_sig(names, pred.sym) {
                Some(sig) => match sig.derived {
                    Some(di) => {
                        let dom = self.dom;
                        1 + self.ground_bound(&dom.formulas, &dom.names, dom.derived[di].body)
                    }
                    None => 1,
                },
                None => 1,
            },
        }
    }

    fn ground_all(
        &mut self,
        arena: &Arena<Formula>,
        names: &Names,
        v: &[FId],
        env: &mut Vec<(Sym, EntityId)>,
        at: Option<Span>,
    ) -> Option<Vec<NodeId>> {
        v.iter()
            .map(|&c| self.ground(arena, names, c, env, at))
            .collect()
    }

    /// `var_instances(v).len()`, without building the list when `v` has one type.
    fn var_count(&self, names: &Names, v: &TypedName) -> u64 {
        match v.ty.as_ref().map(|t| t.alternatives.as_slice()) {
            Some([one]) => self.instances_of(&names[one.sym]).len() as u64,
            _ => self.var_instances(names, v).len() as u64,
        }
    }

    fn var_instances(&self, names: &Names, v: &TypedName) -> Vec<EntityId> {
        let mut out = Vec::new();
        for alt in v.ty.iter().flat_map(|t| t.alternatives.iter()) {
            for &e in self.instances_of(&names[alt.sym]).iter() {
                if !out.contains(&e) {
                    out.push(e);
                }
            }
        }
        out
    }
}

/// All combinations, first list varying slowest.
fn cartesian(lists: &[Vec<EntityId>]) -> Vec<Vec<EntityId>> {
    let mut out: Vec<Vec<EntityId>> = vec![Vec::new()];
    for l in lists {
        let mut next = Vec::with_capacity(out.len() * l.len());
        for prefix in &out {
            for &e in l {
                let mut p = prefix.clone();
                p.push(e);
                next.push(p);
                if next.len() > MAX_NODES {
                    return next;
                }
            }
        }
        out = next;
    }
    out
}

fn hash_of<T: std::hash::Hash>(v: &T) -> u64 {
    use std::hash::BuildHasher;
    rustc_hash::FxBuildHasher.hash_one(v)
}
