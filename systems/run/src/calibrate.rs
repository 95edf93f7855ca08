//! Calibration of r_goal (the goal condition r_t ≥ r_goal of §VI-B) for our renderer from
//! demonstrations, by the two methods of [`RGoalMethod`]. Used by `viewteach calibrate` and by
//! `train`, which stores the result in the model (README, "The view-based goal belongs to the
//! model").

use vt_physics::CubeStart;

use crate::demo::Demo;
use crate::learn::demo_rewards;
use crate::scene::{RGoalMethod, Scene};

/// r_goal of one demonstration by `method`, lowered by `margin` (a fraction: r × (1 + margin)).
pub fn r_goal_of(scene: &Scene, d: &Demo, method: RGoalMethod, margin: f32) -> f32 {
    match method {
        RGoalMethod::Tolerance => tolerance_r_goal(scene, d) * (1.0 + margin),
        RGoalMethod::FirstSuccess => calibrated_r_goal(scene, d, margin),
    }
}

/// Same as [`calibrated_r_goal`] (the `first_success` method).
pub fn first_success_r_goal(scene: &Scene, d: &Demo, margin: f32) -> f32 {
    calibrated_r_goal(scene, d, margin)
}

/// r_goal calibrated from a demonstration: the reward (eq. 14) at the first record from which
/// the task's true-state success holds for the rest of the demonstration (pushing: the cube
/// within the goal tolerance; pick-and-place: also lifted, resting on the table with the hand
/// open: [`crate::success::judge`]), so
/// the view-based goal condition means "the demonstration's success was reached", lowered by
/// `margin` (a fraction) so that a policy slightly less exact than the demonstration counts.
pub fn calibrated_r_goal(scene: &Scene, d: &Demo, margin: f32) -> f32 {
    let rewards = demo_rewards(scene, d);
    let max_z: Vec<f32> = (0..d.len())
        .scan(f32::MIN, |m, t| {
            *m = m.max(d.cube_at(t).z);
            Some(*m)
        })
        .collect();
    let ok = |t: usize| {
        let c = d.cube_at(t);
        crate::success::judge(scene, [c.x, c.y, c.z], d.dof_at(t), max_z[t]).success
    };
    let mut first = d.len() - 1;
    for t in (0..d.len()).rev() {
        if ok(t) {
            first = t;
        } else {
            break;
        }
    }
    rewards[first].0 * (1.0 + margin)
}

/// The demonstration's final scene re-rendered with the hand at its final pose x_G and the
/// cube moved by `offset` (metres, world frame) from where the demonstration left it.
pub fn displaced_goal_image(scene: &Scene, d: &Demo, offset: glam::Vec3) -> Vec<u8> {
    goal_scene_image(scene, d, offset, d.dof_at(d.len() - 1))
}

/// The demonstration's final scene re-rendered with the cube moved by `offset` (metres, world
/// frame) from where the demonstration left it and the hand (the multibody hand's own link
/// poses, as the tick renders them) at DOFs `hand`.
pub fn goal_scene_image(scene: &Scene, d: &Demo, offset: glam::Vec3, hand: [f32; vt_core::N_DOF]) -> Vec<u8> {
    use vt_physics::world::{CUBE_SHAPE, SHAPES_PER_EPISODE, build_episode_world, scene_shapes, write_poses};
    let last = d.len() - 1;
    let c = d.cube_at(last);
    let q = &d.cube[last * 7 + 3..last * 7 + 7];
    let ep = build_episode_world(&scene.physics, CubeStart { x: c.x, y: c.y, yaw: 0.0 }, hand);
    let mut poses = vec![vt_core::Pose::default(); SHAPES_PER_EPISODE];
    write_poses(&ep, &mut poses);
    poses[CUBE_SHAPE] = vt_core::Pose { translation: c + offset, rotation: glam::Quat::from_xyzw(q[0], q[1], q[2], q[3]).normalize() };
    let mut image = vec![0u8; scene.camera.pixels()];
    vt_camera::render_frame(&scene.camera.intrinsics(), &scene_shapes(&scene.physics), &poses, &mut image);
    image
}

/// Reward (eq. 14) of [`displaced_goal_image`] against the demonstration's last view I_G.
pub fn displaced_goal_reward(scene: &Scene, d: &Demo, offset: glam::Vec3) -> f32 {
    let di = vt_learning::reward::image_distance(&displaced_goal_image(scene, d, offset), d.frame(d.len() - 1));
    // The hand is at x_G, so D_H = 0.
    vt_learning::reward::reward(scene.reward.alpha_i, scene.reward.alpha_h, di, 0.0)
}

/// The hand-masked goal check ([`vt_learning::masked`]) of goal image `goal_image`, taken with
/// the hand at `goal_dof`, with threshold `r_goal`, in `scene`'s camera and hand.
pub fn hand_masked_check(
    scene: &Scene,
    goal_image: &[u8],
    goal_dof: &[f32; vt_core::N_DOF],
    r_goal: f32,
) -> vt_learning::masked::HandMaskedGoal {
    let (hand, background) = hand_and_empty_table(scene);
    let mut g = vt_learning::masked::HandMaskedGoal::new(
        scene.camera.intrinsics(),
        hand,
        vt_physics::kinematic::KinematicParams::new(&scene.physics),
        goal_image.to_vec(),
        &background,
        goal_dof,
        scene.reward.alpha_i,
    );
    g.r_goal = r_goal;
    g
}

