//! Control steps per second of the batch engine (one control period of one vehicle, RK4
//! included), on the `train` suite with fixed paper gains, in two groups:
//! - `control_steps`: the RL interface, `step` with 50-period decisions (observations and
//!   rewards every decision; episodes autoreset in the step they end, so resets and path
//!   building are included), N = 1, 64, 4096, 65536 at 1 and 2 threads;
//! - `batch_eval`: the evaluation path, `reset` of every env then `run_gains` to the end of
//!   every episode, N = 4096 and 65536 at 1 and 2 threads.
//!
//! Only simulated periods count ([`Engine::control_steps`]): a calibration run measures them
//! per iteration (one episode's worth of `step` calls: at most `N x 50` per call, less when
//! an episode leaves the corridor and idles for the rest of its decision; printed, 1.0000 of
//! it on `train` at N = 4096), and criterion's element count is that. Also prints the bytes of state per environment.
//!
//! Before the criterion groups, `step_over_batch` times, in alternating rounds of one run,
//! batch evaluation (`reset` + `run_gains`) and the one-call step the vector environment makes
//! (`step_episodes_polled`: random actions, 10-period decisions, next-step autoreset, the
//! per-episode outputs written in the same call) on `train`, N = 4096, 2 threads, and prints
//! both throughputs and their ratio per round, the medians, the ratio's quartiles and its
//! target (>= 0.75). A round gives both the same work (one episode of every env: 100 calls of
//! 10 periods against `run_gains` to the end), and every other round times the step first, so
//! a drift of the machine's speed within a round favours neither; an untimed round first
//! warms both engines (their paths are allocated at the first reset). 15 rounds (3 with
//! `ROVTUNE_BENCH_QUICK`).
//! The Python `VectorEnv` over that step is measured by `rovtune bench`
//! (`vector_env_over_engine_step`, target >= 0.9).
//!
//! `cargo bench -p rovtune-core` (criterion); `ROVTUNE_BENCH_QUICK=1` for a short run.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rovtune_core::control::PAPER_GAINS;
use rovtune_core::engine::{Autoreset, EpisodeOut, Input, Outputs, NUM_SCENARIO, OBS_DIM};
use rovtune_core::kernel::NUM_METRICS;
use rovtune_core::{Engine, EngineConfig, Suite};

const PERIODS: u32 = 50;
/// Target of `engine.step` at 10-period decisions over batch evaluation.
const STEP_OVER_BATCH_TARGET: f64 = 0.75;

/// Control steps per second of `f` (which returns the control steps it simulated).
fn rate(mut f: impl FnMut() -> u64) -> f64 {
    let t0 = std::time::Instant::now();
    let steps = f();
    steps as f64 / t0.elapsed().as_secs_f64()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The first and third quartiles of `v` (nearest rank).
fn quartiles(v: &[f64]) -> (f64, f64) {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 4], v[(3 * v.len()) / 4])
}

