//! The engine's recommended learner, `--algo vsil`: **view-based self-imitation over a
//! distribution of starts**. The paper's actor-critic (eqs. 4–16, [`crate::rl`], `--algo
//! paper`) stays the baseline; this learner keeps its state, reward, exploration and targets
//! and adds four changes, each of which can be switched off for an ablation ([`Components`]):
//!
//! 1. **Starts** (`curriculum`): every round each learner runs `per_round` episodes at once,
//!    slot 0 from the RL start and the others from a region of starts (by default the
//!    evaluation grid's box), sampled cell by cell with weight p(1 − p) + ε, where p is the
//!    learner's own rate of *view-based* goals (r ≥ r_goal) in that cell: the frontier between
//!    what it can and cannot do yet. An untried cell's p leans on its neighbours' rates
//!    ([`Prior::Neighbours`], the default), so exploration grows outward from what the learner
//!    can do instead of being spread over cells no episode reaches yet. Training from one start
//!    moves the success region; training over the region widens it.
//! 2. **Self-imitation** (`self_imitation`): an exploring episode that reached the view-based
//!    goal becomes a teaching signal like a demonstration (§V): actor target the action a'_t
//!    the hand executed, critic target the discounted return to go (eqs. 2–3 on its rewards).
//!    The learner keeps the newest `keep_per_cell` such episodes per start cell, so what
//!    exploration found is not lost by the next update, and one cell cannot crowd out the others.
//! 3. **Views** (`views`): before RL, noisy SL episodes from starts over the region are run and
//!    their frames put into the PCA of eq. (1) ([`refit_on_views`]). One straight demonstration
//!    gives a basis with no mode for what it never showed (for pushing: the cube's y offset), so
//!    the state cannot tell y = +1 cm from −1 cm. Two ways, per scene (`[learning] vsil_views`,
//!    [`ViewsMode`]): `extend` keeps the demonstration's basis, appends components of the views'
//!    residuals and gives the network zero weights on them (the SL policy unchanged, bit for
//!    bit; pick-and-place, whose 10 components the views would take over); `refit` fits a new
//!    basis on demonstration and views together and retrains SL in it (pushing: the SL policy
//!    then succeeds from 21 of 81 grid poses instead of 9, before any RL).
//! 4. **Carry waypoint** (`waypoint`, pick-and-place only): r_t ≥ r_goal ends an episode at the
//!    goal only after a view taken with the hand lifted came close (eq. 12's D_I) to one of the
//!    demonstration's views of it carrying the cube ([`crate::waypoint`]). Without it the
//!    learners' view-based goals on pick-and-place were slides, which the goal image cannot
//!    tell from a placed cube; self-imitation then kept and taught the slides.
//!
//! Opt-in, measured (docs/experiments.md): `keys` (act in key presses), `select` (keep the
//! best weights by a view-based check), `adv` (eq. 11's step scaled by normalised
//! advantages instead of ρ · TD_error; [`advantage_targets`]), `segments` (key-press
//! stretches in exploration) and `handmask` (the goal check over the pixels the hand covers in
//! neither view, [`vt_learning::masked`]; pushing's scene turns it on: with it pushing widens
//! from 21 to 33–46 of 81 grid poses over 16 learners, README) and `replay` (half the exploring
//! episodes of slots 1.. replay the demonstration's key presses shifted by a blindly drawn
//! number of x presses, [`replay_keys`]: a pick from a start the one-demonstration SL policy
//! never picks from needs a whole new approach, descent and grasp, which eq. 6's noise around
//! the policy does not find; a shifted replay is such a trajectory, and the view-based goal
//! says which shifts found the cube, `examples/replay.rs`) and `iterate` (distill's fit
//! also every [`SilConfig::refit_every`] episodes, the fitted network exploring from then on in
//! its own basis; pick-and-place seeds 9–16: 8 of 8 learners succeed instead of 5 and the return
//! from the RL start rises, for about five times the wall time).
//!
//! Measured and rejected (docs/experiments.md): a σ_e floor for the region's slots, imitating
//! each cell's closest non-goal episode, looser r_goal, whitened factor scores.
//!
//! The paper's targets (eqs. 4, 5, 11, with the scene's TD(λ)) are still computed for every
//! episode (`actor_critic`) and trained on together with the demonstrations' signals.
//!
//! **View-based**: every decision of the learner — the goal that ends an episode, which
//! episodes are kept, the curriculum's per-cell rates — uses only r_t (image and hand DOFs).
//! The cube's true pose is never read here (tests/sil.rs hides it and compares weights); it
//! scores the results in the report only. Every random draw comes from
//! `derive_seed(run seed + learner, stream + index)`: the same seed gives the same bits at any
//! thread count.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use bevy_ecs::prelude::*;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use vt_core::{Slot, StageClock, derive_seed};
use vt_learning::explore::{EpisodeNoiseSchedule, Exploration, Segment, episode_sigma, step_sigma};
use vt_learning::targets::demo_values;
use vt_learning::{Episode, EpisodeStatus, TargetParams, Trajectory, episode_targets, episode_td_errors, targets_from_errors};
use vt_physics::CubeStart;
use vt_policy::mlp::Mlp;
use vt_policy::{Policies, Policy, TrainSet, Trainer};

use crate::demo::Demo;
use crate::grid::Grid;
use crate::learn::{build_agent_app, teaching_signals};
use crate::model::Model;
use crate::rl::{EpisodeEnd, EpisodeLog, LOSS_LIMIT, Timing};
use crate::scene::{Scene, SecondAxis};

/// Seed streams of this learner (with an index added), apart from [`crate::rl`]'s.
const EXPLORE: u64 = 3 << 40;
const RETRAIN: u64 = 4 << 40;
const STARTS: u64 = 5 << 40;
const VIEWS: u64 = 6 << 40;
const CHECK: u64 = 7 << 40;
const SEGMENT: u64 = 8 << 40;
const REPLAY: u64 = 9 << 40;
const DISTILL: u64 = 10 << 40;

/// [`Components::segments`]: the share of exploring episodes that get a [`Segment`], the range
/// of its held key presses (either sign), its length in steps, and the latest step it starts
/// at as a fraction of t_max. Chosen, not tuned: half the episodes keep eq. (6) as it is; a
/// lateral bias of 0.3–0.8 key presses against a forward speed of about one key per step is a
/// slope of 0.3–0.8, around the finger–cube friction coefficient 0.6 (reasoned, not measured);
/// 10–40 steps at that bias move the hand 3–32 increments (0.9–9.6 cm of pushing's y).
pub const SEGMENT_SHARE: f64 = 0.5;
/// See [`SEGMENT_SHARE`].
pub const SEGMENT_BIAS: (f32, f32) = (0.3, 0.8);
/// See [`SEGMENT_SHARE`].
pub const SEGMENT_STEPS: (usize, usize) = (10, 40);
/// See [`SEGMENT_SHARE`].
pub const SEGMENT_LATEST_START: f32 = 0.5;

/// Draws episode `ep_index`'s [`Segment`] (or none) from its own seed stream, so the other
/// draws of the run are unchanged.
fn draw_segment(seed: u64, ep_index: u64, n_act: usize, t_max: usize) -> Option<Segment> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(seed, SEGMENT + ep_index));
    if n_act == 0 || !rng.random_bool(SEGMENT_SHARE) {
        return None;
    }
    let action = rng.random_range(0..n_act);
    let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
    let bias = sign * rng.random_range(SEGMENT_BIAS.0..SEGMENT_BIAS.1);
    let from = rng.random_range(0..((t_max as f32 * SEGMENT_LATEST_START) as usize).max(1));
    let len = rng.random_range(SEGMENT_STEPS.0..=SEGMENT_STEPS.1);
    Some(Segment { action, bias, from, to: from + len })
}

/// [`Components::replay`]: the share of exploring episodes that replay the demonstration, and
/// the idle steps between the shift and the replay (the PD hand lags its x target by about a
/// centimetre after four presses, measured with `examples/prefix.rs`; four idle steps let it
/// arrive). Chosen, not tuned.
pub const REPLAY_SHARE: f64 = 0.5;
/// See [`REPLAY_SHARE`].
pub const REPLAY_SETTLE: usize = 4;

/// The key schedule of a replay shifted by `n` presses of the x key (see
/// [`Components::replay`]): `|n|` presses of x (sign of n), [`REPLAY_SETTLE`] idle steps, then
/// `demo`'s recorded key presses (rounded), in which the carry — the steps after the fingers
/// first close that press +x or −x — loses its first `n` presses when n > 0 and gains `|n|`
/// copies of its first press when n < 0, so the hand ends at the demonstration's final x. A
/// demonstration without an x DOF, or without a carry, is replayed after the shift unchanged.
/// Reads the demonstration's actions only (never its recorded cube poses); `increment` is the
/// policy's per action (a demonstration records Δx, a key press is Δx / increment).
pub fn replay_keys(demo: &Demo, increment: &[f32], n: i32) -> Vec<[f32; vt_core::N_DOF]> {
    let a = demo.active.len();
    let ix = demo.active.iter().position(|d| *d == vt_core::Dof::X);
    let ia = demo.active.iter().position(|d| *d == vt_core::Dof::Alpha);
    let mut keys: Vec<[f32; vt_core::N_DOF]> = Vec::with_capacity(demo.len() + n.unsigned_abs() as usize + REPLAY_SETTLE);
    let Some(ix) = ix else {
        return keys;
    };
    let mut press = [0.0; vt_core::N_DOF];
    press[ix] = n.signum() as f32;
    keys.extend(std::iter::repeat_n(press, n.unsigned_abs() as usize));
    keys.extend(std::iter::repeat_n([0.0; vt_core::N_DOF], REPLAY_SETTLE));
    let rec: Vec<[f32; vt_core::N_DOF]> = (0..demo.len())
        .map(|t| {
            let mut k = [0.0; vt_core::N_DOF];
            for j in 0..a {
                k[j] = (demo.actions[t * a + j] / increment[j]).round();
            }
            k
        })
        .collect();
    let closed = ia.and_then(|ia| rec.iter().position(|k| k[ia] > 0.0));
    let carry: Vec<usize> = match closed {
        Some(c) => (c..rec.len()).filter(|&t| rec[t][ix] != 0.0).collect(),
        None => Vec::new(),
    };
    let drop: Vec<usize> = if n > 0 { carry.iter().take(n as usize).copied().collect() } else { Vec::new() };
    for (t, k) in rec.iter().enumerate() {
        if n < 0 && carry.first() == Some(&t) {
            keys.extend(std::iter::repeat_n(*k, n.unsigned_abs() as usize));
        }
        if !drop.contains(&t) {
            keys.push(*k);
        }
    }
    keys
}

/// Draws episode `ep_index`'s replay schedule (or none) from its own seed stream: the shift n
/// uniform over ±`half` presses.
fn draw_replay(seed: u64, ep_index: u64, demo: &Demo, increment: &[f32], half: i32) -> Option<Vec<[f32; vt_core::N_DOF]>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(seed, REPLAY + ep_index));
    if !rng.random_bool(REPLAY_SHARE) {
        return None;
    }
    Some(replay_keys(demo, increment, rng.random_range(-half..=half)))
}

