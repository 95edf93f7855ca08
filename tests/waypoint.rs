//! The carry waypoint of pick-and-place (`viewteach::waypoint`, `--components waypoint`): the
//! SL policy of the multibody scene's demonstration (`tests/scenes/pick_place_multibody.toml`,
//! the bundled scene until 2026-12-22) slides the cube to the goal from +4 cm, yaw −0.05 (the
//! end image of eq. 14 matches; +6 cm before the scene relabelled its waits, 2026-12-21) and
//! picks it from the demonstration's start. Without the waypoint both
//! reach the view-based goal; with it only the pick does, and the waypoint is built from the
//! demonstration's images and hand DOFs alone.

use viewteach::app::scene_start;
use viewteach::learn::{play, play_with, train_supervised};
use viewteach::model::bytes_hash;
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;
use vt_learning::EpisodeStatus;
use vt_physics::CubeStart;

/// The bundled pick-and-place scene, its start, the scripted demonstration from there, the SL
/// model trained on it and its carry waypoint.
fn one_demonstration() -> (Scene, CubeStart, viewteach::demo::Demo, viewteach::model::Model, vt_learning::Waypoint) {
    one_demonstration_in("scenes/pick_place.toml")
}

/// [`one_demonstration`] in the scene file `path`.
fn one_demonstration_in(path: &str) -> (Scene, CubeStart, viewteach::demo::Demo, viewteach::model::Model, vt_learning::Waypoint) {
    let scene = Scene::load(path).unwrap();
    let start = scene_start(&scene);
    let demo = scripted_demos(&scene, &[start]).remove(0);
    let bytes = demo.to_bytes().unwrap();
    let m = train_supervised(&scene, &[("demo".into(), demo.clone(), bytes_hash(&bytes))], 1, |_, _| {}).unwrap().model;
    let w = viewteach::waypoint::from_demos(&scene, std::slice::from_ref(&demo)).expect("the demonstration lifts the cube");
    (scene, start, demo, m, w)
}

/// Slot s of `app` replays `demo` shifted by `shifts[s]` x presses, noise-free, in keys.
fn replay_shifts(app: &mut bevy_app::App, demo: &viewteach::demo::Demo, m: &viewteach::model::Model, shifts: &[i32]) {
    use rand::SeedableRng;
    viewteach::learn::explore_with(app, |s| {
        let keys = viewteach::sil::replay_keys(demo, &m.policy.increment, shifts[s]);
        let rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
        vt_learning::explore::Exploration::start(0.0, 0.0, 3, rng).with_keys(true).with_replay(Some(keys))
    });
}

#[test]
fn the_waypoint_tells_a_pick_from_a_slide_by_the_views() {
    // The kinematic scene's SL policy (since 2026-12-22) slides to a view-based goal from no
    // start of the grid or of x −5 … +10 cm in 1 cm steps (measured), so the slide comes from
    // the scene as it was, with the multibody hand.
    let (scene, start, _demo, m, w) = one_demonstration_in("tests/scenes/pick_place_multibody.toml");
    // The demonstration's views with the hand lifted while holding: its carry, not its approach.
    let n = scene.camera.pixels();
    assert!((20..60).contains(&(w.images.len() / n)), "{} carrying views", w.images.len() / n);
    // Pushing has nothing to carry.
    let push = Scene::load("scenes/push.toml").unwrap();
    assert!(viewteach::waypoint::from_demos(&push, &scripted_demos(&push, &[scene_start(&push)])).is_none());

    // The grid pose where this SL model reaches the view-based goal without a pick (`viewteach
    // eval`: 55 steps, 0.38 cm from the goal, never lifted).
    let slide = CubeStart { x: start.x + 0.04, yaw: start.yaw - 0.05, ..start };
    let (plain, _) = play(&scene, &m, &[start, slide]);
    let (gated, _) = play_with(&scene, &m, &[start, slide], Some(&w));
    // Without the waypoint: both end at the view-based goal; only the pick succeeds truly.
    assert_eq!(plain[0].status, EpisodeStatus::Goal);
    assert_eq!(plain[1].status, EpisodeStatus::Goal, "the slide the waypoint is for no longer happens: re-pick the start");
    assert!(plain[0].success && !plain[1].success);
    // With it: the pick still ends at the goal (same steps), the slide does not.
    assert_eq!(gated[0].status, EpisodeStatus::Goal);
    assert_eq!(gated[0].steps, plain[0].steps);
    assert!(gated[0].success);
    assert_ne!(gated[1].status, EpisodeStatus::Goal, "a slide passed the waypoint");
    // A waypoint no view can pass turns the pick's goal off too: the gate is what decides.
    let never = vt_learning::Waypoint { max_distance: -1.0, ..w.clone() };
    let (none, _) = play_with(&scene, &m, &[start], Some(&never));
    assert_ne!(none[0].status, EpisodeStatus::Goal);
}

