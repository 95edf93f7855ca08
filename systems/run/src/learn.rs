//! View-based supervised learning (§V) and the agent world shared by playback, evaluation and
//! reinforcement learning: teaching signals from demonstrations (eqs. 1–3, 12–14), BPM
//! training, and worlds in which agents drive their hands from camera views alone.

use bevy_app::App;
use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use vt_core::{N_DOF, Slot, derive_seed};
use vt_learning::reward::{hand_distance, image_distance, reward};
use vt_learning::targets::demo_values;
use vt_learning::{Episode, EpisodeStatus, LastReward, LearningPlugin, RewardModel, StepRow, Trajectory};
use vt_pca::{PcaModel, PcaPlugin};
use vt_physics::{CubeStart, EpisodeBodies, Hand};
use vt_policy::adam::AdamTrainer;
use vt_policy::{Agent, FitMethod, Mlp, Policies, Policy, PolicyPlugin, TrainSet, Trainer};

use crate::app::build_app;
use crate::demo::Demo;
use crate::model::Model;
use crate::scene::Scene;

/// Seed stream ids (with [`derive_seed`]) so that no two uses of one run seed collide.
pub mod streams {
    /// Weight initialisation of a learner.
    pub const INIT: u64 = 1;
    /// Supervised shuffles.
    pub const SL_SHUFFLE: u64 = 2;
    /// Base of per-episode exploration streams: `EPISODE + episode`.
    pub const EPISODE: u64 = 1 << 32;
}

/// The reward of eq. (14) for every record of a demonstration, with I_G its last image and x_G
/// the hand's last position. Returns (r_t, D_I, D_H) per record.
pub fn demo_rewards(scene: &Scene, demo: &Demo) -> Vec<(f32, f32, f32)> {
    let last = demo.len() - 1;
    let goal = demo.frame(last).to_vec();
    let xg = demo.dof_at(last);
    (0..demo.len())
        .map(|t| {
            let d = demo.dof_at(t);
            let di = image_distance(demo.frame(t), &goal);
            let dh = hand_distance([d[0], d[1], d[2]], [xg[0], xg[1], xg[2]]);
            (reward(scene.reward.alpha_i, scene.reward.alpha_h, di, dh), di, dh)
        })
        .collect()
}

/// Teaching signals of §V from demonstrations: inputs s_t = [w_t, a_{t−1}] (and the hand's
/// DOFs x_t with [`Policy::hand_inputs`]), actor targets
/// a_t (the recorded Δx), critic targets V(s_t) of eqs. (2)–(3).
pub fn teaching_signals(scene: &Scene, pca: &PcaModel, policy: &Policy, demos: &[Demo]) -> TrainSet {
    let k = pca.n_pc;
    let a = policy.n_act();
    let n_in = policy.net.n_in;
    let mut set = TrainSet::new(n_in, a + 1);
    let mut scratch = pca.scratch(1);
    let mut w = vec![0f32; k];
    let mut x = vec![0f32; n_in];
    let mut tgt = vec![0f32; a + 1];
    let view = policy.cube_inputs.then(|| crate::calibrate::cube_view(scene));
    let mut cube = [0f32; vt_core::CUBE_VIEW_INPUTS];
    for d in demos {
        let rewards: Vec<f32> = demo_rewards(scene, d).iter().map(|r| r.0).collect();
        let mut values = vec![0f32; d.len()];
        demo_values(&rewards, scene.targets.gamma, &mut values);
        let actions = actor_targets(d, ActorTargetRule::for_scene(scene, demos.len()));
        let prevs = previous_actions(scene, d, policy.prev_action);
        for t in 0..d.len() {
            pca.project_frames_u8(d.frame(t), 1, &mut w, &mut scratch, false);
            let prev = prevs[t];
            if let Some(v) = &view {
                cube = v.inputs(d.frame(t), &d.dof_at(t));
            }
            policy.input(&w, &prev, &d.dof_at(t), &cube, &mut x);
            policy.to_norm(&actions[t], &mut tgt[..a]);
            tgt[a] = values[t] / policy.value_scale;
            set.push(&x, &tgt);
        }
    }
    set
}

