//! The certificate at one operating point (docs/stability.md, "Derivation"), in two phases:
//! the start box is propagated by sound reachability ([`super::reach`]) for a transient
//! phase; at each checkpoint the interval box of the reached states is handed to the
//! small-gain test ([`super::terminal`]), which proves the region invariant from then on and
//! bounds the cross-track error from the settling time on. The cross-track error at the steps
//! the transient phase covers after the settling time is bounded by the reached sets
//! themselves. The first checkpoint that passes certifies.

use super::plant::{loop_model, LoopModel, NW, NX, X_LN};
use super::plant_refutation;
use super::reach::Reach;
use super::recurrence::recurrence;
use super::relax::Channel;
use super::sector::Shape;
use super::terminal::{terminal, Outcome, Start};
use super::zonotope::Zonotope;
use super::{Envelope, Verdict};
use crate::control::*;
use crate::vehicle::Vehicle;
use crate::Real;

/// Levels of the settling recursion over the settling time.
const LEVELS: usize = 7;
/// Ends of the transient phase tried (s).
pub const CHECKPOINTS: [Real; 4] = [10.0, 20.0, 40.0, 70.0];
/// Largest number of dense generators of the reached zonotopes.
pub const MAX_GENERATORS: usize = 200;
/// A reached set whose cross-track or rudder-demand hull exceeds this (m, rad) is not followed.
pub(super) const BLOW_UP: Real = 1e3;

/// The three channel shapes of `g` at steady rudder `d0` (sector envelopes).
pub fn shapes(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, d0: Real) -> [Shape; NW] {
    let fuzzy = match controller {
        Controller::Fuzzy => Shape::Tanh { amp: g[G_KP] * g[G_GU], k: g[G_K] / (2.0 * g[G_GE]) },
        Controller::Pid => Shape::Linear { slope: g[G_KP] },
    };
    let dmax = veh.yaw_input_limit;
    [Shape::Tanh { amp: g[G_PSIL], k: g[G_KN] / 2.0 }, fuzzy, Shape::Sat { lo: dmax - d0.abs(), hi: dmax + d0.abs() }]
}

/// The three exact channels of `g` at steady rudder `d0`: the rudder `clip(d0 - y3)` gives
/// `phi3(y) = clamp(y, d0 - d_max, d0 + d_max)`.
pub fn channels(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, d0: Real) -> [Channel; NW] {
    let fuzzy = match controller {
        Controller::Fuzzy => Channel::Tanh { amp: g[G_KP] * g[G_GU], k: g[G_K] / (2.0 * g[G_GE]) },
        Controller::Pid => Channel::Linear { slope: g[G_KP] },
    };
    let dmax = veh.yaw_input_limit;
    [Channel::Tanh { amp: g[G_PSIL], k: g[G_KN] / 2.0 }, fuzzy, Channel::Clamp { lo: d0 - dmax, hi: d0 + dmax }]
}

/// Largest number of start sub-boxes (the start box is bisected where a reached set grows
/// beyond [`SPLIT_WIDTH`]).
pub const MAX_LEAVES: usize = 32;
/// Half-width of the cross-track hull (m) beyond which a sub-box is bisected.
const SPLIT_WIDTH: Real = 0.5;
/// The refutations' starts, as fractions of the start box's half-widths: the centre and the
/// four corners.
pub(super) const BOX_POINTS: [[Real; 2]; 5] = [[0.0, 0.0], [1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]];
/// Simulated time after the settling time of the refutations (s).
pub(super) const REFUTE_AFTER: Real = 30.0;

/// The refutations' starts `(l_n, theta)` in `env`'s start box ([`BOX_POINTS`]).
pub(super) fn box_starts(env: &Envelope) -> impl Iterator<Item = [Real; 2]> {
    let half = [env.start.lateral, env.start.heading];
    BOX_POINTS.into_iter().map(move |p| [p[0] * half[0], p[1] * half[1]])
}

/// The steps `from..end` a refutation checks against the settling bound: from the settling
/// step, [`REFUTE_AFTER`] seconds.
pub(super) fn refutation_window(env: &Envelope) -> (usize, usize) {
    let from = settle_step(env);
    (from, from + (REFUTE_AFTER / env.control_period).round() as usize)
}

/// One start sub-box and its reached set.
struct Leaf {
    mid: [Real; 2],
    half: [Real; 2],
    reach: Reach,
}

