//! The small-gain test from a start set (docs/stability.md, "Derivation"): a search over
//! centre slopes, sector half-widths and regions for a combination that passes the
//! peak-to-peak small-gain test of the region (invariance) and the settling bound.
//!
//! For centre slopes `c` with the centre loop Schur ([`super::peak::response`]) and a region
//! `|y_i| <= Y_i` with descriptions `(r_i, omega_i)`, the channel inputs obey, as long as the
//! trajectory has stayed in the region (D strictly lower triangular, so the channels at one
//! sample are resolved in order),
//! `|y_i| <= g_i = S_i + F_i + sum_j N_ij (omega_j + r_j Y_j)`, `S` the peak of the response
//! to the start set, `F` that of the exact response to the paper's disturbance. `g < Y`
//! componentwise therefore proves that the trajectory never leaves the region. From step
//! `l L` on, lags below `L` see only samples from `(l - 1) L` on, so
//! `Z_l = S^(l) + F^(l) + N omega + N_tail(L) R Y + (N - N_tail(L)) R Z_(l-1)`, `Z_0 = Y`,
//! bounds the channel inputs from step `l L` on.
//!
//! The start set is either the start box at time 0 (with the engine's first-sample rule) or
//! an interval box of states at a later step `k0` (the end of the transient phase, with the
//! paper's disturbance continuing from its phase at `k0`).

use nalgebra::{SMatrix, SVector};

use super::peak::{paper_force_response, response, Response, NG, NS};
use super::plant::{LoopModel, NW, NX, X_DTHETA, X_EPREV, X_LN};
use super::sector::Shape;
use super::Envelope;
use crate::Real;

/// Centre slopes tried after the adaptive ones, as fractions of each channel's slope at 0
/// (guidance, fuzzy P term, saturation).
const CENTRES: [[Real; NW]; 4] = [[1.0, 0.6, 1.0], [1.0, 0.35, 1.0], [1.0, 0.1, 1.0], [1.0, 0.03, 1.0]];
/// Adaptive centre slopes tried first: each the middle of the channel's pure sector on the
/// region estimated by the previous try.
const ADAPTIVE: usize = 4;
/// Sector half-widths tried, as fractions of the pure-sector half-width.
const HALF_WIDTHS: [Real; 6] = [0.0, 0.1, 0.25, 0.5, 0.75, 1.0];
/// Iterations of the region fixed point.
const REGION_ITERATIONS: usize = 12;

/// The start set of the test.
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// The envelope's start box at step 0, relative to the steady turn, with
    /// `e_prev(0) = e(0)`.
    Box,
    /// The states `|x - centre| <= radius` (componentwise) at step `k0`.
    Reached {
        /// Step.
        k0: usize,
        /// Centre (relative to the steady turn).
        centre: [Real; NX],
        /// Half-widths.
        radius: [Real; NX],
        /// Magnitudes of the channel inputs near `k0` (the first region the search tries).
        inputs: [Real; NW],
    },
}

/// The outcome of the test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// No centre slopes with an invariant region.
    Unbounded,
    /// Invariant; the best bound of `|l_n|` from `levels` levels on.
    Settles(Real),
}

/// The test from `start`: the best bound of the lateral channel from step
/// `k0 + levels * lag` on, over the centres tried (stops at the first one at most `bound`).
pub fn terminal(m: &LoopModel, sh: &[Shape; NW], env: &Envelope, start: &Start, lag: usize, levels: usize, bound: Real) -> Outcome {
    let mut best = Outcome::Unbounded;
    let mut region: [Real; NW] = match start {
        Start::Box => std::array::from_fn(|i| if i == 0 { env.start.lateral.max(1e-6) } else { 0.0 }),
        Start::Reached { inputs, .. } => *inputs,
    };
    let mut adaptive = true;
    for attempt in 0..ADAPTIVE + CENTRES.len() {
        if attempt < ADAPTIVE && !adaptive {
            continue;
        }
        let c: [Real; NW] = if attempt < ADAPTIVE {
            std::array::from_fn(|i| if region[i] > 0.0 { 0.5 * (sh[i].slope0() + sh[i].lower(region[i]) / region[i]) } else { sh[i].slope0() })
        } else {
            std::array::from_fn(|i| sh[i].slope0() * CENTRES[attempt - ADAPTIVE][i])
        };
        match centre_verdict(m, sh, &c, env, start, lag, levels) {
            Try::Settles(z) => {
                if let Outcome::Settles(b) = best {
                    best = Outcome::Settles(b.min(z));
                } else {
                    best = Outcome::Settles(z);
                }
                if z <= bound {
                    return best;
                }
            }
            Try::Unbounded(y) => {
                if attempt < ADAPTIVE {
                    region = y;
                }
            }
            Try::NotSchur => adaptive = false,
        }
        if attempt + 1 == ADAPTIVE && best != Outcome::Unbounded {
            break;
        }
    }
    best
}

/// The outcome of one centre.
enum Try {
    /// The centre loop is not shown to be Schur.
    NotSchur,
    /// No invariant region found; the region estimate after one fixed-point step.
    Unbounded([Real; NW]),
    /// Invariant; the best settling bound.
    Settles(Real),
}

