//! The view-based self-imitation learner (`--algo vsil`, `viewteach::sil`): that it learns
//! (and that a broken update does not), that it never reads the cube's true pose, and that
//! its runs are reproducible.

use std::sync::atomic::AtomicBool;

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use viewteach::app::scene_start;
use viewteach::eval::Grid;
use viewteach::learn::train_supervised;
use viewteach::model::bytes_hash;
use viewteach::scene::{Scene, SecondAxis};
use viewteach::sil::{Components, Finished, SilConfig, SilLearner, SilRun, Update, run_sil, update_learner};
use viewteach::teach::scripted_demos;
use vt_core::N_DOF;
use vt_learning::explore::{EpisodeNoiseSchedule, gaussian};
use vt_learning::{Episode, EpisodeStatus, StepRow, TargetParams, Trajectory};
use vt_physics::CubeStart;
use vt_policy::{Mlp, Policy, Scratch, TrainSet};

/// A one-step bandit through the learner's real update ([`update_learner`]: the paper's
/// targets, the kept goal episodes, BPM): the state is one fixed input, the action one key
/// press, and the "view-based goal" is an action within 0.25 of 0.8. The SL policy (trained on
/// one demonstration row saying 0) almost never reaches it; exploration (σ = 0.3) sometimes
/// does. Returns the goal rate of the noisy actor over 400 fresh draws before and after 40
/// rounds of 8 episodes, and the final noise-free action. With `reachable` false no action
/// counts as the goal: only the dense reward r = −0.01 |a − 0.8| (and r_fail) is left to learn
/// from, which is what eq. (11)'s targets (with `ac`, and normalised with `adv`) must use.
fn bandit_with(components: Components, sign: f32, reachable: bool) -> (f32, f32, f32) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(11);
    let net = Mlp::new(2, 16, 2, &mut rng);
    let policy = Policy {
        net,
        active: vec![vt_core::Dof::X],
        increment: vec![0.003],
        score_scale: 1.0,
        value_scale: 10.0,
        hand_inputs: false,
        cube_inputs: false,
        prev_action: Default::default(),
    };
    let x = [0.5f32, 0.0];
    // The "demonstration": at this state, press nothing; value 0 (at the goal).
    let mut demo = TrainSet::new(2, 2);
    demo.push(&x, &[0.0, 0.0]);
    let mut learner = SilLearner::new(&policy, 1);
    // Fit the SL policy first (as supervised learning would).
    let mut sl_rng = Xoshiro256PlusPlus::seed_from_u64(3);
    learner.trainer.train(&mut std::sync::Arc::make_mut(&mut learner.policy).net, &demo, 300, 0.01, 0.9, &mut sl_rng);
    let region = Grid { x: (0.0, 0.0, 1), s: (0.0, 0.0, 1), axis: SecondAxis::Y };
    let cfg = SilConfig {
        episodes: 320,
        learners: 1,
        seed: 1,
        rl_start: CubeStart { x: 0.0, y: 0.0, yaw: 0.0 },
        per_round: 8,
        rl_start_slots: 1,
        region,
        components,
        keep_per_cell: 4,
        sil_rows: 200,
        epochs: 2,
        schedule: EpisodeNoiseSchedule::Normalised,
        prior: viewteach::sil::Prior::Uniform,
        views: viewteach::sil::ViewsMode::Extend,
        blind_true_state: false,
        check_every: viewteach::sil::CHECK_EVERY,
        check_starts: Vec::new(),
        adv_step: viewteach::sil::ADV_STEP,
        demo_share: 0.0,
        refit_every: Some(viewteach::sil::REFIT_EVERY),
        refit_epochs: 1,
        fit: vt_policy::FitMethod::Bpm,
        fit_epochs: 1,
        refit_warm: false,
        final_warm: false,
    };
    let u = Update {
        params: TargetParams { gamma: 0.98, beta: 0.1, rho: 0.1, r_fail: -10.0, value_scale: 10.0, lambda: 0.0 },
        gamma: 0.98,
        learning_rate: 0.01,
        momentum: 0.9,
        sign,
        r_goal: -0.0025,
    };
    let mut scratch = Scratch::new(&learner.policy.net);
    let mean = |l: &SilLearner, s: &mut Scratch| {
        l.policy.net.forward(&x, s);
        s.out[0]
    };
    let goal = |a: f32| (a.clamp(-1.0, 1.0) - 0.8).abs() < 0.25;
    let rate = |m: f32, rng: &mut Xoshiro256PlusPlus| (0..400).filter(|_| goal(m + gaussian(rng, 0.3))).count() as f32 / 400.0;
    let mut eval_rng = Xoshiro256PlusPlus::seed_from_u64(99);
    let before = rate(mean(&learner, &mut scratch), &mut eval_rng);
    for n in 0..40 {
        let m = mean(&learner, &mut scratch);
        let mut eps = Vec::new();
        for _ in 0..8 {
            let taken = m + gaussian(&mut rng, 0.3);
            let reached = reachable && goal(taken);
            let row = |reward: f32| StepRow {
                t: 0,
                reward,
                d_image: 0.0,
                d_hand: 0.0,
                dof: [0.0; N_DOF],
                cube: [0.0; 3],
                delta: [0.0; N_DOF],
                value: 0.0,
            };
            let r1 = -(taken.clamp(-1.0, 1.0) - 0.8).abs() * 0.01;
            let traj = Trajectory {
                rows: vec![row(-0.01), row(r1)],
                inputs: vec![x[0], x[1], x[0], x[1]],
                mean_actions: vec![m, 0.0],
                taken_actions: vec![taken, 0.0],
                frames: Vec::new(),
            };
            let status = if reached { EpisodeStatus::Goal } else { EpisodeStatus::TimeLimit };
            let ep = Episode { actions: 1, status, ret: -0.01 + r1 + if reached { 0.0 } else { -10.0 }, r_max: r1, carry_distance: None };
            eps.push((ep, traj));
        }
        let fin: Vec<Finished> =
            eps.iter().map(|(e, t)| Finished { cell: 0, start: cfg.rl_start, episode: e, trajectory: t, sigma: (0.3, 0.0) }).collect();
        update_learner(&mut learner, &cfg, &u, &demo, &fin, n, 1000 + n as u64);
        assert!(learner.stopped.is_none(), "{:?}", learner.stopped);
    }
    let m = mean(&learner, &mut scratch);
    (before, rate(m, &mut eval_rng), m)
}

