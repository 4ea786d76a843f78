//! The domains problems are checked against, as `evwm compile` builds them, and where their
//! source text lives for the editor.
//!
//! The set is the stdlib's domains plus the extra domain files (`evwm lsp --domain FILE`,
//! `initializationOptions.domains`, the `evwm.domains` setting), added in that order with
//! [`DomainSet::add_source`], so an extra file replaces a stdlib domain of the same name exactly
//! as `evwm compile --domain FILE` does.
//!
//! Each domain source has a URI, so that go-to-definition can land on a predicate's line. Extra
//! files are `file://` URIs of their paths. The stdlib's sources are compiled into the binary, so
//! they have no path; by default ([`StdlibUris::File`]) they are written once to a cache
//! directory and addressed by `file://` URIs, which every client opens without help. With
//! [`StdlibUris::Virtual`] they are `evwm-stdlib:///NAME.bddl` URIs instead, whose text a
//! client fetches with the `evwm/domainSource` request (the VS Code extension registers a
//! content provider for the scheme).

use crate::line_index::LineIndex;
use evwm_compiler::ast;
use evwm_compiler::domain::DomainReport;
use evwm_compiler::syntax::{self, SId, SKind, SyntaxTree};
use evwm_compiler::{DomainSet, Span};
use std::collections::HashMap;

/// How stdlib domain sources are addressed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StdlibUris {
    /// Written to `$XDG_CACHE_HOME/evwm/stdlib-VERSION-HASH/` (or the temp directory) and
    /// addressed by `file://` URIs.
    #[default]
    File,
    /// `evwm-stdlib:///NAME.bddl`; the text is served by the `evwm/domainSource` request.
    Virtual,
}

pub const STDLIB_SCHEME: &str = "evwm-stdlib";

/// One predicate of a domain file, as the editor shows it.
#[derive(Clone, Debug)]
pub struct PredicateInfo {
    /// The declaration as written (`(on ?a - ... ?b - ...)`, or the whole `(:derived ...)`).
    pub decl: String,
    /// The comment lines that document it, without the `;`.
    pub doc: String,
    /// The predicate's name in the domain source.
    pub span: Span,
    pub derived: bool,
}

/// One domain source file.
#[derive(Clone, Debug)]
pub struct DomainFile {
    /// As `evwm compile` names it (`<stdlib>/robosuite.bddl`, or the path given).
    pub origin: String,
    pub uri: String,
    pub text: String,
    pub lines: LineIndex,
    /// The domain's name, when the file reads as a domain.
    pub name: Option<String>,
    pub name_span: Span,
    pub predicates: HashMap<String, PredicateInfo>,
    /// First declaration of each type under `:types`.
    pub types: HashMap<String, Span>,
    pub stdlib: bool,
}

/// The domain set and the files it came from.
pub struct Domains {
    pub set: DomainSet,
    pub files: Vec<DomainFile>,
    /// What compiling each extra file reported (published to that file's URI).
    pub reports: Vec<(String, DomainReport)>,
}

impl Domains {
    /// The stdlib plus `extra` (origin, text, URI) in order; `stdlib_uris` from
    /// [`stdlib_uris`].
    pub fn build(extra: &[(String, String, String)], stdlib_uris: &[String]) -> Domains {
        let (mut set, _) = evwm_stdlib::domain_set();
        let mut files: Vec<DomainFile> = evwm_stdlib::DOMAINS
            .iter()
            .zip(stdlib_uris)
            .map(|((_, origin, src), uri)| DomainFile::new(origin, uri, src, true))
            .collect();
        let mut reports = Vec::new();
        for (origin, text, uri) in extra {
            let report = set.add_source(origin, text);
            files.push(DomainFile::new(origin, uri, text, false));
            reports.push((uri.clone(), report));
        }
        Domains {
            set,
            files,
            reports,
        }
    }

    /// The file the domain `name` of the set came from.
    pub fn file_of(&self, name: &str) -> Option<&DomainFile> {
        let model = self.set.get(name)?;
        self.files.iter().rev().find(|f| f.origin == model.origin)
    }

    pub fn file_by_uri(&self, uri: &str) -> Option<&DomainFile> {
        self.files.iter().rev().find(|f| f.uri == uri)
    }
}

