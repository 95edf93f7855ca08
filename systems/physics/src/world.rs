//! The physics kernel: one rapier world per episode, built from a [`PhysicsConfig`], driven by
//! PD targets and stepped by plain functions (no ECS), so it can be tested and benchmarked alone.
//! Owns the world's layout (table, cube, hand bodies), both hand models' construction, and the
//! read-outs every other module uses (DOFs, poses, faults, [`Penetrations`]).
//!
//! The hand model is chosen per scene (`[hand] model`, [`HandModel`]):
//! - **multibody** (the default): one rapier multibody (reduced coordinates): a fixed mount, the
//!   palm on a generic joint with free LinX, LinY, LinZ and AngZ (x, y, z, θ), and two chains of
//!   three revolute links. Multibody joints were chosen over impulse joints because, with the
//!   gains tried, only the multibody fingers held the cube against gravity (impulse-joint finger
//!   motors on light links lose to the contact impulses). Every DOF is a position motor (PD),
//!   acceleration-based, and the hand is gravity-compensated (gravity scale 0), so a free hand
//!   holds its targets exactly. A closed hand squeezes the cube because the finger motors keep
//!   pushing toward a bend the cube blocks. rapier rebuilds and LU-factors the dense multibody
//!   mass matrix in each of its solver substeps: most of the physics cost (issue 16).
//! - **kinematic**: the same seven boxes as position-based kinematic bodies whose poses
//!   [`crate::kinematic`] integrates from each DOF's PD response before every rapier step, with
//!   finger closure stopping at contact; rapier then only simulates the cube (the physics stage
//!   6–14× cheaper at batch 64 in `viewteach bench --hand`, README). The cube never sleeps with
//!   this hand.

use glam::{Quat, Vec3};
use rapier3d::prelude::*;
use vt_core::{BoxShape, Dof, N_DOF, Pose, SceneShapes};

use crate::config::{HandModel, PhysicsConfig};
use crate::kinematic::{HAND_BOXES, KinematicHand, KinematicParams};

/// Number of boxes an episode renders: table, cube, palm, six finger links.
pub const SHAPES_PER_EPISODE: usize = 9;
/// Pose-row index of the cube.
pub const CUBE_SHAPE: usize = 1;
/// Pose-row index of the palm.
pub const PALM_SHAPE: usize = 2;

pub use vt_core::CubeStart;

/// Rapier handles of the hand's bodies (both hand models).
#[derive(Debug, Clone, Copy)]
pub struct HandHandles {
    /// The palm body.
    pub palm: RigidBodyHandle,
    /// Finger link bodies: thumb 0..3 (proximal to distal), index 3..6.
    pub links: [RigidBodyHandle; 6],
}

/// What moves the hand: rapier's multibody joints, or our own integration of a kinematic hand.
#[derive(Debug, Clone, Copy)]
pub enum HandDrive {
    /// `[hand] model = "multibody"`: the joints whose motors hold the PD targets.
    Multibody {
        /// Joint of the palm to its fixed mount (x, y, z, θ).
        palm_joint: MultibodyJointHandle,
        /// Finger joints in the order of [`HandHandles::links`].
        finger_joints: [MultibodyJointHandle; 6],
    },
    /// `[hand] model = "kinematic"`: the hand's DOF state, advanced before every rapier step.
    Kinematic(KinematicHand),
}

/// One episode's physics: the rapier world and the handles into it.
pub struct EpisodeWorld {
    /// The rapier world (bodies, colliders, joints, broad and narrow phase, solver scratch).
    pub world: PhysicsWorld,
    /// The hand's bodies.
    pub hand: HandHandles,
    /// How the hand is driven.
    pub drive: HandDrive,
    /// The cube body.
    pub cube: RigidBodyHandle,
    /// The table body.
    pub table: RigidBodyHandle,
    /// The hand's initial DOF values: the palm joint's coordinates are relative to these.
    pub dof0: [f32; N_DOF],
}

/// Sign of the bend of finger link `i` (thumb mirrored).
fn finger_sign(i: usize) -> f32 {
    if i < 3 { -1.0 } else { 1.0 }
}

