//! Episode metrics (docs/model.md section 8) and the decision-interval sums of the reward and
//! observations (section 10): the per-sample accumulation ([`record`]) and the metrics of an
//! episode from its accumulators ([`metrics_of`]).

use crate::simd::{Flt, Mk, V};
use crate::Real;

use super::controller::after_speed_step;
use super::{v, Block, Coeffs, EnvRecord, Lane, Sample, END_CORRIDOR, END_NON_FINITE};

/// Cross-track error under which a vehicle counts as converged (m), docs/model.md section 8.
pub const CONVERGED: Real = 0.5;

/// Episode metrics, in output order.
pub const METRIC_NAMES: [&str; 13] = [
    "iae_cross_track",
    "rms_cross_track",
    "max_cross_track",
    "iae_along_track",
    "rms_heading_error",
    "rudder_effort",
    "rudder_variation",
    "saturation_fraction",
    "converge_time",
    "success",
    "diverged",
    "duration",
    "certified_fraction",
];
/// Number of metrics.
pub const NUM_METRICS: usize = METRIC_NAMES.len();

/// `acc += inc` on the lanes of `rec` (a function, not a closure: closures over 16-lane values
/// are not always inlined).
#[inline(always)]
fn acc_add(acc: &mut Lane, inc: V, rec: Mk) {
    *acc = V::select(rec, v(acc) + inc, v(acc)).0;
}

/// Add the sample `smp` at `t_now` (saturated on the lanes of `sat`) to the episode metrics and
/// the decision-interval sums of the `rec` lanes; `tv` is the control period.
#[inline(always)]
pub(crate) fn record(b: &mut Block, c: &Coeffs, smp: &Sample, rec: Mk, sat: Mk, t_now: V, tv: V) {
    let zero = V::splat(0.0);
    let one = V::splat(1.0);
    let l_n = v(&smp.l_n);
    let ln_abs = l_n.abs();
    let e = v(&smp.e);
    let d = v(&smp.d);
    let k = v(&b.k);
    let satf = V::select(sat, one, zero);
    acc_add(&mut b.m_iae_ct, ln_abs * tv, rec);
    acc_add(&mut b.m_ss_ct, l_n * l_n, rec);
    b.m_max_ct = V::select(rec, v(&b.m_max_ct).max(ln_abs), v(&b.m_max_ct)).0;
    acc_add(&mut b.m_iae_at, v(&smp.l_t).abs() * tv, rec);
    acc_add(&mut b.m_ss_e, e * e, rec);
    acc_add(&mut b.m_effort, d * d * tv, rec);
    acc_add(&mut b.m_var, V::select(k.eq(zero), zero, (d - v(&b.d_prev)).abs()), rec);
    acc_add(&mut b.m_sat, satf, rec);
    let cert = certified_at(b, c, t_now);
    acc_add(&mut b.m_cert, cert, rec);
    b.m_last_bad = V::select(V::and(rec, ln_abs.ge(V::splat(CONVERGED))), k, v(&b.m_last_bad)).0;
    acc_add(&mut b.i_ct, ln_abs * tv, rec);
    acc_add(&mut b.i_e2, e * e * tv, rec);
    acc_add(&mut b.i_d2, d * d * tv, rec);
    acc_add(&mut b.i_sat, satf, rec);
    acc_add(&mut b.i_n, one, rec);
}

/// 1.0 on the lanes whose gains are certified at the speed in force at `t_now` (before or
/// after the episode's speed step), else 0.0.
#[inline(always)]
pub(crate) fn certified_at(b: &Block, c: &Coeffs, t_now: V) -> V {
    V::select(after_speed_step(c, t_now), v(&b.certified_after), v(&b.certified))
}

/// Metrics of the episode so far in lane `l`, in [`METRIC_NAMES`] order.
pub(crate) fn metrics_of(b: &Block, l: usize, t_per: Real) -> [Real; NUM_METRICS] {
    let n = b.k[l].max(1.0);
    let diverged = b.end_reason[l] == END_CORRIDOR || b.end_reason[l] == END_NON_FINITE;
    let last_bad = b.m_last_bad[l];
    let converge = if last_bad < 0.0 {
        0.0
    } else if last_bad >= b.k[l] - 1.0 {
        Real::NAN
    } else {
        (last_bad + 1.0) * t_per
    };
    let success = !converge.is_nan() && !diverged;
    [
        b.m_iae_ct[l],
        (b.m_ss_ct[l] / n).sqrt(),
        b.m_max_ct[l],
        b.m_iae_at[l],
        (b.m_ss_e[l] / n).sqrt(),
        b.m_effort[l],
        b.m_var[l],
        b.m_sat[l] / n,
        converge,
        if success { 1.0 } else { 0.0 },
        if diverged { 1.0 } else { 0.0 },
        b.k[l] * t_per,
        b.m_cert[l] / n,
    ]
}

/// Metrics of the last ended episode of lane `l` (NaN before any ended): the lane's own
/// accumulators while it is done, else those its record saved when the next episode began.
pub(crate) fn last_metrics(b: &Block, l: usize, rec: &EnvRecord, t_per: Real) -> [Real; NUM_METRICS] {
    if b.done[l] && b.k[l] > 0.0 {
        metrics_of(b, l, t_per)
    } else {
        rec.last_metrics
    }
}
