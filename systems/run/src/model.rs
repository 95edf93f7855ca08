//! Model files: a PCA model, an actor-critic network with its scaling, the goal of the reward,
//! and metadata (scene text and hash, the demonstrations used and their hashes, every
//! parameter, the seed, the format version). safetensors, written atomically.
//!
//! | tensor | dtype | shape |
//! |---|---|---|
//! | `pca_mean` | f32 | [N_pixel] |
//! | `pca_basis` | f32 | [N_pixel, N_PC] (row-major: each pixel's weights contiguous) |
//! | `pca_eigenvalues` | f32 | [N_PC] |
//! | `w1`, `b1`, `w2`, `b2` | f32 | [H, N_PC + A], [H], [A + 1, H], [A + 1] |
//! | `goal_image` | u8 | [height, width] (I_G) |
//! | `hand_goal` | f32 | [3] (x_G) |
//! | `increment` | f32 | [A] |
//! | `loss_curve` | f32 | [epochs] |

use std::path::{Path, PathBuf};

use safetensors::tensor::Dtype;

use vt_pca::PcaModel;
use vt_policy::{Mlp, Policy};

use crate::demo::text_hash;
use crate::scene::Scene;

/// Format name stored in the header.
pub const FORMAT: &str = "viewteach-model";
/// Current format version.
pub const FORMAT_VERSION: u32 = 1;

/// A trained model.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The PCA of eq. (1).
    pub pca: PcaModel,
    /// The network and its scaling.
    pub policy: Policy,
    /// I_G, 8-bit.
    pub goal_image: Vec<u8>,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// x_G, metres.
    pub hand_goal: [f32; 3],
    /// The scene's text.
    pub scene_text: String,
    /// Scene name.
    pub scene_name: String,
    /// Demonstrations used: (path, hash of the file's bytes).
    pub demos: Vec<(String, String)>,
    /// The seed of the weight initialisation and shuffles.
    pub seed: u64,
    /// Mean loss per supervised epoch.
    pub loss_curve: Vec<f32>,
    /// Free-form provenance (e.g. "supervised", "rl learner 3 episode 1000").
    pub stage: String,
    /// r_goal calibrated from this model's demonstrations at training (metadata `r_goal`,
    /// `r_goal_method`, `r_goal_margin`). `None` for files written before models carried one:
    /// they fall back to the scene's `r_goal` ([`crate::learn::EpisodeLimits`]).
    pub r_goal: Option<GoalCalibration>,
    /// The time limit the demonstrations need, ⌈1.3 × longest demonstration⌉ actions
    /// ([`crate::learn::demo_t_max`]; metadata `demo_t_max`). `None` for older files.
    pub demo_t_max: Option<usize>,
    /// How noise-free playback turns the actor's output into Δx (metadata `playback`): `keys`
    /// for supervised models (`[learning] playback`, default keys), `continuous` for RL
    /// learners and for files written before the field existed (they were measured that way).
    pub playback: vt_policy::ActionOutput,
    /// The hand-masked goal check this model's episodes end with (`--components handmask` of
    /// `--algo vsil`; metadata `hand_masked_goal_dof`, `hand_masked_r_goal`), or `None` for
    /// eq. (14)'s r_t ≥ r_goal. A learner is played, checked and evaluated with the goal check
    /// it learned with ([`crate::learn::build_agent_app`]).
    pub hand_masked: Option<HandMaskedSpec>,
}

/// What a model stores of its [`vt_learning::masked::HandMaskedGoal`] (the rest comes from the
/// model's goal image and the scene): the hand's DOFs in I_G and the threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandMaskedSpec {
    /// The hand's DOFs when I_G was taken (the demonstration's last record).
    pub goal_dof: [f32; vt_core::N_DOF],
    /// The threshold of −α_I · D_I over the unmasked pixels.
    pub r_goal: f32,
}

/// An r_goal and how it was calibrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalCalibration {
    /// The threshold.
    pub r_goal: f32,
    /// The method.
    pub method: crate::scene::RGoalMethod,
    /// The margin (fraction).
    pub margin: f32,
}

/// What is wrong with a model file, naming it.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError {
    /// The file.
    pub file: PathBuf,
    /// The problem.
    pub message: String,
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.message)
    }
}

impl std::error::Error for ModelError {}

