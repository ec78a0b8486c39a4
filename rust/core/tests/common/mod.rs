//! Helpers shared by the `io_*` integration tests (each test binary compiles its own copy and
//! may use only some of them).
#![allow(dead_code)]
use std::path::{Path, PathBuf};

use asbuilt_core::Error;

/// A fresh, empty scratch folder for one test, unique per test binary, test and process.
pub fn tmp_dir(test: &str) -> PathBuf {
    let exe = std::env::current_exe().ok();
    let binary = exe.as_deref().and_then(Path::file_stem).and_then(|s| s.to_str()).unwrap_or("io");
    let d = std::env::temp_dir().join(format!("asbuilt_{binary}_{}_{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The error names the file and the place in it (`line N` / `byte N`).
pub fn assert_err(path: &Path, err: Error, location: &str) {
    let msg = err.to_string();
    assert!(msg.contains(&path.display().to_string()), "message lacks the path: {msg}");
    assert!(msg.contains(location), "message lacks `{location}`: {msg}");
}
