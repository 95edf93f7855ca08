//! `viewteach._viewteach`: the native half of the Python package. Every function here converts
//! arguments, calls one public function of the `viewteach` library (the same ones the CLI
//! calls), releases the GIL around the engine's work (`Python::detach`) and converts the result
//! to numpy arrays; library errors become `ValueError` with the library's (the CLI's) message.
//! The Gymnasium classes, spaces and registration are in `viewteach/__init__.py`.
//!
//! The engine's parallel work runs in a rayon pool owned by each call or environment
//! (`viewteach::env::thread_pool`): a Python process may hold environments of different thread
//! counts, which the CLI's one global pool could not.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use viewteach::demo::Demo;
use viewteach::env::{EnvOutput, Goal, Starts, VecEnv};
use viewteach::model::Model;
use viewteach::scene::Scene;
use vt_physics::CubeStart;

/// The two scenes of the repository, embedded so that an installed package needs no checkout.
/// Error messages name them by their repository path.
const BUNDLED: [(&str, &str, &str); 2] = [
    ("push", "scenes/push.toml", include_str!("../../scenes/push.toml")),
    ("pick_place", "scenes/pick_place.toml", include_str!("../../scenes/pick_place.toml")),
];

fn err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A bundled scene name (`push`, `pick_place`, `pick-place`) or a path to a scene file.
fn load_scene(scene: &str) -> PyResult<Scene> {
    let name = scene.replace('-', "_");
    if let Some((_, path, text)) = BUNDLED.iter().find(|(n, _, _)| *n == name) {
        return Scene::parse(Path::new(path), text).map_err(err);
    }
    Scene::load(scene).map_err(err)
}

fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    if threads == Some(0) {
        return Err(PyValueError::new_err("threads: must be at least 1"));
    }
    viewteach::env::thread_pool(threads).map_err(err)
}

fn array<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>, shape: &[usize]) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    PyArray1::from_vec(py, v).reshape(shape)
}

fn starts_from(v: Vec<f32>, n: usize) -> PyResult<Vec<CubeStart>> {
    let c: Vec<CubeStart> = v.chunks_exact(3).map(|s| CubeStart { x: s[0], y: s[1], yaw: s[2] }).collect();
    match c.len() {
        1 => Ok(vec![c[0]; n]),
        k if k == n => Ok(c),
        k => Err(PyValueError::new_err(format!("starts: {k} poses given, expected 1 or num_envs = {n} rows of (x, y, yaw)"))),
    }
}

/// A demonstration file in memory (the `.demo` safetensors of `viewteach demo` / `teach`).
#[pyclass(name = "Demo", module = "viewteach", frozen)]
struct PyDemo {
    demo: Demo,
}

#[pymethods]
impl PyDemo {
    /// Reads and checks a demo file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyDemo> {
        Ok(PyDemo { demo: Demo::load(&path).map_err(err)? })
    }
    /// Writes the file atomically.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.demo.save(&path).map_err(err)
    }
    fn __len__(&self) -> usize {
        self.demo.len()
    }
    /// `[T, H, W]` u8 images.
    #[getter]
    fn images<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        array(py, self.demo.images.clone(), &[self.demo.len(), self.demo.height, self.demo.width])
    }
    /// `[T, A]` f32 actions Δx of the active DOFs (m, rad).
    #[getter]
    fn actions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.demo.actions.clone(), &[self.demo.len(), self.demo.active.len()])
    }
    /// `[T, 5]` f32 measured hand DOFs.
    #[getter]
    fn dof<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.demo.dof.clone(), &[self.demo.len(), 5])
    }
    /// `[T, 7]` f32 cube poses (position, quaternion x, y, z, w).
    #[getter]
    fn cube<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.demo.cube.clone(), &[self.demo.len(), 7])
    }
    /// `[T]` f32 simulated times, s.
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.demo.time.clone(), &[self.demo.len()])
    }
    /// Active DOF names, in action-column order.
    #[getter]
    fn active(&self) -> Vec<&'static str> {
        self.demo.active.iter().map(|d| d.name()).collect()
    }
    /// The cube's start (x, y, yaw).
    #[getter]
    fn cube_start(&self) -> (f32, f32, f32) {
        let s = self.demo.cube_start;
        (s.x, s.y, s.yaw)
    }
    /// Scene name.
    #[getter]
    fn scene_name(&self) -> &str {
        &self.demo.scene_name
    }
    /// The scene file's text it was recorded with.
    #[getter]
    fn scene_text(&self) -> &str {
        &self.demo.scene_text
    }
    /// Seconds per control step.
    #[getter]
    fn control_dt(&self) -> f32 {
        self.demo.control_dt
    }
    /// `person`, `script` or `script-human` (the file's `made_by`).
    #[getter]
    fn maker(&self) -> &'static str {
        self.demo.maker.name()
    }
    fn __repr__(&self) -> String {
        format!("Demo(scene={:?}, records={}, maker={:?})", self.demo.scene_name, self.demo.len(), self.maker())
    }
}

