//! Falsification of stability certificates (docs/stability.md, "Falsification benchmark"):
//! random extended gain vectors are simulated with the engine on lines and circles and each
//! run is classified as settling, oscillating or diverging; a certificate is then scored by
//! its confusion matrix.
//!
//! A case is one gain vector on one scenario: gains log-uniform over the default gain ranges
//! (`lambda`, `psi_l` uniform), a straight line or a circle of radius 10-40 m (random
//! direction), `u_cmd` uniform in 1-2 m/s, no current, no random force, the paper's force off
//! or on, a start at rest with the lateral offset and heading error uniform in a start box
//! (the certificate's, [`crate::loop_certificate::StartRegion`]), anti-windup on, 100 s. Outcome: `Diverges` if the episode ends early (corridor of 50 m or a non-finite
//! state), `Oscillates` if `|l_n|` exceeds 1 m at any sample of the last 30 s (sampled every
//! 0.2 s), else `Settles`.

use rand_xoshiro::rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::control::*;
use crate::engine::{Autoreset, Input, Outputs, OBS_DIM};
use crate::kernel::{END_CORRIDOR, END_NON_FINITE};
use crate::loop_certificate::StartRegion;
use crate::{Engine, EngineConfig, Real, Result, Suite};

/// Path family of a falsification set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    /// Straight line.
    Line,
    /// Circle, radius 10-40 m.
    Circle,
}

/// Outcome of one simulated case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// `|l_n| <= 1 m` over the last 30 s.
    Settles,
    /// `|l_n| > 1 m` somewhere in the last 30 s.
    Oscillates,
    /// Left the corridor or became non-finite.
    Diverges,
}

/// One case: the gains, the scenario's speed and curvature, the outcome.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    /// Gain vector.
    pub gains: [Real; NUM_GAINS],
    /// Commanded speed (m/s).
    pub u0: Real,
    /// Path curvature magnitude (1/m; 0 for a line).
    pub kappa: Real,
    /// Largest `|l_n|` over the last 30 s (m; infinite when diverged).
    pub tail_max: Real,
    /// Outcome.
    pub outcome: Outcome,
}

/// The suite of a falsification set: starts uniform in the box `start`.
pub fn suite(family: Family, paper_force: bool, start: &StartRegion) -> Result<Suite> {
    let (kind, size) = match family {
        Family::Line => ("line", "30.0"),
        Family::Circle => ("circle", "[10.0, 40.0]"),
    };
    let pf = if paper_force { 1.0 } else { 0.0 };
    let (lat, hdg) = (start.lateral, start.heading.to_degrees());
    let text = format!(
        "name = \"falsify_{kind}\"\nepisodes = 1\nbase_seed = 0\nvehicle = \"remus100\"\nduration = 100.0\ncontrol_period = 0.1\nsubsteps = 1\npaper_mode = false\ncorridor = 50.0\n\n[path]\nkinds = [\"{kind}\"]\nsize = {size}\ndirection = \"random\"\n\n[speed]\nu_cmd = [1.0, 2.0]\nk_u = 5.0\nstep_probability = 0.0\nstep_time = [50.0, 50.0]\nu_cmd_after = 1.5\n\n[current]\nspeed = 0.0\ndirection_deg = 0.0\nmu = 0.0\nsigma_speed = 0.0\nsigma_direction = 0.0\nmax_speed = 0.0\n\n[start]\nalong_offset = 0.0\nlateral_offset = [{:?}, {lat:?}]\nheading_error_deg = [{:?}, {hdg:?}]\n\n[disturbance]\npaper_force = {pf}\nrandom_force = 0.0\n",
        -lat,
        -hdg
    );
    Suite::from_toml(&text, "<falsification>", None)
}

/// `n` random extended gain vectors of stream `seed` (uniform actions mapped onto the default
/// ranges: log-uniform gains, `lambda` and `psi_l` uniform).
pub fn random_gains(n: usize, seed: u64) -> Vec<[Real; NUM_GAINS]> {
    let map = ActionMap::new(ActionMode::Extended, DEFAULT_RANGES, 0.5).expect("default ranges are valid");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x5eed_fa15_1f1c_a7e0);
    (0..n)
        .map(|_| {
            let a: [Real; NUM_GAINS] = std::array::from_fn(|_| 2.0 * ((rng.next_u64() >> 11) as Real * (1.0 / (1u64 << 53) as Real)) - 1.0);
            let mut g = [0.0; NUM_GAINS];
            map.map(&a, &mut g);
            g
        })
        .collect()
}

