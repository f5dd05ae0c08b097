//! Tests of the path shapes, the piece formula and continuity.

use super::*;

#[test]
fn kappa_near_equals_kappa_at() {
    for path in [Path::circle(24.0, true), Path::lawnmower(100.0, 20.0, true, 900.0), Path::sinusoid(20.0, 120.0, false, 900.0)] {
        let n = path.pieces.len();
        for i in 0..2000 {
            let s = i as f64 * 0.731 - 40.0;
            for hint in [0, n / 3, n.saturating_sub(1), 7 * i % n.max(1)] {
                assert_eq!(path.kappa_near(s, hint).to_bits(), path.kappa_at(s).to_bits(), "s {s} hint {hint}");
            }
        }
    }
}

fn builtin_shapes() -> Vec<Path> {
    vec![
        Path::circle(15.0, true),
        Path::circle(40.0, false),
        Path::line(300.0),
        Path::lawnmower(45.0, 15.0, true, 900.0),
        Path::sinusoid(7.5, 60.0, false, 900.0),
        Path::sinusoid(20.0, 160.0, true, 900.0),
        Path::spline(&[[0.0, 0.0], [30.0, 9.0], [40.0, 40.0], [10.0, 60.0], [20.0, 100.0], [60.0, 90.0]]),
    ]
}

#[test]
fn pieces_turn_little_and_store_their_heading() {
    for p in builtin_shapes() {
        for (i, q) in p.pieces.iter().enumerate() {
            let end = p.pieces.get(i + 1).map_or(p.length, |n| n.s0);
            let turn = (q.kappa * (end - q.s0)).abs();
            assert!(turn <= MAX_PIECE_TURN * (1.0 + 1e-12) || (i + 1 == p.pieces.len() && !p.closed), "piece {i} turns {turn}");
            assert_eq!((q.sin0, q.cos0), sincos(q.psi0));
        }
    }
}

#[test]
fn piece_formula_matches_direct_trigonometry() {
    // against the chord formula with library sin/cos, inside pieces and far outside
    // (where the out-of-line full evaluation takes over)
    for p in builtin_shapes() {
        for q in &p.pieces {
            for ds in [-40.0, -3.0, -0.1, 0.0, 0.05, 0.7, 2.0, 9.0, 60.0] {
                let pt = eval_piece(q, q.s0 + ds);
                let h = 0.5 * q.kappa * ds;
                let chord = if h == 0.0 { ds } else { ds * h.sin() / h };
                let (x, y) = (q.x0 + chord * (q.psi0 + h).cos(), q.y0 + chord * (q.psi0 + h).sin());
                let tol = 1e-12 * (1.0 + ds.abs() + q.x0.abs() + q.y0.abs());
                assert!((pt.x - x).abs() < tol && (pt.y - y).abs() < tol, "{q:?} ds {ds}: {pt:?} vs {x} {y}");
                let psi = q.psi0 + 2.0 * h;
                // within a piece's half-turn range the Taylor form; far outside (extrapolated
                // before a path's start) the out-of-line full evaluation, a little less exact
                let tol = if h.abs() <= SMALL_ANGLE { 1e-14 } else { 1e-13 };
                assert!((pt.sin - psi.sin()).abs() < tol && (pt.cos - psi.cos()).abs() < tol, "{q:?} ds {ds}");
            }
        }
    }
}

#[test]
fn circle_geometry() {
    let c = Path::circle(24.0, true);
    let mut h = 0;
    for i in 0..1000 {
        let s = i as f64 * 0.3777 - 50.0;
        let p = c.eval(s, &mut h);
        // on the circle centred at (0, 24)
        let d = (p.x.powi(2) + (p.y - 24.0).powi(2)).sqrt();
        assert!((d - 24.0).abs() < 1e-12, "s={s} d={d}");
        // tangent perpendicular to the radius
        assert!((p.cos * p.x + p.sin * (p.y - 24.0)).abs() < 1e-11);
        assert!((p.sin * p.sin + p.cos * p.cos - 1.0).abs() < 1e-15);
        assert_eq!(p.kappa, 1.0 / 24.0);
    }
    let p0 = c.eval(0.0, &mut h);
    assert_eq!((p0.x, p0.y, p0.psi), (0.0, 0.0, 0.0));
    // a quarter of the way round: at (24, 24) heading east
    let q = c.eval(c.length / 4.0, &mut h);
    assert!((q.x - 24.0).abs() < 1e-12 && (q.y - 24.0).abs() < 1e-12 && (q.psi - PI / 2.0).abs() < 1e-12);
    let ccw = Path::circle(10.0, false).eval(5.0 * PI, &mut h);
    assert!((ccw.x - 10.0).abs() < 1e-12 && (ccw.y + 10.0).abs() < 1e-12);
}

fn check_continuity(p: &Path) {
    let mut h = 0;
    let mut prev = p.eval(0.0, &mut h);
    let ds = 0.05;
    let mut s = ds;
    while s < p.length {
        let q = p.eval(s, &mut h);
        let step = ((q.x - prev.x).powi(2) + (q.y - prev.y).powi(2)).sqrt();
        assert!((step - ds).abs() < 2e-3, "s={s} step={step}");
        assert!(wrap(q.psi - prev.psi).abs() < 0.05, "s={s}");
        prev = q;
        s += ds;
    }
}

#[test]
fn pieced_paths_are_continuous_and_start_north() {
    let paths = [
        Path::lawnmower(60.0, 20.0, true, 400.0),
        Path::lawnmower(30.0, 10.0, false, 300.0),
        Path::sinusoid(10.0, 80.0, true, 300.0),
        Path::spline(&[[0.0, 0.0], [40.0, 5.0], [70.0, 40.0], [60.0, 90.0], [100.0, 120.0]]),
    ];
    for p in &paths {
        let mut h = 0;
        let s0 = p.eval(0.0, &mut h);
        assert!(s0.x.abs() < 1e-9 && s0.y.abs() < 1e-9 && wrap(s0.psi).abs() < 1e-6, "{s0:?}");
        check_continuity(p);
        // beyond the end: straight
        let a = p.eval(p.length + 10.0, &mut h);
        let b = p.eval(p.length + 20.0, &mut h);
        assert_eq!(a.kappa, 0.0);
        assert!((((b.x - a.x).powi(2) + (b.y - a.y).powi(2)).sqrt() - 10.0).abs() < 1e-9);
    }
    // sinusoid: the biarc spline stays on the true curve
    let s = &paths[2];
    let w = TAU / 80.0;
    let mut h = 0;
    let mut worst: f64 = 0.0;
    for i in 0..3000 {
        let q = s.eval(i as f64 * 0.1, &mut h);
        worst = worst.max((q.y - 10.0 * (1.0 - (w * q.x).cos())).abs());
    }
    assert!(worst < 0.05, "sinusoid deviation {worst}");
    assert!(paths.iter().all(|p| p.pieces.len() < 200));
}