/// The render boxes of a scene, in pose-row order (table, cube, palm, thumb ×3, index ×3).
/// The table comes first: it is the one fixed body, so `fixed` is 1 and the camera renders it once.
pub fn scene_shapes(cfg: &PhysicsConfig) -> SceneShapes {
    let g = &cfg.hand.geometry;
    let link = BoxShape { half_extents: Vec3::new(g.link_half_thickness, g.link_half_width, g.link_length / 2.0), albedo: g.albedo };
    let mut v = vec![
        BoxShape {
            half_extents: Vec3::new(cfg.table.size[0] / 2.0, cfg.table.size[1] / 2.0, cfg.table.thickness / 2.0),
            albedo: cfg.table.albedo,
        },
        BoxShape { half_extents: Vec3::splat(cfg.cube.size / 2.0), albedo: cfg.cube.albedo },
        BoxShape { half_extents: Vec3::from(g.palm_half_extents), albedo: g.albedo },
    ];
    v.extend(std::iter::repeat_n(link, 6));
    SceneShapes { shapes: v, fixed: 1 }
}

/// Builds one episode's world with the cube at `cube` and the hand at `hand0` (DOF order).
pub fn build_episode_world(cfg: &PhysicsConfig, cube: CubeStart, hand0: [f32; N_DOF]) -> EpisodeWorld {
    let mut w = PhysicsWorld::default();
    w.gravity = Vec3::new(0.0, 0.0, -cfg.sim.gravity);
    w.integration_parameters.dt = cfg.sim.dt;
    w.integration_parameters.num_solver_iterations = cfg.sim.solver_iterations as usize;
    // Objects are centimetre-sized: scale rapier's tolerances (allowed penetration, prediction
    // distance) to a 10 cm length unit instead of the default 1 m.
    w.integration_parameters.length_unit = 0.1;

    // Table: a fixed box whose top face is z = 0.
    let t = &cfg.table;
    let table = w.bodies.insert(RigidBodyBuilder::fixed().translation(Vec3::new(0.0, 0.0, -t.thickness / 2.0)));
    let table_col = ColliderBuilder::cuboid(t.size[0] / 2.0, t.size[1] / 2.0, t.thickness / 2.0).friction(t.friction);
    w.colliders.insert_with_parent(table_col, table, &mut w.bodies);

    // Cube, resting on the table.
    let c = &cfg.cube;
    let h = c.size / 2.0;
    // With the kinematic hand the cube never sleeps: a sleeping cube woken by a kinematic contact
    // fell one step through its table contact (1.7 mm, one step of gravity), measured.
    let cube_body = RigidBodyBuilder::dynamic()
        .translation(Vec3::new(cube.x, cube.y, h))
        .rotation(Vec3::new(0.0, 0.0, cube.yaw))
        .can_sleep(cfg.hand.model != HandModel::Kinematic);
    let cube_h = w.bodies.insert(cube_body);
    let cube_col = ColliderBuilder::cuboid(h, h, h).mass(c.mass).friction(c.friction);
    w.colliders.insert_with_parent(cube_col, cube_h, &mut w.bodies);

    let mut ep = match cfg.hand.model {
        HandModel::Multibody => build_multibody_hand(w, cfg, hand0),
        HandModel::Kinematic => build_kinematic_hand(w, cfg, hand0),
    };
    ep.cube = cube_h;
    ep.table = table;
    ep
}

/// Adds the kinematic hand (palm and six links as position-based kinematic bodies at the poses
/// of `hand0`) to `w`; the cube and table handles are filled in by the caller.
fn build_kinematic_hand(mut w: PhysicsWorld, cfg: &PhysicsConfig, hand0: [f32; N_DOF]) -> EpisodeWorld {
    let g = &cfg.hand.geometry;
    let kh = KinematicHand::new(KinematicParams::new(cfg), hand0);
    let mut poses = [Pose::IDENTITY; HAND_BOXES];
    kh.poses(&mut poses);
    let mut body = |pose: &Pose, half: Vec3| {
        let rb = RigidBodyBuilder::kinematic_position_based().pose(rapier3d::glamx::Pose3::from_parts(pose.translation, pose.rotation));
        let h = w.bodies.insert(rb);
        w.colliders.insert_with_parent(ColliderBuilder::cuboid(half.x, half.y, half.z).friction(g.friction), h, &mut w.bodies);
        h
    };
    let palm = body(&poses[0], Vec3::from(g.palm_half_extents));
    let link_half = Vec3::new(g.link_half_thickness, g.link_half_width, g.link_length / 2.0);
    let links: [RigidBodyHandle; 6] = std::array::from_fn(|i| body(&poses[1 + i], link_half));
    let dummy = RigidBodyHandle::invalid();
    EpisodeWorld { world: w, hand: HandHandles { palm, links }, drive: HandDrive::Kinematic(kh), cube: dummy, table: dummy, dof0: hand0 }
}

