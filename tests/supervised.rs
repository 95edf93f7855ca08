//! View-based supervised learning end to end: one scripted demonstration per task → PCA + BPM
//! → noise-free playback from the demonstration's own start succeeds by both notions. Plus
//! model files and their errors.

mod common;
use common::{Scratch, ScratchFile};

use viewteach::app::scene_start;
use viewteach::bench::spread_starts;
use viewteach::demo::Demo;
use viewteach::learn::{play, presses_every_key, teaching_signals, train_supervised};
use viewteach::model::{Model, bytes_hash};
use viewteach::scene::Scene;
use viewteach::teach::scripted_demos;

fn trained(name: &str) -> (Scene, Demo, Model) {
    let scene = Scene::load(format!("scenes/{name}.toml")).unwrap();
    let demo = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let bytes = demo.to_bytes().unwrap();
    let t = train_supervised(&scene, &[(format!("{name}.demo"), demo.clone(), bytes_hash(&bytes))], 1, |_, _| {}).unwrap();
    (scene, demo, t.model)
}

#[test]
fn one_demonstration_per_task_plays_back_successfully_by_both_notions() {
    for name in ["push", "pick_place"] {
        let (scene, demo, model) = trained(name);
        assert!((50..=120).contains(&demo.len()), "{name}: one ~100-step demo, got {}", demo.len());
        let (reports, _) = play(&scene, &model, &[scene_start(&scene)]);
        let r = &reports[0];
        println!("{name}: {:?} after {} steps, return {:.3}, final distance {:.4}", r.status, r.steps, r.ret, r.final_distance);
        assert!(r.reached_goal(), "{name}: view-based goal not reached: {:?}", r.status);
        assert!(r.success, "{name}: true-state success failed, final distance {}", r.final_distance);
    }
}

#[test]
fn tolerance_calibration_separates_a_cube_at_the_goal_from_one_a_tolerance_away() {
    use glam::Vec3;
    use viewteach::commands::{displaced_goal_reward, tolerance_r_goal};
    let scene = Scene::load("scenes/push.toml").unwrap();
    let demo = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let r_goal = tolerance_r_goal(&scene, &demo);
    let tol = scene.goal.tolerance;
    let at = |v: Vec3| displaced_goal_reward(&scene, &demo, v);
    // Re-rendering the recorded final scene reproduces I_G (up to PD lag of the fingers).
    assert!(at(Vec3::ZERO) > -1e-4, "recorded scene re-rendered: {}", at(Vec3::ZERO));
    assert!(at(Vec3::ZERO) > r_goal);
    for v in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y] {
        assert!(at(v * tol) <= r_goal, "cube a tolerance off along {v} reaches r_goal {r_goal}");
        assert!(at(v * 1.5 * tol) < r_goal, "cube 1.5 tolerances off along {v} reaches r_goal {r_goal}");
    }
    // The least visible direction of our oblique camera is y: the threshold comes from it.
    assert_eq!(r_goal, at(Vec3::Y * tol).max(at(-Vec3::Y * tol)));
}

#[test]
fn playback_is_deterministic_and_a_batch_matches_single_runs() {
    let (scene, _, model) = trained("push");
    let starts = spread_starts(&scene, 4);
    let (batch, _) = play(&scene, &model, &starts);
    for (k, s) in starts.iter().enumerate() {
        let (alone, _) = play(&scene, &model, &[*s]);
        assert_eq!(batch[k], alone[0], "episode {k}");
    }
}

fn tmp(name: &str) -> ScratchFile {
    Scratch::file("model", name)
}

