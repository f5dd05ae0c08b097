//! Paths as sequences of constant-curvature pieces (docs/CONVENTIONS.md, "Paths").
//!
//! Every path starts at the origin heading north. A piece starting at arc length `s0` at point
//! `(x0, y0)` with heading `psi0` and signed curvature `kappa` (positive: turning right,
//! clockwise in NED) has, at `s = s0 + ds`,
//! `psi_SF = psi0 + kappa ds` and `P = (x0, y0) + ds sinc(kappa ds / 2) (cos, sin)(psi0 + kappa ds / 2)`
//! (the chord of the arc), which is exact for lines and arcs. Circle, line and lawnmower are
//! exact; sinusoid and spline are G1 arc splines with pieces of at most 0.5 m. Closed paths
//! wrap `s` into `[0, L)`; open paths continue along their end tangents.

use crate::math::{self, atan2, sincos, wrap, PI, TAU};
use crate::Real;

/// One constant-curvature piece.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Piece {
    /// Arc length at the start of the piece (m).
    pub s0: Real,
    /// Start point north (m).
    pub x0: Real,
    /// Start point east (m).
    pub y0: Real,
    /// Heading at the start (rad).
    pub psi0: Real,
    /// Signed curvature (1/m), positive turning right.
    pub kappa: Real,
}

/// The kinds of path rovtune ships (index = code used in scenario arrays).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathKind {
    /// Circle through the origin.
    Circle,
    /// Straight line north.
    Line,
    /// Survey legs joined by half-circle turns.
    Lawnmower,
    /// `y = A (1 - cos(2 pi x / lambda))`.
    Sinusoid,
    /// Smooth Catmull-Rom spline through random waypoints.
    Spline,
}

/// Names of [`PathKind`]s, in code order.
pub const PATH_KIND_NAMES: [&str; 5] = ["circle", "line", "lawnmower", "sinusoid", "spline"];

impl PathKind {
    /// The kind with this name.
    pub fn from_name(name: &str) -> Option<PathKind> {
        Some(match name {
            "circle" => PathKind::Circle,
            "line" => PathKind::Line,
            "lawnmower" => PathKind::Lawnmower,
            "sinusoid" => PathKind::Sinusoid,
            "spline" => PathKind::Spline,
            _ => return None,
        })
    }
    /// Numeric code (index in [`PATH_KIND_NAMES`]).
    pub fn code(self) -> usize {
        self as usize
    }
}

/// A path: pieces sorted by `s0`, total length, closed or open.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Path {
    /// The pieces; `pieces[0].s0 == 0`.
    pub pieces: Vec<Piece>,
    /// Length (m); for open paths the length of the generated part.
    pub length: Real,
    /// Closed paths wrap `s` into `[0, length)`.
    pub closed: bool,
}

/// Geometry of a path at one arc length.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PathPoint {
    /// Point north (m).
    pub x: Real,
    /// Point east (m).
    pub y: Real,
    /// Tangent angle psi_SF (rad, not wrapped).
    pub psi: Real,
    /// sin(psi_SF).
    pub sin: Real,
    /// cos(psi_SF).
    pub cos: Real,
    /// Signed curvature (1/m).
    pub kappa: Real,
}

impl Default for Path {
    fn default() -> Self {
        Path::line(100.0)
    }
}

impl Path {
    /// Circle of radius `r` through the origin, heading north there; `cw` turns right.
    pub fn circle(r: Real, cw: bool) -> Path {
        let kappa = if cw { 1.0 / r } else { -1.0 / r };
        Path { pieces: vec![Piece { s0: 0.0, x0: 0.0, y0: 0.0, psi0: 0.0, kappa }], length: TAU * r, closed: true }
    }

    /// Straight line north of the given length (extended beyond it).
    pub fn line(length: Real) -> Path {
        Path { pieces: vec![Piece { s0: 0.0, x0: 0.0, y0: 0.0, psi0: 0.0, kappa: 0.0 }], length, closed: false }
    }

