//! Per-period records of one env's episode with fixed gains, and (crate-internal, for the loop
//! certificate's engine refutation) the cross-track peaks of several envs' episodes run
//! together from starts of the caller's choosing.

use super::step::{certify_lanes, hold_gains, reset_one_edited};
use super::*;
use super::dispatch::dispatch;
use crate::kernel::{Coeffs, Sample};
use crate::math;
use crate::suite::Scenario;

/// Names of the per-sample values of [`Engine::trace_rows`] (one row per control period).
pub const TRACE_NAMES: [&str; 25] = [
    "t", "x", "y", "psi", "u", "v", "r", "s", "l_t", "l_n", "psi_sf", "kappa", "beta", "psi_ws", "psi_a", "heading_error", "e_dot",
    "integral", "o", "rudder", "tau_x", "V_t", "current_x", "current_y", "u_cmd",
];
/// Values per trace row.
pub const TRACE_DIM: usize = TRACE_NAMES.len();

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
        let mut running = [false; W];
        running[l] = true;
        let c = hold_gains(b, &mut scen[bi * W..bi * W + W], &sh, &running, |_| gains);
        let sc = &scen[bi * W..bi * W + W];
        running[l] = !b.done[l];
        let mut smp = Sample::default();
        let t = sh.ctx.t;
        while running[l] {
            if rows.len() as u64 % POLL_SLICE == POLL_SLICE - 1 && poll() {
                return Ok(None);
            }
            let before = [b.k[l] * t, b.x[l], b.y[l], b.psi[l], b.u[l], b.v[l], b.r[l], b.s[l]];
            kernel::period(b, sc, &c, &sh.ctx, &running, &mut smp);
            rows.push(trace_row(before, &smp, l, b.integ[l]));
            running[l] = !b.done[l];
        }
        Ok(Some(rows))
    }
}

impl Engine {
    /// Start env `env` at episode 0 of stream `seed` as [`Engine::reset`] does, with `edit`
    /// applied to the drawn scenario before the lane starts it (the engine refutation of
    /// `loop_certificate::plant_refutation` gives each env its own start point so). The engine
    /// must have been reset before.
    pub(crate) fn reset_edited(&mut self, env: usize, seed: u64, edit: impl FnOnce(&mut Scenario)) -> Result<()> {
        if env >= self.n {
            return Err(Error::action("env", format!("must be < num_envs = {}, got {env}", self.n)));
        }
        let (bi, l) = (env / W, env % W);
        let (sh, _, blocks, scen) = self.parts();
        let mut need = [0u8; W];
        need[l] = reset_one_edited(&mut blocks[bi], l, &mut scen[env], &sh, seed, 0, edit);
        certify_lanes(&mut blocks[bi], &scen[bi * W..bi * W + W], &sh, &need);
        Ok(())
    }

    /// Run every env's episode to its end with the fixed `gains` (the same for all), all lanes
    /// of a block together, and return per env the number of periods it ran and the largest
    /// `|l_n|` of the samples of periods `from` on (infinite for a non-finite sample; 0 if
    /// none): the values [`Engine::trace_rows`]' rows give, without the rows.
    pub(crate) fn lateral_peaks(&mut self, gains: &[Real], from: usize) -> Result<Vec<(usize, Real)>> {
        check_gains(gains, 0)?;
        let n = self.n;
        let (sh, _, blocks, scen) = self.parts();
        let mut out = Vec::with_capacity(n);
        for (bi, b) in blocks.iter_mut().enumerate() {
            let lanes = W.min(n - bi * W);
            let mut running: [bool; W] = std::array::from_fn(|l| l < lanes && !b.done[l]);
            let c = hold_gains(b, &mut scen[bi * W..bi * W + W], &sh, &running, |_| gains);
            let (periods, peak) = peaks_block(b, &scen[bi * W..bi * W + W], &c, &sh.ctx, &mut running, from);
            out.extend((0..lanes).map(|l| (periods[l], peak[l])));
        }
        Ok(out)
    }
}

/// One trace row: the state `before` the period (`t, x, y, psi, u, v, r, s`), the period's
/// sample values of lane `l`, and the integrator sum `integ` the controller used.
fn trace_row(before: [Real; 8], m: &Sample, l: usize, integ: Real) -> [Real; TRACE_DIM] {
    let psi = before[3];
    let mut row = [0.0; TRACE_DIM];
    row[..8].copy_from_slice(&before);
    row[8..].copy_from_slice(&[
        m.l_t[l],
        m.l_n[l],
        m.psi_sf[l],
        m.kappa[l],
        math::wrap(m.psi_ws[l] + m.psi_sf[l] - psi),
        m.psi_ws[l],
        m.psi_a[l],
        m.e[l],
        m.e_dot[l],
        integ,
        m.o[l],
        m.d[l],
        m.tau_x[l],
        m.vt[l],
        m.vcx[l],
        m.vcy[l],
        m.u_cmd[l],
    ]);
    row
}

dispatch!(
    /// [`peaks_block_impl`], compiled for the best instruction set (the period loop of
    /// [`Engine::lateral_peaks`], as fast as batch evaluation's).
    fn peaks_block / peaks_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], from: usize) -> ([usize; W], [Real; W])
);

/// Run the running lanes of a block to the end of their episodes: each lane's periods, and its
/// largest `|l_n|` over the periods from `from` on (infinite if one was NaN).
#[inline(always)]
fn peaks_block_impl(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx, running: &mut [bool; W], from: usize) -> ([usize; W], [Real; W]) {
    let (mut periods, mut peak) = ([0usize; W], [0.0 as Real; W]);
    let mut smp = Sample::default();
    while running.iter().any(|r| *r) {
        kernel::period(b, sc, c, ctx, running, &mut smp);
        for l in 0..W {
            if !running[l] {
                continue;
            }
            if periods[l] >= from {
                let a = smp.l_n[l].abs();
                peak[l] = if a.is_nan() { Real::INFINITY } else { peak[l].max(a) };
            }
            periods[l] += 1;
            running[l] = !b.done[l];
        }
    }
    (periods, peak)
}