/// a_{t−1} of every record of a demonstration as `kind` defines it (zero at the first record):
/// the recorded Δx, or the part of it the targets carried out, replayed from the scene's
/// initial hand targets ([`Demo::hand_initial`]) as the physics plugin clamps them
/// ([`vt_physics::executed_delta`]).
pub fn previous_actions(scene: &Scene, d: &Demo, kind: vt_policy::PrevAction) -> Vec<[f32; N_DOF]> {
    let hand = &scene.physics.hand;
    let active = scene.physics.active_mask();
    let mut target = d.hand_initial;
    let mut out = Vec::with_capacity(d.len());
    let mut prev = [0f32; N_DOF];
    for t in 0..d.len() {
        out.push(prev);
        let a = d.action_full(t);
        prev = match kind {
            vt_policy::PrevAction::Commanded => a,
            vt_policy::PrevAction::Executed => vt_physics::executed_delta(hand, &active, &target, &a),
        };
        target = vt_physics::clamped_targets(hand, &active, &target, &a);
    }
    out
}

/// The actor's teaching signal a_t for every record of a demonstration (§V): the recorded Δx_t,
/// except on a hesitation, where it is the next key press the demonstrator made.
///
/// A hesitation is an idle record (no key pressed) that follows another idle record (or opens
/// the demonstration) before its last key press: a person waiting before starting, pausing
/// between bursts, or taking time to choose the next key. While the hand stands still those
/// records show the same image with the same previous action a_{t−1} = 0, first with the
/// target "do nothing" and then, at the press that ends the pause, "press": the network input
/// s_t = [w_t, a_{t−1}] cannot tell them apart, it learns a fraction of a key press there, and a
/// playback that stops where the person paused stays stopped. Measured (README, "SL playback
/// reproduces its demonstration"): with the recorded targets none of 3 human-style pushing
/// demonstrations played back to the goal; with the hesitations dropped from the teaching
/// signals pushing succeeded, but pick-and-place playbacks then stalled after opening the hand
/// (the images of the fingers opening had no target left); with them relabelled all succeed.
///
/// Kept as recorded: the first idle record after a press (previous action ≠ 0, target 0: how a
/// demonstrator says "stop here"), the final idle run (the goal, held still), and, unless
/// `scripted` is set, every record of a scripted demonstration ([`crate::demo::Maker::Script`]),
/// whose idle records are waits for the hand to settle. With several demonstrations those
/// waits alias across them: the scripted pick-and-place demonstration from the scene start
/// waits one record above the cube before it descends, the ones from ±2 cm wait after moving
/// over it, and at that view the network learned a third of a key press, which key playback
/// rounds to nothing: 3 and 5 demonstrations over x gave 0 of 45 grid poses, relabelled 10 and
/// 17 (one demonstration: 5 recorded, 3 relabelled; pushing's scripted demonstrations have no
/// such waits, unchanged). Hence `[learning] hesitations = "auto"`
/// ([`crate::scene::Hesitations`]). The critic targets (eqs. 2–3) are not changed.
///
/// Two further relabellings, off unless the scene asks ([`ActorTargetRule`]): `stops` gives
/// the first idle record after a press the next press too, and `ineffective` gives every
/// key press that moved none of the DOFs it pressed the next press that did.
pub fn actor_targets(d: &Demo, rule: ActorTargetRule) -> Vec<[f32; N_DOF]> {
    let idle = |t: usize| d.action_full(t).iter().all(|v| *v == 0.0);
    let mut out: Vec<[f32; N_DOF]> = (0..d.len()).map(|t| d.action_full(t)).collect();
    // Whoever made the demonstration, a press the hand did not follow aliases.
    if rule.ineffective {
        relabel_ineffective(d, &mut out);
    }
    if d.maker == crate::demo::Maker::Script && !rule.scripted {
        return out;
    }
    let mut next = None;
    for t in (0..d.len()).rev() {
        if !idle(t) {
            next = Some(out[t]);
        } else if let Some(n) = next {
            if t == 0 || idle(t - 1) || rule.stops {
                out[t] = n;
            }
        }
    }
    out
}

/// Which records of a demonstration [`actor_targets`] relabels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ActorTargetRule {
    /// Relabel a scripted demonstration's waits too (`hesitations` `all` or `every`, or
    /// `auto` with several demonstrations).
    pub scripted: bool,
    /// Relabel the first idle record after a press too, the demonstrator's "stop here"
    /// (`hesitations = "every"`).
    pub stops: bool,
    /// Relabel key presses that moved none of the DOFs they pressed
    /// (`[learning] relabel_ineffective`; [`relabel_ineffective`]).
    pub ineffective: bool,
}

