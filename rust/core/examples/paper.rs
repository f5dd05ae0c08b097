//! The paper scenario (docs/model.md section 7) from Rust: PID and hybrid fuzzy P+ID, printing the
//! docs/model.md section 8 metrics. `cargo run --release -p rovtune-core --example paper`
use rovtune_core::control::{Controller, PAPER_GAINS};
use rovtune_core::engine::{Autoreset, OBS_DIM};
use rovtune_core::kernel::METRIC_NAMES;
use rovtune_core::{Engine, EngineConfig, Suite};

fn main() -> Result<(), rovtune_core::Error> {
    println!("{:<22}{:>14}{:>14}", "metric", "PID", "fuzzy P+ID");
    let mut rows = Vec::new();
    for controller in [Controller::Pid, Controller::Fuzzy] {
        let cfg = EngineConfig { threads: Some(1), controller, autoreset: Autoreset::Disabled, ..Default::default() };
        let mut e = Engine::new(Suite::builtin("paper")?, 1, cfg)?;
        let mut obs = vec![0f32; OBS_DIM];
        e.reset(Some(&[0]), None, &mut obs)?;
        e.run_gains(&PAPER_GAINS)?;
        rows.push(e.last_metrics()[0].to_vec());
    }
    for (i, name) in METRIC_NAMES.iter().enumerate() {
        println!("{:<22}{:>14.6}{:>14.6}", name, rows[0][i], rows[1][i]);
    }
    Ok(())
}
