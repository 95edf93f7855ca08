//! Nothing a user types destroys data or exhausts the machine (issue 20). Every subcommand is
//! run over a table of bad arguments — NaN/inf numbers, off-table and inside-the-hand cube
//! starts, zero counts, output = input (same path, symlink, hard link), an output over another
//! kind of file, folders holding other files, `/dev/zero`, a FIFO, a sparse 10 GB file, a file
//! truncated after its header and a header declaring a 100 GB tensor as inputs — and each must
//! exit with 1 or 2, name the flag or file, not panic, stay within a 2 GiB address space
//! (`ulimit -v`, so an attempt at a large allocation aborts and fails the case), and leave
//! every file of the folder byte-identical, with nothing added.

mod common;
use common::Scratch;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Address-space limit of every refused command, KiB.
const VMEM_KIB: u64 = 2 << 20;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_viewteach")
}

/// Runs the binary in `dir` under `ulimit -v`.
fn run(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("ulimit -v {VMEM_KIB} && exec \"$0\" \"$@\""))
        .arg(bin())
        .args(args)
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    (o.status.code(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

/// Every entry of `dir` (recursively): regular files by content (files over 64 MiB by length and
/// modification time), others by kind.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let md = std::fs::symlink_metadata(&p).unwrap();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            if md.is_dir() {
                stack.push(p);
                out.insert(rel, b"<dir>".to_vec());
            } else if md.file_type().is_symlink() {
                out.insert(rel, format!("<symlink {}>", std::fs::read_link(&p).unwrap().display()).into_bytes());
            } else if md.is_file() && md.len() > 64 << 20 {
                // The sparse 10 GB file: its length and modification time.
                out.insert(rel, format!("<big {} bytes, modified {:?}>", md.len(), md.modified().unwrap()).into_bytes());
            } else if md.is_file() {
                out.insert(rel, std::fs::read(&p).unwrap());
            } else {
                out.insert(rel, b"<special>".to_vec());
            }
        }
    }
    out
}

fn ok(dir: &Path, args: &[&str]) {
    let (code, out) = run(dir, args);
    assert_eq!(code, Some(0), "setup: viewteach {}: {out}", args.join(" "));
}

/// A safetensors file whose header declares `declared` bytes of one F32 tensor and which holds
/// `body` bytes after the header.
fn declaring(path: &Path, declared: u64, body: usize) {
    let h = format!(
        "{{\"__metadata__\":{{\"format\":\"viewteach-model\"}},\"pca_mean\":{{\"dtype\":\"F32\",\"shape\":[{}],\"data_offsets\":[0,{declared}]}}}}",
        declared / 4
    );
    let mut b = (h.len() as u64).to_le_bytes().to_vec();
    b.extend_from_slice(h.as_bytes());
    b.resize(b.len() + body, 0);
    std::fs::write(path, b).unwrap();
}

