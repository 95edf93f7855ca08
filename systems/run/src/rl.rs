//! View-based actor-critic reinforcement learning (§VI-A): K independent learners from one SL
//! model, each an agent entity with its own network, exploration RNG and episode, run in lock
//! step in one world: all learners' images go through one batched PCA projection per tick, the
//! TD targets of every finished episode are computed in one pass ([`vt_learning::episode_targets`]),
//! and the K BPM retrainings run in parallel (rayon). Checkpoints at episode boundaries make a
//! run resumable bit for bit.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use bevy_app::App;
use bevy_ecs::prelude::*;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rayon::prelude::*;
use vt_core::{Reset, ResetPlan, Slot, SlotReset, StageClock, derive_seed};
use vt_learning::explore::{EpisodeNoiseSchedule, Exploration, episode_sigma, step_sigma};
use vt_learning::{Episode, EpisodeStatus, NextExploration, TargetParams, Trajectory, episode_targets};
use vt_physics::CubeStart;
use vt_policy::{Agent, Policies, Policy, TrainSet, Trainer};

use crate::learn::{build_agent_app, teaching_signals};
use crate::model::Model;
use crate::scene::Scene;

/// Seed stream of a learner's per-episode exploration RNG (with the episode added).
const EXPLORE: u64 = 1 << 40;
/// Seed stream of a learner's per-episode retraining shuffle (with the episode added).
const RETRAIN: u64 = 2 << 40;

/// How a run is set up.
#[derive(Debug, Clone, PartialEq)]
pub struct RlConfig {
    /// N_max: episodes per learner.
    pub episodes: usize,
    /// K: independent learners.
    pub learners: usize,
    /// Run seed; learner k uses seed + k.
    pub seed: u64,
    /// The cube start of every RL episode.
    pub start: CubeStart,
    /// How eq. (16) is read.
    pub schedule: EpisodeNoiseSchedule,
    /// Checkpoint every this many episodes (0: only at the end and on interruption).
    pub checkpoint_every: usize,
}

/// One learner's line of the per-episode log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeLog {
    /// Episode index (0-based).
    pub episode: usize,
    /// Cumulative reward (with r_fail on failure).
    pub ret: f32,
    /// Actions taken.
    pub steps: usize,
    /// How it ended.
    pub end: EpisodeEnd,
    /// r_max of the episode.
    pub r_max: f32,
    /// σ (eq. 15) used.
    pub sigma: f32,
    /// σ_e (eq. 16) used.
    pub sigma_e: f32,
    /// Wall time of the whole round, seconds.
    pub wall: f32,
}

/// How a logged episode ended: the `end` column of `learner-K.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeEnd {
    /// The view-based goal (r ≥ r_goal).
    Goal,
    /// t_max actions without the goal.
    TimeLimit,
    /// A physics fault (or anything but the two above).
    Aborted,
}

impl EpisodeEnd {
    /// Every end, in the order of their checkpoint codes.
    pub const ALL: [EpisodeEnd; 3] = [EpisodeEnd::Goal, EpisodeEnd::TimeLimit, EpisodeEnd::Aborted];

    /// The end of a finished episode's status. Only finished episodes are logged (a stopped
    /// learner's idle slot logs nothing), so `Running` and `Idle` never reach here.
    pub fn of(status: EpisodeStatus) -> EpisodeEnd {
        match status {
            EpisodeStatus::Goal => EpisodeEnd::Goal,
            EpisodeStatus::TimeLimit => EpisodeEnd::TimeLimit,
            EpisodeStatus::Aborted(_) => EpisodeEnd::Aborted,
            EpisodeStatus::Running | EpisodeStatus::Idle => {
                debug_assert!(false, "an unfinished episode ({}) logged", status.name());
                EpisodeEnd::Aborted
            }
        }
    }

    /// The status this end names.
    fn status(self) -> EpisodeStatus {
        match self {
            EpisodeEnd::Goal => EpisodeStatus::Goal,
            EpisodeEnd::TimeLimit => EpisodeStatus::TimeLimit,
            EpisodeEnd::Aborted => EpisodeStatus::Aborted(""),
        }
    }

    /// Name in CSV files: [`EpisodeStatus::name`].
    pub fn name(self) -> &'static str {
        self.status().name()
    }

    /// Parses [`EpisodeEnd::name`].
    pub fn parse(s: &str) -> Option<EpisodeEnd> {
        EpisodeEnd::ALL.into_iter().find(|e| e.name() == s)
    }

    /// The number a checkpoint's `log` tensor stores (its index in [`EpisodeEnd::ALL`]).
    pub fn code(self) -> f32 {
        EpisodeEnd::ALL.iter().position(|e| *e == self).unwrap_or(2) as f32
    }

    /// The end of a stored [`EpisodeEnd::code`].
    pub fn from_code(c: f32) -> Option<EpisodeEnd> {
        EpisodeEnd::ALL.into_iter().find(|e| e.code() == c)
    }
}

