//! Falsification benchmark of the stability certificates (docs/stability.md): random extended
//! gain vectors on lines and circles, with and without the paper force; prints the confusion
//! matrix of the heading-loop certificate (`certify::certified`) and of the loop certificate
//! (`loop_certificate::loop_certified`), and certificates per second.
//!
//! `cargo run --release -p rovtune-core --example falsify -- [--n 8192] [--seed 2]
//!  [--region LATERAL SIGMA RUDDER] [--decay TAU] [--forced METRES]
//!  [--families line,line+force,circle,circle+force]`
use std::time::Instant;

use rovtune_core::certify;
use rovtune_core::control::{Controller, PAPER_GAINS};
use rovtune_core::falsification::{run, Case, Confusion, Family};
use rovtune_core::loop_certificate::{gain_box_verdict, loop_certified, loop_verdict, Envelope, Region, DEFAULT_DECAY_TIME, DEFAULT_FORCED_LATERAL, DEFAULT_REGION};
use rovtune_core::Vehicle;

fn main() -> Result<(), rovtune_core::Error> {
    let args: Vec<String> = std::env::args().collect();
    let mut n = 8192;
    let mut seed = 2u64;
    let mut region = DEFAULT_REGION;
    let mut decay = DEFAULT_DECAY_TIME;
    let mut forced = DEFAULT_FORCED_LATERAL;
    let mut families = "line,line+force,circle,circle+force".to_string();
    let mut i = 1;
    let num = |s: &str| -> f64 { s.parse().unwrap_or_else(|_| panic!("not a number: {s}")) };
    while i < args.len() {
        match args[i].as_str() {
            "--n" => {
                n = num(&args[i + 1]) as usize;
                i += 2;
            }
            "--seed" => {
                seed = num(&args[i + 1]) as u64;
                i += 2;
            }
            "--region" => {
                region = Region { lateral: num(&args[i + 1]), sigma: num(&args[i + 2]), rudder: num(&args[i + 3]) };
                i += 4;
            }
            "--decay" => {
                decay = num(&args[i + 1]);
                i += 2;
            }
            "--forced" => {
                forced = num(&args[i + 1]);
                i += 2;
            }
            "--families" => {
                families = args[i + 1].clone();
                i += 2;
            }
            other => panic!("unknown argument {other}"),
        }
    }
    let veh = Vehicle::builtin("remus100")?;
    let env_of = |c: &Case| Envelope { region, decay_time: decay, forced_lateral: forced, ..Envelope::point(0.1, c.u0, c.kappa) };
    println!("region: lateral {} m, sigma {} rad, rudder {} rad; n = {n} per family, seed {seed}", region.lateral, region.sigma, region.rudder);
    for u in [1.0, 1.5, 2.0] {
        for kappa in [0.0, 1.0 / 24.0] {
            let v = loop_verdict(&veh, &PAPER_GAINS, Controller::Fuzzy, &Envelope { region, decay_time: decay, forced_lateral: forced, ..Envelope::point(0.1, u, kappa) });
            println!("paper gains u0 = {u} kappa = {kappa:.4}: {v:?}");
        }
    }
    let mut all_old = Confusion::default();
    let mut all_new = Confusion::default();
    let mut n_cert = 0usize;
    let mut t_cert = 0.0f64;
    for fam in families.split(',') {
        let (family, force) = match fam {
            "line" => (Family::Line, false),
            "line+force" => (Family::Line, true),
            "circle" => (Family::Circle, false),
            "circle+force" => (Family::Circle, true),
            other => panic!("unknown family {other}"),
        };
        let t0 = Instant::now();
        let cases = run(family, force, n, seed, None)?;
        let t_sim = t0.elapsed().as_secs_f64();
        let old = Confusion::of(&cases, |c| certify::certified(&veh, c.u0, &c.gains, Controller::Fuzzy));
        let t1 = Instant::now();
        let new = Confusion::of(&cases, |c| loop_certified(&veh, &c.gains, Controller::Fuzzy, &env_of(c)));
        let dt = t1.elapsed().as_secs_f64();
        n_cert += cases.len();
        t_cert += dt;
        let bx = Confusion::of(&cases, |c| gain_box_verdict(&veh, &c.gains, Controller::Fuzzy, &env_of(c)).is_certified());
        println!("\n## {fam} (simulated in {t_sim:.1} s)\nheading-loop certificate:\n{old}\nloop certificate:\n{new}\ngain box:\n{bx}");
        for k in 0..2 {
            for o in 0..3 {
                all_old.counts[k][o] += old.counts[k][o];
                all_new.counts[k][o] += new.counts[k][o];
            }
        }
        if std::env::var("FALSIFY_TAIL").is_ok() {
            let lin = Envelope { region: Region { lateral: 1e-4, sigma: 1e-4, rudder: 1e-4 }, ..Envelope::point(0.1, 1.0, 0.0) };
            let mut h = [[0usize; 6]; 2];
            for c in &cases {
                let st = gain_box_verdict(&veh, &c.gains, Controller::Fuzzy, &Envelope { speed: [c.u0, c.u0], curvature: [c.kappa, c.kappa], ..lin }).is_certified();
                let b = if !c.tail_max.is_finite() { 5 } else { ((c.tail_max.max(1e-6).log10() + 4.0).floor().clamp(0.0, 4.0)) as usize };
                h[st as usize][b] += 1;
            }
            println!("tail max |l_n| histogram [<1e-3, <1e-2, <0.1, <1, >=1, inf]: locally unstable {:?}, locally stable {:?}", h[0], h[1]);
        }
        if std::env::var("FALSIFY_DUMP").is_ok() {
            for c in cases.iter().filter(|c| loop_certified(&veh, &c.gains, Controller::Fuzzy, &env_of(c)) && c.outcome != rovtune_core::falsification::Outcome::Settles) {
                println!("false-safe: {:?} u0 {:.3} kappa {:.4} tail {:.2} {:?}", c.gains, c.u0, c.kappa, c.tail_max, c.outcome);
            }
        }
    }
    println!("\n## all families\nheading-loop certificate:\n{all_old}\nloop certificate:\n{all_new}");
    println!("\nloop certificates per second (one core): {:.0}", n_cert as f64 / t_cert);
    Ok(())
}
