//! The kinematic hand (`[hand] model = "kinematic"`): the palm and the six finger links are
//! rapier *position-based kinematic* bodies whose poses we integrate ourselves, one physics step
//! at a time, from the PD response of each DOF (paper §IV: "the degrees of freedom of the hand
//! are PD-controlled"). The DOFs are independent and the hand is gravity-compensated, so each
//! DOF is the linear system q̈ = k (q* − q) − c q̇ with the scene's stiffness k and damping c,
//! advanced exactly over a step by its 2 × 2 transition matrix ([`PdTransition`]).
//!
//! Owns: the hand's DOF state ([`KinematicHand`]), the static per-scene data it is advanced with
//! ([`KinematicParams`]), the hand's forward kinematics ([`hand_poses`]) and the contact limits
//! that replace the forces a kinematic body cannot feel. Must not touch: the cube (rapier moves
//! it; we only read its pose) or anything outside physics.
//!
//! What rapier does not do for a kinematic hand, and what we do instead (each a plain function
//! over caller-owned values, evaluated on the *candidate* pose before the body is moved, so the
//! limits hold exactly rather than one step late):
//! - **Closure stops at contact.** Each finger's bend follows its PD only while the finger's
//!   deepest link–cube penetration stays at or below `grip_depth` (default 1 mm); a move that
//!   would press deeper is cut back by bisection to that depth and the finger's rate is zeroed.
//!   The grip force is then rapier's contact response to that penetration (following α blindly
//!   squeezed the cube out: 2 cm penetration, `../shared/MEASURED.md`). This replaces the
//!   replica's "creep near contact": with the exact candidate-pose test no creeping is needed.
//! - **No finger passes through the other.** Each finger's links stay on their own side of the
//!   palm's mid-plane (x = 0 in the palm frame): the bend is clamped to [`KinematicParams::bend_max`],
//!   found once by bisection on the geometry. With equal bends this is exactly where the
//!   fingertips meet (≈ 0.33 rad for the default hand). Rapier gives kinematic–kinematic pairs no
//!   contacts, so nothing else would stop them.
//! - **No hand box passes through the table.** After every step's pose is chosen, the palm is
//!   raised by however far the lowest corner of any hand box is below the table top z = 0
//!   (rapier gives kinematic–fixed pairs no contacts either).
//! - **The cube is never pushed into the table.** While any hand box touches the cube at the
//!   candidate pose, the palm may descend at most the cube's clearance above the table plus
//!   `press_depth` (default 0.3 mm) in one step; a kinematic body would otherwise drive the cube
//!   through the table with unbounded force. Sideways and bending moves can wedge the cube down
//!   as well (a bent finger's slanted face on its top edge, found by the soak), which no
//!   candidate-pose test predicts: while the cube is pressed deeper than `press_depth`, a move
//!   that does not reduce the hand's depth in the cube is refused and the palm rises by that
//!   depth instead (one step late, so the bound is `press_depth` plus one step's wedging).
//!
//! Rejected: enabling rapier's `ActiveCollisionTypes` for kinematic–fixed and kinematic–kinematic
//! pairs and reading the contacts back (contacts come from the narrow phase at the start of a
//! step, one step behind the pose they would limit, and the solver cannot push a kinematic body
//! anyway); a kinematic palm with multibody fingers (could not lift the cube, MEASURED.md).
//!
//! What the hand loses against the multibody one: the cube does not act back on it (no sag under
//! load, stiff pushing), and the grip comes from penetration and contact softness instead of the
//! α gains.

use glam::{Quat, Vec3};
use vt_core::{N_DOF, Pose};

use crate::config::PhysicsConfig;

/// Number of hand boxes: palm, thumb links 1–3, index links 1–3.
pub const HAND_BOXES: usize = 7;

/// The exact one-step response of q̈ = k (q* − q) − c q̇ with q* held over the step (zero-order
/// hold): `[e', v'] = A [e, v]` with the error e = q − q*. Computed once per scene in f64.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdTransition {
    /// The state transition matrix exp(M h), M = [[0, 1], [−k, −c]], row-major.
    pub a: [[f32; 2]; 2],
}