/// `vsil --components replay` (`viewteach::sil::replay_keys`): a replay of the demonstration
/// shifted by the right number of x presses picks from a start the SL policy fails from, and the
/// view-based goal (after the waypoint) says so; the unshifted replay from there does not reach
/// it. The schedule's x presses sum to the demonstration's, so the hand ends where it did.
#[test]
fn a_replay_shifted_toward_the_cube_picks_where_the_sl_policy_does_not() {
    let (scene, start, demo, m, w) = one_demonstration();
    let inc = &m.policy.increment;
    let ix = m.policy.active.iter().position(|d| *d == vt_core::Dof::X).unwrap();
    let x_sum = |k: &[[f32; vt_core::N_DOF]]| k.iter().map(|k| k[ix]).sum::<f32>();
    let recorded = viewteach::sil::replay_keys(&demo, inc, 0);
    for n in [-4, 3] {
        let k = viewteach::sil::replay_keys(&demo, inc, n);
        assert_eq!(x_sum(&k), x_sum(&recorded), "n = {n}: the hand ends at the demonstration's x");
        assert!(k[..n.unsigned_abs() as usize].iter().all(|k| k[ix] == n.signum() as f32), "n = {n}: the shift comes first");
    }
    let off = CubeStart { x: start.x - 0.02, ..start };
    let (sl, _) = play_with(&scene, &m, &[off], Some(&w));
    assert!(!sl[0].success && sl[0].status != EpisodeStatus::Goal, "the SL policy now picks from −2 cm: re-pick the start");
    // n = −4 presses = −2 cm; n = 0 is the demonstration as recorded.
    let shifts = [-4, 0];
    let mut app = viewteach::learn::build_agent_app(&scene, &m, vec![m.policy.clone()], &[off, off], &[0, 0]);
    app.insert_resource(w);
    replay_shifts(&mut app, &demo, &m, &shifts);
    let r = viewteach::learn::run_episodes(&mut app, &scene);
    assert_eq!(r[0].status, EpisodeStatus::Goal, "the shifted replay reaches the view-based goal");
    assert!(r[0].success, "and picks: {} m off", r[0].final_distance);
    assert!(r[1].status != EpisodeStatus::Goal && !r[1].success, "the unshifted replay misses the offset cube");
}

/// `vsil --components distill` (`viewteach::sil::distill`): the goal episodes a learner kept —
/// here two replays shifted toward cubes at −2 and +2 cm, recorded with their frames as a run
/// records them — refit the PCA basis and the network as `train` fits several
/// demonstrations, and the fitted policy then picks from both starts, which the SL policy does
/// not. The controls: the same fit on the demonstration alone, and on the episodes with their
/// keys reversed (the sign-flipped update), pick from neither.
#[test]
fn distill_fits_the_replays_that_picked_and_then_picks_from_their_starts() {
    use std::sync::atomic::AtomicBool;
    let (scene, start, demo, m, w) = one_demonstration();
    let offs = [CubeStart { x: start.x - 0.02, ..start }, CubeStart { x: start.x + 0.02, ..start }];
    let (sl, _) = play_with(&scene, &m, &offs, Some(&w));
    assert!(sl.iter().all(|r| !r.success), "the SL policy now picks from ±2 cm: re-pick the starts");
    let mut app = viewteach::learn::build_agent_app(&scene, &m, vec![m.policy.clone()], &offs, &[0, 0]);
    app.insert_resource(w.clone());
    app.insert_resource(vt_learning::RecordFrames(true));
    let shifts = [-4, 4];
    replay_shifts(&mut app, &demo, &m, &shifts);
    let r = viewteach::learn::run_episodes(&mut app, &scene);
    assert!(r.iter().all(|r| r.status == EpisodeStatus::Goal && r.success), "both replays pick: {r:?}");
    let world = app.world_mut();
    let mut trajs: Vec<(usize, vt_learning::Trajectory)> =
        world.query::<(&vt_core::Slot, &vt_learning::Trajectory)>().iter(world).map(|(s, t)| (s.index(), t.clone())).collect();
    trajs.sort_by_key(|t| t.0);
    assert!(trajs.iter().all(|(_, t)| t.frames.len() == t.rows.len() * scene.camera.pixels()), "one frame per recorded row");
    let stop = AtomicBool::new(false);
    let fitted = |sign: f32, with_episodes: bool| {
        let seen: Vec<viewteach::sil::Seen> =
            trajs.iter().filter(|_| with_episodes).map(|(_, t)| viewteach::sil::Seen::of(t, &m.policy.active, sign).unwrap()).collect();
        let refs: Vec<&viewteach::sil::Seen> = seen.iter().collect();
        let f = viewteach::sil::distill(&scene, std::slice::from_ref(&demo), 1, &refs, 7, &stop).unwrap();
        let mut dm = m.clone();
        dm.pca = f.pca;
        dm.policy = f.policy;
        play_with(&scene, &dm, &[start, offs[0], offs[1]], Some(&w)).0
    };
    let d = fitted(1.0, true);
    assert!(d.iter().all(|r| r.success), "distilled: picks from the demonstration's start and both offsets: {d:?}");
    let alone = fitted(1.0, false);
    assert!(alone[0].success && !alone[1].success && !alone[2].success, "the demonstration alone: {alone:?}");
    let flipped = fitted(-1.0, true);
    assert!(!flipped[1].success && !flipped[2].success, "the reversed keys must not teach the picks: {flipped:?}");
    // `[learning] vsil_hidden`: distill's networks take their own width, apart from SL's.
    let mut narrow = scene.clone();
    narrow.vsil.hidden = Some(37);
    let f = viewteach::sil::distill(&narrow, std::slice::from_ref(&demo), 1, &[], 7, &stop).unwrap();
    assert_eq!((f.policy.net.n_hidden, m.policy.net.n_hidden), (37, scene.network.n_hidden));
}
