//! The outputs of an RL run, for either algorithm (`--algo paper`, [`crate::rl`]; `--algo
//! vsil`, [`crate::sil`]): per learner its model, its episode CSV and its noise-free checks;
//! for the run the learning curve (Figs. 10, 15), the timing table (Tables II, III) and the
//! summary (p, T, eq. 17) in Markdown and JSON.
//!
//! **How a run is judged** (the paper's way): after its N_max episodes, a learner's run
//! succeeds when its noise-free actor reaches the goal by the true state from the RL start and
//! still from the demonstration's start. The true state scores; nothing that chose or stopped
//! a learner read it.
//!
//! **Eq. (17), like for like**: T is the wall time of one learner's run of N_max episodes. The
//! K learners run in lock step in one world, so each run's T is the world's wall time. A run
//! that paused early (`--until-success`, paper algorithm only) reports the time it ran, and its
//! p is not a per-run success rate of N_max episodes: the summary says so and gives no eq. 17.
//!
//! **Shards** (`rl --shard I/N`, [`crate::shard`]): a shard runs learners `first..first + k`
//! of a run with seeds `seed + first …`, so its learners are those of the whole run; the files
//! are named by the global learner index. [`write_run`] is [`write_learners`] (per learner,
//! needs the networks) then [`write_summary`] (the run, needs only logs and judgements), which
//! `viewteach merge` calls over the learners of every shard. A merged run's T is the mean of
//! its shards' T (each shard's learners share that shard's world and clock).

use std::fmt::Write as _;
use std::path::Path;

use vt_physics::CubeStart;
use vt_policy::Policy;

use serde::{Deserialize, Serialize};

use crate::model::Model;
use crate::plot::{Series, line_plot, save_rgb};
use crate::rl::{EpisodeLog, Timing};
use crate::scene::Scene;

/// One learner's result, whatever algorithm made it.
pub struct LearnerResult<'a> {
    /// Its final network.
    pub policy: &'a Policy,
    /// The basis that network reads and its fit, when it is not the model's (`vsil
    /// --components distill`).
    pub distilled: Option<&'a crate::sil::Distilled>,
    /// Its episodes.
    pub log: &'a [EpisodeLog],
    /// The start of each episode (None: all from the RL start).
    pub starts: Option<&'a [CubeStart]>,
    /// Why it stopped, if it did.
    pub stopped: Option<String>,
}

/// What describes the run as a whole.
pub struct RunFacts<'a> {
    /// `paper` or `vsil`, with its components.
    pub algo: String,
    /// Episodes each learner ran.
    pub episodes: usize,
    /// N_max the run was set up for.
    pub n_max: usize,
    /// Run seed (learner k, counted over the whole run, uses seed + k).
    pub seed: u64,
    /// Global index of the first learner written here (0 unless a shard of a run).
    pub first_learner: usize,
    /// Learners of the whole run (more than those written here for a shard).
    pub learners_total: usize,
    /// The shard this is (`I/N`), or None.
    pub shard: Option<crate::shard::Shard>,
    /// The RL start.
    pub start: CubeStart,
    /// Stage times per run.
    pub timing: Timing,
    /// Wall time of the whole command.
    pub wall: f64,
    /// Extra Markdown lines (the algorithm's settings).
    pub notes: &'a str,
    /// For a merged run: each shard's name and stage times (written under the mean).
    pub shard_timings: Vec<(String, Timing)>,
    /// The carry waypoint the learners' goal check used (`--algo vsil` on pick-and-place).
    pub waypoint: Option<&'a vt_learning::Waypoint>,
}

/// How one learner's run was judged (see the module docs): from its final network, by the
/// true state, once; [`write_summary`] only reports it.
#[derive(Debug, Clone, PartialEq)]
pub struct Judged {
    /// Success by the true state from the RL start.
    pub from_rl: bool,
    /// Success by the true state from the demonstration start.
    pub from_demo: bool,
    /// From the RL start: (view-based goal reached, final cube-to-goal distance m); None for a
    /// stopped learner (not checked).
    pub rl_check: Option<(bool, f32)>,
    /// Why it stopped, if it did.
    pub stopped: Option<String>,
}

/// A learner's episodes as the run-level report reads them.
pub struct LearnerLog<'a> {
    /// Its episodes.
    pub log: &'a [EpisodeLog],
    /// The start of each episode (None: all from the RL start).
    pub starts: Option<&'a [CubeStart]>,
}