/// Batch evaluation against 10-period decision steps with random actions, alternated in one
/// run (the machine's speed drifts between runs; the ratio within a round is what counts).
fn step_over_batch(quick: bool) {
    let (n, threads) = (4096usize, 2usize);
    let suite = Suite::builtin("train").unwrap();
    let seeds: Vec<u64> = (0..n as u64).collect();
    let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
    let mut obs = vec![0f32; n * OBS_DIM];
    let cfg = EngineConfig { threads: Some(threads), autoreset: Autoreset::Disabled, ..Default::default() };
    let mut batch = Engine::new(suite.clone(), n, cfg).unwrap();
    let cfg = EngineConfig { threads: Some(threads), decision_periods: 10, autoreset: Autoreset::NextStep, ..Default::default() };
    let mut step = Engine::new(suite, n, cfg).unwrap();
    step.reset(Some(&seeds), None, &mut obs).unwrap();
    let d = step.act_dim();
    let pool: Vec<Vec<f64>> = (0..8u64)
        .map(|p| (0..(n * d) as u64).map(|j| (rovtune_core::suite::stream_seed(p, j) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0).collect())
        .collect();
    let (mut fin, mut rew) = (vec![0f32; n * OBS_DIM], vec![0f32; n]);
    let mut step_obs = vec![0f32; n * OBS_DIM];
    let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
    let (mut ended, mut started, mut reason) = (vec![false; n], vec![false; n], vec![0u8; n]);
    let (mut metrics, mut scenario) = (vec![0.0; n * NUM_METRICS], vec![0.0; n * NUM_SCENARIO]);
    let (mut ep_seed, mut ep_index) = (vec![0u64; n], vec![0u64; n]);
    // one episode of every env (1000 periods on `train`) in decisions of 10 periods: the same
    // work as one batch round
    let calls = 100;
    let rounds = if quick { 3 } else { 15 };
    let (mut rb, mut rs, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    for round in 0..=rounds {
        let mut time_batch = || {
            rate(|| {
                let s0 = batch.control_steps();
                batch.reset(Some(&seeds), None, &mut obs).unwrap();
                batch.run_gains(&gains).unwrap();
                batch.control_steps() - s0
            })
        };
        let mut time_step = || {
            rate(|| {
                let s0 = step.control_steps();
                for k in 0..calls {
                    let out = Outputs { obs: &mut step_obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
                    let ep = EpisodeOut {
                        ended: &mut ended,
                        metrics: &mut metrics,
                        end_reason: &mut reason,
                        started: &mut started,
                        scenario: &mut scenario,
                        seed: &mut ep_seed,
                        episode: &mut ep_index,
                    };
                    step.step_episodes_polled(Input::Actions(&pool[k % pool.len()]), out, Some(ep), &mut || false, usize::MAX).unwrap();
                }
                step.control_steps() - s0
            })
        };
        let (b, s) = if round % 2 == 1 {
            let s = time_step();
            (time_batch(), s)
        } else {
            let b = time_batch();
            (b, time_step())
        };
        if round == 0 {
            println!("step_over_batch warm-up round (not counted): batch {:.2} M/s, step {:.2} M/s", b / 1e6, s / 1e6);
            continue;
        }
        println!("step_over_batch round {round}: batch {:.2} M/s, step {:.2} M/s, step/batch {:.3}", b / 1e6, s / 1e6, s / b);
        rb.push(b);
        rs.push(s);
        ratio.push(s / b);
    }
    let (q1, q3) = quartiles(&ratio);
    let r = median(ratio);
    println!(
        "step_over_batch (train, N {n}, {threads} threads, 10-period decisions, {rounds} rounds) medians: batch {:.2} M/s, step {:.2} M/s, step/batch {r:.3}, quartiles {q1:.3}-{q3:.3} (target >= {STEP_OVER_BATCH_TARGET}: {})",
        median(rb) / 1e6,
        median(rs) / 1e6,
        if r >= STEP_OVER_BATCH_TARGET { "met" } else { "not met" }
    );
}

fn bench(c: &mut Criterion) {
    println!(
        "state bytes per environment: {} (updated every period; plus a {} B scenario record read once per call, and the path)",
        Engine::state_bytes_per_env(),
        Engine::scenario_bytes_per_env()
    );
    let quick = std::env::var("ROVTUNE_BENCH_QUICK").is_ok();
    step_over_batch(quick);
    let mut g = c.benchmark_group("control_steps");
    if quick {
        g.sample_size(10).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    }
    for threads in [1usize, 2] {
        for n in [1usize, 64, 4096, 65536] {
            let suite = Suite::builtin("train").unwrap();
            let cfg = EngineConfig { threads: Some(threads), decision_periods: PERIODS, autoreset: Autoreset::SameStep, ..Default::default() };
            let mut e = Engine::new(suite, n, cfg).unwrap();
            let mut obs = vec![0f32; n * OBS_DIM];
            let mut fin = vec![0f32; n * OBS_DIM];
            let mut rew = vec![0f32; n];
            let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
            let seeds: Vec<u64> = (0..n as u64).collect();
            e.reset(Some(&seeds), None, &mut obs).unwrap();
            let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
            // calibration: simulated periods per call over one episode (21 calls)
            let (calls, s0) = (21, e.control_steps());
            for _ in 0..calls {
                let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
                e.step(Input::Gains(&gains), out).unwrap();
            }
            let per_call = (e.control_steps() - s0) / calls;
            println!("threads {threads} N {n}: {per_call} control steps per call ({:.4} of N x {PERIODS})", per_call as f64 / (n as f64 * PERIODS as f64));
            g.throughput(Throughput::Elements(per_call));
            g.bench_with_input(BenchmarkId::new(format!("threads{threads}"), n), &n, |b, _| {
                b.iter(|| {
                    let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
                    e.step(Input::Gains(&gains), out).unwrap();
                })
            });
        }
    }
    g.finish();
    let mut g = c.benchmark_group("batch_eval");
    g.sample_size(10);
    if quick {
        g.measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    }
    for threads in [1usize, 2] {
        for n in [4096usize, 65536] {
            let suite = Suite::builtin("train").unwrap();
            let cfg = EngineConfig { threads: Some(threads), autoreset: Autoreset::Disabled, ..Default::default() };
            let mut e = Engine::new(suite, n, cfg).unwrap();
            let mut obs = vec![0f32; n * OBS_DIM];
            let seeds: Vec<u64> = (0..n as u64).collect();
            let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
            let mut once = |e: &mut Engine| {
                e.reset(Some(&seeds), None, &mut obs).unwrap();
                e.run_gains(&gains).unwrap();
            };
            // the same seeds every iteration: the same episodes, so the same count each time
            let s0 = e.control_steps();
            once(&mut e);
            let per_iter = e.control_steps() - s0;
            println!("batch_eval threads {threads} N {n}: {per_iter} control steps per reset + run_gains");
            g.throughput(Throughput::Elements(per_iter));
            g.bench_with_input(BenchmarkId::new(format!("threads{threads}"), n), &n, |b, _| b.iter(|| once(&mut e)));
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
