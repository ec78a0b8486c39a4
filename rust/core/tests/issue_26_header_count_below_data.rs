//! Regression (issue 26, item 8): a header that declares fewer points than the file holds made
//! PLY, LAS, PCD (binary) and E57 read the declared count and drop the rest silently.
//!
//! What the mature readers do (counts.csv of the corpora, and their code): laspy, PCL,
//! libE57Format and plyfile all read the declared count and ignore what follows. AsBuilt now
//! does the same and says so: a warning names the declared count and how much data follows
//! (records, bytes or lines), so that a user whose header is wrong learns that points were left
//! out.
mod common;

use std::path::PathBuf;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::io::{read_cloud, write_cloud, ReadParams, WriteParams};
use common::tmp_dir;
use nalgebra::Point3;

fn warned(w: &[String], all: &[&str]) -> bool {
    w.iter().any(|w| all.iter().all(|s| w.contains(s)))
}

#[test]
fn ply_ascii_and_binary_read_the_declared_count_and_warn() {
    let dir = tmp_dir("ply");
    let f = dir.join("ascii.ply");
    let head = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    std::fs::write(&f, format!("{head}1 2 3\n4 5 6\n7 8 9\n\n10 11 12\n")).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 2);
    assert!(warned(&l.warnings, &["2 declared `vertex` records", "2 more lines"]), "{:?}", l.warnings);

    let f = dir.join("binary.ply");
    let mut d = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in 1..=9 {
        d.extend_from_slice(&(v as f32).to_le_bytes());
    }
    std::fs::write(&f, &d).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 2);
    assert!(warned(&l.warnings, &["2 declared `vertex` records", "12 bytes"]), "{:?}", l.warnings);

    // A mesh: the faces follow the vertices, and a file that ends with them gets no warning.
    let f = dir.join("mesh.ply");
    let mesh = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    std::fs::write(&f, mesh).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 3);
    assert!(!l.warnings.iter().any(|w| w.contains("declared")), "{:?}", l.warnings);
    // A file written by AsBuilt has exactly its records: no warning.
    let f = dir.join("own.ply");
    let c = PointCloud::new(vec![Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]);
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert!(!l.warnings.iter().any(|w| w.contains("declared")), "{:?}", l.warnings);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn las_reads_the_declared_count_and_warns() {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las/simple.las");
    let mut d = std::fs::read(&src).unwrap();
    let full = read_cloud(&src, &ReadParams::default()).unwrap();
    // Legacy point count (u32 at byte 107) 1000 of the 1065 records present.
    d[107..111].copy_from_slice(&1000u32.to_le_bytes());
    let dir = tmp_dir("las");
    let f = dir.join("fewer.las");
    std::fs::write(&f, &d).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 1000);
    assert_eq!(l.cloud.points[..], full.cloud.points[..1000]);
    assert!(warned(&l.warnings, &["1000 declared points", "65 more"]), "{:?}", l.warnings);
    assert!(!full.warnings.iter().any(|w| w.contains("declared")), "{:?}", full.warnings);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn pcd_ascii_and_binary_read_the_declared_count_and_warn() {
    let dir = tmp_dir("pcd");
    let head = |n: u32, data: &str| {
        format!("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA {data}\n")
    };
    let f = dir.join("ascii.pcd");
    std::fs::write(&f, format!("{}1 2 3\n4 5 6\n7 8 9\n", head(2, "ascii"))).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 2);
    assert!(warned(&l.warnings, &["2 declared points", "line 12"]), "{:?}", l.warnings);

    let f = dir.join("binary.pcd");
    let mut d = head(2, "binary").into_bytes();
    for v in 1..=9 {
        d.extend_from_slice(&(v as f32).to_le_bytes());
    }
    std::fs::write(&f, &d).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.cloud.len(), 2);
    assert!(warned(&l.warnings, &["2 declared points", "12 bytes"]), "{:?}", l.warnings);
    std::fs::remove_dir_all(&dir).unwrap();
}