/// FNV-1a 64 of bytes, hex.
pub fn bytes_hash(b: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &x in b {
        h ^= x as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    format!("{h:016x}")
}

impl Model {
    /// Serializes to safetensors bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let p = &self.policy;
        let (np, k) = (self.pca.n_pixel, self.pca.n_pc);
        let mut f = crate::io::TensorWriter::new();
        f.f32s("pca_mean", vec![np], &self.pca.mean).f32s("pca_basis", vec![np, k], &self.pca.basis).f32s(
            "pca_eigenvalues",
            vec![k],
            &self.pca.eigenvalues,
        );
        for (name, shape, v) in p.net.tensors() {
            f.f32s(name, shape, v);
        }
        f.u8s("goal_image", vec![self.height, self.width], &self.goal_image)
            .f32s("hand_goal", vec![3], &self.hand_goal)
            .f32s("increment", vec![p.increment.len()], &p.increment)
            .f32s("loss_curve", vec![self.loss_curve.len()], &self.loss_curve);
        f.meta("format", FORMAT)
            .meta("format_version", FORMAT_VERSION.to_string())
            .meta("scene_name", self.scene_name.clone())
            .meta("scene_text", self.scene_text.clone())
            .meta("scene_hash", text_hash(&self.scene_text))
            .meta("demos", self.demos.iter().map(|(p, h)| format!("{p}={h}")).collect::<Vec<_>>().join(";"))
            .meta("active", p.active.iter().map(|d| d.name()).collect::<Vec<_>>().join(","))
            .meta("score_scale", p.score_scale.to_string())
            .meta("value_scale", p.value_scale.to_string())
            .meta("seed", self.seed.to_string())
            .meta("stage", self.stage.clone())
            .meta("pca_precision", self.pca.precision().as_str())
            .meta("playback", self.playback.name())
            .meta("hand_inputs", p.hand_inputs.to_string())
            .meta("cube_inputs", p.cube_inputs.to_string());
        // Written only when it is not the default, so that models of the default input keep
        // the bytes they had before the field existed.
        if p.prev_action != vt_policy::PrevAction::Commanded {
            f.meta("prev_action", p.prev_action.name());
        }
        if let Some(g) = &self.r_goal {
            f.meta("r_goal", g.r_goal.to_string()).meta("r_goal_method", g.method.name()).meta("r_goal_margin", g.margin.to_string());
        }
        if let Some(t) = self.demo_t_max {
            f.meta("demo_t_max", t.to_string());
        }
        if let Some(h) = &self.hand_masked {
            f.meta("hand_masked_goal_dof", h.goal_dof.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(","))
                .meta("hand_masked_r_goal", h.r_goal.to_string());
        }
        f.to_bytes()
    }

    /// Writes the file atomically.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let err = |m: String| ModelError { file: path.to_path_buf(), message: m };
        let b = self.to_bytes().map_err(err)?;
        crate::io::write_atomic(path, &b).map_err(|e| err(format!("cannot write: {e}")))
    }

    /// Reads and checks a model file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let b = crate::io::read_safetensors(path).map_err(|message| ModelError { file: path.to_path_buf(), message })?;
        Model::from_bytes(&b).map_err(|m| ModelError { file: path.to_path_buf(), message: m })
    }

    /// Parses and checks model bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Model, String> {
        let r = crate::io::TensorReader::parse(bytes, "a viewteach model")?;
        let meta = &r.meta;
        let get = |k: &str| r.get(k);
        let num = |k: &str| r.num::<f32>(k);
        let (scene_text, active) = crate::demo::common_header(meta, FORMAT, FORMAT_VERSION, "a demo or other file?")?;
        let want = crate::io::want_shape;
        let (ms, mean) = r.f32s("pca_mean", true)?;
        if ms.len() != 1 || ms[0] == 0 {
            return Err(format!("tensor `pca_mean` has shape {ms:?}, expected [N_pixel]"));
        }
        let np = ms[0];
        let (bs, basis) = r.f32s("pca_basis", true)?;
        if bs.len() != 2 || bs[0] != np || bs[1] == 0 {
            return Err(format!("tensor `pca_basis` has shape {bs:?}, expected [{np}, N_PC]"));
        }
        let k = bs[1];
        let (es, eigenvalues) = r.f32s("pca_eigenvalues", true)?;
        want("pca_eigenvalues", &es, &[k])?;
        let a = active.len();
        // Models written before `hand_inputs` (`cube_inputs`) existed carry no field: their
        // input is the paper's.
        let hand_inputs = flag(meta, "hand_inputs")?;
        let cube_inputs = flag(meta, "cube_inputs")?;
        // Absent: the commanded a_{t−1}, as before the field existed.
        let prev_action = match meta.get("prev_action") {
            None => vt_policy::PrevAction::Commanded,
            Some(v) => vt_policy::PrevAction::parse(v)
                .ok_or_else(|| format!("metadata `prev_action` is `{v}`, expected `commanded` or `executed`"))?,
        };
        let extra = Policy::n_extra(a, hand_inputs, cube_inputs);
        let (w1s, w1) = r.f32s("w1", true)?;
        if w1s.len() != 2 || w1s[1] != k + extra || w1s[0] == 0 {
            return Err(format!(
                "tensor `w1` has shape {w1s:?}, expected [N_hidden, {}] (N_PC {k} + {extra} inputs of {a} active DOFs, hand_inputs {hand_inputs}, cube_inputs {cube_inputs})",
                k + extra
            ));
        }
        let h = w1s[0];
        let mut net = Mlp { n_in: k + extra, n_hidden: h, n_out: a + 1, w1, b1: vec![], w2: vec![], b2: vec![] };
        let shapes = net.shapes();
        for (i, name) in vt_policy::mlp::TENSOR_NAMES.iter().enumerate().skip(1) {
            let (s, v) = r.f32s(name, true)?;
            want(name, &s, &shapes[i])?;
            *net.tensors_mut()[i] = v;
        }
        let (gs, gb) = r.raw("goal_image", Dtype::U8)?;
        if gs.len() != 2 || gs[0] * gs[1] != np {
            return Err(format!("tensor `goal_image` has shape {gs:?}, expected [H, W] with H·W = {np}"));
        }
        let (hs, hg) = r.f32s("hand_goal", true)?;
        want("hand_goal", &hs, &[3])?;
        let (is, increment) = r.f32s("increment", true)?;
        want("increment", &is, &[a])?;
        let (_, loss_curve) = r.f32s("loss_curve", true)?;
        if increment.iter().any(|v| *v <= 0.0) {
            return Err("tensor `increment` holds a non-positive increment".into());
        }
        let mut pca = PcaModel { n_pixel: np, n_pc: k, mean, basis, eigenvalues, offset: vec![], int8: None };
        pca.refresh_offset();
        // Models written before the 8-bit projection existed carry no field: they were trained
        // with f32 scores, so they keep f32.
        let precision = match meta.get("pca_precision") {
            None => vt_pca::Precision::F32,
            Some(v) => vt_pca::Precision::parse(v).ok_or_else(|| format!("metadata `pca_precision` is `{v}`, expected `int8` or `f32`"))?,
        };
        pca.set_precision(precision).map_err(|e| format!("metadata `pca_precision`: {e}"))?;
        let score_scale = num("score_scale")?;
        let value_scale = num("value_scale")?;
        if !(score_scale.is_finite() && score_scale > 0.0 && value_scale.is_finite() && value_scale > 0.0) {
            return Err("metadata `score_scale` and `value_scale` must be positive".into());
        }
        let demos = get("demos")?
            .split(';')
            .filter(|s| !s.is_empty())
            .map(|s| {
                let (p, h) = s.rsplit_once('=').unwrap_or((s, ""));
                (p.to_string(), h.to_string())
            })
            .collect();
        let Limits { r_goal, demo_t_max, playback, hand_masked } = Limits::read(&r)?;
        Ok(Model {
            pca,
            policy: Policy { net, active, increment, score_scale, value_scale, hand_inputs, cube_inputs, prev_action },
            goal_image: gb.to_vec(),
            width: gs[1],
            height: gs[0],
            hand_goal: [hg[0], hg[1], hg[2]],
            scene_name: get("scene_name")?,
            scene_text,
            demos,
            seed: get("seed")?.parse().map_err(|_| "metadata `seed` is not an integer".to_string())?,
            loss_curve,
            stage: get("stage").unwrap_or_default(),
            r_goal,
            demo_t_max,
            playback,
            hand_masked,
        })
    }

    /// The scene embedded in the file.
    pub fn scene(&self, file: &Path) -> Result<Scene, ModelError> {
        Scene::parse(file, &self.scene_text)
            .map_err(|e| ModelError { file: file.to_path_buf(), message: format!("embedded scene is invalid: {e}") })
    }

    /// Checks that the model can run in `scene`: same active DOFs, image size, and the same
    /// scene apart from `[learning]` (whose Table I values the run then takes from `scene`; r_goal
    /// and t_max as [`crate::learn::EpisodeLimits::resolve`] says).
    pub fn check_matches(&self, scene: &Scene, file: &Path) -> Result<(), ModelError> {
        match crate::demo::scene_mismatch(
            "trained with",
            &self.policy.active,
            (self.width, self.height),
            &self.scene_name,
            &self.scene_text,
            scene,
        ) {
            Some(m) => Err(ModelError { file: file.to_path_buf(), message: m }),
            None => Ok(()),
        }
    }
}

