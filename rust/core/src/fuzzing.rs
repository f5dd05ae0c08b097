//! Entry points shared by the fuzz targets (`rust/core/fuzz`) and the corpus-replay test
//! (`tests/fuzz_corpus.rs`): parse untrusted text and, when it is valid, simulate briefly,
//! asserting the invariants (no panic, finite observations and rewards).

use crate::control::PAPER_GAINS;
use crate::engine::{Autoreset, Input, Outputs, OBS_DIM};
use crate::{Engine, EngineConfig, Suite, Vehicle};

fn simulate(suite: Suite) {
    // keep fuzzing fast: short episodes, two envs
    let Ok(suite) = suite.with_overrides(&[("duration".into(), toml::Value::Float(2.0)), ("control_period".into(), toml::Value::Float(0.1))]) else {
        return;
    };
    let cfg = EngineConfig { threads: Some(1), autoreset: Autoreset::SameStep, decision_periods: 5, ..Default::default() };
    let mut e = Engine::new(suite, 2, cfg).expect("valid suite gives an engine");
    let mut obs = vec![0f32; 2 * OBS_DIM];
    let mut fin = vec![0f32; 2 * OBS_DIM];
    let mut rew = vec![0f32; 2];
    let (mut t, mut u) = (vec![false; 2], vec![false; 2]);
    e.reset(Some(&[1, 2]), None, &mut obs).expect("reset");
    let g: Vec<f64> = (0..2).flat_map(|_| PAPER_GAINS).collect();
    for _ in 0..6 {
        e.step(Input::Gains(&g), Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut t, truncated: &mut u, final_obs: &mut fin }).expect("step");
        assert!(obs.iter().chain(rew.iter()).all(|v| v.is_finite()), "non-finite output");
    }
}

/// Parse a vehicle file; if valid, run it in the paper suite.
pub fn vehicle_file(text: &str) {
    if let Ok(v) = Vehicle::from_toml(text, "<fuzz>") {
        let mut suite = Suite::builtin("paper").expect("builtin");
        suite.vehicle = v;
        simulate(suite);
    }
}

/// Parse a suite file; if valid, sample and simulate it.
pub fn suite_file(text: &str) {
    if let Ok(s) = Suite::from_toml(text, "<fuzz>", None) {
        let _ = s.sample(7, 0);
        simulate(s);
    }
}
