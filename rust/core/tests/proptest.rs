//! Property tests: random valid configurations (suite ranges, vehicles, gains at and inside
//! their limits, actions) never panic and never produce a non-finite observation or reward;
//! metrics are finite except `converge_time`, which is NaN exactly when the vehicle never
//! converged.

use proptest::prelude::*;
use rovtune_core::control::*;
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::kernel::METRIC_NAMES;
use rovtune_core::{Engine, EngineConfig, Suite};

/// Bounds of the generated configurations.
const MAX_ENVS: usize = 11;
const MAX_STEPS: usize = 25;
const KINDS: [&str; 5] = ["circle", "line", "lawnmower", "sinusoid", "spline"];

fn suite_strategy() -> impl Strategy<Value = Suite> {
    (
        (0usize..5, 1.0f64..60.0, 0.2f64..3.0, 0.0f64..1.5, -180.0f64..180.0),
        (-30.0f64..30.0, -170.0f64..170.0, 0.0f64..3.0, 0.0f64..5.0, 1u32..5),
        (any::<bool>(), 0usize..2, 0.0f64..0.2, 0.0f64..0.2),
    )
        .prop_map(|((kind, size, u, cur, dir), (lat, head, pf, rf, sub), (paper, veh, sig_v, sig_d))| {
            let f = toml::Value::Float;
            Suite::builtin("train")
                .unwrap()
                .with_overrides(&[
                    ("path.kinds".into(), toml::Value::Array(vec![toml::Value::String(KINDS[kind].into())])),
                    ("path.size".into(), f(size)),
                    ("speed.u_cmd".into(), f(u)),
                    ("speed.u_cmd_after".into(), f((u * 1.3).min(20.0))),
                    ("speed.step_probability".into(), f(0.5)),
                    ("speed.step_time".into(), toml::Value::Array(vec![f(1.0), f(5.0)])),
                    ("current.speed".into(), f(cur)),
                    ("current.max_speed".into(), f(cur + 0.5)),
                    ("current.direction_deg".into(), f(dir)),
                    ("current.sigma_speed".into(), f(sig_v)),
                    ("current.sigma_direction".into(), f(sig_d)),
                    ("start.lateral_offset".into(), f(lat)),
                    ("start.heading_error_deg".into(), f(head)),
                    ("disturbance.paper_force".into(), f(pf)),
                    ("disturbance.random_force".into(), f(rf)),
                    ("substeps".into(), toml::Value::Integer(sub as i64)),
                    ("paper_mode".into(), toml::Value::Boolean(paper)),
                    ("vehicle".into(), toml::Value::String(["remus100", "bluerov2_heavy"][veh].into())),
                    ("duration".into(), f(20.0)),
                ])
                .unwrap()
        })
}

fn gains_strategy() -> impl Strategy<Value = [f64; NUM_GAINS]> {
    // anywhere in the valid domain, including its edges and far beyond the tuning ranges
    let pos = prop_oneof![Just(1e-6), Just(1e3), 1e-3f64..50.0];
    (pos.clone(), 0.0f64..=1.0, pos.clone(), pos.clone(), 0.0f64..20.0, 0.0f64..20.0, 0.0f64..20.0, 0.0f64..3.0, 0.0f64..=std::f64::consts::PI)
        .prop_map(|(k, l, ge, gu, kp, ki, kd, kn, pl)| [k, l, ge, gu, kp, ki, kd, kn, pl])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

    #[test]
    fn never_panics_never_nan(
        suite in suite_strategy(),
        n in 1usize..=MAX_ENVS,
        gains in gains_strategy(),
        acts in prop::collection::vec(-1.5f64..1.5, 9),
        mode in 0usize..3,
        pid in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let action_mode = [ActionMode::Absolute, ActionMode::Residual, ActionMode::Extended][mode];
        let cfg = EngineConfig {
            threads: Some(1 + (seed % 2) as usize),
            action_mode,
            controller: if pid { Controller::Pid } else { Controller::Fuzzy },
            autoreset: Autoreset::SameStep,
            decision_periods: 7,
            ..Default::default()
        };
        let mut e = Engine::new(suite, n, cfg).unwrap();
        let mut obs = vec![0f32; n * OBS_DIM];
        let mut fin = vec![0f32; n * OBS_DIM];
        let mut rew = vec![0f32; n];
        let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
        let seeds: Vec<u64> = (0..n as u64).map(|i| seed.wrapping_add(i)).collect();
        e.reset(Some(&seeds), None, &mut obs).unwrap();
        let d = e.act_dim();
        let a: Vec<f64> = (0..n).flat_map(|_| acts[..d].to_vec()).collect();
        let g: Vec<f64> = (0..n).flat_map(|_| gains).collect();
        for step in 0..MAX_STEPS {
            let input = if step % 2 == 0 { Input::Actions(&a) } else { Input::Gains(&g) };
            let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
            e.step(input, out).unwrap();
            prop_assert!(obs.iter().all(|v| v.is_finite()), "non-finite observation");
            prop_assert!(fin.iter().all(|v| v.is_finite()), "non-finite final observation");
            prop_assert!(rew.iter().all(|v| v.is_finite()), "non-finite reward");
        }
        for m in e.running_metrics() {
            for (name, v) in METRIC_NAMES.iter().zip(m) {
                prop_assert!(v.is_finite() || *name == "converge_time", "{} = {}", name, v);
            }
        }
    }
}
