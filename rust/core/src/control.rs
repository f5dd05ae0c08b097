//! Gains of the heading controller and the action mapping of the tuning problem (docs/model.md section 9).
//!
//! A gain vector has [`NUM_GAINS`] entries in [`GAIN_NAMES`] order. An action in `[-1, 1]`
//! maps to a gain through its range: log-scaled ranges as `lo (hi / lo)^((a + 1) / 2)`,
//! linear ones as `lo + (hi - lo) (a + 1) / 2`. The mapping uses the deterministic
//! [`crate::math::exp`] and [`crate::math::ln`].

use crate::error::{Error, Result};
use crate::math;
use crate::simd::Flt;
use crate::Real;

/// Number of gains in a gain vector.
pub const NUM_GAINS: usize = 9;
/// Gain names, in gain-vector order.
pub const GAIN_NAMES: [&str; NUM_GAINS] = ["K", "lambda", "Ge", "Gu", "Kp", "KI", "KD", "k_N", "psi_l"];
/// Index of fuzzy `K`.
pub const G_K: usize = 0;
/// Index of `lambda`.
pub const G_LAM: usize = 1;
/// Index of `Ge` (rad).
pub const G_GE: usize = 2;
/// Index of `Gu`.
pub const G_GU: usize = 3;
/// Index of `Kp`.
pub const G_KP: usize = 4;
/// Index of `KI`.
pub const G_KI: usize = 5;
/// Index of `KD`.
pub const G_KD: usize = 6;
/// Index of guidance `k_N` (1/m).
pub const G_KN: usize = 7;
/// Index of guidance `psi_l` (rad).
pub const G_PSIL: usize = 8;

/// The paper's settings (docs/model.md section 7).
pub const PAPER_GAINS: [Real; NUM_GAINS] =
    [5.0, 0.9, 10.0 * math::PI / 180.0, 0.35, 2.0, 1.0, 2.2, 0.3, math::PI / 2.0];

/// Heading controller kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// Hybrid fuzzy P+ID (eq. 9).
    Fuzzy,
    /// Conventional PID (eq. 8): the fuzzy P+ID with a linear P term.
    Pid,
}

impl Controller {
    /// The controller's name in configuration (`"fuzzy"`, `"pid"`).
    pub fn name(self) -> &'static str {
        match self {
            Controller::Fuzzy => "fuzzy",
            Controller::Pid => "pid",
        }
    }
}

impl std::str::FromStr for Controller {
    type Err = Error;
    /// `"fuzzy"` or `"pid"`; anything else is a [`Error::Config`] of field `controller`.
    fn from_str(s: &str) -> Result<Controller> {
        match s {
            "fuzzy" => Ok(Controller::Fuzzy),
            "pid" => Ok(Controller::Pid),
            o => Err(Error::config("<engine>", "controller", format!("must be fuzzy or pid, got `{o}`"))),
        }
    }
}

/// How actions map to gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionMode {
    /// 4 actions onto the ranges of K, lambda, Ge, Gu; the rest at the paper's values.
    Absolute,
    /// 4 actions move the normalised K, lambda, Ge, Gu around the paper's values.
    Residual,
    /// 9 actions onto the ranges of all gains.
    Extended,
}

impl std::str::FromStr for ActionMode {
    type Err = Error;
    /// `"absolute"`, `"residual"` or `"extended"`; anything else is a [`Error::Config`] of
    /// field `action_mode`.
    fn from_str(s: &str) -> Result<ActionMode> {
        match s {
            "absolute" => Ok(ActionMode::Absolute),
            "residual" => Ok(ActionMode::Residual),
            "extended" => Ok(ActionMode::Extended),
            o => Err(Error::config("<engine>", "action_mode", format!("must be absolute, residual or extended, got `{o}`"))),
        }
    }
}

