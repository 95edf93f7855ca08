//! Learning plugin: the view-based reward and the episode it drives (§VI-B), and the targets of
//! view-based actor-critic learning (§VI-A).
//!
//! Owns: [`RewardModel`] (goal image I_G, hand goal x_G, Table I weights and thresholds), the
//! optional [`Waypoint`] that gates the view-based goal and the optional
//! [`masked::HandMaskedGoal`] that replaces its image check (both not in the paper), the
//! optional [`cube_view::CubeView`] that fills [`vt_core::CubeViewBatch`] (not in the paper),
//! the agents' [`Episode`] and [`Trajectory`] components. Reads [`vt_camera::FrameBatch`],
//! [`vt_physics::HandState`], [`vt_physics::PhysicsHealth`], [`vt_policy::Agent`]; an agent's
//! hand and cube are the entities its [`vt_physics::EpisodeBodies`] names.
//!
//! Timing within a tick: the frame rendered this tick is I_t; [`compute_rewards`] (stage
//! Reward) scores it as r_t and decides whether the episode ended at s_t; the actor then picks
//! a_t (stage Act); [`record_steps`] (stage Learn) keeps (s_t, a(s_t), a'(s_t), V(s_t), r_t).

pub mod cube_view;
pub mod explore;
pub mod masked;
pub mod reward;
pub mod targets;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use rayon::prelude::*;
use vt_camera::FrameBatch;
use vt_core::{N_DOF, SimSet, Slot};
use vt_physics::{EpisodeBodies, Hand, HandCommand, HandState, PhysicsHealth};
use vt_policy::{Agent, Policies};

pub use targets::StepEnd;

/// The reward of eq. (14) and the goal and failure of §VI-B as the scene sets them
/// (`[learning] alpha_i`, `alpha_h`, `r_goal`, `r_goal_override`, `r_fail`). A [`RewardModel`]
/// is this plus a model's goal image, hand goal, r_goal and t_max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardConfig {
    /// α_I of eq. 14 (weight of the image distance).
    pub alpha_i: f32,
    /// α_H of eq. 14 (weight of the hand distance).
    pub alpha_h: f32,
    /// r_goal: reward threshold of the goal condition (§VI-B). Since models carry their own
    /// r_goal (calibrated from their demonstrations at training), this is the fallback for
    /// model files written before that, and what `viewteach calibrate --write` edits.
    pub r_goal: f32,
    /// When set, every model run in this scene uses this r_goal instead of its own
    /// (`viewteach inspect` and `play` say which applies).
    pub r_goal_override: Option<f32>,
    /// When set, the goal condition also asks α ≤ this (the fingers open; the hand's own DOF).
    /// Not in the paper.
    pub goal_max_alpha: Option<f32>,
    /// r_fail: penalty added when t_max is reached (§VI-B).
    pub r_fail: f32,
}

impl RewardConfig {
    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        for (k, v) in [("learning.alpha_i", self.alpha_i), ("learning.alpha_h", self.alpha_h)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("must be a finite number ≥ 0, got {v}"));
            }
        }
        if !self.r_goal.is_finite() || !self.r_fail.is_finite() {
            return bad("learning.r_goal", "r_goal and r_fail must be finite".into());
        }
        if let Some(a) = self.goal_max_alpha
            && !(a.is_finite() && a >= 0.0)
        {
            return bad("learning.goal_max_alpha", format!("must be a finite angle ≥ 0 (rad), got {a}"));
        }
        if let Some(r) = self.r_goal_override
            && !(r.is_finite() && r <= 0.0)
        {
            return bad("learning.r_goal_override", format!("must be a finite number ≤ 0 (rewards of eq. 14 are ≤ 0), got {r}"));
        }
        Ok(())
    }
}

/// The TD targets of eqs. (3)–(5) and (11) as the scene sets them (`[learning] gamma`, `beta`,
/// `rho`, `td_lambda`). [`TargetParams`] is this plus r_fail and a network's value scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetConfig {
    /// γ: discount factor (eqs. 3, 4).
    pub gamma: f32,
    /// β of eq. 5 (critic target step).
    pub beta: f32,
    /// ρ of eq. 11 (actor target step).
    pub rho: f32,
    /// λ of the TD(λ) error used in eqs. (5) and (11) instead of eq. (4)'s one-step error:
    /// δ^λ_t = Σ_k (γλ)^k TD_error_{t+k} over the rest of the episode. Not in the paper;
    /// default 0, which is eq. (4) exactly. With λ > 0 the goal's (or r_fail's) TD error
    /// reaches the earlier steps of the same episode instead of one step per episode.
    pub td_lambda: f32,
}

