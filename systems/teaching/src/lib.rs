//! Teaching plugin: teachers that drive the hand (a person at the keyboard, or a scripted
//! demonstrator pressing the same keys) and the recorder that keeps, each control step, the
//! pair the paper records (§V): the scene image and the motion Δx, plus the hand's DOFs, the
//! cube's true pose and the time.
//!
//! Owns: [`Teacher`] and [`DemoTrack`] components, [`KeyboardKeys`] (written by the window),
//! [`TeachSpec`]. Teachers write [`vt_physics::HandCommand`] in [`SimSet::Act`]; the recorder
//! reads it in [`SimSet::Learn`], after the frame of this tick was rendered, so record `t` is
//! (I_t, Δx_t applied next tick). The window itself (minifb) is I/O and lives in the CLI.

pub mod human;
pub mod script;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use vt_camera::FrameBatch;
use vt_core::{N_DOF, SimSet, Slot};
use vt_physics::{CubeState, EpisodeBodies, Hand, HandCommand, HandState, PhysicsModel};

pub use human::{Human, HumanTiming};
pub use script::{Phase, Script, ScriptSpec, ScriptView};

/// Static facts every teacher needs.
#[derive(Resource, Debug, Clone, Copy)]
pub struct TeachSpec {
    /// What the scripted demonstrator knows about the scene.
    pub script: ScriptSpec,
    /// Seconds per control step (time stamps of the records).
    pub control_dt: f32,
    /// Records after which a demonstration is cut off (a script that never finishes).
    pub max_steps: usize,
}

/// Who drives an episode's hand.
#[derive(Component, Debug, Clone, Copy, PartialEq)]
pub enum Teacher {
    /// A person: keys come from [`KeyboardKeys`].
    Keyboard,
    /// The scripted demonstrator.
    Script(Script),
    /// The scripted demonstrator's keys pressed the way a person does ([`human`]).
    Human(Human),
}

/// Keys a person holds this step, per DOF (−1, 0, +1), and whether Enter ended the demo.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq)]
pub struct KeyboardKeys {
    /// Key state per DOF, storage order.
    pub held: [i8; N_DOF],
    /// The person pressed Enter: the goal is reached.
    pub finish: bool,
}

/// One demonstration as it is recorded: record `t` is the image seen at step t and the action
/// Δx_t chosen on it. The last record is the goal image with a zero action.
#[derive(Component, Debug, Clone, Default, PartialEq)]
pub struct DemoTrack {
    /// `T × H × W` gray images.
    pub images: Vec<u8>,
    /// Δx per record: the commanded change of each DOF's target (m, rad), zero for inactive
    /// DOFs (the hand clamps targets to their limits when it applies it).
    pub actions: Vec<[f32; N_DOF]>,
    /// Measured hand DOFs per record.
    pub dof: Vec<[f32; N_DOF]>,
    /// Cube pose per record: x, y, z (m), quaternion x, y, z, w.
    pub cube: Vec<[f32; 7]>,
    /// Simulated time per record, seconds.
    pub time: Vec<f32>,
    /// The teacher said the goal is reached (or the step limit cut it off).
    pub finished: bool,
    /// Whether the step limit, not the teacher, ended it.
    pub cut_off: bool,
}

impl DemoTrack {
    /// Number of records.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// Whether a teacher has declared the demonstration finished (its command is then zero).
#[derive(Component, Debug, Clone, Copy, Default, PartialEq)]
pub struct TeacherDone(pub bool);

/// Adds [`drive_teachers`] in [`SimSet::Act`] and [`record_demo_steps`] in [`SimSet::Learn`].
/// Give each episode to teach a [`Teacher`], [`DemoTrack`] and [`TeacherDone`] on its hand
/// entity (see [`teach_bundle`]).
pub struct TeachingPlugin {
    /// Static facts.
    pub spec: TeachSpec,
}

impl Plugin for TeachingPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.spec)
            .init_resource::<KeyboardKeys>()
            .add_systems(Update, (drive_teachers.in_set(SimSet::Act), record_demo_steps.in_set(SimSet::Learn)));
    }
}

