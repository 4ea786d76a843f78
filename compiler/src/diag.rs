//! Diagnostics: severity, a stable code, a message, labelled spans, help and notes.
//!
//! Diagnostics are plain data produced by every stage. [`Diagnostic::render`] turns one into
//! rustc-style text (`error[E0303]: ...`, `--> file:line:col`, the source line with a caret
//! label, `= help: ...`) using `annotate-snippets`, the renderer rustc itself uses. Rendering is
//! pure: it returns a `String`; only the binary writes it anywhere.

use crate::span::Span;
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
    /// A lint: the file is fine, but it may not mean what it seems to.
    Note,
}

impl Severity {
    pub fn name(self) -> &'static str {
        match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
            Severity::Note => "note",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Label {
    pub span: Span,
    pub message: String,
    /// The primary label carries the diagnostic's location; secondary labels add context.
    pub primary: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Diagnostic {
    pub severity: Severity,
    /// Stable code, e.g. `E0303`. The catalogue is in `docs/DIAGNOSTICS.md`.
    pub code: &'static str,
    pub message: String,
    pub labels: Vec<Label>,
    pub help: Option<String>,
    pub notes: Vec<String>,
}

impl Diagnostic {
    pub fn error(
        code: &'static str,
        message: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) -> Self {
        Self::new(Severity::Error, code, message, span, label)
    }
    pub fn note(
        code: &'static str,
        message: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) -> Self {
        Self::new(Severity::Note, code, message, span, label)
    }
    pub fn warning(
        code: &'static str,
        message: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) -> Self {
        Self::new(Severity::Warning, code, message, span, label)
    }
    fn new(
        severity: Severity,
        code: &'static str,
        message: impl Into<String>,
        span: Span,
        label: impl Into<String>,
    ) -> Self {
        Diagnostic {
            severity,
            code,
            message: message.into(),
            labels: vec![Label {
                span,
                message: label.into(),
                primary: true,
            }],
            help: None,
            notes: Vec::new(),
        }
    }
    pub fn with_help(mut self, help: impl Into<String>) -> Self {
        self.help = Some(help.into());
        self
    }
    pub fn with_note(mut self, note: impl Into<String>) -> Self {
        self.notes.push(note.into());
        self
    }
    pub fn with_secondary(mut self, span: Span, label: impl Into<String>) -> Self {
        self.labels.push(Label {
            span,
            message: label.into(),
            primary: false,
        });
        self
    }
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
    /// The primary span (every diagnostic has one).
    pub fn span(&self) -> Span {
        self.labels
            .iter()
            .find(|l| l.primary)
            .map(|l| l.span)
            .unwrap_or_default()
    }

    /// 1-based line and column of the primary span in `text`.
    pub fn line_col(&self, text: &str) -> (usize, usize) {
        crate::span::line_col(text, self.span().start as usize)
    }

    /// Render in rustc style. `origin` is the file name shown after `-->`.
    pub fn render(&self, origin: &str, text: &str, color: bool) -> String {
        use annotate_snippets::{Level, Renderer, Snippet};
        let level = match self.severity {
            Severity::Error => Level::Error,
            Severity::Warning => Level::Warning,
            Severity::Note => Level::Note,
        };
        // Hand the renderer only the lines the labels cover: rendering cost then depends on
        // the excerpt, not on the file.
        let clamp = |s: Span| {
            let mut a = (s.start as usize).min(text.len());
            let mut b = (s.end as usize).min(text.len()).max(a);
            while !text.is_char_boundary(a) {
                a -= 1;
            }
            while !text.is_char_boundary(b) {
                b += 1;
            }
            a..b
        };
        let lo = self
            .labels
            .iter()
            .map(|l| clamp(l.span).start)
            .min()
            .unwrap_or(0);
        let hi = self
            .labels
            .iter()
            .map(|l| clamp(l.span).end)
            .max()
            .unwrap_or(0);
        let win_start = text[..lo].rfind('\n').map(|i| i + 1).unwrap_or(0);
        let win_end = text[hi..].find('\n').map(|i| hi + i).unwrap_or(text.len());
        if win_end - win_start > MAX_EXCERPT {
            return self.render_compact(origin, text);
        }
        // Tabs become single spaces (same byte length, so spans stay valid): the renderer
        // expands tabs itself and its margin arithmetic overflows on some tab-indented lines.
        let excerpt = text[win_start..win_end].replace('\t', " ");
        let excerpt = excerpt.as_str();
        let first_line = text[..win_start].bytes().filter(|&b| b == b'\n').count() + 1;
        let mut labels: Vec<&Label> = self.labels.iter().collect();
        labels.sort_by_key(|l| (l.span.start, !l.primary));
        let mut snippet = Snippet::source(excerpt)
            .line_start(first_line)
            .origin(origin)
            .fold(true);
        for l in &labels {
            let lvl = if l.primary { level } else { Level::Info };
            let r = clamp(l.span);
            snippet = snippet.annotation(
                lvl.span(r.start - win_start..r.end - win_start)
                    .label(&l.message),
            );
        }
        let mut msg = level.title(&self.message).id(self.code).snippet(snippet);
        for n in &self.notes {
            msg = msg.footer(Level::Note.title(n));
        }
        if let Some(h) = &self.help {
            msg = msg.footer(Level::Help.title(h));
        }
        let renderer = if color {
            Renderer::styled()
        } else {
            Renderer::plain()
        };
        let rendered = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            renderer.render(msg).to_string()
        }));
        match rendered {
            Ok(s) => s,
            // The renderer is a library: never let a bug in it take the process down.
            Err(_) => {
                let (line, col) = self.line_col(text);
                let sev = self.severity.name();
                format!(
                    "{sev}[{}]: {}\n  --> {origin}:{line}:{col}",
                    self.code, self.message
                )
            }
        }
    }
}

