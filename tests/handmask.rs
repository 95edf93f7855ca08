//! The hand-masked goal check (`--components handmask`, `vt_learning::masked`): its silhouette
//! drawn from the hand's DOFs covers the hand the camera draws, so a view that differs from
//! I_G by the hand alone scores as the goal, one whose cube is off does not, and one in which
//! the hand hides the goal's cube does not either.

use viewteach::app::scene_start;
use viewteach::calibrate::{displaced_goal_image, goal_scene_image, hand_masked_goal};
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;

#[test]
fn the_hand_masked_goal_ignores_the_hand_and_sees_the_cube() {
    for path in ["scenes/push.toml", "scenes/pick_place.toml"] {
        let scene = Scene::load(path).unwrap();
        let d = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
        let g = hand_masked_goal(&scene, &d);
        let xg = d.dof_at(d.len() - 1);
        let goal = d.frame(d.len() - 1);
        println!("{path}: masked r_goal {:.6} (eq. 14 r_goal of the scene {:.6})", g.r_goal, scene.reward.r_goal);
        assert!(g.r_goal < 0.0, "{path}: a cube a tolerance off must score below 0");
        assert!(g.reached(goal, &xg), "{path}: I_G itself is the goal");
        // The hand elsewhere (turned, short of x_G, sideways), the cube where it ended: the full
        // D_I sees the hand, the masked one (nearly) nothing, and the check passes.
        for (dx, dy, dth) in [(-0.02f32, 0.0f32, 0.0f32), (0.0, 0.01, 0.3), (-0.01, -0.015, -0.4)] {
            let mut dof = xg;
            dof[0] += dx;
            dof[1] += dy;
            dof[3] += dth;
            let img = goal_scene_image(&scene, &d, glam::Vec3::ZERO, dof);
            let full = vt_learning::reward::image_distance(&img, goal);
            let (masked, hidden) = g.distance(&img, &dof);
            println!("  hand moved ({dx}, {dy}, θ {dth}): D_I {full:.6}, masked {masked:.6}, cube hidden {hidden:.3}");
            assert!(full > 2.0 * -g.r_goal, "{path}: the hand's move must show in the full D_I ({full})");
            assert!(masked < 0.1 * -g.r_goal, "{path}: the silhouette must cover the drawn hand (masked D_I {masked})");
            // Only the hand differs: the goal, unless the hand now hides the goal's cube.
            assert_eq!(g.reached(&img, &dof), hidden <= vt_learning::masked::MAX_HIDDEN, "{path}: hidden {hidden}");
        }
        // The hand between the camera and the goal (the camera looks from −y): it hides the
        // cube, so the view is no goal although the masked distance is small.
        let mut dof = xg;
        dof[0] = d.cube_at(d.len() - 1).x;
        dof[1] = d.cube_at(d.len() - 1).y - 0.06;
        dof[2] = scene.physics.hand.lower[2];
        let img = goal_scene_image(&scene, &d, glam::Vec3::ZERO, dof);
        let (masked, hidden) = g.distance(&img, &dof);
        println!("  hand in front of the goal: masked {masked:.6}, cube hidden {hidden:.3}");
        assert!(hidden > vt_learning::masked::MAX_HIDDEN && !g.reached(&img, &dof), "{path}: a hidden cube is no goal");
        // The cube off by twice the tolerance in y (its least visible direction): no goal.
        let off = displaced_goal_image(&scene, &d, glam::Vec3::Y * 2.0 * scene.goal.tolerance);
        assert!(!g.reached(&off, &xg), "{path}: a cube two tolerances off is no goal ({})", g.score(&off, &xg));
    }
}

/// A model carries its hand-masked goal through its file, and a damaged field is an error
/// that names it (never a panic, never a silent eq. 14 check).
#[test]
fn a_model_keeps_its_hand_masked_goal_and_a_bad_field_is_named() {
    let scene = Scene::load("scenes/push.toml").unwrap();
    let mut m = viewteach::bench::bench_model(&scene);
    let d = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let spec = viewteach::calibrate::hand_masked_spec(&scene, &d);
    assert!(viewteach::model::Model::from_bytes(&m.to_bytes().unwrap()).unwrap().hand_masked.is_none());
    m.hand_masked = Some(spec);
    let back = viewteach::model::Model::from_bytes(&m.to_bytes().unwrap()).unwrap();
    assert_eq!(back.hand_masked, Some(spec));
    // The world built from it ends episodes with that check.
    let app = viewteach::learn::build_agent_app(&scene, &back, vec![back.policy.clone()], &[scene_start(&scene)], &[0]);
    assert_eq!(app.world().resource::<vt_learning::masked::HandMaskedGoal>().r_goal, spec.r_goal);
    // A value of the wrong length: the field is named.
    let bytes = m.to_bytes().unwrap();
    let text = format!("{}", spec.goal_dof.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","));
    let at = bytes.windows(text.len()).position(|w| w == text.as_bytes()).expect("the DOFs are in the header");
    let mut bad = bytes.clone();
    let comma = at + text.find(',').unwrap();
    bad[comma] = b';';
    let err = viewteach::model::Model::from_bytes(&bad).unwrap_err();
    assert!(err.contains("hand_masked_goal_dof"), "{err}");
}