/// The components that make a hand teachable.
pub fn teach_bundle(teacher: Teacher) -> (Teacher, DemoTrack, TeacherDone) {
    (teacher, DemoTrack::default(), TeacherDone(false))
}

/// The pose of the hand's cube ([`EpisodeBodies::cube`]).
fn cube_pose(cubes: &Query<&CubeState>, bodies: &EpisodeBodies) -> vt_core::Pose {
    cubes.get(bodies.cube).expect("a hand's EpisodeBodies names its cube entity").pose
}

/// Turns each teacher's key presses into the hand's next command. Reads [`HandState`], the
/// [`CubeState`] of the hand's [`EpisodeBodies::cube`], [`KeyboardKeys`]; writes
/// [`HandCommand`], [`Teacher`], [`TeacherDone`].
pub fn drive_teachers(
    spec: Res<TeachSpec>,
    keys: Res<KeyboardKeys>,
    model: Res<PhysicsModel>,
    cubes: Query<&CubeState>,
    mut hands: Query<(&EpisodeBodies, &HandState, &mut HandCommand, &mut Teacher, &mut TeacherDone, &DemoTrack), With<Hand>>,
) {
    for (bodies, hand, mut cmd, mut teacher, mut done, track) in &mut hands {
        if done.0 || track.finished {
            cmd.delta = [0.0; N_DOF];
            done.0 = true;
            continue;
        }
        let pressed = match &mut *teacher {
            Teacher::Keyboard => {
                if keys.finish {
                    done.0 = true;
                }
                keys.held
            }
            Teacher::Script(s) => {
                let view = ScriptView { dof: hand.dof, target: hand.target, cube: cube_pose(&cubes, bodies).translation };
                let k = s.keys(&spec.script, &view);
                if s.phase == Phase::Done {
                    done.0 = true;
                }
                k
            }
            Teacher::Human(h) => {
                let view = ScriptView { dof: hand.dof, target: hand.target, cube: cube_pose(&cubes, bodies).translation };
                let k = h.keys(&spec.script, &view);
                if h.done {
                    done.0 = true;
                }
                k
            }
        };
        for i in 0..N_DOF {
            cmd.delta[i] = if done.0 || !model.active[i] { 0.0 } else { pressed[i] as f32 * spec.script.increment[i] };
        }
    }
}

/// Appends this step's record to every unfinished [`DemoTrack`]: the frame rendered this tick,
/// the commanded Δx the hand applies next tick, DOFs, cube pose and time.
/// After [`drive_teachers`].
pub fn record_demo_steps(
    spec: Res<TeachSpec>,
    model: Res<PhysicsModel>,
    frames: Res<FrameBatch>,
    cubes: Query<&CubeState>,
    mut hands: Query<(&Slot, &EpisodeBodies, &HandState, &HandCommand, &TeacherDone, &mut DemoTrack), With<Hand>>,
) {
    for (slot, bodies, hand, cmd, done, mut track) in &mut hands {
        if track.finished {
            continue;
        }
        let p = cube_pose(&cubes, bodies);
        // The commanded Δx, as the teacher pressed it (inactive DOFs zero). The hand clamps
        // its targets to the limits when it applies it; recording the command rather than the
        // clamped difference makes a replay apply bit-identical targets.
        let mut action = [0.0; N_DOF];
        for i in 0..N_DOF {
            action[i] = if model.active[i] { cmd.delta[i] } else { 0.0 };
        }
        let t = track.len() as f32 * spec.control_dt;
        track.images.extend_from_slice(frames.frame(slot.index()));
        track.actions.push(action);
        track.dof.push(hand.dof);
        track.cube.push([p.translation.x, p.translation.y, p.translation.z, p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w]);
        track.time.push(t);
        if done.0 {
            track.finished = true;
        } else if track.len() >= spec.max_steps {
            track.finished = true;
            track.cut_off = true;
        }
    }
}
