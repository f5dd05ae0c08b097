//! rovtune-core: a batch simulator of underwater vehicles following paths with the hybrid
//! fuzzy P+ID heading controller, in pure Rust (no Python).
//!
//! The pieces are separate and swappable, and [`engine::Engine`] composes them:
//! - [`vehicle`]: vehicle parameter files (TOML), validated; the 3-DOF model of
//!   docs/model.md section 2.
//! - [`path`]: paths as constant-curvature pieces (circle, line, lawnmower, sinusoid, spline).
//! - [`suite`]: scenario suites (ranges, seeds) and the per-episode scenario sampler (it does
//!   not depend on the kernel).
//! - [`kernel`]: one control period of a block of [`kernel::W`] vehicles, one module per part
//!   of the model, fused by [`kernel::period`]: [`kernel::guidance`], [`kernel::controller`]
//!   (fuzzy P+ID and PID), [`kernel::dynamics`], [`kernel::integrator`] (RK4),
//!   [`kernel::disturbance`], [`kernel::metrics`], [`kernel::ends`], [`kernel::reset`]; the
//!   block state ([`kernel::Block`]) and each env's record ([`kernel::EnvRecord`]: its
//!   scenario and runtime fields) (docs/model.md sections 2-6, 8).
//! - [`control`]: gains, gain ranges, the action mapping of the tuning problem and the
//!   controller and action-mode names (docs/model.md section 9).
//! - [`certify`]: the stability-region check of retuned gains (circle criterion).
//! - [`loop_certificate`]: the certificate of the whole sampled path-following loop;
//!   [`falsification`] scores certificates against simulated random gains.
//! - [`engine`]: N environments in blocks, stepped with rayon, with resets, rewards and
//!   observations.
//! - [`math`]: deterministic branch-free `sincos`, `exp`, `atan2`, `ln`, `wrap`.
//!
//! Determinism: an environment's trajectory depends only on its suite, seed, episode index and
//! gains, never on the batch size, its position in the batch, the thread count or the SIMD
//! width of the machine.
#![deny(missing_docs)]
// Lane loops `for l in 0..W` index several arrays at once on purpose: that is the form the
// compiler vectorises.
#![allow(clippy::needless_range_loop)]

/// The floating-point type of all internal arithmetic.
pub type Real = f64;

pub mod certify;
pub mod control;
pub mod engine;
pub mod fuzzing;
pub mod error;
pub mod falsification;
pub mod kernel;
pub mod loop_certificate;
pub mod math;
pub mod simd;
pub mod path;
pub mod suite;
pub mod vehicle;

pub use engine::{Engine, EngineConfig};
pub use error::{Error, Result};
pub use suite::Suite;
pub use vehicle::Vehicle;
