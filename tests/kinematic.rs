//! The kinematic hand (`[hand] model = "kinematic"`, issue 16): the physics behaviour of
//! `tests/physics.rs` for the bundled scenes with the kinematic hand, plus what only the
//! kinematic hand needs asserted: finger closure stops at contact, the fingers never pass through
//! the table or each other, the cube is never pushed into the table (penetration bounds), the
//! scripted demonstrator from every start of the 5 × 5 grid, and bit-identical runs with 1 and 2
//! threads.

use std::path::Path;

mod common;
use common::hand::{cube_left_alone, drive, grasp, pd_step_responses, push_sweep, scene_with, start};
use viewteach::scene::Scene;
use vt_core::N_DOF;
use vt_physics::world::{Penetrations, build_episode_world, cube_pose, read_hand_dofs};
use vt_physics::{CubeStart, HandModel};

/// A bundled scene with `model = "kinematic"` in its `[hand]` table.
fn kinematic(name: &str) -> Scene {
    scene_with(name, HandModel::Kinematic)
}

/// Bounds every kinematic run must keep (m): the cube at most 0.5 mm into the table while the
/// hand touches it (its resting depth is about 0.07 mm), the hand at most 4 mm into the cube
/// (each finger stops closing at `grip_depth`, 1 mm, against the cube's pose at the start of the
/// step; the other finger's push then moves the cube: 3.0 mm measured in the grasp, where the
/// multibody hand's fingers go 20 mm deep), not at all into the table, and the fingers not into
/// each other.
fn assert_bounds(what: &str, p: &Penetrations) {
    println!("{what}: deepest penetrations {p:?}");
    assert!(p.cube_table_pressed <= 0.0005, "{what}: cube pressed {} m into the table", p.cube_table_pressed);
    assert!(p.hand_cube <= 0.004, "{what}: hand {} m into the cube", p.hand_cube);
    assert!(p.hand_table <= 1e-5, "{what}: hand {} m into the table", p.hand_table);
    assert!(p.finger_finger <= 1e-5, "{what}: fingers {} m into each other", p.finger_finger);
}

#[test]
fn pd_reaches_each_dof_target_within_tolerance_and_without_overshoot() {
    for r in pd_step_responses(&kinematic("pick_place"), [0.05, 0.05, 0.05, 0.5, 0.3]) {
        assert!(r.drift.iter().all(|&v| v == 0.0), "the DOFs are independent: {:?}", r.drift);
        assert_bounds(r.dof.name(), &r.worst);
    }
}

#[test]
fn cube_left_alone_rests_on_the_table() {
    for name in ["push", "pick_place"] {
        assert_bounds(name, &cube_left_alone(name, &kinematic(name)));
    }
}

#[test]
fn sweeping_the_hand_in_x_pushes_the_cube() {
    assert_bounds("push sweep", &push_sweep(&kinematic("push")));
}

#[test]
fn closing_the_fingers_and_raising_lifts_holds_and_releases_the_cube() {
    // For comparison (not a bound of the multibody hand): how deep its fingers squeeze.
    let mb = grasp(&scene_with("pick_place", HandModel::Multibody));
    println!("multibody grasp: deepest penetrations {:?}", mb.worst);
    let g = grasp(&kinematic("pick_place"));
    assert!(g.closed_alpha < 0.5, "the fingers stopped at the cube, α = {}", g.closed_alpha);
    assert_bounds("grasp", &g.worst);
}

#[test]
fn an_empty_hand_closes_until_the_fingertips_meet_and_no_further() {
    let s = kinematic("pick_place");
    let cfg = &s.physics;
    let mut ep = build_episode_world(cfg, CubeStart { x: 0.3, y: 0.3, yaw: 0.0 }, cfg.hand.initial);
    let mut t = cfg.hand.initial;
    t[4] = cfg.hand.upper[4];
    let worst = drive(&mut ep, cfg, 30, |_| t, |_, _| {});
    let a = read_hand_dofs(&ep)[4];
    println!("empty hand closed to α {a:.4}");
    // The index finger's innermost corner reaches the palm's mid-plane at 0.403 rad.
    assert!((0.40..0.41).contains(&a), "the fingertips of the default hand meet at 0.403 rad, got {a}");
    assert_bounds("empty close", &worst);
}

