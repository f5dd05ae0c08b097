//! Allowed inputs never crash, hang or report garbage, core side:
//! memory checked before allocating, polled (interruptible) long calls that give the same
//! results as the plain ones, direct access to any episode of a stream, the RK4 step bound,
//! exploding states ending as `non_finite`, and suites that keep the vehicle they resolved.
#![allow(clippy::needless_range_loop)]

use rovtune_core::control::PAPER_GAINS;
use rovtune_core::engine::{bytes_needed, episode_out_bytes, try_vec, Autoreset, Input, Outputs, OBS_DIM};
use rovtune_core::{Engine, EngineConfig, Error, Suite};

fn gains(n: usize) -> Vec<f64> {
    (0..n).flat_map(|_| PAPER_GAINS).collect()
}

fn engine(suite: &str, n: usize, threads: usize, autoreset: Autoreset) -> Engine {
    let cfg = EngineConfig { threads: Some(threads), autoreset, ..Default::default() };
    let mut e = Engine::new(Suite::builtin(suite).unwrap(), n, cfg).unwrap();
    let seeds: Vec<u64> = (0..n as u64).map(|i| 40 + 3 * i).collect();
    let mut obs = vec![0f32; n * OBS_DIM];
    e.reset(Some(&seeds), None, &mut obs).unwrap();
    e
}

fn metric_bits(e: &Engine) -> Vec<u64> {
    e.last_metrics().iter().flat_map(|m| m.map(f64::to_bits)).collect()
}

#[test]
fn bytes_needed_counts_state_records_paths_and_buffers() {
    let s = Suite::builtin("train").unwrap();
    let one = bytes_needed(&s, 1);
    let per = Engine::state_bytes_per_env() + Engine::scenario_bytes_per_env() + s.max_pieces() * std::mem::size_of::<rovtune_core::path::Piece>();
    // a single env still takes a whole block of state and records
    assert!(one as usize >= per, "{one} < {per}");
    let big = bytes_needed(&s, 1 << 26);
    let lanes = 1u64 << 26;
    let expect = lanes * per as u64 + lanes * (2 * OBS_DIM as u64 * 4 + 4 + 2 + 9 * 8 + episode_out_bytes() as u64);
    assert_eq!(episode_out_bytes(), 3 + (13 + 14) * 8 + 16);
    assert_eq!(big, expect);
    // the documented maximum batch needs far more than this machine class has
    assert!(big > 64 << 30, "{big}");
}

#[test]
fn fallible_allocation_reports_memory_instead_of_aborting() {
    match try_vec(usize::MAX / 64, 0u64, "<test>") {
        Err(Error::Memory { needed, msg }) => {
            assert!(needed > 1 << 60);
            assert!(msg.contains("<test>") && msg.contains("bytes"), "{msg}");
        }
        other => panic!("expected a memory error, got {:?}", other.map(|v| v.len())),
    }
    assert_eq!(try_vec(3, 7u8, "<test>").unwrap(), vec![7, 7, 7]);
}

#[test]
fn run_gains_in_slices_and_groups_is_bit_identical_and_resumable() {
    let n = 200; // 13 blocks: several chunks
    let mut plain = engine("train", n, 1, Autoreset::Disabled);
    plain.run_gains(&gains(n)).unwrap();
    let mut sliced = engine("train", n, 2, Autoreset::Disabled);
    let mut polls = 0;
    assert!(sliced.run_gains_polled(&gains(n), 37, &mut || { polls += 1; false }, 1).unwrap());
    assert!(polls > 10, "{polls}");
    assert_eq!(metric_bits(&plain), metric_bits(&sliced));
    assert_eq!(plain.control_steps(), sliced.control_steps());
    // stopped after a few polls: every env at a period boundary, and a second call finishes
    // with the same results
    let mut stopped = engine("train", n, 1, Autoreset::Disabled);
    let mut k = 0;
    assert!(!stopped.run_gains_polled(&gains(n), 50, &mut || { k += 1; k > 5 }, 2).unwrap());
    assert!(stopped.status().iter().any(|s| !s.done));
    stopped.run_gains(&gains(n)).unwrap();
    assert_eq!(metric_bits(&plain), metric_bits(&stopped));
}

