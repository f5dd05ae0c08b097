//! Falsification benchmark of the stability certificates (docs/stability.md): random extended
//! gain vectors on lines and circles, with and without the paper force, starts uniform in the
//! certified start box; prints the confusion matrix of the heading-loop certificate
//! (`certify::certified`) and of the loop certificate (`loop_certificate::loop_verdict`),
//! the settling cases the certificate's own model refutes (a simulated start of the box breaks
//! the bound: no certificate for that model can cover them), and loop certificates per second.
//!
//! `cargo run --release -p rovtune-core --example falsify -- [--n 8192] [--seed 2]
//!  [--start LATERAL HEADING] [--bound METRES] [--families line,line+force,circle,circle+force]
//!  [--refute-grid N] [--quadratic] [--threads 1]` (`--help` explains each).
//!
//! `--threads N` computes the loop certificates of `N` cases at once (rayon; the verdicts are
//! those of one thread, case by case, and are printed in the same order); the rate printed
//! is then per wall-clock second over `N` threads.
//!
//! `--refute-grid N` also counts the settling cases the model refutes from an `N x N` grid of
//! starts over the box (`search::refuted_on_grid`): the refutation's five starts give a lower
//! bound of that count, the grid a tighter one, and one minus its share of the settling cases
//! bounds the coverage any sound certificate of this model can reach.
//!
//! `--quadratic` also counts the settling cases the model refutes with the plant's quadratic
//! damping added (`search::refuted_with_quadratic_damping`, a diagnostic: the proof does not
//! contain it), to show how far a proof that did could go.
//!
//! Per family it also prints the verdicts of the settling cases by kind, split by whether the
//! loop linearised at the path (every channel at its slope at 0) is Schur.
//!
//! `FALSIFY_DUMP=1` lists the false-safe cases, `FALSIFY_TAIL=1` prints a histogram of the
//! tail peaks split by local linear stability.
use std::time::Instant;

use clap::{value_parser, Arg, ArgAction, Command};
use rayon::prelude::*;

use rovtune_core::certify;
use rovtune_core::control::{Controller, PAPER_GAINS};
use rovtune_core::falsification::{run, Case, Confusion, Family, Outcome};
use rovtune_core::loop_certificate::search::{refuted_on_grid, refuted_with_quadratic_damping, shapes};
use rovtune_core::loop_certificate::{loop_model, loop_verdict, spectral_radius, transform, Envelope, StartRegion, Verdict, DEFAULT_SETTLE_BOUND, DEFAULT_START};
use rovtune_core::Vehicle;

/// Whether the loop linearised at the path (every channel at its slope at 0) is Schur.
fn locally_stable(veh: &Vehicle, c: &Case) -> bool {
    let Some(m) = loop_model(veh, &c.gains, Controller::Fuzzy, 0.1, c.u0, c.kappa) else { return false };
    let k = shapes(veh, &c.gains, Controller::Fuzzy, m.d0).map(|s| s.slope0());
    transform(&m.a, &m.b, &m.c, &m.d, &k).and_then(|(a1, ..)| spectral_radius(&a1)).is_some_and(|r| r < 1.0)
}

/// A finite number above 0 (the start box's half-widths, the settling bound).
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        Ok(x) => Err(format!("expected a finite number above 0, got {x}")),
        Err(e) => Err(e.to_string()),
    }
}

