//! Lane types for branch-free code that runs identically on one value or on [`W`] lanes.
//!
//! [`Flt`] is implemented by `f64` (one lane), by [`V`] (`W` lanes in an aligned array: a
//! block) and by [`V4`] (4 lanes: for code with many live values, such as the stability
//! certificate, that would spill a block's 16 lanes out of the registers). Their operations
//! are element-wise loops over fixed-size arrays, always inlined: inside a function compiled
//! for AVX-512 or AVX2 (see `engine`'s runtime dispatch) the compiler turns them into vector
//! instructions, elsewhere into SSE2 or scalar code. Every operation is an
//! exactly rounded IEEE-754 operation or a bit operation, applied lane by lane, so the result
//! of a lane never depends on the vector width or on the other lanes.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// Lanes per block: two AVX-512 vectors of f64. Each operation on [`V`] is two independent
/// vector instructions, which keeps both halves of the FP pipes busy through the long
/// dependency chains of a control period (measured with AVX-512: 16 lanes ran about
/// 12 % faster than 8, 32 lanes slower again from register spills). With AVX2 only (measured
/// on an AMD EPYC Zen 3, 2 threads, N = 4096) an operation on 16 lanes is four vector
/// instructions, and 8 lanes run faster: batch evaluation 7-16 %, the decision step 5-9 %
/// (simulated caches: 54 instruction-cache misses per control step of batch evaluation at
/// 16 lanes, 0.3 at 8). Results are the same at any lane count, but the count is one
/// constant for every instruction set the engine dispatches to. (8 lanes help batch
/// evaluation more than the decision step, so they would not bring the step closer to batch
/// speed: docs/CONVENTIONS.md, "State layout".)
pub const W: usize = 16;

/// A floating-point value with one or more lanes.
pub trait Flt: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self> {
    /// Comparison result.
    type Mask: Copy + std::ops::Not<Output = Self::Mask>;
    /// All lanes equal to `x`.
    fn splat(x: f64) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Lane-wise minimum (`self` when equal; NaN handling as `f64::min`).
    fn min(self, o: Self) -> Self;
    /// Lane-wise maximum.
    fn max(self, o: Self) -> Self;
    /// `self < o`.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self <= o`.
    fn le(self, o: Self) -> Self::Mask;
    /// `self > o`.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self >= o`.
    fn ge(self, o: Self) -> Self::Mask;
    /// `self == o`.
    fn eq(self, o: Self) -> Self::Mask;
    /// Lane-wise `if m { a } else { b }`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// Lane-wise and of masks.
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// Lane-wise or of masks.
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `2^k` from `m = k + 1.5 * 2^52` (the low mantissa bits of `m` hold `2^51 + k`).
    fn pow2_from_magic(m: Self) -> Self;
    /// Exponent and mantissa of a positive normal value: `(k, m)` with `x = m 2^k`, `m` in [1, 2).
    fn frexp1(self) -> (Self, Self);
    /// Whether the lane is finite.
    fn finite(self) -> Self::Mask;
    /// Whether any lane of the mask is set.
    fn any(m: Self::Mask) -> bool;
    /// Clamp to `[lo, hi]`.
    #[inline(always)]
    fn clamp_to(self, lo: Self, hi: Self) -> Self {
        self.max(lo).min(hi)
    }
}

impl Flt for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn abs(self) -> f64 {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn min(self, o: f64) -> f64 {
        if o < self {
            o
        } else {
            self
        }
    }
    #[inline(always)]
    fn max(self, o: f64) -> f64 {
        if o > self {
            o
        } else {
            self
        }
    }
    #[inline(always)]
    fn lt(self, o: f64) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: f64) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: f64) -> bool {
        self >= o
    }
    #[inline(always)]
    fn eq(self, o: f64) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn and(a: bool, b: bool) -> bool {
        a & b
    }
    #[inline(always)]
    fn or(a: bool, b: bool) -> bool {
        a | b
    }
    #[inline(always)]
    fn pow2_from_magic(m: f64) -> f64 {
        f64::from_bits(m.to_bits().wrapping_add(1023) << 52)
    }
    #[inline(always)]
    fn frexp1(self) -> (f64, f64) {
        let bits = self.to_bits();
        let k = ((bits >> 52) & 0x7ff) as i64 - 1023;
        (k as f64, f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | (1023u64 << 52)))
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
}

