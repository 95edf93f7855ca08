//! Scene files: TOML task descriptions read into typed structs, with errors that name the
//! file, the line and the key.
//!
//! A scene is the union of every plugin's configuration (`[table]`, `[cube]`, `[hand]`,
//! `[sim]` for physics; `[camera]` for the camera) plus the task-level tables owned here:
//! `[scene]`, `[goal]`, `[demo]` and `[learning]` (Table I). Unknown keys, missing fields and
//! wrong types are rejected by serde (`deny_unknown_fields`); ranges are checked afterwards by
//! each plugin's `validate`, and the key it names is located in the text to report its line.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use vt_camera::CameraConfig;
use vt_learning::explore::ExplorationConfig;
use vt_learning::{RewardConfig, TargetConfig};
use vt_pca::PcaConfig;
use vt_physics::{CubeConfig, HandConfig, PhysicsConfig, SimConfig, TableConfig};
use vt_policy::{NetworkConfig, TrainerConfig};

pub use vt_core::Task;

/// `[scene]`: name and task.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneMeta {
    /// Short name used in reports.
    pub name: String,
    /// The task.
    pub task: Task,
}

/// `[goal]`: where the cube should end.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GoalConfig {
    /// Goal of the cube centre on the table, `[x, y]`, metres.
    pub position: [f32; 2],
    /// True-state success radius, metres (cube centre to goal, in the table plane).
    pub tolerance: f32,
}

/// `[demo]`: the region of cube starts that demonstrations and the default evaluation grid
/// cover.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DemoRegion {
    /// Range of the cube's start x, metres.
    pub x_range: [f32; 2],
    /// Range of the cube's start y, metres.
    pub y_range: [f32; 2],
    /// Range of the cube's start yaw, radians (optional, default: the cube's yaw). Used as the
    /// second grid axis of tasks whose hand cannot move in y (pick-and-place).
    #[serde(default)]
    pub yaw_range: Option<[f32; 2]>,
    /// Cube start `[x, y]` used by `reproduce` for reinforcement learning: a start from which
    /// the supervised policy fails by the view-based criterion (found with `viewteach play`).
    /// Optional; default: 3 cm from the demonstration start in x.
    #[serde(default)]
    pub rl_start: Option<[f32; 2]>,
    /// Pushing: in which order the scripted demonstrator corrects the cube's offsets,
    /// `"forward_first"` (the default: straight to the goal's x, then sideways) or
    /// `"sideways_first"` ([`vt_teaching::script::PushOrder`]). `viewteach demo --push-order`
    /// overrides it.
    #[serde(default)]
    pub push_order: vt_teaching::script::PushOrder,
}

/// The second axis a grid over the demonstration region varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SecondAxis {
    /// The cube's start y.
    Y,
    /// The cube's start yaw.
    Yaw,
}

impl DemoRegion {
    /// y when its range is non-degenerate, else yaw.
    pub fn second_axis(&self) -> SecondAxis {
        if self.y_range[1] > self.y_range[0] || self.yaw_range.is_none() { SecondAxis::Y } else { SecondAxis::Yaw }
    }

    /// An `nx × ny` grid of cube starts over the region (row-major, x fastest).
    pub fn grid(&self, nx: usize, ny: usize, yaw0: f32) -> Vec<vt_physics::CubeStart> {
        let lerp = |r: [f32; 2], i: usize, n: usize| {
            if n > 1 { r[0] + (r[1] - r[0]) * i as f32 / (n - 1) as f32 } else { 0.5 * (r[0] + r[1]) }
        };
        let mut v = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let x = lerp(self.x_range, i, nx);
                let (y, yaw) = match self.second_axis() {
                    SecondAxis::Y => (lerp(self.y_range, j, ny), yaw0),
                    SecondAxis::Yaw => (self.y_range[0], lerp(self.yaw_range.unwrap_or([yaw0, yaw0]), j, ny)),
                };
                v.push(vt_physics::CubeStart { x, y, yaw });
            }
        }
        v
    }
}

