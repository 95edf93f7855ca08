//! The `viewteach` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use viewteach::app::{build_app, frame, init_threads, scene_start};
use viewteach::bench::Stage;
use viewteach::commands::{parse_count, parse_floats};
use viewteach::demo::Demo;
use viewteach::scene::{DEFAULT_SCENE, Scene};
use viewteach::{commands, teach, window};
use vt_core::N_DOF;
use vt_physics::CubeStart;

#[derive(Parser)]
#[command(name = "viewteach", version = viewteach::VERSION, about = "Teach a virtual robot hand by keyboard, then improve it by view-based RL")]
struct Cli {
    /// Worker threads for every parallel part: the one rayon pool, whose worker 0 is the thread
    /// running the ECS schedule (default: all cores). Results do not depend on it.
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// Write over existing files of another kind and into folders holding other files (never
    /// over an input of the same command).
    #[arg(long, global = true)]
    force: bool,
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
    /// List the scenes built into the binary (usable by name anywhere a scene is asked for);
    /// with --write, write editable copies of them into a folder.
    Scenes {
        /// Folder to write `push.toml`, `pick_place.toml` into (existing files need --force).
        #[arg(long)]
        write: Option<PathBuf>,
    },
    /// Validate scene files: print what is wrong, or a one-line summary per file.
    Check {
        /// Scene files.
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
    },
    /// Record a scripted demonstration (no person): key presses in the person's action space.
    Demo {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        #[command(flatten)]
        start: StartArgs,
        /// Output demo file, or a folder (ending in `/`): the next numbered SCENE-NN.demo in it.
        #[arg(long)]
        out: PathBuf,
        /// `script` (keys pressed as soon as wanted, held steadily) or `human` (the same keys
        /// pressed the way a person does: idle frames at start and end, reaction delays, bursts
        /// and pauses, overshoot and correction; seeded by --seed).
        #[arg(long, value_enum, default_value_t = DemoStyle::Script)]
        style: DemoStyle,
        /// Seed of the human-style demonstrator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Pushing: `forward-first` (straight to the goal's x, then sideways) or
        /// `sideways-first` (to the goal's y, then forward). Default: the scene's `[demo]
        /// push_order`, else forward-first.
        #[arg(long, value_enum)]
        push_order: Option<PushOrderArg>,
    },
    /// Summarize a demo file; optionally write an animated GIF and a filmstrip PNG.
    Show {
        /// Demo file.
        demo: PathBuf,
        /// Animated GIF of every record.
        #[arg(long)]
        gif: Option<PathBuf>,
        /// Filmstrip PNG of evenly spaced records.
        #[arg(long)]
        strip: Option<PathBuf>,
        /// Frames in the filmstrip.
        #[arg(long, default_value_t = 6, value_parser = parse_count)]
        frames: usize,
    },
    /// Re-run a demo's actions from its initial state; report whether it reproduces bit for bit.
    Replay {
        /// Demo file.
        demo: PathBuf,
    },
    /// Open the teaching window: drive the hand with the keyboard and record a demonstration.
    Teach {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Cube start x,y in metres (default: the scene's).
        #[arg(long, value_parser = parse_floats::<2>, allow_hyphen_values = true)]
        cube: Option<[f32; 2]>,
        /// Output demo file (written when you press Enter), or a folder (ending in `/`): the next
        /// numbered SCENE-NN.demo in it, never overwriting one.
        #[arg(long)]
        out: PathBuf,
        /// Window scale factor (1-4).
        #[arg(long, default_value_t = 2, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=4))]
        scale: usize,
    },
    /// Supervised learning from demonstrations: PCA, critic targets (eqs. 2–3), BPM training.
    Train {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Demonstration files, or folders (every *.demo file in them, sorted by name).
        #[arg(long, num_args = 1.., required = true)]
        demos: Vec<PathBuf>,
        /// Output model file.
        #[arg(long)]
        out: PathBuf,
        /// Seed of the weight initialisation and shuffles.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Print a summary of a model file.
    Inspect {
        /// Model file.
        model: PathBuf,
    },
    /// Play a model back without exploration noise and report how the episode ended.
    Play {
        /// Model file.
        model: PathBuf,
        /// Scene file (default: the one embedded in the model).
        scene: Option<PathBuf>,
        #[command(flatten)]
        start: StartArgs,
        /// Animated GIF of the episode.
        #[arg(long)]
        gif: Option<PathBuf>,
        /// Filmstrip PNG of the episode.
        #[arg(long)]
        strip: Option<PathBuf>,
        /// Per-step CSV (default: MODEL with extension .play.csv).
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Calibrate r_goal for our renderer from demonstrations (optionally write it into the scene).
    Calibrate {
        /// Scene file.
        scene: PathBuf,
        /// Demonstration files.
        #[arg(long, num_args = 1.., required = true)]
        demos: Vec<PathBuf>,
        /// How r_goal is derived: `tolerance` (the cube moved by the goal tolerance in its least
        /// visible direction, hand at x_G) or `first-success` (the demo's reward where its
        /// true-state success begins).
        /// (default: the scene's `[learning] r_goal_method`, by task: pushing tolerance,
        /// pick-and-place first-success).
        #[arg(long, value_enum)]
        method: Option<commands::CalibrateMethod>,
        /// Fraction by which the threshold is lowered (negative: stricter, between it and 0;
        /// default: the scene's `r_goal_margin`, by method: tolerance 0, first-success −0.6).
        #[arg(long, allow_hyphen_values = true, value_parser = parse_margin)]
        margin: Option<f32>,
        /// Write the value into the scene file.
        #[arg(long)]
        write: bool,
    },
    /// View-based actor-critic RL (eqs. 4–16) with K independent learners in one world.
    Rl(commands::RlArgs),
    /// Evaluate a model from every cube start of a grid, all in parallel; CSV and success map.
    Eval {
        /// Model file.
        model: PathBuf,
        /// Scene file (default: the model's).
        scene: Option<PathBuf>,
        /// X0:X1:NX,S0:S1:NS in metres (S: y, or yaw in rad for scenes whose hand cannot move in y).
        #[arg(long, allow_hyphen_values = true)]
        grid: Option<String>,
        /// A second model to show beside the first (before RL / after RL).
        #[arg(long)]
        compare: Option<PathBuf>,
        /// Mark this RL start x,y on the map.
        #[arg(long, value_parser = parse_floats::<2>, allow_hyphen_values = true)]
        rl_start: Option<[f32; 2]>,
        /// Evaluate only shard I of N (0-based: the poses i ≡ I mod N) and write its part file
        /// eval-part-I-of-N.json; combine the parts with `viewteach merge`.
        #[arg(long, value_parser = viewteach::shard::Shard::parse)]
        shard: Option<viewteach::shard::Shard>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Combine the parts of a sharded `eval` or `rl` into what one process would have written:
    /// eval.csv and success-map.png, or the learners and the run's summary, curve and timing.
    Merge {
        /// Folders holding eval part files (or the part files), or the folders of RL shards.
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Fig. 5: image distance against true cube-to-goal distance, with the CSV beside it.
    DistancePlot {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Output PNG.
        #[arg(long, default_value = "fig5.png")]
        out: PathBuf,
    },
    /// Run the paper end to end on the bundled scenes and write report/README.md.
    Reproduce {
        /// push, pick-place or all.
        #[arg(long, value_enum, default_value_t = TaskArg::All)]
        task: TaskArg,
        /// Fewer learners and episodes and a coarser grid (minutes instead of an hour).
        #[arg(long)]
        quick: bool,
        /// Learners (default: 16, quick: 4).
        #[arg(long, value_parser = parse_count)]
        learners: Option<usize>,
        /// Episodes per learner (default: Table I's N_max, quick: 160).
        #[arg(long, value_parser = parse_count)]
        episodes: Option<usize>,
        /// Run seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// RL algorithm: `vsil` (the engine's learner, default), `paper` (eqs. 4–16 as
        /// printed), or `both` side by side with the same seeds and budget.
        #[arg(long, value_enum, default_value_t = AlgosArg::Vsil)]
        algo: AlgosArg,
        /// Report folder.
        #[arg(long, default_value = "report")]
        out: PathBuf,
    },
    /// Ablation of the RL learner: the paper's algorithm, each change of `--algo vsil` alone,
    /// and all of them, same SL model, seeds and budget; every learner scored on the scene's
    /// evaluation grid → DIR/ablation.md.
    Ablate {
        /// Scene file.
        #[arg(default_value = "scenes/push.toml")]
        scene: PathBuf,
        /// Learners per variant.
        #[arg(long, default_value_t = 4)]
        learners: usize,
        /// Episodes per learner (default: Table I's N_max).
        #[arg(long)]
        episodes: Option<usize>,
        /// Run seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Physics soak: thousands of episodes of random actions; counts non-finite states,
    /// exploding velocities and tunnelling (the cube below the table). Exit 1 if any.
    Soak(SoakArgs),
    /// Measure control steps per second: physics only, render only, both.
    Bench {
        /// Scene file (default: the bundled pushing scene).
        scene: Option<PathBuf>,
        /// Batch sizes (episodes in one world), comma separated.
        #[arg(long, default_value = "1,8,64,256", value_delimiter = ',', value_parser = parse_count)]
        episodes: Vec<usize>,
        /// Seconds per measurement (above 0, at most 3600).
        #[arg(long, default_value_t = 2.0, value_parser = parse_seconds)]
        seconds: f64,
        /// Stages to time (default: all): physics, render, physics-render, pca, pca-f32, actor,
        /// full. Others print as "NaN".
        #[arg(long, value_delimiter = ',')]
        stages: Option<Vec<String>>,
        /// Hand model to time instead of the scene's `[hand] model`: multibody or kinematic.
        #[arg(long, value_parser = parse_hand_model)]
        hand: Option<vt_physics::HandModel>,
    },
}

/// Where the cube starts (`demo`, `play`): the scene's start unless given.
#[derive(clap::Args)]
struct StartArgs {
    /// Cube start x,y in metres (default: the scene's).
    #[arg(long, value_parser = parse_floats::<2>, allow_hyphen_values = true)]
    cube: Option<[f32; 2]>,
    /// Cube start yaw in radians (default: the scene's).
    #[arg(long, allow_hyphen_values = true)]
    yaw: Option<f32>,
}

/// Physics soak (`viewteach soak`).
#[derive(clap::Args)]
struct SoakArgs {
    /// Scene files (default: both bundled scenes).
    scenes: Vec<PathBuf>,
    /// Episodes per scene.
    #[arg(long, default_value_t = 10_000, value_parser = parse_count)]
    episodes: usize,
    /// Random actions per episode.
    #[arg(long, default_value_t = 60, value_parser = parse_count)]
    steps: usize,
    /// Seed of the per-episode RNGs.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// RL algorithms of `reproduce` (`--algo`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum AlgosArg {
    /// The paper's view-based actor-critic.
    Paper,
    /// View-based self-imitation over a distribution of starts.
    Vsil,
    /// Both, side by side.
    Both,
}

/// Demonstrator of `viewteach demo` (`--style`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum DemoStyle {
    /// The scripted demonstrator.
    Script,
    /// The scripted demonstrator's keys pressed the way a person does.
    Human,
}

/// Pushing demonstrator's order (`demo --push-order`, [`vt_teaching::script::PushOrder`]).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum PushOrderArg {
    /// Straight in +x to the goal's x, then sideways.
    ForwardFirst,
    /// Sideways to the goal's y, then forward.
    SidewaysFirst,
}

impl From<PushOrderArg> for vt_teaching::script::PushOrder {
    fn from(a: PushOrderArg) -> Self {
        match a {
            PushOrderArg::ForwardFirst => vt_teaching::script::PushOrder::ForwardFirst,
            PushOrderArg::SidewaysFirst => vt_teaching::script::PushOrder::SidewaysFirst,
        }
    }
}

/// Who demonstrates in `viewteach demo`: `--style`, `--seed`, `--push-order`.
#[derive(Clone, Copy, Debug)]
struct Demonstrator {
    style: DemoStyle,
    seed: u64,
    push_order: Option<PushOrderArg>,
}

/// Tasks of `reproduce` (`--task`).
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum TaskArg {
    /// Pushing.
    Push,
    /// Pick-and-place.
    PickPlace,
    /// Both.
    All,
}

/// `multibody` or `kinematic`.
fn parse_hand_model(s: &str) -> Result<vt_physics::HandModel, String> {
    vt_physics::HandModel::parse(s.trim()).ok_or_else(|| format!("`{s}`: expected multibody or kinematic"))
}

/// Seconds of a measurement: finite, above 0, at most an hour.
fn parse_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    if v.is_finite() && v > 0.0 && v <= 3600.0 { Ok(v) } else { Err(format!("{v}: must be above 0 and at most 3600 seconds")) }
}

/// A fraction in [-1, 1] (`--margin`).
fn parse_margin(s: &str) -> Result<f32, String> {
    let v: f32 = s.trim().parse().map_err(|e| format!("`{s}`: {e}"))?;
    if (-1.0..=1.0).contains(&v) { Ok(v) } else { Err(format!("{v}: must be a fraction in [-1, 1]")) }
}

/// The scene's cube start, or `cube` = x,y with the scene's yaw.
fn start_at(scene: &Scene, cube: Option<[f32; 2]>) -> CubeStart {
    let s = scene_start(scene);
    cube.map(|[x, y]| CubeStart { x, y, yaw: s.yaw }).unwrap_or(s)
}

fn load(scene: Option<PathBuf>) -> Result<Scene, String> {
    Scene::load(scene.unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE))).map_err(|e| e.to_string())
}

fn run(cli: Cli) -> Result<(), String> {
    let threads = cli.threads;
    if threads == Some(0) {
        return Err("--threads: must be at least 1".into());
    }
    match cli.cmd {
        Cmd::Scenes { write } => guard::scenes(write.as_deref(), cli.force),
        Cmd::Render { scene, cube, hand, out } => render(scene, cube, hand, out, threads),
        Cmd::Check { scenes } => check(scenes),
        Cmd::Demo { scene, start: StartArgs { cube, yaw }, out, style, seed, push_order } => {
            demo(scene, cube, yaw, out, Demonstrator { style, seed, push_order }, threads)
        }
        Cmd::Show { demo, gif, strip, frames } => show(demo, gif, strip, frames),
        Cmd::Replay { demo } => replay(demo, threads),
        Cmd::Teach { scene, cube, out, scale } => {
            let scene = load(scene)?;
            let start = start_at(&scene, cube);
            init_threads(threads);
            let out = guard::unused_name(&commands::demo_out_path(&out, &scene.meta.name)?);
            window::teach(&scene, start, &out, scale)
        }
        Cmd::Train { scene, demos, out, seed } => {
            let scene = load(scene)?;
            init_threads(threads);
            commands::train(&scene, &demos, &out, seed).map(|_| ())
        }
        Cmd::Inspect { model } => commands::inspect(&model),
        Cmd::Play { model, scene, start: StartArgs { cube, yaw }, gif, strip, csv } => {
            init_threads(threads);
            commands::play_cmd(&model, scene.as_deref(), cube, yaw, gif.as_deref(), strip.as_deref(), csv.as_deref()).map(|_| ())
        }
        Cmd::Calibrate { scene, demos, method, margin, write } => commands::calibrate(&scene, &demos, method, margin, write).map(|_| ()),
        Cmd::Rl(args) => rl(args, threads),
        Cmd::Eval { model, scene, grid, compare, rl_start, shard, out } => {
            guard::mark_out_dir(&out, guard::OutDir::Eval)?;
            init_threads(threads);
            commands::eval_cmd(&model, scene.as_deref(), grid.as_deref(), compare.as_deref(), rl_start, shard, &out).map(|_| ())
        }
        Cmd::Merge { parts, out } => {
            let kind = guard::merge_kind(&parts).map_err(|f| f.msg)?;
            guard::mark_out_dir(&out, kind)?;
            println!("{}", viewteach::shard::merge(&parts, &out)?);
            Ok(())
        }
        Cmd::DistancePlot { scene, out } => {
            let scene = load(scene)?;
            init_threads(threads);
            viewteach::eval::distance_plot(&scene, &out)
        }
        Cmd::Ablate { scene, learners, episodes, seed, out } => {
            guard::mark_out_dir(&out, guard::OutDir::Reproduce)?;
            init_threads(threads);
            let size =
                viewteach::reproduce::Size { learners: learners.max(1), episodes, grid: None, algo: viewteach::reproduce::Algos::Both };
            viewteach::reproduce::ablate(&scene, &out, size, seed, &STOP).map(|_| ())
        }
        Cmd::Reproduce { task, quick, learners, episodes, seed, algo, out } => {
            reproduce(task, quick, learners, episodes, seed, algo, out, threads)
        }
        Cmd::Soak(a) => soak(a, threads),
        Cmd::Bench { scene, episodes, seconds, stages: only, hand } => bench(scene, episodes, seconds, only, hand, threads),
    }
}

/// `viewteach rl`.
fn rl(args: commands::RlArgs, threads: Option<usize>) -> Result<(), String> {
    guard::mark_out_dir(&args.out, guard::OutDir::Rl)?;
    init_threads(threads);
    commands::rl_cmd(&args, &STOP).map(|_| ())
}

/// `viewteach reproduce`.
#[allow(clippy::too_many_arguments, reason = "the command's flags as clap parsed them")]
fn reproduce(
    task: TaskArg,
    quick: bool,
    learners: Option<usize>,
    episodes: Option<usize>,
    seed: u64,
    algo: AlgosArg,
    out: PathBuf,
    threads: Option<usize>,
) -> Result<(), String> {
    let algo = match algo {
        AlgosArg::Paper => viewteach::reproduce::Algos::Paper,
        AlgosArg::Vsil => viewteach::reproduce::Algos::Vsil,
        AlgosArg::Both => viewteach::reproduce::Algos::Both,
    };
    guard::mark_out_dir(&out, guard::OutDir::Reproduce)?;
    init_threads(threads);
    let which = match task {
        TaskArg::Push => viewteach::reproduce::Which::Push,
        TaskArg::PickPlace => viewteach::reproduce::Which::PickPlace,
        TaskArg::All => viewteach::reproduce::Which::All,
    };
    let size = if quick {
        viewteach::reproduce::Size { learners: learners.unwrap_or(4), episodes: Some(episodes.unwrap_or(160)), grid: Some(5), algo }
    } else {
        viewteach::reproduce::Size { learners: learners.unwrap_or(16), episodes, grid: None, algo }
    };
    viewteach::reproduce::reproduce(which, quick, size, &out, seed, &STOP).map(|_| ())
}

/// `viewteach render`.
fn render(
    scene: Option<PathBuf>,
    cube: Option<[f32; 2]>,
    hand: Option<[f32; N_DOF]>,
    out: PathBuf,
    threads: Option<usize>,
) -> Result<(), String> {
    let mut scene = load(scene)?;
    if let Some(h) = hand {
        let hc = &mut scene.physics.hand;
        for i in 0..N_DOF {
            if !(hc.lower[i]..=hc.upper[i]).contains(&h[i]) {
                return Err(format!(
                    "--hand: {} = {} is outside the scene's limits [{}, {}]",
                    vt_core::Dof::ALL[i].name(),
                    h[i],
                    hc.lower[i],
                    hc.upper[i]
                ));
            }
        }
        hc.initial = h;
    }
    let start = start_at(&scene, cube);
    init_threads(threads);
    let app = build_app(&scene, &[start]);
    viewteach::io::write_gray_png(&out, scene.camera.width, scene.camera.height, frame(&app, 0))?;
    println!("wrote {} ({}×{}, cube at {:.3},{:.3})", out.display(), scene.camera.width, scene.camera.height, start.x, start.y);
    Ok(())
}

/// `viewteach check`.
fn check(scenes: Vec<PathBuf>) -> Result<(), String> {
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

/// `viewteach demo`.
fn demo(
    scene: Option<PathBuf>,
    cube: Option<[f32; 2]>,
    yaw: Option<f32>,
    out: PathBuf,
    who: Demonstrator,
    threads: Option<usize>,
) -> Result<(), String> {
    let mut scene = load(scene)?;
    if let Some(o) = who.push_order {
        if scene.meta.task != vt_core::Task::Push {
            eprintln!("note: --push-order is for pushing scenes; {} is {:?}, so it is ignored", scene.meta.name, scene.meta.task);
        }
        scene.demo.push_order = o.into();
    }
    let mut start = start_at(&scene, cube);
    if let Some(y) = yaw {
        start.yaw = y;
    }
    commands::check_start_clear(&scene, start, "--cube")?;
    init_threads(threads);
    let t0 = std::time::Instant::now();
    let demo = match who.style {
        DemoStyle::Script => teach::scripted_demos(&scene, &[start]).remove(0),
        DemoStyle::Human => teach::human_demos(&scene, &[start], &[who.seed]).remove(0),
    };
    let secs = t0.elapsed().as_secs_f64();
    let out = commands::demo_out_path(&out, &scene.meta.name)?;
    demo.save(&out).map_err(|e| e.to_string())?;
    let o = teach::demo_outcome(&scene, &demo);
    let order =
        if scene.meta.task == vt_core::Task::Push { format!(" (push order {})", scene.demo.push_order.name()) } else { String::new() };
    println!(
        "wrote {}: {} records{order} in {secs:.2} s, final cube-to-goal distance {:.4} m, max lift {:.4} m: {}",
        out.display(),
        demo.len(),
        o.final_distance,
        o.max_lift,
        if o.success { "success" } else { "FAILED the task's success definition" }
    );
    if o.success { Ok(()) } else { Err("the scripted demonstration did not succeed from this cube start".into()) }
}

/// `viewteach show`.
fn show(demo: PathBuf, gif: Option<PathBuf>, strip: Option<PathBuf>, frames: usize) -> Result<(), String> {
    let d = Demo::load(&demo).map_err(|e| e.to_string())?;
    let scene = d.scene(&demo).map_err(|e| e.to_string())?;
    let o = teach::demo_outcome(&scene, &d);
    let active: Vec<&str> = d.active.iter().map(|a| a.name()).collect();
    println!(
        "{}: scene {}, made by {:?}, {} records ({:.2} s), active DOFs [{}], {}×{} images",
        demo.display(),
        d.scene_name,
        d.maker,
        d.len(),
        d.len() as f32 * d.control_dt,
        active.join(", "),
        d.width,
        d.height
    );
    println!(
        "  cube start ({:.3}, {:.3}), final cube-to-goal distance {:.4} m, max lift {:.4} m, success by the task definition: {}",
        d.cube_start.x, d.cube_start.y, o.final_distance, o.max_lift, o.success
    );
    if let Some(g) = gif {
        let all: Vec<&[u8]> = (0..d.len()).map(|t| d.frame(t)).collect();
        viewteach::io::write_gray_gif(&g, d.width, d.height, &all, (d.control_dt * 1000.0).round() as u32)?;
        println!("  wrote {}", g.display());
    }
    if let Some(s) = strip {
        let idx = viewteach::io::even_indices(d.len(), frames);
        let fr: Vec<&[u8]> = idx.iter().map(|&t| d.frame(t)).collect();
        viewteach::io::write_filmstrip(&s, d.width, d.height, &fr)?;
        println!("  wrote {} (records {:?})", s.display(), idx);
    }
    Ok(())
}

/// `viewteach replay`.
fn replay(demo: PathBuf, threads: Option<usize>) -> Result<(), String> {
    let d = Demo::load(&demo).map_err(|e| e.to_string())?;
    let scene = d.scene(&demo).map_err(|e| e.to_string())?;
    init_threads(threads);
    let r = teach::replay(&scene, &d);
    if r.identical() {
        println!("{}: all {} records reproduced bit for bit (images, hand DOFs, cube poses)", demo.display(), r.records);
        Ok(())
    } else {
        Err(format!(
            "{}: replay differs: first image mismatch at record {:?}, first state mismatch at record {:?}",
            demo.display(),
            r.first_image_mismatch,
            r.first_state_mismatch
        ))
    }
}

/// `viewteach soak`.
fn soak(a: SoakArgs, threads: Option<usize>) -> Result<(), String> {
    let t = init_threads(threads);
    let scenes = if a.scenes.is_empty() {
        viewteach::scene::BUNDLED.iter().map(|b| PathBuf::from(format!("scenes/{}", b.file))).collect()
    } else {
        a.scenes
    };
    let mut bad = 0;
    for p in scenes {
        let scene = Scene::load(&p).map_err(|e| e.to_string())?;
        let bar = indicatif::ProgressBar::new(a.episodes as u64);
        bar.set_style(indicatif::ProgressStyle::with_template("soak {msg} {bar:40} {pos}/{len} episodes ({elapsed}, eta {eta})").unwrap());
        bar.set_message(scene.meta.name.clone());
        let t0 = std::time::Instant::now();
        let r = viewteach::soak::soak(&scene, a.episodes, a.steps, a.seed, viewteach::eval::CHUNK, |e| bar.set_position(e as u64));
        bar.finish_and_clear();
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "{}: {} episodes × {} random actions ({} steps, {:.0} steps/s on {t} thread(s)): {} faults {:?}, {} non-finite states, cube z in [{:.4}, {:.4}] m",
            scene.meta.name,
            r.episodes,
            a.steps,
            r.steps,
            r.steps as f64 / secs,
            r.faults.values().sum::<usize>(),
            r.faults,
            r.non_finite,
            r.min_cube_z,
            r.max_cube_z
        );
        let d = &r.deepest;
        println!(
            "  deepest after any step, mm: cube into table {:.2} (while the hand touches it {:.2}), hand into cube {:.2}, hand into table {:.2}, finger into finger {:.2}",
            d.cube_table * 1e3,
            d.cube_table_pressed * 1e3,
            d.hand_cube * 1e3,
            d.hand_table * 1e3,
            d.finger_finger * 1e3
        );
        if !r.clean() {
            bad += 1;
        }
        if viewteach::app::stop_requested() {
            return Err("interrupted".into());
        }
    }
    if bad > 0 { Err(format!("{bad} scene(s) had physics faults")) } else { Ok(()) }
}

/// `viewteach bench`.
fn bench(
    scene: Option<PathBuf>,
    episodes: Vec<usize>,
    seconds: f64,
    only: Option<Vec<String>>,
    hand: Option<vt_physics::HandModel>,
    threads: Option<usize>,
) -> Result<(), String> {
    let only: Option<Vec<Stage>> = match only {
        None => None,
        Some(v) => Some(
            v.iter()
                .map(|s| {
                    Stage::parse(s).ok_or_else(|| {
                        format!("--stages: unknown stage `{s}` (physics, render, physics-render, pca, pca-f32, actor, full)")
                    })
                })
                .collect::<Result<_, _>>()?,
        ),
    };
    let mut scene = load(scene)?;
    if let Some(h) = hand {
        scene.physics.hand.model = h;
    }
    let t = init_threads(threads);
    viewteach::bench::print_table(&scene, t, &episodes, seconds, only.as_deref())
}

use viewteach::app::STOP;

mod guard;

/// Parses `args` (program name first) and runs every check of [`guard::check`], without doing
/// the work and without writing anything: the entry of the fuzz target
/// `fuzz/fuzz_targets/cli.rs`, which includes this file as a module.
#[allow(dead_code, reason = "called only by the fuzz target, which includes this file as a module")]
pub fn parse_and_check(args: &[String]) -> Result<(), String> {
    guard::QUIET.store(true, std::sync::atomic::Ordering::Relaxed);
    let cli = Cli::try_parse_from(args).map_err(|e| e.to_string())?;
    guard::check(&cli).map_err(|f| f.msg)
}

fn main() -> ExitCode {
    // Ctrl-C / SIGTERM: long commands finish their current unit of work, save, and stop.
    let _ = ctrlc::set_handler(|| STOP.store(true, std::sync::atomic::Ordering::SeqCst));
    // A closed stdout (`viewteach ... | head`) ends the program quietly, as for other Unix tools,
    // instead of panicking in println!.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let msg = info.payload().downcast_ref::<String>().map(String::as_str).unwrap_or("");
        if msg.contains("failed printing to stdout") {
            std::process::exit(141);
        }
        default_hook(info);
    }));
    let cli = Cli::parse();
    // Every argument is checked before any work starts: exit 2 (as for clap's own usage
    // errors) names the flag or file.
    if let Err(f) = guard::check(&cli) {
        eprintln!("error: {}", f.msg);
        return ExitCode::from(f.code);
    }
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            // 130 = interrupted by a signal (shell convention), 1 = any other failure.
            if viewteach::app::stop_requested() { ExitCode::from(130) } else { ExitCode::FAILURE }
        }
    }
}
