//! `viewteach reproduce`: the paper end to end on the bundled scenes, and a report with every
//! figure and table regenerated from this run beside the paper's own numbers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use vt_core::Task;
use vt_physics::CubeStart;

use crate::commands::{self, RlArgs};
use crate::scene::Scene;

/// Which tasks to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// Pushing only.
    Push,
    /// Pick-and-place only.
    PickPlace,
    /// Both.
    All,
}

/// Sizes of a reproduction.
#[derive(Debug, Clone, Copy)]
pub struct Size {
    /// Learners K.
    pub learners: usize,
    /// Episodes per learner (None: Table I's N_max).
    pub episodes: Option<usize>,
    /// Grid points per axis (None: the scene's default grid).
    pub grid: Option<usize>,
    /// Which RL algorithm(s) to run.
    pub algo: Algos,
}

/// The RL algorithms a reproduction runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algos {
    /// The paper's actor-critic only (`rl --algo paper`).
    Paper,
    /// The engine's view-based self-imitation learner only (`rl --algo vsil`), the default.
    Vsil,
    /// Both, side by side, from the same SL model with the same seeds and budget.
    Both,
}

/// One RL run of a reproduction, scored on the evaluation grid.
struct Scored {
    algo: commands::Algo,
    dir: PathBuf,
    sum: commands::RlSummary,
    /// Per learner: grid starts succeeding by the true state, and reaching the view-based goal.
    counts: Vec<(usize, usize)>,
    /// The learner shown "after RL": the most view-based goals on the grid (ties: the lowest
    /// index). A view-based choice: the true state only scores it.
    shown: usize,
    /// The policy RL started from, scored on the same starts as the learners (true, view-based):
    /// the SL network acting continuously (in key presses with `keys`), in the views basis when `views` was on. It differs
    /// from the SL map ("before"), which plays the SL model as trained (key playback).
    start: (usize, usize),
}

fn algo_name(a: commands::Algo) -> &'static str {
    match a {
        commands::Algo::Paper => "paper",
        commands::Algo::Vsil => "vsil",
    }
}

/// Runs one RL algorithm into `dir` and scores every learner on `starts`.
#[allow(clippy::too_many_arguments, reason = "one call site, each argument a different part of the run")]
fn rl_and_score(
    scene: &Scene,
    scene_path: &Path,
    sl: &Path,
    demo_path: &Path,
    rl: [f32; 2],
    size: Size,
    seed: u64,
    algo: commands::Algo,
    components: crate::sil::Components,
    dir: PathBuf,
    starts: &[CubeStart],
    stop: &AtomicBool,
) -> Result<Scored, String> {
    let resuming = algo == commands::Algo::Paper && crate::rl::checkpoint_path(&dir).exists();
    let args = RlArgs {
        model: sl.to_path_buf(),
        scene: Some(scene_path.to_path_buf()),
        start: Some(rl),
        episodes: size.episodes,
        learners: size.learners,
        seed,
        schedule: vt_learning::explore::EpisodeNoiseSchedule::Normalised,
        // Judged like the paper: after N_max episodes, no early stop.
        until_success: false,
        resume: resuming,
        out: dir.clone(),
        demos: vec![demo_path.to_path_buf()],
        checkpoint_every: 25,
        algo,
        components: Some(components),
        per_round: 8,
        demo_share: None,
        shard: None,
    };
    let sum = commands::rl_cmd(&args, stop)?;
    // A learner whose goal check had the carry waypoint is scored with it (its episodes end at
    // the goal only after the waypoint); the paper's learners and the start policy without.
    let waypoint = if algo == commands::Algo::Vsil && components.waypoint {
        crate::waypoint::from_demos(scene, &[crate::demo::Demo::load(demo_path).map_err(|e| e.to_string())?])
    } else {
        None
    };
    let mut counts = Vec::new();
    for i in 0..sum.learners.len() {
        let (lm, _) = commands::model_and_scene(&dir.join(format!("learner-{i}.model")), Some(scene_path))?;
        let r = crate::eval::evaluate_with(scene, &lm, starts, &format!("{} learner {i}", algo_name(algo)), waypoint.as_ref());
        if r.len() < starts.len() {
            return Err("interrupted while scoring the learners".into());
        }
        counts.push((r.iter().filter(|e| e.success).count(), r.iter().filter(|e| e.reached_goal()).count()));
    }
    let shown = (0..counts.len()).max_by_key(|&i| (counts[i].1, std::cmp::Reverse(i))).unwrap_or(0);
    let views = dir.join("sl-views.model");
    let (sm, _) = commands::model_and_scene(if views.exists() { &views } else { sl }, Some(scene_path))?;
    // RL's start acts as RL's episodes did: continuous, or key presses with vsil's `keys`.
    let keys = algo == commands::Algo::Vsil && components.keys;
    let playback = if keys { vt_policy::ActionOutput::Keys } else { vt_policy::ActionOutput::Continuous };
    let sm = crate::model::Model { playback, ..sm };
    let r = crate::eval::evaluate(scene, &sm, starts, &format!("{} start policy", algo_name(algo)));
    if r.len() < starts.len() {
        return Err("interrupted while scoring the starting policy".into());
    }
    let start = (r.iter().filter(|e| e.success).count(), r.iter().filter(|e| e.reached_goal()).count());
    Ok(Scored { algo, dir, sum, counts, shown, start })
}