/// `[learning]` as the file holds it: every parameter of Table I for the scene's task in one
/// table, as the paper prints them, plus what this engine adds. The loader splits it into each
/// plugin's typed config ([`LearningTable::split`]); nothing else reads this struct.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct LearningTable {
    /// N_hidden: hidden neurons of the 3-layer network.
    n_hidden: usize,
    /// N_PC: principal components used as state (eq. 1).
    n_pc: usize,
    /// N_max: RL episodes.
    n_max: usize,
    /// β of eq. 5 (critic target step).
    beta: f32,
    /// ρ of eq. 11 (actor target step).
    rho: f32,
    /// α_I of eq. 14 (weight of the image distance).
    alpha_i: f32,
    /// α_H of eq. 14 (weight of the hand distance).
    alpha_h: f32,
    /// γ: discount factor (eqs. 3, 4).
    gamma: f32,
    /// σ_normal,i of eq. 15.
    sigma_normal: f32,
    /// σ_goal,i of eq. 15.
    sigma_goal: f32,
    /// C_i of eq. 16.
    c: f32,
    /// r_goal: reward threshold of the goal condition (§VI-B). Since models carry their own
    /// r_goal (calibrated from their demonstrations at training, see [`RGoalMethod`]), this is
    /// the fallback for model files written before that, and what `viewteach calibrate --write`
    /// edits. To force a value on every model run in this scene, use `r_goal_override`.
    r_goal: f32,
    /// How `train` calibrates the model's r_goal from its demonstrations. Default by task:
    /// pushing `tolerance`, pick-and-place `first_success` (the methods the bundled scenes'
    /// `r_goal` values were calibrated with; README, "The view-based goal belongs to the model").
    #[serde(default)]
    r_goal_method: Option<RGoalMethod>,
    /// Fraction by which the calibrated r_goal is lowered (negative: stricter, toward 0).
    /// Default by method: tolerance 0, first_success −0.6 (pick-and-place; README).
    #[serde(default)]
    r_goal_margin: Option<f32>,
    /// When set, every model run in this scene uses this r_goal instead of its own
    /// (`viewteach inspect` and `play` say which applies). Optional.
    #[serde(default)]
    r_goal_override: Option<f32>,
    /// When set, the view-based goal condition also asks that the fingers be open: the hand's
    /// own DOF α ≤ this (rad). Not in the paper (its goal check is r_t ≥ r_goal alone); for
    /// pick-and-place with the kinematic hand, whose playbacks otherwise reach r_goal while
    /// lowering the still-held cube onto a goal near the start (README, "Choices"). Optional.
    #[serde(default)]
    goal_max_alpha: Option<f32>,
    /// r_fail: penalty added when t_max is reached (§VI-B).
    r_fail: f32,
    /// t_max: steps per episode before failure. A model's episodes run for
    /// max(t_max, its demonstrations' limit) steps, the latter ⌈1.3 × longest demonstration⌉
    /// ([`crate::learn::demo_t_max`]): a playback must have time to do what it was shown.
    t_max: usize,
    /// When set, episodes of every model in this scene take exactly this many steps at most,
    /// even below what its demonstrations needed (`play` then warns). Optional.
    #[serde(default)]
    t_max_override: Option<usize>,
    /// How a supervised model's noise-free playback turns its actor output into Δx: `keys`
    /// (the default: rounded to the key presses −1, 0, +1 a demonstrator makes, so a playback
    /// repeats its demonstration wherever the network is within half a key press of it) or
    /// `continuous` (the output as it is, as before; README, "SL playback reproduces its
    /// demonstration"). Stored in the model by `train`; RL always runs continuous.
    #[serde(default)]
    playback: Playback,
    /// Whether the network's input also holds the hand's measured active DOFs:
    /// s_t = [w_t, a_{t−1}, x_t] instead of the paper's [w_t, a_{t−1}] (§V). Default false
    /// (the paper). The hand's own DOFs are the robot's proprioception, not the cube's pose, so
    /// the state stays view-based. Stored in the model by `train`.
    #[serde(default)]
    hand_inputs: bool,
    /// Whether the network's input also holds where the camera shows the cube (the centroid
    /// and area of the view apart from the empty table and the hand drawn from its DOFs;
    /// `vt_learning::cube_view`), after the hand's DOFs. Default false (the paper). Computed
    /// from the image and the hand's DOFs only, so the state stays view-based. Stored in the
    /// model by `train`; `--components cubeview` turns it on for distill's fit.
    #[serde(default)]
    cube_inputs: bool,
    /// Which previous action a_{t−1} the network's input holds: `commanded` (the default: the
    /// Δx the actor or demonstrator commanded) or `executed` (the part of it the hand's targets
    /// carried out: a press against a DOF's limit is 0; [`vt_policy::PrevAction`]). The paper
    /// does not say. Stored in the model by `train`.
    #[serde(default)]
    prev_action: PrevActionName,
    /// Which idle records of the demonstrations get the next key press as their actor target
    /// ([`crate::learn::actor_targets`]): `auto` (the default: a person's hesitations always,
    /// a scripted demonstrator's waits too when training on several demonstrations), `human`,
    /// or `all`.
    #[serde(default)]
    hesitations: Hesitations,
    /// Whether key presses of the demonstrations that moved none of the DOFs they pressed get
    /// the next press that did as their actor target ([`crate::learn::relabel_ineffective`]).
    /// Default false (the paper: every record's own Δx).
    #[serde(default)]
    relabel_ineffective: bool,
    /// `train` on one demonstration goes on past `sl_epochs`, in blocks of
    /// [`crate::learn::KEY_CHECK_EVERY`] epochs, until the network presses every record's keys (each actor output within ½
    /// press of its target), at most this many epochs in all. Optional; default `sl_epochs`
    /// (no check: the paper's fixed epochs), as is any value at or below `sl_epochs`.
    #[serde(default)]
    sl_max_epochs: Option<usize>,
    /// BPM learning rate η (per-sample updates). Not in Table I; default 0.002.
    #[serde(default = "default_lr")]
    learning_rate: f32,
    /// BPM learning rate of a supervised fit on several demonstrations alone (`train`, and
    /// `vsil`'s refit in the views basis; [`TrainerConfig::demo_fit_rate`]). Optional; default
    /// `learning_rate`, which one demonstration, RL's retrainings and distill's fits keep. Pushing sets 0.0007:
    /// five demonstrations hold several times the rows of one, and 1,500 epochs at 0.002 fitted
    /// their records rather than what they share (README, "Several demonstrations"), while a
    /// single long demonstration needs 0.002 to be reproduced (a human-style one failed at
    /// 0.0007). The same split as `hesitations = "auto"`.
    #[serde(default)]
    several_learning_rate: Option<f32>,
    /// BPM momentum μ. Not in Table I; default 0.9.
    #[serde(default = "default_momentum")]
    momentum: f32,
    /// Epochs of supervised training on the demonstrations. Default 1500.
    #[serde(default = "default_sl_epochs")]
    sl_epochs: usize,
    /// Epochs of the retraining after each RL episode (on its targets plus the
    /// demonstrations, §VI-A). Default 10.
    #[serde(default = "default_rl_epochs")]
    rl_epochs: usize,
    /// The supervised fits' optimiser: `bpm` (the paper's per-sample BPM, default) or `adam`
    /// (minibatch Adam, `adam_rate` and `adam_batch`); see `vt_policy::FitMethod`. Not in the
    /// paper.
    #[serde(default)]
    fit: FitName,
    /// Adam's step size with `fit = "adam"`. Optional; default 0.001.
    #[serde(default)]
    adam_rate: Option<f32>,
    /// Rows per Adam batch with `fit = "adam"`. Optional; default 32.
    #[serde(default)]
    adam_batch: Option<usize>,
    /// λ of the TD(λ) error used in eqs. (5) and (11) instead of eq. (4)'s one-step error:
    /// δ^λ_t = Σ_k (γλ)^k TD_error_{t+k} over the rest of the episode. Not in the paper;
    /// default 0, which is eq. (4) exactly. With λ > 0 the goal's (or r_fail's) TD error reaches
    /// the earlier steps of the same episode instead of one step per episode (README,
    /// "Credit over an episode").
    #[serde(default)]
    td_lambda: f32,
    /// Steps after which R_e (eqs. 9–10) is drawn anew within an episode. Not in the paper;
    /// default 0: once per episode, as printed (README, "Credit over an episode").
    #[serde(default)]
    episode_noise_period: usize,
    /// Arithmetic of the PCA projection: `int8` (u8 pixels × i8 basis, exact integer sums; the
    /// default, 10–15× faster in `viewteach bench`) or `f32`. Not in the paper; a trained model
    /// keeps the one it was trained with.
    #[serde(default)]
    pca_precision: vt_pca::Precision,
    /// Which changes `rl --algo vsil` and `reproduce` use by default for this scene: a comma
    /// list of `curriculum`, `sil`, `ac`, `views` (optional; default all). Not in the paper.
    #[serde(default)]
    vsil_components: Option<String>,
    /// How `vsil`'s views enter the state: `extend` (the demonstration's basis plus components
    /// of the views' residuals, zero weights on them) or `refit` (a new basis on demonstrations
    /// and views, SL retrained in it); see `sil::ViewsMode`. Optional; default `extend`.
    #[serde(default)]
    vsil_views: Option<String>,
    /// `vsil`'s `distill`: the demonstrations' rows in the final fit as a share of the kept
    /// goal episodes' rows (see `sil::SilConfig::demo_share`). Optional; default 0 (once).
    #[serde(default)]
    vsil_demo_share: Option<f32>,
    /// `vsil`'s `iterate`: episodes per learner between the refits during the run (see
    /// `sil::SilConfig::refit_every`). Optional; default a quarter of the run's episodes per learner (`sil::refit_every_for`: 250 for N_max 1,000).
    #[serde(default)]
    vsil_refit_every: Option<usize>,
    /// `vsil`'s `iterate`: BPM epochs of each refit during the run (see
    /// `sil::SilConfig::refit_epochs`). Optional; default `sl_epochs`.
    #[serde(default)]
    vsil_refit_epochs: Option<usize>,
    /// `vsil`'s `iterate`: whether each refit during the run starts from the acting network
    /// carried into the new basis (see `sil::SilConfig::refit_warm`). Optional; default false.
    #[serde(default)]
    vsil_refit_warm: Option<bool>,
    /// `vsil`'s `iterate`: whether the final fit too starts from the acting network, with
    /// `vsil_refit_epochs` (see `sil::SilConfig::final_warm`). Optional; default false.
    #[serde(default)]
    vsil_final_warm: Option<bool>,
    /// `vsil`'s `distill`: the optimiser of its fits, final and `iterate`'s refits (`bpm` or
    /// `adam`, see `fit`). Optional; default `fit`.
    #[serde(default)]
    vsil_fit: Option<FitName>,
    /// `vsil`'s `distill`: epochs of its final fit (and of the refits unless
    /// `vsil_refit_epochs` is set). Optional; default `sl_epochs`.
    #[serde(default)]
    vsil_fit_epochs: Option<usize>,
    /// `vsil`'s `distill`: at most this many images for each fit's PCA basis (the
    /// demonstrations' and every s-th kept frame). Optional; default 1,200.
    #[serde(default)]
    vsil_pca_images: Option<usize>,
    /// `vsil`'s `distill`: N_hidden of its fitted networks (final and `iterate`'s refits).
    /// Optional; default `n_hidden`.
    #[serde(default)]
    vsil_hidden: Option<usize>,
}

