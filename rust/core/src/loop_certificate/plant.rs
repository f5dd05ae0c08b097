//! The sampled loop as a discrete Lur'e system (docs/stability.md, "Model"): the vehicle's
//! sway-yaw dynamics linearised at the steady turn of speed `u0` and path curvature `kappa`,
//! the Serret-Frenet cross-track kinematics and the virtual-target law, sampled with a
//! zero-order hold at the control period (matrix exponential), closed by the discrete heading
//! controller as the engine runs it. The three nonlinear channels (guidance sigmoid, fuzzy P
//! term, rudder saturation) are left open: `x+ = A x + B w + E f`, `y = C x + D w`,
//! `w = -phi(y)`, `f` the sway force and yaw moment of the disturbance.

use nalgebra::{SMatrix, SVector};

use crate::control::*;
use crate::vehicle::Vehicle;
use crate::Real;

/// Loop state: `[dv, dr, dtheta, l_n, l_t, z_prev, e_prev]`.
pub const NX: usize = 7;
/// Nonlinear channels: guidance, fuzzy P term, rudder saturation.
pub const NW: usize = 3;
/// State matrix.
pub type Mx = SMatrix<Real, NX, NX>;
/// Channel input matrix.
pub type Bx = SMatrix<Real, NX, NW>;
/// Channel output matrix.
pub type Cx = SMatrix<Real, NW, NX>;
/// Channel feedthrough (strictly lower triangular).
pub type Dx = SMatrix<Real, NW, NW>;
/// Disturbance input matrix (sway force N, yaw moment N m, held over a period).
pub type Ex = SMatrix<Real, NX, 2>;

/// State indices used outside this module.
pub const X_DTHETA: usize = 2;
/// Cross-track error state.
pub const X_LN: usize = 3;
/// Previous heading error state.
pub const X_EPREV: usize = 6;

/// The open loop at one operating point.
#[derive(Debug, Clone)]
pub struct LoopModel {
    /// `A`.
    pub a: Mx,
    /// `B`.
    pub b: Bx,
    /// `C`.
    pub c: Cx,
    /// `D`.
    pub d: Dx,
    /// `E`.
    pub e: Ex,
    /// Steady rudder of the turn (yaw input units).
    pub d0: Real,
    /// The loop state of a start at rest on the path, heading along the tangent, with zero
    /// integral, relative to the steady turn: `[-v0, -r0, beta0, 0, 0, -z0, 0]`. The steady
    /// heading is the tangent's minus the steady sideslip `beta0 = atan2(v0, u0)`, so a
    /// heading error `h` relative to the tangent is `dtheta = h + beta0`.
    pub rest: SVector<Real, NX>,
}

/// Sway-yaw forces `[Y, N]` (without the mass matrix) at surge speed `u`.
#[allow(non_snake_case)]
pub(crate) fn forces(v: &Vehicle, u: Real, vv: Real, r: Real, d: Real) -> [Real; 2] {
    let Y = v.Y_vv * vv * vv.abs() + v.Y_v * vv + v.Y_rr * r * r.abs() + v.Y_uv * u * vv + (v.Y_ur - v.m) * u * r + (v.Y_uudr * u * u + v.Y_d) * d;
    let N = v.N_vv * vv * vv.abs() + v.N_uv * u * vv + v.N_rr * r * r.abs() + v.N_r * r + v.N_ur * u * r + (v.N_uudr * u * u + v.N_d) * d;
    [Y, N]
}

/// Steady turn at surge speed `u0` on curvature `kappa >= 0`: `(v0, r0, d0)` with
/// `r0 = kappa sqrt(u0^2 + v0^2)` and zero sway force and yaw moment (Newton on `(v0, d0)`).
pub fn steady_turn(v: &Vehicle, u0: Real, kappa: Real) -> Option<(Real, Real, Real)> {
    if kappa == 0.0 {
        return Some((0.0, 0.0, 0.0));
    }
    let (mut vv, mut d) = (0.0, 0.0);
    for _ in 0..50 {
        let r = kappa * (u0 * u0 + vv * vv).sqrt();
        let f = forces(v, u0, vv, r, d);
        let h = 1e-7;
        let rv = kappa * (u0 * u0 + (vv + h) * (vv + h)).sqrt();
        let fv = forces(v, u0, vv + h, rv, d);
        let fd = forces(v, u0, vv, r, d + h);
        let j = [[(fv[0] - f[0]) / h, (fd[0] - f[0]) / h], [(fv[1] - f[1]) / h, (fd[1] - f[1]) / h]];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.abs() < 1e-300 || !det.is_finite() {
            return None;
        }
        let dv = (j[1][1] * f[0] - j[0][1] * f[1]) / det;
        let dd = (-j[1][0] * f[0] + j[0][0] * f[1]) / det;
        vv -= dv;
        d -= dd;
        if dv.abs() < 1e-13 && dd.abs() < 1e-13 {
            let r = kappa * (u0 * u0 + vv * vv).sqrt();
            return if vv.is_finite() && d.is_finite() { Some((vv, r, d)) } else { None };
        }
    }
    None
}