/// A summary of a finished run.
#[derive(Debug, Clone)]
pub struct RlSummary {
    /// Per learner: (success from the RL start, success from the demo start, stopped reason).
    pub learners: Vec<(bool, bool, Option<String>)>,
    /// Per learner: the noise-free actor reached the view-based goal from the RL start.
    pub view_goal: Vec<bool>,
    /// Run success rate p.
    pub p: f64,
    /// Wall time per learner run T, seconds (the world's wall time; the K runs share it).
    pub t_run: f64,
    /// Whole-run wall time.
    pub wall: f64,
    /// Stage times per run.
    pub timing: Timing,
    /// Episodes each learner ran (fewer than N_max when `--until-success` stopped early).
    pub episodes_run: usize,
    /// Mean return from the RL start over learners, first and last 25 episodes (the learning
    /// curve's first and last point; NaN without episodes from the RL start).
    pub returns: (f32, f32),
}

/// `summary.json`, field by field: written by [`write_summary`], read back by
/// [`crate::shard::merge_rl`] (a shard's part) and by any other tool. `null` where a value does
/// not exist (no eq. 17 without a success, no check of a stopped learner, a non-finite number).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SummaryFile {
    /// Scene name.
    pub scene: String,
    /// `paper` or `vsil` with its components.
    pub algo: String,
    /// Learners written here.
    pub learners: usize,
    /// Episodes each learner ran.
    pub episodes: usize,
    /// N_max the run was set up for.
    pub n_max: usize,
    /// Run seed.
    pub seed: u64,
    /// Run success rate p.
    pub p: f64,
    /// Wall time per learner run T (s).
    pub t_run_s: f64,
    /// Wall time of the command (s).
    pub wall_s: f64,
    /// Eq. (17): T / p (s), for a full run with p > 0.
    pub expected_time_to_success_s: Option<f64>,
    /// The paper's eq. (17) figure (s).
    pub paper_expected_s: u32,
    /// Mean return from the RL start over learners, first 25 episodes.
    pub return_first_25: Option<f32>,
    /// The same, last 25 episodes.
    pub return_last_25: Option<f32>,
    /// Stage times per run (Tables II, III).
    pub timing: TimingFile,
    /// Per learner: run success (from the RL start and the demonstration's start).
    pub success: Vec<bool>,
    /// Per learner: the view-based goal from the RL start (null: stopped, not checked).
    pub view_based_goal_from_rl_start: Vec<Option<bool>>,
    /// Per learner: final cube-to-goal distance from the RL start (m).
    pub final_distance_from_rl_start_m: Vec<Option<f32>>,
    /// Global index of the first learner written here.
    pub first_learner: usize,
    /// Learners of the whole run.
    pub learners_total: usize,
    /// The shard (`I/N`), or null.
    pub shard: Option<String>,
    /// The RL start, `x,y,yaw`.
    pub start: String,
    /// Per learner: success by the true state from the RL start.
    pub success_from_rl_start: Vec<bool>,
    /// Per learner: success by the true state from the demonstration's start.
    pub success_from_demo_start: Vec<bool>,
    /// Per learner: why it stopped, or null.
    pub stopped: Vec<Option<String>>,
    /// The algorithm's settings (Markdown).
    pub notes: String,
}

/// Stage times of `summary.json` (s per run).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct TimingFile {
    /// PCA projection.
    pub pca_s: f64,
    /// BPM.
    pub bpm_s: f64,
    /// Simulation, rendering and the rest.
    pub sim_and_rest_s: f64,
    /// Total.
    pub total_s: f64,
}

impl From<Timing> for TimingFile {
    fn from(t: Timing) -> Self {
        TimingFile { pca_s: t.pca, bpm_s: t.bpm, sim_and_rest_s: t.sim_and_rest, total_s: t.total }
    }
}

impl From<TimingFile> for Timing {
    fn from(t: TimingFile) -> Self {
        Timing { pca: t.pca_s, bpm: t.bpm_s, sim_and_rest: t.sim_and_rest_s, total: t.total_s }
    }
}

