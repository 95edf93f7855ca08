//! Exploration (eqs. 6–10) and its schedule (eqs. 15–16). Plain functions plus the
//! per-learner [`Exploration`] component and the [`explore_actions`] system.

use bevy_ecs::prelude::*;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt};
use vt_core::N_DOF;
use vt_physics::{EpisodeBodies, Hand, HandCommand};
use vt_policy::{Agent, Policies};

/// A zero-mean Gaussian draw with standard deviation σ, by the Box–Muller transform that eqs.
/// (8) and (10) print: R = √(−2σ² log u₁) · sin(2π u₂), u₁ ∈ (0, 1], u₂ ∈ [0, 1). (As printed,
/// the sine sits inside the square root; that is a typesetting slip — the transform needs it
/// outside.)
pub fn gaussian(rng: &mut impl Rng, sigma: f32) -> f32 {
    let u1 = 1.0 - rng.random::<f64>();
    let u2 = rng.random::<f64>();
    ((-2.0 * (sigma as f64).powi(2) * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).sin()) as f32
}

/// Exploration as the scene sets it (`[learning] sigma_normal`, `sigma_goal`, `c`,
/// `episode_noise_period`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExplorationConfig {
    /// σ_normal,i of eq. 15.
    pub sigma_normal: f32,
    /// σ_goal,i of eq. 15.
    pub sigma_goal: f32,
    /// C_i of eq. 16.
    pub c: f32,
    /// Steps after which R_e (eqs. 9–10) is drawn anew within an episode. Not in the paper;
    /// default 0: once per episode, as printed.
    pub episode_noise_period: usize,
}

impl ExplorationConfig {
    /// Checks every value; the error names the scene key.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (k, v) in [("learning.sigma_normal", self.sigma_normal), ("learning.sigma_goal", self.sigma_goal), ("learning.c", self.c)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err((k.to_string(), format!("must be a finite number ≥ 0, got {v}")));
            }
        }
        if self.episode_noise_period > 100_000 {
            return Err((
                "learning.episode_noise_period".into(),
                format!("must be at most 100000 steps, got {}", self.episode_noise_period),
            ));
        }
        Ok(())
    }
}

/// How eq. (16) is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeNoiseSchedule {
    /// σ_e = C (N_max − N) / N_max: the printed form divided by N_max, so σ_e starts at C and
    /// decays linearly to 0 (the default: with Table I's C = 0.05 this is 5 % of a key press).
    Normalised,
    /// σ_e = C (N_max − N) exactly as printed: 50 key presses at the first episode with
    /// Table I's C = 0.05 and N_max = 1000, i.e. every action saturates.
    Printed,
}

impl EpisodeNoiseSchedule {
    /// Name on the command line (`--schedule`) and in checkpoints.
    pub fn name(self) -> &'static str {
        match self {
            EpisodeNoiseSchedule::Normalised => "normalised",
            EpisodeNoiseSchedule::Printed => "printed",
        }
    }

    /// Parses [`EpisodeNoiseSchedule::name`] in any case (checkpoints before 2026-12-16 wrote
    /// `Normalised`, `Printed`).
    pub fn parse(s: &str) -> Option<EpisodeNoiseSchedule> {
        [EpisodeNoiseSchedule::Normalised, EpisodeNoiseSchedule::Printed].into_iter().find(|e| e.name().eq_ignore_ascii_case(s))
    }
}

/// Eq. (15): σ_i = σ_normal while the previous episode's r_max < r_goal, else σ_goal.
pub fn step_sigma(r_max_prev: f32, r_goal: f32, sigma_normal: f32, sigma_goal: f32) -> f32 {
    if r_max_prev >= r_goal { sigma_goal } else { sigma_normal }
}

/// Eq. (16): σ_e,i for episode `n` (0-based) of `n_max`; 0 once the previous episode reached
/// the goal.
pub fn episode_sigma(r_max_prev: f32, r_goal: f32, c: f32, n: usize, n_max: usize, schedule: EpisodeNoiseSchedule) -> f32 {
    if r_max_prev >= r_goal {
        return 0.0;
    }
    let left = n_max.saturating_sub(n) as f32;
    match schedule {
        EpisodeNoiseSchedule::Normalised => c * left / n_max.max(1) as f32,
        EpisodeNoiseSchedule::Printed => c * left,
    }
}