    /// Lawnmower: legs of length `leg` joined by half circles of radius `turn`, first turn to
    /// the right if `cw`, until the length reaches `min_length`.
    pub fn lawnmower(leg: Real, turn: Real, cw: bool, min_length: Real) -> Path {
        let mut b = Builder::new();
        let mut right = cw;
        b.line(leg);
        while b.s < min_length {
            b.arc(if right { 1.0 / turn } else { -1.0 / turn }, PI * turn);
            b.line(leg);
            right = !right;
        }
        b.finish(false)
    }

    /// `y = +-A (1 - cos(2 pi x / wavelength))` along north (`cw` bends east first), as a
    /// biarc spline through 16 knots per wavelength with the curve's own tangents.
    pub fn sinusoid(amplitude: Real, wavelength: Real, cw: bool, min_length: Real) -> Path {
        let sgn = if cw { 1.0 } else { -1.0 };
        let w = TAU / wavelength;
        let n = ((min_length / wavelength).ceil() as usize).max(1) * 16;
        let knots: Vec<([Real; 2], Real)> = (0..=n)
            .map(|k| {
                let x = wavelength * k as Real / 16.0;
                let (s, c) = sincos(w * x);
                ([x, sgn * amplitude * (1.0 - c)], atan2(sgn * amplitude * w * s, 1.0))
            })
            .collect();
        biarc_spline(&knots)
    }

    /// Smooth (G1) biarc spline through `waypoints` (the first must be the origin): the tangent
    /// at the origin points north, at the others along `P[i+1] - P[i-1]`.
    pub fn spline(waypoints: &[[Real; 2]]) -> Path {
        let n = waypoints.len();
        assert!(n >= 2);
        let knots: Vec<([Real; 2], Real)> = (0..n)
            .map(|i| {
                let tangent = if i == 0 {
                    0.0
                } else {
                    let a = waypoints[i - 1];
                    let b = waypoints[(i + 1).min(n - 1)];
                    atan2(b[1] - a[1], b[0] - a[0])
                };
                (waypoints[i], tangent)
            })
            .collect();
        biarc_spline(&knots)
    }

    /// Index of the piece containing `s` (already wrapped), starting the search at `hint`.
    #[inline]
    pub fn locate(&self, s: Real, hint: usize) -> usize {
        let p = &self.pieces;
        let mut i = hint.min(p.len() - 1);
        while i > 0 && s < p[i].s0 {
            i -= 1;
        }
        while i + 1 < p.len() && s >= p[i + 1].s0 {
            i += 1;
        }
        i
    }

    /// Wrap `s` for closed paths (identity for open ones).
    #[inline]
    pub fn wrap_s(&self, s: Real) -> Real {
        if self.closed {
            let w = s - self.length * math::floor(s / self.length);
            // guard the rounding edge w == length
            if w >= self.length {
                0.0
            } else {
                w
            }
        } else {
            s
        }
    }

    /// Geometry at `s` (wrapped for closed paths); `hint` is updated to the piece used.
    #[inline]
    pub fn eval(&self, s: Real, hint: &mut usize) -> PathPoint {
        let s = self.wrap_s(s);
        let i = self.locate(s, *hint);
        *hint = i;
        eval_piece(&self.pieces[i], s)
    }

    /// Curvature at `s` (for look-ahead observations), by binary search.
    pub fn kappa_at(&self, s: Real) -> Real {
        let s = self.wrap_s(s);
        let i = self.pieces.partition_point(|p| p.s0 <= s).saturating_sub(1);
        self.pieces[i].kappa
    }

    /// [`Path::kappa_at`] searching from piece `hint` (the same result, found in a few steps
    /// when `s` is near that piece).
    #[inline]
    pub fn kappa_near(&self, s: Real, hint: usize) -> Real {
        self.pieces[self.locate(self.wrap_s(s), hint)].kappa
    }

    /// `n` points along the path from `s = 0` to its length.
    pub fn points(&self, n: usize) -> Vec<[Real; 2]> {
        let mut hint = 0;
        (0..n)
            .map(|i| {
                let s = self.length * i as Real / (n.max(2) - 1) as Real;
                let s = if self.closed && i + 1 == n { self.length * (1.0 - 1e-12) } else { s };
                let p = self.eval(s, &mut hint);
                [p.x, p.y]
            })
            .collect()
    }
}

