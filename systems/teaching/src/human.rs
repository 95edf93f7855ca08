//! A human-style demonstrator: the scripted demonstrator's key choices ([`Script`]), pressed
//! the way a person at the keyboard presses them. Idle frames before the first press and after
//! the last, a reaction delay (idle frames) whenever the wanted keys change, presses in bursts
//! with pauses between them, and now and then an overshoot (a key held a frame or two past the
//! point where the script let go) that the closed-loop script then corrects. Seeded: every
//! random draw comes from one SplitMix64 stream whose seed the caller derives with
//! `vt_core::derive_seed(seed, stream)`, so a seed gives the same demonstration every time.
//!
//! Overshoot happens only in phases where the hand moves freely or carries the cube (approach,
//! back-off, align, lift, carry, retreat), never while pushing or putting down: a push past the
//! goal cannot be undone by a pushing hand, and the demonstration must still succeed by the
//! true state.

use vt_core::N_DOF;

use crate::script::{Phase, Script, ScriptSpec, ScriptView};

/// How a person's timing varies, in control steps (each range inclusive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HumanTiming {
    /// Idle frames before the first key press.
    pub start_idle: (u32, u32),
    /// Idle frames after the script is done, before the person presses Enter.
    pub end_idle: (u32, u32),
    /// Idle frames between a change of the wanted keys and the new press.
    pub reaction: (u32, u32),
    /// Length of a burst of one key combination before a possible pause.
    pub burst: (u32, u32),
    /// Length of a pause between bursts.
    pub pause: (u32, u32),
    /// Probability that a burst ends in a pause (else the keys stay held).
    pub pause_probability: f32,
    /// Probability that a released key is held on for an overshoot (free phases only).
    pub overshoot_probability: f32,
    /// Extra frames a key is held for an overshoot.
    pub overshoot: (u32, u32),
}

impl Default for HumanTiming {
    /// About what a person does at 30 Hz: 0.2–0.5 s before starting and after finishing,
    /// 1–4 frames (33–133 ms, a fast to slow reaction at this rate) to switch keys, bursts of
    /// 0.15–0.5 s, pauses of 2–6 frames after a third of the bursts, an overshoot of 1–2 frames
    /// on a quarter of the releases.
    fn default() -> Self {
        HumanTiming {
            start_idle: (6, 15),
            end_idle: (6, 15),
            reaction: (1, 4),
            burst: (5, 15),
            pause: (2, 6),
            pause_probability: 0.35,
            overshoot_probability: 0.25,
            overshoot: (1, 2),
        }
    }
}

/// What the person is doing this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Not pressing anything for this many more steps (start, reaction, pause).
    Idle(u32),
    /// Holding `pressed` for at most this many more steps while it is what the script wants.
    Hold(u32),
    /// Holding `pressed` for this many more steps although the script let go.
    Overshoot(u32),
    /// Ready to press what the script wants.
    Ready,
}

/// A human-style demonstrator's state (plain data, `Copy`, like [`Script`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Human {
    /// The script that decides which keys are wanted.
    pub script: Script,
    /// Timing parameters.
    pub timing: HumanTiming,
    rng: u64,
    mode: Mode,
    pressed: [i8; N_DOF],
    /// Idle frames left at the end; `None` until the script is done.
    end_idle: Option<u32>,
    started: bool,
    /// Whether the demonstration is finished (the person pressed Enter).
    pub done: bool,
}

fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Human {
    /// A person driving `script`'s keys, with every random draw from `seed` (derive it from a
    /// run seed with `vt_core::derive_seed`).
    pub fn new(script: Script, timing: HumanTiming, seed: u64) -> Human {
        let mut h =
            Human { script, timing, rng: seed, mode: Mode::Ready, pressed: [0; N_DOF], end_idle: None, started: false, done: false };
        let n = h.draw(timing.start_idle);
        h.mode = Mode::Idle(n);
        h
    }

    fn uniform(&mut self) -> f32 {
        (splitmix(&mut self.rng) >> 40) as f32 / (1u64 << 24) as f32
    }

    fn draw(&mut self, r: (u32, u32)) -> u32 {
        let span = r.1.saturating_sub(r.0) as u64 + 1;
        r.0 + (splitmix(&mut self.rng) % span) as u32
    }

    fn free_phase(p: Phase) -> bool {
        matches!(p, Phase::Approach | Phase::BackOff | Phase::AlignX | Phase::Lift | Phase::Carry | Phase::Retreat)
    }

    /// One step: the keys pressed (−1, 0, +1 per DOF). Sets [`Human::done`] when finished.
    pub fn keys(&mut self, spec: &ScriptSpec, v: &ScriptView) -> [i8; N_DOF] {
        const NONE: [i8; N_DOF] = [0; N_DOF];
        if self.done {
            return NONE;
        }
        if let Some(n) = self.end_idle {
            if n == 0 {
                self.done = true;
            } else {
                self.end_idle = Some(n - 1);
            }
            return NONE;
        }
        // The start idle comes before the script sees anything, so its phase counters start
        // with the first press.
        if !self.started {
            if let Mode::Idle(n) = self.mode {
                if n > 0 {
                    self.mode = Mode::Idle(n - 1);
                    return NONE;
                }
            }
            self.started = true;
            self.mode = Mode::Ready;
        }
        let phase_before = self.script.phase;
        let want = self.script.keys(spec, v);
        if self.script.phase == Phase::Done {
            let n = self.draw(self.timing.end_idle);
            self.end_idle = Some(n);
            self.pressed = NONE;
            return NONE;
        }
        match self.mode {
            Mode::Idle(n) if n > 0 => {
                self.mode = Mode::Idle(n - 1);
                return NONE;
            }
            Mode::Overshoot(n) if n > 0 => {
                self.mode = Mode::Overshoot(n - 1);
                return self.pressed;
            }
            Mode::Overshoot(_) => {
                // The overshoot ends: release, then react to what the script wants now.
                self.pressed = NONE;
                let r = self.draw(self.timing.reaction);
                self.mode = Mode::Idle(r);
                return NONE;
            }
            _ => {}
        }
        if want == NONE {
            self.pressed = NONE;
            self.mode = Mode::Ready;
            return NONE;
        }
        if want == self.pressed {
            if let Mode::Hold(n) = self.mode {
                if n > 1 {
                    self.mode = Mode::Hold(n - 1);
                } else if self.uniform() < self.timing.pause_probability {
                    // End of a burst: let go for a moment, then press again.
                    let p = self.draw(self.timing.pause);
                    self.mode = Mode::Idle(p);
                    self.pressed = NONE;
                    return NONE;
                } else {
                    let b = self.draw(self.timing.burst);
                    self.mode = Mode::Hold(b);
                }
            }
            return self.pressed;
        }
        if self.pressed != NONE {
            // The wanted keys changed while others were held.
            let released = (0..N_DOF).any(|i| self.pressed[i] != 0 && want[i] != self.pressed[i]);
            if released && Self::free_phase(phase_before) && self.uniform() < self.timing.overshoot_probability {
                let o = self.draw(self.timing.overshoot);
                self.mode = Mode::Overshoot(o.saturating_sub(1));
                return self.pressed;
            }
            self.pressed = NONE;
            let r = self.draw(self.timing.reaction);
            if r > 0 {
                self.mode = Mode::Idle(r - 1);
                return NONE;
            }
        }
        self.pressed = want;
        let b = self.draw(self.timing.burst);
        self.mode = Mode::Hold(b);
        want
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_random_stream_is_seeded_and_in_range() {
        let mut a = Human::new(Script::new(vt_core::Task::Push), HumanTiming::default(), 7);
        let mut b = Human::new(Script::new(vt_core::Task::Push), HumanTiming::default(), 7);
        for _ in 0..100 {
            let (x, y) = (a.draw((2, 5)), b.draw((2, 5)));
            assert_eq!(x, y);
            assert!((2..=5).contains(&x));
            let u = a.uniform();
            assert_eq!(u, b.uniform());
            assert!((0.0..1.0).contains(&u));
        }
    }
}