fn bandit(sign: f32) -> (f32, f32, f32) {
    bandit_with(Components::ALL, sign, true)
}

#[test]
fn components_parse_round_trips_and_names_what_is_wrong() {
    for s in [
        "all",
        "none",
        "all,keys,select",
        "ac,adv",
        "all,segments",
        "all,keys,select,replay",
        "curriculum,sil,ac,views,waypoint,keys,select,adv,segments,handmask,replay,distill",
        "all,keys,select,replay,distill,ensemble,cubeview",
        "all,keys,select,replay,distill,cubeview,iterate",
    ] {
        let c = Components::parse(s).unwrap();
        assert_eq!(Components::parse(&c.name()).unwrap(), c, "{s}");
    }
    let e = Components::parse("sil,adv").unwrap_err();
    assert!(e.contains("`adv`") && e.contains("`ac`"), "{e}");
    let e = Components::parse("all,cubeview").unwrap_err();
    assert!(e.contains("`cubeview`") && e.contains("`distill`"), "{e}");
    let e = Components::parse("all,iterate").unwrap_err();
    assert!(e.contains("`iterate`") && e.contains("`distill`"), "{e}");
    let e = Components::parse("all,fast").unwrap_err();
    assert!(e.contains("`fast`"), "{e}");
    // Pick-and-place iterates by default: three refits in Table I's 1,000 episodes (8 per
    // round), and three in the quick run's 160 (every quarter of the run; none before 2026-12-21,
    // when the interval was a fixed 250).
    let pick = Scene::load(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/pick_place.toml")).unwrap();
    let mut c = SilConfig { components: Components::for_scene(&pick), ..SilConfig::for_scene(&pick, scene_start(&pick), 1, 1) };
    assert!(c.components.iterate, "the scene's default components");
    assert_eq!(c.refits(), [256, 504, 752]);
    c.episodes = 160;
    assert_eq!(c.refits(), [40, 80, 120]);
    c.components.iterate = false;
    c.episodes = 1000;
    assert!(c.refits().is_empty());
}

#[test]
fn normalised_advantages_learn_from_the_dense_reward_and_eq_11_as_printed_does_not() {
    let ac = Components { actor_critic: true, ..Components::parse("none").unwrap() };
    let adv = Components { adv: true, ..ac };
    let (_, _, m_adv) = bandit_with(adv, 1.0, false);
    let (_, _, m_ac) = bandit_with(ac, 1.0, false);
    let (_, _, m_flip) = bandit_with(adv, -1.0, false);
    eprintln!("noise-free action after 40 rounds: adv {m_adv}, eq. 11 as printed {m_ac}, adv flipped {m_flip}");
    assert!((m_adv - 0.8).abs() < 0.2, "normalised advantages move the action to the reward's peak 0.8: {m_adv}");
    // The control: eq. 11 as printed scales a' − a by ρ · TD, which r_fail dominates (every
    // episode fails here); the dense part is ~10⁻³ of it, so it does not find the peak.
    assert!((m_ac - 0.8).abs() > 0.5, "the control: eq. 11 as printed does not find the peak: {m_ac}");
    assert!(m_flip < 0.0, "the flipped update moves away from the peak: {m_flip}");
}

#[test]
fn the_update_learns_from_goal_episodes_and_a_flipped_update_does_not() {
    let (before, after, m) = bandit(1.0);
    assert!(before < 0.15, "the SL policy rarely reaches the goal: {before}");
    assert!(after >= before + 0.4, "learning must raise the noisy actor's goal rate by 0.4: {before} -> {after} (action {m})");
    assert!((m - 0.8).abs() < 0.2, "the noise-free action moves to the goal: {m}");
    let (b2, a2, m2) = bandit(-1.0);
    assert!(a2 <= b2 + 0.05, "imitating the opposite of the successes must not help: {b2} -> {a2} (action {m2})");
}

fn setup() -> (Scene, viewteach::model::Model, Vec<viewteach::demo::Demo>) {
    let mut scene = Scene::load("scenes/push.toml").unwrap();
    scene.trainer.sl_epochs = 300;
    scene.episodes.t_max = 90;
    let demo = scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let b = demo.to_bytes().unwrap();
    let m = train_supervised(&scene, &[("push.demo".into(), demo.clone(), bytes_hash(&b))], 1, |_, _| {}).unwrap().model;
    (scene, m, vec![demo])
}

fn small(scene: &Scene, blind: bool) -> SilConfig {
    let mut c = SilConfig::for_scene(scene, CubeStart { x: 0.0, y: 0.01, yaw: 0.0 }, 2, 5);
    c.episodes = 8;
    c.per_round = 4;
    c.components = Components { views: false, ..Components::ALL };
    c.blind_true_state = blind;
    c
}

/// Everything the learner decides (ends, kept episodes, curriculum, targets, and with
/// `select` and `adv` the kept weights and the advantages, with `handmask` its goal check, with
/// `replay` its shifted replays, with `distill` its final fit, with `cubeview` that fit's view
/// inputs, with `iterate` the fit after the first round, started from the acting network
/// (`refit_warm`), and the episodes its network acts in, in its own basis) is
/// view-based: the same run with the
/// cube's true pose replaced by NaN in every recorded step gives the same weights, bit for bit,
/// and the same logs.
#[test]
fn the_learner_never_reads_the_cubes_true_pose() {
    let (scene, m, demos) = setup();
    let stop = AtomicBool::new(false);
    let mut logs_by_segments = Vec::new();
    for extra in [
        Components::parse("none").unwrap(),
        Components::parse("ac,select,adv,segments,handmask,replay,distill,ensemble,cubeview,iterate").unwrap(),
    ] {
        let cfg = |blind: bool| {
            let mut c = small(&scene, blind);
            c.components.select = extra.select;
            c.components.adv = extra.adv;
            c.components.segments = extra.segments;
            c.components.handmask = extra.handmask;
            c.components.replay = extra.replay;
            c.components.distill = extra.distill;
            c.components.ensemble = extra.ensemble;
            c.components.cubeview = extra.cubeview;
            c.components.iterate = extra.iterate;
            // Two rounds of four: `iterate` refits after the first, from the acting network.
            c.refit_every = Some(4);
            c.refit_warm = extra.iterate;
            c.check_starts.truncate(4);
            c
        };
        let mut m = m.clone();
        if extra.handmask {
            m.hand_masked = Some(viewteach::calibrate::hand_masked_spec(&scene, &demos[0]));
        }
        let mut seeing = SilRun::new(&m, cfg(false));
        run_sil(&scene, &m, &demos, &mut seeing, &stop, 1.0, |_| {}).unwrap();
        let mut blind = SilRun::new(&m, cfg(true));
        run_sil(&scene, &m, &demos, &mut blind, &stop, 1.0, |_| {}).unwrap();
        let name = seeing.config.components.name();
        for (a, b) in seeing.learners.iter().zip(&blind.learners) {
            assert!(a.stopped.is_none() && b.stopped.is_none(), "{name}: {:?} {:?}", a.stopped, b.stopped);
            assert_eq!(a.policy.net, b.policy.net, "{name}: weights differ when the true pose is hidden");
            assert_eq!(a.distilled, b.distilled, "{name}: distill's basis differs when the true pose is hidden");
            assert_eq!(a.distilled.is_some(), extra.distill, "{name}: distill fits a basis of its own");
            if let Some(d) = &a.distilled {
                // `ensemble`: the mean of the fits, their hidden units side by side.
                assert_eq!(d.members, viewteach::sil::DISTILL_MEMBERS, "{name}");
                assert_eq!(a.policy.net.n_hidden, d.members * m.policy.net.n_hidden, "{name}");
                // `cubeview`: the fit reads where the camera shows the cube.
                assert!(a.policy.cube_inputs, "{name}");
            }
            let no_wall =
                |l: &[viewteach::rl::EpisodeLog]| l.iter().map(|e| viewteach::rl::EpisodeLog { wall: 0.0, ..*e }).collect::<Vec<_>>();
            assert_eq!(no_wall(&a.log), no_wall(&b.log), "{name}");
            assert_eq!(a.tries, b.tries, "{name}");
            assert_eq!(a.checks, b.checks, "{name}");
        }
        if extra.distill {
            // The comparison covered the kept episodes' frames, not only the demonstration.
            let kept = seeing.learners.iter().filter_map(|l| l.distilled.as_ref()).map(|d| d.episodes).max();
            assert!(kept.is_some_and(|k| k > 0), "{name}: no learner distilled a kept goal episode ({kept:?})");
        }
        // The runs did something: two rounds of four episodes per learner, from several starts.
        assert_eq!(seeing.learners[0].log.len(), 8);
        let distinct: std::collections::HashSet<(u32, u32)> =
            seeing.learners[0].starts.iter().map(|s| (s.x.to_bits(), s.y.to_bits())).collect();
        assert!(distinct.len() >= 4, "slot 0 from the RL start, the others over the region: {distinct:?}");
        assert!(seeing.learners[0].starts.iter().step_by(4).all(|s| (s.x, s.y) == (0.0, 0.01)));
        if !extra.select {
            assert_ne!(seeing.learners[0].policy.net, m.policy.net, "the learner was updated");
        }
        if extra.segments {
            // The control: the same run without the segments explores differently, so the
            // comparison above covered episodes that held segment keys.
            let mut plain =
                SilRun::new(&m, SilConfig { components: Components { segments: false, ..cfg(false).components }, ..cfg(false) });
            run_sil(&scene, &m, &demos, &mut plain, &stop, 1.0, |_| {}).unwrap();
            logs_by_segments.push(plain.learners[0].log.iter().map(|e| e.ret).collect::<Vec<_>>());
            logs_by_segments.push(seeing.learners[0].log.iter().map(|e| e.ret).collect::<Vec<_>>());
        }
        if extra.iterate {
            // The control: without `iterate` the first round is the same and the second is
            // not, so the refitted network (in its own basis) acted in the second round.
            let mut once = SilRun::new(&m, SilConfig { components: Components { iterate: false, ..cfg(false).components }, ..cfg(false) });
            run_sil(&scene, &m, &demos, &mut once, &stop, 1.0, |_| {}).unwrap();
            let ret = |r: &SilRun| r.learners.iter().map(|l| l.log.iter().map(|e| e.ret.to_bits()).collect::<Vec<_>>()).collect::<Vec<_>>();
            let (a, b) = (ret(&seeing), ret(&once));
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x[..4], y[..4], "{name}: the first round is the same");
            }
            assert_ne!(a, b, "{name}: the refitted network acted in the second round");
            // `refit_warm`: the refit started from the acting network, not from fresh weights.
            let mut cold = SilRun::new(&m, SilConfig { refit_warm: false, ..cfg(false) });
            run_sil(&scene, &m, &demos, &mut cold, &stop, 1.0, |_| {}).unwrap();
            let c = ret(&cold);
            assert_eq!(c.iter().map(|x| &x[..4]).collect::<Vec<_>>(), a.iter().map(|x| &x[..4]).collect::<Vec<_>>());
            assert_ne!(a, c, "{name}: a warm refit acts otherwise than a fresh one");
            // `final_warm` (without `ensemble`, whose averaged network is wider than a fit's and
            // so cannot be carried): the same episodes, and a final fit started from the acting
            // network ends elsewhere than a fresh one.
            let single = Components { ensemble: false, ..cfg(false).components };
            let runs: Vec<SilRun> = [false, true]
                .into_iter()
                .map(|final_warm| {
                    let mut r = SilRun::new(&m, SilConfig { components: single, final_warm, ..cfg(false) });
                    run_sil(&scene, &m, &demos, &mut r, &stop, 1.0, |_| {}).unwrap();
                    r
                })
                .collect();
            assert_eq!(ret(&runs[0]), ret(&runs[1]), "{name}: the final fit comes after the episodes");
            for (f, w) in runs[0].learners.iter().zip(&runs[1].learners) {
                assert_ne!(f.policy.net, w.policy.net, "{name}: a warm final fit ends elsewhere than a fresh one");
            }
        }
    }
    assert_ne!(logs_by_segments[0], logs_by_segments[1], "segments change the exploring episodes");
}

