//! Physics plugin: one rapier3d world per episode, the PD-controlled 5-DOF hand and the cube.
//!
//! Owns: [`PhysicsWorlds`] (slot-indexed rapier worlds), the hand and cube entities and their
//! plain-data components ([`HandState`], [`HandCommand`], [`CubeState`], [`PhysicsHealth`],
//! [`EpisodeBodies`]), and the physics rows of [`vt_core::PoseBatch`], from spawning through
//! every episode reset ([`reset_episodes`] in [`vt_core::Reset`]). Must not touch: images, PCA,
//! networks.
//!
//! The rapier worlds live in a slot-indexed `Vec` rather than inside components so that the
//! step runs as one rayon `par_iter_mut` over contiguous memory with no per-step allocation and
//! no second thread pool (bevy's executor stays single-threaded; see ARCHITECTURE.md). Entities
//! refer to their world by [`vt_core::Slot`], the way bevy_rapier's entities refer to rapier by
//! handle. Rejected: a component per world iterated with bevy's `par_iter_mut`, which needs
//! bevy's task pool beside rayon's (measured slower on 2 cores, MEASURED.md) and allocates tasks.

pub mod config;
pub mod kinematic;
pub mod world;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use vt_core::{N_DOF, Pose, PoseBatch, ResetPlan, SimSet, Slot};

pub use config::{ConfigError, CubeConfig, HandConfig, HandGeometry, HandModel, KinematicConfig, PhysicsConfig, SimConfig, TableConfig};
pub use world::{CubeStart, EpisodeWorld, SHAPES_PER_EPISODE};

/// The static physics model shared by every episode (read-only after start-up).
#[derive(Resource, Debug, Clone)]
pub struct PhysicsModel {
    /// The validated configuration.
    pub config: PhysicsConfig,
    /// Which DOFs accept commands, in storage order.
    pub active: [bool; N_DOF],
}

/// Every episode's rapier world, indexed by [`Slot`].
#[derive(Resource)]
pub struct PhysicsWorlds(pub Vec<EpisodeWorld>);

/// Marker of a hand entity.
#[derive(Component, Debug, Clone, Copy)]
pub struct Hand;

/// Marker of a cube entity.
#[derive(Component, Debug, Clone, Copy)]
pub struct Cube;

/// A hand's DOFs: measured values and PD targets, `[x, y, z, θ, α]` in m and rad.
#[derive(Component, Debug, Clone, Copy, PartialEq)]
pub struct HandState {
    /// Measured DOF values after the last physics step.
    pub dof: [f32; N_DOF],
    /// PD targets the motors drive toward.
    pub target: [f32; N_DOF],
}

/// The action Δx to apply at the next tick: the change of each DOF's target (m, rad).
/// Entries of inactive DOFs are ignored.
#[derive(Component, Debug, Clone, Copy, Default, PartialEq)]
pub struct HandCommand {
    /// Change of target per DOF this tick.
    pub delta: [f32; N_DOF],
}

/// The cube's pose after the last physics step.
#[derive(Component, Debug, Clone, Copy, PartialEq)]
pub struct CubeState {
    /// World pose of the cube.
    pub pose: Pose,
}

/// The hand and cube entities of one episode. Physics puts it on the hand (naming the hand
/// itself), so that what lives on the hand (a teacher) finds its cube; whoever spawns another
/// entity of the episode (an agent) copies it from the hand. Systems look the bodies up with
/// `query.get(bodies.hand)` rather than joining by [`Slot`].
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq)]
pub struct EpisodeBodies {
    /// The episode's [`Hand`] entity.
    pub hand: Entity,
    /// The episode's [`Cube`] entity.
    pub cube: Entity,
}

/// Whether an episode's physics is still sound; a fault freezes that episode (it is no longer
/// stepped) and names the reason, while the other episodes go on.
#[derive(Component, Debug, Clone, Copy, Default, PartialEq)]
pub struct PhysicsHealth {
    /// `Some(reason)` once the episode's state went bad.
    pub fault: Option<&'static str>,
}

/// Adds the physics stage: [`apply_hand_commands`] and [`write_motor_targets`] in
/// [`SimSet::ApplyActions`], [`step_physics_worlds`] then [`sync_physics_state`] in
/// [`SimSet::StepPhysics`]. Spawns one hand and one cube entity per start pose, the hand with
/// their [`EpisodeBodies`].
pub struct PhysicsPlugin {
    /// Validated configuration.
    pub config: PhysicsConfig,
    /// One cube start per episode; slot k starts from `starts[k]`.
    pub starts: Vec<CubeStart>,
}

