//! The supervised-learning commands: `train`, `inspect`, `play`, `calibrate`.

use std::io::Write;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use vt_physics::CubeStart;

use crate::demo::Demo;
use crate::learn::{EpisodeReport, demo_rewards, play, train_supervised};
use crate::model::{Model, bytes_hash};
use crate::plot::{Series, image_grid, line_plot, save_rgb};
use crate::scene::Scene;

/// Loads demos and checks each against the scene.
pub fn load_demos(scene: &Scene, paths: &[PathBuf]) -> Result<Vec<(String, Demo, String)>, String> {
    let mut v = Vec::new();
    for p in paths {
        let bytes = std::fs::read(p).map_err(|e| format!("{}: cannot read: {e}", p.display()))?;
        let d = Demo::from_bytes(&bytes).map_err(|m| format!("{}: {m}", p.display()))?;
        d.check_matches(scene, p).map_err(|e| e.to_string())?;
        v.push((p.display().to_string(), d, bytes_hash(&bytes)));
    }
    Ok(v)
}

/// `viewteach train`.
pub fn train(scene: &Scene, demos: &[PathBuf], out: &Path, seed: u64) -> Result<Model, String> {
    let demos = load_demos(scene, demos)?;
    let epochs = scene.learning.sl_epochs;
    let bar = ProgressBar::new(epochs as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "training {bar:40} {pos}/{len} epochs, loss {msg} ({elapsed})",
        )
        .unwrap(),
    );
    let t0 = std::time::Instant::now();
    let trained = train_supervised(scene, &demos, seed, |e, loss| {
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
    let pts: Vec<(f32, f32)> = m
        .loss_curve
        .iter()
        .enumerate()
        .map(|(i, l)| (i as f32 + 1.0, *l))
        .collect();
    let img = line_plot(
        &[Series {
            label: "mean squared error".into(),
            points: pts,
            color: [30, 90, 200],
            width: 2,
        }],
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
    println!(
        "wrote {}, {}, {}",
        eig.display(),
        rec.display(),
        loss.display()
    );
    Ok(m)
}

/// The first 16 principal components as a grid (eigen-images).
pub fn write_eigen_grid(m: &Model, path: &Path) -> Result<(), String> {
    let n = m.pca.n_pc.min(16);
    let mut imgs = vec![
        m.pca
            .mean
            .iter()
            .map(|v| (v * 255.0).round() as u8)
            .collect::<Vec<u8>>(),
    ];
    let mut caps = vec!["mean I_avg".to_string()];
    let total: f32 = m.pca.eigenvalues.iter().sum();
    for i in 0..n {
        imgs.push(m.pca.component_image(i));
        caps.push(format!(
            "u{} {:.1}%",
            i + 1,
            100.0 * m.pca.eigenvalues[i] / total
        ));
    }
    let img = image_grid(
        &imgs,
        m.width,
        m.height,
        &caps,
        6,
        "PCA: mean image and first principal components (eq. 1)",
    );
    save_rgb(path, &img)
}

/// Original vs reconstructed frames of a demo, with the mean absolute error of each.
pub fn write_reconstructions(m: &Model, d: &Demo, path: &Path) -> Result<(), String> {
    let mut imgs = Vec::new();
    let mut caps = Vec::new();
    let mut px = vec![0f32; m.pca.n_pixel];
    let mut w = vec![0f32; m.pca.n_pc];
    let mut out = vec![0u8; m.pca.n_pixel];
    for t in crate::io::even_indices(d.len(), 4) {
        vt_pca::normalise_pixels(d.frame(t), &mut px);
        m.pca.project(&px, 1, &mut w, false);
        m.pca.reconstruct(&w, m.pca.n_pc, &mut out);
        let mae: f32 = d
            .frame(t)
            .iter()
            .zip(&out)
            .map(|(a, b)| (*a as f32 - *b as f32).abs())
            .sum::<f32>()
            / out.len() as f32
            / 255.0;
        imgs.push(d.frame(t).to_vec());
        caps.push(format!("frame {t}"));
        imgs.push(out.clone());
        caps.push(format!("recon. MAE {mae:.4}"));
    }
    let img = image_grid(
        &imgs,
        m.width,
        m.height,
        &caps,
        4,
        "original vs reconstruction from N_PC factor scores",
    );
    save_rgb(path, &img)
}

/// `viewteach inspect`.
pub fn inspect(path: &Path) -> Result<(), String> {
    let m = Model::load(path).map_err(|e| e.to_string())?;
    let total: f32 = m.pca.eigenvalues.iter().sum();
    let top: f32 = m.pca.eigenvalues.iter().take(10).sum();
    println!(
        "{}: model of scene `{}` ({}), stage {}",
        path.display(),
        m.scene_name,
        crate::demo::text_hash(&m.scene_text),
        m.stage
    );
    println!(
        "  PCA: {} pixels ({}×{}), N_PC {} (first 10 explain {:.1}% of the variance)",
        m.pca.n_pixel,
        m.width,
        m.height,
        m.pca.n_pc,
        100.0 * top / total
    );
    println!(
        "  network: {} inputs → {} tanh → {} linear outputs (actions [{}] + V)",
        m.policy.net.n_in,
        m.policy.net.n_hidden,
        m.policy.net.n_out,
        m.policy
            .active
            .iter()
            .map(|d| d.name())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "  scaling: scores × {:.4}, actions in units of increments {:?}, values ÷ {}",
        m.policy.score_scale, m.policy.increment, m.policy.value_scale
    );
    println!(
        "  goal: x_G = {:?}; seed {}; {} training epochs, final loss {:.5}",
        m.hand_goal,
        m.seed,
        m.loss_curve.len(),
        m.loss_curve.last().copied().unwrap_or(f32::NAN)
    );
    for (p, h) in &m.demos {
        println!("  demo {p} ({h})");
    }
    Ok(())
}

/// One line per episode for `play`.
pub fn report_line(start: CubeStart, r: &EpisodeReport) -> String {
    format!(
        "cube start ({:+.3}, {:+.3}): view-based goal {} ({}), true success {}, {} steps, cumulative reward {:.3}, final cube-to-goal {:.4} m",
        start.x,
        start.y,
        if r.reached_goal() {
            "REACHED"
        } else {
            "not reached"
        },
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
    gif: Option<&Path>,
    strip: Option<&Path>,
    csv: Option<&Path>,
) -> Result<bool, String> {
    let m = Model::load(model_path).map_err(|e| e.to_string())?;
    let scene = match scene {
        Some(p) => {
            let s = Scene::load(p).map_err(|e| e.to_string())?;
            m.check_matches(&s, model_path).map_err(|e| e.to_string())?;
            s
        }
        None => m.scene(model_path).map_err(|e| e.to_string())?,
    };
    let mut start = crate::app::scene_start(&scene);
    if let Some([x, y]) = cube {
        start = CubeStart {
            x,
            y,
            yaw: start.yaw,
        };
    }
    let (reports, frames) = play(&scene, &m, &[start]);
    let r = &reports[0];
    println!("{}", report_line(start, r));
    let csv_path = csv
        .map(Path::to_path_buf)
        .unwrap_or_else(|| model_path.with_extension("play.csv"));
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
        crate::io::write_filmstrip(
            s,
            scene.camera.width as usize,
            scene.camera.height as usize,
            &sel,
        )?;
        println!("wrote {}", s.display());
    }
    Ok(r.success)
}

/// r_goal calibrated from a demonstration: the reward (eq. 14) at the first record from which
/// the task's true-state success holds for the rest of the demonstration (pushing: the cube
/// within the goal tolerance; pick-and-place: also resting on the table with the hand open), so
/// the view-based goal condition means "the demonstration's success was reached", lowered by
/// `margin` (a fraction) so that a policy slightly less exact than the demonstration counts.
pub fn calibrated_r_goal(scene: &Scene, d: &Demo, margin: f32) -> f32 {
    let rewards = demo_rewards(scene, d);
    let ok = |t: usize| {
        let c = d.cube_at(t);
        crate::learn::true_success(scene, [c.x, c.y, c.z], d.dof_at(t)).0
    };
    let mut first = d.len() - 1;
    for t in (0..d.len()).rev() {
        if ok(t) {
            first = t;
        } else {
            break;
        }
    }
    rewards[first].0 * (1.0 + margin)
}

/// `viewteach calibrate`: prints r_goal from the demos and, with `write`, stores it in the
/// scene file (atomically, editing only the `r_goal` line).
pub fn calibrate(
    scene_path: &Path,
    demos: &[PathBuf],
    margin: f32,
    write: bool,
) -> Result<f32, String> {
    let scene = Scene::load(scene_path).map_err(|e| e.to_string())?;
    let demos = load_demos(&scene, demos)?;
    let vals: Vec<f32> = demos
        .iter()
        .map(|(_, d, _)| calibrated_r_goal(&scene, d, margin))
        .collect();
    let r = vals.iter().copied().fold(f32::MAX, f32::min);
    println!(
        "r_goal from {} demo(s): {:?} → {r:.5} (Table I had {}; margin {:.0}%)",
        demos.len(),
        vals,
        scene.learning.r_goal,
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
                out.push_str(&format!("r_goal = {r:.5}   # calibrated by `viewteach calibrate` from the demonstration(s) (Table I: see README)\n"));
                done = true;
            } else {
                out.push_str(line);
                out.push('\n');
            }
        }
        if !done {
            return Err(format!(
                "{}: no `r_goal` key in [learning]",
                scene_path.display()
            ));
        }
        Scene::parse(scene_path, &out).map_err(|e| e.to_string())?;
        crate::io::write_atomic(scene_path, out.as_bytes())
            .map_err(|e| format!("{}: {e}", scene_path.display()))?;
        println!("wrote r_goal = {r:.5} into {}", scene_path.display());
    }
    Ok(r)
}