/// Simulate `n` cases of stream `seed` from the start box `start` (gains and scenarios both
/// from `seed`; env `i` uses scenario seed `seed * 1_000_003 + i`).
pub fn run(family: Family, paper_force: bool, start: &StartRegion, n: usize, seed: u64, threads: Option<usize>) -> Result<Vec<Case>> {
    let gains = random_gains(n, seed);
    let cfg = EngineConfig { threads, decision_periods: 2, action_mode: ActionMode::Extended, autoreset: Autoreset::Disabled, ..Default::default() };
    let mut e = Engine::new(suite(family, paper_force, start)?, n, cfg)?;
    let seeds: Vec<u64> = (0..n as u64).map(|i| seed.wrapping_mul(1_000_003).wrapping_add(i)).collect();
    let mut obs = vec![0f32; n * OBS_DIM];
    e.reset(Some(&seeds), None, &mut obs)?;
    let flat: Vec<Real> = gains.iter().flatten().copied().collect();
    let (mut rew, mut term, mut trunc, mut fin) = (vec![0f32; n], vec![false; n], vec![false; n], vec![0f32; n * OBS_DIM]);
    let mut tail = vec![0.0 as Real; n];
    let t_per = e.control_period();
    let tail_from = 70.0 - 1e-9;
    loop {
        e.step(Input::Gains(&flat), Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin })?;
        let samples = e.current_samples();
        let times = e.visit(|_, b, l, _| b.k[l] * t_per);
        for i in 0..n {
            if times[i] >= tail_from && samples[i][1].is_finite() {
                tail[i] = tail[i].max(samples[i][1].abs());
            }
        }
        if e.visit(|_, b, l, _| b.done[l]).iter().all(|&d| d) {
            break;
        }
    }
    let info = e.visit(|_, b, l, sc| (b.end_reason[l], sc.scenario.u_cmd, if sc.scenario.path_kind == 0 { 1.0 / sc.scenario.path_size } else { 0.0 }));
    Ok((0..n)
        .map(|i| {
            let (end, u0, kappa) = info[i];
            let diverged = end == END_CORRIDOR || end == END_NON_FINITE;
            let outcome = if diverged {
                Outcome::Diverges
            } else if tail[i] > 1.0 {
                Outcome::Oscillates
            } else {
                Outcome::Settles
            };
            Case { gains: gains[i], u0, kappa, tail_max: if diverged { Real::INFINITY } else { tail[i] }, outcome }
        })
        .collect())
}

/// Confusion matrix of a certificate on a set of cases: `counts[certified][outcome]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Confusion {
    /// `[uncertified, certified] x [settles, oscillates, diverges]`.
    pub counts: [[usize; 3]; 2],
}

impl Confusion {
    /// Score `certified(case)` on `cases`.
    pub fn of(cases: &[Case], certified: impl FnMut(&Case) -> bool) -> Confusion {
        let flags: Vec<bool> = cases.iter().map(certified).collect();
        Confusion::of_flags(cases, &flags)
    }
    /// Score verdicts computed beforehand (for example on several threads): `certified[i]`
    /// is case `i`'s. Panics unless there is one verdict per case.
    pub fn of_flags(cases: &[Case], certified: &[bool]) -> Confusion {
        assert_eq!(cases.len(), certified.len(), "one verdict per case");
        let mut c = Confusion::default();
        for (k, flag) in cases.iter().zip(certified) {
            let o = match k.outcome {
                Outcome::Settles => 0,
                Outcome::Oscillates => 1,
                Outcome::Diverges => 2,
            };
            c.counts[*flag as usize][o] += 1;
        }
        c
    }
    /// Add the counts of `other`.
    pub fn add(&mut self, other: &Confusion) {
        for k in 0..2 {
            for o in 0..3 {
                self.counts[k][o] += other.counts[k][o];
            }
        }
    }
    /// Certified cases.
    pub fn certified(&self) -> usize {
        self.counts[1].iter().sum()
    }
    /// Certified cases that oscillate or diverge.
    pub fn false_safe(&self) -> usize {
        self.counts[1][1] + self.counts[1][2]
    }
    /// False-safe fraction of the certified cases (0 when none is certified).
    pub fn false_safe_rate(&self) -> Real {
        if self.certified() == 0 {
            0.0
        } else {
            self.false_safe() as Real / self.certified() as Real
        }
    }
    /// Fraction of the settling cases that are certified.
    pub fn coverage(&self) -> Real {
        let settles = self.counts[0][0] + self.counts[1][0];
        if settles == 0 {
            0.0
        } else {
            self.counts[1][0] as Real / settles as Real
        }
    }
}

impl std::fmt::Display for Confusion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = &self.counts;
        writeln!(f, "| | settles | oscillates | diverges |")?;
        writeln!(f, "|---|---|---|---|")?;
        writeln!(f, "| certified | {} | {} | {} |", c[1][0], c[1][1], c[1][2])?;
        writeln!(f, "| not certified | {} | {} | {} |", c[0][0], c[0][1], c[0][2])?;
        write!(f, "false-safe {}/{} = {:.2} %, coverage of settling {:.1} %", self.false_safe(), self.certified(), 100.0 * self.false_safe_rate(), 100.0 * self.coverage())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(outcome: Outcome) -> Case {
        Case { gains: crate::control::PAPER_GAINS, u0: 1.5, kappa: 0.0, tail_max: 0.0, outcome }
    }

    #[test]
    fn verdicts_computed_beforehand_score_like_the_closure() {
        let cases: Vec<Case> = [Outcome::Settles, Outcome::Oscillates, Outcome::Settles, Outcome::Diverges, Outcome::Oscillates].map(case).to_vec();
        let flags = [true, true, false, false, false];
        let c = Confusion::of_flags(&cases, &flags);
        // each verdict is paired with its own case
        assert_eq!(c.counts, [[1, 1, 1], [1, 1, 0]]);
        let mut k = 0;
        assert_eq!(Confusion::of(&cases, |_| { k += 1; flags[k - 1] }), c);
    }

    #[test]
    #[should_panic(expected = "one verdict per case")]
    fn a_verdict_missing_is_refused() {
        Confusion::of_flags(&[case(Outcome::Settles)], &[]);
    }
}
