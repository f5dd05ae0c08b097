//! One control period for a block of [`W`] vehicles (SPEC sections 3-6 and 8).
//!
//! State lives in a [`Block`]: a struct of `[f64; W]` lanes, one lane per environment
//! (struct-of-arrays within the block, an array of blocks for the batch). The period runs in
//! passes over the lanes: (A) path geometry at the virtual target (per lane: piece lookup),
//! (B) errors, guidance, controller, rudder, surge force, disturbance and the metrics of the
//! sample, (C) RK4 over the period with inputs held, the virtual target and the wrap of `s`,
//! (D) the ocean-current processes and the episode end checks. Passes B and C are branch-free
//! loops the compiler vectorises; the same arithmetic runs on every lane whatever the SIMD
//! width, so results do not depend on it.

use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::control::*;
use crate::math::{atan2, sigmoid_pm, sincos, wrap};
use crate::suite::Scenario;
use crate::vehicle::Vehicle;
use crate::Real;

/// Lanes per block (the AVX-512 width of f64).
pub const W: usize = 8;
/// One value per lane.
pub type Lane = [Real; W];

/// Virtual-target gain k_s (1/s), SPEC section 4.
pub const K_S: Real = 1.0;
/// Cross-track error under which a vehicle counts as converged (m), SPEC section 8.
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

/// Vehicle coefficients gathered per lane for one block call.
#[allow(missing_docs)]
#[derive(Clone, Copy)]
pub struct Coeffs {
    pub inv_m11: Lane,
    pub a11: Lane,
    pub a12: Lane,
    pub a21: Lane,
    pub a22: Lane,
    pub m11: Lane,
    pub xuu: Lane,
    pub xu: Lane,
    pub xvr: Lane,
    pub xrr: Lane,
    pub yvv: Lane,
    pub yv: Lane,
    pub yrr: Lane,
    pub yuv: Lane,
    pub yur: Lane,
    pub yuudr: Lane,
    pub yd: Lane,
    pub nvv: Lane,
    pub nr: Lane,
    pub nrr: Lane,
    pub nuv: Lane,
    pub nur: Lane,
    pub nuudr: Lane,
    pub nd: Lane,
    pub dmax: Lane,
    pub sign: Lane,
    pub taumax: Lane,
}