impl PdTransition {
    /// The transition over `h` seconds for stiffness `k` (1/s²) and damping `c` (1/s): the
    /// matrix exponential by scaling and squaring of a 16-term Taylor series.
    pub fn new(k: f32, c: f32, h: f32) -> Self {
        let m = [[0.0, h as f64], [-(k as f64) * h as f64, -(c as f64) * h as f64]];
        let norm = m.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
        let mut s = 0;
        while norm / f64::powi(2.0, s) > 0.25 {
            s += 1;
        }
        let scale = f64::powi(2.0, s);
        let ms = [[m[0][0] / scale, m[0][1] / scale], [m[1][0] / scale, m[1][1] / scale]];
        let mul = |x: [[f64; 2]; 2], y: [[f64; 2]; 2]| {
            [
                [x[0][0] * y[0][0] + x[0][1] * y[1][0], x[0][0] * y[0][1] + x[0][1] * y[1][1]],
                [x[1][0] * y[0][0] + x[1][1] * y[1][0], x[1][0] * y[0][1] + x[1][1] * y[1][1]],
            ]
        };
        let mut e = [[1.0, 0.0], [0.0, 1.0]];
        let mut term = e;
        for n in 1..=16 {
            term = mul(term, ms);
            for (i, row) in term.iter_mut().enumerate() {
                for (j, t) in row.iter_mut().enumerate() {
                    *t /= n as f64;
                    e[i][j] += *t;
                }
            }
            // `term` now holds ms^n / n!.
        }
        for _ in 0..s {
            e = mul(e, e);
        }
        PdTransition { a: [[e[0][0] as f32, e[0][1] as f32], [e[1][0] as f32, e[1][1] as f32]] }
    }

    /// Advances `(q, v)` by one step toward `target`.
    #[inline]
    pub fn advance(&self, q: f32, v: f32, target: f32) -> (f32, f32) {
        let e = q - target;
        let a = &self.a;
        (target + a[0][0] * e + a[0][1] * v, a[1][0] * e + a[1][1] * v)
    }
}

/// The static data every kinematic hand of a scene is advanced with (read-only, `Copy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicParams {
    /// One PD transition per DOF `[x, y, z, θ, α]` over one physics step `sim.dt`.
    pub pd: [PdTransition; N_DOF],
    /// Largest bend of one finger (rad) at which its links stay on its side of the palm's
    /// mid-plane: the bend at which the fingertips of an empty hand meet.
    pub bend_max: f32,
    /// Lower limit of the bend (rad): the α target's lower limit.
    pub bend_min: f32,
    /// Palm half extents (m).
    pub palm_half: Vec3,
    /// Finger link half extents (m): thickness, width, half length.
    pub link_half: Vec3,
    /// Cube half edge (m).
    pub cube_half: f32,
    /// Finger–cube penetration at which a finger stops closing (m).
    pub grip_depth: f32,
    /// Cube–table penetration the hand may cause at most (m).
    pub press_depth: f32,
}

impl KinematicParams {
    /// The parameters of `cfg`'s hand.
    pub fn new(cfg: &PhysicsConfig) -> Self {
        let h = &cfg.hand;
        let g = &h.geometry;
        let mut p = KinematicParams {
            pd: std::array::from_fn(|i| PdTransition::new(h.stiffness[i], h.damping[i], cfg.sim.dt)),
            bend_max: 0.0,
            bend_min: h.lower[vt_core::Dof::Alpha.index()],
            palm_half: Vec3::from(g.palm_half_extents),
            link_half: Vec3::new(g.link_half_thickness, g.link_half_width, g.link_length / 2.0),
            cube_half: cfg.cube.size / 2.0,
            grip_depth: h.kinematic.grip_depth,
            press_depth: h.kinematic.press_depth,
        };
        p.bend_max = mid_plane_bend(&p);
        p
    }
}

/// The smallest bend in (0, π/2] at which the index finger's links (and by symmetry the
/// thumb's) reach x = 0 in the palm frame: scanned in 1 mrad steps for the first crossing, then
/// bisected (the innermost x is not monotone over large bends, the chain curls back).
fn mid_plane_bend(p: &KinematicParams) -> f32 {
    let inner_x = |bend: f32| {
        let mut links = [Pose::IDENTITY; 3];
        finger_poses(p, &Pose::IDENTITY, 1, bend, &mut links);
        links.iter().map(|l| l.translation.x - extent_along(l.rotation, p.link_half, Vec3::X)).fold(f32::MAX, f32::min)
    };
    let step = 0.001;
    let mut lo = 0.0f32;
    while inner_x(lo + step) >= 0.0 {
        lo += step;
        if lo + step > std::f32::consts::FRAC_PI_2 {
            return std::f32::consts::FRAC_PI_2;
        }
    }
    let mut hi = lo + step;
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if inner_x(mid) >= 0.0 { lo = mid } else { hi = mid }
    }
    lo
}

