//! Sound reachability of the discrete Lur'e system (docs/stability.md, "Transient phase"):
//! the start box is propagated as a zonotope ([`super::zonotope`]) step by step. The linear
//! parts are exact on zonotopes; the channels at one sample are resolved in order (`D`
//! strictly lower triangular): each channel input is an affine form of the zonotope's
//! generators and of the earlier channels' error symbols, its interval hull gives the
//! interval of a linear relaxation ([`super::relax`]), whose error becomes a new generator.
//! The paper's disturbance, at its exact scale, is a known input; after a restart
//! ([`Reach::restart`]) it is the same pair of sinusoids with unknown phases, a time-invariant
//! over-approximation: `a sin(w T k + phi) = a (sin(w T k) cos phi + cos(w T k) sin phi)`,
//! with `(cos phi, sin phi)` in a regular polygon around the unit circle written as a
//! zonotope of [`PHASE_GENERATORS`] symbols per sinusoid. Those symbols are the same at every
//! step, so their generators are pinned ([`Zonotope::pinned`]) and each step adds its force to
//! them: the set keeps the force's correlation over time (a sinusoid, not any sequence within
//! its amplitude). Floating-point rounding of each step is added to the box part (relative
//! `1e-14` of the magnitudes involved).

use super::peak::{force_phasors, PAPER_FORCE};
use super::plant::{transform, LoopModel, NW, NX, X_DTHETA, X_EPREV, X_LN};
use super::relax::Channel;
use super::zonotope::{State, Zonotope};
use crate::Real;

/// Relative rounding margin of one matrix-vector product.
const ROUND: Real = 1e-14;
/// Symbols of one sinusoid's unknown phase: `(cos phi, sin phi)` lies in the regular polygon
/// with `2 PHASE_GENERATORS` sides around the unit circle (its radius at the corners is
/// `1 / cos(pi / 12) = 1.035`).
pub const PHASE_GENERATORS: usize = 6;

/// The polygon's generators: `PHASE_GENERATORS` vectors of length `tan(pi / (2 M))` spread
/// over half a turn, a zonotope whose inner radius is 1 (rounded outwards).
pub(super) fn phase_polygon() -> [[Real; 2]; PHASE_GENERATORS] {
    let m = PHASE_GENERATORS as Real;
    let len = (std::f64::consts::PI / (2.0 * m)).tan() * (1.0 + 1e-12);
    std::array::from_fn(|i| {
        let a = std::f64::consts::PI * i as Real / m;
        [len * a.cos(), len * a.sin()]
    })
}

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
    /// Whether the disturbance's phases are unknown (pinned generators, see the module's
    /// docs) instead of the known sinusoids.
    unknown_phase: bool,
    /// Per sinusoid of the disturbance (at its scale), the real and imaginary parts of the
    /// phasor of the steady state it forces in the loop closed at the channels' slopes at 0
    /// ([`force_phasors`]; zero if that loop has none): the forced oscillation about which
    /// the recurrence test measures its sets ([`Reach::deviation`]).
    steady: [[State; 2]; 2],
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

crate::engine::dispatch::dispatch!(
    /// [`map_generators_impl`], compiled for the best instruction set.
    fn map_generators / map_generators_impl(a: &[[Real; NX]; NX], b: &[[Real; NW]; NX], e: &[[Real; 2]; NX], gens: &[State], w: &[[Real; NW]]) -> Vec<State>
);

