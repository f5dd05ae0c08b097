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

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::certify;
use crate::control::*;
use crate::error::{Error, Result};
use crate::kernel::{self, Block, Coeffs, Ctx, Sample, W};
use crate::math;
use crate::simd::Mk;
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

/// Names of the per-sample values of [`Engine::trace_rows`] (one row per control period).
pub const TRACE_NAMES: [&str; 25] = [
    "t", "x", "y", "psi", "u", "v", "r", "s", "l_t", "l_n", "psi_sf", "kappa", "beta", "psi_ws", "psi_a", "heading_error", "e_dot",
    "integral", "o", "rudder", "tau_x", "V_t", "current_x", "current_y", "u_cmd",
];
/// Values per trace row.
pub const TRACE_DIM: usize = TRACE_NAMES.len();

/// Bytes an engine of `n` environments of `suite` needs: the block state, the scenario
/// records, each environment's path buffer sized for the suite's longest path, and the
/// caller's per-step buffers (observations and final observations, rewards, end flags, the
/// input copy of the binding). Saturates at `u64::MAX`.
pub fn bytes_needed(suite: &Suite, n: usize) -> u64 {
    let nb = n.div_ceil(W) as u128;
    let block = std::mem::size_of::<Block>() as u128;
    let record = std::mem::size_of::<EnvRecord>() as u128 + suite.max_pieces() as u128 * std::mem::size_of::<crate::path::Piece>() as u128;
    let io = (2 * OBS_DIM * std::mem::size_of::<f32>() + std::mem::size_of::<f32>() + 2 + NUM_GAINS * std::mem::size_of::<Real>()) as u128;
    let total = nb * block + nb * W as u128 * record + n as u128 * io;
    total.min(u64::MAX as u128) as u64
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

/// Observation entries (names; see the environment docs for scales).
pub const OBS_NAMES: [&str; 28] = [
    "cross_track",
    "along_track",
    "heading_error",
    "course_error",
    "yaw_rate",
    "surge_error",
    "u_cmd",
    "sway_speed",
    "ground_speed",
    "curvature",
    "curvature_10m",
    "curvature_25m",
    "current_along",
    "current_across",
    "interval_cross_track",
    "interval_saturation",
    "integral_term",
    "progress",
    "gain_K",
    "gain_lambda",
    "gain_Ge",
    "gain_Gu",
    "gain_Kp",
    "gain_KI",
    "gain_KD",
    "gain_k_N",
    "gain_psi_l",
    "certified",
];
/// Observation size.
pub const OBS_DIM: usize = OBS_NAMES.len();
/// Unit of each observation entry's value before scaling (parallel to [`OBS_NAMES`]).
pub const OBS_UNITS: [&str; OBS_DIM] = [
    "m",
    "m",
    "rad",
    "rad",
    "rad/s",
    "m/s",
    "m/s",
    "m/s",
    "m/s",
    "1/m",
    "1/m",
    "1/m",
    "m/s",
    "m/s",
    "m",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
    "-",
];
/// Scale of each observation entry: entry = value / scale, then clamped to [-10, 10]
/// (as `observe_block` computes them).
pub const OBS_SCALES: [Real; OBS_DIM] = [
    10.0,
    10.0,
    math::PI,
    math::PI,
    0.5,
    1.0,
    2.0,
    0.5,
    2.0,
    0.1,
    0.1,
    0.1,
    0.5,
    0.5,
    10.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
    1.0,
];
/// What each observation entry is.
pub const OBS_DESCRIPTIONS: [&str; OBS_DIM] = [
    "l_n, Serret-Frenet cross-track error (> 0: starboard of the path)",
    "l_t, along-track error to the virtual target",
    "heading error e fed to the controller",
    "course error psi_ws (over-ground course minus path tangent)",
    "yaw rate r",
    "u_cmd - u",
    "commanded surge speed",
    "sway speed v",
    "over-ground speed V_t",
    "path curvature at the virtual target (> 0 turns right)",
    "path curvature 10 m ahead",
    "path curvature 25 m ahead",
    "current component along the path tangent",
    "current component across the path",
    "mean |l_n| over the last decision interval",
    "fraction of saturated rudder samples in the last decision interval",
    "KI * integral of e as a fraction of the rudder limit",
    "elapsed fraction of the episode",
    "gain K in use, normalised to [-1, 1] over its range",
    "gain lambda in use, normalised to [-1, 1] over its range",
    "gain Ge in use, normalised to [-1, 1] over its range",
    "gain Gu in use, normalised to [-1, 1] over its range",
    "gain Kp in use, normalised to [-1, 1] over its range",
    "gain KI in use, normalised to [-1, 1] over its range",
    "gain KD in use, normalised to [-1, 1] over its range",
    "gain k_N in use, normalised to [-1, 1] over its range",
    "gain psi_l in use, normalised to [-1, 1] over its range",
    "1 when the gains in use are certified (stability region), else 0",
];

/// Autoreset semantics (Gymnasium's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autoreset {
    /// An env that ended is reset by the next step (its action ignored, reward 0).
    NextStep,
    /// An env that ends is reset in the same step; its last observation goes to `final_obs`.
    SameStep,
    /// Ended envs stay ended until reset with a mask.
    Disabled,
}