impl ActionMode {
    /// The mode's name in configuration (`"absolute"`, `"residual"`, `"extended"`).
    pub fn name(self) -> &'static str {
        match self {
            ActionMode::Absolute => "absolute",
            ActionMode::Residual => "residual",
            ActionMode::Extended => "extended",
        }
    }
    /// Number of actions.
    pub fn dim(self) -> usize {
        match self {
            ActionMode::Absolute | ActionMode::Residual => 4,
            ActionMode::Extended => NUM_GAINS,
        }
    }
}

/// Range of one gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainRange {
    /// Lower end.
    pub lo: Real,
    /// Upper end.
    pub hi: Real,
    /// Log-scaled.
    pub log: bool,
}

/// Default ranges: docs/model.md section 9 for the fuzzy gains; for the extended mode
/// `Kp` [0.5, 8] log, `KI` [0.05, 4] log, `KD` [0.5, 8] log, `k_N` [0.05, 1.5] log,
/// `psi_l` [0.2, pi/2] linear.
pub const DEFAULT_RANGES: [GainRange; NUM_GAINS] = [
    GainRange { lo: 1.0, hi: 12.0, log: true },
    GainRange { lo: 0.0, hi: 1.0, log: false },
    GainRange { lo: math::PI / 180.0, hi: 45.0 * math::PI / 180.0, log: true },
    GainRange { lo: 0.05, hi: 1.5, log: true },
    GainRange { lo: 0.5, hi: 8.0, log: true },
    GainRange { lo: 0.05, hi: 4.0, log: true },
    GainRange { lo: 0.5, hi: 8.0, log: true },
    GainRange { lo: 0.05, hi: 1.5, log: true },
    GainRange { lo: 0.2, hi: math::PI / 2.0, log: false },
];

impl GainRange {
    /// `ln(hi / lo)` of a log-scaled range, 0 for a linear one (what [`GainRange::gain_at`] and
    /// [`GainRange::unit_at`] take as `span`).
    #[inline]
    pub fn span(&self) -> Real {
        if self.log {
            math::ln(self.hi / self.lo)
        } else {
            0.0
        }
    }
    /// Gain for a normalised coordinate `z` in [-1, 1].
    #[inline]
    pub fn from_unit(&self, z: Real) -> Real {
        self.gain_at(z, self.span())
    }
    /// Normalised coordinate of a gain (clipped to [-1, 1]).
    #[inline]
    pub fn to_unit(&self, g: Real) -> Real {
        self.unit_at(g, self.span())
    }
    /// [`GainRange::from_unit`] with the range's [`GainRange::span`] given.
    #[inline]
    pub fn gain_at(&self, z: Real, span: Real) -> Real {
        let f = 0.5 * (z.clamp(-1.0, 1.0) + 1.0);
        if self.log {
            self.lo * math::exp(f * span)
        } else {
            self.lo + (self.hi - self.lo) * f
        }
    }
    /// [`GainRange::to_unit`] with the range's [`GainRange::span`] given (0.5 of the way for an
    /// empty range).
    #[inline]
    pub fn unit_at(&self, g: Real, span: Real) -> Real {
        let f = if self.hi > self.lo {
            if self.log {
                math::ln(g.max(Real::MIN_POSITIVE) / self.lo) / span
            } else {
                (g - self.lo) / (self.hi - self.lo)
            }
        } else {
            0.5
        };
        (2.0 * f - 1.0).clamp(-1.0, 1.0)
    }

    /// [`GainRange::gain_at`] on lanes: each lane gets exactly the scalar result (the same
    /// operations in the same order; `z` finite).
    #[inline(always)]
    pub fn gain_at_lanes<F: Flt>(&self, z: F, span: Real) -> F {
        let f = F::splat(0.5) * (z.clamp_to(F::splat(-1.0), F::splat(1.0)) + F::splat(1.0));
        if self.log {
            F::splat(self.lo) * math::exp(f * F::splat(span))
        } else {
            F::splat(self.lo) + F::splat(self.hi - self.lo) * f
        }
    }

