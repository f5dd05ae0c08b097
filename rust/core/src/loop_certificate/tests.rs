//! Unit tests of the loop certificate: refusals, the bound against a direct simulation of the
//! discrete Lur'e system it is about.
use super::plant::{NW, X_DTHETA, X_EPREV, X_LN};
use super::{reach, search};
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

/// The states of the discrete Lur'e system itself (linearised plant, the true channel
/// nonlinearities written out here, the paper's force) from the start `(l_n, theta)`,
/// `steps` samples.
fn simulate(v: &Vehicle, g: &[Real; NUM_GAINS], u0: Real, kappa: Real, env: &Envelope, start: [Real; 2], steps: usize) -> Vec<nalgebra::SVector<Real, 7>> {
    let m = loop_model(v, g, Controller::Fuzzy, env.control_period, u0, kappa).unwrap();
    let mut x = m.rest;
    x[X_LN] += start[0];
    x[X_DTHETA] += start[1];
    // e_prev(0) = e(0) = psi_a - (theta + dbeta)
    x[X_EPREV] = -g[G_PSIL] * (g[G_KN] * x[X_LN] / 2.0).tanh() + (m.a * x)[X_EPREV];
    let force = |t: Real| [3.0 * (0.1 * t + 1.0).sin(), (0.15 * t).sin()].map(|f| f * env.paper_force);
    lure_run(v, g, &m, env.control_period, x, 0, steps, force)
}

/// The states of the discrete Lur'e system of `m` from the state `x` at step `k0`, `steps`
/// samples, the disturbance `force(t)` (sway force, yaw moment) held over each period.
#[allow(clippy::too_many_arguments)]
fn lure_run(v: &Vehicle, g: &[Real; NUM_GAINS], m: &LoopModel, t: Real, x: nalgebra::SVector<Real, 7>, k0: usize, steps: usize, force: impl Fn(Real) -> [Real; 2]) -> Vec<nalgebra::SVector<Real, 7>> {
    let phi1 = |y: Real| g[G_PSIL] * (g[G_KN] * y / 2.0).tanh();
    let phi2 = |y: Real| g[G_KP] * g[G_GU] * (g[G_K] * y / (2.0 * g[G_GE])).tanh();
    let dmax = v.yaw_input_limit;
    let mut x = x;
    let mut out = Vec::with_capacity(steps);
    for k in k0..k0 + steps {
        out.push(x);
        let cx = m.c * x;
        let mut w = [0.0; NW];
        w[0] = -phi1(cx[0]);
        w[1] = -phi2(cx[1] + m.d[(1, 0)] * w[0]);
        // rudder clip(d0 + s o) - d0 with y3 = -s o
        let y3 = cx[2] + m.d[(2, 0)] * w[0] + m.d[(2, 1)] * w[1];
        w[2] = (m.d0 - y3).clamp(-dmax, dmax) - m.d0;
        x = m.a * x + m.b * nalgebra::Vector3::from(w) + m.e * nalgebra::Vector2::from(force(k as Real * t));
    }
    out
}

/// The largest `|l_n|` of [`simulate`] from `start` over 70-150 s (samples 700..1500).
fn tail_after_settling(v: &Vehicle, g: &[Real; NUM_GAINS], u0: Real, kappa: Real, env: &Envelope, start: [Real; 2]) -> Real {
    simulate(v, g, u0, kappa, env, start, 1500)[700..].iter().map(|x| x[X_LN].abs()).fold(0.0, Real::max)
}

/// Starts in the box `mid +- half`: the corners, the centre and `n` pseudo-random points.
fn starts(mid: [Real; 2], half: [Real; 2], n: usize) -> Vec<[Real; 2]> {
    let mut p: Vec<[Real; 2]> = search::BOX_POINTS.to_vec();
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    let mut u = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        2.0 * ((s >> 11) as Real / (1u64 << 53) as Real) - 1.0
    };
    p.extend((0..n).map(|_| [u(), u()]));
    p.iter().map(|q| [mid[0] + q[0] * half[0], mid[1] + q[1] * half[1]]).collect()
}

