//! `evwm.check` (a log through the check engine, with per-frame data), `Report`, and
//! `evwm.read_log`.

use crate::convert::json_to_py;
use crate::spec::Spec;
use crate::LogError;
use evwm_logs::check::{CheckOptions, Checker, FrameView, LogReport};
use evwm_stdlib::kernels::{Eval, Truth};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::path::PathBuf;

fn truth(t: Truth) -> Option<bool> {
    t.known()
}

/// What ``evwm.check`` found in one log: the summary (``evwm check --format json``'s record of
/// the log) and per-frame verdicts of the goal and of every ground atom.
#[pyclass(frozen, module = "evwm")]
pub struct Report {
    report: LogReport,
    times: Vec<f64>,
    frame_numbers: Vec<u64>,
    goal: Vec<Eval>,
    keys: Vec<String>,
    /// `atoms[k][f]`: atom k at frame f.
    atoms: Vec<Vec<Eval>>,
}

fn margin(e: &Eval) -> f64 {
    if e.margin.is_finite() {
        e.margin
    } else {
        f64::NAN
    }
}

#[pymethods]
impl Report {
    /// The log's name (its path as given).
    #[getter]
    fn log(&self) -> &str {
        &self.report.log
    }
    /// ``"mcap"``, ``"jsonl"`` or ``None``.
    #[getter]
    fn format(&self) -> Option<&'static str> {
        self.report.format
    }
    /// ``"pass"``, ``"fail"`` or ``"error"``, as ``evwm check`` decides it.
    #[getter]
    fn outcome(&self) -> &'static str {
        match self.report.outcome {
            evwm_logs::check::Outcome::Pass => "pass",
            evwm_logs::check::Outcome::Fail => "fail",
            evwm_logs::check::Outcome::Error => "error",
        }
    }
    /// Whether the goal holds at the last frame and every ``:constraints`` formula holds.
    #[getter]
    fn satisfied(&self) -> bool {
        self.report.satisfied()
    }
    /// Number of frames read.
    #[getter]
    fn frames(&self) -> u64 {
        self.report.frames
    }
    /// Each frame's log time in seconds, ``(F,)`` float64.
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.times)
    }
    /// Each frame's number (the log's ``frame`` field, else its index), ``(F,)`` uint64.
    #[getter]
    fn frame_numbers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u64>> {
        PyArray1::from_slice(py, &self.frame_numbers)
    }
    /// The goal's verdict at each frame: ``True``, ``False`` or ``None`` (unknown).
    #[getter]
    fn goal_values(&self) -> Vec<Option<bool>> {
        self.goal.iter().map(|e| truth(e.truth)).collect()
    }
    /// The goal's margin at each frame (positive iff true), ``(F,)`` float64, NaN where unknown.
    #[getter]
    fn goal_margins<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.goal.iter().map(margin).collect())
    }
    /// Every ground atom, by its canonical text: ``{"values": [True/False/None per frame],
    /// "margins": (F,) float64 with NaN where unknown}``.
    #[getter]
    fn atoms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, vals) in self.keys.iter().zip(&self.atoms) {
            let a = PyDict::new(py);
            let values: Vec<Option<bool>> = vals.iter().map(|e| truth(e.truth)).collect();
            a.set_item("values", PyList::new(py, values)?)?;
            a.set_item(
                "margins",
                PyArray1::from_vec(py, vals.iter().map(margin).collect()),
            )?;
            d.set_item(k, a)?;
        }
        Ok(d)
    }
    /// The whole report as ``evwm check --format json`` writes one log: goal, atom, subgoal and
    /// constraint summaries with timelines, label comparison, explanations, notes, error.
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = serde_json::to_value(&self.report)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        json_to_py(py, &v)
    }
    /// The label comparison (``compare_labels=True``): counts and the disagreements; else None.
    #[getter]
    fn labels<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.report.labels {
            None => Ok(None),
            Some(l) => {
                let v = serde_json::to_value(l)
                    .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
                Ok(Some(json_to_py(py, &v)?))
            }
        }
    }
    /// Where reading broke (``{"offset", "frames_read", "message"}``), or None.
    #[getter]
    fn error<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        match &self.report.error {
            None => Ok(None),
            Some(e) => {
                let v = serde_json::to_value(e)
                    .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
                Ok(Some(json_to_py(py, &v)?))
            }
        }
    }
    fn __len__(&self) -> usize {
        self.times.len()
    }
    fn __repr__(&self) -> String {
        format!(
            "<Report {}: {} ({} frames, goal {} at the last frame)>",
            self.report.log,
            self.outcome(),
            self.report.frames,
            match self.report.goal.last.value {
                Some(true) => "true",
                Some(false) => "false",
                None => "unknown",
            }
        )
    }
}

