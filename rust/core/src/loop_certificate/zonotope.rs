//! Zonotopes of loop states (docs/stability.md, "Transient phase"): the set
//! `{centre + sum_j g_j xi_j + diag(boxed) eta : |xi_j| <= 1, |eta_i| <= 1}`, a list of dense
//! generators plus an axis-aligned box, and Girard's order reduction (A. Girard, "Reachability
//! of uncertain linear systems using zonotopes", HSCC 2005): the generators with the smallest
//! `||g||_1 - ||g||_inf` are replaced by the box of their absolute values, which contains them.
//! The first [`Zonotope::pinned`] generators are kept out of the reduction: their symbols are
//! shared with later steps (the unknown phases of the disturbance, [`super::reach`]), so their
//! positions must stay put.

use super::plant::NX;
use crate::Real;

/// A state vector.
pub type State = [Real; NX];

/// A zonotope of loop states.
#[derive(Debug, Clone, PartialEq)]
pub struct Zonotope {
    /// Centre.
    pub centre: State,
    /// Dense generators.
    pub gens: Vec<State>,
    /// Half-widths of the axis-aligned box part.
    pub boxed: State,
    /// The leading generators the order reduction keeps in place.
    pub pinned: usize,
}

impl Zonotope {
    /// The zonotope `centre + sum gens`, no box part.
    pub fn new(centre: State, gens: Vec<State>) -> Zonotope {
        Zonotope { centre, gens, boxed: [0.0; NX], pinned: 0 }
    }

    /// Every generator, the box part as one axis generator per nonzero half-width.
    pub fn all_generators(&self) -> impl Iterator<Item = State> + '_ {
        let axes = (0..NX).filter(|&i| self.boxed[i] != 0.0).map(|i| {
            let mut g = [0.0; NX];
            g[i] = self.boxed[i];
            g
        });
        self.gens.iter().copied().chain(axes)
    }

    /// Half-widths of the interval hull (rounded up).
    pub fn radius(&self) -> State {
        let mut r = self.boxed;
        for g in &self.gens {
            for i in 0..NX {
                r[i] += g[i].abs();
            }
        }
        r.map(|v| v * (1.0 + 1e-14))
    }

    /// Keep at most `max` dense generators besides the pinned ones: of the others, the ones
    /// with the smallest Girard criterion `||g||_1 - ||g||_inf` go into the box part.
    pub fn reduce(&mut self, max: usize) {
        let max = max + self.pinned;
        if self.gens.len() <= max {
            return;
        }
        let crit = |g: &State| g.iter().map(|v| v.abs()).sum::<Real>() - g.iter().map(|v| v.abs()).fold(0.0, Real::max);
        // largest criterion first, ties in their current order (a stable sort on
        // `Real::total_cmp`'s order, each criterion computed once): one integer per
        // generator, its criterion's order key reversed above its index, sorted
        let tail = &self.gens[self.pinned..];
        let mut order: Vec<u128> = tail.iter().enumerate().map(|(j, g)| (descending_key(crit(g)) as u128) << 64 | j as u128).collect();
        order.sort_unstable();
        let sorted: Vec<State> = order.iter().map(|k| tail[*k as u64 as usize]).collect();
        self.gens.truncate(self.pinned);
        let kept = max - self.pinned;
        self.gens.extend_from_slice(&sorted[..kept]);
        for g in &sorted[kept..] {
            for i in 0..NX {
                self.boxed[i] += g[i].abs();
            }
        }
        self.boxed = self.boxed.map(|v| v * (1.0 + 1e-14));
    }
}

/// An integer that orders like [`Real::total_cmp`] orders `x` (the same bit transformation).
fn total_order_key(x: Real) -> i64 {
    let b = x.to_bits() as i64;
    b ^ ((((b >> 63) as u64) >> 1) as i64)
}

