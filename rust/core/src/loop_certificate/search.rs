//! The certificate at one operating point (docs/stability.md, "Derivation"): a search over
//! centre slopes, sector half-widths and regions for a combination that passes the
//! peak-to-peak small-gain test of the region (invariance) and the settling bound.
//!
//! For centre slopes `c` with the centre loop Schur ([`super::peak::response`]) and a region
//! `|y_i| <= Y_i` with descriptions `(r_i, omega_i)`, the channel inputs obey, as long as the
//! trajectory has stayed in the region (D strictly lower triangular, so the channels at one
//! sample are resolved in order),
//! `|y_i| <= g_i = S_i + F_i + sum_j N_ij (omega_j + r_j Y_j)`, `S` the peak of the start
//! response (with the start at rest relative to the steady turn), `F` that of the exact
//! response to the paper's disturbance. `g < Y` componentwise therefore proves that the trajectory never leaves
//! the region. From step `l L` on, lags below `L` see only samples from `(l - 1) L` on, so
//! `Z_l = S^(l) + F^(l) + N omega + N_tail(L) R Y + (N - N_tail(L)) R Z_(l-1)`, `Z_0 = Y`, bounds the channel
//! inputs from step `l L` on; `Z` of the lateral channel at the settling time must be below the
//! settling bound.

use nalgebra::SMatrix;

use super::peak::{paper_force_response, response, Response, NS};
use super::plant::{loop_model, NW, NX, X_DTHETA, X_EPREV, X_LN};
use super::sector::Shape;
use super::{Envelope, Verdict};
use crate::control::*;
use crate::vehicle::Vehicle;
use crate::Real;

/// Centre slopes tried after the adaptive ones, as fractions of each channel's slope at 0
/// (guidance, fuzzy P term, saturation).
const CENTRES: [[Real; NW]; 4] = [[1.0, 0.6, 1.0], [1.0, 0.35, 1.0], [1.0, 0.1, 1.0], [1.0, 0.03, 1.0]];
/// Adaptive centre slopes tried first: each the middle of the channel's pure sector on the
/// region estimated by the previous try.
const ADAPTIVE: usize = 4;
/// Sector half-widths tried, as fractions of the pure-sector half-width.
const HALF_WIDTHS: [Real; 6] = [0.0, 0.1, 0.25, 0.5, 0.75, 1.0];
/// Levels of the settling recursion.
const LEVELS: usize = 7;
/// Iterations of the region fixed point.
const REGION_ITERATIONS: usize = 12;

/// The three channel shapes of `g` at steady rudder `d0`.
pub fn shapes(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, d0: Real) -> [Shape; NW] {
    let fuzzy = match controller {
        Controller::Fuzzy => Shape::Tanh { amp: g[G_KP] * g[G_GU], k: g[G_K] / (2.0 * g[G_GE]) },
        Controller::Pid => Shape::Linear { slope: g[G_KP] },
    };
    let dmax = veh.yaw_input_limit;
    [Shape::Tanh { amp: g[G_PSIL], k: g[G_KN] / 2.0 }, fuzzy, Shape::Sat { lo: dmax - d0.abs(), hi: dmax + d0.abs() }]
}

/// The certificate at one operating point.
pub fn point_verdict(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> Verdict {
    let t = env.control_period;
    let Some(m) = loop_model(veh, g, controller, t, u0, kappa) else {
        return Verdict::NoEquilibrium { u0, kappa };
    };
    let sh = shapes(veh, g, controller, m.d0);
    let lag = ((env.settle_time / (LEVELS as Real * t)).round() as usize).max(1);
    let mut best = Real::INFINITY;
    let mut bounded = false;
    let mut region: [Real; NW] = std::array::from_fn(|i| if i == 0 { env.start.lateral.max(1e-6) } else { 0.0 });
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
        match centre_verdict(&m, &sh, &c, env, lag) {
            Try::Settles(z) => {
                bounded = true;
                best = best.min(z);
                if z <= env.settle_bound {
                    return Verdict::Certified;
                }
            }
            Try::Unbounded(y) => {
                if attempt < ADAPTIVE {
                    region = y;
                }
            }
            Try::NotSchur => adaptive = false,
        }
        if attempt + 1 == ADAPTIVE && bounded {
            break;
        }
    }
    if bounded {
        Verdict::NotSettled { u0, kappa, bound: best }
    } else {
        Verdict::Unbounded { u0, kappa }
    }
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

/// The test for the centre slopes `c`.
fn centre_verdict(m: &super::LoopModel, sh: &[Shape; NW], c: &[Real; NW], env: &Envelope, lag: usize) -> Try {
    let Some((a1, b1, c1, d1)) = super::transform(&m.a, &m.b, &m.c, &m.d, c) else { return Try::NotSchur };
    // start directions: e_prev(0) = e(0) = -(c_1 l_n + p_1) - theta
    let mut x0 = SMatrix::<Real, NX, NS>::zeros();
    x0[(X_LN, 0)] = 1.0;
    x0[(X_EPREV, 0)] = -c[0];
    x0[(X_DTHETA, 1)] = 1.0;
    x0[(X_EPREV, 1)] = -1.0;
    x0[(X_EPREV, 2)] = -1.0;
    let Some((forced, x_ss)) = paper_force_response(&a1, &c1, &m.e, env.control_period) else { return Try::NotSchur };
    x0.set_column(3, &(x_ss * env.paper_force + m.rest));
    let Some(resp) = response(&a1, &b1, &c1, &d1, forced, &x0, [env.start.lateral, env.start.heading], lag, LEVELS) else { return Try::NotSchur };
    region_and_settle(&resp, sh, c, env)
}

/// One description per channel: half-width and remainder.
type Desc = [(Real, Real); NW];

/// The peak bound `g(Y)` for descriptions `d` (see the module documentation).
fn peak_bound(resp: &Response, d: &Desc, y: &[Real; NW], env: &Envelope, level: usize, z: &[Real; NW]) -> [Real; NW] {
    let xp = d[0].0 * env.start.lateral + d[0].1; // start remainder of the guidance channel
    let s = &resp.start[level];
    std::array::from_fn(|i| {
        let mut v = s[i][0] + s[i][1] * xp + env.paper_force * resp.forced[i] + s[i][2];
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
