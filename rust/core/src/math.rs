//! Deterministic, branch-free elementary functions, generic over one lane (`f64`) or
//! [`W`](crate::simd::W) lanes ([`V`](crate::simd::V)).
//!
//! The simulator must give bit-identical results on every machine, for every batch size,
//! thread count and SIMD width. Platform `libm` implementations differ in their last bits, so
//! the hot path uses these functions instead: they are built only from `+ - * /`, `sqrt`,
//! comparisons, selects and bit operations (all exactly rounded IEEE-754 operations or exact),
//! contain no data-dependent branches, and are never contracted into fused multiply-adds (Rust
//! does not contract floating-point expressions). The scalar and vector versions are the same
//! code, so they agree bit for bit. Accuracy is about one unit in the last place over the
//! argument ranges the simulator uses (|x| < 1e5 for `sincos`); the unit tests check it
//! against the standard library.

// The polynomial coefficients are the published fdlibm/Cephes values, digit for digit.
#![allow(clippy::excessive_precision)]

use crate::simd::Flt;
use crate::Real;

/// pi.
pub const PI: Real = std::f64::consts::PI;
/// 2 pi.
pub const TAU: Real = std::f64::consts::TAU;
const FRAC_PI_2: Real = std::f64::consts::FRAC_PI_2;
const FRAC_PI_4: Real = std::f64::consts::FRAC_PI_4;
const INV_TAU: Real = 1.0 / TAU;
/// 1.5 * 2^52: adding and subtracting it rounds to the nearest integer (ties to even) for
/// |x| < 2^51.
const ROUND_MAGIC: Real = 6_755_399_441_055_744.0;

#[inline(always)]
fn c<T: Flt>(x: f64) -> T {
    T::splat(x)
}

/// Round to the nearest integer, ties to even; valid for |x| < 2^51.
#[inline(always)]
pub fn round_int<T: Flt>(x: T) -> T {
    (x + c(ROUND_MAGIC)) - c(ROUND_MAGIC)
}

/// Sine and cosine of `x` (|x| < 1e5 for full accuracy), as `(sin, cos)`.
#[inline(always)]
pub fn sincos<T: Flt>(x: T) -> (T, T) {
    // Cody-Waite reduction by pi/2 in three parts (fdlibm's constants and kernels).
    const PIO2_1: Real = 1.570_796_326_734_125_614_17e+00;
    const PIO2_2: Real = 6.077_100_506_303_965_976_60e-11;
    const PIO2_2T: Real = 2.022_266_248_795_950_631_54e-21;
    let k = round_int(x * c(std::f64::consts::FRAC_2_PI));
    let r = ((x - k * c(PIO2_1)) - k * c(PIO2_2)) - k * c(PIO2_2T);
    // quadrant q = k mod 4, exactly, in floating point
    let q = k - c::<T>(4.0) * round_int(k * c(0.25) - c(0.375));
    quadrant_sincos(q, r)
}

/// `(sin, cos)` of `q pi / 2 + r` for a quadrant `q` in {0, 1, 2, 3} (as a float) and
/// |r| <= pi / 4: fdlibm's kernels and the quadrant's swaps and signs.
#[inline(always)]
fn quadrant_sincos<T: Flt>(q: T, r: T) -> (T, T) {
    const S1: Real = -1.666_666_666_666_663_243_48e-01;
    const S2: Real = 8.333_333_333_322_489_461_24e-03;
    const S3: Real = -1.984_126_982_985_794_931_34e-04;
    const S4: Real = 2.755_731_370_707_006_767_89e-06;
    const S5: Real = -2.505_076_025_340_686_341_95e-08;
    const S6: Real = 1.589_690_995_211_550_102_21e-10;
    const C1: Real = 4.166_666_666_666_660_190_37e-02;
    const C2: Real = -1.388_888_888_887_410_957_49e-03;
    const C3: Real = 2.480_158_728_947_672_941_78e-05;
    const C4: Real = -2.755_731_435_139_066_330_35e-07;
    const C5: Real = 2.087_572_321_298_174_827_90e-09;
    const C6: Real = -1.135_964_755_778_819_482_65e-11;
    let z = r * r;
    let s = r + r * z * (c::<T>(S1) + z * (c::<T>(S2) + z * (c::<T>(S3) + z * (c::<T>(S4) + z * (c::<T>(S5) + z * c(S6))))));
    let co = c::<T>(1.0) - c::<T>(0.5) * z + z * z * (c::<T>(C1) + z * (c::<T>(C2) + z * (c::<T>(C3) + z * (c::<T>(C4) + z * (c::<T>(C5) + z * c(C6))))));
    let q1 = q.eq(c(1.0));
    let q2 = q.eq(c(2.0));
    let q3 = q.eq(c(3.0));
    let swap = T::or(q1, q3);
    let sx = T::select(swap, co, s);
    let cx = T::select(swap, s, co);
    let sx = T::select(q.ge(c(2.0)), -sx, sx);
    let cx = T::select(T::or(q1, q2), -cx, cx);
    (sx, cx)
}