/// `[learning] prev_action`, as the file spells it ([`vt_policy::PrevAction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum PrevActionName {
    #[default]
    Commanded,
    Executed,
}

/// `[learning] fit`, as the file spells it ([`vt_policy::FitMethod`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
enum FitName {
    #[default]
    Bpm,
    Adam,
}

/// `[learning] hesitations`: see [`SupervisedConfig::hesitations`] and
/// [`crate::learn::actor_targets`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Hesitations {
    /// `human` for one demonstration, `all` for several.
    #[default]
    Auto,
    /// Only demonstrations made by a person (or the human-style presser).
    Human,
    /// Scripted demonstrations' waits too.
    All,
    /// As `all`, and the first idle record after a press (a demonstrator's "stop here") too:
    /// for a hand whose last presses may show no change (the kinematic pick-and-place hand).
    Every,
}

impl Hesitations {
    /// Whether a scripted demonstration's waits are relabelled when training on `demos`
    /// demonstrations.
    pub fn scripted(self, demos: usize) -> bool {
        match self {
            Hesitations::Auto => demos > 1,
            Hesitations::Human => false,
            Hesitations::All | Hesitations::Every => true,
        }
    }
}

/// `[learning] playback`: see [`SupervisedConfig::playback`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Playback {
    /// Rounded to key presses.
    #[default]
    Keys,
    /// As the network outputs it.
    Continuous,
}

