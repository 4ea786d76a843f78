//! The requests: diagnostics, hover, definition, references, completion, formatting,
//! document symbols and quick fixes, each a pure function of the analysed documents.

use crate::analysis::{symbol_type, Analysis, Decl, Occ, Target};
use crate::domains::{DomainFile, Domains};
use evwm_compiler::ast::{TemporalOp, PROBLEM_SECTIONS};
use evwm_compiler::diag::Severity;
use evwm_compiler::graph::{EntityKind, VERIFIER_OPTIONS};
use evwm_compiler::syntax::{SId, SKind};
use evwm_compiler::Span;
use lsp_types as lsp;
use std::str::FromStr;

pub fn uri(s: &str) -> lsp::Uri {
    lsp::Uri::from_str(s).unwrap_or_else(|_| lsp::Uri::from_str("untitled:invalid").expect("uri"))
}

fn location(uri_s: &str, range: lsp::Range) -> lsp::Location {
    lsp::Location::new(uri(uri_s), range)
}

/// The compiler's diagnostics in LSP form: the primary span is the range; the message is the
/// compiler's message, then the primary label, notes and help as `evwm compile` prints them;
/// secondary labels are related information. A `did you mean` help carries its suggestion in
/// `data` for the quick fix.
pub fn diagnostics(a: &Analysis, doc_uri: &str) -> Vec<lsp::Diagnostic> {
    a.diagnostics
        .iter()
        .map(|d| {
            let primary = d.labels.iter().find(|l| l.primary);
            let mut message = d.message.clone();
            if let Some(l) = primary.filter(|l| !l.message.is_empty()) {
                message.push('\n');
                message.push_str(&l.message);
            }
            for n in &d.notes {
                message.push_str("\nnote: ");
                message.push_str(n);
            }
            if let Some(h) = &d.help {
                message.push_str("\nhelp: ");
                message.push_str(h);
            }
            let related: Vec<lsp::DiagnosticRelatedInformation> = d
                .labels
                .iter()
                .filter(|l| !l.primary)
                .map(|l| lsp::DiagnosticRelatedInformation {
                    location: location(doc_uri, a.lines.range(&a.text, l.span)),
                    message: l.message.clone(),
                })
                .collect();
            let data = d
                .help
                .as_deref()
                .and_then(suggestion)
                .map(|s| serde_json::json!({ "suggestion": s }));
            lsp::Diagnostic {
                range: a.lines.range(&a.text, d.span()),
                severity: Some(match d.severity {
                    Severity::Error => lsp::DiagnosticSeverity::ERROR,
                    Severity::Warning => lsp::DiagnosticSeverity::WARNING,
                    Severity::Note => lsp::DiagnosticSeverity::INFORMATION,
                }),
                code: Some(lsp::NumberOrString::String(d.code.to_string())),
                source: Some("evwm".to_string()),
                message,
                related_information: (!related.is_empty()).then_some(related),
                data,
                ..Default::default()
            }
        })
        .collect()
}

/// `X` from a help text `did you mean `X`?`.
fn suggestion(help: &str) -> Option<&str> {
    let rest = help.strip_prefix("did you mean `")?;
    rest.strip_suffix("`?")
}

/// Quick fixes: replace the range of a diagnostic that suggests a name with the name.
pub fn code_actions(
    doc_uri: &str,
    params: &lsp::CodeActionParams,
) -> Vec<lsp::CodeActionOrCommand> {
    params
        .context
        .diagnostics
        .iter()
        .filter_map(|d| {
            let s = d.data.as_ref()?.get("suggestion")?.as_str()?.to_string();
            let edit = lsp::TextEdit::new(d.range, s.clone());
            // `Uri` keys are what the protocol type holds; nothing mutates them.
            #[allow(clippy::mutable_key_type)]
            let changes = [(uri(doc_uri), vec![edit])].into_iter().collect();
            Some(lsp::CodeActionOrCommand::CodeAction(lsp::CodeAction {
                title: format!("replace with `{s}`"),
                kind: Some(lsp::CodeActionKind::QUICKFIX),
                diagnostics: Some(vec![d.clone()]),
                edit: Some(lsp::WorkspaceEdit {
                    changes: Some(changes),
                    ..Default::default()
                }),
                is_preferred: Some(true),
                ..Default::default()
            }))
        })
        .collect()
}