#[test]
fn model_files_round_trip_and_bad_ones_give_clear_errors() {
    let (scene, _, model) = trained("push");
    let p = tmp("push.model");
    model.save(&p).unwrap();
    let back = Model::load(&p).unwrap();
    assert_eq!(back, model);
    back.check_matches(&scene, &p).unwrap();

    let good = model.to_bytes().unwrap();
    let bad = |name: &str, bytes: &[u8], needle: &str| {
        let q = tmp(name);
        std::fs::write(&q, bytes).unwrap();
        let e = Model::load(&q).expect_err(name).to_string();
        assert!(e.starts_with(&q.display().to_string()) && e.contains(needle), "{name}: {e}");
    };
    bad("trunc.model", &good[..good.len() - 100], "truncated or corrupt");
    bad("empty.model", &[], "truncated or corrupt");
    let demo_bytes = scripted_demos(&scene, &[scene_start(&scene)]).remove(0).to_bytes().unwrap();
    bad("demo-as-model.model", &demo_bytes, "viewteach-demo");
    let mut nan = model.clone();
    nan.policy.net.w2[3] = f32::NAN;
    bad("nan.model", &nan.to_bytes().unwrap(), "non-finite");
    let mut shape = model.clone();
    shape.policy.active.pop();
    shape.policy.increment.pop();
    bad("dofs.model", &shape.to_bytes().unwrap(), "tensor `w1` has shape");

    // A model does not run in another task's scene.
    let pick = Scene::load("scenes/pick_place.toml").unwrap();
    let e = model.check_matches(&pick, &p).unwrap_err().to_string();
    assert!(e.contains("active DOFs"), "{e}");
}

#[test]
fn int8_projection_costs_little_accuracy_against_f32() {
    // The accuracy cost of the 8-bit projection (README, "PCA precision"): on every frame of the
    // demonstration, the factor scores (in units of √λ₁, as the network sees them) and the
    // network's actions (in key presses) with the int8 path against the f32 path.
    for name in ["push", "pick_place"] {
        let (_, demo, model) = trained(name);
        assert_eq!(model.pca.precision(), vt_pca::Precision::Int8, "{name}: int8 is the default");
        let mut f32_pca = model.pca.clone();
        f32_pca.set_precision(vt_pca::Precision::F32).unwrap();
        let p = &model.policy;
        let (mut s8, mut s32) = (vt_policy::Scratch::new(&p.net), vt_policy::Scratch::new(&p.net));
        let mut x = vec![0f32; p.net.n_in];
        let (mut worst_score, mut worst_action, mut sum_action) = (0f32, 0f32, 0f32);
        for t in 0..demo.len() {
            let w8 = model.pca.project_image(demo.frame(t));
            let w32 = f32_pca.project_image(demo.frame(t));
            for (a, b) in w8.iter().zip(&w32) {
                worst_score = worst_score.max((a - b).abs() * p.score_scale);
            }
            let prev = if t > 0 { demo.action_full(t - 1) } else { [0.0; 5] };
            p.input(&w8, &prev, &[0.0; 5], &[0.0; vt_core::CUBE_VIEW_INPUTS], &mut x);
            p.net.forward(&x, &mut s8);
            p.input(&w32, &prev, &[0.0; 5], &[0.0; vt_core::CUBE_VIEW_INPUTS], &mut x);
            p.net.forward(&x, &mut s32);
            for j in 0..p.n_act() {
                let d = (s8.out[j] - s32.out[j]).abs();
                worst_action = worst_action.max(d);
                sum_action += d;
            }
        }
        let mean_action = sum_action / (demo.len() * p.n_act()) as f32;
        println!(
            "{name}: int8 vs f32 over {} frames: worst score difference {worst_score:.4} √λ₁, actions: worst {worst_action:.4}, mean {mean_action:.5} key presses",
            demo.len()
        );
        assert!(worst_score < 0.05, "{name}: scores moved by {worst_score} √λ₁");
        assert!(worst_action < 0.1, "{name}: an action moved by {worst_action} key presses");
    }
}

