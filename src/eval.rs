//! Batch evaluation of many initial poses (Figs. 9 and 14), the image-distance plot (Fig. 5),
//! and their pictures.

use std::path::Path;

use image::{Rgb, RgbImage};
use indicatif::{ProgressBar, ProgressStyle};
use vt_physics::CubeStart;

use crate::learn::EpisodeReport;
use crate::model::Model;
use crate::plot::{Series, line_plot, save_rgb};
use crate::scene::{Scene, SecondAxis};
use crate::text::{draw_text_rgb, text_width};

pub use vt_run::grid::Grid;

/// Episodes per world while evaluating (bounds memory at any grid size: about 170 kB of
/// physics and 64 kB of image per episode).
pub const CHUNK: usize = 256;

/// Runs the noise-free actor from every start, `CHUNK` episodes per world.
/// Stops between chunks on Ctrl-C / SIGTERM ([`crate::app::stop_requested`]): the result is
/// then shorter than `starts`.
pub fn evaluate(scene: &Scene, model: &Model, starts: &[CubeStart], label: &str) -> Vec<EpisodeReport> {
    evaluate_with(scene, model, starts, label, None)
}

/// [`evaluate`] with a learner's carry waypoint in its goal check ([`crate::learn::play_with`]).
pub fn evaluate_with(
    scene: &Scene,
    model: &Model,
    starts: &[CubeStart],
    label: &str,
    waypoint: Option<&vt_learning::Waypoint>,
) -> Vec<EpisodeReport> {
    let bar = ProgressBar::new(starts.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(&format!("eval {label} {{bar:40}} {{pos}}/{{len}} poses ({{elapsed}}, {{per_sec}})")).unwrap(),
    );
    let mut out = Vec::with_capacity(starts.len());
    for c in starts.chunks(CHUNK) {
        if crate::app::stop_requested() {
            break;
        }
        let (r, _) = crate::learn::play_with(scene, model, c, waypoint);
        out.extend(r.into_iter().map(|mut e| {
            e.rows.clear();
            e
        }));
        bar.inc(c.len() as u64);
    }
    bar.finish_and_clear();
    out
}

/// The header of `eval.csv`.
pub const CSV_HEADER: &str = "x,y,yaw,view_goal_reached,true_success,end,steps,final_distance,return";

/// One pose's line of `eval.csv` (without the newline).
pub fn csv_line(st: &CubeStart, r: &EpisodeReport) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{}",
        st.x,
        st.y,
        st.yaw,
        r.reached_goal(),
        r.success,
        r.status.name(),
        r.steps,
        r.final_distance,
        r.ret
    )
}

/// Writes the evaluation CSV.
pub fn write_csv(path: &Path, starts: &[CubeStart], reports: &[EpisodeReport]) -> Result<(), String> {
    let mut s = format!("{CSV_HEADER}\n");
    for (st, r) in starts.iter().zip(reports) {
        s.push_str(&csv_line(st, r));
        s.push('\n');
    }
    crate::io::write_atomic(path, s.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))
}

/// What a success map shows of one pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cell {
    /// Success by the true state.
    pub success: bool,
    /// The view-based goal was reached.
    pub view_goal: bool,
}

/// The map cells of `reports`.
pub fn cells(reports: &[EpisodeReport]) -> Vec<Cell> {
    reports.iter().map(|r| Cell { success: r.success, view_goal: r.reached_goal() }).collect()
}