/// An unsigned integer that orders the reverse of [`total_order_key`].
fn descending_key(x: Real) -> u64 {
    !((total_order_key(x) as u64) ^ (1 << 63))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_order_key_orders_like_total_cmp() {
        let mut xs = vec![0.0, -0.0, 1.0, -1.0, Real::INFINITY, Real::NEG_INFINITY, Real::NAN, -Real::NAN, Real::MIN_POSITIVE, -Real::MIN_POSITIVE, 5e-324, -5e-324, Real::MAX, Real::MIN];
        xs.extend((1..200).map(|k| ((k as Real) * 0.731).sin() * 10f64.powi(k % 40 - 20)));
        for a in &xs {
            for b in &xs {
                assert_eq!(total_order_key(*a).cmp(&total_order_key(*b)), a.total_cmp(b), "{a} {b}");
            }
        }
    }

    #[test]
    fn the_descending_key_orders_like_reversed_total_cmp() {
        let xs = [0.0, -0.0, 1.0, -1.0, 3.5, Real::INFINITY, Real::NEG_INFINITY, Real::NAN, -Real::NAN, 5e-324, -5e-324, Real::MAX, Real::MIN];
        for a in &xs {
            for b in &xs {
                assert_eq!(descending_key(*a).cmp(&descending_key(*b)), b.total_cmp(a), "{a} {b}");
            }
        }
    }

    #[test]
    fn reduction_keeps_the_generators_of_a_stable_sort_by_criterion() {
        // criteria with ties (repeated generators, signs flipped) and zeros
        let base = |k: usize| -> State { std::array::from_fn(|i| ((k * 7 + i) as Real * 0.37).sin() * if k.is_multiple_of(5) { 0.0 } else { 1.0 }) };
        let gens: Vec<State> = (0..60usize).map(|k| if k.is_multiple_of(3) { base(k / 3).map(|v| -v) } else { base(k / 2) }).collect();
        for pinned in [0, 4] {
            for max in [1, 10, 30, 55] {
                let mut z = Zonotope::new([0.0; NX], gens.clone());
                z.pinned = pinned;
                z.reduce(max);
                // the reference: a stable sort on the criterion, descending
                let crit = |g: &State| g.iter().map(|v| v.abs()).sum::<Real>() - g.iter().map(|v| v.abs()).fold(0.0, Real::max);
                let mut tail = gens[pinned..].to_vec();
                tail.sort_by(|p, q| crit(q).total_cmp(&crit(p)));
                let mut boxed = [0.0; NX];
                for g in &tail[max..] {
                    for i in 0..NX {
                        boxed[i] += g[i].abs();
                    }
                }
                assert_eq!(z.gens[..pinned], gens[..pinned]);
                assert_eq!(z.gens[pinned..], tail[..max], "pinned {pinned} max {max}");
                assert_eq!(z.boxed, boxed.map(|v| v * (1.0 + 1e-14)));
            }
        }
    }

    #[test]
    fn reduction_keeps_the_pinned_generators_in_place() {
        let g = |s: Real| std::array::from_fn::<Real, NX, _>(|i| s * ((i as Real + 2.0) * s).cos());
        // the pinned generators are the smallest, so an unpinned reduction would drop them first
        let mut z = Zonotope::new([0.0; NX], (1..=8).map(|k| g(k as Real * if k <= 2 { 1e-3 } else { 0.3 })).collect());
        z.pinned = 2;
        let pinned = z.gens[..2].to_vec();
        z.reduce(3);
        assert_eq!(z.gens.len(), 5);
        assert_eq!(z.gens[..2], pinned[..]);
    }

    #[test]
    fn reduction_contains_the_original() {
        // every vertex combination of the removed generators stays inside the new box
        let g = |s: Real| std::array::from_fn::<Real, NX, _>(|i| s * ((i as Real + 1.0) * s).sin());
        let mut z = Zonotope::new([0.5; NX], (1..=6).map(|k| g(k as Real * 0.3)).collect());
        let orig = z.clone();
        z.reduce(2);
        assert_eq!(z.gens.len(), 2);
        for signs in 0..(1u32 << 6) {
            let mut p = orig.centre;
            for (j, gj) in orig.gens.iter().enumerate() {
                let s = if signs >> j & 1 == 1 { 1.0 } else { -1.0 };
                for i in 0..NX {
                    p[i] += s * gj[i];
                }
            }
            // p - centre - (kept part with the same signs) must be within the box
            for kept in &z.gens {
                let j = orig.gens.iter().position(|o| o == kept).unwrap();
                let s = if signs >> j & 1 == 1 { 1.0 } else { -1.0 };
                for i in 0..NX {
                    p[i] -= s * kept[i];
                }
            }
            for i in 0..NX {
                assert!((p[i] - z.centre[i]).abs() <= z.boxed[i], "{signs} {i}");
            }
        }
        let r = z.radius();
        let r0 = orig.radius();
        for i in 0..NX {
            assert!(r[i] >= r0[i] * (1.0 - 1e-15));
        }
    }
}