impl DomainFile {
    pub fn new(origin: &str, uri: &str, text: &str, stdlib: bool) -> DomainFile {
        let mut diags = Vec::new();
        let tree = syntax::parse(text, &mut diags);
        let file = ast::read_file(&tree, text, &mut diags);
        let mut out = DomainFile {
            origin: origin.to_string(),
            uri: uri.to_string(),
            text: text.to_string(),
            lines: LineIndex::new(text),
            name: None,
            name_span: Span::default(),
            predicates: HashMap::new(),
            types: HashMap::new(),
            stdlib,
        };
        let Some(ast::File::Domain(d)) = file else {
            return out;
        };
        let names = &d.names;
        if let Some(n) = &d.name {
            out.name = Some(names[n.sym].to_string());
            out.name_span = n.span;
        }
        for t in &d.types {
            out.types
                .entry(names[t.name.sym].to_string())
                .or_insert(t.name.span);
        }
        let sigs = d
            .predicates
            .iter()
            .map(|p| (p, false))
            .chain(d.derived.iter().map(|dd| (&dd.sig, true)));
        for (sig, derived) in sigs {
            // The list that declares it: the signature, or for a derived predicate the whole
            // `(:derived ...)` item.
            let Some((decl, parent)) = declaring_list(&tree, sig.name.span, derived) else {
                continue;
            };
            let decl_text = text[tree.span(decl).range()].to_string();
            let doc = doc_comment(&tree, text, decl, parent, !derived);
            out.predicates
                .entry(names[sig.name.sym].to_string())
                .or_insert(PredicateInfo {
                    decl: decl_text,
                    doc,
                    span: sig.name.span,
                    derived,
                });
        }
        out
    }

    /// 1-based line of a span, for messages.
    pub fn line_of(&self, span: Span) -> u32 {
        self.lines.position(&self.text, span.start as usize).line + 1
    }
}

/// The path from a root to the innermost list holding `span`.
fn path_to(tree: &SyntaxTree, span: Span) -> Vec<SId> {
    let mut path = Vec::new();
    let mut level: Vec<SId> = tree.roots.clone();
    'down: loop {
        for id in level {
            let s = tree.span(id);
            if let SKind::List { children, .. } = &tree.node(id).kind {
                if s.start <= span.start && span.end <= s.end {
                    path.push(id);
                    level = children.clone();
                    continue 'down;
                }
            }
        }
        return path;
    }
}

/// For a predicate name, the list that declares it and that list's parent.
fn declaring_list(tree: &SyntaxTree, name: Span, derived: bool) -> Option<(SId, SId)> {
    let path = path_to(tree, name);
    // `(define (:predicates (NAME ...)))`: the signature is the innermost list, its parent the
    // section. `(define (:derived (NAME ...) BODY))`: the declaration is the `:derived` list.
    let n = path.len();
    if derived {
        (n >= 3).then(|| (path[n - 2], path[n - 3]))
    } else {
        (n >= 2).then(|| (path[n - 1], path[n - 2]))
    }
}

/// Comments on the lines just above `decl` inside `parent` (and one after it on its line).
/// With `group`, a predicate with none takes the nearest comment block above it in the section
/// (the heading of its group, e.g. `; LIBERO's check_success predicates.`).
fn doc_comment(tree: &SyntaxTree, text: &str, decl: SId, parent: SId, group: bool) -> String {
    let SKind::List { children, .. } = &tree.node(parent).kind else {
        return String::new();
    };
    let Some(at) = children.iter().position(|&c| c == decl) else {
        return String::new();
    };
    let is_comment = |c: SId| matches!(tree.node(c).kind, SKind::Comment);
    let comment_text = |c: SId| {
        text[tree.span(c).range()]
            .trim_start_matches(';')
            .trim()
            .to_string()
    };
    let mut lines = Vec::new();
    let mut i = at;
    while i > 0 {
        let c = children[i - 1];
        if is_comment(c) {
            lines.push(comment_text(c));
        } else if lines.is_empty() && group {
            // Not documented by a comment of its own: look further up.
        } else {
            break;
        }
        i -= 1;
    }
    lines.reverse();
    // A comment after the declaration on the same line.
    if let Some(&next) = children.get(at + 1) {
        let gap = &text[tree.span(decl).end as usize..tree.span(next).start as usize];
        if is_comment(next) && !gap.contains('\n') {
            lines.push(comment_text(next));
        }
    }
    lines.join("\n")
}