/// Rounds between [`Components::select`]'s checks (200 episodes at 8 per round).
pub const CHECK_EVERY: usize = 25;
/// Starts of [`Components::select`]'s check: two rounds of 8 episodes per learner.
pub const CHECK_STARTS: usize = 16;

/// [`SilConfig::check_starts`]: the RL start, the scene's start, and starts drawn uniformly in
/// `region` by `derive_seed(seed, CHECK)`.
pub fn check_starts(scene: &Scene, rl_start: CubeStart, region: &Grid, seed: u64) -> Vec<CubeStart> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(seed, CHECK));
    let mut v = vec![rl_start, crate::app::scene_start(scene)];
    let u = |r: (f32, f32, usize), rng: &mut Xoshiro256PlusPlus| r.0 + (r.1 - r.0) * rng.random::<f32>();
    while v.len() < CHECK_STARTS {
        let x = u(region.x, &mut rng);
        let s = u(region.s, &mut rng);
        v.push(match region.axis {
            SecondAxis::Y => CubeStart { x, y: s, yaw: rl_start.yaw },
            SecondAxis::Yaw => CubeStart { x, y: rl_start.y, yaw: s },
        });
    }
    v
}

/// Noisy SL episodes whose views refit the PCA ([`refit_on_views`]).
pub const VIEW_EPISODES: usize = 48;
/// Every this many ticks a view is kept.
pub const VIEW_STRIDE: usize = 4;

/// Which of the learner's changes to the paper are on (all, for `--algo vsil`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Components {
    /// Starts over a region with a frontier curriculum (else every episode from the RL start).
    pub curriculum: bool,
    /// Keep view-based-goal episodes as teaching signals.
    pub self_imitation: bool,
    /// The paper's actor-critic targets (eqs. 4, 5, 11) from every episode.
    pub actor_critic: bool,
    /// The PCA refitted on exploration views before RL (applied to the model by the caller,
    /// [`refit_on_views`]; recorded here for the report).
    pub views: bool,
    /// Pick-and-place: the view-based goal counts only after a view with the hand lifted looked
    /// like the demonstration carrying the cube ([`crate::waypoint`]); no effect on pushing.
    pub waypoint: bool,
    /// Act in key presses: the noise-free actor and the exploring one round to −1, 0, +1 as
    /// the SL model's key playback does, so RL starts from the SL policy as it was measured
    /// (otherwise RL's episodes, checks and learner models run continuous).
    pub keys: bool,
    /// Keep the best weights by a noise-free, view-based check ([`check_learners`]): before RL
    /// and every [`SilConfig::check_every`] rounds each learner's noise-free actor plays the
    /// check starts; the weights with the most view-based goals (ties: the higher mean
    /// return) are the learner's result. Successes that exploration found and a later update
    /// lost are kept, and the result is never below the SL policy by that check.
    pub select: bool,
    /// Eq. (11) with normalised advantages: the actor's step toward (or away from) the
    /// executed action is ρ_A · clip((δ^λ_t − mean) / std, ±[`ADV_CLIP`]) instead of ρ ·
    /// TD_error, the mean and std taken over the learner's transitions of the round. Eq. 11
    /// as printed moves the actor ~10⁻³ of (a' − a) per step (ρ = 0.1, TD errors ~0.01);
    /// normalised, a better-than-average step is pulled [`SilConfig::adv_step`] of the way
    /// to a'. The critic's target stays eq. (5) (with the scene's TD(λ) errors). Needs `ac`.
    pub adv: bool,
    /// Exploration in key-press stretches: half the exploring episodes hold one drawn action's
    /// key (0.3–0.8 presses, either sign) for 10–40 steps starting in the first half of
    /// t_max, on top of eq. (6) ([`vt_learning::explore::Segment`]).
    pub segments: bool,
    /// The goal check compares the views apart from the hand: D_I over the pixels the hand
    /// covers neither now nor in I_G (its silhouette drawn from its own DOFs), against a
    /// threshold calibrated like r_goal ([`crate::calibrate::hand_masked_goal`],
    /// [`vt_learning::masked`]); eq. (14)'s reward is unchanged.
    pub handmask: bool,
    /// Exploration by replaying the demonstration shifted along x: a share of the exploring
    /// episodes (not slot 0, whose episodes are the learning curve's) press a key schedule
    /// instead of eq. (6) — `n` presses of the x key (n drawn uniformly over the region's
    /// half-width in increments, either sign, blind to where the cube is), a pause for the PD
    /// to settle, then the demonstration's own key presses with its carry shortened or
    /// lengthened by those `n` presses so the hand ends where the demonstration's did
    /// ([`replay_keys`]). Whether a replay found the cube is the view-based goal's to say;
    /// kept goal episodes teach their keys like any other (`sil`). Opt-in.
    pub replay: bool,
    /// At the end of the run, each learner's PCA basis and network are fitted afresh, as
    /// `train` fits several demonstrations (eq. 1, then eqs. 2–3 and BPM for the scene's SL
    /// epochs), on the demonstrations and every goal episode it kept, taken as
    /// demonstrations of their own: what the camera showed, the hand's DOFs and the keys
    /// pressed ([`distill`]). The network's input also holds the hand's DOFs
    /// ([`DISTILL_HAND_INPUTS`]). The per-round retraining (a few BPM epochs on a mix of
    /// targets) moves a key policy across its rounding threshold rather than fitting what the
    /// kept episodes show (docs/experiments.md, seventh session). The distilled network is
    /// the learner's result: `select`'s checks are still run and reported but do not replace
    /// it. On for pick-and-place (eleventh session).
    pub distill: bool,
    /// `distill` fits [`DISTILL_MEMBERS`] networks in its basis, on the same teaching signals,
    /// from different seeds (weights and shuffle), and the result is their mean: one network
    /// with their hidden units side by side and the mean of their outputs
    /// ([`vt_policy::mlp::Mlp::average`]), so a model file, `eval` and `play` read it like
    /// any other. One fit's spread over seeds and episode orders is wide (docs/experiments.md,
    /// eleventh session); over 16 pick-and-place learners the mean of three gave 17 / 31.5 / 43
    /// of 45 (min / median / max) against one fit's 15 / 29.5 / 45, a difference within the
    /// noise for ~40 % more wall time (twelfth session), so it is opt-in. Needs `distill`.
    pub ensemble: bool,
    /// `distill`'s network also reads where the camera shows the cube
    /// ([`Policy::cube_inputs`], `vt_learning::cube_view`: the centroid and area of the view
    /// apart from the empty table and the hand drawn from its own DOFs), so that it can tell
    /// when the hand is above the cube. View-based: the frame and the hand's DOFs only. Needs
    /// `distill` (thirteenth session).
    pub cubeview: bool,
    /// `distill` also runs during the run, every [`SilConfig::refit_every`] episodes per
    /// learner, and the network it fits acts from then on: it reads its own basis
    /// ([`vt_pca::ActorBases`]; the reward and goal check keep the world's), so the episodes
    /// it explores, the checks and the learning curve are those of what the learner has
    /// learnt so far, not of the SL network retrained in the demonstration's basis (whose
    /// noise-free checks fell from 2 to 0 view-based goals over 1,000 pick-and-place
    /// episodes while only the final fit improved: docs/experiments.md, fifteenth session).
    /// Between refits the acting network is not retrained; the next refit starts afresh on
    /// all kept episodes. Needs `distill`.
    pub iterate: bool,
}

/// [`Components::distill`] fits a network whose input also holds the hand's DOFs
/// ([`Policy::hand_inputs`]; the robot's proprioception, so the state stays view-based),
/// whatever the scene says for SL. Measured (docs/experiments.md, eleventh session): `train`
/// on the one demonstration and the 38 goal episodes a pick-and-place learner kept gave 7 of
/// 45 grid poses with the paper's input and 28 with the hand's DOFs added (the one
/// demonstration alone: 5 and 5). The replays stop their x presses within ±2 presses of the
/// cube, and from the images alone the network could not tell where the hand was to within
/// a press.
pub const DISTILL_HAND_INPUTS: bool = true;
/// [`Components::distill`]: most images its PCA is fitted on (the nine demonstrations above had
/// 907); the kept episodes' frames are thinned to fit. Eq. (1)'s fit holds them as f64: 1,200
/// images of 256 × 256 are 630 MB per learner while it runs.
pub const DISTILL_PCA_IMAGES: usize = 1_200;

/// The most images of each of distill's PCA bases in `scene`: `[learning] vsil_pca_images`, or
/// [`DISTILL_PCA_IMAGES`].
pub fn distill_pca_images(scene: &Scene) -> usize {
    scene.vsil.pca_images.unwrap_or(DISTILL_PCA_IMAGES)
}

/// [`Components::ensemble`]: networks fitted and averaged. Choosing one of three by the
/// view-based check instead (a build of commit 90a394c) gave no better fits: seeds 1–8, 29, 28,
/// 38, 18, 39, 29, 24, 20 of 45 against one fit's 41, 28, 38, 15, 39, 30, 29, 20
/// (docs/experiments.md, twelfth session).
pub const DISTILL_MEMBERS: usize = 3;

/// [`SilConfig::adv_step`]'s default.
pub const ADV_STEP: f32 = 0.5;
/// [`Components::adv`]: normalised advantages are clipped to ± this many standard deviations.
pub const ADV_CLIP: f32 = 3.0;

impl Components {
    /// Every change on but `keys`, `select`, `adv` and `segments` (measured: README, "The two
    /// learners").
    pub const ALL: Components =
        Components { curriculum: true, self_imitation: true, actor_critic: true, views: true, waypoint: true, ..Components::NONE };

    /// Every change off (`none`): the paper's learner inside vsil's loop.
    pub const NONE: Components = Components {
        curriculum: false,
        self_imitation: false,
        actor_critic: false,
        views: false,
        waypoint: false,
        keys: false,
        select: false,
        adv: false,
        segments: false,
        handmask: false,
        replay: false,
        distill: false,
        ensemble: false,
        cubeview: false,
        iterate: false,
    };

    /// The scene's choice (`[learning] vsil_components`), else all.
    pub fn for_scene(scene: &Scene) -> Components {
        scene.vsil.components.as_deref().and_then(|s| Components::parse(s).ok()).unwrap_or(Components::ALL)
    }

