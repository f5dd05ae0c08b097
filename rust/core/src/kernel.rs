//! One control period for a block of [`W`] vehicles (docs/model.md sections 3-6 and 8).
//!
//! State lives in a [`Block`]: a struct of `[f64; W]` lanes, one lane per environment
//! (struct-of-arrays within the block, an array of blocks for the batch). The period runs in
//! passes over the lanes: (A) path geometry at the virtual target (the block caches each lane's
//! path piece; only lanes that left theirs look the path up),
//! (B) errors, guidance, controller, rudder, surge force, disturbance and the metrics of the
//! sample, (C) RK4 over the period with inputs held, the virtual target and the wrap of `s`,
//! (D) the ocean-current processes (vectorised xoshiro256++ and Box-Muller noise) and the
//! episode end checks. Everything but the piece lookup runs on [`V`] lanes with selects
//! instead of branches; the same arithmetic runs on every lane whatever the SIMD width, so
//! results do not depend on it. Lanes that are not running compute too, and their results are
//! discarded by masks.

use rand_xoshiro::rand_core::Rng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::control::*;
use crate::math::{atan2, floor, ln_pos, sigmoid_pm, sincos, sincos_add, sincos_uniform, wrap};
use crate::path::Piece;
use crate::simd::{unit_open0, Flt, Mk, Xoshiro8, V};
use crate::suite::Scenario;
use crate::vehicle::Vehicle;
use crate::Real;

pub use crate::simd::W;
/// One value per lane.
pub type Lane = [Real; W];

/// Virtual-target gain k_s (1/s), docs/model.md section 4.
pub const K_S: Real = 1.0;
/// Cross-track error under which a vehicle counts as converged (m), docs/model.md section 8.
pub const CONVERGED: Real = 0.5;

/// Why an episode ended (index = code).
pub const END_REASONS: [&str; 4] = ["running", "time_limit", "corridor", "non_finite"];
/// Episode running.
pub const END_RUNNING: u8 = 0;
/// Time limit reached (truncation).
pub const END_TIME: u8 = 1;
/// Left the corridor (termination).
pub const END_CORRIDOR: u8 = 2;
/// State became non-finite (termination).
pub const END_NON_FINITE: u8 = 3;
/// Surge or sway speed through the water (m/s) beyond which the state counts as exploding
/// (ends the episode as [`END_NON_FINITE`]): five times the largest commanded speed a suite
/// may set.
pub const EXPLODING_SPEED: Real = 100.0;
/// Yaw rate (rad/s) beyond which the state counts as exploding.
pub const EXPLODING_YAW_RATE: Real = 100.0;

/// Episode metrics, in output order.
pub const METRIC_NAMES: [&str; 13] = [
    "iae_cross_track",
    "rms_cross_track",
    "max_cross_track",
    "iae_along_track",
    "rms_heading_error",
    "rudder_effort",
    "rudder_variation",
    "saturation_fraction",
    "converge_time",
    "success",
    "diverged",
    "duration",
    "certified_fraction",
];
/// Number of metrics.
pub const NUM_METRICS: usize = METRIC_NAMES.len();

/// What the kernel reads of a lane's episode: constant during the episode, set at reset
/// ([`reset_lane`]), stored per environment beside its [`Scenario`] and gathered into
/// [`Coeffs`] once per block call, so the per-period state ([`Block`]) stays small.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub struct EpisodeConsts {
    /// Samples per episode (integer as f64).
    pub n_total: Real,
    /// Path length (m).
    pub path_len: Real,
    /// 1.0 for closed paths.
    pub path_closed: Real,
    /// 1.0 with anti-windup, 0.0 in paper mode.
    pub anti_windup: Real,
    pub u_cmd: Real,
    pub u_cmd_after: Real,
    pub step_time: Real,
    pub k_u: Real,
    /// Gauss-Markov current: means, rate, noise intensities, speed bound.
    pub cur_vmean: Real,
    pub cur_chimean: Real,
    pub cur_mu: Real,
    pub cur_sv: Real,
    pub cur_schi: Real,
    pub cur_vmax: Real,
    /// Paper force scale.
    pub f_paper: Real,
    /// 1.0 when the random force is on.
    pub rf_on: Real,
    /// `(cos w T, sin w T)` of each random-force term.
    pub rf_rot: [[Real; 2]; 6],
    pub corridor: Real,
}

impl Default for EpisodeConsts {
    fn default() -> Self {
        EpisodeConsts {
            n_total: 1.0,
            path_len: 1.0,
            path_closed: 0.0,
            anti_windup: 1.0,
            u_cmd: 0.0,
            u_cmd_after: 0.0,
            step_time: Real::INFINITY,
            k_u: 0.0,
            cur_vmean: 0.0,
            cur_chimean: 0.0,
            cur_mu: 0.0,
            cur_sv: 0.0,
            cur_schi: 0.0,
            cur_vmax: 0.0,
            f_paper: 0.0,
            rf_on: 0.0,
            rf_rot: [[1.0, 0.0]; 6],
            corridor: 1.0,
        }
    }
}