/// `A g + B w + E 0` for every generator `g` and its channel weights `w` (the generators'
/// images under one step, the force being the centre's): row `i` is
/// `dot(a_i, g) + dot(b_i, w) + dot(e_i, 0)`, every sum a left fold from `Sum`'s own initial
/// value in `dot`'s order, so each entry has exactly the bits of the one-generator form;
/// four generators at a time in independent lanes, which the compiler maps onto vector
/// registers.
#[inline(always)]
fn map_generators_impl(a: &[[Real; NX]; NX], b: &[[Real; NW]; NX], e: &[[Real; 2]; NX], gens: &[State], w: &[[Real; NW]]) -> Vec<State> {
    const K: usize = 4;
    let init: Real = std::iter::empty::<Real>().sum();
    let ez: State = std::array::from_fn(|i| dot(&e[i], &[0.0; 2]));
    let mut out = Vec::with_capacity(gens.len() + NW);
    let (g4, w4) = (gens.chunks_exact(K), w.chunks_exact(K));
    let (g_rest, w_rest) = (g4.remainder(), w4.remainder());
    for (g, w) in g4.zip(w4) {
        let mut o = [[0.0; K]; NX];
        for i in 0..NX {
            let mut sa = [init; K];
            for j in 0..NX {
                for k in 0..K {
                    sa[k] += a[i][j] * g[k][j];
                }
            }
            let mut sb = [init; K];
            for j in 0..NW {
                for k in 0..K {
                    sb[k] += b[i][j] * w[k][j];
                }
            }
            for k in 0..K {
                o[i][k] = sa[k] + sb[k] + ez[i];
            }
        }
        out.extend((0..K).map(|k| std::array::from_fn(|i| o[i][k])));
    }
    out.extend(g_rest.iter().zip(w_rest).map(|(g, w)| std::array::from_fn(|i| dot(&a[i], g) + dot(&b[i], w) + ez[i])));
    out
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
        let mut steady = [[[0.0; NX]; 2]; 2];
        let slopes = channels.map(|c| c.slope0());
        // only the disturbance needs the steady oscillation
        let x = if force != 0.0 { transform(&m.a, &m.b, &m.c, &m.d, &slopes).and_then(|(a1, ..)| force_phasors(&a1, &m.e, period)) } else { None };
        if let Some(x) = x {
            for (s, ph) in x.iter().enumerate() {
                steady[s] = [std::array::from_fn(|i| force * ph[i].re), std::array::from_fn(|i| force * ph[i].im)];
            }
        }
        if steady.iter().flatten().flatten().any(|v| !v.is_finite()) {
            steady = [[[0.0; NX]; 2]; 2];
        }
        Reach { a, b, c: rows(&m.c), d: rows(&m.d), e: rows(&m.e), channels, rest, unknown_phase: false, steady, force, period, max_gens, k: 0, set, inputs: [[0.0; 2]; NW] }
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
        let f = if self.unknown_phase { [0.0; 2] } else { paper_force_at(self.k, self.period, self.force) };
        let lin = |x: &State, w: &[Real; NW], f: &[Real; 2]| -> State { std::array::from_fn(|i| dot(&self.a[i], x) + dot(&self.b[i], w) + dot(&self.e[i], f)) };
        let centre = lin(&z.centre, &wc, &f);
        let mut next = map_generators(&self.a, &self.b, &self.e, &gens, &wg);
        next.extend(wn.iter().filter(|w| w.iter().any(|v| *v != 0.0)).map(|w| lin(&[0.0; NX], w, &[0.0; 2])));
        // the unknown-phase sinusoids' forces at this step, on their pinned generators
        let mut f_mag = f.map(Real::abs);
        let mut f_err = [0.0; 2];
        if z.pinned > 0 {
            let poly = phase_polygon();
            for (s, (input, amp, w, _)) in PAPER_FORCE.into_iter().enumerate() {
                let (sn, cs) = (w * self.period * self.k as Real).sin_cos();
                // the rounding of the angle (relative 1e-16 of it, up to about 1e-13 rad)
                f_err[input] += 1e-12 * (self.force * amp).abs();
                for (i, h) in poly.iter().enumerate() {
                    let mut unit = [0.0; 2];
                    unit[input] = self.force * amp * (sn * h[0] + cs * h[1]);
                    f_mag[input] += unit[input].abs();
                    let g = lin(&[0.0; NX], &[0.0; NW], &unit);
                    let p = &mut next[s * PHASE_GENERATORS + i];
                    for j in 0..NX {
                        p[j] += g[j];
                    }
                }
            }
        }
        let boxed: State = std::array::from_fn(|i| ROUND * (abs_dot(&self.a[i], &mag) + abs_dot(&self.b[i], &wmag) + abs_dot(&self.e[i], &f_mag)) + abs_dot(&self.e[i], &f_err));
        let mut set = Zonotope { centre, gens: next, boxed, pinned: z.pinned };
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
    /// The reachability of the same system from the set `set` (no pinned generators) at step
    /// `k`, with the disturbance as the paper's sinusoids with unknown phases (module docs):
    /// every trajectory from `set` with the disturbance starting in any phase stays in the
    /// sets reached.
    pub fn restart(&self, set: Zonotope, k: usize) -> Reach {
        let mut set = set;
        if self.force != 0.0 {
            let gens = self.pinned_steady(k);
            set.pinned = gens.len();
            set.gens.splice(0..0, gens);
        }
        Reach { unknown_phase: true, k, set, inputs: [[0.0; 2]; NW], ..self.clone() }
    }

    /// The steady state forced by sinusoid `s` at step `k` for the phase vector
    /// `p = (cos phi, sin phi)`: `Im(X e^(i w T k)) p_x + Re(X e^(i w T k)) p_y` (linear in `p`).
    pub(super) fn steady_at(&self, s: usize, k: usize, p: [Real; 2]) -> State {
        let (sn, cs) = (PAPER_FORCE[s].2 * self.period * k as Real).sin_cos();
        let [re, im] = &self.steady[s];
        std::array::from_fn(|i| (re[i] * sn + im[i] * cs) * p[0] + (re[i] * cs - im[i] * sn) * p[1])
    }

    /// The steady state at step `k` for each phase symbol, in the order of the pinned
    /// generators: sinusoid by sinusoid, the polygon's generators as phase vectors.
    fn pinned_steady(&self, k: usize) -> Vec<State> {
        let poly = phase_polygon();
        (0..PAPER_FORCE.len()).flat_map(|s| poly.iter().map(move |h| self.steady_at(s, k, *h))).collect()
    }

    /// The steady state forced by the paper's disturbance with its true phases at step `k`.
    fn steady_state(&self, k: usize) -> State {
        let mut x = [0.0; NX];
        for (s, (.., phase)) in PAPER_FORCE.into_iter().enumerate() {
            let v = self.steady_at(s, k, [phase.cos(), phase.sin()]);
            for i in 0..NX {
                x[i] += v[i];
            }
        }
        x
    }

    /// The set minus the steady forced oscillation ([`Reach::steady`]): with the known
    /// disturbance its value at this step, with unknown phases its value for each phase,
    /// which is linear in the phase symbols, so it comes off their pinned generators. The
    /// rounding of the steady state is added to the box part (relative `1e-12`).
    pub fn deviation(&self) -> Zonotope {
        self.deviation_of(&self.set)
    }

    /// [`Reach::deviation`] of a set `z` at this step, in this reach's disturbance model (the
    /// sets of other start boxes of the same system).
    pub fn deviation_of(&self, z: &Zonotope) -> Zonotope {
        let mut z = z.clone();
        if self.force == 0.0 {
            return z;
        }
        let mut mag = [0.0; NX];
        if self.unknown_phase {
            for (g, v) in z.gens.iter_mut().zip(self.pinned_steady(self.k)) {
                for j in 0..NX {
                    g[j] -= v[j];
                    mag[j] += v[j].abs();
                }
            }
        } else {
            let v = self.steady_state(self.k);
            for j in 0..NX {
                z.centre[j] -= v[j];
                mag[j] += v[j].abs();
            }
        }
        for j in 0..NX {
            z.boxed[j] += 1e-12 * mag[j];
        }
        z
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic spread of values over many magnitudes and both signs, zeros of both
    /// signs included.
    fn value(k: usize) -> Real {
        match k % 11 {
            0 => 0.0,
            5 => -0.0,
            _ => ((k as Real) * 0.618).sin() * 10f64.powi((k % 13) as i32 - 6),
        }
    }

    #[test]
    fn mapped_generators_have_the_bits_of_the_one_generator_form() {
        let a: [[Real; NX]; NX] = std::array::from_fn(|i| std::array::from_fn(|j| value(7 * i + j + 1)));
        let b: [[Real; NW]; NX] = std::array::from_fn(|i| std::array::from_fn(|j| value(3 * i + j + 60)));
        let e: [[Real; 2]; NX] = std::array::from_fn(|i| std::array::from_fn(|j| value(2 * i + j + 90)));
        // counts that are and are not multiples of the four lanes, and every ISA
        for n in [0, 1, 3, 4, 5, 8, 11, 213] {
            let gens: Vec<State> = (0..n).map(|g| std::array::from_fn(|i| value(g * NX + i + 200))).collect();
            let w: Vec<[Real; NW]> = (0..n).map(|g| std::array::from_fn(|i| value(g * NW + i + 5000))).collect();
            let scalar: Vec<State> = gens.iter().zip(&w).map(|(g, w)| std::array::from_fn(|i| dot(&a[i], g) + dot(&b[i], w) + dot(&e[i], &[0.0; 2]))).collect();
            for isa in [crate::engine::Isa::Portable, crate::engine::Isa::Avx2, crate::engine::Isa::Avx512] {
                crate::engine::cap_isa(Some(isa));
                let mapped = map_generators(&a, &b, &e, &gens, &w);
                crate::engine::cap_isa(None);
                assert_eq!(mapped.len(), n);
                for (m, s) in mapped.iter().zip(&scalar) {
                    for i in 0..NX {
                        assert_eq!(m[i].to_bits(), s[i].to_bits(), "n {n} row {i} {isa:?}");
                    }
                }
            }
        }
    }
}
