//! An environment's record beside its block lane ([`EnvRecord`]): the scenario the suite drew
//! for the episode and what the kernel and the engine carry for the env between block calls
//! (episode constants, last metrics, gains, certificate key, stream ids). The kernel gathers it
//! into [`super::Coeffs`] once per block call, so the per-period state ([`super::Block`]) stays
//! small.

use crate::control::NUM_GAINS;
use crate::suite::Scenario;
use crate::Real;

use super::NUM_METRICS;

/// What the kernel reads of a lane's episode: constant during the episode, set at reset
/// ([`super::reset_lane`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub struct EpisodeConsts {
    /// Samples per episode (integer as f64).
    pub n_total: Real,
    /// Path length (m).
    pub path_len: Real,
    /// 1.0 for closed paths.
    pub path_closed: Real,
    /// 1.0 with anti-windup, 0.0 in paper mode.
    pub anti_windup: Real,
    pub u_cmd: Real,
    pub u_cmd_after: Real,
    pub step_time: Real,
    pub k_u: Real,
    /// Gauss-Markov current: means, rate, noise intensities, speed bound.
    pub cur_vmean: Real,
    pub cur_chimean: Real,
    pub cur_mu: Real,
    pub cur_sv: Real,
    pub cur_schi: Real,
    pub cur_vmax: Real,
    /// Paper force scale.
    pub f_paper: Real,
    /// 1.0 when the random force is on.
    pub rf_on: Real,
    /// `(cos w T, sin w T)` of each random-force term.
    pub rf_rot: [[Real; 2]; 6],
    pub corridor: Real,
}

impl Default for EpisodeConsts {
    fn default() -> Self {
        EpisodeConsts {
            n_total: 1.0,
            path_len: 1.0,
            path_closed: 0.0,
            anti_windup: 1.0,
            u_cmd: 0.0,
            u_cmd_after: 0.0,
            step_time: Real::INFINITY,
            k_u: 0.0,
            cur_vmean: 0.0,
            cur_chimean: 0.0,
            cur_mu: 0.0,
            cur_sv: 0.0,
            cur_schi: 0.0,
            cur_vmax: 0.0,
            f_paper: 0.0,
            rf_on: 0.0,
            rf_rot: [[1.0, 0.0]; 6],
            corridor: 1.0,
        }
    }
}

/// One environment's record: its sampled scenario and its runtime fields.
///
/// Laid out in declaration order on its own cache lines (`repr(C, align(64))`, 768 bytes): a
/// decision step reads the episode constants, the gains, the certificate key and the path's
/// header (the first fields of [`Scenario`] in memory), which are the record's first 352 bytes
/// (six lines), and the rest (the scenario's other draws, the last metrics, the stream ids)
/// only when an episode starts or ends.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[repr(C, align(64))]
pub struct EnvRecord {
    /// What the kernel reads of this episode, set when a lane starts it.
    pub consts: EpisodeConsts,
    /// The gains in use (set between decision steps, read once per block call; see
    /// [`crate::control::PAPER_GAINS`] for the order).
    pub gains: [Real; NUM_GAINS],
    /// Which certificates (bit 0: before, bit 1: after the speed step) were computed for
    /// [`EnvRecord::gains`] in this episode, so unchanged gains are not certified again (0 for
    /// none yet; higher bits are ignored).
    pub cert_key: u64,
    /// What the suite drew for the current episode (its path included).
    pub scenario: Scenario,
    /// Metrics of the environment's last ended episode, saved when a new episode replaced it
    /// (see [`super::last_metrics`]).
    pub last_metrics: [Real; NUM_METRICS],
    /// Stream ids of the episode: `(seed, episode)` chose its draws (docs/model.md section 9).
    pub seed: u64,
    /// Episode number within the environment's stream.
    pub episode: u64,
}

impl Default for EnvRecord {
    /// A fresh record: no episode yet (NaN last metrics), the paper gains.
    fn default() -> Self {
        EnvRecord {
            scenario: Scenario::default(),
            consts: EpisodeConsts::default(),
            last_metrics: [Real::NAN; NUM_METRICS],
            seed: 0,
            episode: 0,
            gains: crate::control::PAPER_GAINS,
            cert_key: 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn what_a_decision_reads_fills_the_records_first_six_lines() {
        let path_end = std::mem::offset_of!(EnvRecord, scenario) + std::mem::offset_of!(Scenario, path) + std::mem::size_of::<crate::path::Path>();
        assert_eq!(std::mem::align_of::<EnvRecord>(), 64);
        assert!(std::mem::offset_of!(EnvRecord, cert_key) < std::mem::offset_of!(EnvRecord, scenario));
        assert!(path_end <= 6 * 64, "the path header ends at byte {path_end}");
    }
}
