//! Python bindings for evwm (the `evwm._evwm` extension module; `import evwm` re-exports it).
//!
//! Links only the library crates: `evwm-compiler` and `evwm-stdlib` (compile a spec),
//! `evwm-verify` (the verifier: labeler, score terms, batched scoring) and `evwm-logs` (check a
//! log, read a log). Every call that evaluates releases the GIL; `Verifier` is immutable from
//! Python (its batch buffers sit behind a mutex), so one verifier can score from many threads.
//! The Python-facing reference is `docs/PYTHON.md` and `python/evwm/_evwm.pyi`.

mod check;
mod convert;
mod spec;
mod verifier;

use evwm_verify::Profile;
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

create_exception!(
    evwm,
    Error,
    PyException,
    "The base of evwm's own exceptions."
);
create_exception!(
    evwm,
    SpecError,
    Error,
    "A spec (or a domain file) does not compile. `str(e)` is every diagnostic rendered as \
     `evwm compile` prints it; `e.diagnostics` is the list of `Diagnostic` objects."
);
create_exception!(
    evwm,
    LogError,
    Error,
    "A log could not be read whole. `e.path`, `e.offset` (the byte offset where reading broke), \
     `e.frames_read`, `e.message`; `e.report` (from `check`) or `e.episode` (from `read_log`) \
     holds what was read before it."
);

pub(crate) fn profile(name: &str) -> PyResult<Profile> {
    Profile::from_name(name).ok_or_else(|| {
        PyValueError::new_err(format!(
            "profile must be \"libero\" or \"strict\", got {name:?}"
        ))
    })
}

#[pymodule]
fn _evwm(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("SpecError", py.get_type::<SpecError>())?;
    m.add("LogError", py.get_type::<LogError>())?;
    m.add_class::<spec::Diagnostic>()?;
    m.add_class::<spec::Spec>()?;
    m.add_class::<verifier::Verifier>()?;
    m.add_class::<verifier::State>()?;
    m.add_class::<check::Report>()?;
    m.add_class::<check::Episode>()?;
    m.add_function(wrap_pyfunction!(spec::compile, m)?)?;
    m.add_function(wrap_pyfunction!(check::check, m)?)?;
    m.add_function(wrap_pyfunction!(check::read_log, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
