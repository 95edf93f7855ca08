//! Demonstration files: safetensors with the recorded images, actions, hand DOFs, cube poses and
//! times, and a metadata header holding the scene (full text and hash), the active DOFs, the
//! time step, who made it and the format version. Written atomically; every way a file can be
//! wrong is a [`DemoError`] naming the file and the problem.
//!
//! | tensor | dtype | shape | meaning |
//! |---|---|---|---|
//! | `images` | u8 | [T, H, W] | camera image at record t (row-major, top row first) |
//! | `actions` | f32 | [T, A] | Δx_t of the A active DOFs, in the order of `active` (m, rad) |
//! | `dof` | f32 | [T, 5] | measured hand DOFs x, y, z, θ, α |
//! | `cube` | f32 | [T, 7] | cube position (m) and quaternion x, y, z, w |
//! | `time` | f32 | [T] | simulated time, s |

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use safetensors::tensor::Dtype;
use vt_core::{Dof, N_DOF};
use vt_physics::CubeStart;
use vt_teaching::DemoTrack;

use crate::scene::Scene;

/// Format name stored in the header.
pub const FORMAT: &str = "viewteach-demo";
/// Current format version.
pub const FORMAT_VERSION: u32 = 1;

/// Who made a demonstration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Maker {
    /// A person at the teaching window.
    Person,
    /// The scripted demonstrator.
    Script,
    /// The scripted demonstrator's keys pressed the way a person does (`viewteach demo --style
    /// human`), with its seed (metadata `made_by = "script-human"`, `human_seed`).
    ScriptHuman(u64),
}

impl Maker {
    /// The `made_by` metadata value.
    pub fn name(self) -> &'static str {
        match self {
            Maker::Person => "person",
            Maker::Script => "script",
            Maker::ScriptHuman(_) => "script-human",
        }
    }
}

/// One demonstration in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    /// Scene file text it was recorded with.
    pub scene_text: String,
    /// Scene name.
    pub scene_name: String,
    /// Active DOFs, in action-column order.
    pub active: Vec<Dof>,
    /// Seconds per control step.
    pub control_dt: f32,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Who made it.
    pub maker: Maker,
    /// The cube's start.
    pub cube_start: CubeStart,
    /// The hand's initial DOFs.
    pub hand_initial: [f32; N_DOF],
    /// `T × H × W` images.
    pub images: Vec<u8>,
    /// `T × A` actions.
    pub actions: Vec<f32>,
    /// `T × 5` DOFs.
    pub dof: Vec<f32>,
    /// `T × 7` cube poses.
    pub cube: Vec<f32>,
    /// `T` times.
    pub time: Vec<f32>,
}

/// What is wrong with a demo file.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoError {
    /// The file.
    pub file: PathBuf,
    /// The problem.
    pub message: String,
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.message)
    }
}

impl std::error::Error for DemoError {}

/// FNV-1a 64-bit hash of a scene's text, as 16 hex digits (identifies the scene a file used).
pub fn text_hash(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    format!("{h:016x}")
}

/// Hash of a scene's text without its `[learning]` and `[demo]` tables: the part of the scene a
/// demonstration or a model's images depend on. Learning parameters (Table I, r_goal) and the
/// evaluation region can then be tuned or calibrated without invalidating recorded files.
pub fn world_hash(text: &str) -> String {
    let mut kept = String::new();
    let mut skip = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') && t.ends_with(']') {
            skip = t == "[learning]" || t == "[demo]";
        }
        if !skip {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    text_hash(&kept)
}

/// The header fields every viewteach file (demo, model) shares, checked: its `format` and
/// `format_version`, the scene text against its hash, and the active DOFs.
pub(crate) fn common_header(meta: &HashMap<String, String>, format: &str, version: u32, other: &str) -> Result<(String, Vec<Dof>), String> {
    let get = |k: &str| meta.get(k).cloned().ok_or_else(|| format!("metadata field `{k}` is missing"));
    if get("format")? != format {
        return Err(format!("metadata `format` is `{}`, expected `{format}` ({other})", get("format")?));
    }
    let v: u32 = get("format_version")?.parse().map_err(|_| "metadata `format_version` is not a number".to_string())?;
    if v != version {
        return Err(format!("format_version {v} is not supported (this build reads {version})"));
    }
    let scene_text = get("scene_text")?;
    if text_hash(&scene_text) != get("scene_hash")? {
        return Err("metadata `scene_hash` does not match `scene_text`: the header was altered".into());
    }
    let active: Vec<Dof> = get("active")?
        .split(',')
        .map(|n| Dof::ALL.iter().copied().find(|d| d.name() == n.trim()).ok_or_else(|| format!("metadata `active`: unknown DOF `{n}`")))
        .collect::<Result<_, _>>()?;
    if active.is_empty() || active.len() > N_DOF {
        return Err(format!("metadata `active` lists {} DOFs", active.len()));
    }
    Ok((scene_text, active))
}