/// Reward weights: `reward = -(w_ct sum|l_n| T + w_h sum e^2 T + w_d sum d^2 T) / (P T)` over
/// the `P` control periods of a decision step, minus `w_div corridor (remaining time) / (P T)`
/// when the episode ends by divergence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardWeights {
    /// Weight of the cross-track error (1/m).
    pub cross_track: Real,
    /// Weight of the squared heading error (1/rad^2).
    pub heading: Real,
    /// Weight of the squared rudder angle (1/rad^2).
    pub rudder: Real,
    /// Weight of the divergence penalty.
    pub divergence: Real,
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights { cross_track: 1.0, heading: 0.1, rudder: 0.01, divergence: 1.0 }
    }
}

/// Engine configuration (validated by [`Engine::new`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EngineConfig {
    /// Worker threads (`None`: all cores; 1: serial).
    pub threads: Option<usize>,
    /// Control periods per decision step.
    pub decision_periods: u32,
    /// Action mapping.
    pub action_mode: ActionMode,
    /// Gain ranges.
    pub ranges: [GainRange; NUM_GAINS],
    /// Residual mode scale.
    pub residual_scale: Real,
    /// Heading controller.
    pub controller: Controller,
    /// Autoreset semantics.
    pub autoreset: Autoreset,
    /// Reward weights.
    pub reward: RewardWeights,
    /// Project mapped actions into the certified region (bisection towards the paper gains).
    pub project_certified: bool,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            threads: None,
            decision_periods: 10,
            action_mode: ActionMode::Absolute,
            ranges: DEFAULT_RANGES,
            residual_scale: 0.5,
            controller: Controller::Fuzzy,
            autoreset: Autoreset::NextStep,
            reward: RewardWeights::default(),
            project_certified: false,
        }
    }
}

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
    /// Bytes of simulation state per environment that the kernel updates every control
    /// period (the [`Block`] share of one env). The per-episode constants, the last episode's
    /// metrics and the path live beside it in the env's [`EnvRecord`]
    /// ([`Engine::scenario_bytes_per_env`] plus the path's pieces).
    pub fn state_bytes_per_env() -> usize {
        std::mem::size_of::<Block>() / W
    }
    /// Fixed bytes of an env's [`EnvRecord`] record (read once per block call, not every
    /// period), without the path's heap-allocated pieces (40 bytes each).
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
        let sh = Shared {
            suite: &self.suite,
            vehicles: &self.vehicles,
            suite_vehicle: self.suite_vehicle,
            map: &self.map,
            cfg: &self.cfg,
            ctx: self.ctx,
            n: self.n,
        };
        (sh, pool, &mut self.blocks, &mut self.scen)
    }

    fn shared(&self) -> Shared<'_> {
        Shared {
            suite: &self.suite,
            vehicles: &self.vehicles,
            suite_vehicle: self.suite_vehicle,
            map: &self.map,
            cfg: &self.cfg,
            ctx: self.ctx,
            n: self.n,
        }
    }

    /// Start new episodes in the envs selected by `mask` (all if `None`). With `seeds`, env i
    /// restarts its stream at episode 0 with `seeds[i]`; without, it goes on to its next episode.
    pub fn reset(&mut self, seeds: Option<&[u64]>, mask: Option<&[bool]>, obs: &mut [f32]) -> Result<()> {
        self.reset_polled(seeds, None, mask, obs, &mut || false, usize::MAX).map(|_| ())
    }

    /// [`Engine::reset`] that starts env i at episode `episodes[i]` of stream `seeds[i]` (the
    /// episode is drawn directly from `(seed, episode)`: any index costs the same).
    pub fn reset_episodes(&mut self, seeds: &[u64], episodes: &[u64], mask: Option<&[bool]>, obs: &mut [f32]) -> Result<()> {
        self.reset_polled(Some(seeds), Some(episodes), mask, obs, &mut || false, usize::MAX).map(|_| ())
    }

    /// Chunks per poll when each env of the call runs `periods` control periods.
    pub fn chunks_per_poll(&self, periods: u64) -> usize {
        let per_chunk = (CHUNK_BLOCKS * W) as u64 * periods.max(1);
        ((POLL_PERIODS * self.threads() as u64) / per_chunk).max(1) as usize
    }

    /// [`Engine::reset`] / [`Engine::reset_episodes`] in groups of `group` chunks, asking
    /// `poll()` between groups whether to stop. Returns `Ok(false)` when `poll` stopped it:
    /// the envs of the groups done are reset, the others are not, and [`Engine::step`]
    /// refuses until a reset completes.
    pub fn reset_polled(
        &mut self,
        seeds: Option<&[u64]>,
        episodes: Option<&[u64]>,
        mask: Option<&[bool]>,
        obs: &mut [f32],
        poll: &mut dyn FnMut() -> bool,
        group: usize,
    ) -> Result<bool> {
        self.check_open()?;
        let n = self.n;
        if let Some(s) = seeds {
            if s.len() != n {
                return Err(Error::action("seeds", format!("expected {n} seeds, got {}", s.len())));
            }
        }
        if let Some(e) = episodes {
            if e.len() != n || seeds.is_none() {
                return Err(Error::action("episodes", format!("expected {n} episode indices (with seeds), got {}", e.len())));
            }
        }
        if let Some(m) = mask {
            if m.len() != n {
                return Err(Error::action("mask", format!("expected {n} entries, got {}", m.len())));
            }
        }
        if obs.len() != n * OBS_DIM {
            return Err(Error::action("obs", "buffer size does not match num_envs"));
        }
        let first = !self.seeded;
        self.seeded = true;
        let obs_ptr = SyncPtr(obs.as_mut_ptr());
        let (sh, pool, blocks, scen) = self.parts();
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, |ci, blocks, scen| {
            let obs = obs_ptr;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                for l in 0..W {
                    let i = base + l;
                    if i >= sh.n || !mask.is_none_or(|m| m[i]) {
                        continue;
                    }
                    let (seed, episode) = match seeds {
                        Some(s) => (s[i], episodes.map_or(0, |e| e[i])),
                        None if first => (i as u64, 0),
                        None => (scen[bi * W + l].seed, scen[bi * W + l].episode + 1),
                    };
                    reset_one(b, l, &mut scen[bi * W + l], &sh, seed, episode);
                }
                let rows = observe_block(b, &scen[bi * W..bi * W + W], &sh, None);
                for l in 0..W {
                    let i = base + l;
                    if i < sh.n && mask.is_none_or(|m| m[i]) {
                        // Safety: each env index i is written by exactly one chunk.
                        unsafe { std::ptr::copy_nonoverlapping(rows[l].as_ptr(), obs.0.add(i * OBS_DIM), OBS_DIM) };
                    }
                }
            }
        });
        self.interrupted = !complete;
        Ok(complete)
    }

    fn validate_input(&self, input: Input) -> Result<()> {
        let n = self.n;
        match input {
            Input::Actions(a) => {
                let d = self.act_dim();
                if a.len() != n * d {
                    return Err(Error::action("actions", format!("expected shape ({n}, {d}), got {} values", a.len())));
                }
                if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                    return Err(Error::action("actions", format!("env {} action {} is {} (actions must be finite)", i / d, i % d, a[i])));
                }
            }
            Input::Gains(g) => {
                if g.len() != n * NUM_GAINS {
                    return Err(Error::action("gains", format!("expected shape ({n}, {NUM_GAINS}), got {} values", g.len())));
                }
                for (i, row) in g.chunks(NUM_GAINS).enumerate() {
                    check_gains(row, i)?;
                }
            }
        }
        Ok(())
    }

    /// One decision step: apply `input`, simulate `decision_periods` control periods, write
    /// observations, rewards and end flags. Invalid input changes nothing.
    pub fn step(&mut self, input: Input, out: Outputs) -> Result<()> {
        self.step_polled(input, out, &mut || false, usize::MAX).map(|_| ())
    }

    /// [`Engine::step`] in groups of `group` chunks ([`Engine::chunks_per_poll`]), asking
    /// `poll()` between groups whether to stop (the binding checks for Ctrl-C there). Returns
    /// `Ok(false)` when stopped: the envs of the groups done have advanced by the decision and
    /// the others have not, their outputs are only partly written, and `step` refuses with
    /// [`Error::State`] until a [`Engine::reset`] completes. The results of a complete call do
    /// not depend on `group`.
    pub fn step_polled(&mut self, input: Input, out: Outputs, poll: &mut dyn FnMut() -> bool, group: usize) -> Result<bool> {
        self.check_open()?;
        if !self.seeded {
            return Err(Error::State("step() before reset()".into()));
        }
        if self.interrupted {
            return Err(Error::State("an earlier step() or reset() was interrupted part way through the batch: call reset() (with seeds to restart the streams) before stepping again".into()));
        }
        self.check_out(&out)?;
        self.validate_input(input)?;
        let ptrs = OutPtrs {
            obs: SyncPtr(out.obs.as_mut_ptr()),
            reward: SyncPtr(out.reward.as_mut_ptr()),
            term: SyncPtr(out.terminated.as_mut_ptr()),
            trunc: SyncPtr(out.truncated.as_mut_ptr()),
            final_obs: SyncPtr(out.final_obs.as_mut_ptr()),
        };
        let act_dim = self.act_dim();
        let periods = AtomicU64::new(0);
        let (sh, pool, blocks, scen) = self.parts();
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, |ci, blocks, scen| {
            let p = &ptrs;
            let mut done = 0;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                let sc = &mut scen[bi * W..bi * W + W];
                let res = step_block(b, sc, &sh, base, input, act_dim);
                done += res.periods;
                for l in 0..W {
                    let i = base + l;
                    if i >= sh.n {
                        continue;
                    }
                    // Safety: env i belongs to this chunk only.
                    unsafe {
                        std::ptr::copy_nonoverlapping(res.obs[l].as_ptr(), p.obs.0.add(i * OBS_DIM), OBS_DIM);
                        *p.reward.0.add(i) = res.reward[l];
                        *p.term.0.add(i) = res.term[l];
                        *p.trunc.0.add(i) = res.trunc[l];
                        if res.reset_now[l] {
                            std::ptr::copy_nonoverlapping(res.final_obs[l].as_ptr(), p.final_obs.0.add(i * OBS_DIM), OBS_DIM);
                        }
                    }
                }
            }
            periods.fetch_add(done, Ordering::Relaxed);
        });
        self.control_steps += periods.into_inner();
        self.interrupted = !complete;
        Ok(complete)
    }

    /// Hold `gains` (`num_envs * NUM_GAINS`) fixed and run every running env to the end of its
    /// episode (no autoreset). Invalid gains change nothing.
    pub fn run_gains(&mut self, gains: &[Real]) -> Result<()> {
        self.run_gains_polled(gains, u64::MAX, &mut || false, usize::MAX).map(|_| ())
    }

    /// [`Engine::run_gains`] in passes: each pass advances every running env by at most
    /// `slice` control periods, in groups of `group` chunks, and `poll()` is asked between
    /// groups whether to stop. Returns `Ok(false)` when stopped: every env is at the boundary
    /// of a control period (no half-done period), and calling `run_gains` again with the same
    /// gains finishes the episodes with the same results as an uninterrupted call (which do
    /// not depend on `slice` or `group` either).
    pub fn run_gains_polled(&mut self, gains: &[Real], slice: u64, poll: &mut dyn FnMut() -> bool, group: usize) -> Result<bool> {
        self.check_open()?;
        if !self.seeded {
            return Err(Error::State("run_gains() before reset()".into()));
        }
        self.validate_input(Input::Gains(gains))?;
        if slice == 0 {
            return Err(Error::action("slice", "must be >= 1"));
        }
        loop {
            let (done, complete) = self.run_gains_pass(gains, slice, poll, group);
            if !complete {
                return Ok(false);
            }
            if done {
                return Ok(true);
            }
            if poll() {
                return Ok(false);
            }
        }
    }

    /// One pass of [`Engine::run_gains_polled`]: (every env done, pass complete).
    fn run_gains_pass(&mut self, gains: &[Real], slice: u64, poll: &mut dyn FnMut() -> bool, group: usize) -> (bool, bool) {
        let periods = AtomicU64::new(0);
        let left = std::sync::atomic::AtomicBool::new(false);
        let (sh, pool, blocks, scen) = self.parts();
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, |ci, blocks, scen| {
            let mut done = 0;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                let sc = &mut scen[bi * W..bi * W + W];
                let mut running = [false; W];
                for l in 0..W {
                    let i = base + l;
                    if i < sh.n && !b.done[l] {
                        set_gains(b, l, &mut sc[l], &gains[i * NUM_GAINS..(i + 1) * NUM_GAINS], &sh);
                        running[l] = true;
                    }
                }
                if !running.iter().any(|r| *r) {
                    continue;
                }
                let k0 = b.k;
                let c = Coeffs::gather(sh.vehicles, b, sc);
                run_block(b, sc, &c, &sh.ctx, &mut running, slice);
                done += periods_since(b, &k0);
                if running.iter().any(|r| *r) {
                    left.store(true, Ordering::Relaxed);
                }
            }
            periods.fetch_add(done, Ordering::Relaxed);
        });
        self.control_steps += periods.into_inner();
        (!left.into_inner() && complete, complete)
    }

    /// Per-env view of the blocks: `f(env, block, lane, scenario)`.
    pub fn visit<T>(&self, mut f: impl FnMut(usize, &Block, usize, &EnvRecord) -> T) -> Vec<T> {
        (0..self.n).map(|i| f(i, &self.blocks[i / W], i % W, &self.scen[i])).collect()
    }

    /// Mutable access to one env's lane (tests and traces).
    pub fn lane_mut(&mut self, env: usize) -> (&mut Block, usize, &EnvRecord) {
        (&mut self.blocks[env / W], env % W, &self.scen[env])
    }

    /// Observations of every env at its current state.
    pub fn observe(&mut self, obs: &mut [f32]) -> Result<()> {
        if obs.len() != self.n * OBS_DIM {
            return Err(Error::action("obs", "buffer size does not match num_envs"));
        }
        let sh = self.shared();
        for (bi, b) in self.blocks.iter().enumerate() {
            let mut bb = b.clone();
            let rows = observe_block(&mut bb, &self.scen[bi * W..bi * W + W], &sh, None);
            for l in 0..W {
                let i = bi * W + l;
                if i < self.n {
                    obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&rows[l]);
                }
            }
        }
        Ok(())
    }

    /// Guidance values at the current state of every env: `(l_t, l_n, heading error, u_cmd,
    /// current_x, current_y)`.
    pub fn current_samples(&self) -> Vec<[Real; 6]> {
        let sh = self.shared();
        let mut out = Vec::with_capacity(self.n);
        for (bi, b) in self.blocks.iter().enumerate() {
            let mut bb = b.clone();
            let sc = &self.scen[bi * W..bi * W + W];
            let c = Coeffs::gather(sh.vehicles, &bb, sc);
            let mut smp = Sample::default();
            kernel::path_pass(&mut bb, sc, Mk([!0; W]), &mut smp);
            let _ = kernel::guidance_pass(&bb, &c, &sh.ctx, &mut smp);
            for l in 0..W {
                if bi * W + l < self.n {
                    out.push([smp.l_t[l], smp.l_n[l], smp.e[l], smp.u_cmd[l], smp.vcx[l], smp.vcy[l]]);
                }
            }
        }
        out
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

    /// One sample of env 0's episode recorded per control period until it ends, with fixed
    /// gains: `(block state before the period, sample values)` for each period.
    pub fn trace(&mut self, env: usize, gains: &[Real]) -> Result<Vec<(Block, Sample, Real)>> {
        check_gains(gains, env)?;
        let (bi, l) = (env / W, env % W);
        let (sh, _, blocks, scen) = self.parts();
        let b = &mut blocks[bi];
        set_gains(b, l, &mut scen[bi * W + l], gains, &sh);
        let sc = &scen[bi * W..bi * W + W];
        let c = Coeffs::gather(sh.vehicles, b, sc);
        let mut running = [false; W];
        running[l] = !b.done[l];
        let mut smp = Sample::default();
        let mut rows = Vec::with_capacity(sc[l].consts.n_total.min(1e7) as usize);
        while running[l] {
            let before = b.clone();
            kernel::period(b, sc, &c, &sh.ctx, &running, &mut smp);
            // the integrator sum the controller used for this sample
            rows.push((before, smp, b.integ[l]));
            running[l] = !b.done[l];
        }
        Ok(rows)
    }
}

