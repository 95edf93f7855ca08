//! Scripted demonstrators: a person's key presses, produced by a program that can see the true
//! state. Each step yields one key state per DOF (−1, 0, +1), exactly the action space a person
//! has at the keyboard, so a scripted demonstration looks like a human one to the learner.
//! They are small state machines over plain data, testable without the ECS.

use glam::Vec2;
use vt_core::{N_DOF, Task};

/// What the script sees each step.
#[derive(Debug, Clone, Copy)]
pub struct ScriptView {
    /// Measured hand DOFs.
    pub dof: [f32; N_DOF],
    /// Current PD targets.
    pub target: [f32; N_DOF],
    /// Cube centre, world frame, metres.
    pub cube: glam::Vec3,
}

/// Static facts the script needs about the scene.
#[derive(Debug, Clone, Copy)]
pub struct ScriptSpec {
    /// The task.
    pub task: Task,
    /// Goal of the cube centre on the table, metres.
    pub goal: Vec2,
    /// Per-DOF key increment (m, rad).
    pub increment: [f32; N_DOF],
    /// Lower target limits.
    pub lower: [f32; N_DOF],
    /// Distance from the palm centre to the index finger's outer face along the palm's x, m.
    pub push_face: f32,
    /// Finger half thickness (along the palm's x), metres.
    pub finger_half_thickness: f32,
    /// Finger half width (along the palm's y), metres.
    pub finger_half_width: f32,
    /// Cube edge length, metres.
    pub cube_size: f32,
}

/// Phase of a scripted demonstration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Pushing: move to the next pushing position, going round behind the cube.
    Approach,
    /// Pushing: push the cube in +x with the index finger.
    Push,
    /// Pushing: push the cube sideways (in y) toward the goal's y.
    PushSide,
    /// Pushing: step away from the cube's side face.
    BackOff,
    /// Pick-and-place: move above the cube.
    AlignX,
    /// Pick-and-place: lower the open hand around the cube.
    Descend,
    /// Pick-and-place: bend the fingers.
    Close,
    /// Pick-and-place: raise the cube.
    Lift,
    /// Pick-and-place: carry it over the goal.
    Carry,
    /// Pick-and-place: put it down.
    Lower,
    /// Pick-and-place: straighten the fingers.
    Open,
    /// Pick-and-place: back away upward.
    Retreat,
    /// Both: hold still for a few steps so the last image shows the settled goal.
    Settle,
    /// Finished.
    Done,
}

/// In which order the pushing script corrects the cube's two offsets from the goal.
///
/// A cube pushed on a face moves along that face's normal, so the script pushes in y and in x
/// separately. `ForwardFirst` pushes the cube straight in +x (from behind it, at its own y)
/// until it is level with the goal, then sideways in y at the goal; `SidewaysFirst` pushes it
/// sideways to the goal's y where it starts, then forward. Both reach the goal from every start
/// of the demo region. Forward-first is the default because what it shows generalises: its
/// forward push is the same key press from every x (the one-demonstration policy already
/// succeeds along the whole y = 0 row), and its sideways correction always happens with the
/// cube at the goal's x, so five demonstrations over the demo region train one network that
/// interpolates it between their y offsets; sideways-first's correction happens wherever the
/// cube starts, and five such demonstrations gave 5–14 of 81 grid poses (README, "Several
/// demonstrations").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushOrder {
    /// Forward in +x to the goal's x, then sideways (the default).
    #[default]
    ForwardFirst,
    /// Sideways to the goal's y, then forward in +x.
    SidewaysFirst,
}

impl PushOrder {
    /// The name used in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            PushOrder::ForwardFirst => "forward_first",
            PushOrder::SidewaysFirst => "sideways_first",
        }
    }
}

/// A scripted demonstrator's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Script {
    /// Current phase.
    pub phase: Phase,
    /// Steps spent in the current phase.
    pub in_phase: u32,
    /// Pushing: the side (+1: from −y toward +y) of the sideways push in progress, fixed
    /// when it starts so that an overshoot does not flip the retreat into the cube.
    pub side: f32,
    /// Pushing: which offset is corrected first.
    pub push_order: PushOrder,
}