/// `select` keeps the best weights by the noise-free, view-based check: when the updates
/// wreck the network (a learning rate 30 times the scene's), the run's result is the SL
/// policy it started from, bit for bit, while the same run without `select` ends with the
/// wrecked weights. The kept weights are the ones whose check score no other check beat.
#[test]
fn select_keeps_the_best_weights_by_the_view_based_check() {
    let (mut scene, m, demos) = setup();
    scene.trainer.learning_rate *= 30.0;
    let stop = AtomicBool::new(false);
    let cfg = |select: bool| {
        let mut c = small(&scene, false);
        c.components.select = select;
        c.check_every = 1;
        c.check_starts.truncate(4);
        c
    };
    let mut with = SilRun::new(&m, cfg(true));
    run_sil(&scene, &m, &demos, &mut with, &stop, 1.0, |_| {}).unwrap();
    let mut without = SilRun::new(&m, cfg(false));
    run_sil(&scene, &m, &demos, &mut without, &stop, 1.0, |_| {}).unwrap();
    for (a, b) in with.learners.iter().zip(&without.learners) {
        // One check before RL and one after each of the two rounds.
        assert_eq!(a.checks.len(), 3, "{:?} {:?}", a.checks, a.stopped);
        assert_eq!(a.checks[0].episode, 0);
        assert!(a.checks[0].goals >= 1, "the SL policy reaches the view-based goal from the demonstration's start: {:?}", a.checks);
        let (best, score) = a.best.as_ref().expect("a best");
        assert_eq!(&a.policy.net, &best.net, "the result is the best weights");
        assert!(a.checks.iter().all(|s| !s.beats(score)), "no check beat the kept one: {:?} vs {score:?}", a.checks);
        assert_eq!(a.policy.net, m.policy.net, "wrecking updates never beat SL: the SL weights are kept ({:?})", a.checks);
        assert_ne!(b.policy.net, m.policy.net, "without select the wrecked weights are the result");
        assert!(b.best.is_none() && b.checks.is_empty());
    }
}

