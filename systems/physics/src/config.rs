//! Typed physics configuration, deserialized from a scene file's `[table]`, `[cube]`, `[hand]`
//! and `[sim]` tables. SI units, z up. Validation of ranges lives in [`PhysicsConfig::validate`],
//! which reports the offending key so the scene loader can point at its line.

use serde::Deserialize;
use vt_core::{Dof, N_DOF};

/// The table the cube rests on: a fixed box whose top face is the plane z = 0.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// Full extents of the table top along x and y, metres. Default scenes: 0.8 × 0.8, larger
    /// than every workspace so the cube cannot fall off in normal use.
    pub size: [f32; 2],
    /// Thickness of the table top, metres (it extends from z = −thickness to z = 0).
    pub thickness: f32,
    /// Coulomb friction coefficient of the table surface (rapier averages it with the other
    /// body's coefficient).
    pub friction: f32,
    /// Albedo (gray level 0–1) the camera renders the table with.
    pub albedo: f32,
}

/// The manipulated cube.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CubeConfig {
    /// Edge length, metres. Default 0.05 (the paper's cube, Fig. 2, is about hand-sized).
    pub size: f32,
    /// Mass, kilograms. Default 0.1 (a 5 cm cube of wood-like density, 800 kg/m³).
    pub mass: f32,
    /// Coulomb friction coefficient.
    pub friction: f32,
    /// Initial position of the cube's centre on the table, `[x, y]` in metres (z is set so the
    /// cube rests on the table).
    pub position: [f32; 2],
    /// Initial yaw of the cube about z, radians.
    pub yaw: f32,
    /// Albedo (gray level 0–1) the camera renders the cube with.
    pub albedo: f32,
}

/// The 5-DOF hand (paper §IV, Figs. 2–3): a palm driven in x, y, z and yaw θ, and two
/// three-link fingers ("thumb" at −x, "index" at +x in the palm frame) whose six joints all
/// follow the one bend angle α (the thumb mirrored).
///
/// Every array is in DOF order `[x, y, z, theta, alpha]`, metres and radians.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HandConfig {
    /// Initial DOF values (and initial PD targets).
    pub initial: [f32; N_DOF],
    /// Lower limits of the PD targets.
    pub lower: [f32; N_DOF],
    /// Upper limits of the PD targets.
    pub upper: [f32; N_DOF],
    /// PD stiffness, 1/s² (rapier's acceleration-based motors: mass-independent; the hand is
    /// gravity-compensated). For α it applies to each of the six finger joints. Defaults 2000
    /// (x, y, z: a held 0.1 kg cube sags the hand about 2.5 mm) and 5000 (θ, α: the yaw and
    /// finger joints see the largest effective inertia). Force-based finger motors were tried
    /// and left a persistent bend error at dt = 1/60 s.
    pub stiffness: [f32; N_DOF],
    /// PD damping, 1/s. The defaults are close to critical damping (c ≈ 2√k) so a step
    /// reaches its target in well under a second without overshoot.
    pub damping: [f32; N_DOF],
    /// Command increment: how far one key press (one control step) moves a DOF's target,
    /// metres or radians. This is the unit of the action Δx.
    pub increment: [f32; N_DOF],
    /// Which DOFs the task uses (pushing: x, y, theta; pick-and-place: x, z, alpha).
    /// Inactive DOFs keep their initial targets.
    pub active: Vec<Dof>,
    /// Hand geometry; defaults fit a 5 cm cube.
    #[serde(default)]
    pub geometry: HandGeometry,
    /// How the hand is simulated: `multibody` (the default) or `kinematic` (README, "Choices").
    #[serde(default)]
    pub model: HandModel,
    /// Contact limits of the kinematic hand (ignored by the multibody hand).
    #[serde(default)]
    pub kinematic: KinematicConfig,
}

/// `[hand] model`: how the hand is simulated.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum HandModel {
    /// One rapier multibody (reduced coordinates) with position motors on every joint: the cube
    /// acts back on the hand (a held cube sags it, pushing is compliant), and the grip force
    /// comes from the α gains.
    Multibody,
    /// Position-based kinematic palm and links whose poses follow the PD response of each DOF,
    /// integrated outside rapier (`kinematic.rs`), with finger closure stopping at contact. The
    /// physics stage is 6–14× cheaper (README); the cube does not act back on the hand. The
    /// default since 2026-12-22 (both bundled scenes use it, and it is the one that meets issue
    /// 16's throughput targets and passes every test: README, "Choices").
    #[default]
    Kinematic,
}