/// A learner's state between episodes.
#[derive(Debug, Clone)]
pub struct Learner {
    /// Its network: the one copy of its weights, which the learners' world shares while a
    /// round's episodes run ([`Policies`]).
    pub policy: Arc<Policy>,
    /// Its BPM momentum.
    pub trainer: Trainer,
    /// r_max of its previous episode (−∞ before the first).
    pub r_max_prev: f32,
    /// Per-episode log.
    pub log: Vec<EpisodeLog>,
    /// Why it was stopped (non-finite weights, targets or rewards), if it was.
    pub stopped: Option<String>,
}

/// Seconds spent per stage over the run (Tables II and III).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timing {
    /// PCA projection.
    pub pca: f64,
    /// BPM retraining.
    pub bpm: f64,
    /// Dynamics simulation, rendering and everything else.
    pub sim_and_rest: f64,
    /// Total wall time.
    pub total: f64,
}

/// A run in progress or finished.
pub struct Run {
    /// Set-up.
    pub config: RlConfig,
    /// Learners.
    pub learners: Vec<Learner>,
    /// Episodes completed by every learner.
    pub done: usize,
    /// Time spent so far.
    pub timing: Timing,
}

impl Timing {
    /// Adds one round: its PCA and BPM seconds, and its wall time (the rest is simulation,
    /// rendering and everything else).
    pub fn add_round(&mut self, pca: f64, bpm: f64, wall: f64) {
        self.pca += pca;
        self.bpm += bpm;
        self.sim_and_rest += wall - pca - bpm;
        self.total += wall;
    }
}

fn learner_seed(cfg: &RlConfig, k: usize) -> u64 {
    cfg.seed.wrapping_add(k as u64)
}

impl Run {
    /// A fresh run: every learner starts from the SL model.
    pub fn new(model: &Model, config: RlConfig) -> Run {
        let learners = (0..config.learners)
            .map(|_| Learner {
                policy: Arc::new(model.policy.clone()),
                trainer: Trainer::new(&model.policy.net),
                r_max_prev: f32::NEG_INFINITY,
                log: Vec::new(),
                stopped: None,
            })
            .collect();
        Run { config, learners, done: 0, timing: Timing::default() }
    }
}

/// Puts every learner's episode back at the RL start with fresh exploration for episode `n`.
fn reset_round(app: &mut App, scene: &Scene, run: &Run, n: usize) {
    let starts = vec![run.config.start; run.learners.len()];
    reset_slots(app, &starts, |s| {
        let lr = &run.learners[s];
        if lr.stopped.is_some() {
            return None;
        }
        let sigma = step_sigma(lr.r_max_prev, scene.reward.r_goal, scene.exploration.sigma_normal, scene.exploration.sigma_goal);
        let sigma_e = episode_sigma(lr.r_max_prev, scene.reward.r_goal, scene.exploration.c, n, run.config.episodes, run.config.schedule);
        let rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(learner_seed(&run.config, s), EXPLORE + n as u64));
        Some(Exploration::start(sigma, sigma_e, lr.policy.n_act(), rng).with_period(scene.exploration.episode_noise_period))
    });
}

/// Puts the episode of every slot `s` back at `starts[s]` through the plugins' [`Reset`]
/// schedule: a fresh physics world, the hand, cube, agent, episode, trajectory and reward
/// components reset, and the first view rendered and projected. `explore(s)` gives the slot's
/// exploration for the new episode, or `None` for a slot that must not run (its learner was
/// stopped: [`SlotReset::Idle`]). Shared by the paper's RL loop and the view-based
/// self-imitation learner ([`crate::sil`]).
pub fn reset_slots(app: &mut App, starts: &[CubeStart], mut explore: impl FnMut(usize) -> Option<Exploration>) {
    let (mut plan, mut next) = (Vec::with_capacity(starts.len()), Vec::with_capacity(starts.len()));
    for (s, start) in starts.iter().enumerate() {
        let e = explore(s);
        plan.push(if e.is_some() { SlotReset::Start(*start) } else { SlotReset::Idle(*start) });
        next.push(e);
    }
    let world = app.world_mut();
    world.insert_resource(ResetPlan(plan));
    world.insert_resource(NextExploration(next));
    world.run_schedule(Reset);
}