impl ActorTargetRule {
    /// The scene's rule for a fit on `demos` demonstrations.
    pub fn for_scene(scene: &Scene, demos: usize) -> ActorTargetRule {
        let h = scene.supervised.hesitations;
        ActorTargetRule {
            scripted: h.scripted(demos),
            stops: h == crate::scene::Hesitations::Every,
            ineffective: scene.supervised.relabel_ineffective,
        }
    }
}

/// Gives every key press that moved none of the DOFs it pressed (each by less than a tenth of
/// its Δx, at the next record), and the idle records right after such presses, the next press
/// that did move the hand.
///
/// Why (the kinematic hand, not in the paper): its fingers stop at contact, so the scripted
/// demonstrator's last presses of "close" change neither the hand nor the image: the same
/// state s_t = [w_t, a_{t−1}] gets "close" several times and then "lift", the network learns a
/// fraction of a lift, and a playback that closes there keeps closing a hand that cannot close
/// further. Measured on pick-and-place with the kinematic hand (README, "Hand model"): its SL
/// playback from the demonstration's start stalled closing; with this and
/// `hesitations = "every"` it picks, carries and places the cube and reaches the view-based
/// goal in 65 steps.
pub fn relabel_ineffective(d: &Demo, out: &mut [[f32; N_DOF]]) {
    let n = d.len();
    let idle = |t: usize| d.action_full(t).iter().all(|v| *v == 0.0);
    let ineffective = |t: usize| {
        if t + 1 >= n || idle(t) {
            return false;
        }
        let (a, x0, x1) = (d.action_full(t), d.dof_at(t), d.dof_at(t + 1));
        (0..N_DOF).all(|k| a[k] == 0.0 || (x1[k] - x0[k]).abs() < 0.1 * a[k].abs())
    };
    let mut t = 0;
    while t < n {
        if !ineffective(t) {
            t += 1;
            continue;
        }
        let mut e = t;
        while e < n && (ineffective(e) || idle(e)) {
            e += 1;
        }
        if e < n {
            let p = d.action_full(e);
            for r in out.iter_mut().take(e).skip(t) {
                *r = p;
            }
        }
        t = e.max(t + 1);
    }
}

/// A supervised model and what happened while fitting it.
pub struct Trained {
    /// The model.
    pub model: Model,
    /// Set when fewer principal components than N_PC exist.
    pub pca_warning: Option<String>,
}

/// Fits PCA on every demonstration image, builds the teaching signals and trains the network
/// (BPM, or Adam by `trainer.fit`) for `sl_epochs` at
/// [`vt_policy::TrainerConfig::demo_fit_rate`], with one demonstration on until it presses
/// every key or `sl_max_epochs` ([`fit_supervised`]), calling `progress(epoch, loss)` after
/// each epoch (counted from 0).
pub fn train_supervised(
    scene: &Scene,
    demos: &[(String, Demo, String)],
    seed: u64,
    mut progress: impl FnMut(usize, f32),
) -> Result<Trained, String> {
    if demos.is_empty() {
        return Err("no demonstrations given".into());
    }
    let mut images = Vec::new();
    for (_, d, _) in demos {
        images.extend_from_slice(&d.images);
    }
    let plain: Vec<Demo> = demos.iter().map(|(_, d, _)| d.clone()).collect();
    let seeds = (derive_seed(seed, streams::INIT), derive_seed(seed, streams::SL_SHUFFLE));
    let epochs = scene.trainer.sl_epochs;
    // `[learning] sl_max_epochs`' key check after sl_epochs, for one demonstration only:
    // several rarely fit every key (two of them can show nearly the same view with different
    // keys), so the check ran to the maximum and over-fitted them (five human-style pushing
    // demonstrations: 21, 23, 36, 26 of 81 against 29, 34, 34, 31 with sl_epochs; README,
    // "Choices").
    let max_epochs = if plain.len() == 1 { scene.supervised.max_epochs.unwrap_or(epochs).max(epochs) } else { epochs };
    let Supervised { pca, policy, loss_curve: curve, pca_warning } =
        fit_supervised(scene, &plain, &images, seeds, (epochs, max_epochs), scene.trainer.demo_fit_rate(plain.len()), |e, loss| {
            progress(e, loss);
            if crate::app::stop_requested() {
                let of =
                    if e < epochs { format!("{epochs}") } else { format!("at most {max_epochs} (fitting on until every key is pressed)") };
                return Err(format!("interrupted at epoch {e} of {of}: no model written (earlier files are untouched)"));
            }
            Ok(())
        })?;
    let first = &demos[0].1;
    let last = first.len() - 1;
    let g = first.dof_at(last);
    let model = Model {
        pca,
        policy,
        goal_image: first.frame(last).to_vec(),
        width: first.width,
        height: first.height,
        hand_goal: [g[0], g[1], g[2]],
        scene_text: scene.text.clone(),
        scene_name: scene.meta.name.clone(),
        demos: demos.iter().map(|(p, _, h)| (p.clone(), h.clone())).collect(),
        seed,
        loss_curve: curve,
        stage: "supervised".into(),
        r_goal: None,
        demo_t_max: Some(demo_t_max(&plain)),
        playback: scene.supervised.playback.output(),
        hand_masked: None,
    };
    let mut model = model;
    model.r_goal = Some(model_r_goal(scene, &model, &plain));
    Ok(Trained { model, pca_warning })
}

