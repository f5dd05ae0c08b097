//! Refutation by the engine's own nonlinear plant (docs/stability.md, "Derivation: two
//! phases", step 1): the start box's corners and centre are simulated with the engine itself (surge
//! from rest, the full quadratic damping, exact kinematics, the anti-windup), on a circle of
//! the operating point's curvature (a line for 0) at the operating point's speed, without
//! current or random force, with the envelope's paper-force scale. A start whose `|l_n|`
//! exceeds the settling bound in the 30 s after the settling time, or whose episode ends
//! early, refutes: the linearised model the proof is about missed a behaviour of the plant it
//! stands for. It can only remove certificates; the proof is unchanged.
//!
//! The model is mirror-symmetric, the paper's disturbance is not: a circle travelled the
//! other way is the model's with the disturbance negated, so [`refutes`] takes the direction
//! of travel (`mirrored`) that corresponds to the model's force sign.

use crate::control::*;
use crate::engine::{Autoreset, EngineConfig, OBS_DIM, TRACE_DIM};
use crate::falsification::{suite, Family};
use crate::suite::{Direction, Range};
use crate::vehicle::Vehicle;
use crate::{Engine, Error, Real, Result};

use super::search::{box_starts, refutation_window, REFUTE_AFTER};
use super::{Envelope, StartRegion};

/// The start `(l_n, theta)` of the box whose engine trajectory breaks the settling bound, if
/// any (the first in [`box_starts`]' order). `mirrored`: the circle is travelled
/// counter-clockwise (the model's curvature with the disturbance negated). An error if the
/// engine cannot run the episode (memory).
pub fn refutes(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real, mirrored: bool) -> Result<Option<[Real; 2]>> {
    let (_, periods) = refutation_window(env);
    let peaks = start_peaks(veh, g, controller, env, u0, kappa, mirrored)?;
    Ok(peaks.into_iter().find(|(_, ran, peak)| ran + 1 < periods || !(*peak <= env.settle_bound)).map(|(p, ..)| p))
}

/// Each start of the box, in [`box_starts`]' order, with the periods its engine episode ran
/// and its largest `|l_n|` from the settling time on ([`Engine::lateral_peaks`]). The starts
/// run as the envs of one engine, in one block (the lanes are independent, so each gets
/// exactly the trajectory [`trace`] records for it).
pub(super) fn start_peaks(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real, mirrored: bool) -> Result<Vec<([Real; 2], usize, Real)>> {
    let (from, _) = refutation_window(env);
    let points: Vec<[Real; 2]> = box_starts(env).collect();
    let mut e = engine(veh, controller, env, u0, kappa, mirrored, [0.0, 0.0], points.len())?;
    for (i, p) in points.iter().enumerate() {
        e.reset_edited(i, 0, |sc| {
            sc.lateral_offset = p[0];
            sc.heading_error = p[1];
        })?;
    }
    let peaks = e.lateral_peaks(g, from)?;
    Ok(points.into_iter().zip(peaks).map(|(p, (ran, peak))| (p, ran, peak)).collect())
}

/// The engine's per-period trace ([`TRACE_NAMES`](crate::engine::TRACE_NAMES)) of the episode of [`refutes`] from the
/// start `point = (l_n, theta)` (lateral offset, heading error relative to the tangent), with
/// fixed gains `g`, up to the settling time plus [`REFUTE_AFTER`] or an early end.
#[allow(clippy::too_many_arguments)]
pub fn trace(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real, mirrored: bool, point: [Real; 2]) -> Result<Vec<[Real; TRACE_DIM]>> {
    let mut e = engine(veh, controller, env, u0, kappa, mirrored, point, 1)?;
    // a trace that is never asked to stop runs to the end
    e.trace_rows(0, g, &mut || false)?.ok_or_else(|| Error::State("the refutation's trace stopped early".into()))
}

/// An engine of `n` envs, reset (stream 0), on the refutation's path (a circle of radius
/// `1 / kappa`, or a line) at speed `u0`, every env starting at `point = (l_n, theta)`, with
/// the envelope's control period and paper-force scale, no current or random force, until
/// the settling time plus [`REFUTE_AFTER`].
#[allow(clippy::too_many_arguments)]
fn engine(veh: &Vehicle, controller: Controller, env: &Envelope, u0: Real, kappa: Real, mirrored: bool, point: [Real; 2], n: usize) -> Result<Engine> {
    let family = if kappa > 0.0 { Family::Circle } else { Family::Line };
    let zero = StartRegion { lateral: 0.0, heading: 0.0 };
    let mut s = suite(family, env.paper_force > 0.0, &zero)?;
    s.vehicle = veh.clone();
    s.control_period = env.control_period;
    s.duration = env.settle_time + REFUTE_AFTER;
    s.u_cmd = Range { lo: u0, hi: u0 };
    s.paper_force = Range { lo: env.paper_force, hi: env.paper_force };
    s.corridor = super::search::BLOW_UP;
    s.lateral_offset = Range { lo: point[0], hi: point[0] };
    s.heading_error = Range { lo: point[1], hi: point[1] };
    if kappa > 0.0 {
        s.path_size = Range { lo: 1.0 / kappa, hi: 1.0 / kappa };
        s.direction = if mirrored { Direction::Ccw } else { Direction::Cw };
    }
    let cfg = EngineConfig { threads: Some(1), controller, autoreset: Autoreset::Disabled, ..Default::default() };
    let mut e = Engine::new(s, n, cfg)?;
    let mut obs = vec![0f32; n * OBS_DIM];
    e.reset(Some(&vec![0; n]), None, &mut obs)?;
    Ok(e)
}
