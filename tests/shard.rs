//! Shards and their merge (issue 19), run as the CLI runs them: `eval --shard I/N` parts merged
//! by `viewteach merge` give the same bytes of `eval.csv`, `eval-compare.csv` and
//! `success-map.png` as one `eval`; `rl --shard I/N` folders merged give the same learner
//! models, CSVs (wall-time column aside) and learning curve as one `rl`, for both algorithms.
//! Missing, doubled and unreadable parts are refused with the file named.

mod common;
use common::{Scratch, bin, ok, push_model, without_wall_time};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("shard-{name}"))
}

fn fails(c: &mut Command) -> String {
    let o = c.output().unwrap();
    assert!(!o.status.success(), "{c:?} should have failed");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const GRID: &str = "--grid=-0.06:0.06:5,-0.04:0.04:4";

fn eval(m: &Path, extra: &[&str], out: &Path) -> Output {
    ok(bin().arg("eval").arg(m).args([GRID, "--rl-start", "0,0.04", "--compare"]).arg(m).args(extra).arg("--out").arg(out))
}

#[test]
fn merged_eval_shards_are_byte_identical_to_one_eval() {
    let dir = tmp("eval");
    let m = push_model(&dir);
    eval(&m, &[], &dir.join("single"));
    // Shards 0 and 2 share a folder; shard 1 has its own (as on separate machines), and is run
    // twice: the second run replaces its part.
    let (a, b) = (dir.join("a"), dir.join("b"));
    eval(&m, &["--shard", "0/3"], &a);
    eval(&m, &["--shard", "2/3"], &a);
    eval(&m, &["--shard", "1/3"], &b);
    let first = read(&b.join("eval-part-1-of-3.json"));
    eval(&m, &["--threads", "1", "--shard", "1/3"], &b);
    assert_eq!(first, read(&b.join("eval-part-1-of-3.json")), "a rerun of a shard (on another thread count) gives the same part");
    let merged = dir.join("merged");
    let o = ok(bin().arg("merge").arg(&a).arg(b.join("eval-part-1-of-3.json")).arg("--out").arg(&merged));
    assert!(String::from_utf8_lossy(&o.stdout).contains("merged 3 eval shards of 20 poses"));
    for f in ["eval.csv", "eval-compare.csv", "success-map.png"] {
        assert!(read(&dir.join("single").join(f)) == read(&merged.join(f)), "{f} differs between the merge and one eval");
    }
    assert_eq!(String::from_utf8(read(&merged.join("eval.csv"))).unwrap().lines().count(), 21, "header + 20 poses");

    // Merging into the folder of the parts is allowed and gives the same.
    ok(bin().arg("merge").arg(&a).arg(&b).arg("--out").arg(&a));
    assert!(read(&dir.join("single/success-map.png")) == read(&a.join("success-map.png")));

    // A missing shard, a doubled one and a damaged part are refused by name.
    let e = fails(bin().arg("merge").arg(&a).arg("--out").arg(dir.join("m2")));
    assert!(e.contains("1/3") && e.contains("missing"), "{e}");
    let e = fails(bin().arg("merge").arg(&a).arg(&b).arg(b.join("eval-part-1-of-3.json")).arg("--out").arg(dir.join("m3")));
    assert!(e.contains("given twice"), "{e}");
    let bad = dir.join("c");
    std::fs::create_dir_all(&bad).unwrap();
    let text = String::from_utf8(first).unwrap().replace("\"grid\":", "\"grit\":");
    std::fs::write(bad.join("eval-part-1-of-3.json"), text).unwrap();
    let e = fails(bin().arg("merge").arg(&a).arg(&bad).arg("--out").arg(dir.join("m4")));
    assert!(e.contains("eval-part-1-of-3.json") && e.contains("grid"), "{e}");
    let e = fails(bin().arg("eval").arg(&m).args([GRID, "--shard", "3/3", "--out"]).arg(dir.join("m5")));
    assert!(e.contains("--shard") && e.contains("3/3"), "{e}");
}

fn rl(m: &Path, algo: &[&str], extra: &[&str], out: &Path) {
    ok(bin().arg("rl").arg(m).args(["--start", "0,0.04", "--learners", "3"]).args(algo).args(extra).arg("--out").arg(out));
}

fn rl_shards_match(name: &str, algo: &[&str], shards: usize) {
    let dir = tmp(name);
    let m = push_model(&dir);
    rl(&m, algo, &[], &dir.join("single"));
    let parts: Vec<PathBuf> = (0..shards).map(|i| dir.join(format!("part{i}"))).collect();
    for (i, p) in parts.iter().enumerate() {
        rl(&m, algo, &["--shard", &format!("{i}/{shards}")], p);
    }
    let merged = dir.join("merged");
    ok(bin().arg("merge").args(&parts).arg("--out").arg(&merged));
    let single = dir.join("single");
    for k in 0..3 {
        let name = format!("learner-{k}.model");
        assert!(read(&single.join(&name)) == read(&merged.join(&name)), "{name} differs between the merged shards and one run");
        let csv = format!("learner-{k}.csv");
        assert_eq!(without_wall_time(&single.join(&csv)), without_wall_time(&merged.join(&csv)), "{csv}");
    }
    assert!(read(&single.join("learning-curve.png")) == read(&merged.join("learning-curve.png")), "learning curve");
    let json = |p: &Path| -> serde_json::Value { serde_json::from_slice(&read(&p.join("summary.json"))).unwrap() };
    let (a, b) = (json(&single), json(&merged));
    for f in ["success", "success_from_rl_start", "success_from_demo_start", "view_based_goal_from_rl_start", "p", "learners", "seed"] {
        assert_eq!(a[f], b[f], "summary.json field {f}");
    }
    assert_eq!(b["learners"], 3);
    assert!(std::fs::read_to_string(merged.join("timing.md")).unwrap().contains(&format!("The mean over {shards} shards")));

    // A shard folder without its summary (a shard stopped midway, or not run) is refused; so is
    // merging into a shard's own folder.
    std::fs::remove_file(parts[0].join("summary.json")).unwrap();
    let e = fails(bin().arg("merge").args(&parts).arg("--out").arg(dir.join("m2")));
    assert!(e.contains(&parts[0].display().to_string()) && e.contains("run it again"), "{e}");
    let e = fails(bin().arg("merge").args(&parts[1..]).arg("--out").arg(&parts[1]));
    assert!(e.contains("shard folder"), "{e}");
}

#[test]
fn merged_paper_rl_shards_give_the_learners_of_one_run() {
    rl_shards_match("paper", &["--episodes", "8"], 2);
}

#[test]
fn merged_vsil_rl_shards_give_the_learners_of_one_run() {
    rl_shards_match("vsil", &["--algo", "vsil", "--components", "curriculum,sil,select", "--per-round", "2", "--episodes", "4"], 3);
}

#[test]
fn more_shards_than_learners_is_refused() {
    let dir = tmp("refuse");
    let m = push_model(&dir);
    let e = fails(bin().arg("rl").arg(&m).args(["--learners", "2", "--episodes", "2", "--shard", "2/3", "--out"]).arg(dir.join("r")));
    assert!(e.contains("--shard 2/3") && e.contains("at most 2 shards"), "{e}");
}

/// scripts/slurm/: each array task's command, then the merge step, run by bash as Slurm would
/// run them (no Slurm here): the same results as one process.
#[test]
fn slurm_array_scripts_give_the_single_process_results() {
    let dir = tmp("slurm");
    let m = push_model(&dir);
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_viewteach"));
    let path = format!("{}:{}", exe.parent().unwrap().display(), std::env::var("PATH").unwrap_or_default());
    let script = |name: &str, job: &str, out: &Path, task: Option<usize>| {
        let mut c = Command::new("bash");
        c.arg(format!("scripts/slurm/{name}")).env("PATH", &path).env("JOB", job).env("MODEL", &m).env("OUT", out);
        c.env("GRID", "-0.06:0.06:4,-0.04:0.04:3").env("LEARNERS", "3").env("RL_ARGS", "--episodes 4 --start 0,0.04");
        if let Some(i) = task {
            c.env("SLURM_ARRAY_TASK_ID", i.to_string()).env("SLURM_ARRAY_TASK_COUNT", "3").env("SLURM_CPUS_PER_TASK", "1");
        }
        ok(&mut c);
    };
    for job in ["eval", "rl"] {
        let out = dir.join(job);
        for i in [2, 0, 1] {
            script("shards.sbatch", job, &out, Some(i));
        }
        script("merge.sbatch", job, &out, None);
    }
    let single = dir.join("single-eval");
    ok(bin().arg("eval").arg(&m).args(["--grid=-0.06:0.06:4,-0.04:0.04:3", "--out"]).arg(&single));
    for f in ["eval.csv", "success-map.png"] {
        assert!(read(&single.join(f)) == read(&dir.join("eval/merged").join(f)), "{f}");
    }
    let single = dir.join("single-rl");
    rl(&m, &["--episodes", "4"], &[], &single);
    for k in 0..3 {
        let name = format!("learner-{k}.model");
        assert!(read(&single.join(&name)) == read(&dir.join("rl/merged").join(&name)), "{name}");
    }
}
