//! Probe of pick-and-place's reach: which opening key sequence — hold the x key toward the cube
//! for n steps (with or without cancelling the policy's own descent), then the z-down key for m
//! steps, then the SL policy alone — turns the SL policy's failure from a start into a true
//! pick? The answer says what kind of exploration RL would need to find a pick there.
//!
//! ```sh
//! cargo run --release --example prefix -- m1.model scenes/pick_place.toml -0.02,0
//! TRACE=40 cargo run --release --example prefix -- m1.model scenes/pick_place.toml -0.02,0   # one plan's steps
//! ```
//!
//! Every sequence runs as one episode of one world, acting in key presses (eq. 6's a' rounded,
//! [`Exploration::with_keys`]) with σ = σ_e = 0; the prefix is set as R_e step by step. Prints
//! the sequences that end within 2 cm of the goal and the counts. The scene is not checked
//! against the model's world hash, so a copy with the hand's `initial` moved (the whole start
//! translated) can be probed too (docs/experiments.md, tenth session).
use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use viewteach::learn::{build_agent_app, run_episodes};
use viewteach::model::Model;
use viewteach::scene::Scene;
use vt_learning::explore::Exploration;
use vt_physics::CubeStart;

/// One opening: key vector (in the policy's active DOFs) held for a number of steps, twice.
#[derive(Clone, Copy, Debug)]
struct Plan {
    first: ([f32; 3], usize),
    second: ([f32; 3], usize),
}

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        return Err("usage: prefix MODEL SCENE X,Y".into());
    }
    let model = Model::load(std::path::Path::new(&a[1])).map_err(|e| format!("{}: {e}", a[1]))?;
    let scene = Scene::load(&a[2]).map_err(|e| e.to_string())?;
    let xy: Vec<f32> = a[3].split(',').filter_map(|v| v.trim().parse().ok()).collect();
    if xy.len() != 2 {
        return Err(format!("start `{}`: expected X,Y in metres", a[3]));
    }
    let sx = if xy[0] < 0.0 { -1.0 } else { 1.0 };
    let mut plans = Vec::new();
    for &zc in &[0.0f32, 1.0] {
        for n in 0..=8usize {
            for m in [0usize, 4, 8] {
                plans.push(Plan { first: ([sx, zc, 0.0], n), second: ([0.0, -1.0, 0.0], m) });
            }
        }
    }
    let start = CubeStart { x: xy[0], y: xy[1], yaw: 0.0 };
    let starts = vec![start; plans.len()];
    let mut app = build_agent_app(&scene, &model, vec![model.policy.clone()], &starts, &vec![0; plans.len()]);
    viewteach::learn::explore_with(&mut app, |_| Exploration::start(0.0, 0.0, 3, Xoshiro256PlusPlus::seed_from_u64(0)).with_keys(true));
    let mut step = 0usize;
    while !viewteach::learn::all_done(&mut app) {
        let world = app.world_mut();
        for (s, mut ex) in world.query::<(&vt_core::Slot, &mut Exploration)>().iter_mut(world) {
            let p = plans[s.0 as usize];
            let (n, m) = (p.first.1, p.second.1);
            let r = if step < n {
                p.first.0
            } else if step < n + m {
                p.second.0
            } else {
                [0.0; 3]
            };
            ex.r_e[..3].copy_from_slice(&r);
        }
        app.update();
        step += 1;
    }
    let reps = run_episodes(&mut app, &scene);
    if let Some(i) = std::env::var("TRACE").ok().and_then(|v| v.parse::<usize>().ok()) {
        println!("trace {:?}", plans[i]);
        for (t, r) in reps[i].rows.iter().enumerate().step_by(3) {
            println!(
                "t {t:3} hand x {:.4} z {:.4} a {:.3} cube ({:.4}, {:.4}) reward {:.5}",
                r.dof[0], r.dof[2], r.dof[4], r.cube[0], r.cube[2], r.reward
            );
        }
    }
    for (p, r) in plans.iter().zip(&reps) {
        if r.success || r.final_distance < 0.02 {
            println!(
                "{:?} × {}, then {:?} × {}: {:?} steps {} success {} dist {:.4}",
                p.first.0, p.first.1, p.second.0, p.second.1, r.status, r.steps, r.success, r.final_distance
            );
        }
    }
    println!(
        "{} of {} reach the view-based goal; {} succeed by the true state",
        reps.iter().filter(|r| r.reached_goal()).count(),
        reps.len(),
        reps.iter().filter(|r| r.success).count()
    );
    Ok(())
}