#[test]
fn reached_sets_contain_the_simulated_trajectories() {
    // gains that saturate the rudder and bend both sigmoids, on a line and a circle with the
    // paper's force: every simulated state lies in the interval hull of the reached zonotope
    let v = remus();
    let gains = crate::falsification::random_gains(6, 5);
    let mut checked = 0;
    for (i, g) in gains.iter().chain([PAPER_GAINS].iter()).enumerate() {
        let kappa = if i % 2 == 0 { 0.0 } else { 1.0 / 24.0 };
        let env = Envelope::point(0.1, 1.5, kappa);
        let m = loop_model(&v, g, Controller::Fuzzy, 0.1, 1.5, kappa).unwrap();
        let ch = search::channels(&v, g, Controller::Fuzzy, m.d0);
        let (mid, half) = ([0.05, -0.005], [0.05, 0.005]);
        let mut r = reach::Reach::start(&m, ch, mid, half, 1.0, 0.1, 20);
        let trajectories: Vec<_> = starts(mid, half, 40).iter().map(|&p| simulate(&v, g, 1.5, kappa, &env, p, 400)).collect();
        for k in 0..400 {
            let (c, rad) = (r.set.centre, r.set.radius());
            if rad.iter().any(|x| !(*x < 1e3)) {
                break;
            }
            for x in trajectories.iter().map(|tr| tr[k]) {
                for j in 0..7 {
                    assert!((x[j] - c[j]).abs() <= rad[j] * (1.0 + 1e-9) + 1e-12, "gains {i} step {k} state {j}: {} outside {} +- {}", x[j], c[j], rad[j]);
                }
                checked += 1;
            }
            assert!(r.step());
        }
    }
    assert!(checked > 20_000, "{checked}");
}

#[test]
fn a_restart_with_unknown_phases_contains_every_phase() {
    // The recurrence test's restart: the set reached at step 300 minus the steady forced
    // oscillation, plus that oscillation for every phase of the two sinusoids (pinned
    // generators). Trajectories of the Lur'e system from points of it, each with its own
    // phase vectors p (inside the phase polygon, so amplitudes up to 1.035), stay in the hull
    // of the restarted sets, and their distance from the steady oscillation at p stays in
    // the hull of the deviation.
    let v = remus();
    let poly = reach::phase_polygon();
    let mut checked = 0;
    for (i, (g, u0, kappa, force)) in forced_cases().into_iter().enumerate() {
        let m = loop_model(&v, &g, Controller::Fuzzy, 0.1, u0, kappa).unwrap();
        let ch = search::channels(&v, &g, Controller::Fuzzy, m.d0);
        let mut r = reach::Reach::start(&m, ch, [0.1, 0.01], [0.02, 0.002], force, 0.1, search::MAX_GENERATORS);
        while r.k < 300 {
            assert!(r.step());
        }
        let mut r = r.restart(r.deviation(), r.k);
        let z0 = r.set.clone();
        let pinned = z0.pinned;
        assert_eq!(pinned, 2 * reach::PHASE_GENERATORS);
        let mut seed = 0x2545_f491_4f6c_dd1du64 + i as u64;
        let mut u = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            2.0 * ((seed >> 11) as Real / (1u64 << 53) as Real) - 1.0
        };
        let runs: Vec<_> = (0..30)
            .map(|_| {
                let xi: Vec<Real> = (0..z0.gens.len()).map(|j| if u() > 0.0 || j < pinned { u().signum() * (0.5 + 0.5 * u().abs()) } else { u() }).collect();
                let eta: [Real; 7] = std::array::from_fn(|_| u());
                let x0 = nalgebra::SVector::<Real, 7>::from_fn(|j, _| z0.centre[j] + z0.gens.iter().zip(&xi).map(|(gv, s)| gv[j] * s).sum::<Real>() + z0.boxed[j] * eta[j]);
                let p: [[Real; 2]; 2] = std::array::from_fn(|s| {
                    let h = (0..reach::PHASE_GENERATORS).map(|q| (xi[s * reach::PHASE_GENERATORS + q], poly[q]));
                    h.fold([0.0; 2], |acc, (x, hq)| [acc[0] + x * hq[0], acc[1] + x * hq[1]])
                });
                let f = move |t: Real| [3.0 * ((0.1 * t).sin() * p[0][0] + (0.1 * t).cos() * p[0][1]), (0.15 * t).sin() * p[1][0] + (0.15 * t).cos() * p[1][1]].map(|v| v * force);
                (p, lure_run(&v, &g, &m, 0.1, x0, r.k, 300, f))
            })
            .collect();
        for k in 0..300 {
            let (c, rad) = (r.set.centre, r.set.radius());
            assert!(rad.iter().all(|x| *x < 1e3), "case {i} blew up at step {k}");
            let dev = r.deviation();
            let (dc, drad) = (dev.centre, dev.radius());
            for (p, tr) in &runs {
                let x = tr[k];
                let mut ss = [0.0; 7];
                for (s, ps) in p.iter().enumerate() {
                    let v = r.steady_at(s, r.k, *ps);
                    for j in 0..7 {
                        ss[j] += v[j];
                    }
                }
                for j in 0..7 {
                    assert!((x[j] - c[j]).abs() <= rad[j] * (1.0 + 1e-9) + 1e-12, "gains {i} step {k} state {j}: {} outside {} +- {}", x[j], c[j], rad[j]);
                    assert!((x[j] - ss[j] - dc[j]).abs() <= drad[j] * (1.0 + 1e-9) + 1e-12, "gains {i} step {k} deviation {j}");
                }
                checked += 1;
            }
            assert!(r.step());
        }
    }
    assert_eq!(checked, 4 * 30 * 300);
}