/// Geometry of one piece at `s` (not wrapped; `s < s0` extends the piece backwards).
#[inline(always)]
pub fn eval_piece(p: &Piece, s: Real) -> PathPoint {
    let ds = s - p.s0;
    let h = 0.5 * p.kappa * ds;
    let (sm, cm) = sincos(p.psi0 + h);
    let (sh, ch) = sincos(h);
    let sinc = if h.abs() < 1e-5 { 1.0 - h * h / 6.0 } else { sh / h };
    let chord = ds * sinc;
    PathPoint {
        x: p.x0 + chord * cm,
        y: p.y0 + chord * sm,
        psi: p.psi0 + p.kappa * ds,
        sin: sm * ch + cm * sh,
        cos: cm * ch - sm * sh,
        kappa: p.kappa,
    }
}

struct Builder {
    pieces: Vec<Piece>,
    s: Real,
    x: Real,
    y: Real,
    psi: Real,
}

impl Builder {
    fn new() -> Self {
        Builder { pieces: Vec::new(), s: 0.0, x: 0.0, y: 0.0, psi: 0.0 }
    }
    fn push(&mut self, kappa: Real, len: Real) {
        let p = Piece { s0: self.s, x0: self.x, y0: self.y, psi0: self.psi, kappa };
        let end = eval_piece(&p, self.s + len);
        self.pieces.push(p);
        self.s += len;
        self.x = end.x;
        self.y = end.y;
        self.psi = wrap(end.psi);
    }
    fn line(&mut self, len: Real) {
        self.push(0.0, len);
    }
    fn arc(&mut self, kappa: Real, len: Real) {
        self.push(kappa, len);
    }
    /// The arc from the current point and heading to `p` (a line if `p` is straight ahead).
    fn arc_to(&mut self, p: [Real; 2]) {
        let c = [p[0] - self.x, p[1] - self.y];
        let chord = (c[0] * c[0] + c[1] * c[1]).sqrt();
        if chord < 1e-12 {
            return;
        }
        let half = wrap(atan2(c[1], c[0]) - self.psi);
        let (len, kappa) = if half.abs() < 1e-9 {
            (chord, 0.0)
        } else {
            let len = chord * half / sincos(half).0;
            (len, 2.0 * half / len)
        };
        let start = Piece { s0: self.s, x0: self.x, y0: self.y, psi0: self.psi, kappa };
        self.pieces.push(start);
        self.s += len;
        // land exactly on the knot; the heading follows the arc
        self.x = p[0];
        self.y = p[1];
        self.psi = wrap(self.psi + kappa * len);
    }
    fn finish(self, closed: bool) -> Path {
        Path { length: self.s, pieces: self.pieces, closed }
    }
}