impl Plugin for PhysicsPlugin {
    fn build(&self, app: &mut App) {
        let cfg = self.config.clone();
        let active = cfg.active_mask();
        let worlds: Vec<EpisodeWorld> = self.starts.par_iter().map(|s| world::build_episode_world(&cfg, *s, cfg.hand.initial)).collect();
        let shapes = world::scene_shapes(&cfg);
        let n_shapes = shapes.shapes.len();
        let mut poses = PoseBatch { poses: vec![Pose::IDENTITY; worlds.len() * n_shapes], shapes_per_episode: n_shapes };
        poses.poses.par_chunks_mut(SHAPES_PER_EPISODE).zip(worlds.par_iter()).for_each(|(row, ep)| world::write_poses(ep, row));
        let world_mut = app.world_mut();
        for (k, ep) in worlds.iter().enumerate() {
            let slot = Slot(k as u32);
            let dof = world::read_hand_dofs(ep);
            let hand = world_mut
                .spawn((Hand, slot, HandState { dof, target: cfg.hand.initial }, HandCommand::default(), PhysicsHealth::default()))
                .id();
            let cube = world_mut.spawn((Cube, slot, CubeState { pose: world::cube_pose(ep) })).id();
            world_mut.entity_mut(hand).insert(EpisodeBodies { hand, cube });
        }
        app.insert_resource(PhysicsModel { config: cfg, active })
            .insert_resource(PhysicsWorlds(worlds))
            .insert_resource(shapes)
            .insert_resource(poses)
            .add_systems(
                Update,
                (
                    (apply_hand_commands, write_motor_targets).chain().in_set(SimSet::ApplyActions),
                    (step_physics_worlds, sync_physics_state).chain().in_set(SimSet::StepPhysics),
                ),
            )
            .add_systems(vt_core::Reset, reset_episodes.in_set(SimSet::StepPhysics));
    }
}

/// Clamps `target + delta` to the limits for active DOFs (inactive DOFs keep their target).
pub fn next_targets(model: &PhysicsModel, target: &[f32; N_DOF], delta: &[f32; N_DOF]) -> [f32; N_DOF] {
    clamped_targets(&model.config.hand, &model.active, target, delta)
}

/// [`next_targets`] from the hand's configuration and active mask (for replaying a recording's
/// targets outside a world).
pub fn clamped_targets(hand: &HandConfig, active: &[bool; N_DOF], target: &[f32; N_DOF], delta: &[f32; N_DOF]) -> [f32; N_DOF] {
    let mut out = *target;
    for i in 0..N_DOF {
        if active[i] && delta[i].is_finite() {
            out[i] = (target[i] + delta[i]).clamp(hand.lower[i], hand.upper[i]);
        }
    }
    out
}

/// The part of `delta` that [`next_targets`] carries out from `target`: `delta` itself where
/// `target + delta` lies within the limits (the same bits), the clamped remainder where it
/// does not (0 for a press against a limit the target already sits at). Inactive DOFs and
/// non-finite entries keep `delta`. The executed a_{t−1} of `[learning] prev_action =
/// "executed"` (README, "Choices").
pub fn executed_delta(hand: &HandConfig, active: &[bool; N_DOF], target: &[f32; N_DOF], delta: &[f32; N_DOF]) -> [f32; N_DOF] {
    let mut out = *delta;
    for i in 0..N_DOF {
        if active[i] && delta[i].is_finite() {
            let n = target[i] + delta[i];
            if !(hand.lower[i]..=hand.upper[i]).contains(&n) {
                out[i] = n.clamp(hand.lower[i], hand.upper[i]) - target[i];
            }
        }
    }
    out
}

/// Reads each hand's [`HandCommand`], writes its new clamped targets into [`HandState`] and
/// clears the command. Runs first in a tick.
pub fn apply_hand_commands(model: Res<PhysicsModel>, mut hands: Query<(&mut HandState, &mut HandCommand), With<Hand>>) {
    for (mut state, mut cmd) in &mut hands {
        state.target = next_targets(&model, &state.target, &cmd.delta);
        cmd.delta = [0.0; N_DOF];
    }
}

