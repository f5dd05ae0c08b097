//! A stability certificate for the whole sampled path-following loop (docs/stability.md,
//! "The loop certificate"): approach-angle guidance, Serret-Frenet cross-track kinematics,
//! virtual target, vehicle sway-yaw dynamics and the discrete heading controller, linearised
//! about the path at speed `u0` and curvature `kappa`, sampled with a zero-order hold at the
//! control period `T`, with three sector nonlinearities: the guidance sigmoid, the fuzzy P
//! term and the rudder saturation.
//!
//! The loop is a discrete-time Lur'e system `x+ = A x + B w`, `y = C x + D w`, `w = -phi(y)`,
//! `phi = diag(phi_1, phi_2, phi_3)` with `phi_i` in the sector `[a_i, b_i]` on the certified
//! region (lateral error, fuzzy input and rudder-demand bounds of [`Region`]). It is absolutely
//! stable (the multivariable discrete circle criterion) if, after the loop transformation
//! around `K1 = diag(a)`, `A1` is Schur and `He[M (I + (K2 - K1) G1(e^{j theta}))] > 0` for
//! every `theta` in `[0, pi]`, for some diagonal `M > 0`. The frequency condition is checked on
//! an adaptive grid with a proven bound on the variation of the Hermitian matrix between grid
//! points (see [`frequency_condition`]): a pass is exact, not sampled.

// NaN must fail every check: negated comparisons are deliberate.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Complex, SMatrix, SVector};

use crate::control::*;
use crate::vehicle::Vehicle;
use crate::Real;

type C64 = Complex<Real>;
/// Loop state: `[dv, dr, dtheta, l_n, l_t, z_prev, e_prev]`.
const NX: usize = 7;
/// Nonlinear channels: guidance, fuzzy P term, rudder saturation.
const NW: usize = 3;
type Mx = SMatrix<Real, NX, NX>;
type Bx = SMatrix<Real, NX, NW>;
type Cx = SMatrix<Real, NW, NX>;
type Dx = SMatrix<Real, NW, NW>;

/// Bounds of the region on which the sector bounds of the nonlinearities hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// `|l_n| <= lateral` (m): lower sector bound of the guidance sigmoid.
    pub lateral: Real,
    /// `|sigma| <= sigma` (rad, fuzzy input `lambda e + (1 - lambda) e_dot`): lower sector
    /// bound of the fuzzy P term.
    pub sigma: Real,
    /// `|rudder demand - equilibrium rudder| <= rudder` (in units of the yaw input): lower
    /// sector bound of the saturation.
    pub rudder: Real,
}

/// The default region (docs/stability.md).
pub const DEFAULT_REGION: Region = Region { lateral: 2.0, sigma: 0.02, rudder: 0.02 };
/// The default certified decay time constant (s).
pub const DEFAULT_DECAY_TIME: Real = 20.0;
/// The default bound of the lateral error forced by the paper's disturbance (m).
pub const DEFAULT_FORCED_LATERAL: Real = 0.5;

/// What the certificate covers: control period, speed and curvature envelope, region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Control period `T` (s).
    pub control_period: Real,
    /// Forward speed range `[lo, hi]` (m/s): checked at `lo`, the midpoint and `hi`.
    pub speed: [Real; 2],
    /// Path curvature magnitude range `[lo, hi]` (1/m): checked at `lo`, the midpoint and `hi`
    /// (the model is mirror-symmetric, so the sign of the curvature does not matter).
    pub curvature: [Real; 2],
    /// Region of the sector bounds.
    pub region: Region,
    /// Certified decay time constant `tau` (s): the state decays at least like
    /// `exp(-t / tau)` (the criterion is applied to the loop scaled by `rho = exp(-T / tau)`);
    /// infinite for plain asymptotic stability.
    pub decay_time: Real,
    /// Bound on the amplitude of the lateral error forced by the paper's disturbance
    /// (docs/model.md section 3: `Y_d = 3 sin(0.1 t)` N, `N_d = sin(0.15 t)` N m) in the
    /// linearised loop (m); infinite for no check.
    pub forced_lateral: Real,
}

