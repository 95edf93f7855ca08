//! The supervised-learning commands: `train`, `inspect`, `play`, `calibrate`.

use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use vt_physics::CubeStart;

use crate::demo::Demo;
use crate::learn::{EpisodeLimits, EpisodeReport, play, train_supervised};
use crate::model::{Model, bytes_hash};
use crate::plot::{Series, image_grid, line_plot, save_rgb};
use crate::rl::EpisodeEnd;
use crate::scene::Scene;

/// Demonstration files from command-line paths: a file as it is, a folder as every `*.demo`
/// file in it sorted by name (`train --demos demos/push/`).
pub fn expand_demo_paths(paths: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| format!("{}: cannot read the folder: {e}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "demo"))
                .collect();
            if v.is_empty() {
                return Err(format!("{}: the folder holds no *.demo files", p.display()));
            }
            v.sort();
            out.extend(v);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Whether `--out` of `teach` / `demo` names a folder to number files in ([`demo_out_path`]).
pub fn is_demo_folder(out: &Path) -> bool {
    out.is_dir() || out.as_os_str().to_string_lossy().ends_with('/')
}

/// Where `teach --out` / `demo --out` writes: a file path as it is; a folder (an existing
/// one, or a path ending in `/`) gets the next numbered file `SCENE-NN.demo` after the highest
/// number already there (push-01.demo, push-02.demo, …), so an existing demonstration is never
/// overwritten. Creates the folder.
pub fn demo_out_path(out: &Path, scene_name: &str) -> Result<PathBuf, String> {
    if !is_demo_folder(out) {
        return Ok(out.to_path_buf());
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: cannot create the folder: {e}", out.display()))?;
    let prefix = format!("{scene_name}-");
    let mut highest = 0u32;
    for e in std::fs::read_dir(out).map_err(|e| format!("{}: cannot read the folder: {e}", out.display()))?.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if let Some(n) = name.strip_prefix(&prefix).and_then(|r| r.strip_suffix(".demo")).and_then(|n| n.parse::<u32>().ok()) {
            highest = highest.max(n);
        }
    }
    let p = out.join(format!("{prefix}{:02}.demo", highest + 1));
    if p.exists() {
        return Err(format!("{}: exists; not overwriting it", p.display()));
    }
    Ok(p)
}

/// Loads demos and checks each against the scene.
pub fn load_demos(scene: &Scene, paths: &[PathBuf]) -> Result<Vec<(String, Demo, String)>, String> {
    let mut v = Vec::new();
    for p in &expand_demo_paths(paths)? {
        let bytes = crate::io::read_safetensors(p).map_err(|e| format!("{}: {e}", p.display()))?;
        let d = Demo::from_bytes(&bytes).map_err(|m| format!("{}: {m}", p.display()))?;
        d.check_matches(scene, p).map_err(|e| e.to_string())?;
        v.push((p.display().to_string(), d, bytes_hash(&bytes)));
    }
    Ok(v)
}

/// `viewteach train`.
pub fn train(scene: &Scene, demos: &[PathBuf], out: &Path, seed: u64) -> Result<Model, String> {
    let demos = load_demos(scene, demos)?;
    let n_images: usize = demos.iter().map(|d| d.1.len()).sum();
    crate::limits::check(
        &format!("the PCA fit of {n_images} images of {}×{} pixels", scene.camera.width, scene.camera.height),
        crate::limits::fit_bytes(scene, n_images),
        "use fewer or shorter demonstrations, or a smaller camera",
    )?;
    let epochs = scene.trainer.sl_epochs;
    let bar = ProgressBar::new(epochs as u64);
    bar.set_style(ProgressStyle::with_template("training {bar:40} {pos}/{len} epochs, loss {msg} ({elapsed})").unwrap());
    let t0 = std::time::Instant::now();
    let trained = train_supervised(scene, &demos, seed, |e, loss| {
        if e == epochs {
            // `[learning] sl_max_epochs`: fitting on until every record's keys are pressed.
            bar.set_length(scene.supervised.max_epochs.unwrap_or(epochs) as u64);
        }
        if e % 10 == 0 || e + 1 == epochs {
            bar.set_position(e as u64 + 1);
            bar.set_message(format!("{loss:.5}"));
        }
    })?;
    bar.finish();
    let secs = t0.elapsed().as_secs_f64();
    if let Some(w) = &trained.pca_warning {
        eprintln!("warning: {w}");
    }
    let m = trained.model;
    m.save(out).map_err(|e| e.to_string())?;
    let stem = out.with_extension("");
    let eig = PathBuf::from(format!("{}-eigen.png", stem.display()));
    let rec = PathBuf::from(format!("{}-recon.png", stem.display()));
    let loss = PathBuf::from(format!("{}-loss.png", stem.display()));
    write_eigen_grid(&m, &eig)?;
    write_reconstructions(&m, &demos[0].1, &rec)?;
    let pts: Vec<(f32, f32)> = m.loss_curve.iter().enumerate().map(|(i, l)| (i as f32 + 1.0, *l)).collect();
    let img = line_plot(
        &[Series { label: "mean squared error".into(), points: pts, color: [30, 90, 200], width: 2 }],
        "BPM training loss (supervised)",
        "epoch",
        "loss (log)",
        720,
        420,
        true,
    );
    save_rgb(&loss, &img)?;
    println!(
        "wrote {} ({} demo(s), {} images, N_PC {}, N_hidden {}, {} epochs in {secs:.1} s, final loss {:.5})",
        out.display(),
        demos.len(),
        demos.iter().map(|d| d.1.len()).sum::<usize>(),
        m.pca.n_pc,
        m.policy.net.n_hidden,
        m.loss_curve.len(),
        m.loss_curve.last().copied().unwrap_or(f32::NAN)
    );
    println!("wrote {}, {}, {}", eig.display(), rec.display(), loss.display());
    Ok(m)
}

/// The first 16 principal components as a grid (eigen-images).
pub fn write_eigen_grid(m: &Model, path: &Path) -> Result<(), String> {
    let n = m.pca.n_pc.min(16);
    let mut imgs = vec![m.pca.mean.iter().map(|v| (v * 255.0).round() as u8).collect::<Vec<u8>>()];
    let mut caps = vec!["mean I_avg".to_string()];
    let total: f32 = m.pca.eigenvalues.iter().sum();
    for i in 0..n {
        imgs.push(m.pca.component_image(i));
        caps.push(format!("u{} {:.1}%", i + 1, 100.0 * m.pca.eigenvalues[i] / total));
    }
    let img = image_grid(&imgs, m.width, m.height, &caps, 6, "PCA: mean image and first principal components (eq. 1)");
    save_rgb(path, &img)
}

/// Original vs reconstructed frames of a demo, with the mean absolute error of each.
pub fn write_reconstructions(m: &Model, d: &Demo, path: &Path) -> Result<(), String> {
    let mut imgs = Vec::new();
    let mut caps = Vec::new();
    let mut out = vec![0u8; m.pca.n_pixel];
    for t in crate::io::even_indices(d.len(), 4) {
        let w = m.pca.project_image(d.frame(t));
        m.pca.reconstruct(&w, m.pca.n_pc, &mut out);
        let mae: f32 = d.frame(t).iter().zip(&out).map(|(a, b)| (*a as f32 - *b as f32).abs()).sum::<f32>() / out.len() as f32 / 255.0;
        imgs.push(d.frame(t).to_vec());
        caps.push(format!("frame {t}"));
        imgs.push(out.clone());
        caps.push(format!("recon. MAE {mae:.4}"));
    }
    let img = image_grid(&imgs, m.width, m.height, &caps, 4, "original vs reconstruction from N_PC factor scores");
    save_rgb(path, &img)
}

/// `viewteach inspect`.
pub fn inspect(path: &Path) -> Result<(), String> {
    let m = Model::load(path).map_err(|e| e.to_string())?;
    let total: f32 = m.pca.eigenvalues.iter().sum();
    let top: f32 = m.pca.eigenvalues.iter().take(10).sum();
    println!("{}: model of scene `{}` ({}), stage {}", path.display(), m.scene_name, crate::demo::text_hash(&m.scene_text), m.stage);
    println!(
        "  PCA: {} pixels ({}×{}), N_PC {} (first 10 explain {:.1}% of the variance)",
        m.pca.n_pixel,
        m.width,
        m.height,
        m.pca.n_pc,
        100.0 * top / total
    );
    println!(
        "  network: {} inputs ({}) → {} tanh → {} linear outputs (actions [{}] + V)",
        m.policy.net.n_in,
        match (m.policy.hand_inputs, m.policy.cube_inputs) {
            (false, false) => "factor scores and a_{t−1}",
            (true, false) => "factor scores, a_{t−1} and the hand's DOFs",
            (false, true) => "factor scores, a_{t−1} and where the camera shows the cube",
            (true, true) => "factor scores, a_{t−1}, the hand's DOFs and where the camera shows the cube",
        },
        m.policy.net.n_hidden,
        m.policy.net.n_out,
        m.policy.active.iter().map(|d| d.name()).collect::<Vec<_>>().join(", ")
    );
    println!(
        "  scaling: scores × {:.4}, actions in units of increments {:?}, values ÷ {}; a_{{t−1}} {}",
        m.policy.score_scale,
        m.policy.increment,
        m.policy.value_scale,
        match m.policy.prev_action {
            vt_policy::PrevAction::Commanded => "as commanded",
            vt_policy::PrevAction::Executed => "as executed (a press against a limit is 0)",
        }
    );
    println!(
        "  goal: x_G = {:?}; playback {}; seed {}; {} training epochs, final loss {:.5}",
        m.hand_goal,
        m.playback.name(),
        m.seed,
        m.loss_curve.len(),
        m.loss_curve.last().copied().unwrap_or(f32::NAN)
    );
    let scene = m.scene(path).map_err(|e| e.to_string())?;
    println!("{}", limits_line_in(&scene, &m, "its embedded scene"));
    for (p, h) in &m.demos {
        println!("  demo {p} ({h})");
    }
    Ok(())
}

/// Where a model's r_goal and t_max come from in `scene` (for `inspect`, `play`, `eval`).
pub fn limits_line(scene: &Scene, m: &Model) -> String {
    limits_line_in(scene, m, &format!("scene {}", scene.path.display()))
}

/// [`limits_line`] naming the scene `label`.
pub fn limits_line_in(scene: &Scene, m: &Model, label: &str) -> String {
    let lim = EpisodeLimits::resolve(scene, m);
    let own = match m.r_goal {
        Some(g) => format!("model's own {:.5}", g.r_goal),
        None => "the model file carries none (older file)".into(),
    };
    let need = match m.demo_t_max {
        Some(d) => format!("demonstrations need {d}"),
        None => "the model file does not say what its demonstrations need (older file)".into(),
    };
    format!(
        "  episode limits in {label}: r_goal {:.5} from {} ({own}; scene r_goal {:.5}); t_max {} from {} ({need}; scene t_max {})",
        lim.r_goal,
        lim.r_goal_from.describe(),
        scene.reward.r_goal,
        lim.t_max,
        lim.t_max_from.describe(),
        scene.episodes.t_max
    )
}

/// One line per episode for `play`.
pub fn report_line(start: CubeStart, r: &EpisodeReport) -> String {
    format!(
        "cube start ({:+.3}, {:+.3}): view-based goal {} ({}), true success {}, {} steps, cumulative reward {:.3}, final cube-to-goal {:.4} m",
        start.x,
        start.y,
        if r.reached_goal() { "REACHED" } else { "not reached" },
        r.status.name(),
        if r.success { "YES" } else { "no" },
        r.steps,
        r.ret,
        r.final_distance
    )
}

/// Writes the per-step CSV of an episode.
pub fn write_steps_csv(path: &Path, scene: &Scene, r: &EpisodeReport) -> Result<(), String> {
    let mut s = Vec::new();
    writeln!(s, "t,x,y,z,theta,alpha,dx,dy,dz,dtheta,dalpha,reward,d_image,d_hand,value,cube_x,cube_y,cube_z,cube_goal_distance").unwrap();
    let g = scene.goal.position;
    for row in &r.rows {
        let d = row.dof;
        let a = row.delta;
        let dist = ((row.cube[0] - g[0]).powi(2) + (row.cube[1] - g[1]).powi(2)).sqrt();
        writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            row.t,
            d[0],
            d[1],
            d[2],
            d[3],
            d[4],
            a[0],
            a[1],
            a[2],
            a[3],
            a[4],
            row.reward,
            row.d_image,
            row.d_hand,
            row.value,
            row.cube[0],
            row.cube[1],
            row.cube[2],
            dist
        )
        .unwrap();
    }
    crate::io::write_atomic(path, &s).map_err(|e| format!("{}: {e}", path.display()))
}

/// `viewteach play`.
pub fn play_cmd(
    model_path: &Path,
    scene: Option<&Path>,
    cube: Option<[f32; 2]>,
    yaw: Option<f32>,
    gif: Option<&Path>,
    strip: Option<&Path>,
    csv: Option<&Path>,
) -> Result<bool, String> {
    let (m, scene) = model_and_scene(model_path, scene)?;
    let mut start = crate::app::scene_start(&scene);
    if let Some([x, y]) = cube {
        start = CubeStart { x, y, yaw: start.yaw };
        check_start(&scene, start, "--cube")?;
    }
    if let Some(y) = yaw {
        start.yaw = y;
    }
    println!("{}", limits_line(&scene, &m).trim_start());
    if let Some(w) = EpisodeLimits::resolve(&scene, &m).warning(&m) {
        eprintln!("warning: {w}");
    }
    let (reports, frames) = play(&scene, &m, &[start]);
    let r = &reports[0];
    println!("{}", report_line(start, r));
    let csv_path = csv.map(Path::to_path_buf).unwrap_or_else(|| default_play_csv(model_path));
    write_steps_csv(&csv_path, &scene, r)?;
    println!("wrote {}", csv_path.display());
    let n = scene.camera.pixels();
    let fr: Vec<&[u8]> = frames[0].chunks(n).collect();
    if let Some(g) = gif {
        crate::io::write_gray_gif(
            g,
            scene.camera.width as usize,
            scene.camera.height as usize,
            &fr,
            (scene.physics.control_dt() * 1000.0).round() as u32,
        )?;
        println!("wrote {}", g.display());
    }
    if let Some(s) = strip {
        let idx = crate::io::even_indices(fr.len(), 6);
        let sel: Vec<&[u8]> = idx.iter().map(|&i| fr[i]).collect();
        crate::io::write_filmstrip(s, scene.camera.width as usize, scene.camera.height as usize, &sel)?;
        println!("wrote {}", s.display());
    }
    Ok(r.success)
}

/// The default `play --csv`: the model's file name with extension `.play.csv`, in the current
/// folder (not beside the model, which may lie in a checkout or a folder of the user's).
pub fn default_play_csv(model: &Path) -> PathBuf {
    PathBuf::from(model.file_name().unwrap_or(model.as_os_str())).with_extension("play.csv")
}

/// The one rule for a cube start typed on the command line (`render`, `demo`, `teach`, `play
/// --cube`, `rl --start`, `eval --grid`): finite, on the table (the cube's footprint at any yaw,
/// a circle of half its diagonal, inside the table top) and clear of the hand at its initial
/// pose ([`check_start_clear`]). The error names `option`.
pub fn check_start(scene: &Scene, start: CubeStart, option: &str) -> Result<(), String> {
    if !(start.x.is_finite() && start.y.is_finite() && start.yaw.is_finite()) {
        return Err(format!("{option} {},{}: not a finite position", start.x, start.y));
    }
    let t = &scene.physics.table;
    let r = scene.physics.cube.size * std::f32::consts::FRAC_1_SQRT_2;
    let (hx, hy) = (t.size[0] / 2.0 - r, t.size[1] / 2.0 - r);
    if start.x.abs() > hx || start.y.abs() > hy {
        return Err(format!(
            "{option} {},{}: the cube would not lie on the table: its centre must be within ±{hx:.3} m in x and ±{hy:.3} m in y (table {} × {} m centred at 0, cube {} m) in {}",
            start.x,
            start.y,
            t.size[0],
            t.size[1],
            scene.physics.cube.size,
            scene.path.display()
        ));
    }
    check_start_clear(scene, start, option)
}

/// Refuses a cube start that overlaps the hand at its initial pose (see
/// [`vt_physics::world::start_overlaps_hand`]), naming the option and the hand part.
pub fn check_start_clear(scene: &Scene, start: CubeStart, option: &str) -> Result<(), String> {
    match vt_physics::world::start_overlaps_hand(&scene.physics, start) {
        None => Ok(()),
        Some(part) => Err(format!(
            "{option} {},{}: a cube there would overlap the hand's {part} at its initial pose {:?} ({}), so rapier would push them apart on the first step; choose a start clear of the hand",
            start.x,
            start.y,
            scene.physics.hand.initial,
            scene.path.display()
        )),
    }
}

pub use crate::calibrate::{calibrated_r_goal, displaced_goal_reward, tolerance_r_goal, tolerance_rewards};
/// How `viewteach calibrate` derives r_goal (the scene's `[learning] r_goal_method`).
pub use crate::scene::RGoalMethod as CalibrateMethod;

/// `viewteach calibrate`: prints r_goal from the demos and, with `write`, stores it in the
/// scene file (atomically, editing only the `r_goal` line).
pub fn calibrate(
    scene_path: &Path,
    demos: &[PathBuf],
    method: Option<CalibrateMethod>,
    margin: Option<f32>,
    write: bool,
) -> Result<f32, String> {
    let scene = Scene::load(scene_path).map_err(|e| e.to_string())?;
    let demos = load_demos(&scene, demos)?;
    let (m0, g0) = scene.supervised.r_goal_calibration(scene.meta.task);
    let method = method.unwrap_or(m0);
    let margin = margin.unwrap_or(if method == m0 { g0 } else { method.default_margin() });
    let vals: Vec<f32> = demos.iter().map(|(_, d, _)| crate::calibrate::r_goal_of(&scene, d, method, margin)).collect();
    let r = vals.iter().copied().fold(f32::MAX, f32::min);
    if let (CalibrateMethod::Tolerance, Some((_, d, _))) = (method, demos.first()) {
        let moved: Vec<String> = tolerance_rewards(&scene, d).iter().map(|(n, r)| format!("{n} {r:.5}")).collect();
        println!(
            "reward of the demo's final scene re-rendered: as recorded {:.5}; cube moved {} m in {}",
            displaced_goal_reward(&scene, d, glam::Vec3::ZERO),
            scene.goal.tolerance,
            moved.join(", ")
        );
    }
    println!(
        "r_goal ({method:?}) from {} demo(s): {:?} → {r:.5} (the scene had {}; margin {:.0}%)",
        demos.len(),
        vals,
        scene.reward.r_goal,
        margin * 100.0
    );
    if write {
        let mut out = String::new();
        let mut in_learning = false;
        let mut done = false;
        for line in scene.text.lines() {
            let t = line.trim();
            if t.starts_with('[') {
                in_learning = t == "[learning]";
            }
            if in_learning && !done && t.split('=').next().map(str::trim) == Some("r_goal") {
                out.push_str(&format!(
                    "r_goal = {r:.5}   # calibrated by `viewteach calibrate` from the demonstration(s) (Table I: see README)\n"
                ));
                done = true;
            } else {
                out.push_str(line);
                out.push('\n');
            }
        }
        if !done {
            return Err(format!("{}: no `r_goal` key in [learning]", scene_path.display()));
        }
        Scene::parse(scene_path, &out).map_err(|e| e.to_string())?;
        crate::io::write_atomic(scene_path, out.as_bytes()).map_err(|e| format!("{}: {e}", scene_path.display()))?;
        println!("wrote r_goal = {r:.5} into {}", scene_path.display());
    }
    Ok(r)
}

/// Options of `viewteach rl`, as its command line declares them (clap) and as the Python
/// binding and `reproduce` fill them in.
#[derive(Debug, Clone, clap::Args)]
pub struct RlArgs {
    /// The supervised model to start from.
    pub model: PathBuf,
    /// Scene file (default: the one embedded in the model).
    pub scene: Option<PathBuf>,
    /// Cube start x,y of every RL episode, in metres (default: the scene's).
    #[arg(long, value_parser = parse_floats::<2>, allow_hyphen_values = true)]
    pub start: Option<[f32; 2]>,
    /// Episodes per learner (default: the scene's n_max).
    #[arg(long, value_parser = parse_count)]
    pub episodes: Option<usize>,
    /// Independent learners K.
    #[arg(long, default_value_t = 16, value_parser = parse_count)]
    pub learners: usize,
    /// Run seed: learner k uses seed + k.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Reading of eq. 16: `normalised` (σ_e = C (N_max − N) / N_max) or `printed`.
    #[arg(long, default_value = "normalised", value_parser = schedule_values())]
    pub schedule: vt_learning::explore::EpisodeNoiseSchedule,
    /// Stop at the first learner whose run succeeds (checked at every checkpoint).
    #[arg(long)]
    pub until_success: bool,
    /// Continue the run in --out from its checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Demonstrations for the retraining (default: those the model was trained on).
    #[arg(long, num_args = 1..)]
    pub demos: Vec<PathBuf>,
    /// Checkpoint every this many episodes.
    #[arg(long, default_value_t = 50, value_parser = parse_count)]
    pub checkpoint_every: usize,
    /// The learner: `paper` (eqs. 4–16 as printed, the baseline) or `vsil` (view-based
    /// self-imitation over a distribution of starts, the engine's recommendation).
    #[arg(long, value_enum, default_value_t = Algo::Paper)]
    pub algo: Algo,
    /// vsil only: which of its changes are on, a comma list of curriculum, sil, ac, views,
    /// waypoint, keys, select, adv, segments, handmask, replay, distill, ensemble, cubeview,
    /// iterate
    /// (or all = curriculum, sil, ac, views and waypoint; none) — for ablations. Default: the
    /// scene's `learning.vsil_components`, else all.
    #[arg(long, value_parser = crate::sil::Components::parse)]
    pub components: Option<crate::sil::Components>,
    /// vsil only: episodes per learner per update.
    #[arg(long, default_value_t = 8)]
    pub per_round: usize,
    /// vsil with distill only: the demonstrations' rows in the final fit as a share of the
    /// kept goal episodes' rows (repeated as often as that takes, at least once). Default:
    /// the scene's `learning.vsil_demo_share`, else 0 (once).
    #[arg(long)]
    pub demo_share: Option<f32>,
    /// Run only shard I of N (0-based) of the --learners: a contiguous block of learners,
    /// the same as in the whole run (learner k uses seed + k); combine the shards' folders
    /// with `viewteach merge`.
    #[arg(long, value_parser = crate::shard::Shard::parse)]
    pub shard: Option<crate::shard::Shard>,
    /// Run folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// `X,Y,…`: `N` finite numbers (a command-line value).
pub fn parse_floats<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let v: Vec<f32> = s.split(',').map(|x| x.trim().parse::<f32>().map_err(|e| format!("`{x}`: {e}"))).collect::<Result<_, _>>()?;
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(format!("{x} is not a finite number"));
    }
    v.try_into().map_err(|v: Vec<f32>| format!("expected {N} comma-separated numbers, got {}", v.len()))
}

