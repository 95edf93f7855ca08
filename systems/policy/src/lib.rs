//! Policy plugin: the actor-critic network of Fig. 4 run for every agent each tick.
//!
//! Owns: [`Policy`] (network + input/output scaling), [`Policies`] (the networks of every
//! learner, indexed by [`Agent::net`]), the agent entities' [`Agent`] component. Reads
//! [`vt_pca::ScoreBatch`]; writes [`vt_physics::HandCommand`] (the noise-free actor output; the
//! learning plugin adds exploration after it).
//!
//! State s_t = [w_t, a_{t−1}] (§V). Scaling (the paper is silent; chosen here):
//! - factor scores are divided by √λ₁, the standard deviation of the first score over the
//!   demonstration images: one common scale keeps the spectrum's shape, so low-variance
//!   components (mostly noise with one demonstration) stay small inputs instead of being
//!   whitened up to the size of the first;
//! - actions are in units of each DOF's key increment (a held key is ±1);
//! - the value is divided by `value_scale` = |r_fail| so a failed episode is about −1.

pub mod adam;
pub mod mlp;
pub mod tanh;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use std::sync::Arc;
use vt_core::{CUBE_VIEW_INPUTS, CubeViewBatch, Dof, N_DOF, SimSet, Slot};
use vt_pca::ScoreBatch;
use vt_physics::{EpisodeBodies, Hand, HandCommand, HandState};

pub use mlp::{Mlp, Scratch, TrainSet, Trainer};

/// The network of Fig. 4 as the scene sets it up (`[learning] n_hidden`, `hand_inputs`,
/// `cube_inputs`). `train` stores the inputs a model was trained with in the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetworkConfig {
    /// N_hidden: hidden neurons of the 3-layer network.
    pub n_hidden: usize,
    /// Whether the input also holds the hand's measured active DOFs: s_t = [w_t, a_{t−1}, x_t]
    /// instead of the paper's [w_t, a_{t−1}] (§V). Default false (the paper). The hand's own
    /// DOFs are the robot's proprioception, not the cube's pose, so the state stays view-based.
    pub hand_inputs: bool,
    /// Whether the input also holds where the camera shows the cube (the centroid and area of
    /// the view apart from the empty table and the hand drawn from its DOFs;
    /// `vt_learning::cube_view`), after the hand's DOFs. Default false (the paper). Computed
    /// from the image and the hand's DOFs only, so the state stays view-based.
    pub cube_inputs: bool,
    /// Which a_{t−1} the input holds (`[learning] prev_action`). Default
    /// [`PrevAction::Commanded`] (the behaviour before the option existed).
    pub prev_action: PrevAction,
}

/// The previous action a_{t−1} of the state s_t = [w_t, a_{t−1}] (§V). The paper's a_t is the
/// change of the hand's targets Δx; it does not say what a_{t−1} is when a key presses a DOF
/// against its limit, where the target does not change.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PrevAction {
    /// The Δx the actor (or the demonstrator) commanded, as it was before this option.
    #[default]
    Commanded,
    /// The part of it the targets carried out ([`vt_physics::executed_delta`]): a press
    /// against a limit is 0, an idle record. Why (pick-and-place, issue 14): a playback that
    /// keeps pressing "open" with the hand fully open feeds itself a_{t−1} = "open", the state
    /// of the demonstration's opening presses, and never lifts; with the executed action it
    /// sees a_{t−1} = 0 there, the demonstration's wait before "up".
    Executed,
}

impl PrevAction {
    /// The scene and model file spelling.
    pub fn name(self) -> &'static str {
        match self {
            PrevAction::Commanded => "commanded",
            PrevAction::Executed => "executed",
        }
    }

    /// Parses [`PrevAction::name`].
    pub fn parse(s: &str) -> Option<PrevAction> {
        match s {
            "commanded" => Some(PrevAction::Commanded),
            "executed" => Some(PrevAction::Executed),
            _ => None,
        }
    }
}

impl NetworkConfig {
    /// Checks the sizes; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.n_hidden == 0 || self.n_hidden > 100_000 {
            return Err(("learning.n_hidden".into(), format!("must be in 1..=100000, got {}", self.n_hidden)));
        }
        Ok(())
    }
}