/// The continuous plant `[dv, dr, dtheta, l_n, l_t]` at the steady turn of `(u0, kappa)`,
/// augmented with the rudder and the sway-force and yaw-moment disturbances as held states
/// 5-7, and `d beta / d v`.
pub(crate) fn continuous_plant(veh: &Vehicle, u0: Real, kappa: Real) -> Option<(SMatrix<Real, 8, 8>, Real)> {
    let (v0, r0, _) = steady_turn(veh, u0, kappa)?;
    let vt = (u0 * u0 + v0 * v0).sqrt();
    let cb = u0 / (vt * vt); // d beta / d v
    // Jacobian of the sway-yaw forces at the steady turn (u held at u0)
    let jy = [2.0 * veh.Y_vv * v0.abs() + veh.Y_v + veh.Y_uv * u0, 2.0 * veh.Y_rr * r0.abs() + (veh.Y_ur - veh.m) * u0, veh.Y_uudr * u0 * u0 + veh.Y_d];
    let jn = [2.0 * veh.N_vv * v0.abs() + veh.N_uv * u0, 2.0 * veh.N_rr * r0.abs() + veh.N_r + veh.N_ur * u0, veh.N_uudr * u0 * u0 + veh.N_d];
    let im = veh.inv_m2;
    let row = |k: usize| [im[2 * k] * jy[0] + im[2 * k + 1] * jn[0], im[2 * k] * jy[1] + im[2 * k + 1] * jn[1], im[2 * k] * jy[2] + im[2 * k + 1] * jn[2]];
    let (fv, fr) = (row(0), row(1));
    let ks = crate::kernel::K_S;
    let mut ac = SMatrix::<Real, 8, 8>::zeros();
    // sway force and yaw moment disturbances (columns 6, 7), rudder (column 5)
    ac[(0, 6)] = im[0];
    ac[(0, 7)] = im[1];
    ac[(1, 6)] = im[2];
    ac[(1, 7)] = im[3];
    ac[(0, 0)] = fv[0];
    ac[(0, 1)] = fv[1];
    ac[(0, 5)] = fv[2];
    ac[(1, 0)] = fr[0];
    ac[(1, 1)] = fr[1];
    ac[(1, 5)] = fr[2];
    // dtheta' = dr - kappa (v0 / V) dv - kappa k_s l_t
    ac[(2, 1)] = 1.0;
    ac[(2, 0)] = -kappa * v0 / vt;
    ac[(2, 4)] = -kappa * ks;
    // l_n' = V (dtheta + cb dv) - kappa V l_t
    ac[(3, 2)] = vt;
    ac[(3, 0)] = vt * cb;
    ac[(3, 4)] = -kappa * vt;
    // l_t' = V kappa l_n - k_s l_t
    ac[(4, 3)] = vt * kappa;
    ac[(4, 4)] = -ks;
    Some((ac, cb))
}

