//! Shared vocabulary of the viewteach engine: the stage enum that orders every tick, the
//! per-episode slot index, the five degrees of freedom, the render-facing description of the
//! scene's bodies, and the seed derivation every random draw goes through.
//!
//! This crate owns no simulation state. It exists so that the feature plugins (physics, camera,
//! and later pca, policy, learning, teaching) can talk to each other without depending on each
//! other: physics *writes* [`PoseBatch`], the camera *reads* it, and neither knows the other.

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use glam::{Quat, Vec3};
use serde::Deserialize;

/// The stages of one control step, in order. [`CorePlugin`] chains them once; feature plugins
/// only put their systems into a stage.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SimSet {
    /// Turn each hand's commanded Δx into new PD targets (clamped to the limits).
    ApplyActions,
    /// Advance every episode's physics world by one control step (several substeps).
    StepPhysics,
    /// Rasterize every episode's camera view into the frame batch.
    Render,
    /// Project the frame batch onto the PCA basis (eq. 1).
    Project,
    /// Compute rewards and episode ends (eqs. 12–14).
    Reward,
    /// Run the actor with exploration noise (eqs. 6–10) to choose the next Δx.
    Act,
    /// Learning bookkeeping: each agent's step (s_t, a(s_t), a'(s_t), V(s_t), r_t) into its
    /// trajectory. The TD targets (eqs. 4, 5, 11) and the retrainings need the whole episode,
    /// so the run's driver (`vt_run::rl`, `vt_run::sil`) computes them between episodes.
    Learn,
}

/// The schedule that starts episodes afresh between ticks. A driver writes [`ResetPlan`] and
/// runs it (`app.world_mut().run_schedule(Reset)`); its stages are [`SimSet`]'s, chained as in
/// `Update`, and each plugin puts into it the reset of what it owns: physics rebuilds the
/// slot's world and its hand and cube components (in [`SimSet::StepPhysics`]), the camera draws
/// the first view ([`SimSet::Render`]), pca projects it ([`SimSet::Project`]), learning clears
/// the reward memory ([`SimSet::Reward`]), policy the agent ([`SimSet::Act`]), learning the
/// episode, trajectory and exploration ([`SimSet::Learn`]). No code outside a plugin touches
/// its components to reset them.
#[derive(bevy_ecs::schedule::ScheduleLabel, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Reset;

/// Where an episode's cube starts: x, y on the table (m) and yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeStart {
    /// x of the cube centre, metres.
    pub x: f32,
    /// y of the cube centre, metres.
    pub y: f32,
    /// Yaw about z, radians.
    pub yaw: f32,
}

/// What the next [`Reset`] does with one slot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum SlotReset {
    /// Left as it is (its world, frame and agent go on).
    #[default]
    Keep,
    /// A new episode with the cube at this start.
    Start(CubeStart),
    /// The world is put back at this start, but no agent acts in it (the slot of a learner
    /// that was stopped): its episode stays idle until the next reset.
    Idle(CubeStart),
}

/// The per-slot input of the [`Reset`] schedule (one entry per slot; missing entries keep).
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct ResetPlan(pub Vec<SlotReset>);

impl ResetPlan {
    /// Every slot starts a new episode at `starts[slot]`.
    pub fn start_all(starts: &[CubeStart]) -> ResetPlan {
        ResetPlan(starts.iter().map(|s| SlotReset::Start(*s)).collect())
    }

    /// What happens to `slot`.
    pub fn get(&self, slot: usize) -> SlotReset {
        self.0.get(slot).copied().unwrap_or_default()
    }

    /// The cube start of `slot` if it is reset (started or idle).
    pub fn start(&self, slot: usize) -> Option<CubeStart> {
        match self.get(slot) {
            SlotReset::Keep => None,
            SlotReset::Start(s) | SlotReset::Idle(s) => Some(s),
        }
    }

    /// Whether `slot` is reset (started or idle).
    pub fn resets(&self, slot: usize) -> bool {
        self.start(slot).is_some()
    }

    /// Whether every one of `n` slots is reset.
    pub fn resets_all(&self, n: usize) -> bool {
        (0..n).all(|s| self.resets(s))
    }
}

/// Root plugin: chains [`SimSet`] in `Update` so that one `App::update()` is one control step,
/// and the same stages in [`Reset`].
pub struct CorePlugin;

impl Plugin for CorePlugin {
    fn build(&self, app: &mut App) {
        let stages = || {
            (SimSet::ApplyActions, SimSet::StepPhysics, SimSet::Render, SimSet::Project, SimSet::Reward, SimSet::Act, SimSet::Learn).chain()
        };
        app.configure_sets(Update, stages()).configure_sets(Reset, stages()).init_resource::<ResetPlan>();
    }
}

/// Index of an episode in the batch. Every entity of one episode (hand, cube, camera, agent)
/// carries the same slot; plugins keep their heavy per-episode buffers (rapier worlds, frames,
/// factor scores) in slot-indexed batches so that the hot loops run over contiguous memory with
/// rayon and no per-step allocation. Entities of an episode name each other by `Entity` (the
/// physics plugin's `EpisodeBodies`), not by joining on the slot.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Slot(pub u32);

