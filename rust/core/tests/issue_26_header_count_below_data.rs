//! Regression (issue 26, item 8): a header that declares fewer points than the file holds made
//! PLY, LAS, PCD (binary) and E57 read the declared count and drop the rest silently.
//! (PCD ascii already warned; its case is here so that all formats are checked alike.)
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

/// CRC-32C (Castagnoli), as E57 pages carry it (stored big-endian).
fn crc32c(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= b as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 { (crc >> 1) ^ 0x82F6_3B78 } else { crc >> 1 };
        }
    }
    !crc
}

#[test]
fn e57_reads_the_declared_count_and_warns() {
    let dir = tmp_dir("e57");
    let f = dir.join("full.e57");
    let pts: Vec<_> = (0..1000).map(|i| Point3::new(i as f64, (i % 7) as f64, 0.5 * (i % 3) as f64)).collect();
    write_cloud(&f, &PointCloud::new(pts.clone()), &WriteParams::default()).unwrap();
    let full = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(full.cloud.len(), 1000);
    assert!(!full.warnings.iter().any(|w| w.contains("recordCount")), "{:?}", full.warnings);
    // recordCount="1000" -> "0600" (same length), and the page's CRC-32C made right again.
    let mut d = std::fs::read(&f).unwrap();
    let key = b"recordCount=\"1000\"";
    let at = d.windows(key.len()).position(|w| w == key).expect("recordCount in one page") + key.len() - 5;
    d[at..at + 4].copy_from_slice(b"0600");
    let page = at / 1024 * 1024;
    let crc = crc32c(&d[page..page + 1020]);
    d[page + 1020..page + 1024].copy_from_slice(&crc.to_be_bytes());
    let g = dir.join("fewer.e57");
    std::fs::write(&g, &d).unwrap();
    let l = read_cloud(&g, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.cloud.len(), 600);
    assert_eq!(l.cloud.points[..], full.cloud.points[..600]);
    assert!(warned(&l.warnings, &["declares 600 records", "holds 1000"]), "{:?}", l.warnings);
    std::fs::remove_dir_all(&dir).unwrap();
}