/// `distill`'s demonstration weight: the copies that make the demonstrations `share` of the
/// kept rows, at least one, at most 1,000, one when the share is 0 or not a number.
#[test]
fn demo_copies_make_the_share_of_the_kept_rows() {
    use viewteach::sil::demo_copies;
    assert_eq!(demo_copies(0.25, 91, 3276), 9);
    assert_eq!(demo_copies(0.25, 91, 910), 3);
    assert_eq!(demo_copies(0.25, 91, 100), 1);
    assert_eq!(demo_copies(0.0, 91, 3276), 1);
    assert_eq!(demo_copies(f32::NAN, 91, 3276), 1);
    assert_eq!(demo_copies(10.0, 1, 1_000_000), 1000);
    assert_eq!(demo_copies(0.25, 0, 3276), 1);
}

/// `vsil_refit_warm`'s start ([`viewteach::sil::carry_network`]): the carried network, reading
/// the new basis's scores (and zero-weighted new inputs), outputs what the old one outputs
/// reading the old basis's, for images in the new basis's span, even when the new basis
/// orders, flips and rescales the components and has another mean. Control: the old weights
/// read as they are (no carrying) give other outputs.
#[test]
fn a_carried_network_outputs_what_it_did_in_the_old_basis() {
    use viewteach::sil::carry_network;
    let (n, np, k) = (12, 48, 4);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(21);
    let images: Vec<u8> = (0..n * np).map(|_| (gaussian(&mut rng, 40.0) + 128.0).clamp(0.0, 255.0) as u8).collect();
    let from_pca = vt_pca::fit(&images, n, np, k).unwrap().model;
    // The new basis: components in another order, one flipped; the mean moved along u_2.
    let mut to_pca = from_pca.clone();
    let order = [2usize, 0, 3, 1];
    for p in 0..np {
        for (j, &i) in order.iter().enumerate() {
            to_pca.basis[p * k + j] = from_pca.basis[p * k + i] * if j == 1 { -1.0 } else { 1.0 };
        }
        to_pca.mean[p] = from_pca.mean[p] + 0.3 * from_pca.basis[p * k + 1];
    }
    to_pca.eigenvalues = order.iter().map(|&i| from_pca.eigenvalues[i] * 2.0).collect();
    let policy = |hand: bool, cube: bool, scale: f32, seed: u64| {
        let extra = Policy::n_extra(2, hand, cube);
        Policy {
            net: Mlp::new(k + extra, 9, 3, &mut Xoshiro256PlusPlus::seed_from_u64(seed)),
            active: vec![vt_core::Dof::X, vt_core::Dof::Z],
            increment: vec![0.005, 0.005],
            score_scale: scale,
            value_scale: 10.0,
            hand_inputs: hand,
            cube_inputs: cube,
            prev_action: Default::default(),
        }
    };
    let from = policy(false, false, 0.4, 1);
    let to = policy(true, true, 0.15, 2);
    let carried = carry_network(&from, &from_pca, &to, &to_pca).expect("same actions and width");
    assert_eq!((carried.n_in, carried.n_hidden, carried.n_out), (to.net.n_in, 9, 3));
    let scores = |pca: &vt_pca::PcaModel, img: &[f32]| -> Vec<f32> {
        (0..k).map(|i| (0..np).map(|p| pca.basis[p * k + i] * (img[p] - pca.mean[p])).sum()).collect()
    };
    let out = |net: &Mlp, x: &[f32]| {
        let mut s = Scratch::new(net);
        net.forward(x, &mut s);
        s.out.clone()
    };
    let (prev, hand, cube) = ([0.004f32, 0.0, -0.002, 0.0, 0.0], [0.03f32, 0.0, 0.1, 0.0, 0.0], [0.2f32, -0.1, 0.05, 0.3, 0.01]);
    let mut worst_uncarried = 0f32;
    for t in 0..10 {
        let w: Vec<f32> = (0..k).map(|_| gaussian(&mut rng, 2.0)).collect();
        let img: Vec<f32> = (0..np).map(|p| to_pca.mean[p] + (0..k).map(|j| to_pca.basis[p * k + j] * w[j]).sum::<f32>()).collect();
        let mut x_from = vec![0f32; from.net.n_in];
        from.input(&scores(&from_pca, &img), &prev, &hand, &cube, &mut x_from);
        let mut x_to = vec![0f32; to.net.n_in];
        to.input(&scores(&to_pca, &img), &prev, &hand, &cube, &mut x_to);
        let (want, got) = (out(&from.net, &x_from), out(&carried, &x_to));
        for (a, b) in want.iter().zip(&got) {
            assert!((a - b).abs() < 1e-4, "image {t}: {want:?} vs {got:?}");
        }
        // Without carrying, the old weights read the new inputs (the cube's and the hand's
        // dropped so the widths match) and miss.
        let mut x_plain = vec![0f32; from.net.n_in];
        from.input(&scores(&to_pca, &img), &prev, &hand, &cube, &mut x_plain);
        worst_uncarried = worst_uncarried.max(out(&from.net, &x_plain).iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max));
    }
    assert!(worst_uncarried > 0.05, "the control differs: {worst_uncarried}");
    // What cannot be carried is refused: another hidden width, or inputs the target lacks.
    let mut narrow = to.clone();
    narrow.net = Mlp::new(to.net.n_in, 5, 3, &mut rng);
    assert!(carry_network(&from, &from_pca, &narrow, &to_pca).is_none());
    assert!(carry_network(&to, &to_pca, &from, &from_pca).is_none());
}

/// `iterate`'s refits without `vsil_refit_every` in the scene: every quarter of the run, so the
/// quick run's 160 episodes refit three times (it did not at a fixed 250) and Table I's 1,000
/// refit after the rounds crossing 250, 500, 750, as before; the scene's key still wins.
#[test]
fn iterate_refits_every_quarter_of_the_run_unless_the_scene_says() {
    let scene = Scene::load("scenes/pick_place.toml").unwrap();
    assert_eq!(scene.vsil.refit_every, None, "the bundled scene leaves the refit interval to the run");
    let mut c = SilConfig::for_scene(&scene, CubeStart { x: -0.02, y: 0.0, yaw: 0.0 }, 4, 1);
    c.components = Components::for_scene(&scene);
    assert!(c.components.iterate);
    c.episodes = 160;
    assert_eq!(c.refits(), vec![40, 80, 120]);
    c.episodes = 1000;
    assert_eq!(c.refit_interval(), viewteach::sil::REFIT_EVERY);
    assert_eq!(c.refits(), vec![256, 504, 752]);
    c.episodes = 8;
    assert!(c.refits().is_empty(), "one round: only the final fit");
    c.refit_every = Some(100);
    c.episodes = 160;
    assert_eq!(c.refits(), vec![104]);
}