fn kind_name(k: EntityKind) -> &'static str {
    match k {
        EntityKind::Object => "object",
        EntityKind::Fixture => "fixture",
        EntityKind::Region => "region",
        EntityKind::Symbol => "symbol",
    }
}

fn code_list(v: &[String]) -> String {
    v.iter()
        .map(|t| format!("`{t}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn entity_hover(a: &Analysis, d: &Decl) -> String {
    let line = a.lines.position(&a.text, d.span.start as usize).line + 1;
    let mut s = match (&d.category, &d.region) {
        (Some(c), _) => format!(
            "**{}** `{}` — category `{c}`\n\n",
            kind_name(d.kind),
            d.name
        ),
        (None, Some(r)) => {
            let target = a
                .decl_by_name(&r.target)
                .map(|t| {
                    let t = &a.decls[t];
                    match &t.category {
                        Some(c) => format!("{} `{}` (`{c}`)", kind_name(t.kind), t.name),
                        None => format!("`{}`", t.name),
                    }
                })
                .unwrap_or_else(|| format!("`{}` (not declared)", r.target));
            let mut s = format!(
                "**region** `{}` — region `{}` on {target}\n\n",
                d.name, r.local
            );
            if r.ranges.is_empty() {
                s.push_str("A site on its target (no `:ranges`): it moves with the target.\n\n");
            } else {
                s.push_str(
                    "A zone on the target's surface; box (`:ranges`, x_min y_min x_max y_max):\n",
                );
                for b in &r.ranges {
                    s.push_str(&format!(
                        "- x ∈ [{}, {}], y ∈ [{}, {}]\n",
                        b[0], b[2], b[1], b[3]
                    ));
                }
                s.push('\n');
            }
            for y in &r.yaw_rotation {
                s.push_str(&format!("yaw rotation: [{}, {}]\n\n", y[0], y[1]));
            }
            if let Some(c) = r.rgba {
                s.push_str(&format!("rgba: {} {} {} {}\n\n", c[0], c[1], c[2], c[3]));
            }
            s
        }
        _ => format!("**{}** `{}`\n\n", kind_name(d.kind), d.name),
    };
    s.push_str(&format!("types: {}\n\n", code_list(&d.types)));
    s.push_str(&format!("declared on line {line}"));
    s
}

fn predicate_hover(domains: &Domains, domain: &str, name: &str) -> Option<String> {
    let file = domains.file_of(domain)?;
    let info = file.predicates.get(name)?;
    let mut s = String::new();
    let decl = if info.decl.len() > 1200 {
        let mut cut = 1200;
        while !info.decl.is_char_boundary(cut) {
            cut -= 1;
        }
        format!("{} ...", &info.decl[..cut])
    } else {
        info.decl.clone()
    };
    s.push_str(&format!("```bddl\n{decl}\n```\n\n"));
    if info.derived {
        s.push_str("derived predicate (its formula is expanded where it is used)\n\n");
    }
    if !info.doc.is_empty() {
        s.push_str(&info.doc);
        s.push_str("\n\n");
    }
    s.push_str(&format!(
        "domain `{domain}` — {}:{}",
        file.origin,
        file.line_of(info.span)
    ));
    Some(s)
}

fn instances<'a>(a: &'a Analysis, types: &'a [String]) -> impl Iterator<Item = &'a Decl> + 'a {
    a.decls
        .iter()
        .filter(move |d| types.is_empty() || types.iter().any(|t| d.has_type(t)))
}

pub fn hover(a: &Analysis, domains: &Domains, offset: usize) -> Option<lsp::Hover> {
    let occ = a.occ_at(offset)?;
    let text = match &occ.target {
        Target::Entity(i) => entity_hover(a, &a.decls[*i]),
        Target::Predicate(p) => predicate_hover(domains, a.domain.as_deref()?, p)?,
        Target::Variable { name, types, .. } => {
            let inst: Vec<String> = instances(a, types)
                .map(|d| format!("`{}`", d.name))
                .collect();
            let ty = if types.is_empty() {
                "untyped".to_string()
            } else {
                format!("- {}", code_list(types))
            };
            let shown = inst.iter().take(12).cloned().collect::<Vec<_>>().join(", ");
            format!(
                "**variable** `{name}` {ty}\n\nranges over {} instance{}{}{}",
                inst.len(),
                if inst.len() == 1 { "" } else { "s" },
                if inst.is_empty() { "" } else { ": " },
                if inst.len() > 12 {
                    format!("{shown}, ...")
                } else {
                    shown
                }
            )
        }
        Target::Type(t) => {
            let model = a.model(domains);
            let anc: Vec<String> = model
                .map(|m| {
                    m.ancestors_of(t)
                        .iter()
                        .filter(|x| *x != t)
                        .cloned()
                        .collect()
                })
                .unwrap_or_default();
            let n = a.decls.iter().filter(|d| d.has_type(t)).count();
            let mut s = format!("**type** `{t}`");
            if !anc.is_empty() {
                s.push_str(&format!(" — under {}", code_list(&anc)));
            }
            s.push_str(&format!(
                "\n\n{n} declared instance{} in this file",
                if n == 1 { "" } else { "s" }
            ));
            if let Some(m) = model {
                if !m.has_type(t) {
                    s.push_str(&format!("\n\nnot a type of domain `{}`", m.name));
                }
            }
            s
        }
        Target::Verifier(k) => {
            let (_, default, meaning) = VERIFIER_OPTIONS.iter().find(|o| o.0 == k)?;
            let set = a
                .problem
                .as_ref()
                .and_then(|p| p.verifier.iter().find(|o| &p.names[o.key.sym] == k))
                .map(|o| format!("; set here to {}", o.value))
                .unwrap_or_default();
            format!("**verifier option** `{k}`\n\n{meaning}\n\ndefault {default}{set}")
        }
        Target::Symbol { name, ty } => {
            format!("**symbol** `{name}` of type `{ty}` (accepted without a declaration)")
        }
        Target::Domain(d) => {
            let m = domains.set.get(d)?;
            format!(
                "**domain** `{d}` — {}\n\n{} predicates, {} types",
                m.origin,
                m.predicates.len(),
                m.types.len()
            )
        }
        Target::Unknown(_) => return None,
    };
    Some(lsp::Hover {
        contents: lsp::HoverContents::Markup(lsp::MarkupContent {
            kind: lsp::MarkupKind::Markdown,
            value: text,
        }),
        range: Some(a.lines.range(&a.text, occ.span)),
    })
}

fn domain_location(f: &DomainFile, span: Span) -> lsp::Location {
    location(&f.uri, f.lines.range(&f.text, span))
}

pub fn definition(
    a: &Analysis,
    doc_uri: &str,
    domains: &Domains,
    offset: usize,
) -> Option<lsp::Location> {
    let occ = a.occ_at(offset)?;
    let here = |s: Span| Some(location(doc_uri, a.lines.range(&a.text, s)));
    match &occ.target {
        Target::Entity(i) => here(a.decls[*i].span),
        Target::Variable { decl, .. } => here(*decl),
        Target::Predicate(p) => {
            let f = domains.file_of(a.domain.as_deref()?)?;
            Some(domain_location(f, f.predicates.get(p)?.span))
        }
        Target::Type(t) => {
            let f = domains.file_of(a.domain.as_deref()?)?;
            Some(domain_location(f, *f.types.get(t)?))
        }
        Target::Domain(d) => {
            let f = domains.file_of(d)?;
            Some(domain_location(f, f.name_span))
        }
        Target::Verifier(_) | Target::Symbol { .. } | Target::Unknown(_) => None,
    }
}

fn same_target(a: &Target, b: &Target) -> bool {
    match (a, b) {
        (Target::Variable { decl: x, .. }, Target::Variable { decl: y, .. }) => x == y,
        (Target::Symbol { name: x, .. }, Target::Symbol { name: y, .. }) => x == y,
        _ => a == b,
    }
}

/// References to what is under the cursor. A predicate's are searched in every open problem
/// of the same domain (`docs`), and its declaration is the domain file's line; everything else
/// is local to the file. In a domain file, a predicate's name finds its uses in open problems.
pub fn references(
    doc_uri: &str,
    docs: &[(&str, &Analysis)],
    domains: &Domains,
    offset: usize,
    include_decl: bool,
) -> Option<Vec<lsp::Location>> {
    let (_, a) = docs.iter().find(|(u, _)| *u == doc_uri)?;
    let (domain, pred) = match a.occ_at(offset) {
        Some(Occ {
            target: Target::Predicate(p),
            ..
        }) => (a.domain.clone()?, p.clone()),
        Some(occ) => {
            let mut out = Vec::new();
            for o in &a.occs {
                if same_target(&o.target, &occ.target) && (include_decl || !o.decl) {
                    out.push(location(doc_uri, a.lines.range(&a.text, o.span)));
                }
            }
            if let (true, Target::Variable { decl, .. }) = (include_decl, &occ.target) {
                let r = location(doc_uri, a.lines.range(&a.text, *decl));
                if !out.contains(&r) {
                    out.insert(0, r);
                }
            }
            return Some(out);
        }
        None => {
            // A predicate's name in a domain file.
            let f = domains.file_by_uri(doc_uri)?;
            let (p, _) = f
                .predicates
                .iter()
                .find(|(_, i)| i.span.start as usize <= offset && offset <= i.span.end as usize)?;
            (f.name.clone()?, p.clone())
        }
    };
    let mut out = Vec::new();
    if include_decl {
        if let Some(f) = domains.file_of(&domain) {
            if let Some(i) = f.predicates.get(&pred) {
                out.push(domain_location(f, i.span));
            }
        }
    }
    for (u, d) in docs {
        if d.domain.as_deref() != Some(domain.as_str()) {
            continue;
        }
        for o in &d.occs {
            if o.target == Target::Predicate(pred.clone()) {
                out.push(location(u, d.lines.range(&d.text, o.span)));
            }
        }
    }
    Some(out)
}

/// Where the cursor is in the tree: the lists around it, outermost first, the index of the
/// item it is in (or would start) in the innermost, and where the word under it starts.
struct Cursor {
    path: Vec<SId>,
    index: usize,
    word_start: usize,
}

fn cursor(a: &Analysis, off: usize) -> Cursor {
    let tree = &a.tree;
    let mut path = Vec::new();
    let mut level: Vec<SId> = tree.roots.clone();
    let inside = |id: SId| {
        let s = tree.span(id);
        match &tree.node(id).kind {
            SKind::List { closed, .. } => {
                (s.start as usize) < off
                    && (off < s.end as usize || (!closed && off <= s.end as usize))
            }
            _ => false,
        }
    };
    'down: loop {
        for &id in &level {
            if inside(id) {
                path.push(id);
                level = tree.items(id).into_owned();
                continue 'down;
            }
        }
        break;
    }
    let (mut index, mut word_start) = (level.len(), off);
    if !path.is_empty() {
        index = 0;
        for (k, &id) in level.iter().enumerate() {
            let s = tree.span(id);
            if tree.is_atom(id) && (s.start as usize) < off && off <= s.end as usize {
                index = k;
                word_start = s.start as usize;
                break;
            }
            if (s.start as usize) < off {
                index = k + 1;
            }
        }
    }
    Cursor {
        path,
        index,
        word_start,
    }
}