/// A count of at least 1 (`--episodes`, `--learners`, …; a command-line value).
pub fn parse_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("`{s}`: {e}")),
    }
}

/// Eq. 16's readings (`--schedule`), each with its formula in `--help`.
fn schedule_values() -> impl clap::builder::TypedValueParser<Value = vt_learning::explore::EpisodeNoiseSchedule> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    use vt_learning::explore::EpisodeNoiseSchedule;
    PossibleValuesParser::new([
        PossibleValue::new(EpisodeNoiseSchedule::Normalised.name()).help("σ_e = C (N_max − N) / N_max"),
        PossibleValue::new(EpisodeNoiseSchedule::Printed.name()).help("σ_e = C (N_max − N), as printed"),
    ])
    .map(|s| EpisodeNoiseSchedule::parse(&s).expect("the possible values are the schedules' names"))
}

impl RlArgs {
    /// The learners this command runs: all of them, or its shard's block.
    pub fn learner_range(&self) -> Result<std::ops::Range<usize>, String> {
        let k = self.learners.max(1);
        match self.shard {
            None => Ok(0..k),
            Some(s) => {
                if s.count > k {
                    return Err(format!(
                        "--shard {s}: {} shards of {k} learners would leave some shards none; use at most {k} shards",
                        s.count
                    ));
                }
                let r = s.learners(k);
                if self.until_success {
                    return Err(format!(
                        "--shard {s} with --until-success: each shard would pause on its own learners; run the shards to N_max"
                    ));
                }
                Ok(r)
            }
        }
    }

