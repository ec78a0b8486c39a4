//! Regression (issue 26, item 9): a flipped byte in an E57 file fails the page's CRC-32C, and
//! the error said the file was "truncated". It now says that the checksum of that page does not
//! match (the data is corrupt), and names the page and its byte range.
mod common;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use common::tmp_dir;
use nalgebra::Point3;

#[test]
fn crc_mismatch_is_called_a_checksum_error() {
    let dir = tmp_dir("crc");
    let f = dir.join("good.e57");
    let pts: Vec<_> = (0..5000).map(|i| Point3::new(i as f64, (i * 7 % 13) as f64, (i % 5) as f64)).collect();
    write_cloud(&f, &PointCloud::new(pts), &WriteParams::default()).unwrap();
    let data = std::fs::read(&f).unwrap();
    assert!(data.len() > 8 * 1024);
    // Pages are 1024 bytes, the last 4 of each the CRC: corrupt a data byte in the point data
    // (page 2) and one in the last page (the XML).
    for at in [2 * 1024 + 100, data.len() - 1024 + 10] {
        let mut d = data.clone();
        d[at] ^= 0x55;
        let bad = dir.join("bad.e57");
        std::fs::write(&bad, &d).unwrap();
        let err = read_cloud(&bad, &ReadParams::default()).unwrap_err().to_string();
        let page = at / 1024;
        assert!(err.contains("checksum"), "byte {at}: {err}");
        assert!(!err.contains("truncated"), "byte {at}: {err}");
        assert!(err.contains(&format!("page {page}")), "byte {at}: {err}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