/// Settling cases of the design seed (falsification seed 1) with the paper's force, on a
/// line and on circles, one of them travelled the other way (force negated): gains, speed,
/// curvature, force scale. Their recurrence needs the disturbance's phases (without them
/// they were `Unbounded`).
fn forced_cases() -> [([Real; NUM_GAINS], Real, Real, Real); 4] {
    let a = [6.104082908401087, 0.7461105483766959, 0.7212069228432231, 0.3898169177214816, 6.355056696377149, 1.2741170972256957, 2.625406543819153, 0.07755678340324862, 1.1421384116620592];
    let b = [3.8545690414076845, 0.1958182074863276, 0.3914958766956299, 1.111675390585077, 0.7768499716765054, 0.762657670422551, 0.5470205125477057, 0.653302882789939, 0.49945794257787846];
    let c = [2.3625949198293954, 0.7486164466718077, 0.03860310611003325, 0.2026640941765796, 1.3609467754931412, 0.5579917517166101, 1.7266298148352306, 0.08512325364805211, 0.31889286654403];
    [(a, 1.2070381765737088, 0.0, 1.0), (b, 1.2865513099498624, 0.0, 1.0), (c, 1.3885544442579278, 0.04797985970695589, 1.0), (b, 1.2865513099498624, 0.053201446851529936, -1.0)]
}

#[test]
fn a_forced_oscillation_is_certified_across_its_phases() {
    // The line case of `forced_cases`: certified, and the model itself settles from 100
    // starts of the box (a forced oscillation of about 0.1 m remains).
    let v = remus();
    let (g, u0, kappa, _) = forced_cases()[0];
    let env = Envelope::point(0.1, u0, kappa);
    assert_eq!(loop_verdict(&v, &g, Controller::Fuzzy, &env), Verdict::Certified);
    let mut worst: Real = 0.0;
    for p in starts([0.0; 2], [env.start.lateral, env.start.heading], 100) {
        worst = worst.max(tail_after_settling(&v, &g, u0, kappa, &env, p));
    }
    assert!(worst <= env.settle_bound && worst > 0.01, "{worst}");
}

#[test]
fn certified_gains_settle_in_a_direct_simulation() {
    // the first of a fixed set of random gains certified at 1.5 m/s on a line with the
    // paper's force: the simulated Lur'e system from the corners and 200 points of the start
    // box stays below the settling bound from the settling time on
    let v = remus();
    let env = Envelope::point(0.1, 1.5, 0.0);
    let gains = crate::falsification::random_gains(2000, 11);
    let g = gains.iter().find(|g| loop_certified(&v, g, Controller::Fuzzy, &env)).expect("some certified gains");
    let mut worst: Real = 0.0;
    for p in starts([0.0; 2], [env.start.lateral, env.start.heading], 200) {
        let tail = tail_after_settling(&v, g, 1.5, 0.0, &env, p);
        assert!(tail <= env.settle_bound, "{g:?} {p:?}: tail {tail}");
        worst = worst.max(tail);
    }
    // not vacuous: the paper's force keeps the error moving
    assert!(worst > 1e-3, "{worst}");
    // a start whose trajectory breaks the bound refutes
    let tight = Envelope { settle_bound: worst * 0.5, ..env };
    assert!(matches!(loop_verdict(&v, g, Controller::Fuzzy, &tight), Verdict::Refuted { .. } | Verdict::NotSettled { .. }));
}