    /// Parses a comma list of `curriculum`, `sil`, `ac`, `views`, `waypoint`, `keys`, `select`,
    /// `adv`, `segments`, `handmask` (or `all`: every change but `keys`, `select`, `adv`,
    /// `segments` and `handmask`; `none`).
    pub fn parse(s: &str) -> Result<Components, String> {
        let mut c = Components::NONE;
        for p in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            match p {
                "all" => c = Components::ALL,
                "none" => {}
                "curriculum" => c.curriculum = true,
                "sil" => c.self_imitation = true,
                "ac" => c.actor_critic = true,
                "views" => c.views = true,
                "waypoint" => c.waypoint = true,
                "keys" => c.keys = true,
                "select" => c.select = true,
                "adv" => c.adv = true,
                "segments" => c.segments = true,
                "handmask" => c.handmask = true,
                "replay" => c.replay = true,
                "distill" => c.distill = true,
                "ensemble" => c.ensemble = true,
                "cubeview" => c.cubeview = true,
                "iterate" => c.iterate = true,
                o => {
                    return Err(format!(
                        "--components: `{o}` is not one of curriculum, sil, ac, views, waypoint, keys, select, adv, segments, handmask, replay, distill, ensemble, cubeview, iterate, all, none"
                    ));
                }
            }
        }
        if c.ensemble && !c.distill {
            return Err("--components: `ensemble` averages distill's final fits, so it needs `distill`".into());
        }
        if c.iterate && !c.distill {
            return Err("--components: `iterate` runs distill's fit during the run, so it needs `distill`".into());
        }
        if c.cubeview && !c.distill {
            return Err("--components: `cubeview` is an input of distill's network, so it needs `distill`".into());
        }
        if c.adv && !c.actor_critic {
            return Err("--components: `adv` scales eq. 11's actor targets, so it needs `ac` (or `all`)".into());
        }
        Ok(c)
    }

    /// The comma list [`Components::parse`] reads.
    pub fn name(&self) -> String {
        let mut v = Vec::new();
        if self.curriculum {
            v.push("curriculum");
        }
        if self.self_imitation {
            v.push("sil");
        }
        if self.actor_critic {
            v.push("ac");
        }
        if self.views {
            v.push("views");
        }
        if self.waypoint {
            v.push("waypoint");
        }
        if self.keys {
            v.push("keys");
        }
        if self.select {
            v.push("select");
        }
        if self.adv {
            v.push("adv");
        }
        if self.segments {
            v.push("segments");
        }
        if self.handmask {
            v.push("handmask");
        }
        if self.replay {
            v.push("replay");
        }
        if self.distill {
            v.push("distill");
        }
        if self.ensemble {
            v.push("ensemble");
        }
        if self.cubeview {
            v.push("cubeview");
        }
        if self.iterate {
            v.push("iterate");
        }
        if v.is_empty() { "none".into() } else { v.join(",") }
    }
}

/// The curriculum's prior for a cell's view-based goal rate p (weight p(1 − p) + 0.02).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prior {
    /// Laplace: p = (g + 1) / (t + 2) from the cell's own g goals in t tries; an untried cell
    /// has p = ½ wherever it is.
    Uniform,
    /// p = (g + 2m) / (t + 2) with m = ½ · the best rate among the cell's 8 neighbours (an
    /// untried neighbour counts ½): a cell next to what the learner can do is worth trying,
    /// one surrounded by failures is not, so exploration goes outward from the region instead
    /// of being spread over cells no episode can reach yet.
    Neighbours,
}

impl Prior {
    /// Parses `uniform` or `neighbours`.
    pub fn parse(s: &str) -> Result<Prior, String> {
        match s {
            "uniform" => Ok(Prior::Uniform),
            "neighbours" | "neighbors" => Ok(Prior::Neighbours),
            o => Err(format!("prior: `{o}` is not one of uniform, neighbours")),
        }
    }
}

/// How change 3 ([`Components::views`]) puts the views into the state ([`refit_on_views`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewsMode {
    /// Keep the demonstration's basis and append components of the views' residuals; the
    /// network gets zero weights on them, so the SL policy is unchanged bit for bit.
    Extend,
    /// Fit a new basis of N_PC components on the demonstrations' and the views' images together
    /// and retrain the SL network on the demonstrations in it (eqs. 1–3 again). The y modes are
    /// then among the network's inputs from the start, but the SL policy changes and with few
    /// components (pick-and-place's 10) the views' variation can take over the basis.
    Refit,
}

impl ViewsMode {
    /// Parses `extend` or `refit`.
    pub fn parse(s: &str) -> Result<ViewsMode, String> {
        match s {
            "extend" => Ok(ViewsMode::Extend),
            "refit" => Ok(ViewsMode::Refit),
            o => Err(format!("`{o}` is not one of extend, refit")),
        }
    }

    /// The word [`ViewsMode::parse`] reads.
    pub fn name(&self) -> &'static str {
        match self {
            ViewsMode::Extend => "extend",
            ViewsMode::Refit => "refit",
        }
    }
}

/// How a run of the learner is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct SilConfig {
    /// N_max: episodes per learner (Table I's budget, counted over all of its slots).
    pub episodes: usize,
    /// K: independent learners.
    pub learners: usize,
    /// Run seed; learner k uses seed + k.
    pub seed: u64,
    /// The RL start: slot 0 of every round, and where a run's success is judged.
    pub rl_start: CubeStart,
    /// Episodes per learner per update (one world of K × `per_round` episodes per round).
    pub per_round: usize,
    /// How many of them start from the RL start (at least 1; the others from the region).
    pub rl_start_slots: usize,
    /// The region of starts and its cells (the curriculum's unit).
    pub region: Grid,
    /// What is on.
    pub components: Components,
    /// Goal episodes kept per start cell.
    pub keep_per_cell: usize,
    /// Kept rows sampled into each retraining.
    pub sil_rows: usize,
    /// BPM epochs over each retraining's set.
    pub epochs: usize,
    /// How eq. (16) is read.
    pub schedule: EpisodeNoiseSchedule,
    /// How the curriculum rates a cell it has not tried often ([`Prior`]).
    pub prior: Prior,
    /// How the views enter the state when [`Components::views`] is on.
    pub views: ViewsMode,
    /// Overwrite the cube's true pose in every recorded step with NaN before the learner sees
    /// the episodes: the same weights come out (tests/sil.rs), which shows that no learning
    /// decision reads it.
    pub blind_true_state: bool,
    /// With [`Components::select`]: rounds between the view-based checks (and one before RL
    /// and one after the last round).
    pub check_every: usize,
    /// With [`Components::select`]: the check's starts: the RL start, the demonstration's
    /// start, then starts drawn uniformly over the region from the run seed (not the grid's
    /// points, which score the result).
    pub check_starts: Vec<CubeStart>,
    /// With [`Components::adv`]: ρ_A, the actor's step toward a' per standard deviation of
    /// advantage.
    pub adv_step: f32,
    /// With [`Components::distill`]: the demonstrations' rows in the final fit as a share of
    /// the kept goal episodes' rows (`[learning] vsil_demo_share`, `--demo-share`; default 0):
    /// they enter max(1, round(share × kept rows / demonstration rows)) times
    /// ([`demo_copies`]). With one copy the demonstration is ~1 % of a 1,000-episode
    /// learner's fit and 2 of 16 pick-and-place learners lost its start (the network pressed
    /// no key there); docs/experiments.md, fourteenth session.
    pub demo_share: f32,
    /// With [`Components::iterate`]: episodes per learner between the refits during the run
    /// (`[learning] vsil_refit_every`). None: a quarter of [`SilConfig::episodes`]
    /// ([`refit_every_for`]). Rounded to whole rounds; [`SilConfig::refit_interval`] resolves it.
    pub refit_every: Option<usize>,
    /// With [`Components::iterate`]: epochs of each refit during the run (`[learning]
    /// vsil_refit_epochs`; default [`SilConfig::fit_epochs`], as the final fit).
    pub refit_epochs: usize,
    /// With [`Components::distill`]: the optimiser of its fits (`[learning] vsil_fit`; default
    /// the scene's `fit`, the paper's per-sample BPM). Minibatch Adam
    /// ([`vt_policy::adam`]) is pick-and-place's: docs/experiments.md, twenty-first session.
    pub fit: vt_policy::FitMethod,
    /// With [`Components::distill`]: epochs of the final fit (`[learning] vsil_fit_epochs`;
    /// default the scene's `sl_epochs`).
    pub fit_epochs: usize,
    /// With [`Components::iterate`]: each refit during the run starts from the acting network
    /// carried into the refit's basis ([`carry_network`]) instead of fresh weights
    /// (`[learning] vsil_refit_warm`; default false). The final fit always starts fresh.
    pub refit_warm: bool,
    /// With [`Components::iterate`]: the final fit too starts from the acting network carried
    /// into its basis, with [`SilConfig::refit_epochs`] (`[learning] vsil_final_warm`; default
    /// false: the final fit starts fresh, with the scene's `sl_epochs`).
    pub final_warm: bool,
}

/// [`SilConfig::refit_every`]'s default: a quarter of Table I's N_max, so a 1,000-episode
/// learner refits three times before the final fit.
pub const REFIT_EVERY: usize = 250;

/// [`SilConfig::refit_every`] for a run of `episodes` per learner when the scene does not set
/// `vsil_refit_every`: a quarter of the run (at least 1), so every run refits three times
/// before its final fit; [`REFIT_EVERY`] for Table I's N_max.
pub fn refit_every_for(episodes: usize) -> usize {
    (episodes / 4).max(1)
}

impl SilConfig {
    /// The defaults for a scene: Table I's N_max, 8 episodes per round over the scene's default
    /// evaluation grid, 2 goal episodes kept per cell, 600 of their rows and 2 epochs per
    /// retraining (measured in docs/experiments.md).
    pub fn for_scene(scene: &Scene, rl_start: CubeStart, learners: usize, seed: u64) -> SilConfig {
        let fit_epochs = scene.vsil.fit_epochs.unwrap_or(scene.trainer.sl_epochs);
        SilConfig {
            episodes: scene.episodes.n_max,
            learners,
            seed,
            rl_start,
            per_round: 8,
            rl_start_slots: 1,
            region: Grid::default_for(scene),
            components: Components::ALL,
            keep_per_cell: 2,
            sil_rows: 600,
            epochs: 2,
            schedule: EpisodeNoiseSchedule::Normalised,
            prior: Prior::Neighbours,
            views: scene.vsil.views.as_deref().and_then(|v| ViewsMode::parse(v).ok()).unwrap_or(ViewsMode::Extend),
            blind_true_state: false,
            check_every: CHECK_EVERY,
            check_starts: check_starts(scene, rl_start, &Grid::default_for(scene), seed),
            adv_step: ADV_STEP,
            demo_share: scene.vsil.demo_share.unwrap_or(0.0),
            refit_every: scene.vsil.refit_every,
            fit: scene.vsil.fit.unwrap_or(scene.trainer.fit),
            fit_epochs,
            refit_epochs: scene.vsil.refit_epochs.unwrap_or(fit_epochs),
            refit_warm: scene.vsil.refit_warm.unwrap_or(false),
            final_warm: scene.vsil.final_warm.unwrap_or(false),
        }
    }

    /// [`SilConfig::refit_every`], or a quarter of the run's episodes when the scene sets none.
    pub fn refit_interval(&self) -> usize {
        self.refit_every.unwrap_or_else(|| refit_every_for(self.episodes)).max(1)
    }

    /// With [`Components::iterate`]: the refits a run of [`SilConfig::episodes`] makes before
    /// its final fit, as the number of episodes per learner after each (none when the run is
    /// shorter than [`SilConfig::refit_interval`]).
    pub fn refits(&self) -> Vec<usize> {
        if !self.components.iterate {
            return Vec::new();
        }
        let e = self.per_round.max(1);
        (1..self.episodes.div_ceil(e)).filter(|&r| refit_due(self, r)).map(|r| r * e).collect()
    }