    /// [`GainRange::unit_at`] on lanes: each lane gets exactly the scalar result (the same
    /// operations; `max` with the smallest normal as a select, [`math::ln`]'s domain check
    /// by a select; `g` finite).
    #[inline(always)]
    pub fn unit_at_lanes<F: Flt>(&self, g: F, span: Real) -> F {
        let f = if self.hi > self.lo {
            if self.log {
                let mp = F::splat(Real::MIN_POSITIVE);
                let x = F::select(g.gt(mp), g, mp) / F::splat(self.lo);
                let ok = F::and(x.finite(), x.ge(mp));
                F::select(ok, math::ln_pos(x), F::splat(Real::NAN)) / F::splat(span)
            } else {
                (g - F::splat(self.lo)) / F::splat(self.hi - self.lo)
            }
        } else {
            F::splat(0.5)
        };
        (F::splat(2.0) * f - F::splat(1.0)).clamp_to(F::splat(-1.0), F::splat(1.0))
    }
}

/// Validate a range (names the gain in errors).
pub fn check_range(name: &str, r: &GainRange) -> Result<()> {
    let ok = r.lo.is_finite() && r.hi.is_finite() && r.lo <= r.hi && (!r.log || r.lo > 0.0) && r.lo.abs() <= 1e6 && r.hi.abs() <= 1e6 && (!r.log || r.lo >= 1e-9);
    if !ok {
        return Err(Error::config("<engine>", &format!("gain_ranges.{name}"), format!("invalid range [{}, {}] (need low <= high within [-1e6, 1e6], and low >= 1e-9 for log-scaled gains)", r.lo, r.hi)));
    }
    if name == "lambda" && (r.lo < 0.0 || r.hi > 1.0) {
        return Err(Error::config("<engine>", "gain_ranges.lambda", "lambda must stay within [0, 1]"));
    }
    Ok(())
}

/// Check an absolute gain vector; the message names the gain and the environment.
pub fn check_gains(g: &[Real], env: usize) -> Result<()> {
    for (i, name) in GAIN_NAMES.iter().enumerate() {
        if !g[i].is_finite() {
            return Err(Error::action("gains", format!("env {env}: {name} = {} is not finite", g[i])));
        }
    }
    let bad = |name: &str, cond: &str| Err(Error::action("gains", format!("env {env}: {name} = {} must be {cond}", g[GAIN_NAMES.iter().position(|n| *n == name).unwrap()])));
    if g[G_K] <= 0.0 {
        return bad("K", "> 0");
    }
    if !(0.0..=1.0).contains(&g[G_LAM]) {
        return bad("lambda", "in [0, 1]");
    }
    if g[G_GE] <= 0.0 {
        return bad("Ge", "> 0");
    }
    if g[G_GU] <= 0.0 {
        return bad("Gu", "> 0");
    }
    for (idx, name) in [(G_KP, "Kp"), (G_KI, "KI"), (G_KD, "KD"), (G_KN, "k_N")] {
        if g[idx] < 0.0 {
            return bad(name, ">= 0");
        }
    }
    if !(0.0..=math::PI).contains(&g[G_PSIL]) {
        return bad("psi_l", "in [0, pi]");
    }
    Ok(())
}

/// The action mapping of an engine.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionMap {
    /// Mode.
    pub mode: ActionMode,
    /// Ranges of all gains.
    pub ranges: [GainRange; NUM_GAINS],
    /// Residual mode: largest move of a normalised gain.
    pub residual_scale: Real,
    /// Normalised coordinates of the paper gains.
    pub paper_unit: [Real; NUM_GAINS],
    /// [`GainRange::span`] of each range, precomputed.
    spans: [Real; NUM_GAINS],
}

