//! viewteach runs: everything between one tick of the plugins and a command line.
//!
//! The plugin crates in `systems/` each own one capability of the tick (physics, camera, pca,
//! policy, learning, teaching). This crate drives whole runs over all of them, so that the CLI,
//! `reproduce`, the benches, the Python package and the examples call one API:
//!
//! - the scene: its typed, validated configuration of every plugin and Table I ([`scene`]), and
//!   the app that assembles the plugins for it ([`app`]);
//! - demonstrations and models, as data and as files ([`demo`], [`model`]; deterministic
//!   safetensors and atomic writes in [`io`], memory bounds in [`limits`]);
//! - supervised learning (eq. 1's basis, BPM on the demonstrations' teaching signals, eqs. 2–3)
//!   and noise-free playback ([`learn`]), r_goal calibration ([`calibrate`]), the one true-state
//!   success definition per task ([`success`]), the evaluation grids ([`grid`]);
//! - reinforcement learning: the paper's actor-critic loop with checkpoints ([`rl`], §VI-A,
//!   eqs. 4–16) and the engine's view-based self-imitation learner `vsil` ([`sil`]) with its
//!   pick-and-place carry waypoint ([`waypoint`]).
//!
//! Why a crate of its own rather than `vt_learning`: `vt_learning` is a plugin of the tick
//! (reward, targets, exploration, the episode components) that the others do not depend on; a
//! run needs every plugin (it builds the app, fits the PCA, trains the policy, records
//! demonstrations), so it sits above all of them and no plugin depends on it.
//!
//! The cube's true pose is read here only to score (success maps, a run's success), never by a
//! learner's state, reward, goal check or stopping rule.

pub mod app;
pub mod calibrate;
pub mod demo;
pub mod grid;
pub mod io;
pub mod learn;
pub mod limits;
pub mod model;
pub mod rl;
pub mod scene;
pub mod sil;
pub mod success;
pub mod waypoint;
