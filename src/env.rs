//! A batched environment for drivers outside the engine (the Python package, `python/`):
//! `B` episodes of one scene stepped in lock-step by actions the caller supplies, scored with
//! the view-based reward of eq. (14) and ended by the view-based goal (r_t ≥ r_goal) or t_max,
//! with Gymnasium's `NEXT_STEP` autoreset.
//!
//! Owns: nothing of the plugins' state; it drives a world built by [`crate::app::build_app`]
//! (physics + camera, no agents) through the plugins' own reset schedule ([`vt_core::Reset`]
//! with a [`vt_core::ResetPlan`]), and keeps per-slot counters (actions taken, episodes begun).
//! Must not touch: agents, learning, the RL driver (`rl.rs`), which have their own worlds.
//!
//! Timing: an episode's first observation is its view at the start pose, before any physics
//! step (as the RL driver's `reset_round` renders it). Each step applies
//! Δx = clamp(a, −1, 1) · increment to the active DOFs (the actor's units, `Policy::to_full`),
//! ticks once (physics, render) and scores the new frame. The engine's own episodes (`play`,
//! the teaching recorder) first tick once with a zero action, so replaying a demonstration's
//! actions after one zero-action step reproduces its frames bit for bit.
//!
//! Autoreset (Gymnasium `AutoresetMode.NEXT_STEP`): a step that ends an episode returns its
//! last observation; the *next* step ignores that slot's action, starts a new episode (a new
//! start pose, its view before any physics step) and returns its first observation with reward 0 and
//! neither flag set.
//!
//! Randomness: only the cube's start, when starts are drawn ([`Starts::Region`]): episode `n`
//! of slot `k` draws from `derive_seed(derive_seed(seed, k), n)`, so observations do not
//! depend on the thread count or on other slots. Rejected: one generator shared by all slots
//! (its draws would depend on the order in which slots end).

use bevy_app::SubApp;
use bevy_ecs::prelude::*;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use vt_camera::FrameBatch;
use vt_core::{Dof, N_DOF, Slot, derive_seed};
use vt_learning::reward::{hand_distance, image_distance, reward};
use vt_physics::{Cube, CubeStart, CubeState, Hand, HandCommand, HandState, PhysicsHealth};

use crate::demo::Demo;
use crate::model::Model;
use crate::scene::Scene;

/// The goal of the reward of eq. (14): the goal image I_G and the hand goal x_G.
#[derive(Debug, Clone, PartialEq)]
pub struct Goal {
    /// I_G, `height × width` 8-bit.
    pub image: Vec<u8>,
    /// x_G = (x, y, z) of the hand at the goal, metres.
    pub hand: [f32; 3],
}

impl Goal {
    /// The goal a trained model carries (the last frame and hand position of its first
    /// demonstration, as `train` stored them).
    pub fn from_model(model: &Model) -> Goal {
        Goal { image: model.goal_image.clone(), hand: model.hand_goal }
    }

    /// The last frame and hand position of a demonstration (what `train` would store).
    pub fn from_demo(demo: &Demo) -> Goal {
        let last = demo.len() - 1;
        let d = demo.dof_at(last);
        Goal { image: demo.frame(last).to_vec(), hand: [d[0], d[1], d[2]] }
    }

    /// The goal when no model is given: the last frame and hand position of the scripted
    /// demonstrator's run from the scene's own cube start (what `viewteach demo` records and
    /// `viewteach train` would store as I_G, x_G).
    pub fn scripted(scene: &Scene) -> Goal {
        let demo = crate::teach::scripted_demos(scene, &[crate::app::scene_start(scene)]).remove(0);
        Goal::from_demo(&demo)
    }
}

/// Where episodes start.
#[derive(Debug, Clone, PartialEq)]
pub enum Starts {
    /// Uniform over the scene's `[demo]` region: x in `x_range`, y in `y_range`, yaw in
    /// `yaw_range` (the cube's yaw when the scene has none), drawn per episode.
    Region,
    /// Slot `k` always starts from `starts[k]`.
    Fixed(Vec<CubeStart>),
}