/// A retraining loss above this stops the learner: targets are normalised (actions in key
/// presses, values by |r_fail|), so a healthy loss is below 1.
pub const LOSS_LIMIT: f32 = 1e4;

/// What stopped [`run_rl`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// All N_max episodes done.
    Finished,
    /// Interrupted (Ctrl-C); a checkpoint was written.
    Interrupted,
}

/// Runs (or continues) `run` until N_max episodes or `stop` is set; checkpoints into `dir`.
/// `progress(run)` is called after every round (the CLI draws one bar per learner from it).
pub fn run_rl(
    scene: &Scene,
    model: &Model,
    demos: &[crate::demo::Demo],
    run: &mut Run,
    dir: &Path,
    stop: &AtomicBool,
    progress: impl FnMut(&Run),
) -> Result<RunEnd, String> {
    let n_max = run.config.episodes;
    run_rl_until(scene, model, demos, run, dir, stop, n_max, progress, |_| false)
}

/// [`run_rl`] that pauses after episode `until` (≤ N_max), or after any round for which
/// `pause(run)` says true, and returns `Finished` there (with a checkpoint): `--until-success`
/// stops at its first successful learner this way. `pause` only reads the run. Eq.
/// (16) still counts towards the run's N_max (`run.config.episodes`), not towards `until`:
/// running in chunks gives the same episodes, bit for bit, as running straight through
/// (tests/rl.rs).
#[allow(clippy::too_many_arguments, reason = "run_rl's arguments plus the chunk end; a struct would only rename them")]
pub fn run_rl_until(
    scene: &Scene,
    model: &Model,
    demos: &[crate::demo::Demo],
    run: &mut Run,
    dir: &Path,
    stop: &AtomicBool,
    until: usize,
    mut progress: impl FnMut(&Run),
    mut pause: impl FnMut(&Run) -> bool,
) -> Result<RunEnd, String> {
    let until = until.min(run.config.episodes);
    let k = run.learners.len();
    let starts = vec![run.config.start; k];
    let nets: Vec<usize> = (0..k).collect();
    let mut app = learner_world(scene, model, Policies::share(run.learners.iter().map(|l| Arc::clone(&l.policy))), &starts, &nets);
    let demo_set = teaching_signals(scene, &model.pca, &model.policy, demos);
    let params = target_params(scene, model);
    while run.done < until {
        if stop.load(Ordering::SeqCst) {
            save_checkpoint(run, dir)?;
            return Ok(RunEnd::Interrupted);
        }
        let n = run.done;
        let t_round = Instant::now();
        // The world shares the learners' weights for the round's episodes (no copy) ...
        app.world_mut().insert_resource(Policies::share(run.learners.iter().map(|l| Arc::clone(&l.policy))));
        reset_round(&mut app, scene, run, n);
        let clock0 = *app.world().resource::<StageClock>();
        while !crate::learn::all_done(&mut app) {
            app.update();
        }
        let clock = *app.world().resource::<StageClock>();
        let pca = clock.project - clock0.project;
        // Collect every learner's finished episode.
        let world = app.world_mut();
        let mut eps: Vec<(usize, Episode, Trajectory, f32, f32)> = world
            .query::<(&Slot, &Episode, &Trajectory, &Exploration)>()
            .iter(world)
            .map(|(s, e, t, x)| (s.index(), e.clone(), t.clone(), x.sigma, x.sigma_e))
            .collect();
        eps.sort_by_key(|e| e.0);
        // ... and lets go of them, so each retraining below writes its learner's one copy.
        world.resource_mut::<Policies>().release();
        // One pass over every finished episode: TD targets (eqs. 4, 5, 11), then the K
        // retrainings in parallel.
        let t_bpm = Instant::now();
        let rl_epochs = scene.trainer.rl_epochs;
        let (lr_, mom) = (scene.trainer.learning_rate, scene.trainer.momentum);
        let seed_cfg = run.config.clone();
        run.learners.par_iter_mut().zip(eps.par_iter()).enumerate().for_each(|(s, (learner, (_, ep, traj, sigma, sigma_e)))| {
            if learner.stopped.is_some() {
                return;
            }
            let mut set = TrainSet::new(demo_set.n_in, demo_set.n_out);
            episode_targets(traj, ep.status, &params, &mut set);
            if set.targets.iter().any(|v| !v.is_finite()) {
                learner.stopped = Some(format!("non-finite TD targets in episode {n}"));
                return;
            }
            set.extend(&demo_set);
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(learner_seed(&seed_cfg, s), RETRAIN + n as u64));
            let curve = learner.trainer.train(&mut Arc::make_mut(&mut learner.policy).net, &set, rl_epochs, lr_, mom, &mut rng);
            if !learner.policy.net.is_finite() || curve.last().is_some_and(|c| !c.is_finite()) {
                learner.stopped = Some(format!("non-finite weights or loss after episode {n}"));
            } else if let Some(c) = curve.last().filter(|c| **c > LOSS_LIMIT) {
                learner.stopped = Some(format!("retraining loss exploded to {c:.3e} after episode {n} (limit {LOSS_LIMIT:e})"));
            }
            let end = EpisodeEnd::of(ep.status);
            learner.r_max_prev = ep.r_max;
            learner.log.push(EpisodeLog {
                episode: n,
                ret: ep.ret,
                steps: ep.actions,
                end,
                r_max: ep.r_max,
                sigma: *sigma,
                sigma_e: *sigma_e,
                wall: 0.0,
            });
        });
        let bpm = t_bpm.elapsed().as_secs_f64();
        let wall = t_round.elapsed().as_secs_f64();
        for learner in &mut run.learners {
            if let Some(last) = learner.log.last_mut().filter(|e| e.episode == n) {
                last.wall = wall as f32;
            }
        }
        run.timing.add_round(pca, bpm, wall);
        run.done += 1;
        progress(run);
        if run.config.checkpoint_every > 0 && run.done % run.config.checkpoint_every == 0 {
            save_checkpoint(run, dir)?;
        }
        if run.done < until && pause(run) {
            break;
        }
    }
    save_checkpoint(run, dir)?;
    Ok(RunEnd::Finished)
}