/// Vehicle coefficients and episode constants ([`EpisodeConsts`]) gathered per lane for one
/// block call.
///
/// The accelerations are kept in the form the RK4 stages evaluate them: the inverse mass
/// matrix is multiplied into the hydrodynamic coefficients once here, so a stage computes
/// `u' = cu . [u|u|, u, v r, r^2] + const`, `v' = cv . m + const`, `r' = cr . m + const`
/// with the monomials `m = [v|v|, v, r, r|r|, u v, u r, u^2 delta]` (docs/model.md section 2's model,
/// regrouped; the constant parts hold the period's inputs, see [`Held`]).
#[allow(missing_docs)]
#[derive(Clone, Copy)]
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
    /// The lanes' gains ([`crate::suite::Scenario::gains`]; they change only between block calls).
    pub gains: [Lane; NUM_GAINS],
    /// The fuzzy P term's gains in the form a period evaluates ([`FuzzyGains`]).
    pub fuzzy: FuzzyGains<V>,
}

/// The gains of the fuzzy P term (eq. 2-4, 9) prepared for evaluation: `K`, `lambda`,
/// `1 - lambda`, `1 / Ge` and `Kp Gu`.
#[derive(Clone, Copy, Debug)]
#[allow(missing_docs)]
pub struct FuzzyGains<T> {
    pub k: T,
    pub lam: T,
    pub lam1: T,
    pub inv_ge: T,
    pub kpgu: T,
}

impl<T: Flt> FuzzyGains<T> {
    /// From `K`, `lambda`, `Ge`, `Gu`, `Kp`.
    #[inline(always)]
    pub fn new(k: T, lam: T, ge: T, gu: T, kp: T) -> Self {
        FuzzyGains { k, lam, lam1: T::splat(1.0) - lam, inv_ge: T::splat(1.0) / ge, kpgu: kp * gu }
    }
    /// `Kp Gu (2 / (1 + exp(-K s*)) - 1)` with `s* = (lambda e + (1 - lambda) e_dot) / Ge`.
    #[inline(always)]
    pub fn p_term(&self, e: T, e_dot: T) -> T {
        let sstar = (self.lam * e + self.lam1 * e_dot) * self.inv_ge;
        self.kpgu * sigmoid_pm(self.k * sstar)
    }
}

impl Coeffs {
    /// Gather the coefficients of each lane's vehicle and the constants of its episode
    /// (`scen`: the block's [`W`] scenarios).
    #[inline(always)]
    pub fn gather(vehicles: &[Vehicle], b: &Block, scen: &[Scenario]) -> Coeffs {
        let idx = &b.vehicle;
        let gains: [Lane; NUM_GAINS] = std::array::from_fn(|i| std::array::from_fn(|l| scen[l].gains[i]));
        let g = |i: usize| V(gains[i]);
        let fuzzy = FuzzyGains::new(g(G_K), g(G_LAM), g(G_GE), g(G_GU), g(G_KP));
        let z = [0.0; W];
        let mut c = Coeffs {
            inv_m11: z,
            cu: [z; 4],
            cv: [z; 7],
            cr: [z; 7],
            a11: z,
            a12: z,
            a21: z,
            a22: z,
            yd: z,
            nd: z,
            m11: z,
            xuu: z,
            xu: z,
            dmax: z,
            sign: z,
            taumax: z,
            n_total: z,
            path_len: z,
            path_closed: z,
            anti_windup: z,
            u_cmd: z,
            u_cmd_after: z,
            step_time: z,
            k_u: z,
            cur_vmean: z,
            cur_chimean: z,
            cur_mu: z,
            cur_sv: z,
            cur_schi: z,
            cur_vmax: z,
            f_paper: z,
            rf_on: z,
            rf_rot: [[z; 2]; 6],
            corridor: z,
            gains,
            fuzzy,
        };
        for l in 0..W {
            let v = &vehicles[idx[l] as usize];
            let [a11, a12, a21, a22] = v.inv_m2;
            let im = v.inv_m11;
            c.inv_m11[l] = im;
            for (j, x) in [v.X_uu, v.X_u, v.X_vr + v.m, v.X_rr].into_iter().enumerate() {
                c.cu[j][l] = im * x;
            }
            let ys = [v.Y_vv, v.Y_v, 0.0, v.Y_rr, v.Y_uv, v.Y_ur - v.m, v.Y_uudr];
            let ns = [v.N_vv, 0.0, v.N_r, v.N_rr, v.N_uv, v.N_ur, v.N_uudr];
            for j in 0..7 {
                c.cv[j][l] = a11 * ys[j] + a12 * ns[j];
                c.cr[j][l] = a21 * ys[j] + a22 * ns[j];
            }
            c.a11[l] = a11;
            c.a12[l] = a12;
            c.a21[l] = a21;
            c.a22[l] = a22;
            c.yd[l] = v.Y_d;
            c.nd[l] = v.N_d;
            c.m11[l] = v.m - v.X_udot;
            c.xuu[l] = v.X_uu;
            c.xu[l] = v.X_u;
            c.dmax[l] = v.yaw_input_limit;
            c.sign[l] = v.rudder_sign;
            c.taumax[l] = v.surge_force_limit;
            let k = &scen[l].consts;
            c.n_total[l] = k.n_total;
            c.path_len[l] = k.path_len;
            c.path_closed[l] = k.path_closed;
            c.anti_windup[l] = k.anti_windup;
            c.u_cmd[l] = k.u_cmd;
            c.u_cmd_after[l] = k.u_cmd_after;
            c.step_time[l] = k.step_time;
            c.k_u[l] = k.k_u;
            c.cur_vmean[l] = k.cur_vmean;
            c.cur_chimean[l] = k.cur_chimean;
            c.cur_mu[l] = k.cur_mu;
            c.cur_sv[l] = k.cur_sv;
            c.cur_schi[l] = k.cur_schi;
            c.cur_vmax[l] = k.cur_vmax;
            c.f_paper[l] = k.f_paper;
            c.rf_on[l] = k.rf_on;
            c.corridor[l] = k.corridor;
            for j in 0..6 {
                c.rf_rot[j][0][l] = k.rf_rot[j][0];
                c.rf_rot[j][1][l] = k.rf_rot[j][1];
            }
        }
        c
    }
}

