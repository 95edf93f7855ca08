//! Experiment driver for the view-based self-imitation learner ([`viewteach::sil`]): runs K
//! learners and scores each by the true state on the scene's default grid (the success maps'
//! grid) and from the RL start. For measuring settings side by side; the CLI's
//! `viewteach rl --algo vsil` is the user-facing command.
//!
//! ```sh
//! cargo run --release --example vsil -- MODEL SCENE DEMO [learners] [episodes] [components] [per_round] [seed]
//! ```
use std::sync::atomic::AtomicBool;
use viewteach::demo::Demo;
use viewteach::eval::{Grid, evaluate};
use viewteach::model::Model;
use viewteach::scene::Scene;
use viewteach::sil::{Components, SilConfig, SilRun, refit_on_views, run_sil};

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    let model = Model::load(std::path::Path::new(&a[1])).map_err(|e| e.to_string())?;
    let scene = Scene::load(&a[2]).map_err(|e| e.to_string())?;
    let demo = Demo::load(std::path::Path::new(&a[3])).map_err(|e| e.to_string())?;
    let get = |i: usize, d: &str| a.get(i).cloned().unwrap_or(d.to_string());
    let learners: usize = get(4, "4").parse().unwrap();
    let episodes: usize = get(5, "200").parse().unwrap();
    let comps = Components::parse(&get(6, "all"))?;
    let per_round: usize = get(7, "8").parse().unwrap();
    let seed: u64 = get(8, "1").parse().unwrap();
    viewteach::app::init_threads(None);
    let rl = scene.demo.rl_start.unwrap();
    let rl_start = vt_physics::CubeStart { x: rl[0], y: rl[1], yaw: scene.physics.cube.yaw };
    let grid = Grid::default_for(&scene);
    let gstarts = grid.starts(&scene);
    let t0 = std::time::Instant::now();
    let model =
        if comps.views { refit_on_views(&scene, &model, std::slice::from_ref(&demo), &grid, 64, 3, |m| eprintln!("{m}"))? } else { model };
    let count = |m: &Model| {
        let r = evaluate(&scene, m, &gstarts, "grid");
        (r.iter().filter(|e| e.success).count(), r.iter().filter(|e| e.reached_goal()).count())
    };
    let sl = count(&model);
    eprintln!("SL (this basis): {}/{} true, {} view-based ({:.1}s)", sl.0, gstarts.len(), sl.1, t0.elapsed().as_secs_f32());
    let mut cfg = SilConfig::for_scene(&scene, rl_start, learners, seed);
    cfg.episodes = episodes;
    cfg.components = comps;
    cfg.per_round = per_round;
    if let Some(v) = a.get(9) {
        cfg.sil_rows = v.parse().unwrap();
    }
    if let Some(v) = a.get(10) {
        cfg.epochs = v.parse().unwrap();
    }
    let mut run = SilRun::new(&model, cfg);
    let stop = AtomicBool::new(false);
    let t1 = std::time::Instant::now();
    run_sil(&scene, &model, std::slice::from_ref(&demo), &mut run, &stop, 1.0, |r| {
        if r.rounds % 5 == 0 {
            let goals: Vec<String> = r
                .learners
                .iter()
                .map(|l| {
                    let tail = &l.log[l.log.len().saturating_sub(5 * r.config.per_round)..];
                    format!("{}/{}", tail.iter().filter(|e| e.end == 0).count(), l.kept_episodes())
                })
                .collect();
            eprintln!("round {} ({:.0}s): goals in last 5 rounds/kept {}", r.rounds, t1.elapsed().as_secs_f32(), goals.join(" "));
        }
    })?;
    let train_s = t1.elapsed().as_secs_f32();
    let mut counts = Vec::new();
    for (i, l) in run.learners.iter().enumerate() {
        let mut m = model.clone();
        m.policy = l.policy.clone();
        let (t, v) = count(&m);
        let r = viewteach::rl::run_check(&scene, &m, &l.policy, rl_start);
        println!(
            "learner {i}: grid {t}/{} true, {v} view | RL start true {} view {} ({:.2} cm) | demo start {} | kept {} {}",
            gstarts.len(),
            r[0].success,
            r[0].reached_goal(),
            r[0].final_distance * 100.0,
            r[1].success,
            l.kept_episodes(),
            l.stopped.clone().unwrap_or_default()
        );
        counts.push(t);
    }
    counts.sort();
    println!(
        "components {} per_round {} episodes {} seed {}: SL {} -> median {} (min {}, max {}); train {:.0}s (pca {:.0} bpm {:.0})",
        comps.name(),
        per_round,
        episodes,
        seed,
        sl.0,
        counts[counts.len() / 2],
        counts[0],
        counts[counts.len() - 1],
        train_s,
        run.timing.pca,
        run.timing.bpm
    );
    Ok(())
}