impl Playback {
    /// The policy plugin's setting.
    pub fn output(self) -> vt_policy::ActionOutput {
        match self {
            Playback::Keys => vt_policy::ActionOutput::Keys,
            Playback::Continuous => vt_policy::ActionOutput::Continuous,
        }
    }
}

/// How r_goal is calibrated from demonstrations (`[learning] r_goal_method`; also
/// `viewteach calibrate --method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum RGoalMethod {
    /// [`crate::calibrate::tolerance_r_goal`]: the demonstration's final scene with the cube
    /// moved by the goal tolerance in its least visible direction, hand at x_G.
    Tolerance,
    /// [`crate::calibrate::first_success_r_goal`]: the demonstration's reward where its
    /// true-state success begins.
    FirstSuccess,
}

impl RGoalMethod {
    /// The method a task uses when the scene names none: pushing `tolerance` (the cube's least
    /// visible direction bounds what the view can tell apart), pick-and-place `first_success`
    /// with margin −0.6 (its view cannot tell a cube held 4 cm above the goal from one placed
    /// there at the demonstration's own success reward; −50 % fired in the air, −65 % never
    /// fired; the tolerance method's −0.00087 was never tried in RL; README).
    pub fn default_for(task: Task) -> RGoalMethod {
        match task {
            Task::Push => RGoalMethod::Tolerance,
            Task::PickPlace => RGoalMethod::FirstSuccess,
        }
    }

    /// The margin used when the scene names none: 0 for `tolerance`, −0.6 for `first_success`
    /// (the value `scenes/pick_place.toml`'s r_goal −0.00513 was calibrated with).
    pub fn default_margin(self) -> f32 {
        match self {
            RGoalMethod::Tolerance => 0.0,
            RGoalMethod::FirstSuccess => -0.6,
        }
    }

    /// Name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            RGoalMethod::Tolerance => "tolerance",
            RGoalMethod::FirstSuccess => "first_success",
        }
    }

    /// Parses [`RGoalMethod::name`].
    pub fn parse(s: &str) -> Option<RGoalMethod> {
        [RGoalMethod::Tolerance, RGoalMethod::FirstSuccess].into_iter().find(|m| m.name() == s)
    }
}

impl LearningTable {
    /// Every plugin's part of the table, then the checks that span them.
    fn split(self) -> Learning {
        let adam = vt_policy::adam::AdamConfig {
            rate: self.adam_rate.unwrap_or(vt_policy::adam::AdamConfig::DEFAULT.rate),
            batch: self.adam_batch.unwrap_or(vt_policy::adam::AdamConfig::DEFAULT.batch),
        };
        let fit = |name: FitName| match name {
            FitName::Adam => vt_policy::FitMethod::Adam,
            FitName::Bpm => vt_policy::FitMethod::Bpm,
        };
        Learning {
            pca: PcaConfig { n_pc: self.n_pc, precision: self.pca_precision },
            network: NetworkConfig {
                n_hidden: self.n_hidden,
                hand_inputs: self.hand_inputs,
                cube_inputs: self.cube_inputs,
                prev_action: match self.prev_action {
                    PrevActionName::Commanded => vt_policy::PrevAction::Commanded,
                    PrevActionName::Executed => vt_policy::PrevAction::Executed,
                },
            },
            trainer: TrainerConfig {
                learning_rate: self.learning_rate,
                several_learning_rate: self.several_learning_rate,
                momentum: self.momentum,
                sl_epochs: self.sl_epochs,
                rl_epochs: self.rl_epochs,
                fit: fit(self.fit),
                adam,
            },
            reward: RewardConfig {
                alpha_i: self.alpha_i,
                alpha_h: self.alpha_h,
                r_goal: self.r_goal,
                r_goal_override: self.r_goal_override,
                goal_max_alpha: self.goal_max_alpha,
                r_fail: self.r_fail,
            },
            targets: TargetConfig { gamma: self.gamma, beta: self.beta, rho: self.rho, td_lambda: self.td_lambda },
            exploration: ExplorationConfig {
                sigma_normal: self.sigma_normal,
                sigma_goal: self.sigma_goal,
                c: self.c,
                episode_noise_period: self.episode_noise_period,
            },
            episodes: EpisodeConfig { n_max: self.n_max, t_max: self.t_max, t_max_override: self.t_max_override },
            supervised: SupervisedConfig {
                playback: self.playback,
                hesitations: self.hesitations,
                relabel_ineffective: self.relabel_ineffective,
                max_epochs: self.sl_max_epochs,
                r_goal_method: self.r_goal_method,
                r_goal_margin: self.r_goal_margin,
            },
            vsil: VsilDefaults {
                components: self.vsil_components,
                views: self.vsil_views,
                demo_share: self.vsil_demo_share,
                refit_every: self.vsil_refit_every,
                refit_epochs: self.vsil_refit_epochs,
                refit_warm: self.vsil_refit_warm,
                final_warm: self.vsil_final_warm,
                fit: self.vsil_fit.map(fit),
                fit_epochs: self.vsil_fit_epochs,
                pca_images: self.vsil_pca_images,
                hidden: self.vsil_hidden,
            },
        }
    }
}

