//! Sound reachability of the discrete Lur'e system (docs/stability.md, "Transient phase"):
//! the start box is propagated as a zonotope ([`super::zonotope`]) step by step. The linear
//! parts are exact on zonotopes; the channels at one sample are resolved in order (`D`
//! strictly lower triangular): each channel input is an affine form of the zonotope's
//! generators and of the earlier channels' error symbols, its interval hull gives the
//! interval of a linear relaxation ([`super::relax`]), whose error becomes a new generator.
//! The paper's disturbance, at its exact scale, is a known input. Floating-point rounding of
//! each step is added to the box part (relative `1e-14` of the magnitudes involved).

use super::peak::PAPER_FORCE;
use super::plant::{LoopModel, NW, NX, X_DTHETA, X_EPREV, X_LN};
use super::relax::Channel;
use super::zonotope::{State, Zonotope};
use crate::Real;

/// Relative rounding margin of one matrix-vector product.
const ROUND: Real = 1e-14;

/// The reachable set at one step.
#[derive(Debug, Clone)]
pub struct Reach {
    /// The system: `A`, `B`, `C`, `D`, `E` as row arrays.
    a: [[Real; NX]; NX],
    b: [[Real; NW]; NX],
    c: [[Real; NX]; NW],
    d: [[Real; NW]; NW],
    e: [[Real; 2]; NX],
    channels: [Channel; NW],
    /// The start at rest relative to the steady turn.
    rest: State,
    /// Whether the disturbance is any sequence within the paper's amplitudes (a time-invariant
    /// over-approximation) instead of the known sinusoids.
    force_as_set: bool,
    /// Disturbance scale, control period (s), largest number of dense generators.
    force: Real,
    period: Real,
    max_gens: usize,
    /// Step index of `set`.
    pub k: usize,
    /// States at step `k` (before the sample at `k` is taken).
    pub set: Zonotope,
    /// The interval hulls `[lo, hi]` of the channel inputs at the last sample taken.
    pub inputs: [[Real; 2]; NW],
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<Real, R, C>) -> [[Real; C]; R] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}

fn dot<const N: usize>(a: &[Real; N], x: &[Real; N]) -> Real {
    a.iter().zip(x).map(|(p, q)| p * q).sum()
}

fn abs_dot<const N: usize>(a: &[Real; N], x: &[Real; N]) -> Real {
    a.iter().zip(x).map(|(p, q)| (p * q).abs()).sum()
}

/// The sampled disturbance at step `k` (scale `force`, period `t`).
pub fn paper_force_at(k: usize, t: Real, force: Real) -> [Real; 2] {
    let mut f = [0.0; 2];
    for (input, amp, w, phase) in PAPER_FORCE {
        f[input] += force * amp * (w * k as Real * t + phase).sin();
    }
    f
}

impl Reach {
    /// The set at step 0: the start box `|l_n - mid[0]| <= half[0]`,
    /// `|theta - mid[1]| <= half[1]` relative to the steady turn (`m.rest`), with the engine's
    /// first-sample rule `e_prev(0) = e(0)` through a relaxation of the guidance channel on
    /// the start's lateral interval.
    pub fn start(m: &LoopModel, channels: [Channel; NW], mid: [Real; 2], half: [Real; 2], force: Real, period: Real, max_gens: usize) -> Reach {
        let (a, b) = (rows(&m.a), rows(&m.b));
        let mut lat = [0.0; NX];
        lat[X_LN] = half[0];
        let mut hdg = [0.0; NX];
        hdg[X_DTHETA] = half[1];
        let mut centre: State = std::array::from_fn(|i| m.rest[i]);
        centre[X_LN] += mid[0];
        centre[X_DTHETA] += mid[1];
        let ln = centre[X_LN];
        let rel = channels[0].relax(ln - half[0], ln + half[0]);
        // e(0) = (A x + B w)[e_prev] with w = (w1, 0, 0), w1 = -(slope l_n + offset) + err xi
        let e_row = |x: &State, w1: Real| dot(&a[X_EPREV], x) + b[X_EPREV][0] * w1;
        let mut c0 = centre;
        c0[X_EPREV] = e_row(&centre, -(rel.slope * ln + rel.offset));
        let mut g_lat = lat;
        g_lat[X_EPREV] = e_row(&lat, -rel.slope * half[0]);
        let mut g_hdg = hdg;
        g_hdg[X_EPREV] = e_row(&hdg, 0.0);
        let mut g_err = [0.0; NX];
        g_err[X_EPREV] = b[X_EPREV][0] * rel.err;
        let mut set = Zonotope::new(c0, vec![g_lat, g_hdg, g_err]);
        let scale = abs_dot(&a[X_EPREV], &centre.map(Real::abs)) + (b[X_EPREV][0] * (rel.offset.abs() + rel.slope * (ln.abs() + half[0]))).abs();
        set.boxed[X_EPREV] = ROUND * scale;
        let rest = std::array::from_fn(|i| m.rest[i]);
        Reach { a, b, c: rows(&m.c), d: rows(&m.d), e: rows(&m.e), channels, rest, force_as_set: false, force, period, max_gens, k: 0, set, inputs: [[0.0; 2]; NW] }
    }