/// Draws one success map panel at `ox` in `img`; returns the count of true successes.
fn panel(img: &mut RgbImage, ox: u32, grid: &Grid, reports: &[Cell], title: &str, marks: &[(f32, f32, &str, [u8; 3])]) -> usize {
    let (nx, ns) = (grid.x.2, grid.s.2);
    let cell = (360 / nx.max(ns)).clamp(8, 60) as u32;
    let (l, t) = (ox + 70, 50u32);
    let succ = reports.iter().filter(|r| r.success).count();
    draw_text_rgb(img, (ox + 10) as f32, 10.0, 16.0, &format!("{title}: {succ}/{} succeed", reports.len()), [0, 0, 0]);
    for j in 0..ns {
        for i in 0..nx {
            let r = &reports[j * nx + i];
            let c = if r.success {
                [60, 170, 80]
            } else if r.view_goal {
                [240, 170, 60]
            } else {
                [210, 70, 60]
            };
            let x0 = l + i as u32 * cell;
            let y0 = t + (ns - 1 - j) as u32 * cell;
            for y in y0 + 1..y0 + cell {
                for x in x0 + 1..x0 + cell {
                    img.put_pixel(x, y, Rgb(c));
                }
            }
        }
    }
    let to_px = |v: f32, r: (f32, f32, usize), horiz: bool| -> f32 {
        let n = r.2 as f32;
        let f = if r.2 > 1 { (v - r.0) / (r.1 - r.0) * (n - 1.0) } else { 0.0 };
        if horiz { l as f32 + (f + 0.5) * cell as f32 } else { t as f32 + (n - 1.0 - f + 0.5) * cell as f32 }
    };
    for &(mx, ms, label, color) in marks {
        let (px, py) = (to_px(mx, grid.x, true), to_px(ms, grid.s, false));
        let inside = px >= l as f32 && px <= (l + nx as u32 * cell) as f32 && py >= t as f32 && py <= (t + ns as u32 * cell) as f32;
        if inside {
            for a in 0..64 {
                let th = a as f32 / 64.0 * std::f32::consts::TAU;
                for rr in [cell as f32 * 0.32, cell as f32 * 0.32 + 1.0] {
                    let (x, y) = (px + rr * th.cos(), py + rr * th.sin());
                    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
                        img.put_pixel(x as u32, y as u32, Rgb(color));
                    }
                }
            }
        }
        let _ = label;
    }
    // Axes in cm.
    let unit = |v: f32, axis: SecondAxis, is_x: bool| {
        if is_x || axis == SecondAxis::Y { format!("{:.1}", v * 100.0) } else { format!("{:.2}", v) }
    };
    for i in [0, nx - 1] {
        let v = Grid::at(grid.x, i);
        let s = unit(v, grid.axis, true);
        draw_text_rgb(
            img,
            l as f32 + (i as f32 + 0.5) * cell as f32 - text_width(12.0, &s) / 2.0,
            (t + ns as u32 * cell + 4) as f32,
            12.0,
            &s,
            [40, 40, 40],
        );
    }
    for j in [0, ns - 1] {
        let v = Grid::at(grid.s, j);
        let s = unit(v, grid.axis, false);
        draw_text_rgb(
            img,
            (l - 8) as f32 - text_width(12.0, &s),
            t as f32 + (ns - 1 - j) as f32 * cell as f32 + cell as f32 / 2.0 - 7.0,
            12.0,
            &s,
            [40, 40, 40],
        );
    }
    let xl = "cube start x [cm]";
    draw_text_rgb(
        img,
        l as f32 + (nx as u32 * cell) as f32 / 2.0 - text_width(13.0, xl) / 2.0,
        (t + ns as u32 * cell + 22) as f32,
        13.0,
        xl,
        [40, 40, 40],
    );
    let yl = if grid.axis == SecondAxis::Y { "y [cm]" } else { "yaw [rad]" };
    draw_text_rgb(img, (ox + 6) as f32, (t - 16) as f32, 12.0, yl, [40, 40, 40]);
    succ
}

