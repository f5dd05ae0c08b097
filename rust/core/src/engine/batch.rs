//! The calls over the whole batch (reset, decision step, fixed-gain run), split into chunks of
//! [`CHUNK_BLOCKS`] blocks that run on the engine's pool or serially through one code path.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

use super::observe::observe_block;
use super::step::{certify_lanes, hold_gains, periods_since, reset_one, run_block, step_block, BlockResult};
use super::*;
use crate::kernel::Coeffs;

impl Engine {
    /// Start new episodes in the envs selected by `mask` (all if `None`). With `seeds`, env i
    /// restarts its stream at episode 0 with `seeds[i]`; without, it goes on to its next episode.
    /// `obs` receives every env's observation: the first of its new episode for the envs
    /// selected, the one at its current state for the others (what [`Engine::observe`] gives).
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
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, || (), |_, ci, blocks, scen| {
            let obs = obs_ptr;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                let mut need = [0u8; W];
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
                    need[l] = reset_one(b, l, &mut scen[bi * W + l], &sh, seed, episode);
                }
                certify_lanes(b, &scen[bi * W..bi * W + W], &sh, &need);
                let rows = observe_block(b, &scen[bi * W..bi * W + W], &sh, None);
                for l in 0..W {
                    let i = base + l;
                    if i < sh.n {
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
        self.step_episodes_polled(input, out, None, poll, group)
    }

    /// [`Engine::step_polled`] that also writes, in the same pass, what the envs that ended or
    /// started an episode in this step report ([`EpisodeOut`]): the metrics and end reason of
    /// the episode that ended, the scenario and stream ids of the one that started.
    pub fn step_episodes_polled(&mut self, input: Input, out: Outputs, episodes: Option<EpisodeOut>, poll: &mut dyn FnMut() -> bool, group: usize) -> Result<bool> {
        self.check_open()?;
        if !self.seeded {
            return Err(Error::State("step() before reset()".into()));
        }
        if self.interrupted {
            return Err(Error::State("an earlier step() or reset() was interrupted part way through the batch: call reset() (with seeds to restart the streams) before stepping again".into()));
        }
        self.check_out(&out)?;
        if let Some(ep) = &episodes {
            check_episode_out(ep, self.n)?;
        }
        self.validate_input(input)?;
        let ep_ptrs = episodes.map(EpisodePtrs::new);
        let ptrs = OutPtrs {
            obs: SyncPtr(out.obs.as_mut_ptr()),
            reward: SyncPtr(out.reward.as_mut_ptr()),
            term: SyncPtr(out.terminated.as_mut_ptr()),
            trunc: SyncPtr(out.truncated.as_mut_ptr()),
            final_obs: SyncPtr(out.final_obs.as_mut_ptr()),
        };
        let periods = AtomicU64::new(0);
        let (sh, pool, blocks, scen) = self.parts();
        // each block's result and coefficients are written into scratch reused across chunks
        let scratch = || (BlockResult::new(), Coeffs::default());
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, scratch, |(res, coeffs), ci, blocks, scen| {
            let p = &ptrs;
            let mut done = 0;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                let sc = &mut scen[bi * W..bi * W + W];
                step_block(b, sc, &sh, base, input, res, coeffs);
                let res = &*res;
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
                        if let Some(ep) = &ep_ptrs {
                            ep.write(b, l, &sc[l], i, sh.n, sh.ctx.t, res.term[l] || res.trunc[l], res.started[l]);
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
        let complete = for_chunks_polled(pool, blocks, scen, group, poll, || (), |_, ci, blocks, scen| {
            let mut done = 0;
            for (bi, b) in blocks.iter_mut().enumerate() {
                let base = (ci * CHUNK_BLOCKS + bi) * W;
                let sc = &mut scen[bi * W..bi * W + W];
                let mut running: [bool; W] = std::array::from_fn(|l| base + l < sh.n && !b.done[l]);
                if !running.iter().any(|r| *r) {
                    continue;
                }
                let k0 = b.k;
                let c = hold_gains(b, sc, &sh, &running, |l| &gains[(base + l) * NUM_GAINS..(base + l + 1) * NUM_GAINS]);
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
}

/// Run `f(scratch, chunk index, blocks, scenarios)` on every chunk, on the pool when there is
/// one, serially otherwise: one code path for both. `scratch` comes from `init()`, once per
/// piece of work the pool splits off (once in all when serial) and reused across that piece's
/// chunks, so `f` must overwrite what it reads of it.
pub(super) fn for_chunks<T, I, F>(pool: Option<&rayon::ThreadPool>, blocks: &mut [Block], scen: &mut [EnvRecord], init: I, f: F)
where
    I: Fn() -> T + Sync + Send,
    F: Fn(&mut T, usize, &mut [Block], &mut [EnvRecord]) + Sync + Send,
{
    match pool {
        Some(p) => p.install(|| {
            blocks.par_chunks_mut(CHUNK_BLOCKS).zip(scen.par_chunks_mut(CHUNK_BLOCKS * W)).enumerate().for_each_init(&init, |t, (i, (b, s))| f(t, i, b, s))
        }),
        None => {
            let mut t = init();
            blocks.chunks_mut(CHUNK_BLOCKS).zip(scen.chunks_mut(CHUNK_BLOCKS * W)).enumerate().for_each(|(i, (b, s))| f(&mut t, i, b, s))
        }
    }
}

/// [`for_chunks`] in groups of `group` chunks with `poll()` asked between groups (never with
/// a single group); `false` when `poll` stopped it. Chunk indices are global, so the work of
/// each chunk does not depend on the grouping.
pub(super) fn for_chunks_polled<T, I, F>(pool: Option<&rayon::ThreadPool>, blocks: &mut [Block], scen: &mut [EnvRecord], group: usize, poll: &mut dyn FnMut() -> bool, init: I, f: F) -> bool
where
    I: Fn() -> T + Sync + Send,
    F: Fn(&mut T, usize, &mut [Block], &mut [EnvRecord]) + Sync + Send,
{
    let nchunks = blocks.len().div_ceil(CHUNK_BLOCKS);
    if group >= nchunks {
        for_chunks(pool, blocks, scen, init, f);
        return true;
    }
    let (init, f) = (&init, &f);
    let mut first = 0;
    for (bg, sg) in blocks.chunks_mut(group * CHUNK_BLOCKS).zip(scen.chunks_mut(group * CHUNK_BLOCKS * W)) {
        if first > 0 && poll() {
            return false;
        }
        let off = first;
        for_chunks(pool, bg, sg, init, move |t, ci, b, s| f(t, off + ci, b, s));
        first += group;
    }
    true
}

#[derive(Clone, Copy)]
pub(super) struct SyncPtr<T>(*mut T);
unsafe impl<T> Send for SyncPtr<T> {}
unsafe impl<T> Sync for SyncPtr<T> {}

fn check_episode_out(ep: &EpisodeOut, n: usize) -> Result<()> {
    if ep.ended.len() != n
        || ep.started.len() != n
        || ep.metrics.len() != n * kernel::NUM_METRICS
        || ep.end_reason.len() != n
        || ep.scenario.len() != n * NUM_SCENARIO
        || ep.seed.len() != n
        || ep.episode.len() != n
    {
        return Err(Error::action("episodes", "buffer sizes do not match num_envs"));
    }
    Ok(())
}

/// The buffers of an [`EpisodeOut`] as pointers the chunks write through (each env's entries
/// by the one chunk that owns the env).
struct EpisodePtrs {
    ended: SyncPtr<bool>,
    metrics: SyncPtr<Real>,
    end_reason: SyncPtr<u8>,
    started: SyncPtr<bool>,
    scenario: SyncPtr<Real>,
    seed: SyncPtr<u64>,
    episode: SyncPtr<u64>,
}

impl EpisodePtrs {
    fn new(ep: EpisodeOut) -> EpisodePtrs {
        EpisodePtrs {
            ended: SyncPtr(ep.ended.as_mut_ptr()),
            metrics: SyncPtr(ep.metrics.as_mut_ptr()),
            end_reason: SyncPtr(ep.end_reason.as_mut_ptr()),
            started: SyncPtr(ep.started.as_mut_ptr()),
            scenario: SyncPtr(ep.scenario.as_mut_ptr()),
            seed: SyncPtr(ep.seed.as_mut_ptr()),
            episode: SyncPtr(ep.episode.as_mut_ptr()),
        }
    }

    /// Write env `i`'s entries (lane `l` of `b`, record `sc`, `n` envs, control period `t`).
    ///
    /// Safety: `i < n` and env `i` is written by no other thread during the call.
    #[allow(clippy::too_many_arguments)]
    unsafe fn write(&self, b: &Block, l: usize, sc: &EnvRecord, i: usize, n: usize, t: Real, ended: bool, started: bool) {
        *self.ended.0.add(i) = ended;
        *self.started.0.add(i) = started;
        if ended {
            for (j, m) in kernel::last_metrics(b, l, sc, t).into_iter().enumerate() {
                *self.metrics.0.add(j * n + i) = m;
            }
            // an env reset in the same step keeps the reason in `last_end_reason`
            *self.end_reason.0.add(i) = if b.done[l] { b.end_reason[l] } else { b.last_end_reason[l] };
        }
        if started {
            for (j, v) in sc.scenario.values().into_iter().enumerate() {
                *self.scenario.0.add(j * n + i) = v;
            }
            *self.seed.0.add(i) = sc.seed;
            *self.episode.0.add(i) = sc.episode;
        }
    }
}

pub(super) struct OutPtrs {
    obs: SyncPtr<f32>,
    reward: SyncPtr<f32>,
    term: SyncPtr<bool>,
    trunc: SyncPtr<bool>,
    final_obs: SyncPtr<f32>,
}