/// G1 biarc spline through knots `(point, tangent angle)`: between consecutive knots two
/// circular arcs with equal tangent lengths (the classical biarc), then a straight
/// continuation beyond the last knot.
fn biarc_spline(knots: &[([Real; 2], Real)]) -> Path {
    let mut b = Builder::new();
    b.x = knots[0].0[0];
    b.y = knots[0].0[1];
    b.psi = knots[0].1;
    for win in knots.windows(2) {
        let (p1, th1) = win[1];
        let (s0, c0) = sincos(b.psi);
        let (s1, c1) = sincos(th1);
        let t0 = [c0, s0];
        let t1 = [c1, s1];
        let v = [p1[0] - b.x, p1[1] - b.y];
        let vv = v[0] * v[0] + v[1] * v[1];
        if vv < 1e-18 {
            continue;
        }
        let t = [t0[0] + t1[0], t0[1] + t1[1]];
        let vt = v[0] * t[0] + v[1] * t[1];
        let a = 2.0 * (t0[0] * t1[0] + t0[1] * t1[1] - 1.0);
        let d = if a.abs() < 1e-12 { vv / (2.0 * vt) } else { (vt - (vt * vt - a * vv).sqrt()) / a };
        let j = [0.5 * (b.x + d * t0[0] + p1[0] - d * t1[0]), 0.5 * (b.y + d * t0[1] + p1[1] - d * t1[1])];
        b.arc_to(j);
        b.arc_to(p1);
    }
    b.line(1.0);
    let mut path = b.finish(false);
    path.length -= 1.0;
    path
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_near_equals_kappa_at() {
        for path in [Path::circle(24.0, true), Path::lawnmower(100.0, 20.0, true, 900.0), Path::sinusoid(20.0, 120.0, false, 900.0)] {
            let n = path.pieces.len();
            for i in 0..2000 {
                let s = i as f64 * 0.731 - 40.0;
                for hint in [0, n / 3, n.saturating_sub(1), 7 * i % n.max(1)] {
                    assert_eq!(path.kappa_near(s, hint).to_bits(), path.kappa_at(s).to_bits(), "s {s} hint {hint}");
                }
            }
        }
    }

    #[test]
    fn circle_geometry() {
        let c = Path::circle(24.0, true);
        let mut h = 0;
        for i in 0..1000 {
            let s = i as f64 * 0.3777 - 50.0;
            let p = c.eval(s, &mut h);
            // on the circle centred at (0, 24)
            let d = (p.x.powi(2) + (p.y - 24.0).powi(2)).sqrt();
            assert!((d - 24.0).abs() < 1e-12, "s={s} d={d}");
            // tangent perpendicular to the radius
            assert!((p.cos * p.x + p.sin * (p.y - 24.0)).abs() < 1e-11);
            assert!((p.sin * p.sin + p.cos * p.cos - 1.0).abs() < 1e-15);
            assert_eq!(p.kappa, 1.0 / 24.0);
        }
        let p0 = c.eval(0.0, &mut h);
        assert_eq!((p0.x, p0.y, p0.psi), (0.0, 0.0, 0.0));
        // a quarter of the way round: at (24, 24) heading east
        let q = c.eval(c.length / 4.0, &mut h);
        assert!((q.x - 24.0).abs() < 1e-12 && (q.y - 24.0).abs() < 1e-12 && (q.psi - PI / 2.0).abs() < 1e-12);
        let ccw = Path::circle(10.0, false).eval(5.0 * PI, &mut h);
        assert!((ccw.x - 10.0).abs() < 1e-12 && (ccw.y + 10.0).abs() < 1e-12);
    }

    fn check_continuity(p: &Path) {
        let mut h = 0;
        let mut prev = p.eval(0.0, &mut h);
        let ds = 0.05;
        let mut s = ds;
        while s < p.length {
            let q = p.eval(s, &mut h);
            let step = ((q.x - prev.x).powi(2) + (q.y - prev.y).powi(2)).sqrt();
            assert!((step - ds).abs() < 2e-3, "s={s} step={step}");
            assert!(wrap(q.psi - prev.psi).abs() < 0.05, "s={s}");
            prev = q;
            s += ds;
        }
    }

    #[test]
    fn pieced_paths_are_continuous_and_start_north() {
        let paths = [
            Path::lawnmower(60.0, 20.0, true, 400.0),
            Path::lawnmower(30.0, 10.0, false, 300.0),
            Path::sinusoid(10.0, 80.0, true, 300.0),
            Path::spline(&[[0.0, 0.0], [40.0, 5.0], [70.0, 40.0], [60.0, 90.0], [100.0, 120.0]]),
        ];
        for p in &paths {
            let mut h = 0;
            let s0 = p.eval(0.0, &mut h);
            assert!(s0.x.abs() < 1e-9 && s0.y.abs() < 1e-9 && wrap(s0.psi).abs() < 1e-6, "{s0:?}");
            check_continuity(p);
            // beyond the end: straight
            let a = p.eval(p.length + 10.0, &mut h);
            let b = p.eval(p.length + 20.0, &mut h);
            assert_eq!(a.kappa, 0.0);
            assert!((((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt() - 10.0).abs() < 1e-9);
        }
        // sinusoid: the biarc spline stays on the true curve
        let s = &paths[2];
        let w = TAU / 80.0;
        let mut h = 0;
        let mut worst: f64 = 0.0;
        for i in 0..3000 {
            let q = s.eval(i as f64 * 0.1, &mut h);
            worst = worst.max((q.y - 10.0 * (1.0 - (w * q.x).cos())).abs());
        }
        assert!(worst < 0.05, "sinusoid deviation {worst}");
        assert!(paths.iter().all(|p| p.pieces.len() < 200));
    }
}