/// `(sin, cos)` of an angle uniform on the circle, from 64 random bits per lane (the
/// Box-Muller angle): the top 2 bits pick the quadrant `q`, the next 52 a uniform
/// `r` in `[-pi/4, pi/4)`, and the angle is `q pi / 2 + r`. Uniform like `2 pi u`, without the
/// range reduction.
#[inline(always)]
pub fn sincos_uniform(bits: [u64; crate::simd::W]) -> (crate::simd::V, crate::simd::V) {
    use crate::simd::{V, W};
    let mut q = [0.0; W];
    let mut f = [0.0; W];
    for l in 0..W {
        q[l] = (bits[l] >> 62) as Real;
        // [1, 2) from 52 bits, minus 1.5: [-0.5, 0.5)
        f[l] = f64::from_bits(((bits[l] << 2) >> 12) | (1023u64 << 52)) - 1.5;
    }
    quadrant_sincos(V(q), V(f) * V::splat(FRAC_PI_2))
}

/// Largest |d| for which [`small_sincos`] is accurate (truncation below 1e-17).
pub const SMALL_ANGLE: Real = 0.25;

/// `(sin(d) / d, sin d, cos d)` for |d| <= [`SMALL_ANGLE`] by Taylor polynomials (no
/// range reduction, no division): the kernel of [`sincos_add`] and of the path-piece
/// evaluation. Callers check the range themselves.
#[inline(always)]
pub fn small_sincos<T: Flt>(d: T) -> (T, T, T) {
    let z = d * d;
    let sinc = c::<T>(1.0)
        - z * c::<T>(1.0 / 6.0)
            * (c::<T>(1.0) - z * c::<T>(1.0 / 20.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 42.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 72.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 110.0)))));
    let cd = c::<T>(1.0)
        - z * c::<T>(0.5)
            * (c::<T>(1.0)
                - z * c::<T>(1.0 / 12.0)
                    * (c::<T>(1.0)
                        - z * c::<T>(1.0 / 30.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 56.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 90.0) * (c::<T>(1.0) - z * c::<T>(1.0 / 132.0))))));
    (sinc, d * sinc, cd)
}

/// `(sin(x + d), cos(x + d))` from `sc = (sin x, cos x)` and a small increment `d`: the
/// angle-addition formulas with [`small_sincos`] (|d| <= [`SMALL_ANGLE`]). Lanes with a
/// larger (or non-finite) `|d|` get `sincos(x + d)`, evaluated only when such a lane exists;
/// each lane's result depends on that lane alone.
#[inline(always)]
pub fn sincos_add<T: Flt>(x: T, (s, co): (T, T), d: T) -> (T, T) {
    let (_, sd, cd) = small_sincos(d);
    let sn = s * cd + co * sd;
    let cn = co * cd - s * sd;
    let small = d.abs().le(c(SMALL_ANGLE));
    let large = T::select(small, c(0.0), c(1.0)).gt(c(0.5));
    if T::any(large) {
        let (fs, fc) = sincos_cold(x + d);
        (T::select(small, sn, fs), T::select(small, cn, fc))
    } else {
        (sn, cn)
    }
}

/// [`sincos`] out of line, for rare fallbacks (keeps the hot code straight; the same
/// arithmetic, so the same bits).
#[cold]
#[inline(never)]
pub fn sincos_cold<T: Flt>(x: T) -> (T, T) {
    sincos(x)
}

/// `e^x`, for x clamped to [-700, 700].
#[inline(always)]
pub fn exp<T: Flt>(x: T) -> T {
    const LN2_HI: Real = 6.931_471_803_691_238_164_90e-01;
    const LN2_LO: Real = 1.908_214_929_270_587_700_02e-10;
    let x = x.clamp_to(c(-700.0), c(700.0));
    let m = x * c(std::f64::consts::LOG2_E) + c(ROUND_MAGIC);
    let k = m - c(ROUND_MAGIC);
    let r = (x - k * c(LN2_HI)) - k * c(LN2_LO);
    // Taylor polynomial of degree 13 on |r| <= ln2/2: truncation error < 5e-18 relative.
    // The low orders by Horner (they set the rounding error), the tail from r^4 on by
    // Estrin's scheme: a dependency chain of 16 operations instead of 26 (exp sits on the
    // controller's critical path twice per period).
    const F: [Real; 14] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5040.0,
        1.0 / 40320.0,
        1.0 / 362880.0,
        1.0 / 3628800.0,
        1.0 / 39916800.0,
        1.0 / 479001600.0,
        1.0 / 6227020800.0,
    ];
    let r2 = r * r;
    let r4 = r2 * r2;
    macro_rules! q {
        ($i:expr) => {
            c::<T>(F[$i]) + c::<T>(F[$i + 1]) * r
        };
    }
    let t0 = q!(4) + q!(6) * r2;
    let t1 = q!(8) + q!(10) * r2;
    let tail = (t0 + t1 * r4) + q!(12) * (r4 * r4);
    let mut p = tail;
    for i in (0..4).rev() {
        p = c::<T>(F[i]) + r * p;
    }
    p * T::pow2_from_magic(m)
}