impl TargetConfig {
    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("learning.gamma", format!("must be in [0, 1], got {}", self.gamma));
        }
        for (k, v) in [("learning.beta", self.beta), ("learning.rho", self.rho)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(k, format!("must be a finite number ≥ 0, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.td_lambda) {
            return bad("learning.td_lambda", format!("must be in [0, 1], got {}", self.td_lambda));
        }
        Ok(())
    }

    /// The parameters of [`episode_targets`]: these, with r_fail and the network's value scale.
    pub fn params(&self, r_fail: f32, value_scale: f32) -> TargetParams {
        TargetParams { gamma: self.gamma, beta: self.beta, rho: self.rho, r_fail, value_scale, lambda: self.td_lambda }
    }
}

/// The reward of eq. (14) and the episode limits of §VI-B, shared by all agents of a world.
#[derive(Resource, Debug, Clone)]
pub struct RewardModel {
    /// I_G: the goal image of the demonstration, 8-bit (eq. 12 normalises both images).
    pub goal_image: Vec<u8>,
    /// x_G: the hand position at the goal of the demonstration, metres.
    pub hand_goal: [f32; 3],
    /// α_I.
    pub alpha_i: f32,
    /// α_H.
    pub alpha_h: f32,
    /// r_goal: the episode ends at the goal when r_t ≥ r_goal.
    pub r_goal: f32,
    /// With a value, the goal also asks α ≤ it ([`RewardConfig::goal_max_alpha`]).
    pub goal_max_alpha: Option<f32>,
    /// r_fail: added when t_max is reached.
    pub r_fail: f32,
    /// t_max: actions per episode before failure.
    pub t_max: usize,
}

impl RewardModel {
    /// Whether the fingers are open enough for the goal ([`RewardModel::goal_max_alpha`];
    /// always without it).
    pub fn fingers_open(&self, dof: &[f32; N_DOF]) -> bool {
        fingers_open(self.goal_max_alpha, dof)
    }
}

/// The open-fingers part of the goal condition ([`RewardConfig::goal_max_alpha`]): α ≤ `bound`,
/// or always without a bound. The one definition the world and the Python environment share.
pub fn fingers_open(bound: Option<f32>, dof: &[f32; N_DOF]) -> bool {
    bound.is_none_or(|a| dof[vt_core::Dof::Alpha.index()] <= a)
}

/// How an episode stands. Reaching the goal, running out of time and a physics abort are
/// distinct, and stay distinct in every report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EpisodeStatus {
    /// Still running.
    #[default]
    Running,
    /// r_t ≥ r_goal: the view-based goal condition (a true terminal).
    Goal,
    /// t_max actions without reaching the goal (r_fail added).
    TimeLimit,
    /// The physics went bad; the reason.
    Aborted(&'static str),
    /// No agent acts in this slot until the next reset (the slot of a stopped learner,
    /// [`vt_core::SlotReset::Idle`]).
    Idle,
}

impl EpisodeStatus {
    /// Short name for CSV files.
    pub fn name(self) -> &'static str {
        match self {
            EpisodeStatus::Running => "running",
            EpisodeStatus::Goal => "goal",
            EpisodeStatus::TimeLimit => "time_limit",
            EpisodeStatus::Aborted(_) => "aborted",
            EpisodeStatus::Idle => "idle",
        }
    }
}

/// One episode's progress, on the agent entity.
#[derive(Component, Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// Actions taken so far.
    pub actions: usize,
    /// How it stands.
    pub status: EpisodeStatus,
    /// Σ r_t so far (with r_fail once failed): the cumulative reward of Figs. 10 and 15.
    pub ret: f32,
    /// Largest r_t seen (r_max of eqs. 15–16).
    pub r_max: f32,
    /// The smallest D_I (eq. 12) so far between a view taken with the hand lifted and the
    /// demonstration's carrying views ([`Waypoint`]); `None` before the hand was lifted or
    /// without a waypoint.
    pub carry_distance: Option<f32>,
}