impl Slot {
    /// The slot as an index into a batch.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// Number of episodes in the world (fixed when the world is built).
#[derive(Resource, Debug, Clone, Copy)]
pub struct BatchSize(pub usize);

/// The hand's five degrees of freedom (paper §IV): translation x, y, z, yaw θ and the finger
/// bend α that curls both three-joint fingers (Fig. 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Dof {
    /// Translation along world x, metres.
    X,
    /// Translation along world y, metres.
    Y,
    /// Translation along world z (up), metres.
    Z,
    /// Yaw about world z, radians.
    Theta,
    /// Finger bend, radians per finger joint.
    Alpha,
}

/// Number of hand DOFs.
pub const N_DOF: usize = 5;

impl Dof {
    /// All DOFs in storage order.
    pub const ALL: [Dof; N_DOF] = [Dof::X, Dof::Y, Dof::Z, Dof::Theta, Dof::Alpha];

    /// Storage index of this DOF in a `[f32; 5]`.
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            Dof::X => "x",
            Dof::Y => "y",
            Dof::Z => "z",
            Dof::Theta => "theta",
            Dof::Alpha => "alpha",
        }
    }

    /// Whether the DOF is an angle (radians) rather than a length (metres).
    pub fn is_angle(self) -> bool {
        matches!(self, Dof::Theta | Dof::Alpha)
    }
}

/// Which task a scene describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Pushing the cube along the table (x, y, θ; paper §VII-A).
    Push,
    /// Picking the cube up and placing it (x, z, α; paper §VII-B).
    PickPlace,
}

impl Task {
    /// Name as written in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Task::Push => "push",
            Task::PickPlace => "pick_place",
        }
    }
}

/// A rigid pose: translation (m) and rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position of the body's origin in world coordinates, metres.
    pub translation: Vec3,
    /// Orientation of the body in world coordinates.
    pub rotation: Quat,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose { translation: Vec3::ZERO, rotation: Quat::IDENTITY };

    /// Maps a point from body to world coordinates.
    pub fn transform_point(&self, p: Vec3) -> Vec3 {
        self.rotation * p + self.translation
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.translation.is_finite() && self.rotation.is_finite()
    }
}

/// One box the camera draws: half extents (m) and the gray level of its material (0–1, before
/// shading). Everything in the scene is a box: table, cube, palm and the six finger links.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxShape {
    /// Half extents along the body's local x, y, z axes, metres.
    pub half_extents: Vec3,
    /// Albedo: gray level of the material before shading, 0 (black) to 1 (white).
    pub albedo: f32,
}

/// Static render description of the scene, shared by all episodes: the boxes, in the order
/// their poses appear in each episode's row of [`PoseBatch`].
#[derive(Resource, Debug, Clone)]
pub struct SceneShapes {
    /// The boxes, in pose order.
    pub shapes: Vec<BoxShape>,
    /// The first `fixed` boxes belong to fixed bodies (the table): their poses are the same in
    /// every episode and every tick, so the camera renders them once (see `vt_camera`).
    pub fixed: usize,
}

/// World poses of every [`SceneShapes`] box for every episode: row `slot` holds
/// `shapes.len()` poses. Written by the physics plugin after each step, read by the camera.
#[derive(Resource, Debug, Clone, Default)]
pub struct PoseBatch {
    /// Poses per episode (`shapes_per_episode` in a row).
    pub poses: Vec<Pose>,
    /// Row length: number of boxes per episode.
    pub shapes_per_episode: usize,
}

impl PoseBatch {
    /// The poses of one episode.
    pub fn row(&self, slot: usize) -> &[Pose] {
        &self.poses[slot * self.shapes_per_episode..(slot + 1) * self.shapes_per_episode]
    }
}

/// Numbers per slot in [`CubeViewBatch`].
pub const CUBE_VIEW_INPUTS: usize = 5;

/// Per slot, where the camera shows something that is neither the empty table nor the hand as
/// its own DOFs draw it (the cube, seen): the centroid's column and row, each in [−1, 1] of the
/// image, the share of the image it covers (× 50), and the centroid's column and row minus
/// those of the palm's centre projected by the camera (same units). Zeros where nothing is
/// seen. Written by
/// the learning plugin's `cube_view_inputs` when its `CubeView` exists, read by the policy
/// plugin for networks with `cube_inputs`. Computed from the frame and the hand's DOFs only:
/// view-based.
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct CubeViewBatch(pub Vec<[f32; CUBE_VIEW_INPUTS]>);

/// Derives the seed of one stream from a run seed and a stream id (episode, learner, ...), with
/// the SplitMix64 finaliser, so that nearby ids give unrelated streams. Every random draw in the
/// engine comes from an RNG seeded through this function.
pub fn derive_seed(run_seed: u64, stream: u64) -> u64 {
    let mut z = run_seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_by_stream_and_run() {
        assert_ne!(derive_seed(1, 0), derive_seed(1, 1));
        assert_ne!(derive_seed(1, 0), derive_seed(2, 0));
        assert_eq!(derive_seed(7, 3), derive_seed(7, 3));
    }

    #[test]
    fn dof_indices_follow_storage_order() {
        for (i, d) in Dof::ALL.iter().enumerate() {
            assert_eq!(d.index(), i);
        }
    }
}

/// Wall time spent in each stage, accumulated by the stage systems while the resource exists
/// (for the paper's Tables II and III). Seconds.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq)]
pub struct StageClock {
    /// Physics substeps.
    pub physics: f64,
    /// Rasterizing.
    pub render: f64,
    /// PCA projection.
    pub project: f64,
}
