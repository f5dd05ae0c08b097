use rovtune_core::control::Controller;
use rovtune_core::falsification::{run, Family, Outcome};
use rovtune_core::loop_certificate::reach::Reach;
use rovtune_core::loop_certificate::search::channels;
use rovtune_core::loop_certificate::{loop_model, DEFAULT_START};
use rovtune_core::Vehicle;
fn main() {
    let veh = Vehicle::builtin("remus100").unwrap();
    let fam = if std::env::args().nth(1).as_deref() == Some("circle") { Family::Circle } else { Family::Line };
    let force = std::env::args().nth(2).as_deref() == Some("force");
    let gens: usize = std::env::args().nth(3).map(|s| s.parse().unwrap()).unwrap_or(40);
    let cases = run(fam, force, &DEFAULT_START, 64, 1, None).unwrap();
    for c in cases.iter().filter(|c| c.outcome == Outcome::Settles).take(std::env::var("TAKE").map(|s| s.parse().unwrap()).unwrap_or(25)) {
        let m = loop_model(&veh, &c.gains, Controller::Fuzzy, 0.1, c.u0, c.kappa).unwrap();
        let ch = channels(&veh, &c.gains, Controller::Fuzzy, m.d0);
        let div: f64 = std::env::var("DIV").map(|s| s.parse().unwrap()).unwrap_or(1.0);
        let mid = [0.2 - 0.2 / div, 0.02 - 0.02 / div];
        let mut r = Reach::start(&m, ch, mid, [0.2 / div, 0.02 / div], if force { 1.0 } else { 0.0 }, 0.1, gens);
        let mut line = format!("tail {:.3} rhoA {:.4} ", c.tail_max, rovtune_core::loop_certificate::spectral_radius(&m.a).unwrap());
        for k in 0..1500 {
            if k % 100 == 0 || (std::env::var("FIRST").is_ok() && k < 40) {
                let rad = r.set.radius();
                line += &format!("{:.2e}/{:.1e}/{:.1e}/{:.1e}/{} ", r.set.centre[3].abs() + rad[3], r.inputs[0][1] - r.inputs[0][0], r.inputs[1][1] - r.inputs[1][0], r.inputs[2][1] - r.inputs[2][0], r.set.gens.len());
            }
            if !r.step() { line += "NONFINITE"; break; }
        }
        println!("{line}");
    }
}
