//! One control period for a block of [`W`] vehicles (docs/model.md sections 2-6 and 8).
//!
//! State lives in a [`Block`]: a struct of `[f64; W]` lanes, one lane per environment
//! (struct-of-arrays within the block, an array of blocks for the batch); what stays constant
//! over an episode or a decision lives in each env's [`EnvRecord`] and is gathered into
//! [`Coeffs`] once per block call. The model's parts are separate modules of small
//! `#[inline(always)]` functions over lanes, and [`period`] fuses them:
//! - [`guidance`]: path geometry at the virtual target (with the block's piece cache),
//!   path-following errors, approach-angle guidance, the virtual target's update (section 4);
//! - [`controller`]: the fuzzy P+ID / PID heading controller with anti-windup and the surge
//!   controller (section 5);
//! - [`dynamics`]: the 3-DOF vehicle model's derivative (section 2);
//! - [`integrator`]: RK4 over the period with the inputs held (section 6);
//! - [`disturbance`]: current processes and forces (section 3);
//! - [`metrics`]: the episode metrics and decision-interval sums (sections 8, 10);
//! - [`ends`]: end codes and checks; [`reset`]: the start of an episode;
//! - [`state`], [`record`], [`coeffs`]: the block state, the env record, the gathered lanes.
//!
//! A period runs in passes over the lanes: (A) path geometry at the virtual target (only lanes
//! that left their cached piece look the path up), (B) errors, guidance, controller, yaw input,
//! surge force, disturbance and the metrics of the sample, (C) RK4 over the period with inputs
//! held, the virtual target and the wrap of `s`, (D) the ocean-current processes (vectorised
//! xoshiro256++ and Box-Muller noise) and the episode end checks. Everything but the piece
//! lookup runs on [`V`] lanes with selects instead of branches; the same arithmetic runs on
//! every lane whatever the SIMD width, so results do not depend on it. Lanes that are not
//! running compute too, and their results are discarded by masks.

pub mod coeffs;
pub mod controller;
pub mod disturbance;
pub mod dynamics;
pub mod ends;
pub mod guidance;
pub mod integrator;
pub mod metrics;
pub mod record;
pub mod reset;
pub mod state;

pub use coeffs::Coeffs;
pub use controller::FuzzyGains;
pub use ends::{END_CORRIDOR, END_NON_FINITE, END_REASONS, END_RUNNING, END_TIME, EXPLODING_SPEED, EXPLODING_YAW_RATE};
pub(crate) use guidance::{path_pass, set_piece};
pub use guidance::K_S;
pub(crate) use metrics::{certified_at, last_metrics, metrics_of};
pub use metrics::{CONVERGED, METRIC_NAMES, NUM_METRICS};
pub use record::{EnvRecord, EpisodeConsts};
pub(crate) use reset::{invalidate_ahead, reset_lane};
pub(crate) use state::Block;
pub use state::Sample;

use crate::control::Controller;
use crate::math::{sincos, wrap};
use crate::simd::{Flt, Mk, V};
use crate::Real;

pub use crate::simd::W;
/// One value per lane.
pub type Lane = [Real; W];

#[inline(always)]
fn v(a: &Lane) -> V {
    V(*a)
}

/// Engine-wide constants of a period.
#[derive(Clone, Copy, Debug)]
pub struct Ctx {
    /// Control period T (s).
    pub t: Real,
    /// RK4 substeps.
    pub n_sub: u32,
    /// Controller kind.
    pub controller: Controller,
    /// `(cos 0.05 T, sin 0.05 T)`: one period's rotation of [`Block::pf`].
    pub pf_rot: (Real, Real),
    /// `1 / T` (the controller's difference quotient multiplies by it).
    pub inv_t: Real,
}

impl Ctx {
    /// The context of control period `t` with `n_sub` RK4 substeps.
    pub fn new(t: Real, n_sub: u32, controller: Controller) -> Ctx {
        let (s, c) = sincos(0.05 * t);
        Ctx { t, n_sub, controller, pf_rot: (c, s), inv_t: 1.0 / t }
    }
}

