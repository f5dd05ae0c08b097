//! The start of an episode in a lane (docs/model.md section 6, docs/CONVENTIONS.md "Start
//! state"): the vehicle at rest at its start pose, the controller memory and the accumulators
//! cleared, the current at its means, the force phasors at `t = 0`, the episode constants.

use rand_xoshiro::rand_core::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::math::{sincos, wrap};
use crate::suite::{Scenario, Suite};
use crate::Real;

use super::guidance::set_piece;
use super::{Block, EnvRecord, EpisodeConsts, END_RUNNING};

/// Put lane `l` at the start of the episode of `rec.scenario` and set `rec.consts`; `rng`
/// (already advanced past the scenario draws) seeds the lane's noise generator.
pub(crate) fn reset_lane(b: &mut Block, l: usize, rec: &mut EnvRecord, suite: &Suite, vehicle: u16, mut rng: Xoshiro256PlusPlus) {
    let sc = &rec.scenario;
    let mut hint = 0;
    let p0 = sc.path.eval(0.0, &mut hint);
    b.x[l] = p0.x + p0.cos * sc.along_offset - p0.sin * sc.lateral_offset;
    b.y[l] = p0.y + p0.sin * sc.along_offset + p0.cos * sc.lateral_offset;
    b.psi[l] = wrap(p0.psi + sc.heading_error);
    (b.sc_psi[0][l], b.sc_psi[1][l]) = sincos(b.psi[l]);
    b.u[l] = 0.0;
    b.v[l] = 0.0;
    b.r[l] = 0.0;
    b.s[l] = 0.0;
    set_piece(b, l, &sc.path, 0);
    b.k[l] = 0.0;
    b.e_prev[l] = 0.0;
    b.integ[l] = 0.0;
    b.d_prev[l] = 0.0;
    b.cur_v[l] = sc.current_speed;
    b.cur_chi[l] = wrap(sc.current_direction);
    (b.sc_chi[0][l], b.sc_chi[1][l]) = sincos(b.cur_chi[l]);
    b.pf[0][l] = 0.0;
    b.pf[1][l] = 1.0;
    let mut rf_rot = [[1.0, 0.0]; 6];
    for (j, &[a, w, phi]) in sc.rf.iter().enumerate() {
        let (sp, cp) = sincos(phi);
        let (sw, cw) = sincos(w * suite.control_period);
        b.rf_s[j][l] = a * sp;
        b.rf_c[j][l] = a * cp;
        rf_rot[j] = [cw, sw];
    }
    rec.consts = episode_consts(suite, sc, rf_rot);
    b.vehicle[l] = vehicle;
    for acc in [
        &mut b.m_iae_ct,
        &mut b.m_ss_ct,
        &mut b.m_max_ct,
        &mut b.m_iae_at,
        &mut b.m_ss_e,
        &mut b.m_effort,
        &mut b.m_var,
        &mut b.m_sat,
        &mut b.m_cert,
        &mut b.i_ct,
        &mut b.i_e2,
        &mut b.i_d2,
        &mut b.i_sat,
        &mut b.i_n,
    ] {
        acc[l] = 0.0;
    }
    b.m_last_bad[l] = -1.0;
    b.done[l] = false;
    b.end_reason[l] = END_RUNNING;
    b.decision[l] = 0;
    invalidate_ahead(b, l);
    b.rng.set_lane(l, [rng.next_u64(), rng.next_u64(), rng.next_u64(), rng.next_u64()]);
}

/// The constants of the episode of `sc` in `suite` (`rf_rot`: the per-period rotations of the
/// random-force phasors).
fn episode_consts(suite: &Suite, sc: &Scenario, rf_rot: [[Real; 2]; 6]) -> EpisodeConsts {
    EpisodeConsts {
        n_total: suite.samples() as Real,
        path_len: sc.path.length,
        path_closed: if sc.path.closed { 1.0 } else { 0.0 },
        anti_windup: if suite.paper_mode { 0.0 } else { 1.0 },
        u_cmd: sc.u_cmd,
        u_cmd_after: sc.u_cmd_after,
        step_time: sc.step_time,
        k_u: suite.k_u,
        cur_vmean: sc.current_speed,
        cur_chimean: wrap(sc.current_direction),
        cur_mu: suite.current_mu,
        cur_sv: suite.sigma_speed,
        cur_schi: suite.sigma_direction,
        cur_vmax: suite.max_speed,
        f_paper: sc.paper_force,
        rf_on: if sc.random_force > 0.0 { 1.0 } else { 0.0 },
        rf_rot,
        corridor: suite.corridor,
    }
}

/// Empty the look-ahead cache of lane `l` ([`Block::ahead_lo`]): the next observation searches
/// the path from the target's piece.
pub(crate) fn invalidate_ahead(b: &mut Block, l: usize) {
    for j in 0..2 {
        b.ahead[j][l] = b.piece[l];
        b.ahead_lo[j][l] = Real::INFINITY;
        b.ahead_hi[j][l] = Real::NEG_INFINITY;
    }
}