/// A model file in memory (the `.model` safetensors of `viewteach train` / `rl`).
#[pyclass(name = "Model", module = "viewteach", frozen)]
struct PyModel {
    model: Model,
}

#[pymethods]
impl PyModel {
    /// Reads and checks a model file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyModel> {
        Ok(PyModel { model: Model::load(&path).map_err(err)? })
    }
    /// Writes the file atomically.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.model.save(&path).map_err(err)
    }
    /// I_G, `[H, W]` u8.
    #[getter]
    fn goal_image<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        array(py, self.model.goal_image.clone(), &[self.model.height, self.model.width])
    }
    /// x_G, `[3]` f32, m.
    #[getter]
    fn hand_goal<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.model.hand_goal.to_vec(), &[3])
    }
    /// PCA mean image, `[N_pixel]` f32.
    #[getter]
    fn pca_mean<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.model.pca.mean.clone(), &[self.model.pca.n_pixel])
    }
    /// PCA basis, `[N_pixel, N_PC]` f32 (each pixel's weights contiguous).
    #[getter]
    fn pca_basis<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.model.pca.basis.clone(), &[self.model.pca.n_pixel, self.model.pca.n_pc])
    }
    /// PCA eigenvalues, `[N_PC]` f32.
    #[getter]
    fn pca_eigenvalues<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.model.pca.eigenvalues.clone(), &[self.model.pca.n_pc])
    }
    /// The network's weights and biases: `{"w1": [H, N_PC + A], "b1": [H], "w2": [A + 1, H], "b2": [A + 1]}`.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n = &self.model.policy.net;
        let d = PyDict::new(py);
        d.set_item("w1", array(py, n.w1.clone(), &[n.n_hidden, n.n_in])?)?;
        d.set_item("b1", array(py, n.b1.clone(), &[n.n_hidden])?)?;
        d.set_item("w2", array(py, n.w2.clone(), &[n.n_out, n.n_hidden])?)?;
        d.set_item("b2", array(py, n.b2.clone(), &[n.n_out])?)?;
        Ok(d)
    }
    /// Mean loss per supervised epoch, `[epochs]` f32.
    #[getter]
    fn loss_curve<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        array(py, self.model.loss_curve.clone(), &[self.model.loss_curve.len()])
    }
    /// Active DOF names.
    #[getter]
    fn active(&self) -> Vec<&'static str> {
        self.model.policy.active.iter().map(|d| d.name()).collect()
    }
    /// Scene name.
    #[getter]
    fn scene_name(&self) -> &str {
        &self.model.scene_name
    }
    /// The scene file's text it was trained with.
    #[getter]
    fn scene_text(&self) -> &str {
        &self.model.scene_text
    }
    /// Seed of its initialisation and shuffles.
    #[getter]
    fn seed(&self) -> u64 {
        self.model.seed
    }
    /// Provenance, e.g. `supervised`.
    #[getter]
    fn stage(&self) -> &str {
        &self.model.stage
    }
    /// The demonstration files it was trained on, as given then (RL retrains on them).
    #[getter]
    fn demos(&self) -> Vec<String> {
        self.model.demos.iter().map(|(p, _)| p.clone()).collect()
    }
    fn __repr__(&self) -> String {
        format!(
            "Model(scene={:?}, stage={:?}, N_PC={}, N_hidden={})",
            self.model.scene_name, self.model.stage, self.model.pca.n_pc, self.model.policy.net.n_hidden
        )
    }
}

