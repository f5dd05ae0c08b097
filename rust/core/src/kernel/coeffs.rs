//! What a block call gathers once per lane ([`Coeffs`]): the lane's vehicle coefficients in the
//! form the RK4 stages read them, its episode constants and its gains.

use crate::control::NUM_GAINS;
use crate::vehicle::Vehicle;

use super::controller::FuzzyGains;
use super::{dynamics, Block, EnvRecord, EpisodeConsts, Lane, W};
use crate::simd::V;

/// Vehicle coefficients and episode constants ([`EpisodeConsts`]) gathered per lane for one
/// block call.
///
/// The accelerations are kept in the form the RK4 stages evaluate them: the inverse mass
/// matrix is multiplied into the hydrodynamic coefficients once here, so a stage computes
/// `u' = cu . [u|u|, u, v r, r^2] + const`, `v' = cv . m + const`, `r' = cr . m + const`
/// with the monomials `m = [v|v|, v, r, r|r|, u v, u r, u^2 delta]` (docs/model.md section 2's model,
/// regrouped; the constant parts hold the period's inputs, see [`super::dynamics::Held`]).
#[allow(missing_docs)]
#[derive(Clone, Copy, Default)]
pub struct Coeffs {
    pub inv_m11: Lane,
    /// `inv_m11 * [X_uu, X_u, X_vr + m, X_rr]`.
    pub cu: [Lane; 4],
    /// Sway row of `M^-1` times `[Y_vv, Y_v, N_r, Y_rr, Y_uv, Y_ur - m, Y_uudr]` and `N_...`.
    pub cv: [Lane; 7],
    /// Yaw row, likewise.
    pub cr: [Lane; 7],
    /// Rows of `M^-1` (sway-yaw block) for the held inputs.
    pub a11: Lane,
    pub a12: Lane,
    pub a21: Lane,
    pub a22: Lane,
    pub yd: Lane,
    pub nd: Lane,
    pub m11: Lane,
    pub xuu: Lane,
    pub xu: Lane,
    pub dmax: Lane,
    pub sign: Lane,
    pub taumax: Lane,
    pub n_total: Lane,
    pub path_len: Lane,
    pub path_closed: Lane,
    pub anti_windup: Lane,
    pub u_cmd: Lane,
    pub u_cmd_after: Lane,
    pub step_time: Lane,
    pub k_u: Lane,
    pub cur_vmean: Lane,
    pub cur_chimean: Lane,
    pub cur_mu: Lane,
    pub cur_sv: Lane,
    pub cur_schi: Lane,
    pub cur_vmax: Lane,
    pub f_paper: Lane,
    pub rf_on: Lane,
    pub rf_rot: [[Lane; 2]; 6],
    pub corridor: Lane,
    /// The lanes' gains ([`EnvRecord::gains`]; they change only between block calls).
    pub gains: [Lane; NUM_GAINS],
    /// The fuzzy P term's gains in the form a period evaluates ([`FuzzyGains`]).
    pub fuzzy: FuzzyGains<V>,
}

impl Coeffs {
    /// Gather the coefficients of each lane's vehicle and the constants of its episode
    /// (`recs`: the block's [`W`] env records).
    #[inline(always)]
    pub(crate) fn gather(vehicles: &[Vehicle], b: &Block, recs: &[EnvRecord]) -> Coeffs {
        let mut c = Coeffs::default();
        c.gather_into(vehicles, b, recs);
        c
    }

    /// [`Coeffs::gather`] into `self`: every field of every lane is overwritten, so a
    /// `Coeffs` can be reused across blocks without being cleared.
    #[inline(always)]
    pub(crate) fn gather_into(&mut self, vehicles: &[Vehicle], b: &Block, recs: &[EnvRecord]) {
        for i in 0..NUM_GAINS {
            for l in 0..W {
                self.gains[i][l] = recs[l].gains[i];
            }
        }
        self.fuzzy = FuzzyGains::of_lanes(&self.gains);
        // each run of lanes with the same vehicle at once (a block has one run in most suites)
        let mut l = 0;
        while l < W {
            let v = b.vehicle[l];
            let end = (l..W).find(|j| b.vehicle[*j] != v).unwrap_or(W);
            dynamics::gather_vehicle(self, l..end, &vehicles[v as usize]);
            l = end;
        }
        for l in 0..W {
            self.set_episode(l, &recs[l].consts);
        }
    }

    /// Write lane `l`'s episode constants.
    #[inline(always)]
    fn set_episode(&mut self, l: usize, k: &EpisodeConsts) {
        self.n_total[l] = k.n_total;
        self.path_len[l] = k.path_len;
        self.path_closed[l] = k.path_closed;
        self.anti_windup[l] = k.anti_windup;
        self.u_cmd[l] = k.u_cmd;
        self.u_cmd_after[l] = k.u_cmd_after;
        self.step_time[l] = k.step_time;
        self.k_u[l] = k.k_u;
        self.cur_vmean[l] = k.cur_vmean;
        self.cur_chimean[l] = k.cur_chimean;
        self.cur_mu[l] = k.cur_mu;
        self.cur_sv[l] = k.cur_sv;
        self.cur_schi[l] = k.cur_schi;
        self.cur_vmax[l] = k.cur_vmax;
        self.f_paper[l] = k.f_paper;
        self.rf_on[l] = k.rf_on;
        self.corridor[l] = k.corridor;
        for j in 0..6 {
            self.rf_rot[j][0][l] = k.rf_rot[j][0];
            self.rf_rot[j][1][l] = k.rf_rot[j][1];
        }
    }
}