impl Envelope {
    /// A single operating point: speed `u0`, curvature `kappa`, period `t`, default region.
    pub fn point(t: Real, u0: Real, kappa: Real) -> Envelope {
        Envelope { control_period: t, speed: [u0, u0], curvature: [kappa.abs(), kappa.abs()], region: DEFAULT_REGION, decay_time: DEFAULT_DECAY_TIME, forced_lateral: DEFAULT_FORCED_LATERAL }
    }
}

/// Why a loop is not certified (or that it is, with the multiplier found).
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Certified at every checked operating point.
    Certified,
    /// Invalid input (non-finite or out-of-domain gains, envelope or vehicle values).
    InvalidInput(&'static str),
    /// No steady turn at this speed and curvature within the rudder limit.
    NoEquilibrium {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
    },
    /// The loop closed with the lower sector bounds is not Schur stable.
    NotSchur {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
        /// Spectral radius of `A1`.
        radius: Real,
    },
    /// The linearised loop's lateral error forced by the paper's disturbance exceeds the bound.
    Forced {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
        /// Amplitude bound (m): the sum of the amplitudes of the two sinusoids.
        amplitude: Real,
    },
    /// The frequency condition fails (no multiplier found).
    Frequency {
        /// Speed (m/s).
        u0: Real,
        /// Curvature (1/m).
        kappa: Real,
    },
}

impl Verdict {
    /// Whether this verdict is [`Verdict::Certified`].
    pub fn is_certified(&self) -> bool {
        matches!(self, Verdict::Certified)
    }
}