    /// Before a shard starts afresh: removes its folder's `summary.json`, the mark of a
    /// finished part, so that a shard stopped midway is never merged.
    fn unmark_part(&self) -> Result<(), String> {
        let p = self.out.join("summary.json");
        if self.shard.is_some() && !self.resume && p.exists() {
            std::fs::remove_file(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        }
        Ok(())
    }
}

/// The RL algorithm of `viewteach rl --algo`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Algo {
    /// The paper's view-based actor-critic (eqs. 4–16), [`crate::rl`]: the baseline.
    #[value(help = "The paper's view-based actor-critic")]
    Paper,
    /// View-based self-imitation over a distribution of starts, [`crate::sil`]: the engine's
    /// recommendation.
    #[value(help = "View-based self-imitation over a distribution of starts")]
    Vsil,
}

pub use crate::run_report::RlSummary;

/// `viewteach rl`.
pub fn rl_cmd(a: &RlArgs, stop: &std::sync::atomic::AtomicBool) -> Result<RlSummary, String> {
    use crate::rl::{RunEnd, run_check, run_rl};
    let (m, scene, demos) = rl_inputs(a)?;
    let range = a.learner_range()?;
    a.unmark_part()?;
    if a.algo == Algo::Vsil {
        return vsil_cmd(a, range, &m, &scene, &demos, stop);
    }
    let mut run = paper_run(a, &range, &m, &scene)?;
    let n_max = run.config.episodes;
    let bars = RunBars::new(n_max, run.learners.len(), run.done);
    let show = |r: &crate::rl::Run| bars.show(r);
    let t0 = std::time::Instant::now();
    let end = if a.until_success {
        // One straight run that pauses at the first learner whose noise-free actor reaches the
        // *view-based* goal (r ≥ r_goal) from the RL start: the robot's own criterion, never
        // the cube's true pose. Every `chunk` episodes all learners are checked; in between, a
        // learner whose exploring episode just reached the view-based goal is checked at once.
        // The check only reads the run, so the episodes are those of a run without it
        // (tests/rl.rs). The run is then judged, like any other, by the true state.
        let chunk = run.config.checkpoint_every.max(1);
        let start = run.config.start;
        let reached = |r: &crate::rl::Run| {
            let all_due = r.done.is_multiple_of(chunk);
            r.learners.iter().any(|l| {
                l.stopped.is_none()
                    && (all_due || l.log.last().is_some_and(|e| e.end == EpisodeEnd::Goal && e.episode + 1 == r.done))
                    && run_check(&scene, &m, &l.policy, start, None)[0].reached_goal()
            })
        };
        crate::rl::run_rl_until(&scene, &m, &demos, &mut run, &a.out, stop, n_max, show, reached)?
    } else {
        run_rl(&scene, &m, &demos, &mut run, &a.out, stop, show)?
    };
    bars.finish();
    let wall = t0.elapsed().as_secs_f64();
    if end == RunEnd::Interrupted {
        println!("interrupted after {} episodes; checkpoint in {}; continue with --resume", run.done, a.out.display());
        return Err("interrupted".into());
    }
    let results: Vec<crate::run_report::LearnerResult> = run
        .learners
        .iter()
        .map(|l| crate::run_report::LearnerResult {
            policy: &l.policy,
            distilled: None,
            log: &l.log,
            starts: None,
            stopped: l.stopped.clone(),
        })
        .collect();
    let notes = format!(
        "The paper's view-based actor-critic (eqs. 4–16), eq. 16 {:?}{}.",
        run.config.schedule,
        if a.until_success {
            "; `--until-success`: paused at the first learner whose noise-free actor reached the view-based goal from the RL start"
        } else {
            ""
        }
    );
    let facts = crate::run_report::RunFacts {
        algo: "paper".into(),
        episodes: run.done,
        n_max,
        seed: run.config.seed - range.start as u64,
        first_learner: range.start,
        learners_total: if a.shard.is_some() { a.learners.max(1) } else { run.learners.len() },
        shard: a.shard,
        start: run.config.start,
        timing: run.timing,
        wall,
        notes: &notes,
        shard_timings: Vec::new(),
        waypoint: None,
    };
    crate::run_report::write_run(&scene, &m, &a.out, &results, &facts)
}

