//! Paths as sequences of constant-curvature pieces (docs/CONVENTIONS.md, "Paths").
//!
//! Every path starts at the origin heading north. A piece starting at arc length `s0` at point
//! `(x0, y0)` with heading `psi0` and signed curvature `kappa` (positive: turning right,
//! clockwise in NED) has, at `s = s0 + ds`,
//! `psi_SF = psi0 + kappa ds` and `P = (x0, y0) + ds sinc(kappa ds / 2) (cos, sin)(psi0 + kappa ds / 2)`
//! (the chord of the arc), which is exact for lines and arcs. Circle, line and lawnmower are
//! exact; sinusoid and spline are G1 arc splines. No piece turns by more than
//! [`MAX_PIECE_TURN`] (longer arcs are split), so that the half-turn `kappa ds / 2` inside a
//! piece stays within [`math::SMALL_ANGLE`] and the evaluation needs no range reduction: each
//! piece stores `sin psi0` and `cos psi0`, and the angle-addition formulas with short Taylor
//! polynomials give the rest ([`piece_at`]). Closed paths wrap `s` into `[0, L)`; open paths
//! continue along their end tangents.

use crate::math::{self, atan2, sincos, small_sincos, wrap, PI, SMALL_ANGLE, TAU};
use crate::simd::Flt;
use crate::Real;

/// Largest turn (rad) of one piece: twice [`math::SMALL_ANGLE`].
pub const MAX_PIECE_TURN: Real = 2.0 * SMALL_ANGLE;

/// One constant-curvature piece (build it with [`Piece::new`], which fills `sin0`, `cos0`).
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
    /// sin(psi0).
    pub sin0: Real,
    /// cos(psi0).
    pub cos0: Real,
}

impl Piece {
    /// `[s0, x0, y0, psi0, kappa, sin0, cos0]`.
    pub fn fields(&self) -> [Real; 7] {
        [self.s0, self.x0, self.y0, self.psi0, self.kappa, self.sin0, self.cos0]
    }
    /// The piece starting at arc length `s0`, point `(x0, y0)`, heading `psi0`.
    pub fn new(s0: Real, x0: Real, y0: Real, psi0: Real, kappa: Real) -> Piece {
        let (sin0, cos0) = sincos(psi0);
        Piece { s0, x0, y0, psi0, kappa, sin0, cos0 }
    }
}

impl Piece {
    /// The straight piece at the origin heading north (`Piece::new(0, 0, 0, 0, 0)`).
    pub const ORIGIN: Piece = Piece { s0: 0.0, x0: 0.0, y0: 0.0, psi0: 0.0, kappa: 0.0, sin0: 0.0, cos0: 1.0 };
}