/// The state of [`W`] environments.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub struct Block {
    // vehicle state
    pub x: Lane,
    pub y: Lane,
    pub psi: Lane,
    /// `(sin psi, cos psi)`, carried: computed in full at reset, then advanced by the RK4
    /// heading increment each period with the small-angle addition ([`sincos_add`]), so no
    /// period evaluates a full `sincos` of the heading (rounding drift ~1e-16 per period).
    pub sc_psi: [Lane; 2],
    pub u: Lane,
    pub v: Lane,
    pub r: Lane,
    /// Virtual-target arc length (m).
    pub s: Lane,
    /// Path piece of the virtual target (its index; the fields are cached in `pc`).
    pub piece: [u32; W],
    /// That piece in lanes, for the path pass: `[s0, x0, y0, psi0, kappa, sin0, cos0]` (see
    /// [`Piece`]), refreshed only when `s` leaves `[s0, pc_end)`.
    pub pc: [Lane; 7],
    /// End of the cached piece's arc-length range: the next piece's `s0` (+inf for the last).
    pub pc_end: Lane,
    /// Index of the next sample (an integer stored as f64).
    pub k: Lane,
    // controller memory
    pub e_prev: Lane,
    pub integ: Lane,
    pub d_prev: Lane,
    // current processes
    pub cur_v: Lane,
    pub cur_chi: Lane,
    /// `(sin, cos)` of `cur_chi`, carried like [`Block::sc_psi`].
    pub sc_chi: [Lane; 2],
    // disturbance force
    /// Phasor `(sin, cos)` of `0.05 t` (the paper force's base angle), advanced by exact
    /// rotations each period instead of evaluating `sincos` (see [`Ctx::pf_rot`]).
    pub pf: [Lane; 2],
    /// Random-force terms `a sin(w t + phi)` and `a cos(w t + phi)`, advanced by rotation.
    pub rf_s: [Lane; 6],
    pub rf_c: [Lane; 6],
    /// Index of the lane's vehicle in the engine's vehicle table.
    pub vehicle: [u16; W],
    // metrics accumulators
    pub m_iae_ct: Lane,
    pub m_ss_ct: Lane,
    pub m_max_ct: Lane,
    pub m_iae_at: Lane,
    pub m_ss_e: Lane,
    pub m_effort: Lane,
    pub m_var: Lane,
    pub m_sat: Lane,
    pub m_cert: Lane,
    /// Last sample with |l_n| >= 0.5 m (-1 for none).
    pub m_last_bad: Lane,
    // decision-interval accumulators (reward, observations)
    pub i_ct: Lane,
    pub i_e2: Lane,
    pub i_d2: Lane,
    pub i_sat: Lane,
    pub i_n: Lane,
    // status
    pub done: [bool; W],
    pub end_reason: [u8; W],
    /// Why the last ended episode ended (kept across resets, for same-step autoreset).
    pub last_end_reason: [u8; W],
    /// 1.0 when the gains in use are certified at the commanded speed before the speed step.
    pub certified: Lane,
    /// The same after the speed step.
    pub certified_after: Lane,
    pub decision: [u32; W],
    // streams (the stream ids live in the scenario record)
    /// Noise generators of the current processes.
    pub rng: Xoshiro8,
}

impl Default for Block {
    fn default() -> Self {
        let z = [0.0; W];
        Block {
            x: z,
            y: z,
            psi: z,
            sc_psi: [z, [1.0; W]],
            u: z,
            v: z,
            r: z,
            s: z,
            piece: [0; W],
            pc: Piece::ORIGIN.fields().map(|f| [f; W]),
            pc_end: [Real::INFINITY; W],
            k: z,
            e_prev: z,
            integ: z,
            d_prev: z,
            cur_v: z,
            cur_chi: z,
            sc_chi: [z, [1.0; W]],
            pf: [z, [1.0; W]],
            rf_s: [z; 6],
            rf_c: [z; 6],
            vehicle: [0; W],
            m_iae_ct: z,
            m_ss_ct: z,
            m_max_ct: z,
            m_iae_at: z,
            m_ss_e: z,
            m_effort: z,
            m_var: z,
            m_sat: z,
            m_cert: z,
            m_last_bad: [-1.0; W],
            i_ct: z,
            i_e2: z,
            i_d2: z,
            i_sat: z,
            i_n: z,
            done: [true; W],
            end_reason: [END_RUNNING; W],
            last_end_reason: [END_RUNNING; W],
            certified: z,
            certified_after: z,
            decision: [0; W],
            rng: Xoshiro8::default(),
        }
    }
}