/// The URI of each stdlib domain, in [`evwm_stdlib::DOMAINS`] order. `File` falls back to
/// virtual URIs when the cache directory cannot be written.
pub fn stdlib_uris(mode: StdlibUris) -> Vec<String> {
    let dir = match mode {
        StdlibUris::File => stdlib_dir(),
        StdlibUris::Virtual => None,
    };
    evwm_stdlib::DOMAINS
        .iter()
        .map(|(name, _, _)| match &dir {
            Some(d) => file_uri(&d.join(format!("{name}.bddl"))),
            None => format!("{STDLIB_SCHEME}:///{name}.bddl"),
        })
        .collect()
}

/// `file://` URI of a path (made absolute), percent-encoding what a URI path cannot hold.
pub fn file_uri(path: &std::path::Path) -> String {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    let abs = abs.canonicalize().unwrap_or(abs);
    let mut s = String::from("file://");
    for b in abs.to_string_lossy().bytes() {
        if b.is_ascii_alphanumeric() || b"/-._~".contains(&b) {
            s.push(b as char);
        } else {
            s.push_str(&format!("%{b:02X}"));
        }
    }
    s
}

/// The path of a `file://` URI, percent-decoded; `None` for other schemes.
pub fn uri_path(uri: &str) -> Option<std::path::PathBuf> {
    let rest = uri.strip_prefix("file://")?;
    // `file://host/path`: only the empty host (or localhost) is local.
    let rest = rest.strip_prefix("localhost").unwrap_or(rest);
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let Ok(v) = u8::from_str_radix(&rest[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    Some(std::path::PathBuf::from(
        String::from_utf8_lossy(&out).into_owned(),
    ))
}

/// Write the stdlib sources to a cache directory named by the crate version and a hash of the
/// sources (so a changed stdlib gets a new directory); `None` when nothing can be written.
fn stdlib_dir() -> Option<std::path::PathBuf> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for (_, _, src) in evwm_stdlib::DOMAINS {
        for b in src.bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::Path::new(&h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    let dir = base
        .join("evwm")
        .join(format!("stdlib-{}-{h:016x}", env!("CARGO_PKG_VERSION")));
    std::fs::create_dir_all(&dir).ok()?;
    for (name, _, src) in evwm_stdlib::DOMAINS {
        let path = dir.join(format!("{name}.bddl"));
        if std::fs::read_to_string(&path).ok().as_deref() != Some(*src) {
            let _ = std::fs::remove_file(&path);
            std::fs::write(&path, src).ok()?;
            // Read-only: editing the copy would not change the stdlib the server uses.
            if let Ok(meta) = std::fs::metadata(&path) {
                let mut perm = meta.permissions();
                perm.set_readonly(true);
                let _ = std::fs::set_permissions(&path, perm);
            }
        }
    }
    Some(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stdlib_docs_and_spans() {
        let d = Domains::build(&[], &stdlib_uris(StdlibUris::Virtual));
        let f = d.file_of("robosuite").unwrap();
        assert_eq!(f.uri, "evwm-stdlib:///robosuite.bddl");
        let on = &f.predicates["on"];
        assert!(on.decl.starts_with("(on ?a"), "{}", on.decl);
        assert_eq!(on.doc, "LIBERO's check_success predicates.");
        assert_eq!(&f.text[on.span.range()], "on");
        assert_eq!(f.predicates["moved"].doc, "evwm's event predicates.");
        assert!(f.types.contains_key("wooden_cabinet"));
    }

    #[test]
    fn uris_round_trip() {
        let p = std::path::Path::new("/tmp/a b/ü.bddl");
        let u = file_uri(p);
        assert_eq!(u, "file:///tmp/a%20b/%C3%BC.bddl");
        assert_eq!(uri_path(&u).unwrap(), p);
    }
}