impl Default for Piece {
    fn default() -> Self {
        Piece::ORIGIN
    }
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
        let mut b = Builder::new();
        b.arc(kappa, TAU * r);
        let mut p = b.finish(true);
        p.length = TAU * r;
        p
    }

    /// Straight line north of the given length (extended beyond it).
    pub fn line(length: Real) -> Path {
        Path { pieces: vec![Piece::default()], length, closed: false }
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
    /// biarc spline through 16 knots per wavelength with the curve's own tangents. One
    /// wavelength is built and its pieces repeated, shifted by the wavelength, until the length
    /// reaches `min_length` (the curve is periodic; building every wavelength anew cost as much
    /// as tens of control periods per episode).
    pub fn sinusoid(amplitude: Real, wavelength: Real, cw: bool, min_length: Real) -> Path {
        let sgn = if cw { 1.0 } else { -1.0 };
        let w = TAU / wavelength;
        let knots: Vec<([Real; 2], Real)> = (0..=16)
            .map(|k| {
                let x = wavelength * k as Real / 16.0;
                let (s, c) = sincos(w * x);
                ([x, sgn * amplitude * (1.0 - c)], atan2(sgn * amplitude * w * s, 1.0))
            })
            .collect();
        let mut b = Builder::start(&knots);
        b.biarcs(&knots);
        let (lp, dx, dy, n1) = (b.s, b.x, b.y, b.pieces.len());
        let repeats = ((min_length / wavelength).ceil() as usize).max(1);
        b.pieces.reserve(n1 * (repeats - 1) + 1);
        for k in 1..repeats {
            let kf = k as Real;
            for j in 0..n1 {
                let p = b.pieces[j];
                b.pieces.push(Piece { s0: p.s0 + kf * lp, x0: p.x0 + kf * dx, y0: p.y0 + kf * dy, ..p });
            }
        }
        let kf = repeats as Real;
        (b.s, b.x, b.y) = (kf * lp, kf * dx, kf * dy);
        b.finish_open()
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
    let [x, y, psi, sin, cos] = piece_at(p.s0, p.x0, p.y0, p.psi0, p.kappa, p.sin0, p.cos0, s);
    PathPoint { x, y, psi, sin, cos, kappa: p.kappa }
}

/// The piece formula on one lane or on [`W`](crate::simd::W) lanes (the kernel's path pass
/// uses it too): `[x, y, psi_SF, sin psi_SF, cos psi_SF]` at `s`. Half-turns
/// `h = kappa ds / 2` beyond [`SMALL_ANGLE`] (only outside a piece's own range: before the
/// start of a path or extrapolated past a closed path's pieces) take a full `sincos`, out of
/// line and only when some lane needs it.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn piece_at<T: Flt>(s0: T, x0: T, y0: T, psi0: T, kappa: T, sin0: T, cos0: T, s: T) -> [T; 5] {
    let ds = s - s0;
    let h = T::splat(0.5) * kappa * ds;
    let (sinc, sh, ch) = small_sincos(h);
    let small = h.abs().le(T::splat(SMALL_ANGLE));
    let large = T::select(small, T::splat(0.0), T::splat(1.0)).gt(T::splat(0.5));
    let (sinc, sh, ch) = if T::any(large) {
        let (fs, fc) = math::sincos_cold(h);
        let hh = T::select(small, T::splat(1.0), h);
        (T::select(small, sinc, fs / hh), T::select(small, sh, fs), T::select(small, ch, fc))
    } else {
        (sinc, sh, ch)
    };
    let sm = sin0 * ch + cos0 * sh;
    let cm = cos0 * ch - sin0 * sh;
    let chord = ds * sinc;
    [x0 + chord * cm, y0 + chord * sm, psi0 + kappa * ds, sm * ch + cm * sh, cm * ch - sm * sh]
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
    /// Number of pieces an arc of curvature `kappa` and length `len` is split into.
    fn splits(kappa: Real, len: Real) -> usize {
        let n = (kappa.abs() * len / MAX_PIECE_TURN).ceil();
        if n.is_finite() && n > 1.0 {
            n as usize
        } else {
            1
        }
    }
    /// One piece, no split.
    fn push1(&mut self, kappa: Real, len: Real) {
        let p = Piece::new(self.s, self.x, self.y, self.psi, kappa);
        let end = eval_piece(&p, self.s + len);
        self.pieces.push(p);
        self.s += len;
        self.x = end.x;
        self.y = end.y;
        self.psi = wrap(end.psi);
    }
    /// A line or arc, split into pieces of equal length that turn at most [`MAX_PIECE_TURN`].
    fn push(&mut self, kappa: Real, len: Real) {
        let n = Builder::splits(kappa, len);
        for _ in 0..n {
            self.push1(kappa, len / n as Real);
        }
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
        let (s_start, psi_start) = (self.s, self.psi);
        let n = Builder::splits(kappa, len);
        for _ in 1..n {
            self.push1(kappa, len / n as Real);
        }
        self.pieces.push(Piece::new(self.s, self.x, self.y, self.psi, kappa));
        self.s = s_start + len;
        // land exactly on the knot; the heading follows the arc
        self.x = p[0];
        self.y = p[1];
        self.psi = wrap(psi_start + kappa * len);
    }
    fn finish(self, closed: bool) -> Path {
        Path { length: self.s, pieces: self.pieces, closed }
    }
}

/// G1 biarc spline through knots `(point, tangent angle)`: between consecutive knots two
/// circular arcs with equal tangent lengths (the classical biarc), then a straight
/// continuation beyond the last knot.
fn biarc_spline(knots: &[([Real; 2], Real)]) -> Path {
    let mut b = Builder::start(knots);
    b.biarcs(knots);
    b.finish_open()
}

impl Builder {
    /// A builder at the first knot, heading along its tangent.
    fn start(knots: &[([Real; 2], Real)]) -> Builder {
        let mut b = Builder::new();
        b.x = knots[0].0[0];
        b.y = knots[0].0[1];
        b.psi = knots[0].1;
        b
    }
    /// The biarcs from the current point through the remaining knots.
    fn biarcs(&mut self, knots: &[([Real; 2], Real)]) {
        for win in knots.windows(2) {
            let (p1, th1) = win[1];
            let (s0, c0) = sincos(self.psi);
            let (s1, c1) = sincos(th1);
            let t0 = [c0, s0];
            let t1 = [c1, s1];
            let v = [p1[0] - self.x, p1[1] - self.y];
            let vv = v[0] * v[0] + v[1] * v[1];
            if vv < 1e-18 {
                continue;
            }
            let t = [t0[0] + t1[0], t0[1] + t1[1]];
            let vt = v[0] * t[0] + v[1] * t[1];
            let a = 2.0 * (t0[0] * t1[0] + t0[1] * t1[1] - 1.0);
            let d = if a.abs() < 1e-12 { vv / (2.0 * vt) } else { (vt - (vt * vt - a * vv).sqrt()) / a };
            let j = [0.5 * (self.x + d * t0[0] + p1[0] - d * t1[0]), 0.5 * (self.y + d * t0[1] + p1[1] - d * t1[1])];
            self.arc_to(j);
            self.arc_to(p1);
        }
    }
    /// An open path: a straight continuation past the end (not counted in the length).
    fn finish_open(mut self) -> Path {
        self.line(1.0);
        let mut path = self.finish(false);
        path.length -= 1.0;
        path
    }
}

#[cfg(test)]
mod tests;
