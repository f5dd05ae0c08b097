//! A sufficient stability test for retuned gains: the circle criterion on the linearised yaw
//! loop with the fuzzy P term as a sector-bounded nonlinearity (docs/stability.md derives it).
//!
//! Linearised at forward speed `u0` (sway-yaw dynamics, quadratic damping vanishing at
//! `v = r = 0`), with the heading reference held, the loop state `x = [v, r, psi, z]`
//! (`z` the integral of `e = -psi`) obeys `x' = A x + B w` where `w` is the P term, and the P
//! term is `w = -phi(y)` with `y = lambda psi + (1 - lambda) r` (so `sigma = -y` is the fuzzy
//! input), `phi(y) = Kp Gu tanh(K y / (2 Ge))`. On the region `|y| <= SIGMA_MAX`, `phi` lies in
//! the sector `[k1, k2]`, `k2 = Kp Gu K / (2 Ge)` (the slope at 0), `k1 = k2 tanh(a) / a`,
//! `a = K SIGMA_MAX / (2 Ge)`. The circle criterion then gives absolute stability if
//! `A - k1 B C` is Hurwitz and `Re[1 + (k2 - k1) G1(jw)] > 0` for all `w >= 0`, where
//! `G1 = G / (1 + k1 G)`, `G(s) = C (sI - A)^-1 B`. With `G = N / D` this is: `D + k1 N` Hurwitz
//! (Routh-Hurwitz, exact) and `Re[(D + k2 N)(jw) conj((D + k1 N)(jw))] > 0`, checked at
//! [`FREQS`] log-spaced frequencies plus the limits `w -> 0` and `w -> inf`. For the PID the
//! P term is linear (`k1 = k2 = Kp`, `lambda = 1`) and only the Hurwitz test remains.
//!
//! The certificate is regional (it assumes `|y| <= SIGMA_MAX` and an unsaturated rudder) and
//! continuous-time (the controller is sampled at T = 0.1 s): a sufficient condition for the
//! linearised loop, not a proof for the nonlinear sampled system.

use crate::control::*;
use crate::math::sigmoid_pm;
use crate::simd::Flt;
use crate::vehicle::Vehicle;
use crate::Real;

/// Bound of the fuzzy input region the certificate covers (rad, about 11.5 deg: tracking near
/// the path; the approach from far away is outside it).
pub const SIGMA_MAX: Real = 0.2;
/// Frequencies checked, log-spaced in [1e-3, 1e3] rad/s.
pub const FREQS: usize = 48;

/// Frequencies checked between two tests for an early end of the grid.
const FREQ_GROUP: usize = 8;
const _: () = assert!(FREQS.is_multiple_of(FREQ_GROUP));

type M4<F> = [[F; 4]; 4];

#[inline(always)]
fn matmul<F: Flt>(a: &M4<F>, b: &M4<F>) -> M4<F> {
    let mut c = [[F::splat(0.0); 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                c[i][j] = c[i][j] + a[i][k] * b[k][j];
            }
        }
    }
    c
}

/// Sum of four values, in order from `-0.0` (as `Iterator::sum`).
#[inline(always)]
fn sum4<F: Flt>(x: [F; 4]) -> F {
    F::splat(-0.0) + x[0] + x[1] + x[2] + x[3]
}

/// `C M B`.
#[inline(always)]
fn cmb<F: Flt>(c: &[F; 4], m: &M4<F>, b: &[F; 4]) -> F {
    let mut rows = [F::splat(0.0); 4];
    for (r, mi) in rows.iter_mut().zip(m) {
        *r = sum4([mi[0] * b[0], mi[1] * b[1], mi[2] * b[2], mi[3] * b[3]]);
    }
    sum4([c[0] * rows[0], c[1] * rows[1], c[2] * rows[2], c[3] * rows[3]])
}