/// Why a file made with (`active`, `width × height`, `scene_text`) cannot be used with `scene`,
/// if it cannot. `made` is "recorded with" or "trained with".
pub(crate) fn scene_mismatch(
    made: &str,
    active: &[Dof],
    size: (usize, usize),
    scene_name: &str,
    scene_text: &str,
    scene: &Scene,
) -> Option<String> {
    if active != scene.physics.hand.active.as_slice() {
        let names = |v: &[Dof]| v.iter().map(|d| d.name()).collect::<Vec<_>>().join(",");
        return Some(format!(
            "{made} active DOFs [{}], scene {} has [{}]",
            names(active),
            scene.path.display(),
            names(&scene.physics.hand.active)
        ));
    }
    if size != (scene.camera.width as usize, scene.camera.height as usize) {
        return Some(format!(
            "{made} {}×{} images, scene {} renders {}×{}",
            size.0,
            size.1,
            scene.path.display(),
            scene.camera.width,
            scene.camera.height
        ));
    }
    if world_hash(scene_text) != world_hash(&scene.text) {
        return Some(format!(
            "{made} scene `{scene_name}` (world hash {}), not with {} (world hash {}); the hash covers every table but [learning] and [demo]",
            world_hash(scene_text),
            scene.path.display(),
            world_hash(&scene.text)
        ));
    }
    None
}

fn parse_list(s: &str) -> Option<Vec<f32>> {
    s.split(',').map(|x| x.trim().parse::<f32>().ok()).collect()
}

impl Demo {
    /// Number of records T.
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Whether there are no records.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Pixels per image.
    pub fn frame_len(&self) -> usize {
        self.width * self.height
    }

    /// Image of record `t`.
    pub fn frame(&self, t: usize) -> &[u8] {
        &self.images[t * self.frame_len()..(t + 1) * self.frame_len()]
    }

    /// Full 5-DOF Δx of record `t` (zeros on inactive DOFs).
    pub fn action_full(&self, t: usize) -> [f32; N_DOF] {
        let a = self.active.len();
        let mut out = [0.0; N_DOF];
        for (j, d) in self.active.iter().enumerate() {
            out[d.index()] = self.actions[t * a + j];
        }
        out
    }

    /// Measured DOFs of record `t`.
    pub fn dof_at(&self, t: usize) -> [f32; N_DOF] {
        let mut out = [0.0; N_DOF];
        out.copy_from_slice(&self.dof[t * N_DOF..(t + 1) * N_DOF]);
        out
    }

    /// Cube position of record `t`.
    pub fn cube_at(&self, t: usize) -> glam::Vec3 {
        glam::Vec3::new(self.cube[t * 7], self.cube[t * 7 + 1], self.cube[t * 7 + 2])
    }

    /// Builds a demo from a finished track of `scene`.
    pub fn from_track(scene: &Scene, track: &DemoTrack, maker: Maker, cube_start: CubeStart) -> Demo {
        let active = scene.physics.hand.active.clone();
        let mut actions = Vec::with_capacity(track.len() * active.len());
        for a in &track.actions {
            for d in &active {
                actions.push(a[d.index()]);
            }
        }
        Demo {
            scene_text: scene.text.clone(),
            scene_name: scene.meta.name.clone(),
            active,
            control_dt: scene.physics.control_dt(),
            width: scene.camera.width as usize,
            height: scene.camera.height as usize,
            maker,
            cube_start,
            hand_initial: scene.physics.hand.initial,
            images: track.images.clone(),
            actions,
            dof: track.dof.iter().flatten().copied().collect(),
            cube: track.cube.iter().flatten().copied().collect(),
            time: track.time.clone(),
        }
    }

