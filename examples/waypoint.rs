//! Measurement behind the carry waypoint (systems/run/src/waypoint.rs): the SL policy of one scripted
//! pick-and-place demonstration over the scene's evaluation grid, each episode's smallest D_I
//! to the demonstration's carrying views (hand lifted) beside the true lift, the view-based goal
//! with and without the waypoint, and the true-state success. A second argument scores a
//! learner's model instead (its goal check with the waypoint, as `--algo vsil` runs it).
//!
//! ```sh
//! cargo run --release --example waypoint -- scenes/pick_place.toml
//! cargo run --release --example waypoint -- scenes/pick_place.toml runs/pick/learner-0.model
//! ```
use viewteach::learn::{all_done, build_agent_app, collect_reports, train_supervised};
use viewteach::model::bytes_hash;
use viewteach::scene::Scene;
use vt_core::Slot;
use vt_learning::{Episode, EpisodeStatus};

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    let scene = Scene::load(a.get(1).map(String::as_str).unwrap_or("scenes/pick_place.toml")).map_err(|e| e.to_string())?;
    let start = viewteach::app::scene_start(&scene);
    let d = viewteach::teach::scripted_demos(&scene, &[start]).remove(0);
    let bytes = d.to_bytes()?;
    // A learner's model (e.g. `runs/x/learner-0.model`) instead of the demonstration's SL policy.
    let m = match a.get(2) {
        Some(p) => viewteach::model::Model::load(std::path::Path::new(p)).map_err(|e| e.to_string())?,
        None => train_supervised(&scene, &[("demo".into(), d.clone(), bytes_hash(&bytes))], 1, |_, _| {})?.model,
    };
    if std::env::var("TRACE").is_ok() {
        for (i, q) in d.dof.chunks(5).enumerate() {
            println!("{i} x {:.3} z {:.3} a {:.2} cube z {:.3}", q[0], q[2], q[4], d.cube[i * 7 + 2]);
        }
    }
    let w = viewteach::waypoint::from_demos(&scene, std::slice::from_ref(&d)).ok_or("no waypoint")?;
    let n = scene.camera.pixels();
    println!(
        "waypoint: {} carrying views, hand z ≥ {:.3} m, α ≥ {:.2}, D_I ≤ {:.4}",
        w.images.len() / n,
        w.min_z,
        w.min_alpha,
        w.max_distance
    );
    let starts = viewteach::eval::Grid::default_for(&scene).starts(&scene);
    let mut app = build_agent_app(&scene, &m, vec![m.policy.clone()], &starts, &vec![0; starts.len()]);
    app.insert_resource(w.clone());
    while !all_done(&mut app) {
        app.update();
    }
    let world = app.world_mut();
    let mut eps: Vec<(Slot, Episode)> = world.query::<(&Slot, &Episode)>().iter(world).map(|(s, e)| (*s, e.clone())).collect();
    eps.sort_by_key(|e| e.0);
    let reports = collect_reports(&mut app, &scene);
    println!("| x | yaw | end (with waypoint) | r_max ≥ r_goal | carry D_I | true lift (cm) | true success |");
    println!("|---:|---:|---|---|---:|---:|---|");
    let (mut goal, mut goal_w, mut succ, mut both, mut fake) = (0, 0, 0, 0, 0);
    let r_goal = viewteach::learn::EpisodeLimits::resolve(&scene, &m).r_goal;
    for ((s, (_, e)), r) in starts.iter().zip(&eps).zip(&reports) {
        let lift = r.rows.iter().map(|q| q.cube[2]).fold(f32::MIN, f32::max) - scene.physics.cube.size / 2.0;
        let g = e.r_max >= r_goal;
        let gw = e.status == EpisodeStatus::Goal;
        goal += g as usize;
        goal_w += gw as usize;
        succ += r.success as usize;
        both += (gw && r.success) as usize;
        fake += (gw && lift < viewteach::success::MIN_LIFT) as usize;
        println!(
            "| {:.3} | {:.2} | {} | {} | {} | {:.1} | {} |",
            s.x,
            s.yaw,
            e.status.name(),
            g,
            e.carry_distance.map_or("–".into(), |c| format!("{c:.4}")),
            100.0 * lift,
            r.success
        );
    }
    println!(
        "{} poses: r_max ≥ r_goal {goal}; view-based goal with the waypoint {goal_w}; true success {succ}; both {both}; waypoint goals without a true lift ≥ 3 cm: {fake}",
        starts.len()
    );
    Ok(())
}
