//! Regression (issue 26, item 9): coordinates stored as float32 far from the origin are
//! quantised by the file itself (at 1e9 mm consecutive float32 values are 64 mm apart), and
//! AsBuilt read them without a word. Readers now note which coordinates came as float32, and
//! a warning gives the spacing in millimetres when it exceeds 0.1 mm.
mod common;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, ReadParams};
use common::tmp_dir;

fn ply(xs: &[f32], ty: &str) -> Vec<u8> {
    let mut d = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\nend_header\n",
        xs.len()
    )
    .into_bytes();
    for &x in xs {
        for v in [x, 0.0, 0.0] {
            if ty == "float" {
                d.extend_from_slice(&v.to_le_bytes());
            } else {
                d.extend_from_slice(&(v as f64).to_le_bytes());
            }
        }
    }
    d
}

fn precision_warning(w: &[String]) -> Option<&String> {
    w.iter().find(|w| w.contains("float32"))
}

#[test]
fn float32_coordinates_far_from_the_origin_warn_with_the_spacing() {
    let dir = tmp_dir("f32");
    let mm = ReadParams { units: SourceUnits::Millimetre, ..Default::default() };
    let f = dir.join("far.ply");
    std::fs::write(&f, ply(&[1e9, 1e9 + 64.0], "float")).unwrap();
    let l = read_cloud(&f, &mm).unwrap();
    let w = precision_warning(&l.warnings).unwrap_or_else(|| panic!("no float32 warning: {:?}", l.warnings));
    assert!(w.contains("64 mm"), "{w}");
    // The same in metres: 1e6 m is 1e9 mm, float32 steps there are 0.0625 m.
    let m = ReadParams { units: SourceUnits::Metre, ..Default::default() };
    std::fs::write(&f, ply(&[1e6, 1.0], "float")).unwrap();
    let l = read_cloud(&f, &m).unwrap();
    let w = precision_warning(&l.warnings).unwrap_or_else(|| panic!("no float32 warning: {:?}", l.warnings));
    assert!(w.contains("62.5 mm"), "{w}");
    // float32 near the origin, and float64 far away: no warning.
    std::fs::write(&f, ply(&[1000.0, -2000.0], "float")).unwrap();
    assert_eq!(precision_warning(&read_cloud(&f, &mm).unwrap().warnings), None);
    std::fs::write(&f, ply(&[1e9, 1.0], "double")).unwrap();
    assert_eq!(precision_warning(&read_cloud(&f, &mm).unwrap().warnings), None);

    // PCD binary, TYPE F SIZE 4, UTM coordinates in metres (as PDAL's utm17 files): 0.5 m steps.
    let f = dir.join("utm.pcd");
    let mut d = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n".to_vec();
    for v in [289814.15f64, 4320978.61, 170.76] {
        d.extend_from_slice(&(v as f32).to_le_bytes());
    }
    std::fs::write(&f, &d).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    let w = precision_warning(&l.warnings).unwrap_or_else(|| panic!("no float32 warning: {:?}", l.warnings));
    assert!(w.contains("500 mm"), "{w}");
    std::fs::remove_dir_all(&dir).unwrap();
}