/// Adds the multibody hand at `hand0` to `w`; the cube and table handles are filled in by the
/// caller.
fn build_multibody_hand(mut w: PhysicsWorld, cfg: &PhysicsConfig, hand0: [f32; N_DOF]) -> EpisodeWorld {
    // Hand: fixed mount at the initial palm position (identity rotation).
    let hc = &cfg.hand;
    let g = &hc.geometry;
    let p0 = Vec3::new(hand0[0], hand0[1], hand0[2]);
    let mount = w.bodies.insert(RigidBodyBuilder::fixed().translation(p0));
    let palm_rb = RigidBodyBuilder::dynamic().translation(p0).rotation(Vec3::new(0.0, 0.0, hand0[3])).gravity_scale(0.0).can_sleep(false);
    let palm = w.bodies.insert(palm_rb);
    let [px, py, pz] = g.palm_half_extents;
    let palm_col = ColliderBuilder::cuboid(px, py, pz).density(g.density).friction(g.friction);
    w.colliders.insert_with_parent(palm_col, palm, &mut w.bodies);

    let mut palm_joint = GenericJointBuilder::new(JointAxesMask::ANG_X | JointAxesMask::ANG_Y)
        // Child frame rotated by −θ0 so that the palm's yaw is θ0 + q_θ.
        .local_frame2(rapier3d::glamx::Pose3::from_rotation(Quat::from_rotation_z(-hand0[3])))
        .build();
    for (axis, d) in [(JointAxis::LinX, 0), (JointAxis::LinY, 1), (JointAxis::LinZ, 2), (JointAxis::AngZ, 3)] {
        palm_joint.set_motor_model(axis, MotorModel::AccelerationBased);
        palm_joint.set_motor_position(axis, 0.0, hc.stiffness[d], hc.damping[d]);
    }
    let palm_joint = w.multibody_joints.insert(mount, palm, palm_joint, true).expect("palm joint");

    // Fingers: thumb at −x, index at +x, hanging down from the palm's bottom face.
    let half_len = g.link_length / 2.0;
    let mut links = [palm; 6];
    let mut finger_joints = [palm_joint; 6];
    let rot0 = Quat::from_rotation_z(hand0[3]);
    for finger in 0..2 {
        let side = if finger == 0 { -1.0 } else { 1.0 };
        let mut parent = palm;
        let mut anchor1 = Vec3::new(side * (px - g.link_half_thickness), 0.0, -pz);
        for j in 0..3 {
            let i = finger * 3 + j;
            let local = Vec3::new(side * (px - g.link_half_thickness), 0.0, -pz - half_len - j as f32 * g.link_length);
            let rb = RigidBodyBuilder::dynamic()
                .translation(p0 + rot0 * local)
                .rotation(Vec3::new(0.0, 0.0, hand0[3]))
                .gravity_scale(0.0)
                .can_sleep(false);
            let body = w.bodies.insert(rb);
            let col = ColliderBuilder::cuboid(g.link_half_thickness, g.link_half_width, half_len).density(g.density).friction(g.friction);
            w.colliders.insert_with_parent(col, body, &mut w.bodies);
            let target = finger_sign(i) * hand0[4];
            let joint = RevoluteJointBuilder::new(Vec3::Y)
                .local_anchor1(anchor1)
                .local_anchor2(Vec3::new(0.0, 0.0, half_len))
                .motor_model(MotorModel::AccelerationBased)
                .motor_position(target, hc.stiffness[4], hc.damping[4])
                .contacts_enabled(false);
            let jh = w.multibody_joints.insert(parent, body, joint, true).expect("finger joint");
            links[i] = body;
            finger_joints[i] = jh;
            parent = body;
            anchor1 = Vec3::new(0.0, 0.0, -half_len);
        }
    }
    let dummy = RigidBodyHandle::invalid();
    let mut ep = EpisodeWorld {
        world: w,
        hand: HandHandles { palm, links },
        drive: HandDrive::Multibody { palm_joint, finger_joints },
        cube: dummy,
        table: dummy,
        dof0: hand0,
    };
    // Start with the fingers already at their initial bend.
    set_initial_bend(&mut ep, palm_joint, hand0[4]);
    ep
}

