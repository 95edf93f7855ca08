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

/// The masked distance as first written: the silhouette drawn into fresh full buffers, then
/// one pass over every pixel. The engine's `distance` (only the silhouette's rows read, the
/// buffers cleared only where the last silhouette drew) and `distance_over` (a frame's drawn
/// rows, the static layer's row totals elsewhere) must give its bits.
fn reference_distance(g: &vt_learning::masked::HandMaskedGoal, img: &[u8], dof: &[f32; vt_core::N_DOF]) -> (f32, f32) {
    let n = img.len();
    let (mut mask, mut depth) = (vec![0u8; n], vec![0f32; n]);
    g.silhouette(dof, &mut mask, &mut depth);
    let (mut total, mut hidden) = (0u64, 0usize);
    for i in 0..n {
        let covered = depth[i].is_finite();
        if !covered && g.goal_mask[i] == 0 {
            total += img[i].abs_diff(g.goal_image[i]) as u64;
        } else if covered && g.goal_region[i] == 1 {
            hidden += 1;
        }
    }
    let hidden = if g.region_pixels == 0 { 0.0 } else { hidden as f32 / g.region_pixels as f32 };
    ((total as f64 / (255.0 * n as f64)) as f32, hidden)
}

#[test]
fn the_fast_masked_distance_gives_the_first_versions_bits() {
    for path in ["scenes/push.toml", "scenes/pick_place.toml"] {
        let scene = Scene::load(path).unwrap();
        let d = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
        let g = hand_masked_goal(&scene, &d);
        let layer = viewteach::calibrate::cube_view(&scene).background;
        let mut prefix = Vec::new();
        g.row_prefix(&layer, &mut prefix);
        let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
        let mut checked = 0;
        // Every record of the demonstration (the hand all over the view, one silhouette after
        // another on this thread), and the goal scene with the hand moved about.
        let mut cases: Vec<(Vec<u8>, [f32; vt_core::N_DOF])> = (0..d.len()).map(|i| (d.frame(i).to_vec(), d.dof_at(i))).collect();
        let xg = d.dof_at(d.len() - 1);
        for k in 0..12 {
            let mut dof = xg;
            dof[0] += 0.01 * (k as f32 - 6.0);
            dof[1] += 0.004 * (k % 5) as f32 - 0.008;
            dof[3] += 0.1 * (k % 3) as f32 - 0.1;
            cases.push((goal_scene_image(&scene, &d, glam::Vec3::ZERO, dof), dof));
        }
        for (img, dof) in &cases {
            let want = reference_distance(&g, img, dof);
            let got = g.distance(img, dof);
            assert_eq!((got.0.to_bits(), got.1.to_bits()), (want.0.to_bits(), want.1.to_bits()), "{path}: distance");
            // The rows where the frame differs from the layer, and a wider band: both hold
            // every differing row, so both give the same sums.
            let differs: Vec<usize> = (0..h).filter(|&r| img[r * w..(r + 1) * w] != layer[r * w..(r + 1) * w]).collect();
            let tight = differs.first().map_or(0..0, |&a| a..differs.last().unwrap() + 1);
            let wide = tight.start.saturating_sub(7)..(tight.end + 5).min(h);
            for rows in [tight, wide, 0..h] {
                let over = g.distance_over(img, dof, rows.clone(), &prefix);
                assert_eq!((over.0.to_bits(), over.1.to_bits()), (want.0.to_bits(), want.1.to_bits()), "{path}: distance_over {rows:?}");
                assert_eq!(g.reached_over(img, dof, rows, &prefix), g.reached(img, dof));
            }
            checked += 1;
        }
        println!("{path}: {checked} views, the same bits");
        assert!(checked > 20);
    }
}