/// Half the extent of a box with half extents `half` and rotation `r` along the unit `axis`.
#[inline]
pub fn extent_along(r: Quat, half: Vec3, axis: Vec3) -> f32 {
    half.x * (r * Vec3::X).dot(axis).abs() + half.y * (r * Vec3::Y).dot(axis).abs() + half.z * (r * Vec3::Z).dot(axis).abs()
}

/// Penetration depth of two oriented boxes (m): the smallest overlap over the 15 separating-axis
/// candidates, positive when they overlap, ≤ 0 when they are apart (then only its sign means
/// anything). For boxes the
/// minimum translation that separates them lies along one of these axes, so a positive value is
/// the exact depth.
pub fn box_penetration(ha: Vec3, pa: &Pose, hb: Vec3, pb: &Pose) -> f32 {
    // Bounding spheres apart: clearly separated, and the 15 axes need not be tried (most calls;
    // the SAT was 12 % of the kinematic hand's physics in `perf`). The value is ≤ 0 like the
    // SAT's, not the SAT's own.
    let d = pb.translation - pa.translation;
    let reach = ha.length() + hb.length();
    if d.length_squared() > reach * reach {
        return reach - d.length();
    }
    let ax = [pa.rotation * Vec3::X, pa.rotation * Vec3::Y, pa.rotation * Vec3::Z];
    let bx = [pb.rotation * Vec3::X, pb.rotation * Vec3::Y, pb.rotation * Vec3::Z];
    let radius = |axes: &[Vec3; 3], h: Vec3, n: Vec3| h.x * axes[0].dot(n).abs() + h.y * axes[1].dot(n).abs() + h.z * axes[2].dot(n).abs();
    let mut depth = f32::MAX;
    let mut test = |n: Vec3| {
        let len = n.length();
        if len < 1e-6 {
            return; // parallel edges: covered by the face axes
        }
        let n = n / len;
        depth = depth.min(radius(&ax, ha, n) + radius(&bx, hb, n) - d.dot(n).abs());
    };
    for a in ax {
        test(a);
    }
    for b in bx {
        test(b);
    }
    for a in ax {
        for b in bx {
            test(a.cross(b));
        }
    }
    depth
}

/// One finger's link poses for bend `bend` (rad, closing positive), `finger` 0 = thumb (−x),
/// 1 = index (+x), relative to the palm pose `palm`. Joint j of a finger turns by the bend about
/// the palm's y (the thumb mirrored), so link j is turned by (j + 1) × bend (paper Fig. 3: one
/// angle α bends all three joints). Matches the multibody hand's revolute chain.
pub fn finger_poses(p: &KinematicParams, palm: &Pose, finger: usize, bend: f32, out: &mut [Pose; 3]) {
    let side = if finger == 0 { -1.0 } else { 1.0 };
    let mut anchor = Vec3::new(side * (p.palm_half.x - p.link_half.x), 0.0, -p.palm_half.z);
    for (j, o) in out.iter_mut().enumerate() {
        let r = Quat::from_rotation_y(side * bend * (j + 1) as f32);
        let down = r * Vec3::new(0.0, 0.0, -p.link_half.z);
        let centre = anchor + down;
        anchor = centre + down;
        *o = Pose { translation: palm.translation + palm.rotation * centre, rotation: palm.rotation * r };
    }
}

/// The palm pose of DOFs `(x, y, z, θ)`.
#[inline]
pub fn palm_pose(q: &[f32; 4]) -> Pose {
    Pose { translation: Vec3::new(q[0], q[1], q[2]), rotation: Quat::from_rotation_z(q[3]) }
}

/// All seven hand boxes' poses (palm, thumb 1–3, index 1–3) for palm DOFs `q` and finger bends.
pub fn hand_poses(p: &KinematicParams, q: &[f32; 4], bend: &[f32; 2], out: &mut [Pose; HAND_BOXES]) {
    let palm = palm_pose(q);
    out[0] = palm;
    let mut f = [Pose::IDENTITY; 3];
    for (k, b) in bend.iter().enumerate() {
        finger_poses(p, &palm, k, *b, &mut f);
        out[1 + 3 * k..4 + 3 * k].copy_from_slice(&f);
    }
}

/// The lowest z of any hand box.
pub fn hand_lowest_z(p: &KinematicParams, poses: &[Pose; HAND_BOXES]) -> f32 {
    poses
        .iter()
        .enumerate()
        .map(|(i, b)| b.translation.z - extent_along(b.rotation, if i == 0 { p.palm_half } else { p.link_half }, Vec3::Z))
        .fold(f32::MAX, f32::min)
}

