//! Experiment driver for the view-based self-imitation learner ([`viewteach::sil`]): runs K
//! learners and scores each by the true state on the scene's default grid (the success maps'
//! grid) and from the RL start. For measuring settings side by side; the CLI's
//! `viewteach rl --algo vsil` is the user-facing command.
//!
//! ```sh
//! cargo run --release --example vsil -- MODEL SCENE DEMO [learners=4] [episodes=1000] [components=all] \
//!     [per_round=8] [seed=1] [rows=600] [epochs=2] [keep=2] [prior=uniform|neighbours] [views=extend|refit]
//! ```
use std::sync::atomic::AtomicBool;
use viewteach::demo::Demo;
use viewteach::eval::{Grid, evaluate};
use viewteach::model::Model;
use viewteach::scene::Scene;
use viewteach::sil::{Components, Prior, SilConfig, SilRun, ViewsMode, refit_on_views, run_sil};

fn main() -> Result<(), String> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        return Err("usage: vsil MODEL SCENE DEMO [key=value ...]".into());
    }
    // RL acts continuously (as `viewteach rl` does): key rounding would hide exploration.
    let model =
        Model { playback: vt_policy::ActionOutput::Continuous, ..Model::load(std::path::Path::new(&a[1])).map_err(|e| e.to_string())? };
    let scene = Scene::load(&a[2]).map_err(|e| e.to_string())?;
    let demo = Demo::load(std::path::Path::new(&a[3])).map_err(|e| e.to_string())?;
    let opts: std::collections::HashMap<String, String> =
        a[4..].iter().filter_map(|kv| kv.split_once('=')).map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let get = |k: &str, d: &str| opts.get(k).cloned().unwrap_or(d.to_string());
    let num = |k: &str, d: &str| get(k, d).parse::<f64>().map_err(|e| format!("{k}: {e}"));
    viewteach::app::init_threads(None);
    let rl = scene.demo.rl_start.unwrap();
    let rl_start = vt_physics::CubeStart { x: rl[0], y: rl[1], yaw: scene.physics.cube.yaw };
    let mut cfg = SilConfig::for_scene(&scene, rl_start, num("learners", "4")? as usize, num("seed", "1")? as u64);
    cfg.episodes = num("episodes", "1000")? as usize;
    cfg.components = Components::parse(&get("components", "all"))?;
    cfg.per_round = num("per_round", &cfg.per_round.to_string())? as usize;
    cfg.sil_rows = num("rows", &cfg.sil_rows.to_string())? as usize;
    cfg.epochs = num("epochs", &cfg.epochs.to_string())? as usize;
    cfg.keep_per_cell = num("keep", &cfg.keep_per_cell.to_string())? as usize;
    cfg.rl_start_slots = num("rl_slots", &cfg.rl_start_slots.to_string())? as usize;
    if let Some(p) = opts.get("prior") {
        cfg.prior = Prior::parse(p)?;
    }
    if let Some(v) = opts.get("views") {
        cfg.views = ViewsMode::parse(v)?;
    }
    let comps = cfg.components;
    let per_round = cfg.per_round;
    let (episodes, seed) = (cfg.episodes, cfg.seed);
    eprintln!("config: {cfg:?}");
    let grid = Grid::default_for(&scene);
    let gstarts = grid.starts(&scene);
    let t0 = std::time::Instant::now();
    let mut model = if comps.views {
        refit_on_views(&scene, &model, std::slice::from_ref(&demo), &cfg.region, 48, 4, cfg.views, |m| eprintln!("{m}"))?
    } else {
        model
    };
    if comps.handmask {
        model.hand_masked = Some(viewteach::calibrate::hand_masked_spec(&scene, &demo));
    }
    let nx = grid.x.2;
    let show_map = opts.contains_key("map");
    // Per grid pose: `#` true success and view-based goal, `t` true only, `v` view-based only,
    // `.` neither (rows: second axis from low to high; columns: x from low to high).
    let count = |m: &Model| {
        let r = evaluate(&scene, m, &gstarts, "grid");
        if show_map {
            for row in r.chunks(nx) {
                let line: String = row
                    .iter()
                    .map(|e| match (e.success, e.reached_goal()) {
                        (true, true) => '#',
                        (true, false) => 't',
                        (false, true) => 'v',
                        _ => '.',
                    })
                    .collect();
                eprintln!("  {line}");
            }
        }
        (r.iter().filter(|e| e.success).count(), r.iter().filter(|e| e.reached_goal()).count())
    };
    let sl = count(&model);
    eprintln!("SL (this basis): {}/{} true, {} view-based ({:.1}s)", sl.0, gstarts.len(), sl.1, t0.elapsed().as_secs_f32());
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
                    format!("{}/{}", tail.iter().filter(|e| e.end == viewteach::rl::EpisodeEnd::Goal).count(), l.kept_episodes())
                })
                .collect();
            eprintln!("round {} ({:.0}s): goals in last 5 rounds/kept {}", r.rounds, t1.elapsed().as_secs_f32(), goals.join(" "));
        }
    })?;
    let train_s = t1.elapsed().as_secs_f32();
    let mut counts = Vec::new();
    for (i, l) in run.learners.iter().enumerate() {
        let mut m = model.clone();
        m.policy = vt_policy::Policy::clone(&l.policy);
        let (t, v) = count(&m);
        let r = viewteach::rl::run_check(&scene, &m, &l.policy, rl_start, None);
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