impl Episode {
    /// Whether the episode has passed the [`Waypoint`] (always, without one).
    pub fn passed(&self, waypoint: Option<&Waypoint>) -> bool {
        waypoint.is_none_or(|w| self.carry_distance.is_some_and(|d| d <= w.max_distance))
    }
}

/// A view-based waypoint before the goal (not in the paper; `--components waypoint` of
/// `--algo vsil`, pick-and-place). The goal image of eq. (14) shows the cube at the goal and the
/// hand open above it, which a cube slid along the table matches as well as a placed one; so
/// with a waypoint, r_t ≥ r_goal ends the episode at the goal only once some view taken with
/// the hand lifted (DOF z ≥ `min_z`, fingers bent α ≥ `min_alpha`) was within `max_distance`
/// (eq. 12's D_I) of one of the demonstration's views of it carrying the cube. Images and the
/// hand's own DOFs only. Built from the demonstrations by `viewteach::waypoint`.
#[derive(Resource, Debug, Clone, PartialEq)]
pub struct Waypoint {
    /// The demonstration's carrying views, `n × H × W`, 8-bit.
    pub images: Vec<u8>,
    /// The hand's (x, z) DOFs (m) in each carrying view.
    pub hand: Vec<[f32; 2]>,
    /// Hand height (DOF z, m) from which a view is compared.
    pub min_z: f32,
    /// Finger bend (DOF α, rad) from which a view is compared.
    pub min_alpha: f32,
    /// D_I at or below which a view counts as carrying.
    pub max_distance: f32,
}

/// Carrying views compared per observation: those nearest to the hand's own (x, z).
pub const WAYPOINT_NEAREST: usize = 4;

impl Waypoint {
    /// The smallest D_I (eq. 12) between `img`, seen with the hand at DOF (x, z) = `hand`, and
    /// the [`WAYPOINT_NEAREST`] carrying views taken with the hand nearest to there (a held
    /// cube is where the hand is; views of the hand elsewhere differ by the hand alone).
    pub fn distance(&self, img: &[u8], hand: [f32; 2]) -> f32 {
        let n = img.len();
        let mut near: [(f32, usize); WAYPOINT_NEAREST] = [(f32::INFINITY, usize::MAX); WAYPOINT_NEAREST];
        for (i, h) in self.hand.iter().enumerate() {
            let d = (h[0] - hand[0]).abs() + (h[1] - hand[1]).abs();
            if d < near[WAYPOINT_NEAREST - 1].0 {
                near[WAYPOINT_NEAREST - 1] = (d, i);
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        near.iter()
            .filter(|(_, i)| *i != usize::MAX)
            .map(|(_, i)| reward::image_distance(img, &self.images[i * n..(i + 1) * n]))
            .fold(f32::INFINITY, f32::min)
    }
}

/// One observed step of an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRow {
    /// Actions taken before this observation.
    pub t: usize,
    /// r_t (without r_fail).
    pub reward: f32,
    /// D_I(I_t, I_G).
    pub d_image: f32,
    /// D_H(x_t, x_G).
    pub d_hand: f32,
    /// Measured hand DOFs.
    pub dof: [f32; N_DOF],
    /// Cube centre, m.
    pub cube: [f32; 3],
    /// The Δx applied after this observation (zero at the end).
    pub delta: [f32; N_DOF],
    /// V(s_t) as the critic estimated it.
    pub value: f32,
}

/// Everything an agent saw and did in its episode; capacity reserved for t_max + 1 steps so
/// recording does not allocate.
#[derive(Component, Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Per-step facts.
    pub rows: Vec<StepRow>,
    /// Network inputs s_t, `rows × n_in`.
    pub inputs: Vec<f32>,
    /// Noise-free actor outputs a(s_t), normalised, `rows × A`.
    pub mean_actions: Vec<f32>,
    /// Actions a'(s_t) of eq. (6), normalised, `rows × A`: as drawn (before the ±1 clamp of
    /// the actuator) when the agent explores, else as applied.
    pub taken_actions: Vec<f32>,
    /// The camera image of every row, `rows × pixels`, when [`RecordFrames`] is on; else
    /// empty.
    pub frames: Vec<u8>,
}