/// BPM (eqs. 2–3's fit and every retraining) as the scene sets it (`[learning] learning_rate`,
/// `several_learning_rate`, `momentum`, `sl_epochs`, `rl_epochs`). Not in Table I.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainerConfig {
    /// BPM learning rate η (per-sample updates). Default 0.002.
    pub learning_rate: f32,
    /// BPM learning rate of a supervised fit on several demonstrations alone (`train`, and
    /// `vsil`'s refit in the views basis; [`TrainerConfig::demo_fit_rate`]). Optional; default
    /// `learning_rate`, which one demonstration, RL's retrainings and distill's fits keep.
    /// Pushing sets 0.0007: five demonstrations hold several times the rows of one, and 1,500
    /// epochs at 0.002 fitted their records rather than what they share (README, "Several
    /// demonstrations"), while a single long demonstration needs 0.002 to be reproduced (a
    /// human-style one failed at 0.0007).
    pub several_learning_rate: Option<f32>,
    /// BPM momentum μ. Default 0.9.
    pub momentum: f32,
    /// Epochs of supervised training on the demonstrations. Default 1500.
    pub sl_epochs: usize,
    /// Epochs of the retraining after each RL episode (on its targets plus the
    /// demonstrations, §VI-A). Default 10.
    pub rl_epochs: usize,
    /// How the supervised fits (`train`'s, and `vsil`'s distill fits and refits) run their
    /// `sl_epochs`: the paper's per-sample BPM (default) or minibatch Adam ([`adam`]). The RL
    /// retrainings are always BPM.
    pub fit: FitMethod,
    /// Adam's settings for the fits that use it (`adam_rate`, `adam_batch`).
    pub adam: adam::AdamConfig,
}

/// `[learning] fit`: the optimiser of the supervised fits ([`TrainerConfig::fit`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum FitMethod {
    /// Per-sample backpropagation with momentum (§V, eqs. 2–3's fit): `learning_rate`,
    /// `momentum`. The default.
    #[default]
    Bpm,
    /// Minibatch Adam ([`adam`]; `fit = "adam"`, [`TrainerConfig::adam`]); not in the paper.
    Adam,
}

impl FitMethod {
    /// `bpm` or `adam`, as the scene file spells it.
    pub fn name(&self) -> &'static str {
        match self {
            FitMethod::Bpm => "bpm",
            FitMethod::Adam => "adam",
        }
    }
}

impl TrainerConfig {
    /// The BPM rate of a supervised fit on `n_demos` demonstrations alone:
    /// `several_learning_rate` when there are several and it is set, else `learning_rate`.
    pub fn demo_fit_rate(&self, n_demos: usize) -> f32 {
        match self.several_learning_rate {
            Some(r) if n_demos > 1 => r,
            _ => self.learning_rate,
        }
    }

    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        for (k, v) in [("learning.learning_rate", Some(self.learning_rate)), ("learning.several_learning_rate", self.several_learning_rate)]
        {
            if let Some(r) = v
                && !(r.is_finite() && r > 0.0 && r < 1.0)
            {
                return bad(k, format!("must be in (0, 1), got {r}"));
            }
        }
        if !(0.0..1.0).contains(&self.momentum) {
            return bad("learning.momentum", format!("must be in [0, 1), got {}", self.momentum));
        }
        if self.sl_epochs == 0 || self.sl_epochs > 1_000_000 {
            return bad("learning.sl_epochs", format!("must be in 1..=1000000, got {}", self.sl_epochs));
        }
        if self.rl_epochs > 100_000 {
            return bad("learning.rl_epochs", format!("must be at most 100000, got {}", self.rl_epochs));
        }
        self.adam.validate()
    }
}

/// A network with its scaling: everything needed to map factor scores to Δx and V.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    /// The network: inputs N_PC + A, outputs A + 1.
    pub net: Mlp,
    /// Active DOFs, in action order.
    pub active: Vec<Dof>,
    /// Key increment of each active DOF (m, rad): the action unit.
    pub increment: Vec<f32>,
    /// Multiplier applied to factor scores (1/√λ₁).
    pub score_scale: f32,
    /// Divisor of state values (|r_fail|).
    pub value_scale: f32,
    /// Whether the input also holds the hand's measured active DOFs x_t (`[learning]
    /// hand_inputs`): s_t = [w_t, a_{t−1}, x_t]. The paper's s_t is [w_t, a_{t−1}] (false).
    pub hand_inputs: bool,
    /// Whether the input also holds where the camera shows the cube ([`vt_core::CubeViewBatch`]:
    /// centroid and area of the view apart from the table and the hand; `--components
    /// cubeview`), after the hand's DOFs. Not in the paper; view-based.
    pub cube_inputs: bool,
    /// Which a_{t−1} the input holds ([`PrevAction`]).
    pub prev_action: PrevAction,
}

