//! One decision step of one block: the gains applied (mapped, projected, certified), the
//! control periods run, the rewards, end flags and autoreset.

use super::dispatch::dispatch;
use super::observe::{after_speed_step, observe_block, observe_into};
use super::*;
use crate::certify;
use crate::kernel::{Coeffs, Sample};
use crate::suite::Scenario;
use crate::simd::{V, V4};

pub(super) struct BlockResult {
    pub(super) obs: [[f32; OBS_DIM]; W],
    pub(super) final_obs: [[f32; OBS_DIM]; W],
    pub(super) reward: [f32; W],
    pub(super) term: [bool; W],
    pub(super) trunc: [bool; W],
    pub(super) reset_now: [bool; W],
    /// Lanes that started a new episode in this step (either autoreset mode).
    pub(super) started: [bool; W],
    /// Control periods the block's running lanes simulated.
    pub(super) periods: u64,
}

impl BlockResult {
    /// A result to reuse across the blocks of a chunk ([`step_block`] overwrites it).
    pub(super) fn new() -> BlockResult {
        BlockResult {
            obs: [[0.0; OBS_DIM]; W],
            final_obs: [[0.0; OBS_DIM]; W],
            reward: [0.0; W],
            term: [false; W],
            trunc: [false; W],
            reset_now: [false; W],
            started: [false; W],
            periods: 0,
        }
    }
}

/// Periods simulated by the lanes of `b` since their sample indices were `k0` (a period
/// advances the index of every lane it runs, and only those).
pub(super) fn periods_since(b: &Block, k0: &kernel::Lane) -> u64 {
    (0..W).map(|l| (b.k[l] - k0[l]).max(0.0) as u64).sum()
}

/// The certificate at the speed before the speed step ([`Block::certified`]).
pub(super) const SIDE_BEFORE: u8 = 1;
/// The certificate at the speed after the speed step ([`Block::certified_after`]).
pub(super) const SIDE_AFTER: u8 = 2;
/// Both certificates.
pub(super) const SIDES_BOTH: u8 = SIDE_BEFORE | SIDE_AFTER;

/// The certificates lane `l` (episode `sc`, control period `t`) reads over its next
/// `periods` control periods and at their end: the one in force at its current sample, and
/// the one in force `periods` samples later (the samples' times only grow).
#[inline(always)]
pub(super) fn sides_for(b: &Block, l: usize, sc: &EnvRecord, t: Real, periods: u32) -> u8 {
    let st = sc.consts.step_time;
    let now = if b.k[l] * t >= st { SIDE_AFTER } else { SIDE_BEFORE };
    let end = if (b.k[l] + periods as Real) * t >= st { SIDE_AFTER } else { SIDE_BEFORE };
    now | end
}

/// Set the gains of a lane (episode `sc`) for a stretch that reads the certificates `sides`
/// ([`sides_for`]). Returns the certificates that must be computed ([`certify_lanes`]): those
/// of `sides` not already computed for the same gains in this episode.
///
/// The two low bits of [`EnvRecord::cert_key`] say which certificates (before, after the speed
/// step) were computed for the gains in [`EnvRecord::gains`]; a new episode (new speeds and
/// vehicle) clears them ([`reset_one`]), and so do gains that differ in any bit. When both
/// speeds are equal one computation gives both.
pub(super) fn set_gains(sc: &mut EnvRecord, g: &[Real], sides: u8) -> u8 {
    // the stored gains' bits against the new ones, before they are overwritten
    let mut same = true;
    for i in 0..NUM_GAINS {
        same &= sc.gains[i].to_bits() == g[i].to_bits();
        sc.gains[i] = g[i];
    }
    let done = if same { (sc.cert_key & SIDES_BOTH as u64) as u8 } else { 0 };
    let mut missing = sides & !done;
    if missing != 0 && sc.consts.u_cmd == sc.consts.u_cmd_after {
        missing = SIDES_BOTH;
    }
    sc.cert_key = (done | missing) as u64;
    missing
}