impl Trajectory {
    /// An empty trajectory with room for `steps` rows.
    pub fn with_capacity(steps: usize, n_in: usize, n_act: usize) -> Self {
        Trajectory {
            rows: Vec::with_capacity(steps),
            inputs: Vec::with_capacity(steps * n_in),
            mean_actions: Vec::with_capacity(steps * n_act),
            taken_actions: Vec::with_capacity(steps * n_act),
            frames: Vec::new(),
        }
    }
    /// Clears it, keeping capacity.
    pub fn clear(&mut self) {
        self.rows.clear();
        self.inputs.clear();
        self.mean_actions.clear();
        self.taken_actions.clear();
        self.frames.clear();
    }
}

/// Whether [`record_steps`] keeps each row's camera image in [`Trajectory::frames`] (off by
/// default: 64 KiB per step at 256 × 256). A run that fits a new PCA basis on what its
/// episodes saw turns it on.
#[derive(Resource, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordFrames(pub bool);

/// Per-slot scratch of image distances (reused every tick).
#[derive(Resource, Debug, Clone, Default)]
pub struct ImageDistances(pub Vec<f32>);

/// Adds [`cube_view::cube_view_inputs`] in [`SimSet::Project`] (a no-op without a
/// [`cube_view::CubeView`]), [`compute_rewards`] in [`SimSet::Reward`], [`explore::explore_actions`] in
/// [`SimSet::Act`] (after the actor; a no-op for agents without an
/// [`explore::Exploration`]) and [`record_steps`] in [`SimSet::Learn`].
pub struct LearningPlugin {
    /// The reward.
    pub reward: RewardModel,
}

impl Plugin for LearningPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.reward.clone())
            .init_resource::<ImageDistances>()
            .init_resource::<NextExploration>()
            .init_resource::<RecordFrames>()
            .init_resource::<vt_core::CubeViewBatch>()
            .add_systems(
                Update,
                (
                    cube_view::cube_view_inputs.in_set(SimSet::Project),
                    compute_rewards.in_set(SimSet::Reward),
                    explore::explore_actions.in_set(SimSet::Act).after(vt_policy::act_policies),
                    record_steps.in_set(SimSet::Learn),
                ),
            )
            .add_systems(vt_core::Reset, (cube_view::cube_view_inputs.in_set(SimSet::Project), reset_episodes.in_set(SimSet::Learn)));
    }
}

/// The exploration each slot's next episode starts with (eqs. 6–10), taken by [`reset_episodes`]
/// at the next [`vt_core::Reset`]; `None` (or a missing entry) keeps the agent's current one.
#[derive(Resource, Debug, Default)]
pub struct NextExploration(pub Vec<Option<explore::Exploration>>);

/// The learning plugin's part of [`vt_core::Reset`]: for every slot the
/// [`vt_core::ResetPlan`] resets, a fresh [`Episode`] (or [`EpisodeStatus::Idle`]), an empty
/// [`Trajectory`], no [`LastReward`], and the [`NextExploration`] given for it.
pub fn reset_episodes(
    plan: Res<vt_core::ResetPlan>,
    mut next: ResMut<NextExploration>,
    mut agents: Query<(&Slot, &mut Episode, &mut Trajectory, &mut LastReward, Option<&mut explore::Exploration>)>,
) {
    for (slot, mut ep, mut traj, mut last, ex) in &mut agents {
        let s = slot.index();
        *ep = match plan.get(s) {
            vt_core::SlotReset::Keep => continue,
            vt_core::SlotReset::Start(_) => Episode::default(),
            vt_core::SlotReset::Idle(_) => Episode { status: EpisodeStatus::Idle, ..Episode::default() },
        };
        traj.clear();
        *last = LastReward::default();
        if let (Some(mut ex), Some(e)) = (ex, next.0.get_mut(s).and_then(Option::take)) {
            *ex = e;
        }
    }
}

