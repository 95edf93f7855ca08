//! Step-throughput measurement shared by `viewteach bench` and the criterion benches: control
//! steps per second for physics only, render only, physics + render, PCA projection only, actor
//! (with exploration) only, and the full step, at a batch size, on the global rayon pool.
//! Trajectories grow during long measurements of the full step (the recorder keeps every step).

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
    /// One physics + render control step as `App::update()` runs it (no agents).
    PhysicsRender,
    /// The batched PCA projection of every episode's frame (eq. 1), with the scene's
    /// `pca_precision` (int8 by default).
    Project,
    /// The same projection in f32 (for comparison with the int8 path).
    ProjectF32,
    /// The actor network and exploration noise for every episode (eqs. 6–10).
    Actor,
    /// The whole step: apply action → physics → render → PCA → reward → actor with noise → record.
    Full,
}

impl Stage {
    /// Every stage, in table order.
    pub const ALL: [Stage; 7] =
        [Stage::Physics, Stage::Render, Stage::PhysicsRender, Stage::Project, Stage::ProjectF32, Stage::Actor, Stage::Full];

    /// Parses [`Self::label`] names (and `pca-f32`, `full`, `physics-render`).
    pub fn parse(s: &str) -> Option<Stage> {
        Stage::ALL.into_iter().find(|st| st.label() == s || st.label().replace([' ', '+'], "-") == s || (s == "full" && *st == Stage::Full))
    }

    /// Label for tables.
    pub fn label(self) -> &'static str {
        match self {
            Stage::Physics => "physics",
            Stage::Render => "render",
            Stage::PhysicsRender => "physics+render",
            Stage::Project => "pca",
            Stage::ProjectF32 => "pca f32",
            Stage::Actor => "actor",
            Stage::Full => "full step",
        }
    }
}

/// Runs one step of `stage` on `app`.
pub fn run_stage(app: &mut App, scene: &Scene, stage: Stage, step: usize) {
    let n = app.world().resource::<vt_core::BatchSize>().0;
    match stage {
        Stage::Physics => {
            // A physics-only world ([`crate::app::build_physics_app`]): one update is the
            // physics plugin's stages in its own order.
            let a = sweep_action(scene, step);
            set_commands(app, &vec![a; n]);
            app.update();
        }
        Stage::Render => {
            let _ = app.world_mut().run_system_once(vt_camera::render_views);
        }
        Stage::PhysicsRender | Stage::Full => {
            if stage == Stage::PhysicsRender {
                let a = sweep_action(scene, step);
                let deltas = vec![a; n];
                set_commands(app, &deltas);
            }
            app.update();
        }
        Stage::Project | Stage::ProjectF32 => {
            let _ = app.world_mut().run_system_once(vt_pca::project_frames);
        }
        Stage::Actor => {
            let world = app.world_mut();
            let _ = world.run_system_once(vt_policy::act_policies);
            let _ = world.run_system_once(vt_learning::explore::explore_actions);
        }
    }
}

/// A quickly trained model of `scene` (few epochs: the weights do not matter for throughput).
pub fn bench_model(scene: &Scene) -> crate::model::Model {
    let mut s = scene.clone();
    s.trainer.sl_epochs = 20;
    let start = crate::app::scene_start(&s);
    let demo = crate::teach::scripted_demos(&s, &[start]).remove(0);
    crate::learn::train_supervised(&s, &[("bench".into(), demo, String::new())], 1, |_, _| {}).expect("bench model trains").model
}

/// A world of `batch` agents with exploration whose episodes never end (for timing).
pub fn agent_world(scene: &Scene, model: &crate::model::Model, batch: usize) -> App {
    use rand::SeedableRng;
    let starts = spread_starts(scene, batch);
    let mut app = crate::learn::build_agent_app(scene, model, vec![model.policy.clone()], &starts, &vec![0; batch]);
    let world = app.world_mut();
    {
        // Episodes never end while timing.
        let mut r = world.resource_mut::<vt_learning::RewardModel>();
        r.t_max = usize::MAX;
        r.r_goal = f32::INFINITY;
    }
    let agents: Vec<_> = world.query_filtered::<bevy_ecs::entity::Entity, bevy_ecs::query::With<vt_policy::Agent>>().iter(world).collect();
    let n_act = model.policy.n_act();
    for (k, e) in agents.into_iter().enumerate() {
        let rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(k as u64);
        world.entity_mut(e).insert(vt_learning::explore::Exploration::start(0.1, 0.05, n_act, rng));
    }
    app
}