fn run_cmd(args: &[&str]) -> String {
    std::process::Command::new(args[0])
        .args(&args[1..])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

fn strip(d: &crate::demo::Demo, path: &Path) -> Result<(), String> {
    let idx = crate::io::even_indices(d.len(), 6);
    let fr: Vec<&[u8]> = idx.iter().map(|&t| d.frame(t)).collect();
    crate::io::write_filmstrip(path, d.width, d.height, &fr)
}

/// A six-frame filmstrip of an episode's frames (`frames` is every tick's image, concatenated).
fn episode_strip(scene: &Scene, frames: &[u8], path: &Path) -> Result<(), String> {
    let fr: Vec<&[u8]> = frames.chunks(scene.camera.pixels()).collect();
    let idx = crate::io::even_indices(fr.len(), 6);
    crate::io::write_filmstrip(
        path,
        scene.camera.width as usize,
        scene.camera.height as usize,
        &idx.iter().map(|&i| fr[i]).collect::<Vec<_>>(),
    )
}

/// What the paper prints for one task: its section, figure and table numbers, Table II/III's
/// seconds and Table I's r_goal.
struct PaperTask {
    heading: &'static str,
    /// Figs.: demonstration, SL from the RL start, after RL, success map, learning curve.
    figs: (u32, u32, u32, u32, u32),
    table: &'static str,
    /// Seconds: PCA, BPM, simulation and others, total.
    seconds: (u32, u32, u32, u32),
    r_goal: f32,
}

impl PaperTask {
    fn of(task: Task) -> PaperTask {
        match task {
            Task::Push => PaperTask {
                heading: "Pushing (§VII-A)",
                figs: (6, 7, 8, 9, 10),
                table: "II",
                seconds: (2806, 130, 3265, 6201),
                r_goal: -0.011,
            },
            Task::PickPlace => PaperTask {
                heading: "Pick-and-place (§VII-B)",
                figs: (11, 12, 13, 14, 15),
                table: "III",
                seconds: (2526, 481, 3887, 6894),
                r_goal: -0.018,
            },
        }
    }
}

/// Runs one task into `out/<task>/` and returns its report section.
fn task(scene_path: &Path, out: &Path, size: Size, seed: u64, stop: &AtomicBool) -> Result<String, String> {
    let scene = Scene::load(scene_path).map_err(|e| e.to_string())?;
    let name = scene.meta.name.clone();
    let dir = out.join(&name);
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let paper = PaperTask::of(scene.meta.task);
    // An interrupted earlier run left an RL checkpoint: continue it with the demonstration and
    // SL model it started from (kept on disk), instead of making new ones.
    let run_dir = dir.join("rl");
    let resuming = crate::rl::checkpoint_path(&run_dir).exists() || crate::rl::checkpoint_path(&dir.join("rl-paper")).exists();
    // 1. Demonstration.
    let start = crate::app::scene_start(&scene);
    let demo_path = dir.join("demo.demo");
    let sl = dir.join("sl.model");
    let reuse = resuming && demo_path.exists() && sl.exists();
    let demo = if reuse {
        crate::demo::Demo::load(&demo_path).map_err(|e| e.to_string())?
    } else {
        let d = crate::teach::scripted_demos(&scene, &[start]).remove(0);
        d.save(&demo_path).map_err(|e| e.to_string())?;
        d
    };
    strip(&demo, &dir.join("demo-strip.png"))?;
    // 2. Supervised learning.
    let t0 = std::time::Instant::now();
    let m = if reuse {
        println!("{name}: resuming the interrupted run: keeping {} and {}", demo_path.display(), sl.display());
        commands::model_and_scene(&sl, Some(scene_path))?.0
    } else {
        commands::train(&scene, &[demo_path.clone()], &sl, seed)?
    };
    let sl_time = if reuse { "kept from the interrupted run".to_string() } else { format!("{:.1} s", t0.elapsed().as_secs_f64()) };
    // 3. Fig. 5.
    crate::eval::distance_plot(&scene, &dir.join("fig5.png"))?;
    // 4. RL start and SL playback from it.
    let rl = scene.demo.rl_start.unwrap_or([start.x + 0.03, start.y]);
    let rl_start = CubeStart { x: rl[0], y: rl[1], yaw: start.yaw };
    let (sl_rl, sl_frames) = crate::learn::play(&scene, &m, &[rl_start]);
    episode_strip(&scene, &sl_frames[0], &dir.join("sl-from-rl-start.png"))?;
    // 5. RL, judged after N_max episodes, every learner scored on the evaluation grid.
    let g = crate::eval::Grid::default_for(&scene);
    let grid = size.grid.map(|n| format!("{}:{}:{n},{}:{}:{n}", g.x.0, g.x.1, g.s.0, g.s.1));
    let grid_starts = match &grid {
        Some(s) => crate::eval::Grid::parse(s, scene.demo.second_axis())?.starts(&scene),
        None => g.starts(&scene),
    };
    let algos: Vec<commands::Algo> = match size.algo {
        Algos::Paper => vec![commands::Algo::Paper],
        Algos::Vsil => vec![commands::Algo::Vsil],
        Algos::Both => vec![commands::Algo::Paper, commands::Algo::Vsil],
    };
    let mut runs = Vec::new();
    for &al in &algos {
        let sub = if algos.len() == 1 { run_dir.clone() } else { dir.join(format!("rl-{}", algo_name(al))) };
        let comps = crate::sil::Components::for_scene(&scene);
        runs.push(rl_and_score(&scene, scene_path, &sl, &demo_path, rl, size, seed, al, comps, sub, &grid_starts, stop)?);
    }
    // The recommended learner's run is the one the figures show when both ran.
    let main_run = runs.last().expect("at least one algorithm");
    let best = main_run.shown;
    let best_model = main_run.dir.join(format!("learner-{best}.model"));
    let (bm, _) = commands::model_and_scene(&best_model, Some(scene_path))?;
    let (rl_rl, rl_frames) = crate::learn::play(&scene, &bm, &[rl_start]);
    episode_strip(&scene, &rl_frames[0], &dir.join("rl-from-rl-start.png"))?;
    // 6. Evaluation before and after (the shown learner).
    let counts = commands::eval_cmd(&sl, Some(scene_path), grid.as_deref(), Some(&best_model), Some(rl), None, &dir.join("eval"))?;
    let curve = main_run.dir.strip_prefix(out).unwrap_or(&main_run.dir).join("learning-curve.png");
    let done = TaskRun {
        scene: &scene,
        paper,
        demo_len: demo.len(),
        rl,
        sl_rl: &sl_rl[0],
        rl_rl: &rl_rl[0],
        runs: &runs,
        counts: &counts,
        curve,
        sl_time,
        n_pc: m.pca.n_pc,
        size,
        grid_len: grid_starts.len(),
    };
    Ok(task_report(&done))
}

/// What one task's reproduction produced, for its report section ([`task_report`]).
struct TaskRun<'a> {
    scene: &'a Scene,
    paper: PaperTask,
    demo_len: usize,
    /// The RL start (m).
    rl: [f32; 2],
    /// SL's and the shown learner's noise-free episode from the RL start.
    sl_rl: &'a crate::learn::EpisodeReport,
    rl_rl: &'a crate::learn::EpisodeReport,
    /// Every algorithm's run; the last is the recommended one the figures show.
    runs: &'a [Scored],
    /// The grid map's counts: SL, then the shown learner.
    counts: &'a [usize],
    /// The shown run's learning curve, relative to the report.
    curve: PathBuf,
    sl_time: String,
    n_pc: usize,
    size: Size,
    grid_len: usize,
}

