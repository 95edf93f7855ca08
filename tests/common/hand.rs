//! The physics scenarios that `tests/physics.rs` (multibody hand) and `tests/kinematic.rs`
//! (kinematic hand) both run: each drives one rapier episode world through the kernel functions
//! (no ECS), returns what it measured and the deepest penetrations seen, and leaves the bounds
//! to the test of each hand model. Each scenario states its own hand-independent assertions.

use std::path::Path;

use viewteach::scene::Scene;
use vt_core::{Dof, N_DOF};
use vt_physics::world::{Penetrations, build_episode_world, cube_pose, penetrations, read_hand_dofs, set_hand_targets, step_episode};
use vt_physics::{CubeStart, EpisodeWorld, HandModel, PhysicsConfig};

/// The bundled scene `name` with `[hand] model` set to `model` (the scene's own line replaced,
/// or one added where it has none).
pub fn scene_with(name: &str, model: HandModel) -> Scene {
    let path = format!("scenes/{name}.toml");
    let text = std::fs::read_to_string(&path).expect("bundled scene reads");
    let line = format!("model = \"{}\"", model.name());
    let text = match text.lines().find(|l| l.trim_start().starts_with("model =")) {
        Some(old) => text.replacen(old, &line, 1),
        None => text.replacen("[hand]\n", &format!("[hand]\n{line}\n"), 1),
    };
    let s = Scene::parse(Path::new(&path), &text).expect("bundled scene parses");
    assert_eq!(s.physics.hand.model, model);
    s
}

/// The scene's cube start.
pub fn start(cfg: &PhysicsConfig) -> CubeStart {
    CubeStart { x: cfg.cube.position[0], y: cfg.cube.position[1], yaw: cfg.cube.yaw }
}

/// Runs control steps with the targets produced by `plan(step)`, calling `each` after each, and
/// returns the deepest penetrations seen.
pub fn drive(
    ep: &mut EpisodeWorld,
    cfg: &PhysicsConfig,
    steps: usize,
    mut plan: impl FnMut(usize) -> [f32; N_DOF],
    mut each: impl FnMut(&EpisodeWorld, usize),
) -> Penetrations {
    let mut worst = Penetrations::default();
    for s in 0..steps {
        let t = plan(s);
        set_hand_targets(ep, cfg, &t);
        step_episode(ep, cfg.sim.substeps);
        worst = worst.max(penetrations(ep, cfg));
        each(ep, s);
    }
    worst
}

/// Control steps in `seconds`.
pub fn steps_for(cfg: &PhysicsConfig, seconds: f32) -> usize {
    (seconds / cfg.control_dt()).round() as usize
}

/// One DOF's response to a step of its target, in free air.
pub struct StepResponse {
    /// The DOF stepped.
    pub dof: Dof,
    /// |q − target| after 1 s.
    pub error: f32,
    /// Peak overshoot past the step, as a fraction of the step.
    pub overshoot: f32,
    /// The largest excursion of every other DOF (0 for the stepped one).
    pub drift: [f32; N_DOF],
    /// Deepest penetrations during the second.
    pub worst: Penetrations,
}

/// Steps each DOF's target in turn by its entry of `step_sizes` from the scene's initial hand
/// (cube moved out of reach) and records 1 s of response. Asserts what every hand must do: the
/// error after 1 s within 2 mm (1° for angles) and an overshoot under 20 %.
pub fn pd_step_responses(s: &Scene, step_sizes: [f32; N_DOF]) -> Vec<StepResponse> {
    let cfg = &s.physics;
    let mut out = Vec::new();
    for d in Dof::ALL {
        let i = d.index();
        let mut ep = build_episode_world(cfg, CubeStart { x: 0.3, y: 0.3, yaw: 0.0 }, cfg.hand.initial);
        let mut target = cfg.hand.initial;
        target[i] += step_sizes[i];
        let t0 = cfg.hand.initial;
        let mut peak: f32 = 0.0;
        let mut drift = [0.0f32; N_DOF];
        let mut last = t0;
        let worst = drive(
            &mut ep,
            cfg,
            steps_for(cfg, 1.0),
            |_| target,
            |ep, _| {
                let q = read_hand_dofs(ep);
                peak = peak.max(q[i] - t0[i]);
                for j in 0..N_DOF {
                    if j != i {
                        drift[j] = drift[j].max((q[j] - t0[j]).abs());
                    }
                }
                last = q;
            },
        );
        let tol = if d.is_angle() { 1f32.to_radians() } else { 0.002 };
        let error = (last[i] - target[i]).abs();
        let overshoot = (peak - step_sizes[i]) / step_sizes[i];
        println!("{:>5}: error after 1 s {:.6}, overshoot {:.2}%, drift {:?}", d.name(), error, overshoot * 100.0, drift);
        assert!(error <= tol, "{}: error {error} after 1 s exceeds {tol}", d.name());
        assert!(overshoot < 0.2, "{}: overshoot {:.1}%", d.name(), overshoot * 100.0);
        out.push(StepResponse { dof: d, error, overshoot, drift, worst });
    }
    out
}

