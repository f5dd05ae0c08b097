//! The diagnostic of `examples/relay_attractors.rs` (docs/stability.md, the relay class): its
//! step map's Jacobian matches central differences of the step itself, and its attractor test
//! tells a contracting loop from a chattering one.

#[path = "../examples/relay_attractors.rs"]
mod relay_attractors;

use relay_attractors::{attractor, step};
use rovtune_core::control::{Controller, PAPER_GAINS};
use rovtune_core::loop_certificate::loop_model;
use rovtune_core::loop_certificate::search::channels;
use rovtune_core::Vehicle;

#[test]
fn the_jacobian_is_the_derivative_of_the_step() {
    let veh = Vehicle::builtin("remus100").unwrap();
    for (u0, kappa) in [(1.0, 0.0), (1.5, 1.0 / 24.0)] {
        let m = loop_model(&veh, &PAPER_GAINS, Controller::Fuzzy, 0.1, u0, kappa).unwrap();
        let ch = channels(&veh, &PAPER_GAINS, Controller::Fuzzy, m.d0);
        // off the path, the rudder not at its limit (no kink of the clamp nearby)
        let mut x = m.rest;
        x[3] += 0.01;
        x[2] += 0.002;
        let (_, jac) = step(&m, &ch, &x);
        for j in 0..7 {
            let h = 1e-7 * x[j].abs().max(1e-3);
            let (mut hi, mut lo) = (x, x);
            hi[j] += h;
            lo[j] -= h;
            let fd = (step(&m, &ch, &hi).0 - step(&m, &ch, &lo).0) / (2.0 * h);
            for i in 0..7 {
                assert!((fd[i] - jac[(i, j)]).abs() <= 1e-6 * (1.0 + jac[(i, j)].abs()), "u0 {u0}, d x{i} / d x{j}: {} vs {}", fd[i], jac[(i, j)]);
            }
        }
    }
}

#[test]
fn the_paper_settings_contract_where_certified_and_not_where_refuted() {
    // docs/stability.md, "The paper's settings": certified on a line at 2.0 m/s and on the
    // 24 m circle at 1.5 m/s, refuted by the model on a line and on that circle at 1.0 m/s
    let veh = Vehicle::builtin("remus100").unwrap();
    let at = |u0: f64, kappa: f64| {
        let m = loop_model(&veh, &PAPER_GAINS, Controller::Fuzzy, 0.1, u0, kappa).unwrap();
        attractor(&m, &channels(&veh, &PAPER_GAINS, Controller::Fuzzy, m.d0))
    };
    for (u0, kappa) in [(2.0, 0.0), (1.5, 1.0 / 24.0)] {
        let a = at(u0, kappa).unwrap();
        assert!(a.lyapunov < -1e-3 && a.amp < 1e-12, "{u0} m/s, kappa {kappa}: exponent {}, tail {}", a.lyapunov, a.amp);
        let (period, radius) = a.orbit.unwrap();
        assert!(period == 1 && radius < 1.0, "{u0} m/s: period {period}, radius {radius}");
    }
    assert!(at(1.0, 0.0).is_none(), "line, 1.0 m/s: the model leaves 1e6 m");
    let a = at(1.0, 1.0 / 24.0).unwrap();
    assert!(a.lyapunov > -1e-3 && a.amp > 0.5, "circle, 1.0 m/s: exponent {}, tail {}", a.lyapunov, a.amp);
}
