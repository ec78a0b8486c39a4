//! Text clouds (XYZ/ASC/TXT/CSV): delimiter and layout detection, overrides, round trips, bad input.
use std::path::Path;

use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::io::xyz::{Delimiter, XyzField, XyzReadParams, XyzWriteParams};
use asbuilt_core::io::{read_cloud, write_cloud, Format, ReadParams, WriteParams};
use asbuilt_core::Error;
use nalgebra::{Point3, Vector3};

mod common;
use common::{tmp_dir};


fn mm() -> ReadParams {
    ReadParams { units: SourceUnits::Millimetre, ..Default::default() }
}

fn load(d: &Path, name: &str, text: &str, p: &ReadParams) -> asbuilt_core::Result<asbuilt_core::io::Loaded> {
    let f = d.join(name);
    std::fs::write(&f, text).unwrap();
    read_cloud(&f, p)
}

fn assert_parse_err(err: Error, file: &str, location: &str) {
    let msg = err.to_string();
    assert!(matches!(err, Error::Parse { .. }), "{msg}");
    assert!(msg.contains(file), "message lacks the file: {msg}");
    assert!(msg.contains(location), "message lacks `{location}`: {msg}");
}

#[test]
fn delimiters_are_detected() {
    let d = tmp_dir("delims");
    for (name, text) in [
        ("space.xyz", "1 2 3\n4  5   6\n"),
        ("tab.txt", "1\t2\t3\n4\t5\t6\n"),
        ("comma.csv", "1,2,3\n4, 5 ,6,\n"),
        ("semi.asc", "1;2;3\r\n4;5;6\r\n"),
    ] {
        let l = load(&d, name, text, &mm()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(l.cloud.points, vec![Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)], "{name}");
        assert!(l.warnings.is_empty(), "{name}: {:?}", l.warnings);
    }
}

#[test]
fn layouts_follow_header_or_column_count() {
    let d = tmp_dir("layouts");
    // Header with names, any order, an unknown column kept as a scalar.
    let l = load(&d, "h.csv", "Z,X,Y,Intensity,dev\n3,1,2,0.5,-0.25\n", &mm()).unwrap();
    assert_eq!(l.cloud.points[0], Point3::new(1.0, 2.0, 3.0));
    assert_eq!(l.cloud.intensity.as_ref().unwrap(), &[0.5]);
    assert_eq!(l.cloud.scalar("dev").unwrap(), &[-0.25]);
    // A comment line just before the data is the header when its names fit.
    let l = load(&d, "cc.txt", "# exported\n//X Y Z R G B\n1 2 3 10 20 30\n", &mm()).unwrap();
    assert_eq!(l.cloud.colors.as_ref().unwrap(), &[[10, 20, 30]]);
    // 4 columns: intensity.
    let l = load(&d, "i.xyz", "1 2 3 7\n", &mm()).unwrap();
    assert_eq!(l.cloud.intensity.as_ref().unwrap(), &[7.0]);
    // 6 columns: colours when integers 0–255, normals when unit length.
    let l = load(&d, "rgb.xyz", "1 2 3 255 0 7\n4 5 6 1 1 1\n", &mm()).unwrap();
    assert_eq!(l.cloud.colors.as_ref().unwrap(), &[[255, 0, 7], [1, 1, 1]]);
    assert!(l.cloud.normals.is_none());
    let l = load(&d, "n.xyz", "1 2 3 0 0 1\n4 5 6 0.6 0.8 0\n", &mm()).unwrap();
    assert_eq!(l.cloud.normals.as_ref().unwrap()[1], Vector3::new(0.6, 0.8, 0.0));
    assert!(l.cloud.colors.is_none());
    let l = load(&d, "s.xyz", "1 2 3 0.5 7 -1\n", &mm()).unwrap();
    assert_eq!(l.cloud.scalar("c4").unwrap(), &[7.0]);
    assert!(!l.warnings.is_empty());
    // 7 and 10 columns.
    let l = load(&d, "7.xyz", "1 2 3 10 20 30 0.25\n", &mm()).unwrap();
    assert_eq!(l.cloud.colors.as_ref().unwrap(), &[[10, 20, 30]]);
    assert_eq!(l.cloud.intensity.as_ref().unwrap(), &[0.25]);
    let l = load(&d, "10.xyz", "1 2 3 0 1 0 9 8 7 4\n", &mm()).unwrap();
    assert_eq!(l.cloud.normals.as_ref().unwrap()[0], Vector3::new(0.0, 1.0, 0.0));
    assert_eq!(l.cloud.colors.as_ref().unwrap(), &[[9, 8, 7]]);
    assert_eq!(l.cloud.intensity.as_ref().unwrap(), &[4.0]);
    // 5 columns: scalars with a warning.
    let l = load(&d, "5.xyz", "1 2 3 4 5\n", &mm()).unwrap();
    assert_eq!(l.cloud.scalar("c3").unwrap(), &[4.0]);
    assert!(!l.warnings.is_empty());
}

