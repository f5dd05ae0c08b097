//! The batch engine: N environments in blocks of [`W`] lanes, stepped together.
//!
//! Work is split into chunks of [`CHUNK_BLOCKS`] blocks (64 environments, a few tens of kB:
//! cache-sized) that run on an owned rayon pool, or serially with `threads = 1`; both paths
//! call the same chunk function, and no chunk reads another's state, so results are identical
//! for any thread count. The batch is padded to a multiple of [`W`] with idle lanes (never
//! reported) so every lane runs the same vector code. Nothing is allocated per step: outputs
//! go into caller-provided buffers, inputs come from caller slices.
//!
//! Decision steps ([`Engine::step`]) apply actions or gains, run `decision_periods` control
//! periods, and compute rewards and observations; [`Engine::run_gains`] is the fast path for
//! fixed-gain evaluation (each block runs to the end of its episodes in one go).
//!
//! The module is split by job: [`config`] (configuration and its validation), [`batch`]
//! (the calls over the whole batch, chunked over the thread pool), [`step`] (one decision of
//! one block: gains, rewards, autoreset), [`observe`] (the observation table and its
//! computation), [`trace`] (per-period records of one env), [`snapshot`] (state to bytes and
//! back), [`status`] (typed per-env views for callers outside the crate), [`dispatch`] (the instruction set the block kernels run with) and [`memory`] (sizing
//! and fallible allocation).

mod batch;
mod config;
pub(crate) mod dispatch;
mod memory;
mod observe;
mod snapshot;
mod status;
mod step;
#[cfg(test)]
mod tests;
mod trace;

pub use config::{Autoreset, EngineConfig, RewardWeights};
pub use dispatch::{cap_isa, isa, Isa};
pub use memory::{bytes_needed, check_memory, episode_out_bytes, memory_available, try_vec};
pub use status::{EnvStatus, ScenarioRow};
pub use observe::{OBS_DESCRIPTIONS, OBS_DIM, OBS_NAMES, OBS_SCALES, OBS_UNITS};
pub use trace::{TRACE_DIM, TRACE_NAMES};

use crate::control::*;
use crate::error::{Error, Result};
use crate::kernel::{self, Block, Ctx, W};
use crate::kernel::EnvRecord;
use crate::suite::Suite;
use crate::vehicle::Vehicle;
use crate::Real;

/// Blocks per parallel task.
pub const CHUNK_BLOCKS: usize = 64 / W;

/// Hash of the engine's results on the fixed probe of `examples/results_hash.rs`
/// (observations, rewards, end flags, metrics and scenarios of train/stress x absolute/extended
/// x same-step/next-step autoreset, and `run_gains` on every built-in suite). Update it by hand
/// whenever a change alters floating-point results: `tests/build_id.rs` fails until you do.
pub const RESULTS_HASH: u64 = 0xbf21_ef55_5af2_1bcd;

/// An id of this engine build's floating-point results: `VERSION+RESULTS_HASH.ARCH` (crate
/// version, [`RESULTS_HASH`], target architecture). It changes whenever results change; the
/// instruction set chosen at run time (AVX-512, AVX2, portable) is not part of it, since all
/// three give identical results.
pub fn build_id() -> String {
    format!("{}+{:016x}.{}", env!("CARGO_PKG_VERSION"), RESULTS_HASH, std::env::consts::ARCH)
}

/// Control periods (per worker thread) a polled call simulates between two polls (a few tens
/// of milliseconds of work): see [`Engine::step_polled`].
pub const POLL_PERIODS: u64 = 1 << 21;

/// Periods a lane of [`Engine::run_gains_polled`] advances between two polls at most.
pub const POLL_SLICE: u64 = 1 << 16;

/// What a decision step applies.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    /// Actions, `num_envs * act_dim`, row-major.
    Actions(&'a [Real]),
    /// Absolute gains, `num_envs * NUM_GAINS`, row-major.
    Gains(&'a [Real]),
}

/// Output buffers of a step or reset (each of `num_envs` rows).
pub struct Outputs<'a> {
    /// Observations, `num_envs * OBS_DIM`.
    pub obs: &'a mut [f32],
    /// Rewards.
    pub reward: &'a mut [f32],
    /// Terminated flags.
    pub terminated: &'a mut [bool],
    /// Truncated flags.
    pub truncated: &'a mut [bool],
    /// Last observation of envs reset in this step (same-step mode), `num_envs * OBS_DIM`.
    pub final_obs: &'a mut [f32],
}