fn head(a: &Analysis, list: SId) -> Option<String> {
    let items = a.tree.items(list);
    let h = *items.first()?;
    a.tree
        .is_atom(h)
        .then(|| a.text[a.tree.span(h).range()].to_ascii_lowercase())
}

fn item_text(a: &Analysis, list: SId, i: usize) -> Option<String> {
    let items = a.tree.items(list);
    let id = *items.get(i)?;
    a.tree
        .is_atom(id)
        .then(|| a.text[a.tree.span(id).range()].to_ascii_lowercase())
}

const CONNECTIVES: &[(&str, &str)] = &[
    ("and", "(and F ...): all hold"),
    ("or", "(or F ...): one holds"),
    ("not", "(not F)"),
    ("imply", "(imply A B)"),
    ("forall", "(forall (?x - type) F)"),
    ("exists", "(exists (?x - type) F)"),
    ("forn", "(forn (N) (?x - type) F): exactly N hold"),
    (
        "forpairs",
        "(forpairs (?a - t1) (?b - t2) F): coverage of pairs",
    ),
    ("fornpairs", "(fornpairs (N) (?a - t1) (?b - t2) F)"),
];

/// Which items of a quantifier are variable declarations (the rest is the count and body).
fn decl_indices(head: &str) -> &'static [usize] {
    match head {
        "forall" | "exists" => &[1],
        "forn" => &[2],
        "forpairs" => &[1, 2],
        "fornpairs" => &[2, 3],
        _ => &[],
    }
}