/// Coefficients (ascending powers) of `D(s) = det(sI - A)` (monic, degree 4) and
/// `N(s) = C adj(sI - A) B` (degree 3), by Faddeev-LeVerrier.
#[inline(always)]
fn transfer<F: Flt>(a: &M4<F>, b: &[F; 4], c: &[F; 4]) -> ([F; 5], [F; 4]) {
    let mut m: M4<F> = [[F::splat(0.0); 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = F::splat(1.0);
    }
    let mut d = [F::splat(0.0); 5];
    d[4] = F::splat(1.0);
    let mut n = [F::splat(0.0); 4];
    for k in 1..=4 {
        // N gets C M_k B at power 4 - k
        n[4 - k] = cmb(c, &m, b);
        let am = matmul(a, &m);
        let tr = sum4([am[0][0], am[1][1], am[2][2], am[3][3]]);
        let ck = -tr / F::splat(k as Real);
        d[4 - k] = ck;
        m = am;
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = row[i] + ck;
        }
    }
    (d, n)
}

/// [`transfer`] for the yaw loop's structure (the only one [`certified_plant`] builds):
/// `A = [[p, q, 0, r], [s, u, 0, w], [0, 1, 0, 0], [0, 0, -1, 0]]`, `b = [b0, b1, 0, 0]`,
/// `c = [0, c1, c2, 0]`. It performs the same operations on the same values as [`transfer`]
/// minus the products with the structural zeros and ones (and the sums of those zeros), so
/// while every value stays finite each coefficient equals [`transfer`]'s up to the sign of a
/// zero, which no later step of [`certified_plant`] can tell apart (no division follows and
/// comparisons treat both zeros alike). `None` when some input is not finite or exceeds
/// 1e30 in magnitude (then [`transfer`] itself runs): below that no product of the four
/// steps comes near overflow (entries stay below ~1e160).
#[inline(always)]
fn transfer_yaw<F: Flt>(a: &M4<F>, b: &[F; 4], c: &[F; 4]) -> Option<([F; 5], [F; 4])> {
    let (p, q, r, s, u, w) = (a[0][0], a[0][1], a[0][3], a[1][0], a[1][1], a[1][3]);
    let (b0, b1, c1, c2) = (b[0], b[1], c[1], c[2]);
    let big = F::splat(1e30);
    let mut ok = p.abs().le(big);
    for x in [q, r, s, u, w, b0, b1, c1, c2] {
        ok = F::and(ok, x.abs().le(big));
    }
    // `le` is false for NaN; an infinity fails the bound
    let (zero, one) = (F::splat(0.0), F::splat(1.0));
    if F::any(F::select(ok, zero, one).gt(zero)) {
        return None;
    }
    let mut m: M4<F> = [[one, zero, zero, zero], [zero, one, zero, zero], [zero, zero, one, zero], [zero, zero, zero, one]];
    let mut d = [zero; 5];
    d[4] = one;
    let mut n = [zero; 4];
    for k in 1..=4 {
        // C M B: rows 1 and 2 of M, columns 0 and 1
        n[4 - k] = c1 * (m[1][0] * b0 + m[1][1] * b1) + c2 * (m[2][0] * b0 + m[2][1] * b1);
        // A M, row by row (rows 2 and 3 of A pick rows 1 and -2 of M)
        let r0 = row3(p, q, r, &m[0], &m[1], &m[3]);
        let r1 = row3(s, u, w, &m[0], &m[1], &m[3]);
        let r2 = m[1];
        let r3 = [-m[2][0], -m[2][1], -m[2][2], -m[2][3]];
        let tr = ((r0[0] + r1[1]) + r2[2]) + r3[3];
        // dividing by 1, 2 or 4 is exact as a product with the reciprocal (the same rounded
        // value), which skips the division's latency in this chain; 3 is divided
        let ck = if k == 3 { -tr / F::splat(3.0) } else { -tr * F::splat(1.0 / k as Real) };
        d[4 - k] = ck;
        m = [r0, r1, r2, r3];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = row[i] + ck;
        }
    }
    Some((d, n))
}

