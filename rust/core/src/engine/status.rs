//! Typed per-env views of the engine's state for callers outside the crate (the binding,
//! tests, examples): the block lanes and env records stay internal.

use super::observe::certified_now;
use super::*;

/// One environment at its current state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvStatus {
    /// Time into the episode (s): samples simulated times the control period.
    pub time: Real,
    /// Samples (control periods) simulated in the episode.
    pub samples: u64,
    /// Decision steps into the episode.
    pub decision: u32,
    /// Whether the episode has ended.
    pub done: bool,
    /// Why the current episode ended ([`kernel::END_REASONS`] code; running while it runs).
    pub end_reason: u8,
    /// Why the last ended episode ended (kept across resets).
    pub last_end_reason: u8,
    /// Whether the gains in use are certified at the commanded speed in force now.
    pub certified: bool,
    /// North position (m).
    pub x: Real,
    /// East position (m).
    pub y: Real,
    /// Heading (rad, wrapped).
    pub psi: Real,
    /// Surge speed (m/s).
    pub u: Real,
    /// Sway speed (m/s).
    pub v: Real,
    /// Yaw rate (rad/s).
    pub r: Real,
    /// Virtual-target arc length (m).
    pub s: Real,
    /// Current speed (m/s).
    pub current_speed: Real,
}

/// The scenario of an env's current episode and its stream ids.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScenarioRow {
    /// [`crate::suite::SCENARIO_NAMES`] values.
    pub values: [Real; NUM_SCENARIO],
    /// Stream seed.
    pub seed: u64,
    /// Episode index in the stream.
    pub episode: u64,
}

impl Engine {
    /// The status of every env.
    pub fn status(&self) -> Vec<EnvStatus> {
        let t = self.ctx.t;
        self.visit(|_, b, l, sc| EnvStatus {
            time: b.k[l] * t,
            samples: b.k[l].max(0.0) as u64,
            decision: b.decision[l],
            done: b.done[l],
            end_reason: b.end_reason[l],
            last_end_reason: b.last_end_reason[l],
            certified: certified_now(b, l, sc, t) > 0.5,
            x: b.x[l],
            y: b.y[l],
            psi: b.psi[l],
            u: b.u[l],
            v: b.v[l],
            r: b.r[l],
            s: b.s[l],
            current_speed: b.cur_v[l],
        })
    }

    /// Metrics of every env's current episode so far ([`kernel::METRIC_NAMES`] order).
    pub fn running_metrics(&self) -> Vec<[Real; kernel::NUM_METRICS]> {
        let t = self.ctx.t;
        self.visit(|_, b, l, _| kernel::metrics_of(b, l, t))
    }

    /// The scenario and stream ids of every env's current episode.
    pub fn scenario_rows(&self) -> Vec<ScenarioRow> {
        self.visit(|_, _, _, sc| ScenarioRow { values: sc.scenario.values(), seed: sc.seed, episode: sc.episode })
    }

    /// The gains every env uses ([`crate::control::GAIN_NAMES`] order).
    pub fn gains(&self) -> Vec<[Real; NUM_GAINS]> {
        self.visit(|_, _, _, sc| sc.gains)
    }
}