impl Coeffs {
    /// Gather the coefficients of each lane's vehicle.
    pub fn gather(vehicles: &[Vehicle], idx: &[u16; W]) -> Coeffs {
        let mut c = Coeffs {
            inv_m11: [0.0; W],
            a11: [0.0; W],
            a12: [0.0; W],
            a21: [0.0; W],
            a22: [0.0; W],
            m11: [0.0; W],
            xuu: [0.0; W],
            xu: [0.0; W],
            xvr: [0.0; W],
            xrr: [0.0; W],
            yvv: [0.0; W],
            yv: [0.0; W],
            yrr: [0.0; W],
            yuv: [0.0; W],
            yur: [0.0; W],
            yuudr: [0.0; W],
            yd: [0.0; W],
            nvv: [0.0; W],
            nr: [0.0; W],
            nrr: [0.0; W],
            nuv: [0.0; W],
            nur: [0.0; W],
            nuudr: [0.0; W],
            nd: [0.0; W],
            dmax: [0.0; W],
            sign: [0.0; W],
            taumax: [0.0; W],
        };
        for l in 0..W {
            let v = &vehicles[idx[l] as usize];
            c.inv_m11[l] = v.inv_m11;
            c.a11[l] = v.inv_m2[0];
            c.a12[l] = v.inv_m2[1];
            c.a21[l] = v.inv_m2[2];
            c.a22[l] = v.inv_m2[3];
            c.m11[l] = v.m - v.X_udot;
            c.xuu[l] = v.X_uu;
            c.xu[l] = v.X_u;
            c.xvr[l] = v.X_vr + v.m;
            c.xrr[l] = v.X_rr;
            c.yvv[l] = v.Y_vv;
            c.yv[l] = v.Y_v;
            c.yrr[l] = v.Y_rr;
            c.yuv[l] = v.Y_uv;
            c.yur[l] = v.Y_ur - v.m;
            c.yuudr[l] = v.Y_uudr;
            c.yd[l] = v.Y_d;
            c.nvv[l] = v.N_vv;
            c.nr[l] = v.N_r;
            c.nrr[l] = v.N_rr;
            c.nuv[l] = v.N_uv;
            c.nur[l] = v.N_ur;
            c.nuudr[l] = v.N_uudr;
            c.nd[l] = v.N_d;
            c.dmax[l] = v.yaw_input_limit;
            c.sign[l] = v.rudder_sign;
            c.taumax[l] = v.surge_force_limit;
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
    pub u: Lane,
    pub v: Lane,
    pub r: Lane,
    /// Virtual-target arc length (m).
    pub s: Lane,
    /// Path piece of the virtual target (search hint).
    pub piece: [u32; W],
    /// Index of the next sample.
    pub k: [u32; W],
    /// Samples per episode.
    pub n_total: [u32; W],
    // controller memory
    pub e_prev: Lane,
    pub integ: Lane,
    pub d_prev: Lane,
    pub gains: [Lane; NUM_GAINS],
    /// Normalised coordinates of the gains (observations).
    pub gains_unit: [Lane; NUM_GAINS],
    pub anti_windup: [bool; W],
    // commanded speed
    pub u_cmd: Lane,
    pub u_cmd_after: Lane,
    pub step_time: Lane,
    pub k_u: Lane,
    // current processes
    pub cur_v: Lane,
    pub cur_chi: Lane,
    pub cur_vmean: Lane,
    pub cur_chimean: Lane,
    pub cur_mu: Lane,
    pub cur_sv: Lane,
    pub cur_schi: Lane,
    pub cur_vmax: Lane,
    // disturbance force
    pub f_paper: Lane,
    pub rf: [[Lane; 3]; 6],
    pub rf_on: [bool; W],
    pub corridor: Lane,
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
    pub m_last_bad: [i32; W],
    // decision-interval accumulators (reward, observations)
    pub i_ct: Lane,
    pub i_e2: Lane,
    pub i_d2: Lane,
    pub i_sat: Lane,
    pub i_n: Lane,
    // status
    pub done: [bool; W],
    pub end_reason: [u8; W],
    pub certified: [bool; W],
    pub decision: [u32; W],
    // streams
    pub seed: [u64; W],
    pub episode: [u64; W],
    pub rng: [Xoshiro256PlusPlus; W],
    /// Metrics of the last ended episode.
    pub last_metrics: [Lane; NUM_METRICS],
}

impl Default for Block {
    fn default() -> Self {
        use rand_xoshiro::rand_core::SeedableRng;
        let z = [0.0; W];
        Block {
            x: z,
            y: z,
            psi: z,
            u: z,
            v: z,
            r: z,
            s: z,
            piece: [0; W],
            k: [0; W],
            n_total: [1; W],
            e_prev: z,
            integ: z,
            d_prev: z,
            gains: std::array::from_fn(|i| [PAPER_GAINS[i]; W]),
            gains_unit: [z; NUM_GAINS],
            anti_windup: [true; W],
            u_cmd: z,
            u_cmd_after: z,
            step_time: [Real::INFINITY; W],
            k_u: z,
            cur_v: z,
            cur_chi: z,
            cur_vmean: z,
            cur_chimean: z,
            cur_mu: z,
            cur_sv: z,
            cur_schi: z,
            cur_vmax: z,
            f_paper: z,
            rf: [[z; 3]; 6],
            rf_on: [false; W],
            corridor: [1.0; W],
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
            m_last_bad: [-1; W],
            i_ct: z,
            i_e2: z,
            i_d2: z,
            i_sat: z,
            i_n: z,
            done: [true; W],
            end_reason: [END_RUNNING; W],
            certified: [false; W],
            decision: [0; W],
            seed: [0; W],
            episode: [0; W],
            rng: std::array::from_fn(|_| Xoshiro256PlusPlus::seed_from_u64(0)),
            last_metrics: [[Real::NAN; W]; NUM_METRICS],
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

/// Path geometry of the virtual target of each lane (pass A).
#[inline(always)]
pub fn path_pass(b: &mut Block, scen: &[Scenario], active: &[bool; W], smp: &mut Sample) {
    for l in 0..W {
        if !active[l] {
            continue;
        }
        let path = &scen[l].path;
        let mut hint = b.piece[l] as usize;
        let p = path.eval(b.s[l], &mut hint);
        b.piece[l] = hint as u32;
        smp.px[l] = p.x;
        smp.py[l] = p.y;
        smp.psi_sf[l] = p.psi;
        smp.sin_sf[l] = p.sin;
        smp.cos_sf[l] = p.cos;
        smp.kappa[l] = p.kappa;
    }
}

/// Guidance and control at the current state (pass B), without changing the block: fills
/// `smp` and returns the integrator sum the controller would keep.
#[inline(always)]
pub fn guidance_pass(b: &Block, c: &Coeffs, ctx: &Ctx, smp: &mut Sample, integ_out: &mut Lane, sat: &mut [bool; W]) {
    let t_per = ctx.t;
    let fuzzy = ctx.controller == Controller::Fuzzy;
    for l in 0..W {
        let (sp, cp) = sincos(b.psi[l]);
        let (sc, cc) = sincos(b.cur_chi[l]);
        let vcx = b.cur_v[l] * cc;
        let vcy = b.cur_v[l] * sc;
        let (u, v, r) = (b.u[l], b.v[l], b.r[l]);
        let xd = cp * u - sp * v + vcx;
        let yd = sp * u + cp * v + vcy;
        let vt = (xd * xd + yd * yd).sqrt();
        let slow = vt < 1e-3;
        let gx = if slow { cp } else { xd };
        let gy = if slow { sp } else { yd };
        let (ss, cs) = (smp.sin_sf[l], smp.cos_sf[l]);
        let dot = gx * cs + gy * ss;
        let crs = -gx * ss + gy * cs;
        let psi_ws = atan2(crs, dot);
        let along = if slow { vt * dot } else { dot };
        let dx = b.x[l] - smp.px[l];
        let dy = b.y[l] - smp.py[l];
        let l_t = cs * dx + ss * dy;
        let l_n = -ss * dx + cs * dy;
        let g = |i: usize| b.gains[i][l];
        let psi_a = -g(G_PSIL) * sigmoid_pm(g(G_KN) * l_n);
        let e = wrap(psi_a - psi_ws);
        let first = b.k[l] == 0;
        let e_dot = if first { 0.0 } else { wrap(e - b.e_prev[l]) / t_per };
        let p_term = p_term(fuzzy, e, e_dot, g(G_K), g(G_LAM), g(G_GE), g(G_GU), g(G_KP));
        let integ_try = b.integ[l] + e * t_per;
        let o_trial = p_term + g(G_KI) * integ_try - g(G_KD) * r;
        let hold = b.anti_windup[l] && o_trial.abs() > c.dmax[l] && e * o_trial > 0.0;
        let integ = if hold { b.integ[l] } else { integ_try };
        let o = p_term + g(G_KI) * integ - g(G_KD) * r;
        let d_raw = c.sign[l] * o;
        let d = d_raw.clamp(-c.dmax[l], c.dmax[l]);
        let t_now = b.k[l] as Real * t_per;
        let u_cmd = if t_now >= b.step_time[l] { b.u_cmd_after[l] } else { b.u_cmd[l] };
        let tau = c.m11[l] * b.k_u[l] * (u_cmd - u) - c.xuu[l] * u * u.abs() - c.xu[l] * u;
        let tau_x = tau.clamp(-c.taumax[l], c.taumax[l]);
        smp.l_t[l] = l_t;
        smp.l_n[l] = l_n;
        smp.psi_ws[l] = psi_ws;
        smp.psi_a[l] = psi_a;
        smp.e[l] = e;
        smp.e_dot[l] = e_dot;
        smp.o[l] = o;
        smp.d[l] = d;
        smp.tau_x[l] = tau_x;
        smp.vt[l] = vt;
        smp.vcx[l] = vcx;
        smp.vcy[l] = vcy;
        smp.u_cmd[l] = u_cmd;
        smp.xd[l] = xd;
        smp.yd[l] = yd;
        smp.along[l] = along;
        integ_out[l] = integ;
        sat[l] = d_raw.abs() > c.dmax[l];
    }
}

/// The proportional term: fuzzy (eq. 2-4, 9) `Kp Gu (2 / (1 + exp(-K s*)) - 1)` with
/// `s* = (lambda e + (1 - lambda) e_dot) / Ge`, or linear `Kp e` (PID, eq. 8).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn p_term(fuzzy: bool, e: Real, e_dot: Real, k: Real, lam: Real, ge: Real, gu: Real, kp: Real) -> Real {
    if fuzzy {
        let sstar = (lam * e + (1.0 - lam) * e_dot) / ge;
        kp * gu * sigmoid_pm(k * sstar)
    } else {
        kp * e
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn deriv(c: &Coeffs, l: usize, psi: Real, u: Real, v: Real, r: Real, inp: &[Real; 7]) -> [Real; 6] {
    let [d, tau_x, fx, fy, fn_, vcx, vcy] = *inp;
    let (sp, cp) = sincos(psi);
    let xdot = cp * u - sp * v + vcx;
    let ydot = sp * u + cp * v + vcy;
    let uu = u * u;
    let fxx = c.xuu[l] * u * u.abs() + c.xu[l] * u + c.xvr[l] * v * r + c.xrr[l] * r * r + tau_x + fx;
    let fyy = c.yvv[l] * v * v.abs() + c.yv[l] * v + c.yrr[l] * r * r.abs() + c.yuv[l] * u * v + c.yur[l] * u * r
        + c.yuudr[l] * uu * d
        + c.yd[l] * d
        + fy;
    let fnn = c.nvv[l] * v * v.abs() + c.nr[l] * r + c.nrr[l] * r * r.abs() + c.nuv[l] * u * v + c.nur[l] * u * r
        + c.nuudr[l] * uu * d
        + c.nd[l] * d
        + fn_;
    [
        xdot,
        ydot,
        r,
        c.inv_m11[l] * fxx,
        c.a11[l] * fyy + c.a12[l] * fnn,
        c.a21[l] * fyy + c.a22[l] * fnn,
    ]
}

/// One control period of every running lane; returns the number of lanes that ended.
///
/// `running[l]` selects the lanes that advance; the others are left exactly as they are.
#[inline(always)]
pub fn period(b: &mut Block, scen: &[Scenario], c: &Coeffs, ctx: &Ctx, running: &[bool; W], smp: &mut Sample) -> usize {
    let t_per = ctx.t;
    path_pass(b, scen, running, smp);
    let mut integ = [0.0; W];
    let mut sat = [false; W];
    guidance_pass(b, c, ctx, smp, &mut integ, &mut sat);

    // disturbance force at t_k: paper force from one sincos (multiple-angle identities)
    let any_rf = (0..W).any(|l| running[l] && b.rf_on[l]);
    let mut fx = [0.0; W];
    let mut fy = [0.0; W];
    let mut fz = [0.0; W];
    const SIN1: Real = 0.841_470_984_807_896_5;
    const COS1: Real = 0.540_302_305_868_139_8;
    for l in 0..W {
        let t_now = b.k[l] as Real * t_per;
        let (s1, c1) = sincos(0.05 * t_now);
        let s2 = 2.0 * s1 * c1;
        let c2 = c1 * c1 - s1 * s1;
        let sin_01 = s2 * COS1 + c2 * SIN1; // sin(0.1 t + 1)
        let sin_015 = s1 * (3.0 - 4.0 * s1 * s1); // sin(0.15 t)
        let sin_02 = 2.0 * s2 * c2; // sin(0.2 t)
        let fp = b.f_paper[l];
        fx[l] = fp * 2.0 * sin_02;
        fy[l] = fp * 3.0 * sin_01;
        fz[l] = fp * sin_015;
    }
    if any_rf {
        for l in 0..W {
            let t_now = b.k[l] as Real * t_per;
            let mut f = [0.0; 3];
            for (j, comp) in b.rf.iter().enumerate() {
                let (s, _) = sincos(comp[1][l] * t_now + comp[2][l]);
                f[j / 2] += comp[0][l] * s;
            }
            fx[l] += f[0];
            fy[l] += f[1];
            fz[l] += f[2];
        }
    }

    // record the sample; corridor check
    let mut ending = [END_RUNNING; W];
    for l in 0..W {
        // a state that is already non-finite (e.g. set from outside) ends the episode before
        // anything of it is recorded
        let finite = b.x[l].is_finite() && b.y[l].is_finite() && b.psi[l].is_finite() && b.u[l].is_finite() && b.v[l].is_finite() && b.r[l].is_finite() && b.s[l].is_finite();
        if running[l] && !finite {
            ending[l] = END_NON_FINITE;
        }
        let run = running[l] && finite;
        let m = |acc: Real, inc: Real| if run { acc + inc } else { acc };
        let ln_abs = smp.l_n[l].abs();
        let e = smp.e[l];
        let d = smp.d[l];
        b.m_iae_ct[l] = m(b.m_iae_ct[l], ln_abs * t_per);
        b.m_ss_ct[l] = m(b.m_ss_ct[l], smp.l_n[l] * smp.l_n[l]);
        b.m_max_ct[l] = if run { b.m_max_ct[l].max(ln_abs) } else { b.m_max_ct[l] };
        b.m_iae_at[l] = m(b.m_iae_at[l], smp.l_t[l].abs() * t_per);
        b.m_ss_e[l] = m(b.m_ss_e[l], e * e);
        b.m_effort[l] = m(b.m_effort[l], d * d * t_per);
        let var = if b.k[l] == 0 { 0.0 } else { (d - b.d_prev[l]).abs() };
        b.m_var[l] = m(b.m_var[l], var);
        b.m_sat[l] = m(b.m_sat[l], if sat[l] { 1.0 } else { 0.0 });
        b.m_cert[l] = m(b.m_cert[l], if b.certified[l] { 1.0 } else { 0.0 });
        if run && ln_abs >= CONVERGED {
            b.m_last_bad[l] = b.k[l] as i32;
        }
        b.i_ct[l] = m(b.i_ct[l], ln_abs * t_per);
        b.i_e2[l] = m(b.i_e2[l], e * e * t_per);
        b.i_d2[l] = m(b.i_d2[l], d * d * t_per);
        b.i_sat[l] = m(b.i_sat[l], if sat[l] { 1.0 } else { 0.0 });
        b.i_n[l] = m(b.i_n[l], 1.0);
        if run && !(ln_abs <= b.corridor[l]) {
            ending[l] = END_CORRIDOR;
        }
    }

    // RK4 with inputs held, then the virtual target
    let h = t_per / ctx.n_sub as Real;
    for l in 0..W {
        let inp = [smp.d[l], smp.tau_x[l], fx[l], fy[l], fz[l], smp.vcx[l], smp.vcy[l]];
        let (mut x, mut y, mut psi, mut u, mut v, mut r) = (b.x[l], b.y[l], b.psi[l], b.u[l], b.v[l], b.r[l]);
        for _ in 0..ctx.n_sub {
            let k1 = deriv(c, l, psi, u, v, r, &inp);
            let k2 = deriv(c, l, psi + 0.5 * h * k1[2], u + 0.5 * h * k1[3], v + 0.5 * h * k1[4], r + 0.5 * h * k1[5], &inp);
            let k3 = deriv(c, l, psi + 0.5 * h * k2[2], u + 0.5 * h * k2[3], v + 0.5 * h * k2[4], r + 0.5 * h * k2[5], &inp);
            let k4 = deriv(c, l, psi + h * k3[2], u + h * k3[3], v + h * k3[4], r + h * k3[5], &inp);
            let w6 = h / 6.0;
            x += w6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
            y += w6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
            psi += w6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
            u += w6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]);
            v += w6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]);
            r += w6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]);
        }
        let s_new = b.s[l] + t_per * (smp.along[l] + K_S * smp.l_t[l]);
        let finite = x.is_finite() && y.is_finite() && psi.is_finite() && u.is_finite() && v.is_finite() && r.is_finite() && s_new.is_finite();
        if running[l] && !finite {
            ending[l] = END_NON_FINITE;
        }
        let adv = running[l] && ending[l] == END_RUNNING;
        let keep = |old: Real, new: Real| if adv { new } else { old };
        b.x[l] = keep(b.x[l], x);
        b.y[l] = keep(b.y[l], y);
        b.psi[l] = keep(b.psi[l], wrap(psi));
        b.u[l] = keep(b.u[l], u);
        b.v[l] = keep(b.v[l], v);
        b.r[l] = keep(b.r[l], r);
        b.s[l] = keep(b.s[l], s_new);
        b.e_prev[l] = if running[l] { smp.e[l] } else { b.e_prev[l] };
        b.integ[l] = if running[l] { integ[l] } else { b.integ[l] };
        b.d_prev[l] = if running[l] { smp.d[l] } else { b.d_prev[l] };
    }