/// The world `stage` runs in: physics only for [`Stage::Physics`], physics and camera for
/// rendering, an agent world of `model` (f32 projection for [`Stage::ProjectF32`]) for the rest.
/// Panics when a stage that needs a model gets none (a caller's bug, not input).
pub fn stage_world(scene: &Scene, model: Option<&crate::model::Model>, stage: Stage, batch: usize) -> App {
    match (stage, model) {
        (Stage::Physics, _) => crate::app::build_physics_app(scene, &spread_starts(scene, batch)),
        (Stage::Render | Stage::PhysicsRender, _) => build_app(scene, &spread_starts(scene, batch)),
        (Stage::ProjectF32, Some(m)) => {
            let mut m = m.clone();
            m.pca.set_precision(vt_pca::Precision::F32).expect("f32 always works");
            agent_world(scene, &m, batch)
        }
        (_, Some(m)) => agent_world(scene, m, batch),
        (_, None) => panic!("the {} stage needs a model", stage.label()),
    }
}

/// Control steps per second (episode-steps, i.e. batch × ticks per second) of `stage`.
/// `model` is needed by the PCA, actor and full-step stages (see [`bench_model`]).
pub fn measure(scene: &Scene, model: Option<&crate::model::Model>, batch: usize, stage: Stage, min_seconds: f64) -> f64 {
    let mut app = stage_world(scene, model, stage, batch);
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

/// Times the full step with the stage clocks on: microseconds of wall time per episode-step
/// spent in physics, rendering, the PCA projection and everything else (reward, actor,
/// exploration, recording, the schedule).
pub fn full_step_breakdown(scene: &Scene, model: &crate::model::Model, batch: usize, min_seconds: f64) -> [f64; 4] {
    let mut app = agent_world(scene, model, batch);
    for s in 0..3 {
        run_stage(&mut app, scene, Stage::Full, s);
    }
    app.insert_resource(vt_core::StageClock::default());
    let t0 = Instant::now();
    let mut ticks = 0usize;
    while t0.elapsed().as_secs_f64() < min_seconds || ticks < 3 {
        run_stage(&mut app, scene, Stage::Full, ticks + 3);
        ticks += 1;
    }
    let wall = t0.elapsed().as_secs_f64();
    let c = *app.world().resource::<vt_core::StageClock>();
    let per = 1e6 / (ticks * batch) as f64;
    [c.physics * per, c.render * per, c.project * per, (wall - c.physics - c.render - c.project) * per]
}

/// `viewteach bench`: the step-throughput table (control steps per second of every stage, or
/// of `only`'s, at each batch size of `episodes`, `seconds` of wall time each) and the full
/// step's per-stage breakdown, printed; `threads` is the pool size in force.
pub fn print_table(scene: &Scene, threads: usize, episodes: &[usize], seconds: f64, only: Option<&[Stage]>) -> Result<(), String> {
    println!(
        "scene {}: dt {:.5} s × {} substeps = {:.4} s per control step; {} hand; {} thread(s)",
        scene.meta.name,
        scene.physics.sim.dt,
        scene.physics.sim.substeps,
        scene.physics.control_dt(),
        scene.physics.hand.model.name(),
        threads
    );
    // Built on first use, after the stages that do not need it.
    let mut model: Option<crate::model::Model> = None;
    let stages = Stage::ALL;
    println!(
        "PCA projection: {} ({}); full step uses it",
        scene.pca.precision.as_str(),
        if scene.pca.precision == vt_pca::Precision::Int8 { vt_pca::int8::kernel_name() } else { "f32 fixed-order kernel" }
    );
    println!(
        "{:>6} {:>10} {:>10} {:>15} {:>10} {:>10} {:>10} {:>10}",
        "batch", "physics", "render", "physics+render", "pca", "pca f32", "actor", "full step"
    );
    for &b in episodes {
        if b == 0 {
            return Err("--episodes: batch sizes must be at least 1".into());
        }
        crate::limits::check(
            &format!("a benchmark world of {b} episodes"),
            crate::limits::world_bytes(scene, b, true),
            "use smaller --episodes",
        )?;
        let mut r = Vec::with_capacity(stages.len());
        for s in stages {
            if only.is_some_and(|o| !o.contains(&s)) {
                r.push(f64::NAN);
                continue;
            }
            let needs = matches!(s, Stage::Project | Stage::ProjectF32 | Stage::Actor | Stage::Full);
            if needs && model.is_none() {
                model = Some(bench_model(scene));
            }
            r.push(measure(scene, if needs { model.as_ref() } else { None }, b, s, seconds));
        }
        println!("{:>6} {:>10.0} {:>10.0} {:>15.0} {:>10.0} {:>10.0} {:>10.0} {:>10.0}", b, r[0], r[1], r[2], r[3], r[4], r[5], r[6]);
    }
    println!("(control steps per second = episodes × ticks / wall second)");
    if let Some(m) = model.as_ref().filter(|_| only.is_none_or(|o| o.contains(&Stage::Full))) {
        println!("full step, µs of wall time per episode-step (stage clocks):");
        println!("{:>6} {:>9} {:>9} {:>9} {:>9}", "batch", "physics", "render", "pca", "rest");
        for &b in episodes {
            let d = full_step_breakdown(scene, m, b, seconds);
            println!("{:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", b, d[0], d[1], d[2], d[3]);
        }
    }
    Ok(())
}
