//! Checks of every argument before any work starts (issue 20): numbers finite, counts ≥ 1
//! (clap's value parsers), cube starts on the table and clear of the hand (one rule,
//! [`commands::check_start`]), outputs never the same file as an input, never over an existing
//! file of another kind and never into a folder holding other files unless `--force`. A refusal
//! is exit 2 and names the flag and the file(s). `check` reads files only (the fuzz target
//! `fuzz/fuzz_targets/cli.rs` calls it on random argument vectors); the only writes here are
//! [`mark_out_dir`] and `viewteach scenes --write`, which `run` calls after the checks.

use std::path::{Path, PathBuf};

use viewteach::commands;
use viewteach::io::{FileKind, same_file, sniff};
use viewteach::scene::{BUNDLED, DEFAULT_SCENE, Scene, SceneSource, bundled_named, resolve};

use super::{Cli, Cmd, StartArgs, start_at};

/// No notes on stderr (set by the fuzz entry).
pub static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// A refusal: the exit code (2: an argument; 1: a file could not be used) and the message.
pub struct Fail {
    /// Process exit code.
    pub code: u8,
    /// What is wrong, naming the flag or file.
    pub msg: String,
}

impl From<String> for Fail {
    fn from(msg: String) -> Fail {
        Fail { code: 1, msg }
    }
}

fn usage(msg: String) -> Fail {
    Fail { code: 2, msg }
}

/// A scene argument as an input path: `None` for a bundled scene (no file to protect).
fn scene_file(arg: Option<&Path>) -> Option<PathBuf> {
    let p = arg.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
    match resolve(&p) {
        SceneSource::File => Some(p),
        SceneSource::Bundled(_) => None,
    }
}

/// Loads a scene argument, saying on stderr when a bundled scene is used, or when a file of a
/// bundled scene's name exists and is used instead of it.
fn load_scene(arg: Option<&Path>) -> Result<Scene, Fail> {
    let p = arg.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from(DEFAULT_SCENE));
    let quiet = QUIET.load(std::sync::atomic::Ordering::Relaxed);
    match (resolve(&p), bundled_named(&p)) {
        _ if quiet => {}
        (SceneSource::Bundled(b), _) if arg.is_some() || p.to_str() != Some(DEFAULT_SCENE) => {
            let what = if p.is_dir() { "is a folder here" } else { "no such file here" };
            eprintln!("note: {}: {what}, so the bundled scene `{}` is used", p.display(), b.name)
        }
        (SceneSource::Bundled(b), _) => eprintln!("note: no {DEFAULT_SCENE} here: using the bundled scene `{}`", b.name),
        (SceneSource::File, Some(b)) => {
            eprintln!("note: `{}` is a file here and is used; the bundled scene of that name is `bundled:{}`", p.display(), b.name)
        }
        _ => {}
    }
    Scene::load(&p).map_err(|e| Fail::from(e.to_string()))
}

/// Refuses writing `out` (given by `flag`, a file of `kind`) when it is the same file as one of
/// `inputs` (flag, path), when it is a folder, or when it holds a file of another kind and
/// `force` is not set.
fn output(flag: &str, out: &Path, kind: FileKind, inputs: &[(&str, PathBuf)], force: bool) -> Result<(), Fail> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    for (iflag, inp) in inputs {
        if same_file(out, inp) || abs(out) == abs(inp) {
            return Err(usage(format!(
                "{flag} {} is the same file as the input {iflag} {}: refusing to overwrite an input",
                out.display(),
                inp.display()
            )));
        }
    }
    if std::fs::metadata(out).is_ok_and(|m| m.is_dir()) {
        return Err(usage(format!("{flag} {}: is a folder; give a file name", out.display())));
    }
    match sniff(out) {
        Some(k) if k != kind && !force => Err(usage(format!(
            "{flag} {}: an existing {} is there; refusing to write a {} over it (pass --force to replace it)",
            out.display(),
            k.name(),
            kind.name()
        ))),
        _ => Ok(()),
    }
}

