//! Scratch folders for the integration tests: one per test under the system's temporary folder,
//! removed when the test ends, passed or failed. A suite run writes about 1.2 GB of demos,
//! models and learner folders; left behind, a few dozen runs fill the disk (the CI of
//! 2026-12-21 failed with "No space left on device"). A failing test's message already names
//! the command and its stderr; set `VT_KEEP_TEST_DIRS=1` to keep the folders for a look.

#![allow(dead_code)] // each test file uses a part

use std::ffi::OsStr;
use std::ops::Deref;
use std::path::{Path, PathBuf};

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
