//! Bit-exactness probe: one FNV-1a hash of observations, rewards, end flags, episode metrics
//! and scenarios over {train, stress} x {absolute, extended} x {same-step, next-step}
//! autoreset (decision steps with fixed pseudo-random actions), plus `run_gains` evaluations
//! of the paper gains on every built-in suite.
//!
//! `cargo run --release --example results_hash` prints the hash; a change that must keep the
//! engine's floating-point results must leave it unchanged, and one that changes them must
//! update `engine::RESULTS_HASH` (and so `engine::build_id`): tests/build_id.rs compares the
//! two (see docs/CONVENTIONS.md, "Engine build id").
use rovtune_core::control::{ActionMode, PAPER_GAINS};
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::{Engine, EngineConfig, Suite};

struct Fnv(u64);
impl Fnv {
    fn add(&mut self, bits: u64) {
        self.0 = (self.0 ^ bits).wrapping_mul(0x0000_0100_0000_01b3);
    }
    fn f64s(&mut self, xs: &[f64]) {
        xs.iter().for_each(|x| self.add(x.to_bits()));
    }
    fn f32s(&mut self, xs: &[f32]) {
        xs.iter().for_each(|x| self.add(x.to_bits() as u64));
    }
    fn bools(&mut self, xs: &[bool]) {
        xs.iter().for_each(|x| self.add(*x as u64));
    }
}

/// The hash of the probe (see the module docs).
pub fn results_hash() -> u64 {
    let n = 67; // not a multiple of the block width: idle lanes too
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    for suite_name in ["train", "stress"] {
        for mode in [ActionMode::Absolute, ActionMode::Extended] {
            for autoreset in [Autoreset::SameStep, Autoreset::NextStep] {
                let suite = Suite::builtin(suite_name).unwrap();
                let cfg = EngineConfig { threads: Some(1), decision_periods: 10, action_mode: mode, autoreset, ..Default::default() };
                let mut e = Engine::new(suite, n, cfg).unwrap();
                let d = e.act_dim();
                let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
                let mut rew = vec![0f32; n];
                let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
                let seeds: Vec<u64> = (0..n as u64).map(|i| 7 + 31 * i).collect();
                e.reset(Some(&seeds), None, &mut obs).unwrap();
                h.f32s(&obs);
                let mut x: u64 = 0x1234_5678;
                for _ in 0..150 {
                    let acts: Vec<f64> = (0..n * d)
                        .map(|_| {
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
                        })
                        .collect();
                    let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
                    e.step(Input::Actions(&acts), out).unwrap();
                    h.f32s(&obs);
                    h.f32s(&rew);
                    h.bools(&term);
                    h.bools(&trunc);
                    if autoreset == Autoreset::SameStep {
                        h.f32s(&fin);
                    }
                }
                for m in e.last_metrics() {
                    h.f64s(&m);
                }
                for row in e.scenario_rows() {
                    h.f64s(&row.values);
                }
            }
        }
    }
    for (suite_name, _) in rovtune_core::suite::BUILTIN_SUITES {
        let suite = Suite::builtin(suite_name).unwrap();
        let cfg = EngineConfig { threads: Some(1), ..Default::default() };
        let mut e = Engine::new(suite, n, cfg).unwrap();
        let mut obs = vec![0f32; n * OBS_DIM];
        let seeds: Vec<u64> = (0..n as u64).map(|i| 1000 + i).collect();
        e.reset(Some(&seeds), None, &mut obs).unwrap();
        let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
        e.run_gains(&gains).unwrap();
        for m in e.last_metrics() {
            h.f64s(&m);
        }
    }
    h.0
}

#[allow(dead_code)]
fn main() {
    println!("results hash {:016x}", results_hash());
}