/// What an RL run reads: the model (continuous output), its scene with the model's r_goal and
/// t_max, and the demonstrations its retraining needs.
fn rl_inputs(a: &RlArgs) -> Result<(Model, Scene, Vec<Demo>), String> {
    let m = Model::load(&a.model).map_err(|e| e.to_string())?;
    let scene = match &a.scene {
        Some(p) => {
            let s = Scene::load(p).map_err(|e| e.to_string())?;
            m.check_matches(&s, &a.model).map_err(|e| e.to_string())?;
            s
        }
        None => m.scene(&a.model).map_err(|e| e.to_string())?,
    };
    // The RL loop reads r_goal (eqs. 15–16) and t_max from the scene: give it the model's.
    let scene = EpisodeLimits::resolve(&scene, &m).apply(&scene);
    // RL's actor changes by small steps (eq. 11) that key rounding would hide: its episodes,
    // checks and learner models run continuous, as before.
    let m = Model { playback: vt_policy::ActionOutput::Continuous, ..m };
    let demo_paths: Vec<PathBuf> =
        if a.demos.is_empty() { m.demos.iter().map(|(p, _)| PathBuf::from(p)).collect() } else { a.demos.clone() };
    let demos: Vec<Demo> = load_demos(&scene, &demo_paths)
        .map_err(|e| format!("{e} (the RL retraining needs the demonstrations; pass --demos)"))?
        .into_iter()
        .map(|d| d.1)
        .collect();
    Ok((m, scene, demos))
}