/// A model argument: a path (its scene is checked against `scene`, or taken from the file when
/// `scene` is None, as `viewteach play`/`eval` do) or a `Model`.
fn model_and_scene(model: &Bound<'_, PyAny>, scene: Option<&str>) -> PyResult<(Model, Scene)> {
    if let Ok(m) = model.cast::<PyModel>() {
        let m = m.get().model.clone();
        let s = match scene {
            Some(s) => {
                let s = load_scene(s)?;
                m.check_matches(&s, Path::new("<model>")).map_err(err)?;
                s
            }
            None => m.scene(Path::new("<model>")).map_err(err)?,
        };
        return Ok((m, s));
    }
    let p: PathBuf = model.extract()?;
    match scene {
        Some(s) => {
            let m = Model::load(&p).map_err(err)?;
            let sc = load_scene(s)?;
            m.check_matches(&sc, &p).map_err(err)?;
            Ok((m, sc))
        }
        None => viewteach::commands::model_and_scene(&p, None).map_err(err),
    }
}

/// The scene's summary line (as `viewteach check` prints it); raises ValueError naming
/// file:line:key for a bad scene.
#[pyfunction]
fn check_scene(scene: &str) -> PyResult<String> {
    Ok(load_scene(scene)?.summary())
}

/// The text of a bundled scene (`push`, `pick_place`).
#[pyfunction]
fn bundled_scene(name: &str) -> PyResult<&'static str> {
    let name = name.replace('-', "_");
    BUNDLED
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|b| b.2)
        .ok_or_else(|| PyValueError::new_err(format!("no bundled scene `{name}` (push, pick_place)")))
}

fn cube_start(scene: &Scene, cube: Option<Vec<f32>>) -> PyResult<CubeStart> {
    let s = viewteach::app::scene_start(scene);
    match cube.as_deref() {
        None => Ok(s),
        Some([x, y]) => Ok(CubeStart { x: *x, y: *y, yaw: s.yaw }),
        Some([x, y, yaw]) => Ok(CubeStart { x: *x, y: *y, yaw: *yaw }),
        Some(v) => Err(PyValueError::new_err(format!("cube: expected (x, y) or (x, y, yaw), got {} numbers", v.len()))),
    }
}

/// `viewteach demo`: the scripted demonstrator from the scene's start (or `cube`); writes
/// `out` when given. Raises ValueError when the demonstration fails the task's success
/// definition, as the CLI exits non-zero.
#[pyfunction]
#[pyo3(signature = (scene, *, cube=None, out=None, threads=None))]
fn scripted_demo(py: Python<'_>, scene: &str, cube: Option<Vec<f32>>, out: Option<PathBuf>, threads: Option<usize>) -> PyResult<PyDemo> {
    let scene = load_scene(scene)?;
    let start = cube_start(&scene, cube)?;
    let pool = pool(threads)?;
    let (demo, ok) = py.detach(|| {
        pool.install(|| {
            let d = viewteach::teach::scripted_demos(&scene, &[start]).remove(0);
            let ok = viewteach::teach::demo_outcome(&scene, &d).success;
            (d, ok)
        })
    });
    if let Some(p) = out {
        demo.save(&p).map_err(err)?;
    }
    if !ok {
        return Err(PyValueError::new_err("the scripted demonstration did not succeed from this cube start"));
    }
    Ok(PyDemo { demo })
}