/// One learner's exploration for the current episode: σ (eq. 15), σ_e and R_e (eqs. 9–10,
/// drawn once per episode), and the RNG that draws R_t every step (eqs. 7–8). All in units of
/// the key increment.
#[derive(Component, Debug, Clone)]
pub struct Exploration {
    /// σ_i of this episode.
    pub sigma: f32,
    /// σ_e,i of this episode.
    pub sigma_e: f32,
    /// R_e, constant within the episode.
    pub r_e: [f32; N_DOF],
    /// The episode's RNG, seeded from (run seed, learner, episode).
    pub rng: Xoshiro256PlusPlus,
    /// Redraw R_e every this many steps; 0 (the default) keeps it for the whole episode, as
    /// eqs. (9)–(10) say. Not in the paper; see [`Exploration::with_period`].
    pub period: usize,
    /// Steps perturbed so far in this episode.
    pub steps: usize,
    /// a'(s_t) of the last [`Exploration::perturb`], in key presses and before the actuator's
    /// ±1 clamp: what eq. (11) compares with a(s_t). (With the clamped value, a saturated mean
    /// a > 1 would always see a' − a < 0, and eq. (11) with a negative TD error would push a
    /// further out every episode.)
    pub taken: [f32; N_DOF],
    /// The hand presses keys: a' rounded to −1, 0, +1 for the hand (`taken` stays as drawn).
    /// Not in the paper; see [`Exploration::with_keys`].
    pub keys: bool,
    /// A held key press added to one action over a stretch of the episode (not in the paper;
    /// see [`Exploration::with_segment`]).
    pub segment: Option<Segment>,
    /// An opening key schedule that takes the place of eq. (6) for its steps (not in the paper;
    /// see [`Exploration::with_replay`]).
    pub replay: Option<Vec<[f32; N_DOF]>>,
}

/// Exploration in the space of key-press stretches (not in the paper): `bias` key presses added
/// to action `action` for the steps `from..to` of an episode, on top of eq. (6)'s R_t and R_e.
/// Per-step noise around a straight push never holds a lateral key long enough to move the
/// cube sideways (docs/experiments.md, eighth session); a stretch can.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Index of the action (in the policy's action order).
    pub action: usize,
    /// Key presses added, signed.
    pub bias: f32,
    /// First step of the stretch.
    pub from: usize,
    /// One past its last step.
    pub to: usize,
}

impl Exploration {
    /// Starts an episode: draws R_e with `sigma_e` from `rng`, which then draws every R_t.
    pub fn start(sigma: f32, sigma_e: f32, n_act: usize, mut rng: Xoshiro256PlusPlus) -> Self {
        let mut r_e = [0.0; N_DOF];
        for r in r_e.iter_mut().take(n_act) {
            *r = gaussian(&mut rng, sigma_e);
        }
        Exploration { sigma, sigma_e, r_e, rng, period: 0, steps: 0, taken: [0.0; N_DOF], keys: false, segment: None, replay: None }
    }

    /// R_e redrawn (with the same σ_e, from the same RNG) every `period` steps instead of once
    /// per episode: a drift that can change direction within an episode, e.g. turn the hand
    /// one way to steer the cube and back the other way to end as the goal image shows. Not
    /// in the paper (eqs. 9–10 draw R_e once per episode, which `period` = 0 keeps).
    pub fn with_period(mut self, period: usize) -> Self {
        self.period = period;
        self
    }

    /// The explored action a' of eq. (6) pressed as keys (rounded to −1, 0, +1) by the hand,
    /// like a supervised model's key playback (`vsil --components keys`); eq. (11) and the
    /// trajectory keep a' as drawn.
    pub fn with_keys(mut self, keys: bool) -> Self {
        self.keys = keys;
        self
    }

    /// A [`Segment`] added to this episode's exploration (`None` leaves eq. 6 as it is). The
    /// segment draws nothing from the episode's RNG, so R_t and R_e are the same bits with
    /// or without it.
    pub fn with_segment(mut self, segment: Option<Segment>) -> Self {
        self.segment = segment;
        self
    }

