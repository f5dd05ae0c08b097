//! The controllers of docs/model.md section 5: the heading controller family (hybrid fuzzy
//! P+ID, eq. 2-5 and 9, and the conventional PID, eq. 8: the same law with a linear P term),
//! its conditional-integration anti-windup and yaw-input saturation, and the surge speed
//! controller with the commanded-speed step. Changing the control law is a change in this file.

use crate::control::{Controller, G_GE, G_GU, G_K, G_KD, G_KI, G_KP, G_LAM, NUM_GAINS};
use crate::math::{sigmoid_pm, wrap};
use crate::simd::{Flt, Mk, V};

use super::{v, Block, Coeffs, Ctx, Lane};

/// The gains of the fuzzy P term (eq. 2-4, 9) prepared for evaluation: `K`, `lambda`,
/// `1 - lambda`, `1 / Ge` and `Kp Gu`.
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct FuzzyGains<T> {
    pub k: T,
    pub lam: T,
    pub lam1: T,
    pub inv_ge: T,
    pub kpgu: T,
}

impl<T: Flt> FuzzyGains<T> {
    /// From `K`, `lambda`, `Ge`, `Gu`, `Kp`.
    #[inline(always)]
    pub fn new(k: T, lam: T, ge: T, gu: T, kp: T) -> Self {
        FuzzyGains { k, lam, lam1: T::splat(1.0) - lam, inv_ge: T::splat(1.0) / ge, kpgu: kp * gu }
    }
    /// `Kp Gu (2 / (1 + exp(-K s*)) - 1)` with `s* = (lambda e + (1 - lambda) e_dot) / Ge`.
    #[inline(always)]
    pub fn p_term(&self, e: T, e_dot: T) -> T {
        let sstar = (self.lam * e + self.lam1 * e_dot) * self.inv_ge;
        self.kpgu * sigmoid_pm(self.k * sstar)
    }
}

impl FuzzyGains<V> {
    /// The fuzzy gains of a block's lanes, from their gain vectors in lanes.
    #[inline(always)]
    pub fn of_lanes(gains: &[Lane; NUM_GAINS]) -> Self {
        let g = |i: usize| V(gains[i]);
        FuzzyGains::new(g(G_K), g(G_LAM), g(G_GE), g(G_GU), g(G_KP))
    }
}

/// The heading controller's output at one sample.
#[derive(Clone, Copy)]
pub struct Heading {
    /// `e_dot = wrap(e - e_prev) / T` (0 at an episode's first sample).
    pub e_dot: V,
    /// The integral sum after this sample (held or advanced by the anti-windup).
    pub integ: V,
    /// Controller output `o`.
    pub o: V,
    /// Yaw input `d = clip(rudder_sign o, -d_max, d_max)`.
    pub d: V,
    /// Lanes whose `|rudder_sign o|` exceeds `d_max`.
    pub saturated: Mk,
}

/// The proportional term: fuzzy `Kp Gu ef*` or linear `Kp e`.
#[inline(always)]
fn p_term(c: &Coeffs, controller: Controller, e: V, e_dot: V) -> V {
    if controller == Controller::Fuzzy {
        c.fuzzy.p_term(e, e_dot)
    } else {
        V(c.gains[G_KP]) * e
    }
}

/// The heading controller at heading error `e` and the block's state (yaw rate, controller
/// memory), with conditional-integration anti-windup unless in paper mode.
#[inline(always)]
pub(crate) fn heading(b: &Block, c: &Coeffs, ctx: &Ctx, e: V) -> Heading {
    let t_per = V::splat(ctx.t);
    let zero = V::splat(0.0);
    let g = |i: usize| V(c.gains[i]);
    let r = v(&b.r);
    let first = v(&b.k).eq(zero);
    let e_dot = V::select(first, zero, wrap(e - v(&b.e_prev)) * V::splat(ctx.inv_t));
    let p = p_term(c, ctx.controller, e, e_dot);
    let integ_try = v(&b.integ) + e * t_per;
    let o_trial = p + g(G_KI) * integ_try - g(G_KD) * r;
    let dmax = v(&c.dmax);
    let hold = V::and(V::and(v(&c.anti_windup).gt(V::splat(0.5)), o_trial.abs().gt(dmax)), (e * o_trial).gt(zero));
    let integ = V::select(hold, v(&b.integ), integ_try);
    let o = p + g(G_KI) * integ - g(G_KD) * r;
    let d_raw = v(&c.sign) * o;
    let d = d_raw.clamp_to(-dmax, dmax);
    Heading { e_dot, integ, o, d, saturated: d_raw.abs().gt(dmax) }
}

/// Lanes whose clock `t_now` has reached their episode's speed-step time.
#[inline(always)]
pub fn after_speed_step(c: &Coeffs, t_now: V) -> Mk {
    t_now.ge(v(&c.step_time))
}

/// The surge controller: `(u_cmd, tau_X)`, the commanded speed at `t_now` and the surge force
/// `clip((m - X_udot) k_u (u_cmd - u) - X_u|u| u|u| - X_u u, -tau_max, tau_max)`.
#[inline(always)]
pub(crate) fn surge(b: &Block, c: &Coeffs, t_now: V) -> (V, V) {
    let u = v(&b.u);
    let u_cmd = V::select(after_speed_step(c, t_now), v(&c.u_cmd_after), v(&c.u_cmd));
    let tau = v(&c.m11) * v(&c.k_u) * (u_cmd - u) - v(&c.xuu) * u * u.abs() - v(&c.xu) * u;
    let taumax = v(&c.taumax);
    (u_cmd, tau.clamp_to(-taumax, taumax))
}
