//! Measurement behind README "SL playback reproduces its demonstration": for one task, a 3 × 3
//! grid of scripted demonstrations over the scene's `[demo]` region plus 3 human-style ones;
//! one model per demonstration; each played back from its own start. Prints one row per
//! demonstration: records, final loss, how well the network fits its own demonstration
//! (records whose action is off by more than half a key press), aliased records (the same
//! network input as an earlier record with another target), and the playback's end.
//!
//! ```sh
//! cargo run --release --example sl_grid -- scenes/push.toml
//! cargo run --release --example sl_grid -- scenes/pick_place.toml
//! ```
use viewteach::demo::Demo;
use viewteach::learn::{EpisodeLimits, play, teaching_signals, train_supervised};
use viewteach::model::bytes_hash;
use viewteach::scene::Scene;
use viewteach::teach::{human_demos, scripted_demos};
use vt_physics::CubeStart;

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    let scene = Scene::load(a.get(1).map(String::as_str).unwrap_or("scenes/push.toml")).map_err(|e| e.to_string())?;
    let grid = scene.demo.grid(3, 3, scene.physics.cube.yaw);
    let human_starts = vec![grid[2], grid[4], grid[6]];
    let mut demos: Vec<(String, CubeStart, Demo)> = Vec::new();
    for (s, d) in grid.iter().zip(scripted_demos(&scene, &grid)) {
        demos.push(("script".into(), *s, d));
    }
    for ((s, d), seed) in human_starts.iter().zip(human_demos(&scene, &human_starts, &[1, 2, 3])).zip([1, 2, 3]) {
        demos.push((format!("human {seed}"), *s, d));
    }
    println!(
        "| demo | start x, {} | records | final loss | off by > ½ key | aliased | playback | steps / t_max | view goal | true success | final distance | r_max / r_goal |",
        if scene.demo.second_axis() == viewteach::scene::SecondAxis::Y { "y" } else { "yaw" }
    );
    println!("|---|---|---:|---:|---:|---:|---|---:|---|---|---:|---:|");
    let (mut goals, mut succ) = (0, 0);
    for (kind, s, d) in &demos {
        let bytes = d.to_bytes()?;
        let m = train_supervised(&scene, &[(kind.clone(), d.clone(), bytes_hash(&bytes))], 1, |_, _| {})?.model;
        // The network on its own teaching signals.
        let set = teaching_signals(&scene, &m.pca, &m.policy, std::slice::from_ref(d));
        let na = m.policy.n_act();
        let off = viewteach::learn::keys_off(&m.policy, &set);
        let mut aliased = 0;
        for r in 0..set.len() {
            let x = &set.inputs[r * set.n_in..(r + 1) * set.n_in];
            let t = &set.targets[r * set.n_out..(r + 1) * set.n_out];
            if (0..r)
                .any(|q| set.inputs[q * set.n_in..(q + 1) * set.n_in] == *x && set.targets[q * set.n_out..q * set.n_out + na] != t[..na])
            {
                aliased += 1;
            }
        }
        let lim = EpisodeLimits::resolve(&scene, &m);
        let (r, _) = play(&scene, &m, &[*s]);
        let r = &r[0];
        let r_max = r.rows.iter().map(|row| row.reward).fold(f32::MIN, f32::max);
        if !r.reached_goal() {
            if let Some(last) = r.rows.last() {
                let dl = d.len() - 1;
                eprintln!(
                    "  {kind} ({:+.3}, {:+.3}): playback ends hand {:?} cube {:?}; demo ends hand {:?} cube {:?}; D_I {:.5} D_H {:.4}",
                    s.x,
                    s.y.max(s.yaw),
                    last.dof,
                    last.cube,
                    d.dof_at(dl),
                    d.cube_at(dl),
                    last.d_image,
                    last.d_hand
                );
            }
        }
        goals += r.reached_goal() as usize;
        succ += r.success as usize;
        let second = if scene.demo.second_axis() == viewteach::scene::SecondAxis::Y { s.y } else { s.yaw };
        println!(
            "| {kind} | {:+.3}, {:+.3} | {} | {:.5} | {off} | {aliased} | {} | {} / {} | {} | {} | {:.4} | {:.5} / {:.5} |",
            s.x,
            second,
            d.len(),
            m.loss_curve.last().copied().unwrap_or(f32::NAN),
            r.status.name(),
            r.steps,
            lim.t_max,
            r.reached_goal(),
            r.success,
            r.final_distance,
            r_max,
            lim.r_goal
        );
    }
    println!("{}: view-based goal {goals}/{}, true success {succ}/{}", scene.meta.name, demos.len(), demos.len());
    Ok(())
}
