//! Integration tests of the batch engine: the paper scenario, determinism across thread
//! counts and batch sizes, fault isolation, snapshots, and controller identities.
#![allow(clippy::type_complexity, clippy::needless_range_loop)]

use rovtune_core::control::*;
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM, TRACE_NAMES};
use rovtune_core::kernel::{self, FuzzyGains, METRIC_NAMES};
use rovtune_core::{Engine, EngineConfig, Suite};

fn outputs(n: usize) -> (Vec<f32>, Vec<f32>, Vec<bool>, Vec<bool>, Vec<f32>) {
    (vec![0.0; n * OBS_DIM], vec![0.0; n], vec![false; n], vec![false; n], vec![0.0; n * OBS_DIM])
}

struct Run {
    engine: Engine,
    obs: Vec<f32>,
    rew: Vec<f32>,
    term: Vec<bool>,
    trunc: Vec<bool>,
    fin: Vec<f32>,
}

impl Run {
    fn new(suite: Suite, n: usize, cfg: EngineConfig, seeds: &[u64]) -> Run {
        let mut engine = Engine::new(suite, n, cfg).unwrap();
        let (mut obs, rew, term, trunc, fin) = outputs(n);
        engine.reset(Some(seeds), None, &mut obs).unwrap();
        Run { engine, obs, rew, term, trunc, fin }
    }
    fn step(&mut self, input: Input) {
        let out = Outputs { obs: &mut self.obs, reward: &mut self.rew, terminated: &mut self.term, truncated: &mut self.trunc, final_obs: &mut self.fin };
        self.engine.step(input, out).unwrap();
    }
}