/// Guidance and control at the current state (pass B), without changing the block: fills
/// `smp` (after [`path_pass`]) and returns the integrator sum the controller keeps and the
/// saturation mask.
#[inline(always)]
pub(crate) fn guidance_pass(b: &Block, c: &Coeffs, ctx: &Ctx, smp: &mut Sample) -> (V, Mk) {
    let sc_psi = (v(&b.sc_psi[0]), v(&b.sc_psi[1]));
    let (vcx, vcy) = disturbance::current_velocity(b);
    let (xd, yd) = dynamics::ned_velocity(sc_psi, v(&b.u), v(&b.v), vcx, vcy);
    let (psi_ws, along, vt) = guidance::velocity_angle(xd, yd, sc_psi, smp);
    let (l_t, l_n) = guidance::track_errors(b, smp);
    let psi_a = guidance::approach_angle(c, l_n);
    let e = guidance::heading_error(psi_a, psi_ws);
    let hc = controller::heading(b, c, ctx, e);
    let (u_cmd, tau_x) = controller::surge(b, c, v(&b.k) * V::splat(ctx.t));
    smp.l_t = l_t.0;
    smp.l_n = l_n.0;
    smp.psi_ws = psi_ws.0;
    smp.psi_a = psi_a.0;
    smp.e = e.0;
    smp.e_dot = hc.e_dot.0;
    smp.o = hc.o.0;
    smp.d = hc.d.0;
    smp.tau_x = tau_x.0;
    smp.vt = vt.0;
    smp.vcx = vcx.0;
    smp.vcy = vcy.0;
    smp.u_cmd = u_cmd.0;
    smp.xd = xd.0;
    smp.yd = yd.0;
    smp.along = along.0;
    (hc.integ, hc.saturated)
}

/// One control period of every running lane; returns the number of lanes that ended.
///
/// `running[l]` selects the lanes that advance; the others are left exactly as they are.
#[inline(always)]
pub(crate) fn period(b: &mut Block, recs: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &[bool; W], smp: &mut Sample) -> usize {
    let tv = V::splat(ctx.t);
    let zero = V::splat(0.0);
    let run = Mk::from_bools(running);
    // (A), (B): the sample at the current state, the disturbance force at t_k
    path_pass(b, recs, run, smp);
    let (integ, sat) = guidance_pass(b, c, ctx, smp);
    let sc_psi = (v(&b.sc_psi[0]), v(&b.sc_psi[1]));
    let t_now = v(&b.k) * tv;
    let (force, rf_any) = disturbance::forces(b, c, run);
    // record the sample (a state already non-finite ends the episode unrecorded); corridor
    let state = [v(&b.x), v(&b.y), v(&b.psi), v(&b.u), v(&b.v), v(&b.r)];
    let s = v(&b.s);
    let [x, y, psi, u, vv, r] = state;
    let finite = ends::sample_finite([x, y, psi, u, vv, r, s], smp);
    let rec = V::and(run, finite);
    metrics::record(b, c, smp, rec, sat, t_now, tv);
    let ending = ends::sample_ending(c, smp, run, rec, finite);
    // (C) RK4 with inputs held, then the virtual target
    let (d, e) = (v(&smp.d), v(&smp.e));
    let inp = dynamics::Held::new(c, d, v(&smp.tau_x), force, v(&smp.vcx), v(&smp.vcy));
    let (next, scn) = integrator::rk4(c, ctx, state, sc_psi, &inp);
    let s_new = guidance::advance_target(s, tv, smp, c, run);
    let ending = ends::integrated_ending(ending, run, next, s_new);
    let adv = V::and(run, ending.eq(zero));
    let [nx, ny, npsi, nu, nv, nr] = next;
    b.x = V::select(adv, nx, x).0;
    b.y = V::select(adv, ny, y).0;
    b.psi = V::select(adv, wrap(npsi), psi).0;
    b.sc_psi[0] = V::select(adv, scn.0, sc_psi.0).0;
    b.sc_psi[1] = V::select(adv, scn.1, sc_psi.1).0;
    b.u = V::select(adv, nu, u).0;
    b.v = V::select(adv, nv, vv).0;
    b.r = V::select(adv, nr, r).0;
    b.s = V::select(adv, s_new, s).0;
    b.e_prev = V::select(run, e, v(&b.e_prev)).0;
    b.integ = V::select(run, integ, v(&b.integ)).0;
    b.d_prev = V::select(run, d, v(&b.d_prev)).0;
    // (D) current processes, clocks, disturbance phasors and episode ends
    disturbance::advance_current(b, c, ctx.t, adv);
    let k_new = v(&b.k) + V::splat(1.0);
    b.k = V::select(run, k_new, v(&b.k)).0;
    disturbance::advance_phasors(b, c, ctx, run, rf_any);
    let ending = ends::time_limit(ending, run, k_new, c);
    ends::mark_ended(b, run, ending)
}
