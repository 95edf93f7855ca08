//! An installed tool (issue 21): the built binary, run from a temporary folder outside the
//! checkout with only bundled scene names, does the whole job (`render`, `demo`, `train`,
//! `play`, `eval`, `distance-plot`, `reproduce --quick`); every output lands in that folder
//! and nothing is written into the checkout.

mod common;
use common::Scratch;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The checkout's `git status --porcelain` with untracked and ignored files (so a `view.png` or
/// `report/` written there, which `.gitignore` hides, shows too), or `None` without git.
fn checkout_status() -> Option<String> {
    let o = Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=all", "--ignored=matching"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).into_owned())
}

/// Every file under `dir`, relative to it.
fn files(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out
}

#[test]
fn the_binary_works_from_a_folder_outside_the_checkout_and_writes_only_there() {
    let dir = Scratch::new("install");
    let checkout = std::fs::canonicalize(env!("CARGO_MANIFEST_DIR")).unwrap();
    assert!(!std::fs::canonicalize(&dir).unwrap().starts_with(&checkout), "the temporary folder must lie outside the checkout");
    let before = checkout_status();
    let run = |args: &[&str]| {
        let t0 = std::time::Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_viewteach")).args(args).current_dir(&dir).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "viewteach {}: {}\n{err}", args.join(" "), o.status);
        eprintln!("viewteach {}: {:.1} s", args.join(" "), t0.elapsed().as_secs_f64());
        (String::from_utf8_lossy(&o.stdout).into_owned(), err)
    };
    let (v, _) = run(&["--version"]);
    assert!(v.contains(env!("CARGO_PKG_VERSION")) && v.contains("git commit"), "{v}");
    let (list, _) = run(&["scenes"]);
    assert!(list.contains("push") && list.contains("pick_place"), "{list}");
    // Defaults: the bundled pushing scene (there is no scenes/push.toml here), view.png here.
    let (_, err) = run(&["render"]);
    assert!(err.contains("bundled scene `push`"), "the message says the bundled scene was used: {err}");
    run(&["render", "pick_place", "--out", "pick.png"]);
    run(&["distance-plot", "push"]);
    run(&["demo", "push", "--out", "push.demo"]);
    run(&["train", "push", "--demos", "push.demo", "--out", "push.model"]);
    run(&["play", "push.model"]);
    run(&["eval", "push.model", "--grid=-0.02:0.02:2,-0.02:0.02:2", "--out", "eval"]);
    run(&["reproduce", "--task", "push", "--quick", "--episodes", "4", "--learners", "1"]);
    run(&["scenes", "--write", "copies"]);
    let got = files(&dir);
    for f in [
        "view.png",
        "pick.png",
        "fig5.png",
        "fig5.csv",
        "push.demo",
        "push.model",
        "push-eigen.png",
        "push-recon.png",
        "push-loss.png",
        "push.play.csv",
        "eval/eval.csv",
        "eval/success-map.png",
        "report/README.md",
        "report/push/sl.model",
        "report/push/rl/summary.md",
        "report/push/eval/success-map.png",
        "copies/push.toml",
        "copies/pick_place.toml",
    ] {
        assert!(got.contains(Path::new(f)), "{f} is missing from the working folder: {got:?}");
    }
    let report = std::fs::read_to_string(dir.join("report/README.md")).unwrap();
    assert!(report.contains(&format!("git commit {}", viewteach::GIT_COMMIT)), "the report records the build's commit");
    assert_eq!(std::fs::read_to_string(dir.join("copies/push.toml")).unwrap(), include_str!("../scenes/push.toml"));
    assert_eq!(checkout_status(), before, "the checkout changed");
}

/// A folder named like a bundled scene (an earlier `--out push`) never shadows it: a folder
/// cannot be a scene, so the bundled one is used.
#[test]
fn a_folder_named_like_a_bundled_scene_does_not_shadow_it() {
    let dir = Scratch::new("shadow");
    std::fs::create_dir_all(dir.join("push")).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_viewteach")).args(["check", "push"]).current_dir(&dir).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "check push with a folder push/ here failed: {err}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("Push task"), "not the bundled push: {err}");
    // A regular file of that name still wins (and is refused here: it is no scene).
    std::fs::write(dir.join("pick_place"), "not a scene").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_viewteach")).args(["check", "pick_place"]).current_dir(&dir).output().unwrap();
    assert!(!o.status.success(), "a file named pick_place should be read, and refused");
}