/// Puts the finger joints at bend `alpha` instantly (used once, at construction).
fn set_initial_bend(ep: &mut EpisodeWorld, palm_joint: MultibodyJointHandle, alpha: f32) {
    if alpha == 0.0 {
        return;
    }
    let Some((mb, _)) = ep.world.multibody_joints.get_mut(palm_joint) else {
        return;
    };
    let mut disp = [0.0f32; 16];
    let n = mb.ndofs().min(disp.len());
    for l in 0..mb.num_links() {
        let Some(link) = mb.link(l) else { continue };
        if let Some(i) = ep.hand.links.iter().position(|h| *h == link.rigid_body_handle()) {
            if link.assembly_id() < n {
                disp[link.assembly_id()] = finger_sign(i) * alpha;
            }
        }
    }
    mb.apply_displacements(&disp[..n]);
    mb.forward_kinematics(&ep.world.bodies, true);
    mb.update_rigid_bodies(&mut ep.world.bodies, false);
}

/// Writes the PD targets of all five DOFs into the hand's motors.
pub fn set_hand_targets(ep: &mut EpisodeWorld, cfg: &PhysicsConfig, target: &[f32; N_DOF]) {
    let (palm_joint, finger_joints) = match &mut ep.drive {
        HandDrive::Multibody { palm_joint, finger_joints } => (*palm_joint, *finger_joints),
        HandDrive::Kinematic(kh) => {
            kh.target = *target;
            return;
        }
    };
    let hc = &cfg.hand;
    if let Some((mb, link_id)) = ep.world.multibody_joints.get_mut(palm_joint) {
        if let Some(link) = mb.link_mut(link_id) {
            let d = &mut link.joint.data;
            for (axis, i) in [(JointAxis::LinX, 0), (JointAxis::LinY, 1), (JointAxis::LinZ, 2), (JointAxis::AngZ, 3)] {
                d.set_motor_position(axis, target[i] - ep.dof0[i], hc.stiffness[i], hc.damping[i]);
            }
        }
    }
    for i in 0..6 {
        if let Some((mb, link_id)) = ep.world.multibody_joints.get_mut(finger_joints[i]) {
            if let Some(link) = mb.link_mut(link_id) {
                link.joint.data.set_motor_position(JointAxis::AngX, finger_sign(i) * target[4], hc.stiffness[4], hc.damping[4]);
            }
        }
    }
}