/// A PCA basis and a network fitted to demonstrations by [`fit_supervised`].
pub struct Supervised {
    /// Eq. (1)'s basis.
    pub pca: PcaModel,
    /// The network trained on the teaching signals in that basis.
    pub policy: Policy,
    /// BPM loss per epoch.
    pub loss_curve: Vec<f32>,
    /// Set when fewer principal components than N_PC exist.
    pub pca_warning: Option<String>,
}

/// §V's supervised fit: PCA (eq. 1) on `images`, a network drawn from `seeds.0`, and
/// `epochs.0` of BPM on the teaching signals of `demos` (eqs. 2–3) shuffled from `seeds.1`,
/// then on until the network presses every record's keys or `epochs.1` ([`fit_network_until`];
/// `(e, e)` fits exactly e), one epoch at a time; `progress(epoch, loss)` after each may stop it
/// with an error. `train` fits on its
/// demonstrations' images; `vsil --components distill` on the demonstrations and the goal
/// episodes a learner kept ([`fit_basis`], then [`fit_network`] once per member with `ensemble`).
pub fn fit_supervised(
    scene: &Scene,
    demos: &[Demo],
    images: &[u8],
    seeds: (u64, u64),
    epochs: (usize, usize),
    learning_rate: f32,
    progress: impl FnMut(usize, f32) -> Result<(), String>,
) -> Result<Supervised, String> {
    let (pca, pca_warning) = fit_basis(scene, images)?;
    let policy = untrained_policy(scene, &pca, seeds.0);
    let set = teaching_signals(scene, &pca, &policy, demos);
    let (policy, loss_curve) = fit_network_until(scene, policy, &set, seeds.1, epochs, learning_rate, progress)?;
    Ok(Supervised { pca, policy, loss_curve, pca_warning })
}

/// Eq. (1)'s basis of [`fit_supervised`]: N_PC components of `images` at the scene's
/// projection precision, and the warning when fewer exist.
pub fn fit_basis(scene: &Scene, images: &[u8]) -> Result<(PcaModel, Option<String>), String> {
    let np = scene.camera.pixels();
    let fit = vt_pca::fit(images, images.len() / np, np, scene.pca.n_pc).map_err(|e| e.to_string())?;
    let mut pca = fit.model;
    pca.set_precision(scene.pca.precision)?;
    Ok((pca, fit.warning))
}

/// The scene's policy over basis `pca` with weights drawn from `seed` ([`Mlp::new`]): the
/// inputs of [`Policy::input`], N_hidden tanh units, the active DOFs' actions and V.
pub fn untrained_policy(scene: &Scene, pca: &PcaModel, seed: u64) -> Policy {
    let active = scene.physics.hand.active.clone();
    let increment: Vec<f32> = active.iter().map(|d| scene.physics.hand.increment[d.index()]).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let net = Mlp::new(
        pca.n_pc + Policy::n_extra(active.len(), scene.network.hand_inputs, scene.network.cube_inputs),
        scene.network.n_hidden,
        active.len() + 1,
        &mut rng,
    );
    let score_scale = 1.0 / pca.eigenvalues[0].max(1e-12).sqrt();
    Policy {
        net,
        active,
        increment,
        score_scale,
        value_scale: scene.reward.r_fail.abs().max(1e-3),
        hand_inputs: scene.network.hand_inputs,
        cube_inputs: scene.network.cube_inputs,
        prev_action: scene.network.prev_action,
    }
}