impl ActionMap {
    /// A mapping; validates ranges and scale.
    pub fn new(mode: ActionMode, ranges: [GainRange; NUM_GAINS], residual_scale: Real) -> Result<Self> {
        for (name, r) in GAIN_NAMES.iter().zip(ranges.iter()) {
            check_range(name, r)?;
        }
        if !(residual_scale > 0.0 && residual_scale <= 2.0) {
            return Err(Error::config("<engine>", "residual_scale", format!("must be in (0, 2], got {residual_scale}")));
        }
        let spans: [Real; NUM_GAINS] = std::array::from_fn(|i| ranges[i].span());
        let paper_unit = std::array::from_fn(|i| ranges[i].unit_at(PAPER_GAINS[i], spans[i]));
        Ok(ActionMap { mode, ranges, residual_scale, paper_unit, spans })
    }

    /// Gain `i` for normalised coordinate `z` (as [`GainRange::from_unit`], span precomputed).
    #[inline]
    pub fn from_unit(&self, i: usize, z: Real) -> Real {
        self.ranges[i].gain_at(z, self.spans[i])
    }

    /// Normalised coordinate of gain `i` (as [`GainRange::to_unit`], span precomputed).
    #[inline]
    pub fn to_unit(&self, i: usize, g: Real) -> Real {
        self.ranges[i].unit_at(g, self.spans[i])
    }

    /// [`ActionMap::to_unit`] on lanes (each lane gets exactly the scalar result).
    #[inline(always)]
    pub fn to_unit_lanes<F: Flt>(&self, i: usize, g: F) -> F {
        self.ranges[i].unit_at_lanes(g, self.spans[i])
    }

    /// [`ActionMap::map`] on lanes: `a[j]` holds action `j` of every lane (validated, finite;
    /// entries from [`ActionMode::dim`] on are not read). Each lane gets exactly the scalar
    /// result.
    #[inline(always)]
    pub fn map_lanes<F: Flt>(&self, a: &[F; NUM_GAINS]) -> [F; NUM_GAINS] {
        let mut out = [F::splat(0.0); NUM_GAINS];
        for i in 0..NUM_GAINS {
            out[i] = if i < self.mode.dim() {
                let ai = a[i].clamp_to(F::splat(-1.0), F::splat(1.0));
                let z = match self.mode {
                    ActionMode::Residual => (F::splat(self.paper_unit[i]) + F::splat(self.residual_scale) * ai).clamp_to(F::splat(-1.0), F::splat(1.0)),
                    _ => ai,
                };
                self.ranges[i].gain_at_lanes(z, self.spans[i])
            } else {
                F::splat(PAPER_GAINS[i])
            };
        }
        out
    }

    /// Map one env's (already validated, finite) actions to gains.
    #[inline]
    pub fn map(&self, a: &[Real], out: &mut [Real; NUM_GAINS]) {
        let mut z = [0.0; NUM_GAINS];
        self.map_unit(a, out, &mut z);
    }