/// The discrete open loop at `(u0, kappa)` with control period `t`, or `None` without a
/// steady turn inside the rudder limit.
pub fn loop_model(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, t: Real, u0: Real, kappa: Real) -> Option<LoopModel> {
    let (v0, r0, d0) = steady_turn(veh, u0, kappa)?;
    if d0.abs() >= veh.yaw_input_limit {
        return None;
    }
    let (ac, cb) = continuous_plant(veh, u0, kappa)?;
    let phi = (ac * t).exp();
    if phi.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let (lam, ki, kd) = match controller {
        Controller::Fuzzy => (g[G_LAM], g[G_KI], g[G_KD]),
        Controller::Pid => (1.0, g[G_KI], g[G_KD]),
    };
    // e = w1 - dtheta - cb dv
    let mut ce = SVector::<Real, NX>::zeros();
    ce[0] = -cb;
    ce[X_DTHETA] = -1.0;
    let (sa, sb) = (lam + (1.0 - lam) / t, (1.0 - lam) / t); // sigma = sa e - sb e_prev
    let (mut a, mut b, mut c, mut d, mut e) = (Mx::zeros(), Bx::zeros(), Cx::zeros(), Dx::zeros(), Ex::zeros());
    for i in 0..5 {
        for j in 0..5 {
            a[(i, j)] = phi[(i, j)];
        }
        b[(i, 2)] = phi[(i, 5)];
        e[(i, 0)] = phi[(i, 6)];
        e[(i, 1)] = phi[(i, 7)];
    }
    // z+ = z_prev + T e (z is dropped when KI = 0: it then affects nothing), e_prev+ = e
    for j in 0..NX {
        a[(5, j)] = t * ce[j];
        a[(X_EPREV, j)] = ce[j];
    }
    a[(5, 5)] = if ki > 0.0 { 1.0 } else { 0.0 };
    b[(5, 0)] = t;
    b[(X_EPREV, 0)] = 1.0;
    // y1 = l_n
    c[(0, X_LN)] = 1.0;
    // y2 = -sigma = -sa e + sb e_prev
    for j in 0..NX {
        c[(1, j)] = -sa * ce[j];
    }
    c[(1, X_EPREV)] += sb;
    d[(1, 0)] = -sa;
    // o = w2 + KI (z_prev + T e) - KD dr;  y3 = -sign o
    let s = veh.rudder_sign;
    for j in 0..NX {
        let mut o = ki * t * ce[j];
        if j == 5 {
            o += ki;
        }
        if j == 1 {
            o -= kd;
        }
        c[(2, j)] = -s * o;
    }
    d[(2, 0)] = -s * ki * t;
    d[(2, 1)] = -s;
    // the steady turn's integral: o0 = KI z0 - KD r0 = sign d0
    let mut rest = SVector::<Real, NX>::zeros();
    rest[0] = -v0;
    rest[1] = -r0;
    rest[X_DTHETA] = v0.atan2(u0);
    if ki > 0.0 {
        rest[5] = -(s * d0 + kd * r0) / ki;
    }
    Some(LoopModel { a, b, c, d, e, d0, rest })
}

/// The part of the sway force and yaw moment the linearisation at the steady turn leaves out:
/// the quadratic damping `Y_vv v|v| + Y_rr r|r|`, `N_vv v|v| + N_rr r|r|` minus its tangent at
/// `(v0, r0)` (surge held, so every other term of the sway-yaw forces is linear). A design
/// diagnostic (`falsify --quadratic`): the proof does not contain it.
#[derive(Debug, Clone, Copy)]
#[allow(non_snake_case)]
pub struct QuadraticDamping {
    v0: Real,
    r0: Real,
    Y: [Real; 2],
    N: [Real; 2],
}

impl QuadraticDamping {
    /// At the steady turn of `(u0, kappa)`, `None` without one.
    pub fn new(veh: &Vehicle, u0: Real, kappa: Real) -> Option<QuadraticDamping> {
        let (v0, r0, _) = steady_turn(veh, u0, kappa)?;
        Some(QuadraticDamping { v0, r0, Y: [veh.Y_vv, veh.Y_rr], N: [veh.N_vv, veh.N_rr] })
    }

    /// `[Y, N]` at the loop state `x` (`dv = x[0]`, `dr = x[1]`).
    pub fn force(&self, x: &[Real; NX]) -> [Real; 2] {
        // (c + y)|c + y| - c|c| - 2|c| y: zero with zero slope at y = 0
        let h = |c: Real, y: Real| (c + y) * (c + y).abs() - c * c.abs() - 2.0 * c.abs() * y;
        let (hv, hr) = (h(self.v0, x[0]), h(self.r0, x[1]));
        [self.Y[0] * hv + self.Y[1] * hr, self.N[0] * hv + self.N[1] * hr]
    }
}

