//! The observation vector: its names, units, scales and descriptions, and its computation for
//! the lanes of a block.

use super::dispatch::dispatch;
use super::*;
use crate::kernel::{Coeffs, Sample};
use crate::math;
use crate::simd::{Flt, Mk, V};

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
/// How an observation entry is scaled from its value: divided by a scale, or multiplied by
/// its inverse (written as the product the engine computes, so results stay bit for bit).
#[derive(Clone, Copy)]
enum Scale {
    Div(Real),
    Mul(Real),
}

/// The scaling of each observation entry, the one table [`OBS_SCALES`] and the computation
/// of [`observe_block`] both read.
const SCALING: [Scale; OBS_DIM] = {
    use Scale::{Div, Mul};
    let pi = math::PI;
    [
        Div(10.0), Div(10.0), Div(pi), Div(pi), Div(0.5), Div(1.0), Div(2.0), Div(0.5), Div(2.0),
        Mul(10.0), Mul(10.0), Mul(10.0), Div(0.5), Div(0.5), Div(10.0),
        Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0), Div(1.0),
    ]
};

/// Scale of each observation entry: entry = value / scale, then clamped to [-10, 10].
pub const OBS_SCALES: [Real; OBS_DIM] = {
    let mut s = [0.0; OBS_DIM];
    let mut j = 0;
    while j < OBS_DIM {
        s[j] = match SCALING[j] {
            Scale::Div(d) => d,
            Scale::Mul(m) => 1.0 / m,
        };
        j += 1;
    }
    s
};

/// Observation entry `j` of the values `v` of a block's lanes: scaled, finite and of order
/// one whatever the state.
#[inline(always)]
fn entry_lanes(j: usize, v: V) -> V {
    let v = match SCALING[j] {
        Scale::Div(d) => v / V::splat(d),
        Scale::Mul(m) => V::splat(m) * v,
    };
    V::select(v.finite(), v.clamp_to(V::splat(-10.0), V::splat(10.0)), V::splat(0.0))
}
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


/// Guidance values of the lanes of a block at their current state (path pass and guidance
/// pass of a period, without advancing anything but the cached path piece).
#[inline(always)]
pub(super) fn guidance_now(b: &mut Block, sc: &[EnvRecord], c: &Coeffs, ctx: &Ctx) -> Sample {
    let mut smp = Sample::default();
    kernel::path_pass(b, sc, Mk([!0; W]), &mut smp);
    let _ = kernel::guidance_pass(b, c, ctx, &mut smp);
    smp
}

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
    let mut rows = [[0.0f32; OBS_DIM]; W];
    observe_into(b, sc, sh, c, &mut rows);
    rows
}

dispatch!(
    /// [`observe_into_impl`], compiled for the best instruction set and called, not inlined,
    /// from the decision step.
    pub(super) fn observe_into / observe_into_impl(b: &mut Block, sc: &[EnvRecord], sh: &Shared, c: &Coeffs, rows: &mut [[f32; OBS_DIM]; W]) -> ()
);

/// [`observe_block`] with the block's coefficients `c`, written into `rows` (every entry of
/// every lane).
#[inline(always)]
fn observe_into_impl(b: &mut Block, sc: &[EnvRecord], sh: &Shared, c: &Coeffs, rows: &mut [[f32; OBS_DIM]; W]) {
    let smp = guidance_now(b, sc, c, &sh.ctx);
    // the gains in use, normalised, on all lanes at once; a gain at the paper's value on
    // every lane (those the action mode leaves alone) has the known coordinate `paper_unit`
    // (`to_unit_lanes` gives every lane exactly the scalar `to_unit`)
    let mut units = [V([0.0; W]); NUM_GAINS];
    for (i, u) in units.iter_mut().enumerate() {
        let mut g = V([0.0; W]);
        for l in 0..W {
            g.0[l] = sc[l].gains[i];
        }
        *u = if g.0.iter().all(|x| *x == PAPER_GAINS[i]) { V::splat(sh.map.paper_unit[i]) } else { sh.map.to_unit_lanes(i, g) };
    }
    let mut ahead = [V([0.0; W]); 2];
    for l in 0..W {
        let a = look_ahead(b, l, &sc[l]);
        ahead[0].0[l] = a[0];
        ahead[1].0[l] = a[1];
    }
    let vals = values(b, sc, sh, c, &smp, &ahead, &units);
    for (j, v) in vals.into_iter().enumerate() {
        let x = entry_lanes(j, v);
        for l in 0..W {
            rows[l][j] = x.0[l] as f32;
        }
    }
}

