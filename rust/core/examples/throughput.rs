//! Quick throughput probe (for profiling): `cargo run --release --example throughput -- N THREADS STEPS`
//! (`SUITE=stress`, `PERIODS=10` to change the suite and the periods per decision). Counts
//! the control periods simulated ([`Engine::control_steps`]), not `N x PERIODS x STEPS`.
//! `MODE=run`: batch evaluation instead (`run_gains` to the end of every episode, then a new
//! reset; STEPS is the number of episodes per env). `INPUT=actions`: decision steps with
//! random actions (a pool of 8 pre-drawn batches, as `rovtune bench`) instead of fixed gains.
use rovtune_core::control::PAPER_GAINS;
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::{Engine, EngineConfig, Suite};

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    let (n, threads, steps) = (args.first().copied().unwrap_or(4096), args.get(1).copied().unwrap_or(1), args.get(2).copied().unwrap_or(20));
    let suite = Suite::builtin(&std::env::var("SUITE").unwrap_or("train".into())).unwrap();
    let periods: u32 = std::env::var("PERIODS").ok().and_then(|p| p.parse().ok()).unwrap_or(50);
    let cfg = EngineConfig { threads: Some(threads), decision_periods: periods, autoreset: Autoreset::SameStep, ..Default::default() };
    let mut e = Engine::new(suite, n, cfg).unwrap();
    let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
    let mut rew = vec![0f32; n];
    let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
    let seeds: Vec<u64> = (0..n as u64).collect();
    e.reset(Some(&seeds), None, &mut obs).unwrap();
    let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
    let (t0, s0) = (std::time::Instant::now(), e.control_steps());
    let run = std::env::var("MODE").is_ok_and(|m| m == "run");
    let actions = std::env::var("INPUT").is_ok_and(|m| m == "actions");
    let d = e.act_dim();
    let pool: Vec<Vec<f64>> = (0..8u64)
        .map(|p| (0..(n * d) as u64).map(|j| (rovtune_core::suite::stream_seed(p, j) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0).collect())
        .collect();
    for k in 0..steps {
        if run {
            let seeds: Vec<u64> = (0..n as u64).map(|i| i + (k * n) as u64).collect();
            e.reset(Some(&seeds), None, &mut obs).unwrap();
            e.run_gains(&gains).unwrap();
        } else {
            let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
            let input = if actions { Input::Actions(&pool[k % pool.len()]) } else { Input::Gains(&gains) };
            e.step(input, out).unwrap();
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{:.3} M control steps/s ({} control steps; {} B state/env, {} B scenario record/env)",
        (e.control_steps() - s0) as f64 / dt / 1e6,
        e.control_steps() - s0,
        Engine::state_bytes_per_env(),
        Engine::scenario_bytes_per_env()
    );
}