/// `(?a ?b - t ?c)` as (name, types) pairs.
fn read_decl_list(a: &Analysis, list: SId) -> Vec<(String, Vec<String>)> {
    let words: Vec<String> = a
        .tree
        .items(list)
        .iter()
        .filter(|&&id| a.tree.is_atom(id))
        .map(|&id| a.text[a.tree.span(id).range()].to_ascii_lowercase())
        .collect();
    let mut out = Vec::new();
    let mut pending: Vec<String> = Vec::new();
    let mut i = 0;
    while i < words.len() {
        if words[i] == "-" {
            let t = words.get(i + 1).cloned().into_iter().collect::<Vec<_>>();
            out.extend(pending.drain(..).map(|n| (n, t.clone())));
            i += 2;
        } else {
            pending.push(words[i].clone());
            i += 1;
        }
    }
    out.extend(pending.into_iter().map(|n| (n, Vec::new())));
    out
}

fn item(
    label: &str,
    kind: lsp::CompletionItemKind,
    detail: Option<String>,
    doc: Option<String>,
    range: lsp::Range,
) -> lsp::CompletionItem {
    item_with_text(label, label, kind, detail, doc, range)
}

fn item_with_text(
    label: &str,
    insert: &str,
    kind: lsp::CompletionItemKind,
    detail: Option<String>,
    doc: Option<String>,
    range: lsp::Range,
) -> lsp::CompletionItem {
    lsp::CompletionItem {
        label: label.to_string(),
        kind: Some(kind),
        detail,
        documentation: doc.filter(|d| !d.is_empty()).map(|d| {
            lsp::Documentation::MarkupContent(lsp::MarkupContent {
                kind: lsp::MarkupKind::Markdown,
                value: d,
            })
        }),
        filter_text: Some(label.to_string()),
        text_edit: Some(lsp::CompletionTextEdit::Edit(lsp::TextEdit::new(
            range,
            insert.to_string(),
        ))),
        ..Default::default()
    }
}