/// Engine-wide constants of a period.
#[derive(Clone, Copy, Debug)]
pub struct Ctx {
    /// Control period T (s).
    pub t: Real,
    /// RK4 substeps.
    pub n_sub: u32,
    /// Controller kind.
    pub controller: Controller,
    /// `(cos 0.05 T, sin 0.05 T)`: one period's rotation of [`Block::pf`].
    pub pf_rot: (Real, Real),
    /// `1 / T` (the controller's difference quotient multiplies by it).
    pub inv_t: Real,
}

impl Ctx {
    /// The context of control period `t` with `n_sub` RK4 substeps.
    pub fn new(t: Real, n_sub: u32, controller: Controller) -> Ctx {
        let (s, c) = sincos(0.05 * t);
        Ctx { t, n_sub, controller, pf_rot: (c, s), inv_t: 1.0 / t }
    }
}

/// Values of one sample (pass B), kept for traces and observations.
#[derive(Clone, Copy, Debug, Default)]
#[allow(missing_docs)]
pub struct Sample {
    pub px: Lane,
    pub py: Lane,
    pub psi_sf: Lane,
    pub kappa: Lane,
    pub l_t: Lane,
    pub l_n: Lane,
    pub psi_ws: Lane,
    pub psi_a: Lane,
    pub e: Lane,
    pub e_dot: Lane,
    pub o: Lane,
    pub d: Lane,
    pub tau_x: Lane,
    pub vt: Lane,
    pub vcx: Lane,
    pub vcy: Lane,
    pub u_cmd: Lane,
    pub xd: Lane,
    pub yd: Lane,
    pub along: Lane,
    pub sin_sf: Lane,
    pub cos_sf: Lane,
}

#[inline(always)]
fn v(a: &Lane) -> V {
    V(*a)
}

/// Path geometry of the virtual target of each lane (pass A): the piece lookup per lane, the
/// piece formula on all lanes ([`crate::path::piece_at`], shared with the scalar path code).
/// `s` is already wrapped on closed paths (at reset and after every update).
#[inline(always)]
pub fn path_pass(b: &mut Block, scen: &[Scenario], active: Mk, smp: &mut Sample) {
    let s = v(&b.s);
    let stale = V::and(active, !V::and(s.ge(v(&b.pc[0])), s.lt(v(&b.pc_end))));
    if stale.any() {
        refresh_pieces(b, scen, stale);
    }
    let f = |j: usize| v(&b.pc[j]);
    let kappa = f(4);
    let [px, py, psi_sf, sin_sf, cos_sf] = crate::path::piece_at(f(0), f(1), f(2), f(3), kappa, f(5), f(6), s);
    smp.px = px.0;
    smp.py = py.0;
    smp.psi_sf = psi_sf.0;
    smp.sin_sf = sin_sf.0;
    smp.cos_sf = cos_sf.0;
    smp.kappa = kappa.0;
}

/// Locate the pieces of the `stale` lanes (their `s` left the cached piece) and cache them.
#[inline(never)]
fn refresh_pieces(b: &mut Block, scen: &[Scenario], stale: Mk) {
    for l in 0..W {
        if stale.get(l) {
            let path = &scen[l].path;
            // past the cached piece: search up from the next one (its start is `pc_end`),
            // without touching the cached piece's line again; the result is the same from
            // any hint (the last piece starting at or before `s`)
            let i = b.piece[l] as usize;
            let i = path.locate(b.s[l], if b.s[l] >= b.pc_end[l] { i + 1 } else { i });
            set_piece(b, l, path, i);
        }
    }
}

/// Make piece `i` of `path` lane `l`'s piece (index and cached fields).
pub fn set_piece(b: &mut Block, l: usize, path: &crate::path::Path, i: usize) {
    b.piece[l] = i as u32;
    for (j, f) in path.pieces[i].fields().into_iter().enumerate() {
        b.pc[j][l] = f;
    }
    b.pc_end[l] = path.pieces.get(i + 1).map_or(Real::INFINITY, |p| p.s0);
    // the piece after next is the one the next refresh reads: start loading it now (paths of
    // thousands of envs do not fit the caches, and this miss would stall the next refresh)
    #[cfg(target_arch = "x86_64")]
    if let Some(p) = path.pieces.get(i + 2) {
        // Safety: prefetching has no effect on program state; the pointer is valid anyway.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T1 }>((p as *const Piece).cast()) };
    }
}

