//! Reading suites: the file's sections, their validation (each error names the field), the
//! vehicle it names or embeds, the RK4 step check, overrides and the resolved TOML.

use std::path::{Path as FsPath, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::path::{PathKind, PATH_KIND_NAMES};
use crate::vehicle::Vehicle;
use crate::Real;

use super::{schema, Direction, Range, Suite, BUILTIN_SUITES, SUITE_KEYS};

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
pub(super) struct SuiteFile {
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

impl SuiteFile {
    /// The top-level fields: name, episode count, seed, timing, substeps and corridor.
    fn check_run(&self, s: &str) -> Result<()> {
        check(s, "name", !self.name.trim().is_empty(), "must not be empty")?;
        check(s, "episodes", self.episodes >= 1 && self.episodes <= 1_000_000_000, format!("must be in [1, 1e9], got {}", self.episodes))?;
        check(s, "base_seed", self.base_seed >= 0, format!("must be >= 0, got {}", self.base_seed))?;
        check(s, "duration", self.duration.is_finite() && self.duration > 0.0 && self.duration <= 1e5, format!("must be in (0, 1e5] s, got {}", self.duration))?;
        check(
            s,
            "control_period",
            self.control_period.is_finite() && self.control_period >= 1e-3 && self.control_period <= 1.0,
            format!("must be in [0.001, 1] s, got {}", self.control_period),
        )?;
        let samples = (self.duration / self.control_period).round();
        check(s, "duration", (1.0..=1e7).contains(&samples), format!("gives {samples} samples (1 .. 1e7 allowed)"))?;
        check(s, "substeps", (1..=100).contains(&self.substeps), format!("must be in [1, 100], got {}", self.substeps))?;
        check(s, "corridor", self.corridor > 0.0 && self.corridor <= 1e6, format!("must be in (0, 1e6] m, got {}", self.corridor))
    }
}

impl PathSec {
    /// `[path]`: the kinds drawn, the size range and the direction of travel.
    fn validate(&self, s: &str) -> Result<(Vec<PathKind>, Range, Direction)> {
        check(s, "path.kinds", !self.kinds.is_empty(), "must list at least one path kind")?;
        let mut kinds = Vec::new();
        for k in &self.kinds {
            kinds.push(PathKind::from_name(k).ok_or_else(|| {
                Error::config(s, "path.kinds", format!("unknown path kind `{k}` (known: {})", PATH_KIND_NAMES.join(", ")))
            })?);
        }
        let size = range(s, "path.size", &self.size)?;
        check(s, "path.size", size.lo >= 1.0 && size.hi <= 1e4, format!("must lie in [1, 1e4] m, got [{}, {}]", size.lo, size.hi))?;
        let direction = match self.direction.as_str() {
            "cw" => Direction::Cw,
            "ccw" => Direction::Ccw,
            "random" => Direction::Random,
            other => return Err(Error::config(s, "path.direction", format!("must be cw, ccw or random, got `{other}`"))),
        };
        Ok((kinds, size, direction))
    }
}

impl SpeedSec {
    /// `[speed]`: the commanded speed, the surge gain and the speed step; returns the commanded
    /// speed, the step time and the speed after the step.
    fn validate(&self, s: &str) -> Result<(Range, Range, Range)> {
        let u_cmd = range(s, "speed.u_cmd", &self.u_cmd)?;
        check(s, "speed.u_cmd", u_cmd.lo > 0.0 && u_cmd.hi <= 20.0, format!("must lie in (0, 20] m/s, got [{}, {}]", u_cmd.lo, u_cmd.hi))?;
        check(s, "speed.k_u", self.k_u.is_finite() && self.k_u > 0.0 && self.k_u <= 1e3, format!("must be in (0, 1000], got {}", self.k_u))?;
        check(
            s,
            "speed.step_probability",
            (0.0..=1.0).contains(&self.step_probability),
            format!("must be in [0, 1], got {}", self.step_probability),
        )?;
        let step_time = range(s, "speed.step_time", &self.step_time)?;
        check(s, "speed.step_time", step_time.lo >= 0.0, "must be >= 0")?;
        let u_after = range(s, "speed.u_cmd_after", &self.u_cmd_after)?;
        check(s, "speed.u_cmd_after", u_after.lo > 0.0 && u_after.hi <= 20.0, format!("must lie in (0, 20] m/s, got [{}, {}]", u_after.lo, u_after.hi))?;
        Ok((u_cmd, step_time, u_after))
    }
}

impl CurrentSec {
    /// `[current]`: the mean speed and direction (returned, the direction in radians) and the
    /// process parameters (mean reversion checked against the control period).
    fn validate(&self, s: &str, control_period: Real) -> Result<(Range, Range)> {
        let cs = range(s, "current.speed", &self.speed)?;
        check(s, "current.speed", cs.lo >= 0.0 && cs.hi <= 10.0, format!("must lie in [0, 10] m/s, got [{}, {}]", cs.lo, cs.hi))?;
        let cd = range(s, "current.direction_deg", &self.direction_deg)?;
        check(s, "current.direction_deg", cd.lo >= -720.0 && cd.hi <= 720.0, "must lie in [-720, 720] deg")?;
        for (name, v) in [("current.mu", self.mu), ("current.sigma_speed", self.sigma_speed), ("current.sigma_direction", self.sigma_direction), ("current.max_speed", self.max_speed)] {
            check(s, name, v.is_finite() && (0.0..=100.0).contains(&v), format!("must be in [0, 100], got {v}"))?;
        }
        check(s, "current.mu", self.mu * control_period <= 1.0, "mu * control_period must be <= 1")?;
        check(s, "current.max_speed", self.max_speed >= cs.hi, format!("must be >= the largest mean current speed {}", cs.hi))?;
        Ok((cs, Range { lo: cd.lo.to_radians(), hi: cd.hi.to_radians() }))
    }
}

impl StartSec {
    /// `[start]`: the along and lateral offsets and the heading error (returned in radians).
    fn validate(&self, s: &str) -> Result<(Range, Range, Range)> {
        let along = range(s, "start.along_offset", &self.along_offset)?;
        let lateral = range(s, "start.lateral_offset", &self.lateral_offset)?;
        let herr = range(s, "start.heading_error_deg", &self.heading_error_deg)?;
        for (name, r, lim) in [("start.along_offset", along, 1e4), ("start.lateral_offset", lateral, 1e4), ("start.heading_error_deg", herr, 180.0)] {
            check(s, name, r.lo >= -lim && r.hi <= lim, format!("must lie in [-{lim}, {lim}]"))?;
        }
        Ok((along, lateral, Range { lo: herr.lo.to_radians(), hi: herr.hi.to_radians() }))
    }
}

impl DistSec {
    /// `[disturbance]`: the paper force scale and the random force amplitude.
    fn validate(&self, s: &str) -> Result<(Range, Range)> {
        let pf = range(s, "disturbance.paper_force", &self.paper_force)?;
        let rf = range(s, "disturbance.random_force", &self.random_force)?;
        for (name, r) in [("disturbance.paper_force", pf), ("disturbance.random_force", rf)] {
            check(s, name, r.lo >= 0.0 && r.hi <= 1e4, "must lie in [0, 1e4]")?;
        }
        Ok((pf, rf))
    }
}

impl VehicleRepr {
    /// The vehicle and the name the suite gives it: a built-in name or a file path (resolved
    /// against `base_dir`), or an inline table (validated with its dotted fields named).
    fn resolve(&self, s: &str, base_dir: Option<&FsPath>) -> Result<(Vehicle, String)> {
        match self {
            VehicleRepr::Name(name) => {
                let v = Vehicle::resolve(name, base_dir).map_err(|e| match e {
                    Error::Config { msg, .. } => Error::config(s, "vehicle", msg),
                    other => other,
                })?;
                Ok((v, name.clone()))
            }
            VehicleRepr::Inline(t) => {
                let text = toml::to_string(t).map_err(|e| Error::config(s, "vehicle", format!("cannot read the inline vehicle table: {e}")))?;
                let v = Vehicle::from_toml(&text, s).map_err(|e| match e {
                    Error::Config { field, msg, .. } => Error::config(s, &format!("vehicle.{field}"), msg),
                    Error::Parse { msg, .. } => Error::config(s, "vehicle", msg),
                    other => other,
                })?;
                let name = v.name.clone();
                Ok((v, name))
            }
        }
    }
}

/// The integration step `control_period / substeps` must be one RK4 can take on `vehicle` at
/// the suite's top commanded speed `u_top`.
fn check_rk4_step(s: &str, vehicle: &Vehicle, control_period: Real, substeps: i64, u_top: Real) -> Result<()> {
    let h = control_period / substeps as Real;
    let h_max = vehicle.rk4_max_step(u_top);
    if h > h_max {
        let need = (control_period / h_max).ceil();
        return Err(Error::config(
            s,
            "control_period / substeps",
            format!(
                "the RK4 step control_period / substeps = {} / {} = {h} s is larger than the largest stable step {h_max:.6} s of vehicle `{}` at {:.3} m/s (docs/CONVENTIONS.md, \"Integration step\"): use substeps >= {need} or a shorter control_period",
                control_period,
                substeps,
                vehicle.name,
                u_top.min(vehicle.top_speed()),
            ),
        ));
    }
    Ok(())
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
    /// their defaults ([`schema::SUITE_FIELDS`]); the suite keeps the completed table. The
    /// sections are checked in file order, so the first bad field is the one reported.
    fn from_table(mut table: toml::Table, source: &str, base_dir: Option<PathBuf>) -> Result<Suite> {
        schema::resolve(&mut table, source)?;
        let f: SuiteFile = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| Error::Parse { source_name: source.into(), msg: e.to_string() })?;
        let s = source;
        f.check_run(s)?;
        let (path_kinds, path_size, direction) = f.path.validate(s)?;
        let (u_cmd, step_time, u_cmd_after) = f.speed.validate(s)?;
        let (current_speed, current_direction) = f.current.validate(s, f.control_period)?;
        let (along_offset, lateral_offset, heading_error) = f.start.validate(s)?;
        let (paper_force, random_force) = f.disturbance.validate(s)?;
        let (vehicle, vehicle_name) = f.vehicle.resolve(s, base_dir.as_deref())?;
        check_rk4_step(s, &vehicle, f.control_period, f.substeps, u_cmd.hi.max(u_cmd_after.hi))?;
        let c = &f.current;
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
            path_kinds,
            path_size,
            direction,
            u_cmd,
            k_u: f.speed.k_u,
            step_probability: f.speed.step_probability,
            step_time,
            u_cmd_after,
            current_speed,
            current_direction,
            current_mu: c.mu,
            sigma_speed: c.sigma_speed,
            sigma_direction: c.sigma_direction,
            max_speed: c.max_speed,
            along_offset,
            lateral_offset,
            heading_error,
            paper_force,
            random_force,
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
}