/// Hold fixed gains on the lanes of `lanes` of block `b` (records `sc`) to the end of their
/// episodes: set `gains(l)` on each of them for both speeds (either may come), compute the
/// certificates that are missing ([`certify_lanes`]) and return the block's coefficients
/// ([`Coeffs::gather`]). Batch evaluation, traces and the loop certificate's refutation run
/// their periods on what this returns.
pub(super) fn hold_gains<'g>(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, lanes: &[bool; W], gains: impl Fn(usize) -> &'g [Real]) -> Coeffs {
    let mut need = [0u8; W];
    for l in (0..W).filter(|l| lanes[*l]) {
        need[l] = set_gains(&mut sc[l], gains(l), SIDES_BOTH);
    }
    certify_lanes(b, sc, sh, &need);
    Coeffs::gather(sh.vehicles, b, sc)
}

dispatch!(
    /// [`certify_lanes_impl`], compiled for the best instruction set and called, not inlined,
    /// from the decision step (compiled on its own it runs fewer instructions).
    pub(super) fn certify_lanes / certify_lanes_impl(b: &mut Block, sc: &[EnvRecord], sh: &Shared, sides: &[u8; W]) -> ()
);

/// Compute the certificates `sides[l]` of each lane's gains (at the commanded speed before
/// and after the speed step), four lanes at a time ([`certify::certified_plant`] on
/// [`V4`]: few enough values to stay in registers; each lane gets exactly the scalar result):
/// one pass at the speed each lane needs first, a second one only for the lanes that need
/// both.
#[inline(always)]
fn certify_lanes_impl(b: &mut Block, sc: &[EnvRecord], sh: &Shared, sides: &[u8; W]) {
    if !sides.iter().any(|x| *x != 0) {
        return;
    }
    let stepped: [bool; W] = std::array::from_fn(|l| sc[l].consts.u_cmd_after != sc[l].consts.u_cmd);
    let first_after: [bool; W] = std::array::from_fn(|l| stepped[l] && sides[l] == SIDE_AFTER);
    let second: [bool; W] = std::array::from_fn(|l| stepped[l] && sides[l] == SIDES_BOTH);
    let first = certify_quarters(b, sc, sh, &std::array::from_fn(|l| sides[l] != 0), &first_after);
    let after = certify_quarters(b, sc, sh, &second, &[true; W]);
    let flag = |ok: bool| if ok { 1.0 } else { 0.0 };
    for l in 0..W {
        if sides[l] == 0 {
            continue;
        }
        if !stepped[l] {
            b.certified[l] = flag(first[l]);
            b.certified_after[l] = b.certified[l];
        } else if first_after[l] {
            b.certified_after[l] = flag(first[l]);
        } else {
            b.certified[l] = flag(first[l]);
            if sides[l] == SIDES_BOTH {
                b.certified_after[l] = flag(after[l]);
            }
        }
    }
}

/// The certificate of each lane of `need` (false elsewhere), at the commanded speed before the
/// speed step, or after it for the lanes of `after`: four lanes at a time, skipping the
/// quarters that need none.
#[inline(always)]
fn certify_quarters(b: &Block, sc: &[EnvRecord], sh: &Shared, need: &[bool; W], after: &[bool; W]) -> [bool; W] {
    let mut ok = [false; W];
    for q in 0..W / 4 {
        let l0 = 4 * q;
        if !need[l0..l0 + 4].iter().any(|x| *x) {
            continue;
        }
        let gains: [V4; NUM_GAINS] = std::array::from_fn(|i| V4(std::array::from_fn(|j| sc[l0 + j].gains[i])));
        let m = certify::certified_plant(&plant_quarter(b, sc, sh, l0, after), &gains, sh.cfg.controller, certify::SIGMA_MAX);
        for j in 0..4 {
            ok[l0 + j] = need[l0 + j] && m.get(j);
        }
    }
    ok
}

/// The plants ([`certify::Plant`]) of lanes `l0..l0 + 4` at the commanded speed before the
/// speed step, or after it for the lanes of `after`.
#[inline(always)]
fn plant_quarter(b: &Block, sc: &[EnvRecord], sh: &Shared, l0: usize, after: &[bool; W]) -> certify::Plant<V4> {
    let speed = |l: usize| if after[l] { sc[l].consts.u_cmd_after } else { sc[l].consts.u_cmd };
    let veh = &b.vehicle[l0..l0 + 4];
    if veh.iter().all(|v| *v == veh[0]) {
        let u = V4(std::array::from_fn(|j| speed(l0 + j)));
        return certify::Plant::at(&sh.vehicles[veh[0] as usize], u);
    }
    let mut p = certify::Plant::<V4>::default();
    for j in 0..4 {
        let one = certify::Plant::at(&sh.vehicles[veh[j] as usize], speed(l0 + j));
        for r in 0..2 {
            for c in 0..2 {
                p.a2[r][c].0[j] = one.a2[r][c];
            }
            p.b2[r].0[j] = one.b2[r];
        }
    }
    p
}