/// What the caller reads after a step or reset, by slot. Sized once ([`EnvOutput::new`]) and
/// overwritten in place.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvOutput {
    /// r_t of eq. (14) (no r_fail: see [`VecEnv::r_fail`]); 0 on a reset.
    pub reward: Vec<f32>,
    /// The view-based goal condition r_t ≥ r_goal, or a physics fault ([`Self::aborted`]).
    pub terminated: Vec<bool>,
    /// t_max actions taken without reaching the goal.
    pub truncated: Vec<bool>,
    /// The episode's physics went bad (its state is frozen); also `terminated`.
    pub aborted: Vec<bool>,
    /// Actions taken in the current episode.
    pub t: Vec<usize>,
    /// D_I(I_t, I_G) of eq. (12).
    pub d_image: Vec<f32>,
    /// D_H(x_t, x_G) of eq. (13), metres.
    pub d_hand: Vec<f32>,
    /// Measured hand DOFs x, y, z, θ, α.
    pub dof: Vec<[f32; N_DOF]>,
    /// The cube's true pose: position (m) and quaternion x, y, z, w.
    pub cube: Vec<[f32; 7]>,
    /// Success by the true state ([`crate::success::judge`], the lift counted since the episode began) of the current observation.
    pub success: Vec<bool>,
    /// Planar cube-to-goal distance by the true state, metres.
    pub cube_distance: Vec<f32>,
    /// The cube start of the current episode.
    pub start: Vec<CubeStart>,
}

impl EnvOutput {
    /// Outputs for `n` slots.
    pub fn new(n: usize) -> EnvOutput {
        EnvOutput {
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            aborted: vec![false; n],
            t: vec![0; n],
            d_image: vec![0.0; n],
            d_hand: vec![0.0; n],
            dof: vec![[0.0; N_DOF]; n],
            cube: vec![[0.0; 7]; n],
            success: vec![false; n],
            cube_distance: vec![0.0; n],
            start: vec![CubeStart { x: 0.0, y: 0.0, yaw: 0.0 }; n],
        }
    }
}

/// `B` episodes of one scene driven by the caller's actions (module docs).
pub struct VecEnv {
    scene: Scene,
    /// The world of [`crate::app::build_app`], taken out of its `App` so that the environment
    /// is `Send` (an `App` holds a non-`Send` runner); `SubApp::update` is `App::update` for
    /// an app without sub-apps.
    app: SubApp,
    goal: Goal,
    starts: Starts,
    seed: u64,
    n: usize,
    active: Vec<Dof>,
    increment: Vec<f32>,
    /// Episodes begun per slot (the start-draw stream).
    episode: Vec<u64>,
    /// The slot's episode ended at the last step: reset it at the next.
    pending_reset: Vec<bool>,
    current_start: Vec<CubeStart>,
    /// The highest cube centre z of the slot's episode so far (pick-and-place's lift,
    /// [`crate::success::judge`]).
    max_z: Vec<f32>,
    deltas: Vec<[f32; N_DOF]>,
    /// Scratch: the slots reset in this step.
    resets: Vec<bool>,
    /// Every slot (all true).
    all: Vec<bool>,
    /// The PCA of [`Self::with_scores`], its scratch and the factor scores `B × N_PC`.
    pca: Option<(vt_pca::PcaModel, vt_pca::Scratch, Vec<f32>)>,
}

/// Why an environment cannot be built or stepped.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvError(pub String);

impl std::fmt::Display for EnvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for EnvError {}

impl VecEnv {
    /// Builds `n` episodes of `scene` scored against `goal`. Nothing is reset yet: call
    /// [`Self::reset`] before the first [`Self::step`] (a step before it resets every slot).
    pub fn new(scene: &Scene, n: usize, goal: Goal, starts: Starts, seed: u64) -> Result<VecEnv, EnvError> {
        if n == 0 {
            return Err(EnvError("num_envs must be at least 1".into()));
        }
        if goal.image.len() != scene.camera.pixels() {
            return Err(EnvError(format!(
                "the goal image has {} pixels, scene {} renders {}×{}",
                goal.image.len(),
                scene.path.display(),
                scene.camera.width,
                scene.camera.height
            )));
        }
        check_starts(&starts, n)?;
        let first = match &starts {
            Starts::Fixed(v) => v.clone(),
            Starts::Region => vec![crate::app::scene_start(scene); n],
        };
        let mut full = crate::app::build_app(scene, &first);
        let app = std::mem::take(full.main_mut());
        let active = scene.physics.hand.active.clone();
        let increment = active.iter().map(|d| scene.physics.hand.increment[d.index()]).collect();
        Ok(VecEnv {
            scene: scene.clone(),
            app,
            goal,
            starts,
            seed,
            n,
            active,
            increment,
            episode: vec![0; n],
            pending_reset: vec![true; n],
            current_start: first,
            max_z: vec![f32::MIN; n],
            deltas: vec![[0.0; N_DOF]; n],
            resets: vec![false; n],
            all: vec![true; n],
            pca: None,
        })
    }

