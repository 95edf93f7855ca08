//! Shards of the two embarrassingly parallel jobs, and their merge (issue 19): `eval --shard
//! I/N` evaluates the poses `i ≡ I (mod N)` of the grid (strided, so that slow and fast rows
//! of the grid spread over the shards) and writes one part file; `rl --shard I/N` runs the
//! contiguous block of learners `⌊I K / N⌋ .. ⌊(I + 1) K / N⌋` of a K-learner run (learner k
//! uses seed + k, so they are the learners of the whole run). `viewteach merge DIR...`
//! ([`merge`]) writes from the parts exactly what one process would have written: for eval the
//! same `eval.csv` and `success-map.png` bytes; for RL the same `learner-K.model` and
//! `learner-K.csv` (wall-time column aside) and the run's summary, learning curve and timing
//! over all learners ([`crate::run_report::write_summary`]).
//!
//! This module owns the [`Shard`] type, the partitions, the eval part file ([`EvalPart`]) and
//! the merge. It runs no episode itself and schedules nothing: Ray, Slurm or a shell loop
//! start the shards (python/viewteach/ray.rs, scripts/slurm/).
//!
//! **Restartable**: an eval part is one file written atomically (a rerun replaces it whole);
//! an RL shard removes its `summary.json`, the part's completion mark, before it starts and
//! writes it last, so a folder whose shard was killed is not merged.
//!
//! Why one process per shard of work and not a scheduler of our own: the issue asks for an
//! existing distributed engine; the shard boundary is the CLI (or the same function in the
//! Python package), which any of them can run.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vt_physics::CubeStart;

use crate::eval::{Cell, Grid};
use crate::model::{Model, bytes_hash};
use crate::rl::{EpisodeEnd, EpisodeLog, Timing};
use crate::run_report::{Judged, LEARNER_CSV_HEADER, LearnerLog, RlSummary, RunFacts, SummaryFile};
use crate::scene::{Scene, SecondAxis};

/// Shard `index` of `count` (0-based: `--shard 0/4` … `--shard 3/4`, as Slurm's
/// `SLURM_ARRAY_TASK_ID` of `--array=0-3`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Shard {
    /// I, 0 ≤ I < N.
    pub index: usize,
    /// N ≥ 1.
    pub count: usize,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// Parses `I/N` (0 ≤ I < N ≤ 100,000).
    pub fn parse(s: &str) -> Result<Shard, String> {
        let bad = || format!("--shard `{s}`: expected I/N with 0 ≤ I < N, e.g. 0/4 … 3/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = i.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count || count > 100_000 {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }

    /// The pose indices of this shard among `n` poses: `i ≡ I (mod N)`, ascending.
    pub fn poses(&self, n: usize) -> Vec<usize> {
        (self.index..n).step_by(self.count).collect()
    }

    /// The learners of this shard among `k`: a contiguous block, empty when N > K.
    pub fn learners(&self, k: usize) -> std::ops::Range<usize> {
        self.index * k / self.count..(self.index + 1) * k / self.count
    }
}

/// The format name in every eval part file.
pub const EVAL_PART_FORMAT: &str = "viewteach-eval-part-1";

/// The file name of eval shard `s`: `eval-part-I-of-N.json`.
pub fn eval_part_name(s: Shard) -> String {
    format!("eval-part-{}-of-{}.json", s.index, s.count)
}

/// Whether `name` is the name of an eval part file.
pub fn is_eval_part_name(name: &str) -> bool {
    name.strip_prefix("eval-part-")
        .and_then(|r| r.strip_suffix(".json"))
        .and_then(|r| r.split_once("-of-"))
        .is_some_and(|(i, n)| i.parse::<usize>().is_ok() && n.parse::<usize>().is_ok())
}

/// One pose's row of an eval part: its index in the grid, its `eval.csv` line and its cell.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartRow {
    /// Index into the grid's starts (row-major, x fastest).
    pub index: usize,
    /// The line of `eval.csv` (without the newline).
    pub line: String,
    /// Success by the true state.
    pub success: bool,
    /// View-based goal reached.
    pub view_goal: bool,
}