/// The loop closed with the channel slopes `k` (`w = -k y - p`): `(A1, B1, C1, D1)` with
/// `x+ = A1 x - B1 p`, `y = C1 x - D1 p`.
pub fn transform(a: &Mx, b: &Bx, c: &Cx, d: &Dx, k: &[Real; NW]) -> Option<(Mx, Bx, Cx, Dx)> {
    let k = Dx::from_diagonal(&SVector::from(*k));
    let ik = (Dx::identity() + d * k).try_inverse()?;
    let c1 = ik * c;
    let d1 = ik * d;
    let a1 = a - b * k * c1;
    let b1 = b - b * k * d1;
    Some((a1, b1, c1, d1))
}

/// Spectral radius of `a` (None if the Schur iteration does not converge).
pub fn spectral_radius(a: &Mx) -> Option<Real> {
    let s = nalgebra::linalg::Schur::try_new(*a, 1e-14, 500)?;
    let ev = s.complex_eigenvalues();
    Some(ev.iter().map(|z| z.norm()).fold(0.0, Real::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_plant_matches_a_fine_integration() {
        // the discrete plant (matrix exponential) equals 2000 RK4 steps of the continuous model
        let v = Vehicle::builtin("remus100").unwrap();
        let kappa = 1.0 / 24.0;
        let m = loop_model(&v, &PAPER_GAINS, Controller::Fuzzy, 0.1, 1.5, kappa).unwrap();
        let ac = continuous_plant(&v, 1.5, kappa).unwrap().0;
        let n = 2000;
        let h = 0.1 / n as Real;
        for col in 0..8 {
            let mut x = SVector::<Real, 8>::zeros();
            x[col] = 1.0;
            for _ in 0..n {
                let k1 = ac * x;
                let k2 = ac * (x + k1 * (0.5 * h));
                let k3 = ac * (x + k2 * (0.5 * h));
                let k4 = ac * (x + k3 * h);
                x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            }
            for row in 0..5 {
                let want = match col {
                    0..=4 => m.a[(row, col)],
                    5 => m.b[(row, 2)],
                    _ => m.e[(row, col - 6)],
                };
                assert!((x[row] - want).abs() < 1e-10 * (1.0 + want.abs()), "{row},{col}: {} vs {want}", x[row]);
            }
        }
    }

    #[test]
    fn the_quadratic_damping_is_what_the_linearisation_leaves_out() {
        // forces at (v0 + dv, r0 + dr) = forces at the turn (zero) + the tangent, here by
        // central differences, applied to (dv, dr) + the residual
        let v = Vehicle::builtin("remus100").unwrap();
        let (u0, kappa) = (1.5, 1.0 / 15.0);
        let (v0, r0, d0) = steady_turn(&v, u0, kappa).unwrap();
        let q = QuadraticDamping::new(&v, u0, kappa).unwrap();
        let h = 1e-6;
        let diff = |a: [Real; 2], b: [Real; 2]| [(a[0] - b[0]) / (2.0 * h), (a[1] - b[1]) / (2.0 * h)];
        let fv = diff(forces(&v, u0, v0 + h, r0, d0), forces(&v, u0, v0 - h, r0, d0));
        let fr = diff(forces(&v, u0, v0, r0 + h, d0), forces(&v, u0, v0, r0 - h, d0));
        for (dv, dr) in [(0.0, 0.0), (0.02, -0.05), (-0.1, -0.2), (0.05, 0.3)] {
            let mut x = [0.0; NX];
            (x[0], x[1]) = (dv, dr);
            let want = forces(&v, u0, v0 + dv, r0 + dr, d0);
            let got = q.force(&x);
            for k in 0..2 {
                let lin = fv[k] * dv + fr[k] * dr;
                assert!((lin + got[k] - want[k]).abs() < 1e-6, "{dv} {dr}: {k}: {lin} + {} vs {}", got[k], want[k]);
            }
            // the residual is not small once the yaw rate crosses zero
            if dr < -r0 {
                assert!(got[1].abs() > 1e-3, "{got:?}");
            }
        }
    }

    #[test]
    fn steady_turn_balances_the_forces() {
        let v = Vehicle::builtin("remus100").unwrap();
        let (vv, r, d) = steady_turn(&v, 1.5, 0.05).unwrap();
        let f = forces(&v, 1.5, vv, r, d);
        assert!(f[0].abs() < 1e-9 && f[1].abs() < 1e-9, "{f:?}");
        assert!((r - 0.05 * (1.5f64 * 1.5 + vv * vv).sqrt()).abs() < 1e-12);
        assert!(d.abs() < v.yaw_input_limit);
    }
}