/// The hand's DOFs enter the network in units of this many key increments (x of ±10 cm
/// with 5 mm keys is ±1).
pub const HAND_INPUT_INCREMENTS: f32 = 20.0;

impl Policy {
    /// Number of factor scores the network reads.
    pub fn n_pc(&self) -> usize {
        self.net.n_in - Self::n_extra(self.active.len(), self.hand_inputs, self.cube_inputs)
    }

    /// Network inputs besides the factor scores: a_{t−1}, x_t with `hand_inputs`, and the cube's
    /// view inputs with `cube_inputs`.
    pub fn n_extra(n_act: usize, hand_inputs: bool, cube_inputs: bool) -> usize {
        n_act * (1 + hand_inputs as usize) + if cube_inputs { CUBE_VIEW_INPUTS } else { 0 }
    }

    /// Number of actions.
    pub fn n_act(&self) -> usize {
        self.active.len()
    }

    /// Writes the network input s_t = [w_t / √λ₁, a_{t−1} / increment] into `x`, and with
    /// [`Policy::hand_inputs`] the hand's DOFs `hand` / ([`HAND_INPUT_INCREMENTS`] × increment)
    /// after them, and with [`Policy::cube_inputs`] the `cube` view inputs last (as they are).
    pub fn input(&self, scores: &[f32], prev_action: &[f32; N_DOF], hand: &[f32; N_DOF], cube: &[f32; CUBE_VIEW_INPUTS], x: &mut [f32]) {
        let k = self.n_pc();
        let a = self.active.len();
        for i in 0..k {
            x[i] = scores[i] * self.score_scale;
        }
        for (j, d) in self.active.iter().enumerate() {
            x[k + j] = prev_action[d.index()] / self.increment[j];
            if self.hand_inputs {
                x[k + a + j] = hand[d.index()] / (HAND_INPUT_INCREMENTS * self.increment[j]);
            }
        }
        if self.cube_inputs {
            let at = k + a * (1 + self.hand_inputs as usize);
            x[at..at + CUBE_VIEW_INPUTS].copy_from_slice(cube);
        }
    }

    /// Converts a normalised action (units of the increment) to the full 5-DOF Δx, clamping
    /// each to ±1 increment.
    pub fn to_delta(&self, norm: &[f32]) -> [f32; N_DOF] {
        let mut d = [0.0; N_DOF];
        for (j, dof) in self.active.iter().enumerate() {
            d[dof.index()] = norm[j].clamp(-1.0, 1.0) * self.increment[j];
        }
        d
    }

    /// The normalised action of a full Δx.
    pub fn to_norm(&self, delta: &[f32; N_DOF], out: &mut [f32]) {
        for (j, dof) in self.active.iter().enumerate() {
            out[j] = delta[dof.index()] / self.increment[j];
        }
    }
}

/// Every learner's policy; agents refer to theirs by index.
///
/// The weights have one home, their learner (or the model a playback world was built from):
/// this resource *shares* them ([`Arc`]) while the world's episodes run, and an RL round lets
/// go of them ([`Policies::release`]) before its learners retrain, so the retraining writes
/// the one copy in place ([`Arc::make_mut`] copies only where an older version is still kept
/// on purpose, e.g. the best checked weights). No round copies a network into the world.
#[derive(Resource, Debug, Clone, Default)]
pub struct Policies(pub Vec<Arc<Policy>>);

impl Policies {
    /// Shares `policies` with the world (a [`Policy`] given by value gets its own [`Arc`]).
    pub fn share<P: Into<Arc<Policy>>>(policies: impl IntoIterator<Item = P>) -> Self {
        Policies(policies.into_iter().map(Into::into).collect())
    }

    /// Drops the world's handles, so that the owners' next [`Arc::make_mut`] writes in place.
    /// The world cannot act until policies are shared with it again.
    pub fn release(&mut self) {
        self.0.clear();
    }
}