/// Move `g` towards the paper gains (in normalised coordinates) until it is certified at
/// speed `u` (bisection, 10 steps); unchanged if already certified or if the paper gains are
/// not certified either.
pub(super) fn project(g: &mut [Real; NUM_GAINS], veh: &Vehicle, u: Real, sh: &Shared) {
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

/// Start episode `episode` of stream `seed` in lane `l`, with the paper gains; returns the
/// certificates to compute ([`set_gains`]: the one in force at the start).
pub(super) fn reset_one(b: &mut Block, l: usize, sc: &mut EnvRecord, sh: &Shared, seed: u64, episode: u64) -> u8 {
    reset_one_edited(b, l, sc, sh, seed, episode, |_| ())
}

/// [`reset_one`] with `edit` applied to the drawn scenario before the lane starts it.
pub(super) fn reset_one_edited(b: &mut Block, l: usize, sc: &mut EnvRecord, sh: &Shared, seed: u64, episode: u64, edit: impl FnOnce(&mut Scenario)) -> u8 {
    sc.last_metrics = kernel::last_metrics(b, l, sc, sh.ctx.t);
    let mut rng = crate::suite::episode_rng(seed, episode);
    sh.suite.sample_into(&mut rng, &mut sc.scenario);
    edit(&mut sc.scenario);
    kernel::reset_lane(b, l, sc, sh.suite, sh.suite_vehicle, rng);
    sc.seed = seed;
    sc.episode = episode;
    sc.cert_key = 0;
    let sides = sides_for(b, l, sc, sh.ctx.t, 0);
    set_gains(sc, &PAPER_GAINS, sides)
}

dispatch!(
    /// One decision step of a block, written into `res` (every lane's observation, reward and
    /// flags; `final_obs` of the lanes of `reset_now` only). `c` is scratch space for the
    /// block's coefficients (overwritten; reused across blocks so it is not zero-filled for
    /// each).
    pub(super) fn step_block / step_block_impl(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, base: usize, input: Input, res: &mut BlockResult, c: &mut Coeffs) -> ()
);

dispatch!(
    /// Run the running lanes of a block to the end of their episodes.
    pub(super) fn run_block / run_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], max_periods: u64) -> ()
);