#[test]
fn grid_refutation_agrees_with_the_verdicts() {
    // a certified case has no start on a dense grid that breaks the bound (the certificate
    // covers the whole box); a refuted one is refuted on the 3 x 3 grid, which holds the
    // centre and the corners the verdict tries
    let v = remus();
    let env = Envelope::point(0.1, 1.5, 0.0);
    let (mut certified, mut refuted) = (0, 0);
    for g in crate::falsification::random_gains(300, 5) {
        match loop_verdict(&v, &g, Controller::Fuzzy, &env) {
            Verdict::Certified => {
                assert!(!search::refuted_on_grid(&v, &g, Controller::Fuzzy, &env, 1.5, 0.0, 11), "{g:?}");
                certified += 1;
            }
            Verdict::Refuted { .. } => {
                assert!(search::refuted_on_grid(&v, &g, Controller::Fuzzy, &env, 1.5, 0.0, 3), "{g:?}");
                refuted += 1;
            }
            _ => {}
        }
    }
    assert!(certified >= 3 && refuted >= 10, "{certified} {refuted}");
}

#[test]
fn the_paper_settings() {
    // documented in docs/stability.md ("The paper's settings"): per speed, certified on the
    // line without force, on the line with the paper's force, on the circle of radius 24 m
    // with the force
    let v = remus();
    let circle = 1.0 / 24.0;
    let expected = [(1.0, [false, false, false]), (1.5, [false, false, true]), (2.0, [true, false, true])];
    for (u, certified) in expected {
        for ((kappa, force), want) in [(0.0, 0.0), (0.0, 1.0), (circle, 1.0)].into_iter().zip(certified) {
            let env = Envelope { paper_force: force, ..Envelope::point(0.1, u, kappa) };
            let verdict = loop_verdict(&v, &PAPER_GAINS, Controller::Fuzzy, &env);
            eprintln!("paper gains u0 {u} kappa {kappa} force {force}: {verdict:?}");
            assert_eq!(verdict.is_certified(), want, "{u} {kappa} {force}: {verdict:?}");
            if verdict.is_certified() {
                // the certified claim, checked by simulating the model from 200 starts
                for p in starts([0.0; 2], [env.start.lateral, env.start.heading], 200) {
                    let tail = tail_after_settling(&v, &PAPER_GAINS, u, kappa, &env, p);
                    assert!(tail <= env.settle_bound, "{u} {p:?}: tail {tail}");
                }
            }
        }
    }
}

#[test]
fn a_set_approaching_the_equilibrium_from_one_side_is_certified() {
    // A circle case of the design seed (falsification seed 1) whose reached sets converge
    // slowly from the offset start (time constant about 20 s): the recurrence frame must
    // enclose the equilibrium, a frame around the sets alone is left by every trajectory.
    let v = remus();
    let g = [1.2806824009623616, 0.6138274059371871, 0.150934305433949, 0.4716881794526175, 1.0972965241989752, 0.07054181629712868, 1.677914983045514, 0.6263163142894458, 1.1174182686477057];
    let (u0, kappa) = (1.241, 0.0878);
    let env = Envelope { paper_force: 0.0, ..Envelope::point(0.1, u0, kappa) };
    assert_eq!(loop_verdict(&v, &g, Controller::Fuzzy, &env), Verdict::Certified);
    let mut worst: Real = 0.0;
    for p in starts([0.0; 2], [env.start.lateral, env.start.heading], 100) {
        worst = worst.max(tail_after_settling(&v, &g, u0, kappa, &env, p));
    }
    assert!(worst <= env.settle_bound && worst > 1e-3, "{worst}");
}