/// [`fit_supervised`]'s fit: `epochs` over the teaching signals `set` (built for `policy`'s
/// inputs), shuffled from `seed`, one epoch at a time, by the scene's `trainer.fit`: BPM at
/// `learning_rate` (eqs. 2–3's fit) or minibatch Adam at `trainer.adam`'s rate (then
/// `learning_rate` is not used); returns the network and its loss curve.
pub fn fit_network(
    scene: &Scene,
    policy: Policy,
    set: &TrainSet,
    seed: u64,
    epochs: usize,
    learning_rate: f32,
    progress: impl FnMut(usize, f32) -> Result<(), String>,
) -> Result<(Policy, Vec<f32>), String> {
    fit_network_until(scene, policy, set, seed, (epochs, epochs), learning_rate, progress)
}

/// Epochs between [`fit_network_until`]'s key checks past its minimum.
pub const KEY_CHECK_EVERY: usize = 50;

/// [`fit_network`] for `epochs.0` epochs, then on, checking every [`KEY_CHECK_EVERY`] epochs,
/// until [`presses_every_key`] holds on `set` or `epochs.1` epochs ran in all
/// (`[learning] sl_max_epochs`, `train`'s). The check reads only the teaching signals (the
/// demonstrations' views, DOFs and keys). With `epochs.0 == epochs.1` it is [`fit_network`].
///
/// Why: a demonstration's playback repeats it wherever the network is within half a key
/// press of every record (`playback = "keys"`), and a fixed epoch count leaves that to the
/// seed: pushing's 3 × 3 own-start grid lost the (0, +3 cm) playback with train seed 1 at
/// 1,500 epochs, one record off by more than ½ press at the start of the retreat, while the
/// bundled demonstration fits within ½ press at 1,500 (its model keeps its bits).
pub fn fit_network_until(
    scene: &Scene,
    mut policy: Policy,
    set: &TrainSet,
    seed: u64,
    epochs: (usize, usize),
    learning_rate: f32,
    mut progress: impl FnMut(usize, f32) -> Result<(), String>,
) -> Result<(Policy, Vec<f32>), String> {
    let (epochs, max_epochs) = (epochs.0, epochs.1.max(epochs.0));
    let mut trainer = Trainer::new(&policy.net);
    let mut adam = match scene.trainer.fit {
        FitMethod::Adam => Some(AdamTrainer::new(&policy.net, scene.trainer.adam)),
        FitMethod::Bpm => None,
    };
    let mut srng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut curve = Vec::with_capacity(epochs);
    for e in 0..max_epochs {
        if e >= epochs && (e - epochs) % KEY_CHECK_EVERY == 0 && presses_every_key(&policy, set) {
            break;
        }
        let c = match adam.as_mut() {
            Some(a) => a.train(&mut policy.net, set, 1, &mut srng),
            None => trainer.train(&mut policy.net, set, 1, learning_rate, scene.trainer.momentum, &mut srng),
        };
        let loss = c.first().copied().unwrap_or(f32::NAN);
        curve.push(loss);
        progress(e, loss)?;
        if !loss.is_finite() || !policy.net.is_finite() {
            return Err(format!("training diverged at epoch {e} (loss {loss}); lower learning.learning_rate"));
        }
    }
    Ok((policy, curve))
}

/// Whether `policy`'s actor is within ½ key press of every row's actor target in `set`: the
/// network presses every record's keys (its keys playback rounds each output to the nearest
/// press).
pub fn presses_every_key(policy: &Policy, set: &TrainSet) -> bool {
    let mut sc = vt_policy::Scratch::new(&policy.net);
    (0..set.len()).all(|r| presses_keys_of(policy, set, r, &mut sc))
}

/// How many rows of `set` `policy`'s actor misses by more than ½ key press in some output (0
/// exactly when [`presses_every_key`]).
pub fn keys_off(policy: &Policy, set: &TrainSet) -> usize {
    let mut sc = vt_policy::Scratch::new(&policy.net);
    (0..set.len()).filter(|&r| !presses_keys_of(policy, set, r, &mut sc)).count()
}