    /// Also projects every observation onto `pca` (eq. 1, with the model's precision, as the
    /// agents' `Project` stage does) after each reset and step: the factor scores are then in
    /// [`Self::scores`].
    pub fn with_scores(mut self, pca: vt_pca::PcaModel) -> Result<VecEnv, EnvError> {
        if pca.n_pixel != self.scene.camera.pixels() {
            return Err(EnvError(format!("the PCA model has {} pixels, the scene's images {}", pca.n_pixel, self.scene.camera.pixels())));
        }
        let scratch = pca.scratch(self.n);
        let scores = vec![0.0; self.n * pca.n_pc];
        self.pca = Some((pca, scratch, scores));
        Ok(self)
    }

    /// The factor scores `B × N_PC` of the current observations (with [`Self::with_scores`]).
    pub fn scores(&self) -> Option<&[f32]> {
        self.pca.as_ref().map(|p| p.2.as_slice())
    }

    /// N_PC of [`Self::with_scores`]'s model.
    pub fn n_pc(&self) -> Option<usize> {
        self.pca.as_ref().map(|p| p.0.n_pc)
    }

    fn project(&mut self) {
        if let Some((pca, scratch, scores)) = &mut self.pca {
            let world = self.app.world();
            let frames = world.resource::<FrameBatch>();
            // Rows equal to the table's static layer come from precomputed sums (same bits).
            pca.use_background(scratch, world.get_resource::<vt_camera::StaticLayer>().map(|l| l.image.as_slice()), frames.width);
            pca.project_frames_u8(&frames.pixels, self.n, scores, scratch, rayon::current_num_threads() >= 2);
        }
    }

    /// Number of episodes B.
    pub fn num_envs(&self) -> usize {
        self.n
    }
    /// The active DOFs, in action-column order.
    pub fn active(&self) -> &[Dof] {
        &self.active
    }
    /// Δx of one key press per active DOF (m, rad): action 1.0 moves that much.
    pub fn increment(&self) -> &[f32] {
        &self.increment
    }
    /// (height, width) of the images.
    pub fn image_size(&self) -> (usize, usize) {
        (self.scene.camera.height as usize, self.scene.camera.width as usize)
    }
    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    /// The goal of the reward.
    pub fn goal(&self) -> &Goal {
        &self.goal
    }
    /// r_goal of the scene (terminated when r_t ≥ r_goal).
    pub fn r_goal(&self) -> f32 {
        self.scene.reward.r_goal
    }
    /// r_fail of the scene: the paper's learner adds it at t_max; the step's reward does not.
    pub fn r_fail(&self) -> f32 {
        self.scene.reward.r_fail
    }
    /// t_max of the scene (truncated after t_max actions).
    pub fn t_max(&self) -> usize {
        self.scene.episodes.t_max
    }
    /// The current start rule.
    pub fn starts(&self) -> &Starts {
        &self.starts
    }

    /// Replaces the start rule for the episodes begun from now on.
    pub fn set_starts(&mut self, starts: Starts) -> Result<(), EnvError> {
        check_starts(&starts, self.n)?;
        self.starts = starts;
        Ok(())
    }

    /// Starts new episodes in the slots of `mask` (every slot when `None`) and writes their
    /// facts into `out`; their first observations are then in [`Self::frames`].
    /// `seed` restarts the start-draw streams of every slot (episode counters back to 0).
    pub fn reset(&mut self, seed: Option<u64>, mask: Option<&[bool]>, out: &mut EnvOutput) -> Result<(), EnvError> {
        if let Some(m) = mask
            && m.len() != self.n
        {
            return Err(EnvError(format!("reset_mask has {} entries, expected num_envs = {}", m.len(), self.n)));
        }
        if let Some(s) = seed {
            self.seed = s;
            self.episode.fill(0);
        }
        let slots: Vec<bool> = (0..self.n).map(|k| mask.is_none_or(|m| m[k])).collect();
        self.begin_episodes(&slots);
        self.score(out, &slots, &slots);
        self.project();
        Ok(())
    }