#[test]
fn explicit_parameters_override_detection() {
    let d = tmp_dir("explicit");
    let p = ReadParams {
        units: SourceUnits::Metre,
        xyz: XyzReadParams {
            delimiter: Some(Delimiter::Comma),
            columns: Some(vec![XyzField::Skip, XyzField::Y, XyzField::X, XyzField::Z, XyzField::Scalar("t".into())]),
            skip_lines: 2,
            header: Some(false),
        },
        ..Default::default()
    };
    let l = load(
        &d,
        "e.dat",
        "garbage line one\nid;whatever\n9,0.002,0.001,0.003,5,extra\n",
        &ReadParams { format: Some(Format::Xyz), ..p },
    )
    .unwrap();
    assert_eq!(l.cloud.points[0], Point3::new(1.0, 2.0, 3.0));
    assert_eq!(l.cloud.units, SourceUnits::Metre);
    assert_eq!(l.cloud.scalar("t").unwrap(), &[5.0]);
    assert!(l.warnings.iter().any(|w| w.contains("extra")), "{:?}", l.warnings);
    // Colours given as 0–1 floats.
    let p = ReadParams {
        xyz: XyzReadParams {
            columns: Some(vec![XyzField::X, XyzField::Y, XyzField::Z, XyzField::R, XyzField::G, XyzField::B]),
            ..Default::default()
        },
        ..mm()
    };
    let l = load(&d, "f.xyz", "0 0 0 1 0.5 0\n", &p).unwrap();
    assert_eq!(l.cloud.colors.as_ref().unwrap(), &[[255, 128, 0]]);
    // A layout without z is an error.
    let p = ReadParams {
        xyz: XyzReadParams { columns: Some(vec![XyzField::X, XyzField::Y, XyzField::Skip]), ..Default::default() },
        ..mm()
    };
    assert!(load(&d, "noz.xyz", "1 2 3\n", &p).is_err());
}

fn sample_cloud(n: usize) -> PointCloud {
    let pts = (0..n)
        .map(|i| Point3::new((i as f64 * 0.37).sin() * 1e3, 1.0 / (i as f64 + 3.0), -(i as f64) * 1e-9))
        .collect();
    let mut c = PointCloud::new(pts);
    c.points[0].x = -0.0;
    c.normals = Some((0..n).map(|i| Vector3::new(1.0, i as f64, 0.5).normalize()).collect());
    c.colors = Some((0..n).map(|i| [i as u8, 0, 255]).collect());
    c.intensity = Some((0..n).map(|i| i as f32 / 3.0).collect());
    c.scalars.push(("dev mm".into(), (0..n).map(|i| i as f64 * 0.001).collect()));
    c
}

#[test]
fn round_trips_are_bit_exact() {
    let d = tmp_dir("round_trip");
    let c = sample_cloud(200);
    for name in ["a.xyz", "b.csv", "c.txt"] {
        let f = d.join(name);
        write_cloud(&f, &c, &WriteParams::default()).unwrap();
        let l = read_cloud(&f, &mm()).unwrap();
        let r = &l.cloud;
        assert_eq!(r.len(), c.len());
        for (a, b) in r.points.iter().zip(&c.points) {
            for k in 0..3 {
                assert_eq!(a[k].to_bits(), b[k].to_bits(), "{name}");
            }
        }
        assert_eq!(r.normals, c.normals, "{name}");
        assert_eq!(r.colors, c.colors, "{name}");
        assert_eq!(r.intensity, c.intensity, "{name}");
        assert_eq!(r.scalar("dev_mm").unwrap(), c.scalars[0].1.as_slice(), "{name}");
        assert!(l.warnings.is_empty(), "{name}: {:?}", l.warnings);
    }
    // Without a header, 10 columns are read by position; no scalars.
    let mut plain = c.clone();
    plain.scalars.clear();
    let f = d.join("plain.xyz");
    let wp = WriteParams {
        xyz: XyzWriteParams { header: Some(false), delimiter: Some(Delimiter::Tab), decimals: None },
        ..Default::default()
    };
    write_cloud(&f, &plain, &wp).unwrap();
    let r = read_cloud(&f, &mm()).unwrap().cloud;
    assert_eq!(r.points, plain.points);
    assert_eq!(r.colors, plain.colors);
    // Units on write: metres.
    let g = d.join("m.xyz");
    write_cloud(
        &g,
        &PointCloud::new(vec![Point3::new(1500.0, 0.0, -250.0)]),
        &WriteParams { units: SourceUnits::Metre, ..Default::default() },
    )
    .unwrap();
    assert_eq!(std::fs::read_to_string(&g).unwrap().trim(), "1.5 0 -0.25");
}

