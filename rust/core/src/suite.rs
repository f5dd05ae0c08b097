//! Scenario suites: TOML files of scenario ranges (docs/model.md section 9) plus an episode
//! count and a base seed, and the per-episode scenario sampler.
//!
//! A range is written either as a number (a point) or as `[low, high]`. Episode `j` of a stream
//! seeded with `seed` samples its scenario from `Xoshiro256++` seeded with
//! `stream_seed(seed, j)`; the same generator then drives that episode's ocean current, so an
//! episode depends only on `(suite, seed, j)`. Paths are built with the crate's own
//! deterministic `sincos`/`atan2`, never the platform libm, so they are identical everywhere. A suite evaluation runs episode 0 of the streams
//! `base_seed + i`, `i = 0 .. episodes`.

use std::path::{Path as FsPath, PathBuf};

use rand_xoshiro::rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::path::{Path, PathKind, PATH_KIND_NAMES};
use crate::vehicle::Vehicle;
use crate::Real;

pub mod schema;

/// Built-in suites: (name, TOML text).
pub const BUILTIN_SUITES: &[(&str, &str)] = &[
    ("paper", include_str!("../suites/paper.toml")),
    ("train", include_str!("../suites/train.toml")),
    ("test", include_str!("../suites/test.toml")),
    ("stress", include_str!("../suites/stress.toml")),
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

impl Range {
    fn sample(&self, rng: &mut Xoshiro256PlusPlus) -> Real {
        let u = uniform(rng);
        self.lo + (self.hi - self.lo) * u
    }
}

/// Uniform in [0, 1) from the top 53 bits of the generator (portable, exact).
pub fn uniform(rng: &mut Xoshiro256PlusPlus) -> Real {
    (rng.next_u64() >> 11) as Real * (1.0 / 9_007_199_254_740_992.0)
}

/// The seed of episode `episode` of the stream `seed` (SplitMix64 finaliser of both).
pub fn stream_seed(seed: u64, episode: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    mix(seed ^ mix(episode.wrapping_add(0x5151_5151)))
}

/// The generator of episode `episode` of stream `seed`.
pub fn episode_rng(seed: u64, episode: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(stream_seed(seed, episode))
}

#[derive(Deserialize, Serialize, Clone)]
#[serde(untagged)]
enum RangeRepr {
    Point(Real),
    Pair(Vec<Real>),
}

/// The `vehicle` field: a built-in name or file path, or the vehicle's parameters inline (a
/// `[vehicle]` table in vehicle-file form, as [`Suite::to_toml`] writes it).
#[derive(Deserialize, Serialize)]
#[serde(untagged)]
enum VehicleRepr {
    Name(String),
    Inline(toml::Table),
}

#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct PathSec {
    kinds: Vec<String>,
    size: RangeRepr,
    direction: String,
}
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct SpeedSec {
    u_cmd: RangeRepr,
    k_u: Real,
    step_probability: Real,
    step_time: RangeRepr,
    u_cmd_after: RangeRepr,
}
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct CurrentSec {
    speed: RangeRepr,
    direction_deg: RangeRepr,
    mu: Real,
    sigma_speed: Real,
    sigma_direction: Real,
    max_speed: Real,
}
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct StartSec {
    along_offset: RangeRepr,
    lateral_offset: RangeRepr,
    heading_error_deg: RangeRepr,
}
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct DistSec {
    paper_force: RangeRepr,
    random_force: RangeRepr,
}
#[derive(Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: String,
    #[serde(default)]
    description: String,
    episodes: i64,
    base_seed: i64,
    vehicle: VehicleRepr,
    duration: Real,
    control_period: Real,
    substeps: i64,
    paper_mode: bool,
    corridor: Real,
    path: PathSec,
    speed: SpeedSec,
    current: CurrentSec,
    start: StartSec,
    disturbance: DistSec,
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

