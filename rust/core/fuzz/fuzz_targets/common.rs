//! Shared body of the fuzz targets: the readers take a path, so each input is written to a
//! per-process file (in /dev/shm when it exists) and read back with the format forced.
use asbuilt_core::io::{read_cloud, Format, ReadParams};
use std::path::PathBuf;

fn scratch(ext: &str) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() { PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
    dir.join(format!("asbuilt_fuzz_{}.{ext}", std::process::id()))
}

/// Reads `data` as `format`: any `Err` is fine, a panic or an abort is a finding.
pub fn run(data: &[u8], format: Format, ext: &str) {
    let path = scratch(ext);
    if std::fs::write(&path, data).is_err() {
        return;
    }
    let params = ReadParams { format: Some(format), ..Default::default() };
    if let Ok(l) = read_cloud(&path, &params) {
        l.cloud.validate().expect("a loaded cloud is consistent");
        assert_eq!(l.cloud.len() + l.dropped_invalid + l.dropped_non_finite, l.records, "counts add up");
    }
}