#[test]
fn a_model_carries_its_own_r_goal_equal_to_the_bundled_scenes_for_their_bundled_demos() {
    use viewteach::learn::{EpisodeLimits, LimitSource};
    // The scenes' r_goal values were calibrated from these demonstrations (push: tolerance;
    // pick-and-place: first-success, margin −0.6): a model trained on them must carry the same.
    for name in ["push", "pick_place"] {
        let (scene, demo, model) = trained(name);
        let g = model.r_goal.expect("a new model carries r_goal");
        println!("{name}: model r_goal {} ({:?}, margin {}), scene {}", g.r_goal, g.method, g.margin, scene.reward.r_goal);
        assert!((g.r_goal - scene.reward.r_goal).abs() < 1e-5, "{name}: {} vs scene {}", g.r_goal, scene.reward.r_goal);
        // The bundled demonstrations fit the scene's t_max with the 1.3 × margin: unchanged.
        let lim = EpisodeLimits::resolve(&scene, &model);
        assert_eq!((lim.t_max, lim.t_max_from), (scene.episodes.t_max, LimitSource::Scene), "{name}: {} records", demo.len());
        assert!(matches!(lim.r_goal_from, LimitSource::Model(..)));
        // The scene may override either.
        let mut s = scene.clone();
        s.reward.r_goal_override = Some(-0.5);
        s.episodes.t_max_override = Some(7);
        let o = EpisodeLimits::resolve(&s, &model);
        assert_eq!((o.r_goal, o.r_goal_from, o.t_max, o.t_max_from), (-0.5, LimitSource::SceneOverride, 7, LimitSource::SceneOverride));
        assert!(o.warning(&model).is_some(), "an override below the demonstrations' need warns");
        // A model file from before models carried r_goal and t_max still loads and falls back
        // to the scene's values.
        let mut old = model.clone();
        old.r_goal = None;
        old.demo_t_max = None;
        let back = Model::from_bytes(&old.to_bytes().unwrap()).unwrap();
        assert_eq!(back.r_goal, None);
        let f = EpisodeLimits::resolve(&scene, &back);
        assert_eq!((f.r_goal, f.r_goal_from, f.t_max), (scene.reward.r_goal, LimitSource::Scene, scene.episodes.t_max));
    }
}

#[test]
fn a_demonstration_longer_than_t_max_raises_the_models_time_limit() {
    use viewteach::learn::{EpisodeLimits, LimitSource, T_MAX_PER_DEMO_STEP};
    use vt_physics::CubeStart;
    // From y = 2 cm the scripted pushing demonstration pushes sideways first and takes longer
    // than the scene's t_max of 120 actions.
    let scene = Scene::load("scenes/push.toml").unwrap();
    let start = CubeStart { x: 0.0, y: 0.02, yaw: 0.0 };
    let demo = scripted_demos(&scene, &[start]).remove(0);
    assert!(demo.len() - 1 > scene.episodes.t_max, "{} records", demo.len());
    let bytes = demo.to_bytes().unwrap();
    let model = train_supervised(&scene, &[("long.demo".into(), demo.clone(), bytes_hash(&bytes))], 1, |_, _| {}).unwrap().model;
    let need = (T_MAX_PER_DEMO_STEP * (demo.len() - 1) as f64).ceil() as usize;
    assert_eq!(model.demo_t_max, Some(need));
    let lim = EpisodeLimits::resolve(&scene, &model);
    assert_eq!((lim.t_max, lim.t_max_from), (need, LimitSource::Demonstrations));
    assert!(lim.warning(&model).is_none());
    // Playback runs to the model's limit, not the scene's.
    let (r, _) = play(&scene, &model, &[start]);
    assert!(r[0].reached_goal() || r[0].steps == need, "{:?} after {} steps", r[0].status, r[0].steps);
    assert!(r[0].reached_goal() || r[0].steps > scene.episodes.t_max);
}

/// Trains one model per demonstration and plays each back from its own start; returns
/// (label, reached the view-based goal, true success) per demonstration.
fn own_start_playbacks(
    scene: &Scene,
    scripted: &[vt_physics::CubeStart],
    human: &[(vt_physics::CubeStart, u64)],
) -> Vec<(String, bool, bool)> {
    let mut demos: Vec<(String, vt_physics::CubeStart, Demo)> = Vec::new();
    for (s, d) in scripted.iter().zip(scripted_demos(scene, scripted)) {
        demos.push((format!("script ({:+.3}, {:+.3}, yaw {:+.2})", s.x, s.y, s.yaw), *s, d));
    }
    let hs: Vec<_> = human.iter().map(|h| h.0).collect();
    let seeds: Vec<_> = human.iter().map(|h| h.1).collect();
    for ((s, seed), d) in human.iter().zip(viewteach::teach::human_demos(scene, &hs, &seeds)) {
        demos.push((format!("human seed {seed} ({:+.3}, {:+.3}, yaw {:+.2})", s.x, s.y, s.yaw), *s, d));
    }
    demos
        .into_iter()
        .map(|(label, s, d)| {
            let b = d.to_bytes().unwrap();
            let m = train_supervised(scene, &[(label.clone(), d, bytes_hash(&b))], 1, |_, _| {}).unwrap().model;
            let r = &play(scene, &m, &[s]).0[0];
            println!("{}: {label}: {:?} after {} steps, final distance {:.4}", scene.meta.name, r.status, r.steps, r.final_distance);
            (label, r.reached_goal(), r.success)
        })
        .collect()
}