/// Longest excerpt (bytes) handed to the renderer; longer ones are cropped around the primary
/// label by [`Diagnostic::render_compact`].
const MAX_EXCERPT: usize = 4096;

impl Diagnostic {
    /// A plain rendering that crops the source line to a window around the primary label, for
    /// labels on very long lines (minified or generated files).
    pub fn render_compact(&self, origin: &str, text: &str) -> String {
        let (line, col) = self.line_col(text);
        let sev = self.severity.name();
        let p = self.span();
        let mut a = (p.start as usize).min(text.len());
        while !text.is_char_boundary(a) {
            a -= 1;
        }
        let line_start = text[..a].rfind('\n').map(|i| i + 1).unwrap_or(0);
        let mut from = a.saturating_sub(60).max(line_start);
        while !text.is_char_boundary(from) {
            from += 1;
        }
        let mut to = (a + 60).min(text.len());
        while !text.is_char_boundary(to) {
            to += 1;
        }
        let excerpt: String = text[from..to].chars().take_while(|&c| c != '\n').collect();
        let lead = if from > line_start { "..." } else { "" };
        let caret_at = lead.len() + text[from..a].chars().count();
        let width = (p.end.saturating_sub(p.start) as usize).clamp(
            1,
            excerpt
                .chars()
                .count()
                .saturating_sub(caret_at - lead.len())
                .max(1),
        );
        let num = line.to_string();
        let pad = " ".repeat(num.len());
        let label = self
            .labels
            .iter()
            .find(|l| l.primary)
            .map(|l| l.message.as_str())
            .unwrap_or("");
        let mut out = format!("{sev}[{}]: {}\n{pad}--> {origin}:{line}:{col}\n{pad} |\n{num} | {lead}{excerpt}...\n{pad} | {}{} {label}\n", self.code, self.message, " ".repeat(caret_at), "^".repeat(width));
        for n in &self.notes {
            out.push_str(&format!("{pad} = note: {n}\n"));
        }
        if let Some(h) = &self.help {
            out.push_str(&format!("{pad} = help: {h}\n"));
        }
        out
    }
}

/// Suggest the closest of `candidates` to `name` ("did you mean ...?"), if one is close enough.
pub fn suggest<'a>(name: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let mut best: Option<(f64, &str)> = None;
    for c in candidates {
        let score = strsim::jaro_winkler(name, c);
        if score > 0.85 && best.is_none_or(|(b, _)| score > b) {
            best = Some((score, c));
        }
    }
    best.map(|(_, c)| c)
}

/// Most diagnostics reported for one file; the rest are counted in a final E0001.
pub const MAX_DIAGNOSTICS: usize = 100;

/// Sort by position, drop exact duplicates and cap the count at [`MAX_DIAGNOSTICS`].
pub fn sort_diagnostics(diags: &mut Vec<Diagnostic>) {
    diags.sort_by(|a, b| {
        (a.span().start, a.code, &a.message).cmp(&(b.span().start, b.code, &b.message))
    });
    diags.dedup();
    if diags.len() > MAX_DIAGNOSTICS {
        let rest = diags.len() - MAX_DIAGNOSTICS;
        let span = diags[MAX_DIAGNOSTICS].span();
        diags.truncate(MAX_DIAGNOSTICS);
        diags.push(Diagnostic::error(
            "E0001",
            format!("too many diagnostics: {rest} more not shown"),
            span,
            "the next one is here",
        ));
    }
}