    /// Cells of the region.
    pub fn cells(&self) -> usize {
        self.region.x.2 * self.region.s.2
    }

    fn cell_of(&self, st: CubeStart) -> usize {
        let idx = |v: f32, r: (f32, f32, usize)| {
            if r.2 <= 1 || r.1 <= r.0 {
                return 0;
            }
            (((v - r.0) / (r.1 - r.0) * (r.2 - 1) as f32).round().max(0.0) as usize).min(r.2 - 1)
        };
        let s = match self.region.axis {
            SecondAxis::Y => st.y,
            SecondAxis::Yaw => st.yaw,
        };
        idx(s, self.region.s) * self.region.x.2 + idx(st.x, self.region.x)
    }

    /// A start drawn uniformly within cell `c` (cells are centred on the grid's points).
    fn sample_in(&self, c: usize, base: CubeStart, rng: &mut Xoshiro256PlusPlus) -> CubeStart {
        let at = |r: (f32, f32, usize), i: usize, u: f32| {
            if r.2 <= 1 {
                return 0.5 * (r.0 + r.1);
            }
            let step = (r.1 - r.0) / (r.2 - 1) as f32;
            r.0 + step * (i as f32 + u - 0.5)
        };
        let (i, j) = (c % self.region.x.2, c / self.region.x.2);
        let x = at(self.region.x, i, rng.random::<f32>());
        let s = at(self.region.s, j, rng.random::<f32>());
        match self.region.axis {
            SecondAxis::Y => CubeStart { x, y: s, yaw: base.yaw },
            SecondAxis::Yaw => CubeStart { x, y: base.y, yaw: s },
        }
    }
}

/// One kept goal episode: its teaching signals, and with [`Components::distill`] what it
/// showed.
#[derive(Debug, Clone)]
struct Kept {
    set: TrainSet,
    seen: Option<Seen>,
}

/// What a kept goal episode showed and did, for [`Components::distill`]'s refit: the camera
/// image, the hand's DOFs and the Δx applied (active columns, times `sign`), per row. The
/// cube's pose is not among them.
#[derive(Debug, Clone)]
pub struct Seen {
    frames: Vec<u8>,
    dof: Vec<f32>,
    actions: Vec<f32>,
}

impl Seen {
    /// From a trajectory recorded with [`vt_learning::RecordFrames`] on; None without frames.
    pub fn of(traj: &Trajectory, active: &[vt_core::Dof], sign: f32) -> Option<Seen> {
        let n = traj.rows.len();
        if n < 2 || traj.frames.is_empty() || traj.frames.len() % n != 0 {
            return None;
        }
        let dof = traj.rows.iter().flat_map(|r| r.dof).collect();
        let actions = traj.rows.iter().flat_map(|r| active.iter().map(move |d| sign * r.delta[d.index()])).collect();
        Some(Seen { frames: traj.frames.clone(), dof, actions })
    }

    /// As a demonstration in `template`'s scene and action space (made by the script, so its
    /// waits are relabelled like several demonstrations'); its cube pose and start are unknown
    /// (NaN) and nothing reads them.
    fn as_demo(&self, template: &Demo) -> Demo {
        let n = self.dof.len() / vt_core::N_DOF;
        Demo {
            scene_text: template.scene_text.clone(),
            scene_name: template.scene_name.clone(),
            active: template.active.clone(),
            control_dt: template.control_dt,
            width: template.width,
            height: template.height,
            maker: crate::demo::Maker::Script,
            cube_start: CubeStart { x: f32::NAN, y: f32::NAN, yaw: f32::NAN },
            hand_initial: template.hand_initial,
            images: self.frames.clone(),
            actions: self.actions.clone(),
            dof: self.dof.clone(),
            cube: vec![f32::NAN; n * 7],
            time: (0..n).map(|t| t as f32 * template.control_dt).collect(),
        }
    }
}

/// A learner's state between rounds.
#[derive(Debug, Clone)]
pub struct SilLearner {
    /// Its network: the one copy of its weights, which the learners' world shares while a
    /// round's episodes and checks run ([`Policies`]).
    pub policy: Arc<Policy>,
    /// Its BPM momentum.
    pub trainer: Trainer,
    /// Per-episode log (episodes in the order they were run: round by round, slot by slot).
    pub log: Vec<EpisodeLog>,
    /// The start of each logged episode.
    pub starts: Vec<CubeStart>,
    /// Per cell: episodes tried and view-based goals reached.
    pub tries: Vec<(u32, u32)>,
    /// Per cell: r_max of the last episode from it (eqs. 15–16 per start cell).
    pub r_max_prev: Vec<f32>,
    /// Why it was stopped, if it was.
    pub stopped: Option<String>,
    /// With [`Components::select`]: the best weights so far by the view-based check and their
    /// score; at the end of the run they become `policy`. It shares the weights it names
    /// until the learner next trains (which then writes a copy of its own).
    pub best: Option<(Arc<Policy>, CheckScore)>,
    /// Every check's score, in order (the first is the SL policy's).
    pub checks: Vec<CheckScore>,
    /// With [`Components::distill`], after the run (with [`Components::iterate`], after each
    /// refit during it): the basis its network reads and how that network was fitted; None:
    /// it reads the model's basis.
    pub distilled: Option<Distilled>,
    kept: Vec<VecDeque<Kept>>,
}

/// A learner's final fit by [`Components::distill`].
#[derive(Debug, Clone, PartialEq)]
pub struct Distilled {
    /// Eq. (1)'s basis, fitted on the demonstrations' and the kept episodes' images.
    pub pca: vt_pca::PcaModel,
    /// BPM loss per epoch of the fit.
    pub loss_curve: Vec<f32>,
    /// Kept goal episodes it was fitted on (beside the demonstrations).
    pub episodes: usize,
    /// Networks averaged into the result ([`Components::ensemble`]; 1 without).
    pub members: usize,
    /// Times the demonstrations' rows entered the fit ([`demo_copies`] of [`SilConfig::demo_share`]).
    pub demo_copies: usize,
}

/// What one view-based check of [`Components::select`] measured for one learner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckScore {
    /// Episodes the learner had run when checked.
    pub episode: usize,
    /// Check starts from which the noise-free actor reached the view-based goal.
    pub goals: u32,
    /// Mean return of the check's episodes.
    pub mean_return: f32,
}

impl CheckScore {
    /// Better than `other`: more view-based goals, or as many and a higher mean return.
    pub fn beats(&self, other: &CheckScore) -> bool {
        self.goals > other.goals || (self.goals == other.goals && self.mean_return > other.mean_return)
    }
}

impl SilLearner {
    /// A fresh learner with `policy` over a region of `cells` cells.
    pub fn new(policy: &Policy, cells: usize) -> SilLearner {
        SilLearner {
            policy: Arc::new(policy.clone()),
            trainer: Trainer::new(&policy.net),
            log: Vec::new(),
            starts: Vec::new(),
            tries: vec![(0, 0); cells],
            r_max_prev: vec![f32::NEG_INFINITY; cells],
            stopped: None,
            best: None,
            checks: Vec::new(),
            distilled: None,
            kept: vec![VecDeque::new(); cells],
        }
    }

    /// Goal episodes kept now.
    pub fn kept_episodes(&self) -> usize {
        self.kept.iter().map(|k| k.len()).sum()
    }
}

/// A run in progress or finished.
pub struct SilRun {
    /// Set-up.
    pub config: SilConfig,
    /// Learners.
    pub learners: Vec<SilLearner>,
    /// Rounds completed.
    pub rounds: usize,
    /// Time per stage.
    pub timing: Timing,
}

impl SilRun {
    /// A fresh run: every learner starts from `model`'s policy.
    pub fn new(model: &Model, config: SilConfig) -> SilRun {
        let cells = config.cells();
        let learners = (0..config.learners).map(|_| SilLearner::new(&model.policy, cells)).collect();
        SilRun { config, learners, rounds: 0, timing: Timing::default() }
    }

    /// Episodes each learner has run.
    pub fn episodes_done(&self) -> usize {
        (self.rounds * self.config.per_round).min(self.config.episodes)
    }

    /// Rounds of a whole run: N_max / per_round, rounded up.
    pub fn total_rounds(&self) -> usize {
        self.config.episodes.div_ceil(self.config.per_round.max(1))
    }
}

/// The start of slot `j` of learner `k` in round `n`: slot 0 the RL start, the others drawn
/// cell by cell with weight p(1 − p) + 0.02 from the learner's view-based goal rate p
/// (Laplace-smoothed: an untried cell has p = ½, the largest weight).
fn pick_starts(cfg: &SilConfig, learner: &SilLearner, k: usize, n: usize) -> Vec<CubeStart> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(cfg.seed.wrapping_add(k as u64), STARTS + n as u64));
    let weights = cell_weights(cfg, &learner.tries);
    let total: f64 = weights.iter().sum();
    (0..cfg.per_round)
        .map(|j| {
            if j < cfg.rl_start_slots.max(1) || !cfg.components.curriculum {
                return cfg.rl_start;
            }
            let mut u = rng.random::<f64>() * total;
            let mut c = weights.len() - 1;
            for (i, w) in weights.iter().enumerate() {
                if u < *w {
                    c = i;
                    break;
                }
                u -= w;
            }
            cfg.sample_in(c, cfg.rl_start, &mut rng)
        })
        .collect()
}

/// The curriculum's weight p(1 − p) + 0.02 of every cell from its (tries, goals) and
/// `cfg.prior`.
pub fn cell_weights(cfg: &SilConfig, tries: &[(u32, u32)]) -> Vec<f64> {
    let (nx, ns) = (cfg.region.x.2.max(1), cfg.region.s.2.max(1));
    let rate = |c: usize| {
        let (t, g) = tries[c];
        if t == 0 { 0.5 } else { g as f64 / t as f64 }
    };
    (0..tries.len())
        .map(|c| {
            let (t, g) = (tries[c].0 as f64, tries[c].1 as f64);
            let p = match cfg.prior {
                Prior::Uniform => (g + 1.0) / (t + 2.0),
                Prior::Neighbours => {
                    let (i, j) = ((c % nx) as i64, (c / nx) as i64);
                    let mut best = 0f64;
                    for dj in -1..=1i64 {
                        for di in -1..=1i64 {
                            let (a, b) = (i + di, j + dj);
                            if (di, dj) != (0, 0) && a >= 0 && b >= 0 && a < nx as i64 && b < ns as i64 {
                                best = best.max(rate((b * nx as i64 + a) as usize));
                            }
                        }
                    }
                    (g + best) / (t + 2.0)
                }
            };
            p * (1.0 - p) + 0.02
        })
        .collect()
}