#[test]
fn playback_from_its_own_start_reproduces_sideways_and_human_style_demonstrations() {
    // The fast version: for pushing the two opposite corners of the demo region (forward, then
    // sideways: the scene's push order), one of them also demonstrated sideways-first, and a
    // human-style demonstration from a third corner; for pick-and-place a corner (+3 cm, yaw
    // −0.1) and a human-style one. The whole 3 × 3 grid + 3 human-style demonstrations per task,
    // in both push orders, is the ignored test below (about a minute).
    let push = Scene::load("scenes/push.toml").unwrap();
    let g = push.demo.grid(3, 3, 0.0);
    let pick = Scene::load("scenes/pick_place.toml").unwrap();
    let gp = pick.demo.grid(3, 3, 0.0);
    let mut all = own_start_playbacks(&push, &[g[0], g[8]], &[(g[6], 3)]);
    all.extend(own_start_playbacks(&sideways_first(&push), &[g[8]], &[]));
    all.extend(own_start_playbacks(&pick, &[gp[2]], &[(gp[4], 2)]));
    for (label, goal, success) in &all {
        assert!(*goal && *success, "{label}: view-based goal {goal}, true success {success}");
    }
}

/// The scene with its pushing demonstrator correcting y before x (the earlier script).
fn sideways_first(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.demo.push_order = vt_teaching::script::PushOrder::SidewaysFirst;
    s
}

#[test]
#[ignore = "about a minute in release: cargo test --release --test supervised -- --ignored"]
fn playback_from_its_own_start_reproduces_every_grid_and_human_style_demonstration() {
    let push = Scene::load("scenes/push.toml").unwrap();
    for (name, scene) in [
        ("push", push.clone()),
        ("push sideways-first", sideways_first(&push)),
        ("pick_place", Scene::load("scenes/pick_place.toml").unwrap()),
    ] {
        let g = scene.demo.grid(3, 3, scene.physics.cube.yaw);
        let r = own_start_playbacks(&scene, &g, &[(g[2], 1), (g[4], 2), (g[6], 3)]);
        for (label, goal, success) in &r {
            assert!(*success, "{name} {label}: no true success");
            // Pick-and-place (the kinematic hand since 2026-12-22) reproduces all 12. With the
            // multibody hand (`tests/scenes/pick_place_multibody.toml`) two playbacks, scripted
            // from (−3 cm, yaw +0.1) and human-style seed 1 from (+3 cm, yaw −0.1), placed the
            // cube one x press short of or past where their demonstrations placed it and ended
            // with the hand low at t_max, their view short of r_goal (docs/experiments.md).
            // Pushing's (0, +3 cm) playback stalled at the start of its demonstration's retreat
            // with 1,500 epochs (one record off by more than ½ press) until the scene set
            // `sl_max_epochs` (2026-12-25): the test below.
            assert!(*goal, "{name} {label}: view-based goal not reached");
        }
    }
}