/// The start directions and their group weights (see [`super::peak::Response::start`]) for
/// the centre slopes `c`; `x_ss` the disturbance's steady state at the start step.
fn start_directions(m: &LoopModel, c: &[Real; NW], env: &Envelope, start: &Start, x_ss: &SVector<Real, NX>) -> (SMatrix<Real, NX, NS>, [[Real; NS]; NG]) {
    let mut x0 = SMatrix::<Real, NX, NS>::zeros();
    let mut w = [[0.0; NS]; NG];
    match start {
        Start::Box => {
            // e_prev(0) = e(0) = -(c_1 l_n + p_1) - theta
            x0[(X_LN, 0)] = 1.0;
            x0[(X_EPREV, 0)] = -c[0];
            x0[(X_DTHETA, 1)] = 1.0;
            x0[(X_EPREV, 1)] = -1.0;
            x0[(X_EPREV, 2)] = -1.0;
            // the start at rest, with e_prev(0) = e(0) of its offset from the steady turn
            let mut rest = m.rest;
            rest[X_EPREV] = (m.a * m.rest)[X_EPREV];
            x0.set_column(3, &(rest - x_ss * env.paper_force));
            w[0][0] = env.start.lateral;
            w[0][1] = env.start.heading;
            w[1][2] = 1.0;
            w[2][3] = 1.0;
        }
        Start::Reached { centre, radius, .. } => {
            for j in 0..NX {
                x0[(j, j)] = 1.0;
                w[0][j] = radius[j];
            }
            x0.set_column(NX, &(SVector::from(*centre) - x_ss * env.paper_force));
            w[2][NX] = 1.0;
        }
    }
    (x0, w)
}

/// The test for the centre slopes `c`.
fn centre_verdict(m: &LoopModel, sh: &[Shape; NW], c: &[Real; NW], env: &Envelope, start: &Start, lag: usize, levels: usize) -> Try {
    let Some((a1, b1, c1, d1)) = super::transform(&m.a, &m.b, &m.c, &m.d, c) else { return Try::NotSchur };
    let k0 = if let Start::Reached { k0, .. } = start { *k0 } else { 0 };
    let Some((forced, x_ss)) = paper_force_response(&a1, &c1, &m.e, env.control_period, k0) else { return Try::NotSchur };
    let (x0, w) = start_directions(m, c, env, start, &x_ss);
    let Some(resp) = response(&a1, &b1, &c1, &d1, forced, &x0, &w, lag, levels) else { return Try::NotSchur };
    region_and_settle(&resp, sh, c, env)
}
/// One description per channel: half-width and remainder.
type Desc = [(Real, Real); NW];

/// The peak bound `g(Y)` for descriptions `d` (see the module documentation).
fn peak_bound(resp: &Response, d: &Desc, y: &[Real; NW], env: &Envelope, level: usize, z: &[Real; NW]) -> [Real; NW] {
    let xp = d[0].0 * env.start.lateral + d[0].1; // start remainder of the guidance channel
    let s = &resp.start[level];
    std::array::from_fn(|i| {
        let mut v = s[i][0] + s[i][1] * xp + env.paper_force.abs() * resp.forced[i] + s[i][2];
        for j in 0..NW {
            let (r, om) = d[j];
            // lags below `lag` see `z`, the others `y` (at level 0, z = y)
            v += resp.n[i][j] * om + (resp.n[i][j] - resp.n_tail[i][j]) * r * z[j] + resp.n_tail[i][j] * r * y[j];
        }
        v
    })
}

/// The descriptions `HALF_WIDTHS` of each channel on the region `y`.
fn options(sh: &[Shape; NW], c: &[Real; NW], y: &[Real; NW]) -> [[(Real, Real); HALF_WIDTHS.len()]; NW] {
    std::array::from_fn(|i| {
        let rmax = sh[i].sector_half_width(c[i], y[i]);
        std::array::from_fn(|k| {
            let r = rmax * HALF_WIDTHS[k];
            (r, sh[i].remainder(c[i], r, y[i]))
        })
    })
}

/// For the centre `c`: the smallest settling bound of the lateral channel over the
/// descriptions that make some region invariant.
fn region_and_settle(resp: &Response, sh: &[Shape; NW], c: &[Real; NW], env: &Envelope) -> Try {
    let s0 = &resp.start[0];
    let mut y: [Real; NW] = std::array::from_fn(|i| (s0[i][0] * 1.05).max(1e-9));
    let nh = HALF_WIDTHS.len();
    let mut estimate = None;
    for _ in 0..REGION_ITERATIONS {
        let opts = options(sh, c, &y);
        let mut best_ratio = Real::INFINITY;
        let mut best_g = [Real::INFINITY; NW];
        let mut best_settle: Option<Real> = None;
        for combo in 0..nh * nh * nh {
            let d: Desc = [opts[0][combo % nh], opts[1][(combo / nh) % nh], opts[2][combo / (nh * nh)]];
            let gy = peak_bound(resp, &d, &y, env, 0, &y);
            let ratio = (0..NW).map(|i| gy[i] / y[i]).fold(0.0, Real::max);
            if ratio < 1.0 - 1e-9 {
                let z = settle(resp, &d, &y, env);
                best_settle = Some(best_settle.map_or(z, |b: Real| b.min(z)));
            }
            if ratio < best_ratio {
                best_ratio = ratio;
                best_g = gy;
            }
        }
        if let Some(z) = best_settle {
            return Try::Settles(z);
        }
        if !best_ratio.is_finite() || best_g.iter().any(|v| !(v.is_finite() && *v < 1e6)) {
            break;
        }
        y = std::array::from_fn(|i| y[i].max(best_g[i] * 1.05));
        estimate.get_or_insert(y);
    }
    Try::Unbounded(estimate.unwrap_or(y))
}

/// The bound of `|l_n|` from the settling time on, for an invariant region `y`.
fn settle(resp: &Response, d: &Desc, y: &[Real; NW], env: &Envelope) -> Real {
    let mut z = *y;
    for level in 1..resp.start.len() {
        let next = peak_bound(resp, d, y, env, level, &z);
        z = std::array::from_fn(|i| z[i].min(next[i]));
    }
    z[0] * (1.0 + 1e-9)
}