/// The paper algorithm's run for this shard's learners: resumed from `a.out`'s checkpoint, or
/// new (K learners: one world of K episodes, and per learner its network, trainer and targets).
fn paper_run(a: &RlArgs, range: &std::ops::Range<usize>, m: &Model, scene: &Scene) -> Result<crate::rl::Run, String> {
    use crate::rl::{RlConfig, Run, load_checkpoint};
    let per_learner = 16 * (m.policy.net.w1.len() + m.policy.net.w2.len()) as u64 + 64 * 1024;
    crate::limits::check(
        &format!("{} learners", range.len()),
        crate::limits::world_bytes(scene, range.len(), true) + range.len() as u64 * per_learner,
        "use fewer --learners",
    )?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    if a.resume {
        let run = load_checkpoint(m, &a.out)?;
        let c = &run.config;
        if let Some(s) = a.shard
            && (c.seed != a.seed + range.start as u64 || c.learners != range.len())
        {
            return Err(format!(
                "--resume --shard {s}: the checkpoint in {} holds {} learners from seed {}, but this shard is learners {}..{} from seed {}: give the --seed, --learners and --shard it was started with",
                a.out.display(),
                c.learners,
                c.seed,
                range.start,
                range.end - 1,
                a.seed + range.start as u64
            ));
        }
        return Ok(run);
    }
    let base = crate::app::scene_start(scene);
    let start = a.start.map(|[x, y]| CubeStart { x, y, yaw: base.yaw }).unwrap_or(base);
    check_start(scene, start, "--start")?;
    let cfg = RlConfig {
        episodes: a.episodes.unwrap_or(scene.episodes.n_max),
        learners: range.len(),
        // Learner k of the whole run uses seed + k: this shard's first is k = range.start.
        seed: a.seed + range.start as u64,
        start,
        schedule: a.schedule,
        checkpoint_every: a.checkpoint_every,
    };
    Ok(Run::new(m, cfg))
}

/// The paper run's progress: one bar for the run and one per learner (its episodes, its share
/// of view-based goals over the last 50 episodes, its mean return there, and why it stopped if
/// it did).
struct RunBars {
    run: ProgressBar,
    learners: Vec<ProgressBar>,
    _multi: indicatif::MultiProgress,
}

impl RunBars {
    fn new(n_max: usize, learners: usize, done: usize) -> Self {
        let multi = indicatif::MultiProgress::new();
        let run = multi.add(ProgressBar::new(n_max as u64));
        run.set_style(ProgressStyle::with_template("RL  {bar:30} {pos}/{len} episodes × {msg} ({elapsed}, eta {eta})").unwrap());
        run.set_position(done as u64);
        let style = ProgressStyle::with_template("  learner {prefix:>2} {bar:20} {pos}/{len} {msg}").unwrap();
        let learners = (0..learners)
            .map(|i| {
                let b = multi.add(ProgressBar::new(n_max as u64));
                b.set_style(style.clone());
                b.set_prefix(i.to_string());
                b
            })
            .collect();
        RunBars { run, learners, _multi: multi }
    }

    fn show(&self, r: &crate::rl::Run) {
        self.run.set_position(r.done as u64);
        let mut total = 0.0;
        for (l, b) in r.learners.iter().zip(&self.learners) {
            b.set_position(l.log.len() as u64);
            let tail = &l.log[l.log.len().saturating_sub(50)..];
            let goals = tail.iter().filter(|e| e.end == EpisodeEnd::Goal).count();
            let ret = tail.iter().map(|e| e.ret).sum::<f32>() / tail.len().max(1) as f32;
            total += l.log.last().map_or(0.0, |e| e.ret);
            b.set_message(match &l.stopped {
                Some(why) => format!("stopped: {why}"),
                None => format!("goal {goals}/{} of the last episodes, mean return {ret:.2}", tail.len()),
            });
        }
        self.run.set_message(format!("{} learners, mean return {:.2}", r.learners.len(), total / r.learners.len().max(1) as f32));
    }

    fn finish(&self) {
        self.run.finish();
        self.learners.iter().for_each(|b| b.finish());
    }
}