/// A deterministic pseudo-random action in [-1, 1] for (seed, step, index).
fn action(seed: u64, step: u64, j: u64) -> f64 {
    let z = rovtune_core::suite::stream_seed(seed.wrapping_mul(31).wrapping_add(j), step);
    (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

fn paper_metrics(controller: Controller) -> Vec<f64> {
    let cfg = EngineConfig { threads: Some(1), controller, autoreset: Autoreset::Disabled, ..Default::default() };
    let mut r = Run::new(Suite::builtin("paper").unwrap(), 1, cfg, &[0]);
    r.engine.run_gains(&PAPER_GAINS).unwrap();
    r.engine.last_metrics()[0].to_vec()
}

#[test]
fn paper_scenario_fuzzy_beats_pid() {
    let pid = paper_metrics(Controller::Pid);
    let fuzzy = paper_metrics(Controller::Fuzzy);
    let iae = METRIC_NAMES.iter().position(|n| *n == "iae_cross_track").unwrap();
    assert!(fuzzy[iae] < pid[iae], "fuzzy {} vs pid {}", fuzzy[iae], pid[iae]);
    // 1000 samples of 0.1 s, converged, no divergence
    assert_eq!(fuzzy[METRIC_NAMES.iter().position(|n| *n == "duration").unwrap()], 100.0);
    assert_eq!(fuzzy[METRIC_NAMES.iter().position(|n| *n == "success").unwrap()], 1.0);
}

fn rollout(n: usize, threads: usize, base: u64, steps: u64) -> Vec<(Vec<u64>, Vec<u32>)> {
    let suite = Suite::builtin("train").unwrap();
    let cfg = EngineConfig { threads: Some(threads), autoreset: Autoreset::NextStep, decision_periods: 7, ..Default::default() };
    let seeds: Vec<u64> = (0..n as u64).map(|i| base + i).collect();
    let mut r = Run::new(suite, n, cfg, &seeds);
    let mut trace: Vec<(Vec<u64>, Vec<u32>)> = (0..n).map(|_| (Vec::new(), Vec::new())).collect();
    let mut acts = vec![0.0; n * 4];
    for k in 0..steps {
        for i in 0..n {
            for j in 0..4 {
                acts[i * 4 + j] = action(base + i as u64, k, j as u64);
            }
        }
        r.step(Input::Actions(&acts));
        for i in 0..n {
            trace[i].0.push(r.rew[i].to_bits() as u64);
            trace[i].1.extend(r.obs[i * OBS_DIM..(i + 1) * OBS_DIM].iter().map(|v| v.to_bits()));
        }
    }
    let states = r.engine.status().iter().map(|s| [s.x, s.y, s.psi, s.u, s.v, s.r, s.s].map(f64::to_bits)).collect::<Vec<_>>();
    for (i, s) in states.iter().enumerate() {
        trace[i].0.extend_from_slice(s);
    }
    trace
}

#[test]
fn identical_for_any_thread_count_and_batch_size() {
    // 120 decision steps of 7 periods: episodes of 1000 periods end and autoreset inside.
    let steps = 160;
    let big = rollout(4096, 2, 500, steps);
    let serial = rollout(4096, 1, 500, steps);
    assert!(big == serial, "thread count changed results");
    for n in [1usize, 7] {
        for off in [0usize, 3, 4095 - n] {
            let small = rollout(n, 2, 500 + off as u64, steps);
            for i in 0..n {
                assert!(small[i] == big[off + i], "batch size {n}, env {i} at offset {off} differs");
            }
        }
    }
}

#[test]
fn identical_for_every_instruction_set() {
    use rovtune_core::engine::{cap_isa, isa, Isa};
    let mut runs = Vec::new();
    for cap in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
        cap_isa(Some(cap));
        runs.push((isa(), rollout(37, 1, 77, 150)));
    }
    cap_isa(None);
    for (used, r) in &runs[1..] {
        assert!(*r == runs[0].1, "{used:?} differs from the portable build");
    }
}

#[test]
fn snapshot_round_trip_continues_identically() {
    let suite = Suite::builtin("train").unwrap();
    let cfg = EngineConfig { threads: Some(1), autoreset: Autoreset::SameStep, ..Default::default() };
    let seeds: Vec<u64> = (0..9).collect();
    let mut a = Run::new(suite.clone(), 9, cfg.clone(), &seeds);
    let acts = vec![0.25; 9 * 4];
    for _ in 0..30 {
        a.step(Input::Actions(&acts));
    }
    let snap = a.engine.snapshot().unwrap();
    let mut b = Run::new(suite, 9, cfg, &seeds);
    b.engine.restore(&snap).unwrap();
    for _ in 0..150 {
        a.step(Input::Actions(&acts));
        b.step(Input::Actions(&acts));
        assert_eq!(a.obs, b.obs);
        assert_eq!(a.rew, b.rew);
    }
}

#[test]
fn invalid_input_changes_nothing() {
    let suite = Suite::builtin("train").unwrap();
    let mut a = Run::new(suite, 3, EngineConfig { threads: Some(1), ..Default::default() }, &[1, 2, 3]);
    let before = a.engine.snapshot().unwrap();
    let mut acts = vec![0.0; 12];
    acts[5] = f64::NAN;
    let (mut o, mut r, mut t, mut u, mut f) = outputs(3);
    let err = a.engine.step(Input::Actions(&acts), Outputs { obs: &mut o, reward: &mut r, terminated: &mut t, truncated: &mut u, final_obs: &mut f }).unwrap_err();
    assert!(err.to_string().contains("env 1 action 1"), "{err}");
    let mut g: Vec<f64> = (0..3).flat_map(|_| PAPER_GAINS).collect();
    g[NUM_GAINS + G_GU] = -1.0;
    let err = a.engine.run_gains(&g).unwrap_err();
    assert!(err.to_string().contains("env 1: Gu"), "{err}");
    assert_eq!(before, a.engine.snapshot().unwrap());
}

#[test]
fn fuzzy_p_term_limits_and_slope() {
    let (k, lam, ge, gu, kp) = (5.0, 0.9, 10f64.to_radians(), 0.35, 2.0);
    let fg = FuzzyGains::new(k, lam, ge, gu, kp);
    let p_term = |e: f64, e_dot: f64| fg.p_term(e, e_dot);
    assert_eq!(p_term(0.0, 0.0), 0.0);
    assert!((p_term(50.0, 0.0) - kp * gu).abs() < 1e-12);
    assert!((p_term(-50.0, 0.0) + kp * gu).abs() < 1e-12);
    let h = 1e-7;
    let slope_e = (p_term(h, 0.0) - p_term(-h, 0.0)) / (2.0 * h);
    assert!((slope_e - kp * gu * k * lam / (2.0 * ge)).abs() < 1e-6, "{slope_e}");
    let slope_d = (p_term(0.0, h) - p_term(0.0, -h)) / (2.0 * h);
    assert!((slope_d - kp * gu * k * (1.0 - lam) / (2.0 * ge)).abs() < 1e-6);
    // odd and monotone
    for i in 0..100 {
        let e = i as f64 * 0.01;
        assert!((p_term(e, 0.0) + p_term(-e, 0.0)).abs() < 1e-15);
        assert!(p_term(e + 0.01, 0.0) > p_term(e, 0.0));
    }
}

#[test]
fn pid_is_fuzzy_with_linear_p_term() {
    // lambda = 1, tiny K and Gu = 2 Ge / K: the fuzzy P term is Kp e to first order, so the
    // two controllers follow the same trajectory.
    let mut g = PAPER_GAINS;
    g[G_K] = 1e-4;
    g[G_LAM] = 1.0;
    g[G_GU] = 2.0 * g[G_GE] / g[G_K];
    let run = |c: Controller| {
        let cfg = EngineConfig { threads: Some(1), controller: c, autoreset: Autoreset::Disabled, ..Default::default() };
        let mut r = Run::new(Suite::builtin("paper").unwrap(), 1, cfg, &[0]);
        let col = |name: &str| TRACE_NAMES.iter().position(|n| *n == name).unwrap();
        let (x, rudder) = (col("x"), col("rudder"));
        r.engine.trace_rows(0, &g, &mut || false).unwrap().unwrap().iter().map(|row| (row[x], row[rudder])).collect::<Vec<_>>()
    };
    let a = run(Controller::Pid);
    let b = run(Controller::Fuzzy);
    assert_eq!(a.len(), 1000);
    let worst = a.iter().zip(&b).map(|(p, q)| (p.0 - q.0).abs().max((p.1 - q.1).abs())).fold(0.0, f64::max);
    assert!(worst < 1e-5, "worst difference {worst}");
}

#[test]
fn current_process_statistics() {
    // Gauss-Markov speed around its mean: stationary mean V_mean, variance sigma^2 / (2 mu).
    let suite = Suite::builtin("train")
        .unwrap()
        .with_overrides(&[
            ("current.speed".into(), toml::Value::Float(0.4)),
            ("current.mu".into(), toml::Value::Float(0.05)),
            ("current.sigma_speed".into(), toml::Value::Float(0.02)),
            ("current.max_speed".into(), toml::Value::Float(5.0)),
            ("path.kinds".into(), toml::Value::Array(vec![toml::Value::String("line".into())])),
            ("start.lateral_offset".into(), toml::Value::Float(0.0)),
            ("start.heading_error_deg".into(), toml::Value::Float(0.0)),
        ])
        .unwrap();
    let n = 2000;
    let cfg = EngineConfig { threads: Some(2), autoreset: Autoreset::Disabled, decision_periods: 1000, ..Default::default() };
    let seeds: Vec<u64> = (0..n as u64).collect();
    let mut r = Run::new(suite, n, cfg, &seeds);
    let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
    r.step(Input::Gains(&gains));
    let v: Vec<f64> = r.engine.status().iter().map(|s| s.current_speed).collect();
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    // after 100 s (5 time constants) the variance is within 0.1% of stationary
    let expected = 0.02f64.powi(2) / (2.0 * 0.05) * (1.0 - (-2.0 * 0.05 * 100.0f64).exp());
    assert!((mean - 0.4).abs() < 4.0 * (expected / n as f64).sqrt() + 1e-3, "mean {mean}");
    assert!((var / expected - 1.0).abs() < 0.1, "var {var} vs {expected}");
    let _ = kernel::W;
}

#[test]
fn control_steps_count_simulated_periods() {
    // disabled autoreset: the count is the sum of the episodes' sample indices; 1000-sample
    // episodes end inside the 4th decision of 300 periods (its idle rest and the 5th step,
    // after the end, add nothing)
    let n = 37;
    let cfg = EngineConfig { threads: Some(2), decision_periods: 300, autoreset: Autoreset::Disabled, ..Default::default() };
    let seeds: Vec<u64> = (0..n as u64).collect();
    let mut r = Run::new(Suite::builtin("stress").unwrap(), n, cfg, &seeds);
    let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
    for _ in 0..5 {
        r.step(Input::Gains(&gains));
    }
    let ks: u64 = r.engine.status().iter().map(|s| s.samples).sum();
    assert_eq!(r.engine.control_steps(), ks);
    assert!(ks <= (n * 1000) as u64 && ks > (n * 500) as u64, "{ks}");
    // run_gains adds the rest of the episodes of a fresh reset
    let mut obs = vec![0.0; n * OBS_DIM];
    r.engine.reset(Some(&seeds), None, &mut obs).unwrap();
    r.engine.run_gains(&gains).unwrap();
    let ks2: u64 = r.engine.status().iter().map(|s| s.samples).sum();
    assert_eq!(r.engine.control_steps(), ks + ks2);
}