#[test]
fn the_hand_pressed_down_onto_the_cube_or_the_table_passes_through_neither() {
    // Pick-and-place with the z limit at the table: the hand goes down beside the cube, with a
    // finger over the cube, and onto a bare table, fingers straight and closed.
    let text = kinematic("pick_place").text.replace("lower   = [-0.25, -0.25, 0.066,", "lower   = [-0.25, -0.25, 0.0,");
    let s = Scene::parse(Path::new("low.toml"), &text).unwrap();
    assert_eq!((s.physics.hand.model, s.physics.hand.lower[2]), (HandModel::Kinematic, 0.0));
    let cfg = &s.physics;
    for (label, x, alpha) in
        [("finger on the cube", 0.045, 0.0), ("palm over the cube", 0.0, 0.0), ("bare table", 0.2, 0.0), ("bare table, closed", 0.2, 1.0)]
    {
        let mut hand0 = cfg.hand.initial;
        hand0[0] = x;
        let mut ep = build_episode_world(cfg, start(cfg), hand0);
        let mut t = hand0;
        t[2] = 0.0;
        t[4] = alpha;
        let worst = drive(&mut ep, cfg, 60, |_| t, |_, _| {});
        let q = read_hand_dofs(&ep);
        println!("{label}: hand z {:.4}, cube z {:.4}", q[2], cube_pose(&ep).translation.z);
        assert_bounds(label, &worst);
    }
}

#[test]
fn kinematic_link_poses_match_the_multibody_chain() {
    let mb = scene_with("pick_place", HandModel::Multibody);
    let kin = kinematic("pick_place");
    let mut hand0 = mb.physics.hand.initial;
    hand0[3] = 0.4;
    hand0[4] = 0.25;
    let far = CubeStart { x: 0.3, y: 0.3, yaw: 0.0 };
    let (a, b) = (build_episode_world(&mb.physics, far, hand0), build_episode_world(&kin.physics, far, hand0));
    let mut pa = [vt_core::Pose::IDENTITY; 9];
    let mut pb = pa;
    vt_physics::world::write_poses(&a, &mut pa);
    vt_physics::world::write_poses(&b, &mut pb);
    for i in 2..9 {
        let dt = pa[i].translation.distance(pb[i].translation);
        let dr = 1.0 - pa[i].rotation.dot(pb[i].rotation).abs();
        assert!(dt < 1e-5 && dr < 1e-6, "box {i}: {:?} vs {:?}", pa[i], pb[i]);
    }
}

/// The soak's bound on the cube's depth in the table while the hand touches it (m): 4.3 mm
/// measured for pick-and-place (7.2 mm before the palm rose out of a wedging contact), 0.11 mm
/// for pushing.
const SOAK_PRESSED: f32 = 0.006;

#[test]
fn soak_of_random_actions_has_no_nan_no_explosion_and_no_tunnelling() {
    for name in ["push", "pick_place"] {
        let scene = kinematic(name);
        let r = viewteach::soak::soak(&scene, 256, 60, 3, 128, |_| {});
        println!("{name}: {r:?}");
        assert_eq!(r.episodes, 256);
        assert!(r.clean(), "{name}: {:?}, {} non-finite", r.faults, r.non_finite);
        // End-of-episode states include cubes just dropped from the fingers (a landing, not a
        // press: the press bound is asserted where the hand touches the cube, above).
        assert!(r.min_cube_z > 0.024, "{name}: the cube sank to z = {} (half size 0.025)", r.min_cube_z);
        // Random actions also wedge the cube with a bent finger's slanted face on its top edge
        // and tip it onto a corner, which the hand's limits catch one step late: the soak's
        // bound on the pressed depth is looser than the scenarios' (README, "Hand model").
        let d = &r.deepest;
        assert!(d.hand_table <= 1e-5 && d.finger_finger <= 1e-5, "{name}: {d:?}");
        assert!(d.cube_table_pressed <= SOAK_PRESSED, "{name}: cube pressed {} m into the table", d.cube_table_pressed);
    }
}

#[test]
fn scripted_demos_succeed_from_every_start_of_a_5x5_grid_for_both_tasks() {
    use viewteach::teach::{demo_outcome, scripted_demos};
    for name in ["push", "pick_place"] {
        let scene = kinematic(name);
        let starts = scene.demo.grid(5, 5, scene.physics.cube.yaw);
        let demos = scripted_demos(&scene, &starts);
        let mut lens = Vec::new();
        for (d, s) in demos.iter().zip(&starts) {
            let o = demo_outcome(&scene, d);
            assert!(o.success, "{name} from ({:.3}, {:.3}, yaw {:.2}): {o:?} after {} records", s.x, s.y, s.yaw, d.len());
            lens.push(d.len());
        }
        println!("{name}: records per demo {lens:?}");
        assert!(lens.iter().all(|&l| l < viewteach::teach::MAX_DEMO_STEPS), "{name}: no demo was cut off");
    }
}

/// 64 episodes of the bench sweep, physics and render, on a pool of `threads` threads.
fn run_on(threads: usize, scene: &Scene) -> (Vec<Vec<u8>>, Vec<viewteach::app::EpisodeSnapshot>) {
    use viewteach::app::{build_app, frame, set_commands, snapshot};
    use viewteach::bench::{spread_starts, sweep_action};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let starts = spread_starts(scene, 64);
        let mut app = build_app(scene, &starts);
        for t in 0..90 {
            set_commands(&mut app, &vec![sweep_action(scene, t); starts.len()]);
            app.update();
        }
        ((0..starts.len()).map(|k| frame(&app, k).to_vec()).collect(), snapshot(&mut app))
    })
}