/// Per-episode outputs of a step ([`Engine::step_episodes_polled`]), each column-major: column
/// `j` of env `i` at `j * num_envs + i`. Only the rows of the envs concerned are written (the
/// others keep what they held), so the caller reads them through `ended` and `started`.
pub struct EpisodeOut<'a> {
    /// Whether env i's episode ended in this step (`terminated | truncated`).
    pub ended: &'a mut [bool],
    /// Metrics of the episode that ended ([`kernel::METRIC_NAMES`] columns), rows of `ended`.
    pub metrics: &'a mut [Real],
    /// Why it ended ([`kernel::END_REASONS`] code), rows of `ended`.
    pub end_reason: &'a mut [u8],
    /// Whether env i started a new episode in this step (autoreset).
    pub started: &'a mut [bool],
    /// The new episode's scenario ([`crate::suite::SCENARIO_NAMES`] columns), rows of `started`.
    pub scenario: &'a mut [Real],
    /// The new episode's stream seed, rows of `started`.
    pub seed: &'a mut [u64],
    /// The new episode's index in its stream, rows of `started`.
    pub episode: &'a mut [u64],
}

/// Number of scenario values per episode ([`crate::suite::SCENARIO_NAMES`]).
pub const NUM_SCENARIO: usize = crate::suite::SCENARIO_NAMES.len();

struct Shared<'a> {
    suite: &'a Suite,
    vehicles: &'a [Vehicle],
    suite_vehicle: u16,
    map: &'a ActionMap,
    cfg: &'a EngineConfig,
    ctx: Ctx,
    n: usize,
}

/// N environments of one suite.
pub struct Engine {
    cfg: EngineConfig,
    map: ActionMap,
    suite: Suite,
    vehicles: Vec<Vehicle>,
    suite_vehicle: u16,
    n: usize,
    blocks: Vec<Block>,
    scen: Vec<EnvRecord>,
    pool: Option<rayon::ThreadPool>,
    pool_pid: u32,
    threads: usize,
    ctx: Ctx,
    seeded: bool,
    closed: bool,
    /// A polled `step` or `reset` stopped part way through the batch (see
    /// [`Engine::step_polled`]): `step` refuses until the next complete `reset`.
    interrupted: bool,
    control_steps: u64,
}

/// Whether the process forked since the pool was built (rayon's threads do not survive fork).
fn forked(pid: u32) -> bool {
    std::process::id() != pid
}

