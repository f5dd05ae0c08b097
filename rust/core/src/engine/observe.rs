//! The observation vector: its names, units, scales and descriptions, and its computation for
//! the lanes of a block.

use super::*;
use crate::kernel::{Coeffs, Sample};
use crate::math;
use crate::simd::Mk;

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


/// Observations of the lanes of a block at their current state (see [`OBS_NAMES`]).
#[inline(always)]
pub(super) fn observe_block(b: &mut Block, sc: &[EnvRecord], sh: &Shared, gathered: Option<&Coeffs>) -> [[f32; OBS_DIM]; W] {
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

impl Engine {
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
}