    // wrap s on closed paths, current processes, clocks and episode ends
    let sqrt_t = t_per.sqrt();
    let mut ended = 0;
    for l in 0..W {
        if !running[l] {
            continue;
        }
        let path = &scen[l].path;
        b.s[l] = path.wrap_s(b.s[l]);
        if ending[l] == END_RUNNING {
            let (w1, w2) = if b.cur_sv[l] > 0.0 || b.cur_schi[l] > 0.0 {
                let a: Real = StandardNormal.sample(&mut b.rng[l]);
                let c2: Real = StandardNormal.sample(&mut b.rng[l]);
                (a, c2)
            } else {
                (0.0, 0.0)
            };
            let mu = b.cur_mu[l];
            let vv = b.cur_v[l] + t_per * mu * (b.cur_vmean[l] - b.cur_v[l]) + b.cur_sv[l] * sqrt_t * w1;
            b.cur_v[l] = vv.clamp(0.0, b.cur_vmax[l]);
            let chi = b.cur_chi[l] + t_per * mu * wrap(b.cur_chimean[l] - b.cur_chi[l]) + b.cur_schi[l] * sqrt_t * w2;
            b.cur_chi[l] = wrap(chi);
        }
        b.k[l] += 1;
        if ending[l] == END_RUNNING && b.k[l] >= b.n_total[l] {
            ending[l] = END_TIME;
        }
        if ending[l] != END_RUNNING {
            b.done[l] = true;
            b.end_reason[l] = ending[l];
            finish_metrics(b, l, t_per);
            ended += 1;
        }
    }
    ended
}

