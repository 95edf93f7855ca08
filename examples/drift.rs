//! Probe of the exploration's reach: which per-episode drift R_e (eq. 6 with R_t = 0) turns
//! the SL policy's failure from a start into a view-based goal or a true-state success?
//!
//! ```sh
//! cargo run --release --example drift -- models/push-sl.model scenes/push.toml 0,0.01
//! cargo run --release --example drift -- models/push-sl.model scenes/push.toml 0,0.01 --two-phase
//! ```
//!
//! The first form tries constant drifts over a grid of (x, y, θ) in key presses per step (the
//! kind eqs. 9–10 draw); `--two-phase` tries a θ drift that changes sign at step 40–70 (the kind
//! a per-episode R_e cannot make). All of them run as episodes of one world. Prints the 15 best
//! by r_max and the counts.
use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use viewteach::learn::{build_agent_app, run_episodes};
use viewteach::model::Model;
use viewteach::scene::Scene;
use vt_learning::explore::Exploration;
use vt_physics::CubeStart;

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        return Err("usage: drift MODEL SCENE X,Y [--two-phase]".into());
    }
    let model = Model::load(std::path::Path::new(&a[1])).map_err(|e| format!("{}: {e}", a[1]))?;
    let scene = Scene::load(&a[2]).map_err(|e| e.to_string())?;
    let xy: Vec<f32> = a[3].split(',').filter_map(|v| v.trim().parse().ok()).collect();
    if xy.len() != 2 {
        return Err(format!("start `{}`: expected X,Y in metres", a[3]));
    }
    let vals = [-0.3f32, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.3];
    let mut combos = Vec::new();
    let mut second = Vec::new();
    let two = a.iter().any(|a| a == "--two-phase");
    if two {
        for &dx in &[-0.1f32, 0.0] {
            for &a1 in &[-0.05f32, -0.1, -0.15, -0.2] {
                for &t1 in &[40usize, 50, 60, 70] {
                    for &b in &[0.0f32, 0.05, 0.1, 0.2, 0.3] {
                        combos.push([dx, 0.0, a1]);
                        second.push((t1, [dx, 0.0, b]));
                    }
                }
            }
        }
    } else {
        for &dx in &[-0.1f32, 0.0, 0.1] {
            for &dy in &vals {
                for &dt in &vals {
                    combos.push([dx, dy, dt]);
                    second.push((usize::MAX, [dx, dy, dt]));
                }
            }
        }
    }
    let start = CubeStart { x: xy[0], y: xy[1], yaw: 0.0 };
    let starts = vec![start; combos.len()];
    let mut app = build_agent_app(&scene, &model, vec![model.policy.clone()], &starts, &vec![0; combos.len()]);
    // `--handmask DEMO`: the goal check of `--components handmask`, from that demonstration.
    if let Some(i) = a.iter().position(|a| a == "--handmask") {
        let path = a.get(i + 1).ok_or("--handmask DEMO")?;
        let d = viewteach::demo::Demo::load(std::path::Path::new(path)).map_err(|e| format!("{path}: {e}"))?;
        app.insert_resource(viewteach::calibrate::hand_masked_goal(&scene, &d));
    }
    viewteach::learn::explore_with(&mut app, |s| {
        // σ = σ_e = 0: no random draws; R_e is set by hand.
        let mut ex = Exploration::start(0.0, 0.0, 3, Xoshiro256PlusPlus::seed_from_u64(0));
        ex.r_e[..3].copy_from_slice(&combos[s]);
        ex
    });
    let mut step = 0usize;
    while !viewteach::learn::all_done(&mut app) {
        let world = app.world_mut();
        for (s, mut ex) in world.query::<(&vt_core::Slot, &mut Exploration)>().iter_mut(world) {
            let (t1, r2) = second[s.0 as usize];
            if step == t1 {
                ex.r_e[..3].copy_from_slice(&r2);
            }
        }
        app.update();
        step += 1;
    }
    let frames = app.world().resource::<vt_camera::FrameBatch>().pixels.clone();
    let reps = run_episodes(&mut app, &scene);
    // The first view-based goal that is no true success: its last view, for a look.
    if let Some(i) = reps.iter().position(|r| r.reached_goal() && !r.success) {
        let (w, h) = (scene.camera.width as u32, scene.camera.height as u32);
        let n = (w * h) as usize;
        let img = image::GrayImage::from_raw(w, h, frames[i * n..(i + 1) * n].to_vec()).ok_or("frame size")?;
        img.save("drift-false-goal.png").map_err(|e| e.to_string())?;
        println!("R_e {:?}: a view-based goal without true success, its view in drift-false-goal.png", combos[i]);
    }
    let mut best: Vec<(f32, usize)> =
        reps.iter().enumerate().map(|(i, r)| (r.rows.iter().map(|r| r.reward).fold(f32::MIN, f32::max), i)).collect();
    best.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (rmax, i) in best.iter().take(15) {
        let r = &reps[*i];
        let Some(last) = r.rows.last() else { continue };
        let then = match second[*i] {
            (usize::MAX, _) => String::new(),
            (t1, r2) => format!(", from step {t1} {r2:?}"),
        };
        println!(
            "R_e {:?}{then}: r_max {rmax:.5} {:?} steps {} success {} dist {:.4} cube ({:.4},{:.4}) hand ({:.4},{:.4},{:.3})",
            combos[*i], r.status, r.steps, r.success, r.final_distance, last.cube[0], last.cube[1], last.dof[0], last.dof[1], last.dof[3]
        );
    }
    println!(
        "{} of {} reach the view-based goal; {} succeed by the true state",
        reps.iter().filter(|r| r.reached_goal()).count(),
        reps.len(),
        reps.iter().filter(|r| r.success).count()
    );
    Ok(())
}
