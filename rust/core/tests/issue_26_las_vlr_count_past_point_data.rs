//! Regression (issue 26, item 8): PDAL's `bad_vlr_count.las` declares 3 VLRs where only 2 lie
//! before the point data; the third "starts" at the first point record and claims 33118 bytes.
//! The `las` crate read it as a VLR and failed ("header: failed to fill whole buffer"), while
//! laspy and PDAL read the 10 points. Now VLRs that do not end by the offset to the point data
//! are left out with a warning, and the points are read from that offset, as laspy does.
mod common;

use std::path::PathBuf;

use asbuilt_core::io::{read_cloud, ReadParams};
use common::tmp_dir;

#[test]
fn vlrs_past_the_point_data_are_ignored_with_a_warning() {
    let real = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.las");
    let data = std::fs::read(real).unwrap();
    let good = read_cloud(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.las"), &ReadParams::default()).unwrap();
    // simple.las has no VLRs and its points start right after the header (byte 227). Declare one
    // VLR (u32 at byte 100): its 54-byte header would be the first point record. Make its record
    // length (u16 at 227 + 20) reach past the end, as in bad_vlr_count.las; those two bytes are
    // part of the first point's GPS time, not of its coordinates.
    assert_eq!(u32::from_le_bytes(data[96..100].try_into().unwrap()), 227);
    let mut d = data.clone();
    d[100..104].copy_from_slice(&1u32.to_le_bytes());
    d[247..249].copy_from_slice(&0xFFFFu16.to_le_bytes());
    let dir = tmp_dir("vlr_count");
    let f = dir.join("bad_vlr_count.las");
    std::fs::write(&f, &d).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.cloud.len(), 1065);
    assert_eq!(l.cloud.points, good.cloud.points);
    assert!(
        l.warnings.iter().any(|w| w.contains("declares 1 VLR") && w.contains("byte 227")),
        "{:?}",
        l.warnings
    );
    std::fs::remove_dir_all(&dir).unwrap();

    // PDAL's own file, where the corpora are present.
    let pdal = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/corpora/PDAL+PDAL/test/data/las/bad_vlr_count.las");
    if pdal.exists() {
        let l = read_cloud(&pdal, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(l.cloud.len(), 10, "laspy reads 10 points");
        assert!(l.warnings.iter().any(|w| w.contains("declares 3 VLRs")), "{:?}", l.warnings);
    } else {
        eprintln!("SKIPPED the PDAL file: {} absent", pdal.display());
    }
}
