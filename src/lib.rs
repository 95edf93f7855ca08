//! viewteach: teach a virtual 5-DOF robot hand a manipulation task with the keyboard, then
//! improve it by view-based actor-critic reinforcement learning (Shibata-style actor-critic on
//! PCA factor scores of camera images; see `../shared/paper.md`).
//!
//! This crate is the front end: the `viewteach` command line and its commands, batch
//! evaluation with its maps and Fig. 5 ([`eval`]), the whole-paper run ([`reproduce`]), a run's
//! reports ([`run_report`]), figures ([`plot`], [`text`]), shards and their merge ([`shard`]),
//! the teaching window ([`window`]), the Gymnasium-style environment of the Python package
//! ([`env`]), benchmarks and the soak. The engine it drives is in `systems/`: one plugin crate
//! per capability of the tick, and `vt_run` (re-exported here as [`scene`], [`learn`], [`rl`],
//! [`sil`] and the rest) for whole runs.

pub mod bench;
pub mod commands;
pub mod env;
pub mod eval;
pub mod plot;
pub mod reproduce;
pub mod run_report;
pub mod shard;
pub mod soak;
pub mod teach;
pub mod text;
pub mod window;

/// The git commit this build was made from (`git rev-parse HEAD` at build time, `unknown`
/// outside a checkout); `viewteach --version` and the report manifest print it.
pub const GIT_COMMIT: &str = env!("VIEWTEACH_GIT_COMMIT");

/// `viewteach --version`: the crate version and [`GIT_COMMIT`].
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (git commit ", env!("VIEWTEACH_GIT_COMMIT"), ")");

pub use vt_run::{app, calibrate, demo, grid, io, learn, limits, model, rl, scene, sil, success, waypoint};

pub use vt_camera as camera;
pub use vt_core as core;
pub use vt_physics as physics;