/// `viewteach rl --algo vsil`: the view-based self-imitation learner ([`crate::sil`]).
fn vsil_cmd(
    a: &RlArgs,
    range: std::ops::Range<usize>,
    m: &Model,
    scene: &Scene,
    demos: &[Demo],
    stop: &std::sync::atomic::AtomicBool,
) -> Result<RlSummary, String> {
    use crate::sil::{SilRun, run_sil};
    if a.resume || a.until_success {
        return Err("--resume and --until-success are options of --algo paper; a vsil run is judged after its N_max episodes".into());
    }
    let cfg = vsil_config(a, &range, scene)?;
    let start = cfg.rl_start;
    // `keys`: RL acts in key presses like the SL model's playback (its learner models too).
    let keyed;
    let m = if cfg.components.keys {
        keyed = Model { playback: vt_policy::ActionOutput::Keys, ..m.clone() };
        &keyed
    } else {
        m
    };
    vsil_memory_check(scene, m, &cfg)?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let t0 = std::time::Instant::now();
    let (start_model, views_s) = vsil_start_model(scene, m, demos, &cfg, &a.out)?;
    let waypoint = crate::sil::waypoint(&cfg, scene, demos);
    if let Some(w) = &waypoint {
        println!(
            "waypoint: the goal counts after a view with the hand lifted (z ≥ {:.3} m, α ≥ {:.2}) within D_I {:.4} of one of the demonstrations' {} carrying views",
            w.min_z,
            w.min_alpha,
            w.max_distance,
            w.images.len() / scene.camera.pixels()
        );
    }
    let mut run = SilRun::new(&start_model, cfg.clone());
    let total = run.total_rounds();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(ProgressStyle::with_template("vsil {bar:30} {pos}/{len} rounds × {msg} ({elapsed}, eta {eta})").unwrap());
    let show = |r: &SilRun| {
        bar.set_position(r.rounds as u64);
        bar.set_message(vsil_progress_message(r));
    };
    let finished = run_sil(scene, &start_model, demos, &mut run, stop, 1.0, show)?;
    bar.finish();
    if !finished {
        println!(
            "interrupted after {} of {total} rounds: nothing written to {} (earlier files are untouched)",
            run.rounds,
            a.out.display()
        );
        return Err("interrupted".into());
    }
    let results: Vec<crate::run_report::LearnerResult> = run
        .learners
        .iter()
        .map(|l| crate::run_report::LearnerResult {
            policy: &l.policy,
            distilled: l.distilled.as_ref(),
            log: &l.log,
            starts: Some(&l.starts),
            stopped: l.stopped.clone(),
        })
        .collect();
    let notes = vsil_notes(&cfg, crate::sil::distill_pca_images(scene), views_s, waypoint.as_ref());
    if cfg.components.select {
        // Per learner (the global index), on stdout: the notes are the run's, equal in every shard.
        for line in select_lines(&run, range.start) {
            println!("{line}");
        }
    }
    let facts = crate::run_report::RunFacts {
        algo: format!("vsil:{}", cfg.components.name()),
        episodes: run.episodes_done(),
        n_max: cfg.episodes,
        seed: a.seed,
        first_learner: range.start,
        learners_total: if a.shard.is_some() { a.learners.max(1) } else { range.len() },
        shard: a.shard,
        start,
        timing: run.timing,
        wall: t0.elapsed().as_secs_f64(),
        notes: &notes,
        shard_timings: Vec::new(),
        waypoint: waypoint.as_ref(),
    };
    crate::run_report::write_run(scene, &start_model, &a.out, &results, &facts)
}

/// Refuses a vsil run whose worlds, learners, kept frames and fits would not fit in memory.
fn vsil_memory_check(scene: &Scene, m: &Model, cfg: &crate::sil::SilConfig) -> Result<(), String> {
    let slots = cfg.learners * cfg.per_round;
    // `distill` keeps every kept goal episode's frames (up to `keep_per_cell` per cell, t_max
    // + 1 frames each) and its PCA fit holds up to `distill_pca_images` f64 images; every slot
    // records its episode's frames.
    let px = scene.camera.pixels() as u64;
    let (frames, fits) = if cfg.components.distill {
        let episode = (scene.episodes.t_max as u64 + 1) * px;
        let kept = (cfg.keep_per_cell * cfg.cells() + cfg.per_round) as u64 * episode;
        (kept, rayon::current_num_threads() as u64 * crate::sil::distill_pca_images(scene) as u64 * px * 8)
    } else {
        (0, 0)
    };
    let per_learner = 16 * (m.policy.net.w1.len() + m.policy.net.w2.len()) as u64 + 8 * 1024 * 1024 + frames;
    crate::limits::check(
        &format!("{} learners × {} episodes per round", cfg.learners, cfg.per_round),
        crate::limits::world_bytes(scene, slots, true) + cfg.learners as u64 * per_learner + fits,
        "use fewer --learners or a smaller --per-round",
    )?;
    Ok(())
}

/// The vsil progress bar's message: view-based goals of the last 10 rounds and episodes kept.
fn vsil_progress_message(r: &crate::sil::SilRun) -> String {
    let e = r.config.per_round;
    let (mut goals, mut eps, mut kept) = (0, 0, 0);
    for l in &r.learners {
        let tail = &l.log[l.log.len().saturating_sub(10 * e)..];
        goals += tail.iter().filter(|x| x.end == EpisodeEnd::Goal).count();
        eps += tail.len();
        kept += l.kept_episodes();
    }
    format!("{} learners × {e} episodes; view-based goals {goals}/{eps} of the last 10 rounds; {kept} goal episodes kept", r.learners.len())
}

/// The vsil run's configuration from the scene and the command line (this shard's learners).
fn vsil_config(a: &RlArgs, range: &std::ops::Range<usize>, scene: &Scene) -> Result<crate::sil::SilConfig, String> {
    let base = crate::app::scene_start(scene);
    let rl = scene.demo.rl_start.unwrap_or([base.x + 0.03, base.y]);
    let [x, y] = a.start.unwrap_or(rl);
    let start = CubeStart { x, y, yaw: base.yaw };
    check_start_clear(scene, start, "--start")?;
    // Learner k of the whole run uses seed + k: this shard's first is k = range.start.
    let mut cfg = crate::sil::SilConfig::for_scene(scene, start, range.len(), a.seed + range.start as u64);
    cfg.episodes = a.episodes.unwrap_or(scene.episodes.n_max);
    cfg.components = a.components.unwrap_or_else(|| crate::sil::Components::for_scene(scene));
    // The check starts of `select` come from the run's seed, not the shard's first learner's:
    // a learner is checked on the same starts in a shard as in the whole run.
    cfg.check_starts = crate::sil::check_starts(scene, start, &cfg.region, a.seed);
    cfg.per_round = a.per_round.max(1);
    if let Some(c) = a.demo_share {
        if !(0.0..=10.0).contains(&c) {
            return Err(format!("--demo-share {c}: must be 0 to 10"));
        }
        cfg.demo_share = c;
    }
    cfg.schedule = a.schedule;
    Ok(cfg)
}

/// The policy vsil starts from: the SL model, with the views put into its PCA (`views`, saved
/// as `out/sl-views.model`) and the hand-masked goal check (`handmask`); and the seconds the
/// views took (not in T).
fn vsil_start_model(scene: &Scene, m: &Model, demos: &[Demo], cfg: &crate::sil::SilConfig, out: &Path) -> Result<(Model, f64), String> {
    use crate::sil::refit_on_views;
    let t0 = std::time::Instant::now();
    let start_model = if cfg.components.views {
        let spin = ProgressBar::new_spinner();
        let vm = refit_on_views(scene, m, demos, &cfg.region, crate::sil::VIEW_EPISODES, crate::sil::VIEW_STRIDE, cfg.views, |msg| {
            spin.set_message(msg.to_string());
            spin.tick();
        })?;
        spin.finish_and_clear();
        let p = out.join("sl-views.model");
        vm.save(&p).map_err(|e| e.to_string())?;
        println!(
            "views ({}): {} noisy SL episodes' frames; PCA of {} → {} components; {}",
            cfg.views.name(),
            crate::sil::VIEW_EPISODES,
            m.pca.n_pc,
            vm.pca.n_pc,
            match cfg.views {
                crate::sil::ViewsMode::Extend => format!("zero weights on the new ones, SL unchanged: {}", p.display()),
                crate::sil::ViewsMode::Refit => format!("SL retrained in the new basis: {}", p.display()),
            }
        );
        vm
    } else {
        m.clone()
    };
    let views_s = t0.elapsed().as_secs_f64();
    let mut start_model = start_model;
    if cfg.components.handmask {
        let d = demos.first().ok_or("--components handmask: the goal check needs the model's demonstration (--demos)")?;
        let h = crate::calibrate::hand_masked_spec(scene, d);
        println!(
            "handmask: the goal counts when the view apart from the hand (its silhouette from its DOFs) scores ≥ {:.6} (the cube a tolerance off) and the hand hides ≤ {:.0} % of the goal's cube",
            h.r_goal,
            100.0 * vt_learning::masked::MAX_HIDDEN
        );
        start_model.hand_masked = Some(h);
    }
    Ok((start_model, views_s))
}