/// `2 / (1 + e^(-z)) - 1` (= tanh(z / 2)), the sigmoid of the paper's eq. 4 and 6.
#[inline(always)]
pub fn sigmoid_pm<T: Flt>(z: T) -> T {
    c::<T>(2.0) / (c::<T>(1.0) + exp(-z)) - c(1.0)
}

/// Four-quadrant arc tangent of `y / x` in (-pi, pi]; `atan2(0, 0) = 0`.
#[inline(always)]
pub fn atan2<T: Flt>(y: T, x: T) -> T {
    // Cephes atan: rational approximation on [0, 0.66], one reduction step above.
    const P0: Real = -8.750_608_600_031_904_122_785e-1;
    const P1: Real = -1.615_753_718_733_365_076_637e1;
    const P2: Real = -7.500_855_792_314_704_667_340e1;
    const P3: Real = -1.228_866_684_490_136_173_410e2;
    const P4: Real = -6.485_021_904_942_025_371_773e1;
    const Q0: Real = 2.485_846_490_142_306_297_962e1;
    const Q1: Real = 1.650_270_098_316_988_542_046e2;
    const Q2: Real = 4.328_810_604_912_902_668_951e2;
    const Q3: Real = 4.853_903_996_359_136_964_868e2;
    const Q4: Real = 1.945_506_571_482_613_964_425e2;
    const MOREBITS: Real = 6.123_233_995_736_765_886_130e-17;
    let ax = x.abs();
    let ay = y.abs();
    let mx = ax.max(ay);
    let mn = ax.min(ay);
    let pos = mx.gt(c(0.0));
    // t = a = mn / mx, or (a - 1) / (a + 1) = (mn - mx) / (mn + mx) above 0.66 (one division)
    let big = mn.gt(c::<T>(0.66) * mx);
    let num = T::select(big, mn - mx, mn);
    let den = T::select(big, mn + mx, T::select(pos, mx, c(1.0)));
    let t = T::select(pos, num / den, c(0.0));
    let z = t * t;
    let pz = (((c::<T>(P0) * z + c(P1)) * z + c(P2)) * z + c(P3)) * z + c(P4);
    let qz = ((((z + c(Q0)) * z + c(Q1)) * z + c(Q2)) * z + c(Q3)) * z + c(Q4);
    let at = t * (z * pz / qz) + t;
    let th = T::select(big, c::<T>(FRAC_PI_4) + (at + c(0.5 * MOREBITS)), at);
    let th = T::select(ay.gt(ax), c::<T>(FRAC_PI_2) - th, th);
    let th = T::select(x.lt(c(0.0)), c::<T>(PI) - th, th);
    T::select(y.lt(c(0.0)), -th, th)
}

/// Wrap an angle to (-pi, pi].
#[inline(always)]
pub fn wrap<T: Flt>(a: T) -> T {
    let r = a - round_int(a * c(INV_TAU)) * c(TAU);
    let r = T::select(r.le(c(-PI)), r + c(TAU), r);
    T::select(r.gt(c(PI)), r - c(TAU), r)
}

/// Largest integer not greater than `x` (|x| < 2^51), branch-free.
#[inline(always)]
pub fn floor<T: Flt>(x: T) -> T {
    let r = round_int(x);
    T::select(r.gt(x), r - c(1.0), r)
}

/// Natural logarithm of a positive normal finite `x` (no checks: the callers guarantee it).
#[inline(always)]
pub fn ln_pos<T: Flt>(x: T) -> T {
    const LN2: Real = std::f64::consts::LN_2;
    const SQRT2: Real = std::f64::consts::SQRT_2;
    let (k, m) = x.frexp1();
    let big = m.gt(c(SQRT2));
    let m = T::select(big, m * c(0.5), m);
    let k = T::select(big, k + c(1.0), k);
    // ln(m) = 2 atanh(t), t = (m - 1) / (m + 1), |t| <= 0.1716
    let t = (m - c(1.0)) / (m + c(1.0));
    let z = t * t;
    let mut series = c::<T>(1.0 / 21.0);
    for d in [19.0, 17.0, 15.0, 13.0, 11.0, 9.0, 7.0, 5.0, 3.0, 1.0] {
        series = c::<T>(1.0 / d) + z * series;
    }
    k * c(LN2) + c::<T>(2.0) * t * series
}