/// `viewteach train`: PCA + BPM on the demonstrations (paths or `Demo`s). With `out` and demos
/// given as paths this is the CLI's command itself (model file, eigen, reconstruction and
/// loss PNGs); with `Demo` objects only the model file is written. `epochs` fits exactly that
/// many epochs (the scene's `sl_epochs`, without its `sl_max_epochs` key check).
#[pyfunction]
#[pyo3(signature = (scene, demos, *, out=None, seed=0, epochs=None, threads=None))]
fn train(
    py: Python<'_>,
    scene: &str,
    demos: Vec<Bound<'_, PyAny>>,
    out: Option<PathBuf>,
    seed: u64,
    epochs: Option<usize>,
    threads: Option<usize>,
) -> PyResult<PyModel> {
    let mut scene = load_scene(scene)?;
    if let Some(e) = epochs {
        // Exactly the epochs asked for: no key check past them (`[learning] sl_max_epochs`).
        scene.trainer.sl_epochs = e;
        scene.supervised.max_epochs = None;
    }
    let mut paths = Vec::new();
    let mut objs = Vec::new();
    for d in &demos {
        if let Ok(d) = d.cast::<PyDemo>() {
            let demo = d.get().demo.clone();
            demo.check_matches(&scene, Path::new("<demo>")).map_err(err)?;
            let hash = viewteach::model::bytes_hash(&demo.to_bytes().map_err(err)?);
            objs.push(("<memory>".to_string(), demo, hash));
        } else {
            paths.push(d.extract::<PathBuf>()?);
        }
    }
    let pool = pool(threads)?;
    let model = py.detach(|| {
        pool.install(|| -> Result<Model, String> {
            if objs.is_empty()
                && let Some(o) = &out
            {
                return viewteach::commands::train(&scene, &paths, o, seed);
            }
            let mut all = viewteach::commands::load_demos(&scene, &paths)?;
            all.extend(objs);
            let m = viewteach::learn::train_supervised(&scene, &all, seed, |_, _| {})?.model;
            if let Some(o) = &out {
                m.save(o).map_err(|e| e.to_string())?;
            }
            Ok(m)
        })
    });
    Ok(PyModel { model: model.map_err(err)? })
}

fn report_dict<'py>(py: Python<'py>, r: &viewteach::learn::EpisodeReport) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", r.status.name())?;
    d.set_item("reached_goal", r.reached_goal())?;
    d.set_item("success", r.success)?;
    d.set_item("steps", r.steps)?;
    d.set_item("return", r.ret)?;
    d.set_item("final_distance", r.final_distance)?;
    let n = r.rows.len();
    let col = |f: &dyn Fn(&vt_learning::StepRow) -> f32| r.rows.iter().map(f).collect::<Vec<f32>>();
    d.set_item("reward", array(py, col(&|s| s.reward), &[n])?)?;
    d.set_item("d_image", array(py, col(&|s| s.d_image), &[n])?)?;
    d.set_item("d_hand", array(py, col(&|s| s.d_hand), &[n])?)?;
    d.set_item("value", array(py, col(&|s| s.value), &[n])?)?;
    d.set_item("dof", array(py, r.rows.iter().flat_map(|s| s.dof).collect(), &[n, 5])?)?;
    d.set_item("delta", array(py, r.rows.iter().flat_map(|s| s.delta).collect(), &[n, 5])?)?;
    d.set_item("cube", array(py, r.rows.iter().flat_map(|s| s.cube).collect(), &[n, 3])?)?;
    Ok(d)
}

/// `viewteach play`: the noise-free actor from the scene's start (or `cube`). Returns the
/// episode's outcome, its per-step arrays and its frames `[T, H, W]`; writes the CLI's step
/// CSV to `csv` when given.
#[pyfunction]
#[pyo3(signature = (model, *, scene=None, cube=None, csv=None, threads=None))]
fn play<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    scene: Option<&str>,
    cube: Option<Vec<f32>>,
    csv: Option<PathBuf>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, scene) = model_and_scene(model, scene)?;
    let start = cube_start(&scene, cube)?;
    let pool = pool(threads)?;
    let (reports, mut frames) = py.detach(|| pool.install(|| viewteach::learn::play(&scene, &m, &[start])));
    let r = &reports[0];
    if let Some(p) = csv {
        viewteach::commands::write_steps_csv(&p, &scene, r).map_err(err)?;
    }
    let d = report_dict(py, r)?;
    let f = frames.remove(0);
    let np = scene.camera.pixels();
    let t = f.len() / np;
    d.set_item("frames", array(py, f, &[t, scene.camera.height as usize, scene.camera.width as usize])?)?;
    Ok(d)
}