/// Mean, 25th and 75th percentile over learners of each learner's return, per point of `xs`
/// (episode indices into each log that exist for every learner), smoothed over `window` points.
fn curve_bands(logs: &[Vec<(usize, f32)>], window: usize) -> [Vec<(f32, f32)>; 3] {
    let n = logs.iter().map(|l| l.len()).min().unwrap_or(0);
    let mut out = [Vec::new(), Vec::new(), Vec::new()];
    if n == 0 {
        return out;
    }
    // Each learner's moving average first, then the statistics across learners.
    let smooth: Vec<Vec<f32>> = logs
        .iter()
        .map(|l| {
            (0..n)
                .map(|i| {
                    let lo = i.saturating_sub(window - 1);
                    l[lo..=i].iter().map(|p| p.1).sum::<f32>() / (i - lo + 1) as f32
                })
                .collect()
        })
        .collect();
    for i in 0..n {
        let mut v: Vec<f32> = smooth.iter().map(|s| s[i]).collect();
        v.sort_by(f32::total_cmp);
        let q = |f: f32| v[((v.len() - 1) as f32 * f).round() as usize];
        let x = logs[0][i].0 as f32 + 1.0;
        out[0].push((x, v.iter().sum::<f32>() / v.len() as f32));
        out[1].push((x, q(0.25)));
        out[2].push((x, q(0.75)));
    }
    out
}

/// The learning curve (Figs. 10, 15): per learner the cumulative reward of its episodes from
/// the RL start (all of them for the paper's algorithm; slot 0 of each round for vsil, whose
/// other episodes start elsewhere and are not comparable), smoothed over 25 of them; the mean
/// over learners with the 25–75 % band. Returns (mean of the first and of the last window).
pub fn learning_curve(scene: &Scene, learners: &[LearnerLog], start: CubeStart, path: &Path) -> Result<(f32, f32), String> {
    let logs: Vec<Vec<(usize, f32)>> = learners
        .iter()
        .map(|l| {
            l.log.iter().enumerate().filter(|(i, _)| l.starts.is_none_or(|s| s[*i] == start)).map(|(_, e)| (e.episode, e.ret)).collect()
        })
        .collect();
    let [mean, q25, q75] = curve_bands(&logs, 25);
    let series = vec![
        Series { label: "25–75 % of learners".into(), points: q25, color: [170, 190, 230], width: 1 },
        Series { label: String::new(), points: q75, color: [170, 190, 230], width: 1 },
        Series {
            label: format!("mean of {} learners, 25-episode moving average", learners.len()),
            points: mean.clone(),
            color: [200, 40, 40],
            width: 2,
        },
    ];
    let img = line_plot(
        &series,
        &format!("Cumulative reward from the RL start ({})", scene.meta.name),
        "episode",
        "cumulative reward",
        820,
        460,
        false,
    );
    save_rgb(path, &img)?;
    let first = mean.first().map_or(f32::NAN, |p| p.1);
    // The last point's window is the last 25 episodes: the first point's is its first only, so
    // compare with the mean of the first 25 raw points instead.
    let n0 = logs.iter().map(|l| l.len()).min().unwrap_or(0).min(25);
    let start_mean = if n0 == 0 {
        first
    } else {
        logs.iter().map(|l| l[..n0].iter().map(|p| p.1).sum::<f32>() / n0 as f32).sum::<f32>() / logs.len() as f32
    };
    Ok((start_mean, mean.last().map_or(f32::NAN, |p| p.1)))
}

/// Writes every output of a finished run into `out` and returns its summary. `model` is the
/// model the learners started from (its PCA is theirs).
pub fn write_run(scene: &Scene, model: &Model, out: &Path, learners: &[LearnerResult], f: &RunFacts) -> Result<RlSummary, String> {
    let judged = write_learners(scene, model, out, learners, f)?;
    let logs: Vec<LearnerLog> = learners.iter().map(|l| LearnerLog { log: l.log, starts: l.starts }).collect();
    write_summary(scene, out, &logs, &judged, f)
}

/// The header of `learner-K.csv`.
pub const LEARNER_CSV_HEADER: &str = "episode,start_x,start_y,start_yaw,return,steps,end,r_max,sigma,sigma_e,wall_s";

