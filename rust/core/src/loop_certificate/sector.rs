//! Centre-slope descriptions of the loop's nonlinear channels (docs/stability.md,
//! "Derivation"): on `|y| <= Y` an odd channel `phi` is written `phi(y) = c y + p` with
//! `|p| <= r |y| + omega`, a sector of half-width `r` around the centre slope `c` plus a
//! bounded remainder `omega`.
//!
//! Every channel lies, for `y >= 0`, between two concave increasing envelopes `L(y) <= phi(y)
//! <= U(y)` with `L(0) = U(0) = 0` (a `tanh`, a saturation, a line). For a given `(c, r)` the
//! smallest remainder is then exact in closed form: the upper condition `U(y) <= (c + r) y +
//! omega` needs `omega >= max (U(y) - (c + r) y)` (a concave maximum, bounded from above by
//! the tangent at an approximate maximiser), the lower one `L(y) >= (c - r) y - omega` holds on
//! the whole interval as soon as it holds at `y = Y` (a concave function above a line at both
//! ends is above it in between).

use crate::Real;

/// The envelopes of one channel on `y >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// `phi(y) = amp tanh(k y)` (guidance sigmoid, fuzzy P term).
    Tanh {
        /// Amplitude.
        amp: Real,
        /// Steepness.
        k: Real,
    },
    /// `min(y, lo) <= phi(y) <= min(y, hi)` (rudder saturation about the steady rudder, the
    /// rooms to the limit on the two sides).
    Sat {
        /// Smaller room.
        lo: Real,
        /// Larger room.
        hi: Real,
    },
    /// `phi(y) = slope y` (the PID's P term).
    Linear {
        /// Slope.
        slope: Real,
    },
}

impl Shape {
    /// Slope at 0 (the largest slope of a concave envelope).
    pub fn slope0(&self) -> Real {
        match *self {
            Shape::Tanh { amp, k } => amp * k,
            Shape::Sat { .. } => 1.0,
            Shape::Linear { slope } => slope,
        }
    }

    /// Lower envelope at `y`.
    pub fn lower(&self, y: Real) -> Real {
        match *self {
            Shape::Tanh { amp, k } => amp * (k * y).tanh(),
            Shape::Sat { lo, .. } => y.min(lo),
            Shape::Linear { slope } => slope * y,
        }
    }

    /// An upper bound of `max_{0 <= y <= ymax} (U(y) - m y)` (`>= 0`).
    pub fn upper_excess(&self, m: Real, ymax: Real) -> Real {
        match *self {
            Shape::Tanh { amp, k } => {
                let b = amp * k;
                if m >= b {
                    return 0.0;
                }
                // U' = b sech^2(k y) = m at cosh(k y) = sqrt(b / m)
                let y0 = if m <= 0.0 { ymax } else { ((b / m).sqrt().acosh() / k).min(ymax) };
                let h = amp * (k * y0).tanh() - m * y0;
                let dh = b / (k * y0).cosh().powi(2) - m;
                // concave: h(y) <= h(y0) + dh (y - y0) on [0, ymax]
                let tangent = (dh * (0.0 - y0)).max(dh * (ymax - y0));
                (h + tangent.max(0.0)).max(0.0) * (1.0 + 1e-12)
            }
            Shape::Sat { hi, .. } => (1.0 - m).max(0.0) * ymax.min(hi),
            Shape::Linear { slope } => (slope - m).max(0.0) * ymax,
        }
    }

    /// The remainder `omega` of the description `(c, r)` on `|y| <= ymax`.
    pub fn remainder(&self, c: Real, r: Real, ymax: Real) -> Real {
        let up = self.upper_excess(c + r, ymax);
        let low = (c - r) * ymax - self.lower(ymax);
        up.max(low * (1.0 + 1e-12)).max(0.0)
    }

    /// The half-width that makes `(c, r)` a pure sector (`omega = 0`) on `|y| <= ymax`.
    pub fn sector_half_width(&self, c: Real, ymax: Real) -> Real {
        let secant = if ymax > 0.0 { self.lower(ymax) / ymax } else { self.slope0() };
        (self.slope0() - c).max(c - secant).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `|phi(y) - c y| <= r |y| + omega` on a dense grid for the claimed omega, and not for a
    /// slightly smaller one (the closed form is tight).
    fn check(s: Shape, phi: impl Fn(Real) -> Real, c: Real, r: Real, ymax: Real) {
        let om = s.remainder(c, r, ymax);
        let worst = (0..=20000).map(|i| ymax * i as Real / 20000.0).map(|y| (phi(y) - c * y).abs() - r * y).fold(0.0, Real::max);
        assert!(worst <= om + 1e-12, "{s:?} c {c} r {r}: {worst} > {om}");
        assert!(worst >= om * 0.999 - 1e-9, "{s:?} c {c} r {r}: {worst} << {om}");
    }

    #[test]
    fn remainders_are_exact_bounds() {
        let t = Shape::Tanh { amp: 0.7, k: 14.3 };
        for (c, r) in [(5.0, 0.0), (5.0, 2.0), (1.0, 0.5), (9.0, 1.0), (0.3, 0.0), (12.0, 0.0)] {
            check(t, |y| 0.7 * (14.3 * y).tanh(), c, r, 1.2);
        }
        let s = Shape::Sat { lo: 0.2, hi: 0.2 };
        for (c, r) in [(1.0, 0.0), (0.6, 0.2), (0.5, 0.5)] {
            check(s, |y: Real| y.min(0.2), c, r, 0.9);
        }
        // a pure sector has no remainder
        assert_eq!(t.remainder(5.0, t.sector_half_width(5.0, 1.2), 1.2), 0.0);
    }
}