impl<P: Into<Arc<Policy>>> From<Vec<P>> for Policies {
    /// [`Policies::share`] of a list (`vec![model.policy.clone()]` for a playback world).
    fn from(policies: Vec<P>) -> Self {
        Policies::share(policies)
    }
}

/// An agent: the actor of one episode. Lives on its own entity with the episode's [`Slot`]
/// (its row of the batches) and [`EpisodeBodies`] (the hand it drives).
/// `Default` is an empty placeholder (no buffers), which `act_policies` leaves while the agent is
/// in its work list.
#[derive(Component, Debug, Clone, Default)]
pub struct Agent {
    /// Index into [`Policies`].
    pub net: usize,
    /// a_{t−1}, the full Δx applied last (zero at the start of an episode).
    pub prev_action: [f32; N_DOF],
    /// The noise-free actor output a(s_t), normalised, this tick.
    pub action: Vec<f32>,
    /// V(s_t) this tick (in reward units).
    pub value: f32,
    /// The input s_t of this tick (kept for the learner's targets).
    pub input: Vec<f32>,
    /// Whether the agent acts this tick (false once its episode has ended).
    pub active: bool,
    scratch: Scratch,
    /// The action rounded to key states ([`ActionOutput::Keys`]), reused across ticks.
    keys: Vec<f32>,
}

/// How a noise-free agent turns the actor's output a(s_t) into the hand's Δx (a world-wide
/// resource; absent means `Continuous`). Exploring agents are unaffected: their Δx is written
/// by the exploration system from a(s_t) plus noise (eq. 6).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActionOutput {
    /// Δx = a(s_t) × increment, clamped to ±1 increment: the network's output as it is.
    #[default]
    Continuous,
    /// Δx = round(a(s_t)) × increment: the key presses −1, 0, +1 a demonstrator can make.
    /// A supervised playback then repeats its demonstration exactly wherever the network's
    /// output is within half a key press of the demonstrated one (README, "SL playback
    /// reproduces its demonstration").
    Keys,
}

impl ActionOutput {
    /// Name as stored in model files.
    pub fn name(self) -> &'static str {
        match self {
            ActionOutput::Continuous => "continuous",
            ActionOutput::Keys => "keys",
        }
    }

    /// Parses [`ActionOutput::name`].
    pub fn parse(s: &str) -> Option<ActionOutput> {
        [ActionOutput::Continuous, ActionOutput::Keys].into_iter().find(|o| o.name() == s)
    }
}

impl Agent {
    /// A fresh agent for policy `net` of `policies`.
    pub fn new(policies: &Policies, net: usize) -> Self {
        let p = &policies.0[net];
        Agent {
            net,
            prev_action: [0.0; N_DOF],
            action: vec![0.0; p.n_act()],
            value: 0.0,
            input: vec![0.0; p.net.n_in],
            active: true,
            scratch: Scratch::new(&p.net),
            keys: vec![0.0; p.n_act()],
        }
    }

    /// Back to the start of an episode: every field as [`Agent::new`] leaves it.
    pub fn reset(&mut self) {
        self.prev_action = [0.0; N_DOF];
        self.action.iter_mut().for_each(|a| *a = 0.0);
        self.input.iter_mut().for_each(|x| *x = 0.0);
        self.value = 0.0;
        self.active = true;
    }
}

/// Adds [`act_policies`] in [`SimSet::Act`] and [`reset_agents`] in the reset schedule.
pub struct PolicyPlugin;

impl Plugin for PolicyPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<Policies>()
            .add_systems(Update, act_policies.in_set(SimSet::Act))
            .add_systems(vt_core::Reset, reset_agents.in_set(SimSet::Act));
    }
}

/// The policy plugin's part of [`vt_core::Reset`]: every agent whose slot the
/// [`vt_core::ResetPlan`] resets is back at the start of an episode ([`Agent::reset`]); on an
/// idle slot it does not act.
pub fn reset_agents(plan: Res<vt_core::ResetPlan>, mut agents: Query<(&Slot, &mut Agent)>) {
    for (slot, mut agent) in &mut agents {
        match plan.get(slot.index()) {
            vt_core::SlotReset::Keep => {}
            vt_core::SlotReset::Start(_) => agent.reset(),
            vt_core::SlotReset::Idle(_) => {
                agent.reset();
                agent.active = false;
            }
        }
    }
}

