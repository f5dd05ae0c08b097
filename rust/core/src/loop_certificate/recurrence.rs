//! The recurrence test of the checkpoints (docs/stability.md, "Checkpoints"): a parallelotope
//! `P = {c + T xi : |xi|_inf <= 1}` enclosing the sets reached at a checkpoint (inflated) is
//! propagated with the disturbance as the paper's sinusoids with unknown phases (a
//! time-invariant over-approximation, [`Reach::restart`]); if the set reached after `j >= 1`
//! steps lies in `P`, every trajectory from `P` returns to it after `j` steps, so by induction
//! the sets reached at steps `0..j` contain the trajectory for all later time, and their
//! largest `|l_n|` bounds it. Sets and frames are measured about the steady forced
//! oscillation ([`Reach::deviation`]): `P` holds the deviations from it, the restarted set is
//! the oscillation for every phase plus `P`.
//!
//! The parallelotope encloses the equilibrium (the origin) too. Two frames are tried: the
//! axis-aligned box (`T` diagonal) and the principal axes of the reached sets
//! (`T = D diag(h)`, `D` the eigenvectors of the sets' scatter matrix), which follows sets
//! that are thin across the state axes, as the correlated states of a settling loop are.
//! Containment `Z ⊂ P` is checked in the frame's coordinates with a computed inverse
//! `M ≈ T^-1`: with `delta >= ||M T - I||_inf < 1`,
//! `|T^-1 (x - c)|_inf <= |M (x - c)|_inf / (1 - delta)`, so `|M (Z - c)|_inf <= 1 - delta`
//! (rounded up) proves it.

use nalgebra::SymmetricEigen;

use super::plant::{Mx, NX, X_LN};
use super::reach::Reach;
use super::search::BLOW_UP;
use super::zonotope::{State, Zonotope};
use crate::Real;

/// Inflation of the reached sets' enclosure.
const INFLATE: Real = 1.25;
/// Longest return time (steps).
const MAX_RETURN: usize = 600;
/// Relative rounding margin of the coordinate computations.
const ROUND: Real = 1e-12;

/// A parallelotope `{centre + t xi : |xi|_inf <= 1}` with `m ≈ t^-1` and `tol = 1 - delta`.
struct Frame {
    centre: State,
    t: Mx,
    m: Mx,
    tol: Real,
}

/// The coordinates `M (Z - c)` of `Z`: per coordinate the centre's value and the half-width,
/// the half-width rounded up by the rounding of both.
fn coords(m: &Mx, c: &State, z: &Zonotope) -> [[Real; 2]; NX] {
    std::array::from_fn(|i| {
        let row = |x: &State| (0..NX).map(|j| m[(i, j)] * x[j]).sum::<Real>();
        let abs_row = |x: &State| (0..NX).map(|j| (m[(i, j)] * x[j]).abs()).sum::<Real>();
        let value = row(&std::array::from_fn(|j| z.centre[j] - c[j]));
        let mag: State = std::array::from_fn(|j| z.centre[j].abs() + c[j].abs());
        let spread = z.gens.iter().map(|g| row(g).abs()).sum::<Real>() + abs_row(&z.boxed);
        [value, (value.abs() + spread) * ROUND + spread + ROUND * abs_row(&mag)]
    })
}

impl Frame {
    /// The frame of basis `d` (orthonormal columns) enclosing `sets`, inflated by [`INFLATE`];
    /// `None` if it is degenerate or the sets do not provably lie in it.
    fn enclosing(sets: &[&Zonotope], d: &Mx) -> Option<Frame> {
        let dt = d.transpose();
        let (mut lo, mut hi) = ([Real::INFINITY; NX], [Real::NEG_INFINITY; NX]);
        for z in sets {
            for (i, [q, r]) in coords(&dt, &[0.0; NX], z).into_iter().enumerate() {
                lo[i] = lo[i].min(q - r);
                hi[i] = hi[i].max(q + r);
            }
        }
        let mid: State = std::array::from_fn(|i| 0.5 * (lo[i] + hi[i]));
        let top = (0..NX).map(|i| hi[i] - lo[i]).fold(0.0, Real::max);
        let half: State = std::array::from_fn(|i| (0.5 * (hi[i] - lo[i]) * INFLATE).max(1e-9).max(1e-6 * top));
        let centre: State = std::array::from_fn(|i| (0..NX).map(|j| d[(i, j)] * mid[j]).sum());
        let t = Mx::from_fn(|i, j| d[(i, j)] * half[j]);
        let m = Mx::from_fn(|i, j| dt[(i, j)] / half[i]);
        let err = m * t - Mx::identity();
        let delta = (0..NX).map(|i| (0..NX).map(|j| err[(i, j)].abs()).sum::<Real>()).fold(0.0, Real::max) * (1.0 + 1e-6) + 1e-12;
        if !(delta < 0.5) || !centre.iter().chain(half.iter()).all(|v| v.is_finite()) {
            return None;
        }
        let frame = Frame { centre, t, m, tol: 1.0 - delta };
        sets.iter().all(|z| frame.contains(z)).then_some(frame)
    }