#[test]
fn reruns_are_bit_identical_with_one_and_two_threads() {
    for name in ["push", "pick_place"] {
        let scene = kinematic(name);
        let a = run_on(1, &scene);
        let b = run_on(2, &scene);
        let c = run_on(2, &scene);
        assert_eq!(a.1, b.1, "{name}: states, 1 vs 2 threads");
        assert_eq!(a.0, b.0, "{name}: images, 1 vs 2 threads");
        assert_eq!(b, c, "{name}: rerun");
    }
}

#[test]
fn bad_hand_model_settings_name_the_file_and_key() {
    let text = std::fs::read_to_string("scenes/push.toml").unwrap();
    // Without the scene's own `model` line, so that each case adds one.
    let text: String = text.lines().filter(|l| !l.trim_start().starts_with("model =")).map(|l| format!("{l}\n")).collect();
    let bad = text.replace("[hand]\n", "[hand]\nmodel = \"rigid\"\n");
    let e = Scene::parse(Path::new("bad.toml"), &bad).expect_err("unknown model");
    let msg = e.to_string();
    println!("{msg}");
    assert!(msg.contains("bad.toml") && msg.contains("model") && msg.contains("kinematic"), "{msg}");
    let bad = text.replace("[hand]\n", "[hand]\nmodel = \"kinematic\"\nkinematic = { grip_depth = -0.001 }\n");
    let e = Scene::parse(Path::new("bad.toml"), &bad).expect_err("negative depth");
    let msg = e.to_string();
    println!("{msg}");
    assert!(msg.contains("bad.toml") && msg.contains("hand.kinematic.grip_depth"), "{msg}");
}

/// Kinematic pick-and-place's SL playback (issues 14 and 16): its fingers stop at contact, so
/// the scripted demonstration's last presses of "close" (and of "open") change nothing the
/// network sees. The bundled scene (kinematic since 2026-12-22) gives them the next press that
/// did (`relabel_ineffective = true`) and its playback picks, carries and places the cube from
/// the demonstration's start, by the view-based goal and by the true state. The control: the
/// same scene with each press its own Δx stalls at the cube, closing on it to the time limit
/// (measured, twentieth session, and again with the scene's present settings).
#[test]
fn kinematic_pick_and_place_playback_needs_its_ineffective_presses_relabelled() {
    use viewteach::app::scene_start;
    use viewteach::learn::{play, train_supervised};
    use viewteach::model::bytes_hash;
    let relabel = kinematic("pick_place");
    assert!(relabel.supervised.relabel_ineffective, "the bundled pick-and-place scene relabels its ineffective presses");
    let plain = {
        let text = relabel.text.replace("\nrelabel_ineffective = true\n", "\nrelabel_ineffective = false\n");
        Scene::parse(Path::new("scenes/pick_place.toml"), &text).expect("the control's scene parses")
    };
    assert!(!plain.supervised.relabel_ineffective);
    let start = scene_start(&plain);
    let demo = viewteach::teach::scripted_demos(&plain, &[start]).remove(0);
    // The relabelling alone (no hesitation rule, as `hesitations = "auto"` leaves a single
    // scripted demonstration): it changes some records, and every press it changes moved none
    // of its DOFs by a tenth of its Δx.
    use viewteach::learn::{ActorTargetRule, actor_targets};
    let as_is = actor_targets(&demo, ActorTargetRule::default());
    let relabelled = actor_targets(&demo, ActorTargetRule { ineffective: true, ..ActorTargetRule::default() });
    let changed: Vec<usize> = (0..demo.len()).filter(|&t| as_is[t] != relabelled[t]).collect();
    println!("relabelled records: {changed:?}");
    assert!(!changed.is_empty(), "the kinematic fingers stop at contact: some presses must have had no effect");
    for &t in &changed {
        let (a, x0, x1) = (demo.action_full(t), demo.dof_at(t), demo.dof_at(t + 1));
        assert!((0..N_DOF).all(|k| a[k] == 0.0 || (x1[k] - x0[k]).abs() < 0.1 * a[k].abs()), "record {t} moved the hand");
    }
    let bytes = demo.to_bytes().unwrap();
    let mut got = Vec::new();
    for (label, scene) in [("as recorded", &plain), ("relabelled", &relabel)] {
        let m = train_supervised(scene, &[("k.demo".into(), demo.clone(), bytes_hash(&bytes))], 1, |_, _| {}).unwrap().model;
        let r = &play(scene, &m, &[start]).0[0];
        println!("{label}: {:?} after {} steps, final distance {:.4}", r.status, r.steps, r.final_distance);
        got.push((r.reached_goal(), r.success));
    }
    assert_eq!(got[0], (false, false), "the control: trained on the records as they are, the kinematic playback was expected to stall");
    assert_eq!(got[1], (true, true), "relabelled, the kinematic playback must reach the view-based goal and true success");
}