/// An agent world for learners: `build_agent_app` with a stage clock and an [`Exploration`] on
/// every agent (set anew at each episode's reset). Shared by both RL learners.
pub fn learner_world(scene: &Scene, model: &Model, policies: impl Into<Policies>, starts: &[CubeStart], nets: &[usize]) -> App {
    let mut app = build_agent_app(scene, model, policies, starts, nets);
    app.insert_resource(StageClock::default());
    let world = app.world_mut();
    let agents: Vec<Entity> = world.query_filtered::<Entity, With<Agent>>().iter(world).collect();
    for e in agents {
        world.entity_mut(e).insert(Exploration::start(0.0, 0.0, 0, Xoshiro256PlusPlus::seed_from_u64(0)));
    }
    app
}

/// Table I's parameters of the targets (eqs. 4, 5, 11) for `model` in `scene`.
pub(crate) fn target_params(scene: &Scene, model: &Model) -> TargetParams {
    scene.targets.params(scene.reward.r_fail, model.policy.value_scale)
}

/// Whether a learner's final policy succeeds by the true state from the RL start and from the
/// demonstration's own start (the run-success definition of the README).
pub fn run_success(scene: &Scene, model: &Model, policy: &Policy, rl_start: CubeStart) -> (bool, bool) {
    let r = run_check(scene, model, policy, rl_start, None);
    (r[0].success, r[1].success)
}

/// The noise-free episodes behind [`run_success`]: from the RL start, then from the
/// demonstration's start (each with its view-based end and final distance as well), with the
/// learner's carry waypoint in the goal check if it used one.
pub fn run_check(
    scene: &Scene,
    model: &Model,
    policy: &Policy,
    rl_start: CubeStart,
    waypoint: Option<&vt_learning::Waypoint>,
) -> Vec<crate::learn::EpisodeReport> {
    let mut m = model.clone();
    m.policy = policy.clone();
    crate::learn::play_with(scene, &m, &[rl_start, crate::app::scene_start(scene)], waypoint).0
}

/// Checkpoint file of a run folder.
pub fn checkpoint_path(dir: &Path) -> PathBuf {
    dir.join("checkpoint.safetensors")
}