impl Engine {
    /// A new engine of `n` environments (not reset yet).
    pub fn new(suite: Suite, n: usize, cfg: EngineConfig) -> Result<Engine> {
        if n == 0 || n > 1 << 26 {
            return Err(Error::config("<engine>", "num_envs", format!("must be in [1, 2^26], got {n}")));
        }
        if cfg.decision_periods == 0 || cfg.decision_periods > 100_000 {
            return Err(Error::config("<engine>", "decision_periods", format!("must be in [1, 100000], got {}", cfg.decision_periods)));
        }
        if let Some(t) = cfg.threads {
            if t == 0 || t > 1024 {
                return Err(Error::config("<engine>", "threads", format!("must be in [1, 1024], got {t}")));
            }
        }
        let rw = cfg.reward;
        for (name, v) in [("cross_track", rw.cross_track), ("heading", rw.heading), ("rudder", rw.rudder), ("divergence", rw.divergence)] {
            if !(0.0..=1e6).contains(&v) {
                return Err(Error::config("<engine>", &format!("reward_weights.{name}"), format!("must be in [0, 1e6], got {v}")));
            }
        }
        let map = ActionMap::new(cfg.action_mode, cfg.ranges, cfg.residual_scale)?;
        check_memory(&format!("<engine>: num_envs = {n} of suite `{}`", suite.name), bytes_needed(&suite, n))?;
        let threads = cfg.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
        let pool = if threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("rovtune-{i}"))
                    .build()
                    .map_err(|e| Error::State(format!("cannot start the thread pool: {e}")))?,
            )
        } else {
            None
        };
        let nb = n.div_ceil(W);
        let ctx = Ctx::new(suite.control_period, suite.substeps, cfg.controller);
        let vehicles = vec![suite.vehicle.clone()];
        let blocks = try_vec(nb, Block::default(), "<engine>: state")?;
        let fresh = EnvRecord::default();
        let scen = try_vec(nb * W, fresh, "<engine>: scenario records")?;
        Ok(Engine {
            cfg,
            map,
            suite,
            vehicles,
            suite_vehicle: 0,
            n,
            blocks,
            scen,
            pool,
            pool_pid: std::process::id(),
            threads,
            ctx,
            seeded: false,
            closed: false,
            interrupted: false,
            control_steps: 0,
        })
    }

    /// Control periods simulated so far, summed over the environments (one period of one
    /// running vehicle counts one; steps that only reset an env and the idle rest of a decision
    /// after an episode ended count nothing). Benchmarks divide this by the time taken.
    pub fn control_steps(&self) -> u64 {
        self.control_steps
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.n
    }
    /// Actions per environment.
    pub fn act_dim(&self) -> usize {
        self.cfg.action_mode.dim()
    }
    /// Worker threads in use.
    pub fn threads(&self) -> usize {
        if self.pool.is_some() && !forked(self.pool_pid) {
            self.threads
        } else {
            1
        }
    }
    /// Whether the process forked after the pool was built (then the engine runs serially).
    pub fn is_forked(&self) -> bool {
        self.pool.is_some() && forked(self.pool_pid)
    }
    /// The configuration.
    pub fn config(&self) -> &EngineConfig {
        &self.cfg
    }
    /// The action mapping.
    pub fn action_map(&self) -> &ActionMap {
        &self.map
    }
    /// The suite new episodes are drawn from.
    pub fn suite(&self) -> &Suite {
        &self.suite
    }
    /// Decision steps of a full episode.
    pub fn max_decisions(&self) -> u32 {
        self.suite.samples().div_ceil(self.cfg.decision_periods)
    }
    /// Bytes of simulation state per environment (the `kernel::Block` share of one env: what
    /// the kernel updates every control period and the observation's look-ahead cache,
    /// docs/CONVENTIONS.md "State layout"). The per-episode constants, the last episode's
    /// metrics and the path live beside it in the env's [`EnvRecord`]
    /// ([`Engine::scenario_bytes_per_env`] plus the path's pieces).
    pub fn state_bytes_per_env() -> usize {
        std::mem::size_of::<Block>() / W
    }
    /// Fixed bytes of an env's [`EnvRecord`] (read once per block call, not every
    /// period), without the path's heap-allocated pieces (56 bytes each: `size_of::<Piece>()`).
    pub fn scenario_bytes_per_env() -> usize {
        std::mem::size_of::<EnvRecord>()
    }
    /// Metrics of each env's last ended episode ([`kernel::METRIC_NAMES`] order; NaN before
    /// any episode ended).
    pub fn last_metrics(&self) -> Vec<[Real; kernel::NUM_METRICS]> {
        let t = self.ctx.t;
        self.visit(|_, b, l, sc| kernel::last_metrics(b, l, sc, t))
    }
    /// Use `suite` for episodes started from now on. The control period and substeps must
    /// match the engine's.
    pub fn set_suite(&mut self, suite: Suite) -> Result<()> {
        self.check_open()?;
        if suite.control_period != self.suite.control_period || suite.substeps != self.suite.substeps {
            return Err(Error::config(
                "<overrides>",
                "control_period",
                "control_period and substeps cannot change within an engine (create a new one)",
            ));
        }
        match self.vehicles.iter().position(|v| *v == suite.vehicle) {
            Some(i) => self.suite_vehicle = i as u16,
            None => {
                if self.vehicles.len() >= u16::MAX as usize {
                    return Err(Error::State("too many distinct vehicles in one engine".into()));
                }
                self.vehicles.push(suite.vehicle.clone());
                self.suite_vehicle = (self.vehicles.len() - 1) as u16;
            }
        }
        self.suite = suite;
        Ok(())
    }
    /// Release the thread pool; later calls fail with [`Error::State`].
    pub fn close(&mut self) {
        self.pool = None;
        self.closed = true;
    }
    fn check_open(&self) -> Result<()> {
        if self.closed {
            Err(Error::State("the engine is closed".into()))
        } else {
            Ok(())
        }
    }
    fn check_out(&self, out: &Outputs) -> Result<()> {
        let n = self.n;
        if out.obs.len() != n * OBS_DIM
            || out.final_obs.len() != n * OBS_DIM
            || out.reward.len() != n
            || out.terminated.len() != n
            || out.truncated.len() != n
        {
            return Err(Error::action("outputs", "buffer sizes do not match num_envs"));
        }
        Ok(())
    }

    /// The shared read-only context, the pool and the mutable state, borrowed apart.
    fn parts(&mut self) -> (Shared<'_>, Option<&rayon::ThreadPool>, &mut [Block], &mut [EnvRecord]) {
        let pool = if forked(self.pool_pid) { None } else { self.pool.as_ref() };
        let Engine { cfg, map, suite, vehicles, suite_vehicle, n, ctx, blocks, scen, .. } = self;
        (Shared { suite, vehicles, suite_vehicle: *suite_vehicle, map, cfg, ctx: *ctx, n: *n }, pool, blocks, scen)
    }

    fn shared(&self) -> Shared<'_> {
        let Engine { cfg, map, suite, vehicles, suite_vehicle, n, ctx, .. } = self;
        Shared { suite, vehicles, suite_vehicle: *suite_vehicle, map, cfg, ctx: *ctx, n: *n }
    }

    /// Per-env view of the blocks: `f(env, block, lane, scenario)`.
    pub(crate) fn visit<T>(&self, mut f: impl FnMut(usize, &Block, usize, &EnvRecord) -> T) -> Vec<T> {
        (0..self.n).map(|i| f(i, &self.blocks[i / W], i % W, &self.scen[i])).collect()
    }

    /// Path of env `env` sampled at `n` points.
    pub fn path_points(&self, env: usize, n: usize) -> Result<Vec<[Real; 2]>> {
        if env >= self.n {
            return Err(Error::action("env", format!("must be < num_envs = {}, got {env}", self.n)));
        }
        if !(2..=1_000_000).contains(&n) {
            return Err(Error::action("n", format!("must be in [2, 1e6], got {n}")));
        }
        Ok(self.scen[env].scenario.path.points(n))
    }

    /// The control period T (s).
    pub fn control_period(&self) -> Real {
        self.ctx.t
    }
}