/// The parts of `[learning]`, one per owner.
struct Learning {
    pca: PcaConfig,
    network: NetworkConfig,
    trainer: TrainerConfig,
    reward: RewardConfig,
    targets: TargetConfig,
    exploration: ExplorationConfig,
    episodes: EpisodeConfig,
    supervised: SupervisedConfig,
    vsil: VsilDefaults,
}

/// Episodes as the scene sets them (`[learning] n_max`, `t_max`, `t_max_override`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeConfig {
    /// N_max: RL episodes per learner.
    pub n_max: usize,
    /// t_max: steps per episode before failure. A model's episodes run for
    /// max(t_max, its demonstrations' limit) steps, the latter ⌈1.3 × longest demonstration⌉
    /// ([`crate::learn::demo_t_max`]): a playback must have time to do what it was shown.
    pub t_max: usize,
    /// When set, episodes of every model in this scene take exactly this many steps at most,
    /// even below what its demonstrations needed (`play` then warns).
    pub t_max_override: Option<usize>,
}

impl EpisodeConfig {
    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if self.t_max == 0 {
            return Err(("learning.t_max".into(), "must be at least 1".into()));
        }
        if self.t_max_override == Some(0) {
            return Err(("learning.t_max_override".into(), "must be at least 1".into()));
        }
        Ok(())
    }
}

/// What `train` does with the demonstrations beyond BPM (`[learning] playback`,
/// `hesitations`, `r_goal_method`, `r_goal_margin`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisedConfig {
    /// How a supervised model's noise-free playback turns its actor output into Δx: `keys`
    /// (the default: rounded to the key presses −1, 0, +1 a demonstrator makes, so a playback
    /// repeats its demonstration wherever the network is within half a key press of it) or
    /// `continuous` (the output as it is; README, "SL playback reproduces its
    /// demonstration"). Stored in the model by `train`; RL always runs continuous.
    pub playback: Playback,
    /// Which idle records of the demonstrations get the next key press as their actor target
    /// ([`crate::learn::actor_targets`]): `auto` (the default: a person's hesitations always,
    /// a scripted demonstrator's waits too when training on several demonstrations), `human`,
    /// or `all`.
    pub hesitations: Hesitations,
    /// Whether key presses that moved none of the DOFs they pressed get the next press that did
    /// as their actor target ([`crate::learn::relabel_ineffective`]; default false).
    pub relabel_ineffective: bool,
    /// `[learning] sl_max_epochs`: with it, `train` on one demonstration fits past `sl_epochs`
    /// until its network presses every record's keys, up to this many epochs in all
    /// ([`crate::learn::train_supervised`]; several demonstrations keep `sl_epochs`). None:
    /// exactly `sl_epochs`.
    pub max_epochs: Option<usize>,
    /// How `train` calibrates the model's r_goal from its demonstrations. Default by task:
    /// pushing `tolerance`, pick-and-place `first_success` (README, "The view-based goal
    /// belongs to the model").
    pub r_goal_method: Option<RGoalMethod>,
    /// Fraction by which the calibrated r_goal is lowered (negative: stricter, toward 0).
    /// Default by method: tolerance 0, first_success −0.6 (pick-and-place; README).
    pub r_goal_margin: Option<f32>,
}

impl SupervisedConfig {
    /// The calibration `train` uses for this scene's task: (method, margin).
    pub fn r_goal_calibration(&self, task: Task) -> (RGoalMethod, f32) {
        let m = self.r_goal_method.unwrap_or_else(|| RGoalMethod::default_for(task));
        (m, self.r_goal_margin.unwrap_or_else(|| m.default_margin()))
    }

    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if let Some(m) = self.r_goal_margin
            && !(m.is_finite() && m > -1.0 && m < 10.0)
        {
            return Err(("learning.r_goal_margin".into(), format!("must be in (−1, 10), got {m}")));
        }
        Ok(())
    }
}

