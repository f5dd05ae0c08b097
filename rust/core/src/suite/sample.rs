//! Sampling episodes: the stream seeds, the uniform draws and the per-episode scenario (its
//! path built into the env's reused buffer).

use rand_xoshiro::rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::path::{Path, PathKind};
use crate::Real;

use super::{Direction, Range, Scenario, Suite};

impl Range {
    fn sample(&self, rng: &mut Xoshiro256PlusPlus) -> Real {
        let u = uniform(rng);
        self.lo + (self.hi - self.lo) * u
    }
}

/// Uniform in [0, 1) from the top 53 bits of the generator (portable, exact).
pub fn uniform(rng: &mut Xoshiro256PlusPlus) -> Real {
    (rng.next_u64() >> 11) as Real * (1.0 / 9_007_199_254_740_992.0)
}

/// The seed of episode `episode` of the stream `seed` (SplitMix64 finaliser of both).
pub fn stream_seed(seed: u64, episode: u64) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    mix(seed ^ mix(episode.wrapping_add(0x5151_5151)))
}

/// The generator of episode `episode` of stream `seed`.
pub fn episode_rng(seed: u64, episode: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(stream_seed(seed, episode))
}

impl Suite {
    /// Samples per episode.
    pub fn samples(&self) -> u32 {
        (self.duration / self.control_period).round() as u32
    }

    /// Sample episode `episode` of stream `seed`; returns the scenario and the generator that
    /// goes on to drive the episode's current.
    pub fn sample(&self, seed: u64, episode: u64) -> (Scenario, Xoshiro256PlusPlus) {
        let mut sc = Scenario::default();
        let mut rng = episode_rng(seed, episode);
        self.sample_into(&mut rng, &mut sc);
        (sc, rng)
    }

    /// Sample a scenario into `sc` (reusing its path allocation).
    pub fn sample_into(&self, rng: &mut Xoshiro256PlusPlus, sc: &mut Scenario) {
        let nk = self.path_kinds.len();
        let ki = ((uniform(rng) * nk as Real) as usize).min(nk - 1);
        let kind = self.path_kinds[ki];
        sc.path_kind = kind.code();
        sc.path_size = self.path_size.sample(rng);
        let d = uniform(rng);
        let cw = match self.direction {
            Direction::Cw => true,
            Direction::Ccw => false,
            Direction::Random => d < 0.5,
        };
        sc.direction = if cw { 1.0 } else { -1.0 };
        sc.u_cmd = self.u_cmd.sample(rng);
        let p = uniform(rng);
        let st = self.step_time.sample(rng);
        let ua = self.u_cmd_after.sample(rng);
        if p < self.step_probability {
            sc.step_time = st;
            sc.u_cmd_after = ua;
        } else {
            sc.step_time = Real::INFINITY;
            sc.u_cmd_after = sc.u_cmd;
        }
        sc.current_speed = self.current_speed.sample(rng);
        sc.current_direction = self.current_direction.sample(rng);
        sc.along_offset = self.along_offset.sample(rng);
        sc.lateral_offset = self.lateral_offset.sample(rng);
        sc.heading_error = self.heading_error.sample(rng);
        sc.paper_force = self.paper_force.sample(rng);
        sc.random_force = self.random_force.sample(rng);
        for (j, c) in sc.rf.iter_mut().enumerate() {
            let axis_scale = if j >= 4 { 0.5 } else { 1.0 };
            c[0] = sc.random_force * axis_scale * uniform(rng);
            c[1] = 0.05 + 0.45 * uniform(rng);
            c[2] = crate::math::TAU * uniform(rng);
        }
        // path last: its draws depend on the kind. The new path's pieces go into the env's
        // existing buffer, sized for the suite's longest path: long-lived allocations stay put
        // (resident memory stays flat over millions of episodes), and the builder's temporary
        // is freed at once
        let mut pieces = std::mem::take(&mut sc.path.pieces);
        let path = self.make_path(kind, sc.path_size, cw, rng);
        pieces.clear();
        let most = self.max_pieces();
        if pieces.capacity() < most {
            // allocate and touch the whole buffer now (at the env's first reset), so that later
            // episodes neither grow it nor fault in new pages
            pieces.reserve_exact(most);
            pieces.resize(most, crate::path::Piece::default());
            pieces.clear();
        }
        pieces.extend_from_slice(&path.pieces);
        sc.path = Path { pieces, ..path };
    }

    /// The path of one episode (kind, size, direction; splines draw their turns from `rng`).
    fn make_path(&self, kind: PathKind, size: Real, cw: bool, rng: &mut Xoshiro256PlusPlus) -> Path {
        let u_max = self.u_cmd.hi.max(self.u_cmd_after.hi) + self.max_speed;
        let min_len = u_max * self.duration * 1.5 + 100.0;
        match kind {
            PathKind::Circle => Path::circle(size, cw),
            PathKind::Line => Path::line(min_len),
            PathKind::Lawnmower => Path::lawnmower(3.0 * size, size, cw, min_len),
            PathKind::Sinusoid => Path::sinusoid(0.5 * size, 4.0 * size, cw, min_len),
            PathKind::Spline => {
                let step = 2.0 * size;
                let n = (min_len / step).ceil() as usize + 2;
                let mut pts = Vec::with_capacity(n);
                let (mut x, mut y, mut h) = (0.0, 0.0, 0.0);
                pts.push([x, y]);
                let sgn = if cw { 1.0 } else { -1.0 };
                for i in 0..n {
                    // first turn follows the direction; later ones are random within +-60 deg
                    let dh = if i == 0 { sgn * 0.3 } else { (uniform(rng) * 2.0 - 1.0) * (60.0 as Real).to_radians() };
                    h += dh;
                    let (sh, ch) = crate::math::sincos(h);
                    x += step * ch;
                    y += step * sh;
                    pts.push([x, y]);
                }
                Path::spline(&pts)
            }
        }
    }

    /// The most path pieces an episode of this suite can have (its path kinds at the smallest
    /// size: the piece count grows as the size shrinks and does not depend on the draws).
    pub fn max_pieces(&self) -> usize {
        *self.max_pieces.get_or_init(|| {
            let mut rng = episode_rng(0, 0);
            self.path_kinds.iter().map(|k| self.make_path(*k, self.path_size.lo, true, &mut rng).pieces.len()).max().unwrap_or(1)
        })
    }
}