/// The teaching signals of a goal episode (§V applied to the learner's own success): for every
/// step at which it acted, input s_t, actor target the executed action a'_t (clamped to the
/// actuator's ±1), critic target V(s_t) by eqs. (2)–(3) on the episode's rewards, V = 0 at the
/// goal. `sign` = −1 turns it into the opposite of imitation (a broken variant for the tests).
fn goal_signals(traj: &Trajectory, gamma: f32, value_scale: f32, n_in: usize, a: usize, sign: f32) -> TrainSet {
    let n = traj.rows.len();
    let mut set = TrainSet::new(n_in, a + 1);
    if n < 2 {
        return set;
    }
    let rewards: Vec<f32> = traj.rows.iter().map(|r| r.reward).collect();
    let mut values = vec![0f32; n];
    demo_values(&rewards, gamma, &mut values);
    let taken = |t: usize, j: usize| traj.taken_actions[t * a + j].clamp(-1.0, 1.0);
    let mut tgt = vec![0f32; a + 1];
    // The last row is the goal observation, at which the agent no longer acted (its input is
    // stale): only rows 0..n−1 teach.
    for t in 0..n - 1 {
        for j in 0..a {
            let mean = traj.mean_actions[t * a + j];
            tgt[j] = mean + sign * (taken(t, j) - mean);
        }
        tgt[a] = values[t] / value_scale;
        set.push(&traj.inputs[t * n_in..(t + 1) * n_in], &tgt);
    }
    set
}

/// Runs (or continues) `run` for all its rounds or until `stop` is set; `progress(run)` after
/// every round. `sign` is +1 (−1 only in the tests' broken variant).
pub fn run_sil(
    scene: &Scene,
    model: &Model,
    demos: &[Demo],
    run: &mut SilRun,
    stop: &AtomicBool,
    sign: f32,
    mut progress: impl FnMut(&SilRun),
) -> Result<bool, String> {
    let cfg = run.config.clone();
    if cfg.components.handmask && model.hand_masked.is_none() {
        return Err(
            "--components handmask: the model carries no hand-masked goal (set `Model::hand_masked` with `calibrate::hand_masked_spec`)"
                .into(),
        );
    }
    let k = run.learners.len();
    let e = cfg.per_round.max(1);
    let total = run.total_rounds();
    let slots = k * e;
    let nets: Vec<usize> = (0..slots).map(|s| s / e).collect();
    let mut app = sil_world(scene, model, demos, &cfg, &run.learners, &nets);
    let demo_set = teaching_signals(scene, &model.pca, &model.policy, demos);
    let (fit_scene, refit_scene) = fit_scenes(scene, &cfg);
    let members = if cfg.components.ensemble { DISTILL_MEMBERS } else { 1 };
    let refits = cfg.refits();
    let replay_demo = if cfg.components.replay { replay_source(&cfg, model, demos) } else { None };
    let params = crate::rl::target_params(scene, model);
    let select = cfg.components.select;
    if select && run.rounds == 0 && run.learners.iter().all(|l| l.checks.is_empty()) {
        let t_check = Instant::now();
        check_learners(&mut app, run, 0);
        run.timing.add_round(0.0, 0.0, t_check.elapsed().as_secs_f64());
    }
    while run.rounds < total {
        if stop.load(Ordering::SeqCst) {
            return Ok(false);
        }
        let n = run.rounds;
        // The last round runs only the episodes left of N_max.
        let live = e.min(cfg.episodes - n * e);
        let t_round = Instant::now();
        // The world shares the learners' weights for the round's episodes (no copy); it lets
        // go of them once they ended, so the updates below write each learner's one copy.
        app.world_mut().insert_resource(Policies::share(run.learners.iter().map(|l| Arc::clone(&l.policy))));
        let (starts, cells, sig) = start_round(&mut app, scene, run, replay_demo, live);
        let clock0 = *app.world().resource::<StageClock>();
        while !crate::learn::all_done(&mut app) {
            app.update();
        }
        let clock = *app.world().resource::<StageClock>();
        let pca = clock.project - clock0.project;
        let eps = finished_episodes(&mut app, cfg.blind_true_state);
        app.world_mut().resource_mut::<Policies>().release();
        let t_bpm = Instant::now();
        let hyper = Update {
            params,
            gamma: scene.targets.gamma,
            learning_rate: scene.trainer.learning_rate,
            momentum: scene.trainer.momentum,
            sign,
            r_goal: scene.reward.r_goal,
        };
        let round = Round { starts: &starts, cells: &cells, sig: &sig, eps: &eps, n, live };
        update_learners(&mut run.learners, &cfg, &hyper, &demo_set, &round);
        let refit = refits.contains(&((run.rounds + 1) * e));
        if refit {
            // `iterate`: the fit distill makes at the end, now, and the fitted network acts
            // from the next round on in its own basis (a world rebuilt around it).
            let r = ((run.rounds + 1) * e) as u64;
            distill_all(&mut run.learners, &refit_scene, demos, &cfg, members, DISTILL + r, cfg.refit_warm.then_some(&model.pca), stop);
            if stop.load(Ordering::SeqCst) {
                return Ok(false);
            }
            app = sil_world(scene, model, demos, &cfg, &run.learners, &nets);
        }
        let bpm = t_bpm.elapsed().as_secs_f64();
        let wall = t_round.elapsed().as_secs_f64();
        for learner in &mut run.learners {
            for le in learner.log.iter_mut().rev().take(live) {
                le.wall = wall as f32;
            }
        }
        run.timing.add_round(pca, bpm, wall);
        run.rounds += 1;
        if select && (run.rounds % cfg.check_every.max(1) == 0 || run.rounds == total) {
            let t_check = Instant::now();
            check_learners(&mut app, run, run.episodes_done());
            run.timing.add_round(0.0, 0.0, t_check.elapsed().as_secs_f64());
        }
        progress(run);
    }
    let fit_scene = if cfg.components.iterate && cfg.final_warm { &refit_scene } else { &fit_scene };
    Ok(finish_run(run, fit_scene, model, demos, members, stop))
}

/// Resets every slot of the learners' world for round `run.rounds`: each learner's starts
/// ([`pick_starts`]) and exploration; slots past `live` (the last round's) and stopped
/// learners' idle. Returns each slot's start, its cell and its (σ, σ_e).
#[allow(clippy::type_complexity, reason = "three per-slot columns that run_sil reads apart")]
fn start_round(
    app: &mut bevy_app::App,
    scene: &Scene,
    run: &SilRun,
    replay_demo: Option<(&Demo, i32)>,
    live: usize,
) -> (Vec<CubeStart>, Vec<usize>, Vec<(f32, f32)>) {
    let (cfg, n) = (&run.config, run.rounds);
    let e = cfg.per_round.max(1);
    let starts: Vec<CubeStart> = (0..run.learners.len()).flat_map(|i| pick_starts(cfg, &run.learners[i], i, n)).collect();
    let cells: Vec<usize> = starts.iter().map(|s| cfg.cell_of(*s)).collect();
    // Eqs. (15)–(16) per start cell: the previous episode from the same cell decides σ.
    let mut sig = vec![(0f32, 0f32); starts.len()];
    crate::rl::reset_slots(app, &starts, |s| {
        let lr = &run.learners[s / e];
        if lr.stopped.is_some() || s % e >= live {
            return None;
        }
        let replay = replay_demo.filter(|_| s % e > 0);
        let ex = episode_exploration(cfg, scene, lr, lr.r_max_prev[cells[s]], s / e, n * e + s % e, replay);
        sig[s] = (ex.sigma, ex.sigma_e);
        Some(ex)
    });
    (starts, cells, sig)
}

/// The scenes `distill` fits in: at the end of the run (`scene` with the network's cube inputs
/// when `cubeview`, and the run's fit method and epochs) and at `iterate`'s refits (the same
/// with the refit epochs).
fn fit_scenes(scene: &Scene, cfg: &SilConfig) -> (Scene, Scene) {
    let mut fit_scene = scene.clone();
    fit_scene.network.cube_inputs |= cfg.components.cubeview;
    fit_scene.trainer.fit = cfg.fit;
    fit_scene.trainer.sl_epochs = cfg.fit_epochs.max(1);
    let mut refit_scene = fit_scene.clone();
    refit_scene.trainer.sl_epochs = cfg.refit_epochs.max(1);
    (fit_scene, refit_scene)
}

/// One round's finished episodes, by slot, and where and how they ran.
struct Round<'a> {
    /// Each slot's start and its cell.
    starts: &'a [CubeStart],
    cells: &'a [usize],
    /// Each slot's (σ, σ_e).
    sig: &'a [(f32, f32)],
    /// (slot, episode, trajectory), slot order.
    eps: &'a [(usize, Episode, Trajectory)],
    /// The round's index, and how many of each learner's `per_round` slots ran.
    n: usize,
    live: usize,
}

/// Every learner that is not stopped learns from its slots' episodes of `round` (in parallel;
/// each from its own seed, so the result does not depend on the thread count).
fn update_learners(learners: &mut [SilLearner], cfg: &SilConfig, hyper: &Update, demo_set: &TrainSet, round: &Round) {
    let e = cfg.per_round.max(1);
    learners.par_iter_mut().enumerate().for_each(|(i, learner)| {
        if learner.stopped.is_some() {
            return;
        }
        let mine: Vec<Finished> = round.eps[i * e..i * e + round.live]
            .iter()
            .map(|(s, ep, traj)| Finished {
                cell: round.cells[*s],
                start: round.starts[*s],
                episode: ep,
                trajectory: traj,
                sigma: round.sig[*s],
            })
            .collect();
        let seed = derive_seed(cfg.seed.wrapping_add(i as u64), RETRAIN + round.n as u64);
        update_learner(learner, cfg, hyper, demo_set, &mine, round.n, seed);
    });
}

/// The run's result after its last round: with `distill`, each learner's distilled network
/// (fitted in `fit_scene`); with `select`, its best checked weights. False when stopped.
fn finish_run(run: &mut SilRun, fit_scene: &Scene, model: &Model, demos: &[Demo], members: usize, stop: &AtomicBool) -> bool {
    let cfg = run.config.clone();
    if cfg.components.distill {
        // The distilled network is the result: it reads a basis of its own, which the
        // learners' world cannot show it, and it is fitted on the kept episodes whichever
        // weights `select` preferred.
        let t_fit = Instant::now();
        let final_warm = cfg.components.iterate && cfg.final_warm;
        distill_all(&mut run.learners, fit_scene, demos, &cfg, members, DISTILL, final_warm.then_some(&model.pca), stop);
        run.timing.add_round(0.0, t_fit.elapsed().as_secs_f64(), t_fit.elapsed().as_secs_f64());
        return !stop.load(Ordering::SeqCst);
    }
    if cfg.components.select {
        for l in &mut run.learners {
            if let Some((p, _)) = &l.best {
                l.policy = p.clone();
            }
        }
    }
    true
}

/// [`distill_learner`] for every learner in parallel, learner i's fit seeded from
/// `derive_seed(seed + i, stream)` (the final fit's stream [`DISTILL`], a refit's `DISTILL` +
/// the episodes done).
#[allow(clippy::too_many_arguments, reason = "the fit's inputs as run_sil holds them")]
fn distill_all(
    learners: &mut [SilLearner],
    scene: &Scene,
    demos: &[Demo],
    cfg: &SilConfig,
    members: usize,
    stream: u64,
    warm: Option<&vt_pca::PcaModel>,
    stop: &AtomicBool,
) {
    learners.par_iter_mut().enumerate().for_each(|(i, learner)| {
        let seed = derive_seed(cfg.seed.wrapping_add(i as u64), stream);
        distill_learner(learner, scene, demos, cfg.demo_share, members, seed, warm, stop);
    });
}