/// One model's rows of an eval part.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartPanel {
    /// Its title on the success map.
    pub title: String,
    /// The CSV it belongs to (`eval.csv`, `eval-compare.csv`).
    pub csv: String,
    /// Hash of the model's bytes (every part must agree).
    pub model: String,
    /// This shard's poses, ascending.
    pub rows: Vec<PartRow>,
}

/// A ring on the success map; numbers as Rust prints them, which read back to the same bits.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PartMark {
    /// x, m.
    pub x: String,
    /// Second axis (m or rad).
    pub s: String,
    /// Its legend label.
    pub label: String,
    /// RGB.
    pub color: [u8; 3],
}

/// The part file of one eval shard: what the merge needs to write `eval.csv` and the success
/// map without the model or the scene.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalPart {
    /// [`EVAL_PART_FORMAT`].
    pub format: String,
    /// `I/N`.
    pub shard: String,
    /// Poses of the whole grid.
    pub poses: usize,
    /// The grid, `X0:X1:NX,S0:S1:NS` (exact).
    pub grid: String,
    /// `y` or `yaw`.
    pub axis: String,
    /// The map's rings.
    pub marks: Vec<PartMark>,
    /// The map's goal note.
    pub note: String,
    /// One per model (the model, and `--compare`'s).
    pub panels: Vec<PartPanel>,
}

impl EvalPart {
    /// Every field except the shard and the rows, for comparing parts of one evaluation.
    fn header(&self) -> EvalPart {
        let panels = self.panels.iter().map(PartPanel::clone_without_rows).collect();
        EvalPart { shard: String::new(), panels, ..self.clone_without_panels() }
    }

    fn clone_without_panels(&self) -> EvalPart {
        EvalPart {
            format: self.format.clone(),
            shard: self.shard.clone(),
            poses: self.poses,
            grid: self.grid.clone(),
            axis: self.axis.clone(),
            marks: self.marks.clone(),
            note: self.note.clone(),
            panels: Vec::new(),
        }
    }
}

impl PartPanel {
    fn clone_without_rows(&self) -> PartPanel {
        PartPanel { title: self.title.clone(), csv: self.csv.clone(), model: self.model.clone(), rows: Vec::new() }
    }
}

fn grid_text(g: &Grid) -> String {
    format!("{}:{}:{},{}:{}:{}", g.x.0, g.x.1, g.x.2, g.s.0, g.s.1, g.s.2)
}

fn axis_name(a: SecondAxis) -> &'static str {
    match a {
        SecondAxis::Y => "y",
        SecondAxis::Yaw => "yaw",
    }
}

