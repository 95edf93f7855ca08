//! The carry waypoint of pick-and-place (`viewteach::waypoint`, `--components waypoint`): the
//! SL policy of the bundled demonstration slides the cube to the goal from +6 cm (the end image
//! of eq. 14 matches) and picks it from the demonstration's start. Without the waypoint both
//! reach the view-based goal; with it only the pick does, and the waypoint is built from the
//! demonstration's images and hand DOFs alone.

use viewteach::app::scene_start;
use viewteach::learn::{play, play_with, train_supervised};
use viewteach::model::bytes_hash;
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;
use vt_learning::EpisodeStatus;
use vt_physics::CubeStart;

#[test]
fn the_waypoint_tells_a_pick_from_a_slide_by_the_views() {
    let scene = Scene::load("scenes/pick_place.toml").unwrap();
    let start = scene_start(&scene);
    let demo = scripted_demos(&scene, &[start]).remove(0);
    let bytes = demo.to_bytes().unwrap();
    let m = train_supervised(&scene, &[("demo".into(), demo.clone(), bytes_hash(&bytes))], 1, |_, _| {}).unwrap().model;
    let w = viewteach::waypoint::from_demos(&scene, std::slice::from_ref(&demo)).expect("the demonstration lifts the cube");
    // The demonstration's views with the hand lifted while holding: its carry, not its approach.
    let n = scene.camera.pixels();
    assert!((20..60).contains(&(w.images.len() / n)), "{} carrying views", w.images.len() / n);
    // Pushing has nothing to carry.
    let push = Scene::load("scenes/push.toml").unwrap();
    assert!(viewteach::waypoint::from_demos(&push, &scripted_demos(&push, &[scene_start(&push)])).is_none());

    let slide = CubeStart { x: start.x + 0.06, ..start };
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