/// Natural logarithm (scalar; NaN for non-positive or non-finite `x`).
#[inline]
pub fn ln(x: Real) -> Real {
    if x > 0.0 && x.is_finite() && x >= Real::MIN_POSITIVE {
        ln_pos(x)
    } else {
        Real::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
        (0..=n).map(move |i| lo + (hi - lo) * i as f64 / n as f64)
    }

    #[test]
    fn sincos_matches_std() {
        let mut worst: f64 = 0.0;
        for x in grid(-2000.0, 2000.0, 400_003).chain([0.0, -0.0, PI, -PI, FRAC_PI_2, 1e-300]) {
            let (s, c) = sincos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst < 4e-16, "worst sincos error {worst:e}");
    }

    #[test]
    fn sincos_add_matches_std() {
        let mut worst: f64 = 0.0;
        for x in grid(-20.0, 20.0, 2_001) {
            for d in grid(-0.3, 0.3, 601).chain([1.0, -2.5, 40.0]) {
                let (s, c) = sincos_add(x, sincos(x), d);
                // the reference rounds x + d first: allow that rounding (half an ulp of x)
                let err = (s - (x + d).sin()).abs().max((c - (x + d).cos()).abs());
                worst = worst.max(err / (6e-16 + 1.2e-16 * x.abs()));
            }
        }
        assert!(worst < 1.0, "worst sincos_add error {worst:e} of the tolerance");
        assert!(sincos_add(0.0, (0.0, 1.0), f64::NAN).0.is_nan());
    }

    #[test]
    fn exp_matches_std() {
        for x in grid(-700.0, 700.0, 200_001).chain(grid(-1.0, 1.0, 10_001)) {
            let rel = (exp(x) - x.exp()).abs() / x.exp();
            assert!(rel < 5e-16, "exp({x}) rel error {rel:e}");
        }
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1e6) > 0.0 && exp(1e6).is_finite());
    }

    #[test]
    fn atan2_matches_std() {
        let mut worst: f64 = 0.0;
        for y in grid(-3.0, 3.0, 601) {
            for x in grid(-3.0, 3.0, 599) {
                worst = worst.max((atan2(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 5e-16, "worst atan2 error {worst:e}");
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert_eq!(atan2(0.0, -1.0), PI);
        assert_eq!(atan2(-0.0, -1.0), PI);
        assert_eq!(atan2(1.0, 0.0), FRAC_PI_2);
    }

    #[test]
    fn wrap_range_and_identity() {
        for a in grid(-50.0, 50.0, 100_001).chain([PI, -PI, TAU, -TAU, 3.0 * PI]) {
            let w = wrap(a);
            assert!(w > -PI && w <= PI, "wrap({a}) = {w}");
            let k = ((a - w) / TAU).round();
            assert!((a - w - k * TAU).abs() < 1e-13);
        }
        assert_eq!(wrap(-PI), PI);
        assert_eq!(wrap(PI), PI);
    }

    #[test]
    fn floor_matches_std() {
        for x in grid(-1000.0, 1000.0, 100_003).chain([-0.5, 0.5, -1.0, 2.0, -0.0]) {
            assert_eq!(floor(x), x.floor(), "floor({x})");
        }
    }

    #[test]
    fn sigmoid_limits() {
        assert_eq!(sigmoid_pm(0.0), 0.0);
        assert!((sigmoid_pm(1e3) - 1.0).abs() < 1e-15);
        assert!((sigmoid_pm(-1e3) + 1.0).abs() < 1e-15);
        for z in grid(-20.0, 20.0, 4001) {
            assert!((sigmoid_pm(z) - (z / 2.0).tanh()).abs() < 1e-15);
        }
    }
}

#[cfg(test)]
mod ln_tests {
    #[test]
    fn ln_matches_std() {
        for i in 1..200_000 {
            let x = (i as f64) * 1e-3;
            let e = (super::ln(x) - x.ln()).abs();
            assert!(e <= 4e-16 * x.ln().abs().max(1.0), "ln({x}): {e:e}");
        }
        assert!(super::ln(0.0).is_nan() && super::ln(-1.0).is_nan());
        assert_eq!(super::ln(1.0), 0.0);
    }
}