#[test]
fn bad_arguments_are_refused_naming_the_flag_or_file_and_nothing_is_touched() {
    let dir = Scratch::new("guard");
    ok(&dir, &["demo", "push", "--out", "push.demo"]);
    ok(&dir, &["train", "push", "--demos", "push.demo", "--out", "push.model"]);
    ok(&dir, &["scenes", "--write", "."]);
    ok(&dir, &["render", "push", "--out", "view.png"]);
    std::os::unix::fs::symlink("push.demo", dir.join("link.demo")).unwrap();
    std::fs::hard_link(dir.join("push.demo"), dir.join("hard.demo")).unwrap();
    assert!(Command::new("mkfifo").arg(dir.join("fifo")).status().unwrap().success());
    std::fs::File::create(dir.join("sparse.model")).unwrap().set_len(10 << 30).unwrap();
    // Truncated right after the header.
    let demo = std::fs::read(dir.join("push.demo")).unwrap();
    let n = u64::from_le_bytes(demo[..8].try_into().unwrap()) as usize;
    std::fs::write(dir.join("trunc.demo"), &demo[..8 + n]).unwrap();
    let model = std::fs::read(dir.join("push.model")).unwrap();
    let n = u64::from_le_bytes(model[..8].try_into().unwrap()) as usize;
    std::fs::write(dir.join("trunc.model"), &model[..8 + n]).unwrap();
    // A 100 GB tensor declared by a 1 kB file.
    declaring(&dir.join("huge.model"), 100_000_000_000, 1024);
    declaring(&dir.join("huge.demo"), 100_000_000_000, 1024);
    // A cube start inside the hand at its initial pose, and one for the grid.
    let scene = viewteach::scene::Scene::load(dir.join("push.toml")).unwrap();
    let s0 = viewteach::app::scene_start(&scene);
    let inside = (-40..=40)
        .flat_map(|i| (-40..=40).map(move |j| (i as f32 * 0.005, j as f32 * 0.005)))
        .find(|&(x, y)| {
            viewteach::physics::world::start_overlaps_hand(&scene.physics, viewteach::physics::CubeStart { x, y, yaw: s0.yaw }).is_some()
        })
        .expect("a start inside the hand");
    let inside = format!("{},{}", inside.0, inside.1);
    let grid_inside = format!(
        "--grid={}:{}:1,{}:{}:1",
        inside.split(',').next().unwrap(),
        inside.split(',').next().unwrap(),
        inside.split(',').nth(1).unwrap(),
        inside.split(',').nth(1).unwrap()
    );
    let i = inside.as_str();
    let g = grid_inside.as_str();

    // (arguments, a word the message must contain)
    let cases: Vec<(Vec<&str>, &str)> = vec![
        // Numbers.
        (vec!["render", "push", "--cube", "nan,0"], "--cube"),
        (vec!["render", "push", "--cube", "inf,0"], "--cube"),
        (vec!["render", "push", "--cube", "1e9,0"], "--cube"),
        (vec!["render", "push", "--cube", "5,5"], "--cube"),
        (vec!["render", "push", "--cube", i], "--cube"),
        (vec!["render", "push", "--hand", "nan,0,0,0,0"], "--hand"),
        (vec!["demo", "push", "--cube", "0,nan", "--out", "new.demo"], "--cube"),
        (vec!["demo", "push", "--cube", i, "--out", "new.demo"], "--cube"),
        (vec!["teach", "push", "--cube", "5,5", "--out", "new.demo"], "--cube"),
        (vec!["teach", "push", "--scale", "0", "--out", "new.demo"], "--scale"),
        (vec!["play", "push.model", "--cube", "5,5"], "--cube"),
        (vec!["play", "push.model", "--cube", "-inf,0"], "--cube"),
        (vec!["play", "push.model", "--cube", i], "--cube"),
        (vec!["rl", "push.model", "--start", "5,5", "--out", "run"], "--start"),
        (vec!["rl", "push.model", "--start", i, "--out", "run"], "--start"),
        (vec!["eval", "push.model", "--grid=-5:5:3,0:0:1", "--out", "ev"], "--grid"),
        (vec!["eval", "push.model", g, "--out", "ev"], "--grid"),
        (vec!["eval", "push.model", "--grid=nan:0:2,0:0:1", "--out", "ev"], "--grid"),
        (vec!["calibrate", "push.toml", "--demos", "push.demo", "--margin", "nan"], "--margin"),
        (vec!["bench", "push", "--seconds", "nan"], "--seconds"),
        (vec!["bench", "push", "--seconds", "inf"], "--seconds"),
        // Counts.
        (vec!["rl", "push.model", "--episodes", "0", "--out", "run"], "--episodes"),
        (vec!["rl", "push.model", "--learners", "0", "--out", "run"], "--learners"),
        (vec!["rl", "push.model", "--checkpoint-every", "0", "--out", "run"], "--checkpoint-every"),
        (vec!["eval", "push.model", "--grid=-0.01:0.01:0,0:0:1", "--out", "ev"], "--grid"),
        (vec!["eval", "push.model", "--grid=-0.01:0.01:2,0:0:0", "--out", "ev"], "--grid"),
        (vec!["reproduce", "--learners", "0", "--out", "rep"], "--learners"),
        (vec!["reproduce", "--episodes", "0", "--out", "rep"], "--episodes"),
        (vec!["soak", "push", "--episodes", "0"], "--episodes"),
        (vec!["soak", "push", "--steps", "0"], "--steps"),
        (vec!["bench", "push", "--episodes", "0"], "--episodes"),
        (vec!["show", "push.demo", "--frames", "0", "--strip", "s.png"], "--frames"),
        (vec!["--threads", "0", "render", "push", "--out", "new.png"], "--threads"),
        // Output = input: same path, a symlink, a hard link.
        (vec!["train", "push", "--demos", "push.demo", "--out", "push.demo"], "push.demo"),
        (vec!["train", "push", "--demos", "push.demo", "--out", "link.demo"], "link.demo"),
        (vec!["train", "push", "--demos", "push.demo", "--out", "hard.demo"], "hard.demo"),
        (vec!["train", "push.toml", "--demos", "push.demo", "--out", "push.toml"], "push.toml"),
        (vec!["demo", "push.toml", "--out", "push.toml"], "push.toml"),
        (vec!["render", "push.toml", "--out", "push.toml"], "push.toml"),
        (vec!["show", "push.demo", "--gif", "push.demo"], "push.demo"),
        (vec!["show", "push.demo", "--strip", "hard.demo"], "hard.demo"),
        (vec!["play", "push.model", "--csv", "push.model"], "push.model"),
        (vec!["play", "push.model", "--gif", "a.gif", "--strip", "a.gif"], "a.gif"),
        (vec!["rl", "learner-0.model", "--out", "."], "learner-0.model"),
        // An output over another kind of file.
        (vec!["demo", "push", "--out", "push.model"], "push.model"),
        (vec!["train", "push", "--demos", "push.demo", "--out", "view.png"], "view.png"),
        (vec!["train", "push", "--demos", "push.demo", "--out", "pick_place.toml"], "pick_place.toml"),
        (vec!["render", "push", "--out", "push.demo"], "push.demo"),
        (vec!["play", "push.model", "--csv", "push.demo"], "push.demo"),
        (vec!["show", "push.demo", "--gif", "push.model"], "push.model"),
        (vec!["distance-plot", "push", "--out", "push.demo"], "push.demo"),
        (vec!["scenes", "--write", "."], "push.toml"),
        (vec!["calibrate", "push", "--demos", "push.demo", "--write"], "--write"),
        // Output folders holding other files.
        (vec!["eval", "push.model", "--out", "."], "--out"),
        (vec!["rl", "push.model", "--out", "."], "--out"),
        (vec!["reproduce", "--quick", "--out", "."], "--out"),
        (vec!["rl", "push.model", "--resume", "--out", "fresh"], "--resume"),
        // Inputs that are not regular files or are not what their header says.
        (vec!["inspect", "/dev/zero"], "/dev/zero"),
        (vec!["replay", "/dev/zero"], "/dev/zero"),
        (vec!["show", "/dev/zero"], "/dev/zero"),
        (vec!["check", "/dev/zero"], "/dev/zero"),
        (vec!["render", "/dev/zero", "--out", "new.png"], "/dev/zero"),
        (vec!["train", "push", "--demos", "/dev/zero", "--out", "new.model"], "/dev/zero"),
        (vec!["play", "/dev/zero"], "/dev/zero"),
        (vec!["rl", "/dev/zero", "--out", "run"], "/dev/zero"),
        (vec!["eval", "/dev/zero", "--out", "ev"], "/dev/zero"),
        (vec!["inspect", "fifo"], "fifo"),
        (vec!["replay", "fifo"], "fifo"),
        (vec!["check", "fifo"], "fifo"),
        (vec!["train", "push", "--demos", "fifo", "--out", "new.model"], "fifo"),
        (vec!["rl", "push.model", "--demos", "fifo", "--out", "run"], "fifo"),
        (vec!["inspect", "."], "folder"),
        (vec!["inspect", "sparse.model"], "sparse.model"),
        (vec!["check", "sparse.model"], "sparse.model"),
        (vec!["replay", "trunc.demo"], "trunc.demo"),
        (vec!["inspect", "trunc.model"], "trunc.model"),
        (vec!["play", "trunc.model"], "trunc.model"),
        (vec!["inspect", "huge.model"], "huge.model"),
        (vec!["replay", "huge.demo"], "huge.demo"),
        (vec!["train", "push", "--demos", "huge.demo", "--out", "new.model"], "huge.demo"),
    ];
    let before = snapshot(&dir);
    let mut failures = Vec::new();
    for (args, word) in &cases {
        let (code, out) = run(&dir, args);
        let after = snapshot(&dir);
        let line = format!("viewteach {}", args.join(" "));
        if !matches!(code, Some(1) | Some(2)) {
            failures.push(format!("{line}: exit {code:?} (want 1 or 2): {out}"));
        } else if out.contains("panicked") || out.contains("memory allocation") {
            failures.push(format!("{line}: {out}"));
        } else if !out.contains(word) {
            failures.push(format!("{line}: the message does not name `{word}`: {out}"));
        } else if after != before {
            let changed: Vec<_> = after.iter().filter(|(k, v)| before.get(*k) != Some(v)).map(|(k, _)| k).collect();
            let gone: Vec<_> = before.keys().filter(|k| !after.contains_key(*k)).collect();
            failures.push(format!("{line}: the folder changed: new or changed {changed:?}, removed {gone:?}"));
        }
    }
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

#[test]
fn teach_never_overwrites_an_existing_file() {
    let dir = Scratch::new("guard-teach");
    let f = dir.join("mine.demo");
    std::fs::write(&f, b"precious").unwrap();
    assert_eq!(viewteach_guard_name(&f), dir.join("mine-1.demo"));
    std::fs::write(dir.join("mine-1.demo"), b"also").unwrap();
    assert_eq!(viewteach_guard_name(&f), dir.join("mine-2.demo"));
}

/// The name `teach --out` would save to, as printed by the CLI without a display: `teach`
/// fails to open its window here (no X server) but has chosen the name by then.
fn viewteach_guard_name(out: &Path) -> PathBuf {
    let o = Command::new(bin()).args(["teach", "push", "--out"]).arg(out).env_remove("DISPLAY").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    let saved = err.split("will be saved as ").nth(1).unwrap_or_else(|| panic!("no new name in: {err}"));
    PathBuf::from(saved.lines().next().unwrap().trim())
}

#[test]
fn demo_into_a_folder_numbers_the_files_and_keeps_the_earlier_ones() {
    let dir = Scratch::new("guard-demo-folder");
    // The README's "Several demonstrations" recipe: the same folder, several starts.
    ok(&dir, &["demo", "push", "--out", "m5/"]);
    let first = std::fs::read(dir.join("m5/push-01.demo")).unwrap();
    ok(&dir, &["demo", "push", "--cube", "0,0.01", "--out", "m5/"]);
    ok(&dir, &["demo", "push", "--cube", "0,-0.01", "--out", "m5"]);
    assert_eq!(std::fs::read(dir.join("m5/push-01.demo")).unwrap(), first, "the first demonstration was rewritten");
    for n in ["02", "03"] {
        assert!(dir.join(format!("m5/push-{n}.demo")).is_file(), "push-{n}.demo was not written");
    }
}
