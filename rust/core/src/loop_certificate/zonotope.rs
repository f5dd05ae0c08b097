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
        // `Real::total_cmp`'s order, each criterion computed once)
        let tail = &self.gens[self.pinned..];
        let keys: Vec<u64> = tail.iter().map(|g| descending_key(crit(g))).collect();
        let sorted: Vec<State> = stable_order(&keys).into_iter().map(|j| tail[j]).collect();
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

/// The indices `0..keys.len()` in ascending order of their keys, ties in index order (the order
/// of sorting the pairs `(key, index)`), sorting one word per index: the key's high bits above
/// the index, then each run of equal high bits put in order by the whole key.
fn stable_order(keys: &[u64]) -> Vec<usize> {
    let shift = usize::BITS - keys.len().leading_zeros();
    if shift > 32 {
        let mut pairs: Vec<(u64, usize)> = keys.iter().copied().zip(0..).collect();
        pairs.sort_unstable();
        return pairs.into_iter().map(|(_, j)| j).collect();
    }
    let mut packed: Vec<u64> = keys.iter().zip(0u64..).map(|(k, j)| (k >> shift << shift) | j).collect();
    packed.sort_unstable();
    let mut order: Vec<usize> = packed.iter().map(|p| (p & ((1 << shift) - 1)) as usize).collect();
    let mut i = 0;
    while i < order.len() {
        let high = packed[i] >> shift;
        let run = packed[i..].iter().take_while(|p| *p >> shift == high).count();
        if run > 1 {
            // ascending indices within the run; a stable sort by the whole key keeps them so on ties
            order[i..i + run].sort_by_key(|j| keys[*j]);
        }
        i += run;
    }
    order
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
    fn stable_order_is_the_order_of_the_pairs() {
        // keys that tie in full, tie only in their high bits, or differ, for lengths across
        // the packing's index widths
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for n in [0usize, 1, 2, 3, 7, 64, 200, 213, 300, 1000] {
            for spread in [1u64, 3, 1 << 12, u64::MAX] {
                let keys: Vec<u64> = (0..n)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 7;
                        x ^= x << 17;
                        (0xdead_beef_0000_0000 | (x % spread)).rotate_left((x % 3) as u32 * 8)
                    })
                    .collect();
                let mut pairs: Vec<(u64, usize)> = keys.iter().copied().zip(0..).collect();
                pairs.sort();
                assert_eq!(stable_order(&keys), pairs.into_iter().map(|(_, j)| j).collect::<Vec<_>>(), "n {n} spread {spread}");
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
