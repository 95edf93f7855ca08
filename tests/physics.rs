//! Physics behaviour of the bundled scenes with the multibody hand (`[hand] model =
//! "multibody"`, whatever the scene selects; tests/kinematic.rs runs the same checks on the
//! kinematic hand): PD control, a resting cube, pushing and grasping (issue: the virtual
//! environment). All use the kernel functions directly, no ECS; the scenarios both hand models
//! run are in `tests/common/hand.rs`, each hand's bounds in its test file.

mod common;
use common::hand::{cube_left_alone, grasp, pd_step_responses, push_sweep, scene_with};
use viewteach::scene::Scene;
use vt_core::Dof;
use vt_physics::{CubeStart, HandModel};

/// The bundled scene `name` with the multibody hand.
fn scene(name: &str) -> Scene {
    scene_with(name, HandModel::Multibody)
}

#[test]
fn pd_reaches_each_dof_target_within_tolerance_and_without_overshoot() {
    // The hand in free air (pick-and-place start is 14 cm above the table, cube moved away).
    // α: 0.3 rad, below the bend at which the open hand's fingertips meet (≈ 0.33 rad).
    for r in pd_step_responses(&scene("pick_place"), [0.05, 0.05, 0.05, 0.5, 0.3]) {
        for (j, d) in Dof::ALL.iter().enumerate() {
            if *d != r.dof {
                let lim = if d.is_angle() { 0.5f32.to_radians() } else { 0.001 };
                assert!(r.drift[j] < lim, "{} moved while {} was commanded: {}", d.name(), r.dof.name(), r.drift[j]);
            }
        }
    }
}

#[test]
fn cube_left_alone_rests_on_the_table() {
    for name in ["push", "pick_place"] {
        cube_left_alone(name, &scene(name));
    }
}

#[test]
fn sweeping_the_hand_in_x_pushes_the_cube() {
    push_sweep(&scene("push"));
}

#[test]
fn closing_the_fingers_and_raising_lifts_holds_and_releases_the_cube() {
    grasp(&scene("pick_place"));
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