/// `(x a_j + y b_j) + z c_j` for `j = 0..4`, written out (closures over lanes, as in
/// `from_fn`, were not inlined and cost a call per row).
#[inline(always)]
fn row3<F: Flt>(x: F, y: F, z: F, a: &[F; 4], b: &[F; 4], c: &[F; 4]) -> [F; 4] {
    [
        (x * a[0] + y * b[0]) + z * c[0],
        (x * a[1] + y * b[1]) + z * c[1],
        (x * a[2] + y * b[2]) + z * c[2],
        (x * a[3] + y * b[3]) + z * c[3],
    ]
}

/// Routh-Hurwitz for a quartic `p0 + p1 s + p2 s^2 + p3 s^3 + p4 s^4` with `p4 > 0`.
#[inline(always)]
fn hurwitz4<F: Flt>(p: &[F; 5]) -> F::Mask {
    let [a0, a1, a2, a3, a4] = *p;
    let zero = F::splat(0.0);
    let signs = F::and(F::and(F::and(a4.gt(zero), a3.gt(zero)), F::and(a2.gt(zero), a1.gt(zero))), a0.gt(zero));
    F::and(signs, F::and((a3 * a2).gt(a4 * a1), (a3 * a2 * a1).gt(a4 * a1 * a1 + a3 * a3 * a0)))
}

/// The squared frequencies `x = w^2` checked, `w` log-spaced in [1e-3, 1e3] rad/s, in
/// groups of [`FREQ_GROUP`] (fixed sizes, so the check of a group unrolls).
fn freq_grid() -> &'static [[Real; FREQ_GROUP]; FREQS / FREQ_GROUP] {
    static GRID: std::sync::OnceLock<[[Real; FREQ_GROUP]; FREQS / FREQ_GROUP]> = std::sync::OnceLock::new();
    GRID.get_or_init(|| {
        std::array::from_fn(|g| {
            std::array::from_fn(|j| {
                let i = g * FREQ_GROUP + j;
                let w = crate::math::exp((-3.0 + 6.0 * i as Real / (FREQS - 1) as Real) * std::f64::consts::LN_10);
                w * w
            })
        })
    })
}

/// `[q0, q1, q2, q3]` of `Re[D2(jw) conj(D1(jw))] = x^4 + q3 x^3 + q2 x^2 + q1 x + q0`,
/// `x = w^2`, for monic quartics `D1`, `D2` (coefficients `d[0..5]`, `d[4] = 1`): with
/// `A = d0 - d2 x + x^2` and `B = d1 - d3 x` it is `A2 A1 + x B2 B1`.
#[inline(always)]
fn re_product<F: Flt>(d2: &[F; 5], d1: &[F; 5]) -> [F; 4] {
    [
        d2[0] * d1[0],
        d2[1] * d1[1] - d2[0] * d1[2] - d2[2] * d1[0],
        d2[0] + d1[0] + d2[2] * d1[2] - d2[1] * d1[3] - d2[3] * d1[1],
        d2[3] * d1[3] - d2[2] - d1[2],
    ]
}

/// The vehicle's part of the linearised yaw loop at one forward speed: the sway-yaw matrix
/// `A2 = M^-1 F` and the rudder column `b2` (rudder sign included). It depends on the vehicle
/// and the speed only, the gains enter in [`certified_plant`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Plant<F> {
    /// `M^-1` times the linearised sway-yaw damping and Coriolis terms.
    pub a2: [[F; 2]; 2],
    /// `M^-1` times the rudder force and moment per unit rudder angle.
    pub b2: [F; 2],
}

