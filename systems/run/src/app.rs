//! App assembly: one bevy `App` holding N episodes of one scene, each a group of entities
//! (hand, cube, camera) sharing a [`vt_core::Slot`]. One `App::update()` is one control step:
//! apply actions → step physics → render (the [`vt_core::SimSet`] order).

use bevy_app::App;
use bevy_ecs::prelude::*;
use vt_camera::{CameraPlugin, FrameBatch};
use vt_core::{BatchSize, CorePlugin, N_DOF, Slot};
use vt_physics::{CubeStart, CubeState, Hand, HandCommand, HandState, PhysicsPlugin};

use crate::scene::Scene;

/// The cube start of the scene file itself.
pub fn scene_start(scene: &Scene) -> CubeStart {
    let c = &scene.physics.cube;
    CubeStart { x: c.position[0], y: c.position[1], yaw: c.yaw }
}

/// Builds a world with one episode per cube start. The bevy executor is single-threaded; all
/// data-parallel work runs in the global rayon pool (size it with [`init_threads`]).
pub fn build_app(scene: &Scene, starts: &[CubeStart]) -> App {
    let mut app = App::new();
    app.insert_resource(BatchSize(starts.len()))
        .add_plugins(CorePlugin)
        .add_plugins(PhysicsPlugin { config: scene.physics.clone(), starts: starts.to_vec() })
        .add_plugins(CameraPlugin { config: scene.camera.clone() });
    app
}

/// A world with the physics plugin only (no camera): one `App::update()` runs exactly the
/// physics stages of a tick, in the plugin's own order (`viewteach bench`'s physics stage).
pub fn build_physics_app(scene: &Scene, starts: &[CubeStart]) -> App {
    let mut app = App::new();
    app.insert_resource(BatchSize(starts.len()))
        .add_plugins(CorePlugin)
        .add_plugins(PhysicsPlugin { config: scene.physics.clone(), starts: starts.to_vec() });
    app
}

/// Set by the CLI's Ctrl-C / SIGTERM handler. Long loops that do not take a stop flag of their
/// own (supervised epochs, evaluation chunks) check it through [`stop_requested`] and end
/// without writing partial outputs; RL checkpoints and stops.
pub static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether Ctrl-C or SIGTERM arrived.
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::SeqCst)
}

/// Sizes the global rayon pool once (the only thread pool doing work). `None`: all cores.
/// Returns the thread count in force (an already-initialised pool keeps its size).
///
/// The calling thread (the one that runs the bevy schedule) becomes worker 0 of the pool
/// (`use_current_thread`): `--threads 2` is then exactly two busy threads, the serial parts of a
/// tick run on a thread that also does parallel work, and a system's `par_iter` pushes its jobs
/// on the caller's own deque. Calling rayon from a thread outside the pool instead goes through
/// rayon's global injector, which allocates a queue block every 63 jobs (found by the
/// counting-allocator test, tests/alloc.rs). Call it from the thread that will drive the app.
pub fn init_threads(threads: Option<usize>) -> usize {
    // faer must never start its own pool (see vt_pca::fit): all parallel work is rayon's.
    faer::set_global_parallelism(faer::Par::Seq);
    let mut b = rayon::ThreadPoolBuilder::new().use_current_thread();
    if let Some(t) = threads {
        b = b.num_threads(t.max(1));
    }
    let _ = b.build_global();
    rayon::current_num_threads()
}

/// Sets the next action Δx of every episode's hand (`deltas[slot]`).
pub fn set_commands(app: &mut App, deltas: &[[f32; N_DOF]]) {
    let mut q = app.world_mut().query_filtered::<(&Slot, &mut HandCommand), With<Hand>>();
    for (slot, mut cmd) in q.iter_mut(app.world_mut()) {
        cmd.delta = deltas[slot.index()];
    }
}

/// Snapshot of one episode's state for reporting and tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSnapshot {
    /// The hand.
    pub hand: HandState,
    /// The cube.
    pub cube: CubeState,
}

/// Every episode's hand and cube state, by slot.
pub fn snapshot(app: &mut App) -> Vec<EpisodeSnapshot> {
    let world = app.world_mut();
    let n = world.resource::<BatchSize>().0;
    let mut hands = vec![None; n];
    let mut q = world.query::<(&Slot, &HandState)>();
    for (s, h) in q.iter(world) {
        hands[s.index()] = Some(*h);
    }
    let mut out = Vec::with_capacity(n);
    let mut cubes = vec![None; n];
    let mut q = world.query::<(&Slot, &CubeState)>();
    for (s, c) in q.iter(world) {
        cubes[s.index()] = Some(*c);
    }
    for k in 0..n {
        out.push(EpisodeSnapshot { hand: hands[k].expect("hand per slot"), cube: cubes[k].expect("cube per slot") });
    }
    out
}

/// The current image of episode `slot`.
pub fn frame(app: &App, slot: usize) -> &[u8] {
    app.world().resource::<FrameBatch>().frame(slot)
}
