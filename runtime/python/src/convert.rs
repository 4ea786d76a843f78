//! Conversions between Python objects, JSON values and NumPy arrays.

use numpy::{
    PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use pyo3::IntoPyObjectExt;
use serde_json::{Map, Number, Value};

/// Deepest nesting a frame or scene may have.
const MAX_DEPTH: usize = 64;

/// A Python object (dicts, lists, tuples, str, int, float, bool, None, NumPy arrays and scalars)
/// as a JSON value; `what` names the argument in errors.
pub fn py_to_json(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Value> {
    to_json(obj, what, 0)
}

fn to_json(obj: &Bound<'_, PyAny>, what: &str, depth: usize) -> PyResult<Value> {
    if depth > MAX_DEPTH {
        return Err(PyValueError::new_err(format!(
            "{what}: nested more than {MAX_DEPTH} levels deep"
        )));
    }
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if obj.is_instance_of::<PyInt>() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::from(i));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(Value::from(u));
        }
        return float_value(obj.extract::<f64>()?, what);
    }
    if obj.is_instance_of::<PyFloat>() {
        return float_value(obj.extract::<f64>()?, what);
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.to_cow()?.into_owned()));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut m = Map::new();
        for (k, v) in d.iter() {
            let Ok(k) = k.cast::<PyString>() else {
                return Err(PyValueError::new_err(format!(
                    "{what}: dictionary keys must be strings, got {}",
                    k.get_type().name()?
                )));
            };
            m.insert(k.to_cow()?.into_owned(), to_json(&v, what, depth + 1)?);
        }
        return Ok(Value::Object(m));
    }
    if let Ok(l) = obj.cast::<PyList>() {
        return l.iter().map(|x| to_json(&x, what, depth + 1)).collect();
    }
    if let Ok(t) = obj.cast::<PyTuple>() {
        return t.iter().map(|x| to_json(&x, what, depth + 1)).collect();
    }
    // NumPy arrays and scalars (and anything else with `tolist`).
    if obj.hasattr("tolist")? {
        let l = obj.call_method0("tolist")?;
        if !l.is(obj) {
            return to_json(&l, what, depth + 1);
        }
    }
    Err(PyValueError::new_err(format!(
        "{what}: cannot read a {} (expected dicts, lists, numbers, strings, booleans or None)",
        obj.get_type().name()?
    )))
}

fn float_value(x: f64, what: &str) -> PyResult<Value> {
    Number::from_f64(x)
        .map(Value::Number)
        .ok_or_else(|| PyValueError::new_err(format!("{what}: {x} is not a finite number")))
}

/// A JSON value as a Python object.
pub fn json_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_bound_py_any(py)?,
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_bound_py_any(py)?
            } else if let Some(u) = n.as_u64() {
                u.into_bound_py_any(py)?
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_bound_py_any(py)?
            }
        }
        Value::String(s) => s.into_bound_py_any(py)?,
        Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        Value::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A float array read in place: float64 or float32, C-contiguous.
pub enum Floats<'py> {
    F64(PyReadonlyArrayDyn<'py, f64>),
    F32(PyReadonlyArrayDyn<'py, f32>),
    Bool(PyReadonlyArrayDyn<'py, bool>),
}

/// A borrowed view of [`Floats`] that can cross `Python::detach` (plain slices).
#[derive(Clone, Copy)]
pub enum Slice<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
    Bool(&'a [bool]),
}

impl Slice<'_> {
    #[inline]
    pub fn get(&self, i: usize) -> f64 {
        match self {
            Slice::F64(s) => s[i],
            Slice::F32(s) => s[i] as f64,
            Slice::Bool(s) => s[i] as u8 as f64,
        }
    }
}

impl<'py> Floats<'py> {
    pub fn shape(&self) -> Vec<usize> {
        match self {
            Floats::F64(a) => a.shape().to_vec(),
            Floats::F32(a) => a.shape().to_vec(),
            Floats::Bool(a) => a.shape().to_vec(),
        }
    }
    pub fn slice(&self) -> Slice<'_> {
        // Contiguity was checked when the array was read.
        match self {
            Floats::F64(a) => Slice::F64(a.as_slice().unwrap_or(&[])),
            Floats::F32(a) => Slice::F32(a.as_slice().unwrap_or(&[])),
            Floats::Bool(a) => Slice::Bool(a.as_slice().unwrap_or(&[])),
        }
    }
}

/// Read argument `what` as a C-contiguous float32 or float64 NumPy array (bool too when
/// `allow_bool`). Objects with `__dlpack__` (a PyTorch CPU tensor, a JAX array) are read through
/// `numpy.from_dlpack`, without a copy where the producer allows it.
pub fn floats<'py>(obj: &Bound<'py, PyAny>, what: &str, allow_bool: bool) -> PyResult<Floats<'py>> {
    let py = obj.py();
    let arr: Bound<'py, PyAny> = if obj.cast::<PyUntypedArray>().is_ok() {
        obj.clone()
    } else if obj.hasattr("__dlpack__")? {
        py.import("numpy")?
            .call_method1("from_dlpack", (obj,))
            .map_err(|e| {
                PyValueError::new_err(format!("{what}: cannot read it through DLPack: {e}"))
            })?
    } else {
        return Err(PyValueError::new_err(format!(
            "{what} must be a NumPy array of float32 or float64, got {} (use numpy.asarray)",
            obj.get_type().name()?
        )));
    };
    let untyped = arr
        .cast::<PyUntypedArray>()
        .map_err(|_| PyValueError::new_err(format!("{what}: DLPack did not give a NumPy array")))?;
    if !untyped.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what} must be C-contiguous (use numpy.ascontiguousarray)"
        )));
    }
    if let Ok(a) = arr.cast::<PyArrayDyn<f64>>() {
        return Ok(Floats::F64(a.readonly()));
    }
    if let Ok(a) = arr.cast::<PyArrayDyn<f32>>() {
        return Ok(Floats::F32(a.readonly()));
    }
    if allow_bool {
        if let Ok(a) = arr.cast::<PyArrayDyn<bool>>() {
            return Ok(Floats::Bool(a.readonly()));
        }
    }
    let dtype = untyped.dtype().str()?.to_string();
    Err(PyValueError::new_err(format!(
        "{what} must have dtype float32 or float64{}, got {dtype}",
        if allow_bool { " (or bool)" } else { "" }
    )))
}

/// A one-dimensional vector of floats from a NumPy array (any float dtype) or a sequence.
pub fn vector(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<f64>> {
    if obj.cast::<PyUntypedArray>().is_ok() || obj.hasattr("__dlpack__")? {
        let a = floats(obj, what, false)?;
        let shape = a.shape();
        if shape.len() != 1 {
            return Err(PyValueError::new_err(format!(
                "{what} must be one-dimensional, got shape {shape:?}"
            )));
        }
        let s = a.slice();
        return Ok((0..shape[0]).map(|i| s.get(i)).collect());
    }
    if obj.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "{what} must be a sequence of numbers, got str"
        )));
    }
    obj.extract::<Vec<f64>>().map_err(|_| {
        PyValueError::new_err(format!(
            "{what} must be a one-dimensional array or sequence of numbers"
        ))
    })
}
