//! `Vehicle` and `Suite`: validated configuration objects, converted to and from TOML and
//! Python values.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rovtune_core::suite::SCENARIO_NAMES;
use rovtune_core::{Suite, Vehicle};

use crate::errors::{config_err, u64_arg, IntoPy};

/// What `__reduce__` returns: the rebuilding function and its arguments.
type Reduced<'py, A> = (Bound<'py, PyAny>, A);

/// A validated vehicle parameter set.
#[pyclass(module = "rovtune._core", name = "Vehicle", frozen)]
pub struct PyVehicle {
    pub inner: Vehicle,
}

#[pymethods]
impl PyVehicle {
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(PyVehicle { inner: Vehicle::builtin(name).py_err()? })
    }
    #[staticmethod]
    fn load(path: &str) -> PyResult<Self> {
        Ok(PyVehicle { inner: Vehicle::load(path).py_err()? })
    }
    #[staticmethod]
    #[pyo3(signature = (text, source = "<string>"))]
    fn from_toml(text: &str, source: &str) -> PyResult<Self> {
        Ok(PyVehicle { inner: Vehicle::from_toml(text, source).py_err()? })
    }
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (k, v) in self.inner.params() {
            d.set_item(k, v)?;
        }
        Ok(d)
    }
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }
    fn __repr__(&self) -> String {
        format!("Vehicle({:?})", self.inner.name)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py, (String, String)>> {
        let f = py.import("rovtune._core")?.getattr("_vehicle_from_toml")?;
        Ok((f, (self.inner.to_toml(), format!("<pickled {}>", self.inner.name))))
    }
}

/// A scenario suite.
#[pyclass(module = "rovtune._core", name = "Suite", frozen)]
pub struct PySuite {
    pub inner: Suite,
}

/// Deepest list nesting accepted in an override value.
const MAX_DEPTH: usize = 8;

/// Convert a Python value to TOML (bool, int, float, str, and lists/tuples of them).
pub fn to_toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    to_toml_depth(key, v, 0)
}

fn to_toml_depth(key: &str, v: &Bound<'_, PyAny>, depth: usize) -> PyResult<toml::Value> {
    if depth > MAX_DEPTH {
        return Err(config_err(format!("<overrides>: field `{key}`: lists nested deeper than {MAX_DEPTH} levels")));
    }
    let int_err = || config_err(format!("<overrides>: field `{key}`: integer out of range"));
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract().map_err(|_| int_err())?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut out = Vec::new();
        for item in v.try_iter()? {
            out.push(to_toml_depth(key, &item?, depth + 1)?);
        }
        return Ok(toml::Value::Array(out));
    }
    // numpy scalars and other numbers: via __index__ or __float__
    if v.hasattr("dtype")? {
        if let Ok(i) = v.call_method0("__index__") {
            return Ok(toml::Value::Integer(i.extract().map_err(|_| int_err())?));
        }
        if let Ok(f) = v.call_method0("__float__") {
            return Ok(toml::Value::Float(f.extract()?));
        }
        if let Ok(l) = v.call_method0("tolist") {
            return to_toml_depth(key, &l, depth + 1);
        }
    }
    Err(config_err(format!("<overrides>: field `{key}`: unsupported value type {}", v.get_type().name()?)))
}

fn toml_to_py<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(toml_to_py(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, toml_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// The overrides dict as `(key, value)` pairs.
pub fn overrides_from(d: &Bound<'_, PyAny>) -> PyResult<Vec<(String, toml::Value)>> {
    let d = d.cast::<PyDict>().map_err(|_| config_err("overrides must be a dict of dotted suite keys"))?;
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k.extract().map_err(|_| config_err("override keys must be strings"))?;
        out.push((key.clone(), to_toml_value(&key, &v)?));
    }
    Ok(out)
}

#[pymethods]
impl PySuite {
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        Ok(PySuite { inner: Suite::builtin(name).py_err()? })
    }
    #[staticmethod]
    fn load(path: &str) -> PyResult<Self> {
        Ok(PySuite { inner: Suite::load(path).py_err()? })
    }
    #[staticmethod]
    #[pyo3(signature = (text, source = "<string>"))]
    fn from_toml(text: &str, source: &str) -> PyResult<Self> {
        Ok(PySuite { inner: Suite::from_toml(text, source, None).py_err()? })
    }
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    #[getter]
    fn episodes(&self) -> u64 {
        self.inner.episodes
    }
    #[getter]
    fn base_seed(&self) -> u64 {
        self.inner.base_seed
    }
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration
    }
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.control_period
    }
    #[getter]
    fn vehicle(&self) -> PyVehicle {
        PyVehicle { inner: self.inner.vehicle.clone() }
    }
    fn with_overrides(&self, overrides: &Bound<'_, PyAny>) -> PyResult<Self> {
        let o = overrides_from(overrides)?;
        Ok(PySuite { inner: self.inner.with_overrides(&o).py_err()? })
    }
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }
    fn resolved_toml(&self) -> String {
        self.inner.resolved_toml()
    }
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        toml_to_py(py, &toml::Value::Table(self.inner.table.clone()))
    }
    #[pyo3(signature = (seed, episode = None))]
    fn sample<'py>(&self, py: Python<'py>, seed: &Bound<'py, PyAny>, episode: Option<Bound<'py, PyAny>>) -> PyResult<Bound<'py, PyDict>> {
        let seed = u64_arg("seed", seed)?;
        let episode = match episode {
            None => 0,
            Some(e) => u64_arg("episode", &e)?,
        };
        let (sc, _) = self.inner.sample(seed, episode);
        let d = PyDict::new(py);
        for (k, v) in SCENARIO_NAMES.iter().zip(sc.values()) {
            d.set_item(*k, v)?;
        }
        Ok(d)
    }
    /// The suite file schema: one dict per field (path, unit, range, default, meaning).
    #[staticmethod]
    fn schema<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        rovtune_core::suite::schema::SUITE_FIELDS
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("path", f.path)?;
                d.set_item("unit", f.unit)?;
                d.set_item("range", f.range)?;
                d.set_item("default", f.default)?;
                d.set_item("meaning", f.meaning)?;
                Ok(d)
            })
            .collect()
    }
    /// The field table of docs/suites.md (Markdown).
    #[staticmethod]
    fn schema_markdown() -> String {
        rovtune_core::suite::schema::markdown_table()
    }
    /// A commented suite file with every field at its default.
    #[staticmethod]
    fn template() -> String {
        rovtune_core::suite::schema::template()
    }
    fn __repr__(&self) -> String {
        format!("Suite({:?}, episodes={}, base_seed={})", self.inner.name, self.inner.episodes, self.inner.base_seed)
    }
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py, (String, Option<String>)>> {
        let f = py.import("rovtune._core")?.getattr("_suite_from_toml")?;
        let dir = self.inner.base_dir.as_ref().map(|p| p.to_string_lossy().into_owned());
        Ok((f, (self.inner.to_toml(), dir)))
    }
}

/// Unpickle a vehicle.
#[pyfunction]
pub fn _vehicle_from_toml(text: &str, source: &str) -> PyResult<PyVehicle> {
    Ok(PyVehicle { inner: Vehicle::from_toml(text, source).py_err()? })
}

/// Unpickle a suite.
#[pyfunction]
#[pyo3(signature = (text, base_dir = None))]
pub fn _suite_from_toml(text: &str, base_dir: Option<String>) -> PyResult<PySuite> {
    Ok(PySuite { inner: Suite::from_toml(text, "<pickled suite>", base_dir.map(std::path::PathBuf::from)).py_err()? })
}