    /// [`ActionMap::map`], also giving the normalised coordinate of every gain.
    #[inline]
    pub fn map_unit(&self, a: &[Real], out: &mut [Real; NUM_GAINS], z: &mut [Real; NUM_GAINS]) {
        *out = PAPER_GAINS;
        *z = self.paper_unit;
        for i in 0..self.mode.dim() {
            z[i] = match self.mode {
                ActionMode::Residual => (self.paper_unit[i] + self.residual_scale * a[i].clamp(-1.0, 1.0)).clamp(-1.0, 1.0),
                _ => a[i].clamp(-1.0, 1.0),
            };
            out[i] = self.from_unit(i, z[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{V, W};

    #[test]
    fn lane_mapping_equals_the_scalar_one_bit_for_bit() {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut draw = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as Real / (1u64 << 53) as Real * 2.4 - 1.2 // beyond [-1, 1] too
        };
        for mode in [ActionMode::Absolute, ActionMode::Residual, ActionMode::Extended] {
            let m = ActionMap::new(mode, DEFAULT_RANGES, 0.5).unwrap();
            for _ in 0..200 {
                let mut a = [V([0.0; W]); NUM_GAINS];
                for row in a.iter_mut() {
                    for x in row.0.iter_mut() {
                        *x = draw();
                    }
                }
                let lanes = m.map_lanes(&a);
                for l in 0..W {
                    let one: Vec<Real> = (0..mode.dim()).map(|i| a[i].0[l]).collect();
                    let mut g = [0.0; NUM_GAINS];
                    m.map(&one, &mut g);
                    for i in 0..NUM_GAINS {
                        assert_eq!(lanes[i].0[l].to_bits(), g[i].to_bits(), "{mode:?} gain {i}");
                        let mut gl = V([0.0; W]);
                        gl.0[l] = g[i];
                        assert_eq!(m.to_unit_lanes(i, gl).0[l].to_bits(), m.to_unit(i, g[i]).to_bits(), "{mode:?} unit {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn mapping_hits_range_ends_and_inverts() {
        let m = ActionMap::new(ActionMode::Extended, DEFAULT_RANGES, 0.5).unwrap();
        let mut g = [0.0; NUM_GAINS];
        m.map(&[-1.0; NUM_GAINS], &mut g);
        for i in 0..NUM_GAINS {
            assert!((g[i] - DEFAULT_RANGES[i].lo).abs() < 1e-12 * DEFAULT_RANGES[i].lo.max(1.0), "{i}");
        }
        m.map(&[1.0; NUM_GAINS], &mut g);
        for i in 0..NUM_GAINS {
            assert!((g[i] - DEFAULT_RANGES[i].hi).abs() < 1e-12 * DEFAULT_RANGES[i].hi, "{i}");
        }
        let a = [0.3, -0.2, 0.9, -0.7, 0.1, 0.0, 0.5, -0.5, 0.25];
        m.map(&a, &mut g);
        for i in 0..NUM_GAINS {
            assert!((DEFAULT_RANGES[i].to_unit(g[i]) - a[i]).abs() < 1e-12);
        }
        // log scale: the midpoint is the geometric mean
        m.map(&[0.0; NUM_GAINS], &mut g);
        assert!((g[G_K] - 12f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn config_names_parse_and_round_trip() {
        for c in [Controller::Fuzzy, Controller::Pid] {
            assert_eq!(c.name().parse::<Controller>().unwrap(), c);
        }
        for m in [ActionMode::Absolute, ActionMode::Residual, ActionMode::Extended] {
            assert_eq!(m.name().parse::<ActionMode>().unwrap(), m);
        }
        assert_eq!("lqr".parse::<Controller>().unwrap_err().to_string(), "<engine>: field `controller`: must be fuzzy or pid, got `lqr`");
        assert_eq!(
            "sideways".parse::<ActionMode>().unwrap_err().to_string(),
            "<engine>: field `action_mode`: must be absolute, residual or extended, got `sideways`"
        );
    }

    #[test]
    fn residual_zero_is_paper() {
        let m = ActionMap::new(ActionMode::Residual, DEFAULT_RANGES, 0.5).unwrap();
        let mut g = [0.0; NUM_GAINS];
        m.map(&[0.0; 4], &mut g);
        for i in 0..NUM_GAINS {
            assert!((g[i] - PAPER_GAINS[i]).abs() < 1e-12, "{i}: {} vs {}", g[i], PAPER_GAINS[i]);
        }
    }

    #[test]
    fn bad_gains_and_ranges_are_named() {
        let mut g = PAPER_GAINS;
        g[G_GE] = 0.0;
        assert!(check_gains(&g, 3).unwrap_err().to_string().contains("env 3: Ge"));
        g = PAPER_GAINS;
        g[G_KI] = Real::NAN;
        assert!(check_gains(&g, 0).unwrap_err().to_string().contains("KI"));
        let mut r = DEFAULT_RANGES;
        r[G_GU] = GainRange { lo: 2.0, hi: 1.0, log: true };
        assert!(ActionMap::new(ActionMode::Absolute, r, 0.5).unwrap_err().to_string().contains("gain_ranges.Gu"));
    }
}
