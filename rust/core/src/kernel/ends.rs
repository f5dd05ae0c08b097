//! How an episode ends (docs/model.md section 6): the end codes, the finiteness checks of a
//! sample and of the integrated state (an exploding state counts as non-finite), the corridor
//! and the time limit. Ending codes travel through a period as floats per lane (0 running).

use crate::simd::{Flt, Mk, V};
use crate::Real;

use super::{v, Block, Coeffs, Sample, W};

/// Why an episode ended (index = code).
pub const END_REASONS: [&str; 4] = ["running", "time_limit", "corridor", "non_finite"];
/// Episode running.
pub const END_RUNNING: u8 = 0;
/// Time limit reached (truncation).
pub const END_TIME: u8 = 1;
/// Left the corridor (termination).
pub const END_CORRIDOR: u8 = 2;
/// State became non-finite (termination).
pub const END_NON_FINITE: u8 = 3;
/// Surge or sway speed through the water (m/s) beyond which the state counts as exploding
/// (ends the episode as [`END_NON_FINITE`]): five times the largest commanded speed a suite
/// may set.
pub const EXPLODING_SPEED: Real = 100.0;
/// Yaw rate (rad/s) beyond which the state counts as exploding.
pub const EXPLODING_YAW_RATE: Real = 100.0;

/// Lanes whose state `[x, y, psi, u, v, r, s]` and sample (errors, controller output, forces)
/// are finite: a sample that is not ends the episode unrecorded.
#[inline(always)]
pub fn sample_finite([x, y, psi, u, vv, r, s]: [V; 7], smp: &Sample) -> Mk {
    let finite = V::and(V::and(V::and(x.finite(), y.finite()), V::and(psi.finite(), u.finite())), V::and(V::and(vv.finite(), r.finite()), s.finite()));
    // ... and so do non-finite controller or guidance values (absurd but valid gains)
    let finite = V::and(finite, V::and(V::and(v(&smp.e).finite(), v(&smp.d).finite()), V::and(v(&smp.l_n).finite(), v(&smp.l_t).finite())));
    V::and(finite, V::and(v(&smp.tau_x).finite(), v(&smp.along).finite()))
}

/// The ending codes of a sample: corridor on the recorded lanes (`rec`) whose `|l_n|` is not
/// within the corridor, non-finite on the running lanes whose sample is not `finite`.
#[inline(always)]
pub fn sample_ending(c: &Coeffs, smp: &Sample, run: Mk, rec: Mk, finite: Mk) -> V {
    let ln_abs = v(&smp.l_n).abs();
    let ending = V::select(V::and(rec, !ln_abs.le(v(&c.corridor))), V::splat(END_CORRIDOR as Real), V::splat(0.0));
    V::select(V::and(run, !finite), V::splat(END_NON_FINITE as Real), ending)
}

/// Add the non-finite ending of the running lanes still going whose integrated state
/// `[x, y, psi, u, v, r]` with arc length `s_new` is non-finite or exploding (speeds no
/// vehicle reaches: the integration diverging), before it can pass for an ordinary corridor
/// exit; NaN fails these comparisons as well.
#[inline(always)]
pub fn integrated_ending(ending: V, run: Mk, [nx, ny, npsi, nu, nv, nr]: [V; 6], s_new: V) -> V {
    let new_finite = V::and(V::and(V::and(nx.finite(), ny.finite()), V::and(npsi.finite(), nu.finite())), V::and(V::and(nv.finite(), nr.finite()), s_new.finite()));
    let sane = V::and(V::and(nu.abs().le(V::splat(EXPLODING_SPEED)), nv.abs().le(V::splat(EXPLODING_SPEED))), nr.abs().le(V::splat(EXPLODING_YAW_RATE)));
    let new_finite = V::and(new_finite, sane);
    V::select(V::and(V::and(run, ending.eq(V::splat(0.0))), !new_finite), V::splat(END_NON_FINITE as Real), ending)
}

/// Add the time limit on the running lanes still going whose next sample index `k_new`
/// reaches the episode's sample count.
#[inline(always)]
pub fn time_limit(ending: V, run: Mk, k_new: V, c: &Coeffs) -> V {
    V::select(V::and(V::and(run, ending.eq(V::splat(0.0))), k_new.ge(v(&c.n_total))), V::splat(END_TIME as Real), ending)
}

/// Mark the running lanes with an ending code as done; returns how many ended.
#[inline(always)]
pub(crate) fn mark_ended(b: &mut Block, run: Mk, ending: V) -> usize {
    let ended = V::and(run, ending.gt(V::splat(0.0)));
    let mut count = 0;
    if ended.any() {
        for l in 0..W {
            if ended.get(l) {
                b.done[l] = true;
                b.end_reason[l] = ending.0[l] as u8;
                b.last_end_reason[l] = ending.0[l] as u8;
                count += 1;
            }
        }
    }
    count
}