    fn contains(&self, z: &Zonotope) -> bool {
        coords(&self.m, &self.centre, z).iter().all(|[q, r]| q.abs() + r <= self.tol)
    }

    /// The parallelotope itself as a zonotope.
    fn zonotope(&self) -> Zonotope {
        Zonotope::new(self.centre, (0..NX).map(|j| std::array::from_fn(|i| self.t[(i, j)])).collect())
    }
}

/// The principal axes of `sets`: eigenvectors of the scatter of their generators, box parts
/// and centres.
fn principal_axes(sets: &[&Zonotope]) -> Option<Mx> {
    let n = sets.len() as Real;
    let mean: State = std::array::from_fn(|i| sets.iter().map(|z| z.centre[i]).sum::<Real>() / n);
    let mut s = Mx::zeros();
    let mut add = |g: &State| {
        for i in 0..NX {
            for j in 0..NX {
                s[(i, j)] += g[i] * g[j];
            }
        }
    };
    for z in sets {
        z.all_generators().for_each(|g| add(&g));
        add(&std::array::from_fn(|i| z.centre[i] - mean[i]));
    }
    let scale = s.diagonal().max();
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    Some(SymmetricEigen::new(s / scale).eigenvectors)
}

/// The recurrence test from the sets `reached` at a checkpoint of `reach` (same system and
/// step): the bound of `|l_n|` for all later time, or `None`. The frames enclose the
/// equilibrium (the origin of the loop state) as well: sets that approach it slowly from one
/// side, as from the offset start on a circle, would otherwise leave a frame around them
/// only.
///
/// A frame that its own set does not return into within [`MAX_RETURN`] steps gets one second
/// chance: the frame around the set it reached by then (and the origin). Every trajectory
/// from the first frame is in that set after [`MAX_RETURN`] steps, so a return into the second
/// frame bounds it for all later time too (the bound is the larger of the two runs' peaks).
/// This is what the paper's disturbance needs: at a checkpoint the reached sets sit at one
/// phase of the forced oscillation, a frame around them misses the other phases, and the set
/// reached from it with the phases unknown covers them all.
pub fn recurrence(reach: &Reach, reached: &[&Zonotope]) -> Option<Real> {
    let origin = Zonotope::new([0.0; NX], Vec::new());
    let deviations: Vec<Zonotope> = reached.iter().map(|z| reach.deviation_of(z)).collect();
    let mut sets: Vec<&Zonotope> = deviations.iter().collect();
    sets.push(&origin);
    let sets = &sets[..];
    let mut widened = None;
    for d in [Some(Mx::identity()), principal_axes(sets)].into_iter().flatten() {
        let Some(frame) = Frame::enclosing(sets, &d) else { continue };
        match returns(reach, &frame) {
            Return::Back(peak) => return Some(peak),
            Return::Away(peak, last) if widened.is_none() => widened = Some((peak, last)),
            Return::Away(..) | Return::Lost => {}
        }
    }
    let (peak, last) = widened?;
    let sets = [&last, &origin];
    [Some(Mx::identity()), principal_axes(&sets)].into_iter().flatten().find_map(|d| match returns(reach, &Frame::enclosing(&sets, &d)?) {
        Return::Back(p) => Some(p.max(peak)),
        _ => None,
    })
}