/// A metadata flag written as `true` or `false`; a file without the field (written before
/// it existed) reads false.
fn flag(meta: &std::collections::HashMap<String, String>, key: &str) -> Result<bool, String> {
    match meta.get(key).map(String::as_str) {
        None | Some("false") => Ok(false),
        Some("true") => Ok(true),
        Some(v) => Err(format!("metadata `{key}` is `{v}`, expected `true` or `false`")),
    }
}

/// The model's own episode limits and playback, each optional in older files.
struct Limits {
    r_goal: Option<GoalCalibration>,
    demo_t_max: Option<usize>,
    playback: vt_policy::ActionOutput,
    hand_masked: Option<HandMaskedSpec>,
}

impl Limits {
    fn read(r: &crate::io::TensorReader) -> Result<Limits, String> {
        let (meta, get) = (&r.meta, |k: &str| r.get(k));
        let num = |k: &str| r.num::<f32>(k);
        // Files written before models carried their own r_goal and time limit have neither
        // field: they run with the scene's (README, "The view-based goal belongs to the model").
        let r_goal = match meta.get("r_goal") {
            None => None,
            Some(_) => {
                let r = num("r_goal")?;
                let margin = num("r_goal_margin")?;
                let m = get("r_goal_method")?;
                let method = crate::scene::RGoalMethod::parse(&m)
                    .ok_or_else(|| format!("metadata `r_goal_method` is `{m}`, expected `tolerance` or `first_success`"))?;
                if !(r.is_finite() && r <= 0.0) {
                    return Err(format!("metadata `r_goal` is {r}: must be a finite number ≤ 0"));
                }
                Some(GoalCalibration { r_goal: r, method, margin })
            }
        };
        let demo_t_max = match meta.get("demo_t_max") {
            None => None,
            Some(v) => Some(
                v.parse::<usize>()
                    .ok()
                    .filter(|t| *t > 0)
                    .ok_or_else(|| format!("metadata `demo_t_max` is `{v}`, expected a positive integer"))?,
            ),
        };
        let playback = match meta.get("playback") {
            None => vt_policy::ActionOutput::Continuous,
            Some(v) => {
                vt_policy::ActionOutput::parse(v).ok_or_else(|| format!("metadata `playback` is `{v}`, expected `keys` or `continuous`"))?
            }
        };
        let hand_masked = match meta.get("hand_masked_goal_dof") {
            None => None,
            Some(v) => {
                let dof: Vec<f32> = v.split(',').filter_map(|x| x.trim().parse().ok()).collect();
                let goal_dof: [f32; vt_core::N_DOF] = dof
                    .try_into()
                    .ok()
                    .filter(|d: &[f32; vt_core::N_DOF]| d.iter().all(|x| x.is_finite()))
                    .ok_or_else(|| format!("metadata `hand_masked_goal_dof` is `{v}`, expected {} finite numbers", vt_core::N_DOF))?;
                let r = num("hand_masked_r_goal")?;
                if !(r.is_finite() && r <= 0.0) {
                    return Err(format!("metadata `hand_masked_r_goal` is {r}: must be a finite number ≤ 0"));
                }
                Some(HandMaskedSpec { goal_dof, r_goal: r })
            }
        };
        Ok(Limits { r_goal, demo_t_max, playback, hand_masked })
    }
}