/// Copies each hand's targets into its rapier motors. Reads [`HandState`]; writes
/// [`PhysicsWorlds`]. After [`apply_hand_commands`].
pub fn write_motor_targets(model: Res<PhysicsModel>, mut worlds: ResMut<PhysicsWorlds>, hands: Query<(&HandState, &Slot), With<Hand>>) {
    for (state, slot) in &hands {
        world::set_hand_targets(&mut worlds.0[slot.index()], &model.config, &state.target);
    }
}

/// Steps every sound episode's world by the scene's substeps, in parallel across episodes.
/// Writes [`PhysicsWorlds`]. Faulted episodes are frozen.
pub fn step_physics_worlds(model: Res<PhysicsModel>, mut worlds: ResMut<PhysicsWorlds>, clock: Option<ResMut<vt_core::StageClock>>) {
    let t0 = std::time::Instant::now();
    let substeps = model.config.sim.substeps;
    worlds.0.par_iter_mut().for_each(|ep| {
        if world::physics_fault(ep).is_none() {
            world::step_episode(ep, substeps);
        }
    });
    if let Some(mut c) = clock {
        c.physics += t0.elapsed().as_secs_f64();
    }
}

/// Mirrors the worlds into the ECS: hand DOFs, cube pose, health, and the [`PoseBatch`] rows
/// the camera draws. After [`step_physics_worlds`].
pub fn sync_physics_state(
    worlds: Res<PhysicsWorlds>,
    mut poses: ResMut<PoseBatch>,
    mut hands: Query<(&mut HandState, &mut PhysicsHealth, &Slot), With<Hand>>,
    mut cubes: Query<(&mut CubeState, &Slot), With<Cube>>,
) {
    for (mut state, mut health, slot) in &mut hands {
        let ep = &worlds.0[slot.index()];
        state.dof = world::read_hand_dofs(ep);
        if health.fault.is_none() {
            health.fault = world::physics_fault(ep);
        }
    }
    for (mut cube, slot) in &mut cubes {
        cube.pose = world::cube_pose(&worlds.0[slot.index()]);
    }
    let n = poses.shapes_per_episode;
    poses.poses.par_chunks_mut(n).zip(worlds.0.par_iter()).for_each(|(row, ep)| world::write_poses(ep, row));
}

/// Puts episode `slot` back at its start: a fresh rapier world with the cube at `start` and the
/// hand at its initial DOFs, and the slot's pose row rewritten. The hand and cube components
/// are reset by [`reset_episodes`], which calls this for every slot of the [`ResetPlan`].
pub fn reset_world(worlds: &mut PhysicsWorlds, poses: &mut PoseBatch, cfg: &PhysicsConfig, slot: usize, start: CubeStart) {
    worlds.0[slot] = world::build_episode_world(cfg, start, cfg.hand.initial);
    let n = poses.shapes_per_episode;
    world::write_poses(&worlds.0[slot], &mut poses.poses[slot * n..(slot + 1) * n]);
}

/// The physics plugin's part of [`vt_core::Reset`]: every slot the [`ResetPlan`] resets gets a
/// fresh rapier world at its cube start with the hand at its initial DOFs ([`reset_world`]), and
/// its hand and cube components are read back from that world (targets at the initial DOFs, no
/// command, no fault).
pub fn reset_episodes(
    plan: Res<ResetPlan>,
    model: Res<PhysicsModel>,
    mut worlds: ResMut<PhysicsWorlds>,
    mut poses: ResMut<PoseBatch>,
    mut hands: Query<(&Slot, &mut HandState, &mut HandCommand, &mut PhysicsHealth), With<Hand>>,
    mut cubes: Query<(&Slot, &mut CubeState), With<Cube>>,
) {
    let cfg = &model.config;
    for s in 0..worlds.0.len() {
        if let Some(start) = plan.start(s) {
            reset_world(&mut worlds, &mut poses, cfg, s, start);
        }
    }
    for (slot, mut h, mut c, mut health) in &mut hands {
        if plan.resets(slot.index()) {
            *h = HandState { dof: world::read_hand_dofs(&worlds.0[slot.index()]), target: cfg.hand.initial };
            *c = HandCommand::default();
            *health = PhysicsHealth::default();
        }
    }
    for (slot, mut cube) in &mut cubes {
        if plan.resets(slot.index()) {
            cube.pose = world::cube_pose(&worlds.0[slot.index()]);
        }
    }
}