/// The scene's defaults for `rl --algo vsil` (`[learning] vsil_*`; the command's flags
/// override them). Not in the paper.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VsilDefaults {
    /// `vsil_components`: which changes `rl --algo vsil` and `reproduce` use by default, a
    /// comma list of [`crate::sil::Components`] (default all).
    pub components: Option<String>,
    /// `vsil_views`: how the views enter the state, [`crate::sil::ViewsMode`] (default
    /// `extend`).
    pub views: Option<String>,
    /// `vsil_demo_share`: the demonstrations' rows in distill's final fit as a share of the
    /// kept goal episodes' rows (`sil::SilConfig::demo_share`; default 0: once).
    pub demo_share: Option<f32>,
    /// `vsil_refit_every`: `iterate`'s episodes per learner between refits (default a quarter of the run: 250 for N_max 1,000).
    pub refit_every: Option<usize>,
    /// `vsil_refit_epochs`: BPM epochs of each of `iterate`'s refits (default `sl_epochs`).
    pub refit_epochs: Option<usize>,
    /// `vsil_refit_warm`: whether each refit starts from the acting network carried into the
    /// new basis (default false).
    pub refit_warm: Option<bool>,
    /// `vsil_final_warm`: whether the final fit too starts from the acting network (default
    /// false).
    pub final_warm: Option<bool>,
    /// `vsil_fit`: the optimiser of distill's fits (default the trainer's `fit`).
    pub fit: Option<vt_policy::FitMethod>,
    /// `vsil_fit_epochs`: epochs of distill's final fit and, unless `vsil_refit_epochs` is
    /// set, of its refits (default `sl_epochs`).
    pub fit_epochs: Option<usize>,
    /// `vsil_pca_images`: at most this many images for each of distill's PCA bases (default
    /// [`crate::sil::DISTILL_PCA_IMAGES`]).
    pub pca_images: Option<usize>,
    /// `vsil_hidden`: N_hidden of distill's networks (default the scene's `n_hidden`).
    pub hidden: Option<usize>,
}

impl VsilDefaults {
    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        if let Some(c) = &self.components
            && let Err(e) = crate::sil::Components::parse(c)
        {
            return bad("learning.vsil_components", e.replace("--components: ", ""));
        }
        if let Some(v) = &self.views
            && let Err(e) = crate::sil::ViewsMode::parse(v)
        {
            return bad("learning.vsil_views", e);
        }
        if let Some(c) = self.demo_share
            && !(0.0..=10.0).contains(&c)
        {
            return bad("learning.vsil_demo_share", format!("{c}: must be 0 to 10"));
        }
        if self.refit_every == Some(0) {
            return bad("learning.vsil_refit_every", "must be at least 1 episode".to_string());
        }
        if self.refit_epochs == Some(0) {
            return bad("learning.vsil_refit_epochs", "must be at least 1 epoch".to_string());
        }
        if let Some(e) = self.fit_epochs
            && !(1..=1_000_000).contains(&e)
        {
            return bad("learning.vsil_fit_epochs", format!("must be in 1..=1000000, got {e}"));
        }
        if let Some(n) = self.pca_images
            && !(2..=100_000).contains(&n)
        {
            return bad("learning.vsil_pca_images", format!("must be in 2..=100000, got {n}"));
        }
        if let Some(h) = self.hidden
            && !(1..=100_000).contains(&h)
        {
            return bad("learning.vsil_hidden", format!("must be in 1..=100000, got {h}"));
        }
        Ok(())
    }
}

fn default_lr() -> f32 {
    0.002
}
fn default_momentum() -> f32 {
    0.9
}
fn default_sl_epochs() -> usize {
    1500
}
fn default_rl_epochs() -> usize {
    10
}

/// The whole file, as serde reads it.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    scene: SceneMeta,
    table: TableConfig,
    cube: CubeConfig,
    goal: GoalConfig,
    hand: HandConfig,
    camera: CameraConfig,
    sim: SimConfig,
    demo: DemoRegion,
    learning: LearningTable,
}

/// A loaded, validated scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// Where it was read from.
    pub path: PathBuf,
    /// The file's full text (stored in demo and model files).
    pub text: String,
    /// `[scene]`.
    pub meta: SceneMeta,
    /// Physics plugin configuration.
    pub physics: PhysicsConfig,
    /// Camera plugin configuration.
    pub camera: CameraConfig,
    /// `[goal]`.
    pub goal: GoalConfig,
    /// `[demo]`.
    pub demo: DemoRegion,
    /// PCA plugin configuration (`[learning] n_pc`, `pca_precision`).
    pub pca: PcaConfig,
    /// Fig. 4's network (`[learning] n_hidden`, `hand_inputs`, `cube_inputs`).
    pub network: NetworkConfig,
    /// BPM (`[learning] learning_rate`, `several_learning_rate`, `momentum`, `sl_epochs`,
    /// `rl_epochs`).
    pub trainer: TrainerConfig,
    /// Eq. 14's reward, r_goal and r_fail (`[learning] alpha_i`, `alpha_h`, `r_goal`,
    /// `r_goal_override`, `r_fail`).
    pub reward: RewardConfig,
    /// The TD targets (`[learning] gamma`, `beta`, `rho`, `td_lambda`).
    pub targets: TargetConfig,
    /// Exploration (`[learning] sigma_normal`, `sigma_goal`, `c`, `episode_noise_period`).
    pub exploration: ExplorationConfig,
    /// Episodes (`[learning] n_max`, `t_max`, `t_max_override`).
    pub episodes: EpisodeConfig,
    /// What `train` does beyond BPM (`[learning] playback`, `hesitations`, `r_goal_method`,
    /// `r_goal_margin`).
    pub supervised: SupervisedConfig,
    /// `rl --algo vsil`'s defaults (`[learning] vsil_*`).
    pub vsil: VsilDefaults,
}

