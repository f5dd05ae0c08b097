//! The suite file schema: every field a suite file may contain, with its unit, admissible
//! range, default and meaning ([`SUITE_FIELDS`]). The parser fills in the defaults of missing
//! fields, reports every unknown field in one error, and docs/suites.md, the commented template
//! of `rovtune suite init` and the list of override keys are all generated from this table.

use crate::error::{Error, Result};

/// One field of a suite file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SuiteField {
    /// Dotted path (`"speed.u_cmd"`); a section field is `section.key`.
    pub path: &'static str,
    /// Unit (`"-"` for none).
    pub unit: &'static str,
    /// Admissible values, as the validator checks them.
    pub range: &'static str,
    /// The default, as a TOML value.
    pub default: &'static str,
    /// What the field means.
    pub meaning: &'static str,
}

const fn f(path: &'static str, unit: &'static str, range: &'static str, default: &'static str, meaning: &'static str) -> SuiteField {
    SuiteField { path, unit, range, default, meaning }
}

/// Sections (TOML tables) of a suite file, in file order.
pub const SUITE_SECTIONS: &[&str] = &["path", "speed", "current", "start", "disturbance"];

/// Every field of a suite file. A range field is a number (a point) or `[low, high]`, sampled
/// uniformly per episode. The defaults are the ranges of the built-in `train` suite (docs/model.md
/// section 9) with a shorter evaluation (100 episodes from seed 0).
pub const SUITE_FIELDS: &[SuiteField] = &[
    f("name", "-", "non-empty string", "\"custom\"", "suite name (reports, run identity)"),
    f("description", "-", "string", "\"\"", "free text shown in reports"),
    f("episodes", "-", "integer in [1, 1e9]", "100", "episodes of a suite evaluation"),
    f("base_seed", "-", "integer >= 0", "0", "episode i of an evaluation uses seed base_seed + i"),
    f("vehicle", "-", "built-in name, vehicle file path (relative to the suite file) or inline [vehicle] table", "\"remus100\"", "the vehicle (docs/model.md section 2)"),
    f("duration", "s", "(0, 1e5], and duration / control_period in [1, 1e7] samples", "100.0", "episode length"),
    f("control_period", "s", "[0.001, 1]", "0.1", "control period T (one kernel sample)"),
    f("substeps", "-", "integer in [1, 100], control_period / substeps <= the vehicle's largest stable RK4 step", "1", "RK4 substeps per control period"),
    f("paper_mode", "-", "true or false", "false", "the paper's controller without anti-windup"),
    f("corridor", "m", "(0, 1e6]", "30.0", "|cross-track error| beyond this ends the episode as diverged"),
    f("path.kinds", "-", "non-empty list of circle, line, lawnmower, sinusoid, spline", "[\"circle\", \"lawnmower\", \"sinusoid\", \"spline\"]", "path kinds, drawn uniformly per episode"),
    f("path.size", "m", "range in [1, 1e4]", "[15.0, 40.0]", "circle radius, lawnmower turn radius, sinusoid wavelength / 4, spline step / 2"),
    f("path.direction", "-", "cw, ccw or random", "\"random\"", "direction of travel (random: either with probability 1/2)"),
    f("speed.u_cmd", "m/s", "range in (0, 20]", "[1.0, 2.0]", "commanded surge speed"),
    f("speed.k_u", "1/s", "(0, 1000]", "5.0", "surge speed loop gain"),
    f("speed.step_probability", "-", "[0, 1]", "0.5", "probability that the commanded speed steps during the episode"),
    f("speed.step_time", "s", "range >= 0", "[30.0, 70.0]", "time of the speed step"),
    f("speed.u_cmd_after", "m/s", "range in (0, 20]", "[1.0, 2.0]", "commanded speed after the step"),
    f("current.speed", "m/s", "range in [0, 10]", "[0.0, 0.5]", "mean ocean current speed"),
    f("current.direction_deg", "deg", "range in [-720, 720]", "[-180.0, 180.0]", "mean ocean current direction"),
    f("current.mu", "1/s", "[0, 100], mu * control_period <= 1", "0.02", "mean-reversion rate of the current processes"),
    f("current.sigma_speed", "m/s/sqrt(s)", "[0, 100]", "0.02", "noise intensity of the current speed"),
    f("current.sigma_direction", "rad/sqrt(s)", "[0, 100]", "0.03", "noise intensity of the current direction"),
    f("current.max_speed", "m/s", "[0, 100], >= the upper end of current.speed", "0.8", "current speed clip V_max"),
    f("start.along_offset", "m", "range in [-1e4, 1e4]", "0.0", "start offset along the path tangent"),
    f("start.lateral_offset", "m", "range in [-1e4, 1e4]", "[-10.0, 10.0]", "start offset across the path (positive to starboard)"),
    f("start.heading_error_deg", "deg", "range in [-180, 180]", "[-45.0, 45.0]", "start heading error"),
    f("disturbance.paper_force", "-", "range in [0, 1e4]", "[0.0, 1.5]", "scale of the paper's disturbance force (1 = as in the paper)"),
    f("disturbance.random_force", "N", "range in [0, 1e4]", "[0.0, 2.0]", "amplitude of the random sum-of-sinusoids force"),
];