/// The run report's notes on vsil's settings.
fn vsil_notes(cfg: &crate::sil::SilConfig, pca_images: usize, views_s: f64, waypoint: Option<&vt_learning::Waypoint>) -> String {
    let g = cfg.region;
    format!(
        "View-based self-imitation (`--algo vsil`, components {}): {} episodes per learner per round, slot 0 from the RL start and the others from the region x {:.3}..{:.3} m × {:?} {:.3}..{:.3} in {}×{} cells (frontier-weighted by each learner's own view-based goal rate, {:?} prior); the newest {} goal episodes per cell kept as teaching signals, {} of their rows and {} BPM epochs per retraining. {}{}{}{}",
        cfg.components.name(),
        cfg.per_round,
        g.x.0,
        g.x.1,
        g.axis,
        g.s.0,
        g.s.1,
        g.x.2,
        g.s.2,
        cfg.prior,
        cfg.keep_per_cell,
        cfg.sil_rows,
        cfg.epochs,
        if cfg.components.views {
            format!(
                "Views ({}): the frames of {} noisy SL episodes put into the PCA before RL ({views_s:.1} s, not in T); {}.",
                cfg.views.name(),
                crate::sil::VIEW_EPISODES,
                match cfg.views {
                    crate::sil::ViewsMode::Extend =>
                        "the demonstration's basis extended by components of their residuals, zero weights on them (the SL policy unchanged)",
                    crate::sil::ViewsMode::Refit => "a new basis fitted on demonstration and views, SL retrained in it (`sl-views.model`)",
                }
            )
        } else {
            String::new()
        },
        match waypoint {
            Some(w) => format!(
                " Waypoint: an episode ends at the view-based goal only after a view with the hand lifted (z ≥ {:.3} m, α ≥ {:.2}) came within D_I {:.4} of the demonstrations' carrying views; the final checks use the same.",
                w.min_z, w.min_alpha, w.max_distance
            ),
            None => String::new(),
        },
        if cfg.components.select { select_note(cfg) } else { String::new() },
        if cfg.components.distill {
            format!(
                " Distill: after the last round{} each learner's PCA basis and network were fitted {}, as `train` fits several demonstrations, on the demonstrations{} and every goal episode it kept (what the camera showed, the hand's DOFs and the keys pressed; at most {} images for the basis, the hand's DOFs in the network's input, {} epochs of {}); that network is the learner's result{}.",
                if cfg.components.iterate {
                    format!(
                        " (and, `iterate`, every {} episodes per learner during the run — {} — with {} epochs of {}{}, the fitted network acting from then on in its own basis, not retrained between fits)",
                        cfg.refit_interval(),
                        match cfg.refits() {
                            r if r.is_empty() => format!("none in a run of {} episodes", cfg.episodes),
                            r => format!("after episodes {}", r.iter().map(|e| e.to_string()).collect::<Vec<_>>().join(", ")),
                        },
                        cfg.refit_epochs,
                        fit_name(cfg.fit),
                        if cfg.refit_warm {
                            " starting from the acting network carried into the new basis where it can be carried (`vsil_refit_warm`)"
                        } else {
                            ""
                        }
                    )
                } else {
                    String::new()
                },
                if cfg.components.iterate && cfg.final_warm {
                    "anew from the acting network carried into the new basis where it can be carried (`vsil_final_warm`)"
                } else {
                    "afresh"
                },
                if cfg.demo_share > 0.0 {
                    format!(" (their rows repeated to make {} of the kept episodes' rows, at least once)", cfg.demo_share)
                } else {
                    String::new()
                },
                pca_images,
                if cfg.components.iterate && cfg.final_warm { cfg.refit_epochs } else { cfg.fit_epochs },
                fit_name(cfg.fit),
                format!(
                    "{}{}",
                    if cfg.components.ensemble {
                        format!(
                            ": the mean of {} networks fitted in that basis from different seeds (`ensemble`: their hidden units side by side, their outputs averaged)",
                            crate::sil::DISTILL_MEMBERS
                        )
                    } else {
                        String::new()
                    },
                    if cfg.components.select { ", whatever the checks preferred" } else { "" }
                )
            )
        } else {
            String::new()
        }
    )
}

/// The report's sentence on [`crate::sil::Components::select`]: how the check ran.
/// The optimiser of a supervised fit, as the report names it.
fn fit_name(fit: vt_policy::FitMethod) -> &'static str {
    match fit {
        vt_policy::FitMethod::Bpm => "BPM",
        vt_policy::FitMethod::Adam => "minibatch Adam",
    }
}

fn select_note(c: &crate::sil::SilConfig) -> String {
    format!(
        " Select: before RL and every {} rounds each learner's noise-free actor played {} check starts (the RL start, the demonstration's start, {} drawn uniformly over the region, not the grid's points); the weights with the most view-based goals (ties: higher mean return) are its result (check time is in T; `rl` prints each learner's checks).",
        c.check_every,
        c.check_starts.len(),
        c.check_starts.len().saturating_sub(2),
    )
}

/// Which weights each learner of a `select` run kept, and every check's view-based goals.
fn select_lines(run: &crate::sil::SilRun, first: usize) -> Vec<String> {
    let n = run.config.check_starts.len();
    run.learners
        .iter()
        .enumerate()
        .map(|(k, l)| match &l.best {
            Some(_) if let Some(d) = &l.distilled => format!(
                "select: learner {}'s checks {} (its result is the distilled network{}, not the best checked weights)",
                first + k,
                l.checks.iter().map(|s| s.goals.to_string()).collect::<Vec<_>>().join("→"),
                if d.members > 1 { format!(", the mean of {} fits", d.members) } else { String::new() }
            ),
            Some((_, b)) => format!(
                "select: learner {} kept the weights after episode {} ({}/{n} view-based goals, mean return {:.2}); checks {}",
                first + k,
                b.episode,
                b.goals,
                b.mean_return,
                l.checks.iter().map(|s| s.goals.to_string()).collect::<Vec<_>>().join("→")
            ),
            None => format!("select: learner {} was never checked", first + k),
        })
        .collect()
}

/// Loads a model and the scene it runs in (the given one, checked, or its own).
pub fn model_and_scene(model: &Path, scene: Option<&Path>) -> Result<(Model, Scene), String> {
    let m = Model::load(model).map_err(|e| e.to_string())?;
    let s = match scene {
        Some(p) => {
            let s = Scene::load(p).map_err(|e| e.to_string())?;
            m.check_matches(&s, model).map_err(|e| e.to_string())?;
            s
        }
        None => m.scene(model).map_err(|e| e.to_string())?,
    };
    Ok((m, s))
}

