//! `rovtune._core`: the thin PyO3 binding of `rovtune-core`.
//!
//! It only converts Python values to owned Rust values and back, maps core errors onto the
//! Python exception classes of [`errors`], and releases the interpreter lock around every
//! batch step. Nothing here panics across the boundary: every fallible call returns `PyResult`.

mod certificate;
mod engine;
mod errors;
mod objects;

use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rovtune_core::control::{GAIN_NAMES, NUM_GAINS, PAPER_GAINS};
use rovtune_core::engine::{OBS_DESCRIPTIONS, OBS_NAMES, OBS_SCALES, OBS_UNITS, TRACE_DIM, TRACE_NAMES};
use rovtune_core::kernel::{END_REASONS, METRIC_NAMES};
use rovtune_core::path::PATH_KIND_NAMES;
use rovtune_core::suite::SCENARIO_NAMES;
use rovtune_core::{Engine, EngineConfig};

use errors::{action_err, config_err, signal_poll, state_err, u64_arg, IntoPy};
use objects::PySuite;

#[pyfunction]
fn builtin_vehicles() -> Vec<&'static str> {
    rovtune_core::vehicle::BUILTIN_VEHICLES.iter().map(|(n, _)| *n).collect()
}

#[pyfunction]
fn builtin_suites() -> Vec<&'static str> {
    rovtune_core::suite::BUILTIN_SUITES.iter().map(|(n, _)| *n).collect()
}

#[pyfunction]
fn paper_gains(py: Python<'_>) -> Bound<'_, PyArray1<f64>> {
    PyArray1::from_vec(py, PAPER_GAINS.to_vec())
}

/// Simulate one episode with fixed gains and return its per-sample trace and metrics.
///
/// Episode `episode` of stream `seed` is drawn directly (any index costs the same); Ctrl-C
/// stops a long trace with `KeyboardInterrupt`.
#[pyfunction]
#[pyo3(signature = (suite, seed, gains = None, *, controller = "fuzzy", episode = None))]
fn trace_episode<'py>(
    py: Python<'py>,
    suite: &Bound<'py, PySuite>,
    seed: &Bound<'py, PyAny>,
    gains: Option<Bound<'py, PyAny>>,
    controller: &str,
    episode: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let seed = u64_arg("seed", seed)?;
    let episode = match episode {
        None => 0,
        Some(e) => u64_arg("episode", &e)?,
    };
    let g: Vec<f64> = match gains {
        None => PAPER_GAINS.to_vec(),
        Some(a) if a.is_none() => PAPER_GAINS.to_vec(),
        Some(a) => a.extract().map_err(|_| action_err(format!("argument `gains`: expected {NUM_GAINS} numbers")))?,
    };
    if g.len() != NUM_GAINS {
        return Err(action_err(format!("argument `gains`: expected {NUM_GAINS} values, got {}", g.len())));
    }
    let ctrl: rovtune_core::control::Controller =
        controller.parse().map_err(|_| config_err(format!("argument `controller`: must be fuzzy or pid, got `{controller}`")))?;
    let cfg = EngineConfig { threads: Some(1), controller: ctrl, autoreset: rovtune_core::engine::Autoreset::Disabled, ..Default::default() };
    let mut eng = Engine::new(suite.get().inner.clone(), 1, cfg).py_err()?;
    let mut obs = vec![0f32; rovtune_core::engine::OBS_DIM];
    eng.reset_episodes(&[seed], &[episode], None, &mut obs).py_err()?;
    let mut err = None;
    let rows = {
        let mut poll = signal_poll(&mut err);
        py.detach(|| eng.trace_rows(0, &g, &mut poll)).py_err()?
    };
    let rows = match rows {
        Some(r) => r,
        None => return Err(err.unwrap_or_else(|| state_err("trace_episode: interrupted"))),
    };
    let d = PyDict::new(py);
    for j in 0..TRACE_DIM {
        let col: Vec<f64> = rows.iter().map(|r| r[j]).collect();
        d.set_item(TRACE_NAMES[j], PyArray1::from_vec(py, col))?;
    }
    drop(rows);
    let m = PyDict::new(py);
    let metrics = eng.last_metrics();
    for (name, v) in METRIC_NAMES.iter().zip(&metrics[0]) {
        m.set_item(*name, *v)?;
    }
    d.set_item("metrics", m)?;
    Ok(d)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ENGINE_BUILD_ID", rovtune_core::engine::build_id())?;
    m.add("GAIN_NAMES", GAIN_NAMES.to_vec())?;
    m.add("NUM_GAINS", NUM_GAINS)?;
    m.add("METRIC_NAMES", METRIC_NAMES.to_vec())?;
    m.add("SCENARIO_NAMES", SCENARIO_NAMES.to_vec())?;
    m.add("PATH_KINDS", PATH_KIND_NAMES.to_vec())?;
    m.add("OBS_NAMES", OBS_NAMES.to_vec())?;
    m.add("OBS_UNITS", OBS_UNITS.to_vec())?;
    m.add("OBS_SCALES", OBS_SCALES.to_vec())?;
    m.add("OBS_DESCRIPTIONS", OBS_DESCRIPTIONS.to_vec())?;
    m.add("TRACE_NAMES", TRACE_NAMES.to_vec())?;
    m.add("END_REASONS", END_REASONS.to_vec())?;
    m.add_class::<objects::PyVehicle>()?;
    m.add_class::<objects::PySuite>()?;
    m.add_class::<engine::PyEngine>()?;
    m.add_function(wrap_pyfunction!(builtin_vehicles, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_suites, m)?)?;
    m.add_function(wrap_pyfunction!(paper_gains, m)?)?;
    m.add_function(wrap_pyfunction!(trace_episode, m)?)?;
    m.add_function(wrap_pyfunction!(certificate::loop_verdict, m)?)?;
    m.add_function(wrap_pyfunction!(objects::_vehicle_from_toml, m)?)?;
    m.add_function(wrap_pyfunction!(objects::_suite_from_toml, m)?)?;
    m.add_function(wrap_pyfunction!(engine::_engine_from_state, m)?)?;
    // tuples, as the stub documents
    for name in ["GAIN_NAMES", "METRIC_NAMES", "SCENARIO_NAMES", "PATH_KINDS", "OBS_NAMES", "OBS_UNITS", "OBS_SCALES", "OBS_DESCRIPTIONS", "TRACE_NAMES", "END_REASONS"] {
        let l = m.getattr(name)?;
        let t = m.py().import("builtins")?.getattr("tuple")?.call1((l,))?;
        m.add(name, t)?;
    }
    Ok(())
}