/// Guidance and control at the current state (pass B), without changing the block: fills
/// `smp` and returns the integrator sum the controller keeps and the saturation mask.
#[inline(always)]
pub fn guidance_pass(b: &Block, c: &Coeffs, ctx: &Ctx, smp: &mut Sample) -> (V, Mk) {
    let t_per = V::splat(ctx.t);
    let zero = V::splat(0.0);
    let (sp, cp) = (v(&b.sc_psi[0]), v(&b.sc_psi[1]));
    let (sc, cc) = (v(&b.sc_chi[0]), v(&b.sc_chi[1]));
    let cur = v(&b.cur_v);
    let vcx = cur * cc;
    let vcy = cur * sc;
    let (u, vv, r) = (v(&b.u), v(&b.v), v(&b.r));
    let xd = cp * u - sp * vv + vcx;
    let yd = sp * u + cp * vv + vcy;
    let vt = (xd * xd + yd * yd).sqrt();
    let slow = vt.lt(V::splat(1e-3));
    let gx = V::select(slow, cp, xd);
    let gy = V::select(slow, sp, yd);
    let (ss, cs) = (v(&smp.sin_sf), v(&smp.cos_sf));
    let dot = gx * cs + gy * ss;
    let crs = -gx * ss + gy * cs;
    let psi_ws = atan2(crs, dot);
    let along = V::select(slow, vt * dot, dot);
    let dx = v(&b.x) - v(&smp.px);
    let dy = v(&b.y) - v(&smp.py);
    let l_t = cs * dx + ss * dy;
    let l_n = -ss * dx + cs * dy;
    let g = |i: usize| V(c.gains[i]);
    let psi_a = -g(G_PSIL) * sigmoid_pm(g(G_KN) * l_n);
    let e = wrap(psi_a - psi_ws);
    let first = v(&b.k).eq(zero);
    let e_dot = V::select(first, zero, wrap(e - v(&b.e_prev)) * V::splat(ctx.inv_t));
    let p_term = if ctx.controller == Controller::Fuzzy { c.fuzzy.p_term(e, e_dot) } else { g(G_KP) * e };
    let integ_try = v(&b.integ) + e * t_per;
    let o_trial = p_term + g(G_KI) * integ_try - g(G_KD) * r;
    let dmax = v(&c.dmax);
    let hold = V::and(V::and(v(&c.anti_windup).gt(V::splat(0.5)), o_trial.abs().gt(dmax)), (e * o_trial).gt(zero));
    let integ = V::select(hold, v(&b.integ), integ_try);
    let o = p_term + g(G_KI) * integ - g(G_KD) * r;
    let d_raw = v(&c.sign) * o;
    let d = d_raw.clamp_to(-dmax, dmax);
    let t_now = v(&b.k) * t_per;
    let u_cmd = V::select(t_now.ge(v(&c.step_time)), v(&c.u_cmd_after), v(&c.u_cmd));
    let tau = v(&c.m11) * v(&c.k_u) * (u_cmd - u) - v(&c.xuu) * u * u.abs() - v(&c.xu) * u;
    let taumax = v(&c.taumax);
    let tau_x = tau.clamp_to(-taumax, taumax);
    smp.l_t = l_t.0;
    smp.l_n = l_n.0;
    smp.psi_ws = psi_ws.0;
    smp.psi_a = psi_a.0;
    smp.e = e.0;
    smp.e_dot = e_dot.0;
    smp.o = o.0;
    smp.d = d.0;
    smp.tau_x = tau_x.0;
    smp.vt = vt.0;
    smp.vcx = vcx.0;
    smp.vcy = vcy.0;
    smp.u_cmd = u_cmd.0;
    smp.xd = xd.0;
    smp.yd = yd.0;
    smp.along = along.0;
    (integ, d_raw.abs().gt(dmax))
}

/// The proportional term: fuzzy (eq. 2-4, 9) `Kp Gu (2 / (1 + exp(-K s*)) - 1)` with
/// `s* = (lambda e + (1 - lambda) e_dot) / Ge`, or linear `Kp e` (PID, eq. 8).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn p_term<T: Flt>(fuzzy: bool, e: T, e_dot: T, k: T, lam: T, ge: T, gu: T, kp: T) -> T {
    if fuzzy {
        FuzzyGains::new(k, lam, ge, gu, kp).p_term(e, e_dot)
    } else {
        kp * e
    }
}

/// What a period holds constant in the RK4 stages: the current's velocity and the parts of
/// the accelerations that do not depend on the state (rudder, surge force, disturbance).
#[derive(Clone, Copy)]
struct Held {
    vcx: V,
    vcy: V,
    /// `inv_m11 (tau_x + X_d)`.
    u0: V,
    /// `M^-1 (Y_d delta + Y_dist, N_d delta + N_dist)`.
    v0: V,
    r0: V,
    /// The `u^2 delta` coefficients times `delta`.
    vd: V,
    rd: V,
}

impl Held {
    #[inline(always)]
    fn new(c: &Coeffs, d: V, tau_x: V, [fx, fy, fz]: [V; 3], vcx: V, vcy: V) -> Held {
        let fy = v(&c.yd) * d + fy;
        let fn_ = v(&c.nd) * d + fz;
        Held { vcx, vcy, u0: v(&c.inv_m11) * (tau_x + fx), v0: v(&c.a11) * fy + v(&c.a12) * fn_, r0: v(&c.a21) * fy + v(&c.a22) * fn_, vd: v(&c.cv[6]) * d, rd: v(&c.cr[6]) * d }
    }
}

/// Time derivative of `(x, y, psi, u, v, r)` given `(sin psi, cos psi)` and the held inputs.
#[inline(always)]
fn deriv(c: &Coeffs, (sp, cp): (V, V), u: V, vv: V, r: V, hd: &Held) -> [V; 6] {
    let xdot = cp * u - sp * vv + hd.vcx;
    let ydot = sp * u + cp * vv + hd.vcy;
    let uu = u * u;
    let m = [vv * vv.abs(), vv, r, r * r.abs(), u * vv, u * r];
    let (cu, cv, cr) = (&c.cu, &c.cv, &c.cr);
    let udot = v(&cu[0]) * (u * u.abs()) + v(&cu[1]) * u + v(&cu[2]) * (vv * r) + v(&cu[3]) * (r * r) + hd.u0;
    let vdot = v(&cv[0]) * m[0] + v(&cv[1]) * m[1] + v(&cv[2]) * m[2] + v(&cv[3]) * m[3] + v(&cv[4]) * m[4] + v(&cv[5]) * m[5] + hd.vd * uu + hd.v0;
    let rdot = v(&cr[0]) * m[0] + v(&cr[1]) * m[1] + v(&cr[2]) * m[2] + v(&cr[3]) * m[3] + v(&cr[4]) * m[4] + v(&cr[5]) * m[5] + hd.rd * uu + hd.r0;
    [xdot, ydot, r, udot, vdot, rdot]
}