/// Runs each active agent's network on its episode's factor scores and previous action, and
/// writes the noise-free Δx into its hand's ([`EpisodeBodies::hand`]) [`HandCommand`] (zero for
/// an inactive agent). Reads [`ScoreBatch`] (or the slot's row of [`vt_pca::ActorBases`] where
/// its actor has a basis of its own), [`Policies`], [`HandState`], [`CubeViewBatch`] (when
/// present); writes [`Agent`], [`HandCommand`].
/// After [`SimSet::Reward`].
#[allow(clippy::too_many_arguments, reason = "a system's parameters: the resources and queries it reads and writes")]
pub fn act_policies(
    policies: Res<Policies>,
    output: Option<Res<ActionOutput>>,
    scores: Res<ScoreBatch>,
    actor_bases: Option<Res<vt_pca::ActorBases>>,
    cube: Option<Res<CubeViewBatch>>,
    mut agents: Query<(&Slot, &EpisodeBodies, &mut Agent)>,
    states: Query<&HandState, With<Hand>>,
    mut commands: Query<&mut HandCommand, With<Hand>>,
    mut buf: Local<ActBuffer>,
) {
    use rayon::prelude::*;
    let output = output.map(|o| *o).unwrap_or_default();
    // Every agent's forward pass is its own (its input, its scratch, its hand), so they run
    // in parallel on the rayon pool: the tick's serial rest was 10 of 43 µs per episode-step
    // at batch 64 on 2 threads, the forward passes half of it (README, "Step throughput").
    // The same bits in any order. Each agent moves into the buffer for the tick and back (its
    // `Vec`s move; the buffer keeps its capacity, so a steady tick allocates nothing).
    buf.0.clear();
    for (slot, bodies, mut agent) in &mut agents {
        buf.0.push((slot.index(), bodies.hand, std::mem::take(&mut *agent), None));
    }
    buf.0.par_iter_mut().with_min_len(8).for_each(|(slot, hand, agent, delta)| {
        let Ok(state) = states.get(*hand) else {
            return;
        };
        let seen = cube.as_deref().and_then(|c| c.0.get(*slot).copied()).unwrap_or([0.0; CUBE_VIEW_INPUTS]);
        *delta = Some(if agent.active {
            let w = actor_bases.as_deref().and_then(|a| a.row(*slot)).unwrap_or_else(|| scores.row(*slot));
            act(&policies.0[agent.net], output, w, &state.dof, &seen, agent)
        } else {
            [0.0; N_DOF]
        });
    });
    // The same query in the same order: each agent back onto its entity, its hand's command.
    for ((_, _, mut agent), (_, hand, moved, delta)) in agents.iter_mut().zip(buf.0.iter_mut()) {
        std::mem::swap(&mut *agent, moved);
        if let Some(d) = delta
            && let Ok(mut cmd) = commands.get_mut(*hand)
        {
            cmd.delta = *d;
        }
    }
}

/// [`act_policies`]'s per-tick work list, kept between ticks for its capacity: per agent its
/// slot, its hand, the agent itself (moved out of its entity for the tick) and the Δx it
/// computes (none when its hand is missing).
#[derive(Default)]
pub struct ActBuffer(Vec<(usize, Entity, Agent, Option<[f32; N_DOF]>)>);

/// One agent's step of [`act_policies`] on its episode's factor scores: sets [`Agent::input`],
/// [`Agent::action`] and [`Agent::value`], and returns the Δx for its hand.
fn act(
    p: &Policy,
    output: ActionOutput,
    scores: &[f32],
    hand: &[f32; N_DOF],
    cube: &[f32; CUBE_VIEW_INPUTS],
    agent: &mut Agent,
) -> [f32; N_DOF] {
    p.input(scores, &agent.prev_action, hand, cube, &mut agent.input);
    p.net.forward(&agent.input, &mut agent.scratch);
    let a = p.n_act();
    agent.action.copy_from_slice(&agent.scratch.out[..a]);
    agent.value = agent.scratch.out[a] * p.value_scale;
    match output {
        ActionOutput::Continuous => p.to_delta(&agent.action),
        ActionOutput::Keys => {
            // Each output rounded to the nearest key state −1, 0, +1 (to_delta clamps).
            for (k, v) in agent.keys.iter_mut().zip(&agent.action) {
                *k = v.round();
            }
            p.to_delta(&agent.keys)
        }
    }
}
