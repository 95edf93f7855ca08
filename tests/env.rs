//! The batched step API of `viewteach::env` (what the Python package drives): a demonstration's
//! actions replayed through it reproduce the demonstration's frames and end at the view-based
//! goal; next-step autoreset; masked resets touch no other slot; starts drawn per (seed, slot,
//! episode).

use viewteach::env::{EnvOutput, Goal, Starts, VecEnv};
use viewteach::scene::Scene;

fn push() -> Scene {
    Scene::load("scenes/push.toml").unwrap()
}

#[test]
fn scripted_actions_reproduce_the_demo_and_reach_the_goal() {
    let scene = push();
    let start = viewteach::app::scene_start(&scene);
    let demo = viewteach::teach::scripted_demos(&scene, &[start]).remove(0);
    let mut env = VecEnv::new(&scene, 1, Goal::from_demo(&demo), Starts::Fixed(vec![start]), 0).unwrap();
    let mut out = EnvOutput::new(1);
    env.reset(None, None, &mut out).unwrap();
    // The engine's episodes begin with one zero-action tick.
    env.step(&[0.0; 3], &mut out).unwrap();
    assert_eq!(env.frames(), demo.frame(0));
    let inc = env.increment().to_vec();
    for t in 0..demo.len() - 1 {
        let a: Vec<f32> = (0..3).map(|j| demo.actions[t * 3 + j] / inc[j]).collect();
        env.step(&a, &mut out).unwrap();
        assert_eq!(env.frames(), demo.frame(t + 1), "frame {}", t + 1);
        assert!(!out.truncated[0]);
        if out.terminated[0] {
            break;
        }
    }
    assert!(out.terminated[0] && out.reward[0] >= scene.reward.r_goal && out.success[0]);
}

#[test]
fn next_step_autoreset_and_masked_reset() {
    let mut scene = push();
    scene.episodes.t_max = 3;
    let starts = vec![viewteach::app::scene_start(&scene); 2];
    let goal = Goal { image: vec![0; scene.camera.pixels()], hand: [0.0; 3] };
    let mut env = VecEnv::new(&scene, 2, goal, Starts::Fixed(starts), 0).unwrap();
    let mut out = EnvOutput::new(2);
    env.reset(None, None, &mut out).unwrap();
    let first = env.frames().to_vec();
    for t in 1..=3 {
        env.step(&[1.0; 6], &mut out).unwrap();
        assert_eq!(out.t, vec![t, t]);
        assert_eq!(out.truncated, vec![t == 3; 2]);
    }
    env.step(&[1.0; 6], &mut out).unwrap();
    assert_eq!(env.frames(), &first[..], "the step after the end returns the new episode's first view");
    assert_eq!((out.t.clone(), out.reward.clone(), out.truncated.clone()), (vec![0, 0], vec![0.0, 0.0], vec![false, false]));
    env.step(&[1.0; 6], &mut out).unwrap();
    let moved = env.frames().to_vec();
    env.reset(None, Some(&[true, false]), &mut out).unwrap();
    let n = scene.camera.pixels();
    assert_eq!(&env.frames()[..n], &first[..n]);
    assert_eq!(&env.frames()[n..], &moved[n..], "a masked reset leaves the other slot alone");
    assert_eq!(out.t, vec![0, 1]);
    assert!(env.step(&[1.0; 5], &mut out).is_err(), "wrong action count");
}

#[test]
fn region_starts_depend_on_seed_slot_and_episode_only() {
    let scene = push();
    let goal = Goal { image: vec![0; scene.camera.pixels()], hand: [0.0; 3] };
    let starts = |n: usize, seed: u64| {
        let mut env = VecEnv::new(&scene, n, goal.clone(), Starts::Region, seed).unwrap();
        let mut out = EnvOutput::new(n);
        env.reset(None, None, &mut out).unwrap();
        let a = out.start.clone();
        env.reset(None, None, &mut out).unwrap();
        (a, out.start.clone())
    };
    let (a3, b3) = starts(3, 9);
    let (a2, b2) = starts(2, 9);
    assert_eq!(&a3[..2], &a2[..], "slot k's draws do not depend on the batch size");
    assert_eq!(&b3[..2], &b2[..]);
    assert_ne!(a3, b3, "each episode draws anew");
    assert_ne!(starts(3, 10).0, a3);
    let d = &scene.demo;
    assert!(a3.iter().all(|s| (d.x_range[0]..=d.x_range[1]).contains(&s.x) && (d.y_range[0]..=d.y_range[1]).contains(&s.y)));
}