    /// One control step: `actions` is `B × A` in key presses of the active DOFs (clamped to
    /// ±1 as the actor's are; non-finite entries leave that DOF's target unchanged, as the
    /// physics plugin does). Slots whose episode ended at the previous step are reset instead
    /// (module docs). Writes every slot's facts into `out`; the observations are then in
    /// [`Self::frames`].
    pub fn step(&mut self, actions: &[f32], out: &mut EnvOutput) -> Result<(), EnvError> {
        let a = self.active.len();
        if actions.len() != self.n * a {
            return Err(EnvError(format!(
                "actions hold {} values, expected num_envs × active DOFs = {} × {a} = {}",
                actions.len(),
                self.n,
                self.n * a
            )));
        }
        // Scratch sized once (no allocation per step).
        let mut resets = std::mem::take(&mut self.resets);
        resets.copy_from_slice(&self.pending_reset);
        for k in 0..self.n {
            let mut d = [0.0; N_DOF];
            if !resets[k] {
                for (j, dof) in self.active.iter().enumerate() {
                    d[dof.index()] = actions[k * a + j].clamp(-1.0, 1.0) * self.increment[j];
                }
            }
            self.deltas[k] = d;
        }
        self.tick();
        if resets.iter().any(|r| *r) {
            // The tick stepped these worlds with a zero action; they start afresh now.
            self.begin_episodes(&resets);
        }
        let all = std::mem::take(&mut self.all);
        self.score(out, &all, &resets);
        self.project();
        (self.resets, self.all) = (resets, all);
        Ok(())
    }

    /// Every slot's current image, `B × H × W` row-major (slot-major, top row first): the
    /// observations of the last [`Self::reset`] or [`Self::step`], until the next one.
    pub fn frames(&self) -> &[u8] {
        &self.app.world().resource::<FrameBatch>().pixels
    }

    /// The start of slot `k`'s next episode (advances its draw stream).
    fn next_start(&mut self, k: usize) -> CubeStart {
        let s = match &self.starts {
            Starts::Fixed(v) => v[k],
            Starts::Region => {
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(derive_seed(derive_seed(self.seed, k as u64), self.episode[k]));
                let d = &self.scene.demo;
                let yaw0 = self.scene.physics.cube.yaw;
                let mut u = |r: [f32; 2]| r[0] + (r[1] - r[0]) * rng.random::<f32>();
                let x = u(d.x_range);
                let y = u(d.y_range);
                let yaw = u(d.yaw_range.unwrap_or([yaw0, yaw0]));
                CubeStart { x, y, yaw }
            }
        };
        self.episode[k] += 1;
        s
    }

    /// Starts new episodes in `slots` at their next starts through the plugins' reset schedule
    /// (physics and camera; as the RL driver does).
    fn begin_episodes(&mut self, slots: &[bool]) {
        let starts: Vec<Option<CubeStart>> = (0..self.n).map(|k| slots[k].then(|| self.next_start(k))).collect();
        for (k, s) in starts.iter().enumerate() {
            if let Some(s) = s {
                self.current_start[k] = *s;
            }
        }
        // The plugins' own reset (vt_core::Reset): physics rebuilds these worlds and their hand
        // and cube components, the camera draws their first views; the others are kept.
        let plan = starts.iter().map(|s| s.map_or(vt_core::SlotReset::Keep, vt_core::SlotReset::Start)).collect();
        let world = self.app.world_mut();
        world.insert_resource(vt_core::ResetPlan(plan));
        world.run_schedule(vt_core::Reset);
        for (k, s) in slots.iter().enumerate() {
            if *s {
                self.pending_reset[k] = false;
            }
        }
    }

