//! Guidance (docs/model.md section 4): the path geometry at the virtual target (with the
//! block's cache of each lane's path piece), the path-following errors `l_t`, `l_n`, the
//! velocity direction `psi_ws` relative to the path, the approach-angle law `psi_a`, the
//! heading error `e`, and the virtual target's update `s <- s + T (V_t cos psi_ws + k_s l_t)`.

use crate::control::{G_KN, G_PSIL};
use crate::math::{atan2, floor, sigmoid_pm, wrap};
use crate::path::{Path, Piece};
use crate::simd::{Flt, Mk, V};
use crate::Real;

use super::{v, Block, Coeffs, EnvRecord, Sample, W};

/// Virtual-target gain k_s (1/s), docs/model.md section 4.
pub const K_S: Real = 1.0;

/// Path geometry of the virtual target of each lane (pass A): the piece lookup per lane, the
/// piece formula on all lanes ([`crate::path::piece_at`], shared with the scalar path code).
/// `s` is already wrapped on closed paths (at reset and after every update).
#[inline(always)]
pub(crate) fn path_pass(b: &mut Block, recs: &[EnvRecord], active: Mk, smp: &mut Sample) {
    let s = v(&b.s);
    let stale = V::and(active, !V::and(s.ge(v(&b.pc[0])), s.lt(v(&b.pc_end))));
    if stale.any() {
        refresh_pieces(b, recs, stale);
    }
    let f = |j: usize| v(&b.pc[j]);
    let kappa = f(4);
    let [px, py, psi_sf, sin_sf, cos_sf] = crate::path::piece_at(f(0), f(1), f(2), f(3), kappa, f(5), f(6), s);
    smp.px = px.0;
    smp.py = py.0;
    smp.psi_sf = psi_sf.0;
    smp.sin_sf = sin_sf.0;
    smp.cos_sf = cos_sf.0;
    smp.kappa = kappa.0;
}

/// Locate the pieces of the `stale` lanes (their `s` left the cached piece) and cache them.
#[inline(never)]
fn refresh_pieces(b: &mut Block, recs: &[EnvRecord], stale: Mk) {
    for l in 0..W {
        if stale.get(l) {
            let path = &recs[l].scenario.path;
            // past the cached piece: search up from the next one (its start is `pc_end`),
            // without touching the cached piece's line again; the result is the same from
            // any hint (the last piece starting at or before `s`)
            let i = b.piece[l] as usize;
            let i = path.locate(b.s[l], if b.s[l] >= b.pc_end[l] { i + 1 } else { i });
            set_piece(b, l, path, i);
        }
    }
}

/// Make piece `i` of `path` lane `l`'s piece (index and cached fields).
pub(crate) fn set_piece(b: &mut Block, l: usize, path: &Path, i: usize) {
    b.piece[l] = i as u32;
    for (j, f) in path.pieces[i].fields().into_iter().enumerate() {
        b.pc[j][l] = f;
    }
    b.pc_end[l] = path.pieces.get(i + 1).map_or(Real::INFINITY, |p| p.s0);
    // the piece after next is the one the next refresh reads: start loading it now (paths of
    // thousands of envs do not fit the caches, and this miss would stall the next refresh)
    #[cfg(target_arch = "x86_64")]
    if let Some(p) = path.pieces.get(i + 2) {
        // Safety: prefetching has no effect on program state; the pointer is valid anyway.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T1 }>((p as *const Piece).cast()) };
    }
}

/// The direction of travel relative to the path: `(psi_ws, V_t cos psi_ws, V_t)`, the angle of the
/// ground velocity `(xd, yd)` from the path tangent, the speed along the tangent `V_t cos psi_ws` and the
/// ground speed. Below 1 mm/s the heading `(cos psi, sin psi)` stands in for the velocity
/// direction.
#[inline(always)]
pub fn velocity_angle(xd: V, yd: V, (sp, cp): (V, V), smp: &Sample) -> (V, V, V) {
    let vt = (xd * xd + yd * yd).sqrt();
    let slow = vt.lt(V::splat(1e-3));
    let gx = V::select(slow, cp, xd);
    let gy = V::select(slow, sp, yd);
    let (ss, cs) = (v(&smp.sin_sf), v(&smp.cos_sf));
    let dot = gx * cs + gy * ss;
    let crs = -gx * ss + gy * cs;
    let psi_ws = atan2(crs, dot);
    let along = V::select(slow, vt * dot, dot);
    (psi_ws, along, vt)
}

/// Along-track and cross-track errors `(l_t, l_n)`: the vehicle's position relative to the
/// virtual target, in the path frame.
#[inline(always)]
pub(crate) fn track_errors(b: &Block, smp: &Sample) -> (V, V) {
    let (ss, cs) = (v(&smp.sin_sf), v(&smp.cos_sf));
    let dx = v(&b.x) - v(&smp.px);
    let dy = v(&b.y) - v(&smp.py);
    let l_t = cs * dx + ss * dy;
    let l_n = -ss * dx + cs * dy;
    (l_t, l_n)
}

/// The approach angle `psi_a = -psi_l (2 / (1 + exp(-k_N l_n)) - 1)`.
#[inline(always)]
pub fn approach_angle(c: &Coeffs, l_n: V) -> V {
    -V(c.gains[G_PSIL]) * sigmoid_pm(V(c.gains[G_KN]) * l_n)
}

/// The heading error `e = wrap(psi_a - psi_ws)`.
#[inline(always)]
pub fn heading_error(psi_a: V, psi_ws: V) -> V {
    wrap(psi_a - psi_ws)
}

/// The virtual target's next arc length `s + T (V_t cos psi_ws + k_s l_t)`, wrapped on closed paths.
#[inline(always)]
pub fn advance_target(s: V, tv: V, smp: &Sample, c: &Coeffs, run: Mk) -> V {
    let s_new = s + tv * (v(&smp.along) + V::splat(K_S) * v(&smp.l_t));
    wrap_s(s_new, v(&c.path_len), v(&c.path_closed).gt(V::splat(0.5)), run)
}

/// Wrap the new virtual-target arc length `s` into `[0, len)` on the `closed` lanes. A period
/// moves `s` by much less than a path length, so adding or subtracting `len` once does it;
/// lanes that land outside (absurd speeds, non-finite values, rounding onto `len`) take the
/// `floor` form, out of line and only when such a lane exists.
#[inline(always)]
fn wrap_s(s: V, len: V, closed: Mk, run: Mk) -> V {
    let zero = V::splat(0.0);
    let sw = V::select(s.ge(len), s - len, V::select(s.lt(zero), s + len, s));
    let bad = V::and(V::and(closed, run), !V::and(sw.ge(zero), sw.lt(len)));
    let sw = if bad.any() { wrap_s_floor(s, len, sw, bad) } else { sw };
    V::select(closed, sw, s)
}

#[cold]
#[inline(never)]
fn wrap_s_floor(s: V, len: V, sw: V, bad: Mk) -> V {
    let f = s - len * floor(s / len);
    V::select(bad, V::select(f.ge(len), V::splat(0.0), f), sw)
}