impl<F: Flt> Plant<F> {
    /// The plant of `vehicle` at forward speed `u0` (m/s; at least 0.05), for one speed or
    /// for the speeds of a block's lanes (each lane gets exactly the scalar result).
    #[inline(always)]
    pub fn at(vehicle: &Vehicle, u0: F) -> Plant<F> {
        let v = vehicle;
        let k = F::splat;
        // (a NaN speed stays NaN: no certificate)
        let u0 = u0.max(k(0.05));
        let s = k(v.rudder_sign);
        let im = v.inv_m2.map(k);
        let f = [[k(v.Y_uv) * u0 + k(v.Y_v), k(v.Y_ur - v.m) * u0], [k(v.N_uv) * u0, k(v.N_ur) * u0 + k(v.N_r)]];
        let a2 = [[im[0] * f[0][0] + im[1] * f[1][0], im[0] * f[0][1] + im[1] * f[1][1]], [im[2] * f[0][0] + im[3] * f[1][0], im[2] * f[0][1] + im[3] * f[1][1]]];
        let g = [k(v.Y_uudr) * u0 * u0 + k(v.Y_d), k(v.N_uudr) * u0 * u0 + k(v.N_d)];
        Plant { a2, b2: [s * (im[0] * g[0] + im[1] * g[1]), s * (im[2] * g[0] + im[3] * g[1])] }
    }
}

/// Whether `gains` are certified for `vehicle` at forward speed `u0` (m/s) with the given
/// controller.
pub fn certified(vehicle: &Vehicle, u0: Real, gains: &[Real; NUM_GAINS], controller: Controller) -> bool {
    certified_region(vehicle, u0, gains, controller, SIGMA_MAX)
}

/// [`certified`] for the region `|y| <= sigma_max`.
pub fn certified_region(vehicle: &Vehicle, u0: Real, gains: &[Real; NUM_GAINS], controller: Controller, sigma_max: Real) -> bool {
    certified_plant(&Plant::at(vehicle, u0), gains, controller, sigma_max)
}