/// Refuses two outputs of one command that name the same file.
fn distinct(outs: &[(&str, &Path)]) -> Result<(), Fail> {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    for (i, (fa, a)) in outs.iter().enumerate() {
        for (fb, b) in &outs[i + 1..] {
            if abs(a) == abs(b) || same_file(a, b) {
                return Err(usage(format!("{fa} {} and {fb} {} name the same file", a.display(), b.display())));
            }
        }
    }
    Ok(())
}

/// Output folders and what the tool writes into them.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum OutDir {
    /// `viewteach rl --out`.
    Rl,
    /// `viewteach eval --out`.
    Eval,
    /// `viewteach reproduce --out`.
    Reproduce,
}

/// The marker file naming the command that made an output folder, so that a re-run (`rl
/// --resume`, `reproduce` again, `eval` again) recognises its own folder.
pub const MARKER: &str = ".viewteach-output";

impl OutDir {
    fn name(self) -> &'static str {
        match self {
            OutDir::Rl => "rl",
            OutDir::Eval => "eval",
            OutDir::Reproduce => "reproduce",
        }
    }

    /// Whether the command writes a file of this name directly in the folder.
    fn writes(self, name: &str) -> bool {
        let learner =
            |ext: &str| name.strip_prefix("learner-").and_then(|r| r.strip_suffix(ext)).is_some_and(|n| n.parse::<usize>().is_ok());
        match self {
            OutDir::Rl => {
                learner(".model")
                    || learner(".csv")
                    || ["checkpoint.safetensors", "learning-curve.png", "timing.md", "summary.md", "summary.json"].contains(&name)
            }
            OutDir::Eval => {
                ["eval.csv", "eval-compare.csv", "success-map.png"].contains(&name) || viewteach::shard::is_eval_part_name(name)
            }
            OutDir::Reproduce => name == "README.md",
        }
    }
}

/// Refuses an output folder that exists as a file, or holds files (other than this command's
/// own earlier output, recognised by [`MARKER`] or, for `rl`, a checkpoint) unless `force`; and
/// an input that lies in the folder under a name the command writes there.
fn out_dir(dir: &Path, kind: OutDir, inputs: &[(&str, PathBuf)], force: bool) -> Result<(), Fail> {
    if let Ok(md) = std::fs::metadata(dir) {
        if !md.is_dir() {
            return Err(usage(format!("--out {}: exists and is not a folder", dir.display())));
        }
        let marker = viewteach::io::read_bounded(&dir.join(MARKER), 64, "a marker").ok();
        let mut others: Vec<String> = std::fs::read_dir(dir)
            .map_err(|e| usage(format!("--out {}: {e}", dir.display())))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != MARKER)
            .collect();
        // Its own folder: the marker, an RL checkpoint, or (rl, eval: folders `reproduce` made,
        // which carry no marker) nothing but the files the command itself writes there. Not for
        // `reproduce`, whose README.md is too common a name to claim.
        let ours = marker.is_some_and(|m| m.trim_ascii() == kind.name().as_bytes())
            || (kind == OutDir::Rl && dir.join("checkpoint.safetensors").is_file())
            || (kind != OutDir::Reproduce && others.iter().all(|n| kind.writes(n)));
        if !others.is_empty() && !ours && !force {
            others.sort();
            let n = others.len();
            others.truncate(3);
            return Err(usage(format!(
                "--out {}: the folder holds {n} entr{} not written by `viewteach {}` ({}{}); choose a new or empty folder, or pass --force to write among them",
                dir.display(),
                if n == 1 { "y" } else { "ies" },
                kind.name(),
                others.join(", "),
                if n > 3 { ", …" } else { "" }
            )));
        }
    }
    for (iflag, inp) in inputs {
        let parent = inp.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let name = inp.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if same_file(parent, dir) && kind.writes(&name) {
            return Err(usage(format!(
                "the input {iflag} {} lies in --out {}, where `viewteach {}` writes {name}: refusing to overwrite an input",
                inp.display(),
                dir.display(),
                kind.name()
            )));
        }
    }
    Ok(())
}

/// The output kind of `viewteach merge PARTS`: eval parts give an eval folder, RL shards an
/// RL run folder ([`viewteach::shard::find_parts`], whose refusals name the input).
pub fn merge_kind(parts: &[PathBuf]) -> Result<OutDir, Fail> {
    match viewteach::shard::find_parts(parts).map_err(usage)? {
        viewteach::shard::Parts::Eval(_) => Ok(OutDir::Eval),
        viewteach::shard::Parts::Rl(_) => Ok(OutDir::Rl),
    }
}