macro_rules! lanewise {
    ($V:ident, $n:expr, $a:expr, $b:expr, |$x:ident, $y:ident| $e:expr) => {{
        let (a, b) = ($a, $b);
        let mut r = [0.0; $n];
        for l in 0..$n {
            let ($x, $y) = (a.0[l], b.0[l]);
            r[l] = $e;
        }
        $V(r)
    }};
}

macro_rules! cmp {
    ($Mk:ident, $n:expr, $a:expr, $b:expr, $op:tt) => {{
        let (a, b) = ($a, $b);
        let mut r = [0u64; $n];
        for l in 0..$n {
            r[l] = if a.0[l] $op b.0[l] { !0 } else { 0 };
        }
        $Mk(r)
    }};
}

/// A lane type of `$n` f64 lanes (`$V`) and its mask (`$Mk`), with their [`Flt`] operations.
macro_rules! lanes {
    ($V:ident, $Mk:ident, $n:expr, $align:literal) => {
        #[doc = concat!("`", stringify!($n), "` lanes of f64.")]
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        #[repr(C, align($align))]
        pub struct $V(pub [f64; $n]);

        #[doc = concat!("`", stringify!($n), "` lane masks (all bits set = true).")]
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
        #[repr(C, align($align))]
        pub struct $Mk(pub [u64; $n]);

        impl $Mk {
            /// Lane `l` is set.
            #[inline(always)]
            pub fn get(&self, l: usize) -> bool {
                self.0[l] != 0
            }
            /// From booleans.
            #[inline(always)]
            pub fn from_bools(b: &[bool; $n]) -> $Mk {
                let mut m = [0u64; $n];
                for l in 0..$n {
                    m[l] = if b[l] { !0 } else { 0 };
                }
                $Mk(m)
            }
            /// Any lane set.
            #[inline(always)]
            pub fn any(self) -> bool {
                let mut acc = 0u64;
                for l in 0..$n {
                    acc |= self.0[l];
                }
                acc != 0
            }
        }

        impl std::ops::Not for $Mk {
            type Output = $Mk;
            /// Lane-wise not.
            #[inline(always)]
            fn not(self) -> $Mk {
                let mut m = self.0;
                for x in m.iter_mut() {
                    *x = !*x;
                }
                $Mk(m)
            }
        }

        impl Add for $V {
            type Output = $V;
            #[inline(always)]
            fn add(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| x + y)
            }
        }
        impl Sub for $V {
            type Output = $V;
            #[inline(always)]
            fn sub(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| x - y)
            }
        }
        impl Mul for $V {
            type Output = $V;
            #[inline(always)]
            fn mul(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| x * y)
            }
        }
        impl Div for $V {
            type Output = $V;
            #[inline(always)]
            fn div(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| x / y)
            }
        }
        impl Neg for $V {
            type Output = $V;
            #[inline(always)]
            fn neg(self) -> $V {
                let mut r = self.0;
                for x in r.iter_mut() {
                    *x = -*x;
                }
                $V(r)
            }
        }

        impl Flt for $V {
            type Mask = $Mk;
            #[inline(always)]
            fn splat(x: f64) -> $V {
                $V([x; $n])
            }
            #[inline(always)]
            fn abs(self) -> $V {
                let mut r = self.0;
                for x in r.iter_mut() {
                    *x = f64::from_bits(x.to_bits() & !(1u64 << 63));
                }
                $V(r)
            }
            #[inline(always)]
            fn sqrt(self) -> $V {
                let mut r = self.0;
                for x in r.iter_mut() {
                    *x = x.sqrt();
                }
                $V(r)
            }
            #[inline(always)]
            fn min(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| if y < x { y } else { x })
            }
            #[inline(always)]
            fn max(self, o: $V) -> $V {
                lanewise!($V, $n, self, o, |x, y| if y > x { y } else { x })
            }
            #[inline(always)]
            fn lt(self, o: $V) -> $Mk {
                cmp!($Mk, $n, self, o, <)
            }
            #[inline(always)]
            fn le(self, o: $V) -> $Mk {
                cmp!($Mk, $n, self, o, <=)
            }
            #[inline(always)]
            fn gt(self, o: $V) -> $Mk {
                cmp!($Mk, $n, self, o, >)
            }
            #[inline(always)]
            fn ge(self, o: $V) -> $Mk {
                cmp!($Mk, $n, self, o, >=)
            }
            #[inline(always)]
            fn eq(self, o: $V) -> $Mk {
                cmp!($Mk, $n, self, o, ==)
            }
            #[inline(always)]
            fn select(m: $Mk, a: $V, b: $V) -> $V {
                let mut r = [0.0; $n];
                for l in 0..$n {
                    r[l] = f64::from_bits((a.0[l].to_bits() & m.0[l]) | (b.0[l].to_bits() & !m.0[l]));
                }
                $V(r)
            }
            #[inline(always)]
            fn and(a: $Mk, b: $Mk) -> $Mk {
                let mut r = a.0;
                for l in 0..$n {
                    r[l] &= b.0[l];
                }
                $Mk(r)
            }
            #[inline(always)]
            fn or(a: $Mk, b: $Mk) -> $Mk {
                let mut r = a.0;
                for l in 0..$n {
                    r[l] |= b.0[l];
                }
                $Mk(r)
            }
            #[inline(always)]
            fn pow2_from_magic(m: $V) -> $V {
                let mut r = [0.0; $n];
                for l in 0..$n {
                    r[l] = f64::from_bits(m.0[l].to_bits().wrapping_add(1023) << 52);
                }
                $V(r)
            }
            #[inline(always)]
            fn frexp1(self) -> ($V, $V) {
                let mut k = [0.0; $n];
                let mut m = [0.0; $n];
                for l in 0..$n {
                    let bits = self.0[l].to_bits();
                    // exponent as a float without an int conversion: (bits >> 52) as the mantissa of 2^52
                    let e = f64::from_bits(((bits >> 52) & 0x7ff) | (1075u64 << 52)) - 4_503_599_627_370_496.0;
                    k[l] = e - 1023.0;
                    m[l] = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | (1023u64 << 52));
                }
                ($V(k), $V(m))
            }
            #[inline(always)]
            fn finite(self) -> $Mk {
                let mut r = [0u64; $n];
                for l in 0..$n {
                    r[l] = if (self.0[l].to_bits() & 0x7ff0_0000_0000_0000) != 0x7ff0_0000_0000_0000 { !0 } else { 0 };
                }
                $Mk(r)
            }
            #[inline(always)]
            fn any(m: $Mk) -> bool {
                m.any()
            }
        }
    };
}