    /// Propagate by one step; `false` (and the set unchanged) if it became non-finite.
    pub fn step(&mut self) -> bool {
        let z = &self.set;
        let gens: Vec<State> = z.all_generators().collect();
        let n = gens.len();
        let radius = z.radius();
        let mag: State = std::array::from_fn(|i| z.centre[i].abs() + radius[i]);
        // w_i = wc[i] + sum_g wg[g][i] xi_g + sum_s wn[s][i] nu_s (nu_s the new error symbols)
        let mut wc = [0.0; NW];
        let mut wg = vec![[0.0; NW]; n];
        let mut wn = [[0.0; NW]; NW];
        let mut wmag = [0.0; NW];
        let mut inputs = [[0.0; 2]; NW];
        for i in 0..NW {
            let (ci, di) = (&self.c[i], &self.d[i]);
            let yc = dot(ci, &z.centre) + (0..i).map(|j| di[j] * wc[j]).sum::<Real>();
            let mut rad = 0.0;
            let mut yg = vec![0.0; n];
            for (g, gen) in gens.iter().enumerate() {
                yg[g] = dot(ci, gen) + (0..i).map(|j| di[j] * wg[g][j]).sum::<Real>();
                rad += yg[g].abs();
            }
            let yn: [Real; NW] = std::array::from_fn(|s| (0..i).map(|j| di[j] * wn[s][j]).sum());
            rad += yn.iter().map(|v| v.abs()).sum::<Real>();
            let scale = abs_dot(ci, &mag) + (0..i).map(|j| (di[j] * wmag[j]).abs()).sum::<Real>();
            rad = rad * (1.0 + ROUND) + ROUND * scale;
            let (lo, hi) = (yc - rad, yc + rad);
            if !(lo.is_finite() && hi.is_finite()) {
                return false;
            }
            inputs[i] = [lo, hi];
            let r = self.channels[i].relax(lo, hi);
            wc[i] = -(r.slope * yc + r.offset);
            for g in 0..n {
                wg[g][i] = -r.slope * yg[g];
            }
            for s in 0..i {
                wn[s][i] = -r.slope * yn[s];
            }
            wn[i][i] = r.err;
            wmag[i] = r.slope * (yc.abs() + rad) + r.offset.abs() + r.err;
        }
        let f = if self.force_as_set { [0.0; 2] } else { paper_force_at(self.k, self.period, self.force) };
        let lin = |x: &State, w: &[Real; NW], f: &[Real; 2]| -> State { std::array::from_fn(|i| dot(&self.a[i], x) + dot(&self.b[i], w) + dot(&self.e[i], f)) };
        let centre = lin(&z.centre, &wc, &f);
        let mut next: Vec<State> = gens.iter().zip(&wg).map(|(g, w)| lin(g, w, &[0.0; 2])).collect();
        next.extend(wn.iter().filter(|w| w.iter().any(|v| *v != 0.0)).map(|w| lin(&[0.0; NX], w, &[0.0; 2])));
        if self.force_as_set && self.force != 0.0 {
            for (input, amp, ..) in PAPER_FORCE {
                let mut unit = [0.0; 2];
                unit[input] = self.force * amp;
                next.push(lin(&[0.0; NX], &[0.0; NW], &unit));
            }
        }
        let boxed: State = std::array::from_fn(|i| ROUND * (abs_dot(&self.a[i], &mag) + abs_dot(&self.b[i], &wmag) + abs_dot(&self.e[i], &f.map(Real::abs))));
        let mut set = Zonotope { centre, gens: next, boxed };
        set.reduce(self.max_gens);
        if set.centre.iter().chain(set.radius().iter()).any(|v| !v.is_finite()) {
            return false;
        }
        self.set = set;
        self.inputs = inputs;
        self.k += 1;
        true
    }
}


impl Reach {
    /// The reachability of the same system from the set `set` at step `k`, with the
    /// disturbance as any sequence within the paper's amplitudes.
    pub fn restart(&self, set: Zonotope, k: usize) -> Reach {
        Reach { force_as_set: true, k, set, inputs: [[0.0; 2]; NW], ..self.clone() }
    }

    /// The largest `|l_n|` at the steps `from..steps` of the trajectory of the Lur'e system
    /// from the single start `(l_n, theta) = point` (the centre of a zero-width start box),
    /// infinite if it becomes non-finite or leaves `|l_n| <= limit`. `extra(x)`, a sway force
    /// and yaw moment that depend on the state, is added to the disturbance and held over each
    /// period (zero for the model itself; for example the plant's quadratic damping beyond its
    /// linearisation, [`super::plant::QuadraticDamping`]).
    pub fn point_tail(&self, point: [Real; 2], from: usize, steps: usize, limit: Real, extra: &dyn Fn(&State) -> [Real; 2]) -> Real {
        let mut x = self.rest;
        x[X_LN] += point[0];
        x[X_DTHETA] += point[1];
        let w1 = -self.channels[0].eval(x[X_LN]);
        x[X_EPREV] = dot(&self.a[X_EPREV], &x) + self.b[X_EPREV][0] * w1;
        let mut tail: Real = 0.0;
        for k in 0..steps {
            if k >= from {
                tail = tail.max(x[X_LN].abs());
            }
            if !(x[X_LN].abs() <= limit) {
                return Real::INFINITY;
            }
            let mut w = [0.0; NW];
            for i in 0..NW {
                let y = dot(&self.c[i], &x) + (0..i).map(|j| self.d[i][j] * w[j]).sum::<Real>();
                w[i] = -self.channels[i].eval(y);
            }
            let mut f = paper_force_at(k, self.period, self.force);
            let q = extra(&x);
            f[0] += q[0];
            f[1] += q[1];
            x = std::array::from_fn(|i| dot(&self.a[i], &x) + dot(&self.b[i], &w) + dot(&self.e[i], &f));
        }
        tail
    }
}