/// The path curvatures 10 m and 25 m ahead of lane `l`'s virtual target: the cached piece
/// while the point is inside its range ([`Block::ahead_lo`]), else the piece `locate` finds
/// (the last one starting at or before the point), cached with its range.
#[inline(always)]
fn look_ahead(b: &mut Block, l: usize, sc: &EnvRecord) -> [Real; 2] {
    let path = &sc.scenario.path;
    for (j, dist) in [10.0, 25.0].into_iter().enumerate() {
        let s = path.wrap_s(b.s[l] + dist);
        if s >= b.ahead_lo[j][l] && s < b.ahead_hi[j][l] {
            continue;
        }
        let p = &path.pieces;
        let i = path.locate(s, b.ahead[j][l] as usize);
        b.ahead[j][l] = i as u32;
        b.ahead_lo[j][l] = if i == 0 { Real::NEG_INFINITY } else { p[i].s0 };
        b.ahead_hi[j][l] = if i + 1 == p.len() { Real::INFINITY } else { p[i + 1].s0 };
        b.ahead_kappa[j][l] = p[i].kappa;
    }
    [b.ahead_kappa[0][l], b.ahead_kappa[1][l]]
}

/// The unscaled observation values of a block's lanes (see [`OBS_NAMES`], [`OBS_UNITS`]),
/// with their look-ahead curvatures `ahead` and normalised gains `units`
/// ([`crate::control::ActionMap::to_unit_lanes`]): the scalar operations of each entry on
/// all lanes at once.
#[inline(always)]
fn values(b: &Block, sc: &[EnvRecord], sh: &Shared, c: &Coeffs, smp: &Sample, ahead: &[V; 2], units: &[V; NUM_GAINS]) -> [V; OBS_DIM] {
    let t = V::splat(sh.ctx.t);
    let zero = V::splat(0.0);
    let (ss, cs) = (V(smp.sin_sf), V(smp.cos_sf));
    let (vcx, vcy) = (V(smp.vcx), V(smp.vcy));
    let n_i = V(b.i_n);
    let some = n_i.gt(zero);
    let mut n_total = V([0.0; W]);
    let mut ki = V([0.0; W]);
    for l in 0..W {
        n_total.0[l] = sc[l].consts.n_total;
        ki.0[l] = sc[l].gains[G_KI];
    }
    let k = V(b.k);
    [
        V(smp.l_n),
        V(smp.l_t),
        V(smp.e),
        V(smp.psi_ws),
        V(b.r),
        V(smp.u_cmd) - V(b.u),
        V(smp.u_cmd),
        V(b.v),
        V(smp.vt),
        V(smp.kappa),
        ahead[0],
        ahead[1],
        vcx * cs + vcy * ss,
        -vcx * ss + vcy * cs,
        V::select(some, V(b.i_ct) / (n_i * t), zero),
        V::select(some, V(b.i_sat) / n_i, zero),
        ki * V(b.integ) / V(c.dmax),
        k / n_total.max(V::splat(1.0)),
        units[0],
        units[1],
        units[2],
        units[3],
        units[4],
        units[5],
        units[6],
        units[7],
        units[8],
        kernel::certified_at(b, c, k * t),
    ]
}

/// Whether lane `l` (episode `sc`) is past its episode's speed step at its current time
/// (control period `t`): the speed, and so the certificate, in force then.
#[inline(always)]
pub(crate) fn after_speed_step(b: &Block, l: usize, sc: &EnvRecord, t: Real) -> bool {
    b.k[l] * t >= sc.consts.step_time
}

/// 1.0 when the gains lane `l` uses are certified at the speed in force now, else 0.0.
#[inline(always)]
pub(crate) fn certified_now(b: &Block, l: usize, sc: &EnvRecord, t: Real) -> Real {
    if after_speed_step(b, l, sc, t) {
        b.certified_after[l]
    } else {
        b.certified[l]
    }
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
            let smp = guidance_now(&mut bb, sc, &c, &sh.ctx);
            for l in 0..W {
                if bi * W + l < self.n {
                    out.push([smp.l_t[l], smp.l_n[l], smp.e[l], smp.u_cmd[l], smp.vcx[l], smp.vcy[l]]);
                }
            }
        }
        out
    }
}
