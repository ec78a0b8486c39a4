//! PTX and PTS reading: real files with counts, scans as stations, transforms, zero points, and
//! bad input.
use std::path::{Path, PathBuf};

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, Loaded, ReadParams, WriteParams};
use asbuilt_core::Error;

mod common;
use common::{tmp_dir, assert_err};

fn real(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/ptx_pts").join(name)
}

fn load(p: &Path) -> Loaded {
    read_cloud(p, &ReadParams::default()).unwrap_or_else(|e| panic!("{e}"))
}


#[test]
fn every_real_file_loads_with_its_counts() {
    // (file, records, valid, stations, colour)
    let cases = [
        ("1.2-with-color.ptx", 1065, 1065, 1, true),
        ("complex-transform.ptx", 12, 4, 1, true),
        ("multiple-and-transform.ptx", 8, 8, 2, false),
        ("autzen.pts", 10, 10, 1, true),
        ("bunny_8.pts", 8, 8, 1, false),
    ];
    for (name, records, valid, stations, color) in cases {
        let l = load(&real(name));
        l.cloud.validate().unwrap();
        assert_eq!((l.records, l.cloud.len(), l.cloud.stations.len()), (records, valid, stations), "{name}");
        assert_eq!(l.cloud.colors.is_some(), color, "{name}");
        assert_eq!(l.cloud.units, SourceUnits::Metre, "{name}");
    }
}

#[test]
fn ptx_transform_is_applied_and_scans_agree() {
    // The two scans of multiple-and-transform.ptx hold the same 4 points: the first in local
    // coordinates with a transform (incl. z scale 2), the second already transformed.
    let l = load(&real("multiple-and-transform.ptx"));
    let c = &l.cloud;
    for i in 0..4 {
        assert!((c.points[i] - c.points[i + 4]).norm() < 1e-6, "{i}: {} vs {}", c.points[i], c.points[i + 4]);
    }
    assert!(l.warnings.iter().any(|w| w.contains("not rigid")));
    // Source coordinates of the first point: 637012.24 849028.31 431.66 (m).
    let s = (c.points[0].coords + c.global_shift) / 1000.0;
    assert!((s.x - 637012.24).abs() < 1e-6 && (s.z - 431.66).abs() < 1e-6, "{s}");
    // Station 0's origin is the transform's translation.
    let o = (c.stations[0].pose.translation.vector + c.global_shift) / 1000.0;
    assert!((o.x - 600000.0).abs() < 1e-6 && (o.z - 400.0).abs() < 1e-6, "{o}");
}

#[test]
fn ptx_zero_points_are_dropped_and_the_grid_kept() {
    let l = load(&real("complex-transform.ptx"));
    assert_eq!(l.dropped_invalid, 8);
    let c = &l.cloud;
    // Column-major 2 × 6 grid: the four valid points are rows 4–5 of column 0 and rows 0–1 of column 1.
    assert_eq!(c.scalar("row").unwrap(), &[4.0, 5.0, 0.0, 1.0]);
    assert_eq!(c.scalar("column").unwrap(), &[0.0, 0.0, 1.0, 1.0]);
    // Rigid registration: the pose rotation is close to the matrix (6 decimals).
    assert!(c.stations[0].pose.rotation.angle() < 0.01);
    assert!(!l.warnings.iter().any(|w| w.contains("not rigid")));
    assert_eq!(c.colors.as_ref().unwrap()[0], [33, 38, 24]);
}

#[test]
fn pts_keeps_intensity_colour_and_round_trips() {
    let l = load(&real("autzen.pts"));
    let c = &l.cloud;
    assert_eq!(c.intensity.as_ref().unwrap()[0], -1613.0);
    assert_eq!(c.colors.as_ref().unwrap()[0], [52, 70, 64]);
    let dir = tmp_dir("rt");
    let out = dir.join("autzen.ply");
    write_cloud(&out, c, &WriteParams { units: SourceUnits::Metre, ..Default::default() }).unwrap();
    let back = read_cloud(&out, &ReadParams { units: SourceUnits::Metre, ..Default::default() }).unwrap();
    assert_eq!(back.cloud.points, c.points);
    assert_eq!(back.cloud.intensity, c.intensity);
    std::fs::remove_dir_all(&dir).unwrap();
}


#[test]
fn bad_input_is_an_error_naming_file_and_line() {
    let dir = tmp_dir("bad");
    let p = ReadParams::default();
    let w = |name: &str, data: &[u8]| {
        let f = dir.join(name);
        std::fs::write(&f, data).unwrap();
        f
    };
    let hdr = "2\n1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
    let f = w("empty.ptx", b"");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 1");
    let f = w("short.ptx", format!("{hdr}1 2 3 0.5\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line");
    let f = w("badhdr.ptx", hdr.replace("0 1 0 0\n", "0 1 0\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 8");
    let f = w("huge.ptx", format!("{}1 2 3 0.5\n", hdr.replacen("2\n1\n", "1000000\n1000000\n", 1)).as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 10");
    let f = w("word.ptx", format!("{hdr}1 2 x 0.5\n1 2 3 0.5\n").as_bytes());
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 11");
    let f = w("garbage.ptx", &(0..3000u32).map(|i| (i.wrapping_mul(2654435761) >> 9) as u8).collect::<Vec<_>>());
    assert!(read_cloud(&f, &p).is_err());
    let f = w("empty.pts", b"");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 1");
    let f = w("short.pts", b"3\n1 2 3\n4 5 6\n");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 4");
    let f = w("huge.pts", b"1000000000000\n1 2 3\n");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 1");
    let f = w("mixed.pts", b"2\n1 2 3\n1 2 3 4\n");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 3");
    let f = w("nocount.pts", b"1 2 3\n");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "line 1");
    let src = std::fs::read(real("1.2-with-color.ptx")).unwrap();
    for cut in [1, 5, 30, 100, src.len() / 2, src.len() - 30] {
        let f = w("cut.ptx", &src[..cut]);
        assert!(read_cloud(&f, &p).is_err(), "cut at {cut}");
    }
    let sub = dir.join("dir.ptx");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(matches!(read_cloud(&sub, &p).unwrap_err(), Error::Io { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}
