//! Soak benchmark: at least 1e9 control steps across a batch with random gains (inside the
//! tuning ranges, redrawn every decision step) and strong currents (the `stress` suite),
//! checking that no observation or reward is ever non-finite, and that resident memory stays
//! flat. `cargo run --release -p rovtune-core --example soak -- [STEPS] [N] [THREADS]` (`--help` explains each)
use clap::{value_parser, Arg, Command};
use rovtune_core::control::{ActionMode, NUM_GAINS};
use rovtune_core::engine::{Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::{Engine, EngineConfig, Suite};

fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok()))
        .unwrap_or(0)
}

/// A finite number of at least 1 (`1e9` is accepted).
fn at_least_one(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 1.0 => Ok(x),
        Ok(x) => Err(format!("expected a finite number of at least 1, got {x}")),
        Err(e) => Err(e.to_string()),
    }
}

fn main() {
    let m = Command::new("soak")
        .about("Soak benchmark: random gains redrawn every decision, strong currents (`stress`); fails if an observation or reward is ever non-finite, and reports resident memory after warm-up and at the end.")
        .arg(Arg::new("steps").value_name("STEPS").default_value("1e9").value_parser(at_least_one).help("control steps to simulate at least"))
        .arg(Arg::new("n").value_name("N").default_value("16384").value_parser(value_parser!(u64).range(1..)).help("environments"))
        .arg(Arg::new("threads").value_name("THREADS").default_value("2").value_parser(value_parser!(u64).range(1..)).help("engine threads"))
        .get_matches();
    let total = *m.get_one::<f64>("steps").expect("defaulted");
    let n = *m.get_one::<u64>("n").expect("defaulted") as usize;
    let threads = *m.get_one::<u64>("threads").expect("defaulted") as usize;
    let periods = 10u32;
    let suite = Suite::builtin("stress").unwrap();
    let cfg = EngineConfig { threads: Some(threads), decision_periods: periods, autoreset: Autoreset::SameStep, action_mode: ActionMode::Extended, ..Default::default() };
    let mut e = Engine::new(suite, n, cfg).unwrap();
    let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
    let mut rew = vec![0f32; n];
    let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
    let seeds: Vec<u64> = (0..n as u64).collect();
    e.reset(Some(&seeds), None, &mut obs).unwrap();
    let mut acts = vec![0.0; n * NUM_GAINS];
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let steps = (total / (n as f64 * periods as f64)).ceil() as u64;
    let (mut bad, mut episodes) = (0u64, 0u64);
    let t0 = std::time::Instant::now();
    let mut rss_start = 0;
    for k in 0..steps {
        for a in acts.iter_mut() {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            *a = (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
        }
        e.step(Input::Actions(&acts), Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin }).unwrap();
        bad += obs.iter().chain(rew.iter()).filter(|v| !v.is_finite()).count() as u64;
        episodes += term.iter().zip(&trunc).filter(|(a, b)| **a || **b).count() as u64;
        if k == steps / 10 {
            rss_start = rss_kib(); // after warm-up: paths and buffers allocated
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    let rss_end = rss_kib();
    let nominal = steps as f64 * n as f64 * periods as f64;
    let done = e.control_steps() as f64;
    println!("control steps: {done:.3e} simulated ({nominal:.3e} nominal) in {dt:.1} s = {:.2} M/s ({threads} threads, N = {n})", done / dt / 1e6);
    println!("episodes ended: {episodes}; non-finite observations or rewards: {bad}");
    println!("resident memory: {rss_start} KiB after warm-up, {rss_end} KiB at the end ({:+.2}%)", 100.0 * (rss_end as f64 / rss_start.max(1) as f64 - 1.0));
    assert_eq!(bad, 0);
}