/// Wrap the new virtual-target arc length `s` into `[0, len)` on the `closed` lanes. A period
/// moves `s` by much less than a path length, so adding or subtracting `len` once does it;
/// lanes that land outside (absurd speeds, non-finite values, rounding onto `len`) take the
/// `floor` form, out of line and only when such a lane exists.
#[inline(always)]
fn wrap_s(s: V, len: V, closed: Mk, run: Mk) -> V {
    let zero = V::splat(0.0);
    let sw = V::select(s.ge(len), s - len, V::select(s.lt(zero), s + len, s));
    let bad = V::and(V::and(closed, run), !V::and(sw.ge(zero), sw.lt(len)));
    let sw = if bad.any() { wrap_s_floor(s, len, sw, bad) } else { sw };
    V::select(closed, sw, s)
}

#[cold]
#[inline(never)]
fn wrap_s_floor(s: V, len: V, sw: V, bad: Mk) -> V {
    let f = s - len * floor(s / len);
    V::select(bad, V::select(f.ge(len), V::splat(0.0), f), sw)
}

/// Advance the phasor `(s, co)` by the rotation `r = (cos, sin)` on the lanes of `m`.
#[inline(always)]
fn rotate(s: &mut Lane, co: &mut Lane, r: &[Lane; 2], m: Mk) {
    let (sj, cj, rc, rs) = (v(s), v(co), v(&r[0]), v(&r[1]));
    *s = V::select(m, sj * rc + cj * rs, sj).0;
    *co = V::select(m, cj * rc - sj * rs, cj).0;
}

