//! Quick throughput probe (for profiling): `cargo run --release --example throughput -- N THREADS STEPS`
//! (`SUITE=stress`, `PERIODS=10` to change the suite and the periods per decision). Counts
//! the control periods simulated ([`Engine::control_steps`]), not `N x PERIODS x STEPS`.
//! `MODE=run`: batch evaluation instead (`run_gains` to the end of every episode, then a new
//! reset; STEPS is the number of episodes per env). `INPUT=actions`: decision steps with
//! random actions (a pool of 8 pre-drawn batches, as `rovtune bench`) instead of fixed gains.
//! Each variable is also an option (`--suite`, `--periods`, `--mode run`, `--input actions`;
//! `--help` explains them).
use clap::{value_parser, Arg, Command};
use rovtune_core::control::PAPER_GAINS;
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::{Engine, EngineConfig, Suite};

fn main() {
    let m = Command::new("throughput")
        .about("Quick throughput probe (for profiling): control steps per second of decision steps, or of batch evaluation with MODE=run.")
        .arg(Arg::new("n").value_name("N").default_value("4096").value_parser(value_parser!(u64).range(1..)).help("environments"))
        .arg(Arg::new("threads").value_name("THREADS").default_value("1").value_parser(value_parser!(u64).range(1..)).help("engine threads"))
        .arg(Arg::new("steps").value_name("STEPS").default_value("20").value_parser(value_parser!(u64)).help("decision steps (MODE=run: episodes per env)"))
        .arg(Arg::new("suite").long("suite").env("SUITE").default_value("train").help("built-in suite"))
        .arg(Arg::new("periods").long("periods").env("PERIODS").default_value("50").value_parser(value_parser!(u32).range(1..)).help("control periods per decision"))
        .arg(Arg::new("mode").long("mode").env("MODE").default_value("step").value_parser(["step", "run"]).help("step: decision steps; run: run_gains to the end of every episode, then a new reset"))
        .arg(Arg::new("input").long("input").env("INPUT").default_value("gains").value_parser(["gains", "actions"]).help("decision steps with the paper's gains, or with random actions (a pool of 8 pre-drawn batches, as `rovtune bench`)"))
        .get_matches();
    let n = *m.get_one::<u64>("n").expect("defaulted") as usize;
    let threads = *m.get_one::<u64>("threads").expect("defaulted") as usize;
    let steps = *m.get_one::<u64>("steps").expect("defaulted") as usize;
    let name = m.get_one::<String>("suite").expect("defaulted");
    let suite = Suite::builtin(name).unwrap_or_else(|e| {
        eprintln!("error: --suite: {e}");
        std::process::exit(2)
    });
    let periods = *m.get_one::<u32>("periods").expect("defaulted");
    let run = m.get_one::<String>("mode").expect("defaulted") == "run";
    let actions = m.get_one::<String>("input").expect("defaulted") == "actions";
    let cfg = EngineConfig { threads: Some(threads), decision_periods: periods, autoreset: Autoreset::SameStep, ..Default::default() };
    let mut e = Engine::new(suite, n, cfg).unwrap();
    let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
    let mut rew = vec![0f32; n];
    let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
    let seeds: Vec<u64> = (0..n as u64).collect();
    e.reset(Some(&seeds), None, &mut obs).unwrap();
    let gains: Vec<f64> = (0..n).flat_map(|_| PAPER_GAINS).collect();
    let (t0, s0) = (std::time::Instant::now(), e.control_steps());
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