    /// A key schedule (per step, in the policy's action order) that the hand presses for the
    /// episode's first steps in place of eq. (6)'s a + R_t + R_e; after it, eq. (6) as usual.
    /// `taken` is the scheduled key, so the trajectory (and self-imitation of a goal episode)
    /// keeps what was pressed. Not in the paper (`vsil --components replay`). A schedule step
    /// draws nothing from the episode's RNG.
    pub fn with_replay(mut self, replay: Option<Vec<[f32; N_DOF]>>) -> Self {
        self.replay = replay;
        self
    }

    /// Eq. (6): a' = a + R_t + R_e for the first `a.len()` actions, drawing R_t now (and R_e
    /// anew at each multiple of a non-zero `period`), plus the [`Segment`]'s held key while
    /// the step is inside it.
    pub fn perturb(&mut self, a: &[f32], out: &mut [f32]) {
        if let Some(keys) = self.replay.as_ref().and_then(|r| r.get(self.steps)) {
            out[..a.len()].copy_from_slice(&keys[..a.len()]);
            self.taken[..a.len()].copy_from_slice(&keys[..a.len()]);
            self.steps += 1;
            return;
        }
        if self.period > 0 && self.steps > 0 && self.steps.is_multiple_of(self.period) {
            for r in self.r_e.iter_mut().take(a.len()) {
                *r = gaussian(&mut self.rng, self.sigma_e);
            }
        }
        let step = self.steps;
        self.steps += 1;
        for j in 0..a.len() {
            let r_t = gaussian(&mut self.rng, self.sigma);
            out[j] = a[j] + r_t + self.r_e[j];
            if let Some(sg) = self.segment
                && sg.action == j
                && (sg.from..sg.to).contains(&step)
            {
                out[j] += sg.bias;
            }
            self.taken[j] = out[j];
        }
    }
}

