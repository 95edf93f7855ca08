//! `cube_inputs` (`--components cubeview`): where the camera shows the cube, from the frame and
//! the hand's DOFs alone (`vt_learning::cube_view`).

use viewteach::app::scene_start;
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;
use vt_core::CubeStart;

/// The centroid follows the cube along x, the area stays the cube's, and the hand, drawn from its
/// own DOFs, is taken out: while the scripted demonstration moves the hand before touching the
/// cube the inputs stay where the cube is.
#[test]
fn the_inputs_follow_the_cube_and_leave_the_hand_out() {
    let scene = Scene::load("scenes/pick_place.toml").unwrap();
    let view = viewteach::calibrate::cube_view(&scene);
    let s0 = scene_start(&scene);
    let xs = [-0.03f32, 0.0, 0.03];
    let demos = scripted_demos(&scene, &xs.map(|dx| CubeStart { x: s0.x + dx, ..s0 }));
    let first: Vec<[f32; 5]> = demos.iter().map(|d| view.inputs(d.frame(0), &d.dof_at(0))).collect();
    eprintln!("inputs at the start for x {xs:?}: {first:?}");
    for f in &first {
        assert!(f[2] > 0.05, "the cube is seen: {f:?}");
        assert!(f[0].abs() <= 1.0 && f[1].abs() <= 1.0, "centroid within the image: {f:?}");
    }
    let dc = [first[1][0] - first[0][0], first[2][0] - first[1][0]];
    assert!(dc[0].abs() > 0.02 && dc[1].abs() > 0.02 && dc[0].signum() == dc[1].signum(), "column moves one way with x: {dc:?}");
    let (amin, amax) = first.iter().fold((f32::MAX, 0f32), |(a, b), f| (a.min(f[2]), b.max(f[2])));
    assert!(amax < 1.5 * amin, "the cube's area, not the hand's: {first:?}");
    // The demonstration lowers the hand toward the cube first: while the hand is within 2.5 cm of
    // where it started (above the cube, not yet covering it) the inputs are the start's, bit for
    // bit, although the hand's pixels changed.
    let d = &demos[1];
    let z0 = d.dof_at(0)[2];
    let mut lowered = 0;
    for t in 1..d.len() {
        let dof = d.dof_at(t);
        if z0 - dof[2] > 0.025 {
            break;
        }
        assert_eq!(view.inputs(d.frame(t), &dof)[..3], first[1][..3], "record {t} (z {})", dof[2]);
        lowered += (dof[2] < z0 - 1e-3) as usize;
    }
    assert!(lowered >= 4, "the hand moved in the records compared ({lowered})");
    // From 3 cm off the demonstration first moves the hand along x at its starting height,
    // toward the cube: the column offset between the cube and the palm shrinks.
    let d = &demos[0];
    let along_x: Vec<usize> = (0..d.len()).take_while(|&t| (d.dof_at(t)[2] - z0).abs() < 1e-4).collect();
    let (a, b) = (along_x[0], *along_x.last().unwrap());
    assert!((d.dof_at(b)[0] - d.dof_at(a)[0]).abs() > 0.02, "the demonstration moved x first: {a}..{b}");
    let (oa, ob) = (view.inputs(d.frame(a), &d.dof_at(a))[3], view.inputs(d.frame(b), &d.dof_at(b))[3]);
    eprintln!("column offset cube − palm: record {a} {oa}, record {b} {ob}");
    assert!(ob.abs() < 0.5 * oa.abs(), "the offset shrinks as the hand comes over the cube: {oa} -> {ob}");
}

/// The world writes the same inputs as the function, for every slot, every tick, when a policy
/// reads them.
#[test]
fn the_world_writes_the_inputs_of_each_slots_frame() {
    let mut scene = Scene::load("scenes/pick_place.toml").unwrap();
    scene.trainer.sl_epochs = 10;
    let s0 = scene_start(&scene);
    let demo = scripted_demos(&scene, &[s0]).remove(0);
    let b = demo.to_bytes().unwrap();
    let mut m = viewteach::learn::train_supervised(&scene, &[("d.demo".into(), demo, viewteach::model::bytes_hash(&b))], 1, |_, _| {})
        .unwrap()
        .model;
    scene.network.cube_inputs = true;
    m.policy = viewteach::learn::untrained_policy(&scene, &m.pca, 3);
    assert!(m.policy.cube_inputs);
    let starts = [s0, CubeStart { x: s0.x + 0.02, ..s0 }];
    let mut app = viewteach::learn::build_agent_app(&scene, &m, vec![m.policy.clone()], &starts, &[0, 0]);
    let view = viewteach::calibrate::cube_view(&scene);
    for tick in 0..3 {
        app.update();
        let world = app.world_mut();
        let got = world.resource::<vt_core::CubeViewBatch>().0.clone();
        let dofs: Vec<[f32; 5]> = {
            let mut q = world.query::<(&vt_core::Slot, &vt_physics::HandState)>();
            let mut v: Vec<_> = q.iter(world).map(|(s, h)| (s.index(), h.dof)).collect();
            v.sort_by_key(|x| x.0);
            v.into_iter().map(|x| x.1).collect()
        };
        let frames = world.resource::<vt_camera::FrameBatch>();
        for k in 0..2 {
            assert_eq!(got[k], view.inputs(frames.frame(k), &dofs[k]), "tick {tick} slot {k}");
        }
        assert_ne!(got[0], got[1], "the two cubes are seen apart");
    }
}

/// The inputs as first written (the silhouette drawn into fresh full buffers), against the
/// engine's, which clears only the rows the previous silhouette drew: the same bits over every
/// record of a demonstration (one silhouette after another on this thread).
#[test]
fn the_inputs_give_the_first_versions_bits() {
    for path in ["scenes/push.toml", "scenes/pick_place.toml"] {
        let scene = Scene::load(path).unwrap();
        let view = viewteach::calibrate::cube_view(&scene);
        let d = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
        let (w, h) = (view.cam.width, view.cam.height);
        let (mut mask, mut depth) = (vec![0u8; w * h], vec![0f32; w * h]);
        for i in 0..d.len() {
            let (img, dof) = (d.frame(i), d.dof_at(i));
            vt_learning::masked::draw_hand(&view.cam, &view.hand, &view.kin, &dof, &mut mask, &mut depth);
            let (mut count, mut sum_c, mut sum_r) = (0u64, 0u64, 0u64);
            for p in 0..w * h {
                if img[p] != view.background[p] && !depth[p].is_finite() {
                    count += 1;
                    sum_c += (p % w) as u64;
                    sum_r += (p / w) as u64;
                }
            }
            let got = view.inputs(img, &dof);
            if count == 0 {
                assert_eq!(got, [0.0; vt_core::CUBE_VIEW_INPUTS], "{path} record {i}");
                continue;
            }
            let centre = |sum: u64, size: usize| ((sum as f64 / count as f64 + 0.5) / (size as f64 / 2.0) - 1.0) as f32;
            let (c, r) = (centre(sum_c, w), centre(sum_r, h));
            assert_eq!(got[..3], [c, r, count as f32 / (w * h) as f32 * vt_learning::cube_view::AREA_SCALE], "{path} record {i}");
        }
    }
}
