//! `loop_verdict`: the loop certificate (`rovtune_core::loop_certificate`) for one gain vector.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use rovtune_core::control::{Controller, NUM_GAINS, PAPER_GAINS};
use rovtune_core::loop_certificate::{loop_verdict as verdict_of, Envelope, StartRegion, Verdict, VerdictDetails};

use crate::errors::{action_err, config_err};
use crate::objects::PyVehicle;

/// The loop certificate's verdict for `gains` on the envelope given by the keywords, as a
/// dict: `certified`, `verdict` (kind), `speed` and `curvature` of the operating point that
/// failed, `start` (the refuting start) and `bound` (the best bound of `not_settled`).
#[pyfunction]
#[pyo3(
    signature = (vehicle, gains = None, *, controller = "fuzzy", control_period = 0.1, speed = (1.5, 1.5), curvature = (0.0, 0.0), paper_force = 1.0, start = (0.2, 0.02), settle_time = 70.0, settle_bound = 0.5),
    // pyo3 renders tuple defaults as `...`; the stub test compares this with `_core.pyi`
    text_signature = "(vehicle, gains=None, *, controller='fuzzy', control_period=0.1, speed=(1.5, 1.5), curvature=(0.0, 0.0), paper_force=1.0, start=(0.2, 0.02), settle_time=70.0, settle_bound=0.5)"
)]
#[allow(clippy::too_many_arguments)]
pub fn loop_verdict<'py>(
    py: Python<'py>,
    vehicle: &Bound<'py, PyVehicle>,
    gains: Option<Bound<'py, PyAny>>,
    controller: &str,
    control_period: f64,
    speed: (f64, f64),
    curvature: (f64, f64),
    paper_force: f64,
    start: (f64, f64),
    settle_time: f64,
    settle_bound: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let g: Vec<f64> = match gains {
        Some(a) if !a.is_none() => a.extract().map_err(|_| action_err(format!("argument `gains`: expected {NUM_GAINS} numbers")))?,
        _ => PAPER_GAINS.to_vec(),
    };
    let g: [f64; NUM_GAINS] = g.as_slice().try_into().map_err(|_| action_err(format!("argument `gains`: expected {NUM_GAINS} values, got {}", g.len())))?;
    let ctrl: Controller = controller.parse().map_err(|_| config_err(format!("argument `controller`: must be fuzzy or pid, got `{controller}`")))?;
    let env = Envelope {
        control_period,
        speed: [speed.0, speed.1],
        curvature: [curvature.0, curvature.1],
        start: StartRegion { lateral: start.0, heading: start.1 },
        paper_force,
        settle_time,
        settle_bound,
    };
    let veh = vehicle.get().inner.clone();
    let v = py.detach(|| verdict_of(&veh, &g, ctrl, &env));
    let d = PyDict::new(py);
    if let Verdict::InvalidInput(why) = &v {
        let msg = format!("loop_verdict: {why}");
        return Err(if why.contains("gains") || why.starts_with("Kp") { action_err(msg) } else { config_err(msg) });
    }
    let VerdictDetails { at, start, bound } = v.details();
    d.set_item("certified", v.is_certified())?;
    d.set_item("verdict", v.kind())?;
    d.set_item("speed", at.map(|a| a.0))?;
    d.set_item("curvature", at.map(|a| a.1))?;
    d.set_item("start", start.map(|p| (p[0], p[1])))?;
    d.set_item("bound", bound)?;
    Ok(d)
}
