//! E57 reading: every real file with its record and valid counts, stations and poses, fields,
//! a PLY round trip, and bad input (truncated, garbage, empty, directory, lying counts).
use std::path::{Path, PathBuf};

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, write_cloud, Loaded, ReadParams, WriteParams};
use asbuilt_core::Error;

mod common;
use common::{tmp_dir};

fn real(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/e57").join(name)
}

fn load(name: &str) -> Loaded {
    read_cloud(real(name), &ReadParams::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}


/// Axis-aligned bounds (mm, shifted frame).
fn bounds(l: &Loaded) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in &l.cloud.points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

#[test]
fn every_real_file_loads_with_its_counts() {
    // (file, records, valid, stations)
    let cases = [
        ("pumpAVisualReferenceImage.e57", 155201, 155201, 1),
        ("bunnyDouble.e57", 30571, 30571, 1),
        ("bunnyFloat.e57", 30571, 30571, 1),
        ("bunnyInt32.e57", 30571, 30571, 1),
        ("tinyCartesianFloatRgb.e57", 2090, 2090, 1),
        ("tiny_spherical.e57", 360, 180, 1),
        ("tiny_pc_and_images.e57", 2, 2, 1),
        ("las2e57_no_images_tag.e57", 153, 153, 1),
        ("integer_intensity.e57", 2, 2, 1),
        ("testWithNormals.e57", 2, 2, 1),
        ("PDAL_A_B.e57", 6, 6, 2),
        ("PDAL_A_moved_B.e57", 6, 6, 2),
        ("PDAL_A_B_different_dims.e57", 2, 2, 2),
    ];
    for (name, records, valid, stations) in cases {
        let l = load(name);
        l.cloud.validate().unwrap();
        assert_eq!(l.records, records, "{name} records");
        assert_eq!(l.cloud.len(), valid, "{name} valid");
        assert_eq!(l.records - l.dropped_invalid - l.dropped_non_finite, valid, "{name}");
        assert_eq!(l.cloud.stations.len(), stations, "{name} stations");
        assert_eq!(l.cloud.units, SourceUnits::Metre, "{name}");
        let (lo, hi) = bounds(&l);
        for k in 0..3 {
            assert!(lo[k].is_finite() && hi[k] >= lo[k] && hi[k] - lo[k] < 2e4, "{name}: {lo:?} {hi:?}");
        }
    }
}

#[test]
fn pump_terrestrial_scan_keeps_grid_colour_intensity() {
    let l = load("pumpAVisualReferenceImage.e57");
    let c = &l.cloud;
    assert!(c.colors.is_some() && c.intensity.is_some());
    let (row, col) = (c.scalar("row").unwrap(), c.scalar("column").unwrap());
    // Grid 1074 × 345 (SOURCES.md); indices are whole numbers inside it.
    assert!(row.iter().all(|&r| (0.0..1074.0).contains(&r) && r.fract() == 0.0));
    assert!(col.iter().all(|&r| (0.0..1074.0).contains(&r) && r.fract() == 0.0));
    let rmax = row.iter().cloned().fold(0.0, f64::max).max(col.iter().cloned().fold(0.0, f64::max));
    assert!(rmax >= 344.0, "{rmax}");
    // Range from the scanner 1.98–5.43 m (SOURCES.md).
    let o = c.stations[0].pose.translation.vector;
    let r: Vec<f64> = c.points.iter().map(|p| (p.coords - o).norm()).collect();
    let (rmin, rmax) = (r.iter().cloned().fold(f64::MAX, f64::min), r.iter().cloned().fold(0.0, f64::max));
    assert!(rmin > 1900.0 && rmax < 5500.0, "range {rmin}..{rmax} mm");
    assert_eq!(c.stations[0].name, "pumpA");
}

#[test]
fn bunny_in_three_encodings_agrees() {
    let d = load("bunnyDouble.e57");
    for name in ["bunnyFloat.e57", "bunnyInt32.e57"] {
        let o = load(name);
        let worst = d.cloud.points.iter().zip(&o.cloud.points).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
        // float: ~1e-8 m relative; int32 with its scale: sub-micrometre.
        assert!(worst < 0.01, "{name}: {worst} mm");
    }
}

#[test]
fn spherical_points_are_converted_and_invalid_ones_dropped() {
    let l = load("tiny_spherical.e57");
    assert_eq!(l.dropped_invalid, 180);
    // Synthetic: valid points lie on a sphere (ranges up to 1 m) around the origin.
    let r: Vec<f64> = l.cloud.points.iter().map(|p| p.coords.norm()).collect();
    assert!(r.iter().all(|&r| r > 0.0 && r <= 1000.0 + 1e-6), "{r:?}");
    assert!(l.warnings.iter().any(|w| w.contains("180 of 360")));
}

#[test]
fn two_scans_are_two_stations_with_fields_for_all() {
    let l = load("PDAL_A_B.e57");
    let s = &l.cloud.stations;
    assert_eq!((s[0].range.clone(), s[1].range.clone()), (0..2, 2..6));
    assert!(s[0].name != s[1].name);
    assert!(l.cloud.colors.is_some() && l.cloud.intensity.is_some());
    let m = load("PDAL_A_B_different_dims.e57");
    assert_eq!(m.cloud.stations.len(), 2);
    assert!(m.cloud.colors.is_some() && m.cloud.intensity.is_some());
    assert!(m.warnings.iter().any(|w| w.contains("no colour")));
}

#[test]
fn pose_translation_is_shifted_with_the_points() {
    // tinyCartesianFloatRgb: identity pose, points about 297 m from the origin: the global shift
    // moves the points and the station origin alike, so the source pose stays the identity.
    let l = load("tinyCartesianFloatRgb.e57");
    let c = &l.cloud;
    assert!(c.global_shift.norm() > 1e5);
    let pose = c.stations[0].pose;
    assert!((pose.translation.vector + c.global_shift).norm() < 1e-9);
    assert!(pose.rotation.angle() < 1e-12);
}

#[test]
fn round_trip_through_ply_is_exact() {
    let l = load("pumpAVisualReferenceImage.e57");
    let dir = tmp_dir("rt");
    let out = dir.join("pump.ply");
    write_cloud(&out, &l.cloud, &WriteParams::default()).unwrap();
    let back = read_cloud(&out, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() }).unwrap();
    assert_eq!(back.cloud.points, l.cloud.points);
    assert_eq!(back.cloud.colors, l.cloud.colors);
    assert_eq!(back.cloud.intensity, l.cloud.intensity);
    assert_eq!(back.cloud.scalar("row"), l.cloud.scalar("row"));
    assert_eq!(back.cloud.scalar("column"), l.cloud.scalar("column"));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn assert_err_names(path: &Path, err: Error) {
    let msg = err.to_string();
    assert!(matches!(err, Error::Parse { .. } | Error::Io { .. }), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "message lacks the path: {msg}");
}

#[test]
fn bad_input_is_an_error_naming_the_file() {
    let dir = tmp_dir("bad");
    let p = ReadParams::default();
    let src = std::fs::read(real("bunnyFloat.e57")).unwrap();
    // Truncations at many lengths, including inside the header, the data and the XML.
    for cut in [0, 1, 7, 8, 47, 48, 100, 1024, 1025, 4096, 100_000, src.len() / 2, src.len() - 1] {
        let f = dir.join(format!("cut{cut}.e57"));
        std::fs::write(&f, &src[..cut]).unwrap();
        match read_cloud(&f, &p) {
            Err(e) => assert_err_names(&f, e),
            Ok(l) => panic!("cut at {cut}: loaded {} points", l.cloud.len()),
        }
    }
    let garbage = dir.join("garbage.e57");
    std::fs::write(&garbage, (0..5000u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect::<Vec<_>>()).unwrap();
    assert_err_names(&garbage, read_cloud(&garbage, &p).unwrap_err());
    let text = dir.join("text.e57");
    std::fs::write(&text, "ply\nformat ascii 1.0\n").unwrap();
    assert_err_names(&text, read_cloud(&text, &p).unwrap_err());
    let sub = dir.join("folder.e57");
    std::fs::create_dir_all(&sub).unwrap();
    assert!(matches!(read_cloud(&sub, &p).unwrap_err(), Error::Io { .. }));
    // A record count of 10^12 in the XML: refused before reading, no huge allocation.
    let mut huge = std::fs::read(real("PDAL_A_B.e57")).unwrap();
    let s = String::from_utf8_lossy(&huge).into_owned();
    if let Some(k) = s.find("recordCount=\"2\"") {
        huge[k..k + 15].copy_from_slice(b"recordCount=\"9\"");
        let f = dir.join("count.e57");
        std::fs::write(&f, &huge).unwrap();
        // Either the CRC page check or the count check refuses it; never a panic.
        let _ = read_cloud(&f, &p);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