/// One task's section of the report: the paper's figures and tables beside this run's.
fn task_report(r: &TaskRun) -> String {
    let TaskRun { scene, paper, demo_len, rl, sl_rl, rl_rl, runs, counts, curve, sl_time, n_pc, size, grid_len } = r;
    let (rl, size) = (*rl, *size);
    let name = &scene.meta.name;
    let main_run = runs.last().expect("at least one algorithm");
    let best = main_run.shown;
    let (fig_demo, fig_before, fig_after, fig_map, fig_curve) = paper.figs;
    let table = paper.table;
    let mut md = String::new();
    let sum = &main_run.sum;
    let _ = writeln!(md, "## {} \n", paper.heading);
    let _ = writeln!(md, "| | this run | paper |\n|---|---|---|");
    let _ = writeln!(md, "| demonstration (Fig. {fig_demo}) | ![]({name}/demo-strip.png) {} steps | 100 images |", demo_len);
    let _ = writeln!(
        md,
        "| SL from the RL start ({:.1}, {:.1}) cm (Fig. {fig_before}) | ![]({name}/sl-from-rl-start.png) {}, true success {} | fails |",
        rl[0] * 100.0,
        rl[1] * 100.0,
        sl_rl.status.name(),
        sl_rl.success
    );
    let _ = writeln!(
        md,
        "| after RL ({}), learner {best}: the most view-based goals on the grid (Fig. {fig_after}) | ![]({name}/rl-from-rl-start.png) {}, true success {} | succeeds |",
        algo_name(main_run.algo),
        rl_rl.status.name(),
        rl_rl.success
    );
    let _ = writeln!(
        md,
        "| initial positions that succeed before / after RL (Fig. {fig_map}) | ![]({name}/eval/success-map.png) {} / {} | range widens |",
        counts[0],
        counts.get(1).copied().unwrap_or(0)
    );
    let _ = writeln!(md, "| average cumulative reward from the RL start (Fig. {fig_curve}) | ![]({}) | rises |", curve.display());
    let _ = writeln!(md, "| image vs true distance (Fig. 5) | ![]({name}/fig5.png) | roughly monotone |");
    let _ = writeln!(md, "| supervised training | {sl_time}, {} components | – |", n_pc);
    let n_max = size.episodes.unwrap_or(scene.episodes.n_max);
    let _ =
        writeln!(md, "| RL success rate p ({} learners × {n_max} episodes, judged after N_max) | {:.2} | ≈ 0.25 |", size.learners, sum.p);
    let exp = if sum.p > 0.0 { format!("{:.0} s", sum.t_run / sum.p) } else { "∞ (no run succeeded)".into() };
    let _ =
        writeln!(md, "| expected time to success, eq. (17): T / p, T the wall time of one learner's N_max episodes | {exp} | 28,000 s |\n");
    let _ = writeln!(
        md,
        "Per algorithm, same SL model, seeds and budget; grid counts by the true state over {} starts (SL as trained, key playback: {}; \"RL's start\" is the policy RL began from: the SL network acting continuously, or in key presses where vsil's `keys` is on, in the views basis where vsil's `views` is on):\n\n| algorithm | p | learners succeeding | RL's start on the grid | grid successes per learner: min / median / max | shown learner (view-based choice) | mean return from the RL start, first → last 25 episodes | T per run |\n|---|---:|---:|---:|---|---|---|---:|",
        grid_len, counts[0]
    );
    for r in runs.iter() {
        let mut c: Vec<usize> = r.counts.iter().map(|c| c.0).collect();
        c.sort();
        let ok = r.sum.learners.iter().filter(|l| l.0 && l.1).count();
        let _ = writeln!(
            md,
            "| {} | {:.2} | {ok} / {} | {} | {} / {} / {} | {} ({} true, {} view-based) | {:.2} → {:.2} | {:.0} s |",
            algo_name(r.algo),
            r.sum.p,
            r.sum.learners.len(),
            r.start.0,
            c[0],
            c[c.len() / 2],
            c[c.len() - 1],
            r.shown,
            r.counts[r.shown].0,
            r.counts[r.shown].1,
            r.sum.returns.0,
            r.sum.returns.1,
            r.sum.t_run
        );
    }
    md.push('\n');
    let t = sum.timing;
    let (pp, pb, ps, pt) = paper.seconds;
    let _ = writeln!(
        md,
        "Table {table} (seconds per RL run):\n\n| | this run | paper |\n|---|---:|---:|\n| PCA | {:.1} | {pp} |\n| BPM | {:.1} | {pb} |\n| dynamics simulation and others | {:.1} | {ps} |\n| total | {:.1} | {pt} |\n",
        t.pca, t.bpm, t.sim_and_rest, t.total
    );
    md.push_str(&table_i(scene, *n_pc, size, paper));
    md
}

