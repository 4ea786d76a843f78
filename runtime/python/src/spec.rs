//! `evwm.compile`, `Spec` and the structured diagnostics of `evwm.SpecError`.

use crate::convert::json_to_py;
use crate::verifier::Verifier;
use crate::SpecError;
use evwm_compiler::{Diagnostic as Diag, DomainSet, Graph};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyString};
use std::sync::Arc;

/// One diagnostic of the compiler: a stable code, a severity, the message and where it points.
///
/// ``line`` and ``column`` are 1-based (columns count characters); ``offset`` and
/// ``end_offset`` are byte offsets into the file. ``rendered`` is the rustc-style text that
/// ``evwm compile`` prints.
#[pyclass(frozen, module = "evwm", get_all)]
#[derive(Clone)]
pub struct Diagnostic {
    /// The stable code, e.g. ``"E0303"`` (``docs/DIAGNOSTICS.md``).
    pub code: String,
    /// ``"error"``, ``"warning"`` or ``"note"``.
    pub severity: String,
    pub message: String,
    /// The file the diagnostic is in (the path given, or ``"<string>"``).
    pub file: String,
    pub line: usize,
    pub column: usize,
    pub end_line: usize,
    pub end_column: usize,
    pub offset: usize,
    pub end_offset: usize,
    /// The primary label's text (what the caret says).
    pub label: String,
    pub help: Option<String>,
    pub notes: Vec<String>,
    pub rendered: String,
}

#[pymethods]
impl Diagnostic {
    fn __repr__(&self) -> String {
        format!(
            "<Diagnostic {}[{}] {}:{}:{}: {}>",
            self.severity, self.code, self.file, self.line, self.column, self.message
        )
    }
    fn __str__(&self) -> String {
        self.rendered.clone()
    }
}

impl Diagnostic {
    pub fn new(d: &Diag, origin: &str, text: &str) -> Diagnostic {
        let span = d.span();
        let (line, column) = evwm_compiler::span::line_col(text, span.start as usize);
        let (end_line, end_column) = evwm_compiler::span::line_col(text, span.end as usize);
        Diagnostic {
            code: d.code.to_string(),
            severity: d.severity.name().to_string(),
            message: d.message.clone(),
            file: origin.to_string(),
            line,
            column,
            end_line,
            end_column,
            offset: span.start as usize,
            end_offset: span.end as usize,
            label: d
                .labels
                .iter()
                .find(|l| l.primary)
                .map(|l| l.message.clone())
                .unwrap_or_default(),
            help: d.help.clone(),
            notes: d.notes.clone(),
            rendered: d.render(origin, text, false),
        }
    }
}

/// `evwm.SpecError` with its message (every diagnostic rendered) and `diagnostics`.
pub fn spec_error(py: Python<'_>, diags: Vec<Diagnostic>, summary: &str) -> PyErr {
    let mut msg = String::new();
    for d in &diags {
        msg.push_str(&d.rendered);
        msg.push_str("\n\n");
    }
    msg.push_str(summary);
    let err = SpecError::new_err(msg);
    let v = err.value(py);
    let _ = v.setattr("diagnostics", diags);
    err
}

/// Where a spec or domain comes from: the text and the name diagnostics use.
pub struct Source {
    pub origin: String,
    pub text: String,
    pub decode_error: Option<Diag>,
}