/// Creates an output folder and marks it as `kind`'s (after [`check`] accepted it).
pub fn mark_out_dir(dir: &Path, kind: OutDir) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let m = dir.join(MARKER);
    if !m.exists() {
        viewteach::io::write_atomic(&m, format!("{}\n", kind.name()).as_bytes()).map_err(|e| format!("{}: {e}", m.display()))?;
    }
    Ok(())
}

/// `out`, or the first of `STEM-1.EXT`, `STEM-2.EXT`, … that does not exist: `teach` never
/// overwrites an existing demonstration (or any other file).
pub fn unused_name(out: &Path) -> PathBuf {
    if std::fs::symlink_metadata(out).is_err() {
        return out.to_path_buf();
    }
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = out.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    let p =
        (1..).map(|i| out.with_file_name(format!("{stem}-{i}{ext}"))).find(|p| std::fs::symlink_metadata(p).is_err()).expect("a free name");
    eprintln!("note: {} exists; this demonstration will be saved as {}", out.display(), p.display());
    p
}

/// A cube start given by `flag` against the scene: the shared rule of [`commands::check_start`].
fn start(scene: &Scene, cube: Option<[f32; 2]>, flag: &str) -> Result<(), Fail> {
    match cube {
        Some(_) => commands::check_start(scene, start_at(scene, cube), flag).map_err(usage),
        None => Ok(()),
    }
}

/// Every check of `cli` that can be made before work starts.
pub fn check(cli: &Cli) -> Result<(), Fail> {
    let force = cli.force;
    match cli.threads {
        Some(0) => return Err(usage("--threads: must be at least 1".into())),
        Some(t) if t > 1024 => return Err(usage(format!("--threads {t}: at most 1024"))),
        _ => {}
    }
    match &cli.cmd {
        Cmd::Scenes { .. } | Cmd::Check { .. } | Cmd::Replay { .. } | Cmd::Inspect { .. } | Cmd::Soak(_) | Cmd::Bench { .. } => {}
        Cmd::Render { scene, cube, out, .. } => {
            let s = load_scene(scene.as_deref())?;
            start(&s, *cube, "--cube")?;
            output("--out", out, FileKind::Png, &scene_in(scene), force)?;
        }
        Cmd::Demo { scene, start: StartArgs { cube, .. }, out, .. } => {
            // (--yaw is checked by the command itself.)
            let s = load_scene(scene.as_deref())?;
            start(&s, *cube, "--cube")?;
            // A folder (existing, or a path ending in `/`) gets the next numbered file
            // (`commands::demo_out_path`), which never exists yet: nothing to refuse.
            if !commands::is_demo_folder(out) {
                output("--out", out, FileKind::Demo, &scene_in(scene), force)?;
            }
        }
        Cmd::Teach { scene, cube, .. } => {
            let s = load_scene(scene.as_deref())?;
            start(&s, *cube, "--cube")?;
        }
        Cmd::Show { demo, gif, strip, .. } => check_show(demo, gif, strip, force)?,
        Cmd::Train { scene, demos, out, .. } => check_train(scene, demos, out, force)?,
        Cmd::Play { model, scene, start: StartArgs { cube, .. }, gif, strip, csv } => {
            check_play(model, scene, *cube, [gif, strip, csv], force)?
        }
        Cmd::Calibrate { scene, demos, write, .. } => {
            if *write && matches!(resolve(scene), SceneSource::Bundled(_)) {
                return Err(usage(format!(
                    "--write: {} is a bundled scene, built into the program; write a copy with `viewteach scenes --write DIR` and calibrate that",
                    scene.display()
                )));
            }
            for d in demos {
                if same_file(d, scene) {
                    return Err(usage(format!("--demos {} is the scene file {}", d.display(), scene.display())));
                }
            }
        }
        Cmd::Rl(a) => check_rl(&a.model, &a.scene, a.start, a.resume, &a.demos, &a.out, force)?,
        Cmd::Merge { parts, out } => {
            let kind = merge_kind(parts)?;
            if kind == OutDir::Rl
                && let Some(p) = parts.iter().find(|p| same_file(p, out))
            {
                return Err(usage(format!("--out {}: is the RL shard folder {}; merge into another folder", out.display(), p.display())));
            }
            out_dir(out, kind, &[], force)?;
        }
        Cmd::Eval { model, scene, grid, compare, out, .. } => check_eval(model, scene, grid, compare, out, force)?,
        Cmd::DistancePlot { scene, out } => {
            load_scene(scene.as_deref())?;
            let csv = out.with_extension("csv");
            output("--out", out, FileKind::Png, &scene_in(scene), force)?;
            output("--out (its CSV)", &csv, FileKind::Csv, &scene_in(scene), force)?;
            distinct(&[("--out", out), ("--out (its CSV)", &csv)])?;
        }
        Cmd::Reproduce { out, .. } => {
            let inputs: Vec<(&str, PathBuf)> =
                BUNDLED.iter().filter_map(|b| scene_file(Some(Path::new(&format!("scenes/{}", b.file)))).map(|p| ("scene", p))).collect();
            out_dir(out, OutDir::Reproduce, &inputs, force)?;
        }
        Cmd::Ablate { scene, out, .. } => {
            let inputs: Vec<(&str, PathBuf)> = scene_in(&Some(scene.clone()));
            out_dir(out, OutDir::Reproduce, &inputs, force)?;
        }
    }
    Ok(())
}