/// Evaluates shard `shard` of grid `g` for `models` (title, model, CSV name) and writes its
/// part file into `out` atomically; returns its path and each model's reports (the shard's
/// poses, ascending). Err when interrupted (nothing written).
pub fn eval_shard(
    scene: &Scene,
    g: &Grid,
    models: &[(&str, &Model, &str)],
    rl_start: Option<[f32; 2]>,
    shard: Shard,
    out: &Path,
) -> Result<(PathBuf, Vec<Vec<crate::learn::EpisodeReport>>), String> {
    let all = g.starts(scene);
    let idx = shard.poses(all.len());
    let starts: Vec<CubeStart> = idx.iter().map(|&i| all[i]).collect();
    let (marks, note) = crate::commands::map_marks(scene, g, rl_start);
    let mut panels = Vec::new();
    let mut reports = Vec::new();
    for (title, m, csv) in models {
        let r = crate::eval::evaluate(scene, m, &starts, &format!("{title} shard {shard}"));
        if r.len() < starts.len() {
            return Err(format!(
                "interrupted after {} of the {} poses of shard {shard}: nothing written to {}; run the shard again",
                r.len(),
                starts.len(),
                out.display()
            ));
        }
        let rows = idx
            .iter()
            .zip(starts.iter().zip(&r))
            .map(|(&index, (st, e))| PartRow { index, line: crate::eval::csv_line(st, e), success: e.success, view_goal: e.reached_goal() })
            .collect();
        panels.push(PartPanel { title: title.to_string(), csv: csv.to_string(), model: bytes_hash(&m.to_bytes()?), rows });
        reports.push(r);
    }
    let part = EvalPart {
        format: EVAL_PART_FORMAT.into(),
        shard: shard.to_string(),
        poses: all.len(),
        grid: grid_text(g),
        axis: axis_name(g.axis).into(),
        marks: marks.iter().map(|m| PartMark { x: m.0.to_string(), s: m.1.to_string(), label: m.2.into(), color: m.3 }).collect(),
        note,
        panels,
    };
    let path = out.join(eval_part_name(shard));
    let text = serde_json::to_string(&part).map_err(|e| e.to_string())?;
    crate::io::write_atomic(&path, text.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok((path, reports))
}

/// What a set of folders holds for [`merge`].
#[derive(Debug, Clone, PartialEq)]
pub enum Parts {
    /// Eval part files.
    Eval(Vec<PathBuf>),
    /// RL shard folders (each with its `summary.json`).
    Rl(Vec<PathBuf>),
}

/// Finds the parts in `inputs`: eval part files (given as files, or every one in a folder) or
/// RL shard folders (a `summary.json` that names its shard). Refuses a mix, and inputs with
/// neither, naming them.
pub fn find_parts(inputs: &[PathBuf]) -> Result<Parts, String> {
    let (mut eval, mut rl) = (Vec::new(), Vec::new());
    for d in inputs {
        if d.is_file() {
            eval.push(d.clone());
            continue;
        }
        let rd = std::fs::read_dir(d).map_err(|e| format!("{}: cannot read the folder: {e}", d.display()))?;
        let mut here: Vec<PathBuf> =
            rd.filter_map(|e| e.ok()).filter(|e| is_eval_part_name(&e.file_name().to_string_lossy())).map(|e| e.path()).collect();
        here.sort();
        let summary = d.join("summary.json");
        match (here.is_empty(), summary.is_file()) {
            (false, _) => eval.extend(here),
            (true, true) => rl.push(d.clone()),
            (true, false) => {
                return Err(format!(
                    "{}: holds no eval part (eval-part-I-of-N.json) and no finished RL shard (summary.json); a shard that was stopped leaves none: run it again",
                    d.display()
                ));
            }
        }
    }
    match (eval.is_empty(), rl.is_empty()) {
        (false, true) => Ok(Parts::Eval(eval)),
        (true, false) => Ok(Parts::Rl(rl)),
        (true, true) => Err("merge: no inputs".into()),
        (false, false) => Err(format!(
            "merge: the inputs mix eval parts ({}) and RL shards ({}); merge one job at a time",
            eval[0].display(),
            rl[0].display()
        )),
    }
}

/// Checks that `seen` (shard index → the file that holds it) is every shard of `count`.
fn check_cover(seen: &BTreeMap<usize, PathBuf>, count: usize, what: &str) -> Result<(), String> {
    let missing: Vec<String> = (0..count).filter(|i| !seen.contains_key(i)).map(|i| format!("{i}/{count}")).collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!("merge: {what} shard(s) {} missing (have {} of {count}); run them and merge again", missing.join(", "), seen.len()))
    }
}

/// `viewteach merge`: writes into `out` what the single-process run would have written.
/// Returns a line saying what was merged.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<String, String> {
    match find_parts(inputs)? {
        Parts::Eval(files) => merge_eval(&files, out),
        Parts::Rl(dirs) => merge_rl(&dirs, out)
            .map(|s| format!("merged {} RL shards: {} learners, p = {:.3}; wrote {}", dirs.len(), s.learners.len(), s.p, out.display())),
    }
}

fn read_part(p: &Path) -> Result<EvalPart, String> {
    let bytes = crate::io::read_bounded(p, 1 << 30, "an eval part").map_err(|e| format!("{}: {e}", p.display()))?;
    let part: EvalPart = serde_json::from_slice(&bytes).map_err(|e| format!("{}: not an eval part file: {e}", p.display()))?;
    if part.format != EVAL_PART_FORMAT {
        return Err(format!("{}: field `format` is `{}`, expected `{EVAL_PART_FORMAT}`", p.display(), part.format));
    }
    Ok(part)
}