lanes!(V, Mk, W, 64);
lanes!(V4, Mk4, 4, 32);

/// Per-lane xoshiro256++ generators in struct-of-arrays form (state word `j` of lane `l` is
/// `s[j][l]`), so that all lanes advance in one vector step. The sequence of each lane is the
/// reference xoshiro256++ sequence (tested against `rand_xoshiro`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Xoshiro8 {
    /// State words.
    pub s: [[u64; W]; 4],
}

impl Xoshiro8 {
    /// Next output of every lane; lanes whose mask bit is clear keep their state.
    #[inline(always)]
    pub fn next_masked(&mut self, m: Mk) -> [u64; W] {
        let mut out = [0u64; W];
        for l in 0..W {
            let (s0, s1, s2, s3) = (self.s[0][l], self.s[1][l], self.s[2][l], self.s[3][l]);
            out[l] = (s0.wrapping_add(s3)).rotate_left(23).wrapping_add(s0);
            let t = s1 << 17;
            let n2 = s2 ^ s0;
            let n3 = s3 ^ s1;
            let n1 = s1 ^ n2;
            let n0 = s0 ^ n3;
            let n2 = n2 ^ t;
            let n3 = n3.rotate_left(45);
            let k = m.0[l];
            self.s[0][l] = (n0 & k) | (s0 & !k);
            self.s[1][l] = (n1 & k) | (s1 & !k);
            self.s[2][l] = (n2 & k) | (s2 & !k);
            self.s[3][l] = (n3 & k) | (s3 & !k);
        }
        out
    }
    /// Set lane `l`'s state.
    pub fn set_lane(&mut self, l: usize, state: [u64; 4]) {
        for (j, w) in state.iter().enumerate() {
            self.s[j][l] = *w;
        }
    }
}