/// Whether [`Components::iterate`] refits after round `rounds_done` (counted from 1): when the
/// learner's episode count crosses a multiple of [`SilConfig::refit_every`] in that round.
fn refit_due(cfg: &SilConfig, rounds_done: usize) -> bool {
    let (e, every) = (cfg.per_round.max(1), cfg.refit_interval());
    (rounds_done * e) / every > ((rounds_done - 1) * e) / every
}

/// The learners' world: one slot per (learner, episode of the round), `nets` naming each
/// slot's learner, with the carry waypoint, frames recorded for `distill`, and the learners
/// whose network a refit made ([`Components::iterate`]) reading their own basis
/// ([`vt_pca::ActorBases`]).
fn sil_world(scene: &Scene, model: &Model, demos: &[Demo], cfg: &SilConfig, learners: &[SilLearner], nets: &[usize]) -> bevy_app::App {
    let mut app = crate::rl::learner_world(
        scene,
        model,
        Policies::share(learners.iter().map(|l| Arc::clone(&l.policy))),
        &vec![cfg.rl_start; nets.len()],
        nets,
    );
    if let Some(w) = waypoint(cfg, scene, demos) {
        app.insert_resource(w);
    }
    // Distill refits on what the goal episodes saw: their frames are recorded.
    app.insert_resource(vt_learning::RecordFrames(cfg.components.distill));
    let mut bases = Vec::new();
    let index: Vec<Option<usize>> = learners
        .iter()
        .map(|l| {
            l.distilled.as_ref().map(|d| {
                bases.push(d.pca.clone());
                bases.len() - 1
            })
        })
        .collect();
    if !bases.is_empty() {
        let slot_basis = nets.iter().map(|&n| index[n]).collect();
        app.insert_resource(vt_pca::ActorBases::new(bases, slot_basis).expect("one basis per refitted learner"));
    }
    app
}

/// The exploration of one episode (eqs. 6–10, 15–16 per start cell, with the opt-in
/// `segments` and `replay`): `prev` the r_max of the learner's last episode from the same cell,
/// `ep_index` the learner's episode index; its seed streams are the learner's.
fn episode_exploration(
    cfg: &SilConfig,
    l: &crate::scene::Scene,
    lr: &SilLearner,
    prev: f32,
    learner: usize,
    ep_index: usize,
    replay: Option<(&Demo, i32)>,
) -> Exploration {
    let sigma = step_sigma(prev, l.reward.r_goal, l.exploration.sigma_normal, l.exploration.sigma_goal);
    let sigma_e = episode_sigma(prev, l.reward.r_goal, l.exploration.c, ep_index, cfg.episodes, cfg.schedule);
    let learner_seed = cfg.seed.wrapping_add(learner as u64);
    let ep = ep_index as u64;
    let rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(learner_seed, EXPLORE + ep));
    let segment = if cfg.components.segments { draw_segment(learner_seed, ep, lr.policy.n_act(), l.episodes.t_max) } else { None };
    let replay = replay.and_then(|(d, half)| draw_replay(learner_seed, ep, d, &lr.policy.increment, half));
    Exploration::start(sigma, sigma_e, lr.policy.n_act(), rng)
        .with_period(l.exploration.episode_noise_period)
        .with_keys(cfg.components.keys)
        .with_segment(segment)
        .with_replay(replay)
}

/// The ended episodes of a round by slot; with `blind` the cube's true pose is replaced by NaN
/// in every recorded step ([`SilConfig::blind_true_state`]).
fn finished_episodes(app: &mut bevy_app::App, blind: bool) -> Vec<(usize, Episode, Trajectory)> {
    let world = app.world_mut();
    // Frames (recorded for `distill`) are copied only from goal episodes, the only ones kept.
    let copy = |ep: &Episode, t: &Trajectory| Trajectory {
        rows: t.rows.clone(),
        inputs: t.inputs.clone(),
        mean_actions: t.mean_actions.clone(),
        taken_actions: t.taken_actions.clone(),
        frames: if ep.status == EpisodeStatus::Goal { t.frames.clone() } else { Vec::new() },
    };
    let mut eps: Vec<(usize, Episode, Trajectory)> =
        world.query::<(&Slot, &Episode, &Trajectory)>().iter(world).map(|(s, ep, t)| (s.index(), ep.clone(), copy(ep, t))).collect();
    eps.sort_by_key(|x| x.0);
    if blind {
        for (_, _, t) in &mut eps {
            t.rows.iter_mut().for_each(|r| r.cube = [f32::NAN; 3]);
        }
    }
    eps
}

/// [`Components::select`]'s check, in the learners' own world: every learner's noise-free
/// actor (σ = σ_e = 0 in eq. 6; rounded to key presses when the run acts in keys) plays
/// [`SilConfig::check_starts`], `per_round` at a time; its score is the number of view-based
/// goals (r ≥ r_goal, after the carry waypoint where there is one) and the mean return. A
/// score that beats the learner's best so far makes the current weights its best. Reads only
/// the episodes' ends and returns (images and hand DOFs): never the cube's pose.
fn check_learners(app: &mut bevy_app::App, run: &mut SilRun, episode: usize) {
    let cfg = &run.config;
    let (k, e) = (run.learners.len(), cfg.per_round.max(1));
    let mut score = vec![(0u32, 0f64, 0u32); k];
    app.world_mut().insert_resource(Policies::share(run.learners.iter().map(|l| Arc::clone(&l.policy))));
    for chunk in cfg.check_starts.chunks(e) {
        let starts: Vec<CubeStart> = (0..k * e).map(|s| chunk.get(s % e).copied().unwrap_or(cfg.rl_start)).collect();
        let learners = &run.learners;
        crate::rl::reset_slots(app, &starts, |s| {
            let l = &learners[s / e];
            if l.stopped.is_some() || s % e >= chunk.len() {
                return None;
            }
            let n_act = l.policy.n_act();
            Some(Exploration::start(0.0, 0.0, n_act, Xoshiro256PlusPlus::seed_from_u64(0)).with_keys(cfg.components.keys))
        });
        while !crate::learn::all_done(app) {
            app.update();
        }
        let world = app.world_mut();
        for (slot, ep) in world.query::<(&Slot, &Episode)>().iter(world) {
            let s = slot.index();
            if s % e >= chunk.len() || run.learners[s / e].stopped.is_some() {
                continue;
            }
            let sc = &mut score[s / e];
            sc.0 += (ep.status == EpisodeStatus::Goal) as u32;
            sc.1 += ep.ret as f64;
            sc.2 += 1;
        }
    }
    for (l, (goals, ret, n)) in run.learners.iter_mut().zip(score) {
        if l.stopped.is_some() || n == 0 {
            continue;
        }
        let s = CheckScore { episode, goals, mean_return: (ret / n as f64) as f32 };
        l.checks.push(s);
        if l.best.as_ref().is_none_or(|(_, b)| s.beats(b)) {
            l.best = Some((Arc::clone(&l.policy), s));
        }
    }
    app.world_mut().resource_mut::<Policies>().release();
}

/// The carry waypoint of the goal check when [`Components::waypoint`] is on and the task has
/// one ([`crate::waypoint::from_demos`]); the run's final checks use the same.
pub fn waypoint(cfg: &SilConfig, scene: &Scene, demos: &[Demo]) -> Option<vt_learning::Waypoint> {
    cfg.components.waypoint.then(|| crate::waypoint::from_demos(scene, demos)).flatten()
}

/// One finished episode of a learner's round, as [`update_learner`] reads it.
pub struct Finished<'a> {
    /// Its start's cell of the region.
    pub cell: usize,
    /// Its start (logged, never learned from).
    pub start: CubeStart,
    /// How it ended (view-based).
    pub episode: &'a Episode,
    /// What the agent saw and did.
    pub trajectory: &'a Trajectory,
    /// (σ, σ_e) it explored with.
    pub sigma: (f32, f32),
}

/// The learning constants of [`update_learner`].
#[derive(Debug, Clone, Copy)]
pub struct Update {
    /// The paper's target parameters (eqs. 4, 5, 11).
    pub params: TargetParams,
    /// γ of eqs. (2)–(3) for the kept episodes' values.
    pub gamma: f32,
    /// BPM learning rate.
    pub learning_rate: f32,
    /// BPM momentum.
    pub momentum: f32,
    /// +1; −1 imitates the opposite of what succeeded (the tests' broken variant).
    pub sign: f32,
    /// r_goal, for eqs. (15)–(16)'s "the previous episode reached the goal".
    pub r_goal: f32,
}

/// A learner's update after round `n` (the algorithm of this module, step by step):
/// 1. per episode: count it in its cell's view-based goal rate and keep its r_max (eqs. 15–16
///    per cell); the paper's targets (eqs. 4, 5, 11) when `actor_critic` is on; a goal episode
///    becomes teaching signals kept in its cell (`self_imitation`);
/// 2. the retraining set: those targets, the demonstrations' teaching signals (§V), and
///    `sil_rows` rows drawn uniformly from the kept episodes;
/// 3. `epochs` of BPM over it, shuffled by `seed`; a non-finite or exploding loss stops the
///    learner.
///
/// [`Components::replay`]'s demonstration (the first) and the region's half-width along x in
/// key presses; None without a demonstration or an x DOF.
fn replay_source<'a>(cfg: &SilConfig, model: &Model, demos: &'a [Demo]) -> Option<(&'a Demo, i32)> {
    let ix = model.policy.active.iter().position(|d| *d == vt_core::Dof::X)?;
    let half = 0.5 * (cfg.region.x.1 - cfg.region.x.0) / model.policy.increment[ix];
    Some((demos.first()?, half.round() as i32))
}