pub fn completion(a: &Analysis, domains: &Domains, off: usize) -> Vec<lsp::CompletionItem> {
    let c = cursor(a, off);
    let range = lsp::Range::new(
        a.lines.position(&a.text, c.word_start),
        a.lines.position(&a.text, off),
    );
    let heads: Vec<Option<String>> = c.path.iter().map(|&l| head(a, l)).collect();
    let n = c.path.len();
    let model = a.model(domains);
    let mut out = Vec::new();
    use lsp::CompletionItemKind as K;
    let categories = || -> Vec<lsp::CompletionItem> {
        model
            .map(|m| {
                m.types
                    .keys()
                    .filter(|t| m.is_category(t))
                    .map(|t| item(t, K::CLASS, Some("category".into()), None, range))
                    .collect()
            })
            .unwrap_or_default()
    };
    if n < 2 || heads[0].as_deref() != Some("define") {
        return out;
    }
    let section = heads[1].clone().unwrap_or_default();
    // `(define ... (|`: a section keyword.
    if n == 2 && c.index == 0 {
        let present: Vec<String> = a
            .tree
            .items(c.path[0])
            .iter()
            .filter_map(|&s| a.tree.is_list(s).then(|| head(a, s)).flatten())
            .collect();
        for s in PROBLEM_SECTIONS {
            let kw = format!(":{s}");
            if !present.contains(&kw) || section == kw {
                out.push(item(&kw, K::KEYWORD, Some("section".into()), None, range));
            }
        }
        return out;
    }
    let previous = |i: usize| {
        c.index
            .checked_sub(i)
            .and_then(|k| item_text(a, c.path[n - 1], k))
    };
    match section.as_str() {
        ":domain" if n == 2 && c.index == 1 => {
            for (name, m) in &domains.set.domains {
                out.push(item(name, K::MODULE, Some(m.origin.clone()), None, range));
            }
        }
        ":objects" | ":fixtures" if n == 2 && previous(1).as_deref() == Some("-") => {
            out = categories();
        }
        ":verifier" if (n == 2 && c.index >= 1) || (n == 3 && c.index == 0) => {
            let set: Vec<String> = a
                .problem
                .iter()
                .flat_map(|p| p.verifier.iter().map(|o| p.names[o.key.sym].to_string()))
                .collect();
            for (k, default, meaning) in VERIFIER_OPTIONS {
                if set.iter().any(|s| s == k) {
                    continue;
                }
                let insert = if n == 2 {
                    format!("({k} {default})")
                } else {
                    k.to_string()
                };
                out.push(item_with_text(
                    k,
                    &insert,
                    K::PROPERTY,
                    Some(format!("default {default}")),
                    Some(meaning.to_string()),
                    range,
                ));
            }
        }
        ":regions" if n == 4 && c.index == 0 => {
            for kw in [":target", ":ranges", ":yaw_rotation", ":rgba"] {
                out.push(item(kw, K::KEYWORD, None, None, range));
            }
        }
        ":regions" if n == 4 && c.index == 1 && heads[3].as_deref() == Some(":target") => {
            for d in a.decls.iter().filter(|d| d.kind != EntityKind::Region) {
                out.push(item(&d.name, K::VALUE, d.category.clone(), None, range));
            }
        }
        ":init" | ":goal" | ":constraints" if n >= 3 => {
            out = formula_completion(a, domains, &c, &heads, range, &section);
            if out.is_empty() && previous(1).as_deref() == Some("-") {
                out = categories();
            }
        }
        _ => {}
    }
    out
}