#[test]
fn the_models_start_matches_the_engines_first_sample() {
    // The start at rest with a heading error relative to the tangent: the model's first
    // heading error e(0) equals the engine's on a circle (the steady heading is the tangent's
    // minus the steady sideslip; without it they differ by 0.016 rad here) and on a line.
    let v = remus();
    let e_col = crate::engine::TRACE_NAMES.iter().position(|&n| n == "heading_error").unwrap();
    for kappa in [1.0 / 24.0, 0.0] {
        let env = Envelope { paper_force: 0.0, ..Envelope::point(0.1, 1.5, kappa) };
        let beta0 = steady_turn(&v, 1.5, kappa).unwrap().0.atan2(1.5);
        assert!(kappa == 0.0 || beta0.abs() > 0.005, "{beta0}");
        for p in [[0.2, 0.02], [-0.2, 0.02], [0.1, -0.02]] {
            let model = simulate(&v, &PAPER_GAINS, 1.5, kappa, &env, p, 1)[0][X_EPREV];
            let rows = plant_refutation::trace(&v, &PAPER_GAINS, Controller::Fuzzy, &env, 1.5, kappa, false, p).unwrap();
            // the model's sideslip is linearised: (u0 / V0^2) dv against atan(v / u)
            assert!((model - rows[0][e_col]).abs() < 1e-4, "kappa {kappa} start {p:?}: model {model} engine {}", rows[0][e_col]);
        }
    }
}

#[test]
fn the_refutations_batched_starts_give_each_start_its_own_trace() {
    // `refutes` runs the five starts as the lanes of one engine (`start_peaks`:
    // `reset_edited`, `lateral_peaks`): every start must get exactly the periods and the
    // cross-track peak of its own one-env trace, on lines and circles, both directions, with
    // and without the paper's force, for random gains (some within the settling bound, some
    // beyond it) and the paper's.
    let v = remus();
    let ln = crate::engine::TRACE_NAMES.iter().position(|&n| n == "l_n").unwrap();
    let gains = crate::falsification::random_gains(6, 11);
    let (mut within, mut beyond) = (0, 0);
    for (gi, g) in gains.iter().chain([&PAPER_GAINS]).enumerate() {
        for (u0, kappa, force, mirrored) in [(1.2, 0.0, 0.0, false), (1.7, 1.0 / 24.0, 1.0, false), (1.4, 1.0 / 13.0, 1.0, true), (1.9, 1.0 / 40.0, 0.0, false)] {
            let env = Envelope { paper_force: force, ..Envelope::point(0.1, u0, kappa) };
            let (from, _) = search::refutation_window(&env);
            let peaks = plant_refutation::start_peaks(&v, g, Controller::Fuzzy, &env, u0, kappa, mirrored).unwrap();
            assert_eq!(peaks.iter().map(|x| x.0).collect::<Vec<_>>(), search::box_starts(&env).collect::<Vec<_>>());
            for (p, ran, peak) in peaks {
                let rows = plant_refutation::trace(&v, g, Controller::Fuzzy, &env, u0, kappa, mirrored, p).unwrap();
                let want = rows.iter().skip(from).fold(0.0 as Real, |m, r| if r[ln].is_nan() { Real::INFINITY } else { m.max(r[ln].abs()) });
                assert_eq!((ran, peak.to_bits()), (rows.len(), want.to_bits()), "gains {gi}, u0 {u0}, kappa {kappa}, start {p:?}");
                if peak <= env.settle_bound {
                    within += 1;
                } else {
                    beyond += 1;
                }
            }
        }
    }
    assert!(within > 0 && beyond > 0, "{within} {beyond}");
}

#[test]
fn the_engine_refutes_a_limit_cycle_the_model_misses() {
    // A circle case of falsification seed 3 (R = 13.1 m, 1.03 m/s, no force) that the model's
    // proof certified while the engine, from the start box, falls into a limit cycle with
    // the rudder saturated and |l_n| above 2 m: the model linearises the quadratic
    // yaw damping at the steady turn's yaw rate and overestimates the damping of swings
    // towards r = 0. The engine's own simulation refutes it.
    let v = remus();
    let g = [1.483980598864184, 0.8603402559868504, 0.03076355722466828, 0.13504852329058206, 1.392946937328095, 0.9359848207124926, 2.775403162464198, 0.29251149736937926, 1.3191382082373775];
    let (u0, kappa) = (1.0302096744671145, 0.07616725511261024);
    let env = Envelope { paper_force: 0.0, ..Envelope::point(0.1, u0, kappa) };
    let verdict = loop_verdict(&v, &g, Controller::Fuzzy, &env);
    assert!(matches!(verdict, Verdict::RefutedByEngine { .. }), "{verdict:?}");
    // the model itself settles from the centre and the corners of the box
    for p in starts([0.0; 2], [env.start.lateral, env.start.heading], 5) {
        let tail = tail_after_settling(&v, &g, u0, kappa, &env, p);
        assert!(tail < 0.05, "{p:?}: {tail}");
    }
}