/// Check a spec over one recorded log (MCAP or JSON Lines), as ``evwm check`` does.
///
/// ``spec`` is a ``Spec`` (or spec text or a path, compiled with the stdlib domains).
/// Returns a ``Report`` with per-frame data. A log that cannot be read whole raises
/// ``LogError`` with the file, the byte ``offset`` where reading broke and ``frames_read``;
/// ``e.report`` is the ``Report`` of the frames read before it. A missing file raises
/// ``FileNotFoundError``. The GIL is released while the log is checked.
#[pyfunction]
#[pyo3(signature = (spec, log_path, profile = "libero", compare_labels = false, *, threads = 1))]
pub fn check(
    py: Python<'_>,
    spec: &Bound<'_, PyAny>,
    log_path: PathBuf,
    profile: &str,
    compare_labels: bool,
    threads: usize,
) -> PyResult<Report> {
    let spec: Py<Spec> = match spec.cast::<Spec>() {
        Ok(s) => s.clone().unbind(),
        Err(_) => Py::new(py, crate::spec::compile(py, spec, None)?)?,
    };
    let spec = spec.bind(py).get();
    let opts = CheckOptions {
        profile: crate::profile(profile)?,
        compare_labels,
        explain: None,
        decode_threads: threads,
    };
    if !log_path.exists() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "no such log: `{}`",
            log_path.display()
        )));
    }
    let name = log_path.display().to_string();
    let report = py.detach(|| {
        let checker = Checker::new(&spec.graph, &spec.text, opts);
        let keys = checker.atom_keys().to_vec();
        let mut times = Vec::new();
        let mut frame_numbers = Vec::new();
        let mut goal = Vec::new();
        let mut atoms: Vec<Vec<Eval>> = vec![Vec::new(); keys.len()];
        let mut on_frame = |f: &FrameView| {
            times.push(f.t);
            frame_numbers.push(f.frame);
            goal.push(f.goal);
            for (k, e) in f.atoms.iter().enumerate() {
                if let Some(col) = atoms.get_mut(k) {
                    col.push(*e);
                }
            }
        };
        let report = checker.check_path(&log_path, &name, &mut on_frame);
        Report {
            report,
            times,
            frame_numbers,
            goal,
            keys,
            atoms,
        }
    });
    if let Some(e) = &report.report.error {
        let msg = format!(
            "{}: cannot read past byte offset {}: {} (after {} frames)",
            report.report.log, e.offset, e.message, e.frames_read
        );
        let (offset, frames_read, message) = (e.offset, e.frames_read, e.message.clone());
        let err = LogError::new_err(msg);
        let v = err.value(py);
        v.setattr("path", &report.report.log)?;
        v.setattr("offset", offset)?;
        v.setattr("frames_read", frames_read)?;
        v.setattr("message", message)?;
        v.setattr("report", Py::new(py, report)?)?;
        v.setattr("episode", py.None())?;
        return Err(err);
    }
    Ok(report)
}

/// A whole log read into memory: ``scene`` (the ``evwm.scene/1`` record as a dict, or None)
/// and ``frames`` (the ``evwm.frame/1`` records as dicts, in order).
#[pyclass(frozen, module = "evwm", get_all)]
pub struct Episode {
    pub scene: Py<PyAny>,
    pub frames: Py<PyList>,
}

#[pymethods]
impl Episode {
    fn __len__(&self, py: Python<'_>) -> usize {
        self.frames.bind(py).len()
    }
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "<Episode ({} frames, {})>",
            self.frames.bind(py).len(),
            if self.scene.is_none(py) {
                "no scene"
            } else {
                "with a scene"
            }
        )
    }
}

fn episode(py: Python<'_>, ep: &evwm_logs::log::Episode) -> PyResult<Episode> {
    let to = |v: serde_json::Result<serde_json::Value>| {
        v.map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
    };
    let scene = match &ep.scene {
        Some(s) => json_to_py(py, &to(serde_json::to_value(s))?)?.unbind(),
        None => py.None(),
    };
    let frames = PyList::empty(py);
    for f in &ep.frames {
        frames.append(json_to_py(py, &to(serde_json::to_value(f))?)?)?;
    }
    Ok(Episode {
        scene,
        frames: frames.unbind(),
    })
}

/// Read a whole log (MCAP or JSON Lines) into an ``Episode``. A log that cannot be read whole
/// raises ``LogError`` (``offset``, ``frames_read``) whose ``episode`` holds what was read.
#[pyfunction]
pub fn read_log(py: Python<'_>, path: PathBuf) -> PyResult<Episode> {
    if !path.exists() {
        return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "no such log: `{}`",
            path.display()
        )));
    }
    let read = py.detach(|| evwm_logs::log::read_episode(&path));
    match read {
        Ok(ep) => episode(py, &ep),
        Err(partial) => {
            let e = &partial.error;
            let name = path.display().to_string();
            let err = LogError::new_err(format!(
                "{name}: cannot read past byte offset {}: {} (after {} frames)",
                e.offset,
                e.message,
                partial.episode.frames.len()
            ));
            let v = err.value(py);
            v.setattr("path", name)?;
            v.setattr("offset", e.offset)?;
            v.setattr("frames_read", partial.episode.frames.len())?;
            v.setattr("message", e.message.clone())?;
            v.setattr("report", py.None())?;
            v.setattr("episode", Py::new(py, episode(py, &partial.episode)?)?)?;
            Err(err)
        }
    }
}