/// Scores every running episode's new observation with eqs. (12)–(14) and ends episodes:
/// physics fault → aborted; r_t ≥ r_goal (with a [`masked::HandMaskedGoal`], its check in
/// place of r_t ≥ r_goal; with a [`Waypoint`], the waypoint passed too; with
/// [`RewardModel::goal_max_alpha`], the fingers open too) → goal; t_max actions taken → time limit (r_fail added to the return). Reads [`FrameBatch`],
/// [`HandState`], [`PhysicsHealth`], [`Waypoint`]; writes [`Episode`], [`Agent::active`].
/// After [`SimSet::Project`].
#[allow(clippy::type_complexity, reason = "a system's query tuple, read once in its signature")]
#[allow(clippy::too_many_arguments, reason = "a system's parameters are what it reads and writes")]
pub fn compute_rewards(
    model: Res<RewardModel>,
    waypoint: Option<Res<Waypoint>>,
    masked: Option<Res<masked::HandMaskedGoal>>,
    frames: Res<FrameBatch>,
    layer: Option<Res<vt_camera::StaticLayer>>,
    mut dists: ResMut<ImageDistances>,
    hands: Query<(&HandState, &PhysicsHealth), With<Hand>>,
    mut agents: Query<(&Slot, &EpisodeBodies, &mut Episode, &mut Agent, &mut LastReward)>,
    mut masked_hits: Local<Vec<(Option<[f32; N_DOF]>, bool)>>,
    mut goal_rows: Local<(u64, Vec<u64>)>,
    mut masked_rows: Local<(u64, Vec<u64>)>,
) {
    let n = frames.frame_len();
    let b = frames.pixels.len() / n;
    dists.0.resize(b, 0.0);
    let goal = &model.goal_image;
    match layer.as_deref().filter(|l| l.id == frames.layer && l.image.len() == goal.len() && frames.rows.len() == b) {
        // Eq. 12 over each frame's drawn rows, the goal's distance from the layer elsewhere
        // (row totals of I_G against the layer, taken again only when the goal or the layer
        // changes): the same integer sums.
        Some(layer) => {
            let (for_layer, prefix) = &mut *goal_rows;
            if model.is_changed() || *for_layer != layer.id || prefix.len() != frames.height + 1 {
                reward::row_prefix(&layer.image, goal, frames.width, prefix);
                *for_layer = layer.id;
            }
            let prefix = prefix.as_slice();
            dists
                .0
                .par_iter_mut()
                .zip(frames.pixels.par_chunks(n))
                .zip(frames.rows.par_iter())
                .for_each(|((d, img), rows)| *d = reward::image_distance_over(img, goal, rows.range(frames.height), prefix));
        }
        None => dists.0.par_iter_mut().zip(frames.pixels.par_chunks(n)).for_each(|(d, img)| *d = reward::image_distance(img, goal)),
    }
    // The hand-masked check's per-slot verdicts, in parallel like D_I (the hand's DOFs per slot
    // gathered first; a slot without a running agent is not checked).
    let hits = &mut *masked_hits;
    if let Some(m) = masked.as_deref() {
        hits.clear();
        hits.resize(b, (None, false));
        for (slot, bodies, ep, _, _) in &agents {
            if ep.status == EpisodeStatus::Running {
                hits[slot.index()].0 = hands.get(bodies.hand).ok().map(|(h, _)| h.dof);
            }
        }
        // As D_I above: over each frame's drawn rows, the layer's masked distance from I_G
        // elsewhere (taken again only when the check or the layer changes); the same sums.
        match layer.as_deref().filter(|l| l.id == frames.layer && l.image.len() == m.goal_image.len() && frames.rows.len() == b) {
            Some(layer) => {
                let (for_layer, prefix) = &mut *masked_rows;
                if masked.as_ref().is_some_and(|r| r.is_changed()) || *for_layer != layer.id || prefix.len() != frames.height + 1 {
                    m.row_prefix(&layer.image, prefix);
                    *for_layer = layer.id;
                }
                let prefix = prefix.as_slice();
                hits.par_iter_mut().zip(frames.pixels.par_chunks(n)).zip(frames.rows.par_iter()).for_each(|((h, img), rows)| {
                    if let Some(dof) = h.0 {
                        h.1 = m.reached_over(img, &dof, rows.range(frames.height), prefix);
                    }
                });
            }
            None => hits.par_iter_mut().zip(frames.pixels.par_chunks(n)).for_each(|(h, img)| {
                if let Some(dof) = h.0 {
                    h.1 = m.reached(img, &dof);
                }
            }),
        }
    }
    for (slot, bodies, mut ep, mut agent, mut last) in &mut agents {
        if ep.status != EpisodeStatus::Running {
            continue;
        }
        let (h, health) = hands.get(bodies.hand).expect("an agent's EpisodeBodies names its hand entity");
        let (dof, fault) = (h.dof, health.fault);
        let d_i = dists.0[slot.index()];
        let d_h = reward::hand_distance([dof[0], dof[1], dof[2]], model.hand_goal);
        let r = reward::reward(model.alpha_i, model.alpha_h, d_i, d_h);
        *last = LastReward { reward: r, d_image: d_i, d_hand: d_h, fresh: true };
        if let Some(why) = fault.or((!r.is_finite()).then_some("non-finite reward")) {
            ep.status = EpisodeStatus::Aborted(why);
            agent.active = false;
            continue;
        }
        ep.ret += r;
        ep.r_max = if ep.actions == 0 { r } else { ep.r_max.max(r) };
        let wp = waypoint.as_deref();
        if let Some(w) = wp.filter(|w| dof[2] >= w.min_z && dof[4] >= w.min_alpha) {
            let d = w.distance(&frames.pixels[slot.index() * n..(slot.index() + 1) * n], [dof[0], dof[2]]);
            ep.carry_distance = Some(ep.carry_distance.map_or(d, |c| c.min(d)));
        }
        let at_goal = if masked.is_some() { hits[slot.index()].1 } else { r >= model.r_goal } && model.fingers_open(&dof);
        if at_goal && ep.passed(wp) {
            ep.status = EpisodeStatus::Goal;
        } else if ep.actions >= model.t_max {
            ep.status = EpisodeStatus::TimeLimit;
            ep.ret += model.r_fail;
        }
        if ep.status != EpisodeStatus::Running {
            agent.active = false;
        }
    }
}

