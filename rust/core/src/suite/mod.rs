//! Scenario suites: TOML files of scenario ranges (docs/model.md section 9) plus an episode
//! count and a base seed, and the per-episode scenario sampler.
//!
//! A range is written either as a number (a point) or as `[low, high]`. Episode `j` of a stream
//! seeded with `seed` samples its scenario from `Xoshiro256++` seeded with
//! `stream_seed(seed, j)`; the same generator then drives that episode's ocean current, so an
//! episode depends only on `(suite, seed, j)`. Paths are built with the crate's own
//! deterministic `sincos`/`atan2`, never the platform libm, so they are identical everywhere. A suite evaluation runs episode 0 of the streams
//! `base_seed + i`, `i = 0 .. episodes`.

use std::path::PathBuf;

use crate::path::{Path, PathKind};
use crate::vehicle::Vehicle;
use crate::Real;

mod file;
mod sample;
pub mod schema;
#[cfg(test)]
mod tests;

pub use sample::{episode_rng, stream_seed, uniform};

/// Built-in suites: (name, TOML text).
pub const BUILTIN_SUITES: &[(&str, &str)] = &[
    ("paper", include_str!("../../suites/paper.toml")),
    ("train", include_str!("../../suites/train.toml")),
    ("test", include_str!("../../suites/test.toml")),
    ("stress", include_str!("../../suites/stress.toml")),
];

/// Every key a suite file may contain (dotted), for override validation: the paths of
/// [`schema::SUITE_FIELDS`] (a test checks they agree).
pub const SUITE_KEYS: &[&str] = &[
    "name",
    "description",
    "episodes",
    "base_seed",
    "vehicle",
    "duration",
    "control_period",
    "substeps",
    "paper_mode",
    "corridor",
    "path.kinds",
    "path.size",
    "path.direction",
    "speed.u_cmd",
    "speed.k_u",
    "speed.step_probability",
    "speed.step_time",
    "speed.u_cmd_after",
    "current.speed",
    "current.direction_deg",
    "current.mu",
    "current.sigma_speed",
    "current.sigma_direction",
    "current.max_speed",
    "start.along_offset",
    "start.lateral_offset",
    "start.heading_error_deg",
    "disturbance.paper_force",
    "disturbance.random_force",
];

/// A closed interval `[lo, hi]` sampled uniformly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub lo: Real,
    /// Upper end.
    pub hi: Real,
}

/// Direction of travel of generated paths.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Clockwise (first turn to the right).
    Cw,
    /// Counter-clockwise.
    Ccw,
    /// Either, with probability 1/2.
    Random,
}

/// A validated suite.
#[derive(Debug, Clone)]
pub struct Suite {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// Episodes of a suite evaluation.
    pub episodes: u64,
    /// Seed of episode 0; episode i uses `base_seed + i`.
    pub base_seed: u64,
    /// The vehicle as written (built-in name or path; its name when given inline).
    pub vehicle_name: String,
    /// The resolved vehicle.
    pub vehicle: Vehicle,
    /// Episode length (s).
    pub duration: Real,
    /// Control period T (s).
    pub control_period: Real,
    /// RK4 substeps per control period.
    pub substeps: u32,
    /// Paper mode: no anti-windup.
    pub paper_mode: bool,
    /// |l_n| beyond this ends the episode as diverged (m).
    pub corridor: Real,
    /// Path kinds drawn uniformly.
    pub path_kinds: Vec<PathKind>,
    /// Path size (m): circle radius, lawnmower turn radius, sinusoid wavelength / 4, spline step / 2.
    pub path_size: Range,
    /// Travel direction.
    pub direction: Direction,
    /// Commanded surge speed (m/s).
    pub u_cmd: Range,
    /// Surge loop gain k_u (1/s).
    pub k_u: Real,
    /// Probability that the commanded speed steps during the episode.
    pub step_probability: Real,
    /// Time of the speed step (s).
    pub step_time: Range,
    /// Commanded speed after the step (m/s).
    pub u_cmd_after: Range,
    /// Mean current speed (m/s).
    pub current_speed: Range,
    /// Mean current direction (rad).
    pub current_direction: Range,
    /// Mean-reversion rate mu of the current processes (1/s).
    pub current_mu: Real,
    /// Noise intensity of the current speed (m/s/sqrt(s)).
    pub sigma_speed: Real,
    /// Noise intensity of the current direction (rad/sqrt(s)).
    pub sigma_direction: Real,
    /// Current speed clip V_max (m/s).
    pub max_speed: Real,
    /// Start offset along the path tangent (m).
    pub along_offset: Range,
    /// Start offset across the path (m, positive to starboard).
    pub lateral_offset: Range,
    /// Start heading error (rad).
    pub heading_error: Range,
    /// Scale of the paper's disturbance force.
    pub paper_force: Range,
    /// Amplitude of the random sum-of-sinusoids force (N).
    pub random_force: Range,
    /// The TOML table this suite was built from (for overrides and serialisation).
    pub table: toml::Table,
    /// Directory relative vehicle paths are resolved against.
    pub base_dir: Option<PathBuf>,
    /// [`Suite::max_pieces`], computed on first use.
    pub(crate) max_pieces: std::sync::OnceLock<usize>,
}

/// One episode's scenario: what the suite draws for it (the engine keeps it in each env's
/// record beside the kernel's runtime fields).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Scenario {
    /// Path kind code.
    pub path_kind: usize,
    /// Path size (m).
    pub path_size: Real,
    /// +1 clockwise, -1 counter-clockwise.
    pub direction: Real,
    /// Commanded speed (m/s).
    pub u_cmd: Real,
    /// Speed-step time (s; infinite for none).
    pub step_time: Real,
    /// Commanded speed after the step.
    pub u_cmd_after: Real,
    /// Mean current speed.
    pub current_speed: Real,
    /// Mean current direction (rad).
    pub current_direction: Real,
    /// Start offsets.
    pub along_offset: Real,
    /// Start offsets.
    pub lateral_offset: Real,
    /// Start heading error (rad).
    pub heading_error: Real,
    /// Paper force scale.
    pub paper_force: Real,
    /// Random force amplitude (N).
    pub random_force: Real,
    /// Random force components per axis (X, Y, N) and term: (amplitude N or N m, rad/s, rad).
    pub rf: [[Real; 3]; 6],
    /// The path.
    pub path: Path,
}

/// Names of the scenario parameters reported per episode (same order as [`Scenario::values`]).
pub const SCENARIO_NAMES: &[&str] = &[
    "path_kind",
    "path_size",
    "path_length",
    "direction",
    "u_cmd",
    "speed_step_time",
    "u_cmd_after",
    "current_speed",
    "current_direction",
    "along_offset",
    "lateral_offset",
    "heading_error",
    "paper_force",
    "random_force",
];

impl Scenario {
    /// Values in [`SCENARIO_NAMES`] order (no step: NaN step time).
    pub fn values(&self) -> [Real; 14] {
        [
            self.path_kind as Real,
            self.path_size,
            self.path.length,
            self.direction,
            self.u_cmd,
            if self.step_time.is_finite() { self.step_time } else { Real::NAN },
            self.u_cmd_after,
            self.current_speed,
            self.current_direction,
            self.along_offset,
            self.lateral_offset,
            self.heading_error,
            self.paper_force,
            self.random_force,
        ]
    }
}
