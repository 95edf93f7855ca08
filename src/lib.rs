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
pub mod eval;
pub mod io;
pub mod learn;
pub mod limits;
pub mod model;
pub mod plot;
pub mod reproduce;
pub mod rl;
pub mod scene;
pub mod soak;
pub mod teach;
pub mod text;
pub mod window;

pub use vt_camera as camera;
pub use vt_core as core;
pub use vt_physics as physics;