/// Per learner: judges its network ([`Judged`]) and writes `learner-K.model` and
/// `learner-K.csv`, K its global index (`f.first_learner` + its place in `learners`).
pub fn write_learners(scene: &Scene, model: &Model, out: &Path, learners: &[LearnerResult], f: &RunFacts) -> Result<Vec<Judged>, String> {
    let mut judged = Vec::new();
    for (i, l) in learners.iter().enumerate() {
        let g = f.first_learner + i;
        let mut lm = model.clone();
        lm.policy = l.policy.clone();
        if let Some(d) = l.distilled {
            lm.pca = d.pca.clone();
            lm.loss_curve = d.loss_curve.clone();
        }
        judged.push(if l.stopped.is_none() {
            let r = crate::rl::run_check(scene, &lm, l.policy, f.start, f.waypoint);
            Judged {
                from_rl: r[0].success,
                from_demo: r[1].success,
                rl_check: Some((r[0].reached_goal(), r[0].final_distance)),
                stopped: None,
            }
        } else {
            Judged { from_rl: false, from_demo: false, rl_check: None, stopped: l.stopped.clone() }
        });
        let basis = match l.distilled {
            Some(d) => format!(
                "; network{} and PCA basis fitted afresh on the demonstrations{} and its {} kept goal episodes",
                if d.members > 1 { format!(" (the mean of {} fits)", d.members) } else { String::new() },
                if d.demo_copies > 1 { format!(" (their rows {} times)", d.demo_copies) } else { String::new() },
                d.episodes
            ),
            None => String::new(),
        };
        lm.stage = format!("rl ({}) learner {g} after {} episodes (seed {}){basis}", f.algo, f.episodes, f.seed + g as u64);
        lm.save(&out.join(format!("learner-{g}.model"))).map_err(|e| e.to_string())?;
        let mut csv = format!("{LEARNER_CSV_HEADER}\n");
        for (j, e) in l.log.iter().enumerate() {
            let s = l.starts.map_or(f.start, |s| s[j]);
            let end = e.end.name();
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{end},{},{},{},{}",
                e.episode, s.x, s.y, s.yaw, e.ret, e.steps, e.r_max, e.sigma, e.sigma_e, e.wall
            );
        }
        crate::io::write_atomic(&out.join(format!("learner-{g}.csv")), csv.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(judged)
}

/// The run-level outputs over `learners` (their episodes) and `judged` (how each was judged),
/// learner i being global learner `f.first_learner + i`: `learning-curve.png`, `timing.md`,
/// `summary.md` and `summary.json` (which also carries what [`crate::shard::merge`] reads back).
pub fn write_summary(scene: &Scene, out: &Path, learners: &[LearnerLog], judged: &[Judged], f: &RunFacts) -> Result<RlSummary, String> {
    let k = learners.len();
    let first = f.first_learner;
    let ok: Vec<bool> = judged.iter().map(|l| l.from_rl && l.from_demo).collect();
    let p = ok.iter().filter(|o| **o).count() as f64 / ok.len().max(1) as f64;
    let t_run = f.timing.total;
    let (ret0, ret1) = learning_curve(scene, learners, f.start, &out.join("learning-curve.png"))?;
    let t = f.timing;
    let tbl = timing_table(f);
    crate::io::write_atomic(&out.join("timing.md"), tbl.as_bytes()).map_err(|e| e.to_string())?;
    let full = f.episodes >= f.n_max;
    let expected = if p > 0.0 && full { t_run / p } else { f64::INFINITY };
    let shard_note = match f.shard {
        Some(s) => format!(" This is shard {s} of a run of {} learners (learners {first}..{}).", f.learners_total, first + k - 1),
        None => String::new(),
    };
    let mut md = format!(
        "# RL run: {} ({})\n\n{k} learners × {} episodes (N_max {}) from cube start ({:.3}, {:.3}), seeds {}..{}.{shard_note}\n\n{}\n",
        scene.meta.name,
        f.algo,
        f.episodes,
        f.n_max,
        f.start.x,
        f.start.y,
        f.seed + first as u64,
        f.seed + (first + k) as u64 - 1,
        f.notes
    );
    md.push_str("A run succeeds when, after its episodes, the noise-free actor reaches the goal by the true state from the RL start **and** from the demonstration's start (the true state only scores; no choice during the run read it). The view-based goal (r ≥ r_goal) and the final cube-to-goal distance from the RL start are shown beside it.\n\n| learner | from RL start | from demo start | run success | view-based goal from RL start | final distance from RL start | stopped |\n|---|---|---|---|---|---:|---|\n");
    md.push_str(&learner_rows(judged, first));
    let (eq17, clock) = eq17_and_clock(f, k, full, expected);
    let _ = write!(
        md,
        "\n- success rate p = {p:.3} ({} of {k})\n- wall time per run T = {t_run:.1} s ({clock})\n- expected time to success, eq. (17): {eq17}\n- mean cumulative reward from the RL start over learners: first 25 episodes {ret0:.2}, last 25 {ret1:.2}\n\n{tbl}",
        ok.iter().filter(|o| **o).count(),
    );
    crate::io::write_atomic(&out.join("summary.md"), md.as_bytes()).map_err(|e| e.to_string())?;
    let finite = |v: f32| v.is_finite().then_some(v);
    let file = SummaryFile {
        scene: scene.meta.name.clone(),
        algo: f.algo.clone(),
        learners: k,
        episodes: f.episodes,
        n_max: f.n_max,
        seed: f.seed,
        p,
        t_run_s: t_run,
        wall_s: f.wall,
        expected_time_to_success_s: expected.is_finite().then_some(expected),
        paper_expected_s: 28_000,
        return_first_25: finite(ret0),
        return_last_25: finite(ret1),
        timing: t.into(),
        success: ok.clone(),
        view_based_goal_from_rl_start: judged.iter().map(|j| j.rl_check.map(|c| c.0)).collect(),
        final_distance_from_rl_start_m: judged.iter().map(|j| j.rl_check.and_then(|c| finite(c.1))).collect(),
        first_learner: first,
        learners_total: f.learners_total,
        shard: f.shard.map(|s| s.to_string()),
        start: format!("{},{},{}", f.start.x, f.start.y, f.start.yaw),
        success_from_rl_start: judged.iter().map(|j| j.from_rl).collect(),
        success_from_demo_start: judged.iter().map(|j| j.from_demo).collect(),
        stopped: judged.iter().map(|j| j.stopped.clone()).collect(),
        notes: f.notes.to_string(),
    };
    let json = serde_json::to_string(&file).map_err(|e| e.to_string())? + "\n";
    crate::io::write_atomic(&out.join("summary.json"), json.as_bytes()).map_err(|e| e.to_string())?;
    println!("{md}");
    Ok(RlSummary {
        learners: judged.iter().map(|j| (j.from_rl, j.from_demo, j.stopped.clone())).collect(),
        view_goal: judged.iter().map(|j| j.rl_check.is_some_and(|c| c.0)).collect(),
        p,
        t_run,
        wall: f.wall,
        timing: t,
        episodes_run: f.episodes,
        returns: (ret0, ret1),
    })
}

/// `timing.md`: the run's stage times (Table II/III's rows), and per shard when merged.
fn timing_table(f: &RunFacts) -> String {
    let t = f.timing;
    let mut tbl = format!(
        "| stage | seconds per run |\n|---|---:|\n| PCA projection | {:.1} |\n| BPM | {:.1} |\n| dynamics simulation, rendering and the rest | {:.1} |\n| total | {:.1} |\n",
        t.pca, t.bpm, t.sim_and_rest, t.total
    );
    if !f.shard_timings.is_empty() {
        let _ = write!(
            tbl,
            "\nThe mean over {} shards (each shard's learners share its world and clock); per shard:\n\n| shard | PCA projection | BPM | simulation, rendering and the rest | total |\n|---|---:|---:|---:|---:|\n",
            f.shard_timings.len()
        );
        for (name, s) in &f.shard_timings {
            let _ = writeln!(tbl, "| {name} | {:.1} | {:.1} | {:.1} | {:.1} |", s.pca, s.bpm, s.sim_and_rest, s.total);
        }
    }
    tbl
}

/// The rows of `summary.md`'s learner table, learner i being global learner `first + i`.
fn learner_rows(judged: &[Judged], first: usize) -> String {
    let mut md = String::new();
    for (i, l) in judged.iter().enumerate() {
        let (goal, dist) = match l.rl_check {
            Some((g, d)) => (g.to_string(), format!("{:.2} cm", d * 100.0)),
            None => ("–".into(), "–".into()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {goal} | {dist} | {} |",
            first + i,
            l.from_rl,
            l.from_demo,
            l.from_rl && l.from_demo,
            l.stopped.clone().unwrap_or_default()
        );
    }
    md
}

/// Eq. (17)'s line and what the wall clock T covers, for `summary.md`.
fn eq17_and_clock(f: &RunFacts, k: usize, full: bool, expected: f64) -> (String, String) {
    let eq17 = if !full {
        format!(
            "not given: the run stopped after {} of its {} episodes, so p is not the success rate of N_max-episode runs",
            f.episodes, f.n_max
        )
    } else if expected.is_finite() {
        format!("T / p = {expected:.1} s (paper: 28,000 s)")
    } else {
        "∞ (no run succeeded)".into()
    };
    let clock = if f.shard_timings.is_empty() {
        format!("the {k} runs share one world and one wall clock: {:.1} s for all of them", f.wall)
    } else {
        format!(
            "the mean over {} shards, each of whose runs share one world and clock; the longest shard took {:.1} s",
            f.shard_timings.len(),
            f.wall
        )
    };
    (eq17, clock)
}
