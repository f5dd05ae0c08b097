//! The loop certificate (docs/stability.md) against the engine: its linearised model predicts
//! what the engine does, known-bad gains are refused, and on a small falsification sample the
//! certified gains do not oscillate or diverge (while the heading-loop certificate's do).
use rovtune_core::certify;
use rovtune_core::control::*;
use rovtune_core::falsification::{run, Confusion, Family};
use rovtune_core::loop_certificate::{loop_certified, loop_verdict, Envelope, Region, Verdict};
use rovtune_core::Vehicle;

fn remus() -> Vehicle {
    Vehicle::builtin("remus100").unwrap()
}

/// The local test: a tiny region (the sectors shrink to the slopes at the path), no decay
/// requirement.
fn local(u0: f64, kappa: f64) -> Envelope {
    Envelope { region: Region { lateral: 1e-6, sigma: 1e-9, rudder: 1e-9 }, decay_time: f64::INFINITY, forced_lateral: f64::INFINITY, ..Envelope::point(0.1, u0, kappa) }
}

#[test]
fn paper_settings_verdicts() {
    // documented in docs/stability.md: the paper's loop is linearly unstable about a line at
    // 1.0 m/s (a small sustained oscillation, see the next test), stable at 1.5 and 2.0 m/s;
    // the regional certificate (approach from 2 m) refuses it at all three speeds
    let v = remus();
    assert!(matches!(loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &local(1.0, 0.0)), Verdict::NotSchur { .. }));
    for u in [1.5, 2.0] {
        assert!(loop_certified(&v, &PAPER_GAINS, Controller::Fuzzy, &local(u, 0.0)), "{u}");
        assert!(loop_certified(&v, &PAPER_GAINS, Controller::Fuzzy, &local(u, 1.0 / 24.0)), "{u}");
    }
    for u in [1.0, 1.5, 2.0] {
        assert!(!loop_certified(&v, &PAPER_GAINS, Controller::Fuzzy, &Envelope::point(0.1, u, 0.0)), "{u}");
    }
}

#[test]
fn linearised_loop_predicts_the_engine() {
    // paper gains on a straight line from 2 m: at 1.0 m/s (linearly unstable) a sustained
    // oscillation remains after 70 s; at 1.5 m/s (stable) the error has decayed
    use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
    use rovtune_core::{Engine, EngineConfig};
    let tail = |u: f64| -> f64 {
        let suite = rovtune_core::falsification::suite(Family::Line, false).unwrap().with_overrides(&[("speed.u_cmd".to_string(), toml::Value::Float(u))]).unwrap();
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

#[test]
fn bad_gains_and_bad_inputs_are_refused() {
    let v = remus();
    let mut g = PAPER_GAINS;
    g[G_KD] = 0.0;
    g[G_KI] = 4.0;
    assert!(!loop_certified(&v, &g, Controller::Fuzzy, &local(1.5, 0.0)));
    assert!(!loop_certified(&v, &g, Controller::Pid, &local(1.5, 0.0)));
    let mut g = PAPER_GAINS;
    g[G_GE] = f64::NAN;
    assert!(matches!(loop_verdict(&v, &g, Controller::Fuzzy, &local(1.5, 0.0)), Verdict::InvalidInput(_)));
    let bad = Envelope { speed: [2.0, 1.0], ..local(1.5, 0.0) };
    assert!(matches!(loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &bad), Verdict::InvalidInput(_)));
    // a turn tighter than the rudder can hold has no equilibrium
    assert!(matches!(loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &local(1.5, 1.0)), Verdict::NoEquilibrium { .. }));
}

#[test]
fn small_falsification_sample() {
    // 1024 random gain vectors per family (seed 7: neither the design seed 1 nor the held-out
    // seed 2). The loop certificate does NOT meet the 0.5 % false-safe target: about 1 % on the
    // full held-out set (docs/stability.md); this holds it to that measured level (4 % on the
    // small sample) and shows the heading-loop certificate fails the same check
    let v = remus();
    let mut cases = Vec::new();
    for family in [Family::Line, Family::Circle] {
        for force in [false, true] {
            cases.extend(run(family, force, 1024, 7, None).unwrap());
        }
    }
    let new = Confusion::of(&cases, |c| loop_certified(&v, &c.gains, Controller::Fuzzy, &Envelope::point(0.1, c.u0, c.kappa)));
    let old = Confusion::of(&cases, |c| certify::certified(&v, c.u0, &c.gains, Controller::Fuzzy));
    assert!(new.certified() >= 20, "{new}");
    assert!(new.false_safe_rate() <= 0.04, "{new}");
    assert!(new.coverage() >= 0.01, "{new}");
    assert!(old.false_safe_rate() > 0.10, "{old}");
}
