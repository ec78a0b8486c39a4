//! LAS/LAZ reading: every real file with its count, units from the CRS, global shift, fields,
//! LAS vs LAZ agreement, and bad input.
use std::path::PathBuf;

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, Loaded, ReadParams, WriteParams};
use asbuilt_core::Error;

mod common;
use common::{tmp_dir, assert_err};

fn real(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/las").join(name)
}

fn load(name: &str, units: SourceUnits) -> Loaded {
    read_cloud(real(name), &ReadParams { units, ..Default::default() }).unwrap_or_else(|e| panic!("{name}: {e}"))
}


#[test]
fn every_real_file_loads_with_its_count_and_unit() {
    // (file, points, unit stated by the CRS or assumed, colour)
    let cases = [
        ("simple.las", 1065, SourceUnits::Metre, true),
        ("simple.laz", 1065, SourceUnits::Metre, true),
        ("autzen_trim.laz", 110000, SourceUnits::Foot, true),
        ("file_with_both_wkt_and_geotiff_vlrs.las", 25408, SourceUnits::UsSurveyFoot, false),
        ("vegetation_1_3.las", 10683, SourceUnits::Metre, false),
        ("extrabytes.las", 1065, SourceUnits::Metre, true),
        ("test1_4.las", 1000, SourceUnits::UsSurveyFoot, false),
        ("1_4_w_evlr.las", 1000, SourceUnits::UsSurveyFoot, false),
        ("simple1_4.las", 22600, SourceUnits::Metre, true),
    ];
    for (name, n, unit, color) in cases {
        let l = load(name, SourceUnits::Unknown);
        l.cloud.validate().unwrap();
        assert_eq!(l.cloud.len(), n, "{name}");
        assert_eq!(l.records, n, "{name}");
        assert_eq!(l.cloud.units, unit, "{name}");
        assert_eq!(l.cloud.colors.is_some(), color, "{name}");
        assert!(l.cloud.intensity.is_some() && l.cloud.scalar("classification").is_some(), "{name}");
        // Survey coordinates: shifted so that the stored values stay small (< 10 km).
        let big = l.cloud.points.iter().fold(0.0f64, |m, p| m.max(p.coords.amax()));
        assert!(big < 1e7, "{name}: {big} mm after shift {:?}", l.cloud.global_shift);
    }
}

#[test]
fn simple_las_in_feet_when_told_and_laz_agrees() {
    // simple.las has no CRS record (SOURCES.md: Oregon State Plane, feet): without a unit
    // metres are assumed with a warning; with `--units ft` the coordinates are feet.
    let m = load("simple.las", SourceUnits::Unknown);
    assert!(m.warnings.iter().any(|w| w.contains("no coordinate system unit")));
    let ft = load("simple.las", SourceUnits::Foot);
    assert_eq!(ft.cloud.units, SourceUnits::Foot);
    let src = |l: &Loaded, i: usize| l.cloud.points[i].coords + l.cloud.global_shift;
    // libLAS simple.las first point: 637012.24 849028.31 431.66 (ft).
    let p = src(&ft, 0) / 304.8;
    assert!((p.x - 637012.24).abs() < 1e-6 && (p.y - 849028.31).abs() < 1e-6 && (p.z - 431.66).abs() < 1e-6, "{p}");
    let z = load("simple.laz", SourceUnits::Foot);
    assert_eq!(z.cloud.points, ft.cloud.points);
    assert_eq!(z.cloud.colors, ft.cloud.colors);
    assert_eq!(z.cloud.intensity, ft.cloud.intensity);
    assert_eq!(z.cloud.scalar("classification"), ft.cloud.scalar("classification"));
    let classes: std::collections::BTreeSet<i64> =
        ft.cloud.scalar("classification").unwrap().iter().map(|&c| c as i64).collect();
    assert_eq!(classes.into_iter().collect::<Vec<_>>(), vec![1, 2]);
}

#[test]
fn round_trip_keeps_source_coordinates() {
    let l = load("autzen_trim.laz", SourceUnits::Unknown);
    let dir = tmp_dir("rt");
    let out = dir.join("autzen.ply");
    write_cloud(&out, &l.cloud, &WriteParams { units: SourceUnits::Foot, ..Default::default() }).unwrap();
    let back = read_cloud(&out, &ReadParams { units: SourceUnits::Foot, ..Default::default() }).unwrap();
    assert_eq!(back.cloud.global_shift, l.cloud.global_shift);
    let worst = back.cloud.points.iter().zip(&l.cloud.points).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst} mm");
    assert_eq!(back.cloud.colors, l.cloud.colors);
    assert_eq!(back.cloud.intensity, l.cloud.intensity);
    std::fs::remove_dir_all(&dir).unwrap();
}


#[test]
fn bad_input_is_an_error_naming_file_and_place() {
    let dir = tmp_dir("bad");
    let p = ReadParams::default();
    let w = |name: &str, data: &[u8]| {
        let f = dir.join(name);
        std::fs::write(&f, data).unwrap();
        f
    };
    let f = w("empty.las", b"");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte 0");
    let f = w("text.las", b"hello world, this is not a LAS file at all .................................................................................................................................................................................................................................................");
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "LASF");
    let src = std::fs::read(real("simple.las")).unwrap();
    // Claimed count 10^9 (legacy u32 at byte 107): refused from the header, no allocation.
    let mut huge = src.clone();
    huge[107..111].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    let f = w("huge.las", &huge);
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte 107");
    let zsrc = std::fs::read(real("simple.laz")).unwrap();
    let mut zhuge = zsrc.clone();
    zhuge[107..111].copy_from_slice(&u32::MAX.to_le_bytes());
    let f = w("huge.laz", &zhuge);
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte 107");
    for (name, data) in [("cut.las", &src), ("cut.laz", &zsrc)] {
        for cut in [10, 100, 226, 227, 300, data.len() / 2, data.len() - 1] {
            let f = w(name, &data[..cut]);
            match read_cloud(&f, &p) {
                Err(e) => assert!(e.to_string().contains(&f.display().to_string()), "{e}"),
                Ok(l) => panic!("{name} cut at {cut}: loaded {}", l.cloud.len()),
            }
        }
    }
    let mut v = src.clone();
    v[24] = 2;
    let f = w("version.las", &v);
    assert_err(&f, read_cloud(&f, &p).unwrap_err(), "byte 24");
    let sub = dir.join("dir.las");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(matches!(read_cloud(&sub, &p).unwrap_err(), Error::Io { .. }));
    std::fs::remove_dir_all(&dir).unwrap();
}
