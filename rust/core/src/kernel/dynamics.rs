//! The vehicle's 3-DOF dynamics (docs/model.md section 2): the kinematics
//! `(x_dot, y_dot) = R(psi) (u, v) + V_c` and the accelerations `M^-1 (D(nu_r) nu_r + tau)`,
//! with the inverse mass matrix multiplied into the hydrodynamic coefficients once per block
//! call ([`gather_vehicle`]) and the period's inputs held ([`Held`]).

use crate::simd::{Flt, V};
use crate::vehicle::Vehicle;
use crate::Real;

use super::{v, Coeffs, Lane};

/// Write the coefficients of `veh` into the lanes `lanes` of `c`: `cu`, `cv`, `cr` (the rows of `M^-1`
/// times the coefficients of the monomials `[v|v|, v, r, r|r|, u v, u r, u^2 delta]`, surge
/// `[u|u|, u, v r, r^2]`), the sway-yaw block of `M^-1`, the yaw-input coefficients and what
/// the surge controller and the yaw-input limit read.
#[inline(always)]
pub fn gather_vehicle(c: &mut Coeffs, lanes: std::ops::Range<usize>, veh: &Vehicle) {
    let [a11, a12, a21, a22] = veh.inv_m2;
    let im = veh.inv_m11;
    let set = |lane: &mut Lane, x: Real| lane[lanes.clone()].fill(x);
    set(&mut c.inv_m11, im);
    for (j, x) in [veh.X_uu, veh.X_u, veh.X_vr + veh.m, veh.X_rr].into_iter().enumerate() {
        set(&mut c.cu[j], im * x);
    }
    let ys = [veh.Y_vv, veh.Y_v, 0.0, veh.Y_rr, veh.Y_uv, veh.Y_ur - veh.m, veh.Y_uudr];
    let ns = [veh.N_vv, 0.0, veh.N_r, veh.N_rr, veh.N_uv, veh.N_ur, veh.N_uudr];
    for j in 0..7 {
        set(&mut c.cv[j], a11 * ys[j] + a12 * ns[j]);
        set(&mut c.cr[j], a21 * ys[j] + a22 * ns[j]);
    }
    set(&mut c.a11, a11);
    set(&mut c.a12, a12);
    set(&mut c.a21, a21);
    set(&mut c.a22, a22);
    set(&mut c.yd, veh.Y_d);
    set(&mut c.nd, veh.N_d);
    set(&mut c.m11, veh.m - veh.X_udot);
    set(&mut c.xuu, veh.X_uu);
    set(&mut c.xu, veh.X_u);
    set(&mut c.dmax, veh.yaw_input_limit);
    set(&mut c.sign, veh.rudder_sign);
    set(&mut c.taumax, veh.surge_force_limit);
}

/// The velocity over ground `(x_dot, y_dot) = R(psi) (u, v) + (vcx, vcy)`.
#[inline(always)]
pub fn ned_velocity((sp, cp): (V, V), u: V, vv: V, vcx: V, vcy: V) -> (V, V) {
    (cp * u - sp * vv + vcx, sp * u + cp * vv + vcy)
}

/// What a period holds constant in the RK4 stages: the current's velocity and the parts of
/// the accelerations that do not depend on the state (yaw input, surge force, disturbance).
#[derive(Clone, Copy)]
pub struct Held {
    vcx: V,
    vcy: V,
    /// `inv_m11 (tau_x + X_d)`.
    u0: V,
    /// `M^-1 (Y_d delta + Y_dist, N_d delta + N_dist)`.
    v0: V,
    r0: V,
    /// The `u^2 delta` coefficients times `delta`.
    vd: V,
    rd: V,
}

impl Held {
    /// The held inputs: yaw input `d`, surge force `tau_x`, disturbance force `(X, Y, N)` and
    /// current velocity `(vcx, vcy)`.
    #[inline(always)]
    pub fn new(c: &Coeffs, d: V, tau_x: V, [fx, fy, fz]: [V; 3], vcx: V, vcy: V) -> Held {
        let fy = v(&c.yd) * d + fy;
        let fn_ = v(&c.nd) * d + fz;
        Held { vcx, vcy, u0: v(&c.inv_m11) * (tau_x + fx), v0: v(&c.a11) * fy + v(&c.a12) * fn_, r0: v(&c.a21) * fy + v(&c.a22) * fn_, vd: v(&c.cv[6]) * d, rd: v(&c.cr[6]) * d }
    }
}

/// Time derivative of `(x, y, psi, u, v, r)` given `(sin psi, cos psi)` and the held inputs.
#[inline(always)]
pub fn deriv(c: &Coeffs, sc: (V, V), u: V, vv: V, r: V, hd: &Held) -> [V; 6] {
    let (xdot, ydot) = ned_velocity(sc, u, vv, hd.vcx, hd.vcy);
    let uu = u * u;
    let m = [vv * vv.abs(), vv, r, r * r.abs(), u * vv, u * r];
    let (cu, cv, cr) = (&c.cu, &c.cv, &c.cr);
    let udot = v(&cu[0]) * (u * u.abs()) + v(&cu[1]) * u + v(&cu[2]) * (vv * r) + v(&cu[3]) * (r * r) + hd.u0;
    let vdot = v(&cv[0]) * m[0] + v(&cv[1]) * m[1] + v(&cv[2]) * m[2] + v(&cv[3]) * m[3] + v(&cv[4]) * m[4] + v(&cv[5]) * m[5] + hd.vd * uu + hd.v0;
    let rdot = v(&cr[0]) * m[0] + v(&cr[1]) * m[1] + v(&cr[2]) * m[2] + v(&cr[3]) * m[3] + v(&cr[4]) * m[4] + v(&cr[5]) * m[5] + hd.rd * uu + hd.r0;
    [xdot, ydot, r, udot, vdot, rdot]
}
