//! Every plugin resets what it owns: an episode started afresh through the reset schedule
//! (`vt_core::Reset`) in a world that already ran 100 ticks equals, bit for bit, the same
//! episode in a freshly built world — and keeps equalling it while both run on.

use bevy_app::App;
use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use viewteach::app::scene_start;
use viewteach::learn::train_supervised;
use viewteach::model::{Model, bytes_hash};
use viewteach::rl::{learner_world, reset_slots};
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;
use vt_camera::FrameBatch;
use vt_core::{CubeStart, PoseBatch, Slot, derive_seed};
use vt_learning::explore::Exploration;
use vt_learning::{Episode, LastReward, Trajectory};
use vt_pca::ScoreBatch;
use vt_physics::{Cube, CubeState, Hand, HandCommand, HandState, PhysicsHealth};
use vt_policy::Agent;

fn setup() -> (Scene, Model) {
    let mut scene = Scene::load("scenes/push.toml").unwrap();
    scene.trainer.sl_epochs = 100;
    let demo = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let b = demo.to_bytes().unwrap();
    let m = train_supervised(&scene, &[("push.demo".into(), demo, bytes_hash(&b))], 1, |_, _| {}).unwrap().model;
    (scene, m)
}

/// Everything of every slot that a plugin owns, as plain comparable data.
#[derive(Debug, PartialEq)]
struct SlotState {
    hand: HandState,
    command: HandCommand,
    health: PhysicsHealth,
    cube: CubeState,
    poses: Vec<vt_core::Pose>,
    frame: Vec<u8>,
    scores: Vec<f32>,
    agent: ([f32; 5], Vec<f32>, f32, Vec<f32>, bool),
    episode: Episode,
    trajectory: Trajectory,
    reward: LastReward,
}

fn state(app: &mut App) -> Vec<SlotState> {
    let w = app.world_mut();
    let mut hands: Vec<_> = w
        .query_filtered::<(&Slot, &HandState, &HandCommand, &PhysicsHealth), With<Hand>>()
        .iter(w)
        .map(|(s, h, c, p)| (*s, *h, *c, p.clone()))
        .collect();
    hands.sort_by_key(|h| h.0);
    let mut cubes: Vec<_> = w.query_filtered::<(&Slot, &CubeState), With<Cube>>().iter(w).map(|(s, c)| (*s, *c)).collect();
    cubes.sort_by_key(|c| c.0);
    let mut agents: Vec<_> = w
        .query::<(&Slot, &Agent, &Episode, &Trajectory, &LastReward)>()
        .iter(w)
        .map(|(s, a, e, t, r)| (*s, (a.prev_action, a.action.clone(), a.value, a.input.clone(), a.active), e.clone(), t.clone(), *r))
        .collect();
    agents.sort_by_key(|a| a.0);
    let (poses, frames, scores) = (w.resource::<PoseBatch>(), w.resource::<FrameBatch>(), w.resource::<ScoreBatch>());
    (0..hands.len())
        .map(|s| SlotState {
            hand: hands[s].1,
            command: hands[s].2,
            health: hands[s].3.clone(),
            cube: cubes[s].1,
            poses: poses.row(s).to_vec(),
            frame: frames.frame(s).to_vec(),
            scores: scores.row(s).to_vec(),
            agent: agents[s].1.clone(),
            episode: agents[s].2.clone(),
            trajectory: agents[s].3.clone(),
            reward: agents[s].4,
        })
        .collect()
}

fn restart(app: &mut App, starts: &[CubeStart], seed: u64) {
    reset_slots(app, starts, |s| Some(Exploration::start(0.3, 0.1, 2, Xoshiro256PlusPlus::seed_from_u64(derive_seed(seed, s as u64)))));
}

#[test]
fn a_reset_episode_equals_a_freshly_built_one_bit_for_bit() {
    let (scene, model) = setup();
    let first = [CubeStart { x: 0.01, y: 0.02, yaw: 0.0 }, CubeStart { x: -0.03, y: 0.0, yaw: 0.2 }];
    let second = [CubeStart { x: 0.02, y: -0.01, yaw: 0.1 }, CubeStart { x: 0.0, y: 0.01, yaw: 0.0 }];
    let nets = [0, 0];
    let mut used = learner_world(&scene, &model, vec![model.policy.clone()], &first, &nets);
    restart(&mut used, &first, 1);
    for _ in 0..100 {
        used.update();
    }
    let before = state(&mut used);
    restart(&mut used, &second, 2);
    let after = state(&mut used);
    assert_ne!(before, after, "the reset changed nothing");

    let mut fresh = learner_world(&scene, &model, vec![model.policy.clone()], &second, &nets);
    assert_eq!(after, state(&mut fresh), "a reset world differs from a freshly built one");
    restart(&mut fresh, &second, 2);
    assert_eq!(after, state(&mut fresh), "resetting a fresh world changed it");
    for t in 0..40 {
        used.update();
        fresh.update();
        assert_eq!(state(&mut used), state(&mut fresh), "tick {t} after the reset differs");
    }
}