impl Engine {
    /// One row of [`TRACE_NAMES`] values per control period of env `env`'s episode until it
    /// ends, with fixed `gains`; `poll()` is asked every [`POLL_SLICE`] periods whether to
    /// stop (`Ok(None)`: the env is left at a period boundary). The rows' memory is checked
    /// before anything is allocated ([`Error::Memory`]).
    pub fn trace_rows(&mut self, env: usize, gains: &[Real], poll: &mut dyn FnMut() -> bool) -> Result<Option<Vec<[Real; TRACE_DIM]>>> {
        check_gains(gains, env)?;
        if env >= self.n {
            return Err(Error::action("env", format!("must be < num_envs = {}, got {env}", self.n)));
        }
        let (bi, l) = (env / W, env % W);
        let left = (self.scen[env].consts.n_total - self.blocks[bi].k[l]).max(0.0) as u64;
        // the rows here and the caller's copy of them
        check_memory("the trace", left.saturating_mul(2 * (TRACE_DIM * std::mem::size_of::<Real>()) as u64))?;
        let mut rows = Vec::new();
        rows.try_reserve_exact(left as usize).map_err(|e| Error::Memory { needed: left * (TRACE_DIM * 8) as u64, msg: format!("the trace: {e}") })?;
        let (sh, _, blocks, scen) = self.parts();
        let b = &mut blocks[bi];
        set_gains(b, l, &mut scen[bi * W + l], gains, &sh);
        let sc = &scen[bi * W..bi * W + W];
        let c = Coeffs::gather(sh.vehicles, b, sc);
        let mut running = [false; W];
        running[l] = !b.done[l];
        let mut smp = Sample::default();
        let t = sh.ctx.t;
        while running[l] {
            if rows.len() as u64 % POLL_SLICE == POLL_SLICE - 1 && poll() {
                return Ok(None);
            }
            let (k, x, y, psi, u, v, r, s) = (b.k[l], b.x[l], b.y[l], b.psi[l], b.u[l], b.v[l], b.r[l], b.s[l]);
            kernel::period(b, sc, &c, &sh.ctx, &running, &mut smp);
            let m = &smp;
            rows.push([
                k * t,
                x,
                y,
                psi,
                u,
                v,
                r,
                s,
                m.l_t[l],
                m.l_n[l],
                m.psi_sf[l],
                m.kappa[l],
                math::wrap(m.psi_ws[l] + m.psi_sf[l] - psi),
                m.psi_ws[l],
                m.psi_a[l],
                m.e[l],
                m.e_dot[l],
                b.integ[l],
                m.o[l],
                m.d[l],
                m.tau_x[l],
                m.vt[l],
                m.vcx[l],
                m.vcy[l],
                m.u_cmd[l],
            ]);
            running[l] = !b.done[l];
        }
        Ok(Some(rows))
    }
}