/// Deepest penetration of one finger's links into the cube (m; ≤ 0 when clear).
fn finger_depth(p: &KinematicParams, palm: &Pose, finger: usize, bend: f32, cube: &Pose) -> f32 {
    let mut f = [Pose::IDENTITY; 3];
    finger_poses(p, palm, finger, bend, &mut f);
    f.iter().map(|l| box_penetration(p.link_half, l, Vec3::splat(p.cube_half), cube)).fold(f32::MIN, f32::max)
}

/// Deepest penetration of any hand box into the cube (m; ≤ 0 when clear).
pub fn hand_depth(p: &KinematicParams, poses: &[Pose; HAND_BOXES], cube: &Pose) -> f32 {
    poses
        .iter()
        .enumerate()
        .map(|(i, b)| box_penetration(if i == 0 { p.palm_half } else { p.link_half }, b, Vec3::splat(p.cube_half), cube))
        .fold(f32::MIN, f32::max)
}

/// One kinematic hand's state: DOF values, rates and PD targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KinematicHand {
    /// Palm DOFs `[x, y, z, θ]` (m, rad).
    pub palm: [f32; 4],
    /// Their rates (m/s, rad/s).
    pub palm_rate: [f32; 4],
    /// Bend of the thumb and of the index finger (rad); α is their mean.
    pub bend: [f32; 2],
    /// Their rates (rad/s).
    pub bend_rate: [f32; 2],
    /// PD targets `[x, y, z, θ, α]`.
    pub target: [f32; N_DOF],
    /// The scene's static data.
    pub params: KinematicParams,
}

impl KinematicHand {
    /// A hand at rest at DOFs `q0` (the bend clamped to what the fingers allow).
    pub fn new(params: KinematicParams, q0: [f32; N_DOF]) -> Self {
        let b = q0[4].clamp(params.bend_min, params.bend_max);
        KinematicHand { palm: [q0[0], q0[1], q0[2], q0[3]], palm_rate: [0.0; 4], bend: [b; 2], bend_rate: [0.0; 2], target: q0, params }
    }

    /// The measured DOFs `[x, y, z, θ, α]` (α: mean of the two finger bends).
    pub fn dofs(&self) -> [f32; N_DOF] {
        [self.palm[0], self.palm[1], self.palm[2], self.palm[3], 0.5 * (self.bend[0] + self.bend[1])]
    }

    /// The current poses of the seven hand boxes.
    pub fn poses(&self, out: &mut [Pose; HAND_BOXES]) {
        hand_poses(&self.params, &self.palm, &self.bend, out);
    }