/// Several scripted pick-and-place demonstrations (x = −2, 0, +2 cm): the scene-start one waits
/// one record above the cube before descending, the others wait after moving over it, and the
/// network cannot tell those views apart. With their waits relabelled (the scene's `[learning]
/// hesitations = "all"`; `auto` does it too for several demonstrations) one model plays each back
/// from its own start to a true pick; kept as recorded (`human`), at least one playback stalls
/// where the demonstrations waited (measured: all three, hand never moves).
#[test]
fn several_scripted_pick_and_place_demonstrations_train_one_model_that_reproduces_each() {
    let mut scene = Scene::load("scenes/pick_place.toml").unwrap();
    let s0 = scene_start(&scene);
    let starts: Vec<_> = [-0.02f32, 0.0, 0.02].iter().map(|&x| vt_physics::CubeStart { x, ..s0 }).collect();
    let demos: Vec<(String, Demo, String)> = scripted_demos(&scene, &starts)
        .into_iter()
        .enumerate()
        .map(|(i, d)| {
            let h = bytes_hash(&d.to_bytes().unwrap());
            (format!("demo-{i}"), d, h)
        })
        .collect();
    let ends = |scene: &Scene| {
        let m = train_supervised(scene, &demos, 1, |_, _| {}).unwrap().model;
        play(scene, &m, &starts).0.iter().map(|r| r.success).collect::<Vec<bool>>()
    };
    assert!(scene.supervised.hesitations.scripted(3), "the scene relabels the waits of several scripted demonstrations");
    assert_eq!(ends(&scene), vec![true; 3], "one model, three demonstrations, each reproduced");
    scene.supervised.hesitations = viewteach::scene::Hesitations::Human;
    assert!(ends(&scene).contains(&false), "the waits no longer alias: this test no longer shows why `auto` relabels them");
}

/// Five scripted pushing demonstrations spread over the demo region (two corners, the centre,
/// and (±1.5, ±1.5) cm: five different y offsets and five x) train one model whose SL region on
/// the scene's default grid (81 poses) is at least 3× the one bundled demonstration's (measured:
/// 37 against 9; README, "Several demonstrations"). The control: the same starts demonstrated
/// sideways-first (the earlier script) stay near the one-demonstration region (measured: 10–14),
/// so the forward-first order, not the number of demonstrations alone, is what widens it.
#[test]
fn five_pushing_demonstrations_over_the_demo_region_triple_the_sl_region() {
    let mut scene = Scene::load("scenes/push.toml").unwrap();
    assert_eq!(scene.demo.push_order, vt_teaching::script::PushOrder::ForwardFirst);
    let grid = viewteach::eval::Grid::default_for(&scene);
    let starts: Vec<vt_physics::CubeStart> = [(-0.03, 0.03), (-0.015, -0.015), (0.0, 0.0), (0.015, 0.015), (0.03, -0.03)]
        .iter()
        .map(|&(x, y)| vt_physics::CubeStart { x, y, yaw: 0.0 })
        .collect();
    let region = |scene: &Scene, starts: &[vt_physics::CubeStart]| {
        let demos: Vec<(String, Demo, String)> = scripted_demos(scene, starts)
            .into_iter()
            .enumerate()
            .map(|(i, d)| (format!("push-{i}"), d.clone(), bytes_hash(&d.to_bytes().unwrap())))
            .collect();
        let m = train_supervised(scene, &demos, 1, |_, _| {}).unwrap().model;
        let r = viewteach::eval::evaluate(scene, &m, &grid.starts(scene), "model");
        r.iter().filter(|r| r.success).count()
    };
    let one = region(&scene, &[scene_start(&scene)]);
    let five = region(&scene, &starts);
    println!("SL region: one demonstration {one}, five forward-first {five} of 81");
    assert!(one > 0, "the bundled demonstration's model succeeds nowhere");
    assert!(five >= 3 * one, "five demonstrations: {five} of 81, one: {one}");
    scene.demo.push_order = vt_teaching::script::PushOrder::SidewaysFirst;
    let sideways = region(&scene, &starts);
    println!("five sideways-first {sideways} of 81");
    assert!(
        sideways < 3 * one,
        "sideways-first demonstrations now widen the region too ({sideways}): this test no longer shows why forward-first is the default"
    );
}

