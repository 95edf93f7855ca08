//! The `viewteach` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use viewteach::app::{build_app, frame, init_threads, scene_start};
use viewteach::bench::{Stage, measure};
use viewteach::scene::{DEFAULT_SCENE, Scene};
use vt_core::N_DOF;
use vt_physics::CubeStart;

#[derive(Parser)]
#[command(name = "viewteach", version, about = "Teach a virtual robot hand by keyboard, then improve it by view-based RL")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Render the camera view of a scene to a PNG.
    Render {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Cube position x,y in metres (default: the scene's).
        #[arg(long, value_parser = parse_floats::<2>, allow_hyphen_values = true)]
        cube: Option<[f32; 2]>,
        /// Hand DOFs x,y,z,theta,alpha in metres and radians (default: the scene's initial).
        #[arg(long, value_parser = parse_floats::<5>, allow_hyphen_values = true)]
        hand: Option<[f32; 5]>,
        /// Output PNG.
        #[arg(long, default_value = "view.png")]
        out: PathBuf,
    },
    /// Validate scene files: print what is wrong, or a one-line summary per file.
    Check {
        /// Scene files.
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
    },
    /// Measure control steps per second: physics only, render only, both.
    Bench {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Batch sizes (episodes in one world), comma separated.
        #[arg(long, default_value = "1,64,256", value_delimiter = ',')]
        episodes: Vec<usize>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Seconds per measurement.
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f32; N], String> {
    let v: Vec<f32> = s.split(',').map(|x| x.trim().parse::<f32>().map_err(|e| format!("`{x}`: {e}"))).collect::<Result<_, _>>()?;
    v.try_into().map_err(|v: Vec<f32>| format!("expected {N} comma-separated numbers, got {}", v.len()))
}

fn load(scene: Option<PathBuf>) -> Result<Scene, String> {
    Scene::load(scene.unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE))).map_err(|e| e.to_string())
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.cmd {
        Cmd::Render { scene, cube, hand, out } => {
            let mut scene = load(scene)?;
            if let Some(h) = hand {
                let hc = &mut scene.physics.hand;
                for i in 0..N_DOF {
                    if !(hc.lower[i]..=hc.upper[i]).contains(&h[i]) {
                        return Err(format!("--hand: {} = {} is outside the scene's limits [{}, {}]", vt_core::Dof::ALL[i].name(), h[i], hc.lower[i], hc.upper[i]));
                    }
                }
                hc.initial = h;
            }
            let mut start = scene_start(&scene);
            if let Some([x, y]) = cube {
                start = CubeStart { x, y, yaw: start.yaw };
            }
            init_threads(None);
            let app = build_app(&scene, &[start]);
            viewteach::io::write_gray_png(&out, scene.camera.width, scene.camera.height, frame(&app, 0))?;
            println!("wrote {} ({}×{}, cube at {:.3},{:.3})", out.display(), scene.camera.width, scene.camera.height, start.x, start.y);
            Ok(())
        }
        Cmd::Check { scenes } => {
            let mut bad = 0;
            for p in scenes {
                match Scene::load(&p) {
                    Ok(s) => println!("ok   {}: {}", p.display(), s.summary()),
                    Err(e) => {
                        bad += 1;
                        println!("FAIL {e}");
                    }
                }
            }
            if bad > 0 { Err(format!("{bad} scene file(s) failed")) } else { Ok(()) }
        }
        Cmd::Bench { scene, episodes, threads, seconds } => {
            let scene = load(scene)?;
            let t = init_threads(threads);
            println!(
                "scene {}: dt {:.5} s × {} substeps = {:.4} s per control step; {} thread(s)",
                scene.meta.name,
                scene.physics.sim.dt,
                scene.physics.sim.substeps,
                scene.physics.control_dt(),
                t
            );
            println!("{:>8} {:>16} {:>16} {:>16}", "batch", "physics", "render", "physics+render");
            for b in episodes {
                if b == 0 {
                    return Err("--episodes: batch sizes must be at least 1".into());
                }
                let r: Vec<f64> = [Stage::Physics, Stage::Render, Stage::PhysicsRender].iter().map(|s| measure(&scene, b, *s, seconds)).collect();
                println!("{:>8} {:>16.0} {:>16.0} {:>16.0}", b, r[0], r[1], r[2]);
            }
            println!("(control steps per second = episodes × ticks / wall second)");
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
