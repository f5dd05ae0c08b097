//! What the loop certificate's model does in the cases it cannot certify for want of local
//! stability (docs/stability.md, "the relay class"): the falsification set's settling cases
//! whose loop, linearised at the path with every channel at its slope at 0, is not Schur and
//! whose verdict is `not_settled`. For each, the model (`loop_model` closed by its exact
//! channels, no disturbance) is simulated from the start box's corner (+0.2 m, +0.02 rad) for
//! 600 s, and the example reports the attractor the trajectory ends on:
//! - the largest Lyapunov exponent per sample over the last 400 s (a tangent vector carried by
//!   the Jacobians of the step map; the clamp's slope is 0 or 1): positive means chaotic
//!   chattering, for which no argument about one periodic orbit can work;
//! - whether the last 200 s repeat with a period of at most 400 samples (to 1e-7 of each state's
//!   range), and then the spectral radius of the orbit's monodromy matrix;
//! - the largest `|l_n|` of the last 200 s.
//!
//! `cargo run --release -p rovtune-core --example relay_attractors -- [--n 512] [--seed 1]
//!  [--families line,circle]` (`--help` explains each).
use clap::{value_parser, Arg, Command};
use rovtune_core::control::Controller;
use rovtune_core::falsification::{run, Family, Outcome};
use rovtune_core::loop_certificate::plant::{NW, NX, X_DTHETA, X_EPREV, X_LN};
use rovtune_core::loop_certificate::relax::Channel;
use rovtune_core::loop_certificate::search::{channels, shapes};
use rovtune_core::loop_certificate::{loop_model, loop_verdict, spectral_radius, transform, Envelope, LoopModel, DEFAULT_START};
use rovtune_core::{Real, Vehicle};

type X = nalgebra::SVector<Real, NX>;
type J = nalgebra::SMatrix<Real, NX, NX>;

const STEPS: usize = 6000;
const TAIL: usize = 2000;

/// The channel's slope at `y`.
fn slope(ch: &Channel, y: Real) -> Real {
    match *ch {
        Channel::Tanh { amp, k } => amp * k / (k * y).cosh().powi(2),
        Channel::Clamp { lo, hi } => (lo < y && y < hi) as u8 as Real,
        Channel::Linear { slope } => slope,
    }
}

/// One sample of the closed model: the next state and the step map's Jacobian.
pub fn step(m: &LoopModel, ch: &[Channel; NW], x: &X) -> (X, J) {
    let (mut w, mut dw) = ([0.0; NW], [nalgebra::RowSVector::<Real, NX>::zeros(); NW]);
    for i in 0..NW {
        let mut y = (m.c.row(i) * x)[0];
        let mut dy = m.c.row(i).into_owned();
        for j in 0..i {
            y += m.d[(i, j)] * w[j];
            dy += m.d[(i, j)] * dw[j];
        }
        w[i] = -ch[i].eval(y);
        dw[i] = -slope(&ch[i], y) * dy;
    }
    let mut next = m.a * x;
    let mut jac = m.a;
    for i in 0..NW {
        next += m.b.column(i) * w[i];
        jac += m.b.column(i) * dw[i];
    }
    (next, jac)
}

/// The end of one trajectory of the model.
pub struct Attractor {
    /// Largest Lyapunov exponent per sample.
    pub lyapunov: Real,
    /// The tail's period and its monodromy matrix's spectral radius, if it repeats.
    pub orbit: Option<(usize, Real)>,
    /// Largest `|l_n|` of the tail (m).
    pub amp: Real,
}

/// The attractor the corner start ends on; `None` when the trajectory leaves 1e6 m.
pub fn attractor(m: &LoopModel, ch: &[Channel; NW]) -> Option<Attractor> {
    let mut x = m.rest;
    x[X_LN] += DEFAULT_START.lateral;
    x[X_DTHETA] += DEFAULT_START.heading;
    x[X_EPREV] = (m.a.row(X_EPREV) * x)[0] + m.b[(X_EPREV, 0)] * -ch[0].eval(x[X_LN]);
    let mut v = X::from_element(1.0).normalize();
    let (mut sum, mut tail) = (0.0, Vec::with_capacity(TAIL));
    for k in 0..STEPS {
        let (next, jac) = step(m, ch, &x);
        if k >= STEPS - 2 * TAIL {
            v = jac * v;
            let n = v.norm();
            sum += n.ln();
            v /= n;
        }
        x = next;
        if x[X_LN].is_nan() || x[X_LN].abs() >= 1e6 {
            return None;
        }
        if k >= STEPS - TAIL {
            tail.push(x);
        }
    }
    let range = tail.iter().fold(X::zeros(), |r, s| r.zip_map(s, |a, b| a.max(b.abs()))).map(|r| r.max(1e-12));
    let period = (1..=400).find(|&p| (p..TAIL).all(|k| (tail[k] - tail[k - p]).component_div(&range).amax() < 1e-7));
    let orbit = period.map(|p| {
        let mut mono = J::identity();
        let mut y = tail[TAIL - 1 - p];
        for _ in 0..p {
            let (next, jac) = step(m, ch, &y);
            mono = jac * mono;
            y = next;
        }
        (p, mono.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, Real::max))
    });
    let amp = tail.iter().map(|s| s[X_LN].abs()).fold(0.0, Real::max);
    Some(Attractor { lyapunov: sum / (2 * TAIL) as Real, orbit, amp })
}

