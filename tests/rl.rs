//! Reinforcement learning: a short run with several learners in one world, and resume after
//! an interruption ending bit-identical to the uninterrupted run.

mod common;
use common::Scratch;
use std::sync::atomic::{AtomicBool, Ordering};

use viewteach::app::scene_start;
use viewteach::learn::train_supervised;
use viewteach::model::{Model, bytes_hash};
use viewteach::rl::{RlConfig, Run, RunEnd, load_checkpoint, run_rl, run_rl_until};
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;
use vt_learning::explore::EpisodeNoiseSchedule;
use vt_physics::CubeStart;

fn setup() -> (Scene, Model, Vec<viewteach::demo::Demo>) {
    let mut scene = Scene::load("scenes/push.toml").unwrap();
    scene.trainer.sl_epochs = 300;
    scene.trainer.rl_epochs = 3;
    scene.episodes.t_max = 90;
    let demo = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let b = demo.to_bytes().unwrap();
    let m = train_supervised(&scene, &[("push.demo".into(), demo.clone(), bytes_hash(&b))], 1, |_, _| {}).unwrap().model;
    (scene, m, vec![demo])
}

fn config(episodes: usize) -> RlConfig {
    RlConfig {
        episodes,
        learners: 3,
        seed: 7,
        start: CubeStart { x: 0.0, y: 0.02, yaw: 0.0 },
        schedule: EpisodeNoiseSchedule::Normalised,
        checkpoint_every: 0,
    }
}

fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("rl-{name}"))
}

/// The weights have one home (issue 17): the world shares each learner's network while the
/// round's episodes run and lets go of it before the learner retrains, so the retraining
/// writes the same allocation round after round (a copy would move it) and nothing else holds
/// it between rounds.
#[test]
fn each_learners_weights_live_in_one_place_and_train_in_place() {
    let (scene, model, demos) = setup();
    let never = AtomicBool::new(false);
    let mut run = Run::new(&model, config(3));
    let mut homes: Vec<*const vt_policy::Policy> = Vec::new();
    run_rl(&scene, &model, &demos, &mut run, &tmp("home"), &never, |run| {
        let now: Vec<_> = run.learners.iter().map(|l| std::sync::Arc::as_ptr(&l.policy)).collect();
        for (k, l) in run.learners.iter().enumerate() {
            assert_eq!(std::sync::Arc::strong_count(&l.policy), 1, "learner {k}'s weights are held elsewhere after round {}", run.done);
        }
        if !homes.is_empty() {
            assert_eq!(homes, now, "a retraining wrote a copy instead of the learner's weights");
        }
        homes = now;
    })
    .unwrap();
    assert_eq!(run.done, 3);
    assert!(run.learners.iter().all(|l| l.policy.net != model.policy.net), "the learners trained");
}

