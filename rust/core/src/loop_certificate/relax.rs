//! Linear relaxations of the channel nonlinearities on an interval (docs/stability.md,
//! "Transient phase"): on `l <= y <= u` a channel `phi` is written
//! `phi(y) = slope y + offset + e`, `|e| <= err`, the zonotope relaxation of neural-network
//! verification (Singh et al., DeepZ, NeurIPS 2018).
//!
//! For `amp tanh(k y)` the slope is the smaller of the derivatives at the two ends: the
//! derivative is unimodal with its maximum at 0, so it is at least that slope on the whole
//! interval, `phi(y) - slope y` is nondecreasing and its range is spanned by the two ends. On
//! an interval across 0 the chord's slope is also tried (the extremes of `phi(y) - slope y`
//! are then at the ends or where the derivative equals the slope) and the relaxation with the
//! smaller error is kept: across a steep sigmoid's bend the end derivatives are nearly 0 and
//! would drop the channel's feedback, the chord keeps part of it. For
//! the saturation the slope is the chord's and `phi(y) - slope y` is piecewise linear, so its
//! range is spanned by the ends and the breakpoints inside. Linear channels are exact. Every
//! error carries an outward margin for the rounding of `tanh` and of the products.

use crate::Real;

/// The exact nonlinearity of one channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Channel {
    /// `amp tanh(k y)` (guidance sigmoid, fuzzy P term).
    Tanh {
        /// Amplitude.
        amp: Real,
        /// Steepness.
        k: Real,
    },
    /// `clamp(y, lo, hi)` with `lo <= 0 <= hi` (rudder saturation about the steady rudder).
    Clamp {
        /// Lower limit.
        lo: Real,
        /// Upper limit.
        hi: Real,
    },
    /// `slope y` (the PID's P term).
    Linear {
        /// Slope.
        slope: Real,
    },
}

/// `phi(y) = slope y + offset + e`, `|e| <= err`, on an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Relaxation {
    /// Slope.
    pub slope: Real,
    /// Offset.
    pub offset: Real,
    /// Error half-width.
    pub err: Real,
}

/// Relative margin for rounding.
const ROUND: Real = 1e-13;

/// The relaxation from the range `[lo, hi]` of `phi(y) - slope y` (`scale` the magnitude of
/// the terms that were rounded).
fn from_range(slope: Real, lo: Real, hi: Real, scale: Real) -> Relaxation {
    Relaxation { slope, offset: 0.5 * (lo + hi), err: 0.5 * (hi - lo) + ROUND * scale + Real::MIN_POSITIVE }
}

impl Channel {
    /// The channel's value at `y`.
    pub fn eval(&self, y: Real) -> Real {
        match *self {
            Channel::Tanh { amp, k } => amp * (k * y).tanh(),
            Channel::Clamp { lo, hi } => y.clamp(lo, hi),
            Channel::Linear { slope } => slope * y,
        }
    }

    /// The slope at 0 (`lo < 0 < hi` for a clamp).
    pub fn slope0(&self) -> Real {
        match *self {
            Channel::Tanh { amp, k } => amp * k,
            Channel::Clamp { lo, hi } => if lo < 0.0 && 0.0 < hi { 1.0 } else { 0.0 },
            Channel::Linear { slope } => slope,
        }
    }

    /// A relaxation on `[l, u]` (`l <= u`, finite).
    pub fn relax(&self, l: Real, u: Real) -> Relaxation {
        match *self {
            Channel::Tanh { amp, k } => {
                let deepz = tanh_min_slope(amp, k, l, u);
                if !(l < 0.0 && u > 0.0) {
                    return deepz;
                }
                let chord = tanh_chord(amp, k, l, u);
                if chord.err < deepz.err {
                    chord
                } else {
                    deepz
                }
            }
            Channel::Clamp { lo, hi } => {
                if u <= lo || l >= hi {
                    let v = if u <= lo { lo } else { hi };
                    return Relaxation { slope: 0.0, offset: v, err: 0.0 };
                }
                if l >= lo && u <= hi {
                    return Relaxation { slope: 1.0, offset: 0.0, err: 0.0 };
                }
                let slope = if u > l { ((self.eval(u) - self.eval(l)) / (u - l)).clamp(0.0, 1.0) } else { 0.0 };
                let mut range = (Real::INFINITY, Real::NEG_INFINITY);
                for y in [l, u, lo.max(l), hi.min(u)] {
                    let v = self.eval(y) - slope * y;
                    range = (range.0.min(v), range.1.max(v));
                }
                from_range(slope, range.0, range.1, l.abs() + u.abs() + lo.abs() + hi.abs())
            }
            Channel::Linear { slope } => Relaxation { slope, offset: 0.0, err: 0.0 },
        }
    }
}