/// Steps of stillness at the end of a demonstration.
const SETTLE_STEPS: u32 = 6;
/// Bend the script closes the hand to (rad); the cube stops the fingers earlier, the remaining
/// error is the squeeze.
const CLOSE_ALPHA: f32 = 0.5;
/// How far the script lifts the cube above the grasp height, metres.
const LIFT: f32 = 0.04;

fn key_toward(current: f32, desired: f32, inc: f32) -> i8 {
    let e = desired - current;
    if e > inc * 0.5 {
        1
    } else if e < -inc * 0.5 {
        -1
    } else {
        0
    }
}

impl Script {
    /// The script's starting state for `task`.
    pub fn new(task: Task) -> Self {
        let phase = match task {
            Task::Push => Phase::Approach,
            Task::PickPlace => Phase::AlignX,
        };
        Script { phase, in_phase: 0, side: 1.0, push_order: PushOrder::default() }
    }

    /// The same script, pushing in `order` ([`PushOrder`]).
    pub fn with_push_order(self, order: PushOrder) -> Self {
        Script { push_order: order, ..self }
    }

    fn go(&mut self, p: Phase) {
        self.phase = p;
        self.in_phase = 0;
    }

    /// One step: the key state per DOF. Inactive DOFs' keys are ignored by the hand.
    pub fn keys(&mut self, spec: &ScriptSpec, v: &ScriptView) -> [i8; N_DOF] {
        self.in_phase += 1;
        match spec.task {
            Task::Push => self.push_keys(spec, v),
            Task::PickPlace => self.pick_keys(spec, v),
        }
    }

    /// Pushing. A cube pushed on a face moves along that face's normal, so the script pushes it
    /// sideways (in y, with the index finger on its side face) until it is level with the
    /// goal's y, and in +x with the index finger on its back face until it is level with the
    /// goal's x, in the order of [`Script::push_order`]. Every lateral move happens behind the
    /// cube, so the hand never sweeps through it.
    fn push_keys(&mut self, spec: &ScriptSpec, v: &ScriptView) -> [i8; N_DOF] {
        let mut k = [0i8; N_DOF];
        let inc = spec.increment;
        let cube = v.cube.truncate();
        let half = spec.cube_size / 2.0;
        let t = Vec2::new(v.target[0], v.target[1]);
        let hand = Vec2::new(v.dof[0], v.dof[1]);
        // The index finger's centre is `finger_x` ahead of the palm centre; its half width in y
        // and half thickness in x.
        let (finger_x, finger_hw, finger_ht) =
            (spec.push_face - spec.finger_half_thickness, spec.finger_half_width, spec.finger_half_thickness);
        let dy = spec.goal.y - cube.y;
        let forward_first = self.push_order == PushOrder::ForwardFirst;
        if self.phase == Phase::Approach {
            self.side = if dy >= 0.0 { 1.0 } else { -1.0 };
        }
        let side = self.side;
        let behind_x = cube.x - half - finger_x - finger_ht - 0.03;
        // Next point on a path to `p` that makes lateral moves only behind the cube.
        let via_behind = |p: Vec2| -> Vec2 {
            if (hand.y - p.y).abs() > 0.004 {
                if hand.x > behind_x + 0.004 { Vec2::new(behind_x, t.y) } else { Vec2::new(behind_x, p.y) }
            } else {
                p
            }
        };
        let mut goal_point = None;
        match self.phase {
            Phase::Approach => {
                // Choose the stage: sideways while the cube is off the goal's y (forward-first:
                // once it is level with the goal's x), else forward.
                if dy.abs() > 0.004 && !(forward_first && spec.goal.x - cube.x > 0.004) {
                    let p = Vec2::new(cube.x - finger_x, cube.y - side * (half + finger_hw + 0.012));
                    goal_point = Some(via_behind(p));
                    if hand.distance(p) < 0.004 && t.distance(p) < inc[0] {
                        self.go(Phase::PushSide);
                    }
                } else {
                    let p = Vec2::new(cube.x - half - spec.push_face - 0.012, cube.y);
                    goal_point = Some(via_behind(p));
                    if hand.distance(p) < 0.004 && t.distance(p) < inc[0] {
                        self.go(Phase::Push);
                    }
                }
            }
            Phase::PushSide => {
                // Stop a little early: the cube slides on for a few millimetres.
                if side * dy < 0.003 || side * (hand.y - cube.y) > 0.0 {
                    self.go(Phase::BackOff);
                } else {
                    goal_point = Some(Vec2::new(cube.x - finger_x, cube.y - side * (half + finger_hw - 0.008)));
                }
            }
            Phase::BackOff => {
                // Step away from the side face before going round behind.
                let p = Vec2::new(t.x, cube.y - side * (half + finger_hw + 0.012));
                goal_point = Some(p);
                if (hand.y - p.y).abs() < 0.003 {
                    self.go(Phase::Approach);
                }
            }
            Phase::Push => {
                let dist = spec.goal.distance(cube);
                if forward_first && spec.goal.x - cube.x < 0.002 && dy.abs() > 0.004 {
                    // Level with the goal's x: now the sideways correction.
                    self.go(Phase::Approach);
                } else if spec.goal.x - cube.x < 0.002 || dist < 0.002 {
                    self.go(Phase::Settle);
                } else if (!forward_first && dy.abs() > 0.008) || (hand.y - cube.y).abs() > 0.01 {
                    self.go(Phase::Approach);
                } else {
                    goal_point = Some(Vec2::new(cube.x - half - spec.push_face + 0.008, cube.y));
                }
            }
            Phase::Settle => {
                if self.in_phase >= SETTLE_STEPS {
                    let dist = spec.goal.distance(cube);
                    self.go(if dist < 0.006 { Phase::Done } else { Phase::Approach });
                }
            }
            _ => self.go(Phase::Done),
        }
        if let Some(p) = goal_point {
            k[0] = key_toward(t.x, p.x, inc[0]);
            k[1] = key_toward(t.y, p.y, inc[1]);
        }
        // Keep the hand square to the table axes.
        k[3] = key_toward(v.target[3], 0.0, inc[3]);
        k
    }