/// Uniform in (0, 1] from the top 52 bits, in steps of 2^-52 (never 0, so its logarithm is
/// finite).
#[inline(always)]
pub fn unit_open0(bits: [u64; W]) -> V {
    let mut r = [0.0; W];
    for l in 0..W {
        // the top 52 bits as the mantissa of a float in [1, 2), minus 1: x in [0, 1), exactly
        let x = f64::from_bits((bits[l] >> 12) | (1023u64 << 52)) - 1.0;
        r[l] = 1.0 - x;
    }
    V(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_xoshiro::rand_core::{Rng, SeedableRng};

    #[test]
    fn xoshiro8_matches_reference() {
        let mut seeds = [[0u8; 32]; W];
        let mut x = Xoshiro8::default();
        for l in 0..W {
            for (i, b) in seeds[l].iter_mut().enumerate() {
                *b = (l * 37 + i * 11 + 1) as u8;
            }
            let mut st = [0u64; 4];
            for j in 0..4 {
                st[j] = u64::from_le_bytes(seeds[l][j * 8..j * 8 + 8].try_into().unwrap());
            }
            x.set_lane(l, st);
        }
        let mut refs: Vec<_> = seeds.iter().map(|s| rand_xoshiro::Xoshiro256PlusPlus::from_seed(*s)).collect();
        let all = Mk([!0; W]);
        for _ in 0..100 {
            let out = x.next_masked(all);
            for l in 0..W {
                assert_eq!(out[l], refs[l].next_u64());
            }
        }
        // a masked lane does not advance
        let mut m = all;
        m.0[3] = 0;
        let before = x.s;
        x.next_masked(m);
        assert_eq!(x.s[0][3], before[0][3]);
        assert_ne!(x.s[0][2], before[0][2]);
    }

    #[test]
    fn vector_and_scalar_ops_agree() {
        let a = V(std::array::from_fn(|l| [1.5, -2.0, 0.0, -0.0, 1e300, f64::NAN, 3.0, -7.25][l % 8] * (1 + l / 8) as f64));
        let b = V(std::array::from_fn(|l| [0.5, 4.0, -1.0, 0.0, 1e-300, 1.0, 3.0, 2.0][l % 8]));
        for l in 0..W {
            let (x, y) = (a.0[l], b.0[l]);
            assert_eq!((a * b).0[l].to_bits(), (x * y).to_bits());
            assert_eq!(a.min(b).0[l].to_bits(), Flt::min(x, y).to_bits());
            assert_eq!(a.max(b).0[l].to_bits(), Flt::max(x, y).to_bits());
            assert_eq!(a.abs().0[l].to_bits(), x.abs().to_bits());
            assert_eq!(a.lt(b).get(l), x < y);
            assert_eq!(a.finite().get(l), x.is_finite());
            assert_eq!(V::select(a.gt(b), a, b).0[l].to_bits(), if x > y { x } else { y }.to_bits());
        }
        let (k, m) = V::splat(12.0).frexp1();
        assert_eq!((k.0[0], m.0[0]), (3.0, 1.5));
        assert_eq!(12f64.frexp1(), (3.0, 1.5));
        let u = unit_open0(std::array::from_fn(|l| [0, u64::MAX, 1 << 63, 12345][l % 4]));
        assert!(u.0.iter().all(|v| *v > 0.0 && *v <= 1.0));
    }
}
