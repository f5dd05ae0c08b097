//! The loop certificate (docs/stability.md) against the engine: its linearised model predicts
//! what the engine does about the path, and the paper's gains' verdicts are as documented.
use rovtune_core::control::*;
use rovtune_core::falsification::Family;
use rovtune_core::loop_certificate::{loop_model, spectral_radius, transform, DEFAULT_START};
use rovtune_core::Vehicle;

/// Spectral radius of the loop linearised at the path (every channel at its slope at 0).
fn local_radius(u0: f64) -> f64 {
    let v = Vehicle::builtin("remus100").unwrap();
    let m = loop_model(&v, &PAPER_GAINS, Controller::Fuzzy, 0.1, u0, 0.0).unwrap();
    let k = rovtune_core::loop_certificate::search::shapes(&v, &PAPER_GAINS, Controller::Fuzzy, m.d0).map(|s| s.slope0());
    spectral_radius(&transform(&m.a, &m.b, &m.c, &m.d, &k).unwrap().0).unwrap()
}

#[test]
fn linearised_loop_predicts_the_engine() {
    // paper gains on a straight line from the start box's corner, no force: at 1.0 m/s the
    // loop linearised at the path is unstable (a small sustained oscillation remains after
    // 70 s), at 1.5 m/s it is stable (the error has decayed)
    use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
    use rovtune_core::{Engine, EngineConfig};
    assert!(local_radius(1.0) > 1.0 && local_radius(1.5) < 1.0);
    let tail = |u: f64| -> f64 {
        let ov = |k: &str, x: f64| (k.to_string(), toml::Value::Float(x));
        let suite = rovtune_core::falsification::suite(Family::Line, false, &DEFAULT_START)
            .unwrap()
            .with_overrides(&[ov("speed.u_cmd", u), ov("start.lateral_offset", DEFAULT_START.lateral), ov("start.heading_error_deg", 0.0)])
            .unwrap();
        let cfg = EngineConfig { threads: Some(1), decision_periods: 1, autoreset: Autoreset::Disabled, action_mode: ActionMode::Extended, ..Default::default() };
        let mut e = Engine::new(suite, 1, cfg).unwrap();
        let mut obs = vec![0f32; OBS_DIM];
        e.reset(Some(&[0]), None, &mut obs).unwrap();
        let (mut r, mut te, mut tr, mut fo) = (vec![0f32; 1], vec![false; 1], vec![false; 1], vec![0f32; OBS_DIM]);
        let mut m: f64 = 0.0;
        for k in 0..1000 {
            e.step(Input::Gains(&PAPER_GAINS), Outputs { obs: &mut obs, reward: &mut r, terminated: &mut te, truncated: &mut tr, final_obs: &mut fo }).unwrap();
            if k >= 700 {
                m = m.max(e.current_samples()[0][1].abs());
            }
        }
        m
    };
    let (t10, t15) = (tail(1.0), tail(1.5));
    assert!(t10 > 3e-3, "1.0 m/s: {t10}");
    assert!(t15 < 1e-3, "1.5 m/s: {t15}");
}