/// Run `f(chunk index, blocks, scenarios)` on every chunk, on the pool when there is one,
/// serially otherwise: one code path for both.
fn for_chunks<F>(pool: Option<&rayon::ThreadPool>, blocks: &mut [Block], scen: &mut [EnvRecord], f: F)
where
    F: Fn(usize, &mut [Block], &mut [EnvRecord]) + Sync + Send,
{
    match pool {
        Some(p) => p.install(|| {
            blocks.par_chunks_mut(CHUNK_BLOCKS).zip(scen.par_chunks_mut(CHUNK_BLOCKS * W)).enumerate().for_each(|(i, (b, s))| f(i, b, s))
        }),
        None => blocks.chunks_mut(CHUNK_BLOCKS).zip(scen.chunks_mut(CHUNK_BLOCKS * W)).enumerate().for_each(|(i, (b, s))| f(i, b, s)),
    }
}

/// [`for_chunks`] in groups of `group` chunks with `poll()` asked between groups (never with
/// a single group); `false` when `poll` stopped it. Chunk indices are global, so the work of
/// each chunk does not depend on the grouping.
fn for_chunks_polled<F>(pool: Option<&rayon::ThreadPool>, blocks: &mut [Block], scen: &mut [EnvRecord], group: usize, poll: &mut dyn FnMut() -> bool, f: F) -> bool
where
    F: Fn(usize, &mut [Block], &mut [EnvRecord]) + Sync + Send,
{
    let nchunks = blocks.len().div_ceil(CHUNK_BLOCKS);
    if group >= nchunks {
        for_chunks(pool, blocks, scen, f);
        return true;
    }
    let f = &f;
    let mut first = 0;
    for (bg, sg) in blocks.chunks_mut(group * CHUNK_BLOCKS).zip(scen.chunks_mut(group * CHUNK_BLOCKS * W)) {
        if first > 0 && poll() {
            return false;
        }
        let off = first;
        for_chunks(pool, bg, sg, move |ci, b, s| f(off + ci, b, s));
        first += group;
    }
    true
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Snapshot {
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

#[derive(Clone, Copy)]
struct SyncPtr<T>(*mut T);
unsafe impl<T> Send for SyncPtr<T> {}
unsafe impl<T> Sync for SyncPtr<T> {}

struct OutPtrs {
    obs: SyncPtr<f32>,
    reward: SyncPtr<f32>,
    term: SyncPtr<bool>,
    trunc: SyncPtr<bool>,
    final_obs: SyncPtr<f32>,
}

struct BlockResult {
    obs: [[f32; OBS_DIM]; W],
    final_obs: [[f32; OBS_DIM]; W],
    reward: [f32; W],
    term: [bool; W],
    trunc: [bool; W],
    reset_now: [bool; W],
    /// Control periods the block's running lanes simulated.
    periods: u64,
}

/// Periods simulated by the lanes of `b` since their sample indices were `k0` (a period
/// advances the index of every lane it runs, and only those).
fn periods_since(b: &Block, k0: &kernel::Lane) -> u64 {
    (0..W).map(|l| (b.k[l] - k0[l]).max(0.0) as u64).sum()
}

/// Set lane `l`'s gains (episode `sc`) and certify them unless nothing changed.
fn set_gains(b: &mut Block, l: usize, sc: &mut EnvRecord, g: &[Real], sh: &Shared) {
    let mut gv = [0.0; NUM_GAINS];
    gv.copy_from_slice(&g[..NUM_GAINS]);
    sc.gains = gv;
    let (u_cmd, u_after) = (sc.consts.u_cmd, sc.consts.u_cmd_after);
    let veh = &sh.vehicles[b.vehicle[l] as usize];
    let c = sh.cfg.controller;
    // FNV-1a over the bits of everything the certificate depends on
    let mut key: u64 = 0xcbf2_9ce4_8422_2325;
    for x in gv.iter().chain([u_cmd, u_after, b.vehicle[l] as Real].iter()) {
        key = (key ^ x.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
    }
    let key = key | 1; // 0 means "none yet"
    if sc.cert_key == key {
        return; // same gains, speeds and vehicle as last time: same certificate
    }
    sc.cert_key = key;
    let cert = |u: Real| if certify::certified(veh, u, &gv, c) { 1.0 } else { 0.0 };
    b.certified[l] = cert(u_cmd);
    b.certified_after[l] = if u_after == u_cmd { b.certified[l] } else { cert(u_after) };
}

/// Move `g` towards the paper gains (in normalised coordinates) until it is certified at
/// speed `u` (bisection, 10 steps); unchanged if already certified or if the paper gains are
/// not certified either.
fn project(g: &mut [Real; NUM_GAINS], veh: &Vehicle, u: Real, sh: &Shared) {
    let c = sh.cfg.controller;
    if certify::certified(veh, u, g, c) || !certify::certified(veh, u, &PAPER_GAINS, c) {
        return;
    }
    let z: [Real; NUM_GAINS] = std::array::from_fn(|i| sh.map.to_unit(i, g[i]));
    let zp = sh.map.paper_unit;
    let (mut lo, mut hi) = (0.0, 1.0); // fraction of the way from the paper gains to g
    let at = |t: Real| -> [Real; NUM_GAINS] { std::array::from_fn(|i| sh.map.from_unit(i, zp[i] + t * (z[i] - zp[i]))) };
    for _ in 0..10 {
        let mid = 0.5 * (lo + hi);
        if certify::certified(veh, u, &at(mid), c) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    *g = if lo == 0.0 { PAPER_GAINS } else { at(lo) };
}

fn reset_one(b: &mut Block, l: usize, sc: &mut EnvRecord, sh: &Shared, seed: u64, episode: u64) {
    sc.last_metrics = kernel::last_metrics(b, l, sc, sh.ctx.t);
    let mut rng = crate::suite::episode_rng(seed, episode);
    sh.suite.sample_into(&mut rng, &mut sc.scenario);
    kernel::reset_lane(b, l, sc, sh.suite, sh.suite_vehicle, rng);
    sc.seed = seed;
    sc.episode = episode;
    set_gains(b, l, sc, &PAPER_GAINS, sh);
}

/// Which instruction set the block kernels run with, detected once.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Isa {
    /// AVX-512 (F, DQ, VL, BW).
    Avx512,
    /// AVX2.
    Avx2,
    /// The portable build (SSE2 on x86-64).
    Portable,
}

static ISA_CAP: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Cap the instruction set (for tests and benchmarks): `None` restores the detected one.
/// `ROVTUNE_ISA=portable|avx2|avx512` in the environment caps it too.
pub fn cap_isa(cap: Option<Isa>) {
    let v = match cap {
        None => 0,
        Some(Isa::Portable) => 1,
        Some(Isa::Avx2) => 2,
        Some(Isa::Avx512) => 3,
    };
    ISA_CAP.store(v, std::sync::atomic::Ordering::Relaxed);
}

/// The best instruction set of this machine, capped by [`cap_isa`] / `ROVTUNE_ISA`.
pub fn isa() -> Isa {
    static DETECTED: std::sync::OnceLock<u8> = std::sync::OnceLock::new();
    let detected = *DETECTED.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        let best = if std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512dq")
            && std::is_x86_feature_detected!("avx512vl")
            && std::is_x86_feature_detected!("avx512bw")
        {
            3
        } else if std::is_x86_feature_detected!("avx2") {
            2
        } else {
            1
        };
        #[cfg(not(target_arch = "x86_64"))]
        let best = 1;
        let env_cap = match std::env::var("ROVTUNE_ISA").as_deref() {
            Ok("portable") => 1,
            Ok("avx2") => 2,
            _ => 3,
        };
        best.min(env_cap)
    });
    let cap = ISA_CAP.load(std::sync::atomic::Ordering::Relaxed);
    match if cap == 0 { detected } else { detected.min(cap) } {
        3 => Isa::Avx512,
        2 => Isa::Avx2,
        _ => Isa::Portable,
    }
}

/// Define a function `$name` that runs `$imp` compiled for the best available instruction set.
/// The same source is compiled three times; lanes are independent and no fused multiply-add
/// is ever formed, so all three give identical results.
macro_rules! dispatch {
    ($(#[$m:meta])* fn $name:ident / $imp:ident ( $($arg:ident : $ty:ty),* ) -> $ret:ty) => {
        $(#[$m])*
        fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f,avx512dq,avx512vl,avx512bw,avx2")]
                unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $imp($($arg),*)
                }
                match isa() {
                    // Safety: the features were detected at run time by `isa()`.
                    Isa::Avx512 => unsafe { avx512($($arg),*) },
                    Isa::Avx2 => unsafe { avx2($($arg),*) },
                    Isa::Portable => $imp($($arg),*),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                $imp($($arg),*)
            }
        }
    };
}

dispatch!(
    /// One decision step of a block.
    fn step_block / step_block_impl(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, base: usize, input: Input, act_dim: usize) -> BlockResult
);

dispatch!(
    /// Run the running lanes of a block to the end of their episodes.
    fn run_block / run_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], max_periods: u64) -> ()
);