#[test]
fn nan_and_large_coordinates() {
    let d = tmp_dir("nan");
    let l = load(&d, "n.xyz", "1 2 3\nnan 2 3\n4 5 6\n1 -inf 1\n", &mm()).unwrap();
    assert_eq!(l.dropped_non_finite, 2);
    assert_eq!(l.cloud.points, vec![Point3::new(1.0, 2.0, 3.0), Point3::new(4.0, 5.0, 6.0)]);
    let l = load(
        &d,
        "utm.xyz",
        "512345.678 5412345.5 101.25\n512355.25 5412355.0 102.0\n",
        &ReadParams { units: SourceUnits::Metre, ..Default::default() },
    )
    .unwrap();
    assert_eq!(l.cloud.global_shift, Vector3::new(512_350_000.0, 5_412_350_000.0, 102_000.0));
    assert!(l.cloud.points.iter().all(|p| p.coords.amax() < 1e4));
    // A header-only file is an empty cloud with a warning.
    let l = load(&d, "h.csv", "x,y,z\n", &mm()).unwrap();
    assert!(l.cloud.is_empty() && l.warnings.iter().any(|w| w.contains("no points")));
}

#[test]
fn bad_input_is_an_error_with_file_and_location() {
    let d = tmp_dir("bad");
    let p = mm();
    assert_parse_err(load(&d, "empty.xyz", "", &p).unwrap_err(), "empty.xyz", "byte 0");
    assert_parse_err(load(&d, "cols.xyz", "1 2 3\n4 5 6\n7 8\n", &p).unwrap_err(), "cols.xyz", "line 3");
    assert_parse_err(load(&d, "more.xyz", "1 2 3\n4 5 6 7\n", &p).unwrap_err(), "more.xyz", "line 2");
    assert_parse_err(load(&d, "nan.csv", "x,y,z\n1,2,3\n1,two,3\n", &p).unwrap_err(), "nan.csv", "line 3");
    assert_parse_err(load(&d, "two.xyz", "1 2\n", &p).unwrap_err(), "two.xyz", "line 1");
    assert_parse_err(load(&d, "hdr.csv", "x,y,z,i\n1,2,3\n", &p).unwrap_err(), "hdr.csv", "line 2");
    assert_parse_err(load(&d, "words.txt", "hello world\nthis is text\n", &p).unwrap_err(), "words.txt", "line 2");
    let garbage: Vec<u8> = (0..50_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8).collect();
    let f = d.join("garbage.xyz");
    std::fs::write(&f, &garbage).unwrap();
    assert_parse_err(read_cloud(&f, &p).unwrap_err(), "garbage.xyz", "line ");
    let f = d.join("long.xyz");
    std::fs::write(&f, vec![b'1'; 3 << 20]).unwrap();
    assert_parse_err(read_cloud(&f, &p).unwrap_err(), "long.xyz", "line 1");
    let dir = d.join("dir.xyz");
    std::fs::create_dir(&dir).unwrap();
    let e = read_cloud(&dir, &p).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("dir.xyz"), "{e}");
    // Unknown extension without a PLY signature: a parameter error naming the file.
    let f = d.join("what.bin");
    std::fs::write(&f, "1 2 3\n").unwrap();
    let e = read_cloud(&f, &p).unwrap_err();
    assert!(e.to_string().contains("what.bin"), "{e}");
}
