//! `viewteach reproduce --quick` end to end: every figure and table of the report exists and is
//! non-trivial.

mod common;
use common::Scratch;
use std::process::Command;

#[test]
fn quick_reproduction_writes_every_figure_and_table() {
    let out = Scratch::new("reproduce");
    let st = Command::new(env!("CARGO_BIN_EXE_viewteach"))
        .args(["reproduce", "--quick", "--episodes", "12", "--learners", "2", "--out"])
        .arg(&out)
        .status()
        .expect("viewteach runs");
    assert!(st.success(), "reproduce failed: {st}");
    let md = std::fs::read_to_string(out.join("README.md")).unwrap();
    for needle in [
        "Quick run",
        "Fig. 5",
        "Fig. 6",
        "Fig. 7",
        "Fig. 8",
        "Fig. 9",
        "Fig. 10",
        "Fig. 11",
        "Fig. 12",
        "Fig. 13",
        "Fig. 14",
        "Fig. 15",
        "Table I as used",
        "Table II",
        "Table III",
        "eq. (17)",
        "28,000",
        "git commit",
    ] {
        assert!(md.contains(needle), "report lacks `{needle}`");
    }
    for task in ["push", "pick_place"] {
        for f in [
            "demo-strip.png",
            "sl-from-rl-start.png",
            "rl-from-rl-start.png",
            "fig5.png",
            "fig5.csv",
            "eval/success-map.png",
            "eval/eval.csv",
            "eval/eval-compare.csv",
            "rl/learning-curve.png",
            "rl/summary.md",
            "rl/summary.json",
            "rl/timing.md",
            "rl/learner-0.csv",
            "rl/learner-0.model",
            "sl.model",
            "sl-eigen.png",
            "sl-loss.png",
        ] {
            let p = out.join(task).join(f);
            let len = std::fs::metadata(&p).unwrap_or_else(|_| panic!("{} is missing", p.display())).len();
            assert!(len > 100, "{} is trivial ({len} bytes)", p.display());
        }
        let img = image::open(out.join(task).join("eval/success-map.png")).unwrap().to_rgb8();
        let distinct: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        assert!(distinct.len() > 10, "{task}: success map has content");
        // The summary gives, per learner, the run success and beside it the view-based goal and
        // final distance from the RL start.
        let md = std::fs::read_to_string(out.join(task).join("rl/summary.md")).unwrap();
        let row0 = md.lines().find(|l| l.starts_with("| 0 |")).unwrap_or_else(|| panic!("{task}: no learner row in {md}"));
        assert_eq!(row0.matches('|').count(), 8, "{task}: learner row has 7 columns: {row0}");
        assert!(row0.contains(" cm |"), "{task}: final distance in cm: {row0}");
        let json = std::fs::read_to_string(out.join(task).join("rl/summary.json")).unwrap();
        for key in ["\"success\":[", "\"view_based_goal_from_rl_start\":[", "\"final_distance_from_rl_start_m\":["] {
            let at = json.find(key).unwrap_or_else(|| panic!("{task}: {key} missing in {json}"));
            let list = &json[at + key.len()..];
            let n = list[..list.find(']').unwrap()].split(',').count();
            assert_eq!(n, 2, "{task}: {key} lists one entry per learner: {json}");
        }
        let fig5 = std::fs::read_to_string(out.join(task).join("fig5.csv")).unwrap();
        let header = fig5.lines().next().unwrap().split(',').count();
        for (i, line) in fig5.lines().enumerate() {
            assert_eq!(line.split(',').count(), header, "{task}: fig5.csv line {} has the wrong field count: {line}", i + 1);
        }
        let csv = std::fs::read_to_string(out.join(task).join("rl/learner-0.csv")).unwrap();
        assert_eq!(csv.lines().count(), 13, "{task}: 12 episodes logged");
    }
}

/// The default evaluation grid of a scene with an RL start holds that start and the demo's, so
/// the success maps (Figs. 9, 14) can show what RL changed there.
#[test]
fn default_grid_holds_the_rl_start_and_the_demo_start() {
    for path in ["scenes/push.toml", "scenes/pick_place.toml"] {
        let scene = viewteach::scene::Scene::load(path).unwrap();
        let grid = viewteach::eval::Grid::default_for(&scene);
        let starts = grid.starts(&scene);
        let rl = scene.demo.rl_start.expect("bundled scenes have an RL start");
        let demo = viewteach::app::scene_start(&scene);
        let has = |x: f32, y: f32| starts.iter().any(|s| (s.x - x).abs() < 1e-5 && (s.y - y).abs() < 1e-5);
        assert!(has(rl[0], rl[1]), "{path}: RL start {rl:?} not on the grid");
        assert!(has(demo.x, demo.y), "{path}: demo start not on the grid");
    }
}