/// `viewteach eval` (without `--compare`): the noise-free actor from every start of a grid
/// (`"X0:X1:NX,S0:S1:NS"`, default the scene's), as arrays in grid order (x fastest); writes
/// `out/eval.csv` and `out/success-map.png` when `out` is given. With `shard="I/N"` (`eval
/// --shard`), only that shard's poses (`index`, ascending) and their part file in `out`
/// (`part`), which `merge` combines.
#[pyfunction]
#[pyo3(signature = (model, *, scene=None, grid=None, rl_start=None, out=None, threads=None, shard=None))]
#[allow(clippy::too_many_arguments, reason = "mirrors the Python keyword arguments one to one")]
fn evaluate<'py>(
    py: Python<'py>,
    model: &Bound<'py, PyAny>,
    scene: Option<&str>,
    grid: Option<&str>,
    rl_start: Option<[f32; 2]>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    shard: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let (m, scene) = model_and_scene(model, scene)?;
    let g = match grid {
        Some(s) => viewteach::eval::Grid::parse(s, scene.demo.second_axis()).map_err(err)?,
        None => viewteach::eval::Grid::default_for(&scene),
    };
    let pool = pool(threads)?;
    let d = PyDict::new(py);
    let (starts, reports) = match shard.map(viewteach::shard::Shard::parse).transpose().map_err(err)? {
        None => py.detach(|| pool.install(|| viewteach::commands::eval_grid(&m, &scene, &g, rl_start, out.as_deref()))).map_err(err)?,
        Some(s) => {
            let out = out.ok_or_else(|| PyValueError::new_err("shard: give out=, the folder of the part file"))?;
            let models = [(m.stage.as_str(), &m, "eval.csv")];
            let (part, mut r) =
                py.detach(|| pool.install(|| viewteach::shard::eval_shard(&scene, &g, &models, rl_start, s, &out))).map_err(err)?;
            let all = g.starts(&scene);
            let idx = s.poses(all.len());
            d.set_item("part", part)?;
            d.set_item("index", array(py, idx.iter().map(|&i| i as i64).collect(), &[idx.len()])?)?;
            (idx.iter().map(|&i| all[i]).collect(), r.remove(0))
        }
    };
    let n = starts.len();
    d.set_item("start", array(py, starts.iter().flat_map(|s| [s.x, s.y, s.yaw]).collect(), &[n, 3])?)?;
    d.set_item("shape", (g.s.2, g.x.2))?;
    d.set_item("reached_goal", array(py, reports.iter().map(|r| r.reached_goal()).collect(), &[n])?)?;
    d.set_item("success", array(py, reports.iter().map(|r| r.success).collect(), &[n])?)?;
    d.set_item("steps", array(py, reports.iter().map(|r| r.steps as i64).collect(), &[n])?)?;
    d.set_item("return", array(py, reports.iter().map(|r| r.ret).collect(), &[n])?)?;
    d.set_item("final_distance", array(py, reports.iter().map(|r| r.final_distance).collect(), &[n])?)?;
    d.set_item("status", reports.iter().map(|r| r.status.name()).collect::<Vec<_>>())?;
    Ok(d)
}

/// `viewteach rl`: RL from a supervised model file, `algo="paper"` (eqs. 4–16) or `"vsil"`
/// (view-based self-imitation over a distribution of starts) (the CLI's command:
/// checkpoints, logs and models in `out`). Ctrl-C in Python does not reach the engine while
/// it runs; the run stops at N_max (or at the first success with `until_success`).
#[pyfunction]
#[pyo3(signature = (model, out, *, scene=None, start=None, episodes=None, learners=16, seed=1, schedule="normalised",
                    until_success=false, resume=false, demos=None, checkpoint_every=50, threads=None,
                    algo="paper", components=None, per_round=8, shard=None, demo_share=None))]