fn presses_keys_of(policy: &Policy, set: &TrainSet, r: usize, sc: &mut vt_policy::Scratch) -> bool {
    let a = policy.n_act();
    policy.net.forward(&set.inputs[r * set.n_in..(r + 1) * set.n_in], sc);
    let t = &set.targets[r * set.n_out..r * set.n_out + a];
    sc.out[..a].iter().zip(t).all(|(o, t)| (o - t).abs() <= 0.5)
}

/// The time limit a model's demonstrations need: ⌈[`T_MAX_PER_DEMO_STEP`] × the longest
/// demonstration's actions⌉ (a demonstration of T records took T − 1 actions to its goal).
///
/// Why derive it rather than refuse: a model trained on a demonstration longer than the
/// scene's t_max is a contradiction (its own playback cannot finish, and every RL episode from
/// that start ends at t_max with r_fail), but the demonstration is what the person meant, and
/// the scene's t_max is a default chosen for the bundled ~80-step demonstrations. So the
/// episode limit is max(scene t_max, this), stated by `inspect` and `play`.
pub fn demo_t_max(demos: &[Demo]) -> usize {
    let longest = demos.iter().map(|d| d.len().saturating_sub(1)).max().unwrap_or(0);
    (T_MAX_PER_DEMO_STEP * longest as f64).ceil() as usize
}

/// Playback steps allowed per demonstrated step (see [`demo_t_max`]). 1.3: a playback that is
/// 30 % slower than its teacher (network outputs below a full key press, a correction) still
/// fits, and the bundled scenes keep t_max = 120 for their bundled demonstrations (pushing 78
/// actions → 102, pick-and-place 90 → 117), so their measured results stay valid.
pub const T_MAX_PER_DEMO_STEP: f64 = 1.3;

/// Where one of a run's episode limits came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LimitSource {
    /// The scene's `[learning] r_goal_override` / `t_max_override`.
    SceneOverride,
    /// Calibrated from the model's demonstrations at training (r_goal, with its method).
    Model(crate::scene::RGoalMethod, f32),
    /// The model's demonstrations need more than the scene's t_max.
    Demonstrations,
    /// The scene's `r_goal` / `t_max` (a model file without its own r_goal, or demonstrations
    /// short enough for the scene's t_max).
    Scene,
}

impl LimitSource {
    /// A phrase for `inspect` and `play`.
    pub fn describe(&self) -> String {
        match self {
            LimitSource::SceneOverride => "the scene's override".into(),
            LimitSource::Model(m, g) => format!("the model, calibrated from its demonstrations ({}, margin {g})", m.name()),
            LimitSource::Demonstrations => format!("the model's demonstrations ({T_MAX_PER_DEMO_STEP} × the longest)"),
            LimitSource::Scene => "the scene".into(),
        }
    }
}

/// The view-based goal threshold and the time limit of a model's episodes in a scene, and
/// where each came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeLimits {
    /// r_goal of §VI-B.
    pub r_goal: f32,
    /// Its source.
    pub r_goal_from: LimitSource,
    /// t_max of §VI-B (actions).
    pub t_max: usize,
    /// Its source.
    pub t_max_from: LimitSource,
}

impl EpisodeLimits {
    /// r_goal: the scene's `r_goal_override`, else the model's own, else the scene's `r_goal`
    /// (older model files). t_max: the scene's `t_max_override`, else max(scene `t_max`, the
    /// model's [`demo_t_max`]).
    pub fn resolve(scene: &Scene, model: &Model) -> EpisodeLimits {
        let (r_goal, r_goal_from) = match (scene.reward.r_goal_override, model.r_goal) {
            (Some(r), _) => (r, LimitSource::SceneOverride),
            (None, Some(g)) => (g.r_goal, LimitSource::Model(g.method, g.margin)),
            (None, None) => (scene.reward.r_goal, LimitSource::Scene),
        };
        let (t_max, t_max_from) = match (scene.episodes.t_max_override, model.demo_t_max) {
            (Some(t), _) => (t, LimitSource::SceneOverride),
            (None, Some(d)) if d > scene.episodes.t_max => (d, LimitSource::Demonstrations),
            _ => (scene.episodes.t_max, LimitSource::Scene),
        };
        EpisodeLimits { r_goal, r_goal_from, t_max, t_max_from }
    }