impl HandModel {
    /// Name as written in scene files.
    pub fn name(self) -> &'static str {
        match self {
            HandModel::Multibody => "multibody",
            HandModel::Kinematic => "kinematic",
        }
    }

    /// Parses [`HandModel::name`].
    pub fn parse(s: &str) -> Option<HandModel> {
        [HandModel::Multibody, HandModel::Kinematic].into_iter().find(|m| m.name() == s)
    }
}

/// `[hand.kinematic]`: the contact limits that stand in for forces a kinematic hand cannot feel.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicConfig {
    /// Finger–cube penetration at which a finger stops closing, metres; the grip force is
    /// rapier's response to it. Default 0.001 (1 mm): with the replica's 0.2 mm (MEASURED.md),
    /// and with 0.5 mm, the scripted grasp failed from every yawed start of the pick-and-place
    /// 5 × 5 grid (yaw ±0.05, ±0.1 rad: the fingers stop on the cube's vertical edges before
    /// they have turned it face-on, and it slips out); 1 mm and 2 mm succeed from all 25.
    pub grip_depth: f32,
    /// How far the hand may press the cube into the table at most, metres. Default 0.0003: the
    /// cube's own resting penetration is about 0.1 mm (rapier's allowed error at a 10 cm length
    /// unit), so this leaves 0.2 mm for the hand.
    pub press_depth: f32,
}

impl Default for KinematicConfig {
    fn default() -> Self {
        Self { grip_depth: 0.001, press_depth: 0.0003 }
    }
}

/// Sizes of the hand's boxes. Defaults: palm 9 × 4 × 2 cm, finger links 1.8 cm long,
/// 1.2 × 2.4 cm in section, spaced so the open hand clears a 5 cm cube by 8 mm each side.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct HandGeometry {
    /// Palm half extents, metres.
    pub palm_half_extents: [f32; 3],
    /// Length of one finger link, metres.
    pub link_length: f32,
    /// Finger link half thickness along the palm's x (the squeezing direction), metres.
    pub link_half_thickness: f32,
    /// Finger link half width along the palm's y, metres.
    pub link_half_width: f32,
    /// Density of the palm and links, kg/m³ (the hand is gravity-compensated; density sets
    /// the inertia the PD controllers move).
    pub density: f32,
    /// Friction coefficient of the hand.
    pub friction: f32,
    /// Albedo (gray level 0–1) of the hand.
    pub albedo: f32,
}

impl Default for HandGeometry {
    fn default() -> Self {
        Self {
            palm_half_extents: [0.045, 0.02, 0.01],
            link_length: 0.018,
            link_half_thickness: 0.006,
            link_half_width: 0.012,
            density: 2000.0,
            friction: 1.0,
            albedo: 0.25,
        }
    }
}

/// Simulation timing.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// Physics time step, seconds. Default 1/60 s: the grasp, push, rest and PD tests pass at
    /// it, and it is what lets physics + render exceed 6,000 control steps/s on 2 cores
    /// (1/120 s × 4 substeps gave about 5,000; see README, "Choices").
    pub dt: f32,
    /// Physics steps per control step. Default 2, so one control step (one recorded image and
    /// one action Δx) is 1/30 s.
    pub substeps: u32,
    /// Gravitational acceleration, m/s², acting along −z.
    pub gravity: f32,
    /// Rapier solver iterations per physics step.
    pub solver_iterations: u32,
}

/// Everything the physics plugin needs from a scene file.
#[derive(Debug, Clone, PartialEq)]
pub struct PhysicsConfig {
    /// The table.
    pub table: TableConfig,
    /// The cube.
    pub cube: CubeConfig,
    /// The hand.
    pub hand: HandConfig,
    /// The time step.
    pub sim: SimConfig,
}

/// A range violation found by [`PhysicsConfig::validate`]: the dotted key and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    /// Dotted key, e.g. `cube.mass`.
    pub key: String,
    /// What is wrong with its value.
    pub message: String,
}

fn check(ok: bool, key: &str, message: impl Into<String>) -> Result<(), ConfigError> {
    if ok { Ok(()) } else { Err(ConfigError { key: key.to_string(), message: message.into() }) }
}

fn positive(v: f32, key: &str) -> Result<(), ConfigError> {
    check(v.is_finite() && v > 0.0, key, format!("must be a positive number, got {v}"))
}