/// One control period of every running lane; returns the number of lanes that ended.
///
/// `running[l]` selects the lanes that advance; the others are left exactly as they are.
#[inline(always)]
pub fn period(b: &mut Block, scen: &[Scenario], c: &Coeffs, ctx: &Ctx, running: &[bool; W], smp: &mut Sample) -> usize {
    let t_per = ctx.t;
    let tv = V::splat(t_per);
    let zero = V::splat(0.0);
    let one = V::splat(1.0);
    let run_m = Mk::from_bools(running);
    path_pass(b, scen, run_m, smp);
    let (integ, sat) = guidance_pass(b, c, ctx, smp);
    let sc_psi = (v(&b.sc_psi[0]), v(&b.sc_psi[1]));

    // disturbance force at t_k: the paper's three sinusoids from the phasor of 0.05 t; the
    // random sum of sinusoids from its phasors (both advanced by rotation below)
    let t_now = v(&b.k) * tv;
    let (s1, c1) = (v(&b.pf[0]), v(&b.pf[1]));
    let s2 = V::splat(2.0) * s1 * c1;
    let c2 = c1 * c1 - s1 * s1;
    let sin_01 = s2 * V::splat(0.540_302_305_868_139_8) + c2 * V::splat(0.841_470_984_807_896_5); // sin(0.1 t + 1)
    let sin_015 = s1 * (V::splat(3.0) - V::splat(4.0) * s1 * s1); // sin(0.15 t)
    let sin_02 = V::splat(2.0) * s2 * c2; // sin(0.2 t)
    let fp = v(&c.f_paper);
    let mut fx = fp * V::splat(2.0) * sin_02;
    let mut fy = fp * V::splat(3.0) * sin_01;
    let mut fz = fp * sin_015;
    let rf_any = V::and(run_m, v(&c.rf_on).gt(V::splat(0.5))).any();
    if rf_any {
        fx = fx + (v(&b.rf_s[0]) + v(&b.rf_s[1]));
        fy = fy + (v(&b.rf_s[2]) + v(&b.rf_s[3]));
        fz = fz + (v(&b.rf_s[4]) + v(&b.rf_s[5]));
    }

    // record the sample (a state already non-finite ends the episode unrecorded); corridor
    let (x, y, psi, u, vv, r, s) = (v(&b.x), v(&b.y), v(&b.psi), v(&b.u), v(&b.v), v(&b.r), v(&b.s));
    let finite = V::and(V::and(V::and(x.finite(), y.finite()), V::and(psi.finite(), u.finite())), V::and(V::and(vv.finite(), r.finite()), s.finite()));
    // ... and so do non-finite controller or guidance values (absurd but valid gains)
    let finite = V::and(finite, V::and(V::and(v(&smp.e).finite(), v(&smp.d).finite()), V::and(v(&smp.l_n).finite(), v(&smp.l_t).finite())));
    let finite = V::and(finite, V::and(v(&smp.tau_x).finite(), v(&smp.along).finite()));
    let rec = V::and(run_m, finite);
    // (a function, not a closure: closures over 16-lane values are not always inlined)
    #[inline(always)]
    fn acc_add(acc: &mut Lane, inc: V, rec: Mk) {
        *acc = V::select(rec, v(acc) + inc, v(acc)).0;
    }
    macro_rules! add {
        ($acc:expr, $inc:expr) => {
            acc_add($acc, $inc, rec)
        };
    }
    let l_n = v(&smp.l_n);
    let ln_abs = l_n.abs();
    let e = v(&smp.e);
    let d = v(&smp.d);
    let k = v(&b.k);
    let satf = V::select(sat, one, zero);
    add!(&mut b.m_iae_ct, ln_abs * tv);
    add!(&mut b.m_ss_ct, l_n * l_n);
    b.m_max_ct = V::select(rec, v(&b.m_max_ct).max(ln_abs), v(&b.m_max_ct)).0;
    add!(&mut b.m_iae_at, v(&smp.l_t).abs() * tv);
    add!(&mut b.m_ss_e, e * e);
    add!(&mut b.m_effort, d * d * tv);
    add!(&mut b.m_var, V::select(k.eq(zero), zero, (d - v(&b.d_prev)).abs()));
    add!(&mut b.m_sat, satf);
    add!(&mut b.m_cert, V::select(t_now.ge(v(&c.step_time)), v(&b.certified_after), v(&b.certified)));
    b.m_last_bad = V::select(V::and(rec, ln_abs.ge(V::splat(CONVERGED))), k, v(&b.m_last_bad)).0;
    add!(&mut b.i_ct, ln_abs * tv);
    add!(&mut b.i_e2, e * e * tv);
    add!(&mut b.i_d2, d * d * tv);
    add!(&mut b.i_sat, satf);
    add!(&mut b.i_n, one);
    // ending codes as floats: 0 running, 2 corridor, 3 non-finite (1, time limit, set below)
    let mut ending = zero;
    ending = V::select(V::and(rec, !ln_abs.le(v(&c.corridor))), V::splat(END_CORRIDOR as Real), ending);
    ending = V::select(V::and(run_m, !finite), V::splat(END_NON_FINITE as Real), ending);

    // RK4 with inputs held, then the virtual target
    let h = V::splat(t_per / ctx.n_sub as Real);
    let half = V::splat(0.5) * h;
    let w6 = h / V::splat(6.0);
    let two = V::splat(2.0);
    let inp = Held::new(c, d, v(&smp.tau_x), [fx, fy, fz], v(&smp.vcx), v(&smp.vcy));
    let (mut nx, mut ny, mut npsi, mut nu, mut nv, mut nr) = (x, y, psi, u, vv, r);
    // sin and cos of the heading at every stage are small turns from the carried ones
    // (angle addition, see sincos_add), and so are those of the next heading
    let mut scn = sc_psi;
    for _ in 0..ctx.n_sub {
        let k1 = deriv(c, scn, nu, nv, nr, &inp);
        let k2 = deriv(c, sincos_add(npsi, scn, half * k1[2]), nu + half * k1[3], nv + half * k1[4], nr + half * k1[5], &inp);
        let k3 = deriv(c, sincos_add(npsi, scn, half * k2[2]), nu + half * k2[3], nv + half * k2[4], nr + half * k2[5], &inp);
        let k4 = deriv(c, sincos_add(npsi, scn, h * k3[2]), nu + h * k3[3], nv + h * k3[4], nr + h * k3[5], &inp);
        macro_rules! step {
            ($i:expr) => {
                w6 * (k1[$i] + two * k2[$i] + two * k3[$i] + k4[$i])
            };
        }
        nx = nx + step!(0);
        ny = ny + step!(1);
        let dpsi = step!(2);
        scn = sincos_add(npsi, scn, dpsi);
        npsi = npsi + dpsi;
        nu = nu + step!(3);
        nv = nv + step!(4);
        nr = nr + step!(5);
    }
    let s_new = s + tv * (v(&smp.along) + V::splat(K_S) * v(&smp.l_t));
    let s_new = wrap_s(s_new, v(&c.path_len), v(&c.path_closed).gt(V::splat(0.5)), run_m);
    let new_finite = V::and(V::and(V::and(nx.finite(), ny.finite()), V::and(npsi.finite(), nu.finite())), V::and(V::and(nv.finite(), nr.finite()), s_new.finite()));
    // an exploding state (speeds no vehicle reaches: the integration diverging) ends the
    // episode as non-finite too, before it can pass for an ordinary corridor exit; NaN fails
    // these comparisons as well
    let sane = V::and(V::and(nu.abs().le(V::splat(EXPLODING_SPEED)), nv.abs().le(V::splat(EXPLODING_SPEED))), nr.abs().le(V::splat(EXPLODING_YAW_RATE)));
    let new_finite = V::and(new_finite, sane);
    ending = V::select(V::and(V::and(run_m, ending.eq(zero)), !new_finite), V::splat(END_NON_FINITE as Real), ending);
    let adv = V::and(run_m, ending.eq(zero));
    b.x = V::select(adv, nx, x).0;
    b.y = V::select(adv, ny, y).0;
    b.psi = V::select(adv, wrap(npsi), psi).0;
    b.sc_psi[0] = V::select(adv, scn.0, sc_psi.0).0;
    b.sc_psi[1] = V::select(adv, scn.1, sc_psi.1).0;
    b.u = V::select(adv, nu, u).0;
    b.v = V::select(adv, nv, vv).0;
    b.r = V::select(adv, nr, r).0;
    b.s = V::select(adv, s_new, s).0;
    b.e_prev = V::select(run_m, e, v(&b.e_prev)).0;
    b.integ = V::select(run_m, integ, v(&b.integ)).0;
    b.d_prev = V::select(run_m, d, v(&b.d_prev)).0;

    // current processes: Gauss-Markov speed and direction with Box-Muller noise; a lane draws
    // noise only when its process is noisy, so its stream never depends on other lanes
    let noisy = V::and(adv, V::or(v(&c.cur_sv).gt(zero), v(&c.cur_schi).gt(zero)));
    let (w1, w2) = if noisy.any() {
        let u1 = unit_open0(b.rng.next_masked(noisy));
        let rad = (V::splat(-2.0) * ln_pos(u1)).sqrt();
        let (sn, cn) = sincos_uniform(b.rng.next_masked(noisy));
        (V::select(noisy, rad * cn, zero), V::select(noisy, rad * sn, zero))
    } else {
        (zero, zero)
    };
    let sqrt_t = V::splat(t_per.sqrt());
    let mu = v(&c.cur_mu);
    let cv = v(&b.cur_v);
    let cv_new = (cv + tv * mu * (v(&c.cur_vmean) - cv) + v(&c.cur_sv) * sqrt_t * w1).clamp_to(zero, v(&c.cur_vmax));
    let chi = v(&b.cur_chi);
    let dchi = tv * mu * wrap(v(&c.cur_chimean) - chi) + v(&c.cur_schi) * sqrt_t * w2;
    let chi_new = wrap(chi + dchi);
    let (sc_old, cc_old) = (v(&b.sc_chi[0]), v(&b.sc_chi[1]));
    let (sc_new, cc_new) = sincos_add(chi, (sc_old, cc_old), dchi);
    b.cur_v = V::select(adv, cv_new, cv).0;
    b.cur_chi = V::select(adv, chi_new, chi).0;
    b.sc_chi[0] = V::select(adv, sc_new, sc_old).0;
    b.sc_chi[1] = V::select(adv, cc_new, cc_old).0;

    // clocks, disturbance phasors and episode ends
    let k_new = k + one;
    b.k = V::select(run_m, k_new, k).0;
    let [p0, p1] = &mut b.pf;
    rotate(p0, p1, &[[ctx.pf_rot.0; W], [ctx.pf_rot.1; W]], run_m);
    if rf_any {
        // one call per term, written out: a loop over the terms gets vectorised across the
        // terms (gathers and scatters) instead of across the lanes
        let ([s0, s1, s2, s3, s4, s5], [c0, c1, c2, c3, c4, c5]) = (&mut b.rf_s, &mut b.rf_c);
        rotate(s0, c0, &c.rf_rot[0], run_m);
        rotate(s1, c1, &c.rf_rot[1], run_m);
        rotate(s2, c2, &c.rf_rot[2], run_m);
        rotate(s3, c3, &c.rf_rot[3], run_m);
        rotate(s4, c4, &c.rf_rot[4], run_m);
        rotate(s5, c5, &c.rf_rot[5], run_m);
    }
    ending = V::select(V::and(V::and(run_m, ending.eq(zero)), k_new.ge(v(&c.n_total))), V::splat(END_TIME as Real), ending);
    let ended = V::and(run_m, ending.gt(zero));
    let mut count = 0;
    if ended.any() {
        for l in 0..W {
            if ended.get(l) {
                b.done[l] = true;
                b.end_reason[l] = ending.0[l] as u8;
                b.last_end_reason[l] = ending.0[l] as u8;
                count += 1;
            }
        }
    }
    count
}