#[inline(always)]
fn run_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], max_periods: u64) {
    let mut smp = Sample::default();
    let mut left = max_periods;
    while left > 0 && running.iter().any(|r| *r) {
        left -= 1;
        kernel::period(b, sc, c, ctx, running, &mut smp);
        for l in 0..W {
            running[l] = running[l] && !b.done[l];
        }
    }
}

#[inline(always)]
fn step_block_impl(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, base: usize, input: Input, act_dim: usize) -> BlockResult {
    let mut res = BlockResult {
        obs: [[0.0; OBS_DIM]; W],
        final_obs: [[0.0; OBS_DIM]; W],
        reward: [0.0; W],
        term: [false; W],
        trunc: [false; W],
        reset_now: [false; W],
        periods: 0,
    };
    let mut running = [false; W];
    for l in 0..W {
        let i = base + l;
        if i >= sh.n {
            continue;
        }
        if b.done[l] {
            match sh.cfg.autoreset {
                Autoreset::NextStep => {
                    let (seed, episode) = (sc[l].seed, sc[l].episode + 1);
                    reset_one(b, l, &mut sc[l], sh, seed, episode);
                }
                _ => {
                    res.term[l] = matches!(b.end_reason[l], kernel::END_CORRIDOR | kernel::END_NON_FINITE);
                    res.trunc[l] = b.end_reason[l] == kernel::END_TIME;
                }
            }
            continue;
        }
        let mut g = [0.0; NUM_GAINS];
        match input {
            Input::Actions(a) => {
                sh.map.map(&a[i * act_dim..(i + 1) * act_dim], &mut g);
                if sh.cfg.project_certified {
                    let t_now = b.k[l] * sh.ctx.t;
                    let k = &sc[l].consts;
                    let u = if t_now >= k.step_time { k.u_cmd_after } else { k.u_cmd };
                    project(&mut g, &sh.vehicles[b.vehicle[l] as usize], u, sh);
                }
            }
            Input::Gains(gs) => g.copy_from_slice(&gs[i * NUM_GAINS..(i + 1) * NUM_GAINS]),
        }
        set_gains(b, l, &mut sc[l], &g, sh);
        b.i_ct[l] = 0.0;
        b.i_e2[l] = 0.0;
        b.i_d2[l] = 0.0;
        b.i_sat[l] = 0.0;
        b.i_n[l] = 0.0;
        running[l] = true;
    }
    let stepped = running;
    let k0 = b.k;
    let mut coeffs = None;
    if running.iter().any(|r| *r) {
        let c = coeffs.insert(Coeffs::gather(sh.vehicles, b, sc));
        let mut smp = Sample::default();
        for _ in 0..sh.cfg.decision_periods {
            kernel::period(b, sc, c, &sh.ctx, &running, &mut smp);
            for l in 0..W {
                running[l] = running[l] && !b.done[l];
            }
            if !running.iter().any(|r| *r) {
                break;
            }
        }
    }
    let t = sh.ctx.t;
    let denom = sh.cfg.decision_periods as Real * t;
    let w = sh.cfg.reward;
    for l in 0..W {
        if !stepped[l] {
            continue;
        }
        b.decision[l] += 1;
        let mut r = -(w.cross_track * b.i_ct[l] + w.heading * b.i_e2[l] + w.rudder * b.i_d2[l]) / denom;
        if b.done[l] {
            let diverged = matches!(b.end_reason[l], kernel::END_CORRIDOR | kernel::END_NON_FINITE);
            if diverged {
                let remaining = (sc[l].consts.n_total - b.k[l]).max(0.0) * t;
                r -= w.divergence * sc[l].consts.corridor * remaining / denom;
            }
            res.term[l] = diverged;
            res.trunc[l] = !diverged;
        }
        // finite whatever the state: clamp into the f32 range (a NaN cannot occur: every
        // recorded sample is finite)
        res.reward[l] = if r.is_nan() { -1e30 } else { r.clamp(-1e30, 1e30) } as f32;
    }
    res.periods = periods_since(b, &k0);
    res.obs = observe_block(b, sc, sh, coeffs.as_ref());
    if sh.cfg.autoreset == Autoreset::SameStep {
        let mut any = false;
        for l in 0..W {
            if stepped[l] && b.done[l] {
                res.final_obs[l] = res.obs[l];
                res.reset_now[l] = true;
                let (seed, episode) = (sc[l].seed, sc[l].episode + 1);
                reset_one(b, l, &mut sc[l], sh, seed, episode);
                any = true;
            }
        }
        if any {
            let fresh = observe_block(b, sc, sh, None);
            for l in 0..W {
                if res.reset_now[l] {
                    res.obs[l] = fresh[l];
                }
            }
        }
    }
    res
}