/// [`Components::distill`]: `learner`'s PCA basis and network fitted afresh, as `train` fits
/// several demonstrations ([`crate::learn::fit_supervised`], waits relabelled), on `demos`
/// and every goal episode it kept, taken as demonstrations of their own ([`Seen::as_demo`]):
/// eq. (1) on the demonstrations' images and every s-th kept frame (at most
/// [`DISTILL_PCA_IMAGES`] in all), weights drawn from `seed`, the scene's `sl_epochs` of BPM
/// (a third of the row passes, 3 M, gave 20, 25, 36, 8 of 45 where the full fit gave 35, 40,
/// 38, 32, both with each cell's episodes newest first; this order, oldest first, gave 41,
/// 28, 38, 15: docs/experiments.md, eleventh session). The basis matters: nine scripted demonstrations at the
/// grid columns taught pick-and-place 31 of 45 poses with their own basis and 6 of 45 with the
/// centre one's (docs/experiments.md, eleventh session). Only images, the hand's DOFs and the
/// keys pressed are read. Its momentum starts anew; `stop` interrupts it (the learner is then
/// left as it was).
///
/// With `members` > 1 ([`Components::ensemble`]) the result is the mean of that many networks
/// fitted in the same basis ([`distill_fits`]; member 0 is the one-fit network).
///
/// With `warm` (the world's basis, [`SilConfig::refit_warm`]) the fit starts from the acting
/// network carried into the new basis ([`carry_network`]) from the basis it reads: its own
/// after a refit, else the world's.
#[allow(clippy::too_many_arguments, reason = "the fit's inputs; distill_all and the final fit pass different scenes and warm starts")]
fn distill_learner(
    learner: &mut SilLearner,
    scene: &Scene,
    demos: &[Demo],
    demo_share: f32,
    members: usize,
    seed: u64,
    warm: Option<&vt_pca::PcaModel>,
    stop: &AtomicBool,
) {
    if learner.stopped.is_some() {
        return;
    }
    let start = warm.map(|world| (learner.distilled.as_ref().map_or(world, |d| &d.pca), &*learner.policy));
    let seen: Vec<&Seen> = learner.kept.iter().flatten().filter_map(|k| k.seen.as_ref()).collect();
    let np = scene.camera.pixels();
    let demo_copies =
        demo_copies(demo_share, demos.iter().map(|d| d.images.len() / np).sum(), seen.iter().map(|s| s.frames.len() / np).sum());
    let (pca, _, nets) = match distill_fits(scene, demos, demo_copies, &seen, seed, members, start, stop) {
        Ok(f) => f,
        Err(e) if !stop.load(Ordering::SeqCst) => {
            learner.stopped = Some(format!("the final fit failed: {e}"));
            return;
        }
        Err(_) => return,
    };
    let n = nets.len();
    let loss_curve = (0..nets[0].1.len()).map(|e| nets.iter().map(|(_, c)| c[e]).sum::<f32>() / n as f32).collect();
    let net = if n == 1 { nets[0].0.net.clone() } else { Mlp::average(&nets.iter().map(|(p, _)| p.net.clone()).collect::<Vec<_>>()) };
    let fitted = &nets[0].0;
    learner.trainer = Trainer::new(&net);
    learner.policy = Arc::new(Policy {
        net,
        score_scale: fitted.score_scale,
        hand_inputs: fitted.hand_inputs,
        cube_inputs: fitted.cube_inputs,
        prev_action: fitted.prev_action,
        ..Policy::clone(&learner.policy)
    });
    learner.distilled = Some(Distilled { pca, loss_curve, episodes: seen.len(), members: n, demo_copies });
}

/// How many times [`distill_fits`] takes the demonstrations' `demo_rows` beside `kept_rows`
/// of goal episodes so that they make `share` of the latter: max(1, round(share × kept_rows /
/// demo_rows)), at most 1,000.
pub fn demo_copies(share: f32, demo_rows: usize, kept_rows: usize) -> usize {
    if demo_rows == 0 || share.is_nan() || share <= 0.0 {
        return 1;
    }
    ((share as f64 * kept_rows as f64 / demo_rows as f64).round() as usize).clamp(1, 1000)
}

/// `from`'s network carried into `to`'s inputs: a network with `to`'s layout (its basis
/// `to_pca`, score scale, hand and cube inputs) that outputs what `from` outputs, reading
/// `from_pca`, for every image in the span of `to_pca`'s components (up to rounding).
///
/// `from` reads u = σ_f U_fᵀ(I − Ī_f) (eq. 1's scores, scaled). For I = Ī_t + U_t w,
/// u = σ_f U_fᵀU_t w + σ_f U_fᵀ(Ī_t − Ī_f), and `to` reads u' = σ_t w, so the score columns
/// of the first layer become W₁ (σ_f/σ_t) U_fᵀU_t and its biases b₁ + W₁ σ_f U_fᵀ(Ī_t − Ī_f).
/// The other inputs (a_{t−1}, the hand's DOFs, the cube's view) keep their weights; those
/// `to` reads and `from` did not get zero weights. None when the two cannot be matched
/// (other actions or outputs, other hidden width, or inputs `to` lacks).
pub fn carry_network(from: &Policy, from_pca: &vt_pca::PcaModel, to: &Policy, to_pca: &vt_pca::PcaModel) -> Option<Mlp> {
    let (kf, kt, np) = (from.n_pc(), to.n_pc(), from_pca.n_pixel);
    let fits = from.active == to.active
        && from.increment == to.increment
        && from.value_scale == to.value_scale
        && from.net.n_out == to.net.n_out
        && from.net.n_hidden == to.net.n_hidden
        && kf == from_pca.n_pc
        && kt == to_pca.n_pc
        && np == to_pca.n_pixel
        && (to.hand_inputs || !from.hand_inputs)
        && (to.cube_inputs || !from.cube_inputs);
    if !fits {
        return None;
    }
    // M = U_fᵀU_t (kf × kt) and c = U_fᵀ(Ī_t − Ī_f), summed in f64 over the pixels.
    let (mut m, mut c) = (vec![0f64; kf * kt], vec![0f64; kf]);
    for p in 0..np {
        let (uf, ut) = (&from_pca.basis[p * kf..(p + 1) * kf], &to_pca.basis[p * kt..(p + 1) * kt]);
        let d = (to_pca.mean[p] - from_pca.mean[p]) as f64;
        for (i, &a) in uf.iter().enumerate() {
            c[i] += a as f64 * d;
            for (j, &b) in ut.iter().enumerate() {
                m[i * kt + j] += a as f64 * b as f64;
            }
        }
    }
    let (nh, a) = (from.net.n_hidden, from.n_act());
    let ratio = from.score_scale as f64 / to.score_scale as f64;
    // The old network with zero weights on the inputs `to` adds, then its score columns remapped.
    let mut net = from.net.clone();
    if to.hand_inputs && !from.hand_inputs {
        net = net.with_inputs_inserted(kf + a, a);
    }
    if to.cube_inputs && !from.cube_inputs {
        net = net.with_inputs_inserted(net.n_in, vt_core::CUBE_VIEW_INPUTS);
    }
    let rest = net.n_in - kf;
    let n_in = kt + rest;
    let mut w1 = Vec::with_capacity(nh * n_in);
    for h in 0..nh {
        let row = &net.w1[h * net.n_in..(h + 1) * net.n_in];
        for j in 0..kt {
            w1.push((0..kf).map(|i| row[i] as f64 * m[i * kt + j]).sum::<f64>() as f32 * ratio as f32);
        }
        w1.extend_from_slice(&row[kf..]);
        let shift: f64 = (0..kf).map(|i| row[i] as f64 * from.score_scale as f64 * c[i]).sum();
        net.b1[h] += shift as f32;
    }
    Some(Mlp { n_in, w1, ..net })
}

/// [`Components::distill`]'s fit (see [`distill_learner`]) of `demos` (the first gives the
/// scene and action space) and the goal episodes `seen`: the one fit of
/// [`distill_fits`], the demonstrations' rows entering `demo_copies` times.
pub fn distill(
    scene: &Scene,
    demos: &[Demo],
    demo_copies: usize,
    seen: &[&Seen],
    seed: u64,
    stop: &AtomicBool,
) -> Result<crate::learn::Supervised, String> {
    let (pca, pca_warning, mut nets) = distill_fits(scene, demos, demo_copies, seen, seed, 1, None, stop)?;
    let (policy, loss_curve) = nets.pop().ok_or("no fit")?;
    Ok(crate::learn::Supervised { pca, policy, loss_curve, pca_warning })
}

/// The basis of [`distill`] (with eq. 1's warning when fewer components exist) and `n`
/// networks fitted in it on the same teaching signals (the demonstrations' rows `demo_copies`
/// times, the goal episodes' once; the basis sees each demonstration frame once),
/// fit c's weights and shuffle drawn from `derive_seed(seed, 2c)` and
/// `derive_seed(seed, 2c + 1)` (fit 0: the seeds of one fit). With `start` (a network and the
/// basis it reads) every fit starts from that network carried into the new basis
/// ([`carry_network`]) instead of fresh weights, where it can be carried.
#[allow(clippy::too_many_arguments, reason = "called by distill, distill_learner and the examples, which hold different parts of a run")]
pub fn distill_fits(
    scene: &Scene,
    demos: &[Demo],
    demo_copies: usize,
    seen: &[&Seen],
    seed: u64,
    n: usize,
    start: Option<(&vt_pca::PcaModel, &Policy)>,
    stop: &AtomicBool,
) -> Result<(vt_pca::PcaModel, Option<String>, Vec<(Policy, Vec<f32>)>), String> {
    let template = demos.first().ok_or("distill needs the demonstrations")?;
    let kept: Vec<Demo> = seen.iter().map(|s| s.as_demo(template)).collect();
    let np = scene.camera.pixels();
    let mut images: Vec<u8> = demos.iter().flat_map(|d| d.images.iter().copied()).collect();
    let kept_frames: usize = seen.iter().map(|s| s.frames.len() / np).sum();
    let room = distill_pca_images(scene).saturating_sub(images.len() / np).max(1);
    let stride = kept_frames.div_ceil(room).max(1);
    for (i, f) in seen.iter().flat_map(|s| s.frames.chunks_exact(np)).enumerate() {
        if i % stride == 0 {
            images.extend_from_slice(f);
        }
    }
    let mut relabelled = scene.clone();
    if relabelled.supervised.hesitations != crate::scene::Hesitations::Every {
        relabelled.supervised.hesitations = crate::scene::Hesitations::All;
    }
    relabelled.network.hand_inputs |= DISTILL_HAND_INPUTS;
    // `[learning] vsil_hidden`: distill's own width, apart from the SL network's.
    relabelled.network.n_hidden = scene.vsil.hidden.unwrap_or(scene.network.n_hidden);
    let (pca, warning) = crate::learn::fit_basis(&relabelled, &images)?;
    drop(images);
    let mut set = None;
    let mut nets = Vec::with_capacity(n);
    for c in 0..n as u64 {
        let mut policy = crate::learn::untrained_policy(&relabelled, &pca, derive_seed(seed, 2 * c));
        if let Some(net) = start.and_then(|(from_pca, from)| carry_network(from, from_pca, &policy, &pca)) {
            policy.net = net;
        }
        // The teaching signals depend on the policy's scales, not its weights: built once.
        // The demonstrations' rows are projected once and repeated `demo_copies` times (every
        // wait relabelled, so a demonstration's rows do not depend on what else is fitted).
        let set = set.get_or_insert_with(|| {
            let demo_rows = crate::learn::teaching_signals(&relabelled, &pca, &policy, demos);
            let mut rows = TrainSet::new(demo_rows.n_in, demo_rows.n_out);
            for _ in 0..demo_copies.max(1) {
                rows.extend(&demo_rows);
            }
            rows.extend(&crate::learn::teaching_signals(&relabelled, &pca, &policy, &kept));
            rows
        });
        nets.push(crate::learn::fit_network(
            &relabelled,
            policy,
            set,
            derive_seed(seed, 2 * c + 1),
            scene.trainer.sl_epochs,
            scene.trainer.learning_rate,
            |_, loss| {
                if stop.load(Ordering::SeqCst) {
                    return Err("interrupted".into());
                }
                if loss > LOSS_LIMIT {
                    return Err(format!("loss {loss:.3e}"));
                }
                Ok(())
            },
        )?);
    }
    Ok((pca, warning, nets))
}