/// Metrics of the episode so far in lane `l`, in [`METRIC_NAMES`] order.
pub fn metrics_of(b: &Block, l: usize, t_per: Real) -> [Real; NUM_METRICS] {
    let n = b.k[l].max(1.0);
    let diverged = b.end_reason[l] == END_CORRIDOR || b.end_reason[l] == END_NON_FINITE;
    let last_bad = b.m_last_bad[l];
    let converge = if last_bad < 0.0 {
        0.0
    } else if last_bad >= b.k[l] - 1.0 {
        Real::NAN
    } else {
        (last_bad + 1.0) * t_per
    };
    let success = !converge.is_nan() && !diverged;
    [
        b.m_iae_ct[l],
        (b.m_ss_ct[l] / n).sqrt(),
        b.m_max_ct[l],
        b.m_iae_at[l],
        (b.m_ss_e[l] / n).sqrt(),
        b.m_effort[l],
        b.m_var[l],
        b.m_sat[l] / n,
        converge,
        if success { 1.0 } else { 0.0 },
        if diverged { 1.0 } else { 0.0 },
        b.k[l] * t_per,
        b.m_cert[l] / n,
    ]
}

/// Metrics of the last ended episode of lane `l` (NaN before any ended): the lane's own
/// accumulators while it is done, else those its scenario saved when the next episode began.
pub fn last_metrics(b: &Block, l: usize, sc: &Scenario, t_per: Real) -> [Real; NUM_METRICS] {
    if b.done[l] && b.k[l] > 0.0 {
        metrics_of(b, l, t_per)
    } else {
        sc.last_metrics
    }
}

/// Put lane `l` at the start of the episode described by `sc`; `rng` (already advanced past
/// the scenario draws) seeds the lane's noise generator.
pub fn reset_lane(b: &mut Block, l: usize, sc: &mut Scenario, suite: &crate::suite::Suite, vehicle: u16, mut rng: Xoshiro256PlusPlus) {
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
    sc.consts = EpisodeConsts {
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
    };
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
    b.rng.set_lane(l, [rng.next_u64(), rng.next_u64(), rng.next_u64(), rng.next_u64()]);
}