fn merge_eval(files: &[PathBuf], out: &Path) -> Result<String, String> {
    let mut parts = Vec::new();
    let mut seen: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut count = None;
    for f in files {
        let part = read_part(f)?;
        let s = Shard::parse(&part.shard).map_err(|e| format!("{}: field `shard`: {e}", f.display()))?;
        if let Some((c, first)) = &count
            && *c != s.count
        {
            return Err(format!("{}: shard {s} is one of {} shards, but {} is one of {c}", f.display(), s.count, first));
        }
        count.get_or_insert((s.count, f.display().to_string()));
        if let Some((_, h0)) = parts.first().map(|(p, q): &(PathBuf, EvalPart)| (p, q.header()))
            && h0 != part.header()
        {
            return Err(format!(
                "{}: another evaluation than {} (its grid, marks, models or titles differ); merge the parts of one `eval` only",
                f.display(),
                parts[0].0.display()
            ));
        }
        if let Some(other) = seen.insert(s.index, f.clone()) {
            return Err(format!("merge: shard {s} is given twice, in {} and {}", other.display(), f.display()));
        }
        let want = s.poses(part.poses);
        for p in &part.panels {
            if p.rows.iter().map(|r| r.index).ne(want.iter().copied()) {
                return Err(format!("{}: field `rows` of `{}` are not the poses of shard {s} of {}", f.display(), p.csv, part.poses));
            }
        }
        parts.push((f.clone(), part));
    }
    let n = count.map_or(0, |c| c.0);
    check_cover(&seen, n, "eval")?;
    let head = &parts[0].1;
    let axis = match head.axis.as_str() {
        "y" => SecondAxis::Y,
        "yaw" => SecondAxis::Yaw,
        o => return Err(format!("{}: field `axis` is `{o}`, expected `y` or `yaw`", parts[0].0.display())),
    };
    let g = Grid::parse(&head.grid, axis).map_err(|e| format!("{}: field `grid`: {e}", parts[0].0.display()))?;
    let num = |v: &str, field: &str| v.parse::<f32>().map_err(|e| format!("{}: field `marks.{field}` `{v}`: {e}", parts[0].0.display()));
    let marks: Vec<(f32, f32, &str, [u8; 3])> =
        head.marks.iter().map(|m| Ok((num(&m.x, "x")?, num(&m.s, "s")?, m.label.as_str(), m.color))).collect::<Result<_, String>>()?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut panels: Vec<(String, Vec<Cell>)> = Vec::new();
    for (k, p) in head.panels.iter().enumerate() {
        let mut rows: Vec<Option<&PartRow>> = vec![None; head.poses];
        for (_, part) in &parts {
            for r in &part.panels[k].rows {
                rows[r.index] = Some(r);
            }
        }
        let rows: Vec<&PartRow> = rows.into_iter().map(|r| r.expect("every pose is covered (checked above)")).collect();
        let mut csv = format!("{}\n", crate::eval::CSV_HEADER);
        for r in &rows {
            csv.push_str(&r.line);
            csv.push('\n');
        }
        let path = out.join(&p.csv);
        crate::io::write_atomic(&path, csv.as_bytes()).map_err(|e| format!("{}: {e}", path.display()))?;
        panels.push((p.title.clone(), rows.iter().map(|r| Cell { success: r.success, view_goal: r.view_goal }).collect()));
    }
    let refs: Vec<(&str, &[Cell])> = panels.iter().map(|(t, c)| (t.as_str(), c.as_slice())).collect();
    let counts = crate::eval::success_map(&out.join("success-map.png"), &g, &refs, &marks, &head.note)?;
    let mut msg = format!("merged {n} eval shards of {} poses", head.poses);
    for ((t, c), s) in panels.iter().zip(&counts) {
        msg.push_str(&format!(
            "; {t}: {s}/{} succeed by the true state, {} reach the view-based goal",
            c.len(),
            c.iter().filter(|c| c.view_goal).count()
        ));
    }
    msg.push_str(&format!("; wrote {}", out.join("success-map.png").display()));
    Ok(msg)
}

