//! The per-period state of a block of [`W`] environments ([`Block`]: one lane per env) and the
//! values of one sample ([`Sample`]) that traces and observations read.

use crate::path::Piece;
use crate::simd::Xoshiro8;
use crate::Real;

use super::{Lane, END_RUNNING, W};

/// The state of [`W`] environments.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)]
pub(crate) struct Block {
    // vehicle state
    pub x: Lane,
    pub y: Lane,
    pub psi: Lane,
    /// `(sin psi, cos psi)`, carried: computed in full at reset, then advanced by the RK4
    /// heading increment each period with the small-angle addition ([`crate::math::sincos_add`]), so no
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
    /// The pieces 10 m and 25 m ahead of the virtual target at the last observation (the
    /// observation's look-ahead curvatures): their indices, where a search starts (any value
    /// gives the same piece), and the arc-length range `[lo, hi)` in which each stays the
    /// piece found, with its curvature, so an observation reads the path only when the
    /// look-ahead point left its piece (an empty range after a reset). A cache, so not part of
    /// a snapshot (restore empties it).
    #[serde(skip)]
    pub ahead: [[u32; W]; 2],
    #[serde(skip)]
    pub ahead_lo: [Lane; 2],
    #[serde(skip)]
    pub ahead_hi: [Lane; 2],
    #[serde(skip)]
    pub ahead_kappa: [Lane; 2],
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
    /// rotations each period instead of evaluating `sincos` (see [`super::Ctx::pf_rot`]).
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
    // streams (the stream ids live in the env record, [`super::EnvRecord`])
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
            ahead: [[0; W]; 2],
            ahead_lo: [[Real::INFINITY; W]; 2],
            ahead_hi: [[Real::NEG_INFINITY; W]; 2],
            ahead_kappa: [[0.0; W]; 2],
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