/// [`certified_region`] on a [`Plant`], for one value (`f64`) or for the [`crate::simd::W`]
/// lanes of a block at once ([`crate::simd::V`]; each lane gets exactly the scalar result).
#[inline(always)]
pub fn certified_plant<F: Flt>(p: &Plant<F>, gains: &[F; NUM_GAINS], controller: Controller, sigma_max: Real) -> F::Mask {
    let (zero, one) = (F::splat(0.0), F::splat(1.0));
    let (a2, b2) = (p.a2, p.b2);
    let (ki, kd) = (gains[G_KI], gains[G_KD]);
    let a: M4<F> = [
        [a2[0][0], a2[0][1] - b2[0] * kd, zero, b2[0] * ki],
        [a2[1][0], a2[1][1] - b2[1] * kd, zero, b2[1] * ki],
        [zero, one, zero, zero],
        [zero, zero, -one, zero],
    ];
    let b = [b2[0], b2[1], zero, zero];
    let (lam, k1, k2) = match controller {
        Controller::Pid => (one, gains[G_KP], gains[G_KP]),
        Controller::Fuzzy => {
            let k2 = gains[G_KP] * gains[G_GU] * gains[G_K] / (F::splat(2.0) * gains[G_GE]);
            let x = gains[G_K] * F::splat(sigma_max) / (F::splat(2.0) * gains[G_GE]);
            let k1 = F::select(x.lt(F::splat(1e-8)), k2, k2 * sigmoid_pm(F::splat(2.0) * x) / x);
            (gains[G_LAM], k1, k2)
        }
    };
    let c = [zero, one - lam, lam, zero];
    let finite = F::and(k1.finite(), k2.finite());
    let (d, n) = transfer_yaw(&a, &b, &c).unwrap_or_else(|| transfer(&a, &b, &c));
    let d1: [F; 5] = [d[0] + k1 * n[0], d[1] + k1 * n[1], d[2] + k1 * n[2], d[3] + k1 * n[3], d[4]];
    let stable = F::and(finite, hurwitz4(&d1));
    // a linear P term (sector of zero width) needs the Hurwitz test only
    let linear = (k2 - k1).le(F::splat(1e-12) * k2.abs().max(one));
    let d2: [F; 5] = [d[0] + k2 * n[0], d[1] + k2 * n[1], d[2] + k2 * n[2], d[3] + k2 * n[3], d[4]];
    // w -> 0: ratio d2(0) / d1(0) > 0; w -> inf: both monic quartics, ratio -> 1 > 0
    let mut failed = (d2[0] * d1[0]).le(zero);
    // Re[D2(jw) conj(D1(jw))] = A2 A1 + x B2 B1 with x = w^2, A = d0 - d2 x + x^2 (real part,
    // d4 = 1), B = d1 - d3 x (imaginary part over w): the monic quartic
    // q(x) = x^4 + q3 x^3 + q2 x^2 + q1 x + q0, whose coefficients are formed once and which is
    // evaluated on the grid by Horner's rule (a NaN value does not fail a frequency, as `<= 0`
    // is false for it); the grid is checked in groups, and once no lane's verdict can change
    // the rest is skipped
    let q = re_product(&d2, &d1);
    let undecided = F::and(stable, !linear);
    for group in freq_grid() {
        if !F::any(F::and(undecided, !failed)) {
            break;
        }
        for &x in group.iter() {
            let x = F::splat(x);
            failed = F::or(failed, ((((x + q[3]) * x + q[2]) * x + q[1]) * x + q[0]).le(zero));
        }
    }
    F::and(stable, F::or(linear, !failed))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faddeev_leverrier_matches_a_known_system() {
        // diagonal A: D = prod (s - a_i); with B = C = e_1, N = prod_{i>1} (s - a_i)
        let a: M4<Real> = [[-1.0, 0.0, 0.0, 0.0], [0.0, -2.0, 0.0, 0.0], [0.0, 0.0, -3.0, 0.0], [0.0, 0.0, 0.0, -4.0]];
        let (d, n) = transfer(&a, &[1.0, 0.0, 0.0, 0.0], &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(d, [24.0, 50.0, 35.0, 10.0, 1.0]);
        assert_eq!(n, [24.0, 26.0, 9.0, 1.0]);
        assert!(hurwitz4(&d));
        assert!(!hurwitz4(&[24.0, -50.0, 35.0, 10.0, 1.0]));
    }

    /// A stream of random values, uniform in [-1, 1] times `e^k`, `k` an integer uniform over
    /// `spread` values centred on 0 (an LCG seeded with `state`).
    fn draws(mut state: u64, spread: u64) -> impl FnMut() -> Real {
        move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let unit = (state >> 11) as Real / (1u64 << 53) as Real * 2.0 - 1.0;
            unit * crate::math::exp(((state >> 3) % spread) as Real - (spread / 2) as Real)
        }
    }

    #[test]
    fn yaw_structured_transfer_equals_the_general_one() {
        // random yaw-loop systems over many magnitudes; `==` treats 0 and -0 alike
        let mut draw = draws(0x9e37_79b9_7f4a_7c15, 24);
        for _ in 0..20_000 {
            let v: [Real; 10] = std::array::from_fn(|_| draw());
            let a: M4<Real> = [[v[0], v[1], 0.0, v[2]], [v[3], v[4], 0.0, v[5]], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0]];
            let (b, c) = ([v[6], v[7], 0.0, 0.0], [0.0, v[8], v[9], 0.0]);
            assert_eq!(transfer_yaw(&a, &b, &c), Some(transfer(&a, &b, &c)), "{v:?}");
        }
        let a: M4<Real> = [[Real::NAN, 0.0, 0.0, 0.0], [0.0; 4], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0]];
        assert_eq!(transfer_yaw(&a, &[1.0, 0.0, 0.0, 0.0], &[0.0, 1.0, 0.0, 0.0]), None);
    }

    #[test]
    fn re_product_expands_the_factored_form() {
        // A2 A1 + x B2 B1 evaluated as written and as the expanded quartic, by Horner's rule
        let mut draw = draws(0x2545_f491_4f6c_dd1d, 12);
        for _ in 0..20_000 {
            let d2 = [draw(), draw(), draw(), draw(), 1.0];
            let d1 = [draw(), draw(), draw(), draw(), 1.0];
            let q = re_product(&d2, &d1);
            for &x in freq_grid().as_flattened() {
                let (a2, b2, a1, b1) = (d2[0] - d2[2] * x + x * x, d2[1] - d2[3] * x, d1[0] - d1[2] * x + x * x, d1[1] - d1[3] * x);
                let direct = a2 * a1 + x * b2 * b1;
                let horner = (((x + q[3]) * x + q[2]) * x + q[1]) * x + q[0];
                // both round terms of magnitude up to the sum of the monomials' magnitudes
                let m = |d: &[Real; 5]| d[0].abs() + d[2].abs() * x + x * x + d[1].abs() * x.sqrt() + d[3].abs() * x * x.sqrt();
                let scale = m(&d2) * m(&d1);
                assert!((direct - horner).abs() <= 1e-13 * scale, "{d2:?} {d1:?} {x}: {direct} vs {horner}");
            }
        }
    }

    #[test]
    fn lanes_of_four_and_of_a_block_give_the_scalar_verdict() {
        // gains log-uniform over wide ranges (about half certified), random speeds, both
        // controllers: every lane of a V4 and of a V equals the scalar certificate
        use crate::simd::{V, V4, W};
        let v = Vehicle::builtin("remus100").unwrap();
        let mut draw = draws(0x6a09_e667_f3bc_c908, 8);
        let (mut yes, mut total) = (0, 0);
        for controller in [Controller::Fuzzy, Controller::Pid] {
            for _ in 0..200 {
                let g: [[Real; NUM_GAINS]; W] = std::array::from_fn(|_| std::array::from_fn(|i| if i == G_LAM { 0.5 + 0.5 * draw() } else { PAPER_GAINS[i] * draw().abs() }));
                let u: [Real; W] = std::array::from_fn(|_| 1.5 + draw().clamp(-1.4, 1.0));
                let scalar: [bool; W] = std::array::from_fn(|l| certified_region(&v, u[l], &g[l], controller, SIGMA_MAX));
                let gv: [V; NUM_GAINS] = std::array::from_fn(|i| V(std::array::from_fn(|l| g[l][i])));
                let block = certified_plant(&Plant::at(&v, V(u)), &gv, controller, SIGMA_MAX);
                for q in 0..W / 4 {
                    let g4: [V4; NUM_GAINS] = std::array::from_fn(|i| V4(std::array::from_fn(|j| g[4 * q + j][i])));
                    let four = certified_plant(&Plant::at(&v, V4(std::array::from_fn(|j| u[4 * q + j]))), &g4, controller, SIGMA_MAX);
                    for j in 0..4 {
                        assert_eq!(four.get(j), scalar[4 * q + j], "{controller:?} {:?} {}", g[4 * q + j], u[4 * q + j]);
                    }
                }
                for l in 0..W {
                    assert_eq!(block.get(l), scalar[l]);
                    yes += scalar[l] as usize;
                    total += 1;
                }
            }
        }
        assert!(yes > total / 10 && yes < total * 9 / 10, "{yes} of {total} certified");
    }

    #[test]
    fn paper_settings() {
        // documented in docs/stability.md: certified near the path at all three speeds, not for
        // the whole approach region at 1.0 and 1.5 m/s
        let v = Vehicle::builtin("remus100").unwrap();
        for u in [1.0, 1.5, 2.0] {
            assert!(certified(&v, u, &PAPER_GAINS, Controller::Fuzzy), "{u}");
            assert!(!certified_region(&v, u, &PAPER_GAINS, Controller::Fuzzy, std::f64::consts::FRAC_PI_2), "{u}");
        }
        assert!(!certified_region(&v, 1.0, &PAPER_GAINS, Controller::Fuzzy, 0.35));
        assert!(certified_region(&v, 2.0, &PAPER_GAINS, Controller::Fuzzy, 0.7));
    }

    #[test]
    fn huge_gain_is_not_certified_and_paper_pid_is() {
        let v = Vehicle::builtin("remus100").unwrap();
        assert!(certified(&v, 1.5, &PAPER_GAINS, Controller::Pid));
        let mut g = PAPER_GAINS;
        g[G_KD] = 0.0;
        g[G_KI] = 50.0;
        assert!(!certified(&v, 1.5, &g, Controller::Pid));
    }
}
