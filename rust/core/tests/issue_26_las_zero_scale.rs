//! Regression (issue 26, item 8): a LAS header with a scale factor of 0 made every point collapse
//! onto the offset (x = offset + 0 · X), silently, and such a cloud then passed an inspection.
//! A scale of 0 (or NaN or infinite) is now refused, naming the axis and the header byte.
mod common;

use std::path::PathBuf;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::{assert_err, tmp_dir};

#[test]
fn zero_or_non_finite_scale_factor_is_refused_naming_the_axis() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.las");
    let data = std::fs::read(src).unwrap();
    let dir = tmp_dir("zero_scale");
    // Scale factors: three f64 at bytes 131, 139, 147 of the public header block.
    for (axis, at) in [("x", 131usize), ("y", 139), ("z", 147)] {
        for bad in [0.0f64, f64::NAN, f64::INFINITY] {
            let mut d = data.clone();
            d[at..at + 8].copy_from_slice(&bad.to_le_bytes());
            let f = dir.join(format!("scale_{axis}.las"));
            std::fs::write(&f, &d).unwrap();
            let err = match read_cloud(&f, &ReadParams::default()) {
                Ok(l) => panic!("{axis} scale {bad}: loaded {} points, first {:?}", l.cloud.len(), l.cloud.points[0]),
                Err(e) => e,
            };
            let msg = err.to_string();
            assert!(msg.contains(&format!("{axis} scale factor")), "{msg}");
            assert_err(&f, err, &format!("byte {at}"));
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