/// Observations of the lanes of a block at their current state (see [`OBS_NAMES`]).
#[inline(always)]
fn observe_block(b: &mut Block, sc: &[EnvRecord], sh: &Shared, gathered: Option<&Coeffs>) -> [[f32; OBS_DIM]; W] {
    let own;
    let c = match gathered {
        Some(c) => c,
        None => {
            own = Coeffs::gather(sh.vehicles, b, sc);
            &own
        }
    };
    let mut smp = Sample::default();
    kernel::path_pass(b, sc, Mk([!0; W]), &mut smp);
    let _ = kernel::guidance_pass(b, c, &sh.ctx, &mut smp);
    let t = sh.ctx.t;
    let mut rows = [[0.0f32; OBS_DIM]; W];
    for l in 0..W {
        let path = &sc[l].scenario.path;
        let (ss, cs) = (smp.sin_sf[l], smp.cos_sf[l]);
        let n_i = b.i_n[l];
        let vals: [Real; OBS_DIM] = [
            smp.l_n[l] / 10.0,
            smp.l_t[l] / 10.0,
            smp.e[l] / math::PI,
            smp.psi_ws[l] / math::PI,
            b.r[l] / 0.5,
            smp.u_cmd[l] - b.u[l],
            smp.u_cmd[l] / 2.0,
            b.v[l] / 0.5,
            smp.vt[l] / 2.0,
            10.0 * smp.kappa[l],
            10.0 * path.kappa_near(b.s[l] + 10.0, b.piece[l] as usize),
            10.0 * path.kappa_near(b.s[l] + 25.0, b.piece[l] as usize),
            (smp.vcx[l] * cs + smp.vcy[l] * ss) / 0.5,
            (-smp.vcx[l] * ss + smp.vcy[l] * cs) / 0.5,
            if n_i > 0.0 { b.i_ct[l] / (n_i * t) / 10.0 } else { 0.0 },
            if n_i > 0.0 { b.i_sat[l] / n_i } else { 0.0 },
            sc[l].gains[G_KI] * b.integ[l] / c.dmax[l],
            b.k[l] / sc[l].consts.n_total.max(1.0),
            sh.map.to_unit(0, sc[l].gains[0]),
            sh.map.to_unit(1, sc[l].gains[1]),
            sh.map.to_unit(2, sc[l].gains[2]),
            sh.map.to_unit(3, sc[l].gains[3]),
            sh.map.to_unit(4, sc[l].gains[4]),
            sh.map.to_unit(5, sc[l].gains[5]),
            sh.map.to_unit(6, sc[l].gains[6]),
            sh.map.to_unit(7, sc[l].gains[7]),
            sh.map.to_unit(8, sc[l].gains[8]),
            if b.k[l] * t >= sc[l].consts.step_time { b.certified_after[l] } else { b.certified[l] },
        ];
        for (j, v) in vals.iter().enumerate() {
            // observations are finite and of order one whatever the state
            let v = if v.is_finite() { v.clamp(-10.0, 10.0) } else { 0.0 };
            rows[l][j] = v as f32;
        }
    }
    rows
}
