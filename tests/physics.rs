//! Physics behaviour of the bundled scenes with the multibody hand (`[hand] model =
//! "multibody"`, whatever the scene selects; tests/kinematic.rs runs the same checks on the
//! kinematic hand): PD control, a resting cube, pushing and grasping (issue: the virtual
//! environment). All use the kernel functions directly, no ECS.

use viewteach::scene::Scene;
use vt_core::{Dof, N_DOF};
use vt_physics::world::{build_episode_world, cube_pose, read_hand_dofs, set_hand_targets, step_episode};
use vt_physics::{CubeStart, EpisodeWorld, PhysicsConfig};

/// The bundled scene `name` with the multibody hand.
fn scene(name: &str) -> Scene {
    let path = format!("scenes/{name}.toml");
    let text = std::fs::read_to_string(&path).expect("bundled scene reads");
    let text = match text.lines().find(|l| l.trim_start().starts_with("model =")) {
        Some(line) => text.replacen(line, "model = \"multibody\"", 1),
        None => text,
    };
    let s = Scene::parse(std::path::Path::new(&path), &text).expect("bundled scene parses");
    assert_eq!(s.physics.hand.model, vt_physics::HandModel::Multibody);
    s
}

fn start(cfg: &PhysicsConfig) -> CubeStart {
    CubeStart { x: cfg.cube.position[0], y: cfg.cube.position[1], yaw: cfg.cube.yaw }
}

/// Runs control steps with the targets produced by `plan(step)`, calling `each` after each.
fn drive(
    ep: &mut EpisodeWorld,
    cfg: &PhysicsConfig,
    steps: usize,
    mut plan: impl FnMut(usize) -> [f32; N_DOF],
    mut each: impl FnMut(&EpisodeWorld, usize),
) {
    for s in 0..steps {
        let t = plan(s);
        set_hand_targets(ep, cfg, &t);
        step_episode(ep, cfg.sim.substeps);
        each(ep, s);
    }
}

fn steps_for(cfg: &PhysicsConfig, seconds: f32) -> usize {
    (seconds / cfg.control_dt()).round() as usize
}