    /// Serializes to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let (t, a) = (self.len(), self.active.len());
        let mut f = crate::io::TensorWriter::new();
        f.u8s("images", vec![t, self.height, self.width], &self.images)
            .f32s("actions", vec![t, a], &self.actions)
            .f32s("dof", vec![t, N_DOF], &self.dof)
            .f32s("cube", vec![t, 7], &self.cube)
            .f32s("time", vec![t], &self.time);
        let cs = self.cube_start;
        f.meta("format", FORMAT)
            .meta("format_version", FORMAT_VERSION.to_string())
            .meta("scene_name", self.scene_name.clone())
            .meta("scene_text", self.scene_text.clone())
            .meta("scene_hash", text_hash(&self.scene_text))
            .meta("active", self.active.iter().map(|d| d.name()).collect::<Vec<_>>().join(","))
            .meta("control_dt", format!("{}", self.control_dt))
            .meta("made_by", self.maker.name())
            .meta("cube_start", format!("{},{},{}", cs.x, cs.y, cs.yaw))
            .meta("hand_initial", self.hand_initial.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","));
        if let Maker::ScriptHuman(seed) = self.maker {
            f.meta("human_seed", seed.to_string());
        }
        f.to_bytes()
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), DemoError> {
        let err = |m: String| DemoError { file: path.to_path_buf(), message: m };
        let bytes = self.to_bytes().map_err(err)?;
        crate::io::write_atomic(path, &bytes).map_err(|e| err(format!("cannot write: {e}")))
    }

    /// Reads and checks a demo file.
    pub fn load(path: &Path) -> Result<Demo, DemoError> {
        let bytes = crate::io::read_safetensors(path).map_err(|message| DemoError { file: path.to_path_buf(), message })?;
        Demo::from_bytes(&bytes).map_err(|m| DemoError { file: path.to_path_buf(), message: m })
    }

    /// Parses and checks demo bytes; the error says what is wrong (without the file name).
    pub fn from_bytes(bytes: &[u8]) -> Result<Demo, String> {
        let r = crate::io::TensorReader::parse(bytes, "a viewteach demo")?;
        let (scene_text, active) = common_header(&r.meta, FORMAT, FORMAT_VERSION, "a model or other file?")?;
        let get = |k: &str| r.get(k);
        let control_dt: f32 = get("control_dt")?.parse().map_err(|_| "metadata `control_dt` is not a number".to_string())?;
        let maker = match get("made_by")?.as_str() {
            "person" => Maker::Person,
            "script" => Maker::Script,
            "script-human" => {
                Maker::ScriptHuman(get("human_seed")?.parse().map_err(|_| "metadata `human_seed` is not an unsigned integer".to_string())?)
            }
            other => {
                return Err(format!("metadata `made_by` is `{other}`, expected person, script or script-human"));
            }
        };
        let cs = parse_list(&get("cube_start")?).filter(|v| v.len() == 3).ok_or("metadata `cube_start` is not x,y,yaw")?;
        let hi = parse_list(&get("hand_initial")?).filter(|v| v.len() == N_DOF).ok_or("metadata `hand_initial` is not 5 numbers")?;

        let (ishape, images) = r.raw("images", Dtype::U8)?;
        let images = images.to_vec();
        if ishape.len() != 3 {
            return Err(format!("tensor `images` has shape {ishape:?}, expected [T, H, W]"));
        }
        let (t, height, width) = (ishape[0], ishape[1], ishape[2]);
        if t == 0 {
            return Err("the demonstration has no records".into());
        }
        let want = crate::io::want_shape;
        let (ash, actions) = r.f32s("actions", true)?;
        want("actions", &ash, &[t, active.len()])?;
        let (dsh, dof) = r.f32s("dof", true)?;
        want("dof", &dsh, &[t, N_DOF])?;
        let (csh, cube) = r.f32s("cube", true)?;
        want("cube", &csh, &[t, 7])?;
        let (tsh, time) = r.f32s("time", true)?;
        want("time", &tsh, &[t])?;
        Ok(Demo {
            scene_name: get("scene_name")?,
            scene_text,
            active,
            control_dt,
            width,
            height,
            maker,
            cube_start: CubeStart { x: cs[0], y: cs[1], yaw: cs[2] },
            hand_initial: [hi[0], hi[1], hi[2], hi[3], hi[4]],
            images,
            actions,
            dof,
            cube,
            time,
        })
    }

    /// The scene embedded in the file.
    pub fn scene(&self, file: &Path) -> Result<Scene, DemoError> {
        Scene::parse(file, &self.scene_text)
            .map_err(|e| DemoError { file: file.to_path_buf(), message: format!("embedded scene is invalid: {e}") })
    }

    /// Checks that this demo can be used with `scene`: same active DOFs, same image size and
    /// the same scene apart from its `[learning]` table ([`world_hash`]).
    pub fn check_matches(&self, scene: &Scene, file: &Path) -> Result<(), DemoError> {
        match scene_mismatch("recorded with", &self.active, (self.width, self.height), &self.scene_name, &self.scene_text, scene) {
            Some(m) => Err(DemoError { file: file.to_path_buf(), message: m }),
            None => Ok(()),
        }
    }

    /// Distance of the cube centre from the scene goal in the table plane at record `t`, m.
    pub fn goal_distance(&self, scene: &Scene, t: usize) -> f32 {
        let c = self.cube_at(t);
        glam::Vec2::new(c.x, c.y).distance(glam::Vec2::from(scene.goal.position))
    }
}
