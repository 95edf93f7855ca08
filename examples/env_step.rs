//! Times `viewteach::env::VecEnv::step` in-process (no Python), beside the same world's plain
//! `App::update` (the CLI bench's physics+render stage): what the environment adds per step.
//!
//! `cargo run --release --example env_step -- [BATCH] [SECONDS] [THREADS]`

use std::time::Instant;

use viewteach::env::{EnvOutput, Goal, Starts, VecEnv};
use viewteach::scene::Scene;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(64);
    let secs: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let threads: Option<usize> = args.get(3).and_then(|s| s.parse().ok());
    let t = viewteach::app::init_threads(threads);
    let scene = Scene::load("scenes/push.toml").expect("scene");
    let goal = Goal::scripted(&scene);
    let mut env = VecEnv::new(&scene, n, goal, Starts::Region, 0).expect("env");
    let (h, w) = env.image_size();
    let mut obs = vec![0u8; n * h * w];
    let mut out = EnvOutput::new(n);
    env.reset(Some(0), None, &mut out).expect("reset");
    // The CLI bench's sweep (every active DOF +1 key press for 30 steps, then -1 for 30), so
    // that both measurements step the same kind of motion.
    let a = env.active().len();
    let sweep = |step: usize| vec![if (step / 30) % 2 == 0 { 1.0f32 } else { -1.0 }; n * a];
    let pr = viewteach::bench::measure(&scene, None, n, viewteach::bench::Stage::PhysicsRender, secs);
    let t0 = Instant::now();
    let mut ticks = 0;
    while t0.elapsed().as_secs_f64() < secs {
        env.step(&sweep(ticks + 3), &mut out).expect("step");
        // What the Python layer does with the frames: one copy into a buffer numpy will own.
        obs.copy_from_slice(env.frames());
        ticks += 1;
    }
    let e = (ticks * n) as f64 / t0.elapsed().as_secs_f64();
    println!("batch {n}, {t} thread(s): physics+render {pr:.0}, VecEnv::step {e:.0} env-steps/s ({:.1}%)", 100.0 * e / pr);
}