/// `[learning] prev_action = "executed"` (issue 14): a press against a DOF's limit enters the
/// next input as a_{t−1} = 0, in the teaching signals (replayed from the recording's initial
/// targets) and in the world alike; presses within the limits keep their bits. Fails if either
/// side feeds the commanded Δx.
#[test]
fn the_executed_previous_action_is_zero_for_a_press_against_a_limit_in_demos_and_in_the_world() {
    use viewteach::learn::previous_actions;
    use vt_core::Dof;
    use vt_policy::PrevAction;
    let mut scene = Scene::load("scenes/pick_place.toml").unwrap();
    scene.network.prev_action = PrevAction::Executed;
    let hand = scene.physics.hand.clone();
    let al = Dof::Alpha.index();
    let inc = hand.increment[al];
    let d = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    assert_eq!(d.hand_initial[al], hand.lower[al], "the hand starts open, at α's lower limit");
    // The recording with its first three records pressing "open" at the limit.
    let mut pressed = d.clone();
    let (a, ja) = (d.active.len(), d.active.iter().position(|x| *x == Dof::Alpha).unwrap());
    for t in 0..3 {
        pressed.actions[t * a..(t + 1) * a].fill(0.0);
        pressed.actions[t * a + ja] = -inc;
    }
    let cmd = previous_actions(&scene, &pressed, PrevAction::Commanded);
    let exe = previous_actions(&scene, &pressed, PrevAction::Executed);
    assert_eq!((cmd[0], exe[0]), ([0.0; 5], [0.0; 5]), "no previous action at the first record");
    for t in 1..4 {
        assert_eq!((cmd[t][al], exe[t][al]), (-inc, 0.0), "record {t}");
    }
    // Elsewhere the two differ only where the target sat against a limit.
    let mut target = d.hand_initial;
    for t in 1..pressed.len() {
        let c = pressed.action_full(t - 1);
        for k in 0..5 {
            let inside = (hand.lower[k]..=hand.upper[k]).contains(&(target[k] + c[k]));
            assert!(inside == (exe[t][k].to_bits() == cmd[t][k].to_bits()) || c[k] == 0.0, "record {t}, DOF {k}");
        }
        target = vt_physics::clamped_targets(&hand, &scene.physics.active_mask(), &target, &c);
    }
    // The world: a network that always presses "open" sees a_{t−1} = 0 with `executed`, −1
    // key with `commanded`.
    let m = train_supervised(&scene, &[("d".into(), d.clone(), bytes_hash(&d.to_bytes().unwrap()))], 1, |_, _| {}).unwrap().model;
    for (kind, want) in [(PrevAction::Executed, 0.0f32), (PrevAction::Commanded, -1.0)] {
        let mut model = m.clone();
        model.policy.prev_action = kind;
        model.policy.net.b2[ja] = -50.0;
        let mut app = viewteach::learn::build_agent_app(&scene, &model, vec![model.policy.clone()], &[scene_start(&scene)], &[0]);
        for _ in 0..6 {
            app.update();
        }
        let world = app.world_mut();
        let traj = world.query::<&vt_learning::Trajectory>().single(world).unwrap().clone();
        let n_in = model.policy.net.n_in;
        let col = model.policy.n_pc() + ja;
        assert!(traj.rows.len() >= 5);
        for t in 1..traj.rows.len() {
            assert_eq!(traj.rows[t - 1].delta[al], -inc, "{kind:?}: the network pressed open at record {}", t - 1);
            assert_eq!(traj.inputs[t * n_in + col], want, "{kind:?}: a_(t-1) of α at record {t}");
        }
    }
}

/// `[learning] goal_max_alpha` (pick-and-place's 0.09): the view-based goal also asks that the
/// fingers be open, α ≤ the bound (the hand's own DOF). With the goal 6 cm from the start the
/// kinematic playback reaches r_goal while lowering the still-held cube (measured: step 41, the
/// cube 3 cm above the table); with the bound the same model goes on to place it, and both
/// notions agree. The control is the same model and scene without the bound.
#[test]
fn the_goal_waits_for_open_fingers_when_the_scene_bounds_alpha() {
    let text = std::fs::read_to_string("scenes/pick_place.toml").unwrap();
    assert!(text.contains("\nposition = [0.12, 0.0]\n"), "the bundled goal");
    let gated =
        Scene::parse(std::path::Path::new("near.toml"), &text.replace("\nposition = [0.12, 0.0]\n", "\nposition = [0.06, 0.0]\n")).unwrap();
    assert_eq!(gated.reward.goal_max_alpha, Some(0.09));
    let mut free = gated.clone();
    free.reward.goal_max_alpha = None;
    let s = [scene_start(&gated)];
    let d = scripted_demos(&gated, &s).remove(0);
    let m = train_supervised(&gated, &[("near.demo".into(), d.clone(), bytes_hash(&d.to_bytes().unwrap()))], 1, |_, _| {}).unwrap().model;
    let r = &play(&free, &m, &s).0[0];
    println!("without the bound: {:?} after {} steps, true success {}", r.status, r.steps, r.success);
    assert!(
        r.reached_goal() && !r.success,
        "without the bound the held cube was expected to count as the goal: {:?} after {} steps",
        r.status,
        r.steps
    );
    let r = &play(&gated, &m, &s).0[0];
    println!("with it: {:?} after {} steps, true success {}", r.status, r.steps, r.success);
    assert!(r.reached_goal() && r.success, "with the bound: {:?} after {} steps, true success {}", r.status, r.steps, r.success);
}

