//! A certificate for the whole sampled path-following loop (docs/stability.md, "The loop
//! certificate"): approach-angle guidance, Serret-Frenet cross-track kinematics, virtual
//! target, vehicle sway-yaw dynamics linearised about the path at speed `u0` and curvature
//! `kappa` and sampled with a zero-order hold, the discrete heading controller as the engine
//! runs it, and three nonlinear channels: the guidance sigmoid, the fuzzy P term and the rudder
//! saturation ([`plant`]).
//!
//! The claim is ultimate boundedness, not convergence, proved in two phases ([`search`]).
//! First the start box's corners and centre are simulated, in the model and then in the
//! engine itself ([`plant_refutation`]): a trajectory that breaks the bound refutes (in the
//! model: no certificate exists; in the engine: the model missed the plant's behaviour).
//! Then the start box is propagated by sound zonotope reachability ([`reach`],
//! [`zonotope`], [`relax`]), bisected where the reached set grows
//! too wide, up to a checkpoint; from the interval box of the reached states either a
//! recurrence test (the set reached from the box returns into it) or the l-infinity
//! small-gain test ([`terminal`]: every channel written `phi(y) = c y + p`,
//! `|p| <= r |y| + omega` on a region `|y| <= Y` ([`sector`]), the loop closed at the centre
//! slopes `c` Schur, its peak-to-peak gains ([`peak`]) keeping the channel inputs in the
//! region) proves that the trajectories stay bounded from then on and bounds the cross-track
//! error after the settling time.

// NaN must fail every check: negated comparisons are deliberate.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod peak;
pub mod plant;
pub mod plant_refutation;
pub mod reach;
pub mod recurrence;
pub mod relax;
pub mod search;
pub mod sector;
pub mod terminal;
pub mod zonotope;

use crate::control::*;
use crate::vehicle::Vehicle;
use crate::Real;

pub use plant::{loop_model, spectral_radius, steady_turn, transform, LoopModel};

/// The box of start errors the certificate covers: `|l_n| <= lateral`, `|theta| <= heading`,
/// sway, yaw rate, along-track error and integral at 0 (absolute values: on a circle the
/// offset from the steady turn is part of the start) and the engine's first-sample rule
/// `e_dot = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartRegion {
    /// Largest start cross-track error (m).
    pub lateral: Real,
    /// Largest start heading error relative to the path tangent (rad).
    pub heading: Real,
}

/// The default start box (docs/stability.md).
pub const DEFAULT_START: StartRegion = StartRegion { lateral: 0.2, heading: 0.02 };
/// Default settling time (s) after which the cross-track bound must hold.
pub const DEFAULT_SETTLE_TIME: Real = 70.0;
/// Default cross-track bound after the settling time (m).
pub const DEFAULT_SETTLE_BOUND: Real = 0.5;

/// Largest settling time in control periods (the refutations simulate that far).
pub const MAX_SETTLE_PERIODS: Real = 1e5;

/// What the certificate covers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Control period `T` (s).
    pub control_period: Real,
    /// Forward speed range `[lo, hi]` (m/s): checked at `lo`, the midpoint and `hi`.
    pub speed: [Real; 2],
    /// Path curvature magnitude range `[lo, hi]` (1/m): checked at `lo`, the midpoint and `hi`
    /// (the model is mirror-symmetric, so the sign of the curvature does not matter).
    pub curvature: [Real; 2],
    /// The box of start errors.
    pub start: StartRegion,
    /// Scale of the paper's disturbance (docs/model.md section 3: sway force
    /// `3 sin(0.1 t + 1)` N, yaw moment `sin(0.15 t)` N m, surge force not modelled), 0 for
    /// none; the certificate holds for exactly that disturbance.
    pub paper_force: Real,
    /// Time (s) from which the cross-track bound must hold.
    pub settle_time: Real,
    /// Bound of `|l_n|` from `settle_time` on (m).
    pub settle_bound: Real,
}

impl Envelope {
    /// A single operating point: period `t`, speed `u0`, curvature `kappa`, the default start
    /// box, the paper's disturbance at scale 1, the default settling time and bound.
    pub fn point(t: Real, u0: Real, kappa: Real) -> Envelope {
        Envelope { control_period: t, speed: [u0, u0], curvature: [kappa.abs(), kappa.abs()], start: DEFAULT_START, paper_force: 1.0, settle_time: DEFAULT_SETTLE_TIME, settle_bound: DEFAULT_SETTLE_BOUND }
    }
}

/// Why a loop is not certified (or that it is).
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Certified at every checked operating point.
    Certified,
    /// Invalid input (non-finite or out-of-domain gains, envelope or vehicle values).
    InvalidInput(&'static str),
    /// No steady turn at this speed and curvature within the rudder limit.
    NoEquilibrium {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
    },
    /// No centre slopes found for which the start box's trajectories provably stay in a
    /// region where the channel descriptions hold.
    Unbounded {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
    },
    /// The model's own trajectory from this start `[l_n, theta]` of the start box breaks the
    /// settling bound or leaves `|l_n| <= 1000 m` (a simulation, so no certificate exists).
    Refuted {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
        /// The start.
        point: [Real; 2],
    },
    /// The engine's own nonlinear plant from this start `[l_n, theta]` of the start box
    /// breaks the settling bound ([`plant_refutation`]): the model's proof does not carry over.
    RefutedByEngine {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
        /// The start.
        point: [Real; 2],
    },
    /// Bounded, but the best cross-track bound after the settling time exceeds the bound.
    NotSettled {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
        /// The best bound found (m).
        bound: Real,
    },
}

