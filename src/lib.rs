//! viewteach: teach a virtual 5-DOF robot hand a manipulation task with the keyboard, then
//! improve it by view-based actor-critic reinforcement learning (Shibata-style actor-critic on
//! PCA factor scores of camera images; see `../shared/paper.md`).
//!
//! This crate is the engine's core: scene loading ([`scene`]), app assembly ([`app`]), file
//! writing ([`io`]) and the `viewteach` command line. The ECS plugins live in `systems/`.

pub mod app;
pub mod bench;
pub mod calibrate;
pub mod commands;
pub mod demo;
pub mod env;
pub mod eval;
pub mod io;
pub mod learn;
pub mod limits;
pub mod model;
pub mod plot;
pub mod reproduce;
pub mod rl;
pub mod run_report;
pub mod scene;
pub mod shard;
pub mod sil;
pub mod soak;
pub mod success;
pub mod teach;
pub mod text;
pub mod waypoint;
pub mod window;

/// The git commit this build was made from (`git rev-parse HEAD` at build time, `unknown`
/// outside a checkout); `viewteach --version` and the report manifest print it.
pub const GIT_COMMIT: &str = env!("VIEWTEACH_GIT_COMMIT");

/// `viewteach --version`: the crate version and [`GIT_COMMIT`].
pub const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (git commit ", env!("VIEWTEACH_GIT_COMMIT"), ")");

pub use vt_camera as camera;
pub use vt_core as core;
pub use vt_physics as physics;