/// The scene's hand boxes (palm and links, in `hand_poses` order) and the empty table as its
/// camera draws it (the fixed boxes alone, the table's pose from any episode world).
fn hand_and_empty_table(scene: &Scene) -> ([vt_core::BoxShape; vt_physics::kinematic::HAND_BOXES], Vec<u8>) {
    use vt_physics::world::{PALM_SHAPE, SHAPES_PER_EPISODE, build_episode_world, scene_shapes, write_poses};
    let shapes = scene_shapes(&scene.physics);
    let hand = std::array::from_fn(|i| shapes.shapes[PALM_SHAPE + i]);
    let ep = build_episode_world(&scene.physics, CubeStart { x: 0.0, y: 0.0, yaw: 0.0 }, [0.0; vt_core::N_DOF]);
    let mut poses = vec![vt_core::Pose::default(); SHAPES_PER_EPISODE];
    write_poses(&ep, &mut poses);
    (hand, vt_camera::StaticLayer::new(&scene.camera.intrinsics(), &shapes, &poses).image)
}

/// What `cube_inputs` networks read beside the frames ([`vt_learning::cube_view`]), in
/// `scene`'s camera and hand.
pub fn cube_view(scene: &Scene) -> vt_learning::cube_view::CubeView {
    let (hand, background) = hand_and_empty_table(scene);
    vt_learning::cube_view::CubeView {
        cam: scene.camera.intrinsics(),
        hand,
        kin: vt_physics::kinematic::KinematicParams::new(&scene.physics),
        background,
    }
}

/// The hand-masked goal of `--components handmask` for demonstration `d`'s goal (its last
/// view and DOFs), its threshold calibrated like [`tolerance_r_goal`]: the highest masked
/// score among the final scene with the cube moved by the tolerance along ±x, ±y (and +z for
/// pick-and-place), the hand at x_G.
pub fn hand_masked_spec(scene: &Scene, d: &Demo) -> crate::model::HandMaskedSpec {
    let last = d.len() - 1;
    let xg = d.dof_at(last);
    let g = hand_masked_check(scene, d.frame(last), &xg, 0.0);
    let tol = scene.goal.tolerance;
    let mut dirs = vec![glam::Vec3::X, -glam::Vec3::X, glam::Vec3::Y, -glam::Vec3::Y];
    if scene.meta.task == vt_core::Task::PickPlace {
        dirs.push(glam::Vec3::Z);
    }
    let r_goal = dirs.into_iter().map(|v| g.score(&displaced_goal_image(scene, d, v * tol), &xg)).fold(f32::MIN, f32::max);
    crate::model::HandMaskedSpec { goal_dof: xg, r_goal }
}

/// [`hand_masked_spec`]'s check, ready to run.
pub fn hand_masked_goal(scene: &Scene, d: &Demo) -> vt_learning::masked::HandMaskedGoal {
    let s = hand_masked_spec(scene, d);
    hand_masked_check(scene, d.frame(d.len() - 1), &s.goal_dof, s.r_goal)
}

/// r_goal from the goal tolerance (`viewteach calibrate --method tolerance`, the default): the
/// highest reward (eq. 14) among the demonstration's final scene with the cube moved by
/// `goal.tolerance` along +x, −x, +y and −y (and, for pick-and-place, lifted by it), the hand
/// at x_G. That is the cube's least visible direction: with r ≥ r_goal the view cannot show a
/// cube a tolerance away from where the demonstration left it, so the view-based goal implies
/// the true-state one for a hand where the demonstration ended (any other hand pose only lowers
/// the reward). Why this and not the demonstration's own reward: under our oblique camera a
/// cube 1 cm off in y changes D_I less than 1 cm in x (README, Fig. 5), and the reward at the
/// demonstration's first successful record (the `first-success` method) let a 3 cm y offset
/// count as a goal.
pub fn tolerance_r_goal(scene: &Scene, d: &Demo) -> f32 {
    tolerance_rewards(scene, d).iter().map(|r| r.1).fold(f32::MIN, f32::max)
}

/// The rewards [`tolerance_r_goal`] takes the highest of: the cube moved by the goal tolerance
/// along each direction, with the direction's name.
pub fn tolerance_rewards(scene: &Scene, d: &Demo) -> Vec<(&'static str, f32)> {
    let tol = scene.goal.tolerance;
    let mut dirs = vec![("+x", glam::Vec3::X), ("-x", -glam::Vec3::X), ("+y", glam::Vec3::Y), ("-y", -glam::Vec3::Y)];
    if scene.meta.task == vt_core::Task::PickPlace {
        dirs.push(("+z", glam::Vec3::Z));
    }
    dirs.into_iter().map(|(name, v)| (name, displaced_goal_reward(scene, d, v * tol))).collect()
}