#[allow(dead_code)]
fn main() {
    let m = Command::new("relay_attractors")
        .about("What the loop certificate's model does in the locally unstable, not_settled settling cases of the falsification set (docs/stability.md): the largest Lyapunov exponent, a periodic tail and its monodromy, the tail's largest |l_n|.")
        .arg(Arg::new("n").long("n").value_name("N").default_value("512").value_parser(value_parser!(u64).range(1..)).help("cases per family"))
        .arg(Arg::new("seed").long("seed").value_name("N").default_value("1").value_parser(value_parser!(u64)).help("stream of the falsification cases"))
        .arg(Arg::new("families").long("families").value_name("LIST").default_value("line,circle").value_delimiter(',').value_parser(["line", "circle"]).help("comma-separated families (no force)"))
        .get_matches();
    let n = *m.get_one::<u64>("n").expect("defaulted") as usize;
    let seed = *m.get_one::<u64>("seed").expect("defaulted");
    let families: Vec<String> = m.get_many::<String>("families").expect("defaulted").cloned().collect();
    let veh = Vehicle::builtin("remus100").unwrap();
    for fam in &families {
        let family = if fam == "line" { Family::Line } else { Family::Circle };
        let cases = run(family, false, &DEFAULT_START, n, seed, None).unwrap();
        let (mut count, mut chaotic, mut neutral, mut contracting, mut periodic, mut unbounded) = (0, 0, 0, 0, 0, 0);
        let (mut amps, mut radii) = (Vec::new(), Vec::new());
        for c in cases.iter().filter(|c| c.outcome == Outcome::Settles) {
            let Some(m) = loop_model(&veh, &c.gains, Controller::Fuzzy, 0.1, c.u0, c.kappa) else { continue };
            let k = shapes(&veh, &c.gains, Controller::Fuzzy, m.d0).map(|s| s.slope0());
            let locally_stable = transform(&m.a, &m.b, &m.c, &m.d, &k).and_then(|(a1, ..)| spectral_radius(&a1)).is_some_and(|r| r < 1.0);
            let env = Envelope { paper_force: 0.0, ..Envelope::point(0.1, c.u0, c.kappa) };
            if locally_stable || loop_verdict(&veh, &c.gains, Controller::Fuzzy, &env).kind() != "not_settled" {
                continue;
            }
            count += 1;
            let ch = channels(&veh, &c.gains, Controller::Fuzzy, m.d0);
            let Some(Attractor { lyapunov, orbit, amp }) = attractor(&m, &ch) else {
                unbounded += 1;
                continue;
            };
            match lyapunov {
                l if l > 1e-3 => chaotic += 1,
                l if l < -1e-3 => contracting += 1,
                _ => neutral += 1,
            }
            if let Some((_, r)) = orbit {
                periodic += 1;
                radii.push(r);
            }
            amps.push(amp);
        }
        amps.sort_by(Real::total_cmp);
        radii.sort_by(Real::total_cmp);
        let median = |v: &[Real]| if v.is_empty() { Real::NAN } else { v[v.len() / 2] };
        println!(
            "{fam} (seed {seed}, {n} cases): {count} locally unstable not_settled; largest Lyapunov exponent per sample > 1e-3: {chaotic}, within 1e-3 of 0: {neutral}, < -1e-3: {contracting}; \
             periodic tail: {periodic} (monodromy spectral radius median {:.3}, max {:.3}); left 1e6 m: {unbounded}; tail |l_n| median {:.4} m, max {:.3} m",
            median(&radii),
            radii.last().copied().unwrap_or(Real::NAN),
            median(&amps),
            amps.last().copied().unwrap_or(Real::NAN)
        );
    }
}