/// How the set of a frame ended: back in the frame (the largest `|l_n|` on the way), still
/// out of it after [`MAX_RETURN`] steps (the peak so far and the last set), or lost
/// (non-finite or blown up).
enum Return {
    Back(Real),
    Away(Real, Zonotope),
    Lost,
}

/// Propagate the frame's parallelotope until it returns into the frame.
fn returns(reach: &Reach, frame: &Frame) -> Return {
    let mut r = reach.restart(frame.zonotope(), reach.k);
    let hull = |z: &Zonotope| z.centre[X_LN].abs() + z.radius()[X_LN];
    let mut peak = hull(&r.set);
    for _ in 0..MAX_RETURN {
        if !r.step() {
            return Return::Lost;
        }
        if frame.contains(&r.deviation()) {
            return Return::Back(peak * (1.0 + 1e-12));
        }
        peak = peak.max(hull(&r.set));
        if !(peak < BLOW_UP) {
            return Return::Lost;
        }
    }
    Return::Away(peak * (1.0 + 1e-12), r.deviation())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn zono(seed: u64, n: usize, scale: Real) -> Zonotope {
        // deterministic pseudo-random generators, strongly correlated across the axes
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 11) as Real / (1u64 << 53) as Real) - 0.5
        };
        let dir: State = std::array::from_fn(|_| next());
        let centre: State = std::array::from_fn(|_| next());
        let gens = (0..n).map(|k| std::array::from_fn(|i| scale * (dir[i] * (1.0 + k as Real) + 0.05 * next()))).collect();
        let mut z = Zonotope::new(centre, gens);
        z.boxed = std::array::from_fn(|_| 1e-3 * scale * next().abs());
        z
    }

    /// Points of `z`: its centre plus a sign pattern of the generators and box.
    fn points(z: &Zonotope) -> Vec<State> {
        let gens: Vec<State> = z.all_generators().collect();
        (0..64u64)
            .map(|p| {
                let mut x = z.centre;
                for (k, g) in gens.iter().enumerate() {
                    let s = if (p.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> (k % 60)) & 1 == 1 { 1.0 } else { -1.0 };
                    for i in 0..NX {
                        x[i] += s * g[i];
                    }
                }
                x
            })
            .collect()
    }

    #[test]
    fn frames_enclose_the_sets_and_their_test_is_sound() {
        for seed in 0..20 {
            let (a, b) = (zono(seed, 6, 0.1), zono(seed + 100, 4, 0.05));
            let sets = [&a, &b];
            for d in [Mx::identity(), principal_axes(&sets).unwrap()] {
                let f = Frame::enclosing(&sets, &d).expect("the enclosure holds by construction");
                // every vertex-like point of the sets lies in the parallelotope:
                // |T^-1 (x - c)|_inf <= 1
                let tinv = f.t.try_inverse().unwrap();
                for z in sets {
                    for x in points(z) {
                        let q = tinv * nalgebra::SVector::<Real, NX>::from(std::array::from_fn::<Real, NX, _>(|i| x[i] - f.centre[i]));
                        assert!(q.amax() <= 1.0, "{seed}: {}", q.amax());
                    }
                }
                // the parallelotope contains itself shrunk, not itself grown
                let p = f.zonotope();
                let shrink = |s: Real| Zonotope { gens: p.gens.iter().map(|g| g.map(|v| s * v)).collect(), ..p.clone() };
                assert!(f.contains(&shrink(0.999)));
                assert!(!f.contains(&shrink(1.001)));
                // a shifted copy is not contained
                let mut moved = shrink(0.5);
                moved.centre[X_LN] += 2.0 * p.radius()[X_LN];
                assert!(!f.contains(&moved));
            }
        }
    }

    #[test]
    fn principal_axes_are_tighter_for_a_thin_set() {
        let z = zono(3, 3, 0.1);
        let volume = |f: &Frame| f.t.determinant().abs();
        let boxed = Frame::enclosing(&[&z], &Mx::identity()).unwrap();
        let pca = Frame::enclosing(&[&z], &principal_axes(&[&z]).unwrap()).unwrap();
        assert!(volume(&pca) < 0.1 * volume(&boxed), "{} {}", volume(&pca), volume(&boxed));
    }
}