/// The field of a dotted path.
pub fn field(path: &str) -> Option<&'static SuiteField> {
    SUITE_FIELDS.iter().find(|f| f.path == path)
}

fn split(path: &str) -> (Option<&str>, &str) {
    match path.split_once('.') {
        Some((s, k)) => (Some(s), k),
        None => (None, path),
    }
}

/// The default of a field as a TOML value.
pub fn default_value(f: &SuiteField) -> toml::Value {
    let t: toml::Table = format!("v = {}", f.default).parse().expect("SUITE_FIELDS defaults are TOML values");
    t["v"].clone()
}

/// The defaults of every field, as a suite table.
pub fn default_table() -> toml::Table {
    let mut t = toml::Table::new();
    fill_defaults(&mut t);
    t
}

/// Insert the default of every field missing from `t` (sections that are not tables are left
/// alone: the typed parse reports them). Fields present are not touched, so a complete file's
/// table is unchanged.
pub fn fill_defaults(t: &mut toml::Table) {
    for f in SUITE_FIELDS {
        let (sec, key) = split(f.path);
        let target = match sec {
            None => &mut *t,
            Some(s) => match t.entry(s.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new())).as_table_mut() {
                Some(tt) => tt,
                None => continue,
            },
        };
        if !target.contains_key(key) {
            target.insert(key.to_string(), default_value(f));
        }
    }
}

/// Every key of `t` that is not a suite field (dotted, in key order), all at once; the inline
/// `vehicle` table is the vehicle parser's to check.
pub fn unknown_fields(t: &toml::Table) -> Vec<String> {
    let mut bad = Vec::new();
    for (k, v) in t {
        if SUITE_SECTIONS.contains(&k.as_str()) {
            if let Some(sec) = v.as_table() {
                for kk in sec.keys() {
                    let p = format!("{k}.{kk}");
                    if field(&p).is_none() {
                        bad.push(p);
                    }
                }
            }
        } else if field(k).is_none() {
            bad.push(k.clone());
        }
    }
    bad
}

/// Refuse unknown fields (one [`Error::Config`] whose field lists every one of them), then fill
/// in the defaults.
pub fn resolve(t: &mut toml::Table, source: &str) -> Result<()> {
    let bad = unknown_fields(t);
    if !bad.is_empty() {
        let known: Vec<&str> = SUITE_FIELDS.iter().map(|f| f.path).collect();
        return Err(Error::config(
            source,
            &bad.join(", "),
            format!("unknown suite field{} (known: {}; see docs/suites.md)", if bad.len() > 1 { "s" } else { "" }, known.join(", ")),
        ));
    }
    fill_defaults(t);
    Ok(())
}

fn escape(s: &str) -> String {
    s.replace('|', "\\|")
}

/// The field table of docs/suites.md (Markdown), generated from [`SUITE_FIELDS`].
pub fn markdown_table() -> String {
    let mut out = String::from("| field | unit | range | default | meaning |\n|---|---|---|---|---|\n");
    for f in SUITE_FIELDS {
        out.push_str(&format!("| `{}` | {} | {} | `{}` | {} |\n", f.path, escape(f.unit), escape(f.range), escape(f.default), escape(f.meaning)));
    }
    out
}

/// A commented suite file holding every field at its default (what `rovtune suite init`
/// writes): it loads as the default suite.
pub fn template() -> String {
    let mut out = String::from(
        "# A rovtune suite file (docs/suites.md). Every field is optional: the values below are\n\
         # the defaults, so delete what you do not change. A range is a number or [low, high],\n\
         # drawn uniformly per episode.\n",
    );
    let mut section: Option<&str> = None;
    for f in SUITE_FIELDS {
        let (sec, key) = split(f.path);
        if sec != section {
            if let Some(s) = sec {
                out.push_str(&format!("\n[{s}]\n"));
            }
            section = sec;
        }
        let unit = if f.unit == "-" { String::new() } else { format!("; {}", f.unit) };
        out.push_str(&format!("# {} ({}{})\n{} = {}\n", f.meaning, f.range, unit, key, f.default));
    }
    out
}