/// The hand held at its initial pose for 10 s beside the resting cube (after one control step
/// to settle contact); asserts the cube moved less than 1 mm. Returns the deepest penetrations.
pub fn cube_left_alone(name: &str, s: &Scene) -> Penetrations {
    let cfg = &s.physics;
    let mut ep = build_episode_world(cfg, start(cfg), cfg.hand.initial);
    step_episode(&mut ep, cfg.sim.substeps);
    let p0 = cube_pose(&ep).translation;
    let mut max_move: f32 = 0.0;
    let worst = drive(
        &mut ep,
        cfg,
        steps_for(cfg, 10.0),
        |_| cfg.hand.initial,
        |ep, _| max_move = max_move.max(cube_pose(ep).translation.distance(p0)),
    );
    println!("{name}: cube moved at most {max_move:.6} m in 10 s");
    assert!(max_move < 0.001, "{name}: resting cube moved {max_move} m");
    worst
}

/// Pushing's +x sweep: 80 steps of +x presses, then 30 held; asserts the cube moved ≥ 5 cm and
/// stayed on the table. Returns the deepest penetrations.
pub fn push_sweep(s: &Scene) -> Penetrations {
    let cfg = &s.physics;
    let mut ep = build_episode_world(cfg, start(cfg), cfg.hand.initial);
    let x0 = cube_pose(&ep).translation.x;
    let inc = cfg.hand.increment[0];
    let mut t = cfg.hand.initial;
    let mut worst = drive(
        &mut ep,
        cfg,
        80,
        |_| {
            t[0] = (t[0] + inc).min(cfg.hand.upper[0]);
            t
        },
        |_, _| {},
    );
    worst = worst.max(drive(&mut ep, cfg, 30, |_| t, |_, _| {}));
    let p = cube_pose(&ep).translation;
    println!("cube pushed from x {x0:.4} to {:.4} (y {:.4}, z {:.4})", p.x, p.y, p.z);
    assert!(p.x - x0 >= 0.05, "cube moved only {} m", p.x - x0);
    assert!(p.z > 0.0 && p.z < 0.05, "cube left the table: z = {}", p.z);
    worst
}

/// What [`grasp`] measured.
pub struct Grasp {
    /// α once the fingers closed on the cube (its target went to 0.8).
    pub closed_alpha: f32,
    /// Deepest penetrations of the whole grasp.
    pub worst: Penetrations,
}

/// The pick-and-place grasp from above the cube: lower to the grasp height, close, raise 8 cm,
/// hold 2 s, open. Asserts the lift (≥ 5 cm), the hold (never below 5 cm) and the release (the
/// cube back on the table within 3 mm).
pub fn grasp(s: &Scene) -> Grasp {
    let cfg = &s.physics;
    let h = &cfg.hand;
    let mut hand0 = h.initial;
    hand0[0] = cfg.cube.position[0];
    let mut ep = build_episode_world(cfg, start(cfg), hand0);
    let z_rest = cube_pose(&ep).translation.z;
    let mut t = hand0;
    let z_grasp = h.lower[2];
    let mut worst = drive(
        &mut ep,
        cfg,
        40,
        |_| {
            t[2] = (t[2] - h.increment[2]).max(z_grasp);
            t
        },
        |_, _| {},
    );
    // Close: α's target goes to 0.8, past the bend at which the fingers meet the cube.
    worst = worst.max(drive(
        &mut ep,
        cfg,
        30,
        |_| {
            t[4] = (t[4] + h.increment[4]).min(0.8);
            t
        },
        |_, _| {},
    ));
    let closed_alpha = read_hand_dofs(&ep)[4];
    println!("closed on the cube: α {closed_alpha:.4} (target {:.2}), depth {:.6}", t[4], penetrations(&ep, cfg).hand_cube);
    let z_up = z_grasp + 0.08;
    worst = worst.max(drive(
        &mut ep,
        cfg,
        40,
        |_| {
            t[2] = (t[2] + h.increment[2]).min(z_up);
            t
        },
        |_, _| {},
    ));
    let lifted = cube_pose(&ep).translation.z - z_rest;
    println!("lifted {lifted:.4} m; hand {:?}", read_hand_dofs(&ep));
    assert!(lifted >= 0.05, "cube lifted only {lifted} m");
    let mut min_lift = f32::MAX;
    worst =
        worst.max(drive(&mut ep, cfg, steps_for(cfg, 2.0), |_| t, |ep, _| min_lift = min_lift.min(cube_pose(ep).translation.z - z_rest)));
    println!("held: minimum lift over 2 s {min_lift:.4} m");
    assert!(min_lift >= 0.05, "cube slipped to {min_lift} m while held");
    worst = worst.max(drive(
        &mut ep,
        cfg,
        steps_for(cfg, 1.5),
        |_| {
            t[4] = 0.0;
            t
        },
        |_, _| {},
    ));
    let z_end = cube_pose(&ep).translation.z;
    println!("released: cube z {z_end:.4} (rest {z_rest:.4})");
    assert!((z_end - z_rest).abs() < 0.003, "cube did not come back to the table: z = {z_end}");
    Grasp { closed_alpha, worst }
}