/// The command line (`--help` prints it).
fn command() -> Command {
    let number = |name: &'static str, default: &'static str, help: &'static str| Arg::new(name).long(name).value_name("N").default_value(default).help(help);
    Command::new("falsify")
        .about("Falsification benchmark of the stability certificates (docs/stability.md, \"Falsification benchmark\"): random extended gain vectors on lines and circles, with and without the paper force, starts in the certified start box; prints the confusion matrices, the verdicts of the settling cases and loop certificates per second.")
        .arg(number("n", "8192", "cases per family").value_parser(value_parser!(u64).range(1..)))
        .arg(number("seed", "2", "stream of the gains and scenarios (design seeds 1 and 7; held-out results in docs/stability.md)").value_parser(value_parser!(u64)))
        .arg(Arg::new("start").long("start").num_args(2).value_names(["LATERAL", "HEADING"]).allow_negative_numbers(true).value_parser(positive).help("half-widths of the start box (m, rad) [default: the certified box]"))
        .arg(Arg::new("bound").long("bound").value_name("METRES").allow_negative_numbers(true).value_parser(positive).help("settling bound of the certificate [default: 0.5]"))
        .arg(Arg::new("families").long("families").value_name("LIST").default_value("line,line+force,circle,circle+force").value_delimiter(',').value_parser(["line", "line+force", "circle", "circle+force"]).help("comma-separated families"))
        .arg(number("refute-grid", "0", "also count the settling cases the model refutes from an N x N grid of starts (0: off)").value_parser(value_parser!(usize)))
        .arg(Arg::new("quadratic").long("quadratic").action(ArgAction::SetTrue).help("also count the settling cases the model refutes with the plant's quadratic damping added"))
        .arg(number("threads", "1", "certificates computed at once (the verdicts do not depend on it)").value_parser(value_parser!(u64).range(1..)))
        .after_help("FALSIFY_DUMP=1 lists the false-safe cases, FALSIFY_TAIL=1 prints a histogram of the tail peaks split by local linear stability.")
}

