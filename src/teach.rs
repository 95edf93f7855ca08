//! Recording and replaying demonstrations: the teaching world (one episode per demonstration,
//! each with its own teacher), the scripted demo driver, replay, and the success definitions of
//! scripted demonstrations.

use bevy_app::App;
use bevy_ecs::prelude::*;
use glam::Vec2;
use vt_core::{N_DOF, Slot};
use vt_physics::{CubeStart, Hand, HandCommand};
use vt_teaching::{DemoTrack, Human, HumanTiming, Script, ScriptSpec, TeachSpec, Teacher, TeachingPlugin, teach_bundle};

use crate::app::{build_app, frame, snapshot};
use crate::demo::{Demo, Maker};
use crate::scene::Scene;

/// Records after which a demonstration is cut off.
pub const MAX_DEMO_STEPS: usize = 400;

/// The static facts a teacher needs, from the scene.
pub fn teach_spec(scene: &Scene) -> TeachSpec {
    let h = &scene.physics.hand;
    let g = &h.geometry;
    TeachSpec {
        script: ScriptSpec {
            task: scene.meta.task,
            goal: Vec2::from(scene.goal.position),
            increment: h.increment,
            lower: h.lower,
            push_face: g.palm_half_extents[0],
            finger_half_thickness: g.link_half_thickness,
            finger_half_width: g.link_half_width,
            cube_size: scene.physics.cube.size,
        },
        control_dt: scene.physics.control_dt(),
        max_steps: MAX_DEMO_STEPS,
    }
}

/// A world in which each start is taught by the given kind of teacher.
pub fn build_teach_app(scene: &Scene, starts: &[CubeStart], teacher: Teacher) -> App {
    build_teach_app_with(scene, starts, |_| teacher)
}

/// A world in which start k is taught by `teacher(k)`.
pub fn build_teach_app_with(scene: &Scene, starts: &[CubeStart], teacher: impl Fn(usize) -> Teacher) -> App {
    let mut app = build_app(scene, starts);
    app.add_plugins(TeachingPlugin { spec: teach_spec(scene) });
    let world = app.world_mut();
    let hands: Vec<(Entity, Slot)> = world.query_filtered::<(Entity, &Slot), With<Hand>>().iter(world).map(|(e, s)| (e, *s)).collect();
    for (e, slot) in hands {
        world.entity_mut(e).insert(teach_bundle(teacher(slot.index())));
    }
    app
}

/// Seed stream of the human-style demonstrator (with [`vt_core::derive_seed`]).
pub const HUMAN_STREAM: u64 = 0x4855_4d41_4e; // "HUMAN"

/// Runs the human-style demonstrator ([`vt_teaching::human`]) from every start with the given
/// seeds, in one world; one demo per start, `made_by = "script-human"` with its seed.
pub fn human_demos(scene: &Scene, starts: &[CubeStart], seeds: &[u64]) -> Vec<Demo> {
    assert_eq!(starts.len(), seeds.len());
    let task = scene.meta.task;
    let mut app = build_teach_app_with(scene, starts, |k| {
        Teacher::Human(Human::new(
            Script::new(task).with_push_order(scene.demo.push_order),
            HumanTiming::default(),
            vt_core::derive_seed(seeds[k], HUMAN_STREAM),
        ))
    });
    while !all_finished(&mut app) {
        app.update();
    }
    take_tracks(&mut app)
        .iter()
        .zip(starts)
        .zip(seeds)
        .map(|((t, s), seed)| Demo::from_track(scene, t, Maker::ScriptHuman(*seed), *s))
        .collect()
}

/// The tracks of every episode, by slot.
pub fn take_tracks(app: &mut App) -> Vec<DemoTrack> {
    let world = app.world_mut();
    let mut q = world.query::<(&Slot, &mut DemoTrack)>();
    let mut v: Vec<(Slot, DemoTrack)> = q.iter_mut(world).map(|(s, mut t)| (*s, std::mem::take(&mut *t))).collect();
    v.sort_by_key(|(s, _)| *s);
    v.into_iter().map(|(_, t)| t).collect()
}

/// Whether every track is finished.
pub fn all_finished(app: &mut App) -> bool {
    let world = app.world_mut();
    world.query::<&DemoTrack>().iter(world).all(|t| t.finished)
}

/// Runs the scripted demonstrator from every start, in one world; one demo per start.
pub fn scripted_demos(scene: &Scene, starts: &[CubeStart]) -> Vec<Demo> {
    let mut app = build_teach_app(scene, starts, Teacher::Script(Script::new(scene.meta.task).with_push_order(scene.demo.push_order)));
    while !all_finished(&mut app) {
        app.update();
    }
    take_tracks(&mut app).iter().zip(starts).map(|(t, s)| Demo::from_track(scene, t, Maker::Script, *s)).collect()
}

/// How a demonstration ended by the true state ([`crate::success::judge`] at its last record,
/// with the highest cube it showed).
pub type DemoOutcome = crate::success::Outcome;

/// Judges a demonstration by the task's one true-state success definition
/// ([`crate::success`]): pushing, the cube ends within the goal tolerance (1 cm);
/// pick-and-place, it was lifted at least 3 cm and ends within the tolerance, resting on the
/// table, with the hand open.
pub fn demo_outcome(scene: &Scene, demo: &Demo) -> DemoOutcome {
    let last = demo.len() - 1;
    let c = demo.cube_at(last);
    let max_z = (0..demo.len()).map(|t| demo.cube_at(t).z).fold(f32::MIN, f32::max);
    crate::success::judge(scene, [c.x, c.y, c.z], demo.dof_at(last), max_z)
}

/// Result of replaying a demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// Records compared.
    pub records: usize,
    /// First record whose image differs, if any.
    pub first_image_mismatch: Option<usize>,
    /// First record whose hand DOFs or cube pose differ, if any.
    pub first_state_mismatch: Option<usize>,
}

impl ReplayReport {
    /// Every image and pose reproduced bit for bit.
    pub fn identical(&self) -> bool {
        self.first_image_mismatch.is_none() && self.first_state_mismatch.is_none()
    }
}

/// Re-runs the recorded actions from the recorded initial state and compares every record.
pub fn replay(scene: &Scene, demo: &Demo) -> ReplayReport {
    let mut scene = scene.clone();
    scene.physics.hand.initial = demo.hand_initial;
    let mut app = build_app(&scene, &[demo.cube_start]);
    let mut report = ReplayReport { records: demo.len(), first_image_mismatch: None, first_state_mismatch: None };
    let mut delta = [0.0f32; N_DOF];
    for t in 0..demo.len() {
        {
            let world = app.world_mut();
            let mut q = world.query_filtered::<&mut HandCommand, With<Hand>>();
            for mut c in q.iter_mut(world) {
                c.delta = delta;
            }
        }
        app.update();
        if report.first_image_mismatch.is_none() && frame(&app, 0) != demo.frame(t) {
            report.first_image_mismatch = Some(t);
        }
        let s = snapshot(&mut app)[0];
        let p = s.cube.pose;
        let cube = [p.translation.x, p.translation.y, p.translation.z, p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w];
        if report.first_state_mismatch.is_none() && (s.hand.dof != demo.dof_at(t) || cube[..] != demo.cube[t * 7..t * 7 + 7]) {
            report.first_state_mismatch = Some(t);
        }
        delta = demo.action_full(t);
    }
    report
}