    /// Advances the hand by one physics step against the cube at `cube` (its pose at the start of
    /// the step) and writes the new box poses into `out`: the PD response of each DOF, then the
    /// contact limits of the module docs (cube press, finger closure, finger mid-plane, table).
    pub fn advance(&mut self, cube: &Pose, out: &mut [Pose; HAND_BOXES]) {
        let p = self.params;
        // PD response of the palm DOFs (x, y, z, θ), each independent.
        let old = self.palm;
        let old_bend = self.bend;
        for i in 0..4 {
            (self.palm[i], self.palm_rate[i]) = p.pd[i].advance(self.palm[i], self.palm_rate[i], self.target[i]);
        }
        // The cube is never pushed into the table: once the hand touches the cube, the palm may
        // descend at most the cube's clearance above the table plus press_depth further. The
        // touching height is found by bisection between the last pose and the candidate.
        if self.palm[2] < old[2] {
            hand_poses(&p, &self.palm, &self.bend, out);
            if hand_depth(&p, out, cube) > 0.0 {
                let mut q = self.palm;
                let (mut free, mut touching) = (old[2], self.palm[2]);
                for _ in 0..16 {
                    q[2] = 0.5 * (free + touching);
                    hand_poses(&p, &q, &self.bend, out);
                    if hand_depth(&p, out, cube) > 0.0 { touching = q[2] } else { free = q[2] }
                }
                let clearance = cube.translation.z - extent_along(cube.rotation, Vec3::splat(p.cube_half), Vec3::Z);
                let floor = free.min(old[2]) - (clearance + p.press_depth).max(0.0);
                if self.palm[2] < floor {
                    self.palm[2] = floor;
                    self.palm_rate[2] = 0.0;
                }
            }
        }
        // Finger closure stops at contact, each finger on its own; neither crosses the mid-plane.
        let palm = palm_pose(&self.palm);
        for k in 0..2 {
            let (mut b, mut r) = p.pd[4].advance(self.bend[k], self.bend_rate[k], self.target[4]);
            if b > p.bend_max || b < p.bend_min {
                b = b.clamp(p.bend_min, p.bend_max);
                r = 0.0;
            }
            let limit = p.grip_depth.max(finger_depth(&p, &palm, k, self.bend[k], cube));
            if b != self.bend[k] && finger_depth(&p, &palm, k, b, cube) > limit {
                // Bisect between the last accepted bend (within the limit) and the candidate.
                let (mut ok, mut bad) = (self.bend[k], b);
                for _ in 0..12 {
                    let mid = 0.5 * (ok + bad);
                    if finger_depth(&p, &palm, k, mid, cube) > limit { bad = mid } else { ok = mid }
                }
                b = ok;
                r = 0.0;
            }
            self.bend[k] = b;
            self.bend_rate[k] = r;
        }
        // No hand box below the table top.
        hand_poses(&p, &self.palm, &self.bend, out);
        let low = hand_lowest_z(&p, out);
        if low < 0.0 {
            self.palm[2] -= low;
            self.palm_rate[2] = self.palm_rate[2].max(0.0);
            for b in out.iter_mut() {
                b.translation.z -= low;
            }
        }
        // Sideways and bending moves can wedge the cube down too (a bent finger's slanted face
        // on the cube's top edge): while the cube is pressed deeper than press_depth, a move
        // that would not reduce the hand's depth in the cube is refused and the hand stays put.
        let clearance = cube.translation.z - extent_along(cube.rotation, Vec3::splat(p.cube_half), Vec3::Z);
        if clearance < -p.press_depth {
            let depth = hand_depth(&p, out, cube);
            if depth > 0.0 {
                let mut before = [Pose::IDENTITY; HAND_BOXES];
                hand_poses(&p, &old, &old_bend, &mut before);
                if depth >= hand_depth(&p, &before, cube) {
                    // Stay, and rise by the depth: the solver cannot move a kinematic hand, so a
                    // hand that only stays keeps pushing the cube down through its slanted contact.
                    self.palm = old;
                    self.palm[2] += depth;
                    self.bend = old_bend;
                    self.palm_rate = [0.0; 4];
                    self.bend_rate = [0.0; 2];
                    hand_poses(&p, &self.palm, &self.bend, out);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pd_transition_matches_the_closed_form_of_a_critically_damped_dof() {
        // k = ω², c = 2ω: e(t) = (e0 + (v0 + ω e0) t) e^{−ωt}, v(t) = (v0 − ω (v0 + ω e0) t) e^{−ωt}.
        let (w, h) = (40.0f32, 1.0 / 60.0);
        let pd = PdTransition::new(w * w, 2.0 * w, h);
        let (mut q, mut v) = (0.1f32, 0.0f32);
        for n in 1..=30 {
            (q, v) = pd.advance(q, v, 0.0);
            let t = n as f64 * h as f64;
            let (w, e0) = (w as f64, 0.1f64);
            let e = (e0 + w * e0 * t) * (-w * t).exp();
            let ve = (-w * w * e0 * t) * (-w * t).exp();
            assert!((q as f64 - e).abs() < 1e-6 && (v as f64 - ve).abs() < 1e-5, "step {n}: {q} {v} vs {e} {ve}");
        }
    }

    #[test]
    fn box_penetration_is_the_overlap_along_the_best_axis() {
        let at = |x: f32, z: f32, yaw: f32| Pose { translation: Vec3::new(x, 0.0, z), rotation: Quat::from_rotation_z(yaw) };
        let h = Vec3::ONE;
        assert!((box_penetration(h, &at(0.0, 0.0, 0.0), h, &at(1.9, 0.0, 0.0)) - 0.1).abs() < 1e-6);
        assert!((box_penetration(h, &at(0.0, 0.0, 0.0), h, &at(1.5, 1.8, 0.0)) - 0.2).abs() < 1e-6);
        assert!(box_penetration(h, &at(0.0, 0.0, 0.0), h, &at(2.1, 0.0, 0.0)) < 0.0);
        // Turned 45°, the second box reaches 1 + √2 along x: at x = 2.3 it overlaps by 0.114.
        let d = box_penetration(h, &at(0.0, 0.0, 0.0), h, &at(2.3, 0.0, std::f32::consts::FRAC_PI_4));
        assert!((d - (std::f32::consts::SQRT_2 - 1.3)).abs() < 1e-5, "{d}");
    }
}