/// The reward of the agent's latest observation.
#[derive(Component, Debug, Clone, Copy, Default, PartialEq)]
pub struct LastReward {
    /// r_t.
    pub reward: f32,
    /// D_I.
    pub d_image: f32,
    /// D_H.
    pub d_hand: f32,
    /// Set by [`compute_rewards`] when a new observation was scored this tick.
    pub fresh: bool,
}

/// Appends this tick's observation to each agent's [`Trajectory`] and counts the action the
/// agent takes; with [`RecordFrames`] on, the slot's camera image too. Reads [`LastReward`],
/// [`Agent`], [`HandCommand`], [`HandState`], [`FrameBatch`]; writes [`Trajectory`],
/// [`Episode::actions`], [`Agent::prev_action`] (as [`vt_policy::PrevAction`] says; reads
/// [`vt_physics::PhysicsModel`]'s limits for it). After [`SimSet::Act`].
#[allow(clippy::type_complexity, reason = "a system's query tuple, read once in its signature")]
pub fn record_steps(
    policies: Res<Policies>,
    physics: Res<vt_physics::PhysicsModel>,
    record_frames: Res<RecordFrames>,
    frames: Res<FrameBatch>,
    hands: Query<(&HandState, &HandCommand), With<Hand>>,
    cubes: Query<&vt_physics::CubeState>,
    mut agents: Query<(&Slot, &EpisodeBodies, &mut Agent, &mut Episode, &mut LastReward, &mut Trajectory, Option<&explore::Exploration>)>,
) {
    let np = frames.frame_len();
    for (slot, bodies, mut agent, mut ep, mut last, mut traj, ex) in &mut agents {
        if !last.fresh {
            continue;
        }
        last.fresh = false;
        if record_frames.0 {
            let s = slot.index();
            traj.frames.extend_from_slice(&frames.pixels[s * np..(s + 1) * np]);
        }
        let (h, cmd) = hands.get(bodies.hand).expect("an agent's EpisodeBodies names its hand entity");
        let c = cubes.get(bodies.cube).expect("an agent's EpisodeBodies names its cube entity").pose.translation;
        let (dof, delta, cube) = (h.dof, cmd.delta, [c.x, c.y, c.z]);
        let acting = agent.active;
        let p = &policies.0[agent.net];
        let applied = if acting { delta } else { [0.0; N_DOF] };
        traj.rows.push(StepRow {
            t: ep.actions,
            reward: last.reward,
            d_image: last.d_image,
            d_hand: last.d_hand,
            dof,
            cube,
            delta: applied,
            value: agent.value,
        });
        traj.inputs.extend_from_slice(&agent.input);
        traj.mean_actions.extend_from_slice(&agent.action);
        let a = p.n_act();
        for j in 0..a {
            // a'(s_t) of eq. (6) as drawn (before the actuator's clamp) when exploring;
            // otherwise the applied action.
            let taken = match ex {
                Some(ex) if acting => ex.taken[j],
                _ => applied[p.active[j].index()] / p.increment[j],
            };
            traj.taken_actions.push(taken);
        }
        if acting {
            agent.prev_action = match p.prev_action {
                vt_policy::PrevAction::Commanded => applied,
                // h.target is the target `applied` will move at the next tick.
                vt_policy::PrevAction::Executed => vt_physics::executed_delta(&physics.config.hand, &physics.active, &h.target, &applied),
            };
            ep.actions += 1;
        }
    }
}

