//! Peak-to-peak (l-infinity) gains of the loop closed at the centre slopes (docs/stability.md,
//! "Derivation"): the l1 norms of its impulse responses from the channel remainders to the
//! channel inputs, the part of them beyond a lag, the peaks of the response to the start set
//! from given times on, and the exact response to the paper's disturbance (steady-state
//! amplitude plus the peak of its transient).
//!
//! The responses are summed exactly over `K` steps (`K` a power of two); beyond, with
//! `Q = A1^K` (repeated squaring) and `q = ||Q||_inf < 1`, every term at step `j K + i`
//! (`j >= 1`) is bounded by `||c||_1 q^j ||A1^i b||_inf`, a geometric tail added to each sum and
//! peak. Floating-point rounding of the sums (relative `1e-13` here) is covered by the
//! relative margins of the final comparisons.

use nalgebra::{Complex, SMatrix, SVector};

use super::plant::{Bx, Cx, Dx, Ex, Mx, NW, NX};
use crate::Real;

/// Columns propagated together: channel remainders, start directions.
const NCOL: usize = NW + NS;
/// Start directions (columns of the start set, see [`response`]).
pub const NS: usize = NX + 1;
/// Groups of start directions whose peaks are kept apart (see [`Response::start`]).
pub const NG: usize = 3;
/// The paper's disturbance (docs/model.md section 3) in the loop's disturbance inputs:
/// `(input, amplitude, angular frequency, phase)`: sway force `3 sin(0.1 t + 1)` N, yaw moment
/// `sin(0.15 t)` N m.
pub const PAPER_FORCE: [(usize, Real, Real, Real); 2] = [(0, 3.0, 0.1, 1.0), (1, 1.0, 0.15, 0.0)];
/// Largest number of exactly summed steps.
const MAX_STEPS: usize = 8192;

/// The peak-to-peak data of one closed loop.
#[derive(Debug, Clone)]
pub struct Response {
    /// `n[i][j]`: l1 norm of the response of channel input `i` to remainder `j` (with the
    /// feedthrough at lag 0).
    pub n: [[Real; NW]; NW],
    /// The part of `n` at lags `>= lag`.
    pub n_tail: [[Real; NW]; NW],
    /// Steady-state amplitude of channel input `i` forced by the paper's disturbance (the sum
    /// over its two sinusoids).
    pub forced: [Real; NW],
    /// `start[l][i][g]`: peak from step `l * lag` on of channel input `i` over the start
    /// directions of group `g`, each weighted by its weight in that group (absolute values
    /// summed): the box of start errors (`g = 0`), the direction of a unit start remainder
    /// of the guidance channel (`g = 1`), the transient of the paper's disturbance plus the
    /// start's centre relative to the steady turn (`g = 2`).
    pub start: Vec<[[Real; NG]; NW]>,
    /// The lag of `n_tail` and the spacing of the levels of `start` (steps).
    pub lag: usize,
}

fn inf_norm<const R: usize, const C: usize>(m: &SMatrix<Real, R, C>) -> Real {
    (0..R).map(|i| (0..C).map(|j| m[(i, j)].abs()).sum::<Real>()).fold(0.0, Real::max)
}

/// The number of exactly summed steps `K` (a power of two, at least 512 and `need`) and
/// `q = ||A1^K||_inf < 0.9`, or `None` if no `K` up to [`MAX_STEPS`] has that.
fn summed_steps(a1: &Mx, need: usize) -> Option<(usize, Real)> {
    let mut steps = 512;
    while steps < need {
        steps *= 2;
    }
    let mut q_mat = *a1;
    let mut k = 1;
    while k < steps {
        q_mat *= q_mat;
        k *= 2;
    }
    let mut q = inf_norm(&q_mat);
    while !(q < 0.9) {
        if steps >= MAX_STEPS || !q.is_finite() {
            return None;
        }
        q_mat *= q_mat;
        steps *= 2;
        q = inf_norm(&q_mat);
    }
    Some((steps, q))
}