#[allow(clippy::too_many_arguments, reason = "mirrors the Python keyword arguments one to one")]
fn rl<'py>(
    py: Python<'py>,
    model: PathBuf,
    out: PathBuf,
    scene: Option<PathBuf>,
    start: Option<[f32; 2]>,
    episodes: Option<usize>,
    learners: usize,
    seed: u64,
    schedule: &str,
    until_success: bool,
    resume: bool,
    demos: Option<Vec<PathBuf>>,
    checkpoint_every: usize,
    threads: Option<usize>,
    algo: &str,
    components: Option<&str>,
    per_round: usize,
    shard: Option<&str>,
    demo_share: Option<f32>,
) -> PyResult<Bound<'py, PyDict>> {
    let algo = match algo {
        "paper" => viewteach::commands::Algo::Paper,
        "vsil" => viewteach::commands::Algo::Vsil,
        other => return Err(PyValueError::new_err(format!("algo: `{other}` is not `paper` or `vsil`"))),
    };
    let components = components.map(viewteach::sil::Components::parse).transpose().map_err(PyValueError::new_err)?;
    let schedule = vt_learning::explore::EpisodeNoiseSchedule::parse(schedule)
        .ok_or_else(|| PyValueError::new_err(format!("schedule: `{schedule}` is not `normalised` or `printed`")))?;
    let args = viewteach::commands::RlArgs {
        model,
        scene,
        start,
        episodes,
        learners,
        seed,
        schedule,
        until_success,
        resume,
        out,
        demos: demos.unwrap_or_default(),
        checkpoint_every,
        algo,
        components,
        per_round,
        demo_share,
        shard: shard.map(viewteach::shard::Shard::parse).transpose().map_err(err)?,
    };
    let pool = pool(threads)?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    let s = py.detach(|| pool.install(|| viewteach::commands::rl_cmd(&args, &stop))).map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("p", s.p)?;
    d.set_item("t_run", s.t_run)?;
    d.set_item("wall", s.wall)?;
    d.set_item("episodes_run", s.episodes_run)?;
    d.set_item("success_from_rl_start", s.learners.iter().map(|l| l.0).collect::<Vec<_>>())?;
    d.set_item("success_from_demo_start", s.learners.iter().map(|l| l.1).collect::<Vec<_>>())?;
    d.set_item("stopped", s.learners.iter().map(|l| l.2.clone()).collect::<Vec<_>>())?;
    d.set_item("view_based_goal_from_rl_start", s.view_goal.clone())?;
    Ok(d)
}

/// `viewteach merge`: combines the parts of a sharded `evaluate` / `rl` (folders of eval part
/// files, or RL shard folders) into `out`, as one process would have written it; returns the
/// CLI's line saying what was merged.
#[pyfunction]
fn merge(py: Python<'_>, parts: Vec<PathBuf>, out: PathBuf) -> PyResult<String> {
    py.detach(|| viewteach::shard::merge(&parts, &out)).map_err(err)
}

/// The native batched environment behind `viewteach.VectorEnv` (see its docs).
#[pyclass(name = "_VecEnv", module = "viewteach")]
struct PyVecEnv {
    /// Locked only while stepping (the class must be `Sync`; a world is not).
    env: Mutex<VecEnv>,
    out: Mutex<EnvOutput>,
    pool: rayon::ThreadPool,
    n: usize,
    a: usize,
    hw: (usize, usize),
}

type Scores<'py> = Option<Bound<'py, PyArrayDyn<f32>>>;
type StepResult<'py> = (
    Bound<'py, PyArrayDyn<u8>>,
    Scores<'py>,
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArrayDyn<bool>>,
    Bound<'py, PyArrayDyn<bool>>,
    Bound<'py, PyDict>,
);