/// The scene file among a command's inputs (none for a bundled scene).
fn scene_in(arg: &Option<PathBuf>) -> Vec<(&'static str, PathBuf)> {
    scene_file(arg.as_deref()).map(|p| ("SCENE", p)).into_iter().collect()
}

/// `show`: the GIF and the filmstrip are new files, not the demonstration, not each other.
fn check_show(demo: &Path, gif: &Option<PathBuf>, strip: &Option<PathBuf>, force: bool) -> Result<(), Fail> {
    let inputs = [("DEMO", demo.to_path_buf())];
    if let Some(g) = gif {
        output("--gif", g, FileKind::Gif, &inputs, force)?;
    }
    if let Some(s) = strip {
        output("--strip", s, FileKind::Png, &inputs, force)?;
    }
    if let (Some(g), Some(s)) = (gif, strip) {
        distinct(&[("--gif", g), ("--strip", s)])?;
    }
    Ok(())
}

/// `train`: the scene loads; the model and its three images are new files, not an input.
fn check_train(scene: &Option<PathBuf>, demos: &[PathBuf], out: &Path, force: bool) -> Result<(), Fail> {
    load_scene(scene.as_deref())?;
    let mut inputs = scene_in(scene);
    inputs.extend(demos.iter().map(|d| ("--demos", d.clone())));
    output("--out", out, FileKind::Model, &inputs, force)?;
    let stem = out.with_extension("");
    let mut outs: Vec<(&str, PathBuf)> = vec![("--out", out.to_path_buf())];
    for suffix in ["eigen", "recon", "loss"] {
        let p = PathBuf::from(format!("{}-{suffix}.png", stem.display()));
        output("--out (its image)", &p, FileKind::Png, &inputs, force)?;
        outs.push(("--out (its image)", p));
    }
    distinct(&outs.iter().map(|(f, p)| (*f, p.as_path())).collect::<Vec<_>>())?;
    Ok(())
}

/// `play`: the model and scene load, the start is clear of the hand, the outputs are new files.
fn check_play(
    model: &Path,
    scene: &Option<PathBuf>,
    cube: Option<[f32; 2]>,
    files: [&Option<PathBuf>; 3],
    force: bool,
) -> Result<(), Fail> {
    let [gif, strip, csv] = files;
    let (_, s) = commands::model_and_scene(model, scene.as_deref())?;
    start(&s, cube, "--cube")?;
    let mut inputs = vec![("MODEL", model.to_path_buf())];
    inputs.extend(scene.as_ref().and_then(|p| scene_file(Some(p))).map(|p| ("SCENE", p)));
    let csv = csv.clone().unwrap_or_else(|| commands::default_play_csv(model));
    output("--csv", &csv, FileKind::Csv, &inputs, force)?;
    let mut outs = vec![("--csv", csv.as_path())];
    if let Some(g) = gif {
        output("--gif", g, FileKind::Gif, &inputs, force)?;
        outs.push(("--gif", g));
    }
    if let Some(st) = strip {
        output("--strip", st, FileKind::Png, &inputs, force)?;
        outs.push(("--strip", st));
    }
    distinct(&outs)?;
    Ok(())
}

