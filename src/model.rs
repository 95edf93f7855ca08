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

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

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

fn fb(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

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
        let (np, k, h, i, o) = (self.pca.n_pixel, self.pca.n_pc, p.net.n_hidden, p.net.n_in, p.net.n_out);
        let bufs: Vec<(&str, Dtype, Vec<usize>, Vec<u8>)> = vec![
            ("pca_mean", Dtype::F32, vec![np], fb(&self.pca.mean)),
            ("pca_basis", Dtype::F32, vec![np, k], fb(&self.pca.basis)),
            ("pca_eigenvalues", Dtype::F32, vec![k], fb(&self.pca.eigenvalues)),
            ("w1", Dtype::F32, vec![h, i], fb(&p.net.w1)),
            ("b1", Dtype::F32, vec![h], fb(&p.net.b1)),
            ("w2", Dtype::F32, vec![o, h], fb(&p.net.w2)),
            ("b2", Dtype::F32, vec![o], fb(&p.net.b2)),
            ("goal_image", Dtype::U8, vec![self.height, self.width], self.goal_image.clone()),
            ("hand_goal", Dtype::F32, vec![3], fb(&self.hand_goal)),
            ("increment", Dtype::F32, vec![p.increment.len()], fb(&p.increment)),
            ("loss_curve", Dtype::F32, vec![self.loss_curve.len()], fb(&self.loss_curve)),
        ];
        let mut views = Vec::new();
        for (n, d, s, b) in &bufs {
            views.push((*n, TensorView::new(*d, s.clone(), b).map_err(|e| e.to_string())?));
        }
        let mut m = HashMap::new();
        m.insert("format".into(), FORMAT.into());
        m.insert("format_version".into(), FORMAT_VERSION.to_string());
        m.insert("scene_name".into(), self.scene_name.clone());
        m.insert("scene_text".into(), self.scene_text.clone());
        m.insert("scene_hash".into(), text_hash(&self.scene_text));
        m.insert("demos".into(), self.demos.iter().map(|(p, h)| format!("{p}={h}")).collect::<Vec<_>>().join(";"));
        m.insert("active".into(), p.active.iter().map(|d| d.name()).collect::<Vec<_>>().join(","));
        m.insert("score_scale".into(), p.score_scale.to_string());
        m.insert("value_scale".into(), p.value_scale.to_string());
        m.insert("seed".into(), self.seed.to_string());
        m.insert("stage".into(), self.stage.clone());
        m.insert("pca_precision".into(), self.pca.precision().as_str().into());
        if let Some(g) = &self.r_goal {
            m.insert("r_goal".into(), g.r_goal.to_string());
            m.insert("r_goal_method".into(), g.method.name().into());
            m.insert("r_goal_margin".into(), g.margin.to_string());
        }
        m.insert("playback".into(), self.playback.name().into());
        if let Some(t) = self.demo_t_max {
            m.insert("demo_t_max".into(), t.to_string());
        }
        Ok(crate::io::serialize_sorted(views, m))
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
        let st = SafeTensors::deserialize(bytes).map_err(|e| format!("not a readable safetensors file ({e}); truncated or corrupt?"))?;
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| format!("bad header: {e}"))?;
        let meta = header.metadata().clone().ok_or("no metadata header: not a viewteach model")?;
        let get = |k: &str| meta.get(k).cloned().ok_or_else(|| format!("metadata field `{k}` is missing"));
        let num = |k: &str| -> Result<f32, String> { get(k)?.parse::<f32>().map_err(|_| format!("metadata `{k}` is not a number")) };
        let (scene_text, active) = crate::demo::common_header(&meta, FORMAT, FORMAT_VERSION, "a demo or other file?")?;
        let t = |name: &str, dtype: Dtype| -> Result<(Vec<usize>, &[u8]), String> {
            let v = st.tensor(name).map_err(|_| format!("tensor `{name}` is missing"))?;
            if v.dtype() != dtype {
                return Err(format!("tensor `{name}` has dtype {:?}, expected {dtype:?}", v.dtype()));
            }
            Ok((v.shape().to_vec(), v.data()))
        };
        let floats = |name: &str, shape: &[usize], b: &[u8]| -> Result<Vec<f32>, String> {
            let v: Vec<f32> = b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("tensor `{name}` {shape:?} holds a non-finite value at flat index {i}"));
            }
            Ok(v)
        };
        let want = |name: &str, got: &[usize], exp: &[usize]| {
            if got == exp { Ok(()) } else { Err(format!("tensor `{name}` has shape {got:?}, expected {exp:?}")) }
        };
        let (ms, mb) = t("pca_mean", Dtype::F32)?;
        if ms.len() != 1 || ms[0] == 0 {
            return Err(format!("tensor `pca_mean` has shape {ms:?}, expected [N_pixel]"));
        }
        let np = ms[0];
        let (bs, bb) = t("pca_basis", Dtype::F32)?;
        if bs.len() != 2 || bs[0] != np || bs[1] == 0 {
            return Err(format!("tensor `pca_basis` has shape {bs:?}, expected [{np}, N_PC]"));
        }
        let k = bs[1];
        let (es, eb) = t("pca_eigenvalues", Dtype::F32)?;
        want("pca_eigenvalues", &es, &[k])?;
        let a = active.len();
        let (w1s, w1b) = t("w1", Dtype::F32)?;
        if w1s.len() != 2 || w1s[1] != k + a || w1s[0] == 0 {
            return Err(format!("tensor `w1` has shape {w1s:?}, expected [N_hidden, {}] (N_PC {k} + {a} active DOFs)", k + a));
        }
        let h = w1s[0];
        let (b1s, b1b) = t("b1", Dtype::F32)?;
        want("b1", &b1s, &[h])?;
        let (w2s, w2b) = t("w2", Dtype::F32)?;
        want("w2", &w2s, &[a + 1, h])?;
        let (b2s, b2b) = t("b2", Dtype::F32)?;
        want("b2", &b2s, &[a + 1])?;
        let (gs, gb) = t("goal_image", Dtype::U8)?;
        if gs.len() != 2 || gs[0] * gs[1] != np {
            return Err(format!("tensor `goal_image` has shape {gs:?}, expected [H, W] with H·W = {np}"));
        }
        let (hs, hb) = t("hand_goal", Dtype::F32)?;
        want("hand_goal", &hs, &[3])?;
        let (is, ib) = t("increment", Dtype::F32)?;
        want("increment", &is, &[a])?;
        let (ls, lb) = t("loss_curve", Dtype::F32)?;
        let increment = floats("increment", &is, ib)?;
        if increment.iter().any(|v| *v <= 0.0) {
            return Err("tensor `increment` holds a non-positive increment".into());
        }
        let hg = floats("hand_goal", &hs, hb)?;
        let mut pca = PcaModel {
            n_pixel: np,
            n_pc: k,
            mean: floats("pca_mean", &ms, mb)?,
            basis: floats("pca_basis", &bs, bb)?,
            eigenvalues: floats("pca_eigenvalues", &es, eb)?,
            offset: vec![],
            int8: None,
        };
        pca.refresh_offset();
        // Models written before the 8-bit projection existed carry no field: they were trained
        // with f32 scores, so they keep f32.
        let precision = match meta.get("pca_precision") {
            None => vt_pca::Precision::F32,
            Some(v) => vt_pca::Precision::parse(v).ok_or_else(|| format!("metadata `pca_precision` is `{v}`, expected `int8` or `f32`"))?,
        };
        pca.set_precision(precision).map_err(|e| format!("metadata `pca_precision`: {e}"))?;
        let net = Mlp {
            n_in: k + a,
            n_hidden: h,
            n_out: a + 1,
            w1: floats("w1", &w1s, w1b)?,
            b1: floats("b1", &b1s, b1b)?,
            w2: floats("w2", &w2s, w2b)?,
            b2: floats("b2", &b2s, b2b)?,
        };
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
        Ok(Model {
            pca,
            policy: Policy { net, active, increment, score_scale, value_scale },
            goal_image: gb.to_vec(),
            width: gs[1],
            height: gs[0],
            hand_goal: [hg[0], hg[1], hg[2]],
            scene_name: get("scene_name")?,
            scene_text,
            demos,
            seed: get("seed")?.parse().map_err(|_| "metadata `seed` is not an integer".to_string())?,
            loss_curve: floats("loss_curve", &ls, lb)?,
            stage: get("stage").unwrap_or_default(),
            r_goal,
            demo_t_max,
            playback,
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