fn main() -> Result<(), rovtune_core::Error> {
    let m = command().get_matches();
    let n = *m.get_one::<u64>("n").expect("defaulted") as usize;
    let seed = *m.get_one::<u64>("seed").expect("defaulted");
    let start = m.get_many::<f64>("start").map_or(DEFAULT_START, |mut v| StartRegion { lateral: *v.next().expect("two values"), heading: *v.next().expect("two values") });
    let bound = m.get_one::<f64>("bound").copied().unwrap_or(DEFAULT_SETTLE_BOUND);
    let families: Vec<String> = m.get_many::<String>("families").expect("defaulted").cloned().collect();
    let grid = *m.get_one::<usize>("refute-grid").expect("defaulted");
    let quadratic = m.get_flag("quadratic");
    let threads = *m.get_one::<u64>("threads").expect("defaulted") as usize;
    let veh = Vehicle::builtin("remus100")?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| rovtune_core::Error::State(format!("cannot start the thread pool: {e}")))?;
    let env_of = |u0: f64, kappa: f64, force: bool| Envelope { start, settle_bound: bound, paper_force: if force { 1.0 } else { 0.0 }, ..Envelope::point(0.1, u0, kappa) };
    println!("start box: lateral {} m, heading {} rad; settle bound {bound} m; n = {n} per family, seed {seed}", start.lateral, start.heading);
    for u in [1.0, 1.5, 2.0] {
        for kappa in [0.0, 1.0 / 24.0] {
            println!("paper gains u0 = {u} kappa = {kappa:.4}: {:?}", loop_verdict(&veh, &PAPER_GAINS, Controller::Fuzzy, &env_of(u, kappa, true)));
        }
    }
    let (mut all_old, mut all_new) = (Confusion::default(), Confusion::default());
    let (mut n_cert, mut t_cert, mut n_refuted, mut n_settles, mut n_grid, mut n_quad) = (0usize, 0.0f64, 0usize, 0usize, 0usize, 0usize);
    for fam in &families {
        let (family, force) = match fam.as_str() {
            "line" => (Family::Line, false),
            "line+force" => (Family::Line, true),
            "circle" => (Family::Circle, false),
            "circle+force" => (Family::Circle, true),
            _ => unreachable!("checked by the parser"),
        };
        let t0 = Instant::now();
        let cases = run(family, force, &start, n, seed, None)?;
        let t_sim = t0.elapsed().as_secs_f64();
        let old = Confusion::of(&cases, |c| certify::certified(&veh, c.u0, &c.gains, Controller::Fuzzy));
        let t1 = Instant::now();
        let verdicts: Vec<Verdict> = pool.install(|| cases.par_iter().map(|c| loop_verdict(&veh, &c.gains, Controller::Fuzzy, &env_of(c.u0, c.kappa, force))).collect());
        t_cert += t1.elapsed().as_secs_f64();
        let flags: Vec<bool> = verdicts.iter().map(Verdict::is_certified).collect();
        let settling: Vec<(&Case, &Verdict)> = cases.iter().zip(&verdicts).filter(|(c, _)| c.outcome == Outcome::Settles).collect();
        let refuted = settling.iter().filter(|(_, v)| matches!(v, Verdict::Refuted { .. })).count();
        // why the settling cases are not certified, split by local linear stability
        let mut why = std::collections::BTreeMap::<String, usize>::new();
        for (c, v) in &settling {
            let kind = v.kind();
            let local = if locally_stable(&veh, c) { "locally stable" } else { "locally unstable" };
            *why.entry(format!("{kind} ({local})")).or_default() += 1;
        }
        let settles = settling.len();
        n_refuted += refuted;
        n_settles += settles;
        n_cert += cases.len();
        let new = Confusion::of_flags(&cases, &flags);
        println!("\n## {fam} (simulated in {t_sim:.1} s)\nheading-loop certificate:\n{old}\nloop certificate:\n{new}\nsettling cases refuted by the model: {refuted}/{settles}\nverdicts of the settling cases: {why:?}");
        if grid > 0 {
            let on_grid = settling.iter().filter(|(c, _)| refuted_on_grid(&veh, &c.gains, Controller::Fuzzy, &env_of(c.u0, c.kappa, force), c.u0, c.kappa.abs(), grid)).count();
            n_grid += on_grid;
            println!("settling cases refuted by the model on a {grid} x {grid} grid of starts: {on_grid}/{settles} (coverage of a sound certificate of this model at most {:.1} %)", 100.0 * (1.0 - on_grid as f64 / settles.max(1) as f64));
        }
        if quadratic {
            let q = settling.iter().filter(|(c, _)| refuted_with_quadratic_damping(&veh, &c.gains, Controller::Fuzzy, &env_of(c.u0, c.kappa, force), c.u0, c.kappa)).count();
            n_quad += q;
            println!("settling cases refuted by the model with the quadratic damping added: {q}/{settles} (without it: {refuted})");
        }
        all_old.add(&old);
        all_new.add(&new);
        if std::env::var("FALSIFY_TAIL").is_ok() {
            let mut h = [[0usize; 6]; 2];
            for c in &cases {
                let b = if !c.tail_max.is_finite() { 5 } else { ((c.tail_max.max(1e-6).log10() + 4.0).floor().clamp(0.0, 4.0)) as usize };
                h[locally_stable(&veh, c) as usize][b] += 1;
            }
            println!("tail max |l_n| histogram [<1e-3, <1e-2, <0.1, <1, >=1, inf]: locally unstable {:?}, locally stable {:?}", h[0], h[1]);
        }
        if std::env::var("FALSIFY_DUMP").is_ok() {
            for (c, _) in cases.iter().zip(&flags).filter(|(c, f)| **f && c.outcome != Outcome::Settles) {
                println!("false-safe: {:?} u0 {:.3} kappa {:.4} tail {:.2} {:?}", c.gains, c.u0, c.kappa, c.tail_max, c.outcome);
            }
        }
    }
    println!("\n## all families\nheading-loop certificate:\n{all_old}\nloop certificate:\n{all_new}");
    println!("settling cases refuted by the model: {n_refuted}/{n_settles}");
    if grid > 0 {
        println!("on the {grid} x {grid} grid: {n_grid}/{n_settles} (coverage at most {:.1} %)", 100.0 * (1.0 - n_grid as f64 / n_settles.max(1) as f64));
    }
    if quadratic {
        println!("with the quadratic damping added: {n_quad}/{n_settles}");
    }
    let on = if threads == 1 { "one core".to_string() } else { format!("{threads} threads, wall clock") };
    println!("\nloop certificates per second ({on}): {:.0}", n_cert as f64 / t_cert);
    Ok(())
}