fn range(source: &str, field: &str, r: &RangeRepr) -> Result<Range> {
    let (lo, hi) = match r {
        RangeRepr::Point(v) => (*v, *v),
        RangeRepr::Pair(v) if v.len() == 2 => (v[0], v[1]),
        RangeRepr::Pair(v) => return Err(Error::config(source, field, format!("a range is a number or [low, high], got {} numbers", v.len()))),
    };
    if !lo.is_finite() || !hi.is_finite() {
        return Err(Error::config(source, field, format!("must be finite, got [{lo}, {hi}]")));
    }
    if lo > hi {
        return Err(Error::config(source, field, format!("low {lo} > high {hi}")));
    }
    Ok(Range { lo, hi })
}

fn check(source: &str, field: &str, ok: bool, msg: impl Into<String>) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::config(source, field, msg))
    }
}

impl Suite {
    /// A built-in suite.
    pub fn builtin(name: &str) -> Result<Suite> {
        let (_, text) = BUILTIN_SUITES.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            let names: Vec<_> = BUILTIN_SUITES.iter().map(|(n, _)| *n).collect();
            Error::config("<builtin>", "suite", format!("unknown suite `{name}` (built-in: {})", names.join(", ")))
        })?;
        Suite::from_toml(text, &format!("<builtin {name}>"), None)
    }

    /// Load a suite file (relative vehicle paths resolve against its directory).
    pub fn load(path: &str) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io { path: path.to_string(), msg: e.to_string() })?;
        let dir = FsPath::new(path).parent().map(|p| p.to_path_buf());
        Suite::from_toml(&text, path, dir)
    }

    /// Parse and validate.
    pub fn from_toml(text: &str, source: &str, base_dir: Option<PathBuf>) -> Result<Suite> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Parse { source_name: source.into(), msg: e.to_string() })?;
        Suite::from_table(table, source, base_dir)
    }

    /// Parse and validate a table: unknown fields are refused all at once, missing fields take
    /// their defaults ([`schema::SUITE_FIELDS`]); the suite keeps the completed table.
    fn from_table(mut table: toml::Table, source: &str, base_dir: Option<PathBuf>) -> Result<Suite> {
        schema::resolve(&mut table, source)?;
        let f: SuiteFile = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| Error::Parse { source_name: source.into(), msg: e.to_string() })?;
        let s = source;
        check(s, "name", !f.name.trim().is_empty(), "must not be empty")?;
        check(s, "episodes", f.episodes >= 1 && f.episodes <= 1_000_000_000, format!("must be in [1, 1e9], got {}", f.episodes))?;
        check(s, "base_seed", f.base_seed >= 0, format!("must be >= 0, got {}", f.base_seed))?;
        check(s, "duration", f.duration.is_finite() && f.duration > 0.0 && f.duration <= 1e5, format!("must be in (0, 1e5] s, got {}", f.duration))?;
        check(
            s,
            "control_period",
            f.control_period.is_finite() && f.control_period >= 1e-3 && f.control_period <= 1.0,
            format!("must be in [0.001, 1] s, got {}", f.control_period),
        )?;
        let samples = (f.duration / f.control_period).round();
        check(s, "duration", (1.0..=1e7).contains(&samples), format!("gives {samples} samples (1 .. 1e7 allowed)"))?;
        check(s, "substeps", (1..=100).contains(&f.substeps), format!("must be in [1, 100], got {}", f.substeps))?;
        check(s, "corridor", f.corridor > 0.0 && f.corridor <= 1e6, format!("must be in (0, 1e6] m, got {}", f.corridor))?;
        check(s, "path.kinds", !f.path.kinds.is_empty(), "must list at least one path kind")?;
        let mut kinds = Vec::new();
        for k in &f.path.kinds {
            kinds.push(PathKind::from_name(k).ok_or_else(|| {
                Error::config(s, "path.kinds", format!("unknown path kind `{k}` (known: {})", PATH_KIND_NAMES.join(", ")))
            })?);
        }
        let size = range(s, "path.size", &f.path.size)?;
        check(s, "path.size", size.lo >= 1.0 && size.hi <= 1e4, format!("must lie in [1, 1e4] m, got [{}, {}]", size.lo, size.hi))?;
        let direction = match f.path.direction.as_str() {
            "cw" => Direction::Cw,
            "ccw" => Direction::Ccw,
            "random" => Direction::Random,
            other => return Err(Error::config(s, "path.direction", format!("must be cw, ccw or random, got `{other}`"))),
        };
        let u_cmd = range(s, "speed.u_cmd", &f.speed.u_cmd)?;
        check(s, "speed.u_cmd", u_cmd.lo > 0.0 && u_cmd.hi <= 20.0, format!("must lie in (0, 20] m/s, got [{}, {}]", u_cmd.lo, u_cmd.hi))?;
        check(s, "speed.k_u", f.speed.k_u.is_finite() && f.speed.k_u > 0.0 && f.speed.k_u <= 1e3, format!("must be in (0, 1000], got {}", f.speed.k_u))?;
        check(
            s,
            "speed.step_probability",
            (0.0..=1.0).contains(&f.speed.step_probability),
            format!("must be in [0, 1], got {}", f.speed.step_probability),
        )?;
        let step_time = range(s, "speed.step_time", &f.speed.step_time)?;
        check(s, "speed.step_time", step_time.lo >= 0.0, "must be >= 0")?;
        let u_after = range(s, "speed.u_cmd_after", &f.speed.u_cmd_after)?;
        check(s, "speed.u_cmd_after", u_after.lo > 0.0 && u_after.hi <= 20.0, format!("must lie in (0, 20] m/s, got [{}, {}]", u_after.lo, u_after.hi))?;
        let cs = range(s, "current.speed", &f.current.speed)?;
        check(s, "current.speed", cs.lo >= 0.0 && cs.hi <= 10.0, format!("must lie in [0, 10] m/s, got [{}, {}]", cs.lo, cs.hi))?;
        let cd = range(s, "current.direction_deg", &f.current.direction_deg)?;
        check(s, "current.direction_deg", cd.lo >= -720.0 && cd.hi <= 720.0, "must lie in [-720, 720] deg")?;
        let c = &f.current;
        for (name, v) in [("current.mu", c.mu), ("current.sigma_speed", c.sigma_speed), ("current.sigma_direction", c.sigma_direction), ("current.max_speed", c.max_speed)] {
            check(s, name, v.is_finite() && (0.0..=100.0).contains(&v), format!("must be in [0, 100], got {v}"))?;
        }
        check(s, "current.mu", c.mu * f.control_period <= 1.0, "mu * control_period must be <= 1")?;
        check(s, "current.max_speed", c.max_speed >= cs.hi, format!("must be >= the largest mean current speed {}", cs.hi))?;
        let along = range(s, "start.along_offset", &f.start.along_offset)?;
        let lateral = range(s, "start.lateral_offset", &f.start.lateral_offset)?;
        let herr = range(s, "start.heading_error_deg", &f.start.heading_error_deg)?;
        for (name, r, lim) in [("start.along_offset", along, 1e4), ("start.lateral_offset", lateral, 1e4), ("start.heading_error_deg", herr, 180.0)] {
            check(s, name, r.lo >= -lim && r.hi <= lim, format!("must lie in [-{lim}, {lim}]"))?;
        }
        let pf = range(s, "disturbance.paper_force", &f.disturbance.paper_force)?;
        let rf = range(s, "disturbance.random_force", &f.disturbance.random_force)?;
        for (name, r) in [("disturbance.paper_force", pf), ("disturbance.random_force", rf)] {
            check(s, name, r.lo >= 0.0 && r.hi <= 1e4, "must lie in [0, 1e4]")?;
        }
        let (vehicle, vehicle_name) = match &f.vehicle {
            VehicleRepr::Name(name) => {
                let v = Vehicle::resolve(name, base_dir.as_deref()).map_err(|e| match e {
                    Error::Config { msg, .. } => Error::config(s, "vehicle", msg),
                    other => other,
                })?;
                (v, name.clone())
            }
            VehicleRepr::Inline(t) => {
                let text = toml::to_string(t).map_err(|e| Error::config(s, "vehicle", format!("cannot read the inline vehicle table: {e}")))?;
                let v = Vehicle::from_toml(&text, s).map_err(|e| match e {
                    Error::Config { field, msg, .. } => Error::config(s, &format!("vehicle.{field}"), msg),
                    Error::Parse { msg, .. } => Error::config(s, "vehicle", msg),
                    other => other,
                })?;
                let name = v.name.clone();
                (v, name)
            }
        };
        // the integration step must be one RK4 can take on this vehicle
        let u_top = u_cmd.hi.max(u_after.hi);
        let h = f.control_period / f.substeps as Real;
        let h_max = vehicle.rk4_max_step(u_top);
        if h > h_max {
            let need = (f.control_period / h_max).ceil();
            return Err(Error::config(
                s,
                "control_period / substeps",
                format!(
                    "the RK4 step control_period / substeps = {} / {} = {h} s is larger than the largest stable step {h_max:.6} s of vehicle `{}` at {:.3} m/s (docs/CONVENTIONS.md, \"Integration step\"): use substeps >= {need} or a shorter control_period",
                    f.control_period,
                    f.substeps,
                    vehicle.name,
                    u_top.min(vehicle.top_speed()),
                ),
            ));
        }
        Ok(Suite {
            name: f.name,
            description: f.description,
            episodes: f.episodes as u64,
            base_seed: f.base_seed as u64,
            vehicle_name,
            vehicle,
            duration: f.duration,
            control_period: f.control_period,
            substeps: f.substeps as u32,
            paper_mode: f.paper_mode,
            corridor: f.corridor,
            path_kinds: kinds,
            path_size: size,
            direction,
            u_cmd,
            k_u: f.speed.k_u,
            step_probability: f.speed.step_probability,
            step_time,
            u_cmd_after: u_after,
            current_speed: cs,
            current_direction: Range { lo: cd.lo.to_radians(), hi: cd.hi.to_radians() },
            current_mu: c.mu,
            sigma_speed: c.sigma_speed,
            sigma_direction: c.sigma_direction,
            max_speed: c.max_speed,
            along_offset: along,
            lateral_offset: lateral,
            heading_error: Range { lo: herr.lo.to_radians(), hi: herr.hi.to_radians() },
            paper_force: pf,
            random_force: rf,
            table,
            base_dir,
            max_pieces: std::sync::OnceLock::new(),
        })
    }

    /// A copy with dotted keys replaced (`"speed.u_cmd"`, `"paper_mode"`, ...), validated.
    pub fn with_overrides(&self, overrides: &[(String, toml::Value)]) -> Result<Suite> {
        let mut table = self.table.clone();
        for (key, value) in overrides {
            if !SUITE_KEYS.contains(&key.as_str()) {
                return Err(Error::config("<overrides>", key, format!("unknown suite key (known: {})", SUITE_KEYS.join(", "))));
            }
            let mut parts: Vec<&str> = key.split('.').collect();
            let last = parts.pop().unwrap();
            let mut t = &mut table;
            for p in parts {
                t = t
                    .entry(p.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| Error::config("<overrides>", key, "not a table"))?;
            }
            t.insert(last.to_string(), value.clone());
        }
        Suite::from_table(table, "<overrides>", self.base_dir.clone())
    }

    /// The suite's table with the resolved vehicle embedded: `vehicle` is the vehicle's full
    /// parameter table (vehicle-file form), so the result names no file and loads the same
    /// vehicle from any directory.
    pub fn resolved_table(&self) -> toml::Table {
        let mut t = self.table.clone();
        // Vehicle::to_toml writes every parameter with a round-trip float format
        let v: toml::Table = self.vehicle.to_toml().parse().unwrap_or_default();
        t.insert("vehicle".into(), toml::Value::Table(v));
        t
    }

    /// The suite as TOML text ([`Suite::resolved_table`]: every field resolved, the vehicle's
    /// parameters embedded as a `[vehicle]` table): what a run's identity hashes.
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.resolved_table()).unwrap_or_default()
    }

    /// The suite as TOML text for serialisation: the fields as written, except that a vehicle
    /// that came from a file is embedded ([`Suite::resolved_table`]), so pickles, snapshots and
    /// copies made from it never resolve a vehicle path again (against another directory). A
    /// built-in vehicle stays a name.
    pub fn to_toml(&self) -> String {
        let builtin = crate::vehicle::BUILTIN_VEHICLES.iter().any(|(n, _)| *n == self.vehicle_name)
            && self.table.get("vehicle").and_then(|v| v.as_str()) == Some(self.vehicle_name.as_str());
        let t = if builtin { self.table.clone() } else { self.resolved_table() };
        toml::to_string(&t).unwrap_or_default()
    }

    /// Samples per episode.
    pub fn samples(&self) -> u32 {
        (self.duration / self.control_period).round() as u32
    }

    /// Sample episode `episode` of stream `seed`; returns the scenario and the generator that
    /// goes on to drive the episode's current.
    pub fn sample(&self, seed: u64, episode: u64) -> (Scenario, Xoshiro256PlusPlus) {
        let mut sc = Scenario::default();
        let mut rng = episode_rng(seed, episode);
        self.sample_into(&mut rng, &mut sc);
        (sc, rng)
    }

    /// Sample a scenario into `sc` (reusing its path allocation).
    pub fn sample_into(&self, rng: &mut Xoshiro256PlusPlus, sc: &mut Scenario) {
        let nk = self.path_kinds.len();
        let ki = ((uniform(rng) * nk as Real) as usize).min(nk - 1);
        let kind = self.path_kinds[ki];
        sc.path_kind = kind.code();
        sc.path_size = self.path_size.sample(rng);
        let d = uniform(rng);
        let cw = match self.direction {
            Direction::Cw => true,
            Direction::Ccw => false,
            Direction::Random => d < 0.5,
        };
        sc.direction = if cw { 1.0 } else { -1.0 };
        sc.u_cmd = self.u_cmd.sample(rng);
        let p = uniform(rng);
        let st = self.step_time.sample(rng);
        let ua = self.u_cmd_after.sample(rng);
        if p < self.step_probability {
            sc.step_time = st;
            sc.u_cmd_after = ua;
        } else {
            sc.step_time = Real::INFINITY;
            sc.u_cmd_after = sc.u_cmd;
        }
        sc.current_speed = self.current_speed.sample(rng);
        sc.current_direction = self.current_direction.sample(rng);
        sc.along_offset = self.along_offset.sample(rng);
        sc.lateral_offset = self.lateral_offset.sample(rng);
        sc.heading_error = self.heading_error.sample(rng);
        sc.paper_force = self.paper_force.sample(rng);
        sc.random_force = self.random_force.sample(rng);
        for (j, c) in sc.rf.iter_mut().enumerate() {
            let axis_scale = if j >= 4 { 0.5 } else { 1.0 };
            c[0] = sc.random_force * axis_scale * uniform(rng);
            c[1] = 0.05 + 0.45 * uniform(rng);
            c[2] = crate::math::TAU * uniform(rng);
        }
        // path last: its draws depend on the kind. The new path's pieces go into the env's
        // existing buffer, sized for the suite's longest path: long-lived allocations stay put
        // (resident memory stays flat over millions of episodes), and the builder's temporary
        // is freed at once
        let mut pieces = std::mem::take(&mut sc.path.pieces);
        let path = self.make_path(kind, sc.path_size, cw, rng);
        pieces.clear();
        let most = self.max_pieces();
        if pieces.capacity() < most {
            // allocate and touch the whole buffer now (at the env's first reset), so that later
            // episodes neither grow it nor fault in new pages
            pieces.reserve_exact(most);
            pieces.resize(most, crate::path::Piece::default());
            pieces.clear();
        }
        pieces.extend_from_slice(&path.pieces);
        sc.path = Path { pieces, ..path };
    }

    /// The path of one episode (kind, size, direction; splines draw their turns from `rng`).
    fn make_path(&self, kind: PathKind, size: Real, cw: bool, rng: &mut Xoshiro256PlusPlus) -> Path {
        let u_max = self.u_cmd.hi.max(self.u_cmd_after.hi) + self.max_speed;
        let min_len = u_max * self.duration * 1.5 + 100.0;
        match kind {
            PathKind::Circle => Path::circle(size, cw),
            PathKind::Line => Path::line(min_len),
            PathKind::Lawnmower => Path::lawnmower(3.0 * size, size, cw, min_len),
            PathKind::Sinusoid => Path::sinusoid(0.5 * size, 4.0 * size, cw, min_len),
            PathKind::Spline => {
                let step = 2.0 * size;
                let n = (min_len / step).ceil() as usize + 2;
                let mut pts = Vec::with_capacity(n);
                let (mut x, mut y, mut h) = (0.0, 0.0, 0.0);
                pts.push([x, y]);
                let sgn = if cw { 1.0 } else { -1.0 };
                for i in 0..n {
                    // first turn follows the direction; later ones are random within +-60 deg
                    let dh = if i == 0 { sgn * 0.3 } else { (uniform(rng) * 2.0 - 1.0) * (60.0 as Real).to_radians() };
                    h += dh;
                    let (sh, ch) = crate::math::sincos(h);
                    x += step * ch;
                    y += step * sh;
                    pts.push([x, y]);
                }
                Path::spline(&pts)
            }
        }
    }

    /// The most path pieces an episode of this suite can have (its path kinds at the smallest
    /// size: the piece count grows as the size shrinks and does not depend on the draws).
    pub fn max_pieces(&self) -> usize {
        *self.max_pieces.get_or_init(|| {
            let mut rng = episode_rng(0, 0);
            self.path_kinds.iter().map(|k| self.make_path(*k, self.path_size.lo, true, &mut rng).pieces.len()).max().unwrap_or(1)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_parse() {
        for (name, _) in BUILTIN_SUITES {
            let s = Suite::builtin(name).unwrap();
            assert_eq!(&s.name, name);
            let again = Suite::from_toml(&s.to_toml(), "<rt>", None).unwrap();
            assert_eq!(again.to_toml(), s.to_toml());
        }
        let p = Suite::builtin("paper").unwrap();
        assert_eq!(p.samples(), 1000);
        assert!(p.paper_mode);
    }

    #[test]
    fn overrides_validate() {
        let s = Suite::builtin("train").unwrap();
        let o = s.with_overrides(&[("speed.u_cmd".into(), toml::Value::Float(1.5))]).unwrap();
        assert_eq!(o.u_cmd, Range { lo: 1.5, hi: 1.5 });
        let err = s.with_overrides(&[("speed.ucmd".into(), toml::Value::Float(1.5))]).unwrap_err();
        assert!(err.to_string().contains("speed.ucmd"), "{err}");
        let bad = toml::Value::Array(vec![toml::Value::Float(2.0), toml::Value::Float(1.0)]);
        let err = s.with_overrides(&[("speed.u_cmd".into(), bad)]).unwrap_err();
        assert!(err.to_string().contains("low 2 > high 1"), "{err}");
        let err = s.with_overrides(&[("paper_mode".into(), toml::Value::Float(1.0))]).unwrap_err();
        assert!(err.to_string().contains("paper_mode"), "{err}");
        let err = s.with_overrides(&[("vehicle".into(), toml::Value::String("submarine".into()))]).unwrap_err();
        assert!(err.to_string().contains("vehicle"), "{err}");
    }

    #[test]
    fn bad_files_name_the_field() {
        let text = BUILTIN_SUITES[1].1;
        for (from, to, field) in [
            ("episodes = 2000", "episodes = 0", "episodes"),
            ("duration = 100.0", "duration = -1.0", "duration"),
            ("u_cmd = [1.0, 2.0]", "u_cmd = [2.0, 1.0]", "speed.u_cmd"),
            ("u_cmd = [1.0, 2.0]", "u_cmd = [1.0, 2.0, 3.0]", "speed.u_cmd"),
            ("corridor = 30.0", "corridor = nan", "corridor"),
            ("direction = \"random\"", "direction = \"up\"", "path.direction"),
        ] {
            let err = Suite::from_toml(&text.replacen(from, to, 1), "s.toml", None).unwrap_err();
            match err {
                Error::Config { field: f, source_name, .. } => {
                    assert_eq!(f, field);
                    assert_eq!(source_name, "s.toml");
                }
                other => panic!("{from}: {other:?}"),
            }
        }
        let err = Suite::from_toml(&text.replacen("kinds = [", "kinds = [\"zigzag\", ", 1), "s.toml", None).unwrap_err();
        assert!(err.to_string().contains("zigzag"));
        // an inline vehicle is validated with its dotted field named
        let s = Suite::builtin("train").unwrap();
        let bad = s.resolved_toml().replacen("m = 30.48", "m = -1.0", 1);
        let err = Suite::from_toml(&bad, "s.toml", None).unwrap_err();
        assert!(err.to_string().contains("vehicle.rigid_body.m"), "{err}");
    }

    #[test]
    fn unstable_integration_steps_are_refused() {
        let s = Suite::builtin("train").unwrap();
        let o = |cp: f64, sub: i64| s.with_overrides(&[("control_period".into(), toml::Value::Float(cp)), ("substeps".into(), toml::Value::Integer(sub)), ("duration".into(), toml::Value::Float(100.0))]);
        let err = o(1.0, 1).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("control_period") && text.contains("substeps") && text.contains("largest stable step"), "{text}");
        assert!(text.contains("substeps >= 2"), "{text}");
        o(1.0, 2).unwrap();
        o(0.1, 1).unwrap();
        for (name, _) in BUILTIN_SUITES {
            let b = Suite::builtin(name).unwrap();
            assert!(b.control_period / b.substeps as Real <= b.vehicle.rk4_max_step(b.u_cmd.hi.max(b.u_cmd_after.hi)));
            for veh in crate::vehicle::BUILTIN_VEHICLES {
                b.with_overrides(&[("vehicle".into(), toml::Value::String(veh.0.into()))]).unwrap();
            }
        }
    }

    #[test]
    fn to_toml_embeds_the_resolved_vehicle() {
        let dir = std::env::temp_dir().join(format!("rovtune-suite-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let veh = crate::vehicle::BUILTIN_VEHICLES[0].1.replacen("Izz = 3.45", "Izz = 4.25", 1);
        std::fs::write(dir.join("my_vehicle.toml"), veh).unwrap();
        let text = BUILTIN_SUITES[1].1.replacen("vehicle = \"remus100\"", "vehicle = \"my_vehicle.toml\"", 1);
        std::fs::write(dir.join("s.toml"), text).unwrap();
        let s = Suite::load(&dir.join("s.toml").to_string_lossy()).unwrap();
        assert_eq!(s.vehicle.Izz, 4.25);
        let again = Suite::from_toml(&s.to_toml(), "<elsewhere>", None).unwrap();
        assert_eq!(again.vehicle, s.vehicle);
        assert_eq!(again.to_toml(), s.to_toml());
        assert!(!s.to_toml().contains("my_vehicle.toml"));
        assert_eq!(s.resolved_toml(), s.to_toml());
        // a built-in vehicle stays a name in to_toml, and is embedded in resolved_toml
        let b = Suite::builtin("train").unwrap();
        assert!(b.to_toml().contains("vehicle = \"remus100\""));
        let r = Suite::from_toml(&b.resolved_toml(), "<r>", None).unwrap();
        assert_eq!(r.vehicle, b.vehicle);
        assert_eq!(r.resolved_toml(), b.resolved_toml());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sampling_is_deterministic_and_in_range() {
        let s = Suite::builtin("train").unwrap();
        for seed in 0..200u64 {
            let (a, _) = s.sample(seed, 0);
            let (b, _) = s.sample(seed, 0);
            assert_eq!(a.values().map(f64::to_bits), b.values().map(f64::to_bits));
            assert!(a.u_cmd >= 1.0 && a.u_cmd <= 2.0);
            assert!(a.current_speed <= 0.5);
            assert!(a.lateral_offset.abs() <= 10.0);
            assert!(a.path.length > 0.0);
        }
        let (a, _) = s.sample(1, 0);
        let (b, _) = s.sample(1, 1);
        assert_ne!(a.u_cmd, b.u_cmd);
    }

    /// Dotted leaf keys of a table (the `vehicle` value is one leaf).
    fn leaf_keys(t: &toml::Table) -> Vec<String> {
        let mut out = Vec::new();
        for (k, v) in t {
            match v.as_table() {
                Some(sec) if k != "vehicle" => out.extend(sec.keys().map(|kk| format!("{k}.{kk}"))),
                _ => out.push(k.clone()),
            }
        }
        out.sort();
        out
    }

    #[test]
    fn every_parsed_field_has_a_schema_row() {
        // the fields the typed parser reads, from serialising what it parsed (a field added to
        // SuiteFile without a SUITE_FIELDS row shows up here)
        let t = schema::default_table();
        let f: SuiteFile = toml::Value::Table(t.clone()).try_into().unwrap();
        let parsed = leaf_keys(&toml::Table::try_from(&f).unwrap());
        let mut documented: Vec<String> = schema::SUITE_FIELDS.iter().map(|f| f.path.to_string()).collect();
        documented.sort();
        assert_eq!(parsed, documented);
        let mut keys: Vec<String> = SUITE_KEYS.iter().map(|k| k.to_string()).collect();
        keys.sort();
        assert_eq!(keys, documented);
        assert_eq!(leaf_keys(&t), documented);
    }

    #[test]
    fn builtin_suites_are_complete_and_unchanged_by_defaults() {
        for (name, text) in BUILTIN_SUITES {
            let raw: toml::Table = text.parse().unwrap();
            let s = Suite::builtin(name).unwrap();
            assert_eq!(s.table, raw, "{name}: a default was filled into a built-in suite");
            assert!(schema::unknown_fields(&raw).is_empty());
        }
    }

    #[test]
    fn a_two_line_suite_loads_with_the_defaults() {
        let s = Suite::from_toml("[path]\nkinds = [\"circle\", \"line\"]\n", "s.toml", None).unwrap();
        assert_eq!(s.path_kinds, vec![PathKind::Circle, PathKind::Line]);
        assert_eq!(s.name, "custom");
        assert_eq!(s.episodes, 100);
        assert_eq!(s.vehicle_name, "remus100");
        let train = Suite::builtin("train").unwrap();
        assert_eq!((s.u_cmd, s.current_speed, s.heading_error, s.duration), (train.u_cmd, train.current_speed, train.heading_error, train.duration));
        // the completed table round-trips
        let again = Suite::from_toml(&s.resolved_toml(), "<rt>", None).unwrap();
        assert_eq!(again.resolved_toml(), s.resolved_toml());
        let empty = Suite::from_toml("", "e.toml", None).unwrap();
        assert_eq!(empty.table, schema::default_table());
        assert_eq!(empty.path_kinds.len(), 4);
    }

    #[test]
    fn unknown_fields_are_reported_at_once() {
        let text = "nme = \"x\"\n[paths]\nkinds = [\"line\"]\n[speed]\nucmd = 1.0\nk_u = 2.0\n[current]\nspeeed = 0.1\n";
        match Suite::from_toml(text, "s.toml", None).unwrap_err() {
            Error::Config { field, msg, source_name } => {
                assert_eq!(field, "current.speeed, nme, paths, speed.ucmd");
                assert_eq!(source_name, "s.toml");
                assert!(msg.contains("unknown suite fields") && msg.contains("speed.u_cmd"), "{msg}");
            }
            other => panic!("{other:?}"),
        }
        // invalid values still name their field
        let err = Suite::from_toml("[speed]\nu_cmd = [2.0, 1.0]\n", "s.toml", None).unwrap_err();
        assert!(matches!(&err, Error::Config { field, .. } if field == "speed.u_cmd"), "{err:?}");
    }

    #[test]
    fn the_template_loads_as_the_defaults() {
        let t: toml::Table = schema::template().parse().unwrap();
        assert_eq!(t, schema::default_table());
        let s = Suite::from_toml(&schema::template(), "t.toml", None).unwrap();
        assert_eq!(s.resolved_toml(), Suite::from_toml("", "e.toml", None).unwrap().resolved_toml());
        let md = schema::markdown_table();
        assert_eq!(md.lines().count(), schema::SUITE_FIELDS.len() + 2);
    }
}
