//! Unit tests of the loop certificate: refusals, the bound against a direct simulation of the
//! discrete Lur'e system it is about.
use super::plant::{NW, X_DTHETA, X_EPREV, X_LN};
use super::*;

fn remus() -> Vehicle {
    Vehicle::builtin("remus100").unwrap()
}

#[test]
fn known_unstable_gains_are_refused() {
    let v = remus();
    let mut g = PAPER_GAINS;
    g[G_KD] = 0.0;
    g[G_KI] = 4.0;
    for u in [1.0, 1.5, 2.0] {
        let env = Envelope { paper_force: 0.0, ..Envelope::point(0.1, u, 0.0) };
        assert!(!loop_certified(&v, &g, Controller::Fuzzy, &env), "{u}");
        assert!(!loop_certified(&v, &g, Controller::Pid, &env), "{u}");
    }
    let mut g = PAPER_GAINS;
    g[G_GE] = f64::NAN;
    assert!(matches!(loop_verdict(&v, &g, Controller::Fuzzy, &Envelope::point(0.1, 1.5, 0.0)), Verdict::InvalidInput(_)));
    let bad = Envelope { speed: [2.0, 1.0], ..Envelope::point(0.1, 1.5, 0.0) };
    assert!(matches!(loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &bad), Verdict::InvalidInput(_)));
    // a turn tighter than the rudder can hold has no equilibrium
    assert!(matches!(loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &Envelope::point(0.1, 1.5, 1.0)), Verdict::NoEquilibrium { .. }));
}

/// The largest `|l_n|` from `settle` s on of the discrete Lur'e system itself (linearised
/// plant, the true channel nonlinearities, the paper's force) from a corner of the start box.
fn simulate(v: &Vehicle, g: &[Real; NUM_GAINS], u0: Real, env: &Envelope, corner: [Real; 2]) -> (Real, Real) {
    let m = loop_model(v, g, Controller::Fuzzy, env.control_period, u0, 0.0).unwrap();
    let phi1 = |y: Real| g[G_PSIL] * (g[G_KN] * y / 2.0).tanh();
    let phi2 = |y: Real| g[G_KP] * g[G_GU] * (g[G_K] * y / (2.0 * g[G_GE])).tanh();
    let dmax = v.yaw_input_limit;
    let mut x = nalgebra::SVector::<Real, 7>::zeros();
    x[X_LN] = corner[0] * env.start.lateral;
    x[X_DTHETA] = corner[1] * env.start.heading;
    x[X_EPREV] = -phi1(x[X_LN]) - x[X_DTHETA];
    let (mut peak, mut tail) = (0.0 as Real, 0.0 as Real);
    let steps = (100.0 / env.control_period) as usize;
    for k in 0..steps {
        let t = k as Real * env.control_period;
        let cx = m.c * x;
        let mut w = [0.0; NW];
        w[0] = -phi1(cx[0]);
        w[1] = -phi2(cx[1] + m.d[(1, 0)] * w[0]);
        w[2] = -(cx[2] + m.d[(2, 0)] * w[0] + m.d[(2, 1)] * w[1]).clamp(-dmax, dmax);
        let f = nalgebra::Vector2::new(3.0 * (0.1 * t + 1.0).sin(), (0.15 * t).sin()) * env.paper_force;
        peak = peak.max(x[X_LN].abs());
        if t >= env.settle_time {
            tail = tail.max(x[X_LN].abs());
        }
        x = m.a * x + m.b * nalgebra::Vector3::from(w) + m.e * f;
    }
    (peak, tail)
}

#[test]
fn settling_bound_holds_in_a_direct_simulation() {
    // the first of a fixed set of random gains that is certified at 1.5 m/s on a line with a quarter of the paper's force; with a
    // settling bound that cannot be met the verdict reports the best bound proven, and the
    // simulated Lur'e system from every corner of the start box stays below it
    let v = remus();
    let env = Envelope { paper_force: 0.25, ..Envelope::point(0.1, 1.5, 0.0) };
    let gains = crate::falsification::random_gains(2000, 11);
    let g = gains.iter().find(|g| loop_certified(&v, g, Controller::Fuzzy, &env)).expect("some certified gains");
    let tight = Envelope { settle_bound: 1e-12, ..env };
    let Verdict::NotSettled { bound, .. } = loop_verdict(&v, g, Controller::Fuzzy, &tight) else { panic!("expected a bound") };
    assert!(bound > 0.0 && bound <= env.settle_bound, "{bound}");
    let mut worst: Real = 0.0;
    for corner in [[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]] {
        let (peak, tail) = simulate(&v, g, 1.5, &env, corner);
        assert!(peak <= 1e3 && tail <= bound, "{g:?} {corner:?}: tail {tail} > bound {bound}");
        worst = worst.max(tail);
    }
    // the bound is not vacuous: the paper's force keeps the error moving
    assert!(worst > 1e-3 && worst > bound * 1e-3, "{worst} vs {bound}");
}

#[test]
fn the_paper_settings() {
    // documented in docs/stability.md ("The paper's settings")
    let v = remus();
    for u in [1.0, 1.5, 2.0] {
        for (kappa, force) in [(0.0, 0.0), (0.0, 1.0), (1.0 / 24.0, 1.0)] {
            let env = Envelope { paper_force: force, ..Envelope::point(0.1, u, kappa) };
            let verdict = loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &env);
            eprintln!("paper gains u0 {u} kappa {kappa} force {force}: {verdict:?}");
            assert!(!verdict.is_certified(), "{u} {kappa} {force}");
        }
    }
}
