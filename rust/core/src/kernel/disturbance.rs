//! Disturbances (docs/model.md section 3, evaluated as docs/CONVENTIONS.md "Disturbances"
//! says): the ocean current's velocity and its Gauss-Markov speed and direction processes with
//! Box-Muller noise from the lane's xoshiro256++ stream, the paper's sinusoidal force and the
//! random sum-of-sinusoids force, both kept as phasors advanced by exact rotations.

use crate::math::{ln_pos, sincos_add, sincos_uniform, wrap};
use crate::simd::{unit_open0, Flt, Mk, V};
use crate::Real;

use super::{v, Block, Coeffs, Ctx, Lane, W};

/// The current's velocity `V (cos chi, sin chi)` in NED.
#[inline(always)]
pub(crate) fn current_velocity(b: &Block) -> (V, V) {
    let (sc, cc) = (v(&b.sc_chi[0]), v(&b.sc_chi[1]));
    let cur = v(&b.cur_v);
    (cur * cc, cur * sc)
}

/// The disturbance force `(X, Y, N)` at `t_k`: the paper's three sinusoids from the phasor of
/// `0.05 t` (double- and triple-angle identities), plus the random sum of sinusoids from its
/// phasors when a running lane has it on (the second value says whether one does).
#[inline(always)]
pub(crate) fn forces(b: &Block, c: &Coeffs, run: Mk) -> ([V; 3], bool) {
    let (s1, c1) = (v(&b.pf[0]), v(&b.pf[1]));
    let s2 = V::splat(2.0) * s1 * c1;
    let c2 = c1 * c1 - s1 * s1;
    let sin_01 = s2 * V::splat(0.540_302_305_868_139_8) + c2 * V::splat(0.841_470_984_807_896_5); // sin(0.1 t + 1)
    let sin_015 = s1 * (V::splat(3.0) - V::splat(4.0) * s1 * s1); // sin(0.15 t)
    let sin_02 = V::splat(2.0) * s2 * c2; // sin(0.2 t)
    let fp = v(&c.f_paper);
    let mut fx = fp * V::splat(2.0) * sin_02;
    let mut fy = fp * V::splat(3.0) * sin_01;
    let mut fz = fp * sin_015;
    let rf_any = V::and(run, v(&c.rf_on).gt(V::splat(0.5))).any();
    if rf_any {
        fx = fx + (v(&b.rf_s[0]) + v(&b.rf_s[1]));
        fy = fy + (v(&b.rf_s[2]) + v(&b.rf_s[3]));
        fz = fz + (v(&b.rf_s[4]) + v(&b.rf_s[5]));
    }
    ([fx, fy, fz], rf_any)
}

/// Advance the phasor `(s, co)` by the rotation `r = (cos, sin)` on the lanes of `m`.
#[inline(always)]
fn rotate(s: &mut Lane, co: &mut Lane, r: &[Lane; 2], m: Mk) {
    let (sj, cj, rc, rs) = (v(s), v(co), v(&r[0]), v(&r[1]));
    *s = V::select(m, sj * rc + cj * rs, sj).0;
    *co = V::select(m, cj * rc - sj * rs, cj).0;
}

/// Advance the force phasors by one period on the `run` lanes (the random terms only when
/// `rf_any`, see [`forces`]).
#[inline(always)]
pub(crate) fn advance_phasors(b: &mut Block, c: &Coeffs, ctx: &Ctx, run: Mk, rf_any: bool) {
    let [p0, p1] = &mut b.pf;
    rotate(p0, p1, &[[ctx.pf_rot.0; W], [ctx.pf_rot.1; W]], run);
    if rf_any {
        // one call per term, written out: a loop over the terms gets vectorised across the
        // terms (gathers and scatters) instead of across the lanes
        let ([s0, s1, s2, s3, s4, s5], [c0, c1, c2, c3, c4, c5]) = (&mut b.rf_s, &mut b.rf_c);
        rotate(s0, c0, &c.rf_rot[0], run);
        rotate(s1, c1, &c.rf_rot[1], run);
        rotate(s2, c2, &c.rf_rot[2], run);
        rotate(s3, c3, &c.rf_rot[3], run);
        rotate(s4, c4, &c.rf_rot[4], run);
        rotate(s5, c5, &c.rf_rot[5], run);
    }
}

/// Two standard normals per `noisy` lane by Box-Muller from two draws of its stream (zeros on
/// the other lanes, whose streams do not advance).
#[inline(always)]
fn box_muller(b: &mut Block, noisy: Mk) -> (V, V) {
    let zero = V::splat(0.0);
    if !noisy.any() {
        return (zero, zero);
    }
    let u1 = unit_open0(b.rng.next_masked(noisy));
    let rad = (V::splat(-2.0) * ln_pos(u1)).sqrt();
    let (sn, cn) = sincos_uniform(b.rng.next_masked(noisy));
    (V::select(noisy, rad * cn, zero), V::select(noisy, rad * sn, zero))
}

/// Advance the current's speed and direction processes by one period of `t_per` on the `adv`
/// lanes: `V <- clip(V + T mu (V_mean - V) + sigma_V sqrt(T) w1, 0, V_max)`,
/// `chi <- wrap(chi + T mu wrap(chi_mean - chi) + sigma_chi sqrt(T) w2)`. A lane draws noise
/// only when its process is noisy, so its stream never depends on other lanes.
#[inline(always)]
pub(crate) fn advance_current(b: &mut Block, c: &Coeffs, t_per: Real, adv: Mk) {
    let zero = V::splat(0.0);
    let tv = V::splat(t_per);
    let noisy = V::and(adv, V::or(v(&c.cur_sv).gt(zero), v(&c.cur_schi).gt(zero)));
    let (w1, w2) = box_muller(b, noisy);
    let sqrt_t = V::splat(t_per.sqrt());
    let mu = v(&c.cur_mu);
    let cv = v(&b.cur_v);
    let cv_new = (cv + tv * mu * (v(&c.cur_vmean) - cv) + v(&c.cur_sv) * sqrt_t * w1).clamp_to(zero, v(&c.cur_vmax));
    let chi = v(&b.cur_chi);
    let dchi = tv * mu * wrap(v(&c.cur_chimean) - chi) + v(&c.cur_schi) * sqrt_t * w2;
    let chi_new = wrap(chi + dchi);
    let (sc_old, cc_old) = (v(&b.sc_chi[0]), v(&b.sc_chi[1]));
    let (sc_new, cc_new) = sincos_add(chi, (sc_old, cc_old), dchi);
    b.cur_v = V::select(adv, cv_new, cv).0;
    b.cur_chi = V::select(adv, chi_new, chi).0;
    b.sc_chi[0] = V::select(adv, sc_new, sc_old).0;
    b.sc_chi[1] = V::select(adv, cc_new, cc_old).0;
}