/// The fields of a [`Verdict`], where it has them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerdictDetails {
    /// The operating point `(u0, kappa)` that failed.
    pub at: Option<(Real, Real)>,
    /// The refuting start `(l_n, theta)`.
    pub start: Option<[Real; 2]>,
    /// The best bound proven (m).
    pub bound: Option<Real>,
}

impl Verdict {
    /// Whether this verdict is [`Verdict::Certified`].
    pub fn is_certified(&self) -> bool {
        matches!(self, Verdict::Certified)
    }

    /// The verdict's kind as a name: `certified`, `invalid_input`, `no_equilibrium`,
    /// `unbounded`, `refuted`, `refuted_by_engine`, `not_settled`.
    pub fn kind(&self) -> &'static str {
        match self {
            Verdict::Certified => "certified",
            Verdict::InvalidInput(_) => "invalid_input",
            Verdict::NoEquilibrium { .. } => "no_equilibrium",
            Verdict::Unbounded { .. } => "unbounded",
            Verdict::Refuted { .. } => "refuted",
            Verdict::RefutedByEngine { .. } => "refuted_by_engine",
            Verdict::NotSettled { .. } => "not_settled",
        }
    }

    /// What the verdict says beyond its kind ([`VerdictDetails`]).
    pub fn details(&self) -> VerdictDetails {
        let (at, start, bound) = match *self {
            Verdict::Certified | Verdict::InvalidInput(_) => (None, None, None),
            Verdict::NoEquilibrium { u0, kappa } | Verdict::Unbounded { u0, kappa } => (Some((u0, kappa)), None, None),
            Verdict::Refuted { u0, kappa, point } | Verdict::RefutedByEngine { u0, kappa, point } => (Some((u0, kappa)), Some(point), None),
            Verdict::NotSettled { u0, kappa, bound } => (Some((u0, kappa)), None, Some(bound)),
        };
        VerdictDetails { at, start, bound }
    }
}

/// Whether the loop with `gains` (fuzzy or PID controller) is certified on `env` for
/// `vehicle`. The result depends on the vehicle, the nine gains, the controller and every
/// field of `env` (for the engine: control period, speed, curvature range, paper-force scale).
pub fn loop_certified(vehicle: &Vehicle, gains: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> bool {
    loop_verdict(vehicle, gains, controller, env).is_certified()
}

/// [`loop_certified`] with the reason of a refusal.
pub fn loop_verdict(vehicle: &Vehicle, gains: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Verdict {
    if let Some(why) = check_inputs(gains, controller, env) {
        return Verdict::InvalidInput(why);
    }
    let pts = |r: [Real; 2]| if r[1] > r[0] { vec![r[0], 0.5 * (r[0] + r[1]), r[1]] } else { vec![r[0]] };
    for &u0 in &pts(env.speed) {
        for &kappa in &pts(env.curvature) {
            // a circle travelled the other way is the mirrored model with the disturbance
            // negated (a line's start box is its own mirror image)
            let signs: &[Real] = if kappa > 0.0 && env.paper_force > 0.0 { &[1.0, -1.0] } else { &[1.0] };
            for &sign in signs {
                let v = search::point_verdict(vehicle, gains, controller, &Envelope { paper_force: sign * env.paper_force, ..*env }, u0, kappa);
                if !v.is_certified() {
                    return v;
                }
            }
        }
    }
    Verdict::Certified
}

fn check_inputs(g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Option<&'static str> {
    if g.iter().any(|x| !x.is_finite()) {
        return Some("gains must be finite");
    }
    if controller == Controller::Fuzzy && !(g[G_K] > 0.0 && g[G_GE] > 0.0 && g[G_GU] > 0.0 && (0.0..=1.0).contains(&g[G_LAM])) {
        return Some("fuzzy gains need K, Ge, Gu > 0 and lambda in [0, 1]");
    }
    if [G_KP, G_KI, G_KD, G_KN, G_PSIL].iter().any(|&i| g[i] < 0.0) {
        return Some("Kp, KI, KD, k_N, psi_l must be >= 0");
    }
    let t = env.control_period;
    if !(t.is_finite() && t > 0.0 && t <= 10.0) {
        return Some("control_period must be in (0, 10] s");
    }
    let [u0, u1] = env.speed;
    if !(u0.is_finite() && u1.is_finite() && u0 > 0.0 && u0 <= u1) {
        return Some("speed range must be finite with 0 < lo <= hi");
    }
    let [k0, k1] = env.curvature;
    if !(k0.is_finite() && k1.is_finite() && k0 >= 0.0 && k0 <= k1) {
        return Some("curvature range must be finite with 0 <= lo <= hi");
    }
    let s = env.start;
    if !(s.lateral.is_finite() && s.heading.is_finite() && s.lateral >= 0.0 && s.heading >= 0.0) {
        return Some("start region bounds must be finite and >= 0");
    }
    if !(env.paper_force.is_finite() && env.paper_force >= 0.0) {
        return Some("paper_force must be finite and >= 0");
    }
    if !(env.settle_time.is_finite() && env.settle_time >= 0.0 && env.settle_time <= 1e4) {
        return Some("settle_time must be in [0, 1e4] s");
    }
    if !(env.settle_bound > 0.0) {
        return Some("settle_bound must be > 0");
    }
    if !(env.settle_time / t <= MAX_SETTLE_PERIODS) {
        return Some("settle_time / control_period must be at most 1e5 control periods");
    }
    None
}

#[cfg(test)]
mod tests;