/// The certificate at one operating point.
pub fn point_verdict(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> Verdict {
    let t = env.control_period;
    let Some(m) = loop_model(veh, g, controller, t, u0, kappa) else {
        return Verdict::NoEquilibrium { u0, kappa };
    };
    let sh = shapes(veh, g, controller, m.d0);
    let ch = channels(veh, g, controller, m.d0);
    let settle_step = settle_step(env);
    let lag = (settle_step / LEVELS).max(1);
    let half = [env.start.lateral, env.start.heading];
    let new_leaf = |mid: [Real; 2], half: [Real; 2]| Leaf { mid, half, reach: Reach::start(&m, ch, mid, half, env.paper_force, t, MAX_GENERATORS) };
    let root = new_leaf([0.0; 2], half);
    // refutation: a corner or the centre of the start box whose trajectory breaks the bound
    for point in box_starts(env) {
        if breaks_bound(&root.reach, point, env, &|_| [0.0; 2]) {
            return Verdict::Refuted { u0, kappa, point };
        }
    }
    match plant_refutation::refutes(veh, g, controller, &Envelope { paper_force: env.paper_force.abs(), ..*env }, u0, kappa, env.paper_force < 0.0) {
        Ok(None) => {}
        Ok(Some(point)) => return Verdict::RefutedByEngine { u0, kappa, point },
        Err(_) => return Verdict::InvalidInput("the engine cannot simulate the refutation's episodes (memory)"),
    }
    let mut best = Real::INFINITY;
    // the small-gain test from the start box itself
    match terminal(&m, &sh, env, &Start::Box, lag, settle_step / lag, env.settle_bound) {
        Outcome::Settles(z) if z <= env.settle_bound => return Verdict::Certified,
        Outcome::Settles(z) => best = z,
        Outcome::Unbounded => {}
    }
    let mut leaves = vec![root];
    for end in CHECKPOINTS {
        let k0 = (end / t).round().max(1.0) as usize;
        if !advance_leaves(&mut leaves, half, k0, settle_step, env.settle_bound, &new_leaf) {
            break;
        }
        match checkpoint(&m, &sh, env, &leaves, settle_step, lag) {
            Outcome::Settles(z) if z <= env.settle_bound => return Verdict::Certified,
            Outcome::Settles(z) => best = best.min(z),
            Outcome::Unbounded => {}
        }
    }
    if best.is_finite() {
        Verdict::NotSettled { u0, kappa, bound: best }
    } else {
        Verdict::Unbounded { u0, kappa }
    }
}

/// The first control step at or after the settling time.
fn settle_step(env: &Envelope) -> usize {
    (env.settle_time / env.control_period - 1e-9).ceil().max(0.0) as usize
}

/// Whether the Lur'e system's trajectory from the start `point` (`(l_n, theta)` offsets from
/// the start of `reach`), with the state-dependent force `extra` of
/// [`Reach::point_tail`], breaks the settling bound in the [`refutation_window`] (or
/// blows up).
fn breaks_bound(reach: &Reach, point: [Real; 2], env: &Envelope, extra: &dyn Fn(&[Real; NX]) -> [Real; 2]) -> bool {
    let (from, end) = refutation_window(env);
    !(reach.point_tail(point, from, end, BLOW_UP, extra) <= env.settle_bound)
}

/// Whether the certificate's own model breaks the settling bound from some start of an
/// `n x n` grid over the start box (`n >= 2`: corners included), simulated as the
/// refutation of [`point_verdict`] does; `false` without an equilibrium. A design diagnostic
/// (`falsify --refute-grid N`): no sound certificate of this model covers a case it refutes,
/// so the settling cases it refutes bound the coverage any such certificate can reach.
pub fn refuted_on_grid(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real, n: usize) -> bool {
    let t = env.control_period;
    let Some(m) = loop_model(veh, g, controller, t, u0, kappa) else {
        return false;
    };
    let half = [env.start.lateral, env.start.heading];
    let root = whole_box(&m, veh, g, controller, env);
    let n = n.max(2);
    let at = |i: usize, h: Real| (-1.0 + 2.0 * i as Real / (n - 1) as Real) * h;
    (0..n).any(|i| (0..n).any(|j| breaks_bound(&root, [at(i, half[0]), at(j, half[1])], env, &|_| [0.0; 2])))
}

/// Whether the certificate's model *with the plant's quadratic damping added*
/// ([`super::plant::QuadraticDamping`], held over each period) breaks the settling bound from
/// the centre or a corner of the start box. A design diagnostic (`falsify --quadratic`): how
/// much of the model's refutation the quadratic damping removes, so how far a proof that
/// contains it could go.
pub fn refuted_with_quadratic_damping(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> bool {
    let t = env.control_period;
    let (Some(m), Some(q)) = (loop_model(veh, g, controller, t, u0, kappa), super::plant::QuadraticDamping::new(veh, u0, kappa)) else {
        return false;
    };
    let root = whole_box(&m, veh, g, controller, env);
    box_starts(env).any(|p| breaks_bound(&root, p, env, &|x| q.force(x)))
}

/// The reachability of model `m` from the whole start box of `env` (the diagnostics'
/// refutations start their trajectories from it).
fn whole_box(m: &LoopModel, veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Reach {
    let half = [env.start.lateral, env.start.heading];
    Reach::start(m, channels(veh, g, controller, m.d0), [0.0; 2], half, env.paper_force, env.control_period, MAX_GENERATORS)
}

/// Propagate every leaf to step `k0`, bisecting a leaf (along its wider side relative to the
/// start box `root`) whose set fails [`advance`]; `false` beyond [`MAX_LEAVES`].
fn advance_leaves(leaves: &mut Vec<Leaf>, root: [Real; 2], k0: usize, settle_step: usize, bound: Real, new_leaf: &impl Fn([Real; 2], [Real; 2]) -> Leaf) -> bool {
    let mut i = 0;
    while i < leaves.len() {
        if advance(&mut leaves[i].reach, k0, settle_step, bound) {
            i += 1;
            continue;
        }
        if leaves.len() >= MAX_LEAVES {
            return false;
        }
        let ([lo, hi], h) = bisect(leaves[i].mid, leaves[i].half, root);
        leaves[i] = new_leaf(lo, h);
        leaves.push(new_leaf(hi, h));
    }
    true
}

/// The two halves `([mid_lo, mid_hi], half)` of the sub-box `mid +- half`, cut across its
/// wider side relative to the start box `root` (lateral on a tie).
fn bisect(mid: [Real; 2], half: [Real; 2], root: [Real; 2]) -> ([[Real; 2]; 2], [Real; 2]) {
    let rel = |s: usize| if root[s] > 0.0 { half[s] / root[s] } else { 0.0 };
    let side = usize::from(rel(1) > rel(0));
    let mut h = half;
    h[side] *= 0.5;
    let (mut lo, mut hi) = (mid, mid);
    lo[side] -= h[side];
    hi[side] += h[side];
    ([lo, hi], h)
}

/// Propagate `reach` to step `k0`; `false` if the set grows beyond [`SPLIT_WIDTH`], becomes
/// non-finite or breaks the settling bound at a step from `settle_step` on.
fn advance(reach: &mut Reach, k0: usize, settle_step: usize, bound: Real) -> bool {
    while reach.k < k0 {
        let r = reach.set.radius();
        if r[X_LN] > SPLIT_WIDTH || (reach.k >= settle_step && !(reach.set.centre[X_LN].abs() + r[X_LN] <= bound)) {
            return false;
        }
        if !reach.step() || reach.inputs.iter().any(|[lo, hi]| !(lo.abs().max(hi.abs()) < BLOW_UP)) {
            return false;
        }
    }
    true
}

/// The small-gain test from the interval hull of the sets the leaves reached at step `k0`.
fn checkpoint(m: &LoopModel, sh: &[Shape; NW], env: &Envelope, leaves: &[Leaf], settle_step: usize, lag: usize) -> Outcome {
    let k0 = leaves[0].reach.k;
    let (mut lo, mut hi) = ([Real::INFINITY; NX], [Real::NEG_INFINITY; NX]);
    let mut inputs = [0.0 as Real; NW];
    for leaf in leaves {
        let (c, r) = (leaf.reach.set.centre, leaf.reach.set.radius());
        for j in 0..NX {
            lo[j] = lo[j].min(c[j] - r[j]);
            hi[j] = hi[j].max(c[j] + r[j]);
        }
        for i in 0..NW {
            inputs[i] = inputs[i].max(leaf.reach.inputs[i][0].abs()).max(leaf.reach.inputs[i][1].abs());
        }
    }
    let start = Start::Reached { k0, centre: std::array::from_fn(|j| 0.5 * (lo[j] + hi[j])), radius: std::array::from_fn(|j| (0.5 * (hi[j] - lo[j])) * (1.0 + 1e-14)), inputs };
    let reached: Vec<&Zonotope> = leaves.iter().map(|l| &l.reach.set).collect();
    if let Some(z) = recurrence(&leaves[0].reach, &reached) {
        return Outcome::Settles(z);
    }
    let levels = settle_step.saturating_sub(k0) / lag;
    terminal(m, sh, env, &start, lag, levels, env.settle_bound)
}

#[cfg(test)]
mod tests {
    use super::bisect;

    #[test]
    fn bisection_alternates_the_sides_relative_to_the_start_box() {
        // The start box's own halves, not a sub-box's, decide the wider side: a sub-box of
        // [0.1, 0.02] under the root [0.2, 0.02] is cut across its heading (relatively wider).
        let root = [0.2, 0.02];
        let ([lo, hi], h) = bisect([0.0, 0.0], root, root);
        assert_eq!((lo, hi, h), ([-0.1, 0.0], [0.1, 0.0], [0.1, 0.02]));
        let ([lo, hi], h) = bisect(lo, h, root);
        assert_eq!((lo, hi, h), ([-0.1, -0.01], [-0.1, 0.01], [0.1, 0.01]));
        // repeated cuts shrink both sides alike
        let (mut mid, mut half) = ([0.0; 2], root);
        for _ in 0..10 {
            ([mid, _], half) = bisect(mid, half, root);
        }
        assert_eq!(half, [0.2 / 32.0, 0.02 / 32.0]);
        assert!(mid[0] < 0.0 && mid[1] < 0.0);
        // a degenerate side is never cut
        assert_eq!(bisect([0.0; 2], [0.1, 0.0], [0.1, 0.0]).1, [0.05, 0.0]);
    }
}
