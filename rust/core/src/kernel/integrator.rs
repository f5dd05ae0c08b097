//! Classical fourth-order Runge-Kutta over one control period (docs/model.md section 6 step 3),
//! in `n_sub` equal substeps with the inputs held. The sine and cosine of the heading at every
//! stage, and those of the next heading, are small turns from the carried ones (angle addition,
//! [`sincos_add`]), so no stage evaluates a full `sincos`.

use crate::math::sincos_add;
use crate::simd::{Flt, V};
use crate::Real;

use super::dynamics::{deriv, Held};
use super::{Coeffs, Ctx};

/// Integrate `[x, y, psi, u, v, r]` (with `sc_psi = (sin psi, cos psi)`) over the period;
/// returns the new state (`psi` not wrapped) and the sine and cosine of the new heading.
#[inline(always)]
pub fn rk4(c: &Coeffs, ctx: &Ctx, [x, y, psi, u, vv, r]: [V; 6], sc_psi: (V, V), inp: &Held) -> ([V; 6], (V, V)) {
    let h = V::splat(ctx.t / ctx.n_sub as Real);
    let half = V::splat(0.5) * h;
    let w6 = h / V::splat(6.0);
    let two = V::splat(2.0);
    let (mut nx, mut ny, mut npsi, mut nu, mut nv, mut nr) = (x, y, psi, u, vv, r);
    let mut scn = sc_psi;
    for _ in 0..ctx.n_sub {
        let k1 = deriv(c, scn, nu, nv, nr, inp);
        let k2 = deriv(c, sincos_add(npsi, scn, half * k1[2]), nu + half * k1[3], nv + half * k1[4], nr + half * k1[5], inp);
        let k3 = deriv(c, sincos_add(npsi, scn, half * k2[2]), nu + half * k2[3], nv + half * k2[4], nr + half * k2[5], inp);
        let k4 = deriv(c, sincos_add(npsi, scn, h * k3[2]), nu + h * k3[3], nv + h * k3[4], nr + h * k3[5], inp);
        // (a macro, not a closure: closures over 16-lane values are not always inlined)
        macro_rules! step {
            ($i:expr) => {
                w6 * (k1[$i] + two * k2[$i] + two * k3[$i] + k4[$i])
            };
        }
        nx = nx + step!(0);
        ny = ny + step!(1);
        let dpsi = step!(2);
        scn = sincos_add(npsi, scn, dpsi);
        npsi = npsi + dpsi;
        nu = nu + step!(3);
        nv = nv + step!(4);
        nr = nr + step!(5);
    }
    ([nx, ny, npsi, nu, nv, nr], scn)
}