    /// A warning when the limit is shorter than the model's demonstrations need.
    pub fn warning(&self, model: &Model) -> Option<String> {
        match model.demo_t_max {
            Some(d) if self.t_max < d => Some(format!(
                "t_max {} (from {}) is below the {d} steps the model's demonstrations need ({T_MAX_PER_DEMO_STEP} × the longest): playback may end at the time limit",
                self.t_max,
                self.t_max_from.describe()
            )),
            _ => None,
        }
    }

    /// The scene with these limits written into `[learning] r_goal` and `t_max`, for code that
    /// reads them from the scene (the RL loop's eqs. 15–16 compare r_max with r_goal).
    pub fn apply(&self, scene: &Scene) -> Scene {
        let mut s = scene.clone();
        s.reward.r_goal = self.r_goal;
        s.episodes.t_max = self.t_max;
        s
    }
}

/// r_goal of a model from its own demonstrations, by the scene's calibration method
/// ([`crate::scene::SupervisedConfig::r_goal_calibration`]): the lowest of the demonstrations'
/// (so that each demonstration's own end counts as the goal).
pub fn model_r_goal(scene: &Scene, _model: &Model, demos: &[Demo]) -> crate::model::GoalCalibration {
    let (method, margin) = scene.supervised.r_goal_calibration(scene.meta.task);
    let r = demos.iter().map(|d| crate::calibrate::r_goal_of(scene, d, method, margin)).fold(f32::MAX, f32::min);
    crate::model::GoalCalibration { r_goal: r, method, margin }
}

/// The reward model of a trained model in `scene`: I_G and x_G of eqs. (12)–(14) from the
/// model, α_I, α_H, r_fail from the scene, r_goal and t_max by [`EpisodeLimits::resolve`].
pub fn reward_model(scene: &Scene, model: &Model) -> RewardModel {
    let lim = EpisodeLimits::resolve(scene, model);
    RewardModel {
        goal_image: model.goal_image.clone(),
        hand_goal: model.hand_goal,
        alpha_i: scene.reward.alpha_i,
        alpha_h: scene.reward.alpha_h,
        r_goal: lim.r_goal,
        goal_max_alpha: scene.reward.goal_max_alpha,
        r_fail: scene.reward.r_fail,
        t_max: lim.t_max,
    }
}

/// A world of agents: one episode per start; episode k is driven by policy `nets[k]` of
/// `policies`, on an entity with slot k and the [`EpisodeBodies`] of that slot's hand. All
/// share one PCA model (the learners start from one SL model). A policy given as an
/// [`Arc`](std::sync::Arc) is shared with its owner, not copied ([`Policies`]).
pub fn build_agent_app(scene: &Scene, model: &Model, policies: impl Into<Policies>, starts: &[CubeStart], nets: &[usize]) -> App {
    assert_eq!(starts.len(), nets.len());
    let policies = policies.into();
    let mut app = build_app(scene, starts);
    app.add_plugins(PcaPlugin { model: model.pca.clone() })
        .add_plugins(PolicyPlugin)
        .add_plugins(LearningPlugin { reward: reward_model(scene, model) });
    if let Some(h) = &model.hand_masked {
        app.insert_resource(crate::calibrate::hand_masked_check(scene, &model.goal_image, &h.goal_dof, h.r_goal));
    }
    if policies.0.iter().any(|p| p.cube_inputs) {
        app.insert_resource(crate::calibrate::cube_view(scene));
    }
    app.insert_resource(policies);
    app.insert_resource(model.playback);
    let world = app.world_mut();
    let t_max = EpisodeLimits::resolve(scene, model).t_max;
    let mut bodies: Vec<(Slot, EpisodeBodies)> =
        world.query_filtered::<(&Slot, &EpisodeBodies), With<Hand>>().iter(world).map(|(s, b)| (*s, *b)).collect();
    bodies.sort_by_key(|(s, _)| *s);
    for (k, &net) in nets.iter().enumerate() {
        let pol = world.resource::<Policies>();
        let agent = Agent::new(pol, net);
        let (n_in, n_act) = (pol.0[net].net.n_in, pol.0[net].n_act());
        let (slot, bodies) = bodies[k];
        assert_eq!(slot, Slot(k as u32), "one hand per slot");
        world.spawn((slot, bodies, agent, Episode::default(), LastReward::default(), Trajectory::with_capacity(t_max + 2, n_in, n_act)));
    }
    app
}