/// `text_or_path`: a `str` holding `(` is source text, any other `str` or an `os.PathLike` is a
/// path, `bytes` are source text.
pub fn read_source(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Source> {
    let py = obj.py();
    let from_bytes = |bytes: &[u8], origin: String| {
        let (text, decode_error) = evwm_compiler::decode(bytes);
        Source {
            origin,
            text,
            decode_error,
        }
    };
    if let Ok(b) = obj.cast::<PyBytes>() {
        return Ok(from_bytes(b.as_bytes(), "<string>".into()));
    }
    let path = if let Ok(s) = obj.cast::<PyString>() {
        let s = s.to_cow()?;
        if s.contains('(') {
            return Ok(Source {
                origin: "<string>".into(),
                text: s.into_owned(),
                decode_error: None,
            });
        }
        std::path::PathBuf::from(s.as_ref())
    } else if obj.hasattr("__fspath__")? {
        let p = py.import("os")?.call_method1("fspath", (obj,))?;
        match p.extract::<String>() {
            Ok(s) => std::path::PathBuf::from(s),
            Err(_) => {
                return Err(PyTypeError::new_err(format!(
                    "{what}: bytes paths are not supported"
                )))
            }
        }
    } else {
        return Err(PyTypeError::new_err(format!(
            "{what} must be spec text (str), a path (str or os.PathLike) or bytes, got {}",
            obj.get_type().name()?
        )));
    };
    let bytes = std::fs::read(&path).map_err(|e| {
        let err: PyErr = e.into();
        // Keep the OSError subclass (FileNotFoundError, ...) and name the file.
        let msg = format!("cannot read `{}`: {}", path.display(), err.value(py));
        match err.get_type(py).call1((msg,)) {
            Ok(v) => PyErr::from_value(v),
            Err(e) => e,
        }
    })?;
    Ok(from_bytes(&bytes, path.display().to_string()))
}

/// A compiled task spec: the typed predicate graph and its source.
#[pyclass(frozen, module = "evwm")]
pub struct Spec {
    pub graph: Arc<Graph>,
    pub text: String,
    pub origin: String,
    pub warnings: Vec<Diagnostic>,
}

#[pymethods]
impl Spec {
    /// The problem's name (``(define (problem NAME) ...)``).
    #[getter]
    fn name(&self) -> &str {
        &self.graph.problem
    }
    /// The domain it was compiled against (``robosuite``, ``omnigibson``, ...).
    #[getter]
    fn domain(&self) -> &str {
        &self.graph.domain
    }
    /// The ``:language`` line, if any.
    #[getter]
    fn language(&self) -> Option<&str> {
        self.graph.language.as_deref()
    }
    /// Where the spec came from: its path, or ``"<string>"``.
    #[getter]
    fn origin(&self) -> &str {
        &self.origin
    }
    /// The spec's source text.
    #[getter]
    fn text(&self) -> &str {
        &self.text
    }
    /// Warnings and notes (a spec with errors raises ``SpecError`` instead).
    #[getter]
    fn warnings(&self) -> Vec<Diagnostic> {
        self.warnings.clone()
    }
    /// The canonical text of every unique ground atom, e.g. ``"(on wine_bottle_1 plate_1)"``,
    /// in the graph's order (the keys of ``Report.atoms``).
    #[getter]
    fn atoms(&self) -> Vec<String> {
        (0..self.graph.atoms.len())
            .map(|i| {
                self.graph
                    .atom_text(evwm_compiler::graph::AtomId::from_index(i))
            })
            .collect()
    }
    /// Every declared entity's name (objects, fixtures, regions, symbols).
    #[getter]
    fn entities(&self) -> Vec<String> {
        self.graph
            .entities
            .iter()
            .map(|(_, e)| e.name.clone())
            .collect()
    }
    /// The goal as a canonical S-expression (quantifiers grounded).
    #[getter]
    fn goal(&self) -> String {
        self.graph.node_text(self.graph.goal)
    }
    /// The summary ``evwm compile`` prints.
    fn summary(&self) -> String {
        evwm_compiler::emit::summary(&self.graph, &self.origin)
    }
    /// The graph as the versioned JSON document ``evwm.graph/1`` (``docs/GRAPH_JSON.md``).
    fn to_json<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        json_to_py(
            py,
            &evwm_compiler::emit::json(&self.graph, &self.origin, &self.text),
        )
    }
    /// The compiled verifier of this spec: event schema, labeler and score terms.
    ///
    /// ``profile`` is ``"libero"`` (LIBERO's ``check_success`` exactly) or ``"strict"``.
    /// ``scene`` is an ``evwm.scene/1`` record (a dict, or its JSON text) naming site sizes,
    /// joints and an ``agent`` (the end-effector); without one, sizes and joints come from the
    /// spec and the stdlib defaults.
    #[pyo3(signature = (profile = "libero", scene = None))]
    fn verifier(
        &self,
        py: Python<'_>,
        profile: &str,
        scene: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Verifier> {
        let profile = crate::profile(profile)?;
        let scene = scene.map(crate::verifier::read_scene).transpose()?;
        let graph = (*self.graph).clone();
        let v = py.detach(|| evwm_verify::Verifier::new(graph, scene.as_ref(), profile));
        Ok(Verifier::new(v))
    }
    fn __repr__(&self) -> String {
        format!(
            "<Spec {} ({}, {} atoms) from {}>",
            self.graph.problem,
            self.graph.domain,
            self.graph.atoms.len(),
            self.origin
        )
    }
}

/// Compile a task spec.
///
/// ``text_or_path`` is the spec's text (a ``str`` containing ``(``, or ``bytes``) or a path
/// (``str`` or ``os.PathLike``). ``domains`` adds domain files (texts or paths, as for the
/// spec) to the stdlib's, replacing a stdlib domain of the same name. Raises ``SpecError``
/// (``str(e)`` is every diagnostic rendered as ``evwm compile`` prints it, ``e.diagnostics``
/// the structured ``Diagnostic`` objects) when the spec or a domain has errors, and
/// ``OSError`` when a file cannot be read.
#[pyfunction]
#[pyo3(signature = (text_or_path, domains = None))]
pub fn compile(
    py: Python<'_>,
    text_or_path: &Bound<'_, PyAny>,
    domains: Option<&Bound<'_, PyAny>>,
) -> PyResult<Spec> {
    let src = read_source(text_or_path, "text_or_path")?;
    let mut extra = Vec::new();
    if let Some(ds) = domains {
        if ds.is_instance_of::<PyString>() || ds.hasattr("__fspath__")? {
            return Err(PyValueError::new_err(
                "domains must be a list of domain texts or paths",
            ));
        }
        for d in ds.try_iter()? {
            extra.push(read_source(&d?, "domains")?);
        }
    }
    let (spec, diags) = py.detach(|| compile_sources(&src, &extra));
    match spec {
        Ok(s) => Ok(s),
        Err(summary) => Err(spec_error(py, diags, &summary)),
    }
}

/// Compile `src` with the stdlib and `extra` domains: the spec, or the summary line of an error
/// and every diagnostic.
fn compile_sources(src: &Source, extra: &[Source]) -> (Result<Spec, String>, Vec<Diagnostic>) {
    let (mut domains, _) = evwm_stdlib::domain_set();
    let mut diags = Vec::new();
    let mut bad_domains = Vec::new();
    for d in extra {
        let mut report = add_domain(&mut domains, d);
        report.splice(0..0, d.decode_error.clone());
        if report.iter().any(|x| x.is_error()) {
            bad_domains.push(d.origin.clone());
        }
        diags.extend(
            report
                .iter()
                .map(|x| Diagnostic::new(x, &d.origin, &d.text)),
        );
    }
    if !bad_domains.is_empty() {
        let msg = format!(
            "domain {} {} errors",
            bad_domains
                .iter()
                .map(|o| format!("`{o}`"))
                .collect::<Vec<_>>()
                .join(", "),
            if bad_domains.len() == 1 {
                "has"
            } else {
                "have"
            }
        );
        return (Err(msg), diags);
    }
    let mut out = evwm_compiler::compile(&src.text, &domains);
    if let Some(d) = src.decode_error.clone() {
        out.diagnostics.insert(0, d);
        out.graph = None;
    }
    let these: Vec<Diagnostic> = out
        .diagnostics
        .iter()
        .map(|x| Diagnostic::new(x, &src.origin, &src.text))
        .collect();
    match out.graph {
        Some(g) => (
            Ok(Spec {
                graph: Arc::new(g),
                text: src.text.clone(),
                origin: src.origin.clone(),
                warnings: diags.into_iter().chain(these).collect(),
            }),
            Vec::new(),
        ),
        None => {
            let errors = out.diagnostics.iter().filter(|d| d.is_error()).count();
            diags.extend(these);
            (
                Err(format!(
                    "`{}` does not compile ({errors} error{})",
                    src.origin,
                    if errors == 1 { "" } else { "s" }
                )),
                diags,
            )
        }
    }
}

fn add_domain(set: &mut DomainSet, d: &Source) -> Vec<Diag> {
    set.add_source(&d.origin, &d.text).diagnostics
}