    fn pick_keys(&mut self, spec: &ScriptSpec, v: &ScriptView) -> [i8; N_DOF] {
        let mut k = [0i8; N_DOF];
        let inc = spec.increment;
        let z_grasp = spec.lower[2];
        let (tx, tz, ta) = (v.target[0], v.target[2], v.target[4]);
        let settled = |d: usize| (v.dof[d] - v.target[d]).abs() < 0.003;
        match self.phase {
            Phase::AlignX => {
                k[0] = key_toward(tx, v.cube.x, inc[0]);
                if k[0] == 0 && settled(0) {
                    self.go(Phase::Descend);
                }
            }
            Phase::Descend => {
                k[0] = key_toward(tx, v.cube.x, inc[0]);
                k[2] = key_toward(tz, z_grasp, inc[2]);
                if k[2] == 0 && settled(2) {
                    self.go(Phase::Close);
                }
            }
            Phase::Close => {
                k[4] = key_toward(ta, CLOSE_ALPHA, inc[4]);
                if k[4] == 0 && self.in_phase > 3 {
                    self.go(Phase::Lift);
                }
            }
            Phase::Lift => {
                k[2] = key_toward(tz, z_grasp + LIFT, inc[2]);
                if k[2] == 0 {
                    self.go(Phase::Carry);
                }
            }
            Phase::Carry => {
                // Move the hand by the cube's remaining offset to the goal.
                k[0] = key_toward(v.cube.x, spec.goal.x, inc[0]);
                if k[0] == 0 {
                    self.go(Phase::Lower);
                }
            }
            Phase::Lower => {
                k[0] = key_toward(v.cube.x, spec.goal.x, inc[0]);
                k[2] = key_toward(tz, z_grasp + 0.002, inc[2]);
                if k[2] == 0 && settled(2) {
                    self.go(Phase::Open);
                }
            }
            Phase::Open => {
                k[4] = key_toward(ta, 0.0, inc[4]);
                if k[4] == 0 && v.dof[4] < 0.05 {
                    self.go(Phase::Retreat);
                }
            }
            Phase::Retreat => {
                k[2] = key_toward(tz, z_grasp + 0.03, inc[2]);
                if k[2] == 0 {
                    self.go(Phase::Settle);
                }
            }
            Phase::Settle => {
                if self.in_phase >= SETTLE_STEPS {
                    self.go(Phase::Done);
                }
            }
            _ => self.go(Phase::Done),
        }
        k
    }
}