fn formula_completion(
    a: &Analysis,
    domains: &Domains,
    c: &Cursor,
    heads: &[Option<String>],
    range: lsp::Range,
    section: &str,
) -> Vec<lsp::CompletionItem> {
    use lsp::CompletionItemKind as K;
    let n = c.path.len();
    let model = a.model(domains);
    let file = a.domain.as_deref().and_then(|d| domains.file_of(d));
    let mut out = Vec::new();
    // Is the innermost list a quantifier's declaration list?
    let in_decl = n >= 2 && {
        let parent = c.path[n - 2];
        let at = a
            .tree
            .items(parent)
            .iter()
            .position(|&x| x == c.path[n - 1]);
        heads[n - 2]
            .as_deref()
            .is_some_and(|h| at.is_some_and(|i| decl_indices(h).contains(&i)))
    };
    if in_decl {
        return out;
    }
    // Variables in scope: those of the quantifiers around the cursor whose body holds it.
    let mut vars: Vec<(String, Vec<String>)> = Vec::new();
    for (k, h) in heads.iter().enumerate().take(n.saturating_sub(1)) {
        let Some(h) = h.as_deref() else { continue };
        let items = a.tree.items(c.path[k]);
        let child = items.iter().position(|&x| x == c.path[k + 1]);
        let decls = decl_indices(h);
        if child.is_some_and(|i| decls.iter().all(|&d| i > d)) {
            for &d in decls {
                if let Some(&l) = items.get(d) {
                    vars.extend(read_decl_list(a, l));
                }
            }
        }
    }
    if c.index == 0 {
        if let Some(m) = model {
            for (name, sig) in &m.predicates {
                let info = file.and_then(|f| f.predicates.get(name));
                let detail = info.map(|i| {
                    if i.derived {
                        let params: Vec<&str> =
                            sig.params.iter().map(|p| p.name.as_str()).collect();
                        format!("(derived) ({name} {})", params.join(" "))
                    } else {
                        i.decl.clone()
                    }
                });
                out.push(item(
                    name,
                    K::FUNCTION,
                    detail,
                    info.map(|i| i.doc.clone()),
                    range,
                ));
            }
        }
        for (kw, doc) in CONNECTIVES {
            out.push(item(kw, K::KEYWORD, Some(doc.to_string()), None, range));
        }
        if section == ":constraints" {
            for (op, t) in TemporalOp::ALL {
                let (b, f) = t.shape();
                out.push(item(
                    op,
                    K::KEYWORD,
                    Some(format!(
                        "trajectory operator: {b} time bound(s), {f} formula(s)"
                    )),
                    None,
                    range,
                ));
            }
        }
        return out;
    }
    // An argument of a predicate.
    let Some(pred) = heads[n - 1].as_deref() else {
        return out;
    };
    let Some(m) = model else { return out };
    let Some(sig) = m.predicates.get(pred) else {
        return out;
    };
    let Some(param) = sig.params.get(c.index - 1) else {
        return out;
    };
    let accepts = |d: &Decl| match &param.types {
        None => true,
        Some(alts) => alts.iter().any(|t| d.has_type(t)),
    };
    let want = param
        .types
        .as_ref()
        .map(|v| v.join(" or "))
        .unwrap_or_else(|| "any entity".into());
    for (name, types) in vars.iter().rev() {
        let inst: Vec<&Decl> = instances(a, types).collect();
        if !inst.is_empty() && inst.iter().all(|d| accepts(d)) {
            let mut it = item(
                name,
                K::VARIABLE,
                Some(format!("variable - {}", types.join(" "))),
                None,
                range,
            );
            it.sort_text = Some(format!("0{name}"));
            out.push(it);
        }
    }
    let mut seen = std::collections::HashSet::new();
    for d in a.decls.iter().filter(|d| accepts(d)) {
        if !seen.insert(d.name.clone()) {
            continue;
        }
        let detail = match (&d.category, &d.region) {
            (Some(cat), _) => format!("{} - {cat}", kind_name(d.kind)),
            (None, Some(r)) => format!("region on {}", r.target),
            _ => kind_name(d.kind).to_string(),
        };
        let kind = if d.kind == EntityKind::Region {
            K::FIELD
        } else {
            K::VALUE
        };
        let mut it = item(
            &d.name,
            kind,
            Some(detail),
            Some(format!("argument `{}`: {want}", param.name)),
            range,
        );
        it.sort_text = Some(format!("1{}", d.name));
        out.push(it);
    }
    if let Some(ty) = param.types.as_deref().and_then(|t| symbol_type(m, t)) {
        // Symbols used elsewhere in the file, and the domain's constants of the type.
        let mut names: Vec<String> = a
            .occs
            .iter()
            .filter_map(|o| match &o.target {
                Target::Symbol { name, ty: t } if *t == ty => Some(name.clone()),
                _ => None,
            })
            .chain(
                m.constants
                    .iter()
                    .filter(|(_, t)| m.ancestors_of(t).contains(&ty))
                    .map(|(n, _)| n.clone()),
            )
            .collect();
        names.sort();
        names.dedup();
        for s in names {
            out.push(item(
                &s,
                K::ENUM_MEMBER,
                Some(format!("symbol - {ty}")),
                None,
                range,
            ));
        }
    }
    out
}