/// Reads only the episodes' rewards, ends, inputs and actions: nothing of the cube's pose.
pub fn update_learner(learner: &mut SilLearner, cfg: &SilConfig, u: &Update, demo_set: &TrainSet, eps: &[Finished], n: usize, seed: u64) {
    let (n_in, a) = (demo_set.n_in, demo_set.n_out - 1);
    // After a refit ([`Components::iterate`]) the acting network reads its own basis and is
    // not retrained until the next refit: the round only keeps its episodes and rates.
    let trains = learner.distilled.is_none();
    let mut set = TrainSet::new(n_in, a + 1);
    for (j, f) in eps.iter().enumerate() {
        let (c, ep, traj) = (f.cell, f.episode, f.trajectory);
        let goal = ep.status == EpisodeStatus::Goal;
        if !matches!(ep.status, EpisodeStatus::Aborted(_)) {
            learner.tries[c].0 += 1;
            learner.tries[c].1 += goal as u32;
            // Eqs. (15)–(16) ask whether the previous episode reached the goal. With a waypoint
            // an episode can see r ≥ r_goal without reaching it (a slide): only a goal episode
            // keeps an r_max at or above r_goal. With `handmask` a goal episode keeps its own
            // eq. (14) r_max, which may lie below r_goal (the hand elsewhere): eqs. 15–16 then
            // keep σ_normal after it. That is how the handmask runs were measured; raising such
            // an r_max to r_goal (σ_goal after every goal) is untried.
            learner.r_max_prev[c] = if goal { ep.r_max } else { ep.r_max.min(u.r_goal.next_down()) };
        }
        if trains && cfg.components.actor_critic && !cfg.components.adv {
            episode_targets(traj, ep.status, &u.params, &mut set);
        }
        if cfg.components.self_imitation && goal {
            let kept = &mut learner.kept[c];
            let seen = if cfg.components.distill { Seen::of(traj, &learner.policy.active, u.sign) } else { None };
            let set = if trains { goal_signals(traj, u.gamma, u.params.value_scale, n_in, a, u.sign) } else { TrainSet::new(n_in, a + 1) };
            kept.push_back(Kept { set, seen });
            while kept.len() > cfg.keep_per_cell.max(1) {
                kept.pop_front();
            }
        }
        learner.log.push(EpisodeLog {
            episode: n * cfg.per_round.max(1) + j,
            ret: ep.ret,
            steps: ep.actions,
            end: EpisodeEnd::of(ep.status),
            r_max: ep.r_max,
            sigma: f.sigma.0,
            sigma_e: f.sigma.1,
            wall: 0.0,
        });
        learner.starts.push(f.start);
    }
    if !trains {
        return;
    }
    if cfg.components.actor_critic && cfg.components.adv {
        advantage_targets(cfg, u, eps, &mut set);
    }
    if set.targets.iter().any(|v| !v.is_finite()) {
        learner.stopped = Some(format!("non-finite TD targets in round {n}"));
        return;
    }
    set.extend(demo_set);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let rows: Vec<(&TrainSet, usize)> =
        learner.kept.iter().flat_map(|q| q.iter()).flat_map(|k| (0..k.set.len()).map(move |r| (&k.set, r))).collect();
    if !rows.is_empty() {
        for _ in 0..cfg.sil_rows.min(rows.len()) {
            let (ks, r) = rows[rng.random_range(0..rows.len())];
            set.push(&ks.inputs[r * n_in..(r + 1) * n_in], &ks.targets[r * (a + 1)..(r + 1) * (a + 1)]);
        }
    }
    let curve = learner.trainer.train(&mut Arc::make_mut(&mut learner.policy).net, &set, cfg.epochs, u.learning_rate, u.momentum, &mut rng);
    if !learner.policy.net.is_finite() || curve.last().is_some_and(|c| !c.is_finite()) {
        learner.stopped = Some(format!("non-finite weights or loss after round {n}"));
    } else if let Some(c) = curve.last().filter(|c| **c > LOSS_LIMIT) {
        learner.stopped = Some(format!("retraining loss exploded to {c:.3e} after round {n}"));
    }
}

/// [`Components::adv`]: eq. (11)'s targets for the round's episodes with the TD(λ) errors
/// (eq. 4 and [`vt_learning::targets::lambda_errors`]) normalised over all of them: the actor
/// coefficient is ρ_A · clip((δ − mean) / std, ±[`ADV_CLIP`]); T_c is eq. (5) with the same δ.
fn advantage_targets(cfg: &SilConfig, u: &Update, eps: &[Finished], set: &mut TrainSet) {
    // The advantages use the scene's λ, the critic's eq. (5) the same errors (λ = 1 for the
    // advantages alone was measured worse on pushing: docs/experiments.md, seventh session).
    let tds: Vec<Vec<f32>> = eps.iter().map(|f| episode_td_errors(f.trajectory, f.episode.status, &u.params)).collect();
    let n = tds.iter().map(Vec::len).sum::<usize>();
    if n == 0 {
        return;
    }
    let mean = tds.iter().flatten().map(|&d| d as f64).sum::<f64>() / n as f64;
    let var = tds.iter().flatten().map(|&d| (d as f64 - mean).powi(2)).sum::<f64>() / n as f64;
    let std = var.sqrt().max(1e-6);
    for (f, adv) in eps.iter().zip(&tds) {
        let coef: Vec<f32> =
            adv.iter().map(|&d| cfg.adv_step * (((d as f64 - mean) / std) as f32).clamp(-ADV_CLIP, ADV_CLIP) * u.sign).collect();
        targets_from_errors(f.trajectory, adv, &coef, &u.params, set);
    }
}

/// Change 3 ([`Components::views`]): a copy of `model` whose PCA basis (eq. 1) is extended by
/// the top principal axes of what it cannot represent in the frames of `episodes` noisy SL
/// episodes from starts drawn over `region` (every `stride`-th frame; [`vt_pca::extend`]):
/// max(N_PC − k, ⌈k/2⌉) more components for a basis of k. The network gets zero weights on
/// them ([`vt_policy::Mlp::with_inputs_inserted`]), so the policy acts exactly as before. The
/// episodes explore as the paper's first RL episode does (σ_normal, σ_e = C). Only images are
/// used: the starts place the cube, the frames are what the camera saw.
pub fn refit_on_views(
    scene: &Scene,
    model: &Model,
    demos: &[Demo],
    region: &Grid,
    episodes: usize,
    stride: usize,
    mode: ViewsMode,
    mut progress: impl FnMut(&str),
) -> Result<Model, String> {
    let cfg = SilConfig { region: *region, per_round: 1, ..SilConfig::for_scene(scene, crate::app::scene_start(scene), 1, model.seed) };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(model.seed, VIEWS));
    let base = crate::app::scene_start(scene);
    let starts: Vec<CubeStart> = (0..episodes).map(|i| cfg.sample_in(i % cfg.cells(), base, &mut rng)).collect();
    let mut app = build_agent_app(scene, model, vec![model.policy.clone()], &starts, &vec![0; episodes]);
    let a = model.policy.n_act();
    crate::rl::reset_slots(&mut app, &starts, |s| {
        let rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(model.seed, VIEWS + 1 + s as u64));
        Some(
            Exploration::start(scene.exploration.sigma_normal, scene.exploration.c, a, rng)
                .with_period(scene.exploration.episode_noise_period),
        )
    });
    let np = scene.camera.pixels();
    let mut images: Vec<u8> = Vec::new();
    for d in demos {
        images.extend_from_slice(&d.images);
    }
    let mut tick = 0usize;
    progress("views: noisy SL episodes");
    while !crate::learn::all_done(&mut app) {
        if tick.is_multiple_of(stride.max(1)) {
            let world = app.world_mut();
            let running: Vec<usize> = world
                .query::<(&Slot, &Episode)>()
                .iter(world)
                .filter(|(_, e)| e.status == EpisodeStatus::Running)
                .map(|(s, _)| s.index())
                .collect();
            let fb = app.world().resource::<vt_camera::FrameBatch>();
            for s in running {
                images.extend_from_slice(&fb.pixels[s * np..(s + 1) * np]);
            }
        }
        app.update();
        tick += 1;
    }
    let n = images.len() / np;
    if mode == ViewsMode::Refit {
        return refit_whole(scene, model, demos, &images, n, starts.len(), &mut progress);
    }
    // Half as many components again as the demonstrations gave, or up to N_PC when more.
    let k0 = model.pca.n_pc;
    let extra = scene.pca.n_pc.saturating_sub(k0).max(k0.div_ceil(2));
    progress(&format!("views: {extra} more components from the residuals of {n} images"));
    let fit = vt_pca::extend(&model.pca, &images, n, extra).map_err(|e| e.to_string())?;
    let mut pca = fit.model;
    pca.set_precision(scene.pca.precision)?;
    let k1 = pca.n_pc - k0;
    // The SL network, with zero weights on the new components: the same policy, bit for bit.
    let policy = Policy { net: model.policy.net.with_inputs_inserted(k0, k1), ..model.policy.clone() };
    let episodes = starts.len();
    Ok(Model {
        pca,
        policy,
        stage: format!("{}; PCA extended by {k1} components from {episodes} exploring episodes' views ({n} images)", model.stage),
        ..model.clone()
    })
}

/// [`ViewsMode::Refit`]: eq. (1) on all `n` images, then the SL network trained anew on the
/// demonstrations in that basis (eqs. 2–3, the scene's SL epochs and the model's seed streams).
fn refit_whole(
    scene: &Scene,
    model: &Model,
    demos: &[Demo],
    images: &[u8],
    n: usize,
    episodes: usize,
    progress: &mut impl FnMut(&str),
) -> Result<Model, String> {
    use crate::learn::streams;
    progress(&format!("views: PCA of {n} images (demonstrations and views), {} components", scene.pca.n_pc));
    let seeds = (derive_seed(model.seed, streams::INIT), derive_seed(model.seed, streams::SL_SHUFFLE));
    let mut announced = false;
    let fit = crate::learn::fit_supervised(
        scene,
        demos,
        images,
        seeds,
        (scene.trainer.sl_epochs, scene.trainer.sl_epochs),
        scene.trainer.demo_fit_rate(demos.len()),
        |_, _| {
            if !announced {
                progress("views: BPM on the demonstrations in the refitted basis");
                announced = true;
            }
            if crate::app::stop_requested() {
                return Err("interrupted while retraining on the refitted basis".into());
            }
            Ok(())
        },
    )?;
    let policy = Policy {
        net: fit.policy.net,
        score_scale: fit.policy.score_scale,
        hand_inputs: fit.policy.hand_inputs,
        cube_inputs: fit.policy.cube_inputs,
        prev_action: fit.policy.prev_action,
        ..model.policy.clone()
    };
    let (pca, curve) = (fit.pca, fit.loss_curve);
    Ok(Model {
        pca,
        policy,
        loss_curve: curve,
        stage: format!("supervised on a PCA refitted with {episodes} exploring episodes' views ({n} images)"),
        ..model.clone()
    })
}