/// What went wrong reading a scene: the file, the 1-based line (when known), the dotted key
/// (when known) and the message.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line of the offending text.
    pub line: Option<usize>,
    /// Dotted key, e.g. `cube.mass`.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": key `{k}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for SceneError {}

/// The default scene argument: the checkout's pushing scene, or the bundled `push` where that
/// path does not exist (an installed binary run from another folder).
pub const DEFAULT_SCENE: &str = "scenes/push.toml";

/// Largest scene file read, bytes: the bundled ones are under 10 kB, so anything bigger is a
/// mistaken argument (a demo, an image, a device), refused before it is read.
pub const MAX_SCENE_BYTES: u64 = 1 << 20;

/// A scene built into the binary (`include_str!`), so that an installed `viewteach` runs from
/// any folder.
#[derive(Debug, Clone, Copy)]
pub struct BundledScene {
    /// Name given on the command line (`push`), also the scene's `[scene] name`.
    pub name: &'static str,
    /// File name in the checkout's `scenes/` and of the copy `viewteach scenes --write` makes.
    pub file: &'static str,
    /// One-line description for `viewteach scenes`.
    pub about: &'static str,
    /// The file's text.
    pub text: &'static str,
}

/// Every bundled scene.
pub const BUNDLED: &[BundledScene] = &[
    BundledScene {
        name: "push",
        file: "push.toml",
        about: "pushing (paper §VII-A): the hand moves in x, y and yaw and pushes a 5 cm cube to the goal",
        text: include_str!("../../../scenes/push.toml"),
    },
    BundledScene {
        name: "pick_place",
        file: "pick_place.toml",
        about: "pick-and-place (paper §VII-B): the hand moves in x, z and bends its fingers to carry the cube to the goal",
        text: include_str!("../../../scenes/pick_place.toml"),
    },
];

/// Where a scene argument is read from.
#[derive(Debug, Clone, Copy)]
pub enum SceneSource {
    /// The file at the path given.
    File,
    /// A bundled scene: the argument is its name (`push`), `bundled:NAME`, or the checkout path
    /// `scenes/NAME.toml` where no such file exists.
    Bundled(&'static BundledScene),
}

/// The bundled scene an argument names, if any, ignoring whether a file of that name exists:
/// `NAME`, `bundled:NAME` or `scenes/FILE`.
pub fn bundled_named(arg: &Path) -> Option<&'static BundledScene> {
    let s = arg.to_str()?;
    let s = s.strip_prefix("bundled:").unwrap_or(s);
    BUNDLED.iter().find(|b| s == b.name || s.strip_prefix("scenes/") == Some(b.file))
}

/// Where `arg` is read from: a path that exists wins over a bundled name (`bundled:NAME` is
/// always the bundled scene), except a folder, which can never be a scene: `viewteach ablate
/// push --out push` run twice finds the folder `push` it wrote and still means the bundled one.
pub fn resolve(arg: &Path) -> SceneSource {
    let explicit = arg.to_str().is_some_and(|s| s.starts_with("bundled:"));
    let not_a_file = std::fs::symlink_metadata(arg).map_or(true, |m| m.is_dir());
    match bundled_named(arg) {
        Some(b) if explicit || not_a_file => SceneSource::Bundled(b),
        _ => SceneSource::File,
    }
}

