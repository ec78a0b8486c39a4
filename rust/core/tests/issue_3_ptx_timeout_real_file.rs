//! Regression (found by `cargo fuzz run ptx`, issue 3, artifact timeout-aa7d0434…), on the real
//! file it was mutated from: multiple-and-transform.ptx with a 4.4e102 entry in the first scan's
//! 4×4 transform. The nearest-rotation iteration of that non-rigid matrix ran for more than the
//! fuzzer's 10 s; now a non-rigid matrix is applied as written and the pose keeps only its
//! translation, at once (see issue_3_ptx_huge_matrix.rs for the synthetic case). The artifact also
//! had a damaged point line, which must then be reported by file and line without delay.
mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use asbuilt_core::io::{read_cloud, Loaded, ReadParams};
use common::{assert_err, tmp_dir};

fn patched(huge: bool, bad_point: bool) -> String {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/ptx_pts/multiple-and-transform.ptx");
    let text = std::fs::read_to_string(src).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    // Line 9: third row of the first scan's transform (`0 0 2 0`, a z scale already).
    assert_eq!(lines[8].trim(), "0 0 2 0");
    if huge {
        lines[8] = format!("0 {}0 2 0", "4".repeat(102));
    }
    // Line 13: the third point of the first scan.
    assert!(lines[12].starts_with("36784.740000 49106.660000 "));
    if bad_point {
        lines[12] = lines[12].replace("49106.660000", "4M-2106.660000");
    }
    lines.join("\n")
}

fn load(dir: &Path, name: &str, text: &str) -> (asbuilt_core::Result<Loaded>, Duration, PathBuf) {
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    let t = Instant::now();
    let r = read_cloud(&f, &ReadParams::default());
    (r, t.elapsed(), f)
}

#[test]
fn huge_transform_entry_in_real_file_loads_fast() {
    let dir = tmp_dir("huge_entry");
    let (r, dt, _) = load(&dir, "huge.ptx", &patched(true, false));
    let l = r.unwrap();
    assert!(dt < Duration::from_secs(1), "took {dt:?}");
    assert_eq!(l.records, 8);
    assert!(l.warnings.iter().any(|w| w.contains("scan 0") && w.contains("not rigid")), "{:?}", l.warnings);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn fuzz_artifact_is_a_fast_error_naming_the_line() {
    let dir = tmp_dir("artifact");
    let (r, dt, f) = load(&dir, "artifact.ptx", &patched(true, true));
    assert!(dt < Duration::from_secs(1), "took {dt:?}");
    let err = r.unwrap_err();
    assert!(err.to_string().contains("`4M-2106.660000` is not a number"), "{err}");
    assert_err(&f, err, "line 13");
    std::fs::remove_dir_all(&dir).unwrap();
}