    /// Applies `self.deltas` and runs one tick (physics, render).
    fn tick(&mut self) {
        let world = self.app.world_mut();
        let mut q = world.query_filtered::<(&Slot, &mut HandCommand), With<Hand>>();
        for (slot, mut cmd) in q.iter_mut(world) {
            cmd.delta = self.deltas[slot.index()];
        }
        self.app.update();
    }

    /// Scores the slots of `touched`; `reset[k]` marks slots
    /// whose episode began now (reward 0, no end, t = 0). Untouched slots keep their outputs.
    fn score(&mut self, out: &mut EnvOutput, touched: &[bool], reset: &[bool]) {
        let world = self.app.world_mut();
        {
            let mut q = world.query_filtered::<(&Slot, &HandState, &PhysicsHealth), With<Hand>>();
            for (s, h, health) in q.iter(world) {
                if touched[s.index()] {
                    out.dof[s.index()] = h.dof;
                    out.aborted[s.index()] = health.fault.is_some();
                }
            }
            let mut q = world.query_filtered::<(&Slot, &CubeState), With<Cube>>();
            for (s, c) in q.iter(world) {
                let p = c.pose;
                if touched[s.index()] {
                    out.cube[s.index()] =
                        [p.translation.x, p.translation.y, p.translation.z, p.rotation.x, p.rotation.y, p.rotation.z, p.rotation.w];
                }
            }
        }
        let frames = world.resource::<FrameBatch>();
        let np = frames.frame_len();
        {
            use rayon::prelude::*;
            let goal = &self.goal.image;
            out.d_image.par_iter_mut().zip(frames.pixels.par_chunks(np)).zip(touched.par_iter()).for_each(|((d, img), t)| {
                if *t {
                    *d = image_distance(img, goal)
                }
            });
        }
        for k in 0..self.n {
            if !touched[k] {
                continue;
            }
            let dof = out.dof[k];
            out.d_hand[k] = hand_distance([dof[0], dof[1], dof[2]], self.goal.hand);
            let r = reward(self.scene.reward.alpha_i, self.scene.reward.alpha_h, out.d_image[k], out.d_hand[k]);
            let c = out.cube[k];
            self.max_z[k] = if reset[k] { c[2] } else { self.max_z[k].max(c[2]) };
            let o = crate::success::judge(&self.scene, [c[0], c[1], c[2]], dof, self.max_z[k]);
            out.success[k] = o.success;
            out.cube_distance[k] = o.final_distance;
            out.start[k] = self.current_start[k];
            if reset[k] {
                out.t[k] = 0;
                out.reward[k] = 0.0;
                out.terminated[k] = false;
                out.truncated[k] = false;
                continue;
            }
            out.t[k] += 1;
            let bad = out.aborted[k] || !r.is_finite();
            out.aborted[k] = bad;
            out.reward[k] = if r.is_finite() { r } else { 0.0 };
            let open = vt_learning::fingers_open(self.scene.reward.goal_max_alpha, &dof);
            out.terminated[k] = bad || (r >= self.scene.reward.r_goal && open);
            out.truncated[k] = !out.terminated[k] && out.t[k] >= self.scene.episodes.t_max;
            self.pending_reset[k] = out.terminated[k] || out.truncated[k];
        }
    }
}

fn check_starts(starts: &Starts, n: usize) -> Result<(), EnvError> {
    if let Starts::Fixed(v) = starts {
        if v.len() != n {
            return Err(EnvError(format!("{} start poses given, expected num_envs = {n}", v.len())));
        }
        if let Some(s) = v.iter().find(|s| !(s.x.is_finite() && s.y.is_finite() && s.yaw.is_finite())) {
            return Err(EnvError(format!("start pose ({}, {}, {}) is not finite", s.x, s.y, s.yaw)));
        }
    }
    Ok(())
}

/// A rayon pool of `threads` workers (all cores when `None`) for a caller that drives the
/// engine from its own thread (Python): run the work inside `pool.install`. Also keeps faer
/// sequential, as [`crate::app::init_threads`] does, so that no second pool appears.
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, EnvError> {
    faer::set_global_parallelism(faer::Par::Seq);
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t.max(1));
    }
    b.build().map_err(|e| EnvError(format!("cannot start {threads:?} threads: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn send<T: Send>() {}

    #[test]
    fn the_environment_can_move_between_threads() {
        send::<VecEnv>();
    }
}
