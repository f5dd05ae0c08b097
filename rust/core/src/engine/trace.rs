//! Per-period records of one env's episode with fixed gains.

use super::step::{certify_lanes, set_gains, SIDES_BOTH};
use super::*;
use crate::kernel::{Coeffs, Sample};
use crate::math;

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
        let mut need = [0u8; W];
        need[l] = set_gains(&mut scen[bi * W + l], gains, SIDES_BOTH);
        let sc = &scen[bi * W..bi * W + W];
        certify_lanes(b, sc, &sh, &need);
        let c = Coeffs::gather(sh.vehicles, b, sc);
        let mut running = [false; W];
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