/// The phasors of the sampled steady state of `x+ = A1 x + E f` under each sinusoid of the
/// paper's disturbance without its phase (held over each period `t`):
/// `X = (e^(i w t) I - A1)^-1 E_input a`, so that `f = a sin(w t k + phi)` gives
/// `x_k = Im(X e^(i (w t k + phi)))`. `None` if a resolvent is singular.
pub fn force_phasors(a1: &Mx, e: &Ex, t: Real) -> Option<[SVector<Complex<Real>, NX>; 2]> {
    let one = |(input, a, w, _): (usize, Real, Real, Real)| {
        let z = Complex::new((w * t).cos(), (w * t).sin());
        let mut m = a1.map(|x| Complex::new(-x, 0.0));
        for i in 0..NX {
            m[(i, i)] += z;
        }
        Some(m.try_inverse()? * e.column(input).map(|v| Complex::new(v * a, 0.0)))
    };
    Some([one(PAPER_FORCE[0])?, one(PAPER_FORCE[1])?])
}

/// The sampled steady state of `x+ = A1 x + E f` under the paper's disturbance (held over
/// each period `t`): the amplitudes of `C1 x` and the state at step `k0`, whose difference
/// from the true state at `k0` is the transient.
pub fn paper_force_response(a1: &Mx, c1: &Cx, e: &Ex, t: Real, k0: usize) -> Option<([Real; NW], SVector<Real, NX>)> {
    let mut amp = [0.0; NW];
    let mut x_ss = SVector::<Real, NX>::zeros();
    for (phasor, (_, _, w, phase)) in force_phasors(a1, e, t)?.iter().zip(PAPER_FORCE) {
        let x = phasor * Complex::new(phase.cos(), phase.sin());
        let y = c1.map(|v| Complex::new(v, 0.0)) * x;
        for i in 0..NW {
            amp[i] += y[i].norm();
        }
        let turn = w * t * k0 as Real;
        x_ss += x.map(|v| (v * Complex::new(turn.cos(), turn.sin())).im);
    }
    (amp.iter().all(|a| a.is_finite())).then_some((amp, x_ss))
}