#[test]
fn pd_reaches_each_dof_target_within_tolerance_and_without_overshoot() {
    // The hand in free air (pick-and-place start is 14 cm above the table, cube moved away).
    let s = scene("pick_place");
    let cfg = &s.physics;
    // α: 0.3 rad, below the bend at which the open hand's fingertips meet (≈ 0.33 rad).
    let step_sizes = [0.05, 0.05, 0.05, 0.5, 0.3];
    for d in Dof::ALL {
        let i = d.index();
        let mut ep = build_episode_world(cfg, CubeStart { x: 0.3, y: 0.3, yaw: 0.0 }, cfg.hand.initial);
        let mut target = cfg.hand.initial;
        target[i] += step_sizes[i];
        let t0 = cfg.hand.initial;
        let mut peak: f32 = 0.0;
        let mut drift: [f32; N_DOF] = [0.0; N_DOF];
        let n = steps_for(cfg, 1.0);
        let mut last = t0;
        drive(
            &mut ep,
            cfg,
            n,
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
        let err = (last[i] - target[i]).abs();
        let overshoot = (peak - step_sizes[i]) / step_sizes[i];
        println!("{:>5}: error after 1 s {:.5}, overshoot {:.1}%, drift {:?}", d.name(), err, overshoot * 100.0, drift);
        assert!(err <= tol, "{}: error {err} after 1 s exceeds {tol}", d.name());
        assert!(overshoot < 0.2, "{}: overshoot {:.1}%", d.name(), overshoot * 100.0);
        for j in 0..N_DOF {
            if j != i {
                let lim = if Dof::ALL[j].is_angle() { 0.5f32.to_radians() } else { 0.001 };
                assert!(drift[j] < lim, "{} moved while {} was commanded: {}", Dof::ALL[j].name(), d.name(), drift[j]);
            }
        }
    }
}

#[test]
fn cube_left_alone_rests_on_the_table() {
    for name in ["push", "pick_place"] {
        let s = scene(name);
        let cfg = &s.physics;
        let mut ep = build_episode_world(cfg, start(cfg), cfg.hand.initial);
        // Let contact settle for one control step, then measure 10 s.
        step_episode(&mut ep, cfg.sim.substeps);
        let p0 = cube_pose(&ep).translation;
        let mut max_move: f32 = 0.0;
        drive(
            &mut ep,
            cfg,
            steps_for(cfg, 10.0),
            |_| cfg.hand.initial,
            |ep, _| {
                max_move = max_move.max(cube_pose(ep).translation.distance(p0));
            },
        );
        println!("{name}: cube moved at most {max_move:.6} m in 10 s");
        assert!(max_move < 0.001, "{name}: resting cube moved {max_move} m");
    }
}

#[test]
fn sweeping_the_hand_in_x_pushes_the_cube() {
    let s = scene("push");
    let cfg = &s.physics;
    let mut ep = build_episode_world(cfg, start(cfg), cfg.hand.initial);
    let x0 = cube_pose(&ep).translation.x;
    let inc = cfg.hand.increment[0];
    let mut t = cfg.hand.initial;
    drive(
        &mut ep,
        cfg,
        80,
        |_| {
            t[0] = (t[0] + inc).min(cfg.hand.upper[0]);
            t
        },
        |_, _| {},
    );
    drive(&mut ep, cfg, 30, |_| t, |_, _| {});
    let p = cube_pose(&ep).translation;
    println!("cube pushed from x {x0:.4} to {:.4} (y {:.4}, z {:.4})", p.x, p.y, p.z);
    assert!(p.x - x0 >= 0.05, "cube moved only {} m", p.x - x0);
    assert!(p.z > 0.0 && p.z < 0.05, "cube left the table: z = {}", p.z);
}

#[test]
fn closing_the_fingers_and_raising_lifts_holds_and_releases_the_cube() {
    let s = scene("pick_place");
    let cfg = &s.physics;
    let h = &cfg.hand;
    // The hand starts above the cube.
    let mut hand0 = h.initial;
    hand0[0] = cfg.cube.position[0];
    let mut ep = build_episode_world(cfg, start(cfg), hand0);
    let z_rest = cube_pose(&ep).translation.z;
    let mut t = hand0;
    // Lower to the grasp height.
    let z_grasp = h.lower[2];
    drive(
        &mut ep,
        cfg,
        40,
        |_| {
            t[2] = (t[2] - h.increment[2]).max(z_grasp);
            t
        },
        |_, _| {},
    );
    // Close.
    drive(
        &mut ep,
        cfg,
        30,
        |_| {
            t[4] = (t[4] + h.increment[4]).min(0.8);
            t
        },
        |_, _| {},
    );
    // Raise by 8 cm.
    let z_up = z_grasp + 0.08;
    drive(
        &mut ep,
        cfg,
        40,
        |_| {
            t[2] = (t[2] + h.increment[2]).min(z_up);
            t
        },
        |_, _| {},
    );
    let lifted = cube_pose(&ep).translation.z - z_rest;
    println!("lifted {lifted:.4} m; hand {:?}", read_hand_dofs(&ep));
    assert!(lifted >= 0.05, "cube lifted only {lifted} m");
    // Hold for 2 s.
    let mut min_lift = f32::MAX;
    drive(
        &mut ep,
        cfg,
        steps_for(cfg, 2.0),
        |_| t,
        |ep, _| {
            min_lift = min_lift.min(cube_pose(ep).translation.z - z_rest);
        },
    );
    println!("held: minimum lift over 2 s {min_lift:.4} m");
    assert!(min_lift >= 0.05, "cube slipped to {min_lift} m while held");
    // Open: the cube falls back onto the table.
    drive(
        &mut ep,
        cfg,
        steps_for(cfg, 1.5),
        |_| {
            t[4] = 0.0;
            t
        },
        |_, _| {},
    );
    let z_end = cube_pose(&ep).translation.z;
    println!("released: cube z {z_end:.4} (rest {z_rest:.4})");
    assert!((z_end - z_rest).abs() < 0.003, "cube did not come back to the table: z = {z_end}");
}

#[test]
fn soak_of_random_actions_has_no_nan_no_explosion_and_no_tunnelling() {
    // The CI-sized soak (the 10,000-episode one is `viewteach soak`; see the README).
    for name in ["push", "pick_place"] {
        let scene = scene(name);
        let r = viewteach::soak::soak(&scene, 256, 60, 3, 128, |_| {});
        println!("{name}: {r:?}");
        assert_eq!(r.episodes, 256);
        assert!(r.clean(), "{name}: {:?}, {} non-finite", r.faults, r.non_finite);
        assert!(r.min_cube_z > 0.02, "{name}: the cube sank to z = {} (half size 0.025)", r.min_cube_z);
        // Printed for comparison with the kinematic hand's bounds (tests/kinematic.rs).
        println!("{name}: deepest penetrations {:?}", r.deepest);
    }
}

#[test]
fn cube_starts_inside_the_hand_are_detected() {
    use glam::{Quat, Vec3};
    use vt_core::Pose;
    use vt_physics::world::{boxes_overlap, start_overlaps_hand};
    let at = |x: f32, yaw: f32| Pose { translation: Vec3::new(x, 0.0, 0.0), rotation: Quat::from_rotation_z(yaw) };
    let h = Vec3::ONE;
    assert!(boxes_overlap(h, &at(0.0, 0.0), h, &at(1.9, 0.0)));
    assert!(!boxes_overlap(h, &at(0.0, 0.0), h, &at(2.1, 0.0)));
    assert!(!boxes_overlap(h, &at(0.0, 0.0), h, &at(2.0, 0.0)), "touching is not overlapping");
    // Turned 45°, the second box reaches 1 + √2 ≈ 2.41 along x.
    assert!(boxes_overlap(h, &at(0.0, 0.0), h, &at(2.3, std::f32::consts::FRAC_PI_4)));
    assert!(!boxes_overlap(h, &at(0.0, 0.0), h, &at(2.5, std::f32::consts::FRAC_PI_4)));
    let scene = viewteach::scene::Scene::load("scenes/push.toml").unwrap();
    let s = |x: f32, y: f32| CubeStart { x, y, yaw: 0.0 };
    assert_eq!(start_overlaps_hand(&scene.physics, s(0.0, 0.0)), None, "the demonstration start is clear");
    assert_eq!(start_overlaps_hand(&scene.physics, s(-0.09, 0.0)), None);
    assert!(start_overlaps_hand(&scene.physics, s(-0.11, 0.0)).is_some(), "x = -0.11 puts the cube on the index finger");
    assert_eq!(start_overlaps_hand(&scene.physics, s(-0.11, 0.2)), None, "far to the side is clear");
}
