//! A small falsification sample of the loop certificate (docs/stability.md, "Falsification
//! benchmark"): 512 random gain vectors per family on seed 7 (neither a design seed nor a
//! held-out one), starts uniform in the certified start box. No certified case may oscillate
//! or diverge, the certificate must certify at least 300 cases and 20 % of the settling ones
//! (measured: 321, 21.7 %; the small-gain test alone from the start box certified 28, 1.9 %),
//! and the heading-loop certificate fails the false-safe check.
use rovtune_core::certify;
use rovtune_core::control::Controller;
use rovtune_core::falsification::{run, Confusion, Family};
use rovtune_core::loop_certificate::{loop_certified, Envelope, DEFAULT_START};
use rovtune_core::Vehicle;
use rayon::prelude::*;

#[test]
fn small_falsification_sample() {
    let v = Vehicle::builtin("remus100").unwrap();
    let (mut new, mut old) = (Confusion::default(), Confusion::default());
    for family in [Family::Line, Family::Circle] {
        for force in [false, true] {
            let cases = run(family, force, &DEFAULT_START, 512, 7, None).unwrap();
            let env = |u0: f64, kappa: f64| Envelope { paper_force: if force { 1.0 } else { 0.0 }, ..Envelope::point(0.1, u0, kappa) };
            // the certificates on every core (rayon's pool), in the cases' order
            let flags: Vec<bool> = cases.par_iter().map(|c| loop_certified(&v, &c.gains, Controller::Fuzzy, &env(c.u0, c.kappa))).collect();
            new.add(&Confusion::of_flags(&cases, &flags));
            old.add(&Confusion::of(&cases, |c| certify::certified(&v, c.u0, &c.gains, Controller::Fuzzy)));
        }
    }
    eprintln!("loop certificate, seed 7:\n{new}");
    assert_eq!(new.false_safe(), 0, "{new}");
    assert!(new.certified() >= 300 && new.coverage() >= 0.20, "{new}");
    assert!(old.false_safe_rate() > 0.05, "{old}");
}