/// Adds exploration to each acting agent that has an [`Exploration`]: a' = a + R_t + R_e
/// (eq. 6), written into its hand's ([`EpisodeBodies::hand`]) [`HandCommand`] (clamped to ±1
/// increment; rounded to the key presses −1, 0, +1 for an [`Exploration::with_keys`], while the
/// trajectory keeps a' as drawn). Reads [`Agent`]; writes [`Exploration`] (its RNG) and
/// [`HandCommand`]. After [`vt_policy::act_policies`].
pub fn explore_actions(
    policies: Res<Policies>,
    mut agents: Query<(&EpisodeBodies, &Agent, &mut Exploration)>,
    mut hands: Query<&mut HandCommand, With<Hand>>,
) {
    let mut buf = [0f32; N_DOF];
    for (bodies, agent, mut ex) in &mut agents {
        if !agent.active {
            continue;
        }
        let p = &policies.0[agent.net];
        let a = p.n_act();
        ex.perturb(&agent.action, &mut buf[..a]);
        if ex.keys {
            buf[..a].iter_mut().for_each(|v| *v = v.round());
        }
        if let Ok(mut cmd) = hands.get_mut(bodies.hand) {
            cmd.delta = p.to_delta(&buf[..a]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gaussian_draws_have_the_stated_mean_and_deviation() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let n = 100_000;
        let v: Vec<f64> = (0..n).map(|_| gaussian(&mut rng, 0.1) as f64).collect();
        let mean = v.iter().sum::<f64>() / n as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 0.002, "mean {mean}");
        assert!((sd - 0.1).abs() < 0.002, "sd {sd}");
    }

    #[test]
    fn a_segment_adds_its_held_key_inside_its_stretch_and_changes_no_other_draw() {
        let seg = Segment { action: 1, bias: -0.5, from: 3, to: 7 };
        let mut plain = Exploration::start(0.1, 0.05, 3, Xoshiro256PlusPlus::seed_from_u64(9));
        let mut held = Exploration::start(0.1, 0.05, 3, Xoshiro256PlusPlus::seed_from_u64(9)).with_segment(Some(seg));
        let (mut a, mut b) = ([0f32; 3], [0f32; 3]);
        for t in 0..12 {
            plain.perturb(&[0.2, 0.0, -0.1], &mut a);
            held.perturb(&[0.2, 0.0, -0.1], &mut b);
            for j in 0..3 {
                let want = if j == 1 && (3..7).contains(&t) { a[j] - 0.5 } else { a[j] };
                assert_eq!(b[j], want, "step {t}, action {j}");
            }
            assert_eq!(held.taken[..3], b[..], "eq. 11 sees the executed a'");
        }
    }

    #[test]
    fn a_replay_presses_its_schedule_then_eq_6_continues_with_the_draws_it_would_have_made() {
        let sched = vec![[1.0, 0.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0, 0.0]];
        let mut plain = Exploration::start(0.1, 0.05, 3, Xoshiro256PlusPlus::seed_from_u64(4));
        let mut rep = Exploration::start(0.1, 0.05, 3, Xoshiro256PlusPlus::seed_from_u64(4)).with_replay(Some(sched.clone()));
        let (mut a, mut b) = ([0f32; 3], [0f32; 3]);
        for (t, k) in sched.iter().enumerate() {
            rep.perturb(&[0.3, 0.3, 0.3], &mut b);
            assert_eq!(b[..], k[..3], "step {t}: the scheduled key, not a + R_t + R_e");
            assert_eq!(rep.taken[..3], k[..3], "step {t}: the trajectory keeps what was pressed");
        }
        // After the schedule: eq. (6) from an RNG the schedule did not touch.
        for t in 0..5 {
            plain.perturb(&[0.3, 0.3, 0.3], &mut a);
            rep.perturb(&[0.3, 0.3, 0.3], &mut b);
            assert_eq!(a, b, "step {t} after the schedule");
        }
    }

    #[test]
    fn episode_noise_is_constant_within_an_episode_and_redrawn_between() {
        let mk = |ep: u64| Exploration::start(0.1, 0.05, 3, Xoshiro256PlusPlus::seed_from_u64(ep));
        let mut e = mk(1);
        let r_e = e.r_e;
        let mut out = [0.0; 3];
        let mut firsts = Vec::new();
        for _ in 0..50 {
            e.perturb(&[0.0; 3], &mut out);
            firsts.push(out[0]);
            assert_eq!(e.r_e, r_e, "R_e is constant within the episode");
        }
        assert!(firsts.windows(2).any(|w| w[0] != w[1]), "R_t is redrawn each step");
        assert_ne!(mk(2).r_e, r_e, "R_e is redrawn for the next episode");
        assert!(r_e[..3].iter().all(|v| *v != 0.0) && r_e[3] == 0.0);
    }

    #[test]
    fn a_period_redraws_episode_noise_every_period_steps() {
        let mut e = Exploration::start(0.0, 0.05, 2, Xoshiro256PlusPlus::seed_from_u64(3)).with_period(4);
        let mut out = [0.0; 2];
        let mut seen = Vec::new();
        for _ in 0..12 {
            e.perturb(&[0.0; 2], &mut out);
            seen.push(out);
        }
        // σ = 0: the output is R_e itself, constant within each block of 4 steps, new at 4 and 8.
        for b in 0..3 {
            assert!(seen[4 * b..4 * b + 4].iter().all(|o| *o == seen[4 * b]), "block {b}: {seen:?}");
        }
        assert!(seen[0] != seen[4] && seen[4] != seen[8]);
        // Period 0 is eqs. (9)–(10): one R_e for the whole episode.
        let mut e = Exploration::start(0.0, 0.05, 2, Xoshiro256PlusPlus::seed_from_u64(3));
        let first = e.r_e;
        for _ in 0..12 {
            e.perturb(&[0.0; 2], &mut out);
            assert_eq!(out, [first[0], first[1]]);
        }
    }

    #[test]
    fn sigma_switch_and_schedule() {
        // Eq. 15.
        assert_eq!(step_sigma(-0.02, -0.01, 0.1, 0.01), 0.1);
        assert_eq!(step_sigma(-0.005, -0.01, 0.1, 0.01), 0.01);
        // Eq. 16, normalised: C at N = 0, C/2 half way, 0 at the end; 0 after a goal.
        let s = |r, n| episode_sigma(r, -0.01, 0.05, n, 1000, EpisodeNoiseSchedule::Normalised);
        assert!((s(-0.02, 0) - 0.05).abs() < 1e-7 && (s(-0.02, 500) - 0.025).abs() < 1e-7 && s(-0.02, 1000) == 0.0);
        assert_eq!(s(-0.001, 0), 0.0);
        // Printed: C (N_max − N) = 50 at the first episode.
        assert!((episode_sigma(-0.02, -0.01, 0.05, 0, 1000, EpisodeNoiseSchedule::Printed) - 50.0).abs() < 1e-4);
    }
}