thread_local! {
    static IN_RAPIER: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this thread is inside rapier's `PhysicsWorld::step` (for allocation accounting:
/// rapier3d 0.36 allocates inside its pipeline step, which this crate cannot change; the
/// counting-allocator test attributes those allocations to rapier and requires zero elsewhere).
pub fn in_rapier_step() -> bool {
    IN_RAPIER.with(|c| c.get())
}

/// Advances the world by `substeps` physics steps (one control step). A kinematic hand is
/// advanced first in each (against the cube's pose at the start of the step) and its bodies'
/// next poses handed to rapier, which moves them during the step.
pub fn step_episode(ep: &mut EpisodeWorld, substeps: u32) {
    for _ in 0..substeps {
        if let HandDrive::Kinematic(kh) = &mut ep.drive {
            let cube = pose_of_body(&ep.world.bodies, ep.cube);
            let mut poses = [Pose::IDENTITY; HAND_BOXES];
            kh.advance(&cube, &mut poses);
            // Counted as rapier's: `RigidBodySet`'s mutable access records each body in a list
            // that every step takes away (`mem::take`), so re-filling it allocates (2 per step).
            IN_RAPIER.with(|c| c.set(true));
            let handles = std::iter::once(ep.hand.palm).chain(ep.hand.links);
            for (h, p) in handles.zip(&poses) {
                ep.world.bodies[h].set_next_kinematic_position(rapier3d::glamx::Pose3::from_parts(p.translation, p.rotation));
            }
        }
        IN_RAPIER.with(|c| c.set(true));
        ep.world.step();
        IN_RAPIER.with(|c| c.set(false));
    }
}

/// The hand's measured DOF values `[x, y, z, θ, α]` (α: mean bend of the six finger joints).
pub fn read_hand_dofs(ep: &EpisodeWorld) -> [f32; N_DOF] {
    let (palm_joint, finger_joints) = match &ep.drive {
        HandDrive::Multibody { palm_joint, finger_joints } => (*palm_joint, *finger_joints),
        HandDrive::Kinematic(kh) => return kh.dofs(),
    };
    let mut out = ep.dof0;
    if let Some((mb, link_id)) = ep.world.multibody_joints.get(palm_joint) {
        if let Some(link) = mb.link(link_id) {
            let q = link.joint.coords();
            out[0] += q[0];
            out[1] += q[1];
            out[2] += q[2];
            out[3] += q[5];
        }
    }
    let mut bend = 0.0;
    for i in 0..6 {
        if let Some((mb, link_id)) = ep.world.multibody_joints.get(finger_joints[i]) {
            if let Some(link) = mb.link(link_id) {
                bend += finger_sign(i) * link.joint.coords()[3];
            }
        }
    }
    out[Dof::Alpha.index()] = bend / 6.0;
    out
}

fn pose_of_body(bodies: &RigidBodySet, h: RigidBodyHandle) -> Pose {
    let p = bodies[h].position();
    Pose { translation: p.translation, rotation: p.rotation }
}

fn pose_of(ep: &EpisodeWorld, h: RigidBodyHandle) -> Pose {
    pose_of_body(&ep.world.bodies, h)
}

/// The cube's pose.
pub fn cube_pose(ep: &EpisodeWorld) -> Pose {
    pose_of(ep, ep.cube)
}

/// Writes the world poses of the episode's [`SHAPES_PER_EPISODE`] boxes into `out`.
pub fn write_poses(ep: &EpisodeWorld, out: &mut [Pose]) {
    assert_eq!(out.len(), SHAPES_PER_EPISODE, "pose row length");
    out[0] = pose_of(ep, ep.table);
    out[CUBE_SHAPE] = pose_of(ep, ep.cube);
    out[PALM_SHAPE] = pose_of(ep, ep.hand.palm);
    for i in 0..6 {
        out[3 + i] = pose_of(ep, ep.hand.links[i]);
    }
}

/// Whether the episode's state has gone bad: a non-finite pose or velocity, a speed far beyond
/// anything the hand can cause, or the cube below the table top. Returns the reason.
pub fn physics_fault(ep: &EpisodeWorld) -> Option<&'static str> {
    let cube = &ep.world.bodies[ep.cube];
    let p = cube.position();
    if !p.translation.is_finite() || !p.rotation.is_finite() || !cube.linvel().is_finite() {
        return Some("non-finite cube state");
    }
    if cube.linvel().length() > 20.0 {
        return Some("cube velocity above 20 m/s");
    }
    if p.translation.z < -0.005 {
        return Some("cube below the table top");
    }
    let palm = &ep.world.bodies[ep.hand.palm];
    if !palm.position().translation.is_finite() || !palm.linvel().is_finite() {
        return Some("non-finite hand state");
    }
    None
}

/// Whether two boxes overlap (touching does not count): the separating-axis test over the 15
/// candidate axes of two oriented boxes. `h*` are half extents in the box's own frame.
pub fn boxes_overlap(ha: Vec3, pa: &Pose, hb: Vec3, pb: &Pose) -> bool {
    const EPS: f32 = 1e-5;
    let ax = [pa.rotation * Vec3::X, pa.rotation * Vec3::Y, pa.rotation * Vec3::Z];
    let bx = [pb.rotation * Vec3::X, pb.rotation * Vec3::Y, pb.rotation * Vec3::Z];
    let d = pb.translation - pa.translation;
    let radius = |axes: &[Vec3; 3], h: Vec3, n: Vec3| h.x * axes[0].dot(n).abs() + h.y * axes[1].dot(n).abs() + h.z * axes[2].dot(n).abs();
    let separated = |n: Vec3| {
        let len = n.length();
        if len < 1e-6 {
            return false; // parallel edges: covered by the face axes
        }
        let n = n / len;
        d.dot(n).abs() >= radius(&ax, ha, n) + radius(&bx, hb, n) - EPS
    };
    let edges = ax.iter().flat_map(|a| bx.iter().map(move |b| a.cross(*b)));
    !ax.into_iter().chain(bx).chain(edges).any(separated)
}

