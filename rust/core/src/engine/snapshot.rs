//! The engine's simulation state as bytes and back (pickling of the Python engine).

use super::*;

#[derive(serde::Serialize, serde::Deserialize)]
pub(super) struct Snapshot {
    suite_toml: String,
    suite_source: String,
    base_dir: Option<String>,
    vehicles: Vec<Vehicle>,
    suite_vehicle: u16,
    n: usize,
    blocks: Vec<Block>,
    scen: Vec<EnvRecord>,
    seeded: bool,
}

impl Engine {
    /// The full simulation state as bytes (the configuration is not included: restore into
    /// an engine built with the same configuration).
    pub fn snapshot(&self) -> Result<Vec<u8>> {
        let snap = Snapshot {
            suite_toml: self.suite.to_toml(),
            suite_source: "<snapshot>".into(),
            base_dir: self.suite.base_dir.as_ref().map(|p| p.to_string_lossy().into_owned()),
            vehicles: self.vehicles.clone(),
            suite_vehicle: self.suite_vehicle,
            n: self.n,
            blocks: self.blocks.clone(),
            scen: self.scen.clone(),
            seeded: self.seeded,
        };
        bincode::serde::encode_to_vec(&snap, bincode::config::standard()).map_err(|e| Error::State(format!("cannot serialise the engine: {e}")))
    }

    /// Restore a [`Engine::snapshot`].
    pub fn restore(&mut self, bytes: &[u8]) -> Result<()> {
        let (mut snap, _): (Snapshot, usize) = bincode::serde::decode_from_slice(bytes, bincode::config::standard())
            .map_err(|e| Error::State(format!("corrupt engine state: {e}")))?;
        if snap.n != self.n || snap.blocks.len() != self.blocks.len() || snap.scen.len() != self.scen.len() {
            return Err(Error::State("engine state is for a different num_envs".into()));
        }
        let corrupt = |what: &str| Error::State(format!("corrupt engine state: {what}"));
        if snap.vehicles.is_empty() || snap.suite_vehicle as usize >= snap.vehicles.len() {
            return Err(corrupt("vehicle table"));
        }
        for (bi, b) in snap.blocks.iter().enumerate() {
            for l in 0..W {
                let sc = &snap.scen[bi * W + l];
                if b.vehicle[l] as usize >= snap.vehicles.len() || sc.scenario.path.pieces.is_empty() || b.piece[l] as usize >= sc.scenario.path.pieces.len() {
                    return Err(corrupt("lane references"));
                }
                if sc.scenario.path.length.is_nan() || sc.scenario.path.length <= 0.0 || sc.consts.n_total.is_nan() || sc.consts.n_total < 1.0 {
                    return Err(corrupt("path or clock"));
                }
            }
        }
        let suite = Suite::from_toml(&snap.suite_toml, &snap.suite_source, snap.base_dir.map(std::path::PathBuf::from))?;
        // the cached pieces follow from the piece indices (never trusted from the bytes)
        for (bi, b) in snap.blocks.iter_mut().enumerate() {
            for l in 0..W {
                let path = &snap.scen[bi * W + l].scenario.path;
                kernel::set_piece(b, l, path, b.piece[l] as usize);
                kernel::invalidate_ahead(b, l);
            }
        }
        self.suite = suite;
        self.vehicles = snap.vehicles;
        self.suite_vehicle = snap.suite_vehicle;
        self.blocks = snap.blocks;
        self.scen = snap.scen;
        self.seeded = snap.seeded;
        Ok(())
    }
}