#[test]
fn learners_explore_differently_and_resume_is_bit_identical() {
    let (scene, model, demos) = setup();
    let never = AtomicBool::new(false);
    let mut full = Run::new(&model, config(6));
    let end = run_rl(&scene, &model, &demos, &mut full, &tmp("full"), &never, |_| {}).unwrap();
    assert_eq!(end, RunEnd::Finished);
    assert_eq!(full.done, 6);
    for l in &full.learners {
        assert_eq!(l.log.len(), 6);
        assert!(l.stopped.is_none());
        assert!(l.policy.net != model.policy.net, "retraining changed the weights");
    }
    assert_ne!(full.learners[0].policy.net, full.learners[1].policy.net, "learners have their own seeds");
    // Exploration is applied: the learners' very first episodes (same SL net, different noise)
    // already differ.
    assert_ne!(full.learners[0].log[0].ret, full.learners[1].log[0].ret, "exploration noise changes the first episode");
    // Episode noise (eq. 16) starts at C and decays; eq. 15 switches σ once the goal is reached.
    assert!(full.learners.iter().all(|l| (l.log[0].sigma_e - scene.exploration.c).abs() < 1e-6 || l.log[0].sigma_e == 0.0));

    // Run in chunks of 2 (as `--until-success` does): eq. 16 keeps counting towards N_max = 6,
    // so the chunked run is the straight run, bit for bit (a chunk end once stood in for N_max).
    // The first chunk is also cut short by `pause` after episode 1 (as `--until-success` does
    // after a goal episode), which must not change the episodes either.
    let mut chunked = Run::new(&model, config(6));
    let chunked_dir = tmp("chunked");
    let end = run_rl_until(&scene, &model, &demos, &mut chunked, &chunked_dir, &never, 2, |_| {}, |r| r.done == 1).unwrap();
    assert_eq!((end, chunked.done), (RunEnd::Finished, 1), "pause stops after the round it is asked for");
    for until in [2, 4, 6] {
        let end = run_rl_until(&scene, &model, &demos, &mut chunked, &chunked_dir, &never, until, |_| {}, |_| false).unwrap();
        assert_eq!((end, chunked.done), (RunEnd::Finished, until));
    }
    for (a, b) in full.learners.iter().zip(&chunked.learners) {
        assert_eq!(a.policy.net, b.policy.net, "weights after chunked run");
        let sig = |l: &viewteach::rl::Learner| l.log.iter().map(|e| (e.sigma, e.sigma_e, e.ret)).collect::<Vec<_>>();
        assert_eq!(sig(a), sig(b), "σ, σ_e and returns of the chunked run");
    }

    // Interrupt after 2 episodes, then resume from the checkpoint.
    let dir = tmp("resumed");
    let stop = AtomicBool::new(false);
    let mut part = Run::new(&model, config(6));
    let end = run_rl(&scene, &model, &demos, &mut part, &dir, &stop, |r| {
        if r.done == 2 {
            stop.store(true, Ordering::SeqCst);
        }
    })
    .unwrap();
    assert_eq!(end, RunEnd::Interrupted);
    assert_eq!(part.done, 2);
    let mut resumed = load_checkpoint(&model, &dir).unwrap();
    assert_eq!(resumed.done, 2);
    let end = run_rl(&scene, &model, &demos, &mut resumed, &dir, &never, |_| {}).unwrap();
    assert_eq!(end, RunEnd::Finished);
    for (a, b) in full.learners.iter().zip(&resumed.learners) {
        assert_eq!(a.policy.net, b.policy.net, "weights after resume");
        assert_eq!(a.trainer.vel, b.trainer.vel, "momentum after resume");
        let strip = |l: &viewteach::rl::Learner| {
            l.log.iter().map(|e| (e.episode, e.ret, e.steps, e.end, e.r_max, e.sigma, e.sigma_e)).collect::<Vec<_>>()
        };
        assert_eq!(strip(a), strip(b), "episode logs after resume");
    }
}

#[test]
fn a_diverging_learner_is_stopped_with_its_reason_while_the_others_go_on() {
    let (scene, model, demos) = setup();
    let never = AtomicBool::new(false);
    let mut run = Run::new(&model, config(4));
    // Learner 1's network blows up: one output weight becomes non-finite.
    std::sync::Arc::make_mut(&mut run.learners[1].policy).net.w2[0] = f32::INFINITY;
    let end = run_rl(&scene, &model, &demos, &mut run, &tmp("diverge"), &never, |_| {}).unwrap();
    assert_eq!(end, RunEnd::Finished);
    let why = run.learners[1].stopped.clone().expect("learner 1 is stopped");
    assert!(why.contains("non-finite"), "reason: {why}");
    for k in [0, 2] {
        assert!(run.learners[k].stopped.is_none(), "learner {k} went on");
        assert_eq!(run.learners[k].log.len(), 4, "learner {k} ran every episode");
        assert!(run.learners[k].policy.net.is_finite());
    }
}