/// The responses of `x+ = A1 x - B1 p`, `y = C1 x - D1 p` from the start directions `x0`
/// (columns) with weights `w[g][column]` in the groups of [`Response::start`]; `levels`
/// levels `lag` steps apart; `forced` the steady amplitudes of [`paper_force_response`].
/// `None` if `A1` is not shown to be Schur (`||A1^K||_inf >= 0.9` up to [`MAX_STEPS`]).
#[allow(clippy::too_many_arguments)]
pub fn response(a1: &Mx, b1: &Bx, c1: &Cx, d1: &Dx, forced: [Real; NW], x0: &SMatrix<Real, NX, NS>, w: &[[Real; NS]; NG], lag: usize, levels: usize) -> Option<Response> {
    let (steps, q) = summed_steps(a1, lag * levels + 1)?;
    let mut x = SMatrix::<Real, NX, NCOL>::zeros();
    x.fixed_view_mut::<NX, NW>(0, 0).copy_from(b1);
    x.fixed_view_mut::<NX, NS>(0, NW).copy_from(x0);
    let mut n = [[0.0; NW]; NW];
    let mut n_tail = [[0.0; NW]; NW];
    for i in 0..NW {
        for j in 0..NW {
            n[i][j] = d1[(i, j)].abs();
        }
    }
    // per step: start peaks; per column: sum and max of ||A1^k col||_inf
    let mut peaks: Vec<[[Real; NG]; NW]> = Vec::with_capacity(steps);
    let mut col_sum = [0.0; NCOL];
    let mut col_max = [0.0 as Real; NCOL];
    for k in 0..steps {
        let h = c1 * x;
        for col in 0..NCOL {
            let m = (0..NX).map(|r| x[(r, col)].abs()).fold(0.0, Real::max);
            col_sum[col] += m;
            col_max[col] = col_max[col].max(m);
        }
        let mut pk = [[0.0; NG]; NW];
        for i in 0..NW {
            for j in 0..NW {
                let v = h[(i, j)].abs();
                n[i][j] += v;
                if k + 1 >= lag {
                    n_tail[i][j] += v;
                }
            }
            for (g, wg) in w.iter().enumerate() {
                pk[i][g] = (0..NS).map(|s| wg[s] * h[(i, NW + s)].abs()).sum();
            }
        }
        peaks.push(pk);
        x = a1 * x;
    }
    // geometric tails beyond `steps`
    let g = q / (1.0 - q);
    let mut tail_peak = [[0.0; NG]; NW];
    for i in 0..NW {
        let cn: Real = (0..NX).map(|j| c1[(i, j)].abs()).sum();
        for j in 0..NW {
            n[i][j] += cn * g * col_sum[j];
            n_tail[i][j] += cn * g * col_sum[j];
        }
        for (gi, wg) in w.iter().enumerate() {
            tail_peak[i][gi] = cn * q * (0..NS).map(|s| wg[s] * col_max[NW + s]).sum::<Real>();
        }
    }
    let mut suffix = tail_peak;
    let mut start = vec![[[0.0; NG]; NW]; levels + 1];
    for k in (0..steps).rev() {
        for i in 0..NW {
            for s in 0..NG {
                suffix[i][s] = suffix[i][s].max(peaks[k][i][s]);
            }
        }
        if k % lag == 0 && k / lag <= levels {
            start[k / lag] = suffix;
        }
    }
    Some(Response { n, n_tail, forced, start, lag })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn l1_norm_of_a_first_order_system() {
        // x+ = p x - u, y = x: impulse response -p^k (lag >= 1), l1 norm 1 / (1 - p), the part
        // at lags >= L is p^(L-1) / (1 - p); the start response p^k from x0 = 1
        for p in [0.5, -0.9, 0.99, 0.999] {
            let mut a1 = Mx::zeros();
            a1[(0, 0)] = p;
            let mut b1 = Bx::zeros();
            b1[(0, 0)] = 1.0;
            let mut c1 = Cx::zeros();
            c1[(0, 0)] = 1.0;
            let mut x0 = SMatrix::<Real, NX, NS>::zeros();
            x0[(0, 0)] = 1.0;
            let mut w = [[0.0; NS]; NG];
            w[0][0] = 1.0;
            let r = response(&a1, &b1, &c1, &Dx::zeros(), [0.0; NW], &x0, &w, 100, 7).unwrap();
            let want = 1.0 / (1.0 - p.abs());
            assert!(r.n[0][0] >= want * (1.0 - 1e-12) && r.n[0][0] <= want * (1.0 + 1e-6), "{p}: {} vs {want}", r.n[0][0]);
            let tail = p.abs().powi(99) / (1.0 - p.abs());
            assert!(r.n_tail[0][0] >= tail * (1.0 - 1e-9) && r.n_tail[0][0] <= tail * (1.0 + 1e-6) + 1e-300, "{p}: {} vs {tail}", r.n_tail[0][0]);
            for l in 0..=7 {
                let want = p.abs().powi(100 * l as i32);
                assert!(r.start[l][0][0] >= want * (1.0 - 1e-12) && r.start[l][0][0] <= want * (1.0 + 1e-9) + 1e-300, "{p} {l}");
            }
        }
        let mut a1 = Mx::zeros();
        a1[(0, 0)] = 1.0;
        let r = response(&a1, &Bx::zeros(), &Cx::zeros(), &Dx::zeros(), [0.0; NW], &SMatrix::zeros(), &[[1.0; NS]; NG], 100, 7);
        assert!(r.is_none(), "an integrator is not Schur");
    }
}
