//! evwm's compiler: BDDL task specs (LIBERO and BEHAVIOR dialects, plus evwm's extensions) to a
//! typed predicate graph.
//!
//! The compiler is pure: text in, graph and diagnostics out. It reads no files, prints nothing
//! and knows no physics; domains are handed to it as source text through a [`DomainSet`].
//!
//! Stages, each with its own types:
//! 1. [`syntax`]: bytes to an S-expression tree with byte spans (never panics, never recurses).
//! 2. [`ast`]: the tree read as a problem or domain, section by section.
//! 3. [`resolve`]: names resolved, atoms type-checked, quantifiers grounded, nodes hash-consed
//!    into a [`Graph`].
//!
//! [`fmt`] prints the canonical form of a file; [`emit`] renders a graph as a summary, JSON or
//! DOT.

pub mod arena;
pub mod ast;
pub mod diag;
pub mod domain;
pub mod emit;
pub mod fmt;
pub mod graph;
pub mod intern;
pub mod lower;
pub mod resolve;
pub mod span;
pub mod syntax;

pub use diag::{Diagnostic, Severity};
pub use domain::DomainSet;
pub use graph::Graph;
pub use span::Span;

/// The result of compiling one problem.
#[derive(Debug)]
pub struct Compiled {
    /// Present when the file has no errors (warnings allowed).
    pub graph: Option<Graph>,
    /// Every diagnostic, sorted by position.
    pub diagnostics: Vec<Diagnostic>,
}

impl Compiled {
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(|d| d.is_error())
    }
}

/// Compile one problem against `domains`.
pub fn compile(text: &str, domains: &DomainSet) -> Compiled {
    compile_with(text, domains, true)
}

/// The diagnostics [`compile`] reports for `text` (the same list, in the same order), without
/// building the graph where building it cannot add one: what `evwm compile --format none`
/// prints. The returned `graph` is always `None`.
pub fn check(text: &str, domains: &DomainSet) -> Compiled {
    compile_with(text, domains, false)
}

fn compile_with(text: &str, domains: &DomainSet, build: bool) -> Compiled {
    let mut diags = Vec::new();
    let tree = syntax::parse(text, &mut diags);
    let file = ast::read_file(&tree, text, &mut diags);
    let graph = match file {
        Some(ast::File::Problem(p)) => resolve::resolve_with(&p, domains, &mut diags, build),
        Some(ast::File::Domain(d)) => {
            diags.push(
                Diagnostic::error(
                    "E0201",
                    "expected a problem, found a domain",
                    d.span,
                    "this defines a domain",
                )
                .with_help("pass domain files with `--domain FILE`"),
            );
            None
        }
        None => None,
    };
    sort_diagnostics(&mut diags);
    let graph = if !build || diags.iter().any(|d| d.is_error()) {
        None
    } else {
        graph
    };
    Compiled {
        graph,
        diagnostics: diags,
    }
}

/// Turn raw bytes into text. Invalid UTF-8 is replaced (so the rest of the file can still be
/// checked) and reported at the first bad byte.
pub fn decode(bytes: &[u8]) -> (String, Option<Diagnostic>) {
    match std::str::from_utf8(bytes) {
        Ok(s) => (s.to_string(), None),
        Err(e) => {
            let at = e.valid_up_to();
            let text = String::from_utf8_lossy(bytes).into_owned();
            let d = Diagnostic::error(
                "E0103",
                "the file is not valid UTF-8",
                Span::new(at, at + 1),
                format!("invalid byte 0x{:02x}", bytes[at]),
            )
            .with_note("invalid bytes are read as U+FFFD; task files are UTF-8 text");
            (text, Some(d))
        }
    }
}

pub use diag::{sort_diagnostics, MAX_DIAGNOSTICS};
