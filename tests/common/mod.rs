//! What several integration tests share: the CLI binary, a pushing model made by it, CSVs
//! without their wall-time column, and scratch folders. Scratch folders: one per test under the system's temporary folder,
//! removed when the test ends, passed or failed. A suite run writes about 1.2 GB of demos,
//! models and learner folders; left behind, a few dozen runs fill the disk (the CI of
//! 2026-12-21 failed with "No space left on device"). A failing test's message already names
//! the command and its stderr; set `VT_KEEP_TEST_DIRS=1` to keep the folders for a look.

#![allow(dead_code, reason = "each test file uses a part")]

pub mod hand;

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `viewteach` binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_viewteach"))
}

/// Runs `c`, which must succeed (its stderr in the message if not).
pub fn ok(c: &mut Command) -> Output {
    let o = c.output().unwrap();
    assert!(o.status.success(), "{:?}: {}", c, String::from_utf8_lossy(&o.stderr));
    o
}

/// `viewteach demo` and `train` on the bundled pushing scene into `dir`: the model's path.
pub fn push_model(dir: &Path) -> PathBuf {
    let demo = dir.join("push.demo");
    let model = dir.join("push.model");
    ok(bin().args(["demo", "scenes/push.toml", "--out"]).arg(&demo));
    ok(bin().args(["train", "scenes/push.toml", "--demos"]).arg(&demo).arg("--out").arg(&model));
    model
}

/// A CSV without its wall-time column (the only column that may differ between runs).
pub fn without_wall_time(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| h.starts_with("wall"));
    text.lines()
        .map(|l| l.split(',').enumerate().filter(|(i, _)| Some(*i) != wall).map(|(_, c)| c).collect::<Vec<_>>().join(","))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A folder `vt-{name}-{pid}`, emptied when made and removed on drop (also while a failed
/// assertion unwinds).
pub struct Scratch(PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("vt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
        Scratch(d)
    }

    /// A file path `name` inside a fresh scratch folder `vt-{folder}-{name}-{pid}`; the folder
    /// goes when the returned value is dropped.
    pub fn file(folder: &str, name: &str) -> ScratchFile {
        let dir = Scratch::new(&format!("{folder}-{name}"));
        let file = dir.join(name);
        ScratchFile { file, _dir: dir }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::env::var_os("VT_KEEP_TEST_DIRS").is_none_or(|v| v.is_empty() || v == "0") {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

impl Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<OsStr> for Scratch {
    fn as_ref(&self) -> &OsStr {
        self.0.as_os_str()
    }
}

/// A file path whose scratch folder lives as long as it does.
pub struct ScratchFile {
    file: PathBuf,
    _dir: Scratch,
}

impl Deref for ScratchFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.file
    }
}

impl AsRef<Path> for ScratchFile {
    fn as_ref(&self) -> &Path {
        &self.file
    }
}

impl AsRef<OsStr> for ScratchFile {
    fn as_ref(&self) -> &OsStr {
        self.file.as_os_str()
    }
}