/// Parameters of the RL targets (Table I).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetParams {
    /// γ.
    pub gamma: f32,
    /// β of eq. (5).
    pub beta: f32,
    /// ρ of eq. (11).
    pub rho: f32,
    /// r_fail, added to the reward of the step that reaches t_max.
    pub r_fail: f32,
    /// Divisor of values in the network's output.
    pub value_scale: f32,
    /// λ of the TD(λ) error ([`targets::lambda_errors`]); 0 is eq. (4) as printed.
    pub lambda: f32,
}

/// The TD errors of one finished episode: eq. (4) for every transition s_t → s_{t+1}, then,
/// with `p.lambda > 0`, their discounted tails ([`targets::lambda_errors`]). The last
/// transition ends at the goal or at t_max (terminal: no bootstrap, r_fail added at t_max). An
/// aborted or running episode, or one of fewer than two steps, has none (empty).
pub fn episode_td_errors(traj: &Trajectory, status: EpisodeStatus, p: &TargetParams) -> Vec<f32> {
    let n = traj.rows.len();
    if n < 2 || matches!(status, EpisodeStatus::Aborted(_) | EpisodeStatus::Running) {
        return Vec::new();
    }
    let mut tds = Vec::with_capacity(n - 1);
    for t in 0..n - 1 {
        let last = t + 1 == n - 1;
        let end = if !last {
            StepEnd::Continue
        } else if status == EpisodeStatus::Goal {
            StepEnd::Goal
        } else {
            StepEnd::TimeLimit
        };
        let mut r_next = traj.rows[t + 1].reward;
        if end == StepEnd::TimeLimit {
            r_next += p.r_fail;
        }
        tds.push(targets::td_error(r_next, p.gamma, traj.rows[t + 1].value, traj.rows[t].value, end));
    }
    targets::lambda_errors(&mut tds, p.gamma, p.lambda);
    tds
}

/// The desired outputs of one finished episode (§VI-A): for every transition s_t → s_{t+1},
/// TD_error (eq. 4), T_c (eq. 5) and T_a (eq. 11), appended to `out` as (s_t, [T_a, T_c]).
/// The last transition ends at the goal or at t_max (terminal: no bootstrap, r_fail added at
/// t_max); an aborted episode contributes nothing. With `p.lambda > 0` eqs. (5) and (11) use
/// the TD(λ) error of [`targets::lambda_errors`] in place of eq. (4)'s. Returns the number of
/// rows added.
pub fn episode_targets(traj: &Trajectory, status: EpisodeStatus, p: &TargetParams, out: &mut vt_policy::TrainSet) -> usize {
    let tds = episode_td_errors(traj, status, p);
    let coef: Vec<f32> = tds.iter().map(|td| p.rho * td).collect();
    targets_from_errors(traj, &tds, &coef, p, out)
}