impl PyVecEnv {
    fn info<'py>(&self, py: Python<'py>, o: &EnvOutput) -> PyResult<Bound<'py, PyDict>> {
        let n = self.n;
        let d = PyDict::new(py);
        let mask = || array(py, vec![true; n], &[n]);
        let put = |k: &str, v: Bound<'py, PyAny>| -> PyResult<()> {
            d.set_item(k, v)?;
            d.set_item(format!("_{k}"), mask()?)
        };
        put("cube_pose", array(py, o.cube.iter().flatten().copied().collect(), &[n, 7])?.into_any())?;
        put("hand_dof", array(py, o.dof.iter().flatten().copied().collect(), &[n, 5])?.into_any())?;
        put("success", array(py, o.success.clone(), &[n])?.into_any())?;
        put("cube_distance", array(py, o.cube_distance.clone(), &[n])?.into_any())?;
        put("d_image", array(py, o.d_image.clone(), &[n])?.into_any())?;
        put("d_hand", array(py, o.d_hand.clone(), &[n])?.into_any())?;
        put("t", array(py, o.t.iter().map(|t| *t as i64).collect(), &[n])?.into_any())?;
        put("aborted", array(py, o.aborted.clone(), &[n])?.into_any())?;
        put("start", array(py, o.start.iter().flat_map(|s| [s.x, s.y, s.yaw]).collect(), &[n, 3])?.into_any())?;
        Ok(d)
    }

    /// The environment's frames copied into a fresh buffer that numpy then owns (one copy, no
    /// zero-fill: the returned array stays valid whatever the next step does).
    fn frames_copy(env: &VecEnv) -> (Vec<u8>, Option<Vec<f32>>) {
        let f = env.frames();
        let mut v = Vec::with_capacity(f.len());
        v.extend_from_slice(f);
        (v, env.scores().map(<[f32]>::to_vec))
    }

    fn scores<'py>(&self, py: Python<'py>, s: Option<Vec<f32>>) -> PyResult<Scores<'py>> {
        s.map(|v| {
            let k = v.len() / self.n;
            array(py, v, &[self.n, k])
        })
        .transpose()
    }

    fn obs<'py>(&self, py: Python<'py>, v: Vec<u8>) -> PyResult<Bound<'py, PyArrayDyn<u8>>> {
        array(py, v, &[self.n, self.hw.0, self.hw.1])
    }
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (scene, num_envs, *, starts=None, seed=None, threads=None, model=None, demo=None, scores=false))]
    #[allow(clippy::too_many_arguments, reason = "mirrors the Python keyword arguments one to one")]
    fn new(
        py: Python<'_>,
        scene: &str,
        num_envs: usize,
        starts: Option<Vec<f32>>,
        seed: Option<u64>,
        threads: Option<usize>,
        model: Option<Bound<'_, PyAny>>,
        demo: Option<Bound<'_, PyAny>>,
        scores: bool,
    ) -> PyResult<Self> {
        let scene_v = load_scene(scene)?;
        let starts = match starts {
            None => Starts::Region,
            Some(v) => Starts::Fixed(starts_from(v, num_envs)?),
        };
        let pool = pool(threads)?;
        let model = model.map(|m| model_and_scene(&m, Some(scene)).map(|(m, _)| m)).transpose()?;
        let pca = match (&model, scores) {
            (Some(m), true) => Some(m.pca.clone()),
            (None, true) => return Err(PyValueError::new_err("PCA scores need a model (model=...)")),
            (_, false) => None,
        };
        let goal = match (model, demo) {
            (Some(_), Some(_)) => return Err(PyValueError::new_err("give a model or a demo for the goal, not both")),
            (Some(m), None) => Goal::from_model(&m),
            (None, Some(d)) => {
                let d = match d.cast::<PyDemo>() {
                    Ok(d) => d.get().demo.clone(),
                    Err(_) => {
                        let p: PathBuf = d.extract()?;
                        Demo::load(&p).map_err(err)?
                    }
                };
                d.check_matches(&scene_v, Path::new("<demo>")).map_err(err)?;
                Goal::from_demo(&d)
            }
            (None, None) => py.detach(|| pool.install(|| Goal::scripted(&scene_v))),
        };
        let seed = seed.unwrap_or_else(|| {
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
        });
        let env = py
            .detach(|| {
                pool.install(|| {
                    let e = VecEnv::new(&scene_v, num_envs, goal, starts, seed)?;
                    match pca {
                        Some(p) => e.with_scores(p),
                        None => Ok(e),
                    }
                })
            })
            .map_err(err)?;
        let (a, hw) = (env.active().len(), env.image_size());
        Ok(PyVecEnv { env: Mutex::new(env), out: Mutex::new(EnvOutput::new(num_envs)), pool, n: num_envs, a, hw })
    }

    /// Starts new episodes (all, or those of `mask`); `starts` (`[3]` or `[B, 3]` rows of x, y,
    /// yaw) replaces the start rule first, `region=True` returns to drawing starts.
    #[pyo3(signature = (*, seed=None, mask=None, starts=None, region=false))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        mask: Option<Vec<bool>>,
        starts: Option<Vec<f32>>,
        region: bool,
    ) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, Scores<'py>, Bound<'py, PyDict>)> {
        let rule = match (starts, region) {
            (Some(v), _) => Some(Starts::Fixed(starts_from(v, self.n)?)),
            (None, true) => Some(Starts::Region),
            (None, false) => None,
        };
        let (obs, scores) = py
            .detach(|| {
                let mut env = self.env.lock().expect("environment lock");
                let mut out = self.out.lock().expect("output lock");
                if let Some(r) = rule {
                    env.set_starts(r)?;
                }
                let (env, out): (&mut VecEnv, &mut EnvOutput) = (&mut env, &mut out);
                self.pool.install(|| env.reset(seed, mask.as_deref(), out).map(|_| Self::frames_copy(env)))
            })
            .map_err(err)?;
        let out = self.out.lock().expect("output lock");
        Ok((self.obs(py, obs)?, self.scores(py, scores)?, self.info(py, &out)?))
    }

    /// One step of every episode: `actions` float32 `[B, A]` in key presses.
    fn step<'py>(&self, py: Python<'py>, actions: PyReadonlyArrayDyn<'py, f32>) -> PyResult<StepResult<'py>> {
        if actions.shape() != [self.n, self.a] {
            return Err(PyValueError::new_err(format!(
                "actions have shape {:?}, expected (num_envs, active DOFs) = ({}, {})",
                actions.shape(),
                self.n,
                self.a
            )));
        }
        let acts = actions.to_vec().map_err(err)?;
        let (obs, scores) = py
            .detach(|| {
                let mut env = self.env.lock().expect("environment lock");
                let mut out = self.out.lock().expect("output lock");
                let (env, out): (&mut VecEnv, &mut EnvOutput) = (&mut env, &mut out);
                self.pool.install(|| env.step(&acts, out).map(|_| Self::frames_copy(env)))
            })
            .map_err(err)?;
        let out = self.out.lock().expect("output lock");
        let n = self.n;
        Ok((
            self.obs(py, obs)?,
            self.scores(py, scores)?,
            array(py, out.reward.clone(), &[n])?,
            array(py, out.terminated.clone(), &[n])?,
            array(py, out.truncated.clone(), &[n])?,
            self.info(py, &out)?,
        ))
    }

    /// Number of episodes.
    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }
    /// (height, width).
    #[getter]
    fn image_size(&self) -> (usize, usize) {
        self.hw
    }
    /// Facts of the scene and goal: active DOFs, increments, t_max, r_goal, r_fail, names.
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = self.env.lock().expect("environment lock");
        let d = PyDict::new(py);
        d.set_item("active", env.active().iter().map(|x| x.name()).collect::<Vec<_>>())?;
        d.set_item("increment", env.increment().to_vec())?;
        d.set_item("t_max", env.t_max())?;
        d.set_item("r_goal", env.r_goal())?;
        d.set_item("r_fail", env.r_fail())?;
        d.set_item("scene_name", env.scene().meta.name.clone())?;
        d.set_item("scene_path", env.scene().path.display().to_string())?;
        d.set_item("task", env.scene().meta.task.name())?;
        d.set_item("control_dt", env.scene().physics.control_dt())?;
        d.set_item("threads", self.pool.current_num_threads())?;
        d.set_item("n_pc", env.n_pc())?;
        let g = env.goal();
        d.set_item("goal_image", array(py, g.image.clone(), &[self.hw.0, self.hw.1])?)?;
        d.set_item("hand_goal", g.hand.to_vec())?;
        Ok(d)
    }
}

/// The native module.
#[pymodule]
fn _viewteach(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyDemo>()?;
    m.add_class::<PyModel>()?;
    m.add_function(wrap_pyfunction!(check_scene, m)?)?;
    m.add_function(wrap_pyfunction!(bundled_scene, m)?)?;
    m.add_function(wrap_pyfunction!(scripted_demo, m)?)?;
    m.add_function(wrap_pyfunction!(train, m)?)?;
    m.add_function(wrap_pyfunction!(play, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(rl, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    Ok(())
}
