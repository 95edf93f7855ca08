//! The true-state success of each task: the one definition by which everything is scored —
//! evaluation maps, an RL run's success, the r_goal calibration, the Python environment's
//! `success` and a demonstration's outcome. It reads the cube's true pose, so no learner decision
//! may use it (README, "View-based"): it scores, it never steers.
//!
//! - Pushing: the cube's centre ends within the goal tolerance in the table plane.
//! - Pick-and-place: also resting on the table (centre within [`ON_TABLE`] of its resting
//!   height), the hand open (α < [`OPEN_ALPHA`]), and the cube lifted at least [`MIN_LIFT`] at
//!   some point of the episode, so that a cube slid to the goal is not a pick-and-place.
//!
//! Until 2026-12-16 episodes and demonstrations were judged by two predicates (episodes: α < 0.1
//! and no lift; demonstrations: α < 0.05, a 3 cm lift, and fingertips clear of the cube's top).
//! The one left keeps the episodes' α < 0.1 and the demonstrations' lift. Adding the lift cut the
//! bundled pick-and-place SL success map from 18 to 5 of 45 (`viewteach eval`, README
//! "Supervised learning"): 13 of those "successes" were cubes slid to the goal.

use vt_core::{N_DOF, Task};

use crate::scene::Scene;

/// Lowest cube lift above its resting height (m) that makes a pick.
pub const MIN_LIFT: f32 = 0.03;
/// The hand counts as open below this finger bend (rad).
pub const OPEN_ALPHA: f32 = 0.1;
/// The cube rests on the table when its centre is within this of its resting height (m).
pub const ON_TABLE: f32 = 0.003;

/// An episode's (or a demonstration's) end by the true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Final cube-to-goal distance in the table plane, m.
    pub final_distance: f32,
    /// Highest lift of the cube above its resting height during the episode, m.
    pub max_lift: f32,
    /// The cube rests on the table at the end.
    pub on_table: bool,
    /// The hand is open at the end.
    pub released: bool,
    /// Success by the task's definition (module docs).
    pub success: bool,
}

/// Judges the end of an episode: the cube's final centre `cube` (x, y, z), the hand's final DOFs,
/// and the highest cube centre z seen during the episode.
pub fn judge(scene: &Scene, cube: [f32; 3], dof: [f32; N_DOF], max_z: f32) -> Outcome {
    let g = scene.goal.position;
    let final_distance = ((cube[0] - g[0]).powi(2) + (cube[1] - g[1]).powi(2)).sqrt();
    let rest = scene.physics.cube.size / 2.0;
    let max_lift = max_z - rest;
    let on_table = (cube[2] - rest).abs() < ON_TABLE;
    let released = dof[4] < OPEN_ALPHA;
    let within = final_distance <= scene.goal.tolerance;
    let success = match scene.meta.task {
        Task::Push => within,
        Task::PickPlace => within && on_table && released && max_lift >= MIN_LIFT,
    };
    Outcome { final_distance, max_lift, on_table, released, success }
}