/// Appends (s_t, [T_a, T_c]) for every transition with TD error `tds[t]` (from
/// [`episode_td_errors`]): T_c by eq. (5), T_a = a + `actor_coef[t]` · (a' − a), which is eq.
/// (11) for `actor_coef[t]` = ρ · `tds[t]` ([`episode_targets`]); a learner may scale eq. 11's
/// step otherwise (the self-imitation learner's normalised advantages). Returns the rows added.
pub fn targets_from_errors(traj: &Trajectory, tds: &[f32], actor_coef: &[f32], p: &TargetParams, out: &mut vt_policy::TrainSet) -> usize {
    assert_eq!(tds.len(), actor_coef.len());
    let (n_in, a) = (out.n_in, out.n_out - 1);
    let mut tgt = vec![0f32; a + 1];
    for (t, (&td, &k)) in tds.iter().zip(actor_coef).enumerate() {
        let mean = &traj.mean_actions[t * a..(t + 1) * a];
        let taken = &traj.taken_actions[t * a..(t + 1) * a];
        // T_a in the network's normalised action units; the TD error is in reward units.
        targets::actor_target(mean, taken, 1.0, k, &mut tgt[..a]);
        tgt[a] = targets::critic_target(traj.rows[t].value, p.beta, td) / p.value_scale;
        out.push(&traj.inputs[t * n_in..(t + 1) * n_in], &tgt);
    }
    tds.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> Trajectory {
        let row = |reward: f32, value: f32| StepRow {
            t: 0,
            reward,
            d_image: 0.0,
            d_hand: 0.0,
            dof: [0.0; N_DOF],
            cube: [0.0; 3],
            delta: [0.0; N_DOF],
            value,
        };
        Trajectory {
            rows: vec![row(-0.5, -2.0), row(-0.2, -1.0), row(-0.1, -0.5)],
            inputs: vec![1.0, 2.0, 3.0],
            mean_actions: vec![0.1, 0.2, 0.0],
            taken_actions: vec![0.3, 0.2, 0.0],
            frames: Vec::new(),
        }
    }

    #[test]
    fn terminal_and_truncated_episodes_get_their_own_targets() {
        let p = TargetParams { gamma: 0.5, beta: 1.0, rho: 1.0, r_fail: -10.0, value_scale: 1.0, lambda: 0.0 };
        // Transition 0 → 1 bootstraps: TD = −0.2 + 0.5·(−1) + 2 = 1.3 in both cases.
        // Transition 1 → 2 ends the episode. Goal: TD = −0.1 + 0 + 1 = 0.9.
        // Time limit: r_fail is added: TD = −10.1 + 1 = −9.1.
        for (status, td_last) in [(EpisodeStatus::Goal, 0.9f32), (EpisodeStatus::TimeLimit, -9.1)] {
            let mut set = vt_policy::TrainSet::new(1, 2);
            assert_eq!(episode_targets(&traj(), status, &p, &mut set), 2);
            // Row 0: T_a = 0.1 + 1·1.3·(0.3 − 0.1) = 0.36; T_c = −2 + 1.3 = −0.7.
            assert!((set.targets[0] - 0.36).abs() < 1e-5 && (set.targets[1] - -0.7).abs() < 1e-5, "{:?}", set.targets);
            // Row 1: a' = a, so T_a = a = 0.2; T_c = −1 + td_last.
            assert!(
                (set.targets[2] - 0.2).abs() < 1e-6 && (set.targets[3] - (-1.0 + td_last)).abs() < 1e-5,
                "{status:?}: {:?}",
                set.targets
            );
        }
        // TD(λ = 1): transition 0 takes 1.3 + 0.5 · td_last, i.e. G_0 − V(s_0).
        for (status, td_last) in [(EpisodeStatus::Goal, 0.9f32), (EpisodeStatus::TimeLimit, -9.1)] {
            let mut set = vt_policy::TrainSet::new(1, 2);
            episode_targets(&traj(), status, &TargetParams { lambda: 1.0, ..p }, &mut set);
            let td0 = 1.3 + 0.5 * td_last;
            // G_0 = −0.2 + 0.5 · (−0.1 [+ r_fail]) and V(s_0) = −2.
            let g0 = -0.2 + 0.5 * (-0.1 + if status == EpisodeStatus::Goal { 0.0 } else { -10.0 });
            assert!((td0 - (g0 + 2.0)).abs() < 1e-5);
            assert!((set.targets[0] - (0.1 + td0 * 0.2)).abs() < 1e-5 && (set.targets[1] - (-2.0 + td0)).abs() < 1e-5, "{:?}", set.targets);
            assert!((set.targets[3] - (-1.0 + td_last)).abs() < 1e-5, "the last transition keeps its own error");
        }
        // An aborted episode teaches nothing.
        let mut set = vt_policy::TrainSet::new(1, 2);
        assert_eq!(episode_targets(&traj(), EpisodeStatus::Aborted("test"), &p, &mut set), 0);
        assert!(set.is_empty());
    }
}
