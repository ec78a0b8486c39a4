//! Regression (found by `cargo fuzz run e57`, issue 3, artifact crash-ffd0ad99…): an E57 scan
//! with coordinates near 1e305 m, finite in metres, overflowed to infinity when converted to
//! millimetres, and the global shift became infinite: the loaded cloud was inconsistent. Now a
//! coordinate that is not finite in millimetres, or beyond ±1e300 mm, is dropped and counted
//! like a NaN, and the shift is computed without overflow.
mod common;

use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use common::tmp_dir;
use nalgebra::Point3;

fn check(loaded: &asbuilt_core::io::Loaded, kept: usize, dropped: usize) {
    loaded.cloud.validate().unwrap();
    assert_eq!(loaded.cloud.len(), kept);
    assert_eq!(loaded.dropped_non_finite, dropped);
    assert!(loaded.cloud.global_shift.iter().all(|c| c.is_finite()));
    assert!(loaded.cloud.points.iter().all(|p| p.iter().all(|c| c.is_finite())));
    assert!(loaded.warnings.iter().any(|w| w.contains(&format!("dropped {dropped} of"))), "{:?}", loaded.warnings);
}

#[test]
fn coordinates_overflowing_in_millimetres_are_dropped_and_counted() {
    let dir = tmp_dir("overflow");
    // XYZ in metres: 1e306 m and 5e305 m overflow or pass 1e300 mm; 1e296 m (1e299 mm) stays.
    let xyz = dir.join("huge.xyz");
    std::fs::write(&xyz, "1e306 0 0\n1 2 3\n5e305 0 0\n1e296 -1e296 0\n").unwrap();
    let l = read_cloud(&xyz, &ReadParams { units: SourceUnits::Metre, ..Default::default() }).unwrap();
    check(&l, 2, 2);
    // E57 (always metres), written by asbuilt from millimetres: 1e305 mm reads back beyond the
    // limit, the others stay.
    let mut c = PointCloud::new(vec![Point3::new(1e305, 0.0, 0.0), Point3::new(1.0, 2.0, 3.0), Point3::new(-4e299, 5.0, 6.0)]);
    c.units = SourceUnits::Metre;
    let e57 = dir.join("huge.e57");
    write_cloud(&e57, &c, &WriteParams { units: SourceUnits::Metre, ..Default::default() }).unwrap();
    let l = read_cloud(&e57, &ReadParams::default()).unwrap();
    check(&l, 2, 1);
    std::fs::remove_dir_all(&dir).unwrap();
}