impl Scene {
    /// Reads and validates a scene: the file at `path`, or the bundled scene it names when no
    /// such file exists ([`resolve`]). Files are read only when they are regular and at most
    /// [`MAX_SCENE_BYTES`] long.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        if let SceneSource::Bundled(b) = resolve(path) {
            return Scene::parse(Path::new(&format!("bundled:{}", b.name)), b.text);
        }
        let err = |message: String| SceneError { file: path.to_path_buf(), line: None, key: None, message };
        let bytes = crate::io::read_bounded(path, MAX_SCENE_BYTES, "a scene file").map_err(|e| {
            let names: Vec<&str> = BUNDLED.iter().map(|b| b.name).collect();
            if std::fs::symlink_metadata(path).is_err() {
                err(format!("{e} (and not a bundled scene: {}; `viewteach scenes` lists them)", names.join(", ")))
            } else {
                err(e)
            }
        })?;
        let text = String::from_utf8(bytes).map_err(|_| err("cannot read: not UTF-8 text (a scene file is TOML)".into()))?;
        Scene::parse(path, &text)
    }

    /// Parses and validates scene text; `path` is used in messages.
    pub fn parse(path: &Path, text: &str) -> Result<Scene, SceneError> {
        let f: SceneFile = toml::from_str(text).map_err(|e| {
            let span = e.span();
            let msg = e.message().trim().to_string();
            let (line, mut key) = match &span {
                Some(s) => (Some(line_of(text, s.start)), key_at(text, s.start)),
                None => (None, None),
            };
            for marker in ["missing field `", "unknown field `"] {
                if let Some(i) = msg.find(marker) {
                    let rest = &msg[i + marker.len()..];
                    if let Some(j) = rest.find('`') {
                        let field = &rest[..j];
                        let table = span.as_ref().and_then(|s| table_at(text, s.start));
                        key = Some(match table {
                            Some(t) if !t.is_empty() => format!("{t}.{field}"),
                            _ => field.to_string(),
                        });
                    }
                }
            }
            SceneError { file: path.to_path_buf(), line, key, message: msg }
        })?;
        let l = f.learning.split();
        let scene = Scene {
            path: path.to_path_buf(),
            text: text.to_string(),
            meta: f.scene,
            physics: PhysicsConfig { table: f.table, cube: f.cube, hand: f.hand, sim: f.sim },
            camera: f.camera,
            goal: f.goal,
            demo: f.demo,
            pca: l.pca,
            network: l.network,
            trainer: l.trainer,
            reward: l.reward,
            targets: l.targets,
            exploration: l.exploration,
            episodes: l.episodes,
            supervised: l.supervised,
            vsil: l.vsil,
        };
        scene.validate().map_err(|(key, message)| SceneError {
            file: path.to_path_buf(),
            line: locate_key(text, &key),
            key: Some(key),
            message,
        })?;
        Ok(scene)
    }

    fn validate(&self) -> Result<(), (String, String)> {
        self.physics.validate().map_err(|e| (e.key, e.message))?;
        self.camera.validate()?;
        let bad = |k: &str, m: String| Err((k.to_string(), m));
        if !(self.goal.position.iter().all(|v| v.is_finite())) {
            return bad("goal.position", "must be finite".into());
        }
        if !(self.goal.tolerance > 0.0) {
            return bad("goal.tolerance", format!("must be positive, got {}", self.goal.tolerance));
        }
        for (k, r) in [
            ("demo.x_range", self.demo.x_range),
            ("demo.y_range", self.demo.y_range),
            ("demo.yaw_range", self.demo.yaw_range.unwrap_or([0.0, 0.0])),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                return bad(k, "must be [low, high] with low ≤ high".into());
            }
        }
        self.pca.validate(self.camera.pixels())?;
        self.network.validate()?;
        self.trainer.validate()?;
        self.reward.validate()?;
        self.targets.validate()?;
        self.exploration.validate()?;
        self.episodes.validate()?;
        self.supervised.validate()?;
        // At or below sl_epochs it adds nothing (a scene that raises sl_epochs past it stays
        // valid: `train` then fits exactly sl_epochs).
        if let Some(m) = self.supervised.max_epochs
            && !(1..=1_000_000).contains(&m)
        {
            return bad("learning.sl_max_epochs", format!("must be in 1..=1000000, got {m}"));
        }
        self.vsil.validate()
    }

    /// One-line summary for `viewteach check`.
    pub fn summary(&self) -> String {
        let active: Vec<&str> = self.physics.hand.active.iter().map(|d| d.name()).collect();
        format!(
            "{}: {:?} task, active DOFs [{}], camera {}×{}, control step {:.4} s ({} × {:.5} s), t_max {}",
            self.meta.name,
            self.meta.task,
            active.join(", "),
            self.camera.width,
            self.camera.height,
            self.physics.control_dt(),
            self.physics.sim.substeps,
            self.physics.sim.dt,
            self.episodes.t_max
        )
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
}

/// The table header (`[a.b]`) in force at `offset`, without brackets.
fn table_at(text: &str, offset: usize) -> Option<String> {
    // Include the line holding `offset`: a span may start at the table's own header.
    let offset = offset.min(text.len());
    let end = text[offset..].find('\n').map(|i| offset + i).unwrap_or(text.len());
    let before = &text[..end];
    before.lines().rev().find_map(|l| {
        let t = l.trim();
        (t.starts_with('[') && t.ends_with(']')).then(|| t.trim_matches(|c| c == '[' || c == ']').trim().to_string())
    })
}

/// The dotted key whose `key = value` line contains `offset`.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let offset = offset.min(text.len());
    let start = text[..offset].rfind('\n').map(|i| i + 1).unwrap_or(0);
    let line = text[start..].lines().next().unwrap_or("");
    let (k, _) = line.split_once('=')?;
    let k = k.trim();
    if k.is_empty() || k.starts_with('#') {
        return None;
    }
    Some(match table_at(text, start) {
        Some(t) if !t.is_empty() => format!("{t}.{k}"),
        _ => k.to_string(),
    })
}

/// 1-based line of dotted key `table.key` (or of the table header if the key is absent).
fn locate_key(text: &str, dotted: &str) -> Option<usize> {
    let (table, key) = dotted.rsplit_once('.')?;
    let mut current = String::new();
    let mut header_line = None;
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.starts_with('[') && t.ends_with(']') {
            current = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if current == table {
                header_line = Some(i + 1);
            }
            continue;
        }
        if current == table {
            if let Some((k, _)) = t.split_once('=') {
                if k.trim() == key {
                    return Some(i + 1);
                }
            }
        }
    }
    header_line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locates_keys_in_tables() {
        let t = "[a]\nx = 1\n[b]\nx = 2\ny = 3\n";
        assert_eq!(locate_key(t, "b.x"), Some(4));
        assert_eq!(locate_key(t, "b.z"), Some(3));
        assert_eq!(key_at(t, t.find("y =").unwrap() + 4).as_deref(), Some("b.y"));
    }
}