fn unit(v: f32, key: &str) -> Result<(), ConfigError> {
    check(v.is_finite() && (0.0..=1.0).contains(&v), key, format!("must be in [0, 1], got {v}"))
}

impl PhysicsConfig {
    /// Checks every range the simulation relies on.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = &self.table;
        positive(t.size[0], "table.size")?;
        positive(t.size[1], "table.size")?;
        positive(t.thickness, "table.thickness")?;
        check(t.friction >= 0.0 && t.friction.is_finite(), "table.friction", "must be ≥ 0")?;
        unit(t.albedo, "table.albedo")?;
        let c = &self.cube;
        positive(c.size, "cube.size")?;
        positive(c.mass, "cube.mass")?;
        check(c.friction >= 0.0 && c.friction.is_finite(), "cube.friction", "must be ≥ 0")?;
        check(c.position.iter().all(|v| v.is_finite()), "cube.position", "must be finite")?;
        check(c.position[0].abs() < t.size[0] / 2.0 && c.position[1].abs() < t.size[1] / 2.0, "cube.position", "must lie on the table")?;
        check(c.yaw.is_finite(), "cube.yaw", "must be finite")?;
        unit(c.albedo, "cube.albedo")?;
        let h = &self.hand;
        for i in 0..N_DOF {
            let name = Dof::ALL[i].name();
            check(h.initial[i].is_finite(), "hand.initial", format!("{name} must be finite"))?;
            check(
                h.lower[i].is_finite() && h.upper[i].is_finite() && h.lower[i] <= h.upper[i],
                "hand.lower",
                format!("{name}: lower must be ≤ upper"),
            )?;
            check(
                (h.lower[i]..=h.upper[i]).contains(&h.initial[i]),
                "hand.initial",
                format!("{name} = {} is outside [{}, {}]", h.initial[i], h.lower[i], h.upper[i]),
            )?;
            positive(h.stiffness[i], "hand.stiffness")?;
            check(h.damping[i].is_finite() && h.damping[i] >= 0.0, "hand.damping", "must be ≥ 0")?;
            check(h.increment[i].is_finite() && h.increment[i] >= 0.0, "hand.increment", "must be ≥ 0")?;
        }
        check(!h.active.is_empty(), "hand.active", "at least one DOF must be active")?;
        for (i, d) in h.active.iter().enumerate() {
            check(!h.active[..i].contains(d), "hand.active", format!("{} is listed twice", d.name()))?;
        }
        let g = &h.geometry;
        for v in g.palm_half_extents {
            positive(v, "hand.geometry.palm_half_extents")?;
        }
        positive(g.link_length, "hand.geometry.link_length")?;
        positive(g.link_half_thickness, "hand.geometry.link_half_thickness")?;
        positive(g.link_half_width, "hand.geometry.link_half_width")?;
        positive(g.density, "hand.geometry.density")?;
        unit(g.albedo, "hand.geometry.albedo")?;
        let k = &h.kinematic;
        positive(k.grip_depth, "hand.kinematic.grip_depth")?;
        check(k.grip_depth <= 0.005, "hand.kinematic.grip_depth", format!("must be at most 0.005 m, got {}", k.grip_depth))?;
        positive(k.press_depth, "hand.kinematic.press_depth")?;
        check(k.press_depth <= 0.005, "hand.kinematic.press_depth", format!("must be at most 0.005 m, got {}", k.press_depth))?;
        let s = &self.sim;
        positive(s.dt, "sim.dt")?;
        check(s.dt <= 0.05, "sim.dt", "must be at most 0.05 s")?;
        check((1..=64).contains(&s.substeps), "sim.substeps", "must be in 1..=64")?;
        check(s.gravity.is_finite() && s.gravity >= 0.0, "sim.gravity", "must be ≥ 0")?;
        check((1..=64).contains(&s.solver_iterations), "sim.solver_iterations", "must be in 1..=64")?;
        Ok(())
    }

    /// Seconds of simulated time per control step.
    pub fn control_dt(&self) -> f32 {
        self.sim.dt * self.sim.substeps as f32
    }

    /// Mask of active DOFs in storage order.
    pub fn active_mask(&self) -> [bool; N_DOF] {
        let mut m = [false; N_DOF];
        for d in &self.hand.active {
            m[d.index()] = true;
        }
        m
    }
}
