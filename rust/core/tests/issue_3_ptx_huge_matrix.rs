//! Regression (found by `cargo fuzz run ptx`, issue 3, a timeout): a PTX transform with a
//! 1e97 entry sent the nearest-rotation iteration of a non-rigid matrix into a near-endless
//! loop. Now a non-rigid matrix is applied to the points as written and the station pose keeps
//! its translation only, at once.
use asbuilt_core::io::{read_cloud, ReadParams};

#[test]
fn huge_transform_entry_loads_fast() {
    let big = format!("{}0", "4".repeat(102));
    let text = format!(
        "1\n1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 {big} 2 0\n5 6 7 1\n1 2 3 0.5\n"
    );
    let dir = std::env::temp_dir().join(format!("asbuilt_issue3_ptx_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("big.ptx");
    std::fs::write(&f, text).unwrap();
    let t = std::time::Instant::now();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert!(t.elapsed().as_secs_f64() < 1.0);
    assert_eq!(l.cloud.len(), 1);
    assert!(l.warnings.iter().any(|w| w.contains("not rigid")));
    std::fs::remove_dir_all(&dir).unwrap();
}
