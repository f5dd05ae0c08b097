//! Python exception classes and the mapping of core errors onto them.
//!
//! `RovtuneError(Exception)` is the base; `ConfigError` and `ActionError` also derive from
//! `ValueError` (the input is at fault), `StateError` from `RuntimeError`.

use pyo3::exceptions::{PyException, PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use rovtune_core::Error;

static ROVTUNE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static CONFIG_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static ACTION_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static STATE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn make(py: Python<'_>, name: &str, bases: Bound<'_, PyTuple>, doc: &str) -> PyResult<Py<PyType>> {
    let d = PyDict::new(py);
    d.set_item("__module__", "rovtune._core")?;
    d.set_item("__doc__", doc)?;
    let t = py.import("builtins")?.getattr("type")?.call1((name, bases, d))?;
    Ok(t.cast_into::<PyType>()?.unbind())
}

/// Create the classes and add them to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let base = ROVTUNE_ERROR.get_or_try_init(py, || {
        make(py, "RovtuneError", PyTuple::new(py, [py.get_type::<PyException>()])?, "Base class of every error raised by rovtune's native module.")
    })?;
    let b = base.bind(py).clone();
    let cfg = CONFIG_ERROR.get_or_try_init(py, || {
        make(
            py,
            "ConfigError",
            PyTuple::new(py, [b.clone(), py.get_type::<PyValueError>()])?,
            "Invalid configuration (vehicle file, suite file, reset option, engine argument); the message names the field and file.",
        )
    })?;
    let act = ACTION_ERROR.get_or_try_init(py, || {
        make(
            py,
            "ActionError",
            PyTuple::new(py, [b.clone(), py.get_type::<PyValueError>()])?,
            "Invalid action or gain array: wrong shape or dtype, non-contiguous, NaN or inf.",
        )
    })?;
    let st = STATE_ERROR.get_or_try_init(py, || {
        make(py, "StateError", PyTuple::new(py, [b.clone(), py.get_type::<PyRuntimeError>()])?, "Call not valid in the current state (step before reset, use after close).")
    })?;
    m.add("RovtuneError", base.bind(py))?;
    m.add("ConfigError", cfg.bind(py))?;
    m.add("ActionError", act.bind(py))?;
    m.add("StateError", st.bind(py))?;
    Ok(())
}

fn raise(cell: &PyOnceLock<Py<PyType>>, msg: String) -> PyErr {
    Python::attach(|py| match cell.get(py) {
        Some(t) => PyErr::from_type(t.bind(py).clone(), msg),
        None => PyValueError::new_err(msg),
    })
}

/// A `ConfigError`.
pub fn config_err(msg: impl Into<String>) -> PyErr {
    raise(&CONFIG_ERROR, msg.into())
}
/// An `ActionError`.
pub fn action_err(msg: impl Into<String>) -> PyErr {
    raise(&ACTION_ERROR, msg.into())
}
/// A `StateError`.
pub fn state_err(msg: impl Into<String>) -> PyErr {
    raise(&STATE_ERROR, msg.into())
}

/// Map a core error onto its exception class.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Config { .. } | Error::Parse { .. } | Error::Io { .. } => config_err(msg),
        Error::Action { .. } => action_err(msg),
        Error::State(_) => state_err(msg),
        Error::Memory { .. } => PyMemoryError::new_err(msg),
    }
}

/// A non-negative integer argument (a seed or an episode index): a negative or too large
/// value is a `ConfigError` (a `ValueError`) naming the argument and the value; a value that
/// is not an integer keeps Python's `TypeError`.
pub fn u64_arg(name: &str, v: &Bound<'_, PyAny>) -> PyResult<u64> {
    let i: i128 = match v.extract() {
        Ok(i) => i,
        Err(e) => {
            // integers beyond 128 bits are still integers: out of range, not a type error
            if v.is_instance_of::<pyo3::types::PyInt>() {
                i128::MAX
            } else {
                return Err(e);
            }
        }
    };
    if i < 0 || i > u64::MAX as i128 {
        let shown = v.repr().map(|r| r.to_string()).unwrap_or_default();
        return Err(config_err(format!("argument `{name}`: must be an integer in [0, 2^64 - 1], got {shown}")));
    }
    Ok(i as u64)
}

/// A poll function for the core's long calls: checks for Python signals (Ctrl-C) with the
/// interpreter lock re-acquired; the first error raised by a signal handler is kept in `err`
/// and stops the call.
pub fn signal_poll(err: &mut Option<PyErr>) -> impl FnMut() -> bool + Send + '_ {
    move || {
        if err.is_some() {
            return true;
        }
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => false,
            Err(e) => {
                *err = Some(e);
                true
            }
        }
    }
}

/// `.map_err(to_py)` shorthand.
pub trait IntoPy<T> {
    /// Convert the error.
    fn py_err(self) -> PyResult<T>;
}
impl<T> IntoPy<T> for Result<T, Error> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