/// Gives every agent of an agent world the exploration `f(slot)`: for probes and tests that
/// drive exploration by hand (the RL loops set it per episode with [`crate::rl::reset_slots`]).
pub fn explore_with(app: &mut App, mut f: impl FnMut(usize) -> vt_learning::explore::Exploration) {
    let world = app.world_mut();
    let agents: Vec<(Entity, usize)> =
        world.query_filtered::<(Entity, &Slot), With<Agent>>().iter(world).map(|(e, s)| (e, s.index())).collect();
    for (e, s) in agents {
        world.entity_mut(e).insert(f(s));
    }
}

/// Whether every agent's episode has ended.
pub fn all_done(app: &mut App) -> bool {
    let world = app.world_mut();
    world.query::<&Episode>().iter(world).all(|e| e.status != EpisodeStatus::Running)
}

/// How one episode ended, by the view-based condition and by the true state, kept apart.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeReport {
    /// View-based end: goal (r ≥ r_goal), time limit, or aborted.
    pub status: EpisodeStatus,
    /// Actions taken.
    pub steps: usize,
    /// Cumulative reward (with r_fail on failure).
    pub ret: f32,
    /// Final planar cube-to-goal distance, m.
    pub final_distance: f32,
    /// Success by the true state ([`crate::success::judge`]).
    pub success: bool,
    /// Every observed step.
    pub rows: Vec<StepRow>,
}

impl EpisodeReport {
    /// The view-based goal condition was met.
    pub fn reached_goal(&self) -> bool {
        self.status == EpisodeStatus::Goal
    }
}

/// Runs every episode of an agent world to its end and reports each, by slot.
pub fn run_episodes(app: &mut App, scene: &Scene) -> Vec<EpisodeReport> {
    while !all_done(app) {
        app.update();
    }
    collect_reports(app, scene)
}

/// Reports of the (ended) episodes of an agent world, by slot.
pub fn collect_reports(app: &mut App, scene: &Scene) -> Vec<EpisodeReport> {
    let world = app.world_mut();
    let mut v: Vec<(Slot, EpisodeReport)> = world
        .query::<(&Slot, &Episode, &Trajectory)>()
        .iter(world)
        .map(|(s, e, t)| {
            let max_z = t.rows.iter().map(|r| r.cube[2]).fold(f32::MIN, f32::max);
            let (success, dist) = match t.rows.last() {
                Some(r) => {
                    let o = crate::success::judge(scene, r.cube, r.dof, max_z);
                    (o.success, o.final_distance)
                }
                None => (false, f32::NAN),
            };
            (*s, EpisodeReport { status: e.status, steps: e.actions, ret: e.ret, final_distance: dist, success, rows: t.rows.clone() })
        })
        .collect();
    v.sort_by_key(|(s, _)| *s);
    v.into_iter().map(|(_, r)| r).collect()
}

/// Noise-free playback of a model from each start.
pub fn play(scene: &Scene, model: &Model, starts: &[CubeStart]) -> (Vec<EpisodeReport>, Vec<Vec<u8>>) {
    play_with(scene, model, starts, None)
}

/// [`play`] with the goal check of a learner that used a carry [`vt_learning::Waypoint`]
/// (`--algo vsil` on pick-and-place): its episodes end at the goal only after the waypoint.
pub fn play_with(
    scene: &Scene,
    model: &Model,
    starts: &[CubeStart],
    waypoint: Option<&vt_learning::Waypoint>,
) -> (Vec<EpisodeReport>, Vec<Vec<u8>>) {
    let mut app = build_agent_app(scene, model, vec![model.policy.clone()], starts, &vec![0; starts.len()]);
    if let Some(w) = waypoint {
        app.insert_resource(w.clone());
    }
    let mut frames: Vec<Vec<u8>> = vec![Vec::new(); starts.len()];
    let n = scene.camera.pixels();
    while !all_done(&mut app) {
        app.update();
        let fb = app.world().resource::<vt_camera::FrameBatch>();
        if starts.len() == 1 {
            frames[0].extend_from_slice(&fb.pixels[..n]);
        }
    }
    (collect_reports(&mut app, scene), frames)
}