#[inline(always)]
pub(super) fn run_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], max_periods: u64) {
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
pub(super) fn step_block_impl(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, base: usize, input: Input, res: &mut BlockResult, c: &mut Coeffs) {
    let act_dim = sh.cfg.action_mode.dim();
    res.reward = [0.0; W];
    res.term = [false; W];
    res.trunc = [false; W];
    res.reset_now = [false; W];
    res.started = [false; W];
    let stepped = start_decision(b, sc, sh, base, input, act_dim, res);
    let k0 = b.k;
    c.gather_into(sh.vehicles, b, sc);
    if stepped.iter().any(|r| *r) {
        run_decision(b, sc, sh, c, stepped);
    }
    rewards(b, sc, sh, &stepped, res);
    res.periods = periods_since(b, &k0);
    observe_into(b, sc, sh, c, &mut res.obs);
    if sh.cfg.autoreset == Autoreset::SameStep {
        reset_ended(b, sc, sh, &stepped, res);
    }
}

/// The start of a decision: lanes that ended are reset (next-step autoreset) or report their
/// end again; the others get their gains and fresh decision sums. Returns the lanes to run.
#[inline(always)]
fn start_decision(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, base: usize, input: Input, act_dim: usize, res: &mut BlockResult) -> [bool; W] {
    let mut running = [false; W];
    let mut need = [0u8; W];
    for l in 0..W {
        let i = base + l;
        if i >= sh.n {
            continue;
        }
        if b.done[l] {
            match sh.cfg.autoreset {
                Autoreset::NextStep => {
                    let (seed, episode) = (sc[l].seed, sc[l].episode + 1);
                    need[l] = reset_one(b, l, &mut sc[l], sh, seed, episode);
                    res.started[l] = true;
                }
                _ => {
                    res.term[l] = matches!(b.end_reason[l], kernel::END_CORRIDOR | kernel::END_NON_FINITE);
                    res.trunc[l] = b.end_reason[l] == kernel::END_TIME;
                }
            }
            continue;
        }
        running[l] = true;
    }
    // the actions of the block's running lanes mapped to gains all at once (lanes that do
    // not run map zeros, which nobody reads)
    let mut mapped = [V([0.0; W]); NUM_GAINS];
    if let Input::Actions(a) = input {
        let mut acts = [V([0.0; W]); NUM_GAINS];
        for l in (0..W).filter(|l| running[*l]) {
            let i = base + l;
            for (j, x) in a[i * act_dim..(i + 1) * act_dim].iter().enumerate() {
                acts[j].0[l] = *x;
            }
        }
        mapped = sh.map.map_lanes(&acts);
    }
    for l in (0..W).filter(|l| running[*l]) {
        let i = base + l;
        let mut g = [0.0; NUM_GAINS];
        match input {
            Input::Gains(gs) => g.copy_from_slice(&gs[i * NUM_GAINS..(i + 1) * NUM_GAINS]),
            Input::Actions(_) => {
                for (j, x) in g.iter_mut().enumerate() {
                    *x = mapped[j].0[l];
                }
                if sh.cfg.project_certified {
                    let k = &sc[l].consts;
                    let u = if after_speed_step(b, l, &sc[l], sh.ctx.t) { k.u_cmd_after } else { k.u_cmd };
                    project(&mut g, &sh.vehicles[b.vehicle[l] as usize], u, sh);
                }
            }
        }
        let sides = sides_for(b, l, &sc[l], sh.ctx.t, sh.cfg.decision_periods);
        need[l] = set_gains(&mut sc[l], &g, sides);
        b.i_ct[l] = 0.0;
        b.i_e2[l] = 0.0;
        b.i_d2[l] = 0.0;
        b.i_sat[l] = 0.0;
        b.i_n[l] = 0.0;
    }
    certify_lanes(b, sc, sh, &need);
    running
}

/// Run the `running` lanes, with the block's coefficients `c`, for up to `decision_periods`
/// control periods (fewer when they all end): the period loop of batch evaluation
/// ([`run_block`]), called rather than inlined into the decision step, so the loop is compiled
/// on its own as for batch evaluation (inlined, it ran about 10 % more instructions per
/// period).
#[inline(always)]
fn run_decision(b: &mut Block, sc: &[EnvRecord], sh: &Shared, c: &Coeffs, mut running: [bool; W]) {
    run_block(b, sc, c, &sh.ctx, &mut running, sh.cfg.decision_periods as u64);
}

/// Rewards and end flags of the lanes that ran this decision (see [`RewardWeights`]).
#[inline(always)]
fn rewards(b: &mut Block, sc: &[EnvRecord], sh: &Shared, stepped: &[bool; W], res: &mut BlockResult) {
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
}

/// Same-step autoreset: the lanes that ended in this decision keep their last observation in
/// `final_obs`, start their next episode and report its first observation.
#[inline(always)]
fn reset_ended(b: &mut Block, sc: &mut [EnvRecord], sh: &Shared, stepped: &[bool; W], res: &mut BlockResult) {
    let mut any = false;
    let mut need = [0u8; W];
    for l in 0..W {
        if stepped[l] && b.done[l] {
            res.final_obs[l] = res.obs[l];
            res.reset_now[l] = true;
            res.started[l] = true;
            let (seed, episode) = (sc[l].seed, sc[l].episode + 1);
            need[l] = reset_one(b, l, &mut sc[l], sh, seed, episode);
            any = true;
        }
    }
    if any {
        certify_lanes(b, sc, sh, &need);
        let fresh = observe_block(b, sc, sh, None);
        for l in 0..W {
            if res.reset_now[l] {
                res.obs[l] = fresh[l];
            }
        }
    }
}