pub fn formatting(a: &Analysis) -> Option<Vec<lsp::TextEdit>> {
    let formatted = evwm_compiler::fmt::format(&a.text).ok()?;
    if formatted == a.text {
        return Some(Vec::new());
    }
    let end = a.lines.position(&a.text, a.text.len());
    Some(vec![lsp::TextEdit::new(
        lsp::Range::new(lsp::Position::new(0, 0), end),
        formatted,
    )])
}

#[allow(deprecated)] // `DocumentSymbol::deprecated` must be written out
fn symbol(
    a: &Analysis,
    name: String,
    detail: Option<String>,
    kind: lsp::SymbolKind,
    range: Span,
    selection: Span,
    children: Vec<lsp::DocumentSymbol>,
) -> lsp::DocumentSymbol {
    lsp::DocumentSymbol {
        name,
        detail,
        kind,
        tags: None,
        deprecated: None,
        range: a.lines.range(&a.text, range),
        selection_range: a.lines.range(&a.text, selection),
        children: (!children.is_empty()).then_some(children),
    }
}

/// The problem, its sections, and in them the objects, fixtures, regions and verifier options.
pub fn document_symbols(a: &Analysis) -> Vec<lsp::DocumentSymbol> {
    let tree = &a.tree;
    let mut out = Vec::new();
    for root in tree.root_items() {
        if head(a, root).as_deref() != Some("define") {
            continue;
        }
        let items = tree.items(root);
        let mut sections = Vec::new();
        for &s in items.iter().skip(1) {
            let Some(h) = head(a, s).filter(|h| h.starts_with(':')) else {
                continue;
            };
            let span = tree.span(s);
            let inside = |x: Span| span.start <= x.start && x.end <= span.end;
            let head_span = tree.span(tree.items(s)[0]);
            let mut kids = Vec::new();
            for d in a.decls.iter().filter(|d| inside(d.span)) {
                let (kind, detail, range) = match (&d.category, &d.region) {
                    (_, Some(r)) => (
                        lsp::SymbolKind::STRUCT,
                        Some(format!("on {}", r.target)),
                        r.span,
                    ),
                    (c, None) => (
                        if d.kind == EntityKind::Fixture {
                            lsp::SymbolKind::CONSTANT
                        } else {
                            lsp::SymbolKind::OBJECT
                        },
                        c.clone(),
                        d.span,
                    ),
                };
                kids.push(symbol(
                    a,
                    d.name.clone(),
                    detail,
                    kind,
                    range,
                    d.span,
                    vec![],
                ));
            }
            if let Some(p) = &a.problem {
                for o in p.verifier.iter().filter(|o| inside(o.span)) {
                    kids.push(symbol(
                        a,
                        p.names[o.key.sym].to_string(),
                        Some(o.value.to_string()),
                        lsp::SymbolKind::PROPERTY,
                        o.span,
                        o.key.span,
                        vec![],
                    ));
                }
            }
            sections.push(symbol(
                a,
                h,
                None,
                lsp::SymbolKind::NAMESPACE,
                span,
                head_span,
                kids,
            ));
        }
        // `(problem NAME)` / `(domain NAME)`
        let (name, sel) = items
            .get(1)
            .filter(|&&x| tree.is_list(x))
            .and_then(|&x| {
                let kw = head(a, x)?;
                let n = item_text(a, x, 1).unwrap_or_default();
                Some((format!("{kw} {n}"), tree.span(x)))
            })
            .unwrap_or_else(|| ("define".to_string(), tree.span(root)));
        out.push(symbol(
            a,
            name,
            None,
            lsp::SymbolKind::MODULE,
            tree.span(root),
            sel,
            sections,
        ));
    }
    out
}
