//! Memory sizing of an engine and fallible allocation.

use super::*;

/// Bytes an engine of `n` environments of `suite` needs: the block state, the scenario
/// records, each environment's path buffer sized for the suite's longest path, and the
/// caller's per-step buffers (observations and final observations, rewards, end flags, the
/// input copy of the binding, the per-episode outputs of [`EpisodeOut`]). Saturates at
/// `u64::MAX`.
pub fn bytes_needed(suite: &Suite, n: usize) -> u64 {
    let nb = n.div_ceil(W) as u128;
    let block = std::mem::size_of::<Block>() as u128;
    let record = std::mem::size_of::<EnvRecord>() as u128 + suite.max_pieces() as u128 * std::mem::size_of::<crate::path::Piece>() as u128;
    let io = (2 * OBS_DIM * std::mem::size_of::<f32>() + std::mem::size_of::<f32>() + 2 + NUM_GAINS * std::mem::size_of::<Real>() + episode_out_bytes()) as u128;
    let total = nb * block + nb * W as u128 * record + n as u128 * io;
    total.min(u64::MAX as u128) as u64
}

/// Bytes per env of an [`EpisodeOut`]: two flags, the end reason, the metrics and scenario
/// columns, the seed and the episode index.
pub fn episode_out_bytes() -> usize {
    3 + (kernel::NUM_METRICS + NUM_SCENARIO) * std::mem::size_of::<Real>() + 2 * std::mem::size_of::<u64>()
}

/// Bytes this process can still allocate: `ROVTUNE_MEMORY_LIMIT` (a byte count) when set,
/// else `MemAvailable + SwapFree` of `/proc/meminfo` (Linux), else unknown (`None`).
pub fn memory_available() -> Option<u64> {
    if let Ok(v) = std::env::var("ROVTUNE_MEMORY_LIMIT") {
        if let Ok(x) = v.trim().parse::<f64>() {
            if x >= 0.0 {
                return Some(x.min(u64::MAX as f64) as u64);
            }
        }
    }
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(name))?;
        let kb: u64 = line[name.len()..].trim().trim_end_matches("kB").trim().parse().ok()?;
        Some(kb.saturating_mul(1024))
    };
    Some(field("MemAvailable:")?.saturating_add(field("SwapFree:").unwrap_or(0)))
}

fn gib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 30) as f64
}

/// Refuse a request of `need` bytes that cannot fit ([`Error::Memory`]); `what` names it.
pub fn check_memory(what: &str, need: u64) -> Result<()> {
    match memory_available() {
        Some(avail) if need > avail => Err(Error::Memory {
            needed: need,
            msg: format!("{what} needs {need} bytes ({:.2} GiB) but only {avail} bytes ({:.2} GiB) are available", gib(need), gib(avail)),
        }),
        _ => Ok(()),
    }
}

/// A vector of `len` copies of `value`, allocated fallibly (an allocation failure is an
/// [`Error::Memory`], never an abort).
pub fn try_vec<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    let bytes = (len as u128 * std::mem::size_of::<T>() as u128).min(u64::MAX as u128) as u64;
    v.try_reserve_exact(len).map_err(|e| Error::Memory { needed: bytes, msg: format!("{what}: cannot allocate {bytes} bytes ({:.2} GiB): {e}", gib(bytes)) })?;
    v.resize(len, value);
    Ok(v)
}
