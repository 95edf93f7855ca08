//! Nothing is lost on interruption: SIGINT or SIGTERM in the middle of `demo`, `train`, `rl`,
//! `eval` and `reproduce` leaves every earlier output byte-for-byte intact, writes no partial
//! file, exits with 130, and the run can be continued (`rl --resume`, `reproduce` again).

mod common;
use common::Scratch;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_viewteach"));
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("signals-{name}"))
}

fn signal(child: &Child, sig: &str) {
    // The shell's builtin `kill`: no procps needed on the CI machine.
    let st = Command::new("sh").arg("-c").arg(format!("kill -{sig} {}", child.id())).status().unwrap();
    assert!(st.success(), "kill -{sig}");
}

/// Waits for `cond` (polling), failing after `secs`.
fn wait_for(secs: f64, what: &str, mut cond: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed().as_secs_f64() < secs, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Exit code and stderr of a finished child.
fn finish(child: Child) -> (Option<i32>, String) {
    let out = child.wait_with_output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn demo_and_model(dir: &Path) -> (PathBuf, PathBuf) {
    let demo = dir.join("push.demo");
    let model = dir.join("push.model");
    assert!(bin().args(["demo", "scenes/push.toml", "--out"]).arg(&demo).status().unwrap().success());
    assert!(bin().args(["train", "scenes/push.toml", "--demos"]).arg(&demo).arg("--out").arg(&model).status().unwrap().success());
    (demo, model)
}

fn files_in(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    v.sort();
    v
}

#[test]
fn rl_interrupted_by_sigterm_keeps_its_checkpoint_and_resumes_to_the_end() {
    let dir = tmp("rl");
    let (_, model) = demo_and_model(&dir);
    let before = files_in(&dir);
    let run = dir.join("run");
    let args = |resume: bool| {
        let mut c = bin();
        c.args(["rl"])
            .arg(&model)
            .args(["--start", "0,0.04", "--episodes", "60", "--learners", "2", "--checkpoint-every", "5", "--out"])
            .arg(&run);
        if resume {
            c.arg("--resume");
        }
        c
    };
    let child = args(false).spawn().unwrap();
    let ckpt = run.join("checkpoint.safetensors");
    wait_for(120.0, "the first checkpoint", || ckpt.exists());
    signal(&child, "TERM");
    let (code, err) = finish(child);
    assert_eq!(code, Some(130), "rl after SIGTERM: {err}");
    assert!(err.contains("interrupted"), "{err}");
    assert_eq!(files_in(&dir), before, "earlier outputs changed");
    assert!(!run.join("summary.json").exists(), "an interrupted run wrote a summary");
    // No temporary files left behind by the atomic writes.
    assert!(std::fs::read_dir(&run).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().contains(".tmp")));
    let out = args(true).output().unwrap();
    assert!(out.status.success(), "resume: {}", String::from_utf8_lossy(&out.stderr));
    let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
    assert!(summary.contains("\"episodes\": 60") || summary.contains("\"episodes\":60"), "{summary}");
}

#[test]
fn eval_interrupted_by_sigint_writes_nothing_and_keeps_the_previous_results() {
    let dir = tmp("eval");
    let (_, model) = demo_and_model(&dir);
    let out = dir.join("eval");
    // A finished small evaluation first: its files must survive the interrupted big one.
    assert!(bin().args(["eval"]).arg(&model).args(["--grid=-0.02:0.02:3,-0.02:0.02:3", "--out"]).arg(&out).status().unwrap().success());
    let before = files_in(&out);
    assert!(before.len() >= 2, "csv and map");
    let child = bin().args(["eval"]).arg(&model).args(["--grid=-0.09:0.09:40,-0.09:0.09:40", "--out"]).arg(&out).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, "INT");
    let (code, err) = finish(child);
    assert_eq!(code, Some(130), "eval after SIGINT: {err}");
    assert!(err.contains("interrupted after"), "{err}");
    assert_eq!(files_in(&out), before, "the earlier evaluation's files changed");
}

#[test]
fn train_interrupted_keeps_the_previous_model() {
    let dir = tmp("train");
    let (demo, model) = demo_and_model(&dir);
    let before = std::fs::read(&model).unwrap();
    // The bundled scene with many more epochs, so that the signal lands mid-training.
    let text = std::fs::read_to_string("scenes/push.toml").unwrap().replace("sl_epochs = 1500", "sl_epochs = 500000");
    let scene = dir.join("long.toml");
    std::fs::write(&scene, text).unwrap();
    let child = bin().args(["train"]).arg(&scene).arg("--demos").arg(&demo).arg("--out").arg(&model).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    signal(&child, "INT");
    let (code, err) = finish(child);
    assert_eq!(code, Some(130), "train after SIGINT: {err}");
    assert!(err.contains("interrupted at epoch"), "{err}");
    assert_eq!(std::fs::read(&model).unwrap(), before, "the model file changed");
}

#[test]
fn demo_output_is_either_absent_or_complete_whenever_the_signal_lands() {
    // `demo` takes a few tens of milliseconds; signals at staggered delays hit it at different
    // points. The file is written to a temporary name and renamed, so it is never partial.
    let dir = tmp("demo");
    // The last delay lands after the demo has finished: that file must exist and be complete,
    // so the completeness check below runs at least once.
    for (i, ms) in [0u64, 5, 10, 20, 40, 3000].into_iter().enumerate() {
        let out = dir.join(format!("d{i}.demo"));
        let child = bin().args(["demo", "scenes/push.toml", "--out"]).arg(&out).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = Command::new("sh").arg("-c").arg(format!("kill -TERM {} 2>/dev/null", child.id())).status();
        let (code, _) = finish(child);
        assert!(ms < 3000 || out.exists(), "demo did not write {} within 3 s", out.display());
        if out.exists() {
            let show = bin().args(["replay"]).arg(&out).output().unwrap();
            assert!(show.status.success(), "delay {ms} ms (exit {code:?}): the demo file is not complete");
        }
        let leftovers: Vec<_> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).filter(|n| n.to_string_lossy().contains(".tmp")).collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
}

#[test]
/// (The paper's learner checkpoints; `--algo vsil` has no checkpoint yet and reruns from the start.)
fn reproduce_interrupted_during_rl_continues_when_run_again() {
    let out = tmp("reproduce");
    let cmd = || {
        let mut c = bin();
        c.args(["reproduce", "--task", "push", "--quick", "--episodes", "30", "--learners", "2", "--algo", "paper", "--out"]).arg(&out);
        c
    };
    let child = cmd().spawn().unwrap();
    let ckpt = out.join("push/rl/checkpoint.safetensors");
    wait_for(300.0, "the RL checkpoint", || ckpt.exists());
    signal(&child, "TERM");
    let (code, err) = finish(child);
    assert_eq!(code, Some(130), "reproduce after SIGTERM: {err}");
    let sl = std::fs::read(out.join("push/sl.model")).unwrap();
    let o = cmd().output().unwrap();
    assert!(o.status.success(), "reproduce again: {}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("README.md").exists(), "report written");
    assert_eq!(std::fs::read(out.join("push/sl.model")).unwrap(), sl, "the rerun retrained a different SL model");
}
