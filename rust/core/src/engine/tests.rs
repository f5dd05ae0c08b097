//! Tests that corrupt one env's state directly (the public API has no way to): a non-finite or
//! exploding vehicle ends its own episode as `non_finite` and leaves the others untouched.

use super::*;
use crate::kernel::{END_CORRIDOR, END_NON_FINITE};
use super::observe::{after_speed_step, certified_now};

/// An engine of `n` envs reset with `seeds`, and its output buffers.
struct Run(Engine, Vec<f32>, Vec<f32>, Vec<bool>, Vec<bool>, Vec<f32>);

impl Run {
    fn new(suite: Suite, n: usize, cfg: EngineConfig, seeds: &[u64]) -> Run {
        let mut r = Run(Engine::new(suite, n, cfg).unwrap(), vec![0.0; n * OBS_DIM], vec![0.0; n], vec![false; n], vec![false; n], vec![0.0; n * OBS_DIM]);
        r.0.reset(Some(seeds), None, &mut r.1).unwrap();
        r
    }
    fn step(&mut self, gains: &[Real]) {
        let Run(e, obs, reward, terminated, truncated, final_obs) = self;
        e.step(Input::Gains(gains), Outputs { obs, reward, terminated, truncated, final_obs }).unwrap();
    }
    /// Env `env`'s block and lane.
    fn lane(&mut self, env: usize) -> (&mut Block, usize) {
        (&mut self.0.blocks[env / W], env % W)
    }
}

fn paper(n: usize) -> Vec<Real> {
    (0..n).flat_map(|_| PAPER_GAINS).collect()
}

#[test]
fn non_finite_vehicle_is_isolated() {
    let suite = Suite::builtin("train").unwrap();
    let cfg = EngineConfig { threads: Some(2), autoreset: Autoreset::Disabled, ..Default::default() };
    let seeds: Vec<u64> = (0..20).collect();
    let mut a = Run::new(suite.clone(), 20, cfg.clone(), &seeds);
    let mut b = Run::new(suite, 20, cfg, &seeds);
    let gains = paper(20);
    b.step(&gains);
    a.step(&gains);
    let (blk, l) = b.lane(9);
    blk.u[l] = Real::INFINITY;
    for _ in 0..5 {
        a.step(&gains);
        b.step(&gains);
        assert!(b.1.iter().all(|v| v.is_finite()) && b.2.iter().all(|v| v.is_finite()));
    }
    assert!(b.3[9]);
    let reasons = b.0.visit(|_, blk, l, _| blk.end_reason[l]);
    assert_eq!(reasons[9], END_NON_FINITE);
    let diverged: Vec<Real> = b.0.last_metrics().iter().map(|m| m[10]).collect();
    assert_eq!(diverged[9], 1.0);
    for i in (0..20).filter(|i| *i != 9) {
        assert_eq!(a.1[i * OBS_DIM..(i + 1) * OBS_DIM], b.1[i * OBS_DIM..(i + 1) * OBS_DIM], "env {i} affected");
        assert!(!b.3[i]);
    }
}

#[test]
fn an_exploding_state_ends_as_non_finite_not_as_a_corridor_exit() {
    // a huge corridor: only the state check can end these episodes early
    let s = Suite::builtin("train").unwrap().with_overrides(&[("corridor".into(), toml::Value::Float(1e6))]).unwrap();
    let cfg = EngineConfig { threads: Some(1), autoreset: Autoreset::Disabled, ..Default::default() };
    let mut r = Run::new(s, 3, cfg, &[1, 2, 3]);
    let (b, l) = r.lane(1);
    b.v[l] = 150.0; // sway speed no vehicle reaches
    r.0.run_gains(&paper(3)).unwrap();
    let reasons = r.0.visit(|_, b, l, _| b.end_reason[l]);
    assert_eq!(reasons[1], END_NON_FINITE);
    assert_ne!(reasons[0], END_CORRIDOR);
    assert_ne!(reasons[0], END_NON_FINITE);
    let m = r.0.last_metrics();
    assert!(m[1].iter().all(|x| !x.is_infinite()));
}

#[test]
fn the_certificate_in_force_is_the_one_of_the_gains_speed_and_vehicle() {
    // the decision step certifies only gains that changed; a new episode (here of a vehicle
    // with the rudder reversed, for which the paper gains fail) certifies its gains again,
    // even when they are the same as before
    let suite = Suite::builtin("train").unwrap();
    let mut flipped = suite.clone();
    flipped.vehicle.rudder_sign = -flipped.vehicle.rudder_sign;
    assert!(!crate::certify::certified(&flipped.vehicle, 1.5, &PAPER_GAINS, Controller::Fuzzy));
    let cfg = EngineConfig { threads: Some(1), autoreset: Autoreset::SameStep, decision_periods: 50, ..Default::default() };
    let n = 20;
    let seeds: Vec<u64> = (0..n as u64).collect();
    let mut r = Run::new(suite, n, cfg, &seeds);
    r.0.set_suite(flipped).unwrap();
    let low_ki = paper(n);
    let mut high_ki = paper(n);
    for g in high_ki.chunks_mut(NUM_GAINS) {
        g[G_KI] *= 30.0;
    }
    let (mut flipped_lanes, mut verdicts) = (0, [0usize; 2]);
    for k in 0..160 {
        // the paper gains until the first episodes (of the original vehicle) have ended, then
        // the same gains for several decisions, others, and back
        r.step(if k >= 80 && (k / 7) % 3 == 2 { &high_ki } else { &low_ki });
        let t = r.0.ctx.t;
        let vehicles = r.0.vehicles.clone();
        let expected = r.0.visit(|_, b, l, sc| {
            let u = if after_speed_step(b, l, sc, t) { sc.consts.u_cmd_after } else { sc.consts.u_cmd };
            (crate::certify::certified(&vehicles[b.vehicle[l] as usize], u, &sc.gains, Controller::Fuzzy), certified_now(b, l, sc, t), b.vehicle[l])
        });
        for (i, (want, got, veh)) in expected.into_iter().enumerate() {
            assert_eq!(got, if want { 1.0 } else { 0.0 }, "decision {k}, env {i}");
            verdicts[want as usize] += 1;
            flipped_lanes += (veh != 0) as usize;
        }
    }
    assert!(flipped_lanes > 0 && verdicts[0] > 0 && verdicts[1] > 0, "{flipped_lanes} {verdicts:?}");
}