/// Metrics of the episode so far in lane `l`, in [`METRIC_NAMES`] order.
pub fn metrics_of(b: &Block, l: usize, t_per: Real) -> [Real; NUM_METRICS] {
    let n = b.k[l].max(1) as Real;
    let diverged = b.end_reason[l] == END_CORRIDOR || b.end_reason[l] == END_NON_FINITE;
    let k_count = b.k[l] as i64;
    let last_bad = b.m_last_bad[l] as i64;
    let converge = if last_bad < 0 {
        0.0
    } else if last_bad >= k_count - 1 {
        Real::NAN
    } else {
        (last_bad + 1) as Real * t_per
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
        b.k[l] as Real * t_per,
        b.m_cert[l] / n,
    ]
}

fn finish_metrics(b: &mut Block, l: usize, t_per: Real) {
    let m = metrics_of(b, l, t_per);
    for (i, v) in m.iter().enumerate() {
        b.last_metrics[i][l] = *v;
    }
}

/// Put lane `l` at the start of the episode described by `sc` (its generator already advanced
/// past the scenario draws).
pub fn reset_lane(b: &mut Block, l: usize, sc: &Scenario, suite: &crate::suite::Suite, vehicle: u16, rng: Xoshiro256PlusPlus) {
    let mut hint = 0;
    let p0 = sc.path.eval(0.0, &mut hint);
    b.x[l] = p0.x + p0.cos * sc.along_offset - p0.sin * sc.lateral_offset;
    b.y[l] = p0.y + p0.sin * sc.along_offset + p0.cos * sc.lateral_offset;
    b.psi[l] = wrap(p0.psi + sc.heading_error);
    b.u[l] = 0.0;
    b.v[l] = 0.0;
    b.r[l] = 0.0;
    b.s[l] = 0.0;
    b.piece[l] = 0;
    b.k[l] = 0;
    b.n_total[l] = suite.samples();
    b.e_prev[l] = 0.0;
    b.integ[l] = 0.0;
    b.d_prev[l] = 0.0;
    b.anti_windup[l] = !suite.paper_mode;
    b.u_cmd[l] = sc.u_cmd;
    b.u_cmd_after[l] = sc.u_cmd_after;
    b.step_time[l] = sc.step_time;
    b.k_u[l] = suite.k_u;
    b.cur_v[l] = sc.current_speed;
    b.cur_chi[l] = wrap(sc.current_direction);
    b.cur_vmean[l] = sc.current_speed;
    b.cur_chimean[l] = wrap(sc.current_direction);
    b.cur_mu[l] = suite.current_mu;
    b.cur_sv[l] = suite.sigma_speed;
    b.cur_schi[l] = suite.sigma_direction;
    b.cur_vmax[l] = suite.max_speed;
    b.f_paper[l] = sc.paper_force;
    for (j, comp) in sc.rf.iter().enumerate() {
        for q in 0..3 {
            b.rf[j][q][l] = comp[q];
        }
    }
    b.rf_on[l] = sc.random_force > 0.0;
    b.corridor[l] = suite.corridor;
    b.vehicle[l] = vehicle;
    b.m_iae_ct[l] = 0.0;
    b.m_ss_ct[l] = 0.0;
    b.m_max_ct[l] = 0.0;
    b.m_iae_at[l] = 0.0;
    b.m_ss_e[l] = 0.0;
    b.m_effort[l] = 0.0;
    b.m_var[l] = 0.0;
    b.m_sat[l] = 0.0;
    b.m_cert[l] = 0.0;
    b.m_last_bad[l] = -1;
    b.i_ct[l] = 0.0;
    b.i_e2[l] = 0.0;
    b.i_d2[l] = 0.0;
    b.i_sat[l] = 0.0;
    b.i_n[l] = 0.0;
    b.done[l] = false;
    b.end_reason[l] = END_RUNNING;
    b.decision[l] = 0;
    b.rng[l] = rng;
}