/// `rl`: the model, scene and demonstrations load, the start is clear, the run folder is ours.
fn check_rl(
    model: &Path,
    scene: &Option<PathBuf>,
    st: Option<[f32; 2]>,
    resume: bool,
    demos: &[PathBuf],
    out: &Path,
    force: bool,
) -> Result<(), Fail> {
    let (m, s) = commands::model_and_scene(model, scene.as_deref())?;
    // The demonstrations are read here too, so that a bad one is refused before the run
    // folder is made.
    let paths: Vec<PathBuf> = if demos.is_empty() { m.demos.iter().map(|(p, _)| PathBuf::from(p)).collect() } else { demos.to_vec() };
    commands::load_demos(&s, &paths).map_err(|e| format!("{e} (the RL retraining needs the demonstrations; pass --demos)"))?;
    if !resume {
        start(&s, st, "--start")?;
    }
    let mut inputs = vec![("MODEL", model.to_path_buf())];
    inputs.extend(scene.as_ref().and_then(|p| scene_file(Some(p))).map(|p| ("SCENE", p)));
    inputs.extend(demos.iter().map(|d| ("--demos", d.clone())));
    out_dir(out, OutDir::Rl, &inputs, force)?;
    if resume && !viewteach::rl::checkpoint_path(out).is_file() {
        return Err(usage(format!("--resume: {} holds no checkpoint to continue", viewteach::rl::checkpoint_path(out).display())));
    }
    Ok(())
}

/// `eval`: the models and scene load, every grid pose is clear, the folder is ours.
fn check_eval(
    model: &Path,
    scene: &Option<PathBuf>,
    grid: &Option<String>,
    compare: &Option<PathBuf>,
    out: &Path,
    force: bool,
) -> Result<(), Fail> {
    let (_, s) = commands::model_and_scene(model, scene.as_deref())?;
    if let Some(g) = grid {
        let g = viewteach::eval::Grid::parse(g, s.demo.second_axis()).map_err(usage)?;
        for st in g.starts(&s) {
            commands::check_start(&s, st, "--grid").map_err(usage)?;
        }
    }
    let mut inputs = vec![("MODEL", model.to_path_buf())];
    inputs.extend(scene.as_ref().and_then(|p| scene_file(Some(p))).map(|p| ("SCENE", p)));
    inputs.extend(compare.iter().map(|c| ("--compare", c.clone())));
    if let Some(c) = compare {
        commands::model_and_scene(c, Some(&s.path)).or_else(|_| commands::model_and_scene(c, None))?;
    }
    out_dir(out, OutDir::Eval, &inputs, force)?;
    Ok(())
}

/// `viewteach scenes [--write DIR]`.
pub fn scenes(write: Option<&Path>, force: bool) -> Result<(), String> {
    match write {
        None => {
            println!("{:<12} {:<11} description", "name", "task");
            for b in BUNDLED {
                let s = Scene::load(format!("bundled:{}", b.name)).map_err(|e| e.to_string())?;
                println!("{:<12} {:<11} {}", b.name, format!("{:?}", s.meta.task), b.about);
            }
            println!("(use a name wherever a scene file is asked for; a file of that name in the current folder wins)");
            Ok(())
        }
        Some(dir) => {
            if std::fs::metadata(dir).is_ok_and(|m| !m.is_dir()) {
                return Err(format!("--write {}: exists and is not a folder", dir.display()));
            }
            for b in BUNDLED {
                let p = dir.join(b.file);
                if std::fs::symlink_metadata(&p).is_ok() && !force {
                    return Err(format!("--write: {} exists; refusing to replace it (pass --force)", p.display()));
                }
            }
            for b in BUNDLED {
                let p = dir.join(b.file);
                viewteach::io::write_atomic(&p, b.text.as_bytes()).map_err(|e| format!("{}: {e}", p.display()))?;
                println!("wrote {} ({})", p.display(), b.about);
            }
            Ok(())
        }
    }
}