/// The hand box that a cube placed at `start` would overlap while the hand is at its initial
/// pose, if any: such a start is not a scene the demonstrator could set up — rapier pushes the
/// two apart on the first step (the finger ends up on the cube's edge). `rl --start` and
/// `play --cube` refuse these starts; `eval` counts them.
pub fn start_overlaps_hand(cfg: &PhysicsConfig, start: CubeStart) -> Option<&'static str> {
    const NAMES: [&str; SHAPES_PER_EPISODE] =
        ["table", "cube", "palm", "thumb link 1", "thumb link 2", "thumb link 3", "index link 1", "index link 2", "index link 3"];
    let ep = build_episode_world(cfg, start, cfg.hand.initial);
    let mut poses = [Pose::default(); SHAPES_PER_EPISODE];
    write_poses(&ep, &mut poses);
    let shapes = scene_shapes(cfg);
    let cube_h = shapes.shapes[CUBE_SHAPE].half_extents;
    (PALM_SHAPE..SHAPES_PER_EPISODE)
        .find(|&i| boxes_overlap(cube_h, &poses[CUBE_SHAPE], shapes.shapes[i].half_extents, &poses[i]))
        .map(|i| NAMES[i])
}

/// How deep an episode's boxes overlap, metres (0 when clear), from their poses: what the
/// kinematic hand's contact limits bound and the tests assert for both hand models.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Penetrations {
    /// Cube into the table.
    pub cube_table: f32,
    /// Cube into the table while a hand box touches the cube (what the hand pressed; a released
    /// cube's landing is not counted).
    pub cube_table_pressed: f32,
    /// Deepest hand box into the cube.
    pub hand_cube: f32,
    /// Deepest hand box into the table.
    pub hand_table: f32,
    /// Deepest thumb link into an index link.
    pub finger_finger: f32,
}

impl Penetrations {
    /// The element-wise maximum of two records.
    pub fn max(self, o: Penetrations) -> Penetrations {
        Penetrations {
            cube_table: self.cube_table.max(o.cube_table),
            cube_table_pressed: self.cube_table_pressed.max(o.cube_table_pressed),
            hand_cube: self.hand_cube.max(o.hand_cube),
            hand_table: self.hand_table.max(o.hand_table),
            finger_finger: self.finger_finger.max(o.finger_finger),
        }
    }
}

/// The [`Penetrations`] of `ep` (exact box–box depths, [`crate::kinematic::box_penetration`]).
pub fn penetrations(ep: &EpisodeWorld, cfg: &PhysicsConfig) -> Penetrations {
    use crate::kinematic::box_penetration;
    let mut p = [Pose::IDENTITY; SHAPES_PER_EPISODE];
    write_poses(ep, &mut p);
    let g = &cfg.hand.geometry;
    let t = &cfg.table;
    let table = Vec3::new(t.size[0] / 2.0, t.size[1] / 2.0, t.thickness / 2.0);
    let cube = Vec3::splat(cfg.cube.size / 2.0);
    let link = Vec3::new(g.link_half_thickness, g.link_half_width, g.link_length / 2.0);
    let half = |i: usize| if i == PALM_SHAPE { Vec3::from(g.palm_half_extents) } else { link };
    let hand = PALM_SHAPE..SHAPES_PER_EPISODE;
    let mut out = Penetrations { cube_table: box_penetration(cube, &p[CUBE_SHAPE], table, &p[0]).max(0.0), ..Default::default() };
    for i in hand {
        out.hand_cube = out.hand_cube.max(box_penetration(half(i), &p[i], cube, &p[CUBE_SHAPE]));
        out.hand_table = out.hand_table.max(box_penetration(half(i), &p[i], table, &p[0]));
    }
    if out.hand_cube > 0.0 {
        out.cube_table_pressed = out.cube_table;
    }
    for i in 3..6 {
        for j in 6..9 {
            out.finger_finger = out.finger_finger.max(box_penetration(link, &p[i], link, &p[j]));
        }
    }
    out
}
