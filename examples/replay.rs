//! Probe of `vsil --components replay`: from each start along x, which shifts n of the
//! demonstration's replay ([`viewteach::sil::replay_keys`]) reach the view-based goal (with the
//! carry waypoint where the task has one) and which succeed by the true state? The SL policy
//! acts (in key presses) only after the schedule ends.
//!
//! ```sh
//! cargo run --release --example replay -- m1.model scenes/pick_place.toml d1.demo
//! ```
//!
//! All starts × shifts run as episodes of one world (σ = σ_e = 0). Prints per start the shifts
//! that reach the view-based goal and those that succeed.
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
        return Err("usage: replay MODEL SCENE DEMO".into());
    }
    let model = Model::load(std::path::Path::new(&a[1])).map_err(|e| format!("{}: {e}", a[1]))?;
    let scene = Scene::load(&a[2]).map_err(|e| e.to_string())?;
    let demo = viewteach::demo::Demo::load(std::path::Path::new(&a[3])).map_err(|e| format!("{}: {e}", a[3]))?;
    let grid = viewteach::eval::Grid::default_for(&scene);
    let xs: Vec<f32> = (0..grid.x.2).map(|i| grid.x.0 + (grid.x.1 - grid.x.0) * i as f32 / (grid.x.2 - 1).max(1) as f32).collect();
    let ix = model.policy.active.iter().position(|d| *d == vt_core::Dof::X).ok_or("the policy has no x DOF")?;
    let half = (0.5 * (grid.x.1 - grid.x.0) / model.policy.increment[ix]).round() as i32;
    let base = viewteach::app::scene_start(&scene);
    let mut plans = Vec::new();
    for &x in &xs {
        for n in -half..=half {
            plans.push((CubeStart { x, ..base }, n));
        }
    }
    let starts: Vec<CubeStart> = plans.iter().map(|p| p.0).collect();
    let mut app = build_agent_app(&scene, &model, vec![model.policy.clone()], &starts, &vec![0; plans.len()]);
    if let Some(w) = viewteach::waypoint::from_demos(&scene, std::slice::from_ref(&demo)) {
        app.insert_resource(w);
    }
    viewteach::learn::explore_with(&mut app, |s| {
        let keys = viewteach::sil::replay_keys(&demo, &model.policy.increment, plans[s].1);
        Exploration::start(0.0, 0.0, model.policy.n_act(), Xoshiro256PlusPlus::seed_from_u64(0)).with_keys(true).with_replay(Some(keys))
    });
    let reps = run_episodes(&mut app, &scene);
    if let Some(i) = std::env::var("TRACE").ok().and_then(|v| v.parse::<usize>().ok()) {
        let keys = viewteach::sil::replay_keys(&demo, &model.policy.increment, plans[i].1);
        println!("trace start x {} n {}: {} scheduled keys, demo {} records", plans[i].0.x, plans[i].1, keys.len(), demo.len());
        for (t, r) in reps[i].rows.iter().enumerate() {
            let d = (t < demo.len()).then(|| &demo.dof[t * 5..t * 5 + 5]);
            println!(
                "t {t:3} key {:?} hand x {:.4} z {:.4} a {:.3} | demo {:?} | cube x {:.4} z {:.4}",
                keys.get(t).map(|k| [k[0], k[1], k[2]]),
                r.dof[0],
                r.dof[2],
                r.dof[4],
                d.map(|d| [d[0], d[2], d[4]]),
                r.cube[0],
                r.cube[2]
            );
        }
    }
    let (mut goals, mut wins) = (0, 0);
    for &x in &xs {
        let at: Vec<usize> = (0..plans.len()).filter(|&i| plans[i].0.x == x).collect();
        let g: Vec<i32> = at.iter().filter(|&&i| reps[i].reached_goal()).map(|&i| plans[i].1).collect();
        let w: Vec<i32> = at.iter().filter(|&&i| reps[i].success).map(|&i| plans[i].1).collect();
        let fake = at.iter().filter(|&&i| reps[i].reached_goal() && !reps[i].success).count();
        println!("x {:+.3}: view-based goal for n in {g:?}; true success for n in {w:?}; goals without success {fake}", x);
        goals += g.len();
        wins += w.len();
    }
    println!("{goals} of {} replays reach the view-based goal; {wins} succeed by the true state", reps.len());
    Ok(())
}
