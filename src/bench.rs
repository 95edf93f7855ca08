//! Step-throughput measurement shared by `viewteach bench` and the criterion benches: control
//! steps per second for physics only, render only, and physics + render, at a batch size, on the
//! global rayon pool.

use std::time::Instant;

use bevy_app::App;
use bevy_ecs::system::RunSystemOnce;
use vt_core::N_DOF;

use crate::app::{build_app, set_commands};
use crate::scene::Scene;
use vt_physics::CubeStart;

/// Cube starts spread over the scene's demonstration region: `n` poses on a jittered grid.
pub fn spread_starts(scene: &Scene, n: usize) -> Vec<CubeStart> {
    let d = &scene.demo;
    let side = (n as f32).sqrt().ceil().max(1.0) as usize;
    (0..n)
        .map(|k| {
            let (i, j) = (k % side, k / side);
            let fx = if side > 1 { i as f32 / (side - 1) as f32 } else { 0.5 };
            let fy = if side > 1 { j as f32 / (side - 1) as f32 } else { 0.5 };
            CubeStart {
                x: d.x_range[0] + fx * (d.x_range[1] - d.x_range[0]),
                y: d.y_range[0] + fy * (d.y_range[1] - d.y_range[0]),
                yaw: scene.physics.cube.yaw,
            }
        })
        .collect()
}

/// A deterministic sweep of the active DOFs (so the hand moves and touches things while timed).
pub fn sweep_action(scene: &Scene, step: usize) -> [f32; N_DOF] {
    let mut a = [0.0; N_DOF];
    let phase = if (step / 30) % 2 == 0 { 1.0 } else { -1.0 };
    for d in &scene.physics.hand.active {
        a[d.index()] = phase * scene.physics.hand.increment[d.index()];
    }
    a
}

/// Which part of the step is timed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Motor targets and physics substeps.
    Physics,
    /// Rasterizing every episode's view.
    Render,
    /// One whole control step as `App::update()` runs it.
    PhysicsRender,
}

impl Stage {
    /// Label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Physics => "physics",
            Stage::Render => "render",
            Stage::PhysicsRender => "physics+render",
        }
    }
}

/// Runs one step of `stage` on `app`.
pub fn run_stage(app: &mut App, scene: &Scene, stage: Stage, step: usize) {
    let n = app.world().resource::<vt_core::BatchSize>().0;
    match stage {
        Stage::Physics => {
            let a = sweep_action(scene, step);
            let world = app.world_mut();
            let _ = world.run_system_once(move |mut q: bevy_ecs::prelude::Query<&mut vt_physics::HandCommand>| {
                for mut c in &mut q {
                    c.delta = a;
                }
            });
            let _ = world.run_system_once(vt_physics::apply_hand_commands);
            let _ = world.run_system_once(vt_physics::write_motor_targets);
            let _ = world.run_system_once(vt_physics::step_physics_worlds);
            let _ = world.run_system_once(vt_physics::sync_physics_state);
        }
        Stage::Render => {
            let _ = app.world_mut().run_system_once(vt_camera::render_views);
        }
        Stage::PhysicsRender => {
            let a = sweep_action(scene, step);
            let deltas = vec![a; n];
            set_commands(app, &deltas);
            app.update();
        }
    }
}

/// Control steps per second (episode-steps, i.e. batch × ticks per second) of `stage`.
pub fn measure(scene: &Scene, batch: usize, stage: Stage, min_seconds: f64) -> f64 {
    let starts = spread_starts(scene, batch);
    let mut app = build_app(scene, &starts);
    for s in 0..3 {
        run_stage(&mut app, scene, stage, s);
    }
    let t0 = Instant::now();
    let mut ticks = 0usize;
    while t0.elapsed().as_secs_f64() < min_seconds || ticks < 3 {
        run_stage(&mut app, scene, stage, ticks + 3);
        ticks += 1;
    }
    (ticks * batch) as f64 / t0.elapsed().as_secs_f64()
}