/// Table I as this run used it, and the settings that are not in it.
fn table_i(scene: &Scene, n_pc: usize, size: Size, paper: &PaperTask) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "Table I as used: N_hidden {}, N_PC {} (effective {}), N_pixel {}×{}, N_max {}, β {}, ρ {}, α_I {}, α_H {}, γ {}, σ_normal {}, σ_goal {}, C {}, r_goal {} (calibrated; paper {}), r_fail {}, t_max {}.\n",
        scene.network.n_hidden,
        scene.pca.n_pc,
        n_pc,
        scene.camera.width,
        scene.camera.height,
        size.episodes.unwrap_or(scene.episodes.n_max),
        scene.targets.beta,
        scene.targets.rho,
        scene.reward.alpha_i,
        scene.reward.alpha_h,
        scene.targets.gamma,
        scene.exploration.sigma_normal,
        scene.exploration.sigma_goal,
        scene.exploration.c,
        scene.reward.r_goal,
        paper.r_goal,
        scene.reward.r_fail,
        scene.episodes.t_max
    );
    let _ = writeln!(
        md,
        "Not in Table I: TD(λ) λ = {} ({}), {}, BPM η {}, μ {}, {} retraining epochs per episode.\n",
        scene.targets.td_lambda,
        if scene.targets.td_lambda == 0.0 { "eq. 4's one-step TD error" } else { "in place of eq. 4's one-step error" },
        if scene.exploration.episode_noise_period == 0 {
            "R_e drawn once per episode (eqs. 9–10)".to_string()
        } else {
            format!("R_e redrawn every {} steps", scene.exploration.episode_noise_period)
        },
        scene.trainer.learning_rate,
        scene.trainer.momentum,
        scene.trainer.rl_epochs
    );
    md
}