/// Whether the loop with `gains` (fuzzy or PID controller) is certified on `env` for `vehicle`.
pub fn loop_certified(vehicle: &Vehicle, gains: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> bool {
    loop_verdict(vehicle, gains, controller, env).is_certified()
}

/// [`loop_certified`] with the reason of a refusal.
pub fn loop_verdict(vehicle: &Vehicle, gains: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Verdict {
    if let Some(why) = check_inputs(gains, controller, env) {
        return Verdict::InvalidInput(why);
    }
    let pts = |r: [Real; 2]| if r[1] > r[0] { vec![r[0], 0.5 * (r[0] + r[1]), r[1]] } else { vec![r[0]] };
    for &u0 in &pts(env.speed) {
        for &kappa in &pts(env.curvature) {
            let v = point_verdict(vehicle, gains, controller, env, u0, kappa);
            if !v.is_certified() {
                return v;
            }
        }
    }
    Verdict::Certified
}

fn check_inputs(g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Option<&'static str> {
    if g.iter().any(|x| !x.is_finite()) {
        return Some("gains must be finite");
    }
    if controller == Controller::Fuzzy && !(g[G_K] > 0.0 && g[G_GE] > 0.0 && g[G_GU] > 0.0 && (0.0..=1.0).contains(&g[G_LAM])) {
        return Some("fuzzy gains need K, Ge, Gu > 0 and lambda in [0, 1]");
    }
    if [G_KP, G_KI, G_KD, G_KN, G_PSIL].iter().any(|&i| g[i] < 0.0) {
        return Some("Kp, KI, KD, k_N, psi_l must be >= 0");
    }
    let t = env.control_period;
    if !(t.is_finite() && t > 0.0 && t <= 10.0) {
        return Some("control_period must be in (0, 10] s");
    }
    let [u0, u1] = env.speed;
    if !(u0.is_finite() && u1.is_finite() && u0 > 0.0 && u0 <= u1) {
        return Some("speed range must be finite with 0 < lo <= hi");
    }
    let [k0, k1] = env.curvature;
    if !(k0.is_finite() && k1.is_finite() && k0 >= 0.0 && k0 <= k1) {
        return Some("curvature range must be finite with 0 <= lo <= hi");
    }
    let r = env.region;
    if !(env.forced_lateral > 0.0) {
        return Some("forced_lateral must be > 0 (infinite for no check)");
    }
    if !(env.decay_time > 0.0) {
        return Some("decay_time must be > 0 (infinite for plain stability)");
    }
    if !(r.lateral > 0.0 && r.sigma > 0.0 && r.rudder > 0.0 && r.lateral.is_finite() && r.sigma.is_finite() && r.rudder.is_finite()) {
        return Some("region bounds must be finite and > 0");
    }
    None
}

/// Sway-yaw forces `[Y, N]` (without the mass matrix) at surge speed `u`.
#[allow(non_snake_case)]
fn forces(v: &Vehicle, u: Real, vv: Real, r: Real, d: Real) -> [Real; 2] {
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
/// 6-8, and `d beta / d v`.
fn continuous_plant(veh: &Vehicle, u0: Real, kappa: Real) -> Option<(SMatrix<Real, 8, 8>, Real)> {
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
    // continuous plant [dv, dr, dtheta, l_n, l_t] driven by the rudder, augmented for the ZOH
    let mut ac = SMatrix::<Real, 8, 8>::zeros();
    // sway force and yaw moment disturbances (columns 6, 7)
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

/// The discrete Lur'e system of the loop at `(u0, kappa)`: `(A, B, C, D)` and the sector
/// bounds `(a, b)` of the three channels, or `None` without a steady turn in the rudder limit.
#[allow(clippy::type_complexity)]
pub fn lure_system(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> Option<(Mx, Bx, Cx, Dx, [Real; NW], [Real; NW])> {
    lure_system_forced(veh, g, controller, env, u0, kappa).map(|(a, b, c, d, lo, hi, _)| (a, b, c, d, lo, hi))
}

/// [`lure_system`] plus the discrete input matrix of the sway-force and yaw-moment
/// disturbances (held over a period).
#[allow(clippy::type_complexity)]
fn lure_system_forced(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> Option<(Mx, Bx, Cx, Dx, [Real; NW], [Real; NW], SMatrix<Real, NX, 2>)> {
    let t = env.control_period;
    let (_, _, d0) = steady_turn(veh, u0, kappa)?;
    let dmax = veh.yaw_input_limit;
    if d0.abs() >= dmax {
        return None;
    }
    let (ac, cb) = continuous_plant(veh, u0, kappa)?;
    let phi = (ac * t).exp();
    if phi.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let (lam, kp, ki, kd) = match controller {
        Controller::Fuzzy => (g[G_LAM], g[G_KP], g[G_KI], g[G_KD]),
        Controller::Pid => (1.0, g[G_KP], g[G_KI], g[G_KD]),
    };
    // e = w1 - dtheta - cb dv
    let mut ce = SVector::<Real, NX>::zeros();
    ce[0] = -cb;
    ce[2] = -1.0;
    let de = [1.0, 0.0, 0.0];
    let (sa, sb) = (lam + (1.0 - lam) / t, (1.0 - lam) / t); // sigma = sa e - sb e_prev
    let mut a = Mx::zeros();
    let mut b = Bx::zeros();
    let mut c = Cx::zeros();
    let mut d = Dx::zeros();
    let mut ef = SMatrix::<Real, NX, 2>::zeros();
    for i in 0..5 {
        for j in 0..5 {
            a[(i, j)] = phi[(i, j)];
        }
        b[(i, 2)] = phi[(i, 5)];
        ef[(i, 0)] = phi[(i, 6)];
        ef[(i, 1)] = phi[(i, 7)];
    }
    // z+ = z_prev + T e (z is dropped when KI = 0: it then affects nothing)
    for j in 0..NX {
        a[(5, j)] = t * ce[j];
        a[(6, j)] = ce[j];
    }
    a[(5, 5)] = if ki > 0.0 { 1.0 } else { 0.0 };
    b[(5, 0)] = t * de[0];
    b[(6, 0)] = de[0];
    // y1 = l_n
    c[(0, 3)] = 1.0;
    // y2 = -sigma = -sa e + sb e_prev
    for j in 0..NX {
        c[(1, j)] = -sa * ce[j];
    }
    c[(1, 6)] += sb;
    d[(1, 0)] = -sa * de[0];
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
    d[(2, 0)] = -s * ki * t * de[0];
    d[(2, 1)] = -s;
    // sectors on the region: the fuzzy input bound covers the largest heading error the
    // guidance demands inside the lateral bound, the rudder bound the P term at that input
    let mut r = env.region;
    r.sigma = r.sigma.max(g[G_PSIL] * crate::math::sigmoid_pm(g[G_KN] * r.lateral));
    let p_at = match controller {
        Controller::Fuzzy => kp * g[G_GU] * crate::math::sigmoid_pm(g[G_K] * r.sigma / g[G_GE]),
        Controller::Pid => kp * r.sigma,
    };
    r.rudder = r.rudder.max(p_at);
    let b1 = g[G_PSIL] * g[G_KN] / 2.0;
    let a1 = if b1 == 0.0 { 0.0 } else { g[G_PSIL] * crate::math::sigmoid_pm(g[G_KN] * r.lateral) / r.lateral };
    let (a2, b2) = match controller {
        Controller::Pid => (kp, kp),
        Controller::Fuzzy => {
            let b2 = kp * g[G_GU] * g[G_K] / (2.0 * g[G_GE]);
            (kp * g[G_GU] * crate::math::sigmoid_pm(g[G_K] * r.sigma / g[G_GE]) / r.sigma, b2)
        }
    };
    let room = dmax - d0.abs();
    let a3 = if r.rudder <= room { 1.0 } else { room / r.rudder };
    let (lo, hi) = ([a1.min(b1), a2.min(b2), a3], [b1, b2, 1.0]);
    if lo.iter().chain(hi.iter()).any(|x| !x.is_finite()) {
        return None;
    }
    Some((a, b, c, d, lo, hi, ef))
}

/// The sampled loop closed with the lower sector bounds `K1`: `(A1, B1, C1, D1)` of
/// `G1 = G (I + K1 G)^-1`.
fn transform(a: &Mx, b: &Bx, c: &Cx, d: &Dx, k1: &[Real; NW]) -> Option<(Mx, Bx, Cx, Dx)> {
    let k = Dx::from_diagonal(&SVector::from(*k1));
    let ik = (Dx::identity() + d * k).try_inverse()?;
    let c1 = ik * c;
    let d1 = ik * d;
    let a1 = a - b * k * c1;
    let b1 = b - b * k * d1;
    Some((a1, b1, c1, d1))
}

/// Amplitude bound of `l_n` forced by the paper's sway force `3 sin(0.1 t + 1)` N and yaw
/// moment `sin(0.15 t)` N m in the loop linearised at the path (slopes `k`): the sum of the two
/// steady-state amplitudes (infinite if that loop is not Schur).
fn forced_lateral(a: &Mx, b: &Bx, c: &Cx, d: &Dx, k: &[Real; NW], ef: &SMatrix<Real, NX, 2>, t: Real) -> Real {
    let Some((acl, ..)) = transform(a, b, c, d, k) else { return Real::INFINITY };
    if !(spectral_radius(&acl).unwrap_or(Real::INFINITY) < 1.0) {
        return Real::INFINITY;
    }
    let mut amp = 0.0;
    for (col, w, f) in [(0usize, 0.1, 3.0), (1usize, 0.15, 1.0)] {
        let z = C64::new((w * t).cos(), (w * t).sin());
        let mut m = acl.map(|x| C64::new(-x, 0.0));
        for i in 0..NX {
            m[(i, i)] += z;
        }
        let Some(r) = m.try_inverse() else { return Real::INFINITY };
        let x = r * ef.column(col).map(|x| C64::new(x, 0.0));
        amp += f * x[3].norm();
    }
    amp
}

/// Spectral radius of `a` (None if the Schur iteration does not converge).
pub fn spectral_radius(a: &Mx) -> Option<Real> {
    let s = nalgebra::linalg::Schur::try_new(*a, 1e-14, 500)?;
    let ev = s.complex_eigenvalues();
    Some(ev.iter().map(|z| z.norm()).fold(0.0, Real::max))
}

fn point_verdict(veh: &Vehicle, g: &[Real; NUM_GAINS], controller: Controller, env: &Envelope, u0: Real, kappa: Real) -> Verdict {
    let Some((a, b, c, d, lo, hi, ef)) = lure_system_forced(veh, g, controller, env, u0, kappa) else {
        return Verdict::NoEquilibrium { u0, kappa };
    };
    if env.forced_lateral.is_finite() {
        let amp = forced_lateral(&a, &b, &c, &d, &hi, &ef, env.control_period);
        if !(amp <= env.forced_lateral) {
            return Verdict::Forced { u0, kappa, amplitude: amp };
        }
    }
    // exponential decay at rate rho: the criterion for x~_k = x_k / rho^k (sectors are
    // invariant under that scaling)
    let rho = (-env.control_period / env.decay_time).exp();
    let (a, b) = (a / rho, b / rho);
    let Some((a1, b1, c1, d1)) = transform(&a, &b, &c, &d, &lo) else {
        return Verdict::NotSchur { u0, kappa, radius: Real::INFINITY };
    };
    let radius = spectral_radius(&a1).unwrap_or(Real::INFINITY);
    if !(radius < 1.0 - 1e-9) {
        return Verdict::NotSchur { u0, kappa, radius };
    }
    let dk: [Real; NW] = std::array::from_fn(|i| hi[i] - lo[i]);
    if frequency_condition(&a1, &b1, &c1, &d1, &dk) {
        Verdict::Certified
    } else {
        Verdict::Frequency { u0, kappa }
    }
}

/// Number of gains checked per channel by [`gain_box_verdict`] (guidance, fuzzy, rudder).
pub const BOX_POINTS: [usize; NW] = [3, 8, 4];

/// The gain-box test (a necessary condition of absolute stability, Aizerman-type, not a
/// proof): the loop with every channel replaced by a linear gain `k_i` in `[a_i, b_i]` is Schur
/// stable, checked at [`BOX_POINTS`] log-spaced gains per channel (all combinations).
pub fn gain_box_verdict(vehicle: &Vehicle, gains: &[Real; NUM_GAINS], controller: Controller, env: &Envelope) -> Verdict {
    if let Some(why) = check_inputs(gains, controller, env) {
        return Verdict::InvalidInput(why);
    }
    let pts = |r: [Real; 2]| if r[1] > r[0] { vec![r[0], 0.5 * (r[0] + r[1]), r[1]] } else { vec![r[0]] };
    for &u0 in &pts(env.speed) {
        for &kappa in &pts(env.curvature) {
            let Some((a, b, c, d, lo, hi)) = lure_system(vehicle, gains, controller, env, u0, kappa) else {
                return Verdict::NoEquilibrium { u0, kappa };
            };
            let grid = |i: usize| -> Vec<Real> {
                let n = BOX_POINTS[i];
                if hi[i] <= lo[i] || n == 1 || lo[i] <= 0.0 {
                    let lo_i = if lo[i] <= 0.0 { 1e-3 * hi[i] } else { lo[i] };
                    return if hi[i] <= lo_i { vec![hi[i]] } else { (0..n).map(|k| lo_i * (hi[i] / lo_i).powf(k as Real / (n - 1) as Real)).collect() };
                }
                (0..n).map(|k| lo[i] * (hi[i] / lo[i]).powf(k as Real / (n - 1) as Real)).collect()
            };
            let (g0, g1, g2) = (grid(0), grid(1), grid(2));
            for &k0 in &g0 {
                for &k1 in &g1 {
                    for &k2 in &g2 {
                        let Some((a1, ..)) = transform(&a, &b, &c, &d, &[k0, k1, k2]) else {
                            return Verdict::NotSchur { u0, kappa, radius: Real::INFINITY };
                        };
                        let radius = spectral_radius(&a1).unwrap_or(Real::INFINITY);
                        if !(radius < 1.0 - 1e-9) {
                            return Verdict::NotSchur { u0, kappa, radius };
                        }
                    }
                }
            }
        }
    }
    Verdict::Certified
}

/// Frequency data of `G1` restricted to the active channels at `theta`: `G1(e^{j theta})` and
/// an upper bound `rho` of `||(zI - A1)^-1||_2` (its Frobenius norm).
struct FreqPoint {
    g: SMatrix<C64, NW, NW>,
    rho: Real,
    /// `C1 R(z)` and `R(z) B1`.
    cr: SMatrix<C64, NW, NX>,
    rb: SMatrix<C64, NX, NW>,
}

fn eval(a1: &Mx, b1: &Bx, c1: &Cx, d1: &Dx, theta: Real) -> Option<FreqPoint> {
    let z = C64::new(theta.cos(), theta.sin());
    let mut m = a1.map(|x| C64::new(-x, 0.0));
    for i in 0..NX {
        m[(i, i)] += z;
    }
    let r = m.try_inverse()?;
    let rho = r.iter().map(|x| x.norm_sqr()).sum::<Real>().sqrt();
    let cr = c1.map(|x| C64::new(x, 0.0)) * r;
    let rb = r * b1.map(|x| C64::new(x, 0.0));
    let g = cr * b1.map(|x| C64::new(x, 0.0)) + d1.map(|x| C64::new(x, 0.0));
    if !rho.is_finite() {
        return None;
    }
    Some(FreqPoint { g, rho, cr, rb })
}

/// `H = He[M (I + dK G1)]` on the active channels `act` (a Hermitian matrix, `n <= 3`).
fn hermitian(p: &FreqPoint, m: &[Real; NW], dk: &[Real; NW], act: &[usize]) -> [[C64; NW]; NW] {
    let mut h = [[C64::new(0.0, 0.0); NW]; NW];
    for (ii, &i) in act.iter().enumerate() {
        for (jj, &j) in act.iter().enumerate() {
            let mut x = p.g[(i, j)] * (m[i] * dk[i]);
            if i == j {
                x += C64::new(m[i], 0.0);
            }
            h[ii][jj] += x * 0.5;
            h[jj][ii] += x.conj() * 0.5;
        }
    }
    h
}

/// Whether the Hermitian `h - beta I` (leading `n x n` block) is positive definite
/// (Sylvester's criterion, exact for `n <= 3`).
fn pd_shifted(h: &[[C64; NW]; NW], n: usize, beta: Real) -> bool {
    let a = |i: usize, j: usize| if i == j { h[i][j] - beta } else { h[i][j] };
    let d1 = a(0, 0).re;
    if n == 1 {
        return d1 > 0.0;
    }
    let d2 = (a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0)).re;
    if n == 2 {
        return d1 > 0.0 && d2 > 0.0;
    }
    let det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1)) - a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0)) + a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    d1 > 0.0 && d2 > 0.0 && det.re > 0.0
}

/// Smallest eigenvalue of the Hermitian `h` (leading `n x n`, `n <= 3`) by bisection on
/// [`pd_shifted`], to relative precision of the matrix norm `2^-30`.
fn lambda_min(h: &[[C64; NW]; NW], n: usize) -> Real {
    let nrm: Real = (0..n).map(|i| (0..n).map(|j| h[i][j].norm()).sum::<Real>()).fold(0.0, Real::max);
    let (mut lo, mut hi) = (-nrm - 1e-300, nrm + 1e-300);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if pd_shifted(h, n, mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// Coarse grid (in `theta = omega T`) used to choose the multiplier.
const COARSE: usize = 48;
/// Largest number of frequency evaluations of the exact check.
const MAX_EVALS: usize = 4000;

fn coarse_theta(i: usize) -> Real {
    if i == 0 {
        0.0
    } else {
        std::f64::consts::PI * (10.0 as Real).powf(-4.0 + 4.0 * (i - 1) as Real / (COARSE - 2) as Real)
    }
}

/// The frequency condition of the circle criterion for `A1` Schur: there is a diagonal
/// `M > 0` with `He[M (I + dK G1(e^{j theta}))] > 0` on `[0, pi]`.
///
/// The multiplier is chosen on a coarse grid (log-spaced search over `M`, then verified). The
/// verification is exact: on an interval of half-width `h` around `theta_m`,
/// `|z - z_m| <= h`, and with `R = (zI - A1)^-1`, `R_m = R(z_m)`, `rho >= ||R_m||` the resolvent
/// identity `R(z) - R_m = -(z - z_m) R_m (I + (z - z_m) R_m)^-1 R_m` gives
/// `||M dK C1 (R(z) - R_m) B1|| <= ||M dK C1 R_m||_F ||R_m B1||_F h / (1 - h rho)`, so by Weyl's
/// inequality `lambda_min(H(theta)) >= lambda_min(H(theta_m))` minus that bound;
/// an interval whose bound is not positive is bisected, and the check fails if the evaluation
/// budget runs out or any `H(theta_m)` is not positive definite.
pub fn frequency_condition(a1: &Mx, b1: &Bx, c1: &Cx, d1: &Dx, dk: &[Real; NW]) -> bool {
    let act: Vec<usize> = (0..NW).filter(|&i| dk[i] > 1e-12 * (1.0 + dk[i].abs())).collect();
    let n = act.len();
    if n == 0 {
        return true;
    }
    let mut pts = Vec::with_capacity(COARSE);
    for i in 0..COARSE {
        match eval(a1, b1, c1, d1, coarse_theta(i)) {
            Some(p) => pts.push(p),
            None => return false,
        }
    }
    // candidate multipliers: M_i = 10^x_i / dk_i, first active channel fixed at x = 0
    let margin = |m: &[Real; NW]| -> Real {
        let mn = act.iter().map(|&i| m[i]).fold(0.0, Real::max);
        pts.iter().map(|p| lambda_min(&hermitian(p, m, dk, &act), n) / mn).fold(Real::INFINITY, Real::min)
    };
    let mk = |x: &[Real; NW]| -> [Real; NW] { std::array::from_fn(|i| if dk[i] > 0.0 { (10.0 as Real).powf(x[i]) / dk[i] } else { 0.0 }) };
    let mut best_x = [0.0; NW];
    let mut best = margin(&mk(&best_x));
    let free: Vec<usize> = act.iter().copied().skip(1).collect();
    if !free.is_empty() {
        let steps: Vec<Real> = (-4..=4).map(|k| k as Real).collect();
        let mut x = [0.0; NW];
        let combos = steps.len().pow(free.len() as u32);
        for c in 0..combos {
            let mut cc = c;
            for &f in &free {
                x[f] = steps[cc % steps.len()];
                cc /= steps.len();
            }
            let v = margin(&mk(&x));
            if v > best {
                best = v;
                best_x = x;
            }
        }
        // coordinate refinement
        let mut step = 0.5;
        while step > 0.02 {
            let mut improved = false;
            for &f in &free {
                for sgn in [-1.0, 1.0] {
                    let mut y = best_x;
                    y[f] += sgn * step;
                    let v = margin(&mk(&y));
                    if v > best {
                        best = v;
                        best_x = y;
                        improved = true;
                    }
                }
            }
            if !improved {
                step *= 0.5;
            }
        }
    }
    if !(best > 0.0) {
        return false;
    }
    verify(a1, b1, c1, d1, dk, &mk(&best_x), &act)
}

/// The exact check of one multiplier on `[0, pi]` (see [`frequency_condition`]).
fn verify(a1: &Mx, b1: &Bx, c1: &Cx, d1: &Dx, dk: &[Real; NW], m: &[Real; NW], act: &[usize]) -> bool {
    let n = act.len();
    // initial intervals: the coarse grid's cells
    let mut stack: Vec<(Real, Real)> = Vec::with_capacity(256);
    let mut edges: Vec<Real> = (0..COARSE).map(coarse_theta).collect();
    edges.push(std::f64::consts::PI);
    for w in edges.windows(2).rev() {
        stack.push((w[0], w[1]));
    }
    let mut evals = 0;
    while let Some((lo, hi)) = stack.pop() {
        evals += 1;
        if evals > MAX_EVALS {
            return false;
        }
        let mid = 0.5 * (lo + hi);
        let h = 0.5 * (hi - lo);
        let Some(p) = eval(a1, b1, c1, d1, mid) else { return false };
        let hm = hermitian(&p, m, dk, act);
        // ||M dK C1 R(z_m)||_F ||R(z_m) B1||_F on the active channels
        let kcr: Real = act.iter().map(|&i| (m[i] * dk[i]).powi(2) * (0..NX).map(|j| p.cr[(i, j)].norm_sqr()).sum::<Real>()).sum::<Real>().sqrt();
        let rbn: Real = act.iter().map(|&i| (0..NX).map(|j| p.rb[(j, i)].norm_sqr()).sum::<Real>()).sum::<Real>().sqrt();
        let hr = h * p.rho;
        let bound = if hr < 0.5 { kcr * rbn * h / (1.0 - hr) } else { Real::INFINITY };
        if bound.is_finite() && pd_shifted(&hm, n, bound * (1.0 + 1e-9) + 1e-300) {
            continue;
        }
        if !pd_shifted(&hm, n, 0.0) {
            return false;
        }
        stack.push((mid, hi));
        stack.push((lo, mid));
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_plant_matches_a_fine_integration() {
        // the discrete plant (matrix exponential) equals 2000 RK4 steps of the continuous model
        let v = Vehicle::builtin("remus100").unwrap();
        let kappa = 1.0 / 24.0;
        let env = Envelope::point(0.1, 1.5, kappa);
        let (a, b, ..) = lure_system(&v, &PAPER_GAINS, Controller::Fuzzy, &env, 1.5, kappa).unwrap();
        let ac = continuous_plant(&v, 1.5, kappa).unwrap().0;
        let n = 2000;
        let h = 0.1 / n as Real;
        for col in 0..6 {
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
                let want = if col < 5 { a[(row, col)] } else { b[(row, 2)] };
                assert!((x[row] - want).abs() < 1e-10 * (1.0 + want.abs()), "{row},{col}: {} vs {want}", x[row]);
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

    /// A one-channel system `G1(z) = c / (z - p)`: `He[1 + dk G1] > 0` on the unit circle iff
    /// `dk c < 1 + p` (the minimum of `Re 1 / (z - p)` is `-1 / (1 + p)`, at `z = -1`).
    fn scalar(p: Real, c: Real, dk: Real) -> bool {
        let mut a1 = Mx::zeros();
        a1[(0, 0)] = p;
        let mut b1 = Bx::zeros();
        b1[(0, 0)] = 1.0;
        let mut c1 = Cx::zeros();
        c1[(0, 0)] = c;
        frequency_condition(&a1, &b1, &c1, &Dx::zeros(), &[dk, 0.0, 0.0])
    }

    #[test]
    fn frequency_condition_is_exact_on_a_known_case() {
        for p in [0.0, 0.5, 0.95, 0.999] {
            assert!(scalar(p, 1.0, 0.999 * (1.0 + p)), "{p}");
            assert!(!scalar(p, 1.0, 1.001 * (1.0 + p)), "{p}");
        }
    }
}