/// The success map (one or two panels), with a legend. `marks` are (x, second axis, label,
/// colour) rings: demonstration start and RL start.
pub fn success_map(
    path: &Path,
    grid: &Grid,
    panels: &[(&str, &[Cell])],
    marks: &[(f32, f32, &str, [u8; 3])],
    goal_note: &str,
) -> Result<Vec<usize>, String> {
    let (nx, ns) = (grid.x.2, grid.s.2);
    let cell = (360 / nx.max(ns)).clamp(8, 60) as u32;
    let pw = 70 + nx as u32 * cell + 30;
    let h = 50 + ns as u32 * cell + 90;
    // Wide enough for the legend too (a narrow grid once drew it past the right edge).
    let legend = ["true success", "view-based goal only", "failure"].iter().map(|l| 24.0 + text_width(12.0, l)).sum::<f32>()
        + marks.iter().map(|m| 20.0 + text_width(12.0, m.2) + text_width(12.0, "○ ")).sum::<f32>()
        + 20.0;
    let mut img = RgbImage::from_pixel((pw * panels.len() as u32).max(legend.ceil() as u32), h.max(200), Rgb([255, 255, 255]));
    let mut counts = Vec::new();
    for (k, (title, r)) in panels.iter().enumerate() {
        counts.push(panel(&mut img, k as u32 * pw, grid, r, title, marks));
    }
    let ly = (h - 40) as f32;
    let mut x = 10.0;
    for (label, c) in [("true success", [60u8, 170, 80]), ("view-based goal only", [240, 170, 60]), ("failure", [210, 70, 60])] {
        for yy in 0..12 {
            for xx in 0..12 {
                img.put_pixel(x as u32 + xx, ly as u32 + yy, Rgb(c));
            }
        }
        draw_text_rgb(&mut img, x + 16.0, ly - 1.0, 12.0, label, [30, 30, 30]);
        x += 24.0 + text_width(12.0, label);
    }
    for (_, _, label, c) in marks {
        draw_text_rgb(&mut img, x, ly - 1.0, 12.0, &format!("○ {label}"), *c);
        x += 20.0 + text_width(12.0, label);
    }
    draw_text_rgb(&mut img, 10.0, ly + 16.0, 12.0, goal_note, [30, 30, 30]);
    save_rgb(path, &img)?;
    Ok(counts)
}

/// Fig. 5: the cube moved along the straight line from the scene's start to its goal (and the
/// same line shifted 3 cm in y), the hand held at its initial pose; D_I(I, I_G) of each view
/// against the true cube-to-goal distance, where I_G has the cube at the goal. Writes the PNG
/// and a CSV beside it.
pub fn distance_plot(scene: &Scene, out: &Path) -> Result<(), String> {
    let g = scene.goal.position;
    let s0 = crate::app::scene_start(scene);
    let goal_start = CubeStart { x: g[0], y: g[1], yaw: s0.yaw };
    let goal_app = crate::app::build_app(scene, &[goal_start]);
    let goal = crate::app::frame(&goal_app, 0).to_vec();
    let n = 41;
    let mut csv = String::from("path,x,y,true_distance,d_image\n");
    let mut series = Vec::new();
    for (name, dy, color) in [("toward the goal", 0.0f32, [30, 90, 200]), ("same path 3 cm off in y", 0.03, [220, 120, 30])] {
        let starts: Vec<CubeStart> = (0..n)
            .map(|i| {
                let f = i as f32 / (n - 1) as f32;
                CubeStart { x: s0.x + (g[0] - s0.x) * f, y: s0.y + (g[1] - s0.y) * f + dy, yaw: s0.yaw }
            })
            .collect();
        let app = crate::app::build_app(scene, &starts);
        let mut pts = Vec::new();
        for (k, st) in starts.iter().enumerate() {
            let d = ((st.x - g[0]).powi(2) + (st.y - g[1]).powi(2)).sqrt();
            let di = vt_learning::reward::image_distance(crate::app::frame(&app, k), &goal);
            // Labels hold no comma, so the CSV needs no quoting.
            csv.push_str(&format!("{name},{},{},{d},{di}\n", st.x, st.y));
            pts.push((d * 100.0, di));
        }
        series.push(Series { label: name.into(), points: pts, color, width: 2 });
    }
    let img = line_plot(
        &series,
        &format!("Fig. 5: image distance vs. true distance ({})", scene.meta.name),
        "cube-to-goal distance [cm]",
        "D_I(I, I_G)",
        720,
        440,
        false,
    );
    save_rgb(out, &img)?;
    let csv_path = out.with_extension("csv");
    crate::io::write_atomic(&csv_path, csv.as_bytes()).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    println!("wrote {} and {}", out.display(), csv_path.display());
    Ok(())
}
