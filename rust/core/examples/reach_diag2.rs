use rovtune_core::control::Controller;
use rovtune_core::falsification::{run, Family, Outcome};
use rovtune_core::loop_certificate::reach::Reach;
use rovtune_core::loop_certificate::search::channels;
use rovtune_core::loop_certificate::{loop_model, DEFAULT_START};
use rovtune_core::Vehicle;
fn main() {
    let veh = Vehicle::builtin("remus100").unwrap();
    for (fam, force) in [(Family::Line, false), (Family::Line, true), (Family::Circle, false), (Family::Circle, true)] {
        let cases = run(fam, force, &DEFAULT_START, 512, 1, None).unwrap();
        let (mut settle, mut lure_ok, mut lure_ok_all) = (0, 0, 0);
        for c in cases.iter().filter(|c| c.outcome == Outcome::Settles) {
            settle += 1;
            let Some(m) = loop_model(&veh, &c.gains, Controller::Fuzzy, 0.1, c.u0, c.kappa) else { continue };
            let ch = channels(&veh, &c.gains, Controller::Fuzzy, m.d0);
            let mut oks = 0;
            for corner in [[0.2, 0.02], [0.2, -0.02], [-0.2, 0.02], [-0.2, -0.02], [0.0, 0.0]] {
                let mut r = Reach::start(&m, ch, corner, [0.0, 0.0], if force { 1.0 } else { 0.0 }, 0.1, 40);
                let mut tail: f64 = 0.0;
                for k in 0..1000 {
                    if !r.step() { tail = f64::INFINITY; break; }
                    if k >= 700 { tail = tail.max(r.set.centre[3].abs()); }
                }
                if tail <= 0.5 { oks += 1; }
            }
            if oks >= 1 { lure_ok += 1; }
            if oks == 5 { lure_ok_all += 1; }
        }
        println!("{fam:?} force {force}: settles {settle}, Lur'e settles from some corner {lure_ok}, from all {lure_ok_all}");
    }
}
