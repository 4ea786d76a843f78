//! Diagnostics: severity, a stable code, a message, labelled spans, help and notes.
//!
//! Diagnostics are plain data produced by every stage. [`Diagnostic::render`] turns one into
//! rustc-style text (`error[E0303]: ...`, `--> file:line:col`, the source line with a caret
//! label, `= help: ...`) using `annotate-snippets`, the renderer rustc itself uses. Rendering is
//! pure: it returns a `String`; only the binary writes it anywhere.

use crate::span::{LineIndex, Span};
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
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
        LineIndex::new(text).line_col(text, self.span().start as usize)
    }

    /// Render in rustc style. `origin` is the file name shown after `-->`.
    pub fn render(&self, origin: &str, text: &str, color: bool) -> String {
        use annotate_snippets::{Level, Renderer, Snippet};
        let level = match self.severity {
            Severity::Error => Level::Error,
            Severity::Warning => Level::Warning,
        };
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
        let mut labels: Vec<&Label> = self.labels.iter().collect();
        labels.sort_by_key(|l| (l.span.start, !l.primary));
        let mut snippet = Snippet::source(text)
            .line_start(1)
            .origin(origin)
            .fold(true);
        for l in &labels {
            let lvl = if l.primary { level } else { Level::Info };
            snippet = snippet.annotation(lvl.span(clamp(l.span)).label(&l.message));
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
                let sev = if self.is_error() { "error" } else { "warning" };
                format!(
                    "{sev}[{}]: {}\n  --> {origin}:{line}:{col}",
                    self.code, self.message
                )
            }
        }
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