/// Writes every learner's weights, momentum, r_max and log, and the run's progress, atomically.
pub fn save_checkpoint(run: &Run, dir: &Path) -> Result<(), String> {
    let mut f = crate::io::TensorWriter::new();
    for (k, l) in run.learners.iter().enumerate() {
        // Flat tensors (the file format since the first checkpoints): the shapes are the model's.
        for (name, _, data) in l.policy.net.tensors() {
            f.f32s(format!("{k}/{name}"), vec![data.len()], data);
        }
        for (name, _, data) in l.trainer.vel.tensors(&l.policy.net) {
            f.f32s(format!("{k}/v_{name}"), vec![data.len()], data);
        }
        let log: Vec<f32> = l
            .log
            .iter()
            .flat_map(|e| [e.episode as f32, e.ret, e.steps as f32, e.end.code(), e.r_max, e.sigma, e.sigma_e, e.wall])
            .collect();
        f.f32s(format!("{k}/log"), vec![l.log.len(), 8], &log).f32s(format!("{k}/r_max_prev"), vec![1], &[l.r_max_prev]);
        if let Some(s) = &l.stopped {
            f.meta(format!("{k}/stopped"), s.clone());
        }
    }
    let t = run.timing;
    let c = &run.config;
    f.f32s("timing", vec![4], &[t.pca as f32, t.bpm as f32, t.sim_and_rest as f32, t.total as f32])
        .meta("format", "viewteach-rl-checkpoint")
        .meta("done", run.done.to_string())
        .meta("episodes", c.episodes.to_string())
        .meta("learners", c.learners.to_string())
        .meta("seed", c.seed.to_string())
        .meta("start", format!("{},{},{}", c.start.x, c.start.y, c.start.yaw))
        .meta("schedule", c.schedule.name())
        .meta("checkpoint_every", c.checkpoint_every.to_string());
    let path = checkpoint_path(dir);
    let bytes = f.to_bytes().map_err(|e| format!("{}: {e}", path.display()))?;
    crate::io::write_atomic(&path, &bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// Reads a checkpoint back into a run started from `model`.
pub fn load_checkpoint(model: &Model, dir: &Path) -> Result<Run, String> {
    let p = checkpoint_path(dir);
    let err = |m: String| format!("{}: {m}", p.display());
    let bytes = crate::io::read_safetensors(&p).map_err(err)?;
    let r = crate::io::TensorReader::parse(&bytes, "an RL checkpoint").map_err(err)?;
    let num = |k: &str| r.num::<u64>(k).map_err(err);
    let s: Vec<f32> = r.get("start").map_err(err)?.split(',').filter_map(|v| v.parse().ok()).collect();
    if s.len() != 3 {
        return Err(err("metadata `start` is not x,y,yaw".into()));
    }
    let schedule = r.get("schedule").map_err(err).and_then(|o| {
        EpisodeNoiseSchedule::parse(&o).ok_or_else(|| err(format!("metadata `schedule` is `{o}`, not `normalised` or `printed`")))
    })?;
    let config = RlConfig {
        episodes: num("episodes")? as usize,
        learners: num("learners")? as usize,
        seed: num("seed")?,
        start: CubeStart { x: s[0], y: s[1], yaw: s[2] },
        schedule,
        checkpoint_every: num("checkpoint_every")? as usize,
    };
    let mut run = Run::new(model, config);
    run.done = num("done")? as usize;
    // Every tensor has the length the run's model gives it (usize::MAX: any).
    let floats = |name: &str, len: usize| -> Result<Vec<f32>, String> {
        let (_, v) = r.f32s(name, false).map_err(err)?;
        if len != usize::MAX && v.len() != len {
            return Err(err(format!("tensor `{name}` has {} values, expected {len} (checkpoint of another model?)", v.len())));
        }
        Ok(v)
    };
    for (k, l) in run.learners.iter_mut().enumerate() {
        for (name, t) in vt_policy::mlp::TENSOR_NAMES.iter().zip(Arc::make_mut(&mut l.policy).net.tensors_mut()) {
            *t = floats(&format!("{k}/{name}"), t.len())?;
        }
        for (name, t) in vt_policy::mlp::TENSOR_NAMES.iter().zip(l.trainer.vel.tensors_mut()) {
            *t = floats(&format!("{k}/v_{name}"), t.len())?;
        }
        l.r_max_prev = floats(&format!("{k}/r_max_prev"), 1)?[0];
        let log = floats(&format!("{k}/log"), usize::MAX)?;
        l.log = log
            .chunks_exact(8)
            .map(|c| {
                let end = EpisodeEnd::from_code(c[3]).ok_or_else(|| err(format!("tensor `{k}/log` holds the end code {}", c[3])))?;
                Ok(EpisodeLog {
                    episode: c[0] as usize,
                    ret: c[1],
                    steps: c[2] as usize,
                    end,
                    r_max: c[4],
                    sigma: c[5],
                    sigma_e: c[6],
                    wall: c[7],
                })
            })
            .collect::<Result<_, String>>()?;
        l.stopped = r.meta.get(&format!("{k}/stopped")).cloned();
    }
    let t = floats("timing", 4)?;
    run.timing = Timing { pca: t[0] as f64, bpm: t[1] as f64, sim_and_rest: t[2] as f64, total: t[3] as f64 };
    Ok(run)
}