/// Eq. (11) compares a(s_t) with a'(s_t) = a + R_t + R_e of eq. (6). The pushing policy's x
/// action sits at the actuator's +1 limit for most of the episode; if the trajectory kept the
/// clamped action, a' − a would be biased negative there (E[min(R, 0)] = −σ/√(2π) ≈ −0.12 for
/// σ = 0.3), and a negative TD error would push a further past the limit every episode (how
/// TD(λ) runs diverged). The recorded deviations must be the drawn noise: mean ≈ 0, sd ≈ σ.
#[test]
fn recorded_exploration_is_the_drawn_noise_even_at_the_actuator_limit() {
    use bevy_ecs::prelude::*;
    use rand::SeedableRng;
    let (scene, model, _) = setup();
    let sigma = 0.3;
    let mut app = viewteach::learn::build_agent_app(&scene, &model, vec![model.policy.clone()], &[scene_start(&scene)], &[0]);
    {
        let world = app.world_mut();
        let e = world.query_filtered::<Entity, With<vt_policy::Agent>>().single(world).unwrap();
        let ex = vt_learning::explore::Exploration::start(sigma, 0.0, 3, rand::rngs::Xoshiro256PlusPlus::seed_from_u64(11));
        world.entity_mut(e).insert(ex);
    }
    while !viewteach::learn::all_done(&mut app) {
        app.update();
    }
    let world = app.world_mut();
    let traj = world.query::<&vt_learning::Trajectory>().single(world).unwrap().clone();
    let n = traj.rows.len() - 1;
    let dev: Vec<f32> = (0..n).map(|t| traj.taken_actions[t * 3] - traj.mean_actions[t * 3]).collect();
    let saturated = (0..n).filter(|t| traj.mean_actions[t * 3] > 0.9).count();
    assert!(saturated > n / 3, "the x action is near its limit for most of the push ({saturated} of {n})");
    let mean = dev.iter().sum::<f32>() / n as f32;
    let sd = (dev.iter().map(|d| (d - mean).powi(2)).sum::<f32>() / n as f32).sqrt();
    assert!(mean.abs() < 0.08, "mean of a' − a in x = {mean} over {n} steps");
    assert!((sd - sigma).abs() < 0.08, "sd of a' − a in x = {sd}");
}

/// `vsil --components keys`: an exploration with keys makes the hand press keys —
/// every applied Δx is −1, 0 or +1 increment, the rounding of the drawn a' — while the
/// trajectory keeps a' as drawn (eq. 11 and the kept episodes learn from it).
#[test]
fn key_output_rounds_the_explored_action_for_the_hand_and_keeps_it_as_drawn() {
    use bevy_ecs::prelude::*;
    use rand::SeedableRng;
    let (scene, model, _) = setup();
    let mut app = viewteach::learn::build_agent_app(&scene, &model, vec![model.policy.clone()], &[scene_start(&scene)], &[0]);
    {
        let world = app.world_mut();
        let e = world.query_filtered::<Entity, With<vt_policy::Agent>>().single(world).unwrap();
        let ex = vt_learning::explore::Exploration::start(0.3, 0.2, 3, rand::rngs::Xoshiro256PlusPlus::seed_from_u64(5)).with_keys(true);
        world.entity_mut(e).insert(ex);
    }
    while !viewteach::learn::all_done(&mut app) {
        app.update();
    }
    let world = app.world_mut();
    let traj = world.query::<&vt_learning::Trajectory>().single(world).unwrap().clone();
    let p = &model.policy;
    let n = traj.rows.len() - 1;
    let mut fractional = 0;
    for t in 0..n {
        let mut keys = [0f32; 3];
        for j in 0..3 {
            let drawn = traj.taken_actions[t * 3 + j];
            fractional += (drawn.fract().abs() > 0.05) as usize;
            keys[j] = drawn.round();
        }
        assert_eq!(traj.rows[t].delta, p.to_delta(&keys), "step {t}: the hand did not press the rounded keys");
    }
    assert!(fractional > n, "a' is kept as drawn, not rounded ({fractional} fractional of {})", 3 * n);
}