/// Reads `learner-K.csv` back: its episodes and their starts (the numbers read back to the
/// same bits: Rust prints the shortest text that does).
pub fn read_learner_csv(path: &Path) -> Result<(Vec<EpisodeLog>, Vec<CubeStart>), String> {
    let bytes = crate::io::read_bounded(path, 1 << 30, "a learner CSV").map_err(|e| format!("{}: {e}", path.display()))?;
    let text = String::from_utf8(bytes).map_err(|_| format!("{}: not UTF-8 text", path.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(LEARNER_CSV_HEADER) {
        return Err(format!("{}: line 1 is not the header `{LEARNER_CSV_HEADER}`", path.display()));
    }
    let (mut log, mut starts) = (Vec::new(), Vec::new());
    let names: Vec<&str> = LEARNER_CSV_HEADER.split(',').collect();
    for (n, line) in lines.enumerate() {
        let c: Vec<&str> = line.split(',').collect();
        let at = |k: usize| format!("{}: line {}, column `{}`", path.display(), n + 2, names[k]);
        if c.len() != names.len() {
            return Err(format!("{}: line {}: {} columns, expected {}", path.display(), n + 2, c.len(), names.len()));
        }
        let f = |k: usize| c[k].parse::<f32>().map_err(|e| format!("{} `{}`: {e}", at(k), c[k]));
        let u = |k: usize| c[k].parse::<usize>().map_err(|e| format!("{} `{}`: {e}", at(k), c[k]));
        let end = EpisodeEnd::parse(c[6]).ok_or_else(|| {
            let names: Vec<&str> = EpisodeEnd::ALL.iter().map(|e| e.name()).collect();
            format!("{} `{}`: not one of {}", at(6), c[6], names.join(", "))
        })?;
        starts.push(CubeStart { x: f(1)?, y: f(2)?, yaw: f(3)? });
        log.push(EpisodeLog { episode: u(0)?, ret: f(4)?, steps: u(5)?, end, r_max: f(7)?, sigma: f(8)?, sigma_e: f(9)?, wall: f(10)? });
    }
    Ok((log, starts))
}

fn read_rl_part(dir: &Path) -> Result<(Shard, SummaryFile), String> {
    let p = dir.join("summary.json");
    let bytes = crate::io::read_bounded(&p, 64 << 20, "a run summary").map_err(|e| format!("{}: {e}", p.display()))?;
    let part: SummaryFile = serde_json::from_slice(&bytes).map_err(|e| format!("{}: not the summary of an RL shard: {e}", p.display()))?;
    let s = part.shard.as_deref().ok_or_else(|| {
        format!("{}: field `shard` is null: this run was not started with `rl --shard I/N`, so it is not a part of another", p.display())
    })?;
    let s = Shard::parse(s).map_err(|e| format!("{}: field `shard`: {e}", p.display()))?;
    let want = s.learners(part.learners_total);
    let k = part.learners;
    if part.first_learner != want.start || k != want.len() {
        return Err(format!(
            "{}: fields `first_learner` {} and `learners` {k}: shard {s} of {} learners holds learners {}..{}",
            p.display(),
            part.first_learner,
            part.learners_total,
            want.start,
            want.end
        ));
    }
    let lens = [
        ("success_from_rl_start", part.success_from_rl_start.len()),
        ("success_from_demo_start", part.success_from_demo_start.len()),
        ("view_based_goal_from_rl_start", part.view_based_goal_from_rl_start.len()),
        ("final_distance_from_rl_start_m", part.final_distance_from_rl_start_m.len()),
        ("stopped", part.stopped.len()),
    ];
    if let Some((f, n)) = lens.iter().find(|(_, n)| *n != k) {
        return Err(format!("{}: field `{f}` has {n} entries for {k} learners", p.display()));
    }
    Ok((s, part))
}

/// Merges RL shard folders into `out` (see the module docs).
pub fn merge_rl(dirs: &[PathBuf], out: &Path) -> Result<RlSummary, String> {
    let mut parts: BTreeMap<usize, (PathBuf, Shard, SummaryFile)> = BTreeMap::new();
    for d in dirs {
        if crate::io::same_file(d, out) {
            return Err(format!("merge --out {}: is the shard folder {}; merge into another folder", out.display(), d.display()));
        }
        let (s, part) = read_rl_part(d)?;
        if let Some((d0, s0, p0)) = parts.values().next() {
            let same = |a: &str, b: &str, f: &str| {
                if a == b {
                    Ok(())
                } else {
                    Err(format!(
                        "{}: field `{f}` is `{b}`, but `{a}` in {}: shards of another run",
                        d.join("summary.json").display(),
                        d0.display()
                    ))
                }
            };
            same(&p0.scene, &part.scene, "scene")?;
            same(&p0.algo, &part.algo, "algo")?;
            same(&p0.notes, &part.notes, "notes")?;
            same(&p0.start, &part.start, "start")?;
            same(&p0.seed.to_string(), &part.seed.to_string(), "seed")?;
            same(&p0.episodes.to_string(), &part.episodes.to_string(), "episodes")?;
            same(&p0.n_max.to_string(), &part.n_max.to_string(), "n_max")?;
            same(&p0.learners_total.to_string(), &part.learners_total.to_string(), "learners_total")?;
            same(&s0.count.to_string(), &s.count.to_string(), "shard (its N)")?;
        }
        if let Some((other, _, _)) = parts.get(&s.index) {
            return Err(format!("merge: shard {s} is given twice, in {} and {}", other.display(), d.display()));
        }
        parts.insert(s.index, (d.clone(), s, part));
    }
    let seen: BTreeMap<usize, PathBuf> = parts.iter().map(|(i, (d, _, _))| (*i, d.clone())).collect();
    let (_, s0, p0) = parts.values().next().expect("find_parts gives at least one");
    check_cover(&seen, s0.count, "RL")?;
    let sv: Vec<f32> = p0.start.split(',').filter_map(|v| v.parse().ok()).collect();
    let start = match sv[..] {
        [x, y, yaw] => CubeStart { x, y, yaw },
        _ => return Err(format!("{}: field `start` `{}` is not x,y,yaw", seen[&0].join("summary.json").display(), p0.start)),
    };
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let (mut logs, mut starts, mut judged) = (Vec::new(), Vec::new(), Vec::new());
    let mut scene: Option<Scene> = None;
    let mut timings = Vec::new();
    for (d, s, part) in parts.values() {
        for i in 0..part.learners {
            let g = part.first_learner + i;
            for name in [format!("learner-{g}.model"), format!("learner-{g}.csv")] {
                let src = d.join(&name);
                let bytes = std::fs::read(&src).map_err(|e| format!("{}: {e} (shard {s} is incomplete: run it again)", src.display()))?;
                crate::io::write_atomic(&out.join(&name), &bytes).map_err(|e| format!("{}: {e}", out.join(&name).display()))?;
            }
            if scene.is_none() {
                let mp = d.join(format!("learner-{g}.model"));
                scene = Some(Model::load(&mp).and_then(|m| m.scene(&mp)).map_err(|e| e.to_string())?);
            }
            let (log, st) = read_learner_csv(&d.join(format!("learner-{g}.csv")))?;
            logs.push(log);
            starts.push(st);
            judged.push(Judged {
                from_rl: part.success_from_rl_start[i],
                from_demo: part.success_from_demo_start[i],
                rl_check: part.view_based_goal_from_rl_start[i].map(|v| (v, part.final_distance_from_rl_start_m[i].unwrap_or(f32::NAN))),
                stopped: part.stopped[i].clone(),
            });
        }
        let r = s.learners(part.learners_total);
        timings.push((format!("{s} (learners {}..{}, {:.1} s)", r.start, r.end - 1, part.wall_s), Timing::from(part.timing)));
    }
    let n = timings.len() as f64;
    let mean = timings.iter().fold(Timing::default(), |a, (_, t)| Timing {
        pca: a.pca + t.pca / n,
        bpm: a.bpm + t.bpm / n,
        sim_and_rest: a.sim_and_rest + t.sim_and_rest / n,
        total: a.total + t.total / n,
    });
    let scene = scene.expect("every shard holds a learner");
    let ll: Vec<LearnerLog> = logs.iter().zip(&starts).map(|(l, s)| LearnerLog { log: l, starts: Some(s) }).collect();
    let facts = RunFacts {
        algo: p0.algo.clone(),
        episodes: p0.episodes,
        n_max: p0.n_max,
        seed: p0.seed,
        first_learner: 0,
        learners_total: p0.learners_total,
        shard: None,
        start,
        timing: mean,
        wall: parts.values().map(|p| p.2.wall_s).fold(0.0, f64::max),
        notes: &p0.notes,
        shard_timings: timings,
        waypoint: None,
    };
    crate::run_report::write_summary(&scene, out, &ll, &judged, &facts)
}