/// `viewteach eval`: returns the success counts of the model (and of the compared one).
pub fn eval_cmd(
    model: &Path,
    scene: Option<&Path>,
    grid: Option<&str>,
    compare: Option<&Path>,
    rl_start: Option<[f32; 2]>,
    shard: Option<crate::shard::Shard>,
    out: &Path,
) -> Result<Vec<usize>, String> {
    use crate::eval::{Grid, evaluate, success_map, write_csv};
    let (m, scene) = model_and_scene(model, scene)?;
    println!("{}", limits_line(&scene, &m).trim_start());
    let g = match grid {
        Some(s) => Grid::parse(s, scene.demo.second_axis())?,
        None => Grid::default_for(&scene),
    };
    let starts = g.starts(&scene);
    let overlapping = starts.iter().filter(|s| vt_physics::world::start_overlaps_hand(&scene.physics, **s).is_some()).count();
    if overlapping > 0 {
        eprintln!(
            "note: {overlapping} of {} grid starts put the cube inside the hand at its initial pose; rapier separates them on the first step, so those cells show a scene no demonstrator could set up",
            starts.len()
        );
    }
    // One world of up to CHUNK episodes at a time, plus one small report per pose.
    crate::limits::check(
        &format!("evaluating {} poses", starts.len()),
        crate::limits::world_bytes(&scene, starts.len().min(crate::eval::CHUNK), false) + 256 * starts.len() as u64 * 2,
        "use a coarser --grid",
    )?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    if let Some(s) = shard {
        return eval_shard_cmd(&scene, &m, compare, &g, rl_start, s, out);
    }
    let t0 = std::time::Instant::now();
    let interrupted = |done: usize| {
        format!(
            "interrupted after {done} of {} poses: nothing written to {} (earlier files are untouched); run again",
            starts.len(),
            out.display()
        )
    };
    let a = evaluate(&scene, &m, &starts, "model");
    if a.len() < starts.len() {
        return Err(interrupted(a.len()));
    }
    let mut poses = starts.len();
    write_csv(&out.join("eval.csv"), &starts, &a)?;
    let mut panels: Vec<(String, Vec<crate::learn::EpisodeReport>)> =
        vec![(if compare.is_some() { "before RL".into() } else { m.stage.clone() }, a)];
    if let Some(c) = compare {
        let (m2, _) = model_and_scene(c, Some(&scene.path)).or_else(|_| model_and_scene(c, None))?;
        let b = evaluate(&scene, &m2, &starts, "compare");
        if b.len() < starts.len() {
            return Err(interrupted(b.len()));
        }
        write_csv(&out.join("eval-compare.csv"), &starts, &b)?;
        poses += starts.len();
        panels.push(("after RL".into(), b));
    }
    let secs = t0.elapsed().as_secs_f64();
    let (marks, note) = map_marks(&scene, &g, rl_start);
    let cells: Vec<Vec<crate::eval::Cell>> = panels.iter().map(|(_, r)| crate::eval::cells(r)).collect();
    let refs: Vec<(&str, &[crate::eval::Cell])> = panels.iter().zip(&cells).map(|((t, _), c)| (t.as_str(), c.as_slice())).collect();
    let counts = success_map(&out.join("success-map.png"), &g, &refs, &marks, &note)?;
    for ((t, r), c) in panels.iter().zip(&counts) {
        let goal = r.iter().filter(|e| e.reached_goal()).count();
        println!("{t}: {c}/{} poses succeed by the true state, {goal} reach the view-based goal", r.len());
    }
    println!(
        "{poses} poses in {secs:.1} s ({:.1} poses/s, {} thread(s)); wrote {}",
        poses as f64 / secs,
        rayon::current_num_threads(),
        out.join("success-map.png").display()
    );
    Ok(counts)
}

/// `viewteach eval --shard I/N`: the shard's poses of the model (and of `--compare`'s) into
/// its part file ([`crate::shard::eval_shard`]); returns the shard's success counts.
fn eval_shard_cmd(
    scene: &Scene,
    m: &Model,
    compare: Option<&Path>,
    g: &crate::eval::Grid,
    rl_start: Option<[f32; 2]>,
    shard: crate::shard::Shard,
    out: &Path,
) -> Result<Vec<usize>, String> {
    let t0 = std::time::Instant::now();
    let m2 = match compare {
        Some(c) => Some(model_and_scene(c, Some(&scene.path)).or_else(|_| model_and_scene(c, None))?.0),
        None => None,
    };
    let mut models = vec![(if m2.is_some() { "before RL" } else { m.stage.as_str() }, m, "eval.csv")];
    if let Some(m2) = &m2 {
        models.push(("after RL", m2, "eval-compare.csv"));
    }
    let (path, reports) = crate::shard::eval_shard(scene, g, &models, rl_start, shard, out)?;
    let counts: Vec<usize> = reports.iter().map(|r| r.iter().filter(|e| e.success).count()).collect();
    let poses: usize = reports.iter().map(Vec::len).sum();
    println!(
        "shard {shard}: {poses} poses in {:.1} s ({} thread(s)), {} succeed by the true state; wrote {} (merge the shards with `viewteach merge`)",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        counts.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(" and "),
        path.display()
    );
    Ok(counts)
}

/// The rings (demonstration start, and the RL start when given) and the goal note of a success
/// map, as `viewteach eval` draws them.
pub fn map_marks(scene: &Scene, g: &crate::eval::Grid, rl_start: Option<[f32; 2]>) -> (Vec<(f32, f32, &'static str, [u8; 3])>, String) {
    let base = crate::app::scene_start(scene);
    let second = |s: CubeStart| if g.axis == crate::scene::SecondAxis::Y { s.y } else { s.yaw };
    let mut marks = vec![(base.x, second(base), "demonstration start", [30u8, 60, 220])];
    if let Some([x, y]) = rl_start {
        let s = CubeStart { x, y, yaw: base.yaw };
        marks.push((s.x, second(s), "RL start", [150, 40, 170]));
    }
    let note = format!(
        "goal: cube centre at ({:.1}, {:.1}) cm, tolerance {:.1} cm",
        scene.goal.position[0] * 100.0,
        scene.goal.position[1] * 100.0,
        scene.goal.tolerance * 100.0
    );
    (marks, note)
}

/// One model over a grid, as `viewteach eval` without `--compare` runs it: the reports by start
/// (row-major, x fastest) and, when `out` is given, `out/eval.csv` and `out/success-map.png`.
/// For callers that want the outcomes as data (the Python package).
pub fn eval_grid(
    m: &Model,
    scene: &Scene,
    g: &crate::eval::Grid,
    rl_start: Option<[f32; 2]>,
    out: Option<&Path>,
) -> Result<(Vec<CubeStart>, Vec<EpisodeReport>), String> {
    let starts = g.starts(scene);
    crate::limits::check(
        &format!("evaluating {} poses", starts.len()),
        crate::limits::world_bytes(scene, starts.len().min(crate::eval::CHUNK), false) + 256 * starts.len() as u64,
        "use a coarser grid",
    )?;
    let r = crate::eval::evaluate(scene, m, &starts, "model");
    if r.len() < starts.len() {
        return Err(format!("interrupted after {} of {} poses: nothing written", r.len(), starts.len()));
    }
    if let Some(out) = out {
        std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        crate::eval::write_csv(&out.join("eval.csv"), &starts, &r)?;
        let (marks, note) = map_marks(scene, g, rl_start);
        crate::eval::success_map(&out.join("success-map.png"), g, &[(m.stage.as_str(), &crate::eval::cells(&r))], &marks, &note)?;
    }
    Ok((starts, r))
}