#[test]
fn step_in_groups_is_bit_identical_and_an_interrupted_step_needs_a_reset() {
    let n = 150;
    let run = |group: usize, stop_at: usize| {
        let mut e = engine("stress", n, 1, Autoreset::SameStep);
        let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
        let (mut rew, mut term, mut trunc) = (vec![0f32; n], vec![false; n], vec![false; n]);
        let g = gains(n);
        let mut all = Vec::new();
        for step in 0..30 {
            let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
            let mut polls = 0;
            let complete = e.step_polled(Input::Gains(&g), out, &mut || { polls += 1; step == stop_at }, group).unwrap();
            if !complete {
                return (all, Some(e));
            }
            all.extend(obs.iter().map(|v| v.to_bits()));
            all.extend(rew.iter().map(|v| v.to_bits()));
            all.extend(term.iter().chain(&trunc).map(|b| *b as u32));
        }
        (all, None)
    };
    let (a, _) = run(usize::MAX, usize::MAX);
    let (b, _) = run(1, usize::MAX);
    assert_eq!(a, b);
    let (_, stopped) = run(1, 3);
    let mut e = stopped.expect("the step was stopped");
    let (mut obs, mut fin) = (vec![0f32; n * OBS_DIM], vec![0f32; n * OBS_DIM]);
    let (mut rew, mut term, mut trunc) = (vec![0f32; n], vec![false; n], vec![false; n]);
    let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
    match e.step(Input::Gains(&gains(n)), out) {
        Err(Error::State(m)) => assert!(m.contains("interrupted") && m.contains("reset()"), "{m}"),
        other => panic!("expected a state error, got {other:?}"),
    }
    let seeds: Vec<u64> = (0..n as u64).collect();
    e.reset(Some(&seeds), None, &mut obs).unwrap();
    let out = Outputs { obs: &mut obs, reward: &mut rew, terminated: &mut term, truncated: &mut trunc, final_obs: &mut fin };
    e.step(Input::Gains(&gains(n)), out).unwrap();
}

#[test]
fn any_episode_index_is_drawn_directly_and_matches_stepping_through_the_stream() {
    let s = Suite::builtin("train").unwrap();
    let cfg = || EngineConfig { threads: Some(1), autoreset: Autoreset::Disabled, ..Default::default() };
    let mut obs = vec![0f32; OBS_DIM];
    let mut walked = Engine::new(s.clone(), 1, cfg()).unwrap();
    walked.reset(Some(&[77]), None, &mut obs).unwrap();
    for _ in 0..5 {
        walked.reset(None, None, &mut obs).unwrap();
    }
    let obs_walked = obs.clone();
    let mut direct = Engine::new(s.clone(), 1, cfg()).unwrap();
    direct.reset_episodes(&[77], &[5], None, &mut obs).unwrap();
    assert_eq!(obs, obs_walked);
    walked.run_gains(&PAPER_GAINS).unwrap();
    direct.run_gains(&PAPER_GAINS).unwrap();
    assert_eq!(metric_bits(&walked), metric_bits(&direct));
    assert_eq!(direct.scenario_rows().iter().map(|r| r.episode).collect::<Vec<_>>(), vec![5]);
    // a huge index costs the same as a small one
    direct.reset_episodes(&[77], &[1 << 63], None, &mut obs).unwrap();
    let rows = direct.trace_rows(0, &PAPER_GAINS, &mut || false).unwrap().unwrap();
    assert_eq!(rows.len(), s.samples() as usize);
    let (sc, _) = s.sample(77, u64::MAX);
    assert!(sc.path.length > 0.0);
}

#[test]
fn trace_rows_stop_when_polled() {
    let s = Suite::builtin("train").unwrap().with_overrides(&[("duration".into(), toml::Value::Float(20000.0))]).unwrap();
    let mut e = Engine::new(s, 1, EngineConfig { threads: Some(1), autoreset: Autoreset::Disabled, ..Default::default() }).unwrap();
    let mut obs = vec![0f32; OBS_DIM];
    e.reset(Some(&[1]), None, &mut obs).unwrap();
    let mut polls = 0;
    let r = e.trace_rows(0, &PAPER_GAINS, &mut || { polls += 1; true }).unwrap();
    assert!(r.is_none());
    assert_eq!(polls, 1);
}

#[test]
fn memory_does_not_depend_on_the_episode_count() {
    let s = Suite::builtin("train").unwrap();
    let big = s.with_overrides(&[("episodes".into(), toml::Value::Integer(1_000_000_000))]).unwrap();
    assert_eq!(big.episodes, 1_000_000_000);
    assert_eq!(bytes_needed(&big, 4096), bytes_needed(&s, 4096));
}