/// `amp tanh(k y)` on `[l, u]` with the smaller of the end derivatives as the slope (DeepZ).
fn tanh_min_slope(amp: Real, k: Real, l: Real, u: Real) -> Relaxation {
    let d = |y: Real| amp * k / (k * y).cosh().powi(2);
    let slope = d(l).min(d(u));
    let (fl, fu) = (amp * (k * l).tanh(), amp * (k * u).tanh());
    let scale = fl.abs() + fu.abs() + slope * (l.abs() + u.abs());
    from_range(slope, fl - slope * l, fu - slope * u, scale)
}

/// `amp tanh(k y)` on `[l, u]` (`l < u`) with the chord's slope: `phi(y) - slope y` is equal
/// at the ends and has its extremes at the ends or at `+-y*`, `cosh(k y*)^2 = amp k / slope`
/// (the derivative is unimodal, so it crosses the slope there only).
fn tanh_chord(amp: Real, k: Real, l: Real, u: Real) -> Relaxation {
    let f = |y: Real| amp * (k * y).tanh();
    let (fl, fu) = (f(l), f(u));
    let slope = (fu - fl) / (u - l);
    let mut range = ((fl - slope * l).min(fu - slope * u), (fl - slope * l).max(fu - slope * u));
    if slope > 0.0 && slope < amp * k {
        let ys = (amp * k / slope).sqrt().acosh() / k;
        for y in [-ys, ys] {
            if l < y && y < u {
                let v = f(y) - slope * y;
                range = (range.0.min(v), range.1.max(v));
            }
        }
    }
    let scale = fl.abs() + fu.abs() + slope * (l.abs() + u.abs()) + amp;
    from_range(slope, range.0, range.1, scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `|phi(y) - slope y - offset| <= err` on a dense grid of `[l, u]`, and the error is
    /// nearly attained (the relaxation is the tightest with its slope).
    fn check(ch: Channel, l: Real, u: Real) {
        let r = ch.relax(l, u);
        let n = 20000;
        let mut worst: Real = 0.0;
        for i in 0..=n {
            let y = l + (u - l) * i as Real / n as Real;
            worst = worst.max((ch.eval(y) - r.slope * y - r.offset).abs());
        }
        assert!(worst <= r.err, "{ch:?} [{l}, {u}]: {worst} > {}", r.err);
        assert!(worst >= r.err * 0.999 - 1e-9, "{ch:?} [{l}, {u}]: {worst} << {}", r.err);
    }

    #[test]
    fn relaxations_bound_the_channels() {
        let t = Channel::Tanh { amp: 0.7, k: 14.3 };
        for (l, u) in [(-1.0, 1.0), (-0.01, 0.02), (0.05, 0.3), (-2.0, -0.5), (-0.3, 0.9), (0.2, 0.2), (-0.002, 0.5), (-1e-6, 1e-6)] {
            check(t, l, u);
        }
        // across the bend of a steep sigmoid the chord keeps part of the slope
        let r = t.relax(-1.0, 1.0);
        assert!(r.slope > 0.5 && r.err < t.eval(1.0), "{r:?}");
        assert!(r.err < tanh_min_slope(0.7, 14.3, -1.0, 1.0).err);
        let s = Channel::Clamp { lo: -0.3, hi: 0.5 };
        for (l, u) in [(-1.0, 1.0), (-0.1, 0.2), (-2.0, -0.5), (0.6, 0.9), (-0.5, 0.1), (0.1, 0.8), (-0.4, 0.6)] {
            check(s, l, u);
        }
        let r = Channel::Linear { slope: 3.0 }.relax(-1.0, 2.0);
        assert_eq!((r.slope, r.offset, r.err), (3.0, 0.0, 0.0));
    }
}