/// `[learning] sl_max_epochs` (pushing's 3,000): `train` on one demonstration fits on past
/// `sl_epochs` until the network presses every record's keys. The control: pushing's scripted demonstration from
/// (0, +3 cm) with exactly `sl_epochs` (1,500) leaves a record off by more than ½ press, and its
/// playback stalls short of the view-based goal; with the check it presses every key and its
/// playback reaches the goal by both notions. A demonstration that fits within `sl_epochs`
/// (the bundled one) keeps its weights bit for bit.
#[test]
fn train_fits_on_until_the_network_presses_every_key_of_its_demonstration() {
    let scene = Scene::load("scenes/push.toml").unwrap();
    let max = scene.supervised.max_epochs.expect("pushing sets sl_max_epochs");
    let mut fixed = scene.clone();
    fixed.supervised.max_epochs = None;
    let train = |s: &Scene, d: &Demo| {
        train_supervised(s, &[("d.demo".into(), d.clone(), bytes_hash(&d.to_bytes().unwrap()))], 1, |_, _| {}).unwrap().model
    };
    let start = vt_physics::CubeStart { x: 0.0, y: 0.03, ..scene_start(&scene) };
    let demo = scripted_demos(&scene, &[start]).remove(0);
    let keys = |m: &Model| presses_every_key(&m.policy, &teaching_signals(&scene, &m.pca, &m.policy, std::slice::from_ref(&demo)));
    let (a, b) = (train(&fixed, &demo), train(&scene, &demo));
    assert_eq!(a.loss_curve.len(), scene.trainer.sl_epochs);
    assert!(!keys(&a), "the control: {} epochs now press every key of the (0, +3 cm) demonstration", scene.trainer.sl_epochs);
    let (ra, _) = play(&scene, &a, &[start]);
    assert!(!ra[0].reached_goal(), "the control: the fixed-epoch playback now reaches the view-based goal");
    let n = b.loss_curve.len();
    assert!(n > scene.trainer.sl_epochs && n <= max, "{n} epochs");
    assert!(keys(&b), "{n} epochs and still a record off by more than half a press");
    let (rb, _) = play(&scene, &b, &[start]);
    println!("(0, +3 cm): {n} epochs; playback {:?} after {} steps, final distance {:.4}", rb[0].status, rb[0].steps, rb[0].final_distance);
    assert!(rb[0].reached_goal() && rb[0].success, "{:?}, final distance {}", rb[0].status, rb[0].final_distance);
    let bundled = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let (c, d) = (train(&fixed, &bundled), train(&scene, &bundled));
    assert_eq!(d.loss_curve.len(), scene.trainer.sl_epochs);
    assert!(c.policy.net == d.policy.net && c.pca == d.pca, "the bundled demonstration's model changed");
    // Several demonstrations keep sl_epochs (the check over-fitted them; README, "Choices").
    let both: Vec<(String, Demo, String)> = [&demo, &bundled]
        .iter()
        .enumerate()
        .map(|(i, d)| (format!("d{i}.demo"), (*d).clone(), bytes_hash(&d.to_bytes().unwrap())))
        .collect();
    let several = train_supervised(&scene, &both, 1, |_, _| {}).unwrap().model;
    assert_eq!(several.loss_curve.len(), scene.trainer.sl_epochs);
}