/// Runs the reproduction and writes `out/README.md`.
pub fn reproduce(which: Which, quick: bool, size: Size, out: &Path, seed: u64, stop: &AtomicBool) -> Result<PathBuf, String> {
    let t0 = std::time::Instant::now();
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let scenes: Vec<&str> = match which {
        Which::Push => vec!["scenes/push.toml"],
        Which::PickPlace => vec!["scenes/pick_place.toml"],
        Which::All => vec!["scenes/push.toml", "scenes/pick_place.toml"],
    };
    let mut body = String::new();
    for s in &scenes {
        body.push_str(&task(Path::new(s), out, size, seed, stop)?);
    }
    let secs = t0.elapsed().as_secs_f64();
    let mut md = String::from("# viewteach: the paper reproduced\n\n");
    if quick {
        let _ = writeln!(
            md,
            "> **Quick run** (`--quick`): {} learners × {} episodes and a {}-point grid per axis instead of the full setting; numbers are indicative only.\n",
            size.learners,
            size.episodes.unwrap_or(0),
            size.grid.unwrap_or(0)
        );
    }
    let _ = writeln!(md, "Wall time: {secs:.0} s on {} thread(s).\n", rayon::current_num_threads());
    md.push_str(&body);
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| c.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_default();
    let _ = writeln!(md, "## Manifest\n\n- seed {seed}; learners use seed … seed+K−1");
    let _ = writeln!(md, "- git commit {}", crate::GIT_COMMIT);
    for s in &scenes {
        let text = Scene::load(s).map(|s| s.text).unwrap_or_default();
        let _ = writeln!(md, "- {s}: hash {}", crate::demo::text_hash(&text));
    }
    let _ = writeln!(md, "- machine: {cpu}, {} thread(s)", rayon::current_num_threads());
    let _ = writeln!(md, "- viewteach {}, {}", env!("CARGO_PKG_VERSION"), run_cmd(&["rustc", "--version"]));
    let path = out.join("README.md");
    crate::io::write_atomic(&path, md.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
    println!("wrote {} ({secs:.0} s)", path.display());
    Ok(path)
}

/// `viewteach ablate`: the paper's algorithm, each change of `--algo vsil` alone on top of the
/// paper's targets, and all of them, from one SL model with the same seeds and budget; every
/// learner scored on the scene's evaluation grid by the true state. Writes `out/ablation.md`
/// (and each run's folder) and returns the table.
pub fn ablate(scene_path: &Path, out: &Path, size: Size, seed: u64, stop: &AtomicBool) -> Result<String, String> {
    let t0 = std::time::Instant::now();
    let scene = Scene::load(scene_path).map_err(|e| e.to_string())?;
    let dir = out.to_path_buf();
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let start = crate::app::scene_start(&scene);
    let demo_path = dir.join("demo.demo");
    let demo = crate::teach::scripted_demos(&scene, &[start]).remove(0);
    demo.save(&demo_path).map_err(|e| e.to_string())?;
    let sl = dir.join("sl.model");
    let m = commands::train(&scene, &[demo_path.clone()], &sl, seed)?;
    let rl = scene.demo.rl_start.unwrap_or([start.x + 0.03, start.y]);
    let starts = crate::eval::Grid::default_for(&scene).starts(&scene);
    let sl_reports = crate::eval::evaluate(&scene, &m, &starts, "SL");
    let sl_count = sl_reports.iter().filter(|e| e.success).count();
    let variants = ablation_variants(&scene);
    let n_max = size.episodes.unwrap_or(scene.episodes.n_max);
    let mut md = format!(
        "# Ablation: {}\n\n{} learners × {n_max} episodes each, seeds {seed}..{}, from the RL start ({:.3}, {:.3}); every learner scored by the true state on the scene's {}-pose evaluation grid. SL (one demonstration, as trained: key playback) succeeds from {sl_count} of them; \"RL's start\" is the policy each variant began from (the SL network acting continuously, or in key presses where `keys` is on, in the views basis where `views` is on).\n\n| variant | components | p (after N_max) | RL's start on the grid | grid successes per learner: min / median / max | learners ≥ 3 × SL | mean return from the RL start, first → last 25 | wall time |\n|---|---|---:|---:|---|---:|---|---:|\n",
        scene.meta.name,
        size.learners,
        seed + size.learners as u64 - 1,
        rl[0],
        rl[1],
        starts.len()
    );
    let mut seen = Vec::new();
    for (i, (label, algo, comps)) in variants.iter().enumerate() {
        if seen.contains(&(*algo, *comps)) {
            continue;
        }
        seen.push((*algo, *comps));
        let t = std::time::Instant::now();
        let sub =
            dir.join(format!("{i}-{}", if *algo == commands::Algo::Paper { "paper".to_string() } else { comps.name().replace(',', "-") }));
        let r = rl_and_score(&scene, scene_path, &sl, &demo_path, rl, size, seed, *algo, *comps, sub, &starts, stop)?;
        let mut c: Vec<usize> = r.counts.iter().map(|c| c.0).collect();
        c.sort();
        let _ = writeln!(
            md,
            "| {label} | {} | {:.2} | {} | {} / {} / {} | {} of {} | {:.2} → {:.2} | {:.0} s |",
            if *algo == commands::Algo::Paper { "–".to_string() } else { comps.name() },
            r.sum.p,
            r.start.0,
            c[0],
            c[c.len() / 2],
            c[c.len() - 1],
            c.iter().filter(|&&x| x >= 3 * sl_count.max(1)).count(),
            c.len(),
            r.sum.returns.0,
            r.sum.returns.1,
            t.elapsed().as_secs_f64()
        );
        crate::io::write_atomic(&dir.join("ablation.md"), md.as_bytes()).map_err(|e| e.to_string())?;
    }
    let _ = writeln!(
        md,
        "\nWall time {:.0} s on {} thread(s); git commit {}.",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        crate::GIT_COMMIT
    );
    crate::io::write_atomic(&dir.join("ablation.md"), md.as_bytes()).map_err(|e| e.to_string())?;
    println!("{md}");
    let _ = m;
    Ok(md)
}

/// `ablate`'s rows: the paper, each vsil change alone (over `ac`) and in the whole, and the
/// scene's default; without the waypoint rows for pushing, which carries nothing.
fn ablation_variants(scene: &Scene) -> Vec<(String, commands::Algo, crate::sil::Components)> {
    use crate::sil::Components;
    let none = Components { actor_critic: true, ..Components::parse("none").expect("none parses") };
    let mut variants: Vec<(String, commands::Algo, Components)> = vec![
        ("paper (eqs. 4–16)".into(), commands::Algo::Paper, Components::ALL),
        ("+ starts over the region (curriculum)".into(), commands::Algo::Vsil, Components { curriculum: true, ..none }),
        ("+ self-imitation of view-based goals".into(), commands::Algo::Vsil, Components { self_imitation: true, ..none }),
        ("+ views in the PCA (the scene's mode: refit or extend)".into(), commands::Algo::Vsil, Components { views: true, ..none }),
        ("+ carry waypoint before the goal".into(), commands::Algo::Vsil, Components { waypoint: true, ..none }),
        ("all (`--algo vsil`)".into(), commands::Algo::Vsil, Components::ALL),
        ("all but the carry waypoint".into(), commands::Algo::Vsil, Components { waypoint: false, ..Components::ALL }),
        (
            "all + select (best weights by the view-based check)".into(),
            commands::Algo::Vsil,
            Components { select: true, ..Components::ALL },
        ),
        ("+ normalised advantages in eq. 11 (adv)".into(), commands::Algo::Vsil, Components { adv: true, ..none }),
        ("all + adv".into(), commands::Algo::Vsil, Components { adv: true, ..Components::ALL }),
        (
            "all + key-press stretches in exploration (segments)".into(),
            commands::Algo::Vsil,
            Components { segments: true, ..Components::ALL },
        ),
        ("+ hand-masked goal check (handmask)".into(), commands::Algo::Vsil, Components { handmask: true, ..none }),
        ("all + handmask".into(), commands::Algo::Vsil, Components { handmask: true, ..Components::ALL }),
        ("scene default".into(), commands::Algo::Vsil, Components::for_scene(scene)),
    ];
    // `iterate` refits distill's network during the run: a row beside the default only where
    // the scene distills (with it, or without it where the default iterates).
    let default = Components::for_scene(scene);
    if default.distill {
        variants.push(if default.iterate {
            (
                "scene default without iterate (only the final fit learns)".into(),
                commands::Algo::Vsil,
                Components { iterate: false, ..default },
            )
        } else {
            ("scene default + iterate (the fitted network explores)".into(), commands::Algo::Vsil, Components { iterate: true, ..default })
        });
    }
    // Pushing carries nothing: its waypoint rows would repeat others.
    if scene.meta.task != crate::scene::Task::PickPlace {
        variants.retain(|v| !v.0.contains("waypoint"));
    }
    variants
}
