//! PLY reading and writing: real scans, synthetic round trips, every encoding, and bad input.
use std::path::{Path, PathBuf};

use asbuilt_core::cloud::{PointCloud, SourceUnits};
use asbuilt_core::io::{read_cloud, write_cloud, GlobalShift, ReadParams, WriteParams};
use asbuilt_core::Error;
use nalgebra::{Point3, Vector3};

mod common;
use common::tmp_dir;

const BUNNY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/real/stanford_bunny/bun000.ply");
const PAWN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/real/scanner_sim_pawn/pawn_ring.ply");

fn sample_cloud(n: usize) -> PointCloud {
    let pts = (0..n)
        .map(|i| {
            let t = i as f64 * 0.731;
            Point3::new(t.sin() * 123.456789, -t.cos() * 1e-7, (t * 3.1).sin() * 9876.54321 + 1.0 / 3.0)
        })
        .collect();
    let mut c = PointCloud::new(pts);
    c.points[0] = Point3::new(-0.0, f64::MIN_POSITIVE, 1e-300);
    c.normals = Some((0..n).map(|i| Vector3::new(i as f64, 1.0, 2.0).normalize()).collect());
    c.colors = Some((0..n).map(|i| [(i % 256) as u8, (i * 7 % 256) as u8, 255 - (i % 256) as u8]).collect());
    c.intensity = Some((0..n).map(|i| i as f32 * 0.1).collect());
    c.scalars.push(("curvature".into(), (0..n).map(|i| (i as f64).sqrt() / 7.0).collect()));
    c.scalars.push(("ring id".into(), (0..n).map(|i| (i % 5) as f64).collect()));
    c
}

fn assert_parse_err(path: &Path, err: Error, location: &str) {
    let msg = err.to_string();
    assert!(matches!(err, Error::Parse { .. }), "{msg}");
    assert!(msg.contains(&path.display().to_string()), "message lacks the path: {msg}");
    assert!(msg.contains(location), "message lacks `{location}`: {msg}");
}

#[test]
fn bunny_ascii_with_range_grid_in_metres() {
    let p = ReadParams { units: SourceUnits::Metre, ..Default::default() };
    let l = read_cloud(BUNNY, &p).unwrap();
    let c = &l.cloud;
    assert_eq!(c.len(), 40256);
    assert_eq!(l.dropped_non_finite, 0);
    assert_eq!(c.units, SourceUnits::Metre);
    assert_eq!(c.global_shift, Vector3::zeros());
    assert!(c.normals.is_none() && c.colors.is_none() && c.scalars.is_empty());
    // First vertex line: -0.06325 0.0359793 0.0420873 (m).
    assert_eq!(c.points[0], Point3::new(-0.06325 * 1000.0, 0.0359793 * 1000.0, 0.0420873 * 1000.0));
    // The bunny scan is about 15 cm across.
    let ext = |k: usize| {
        let v = c.points.iter().map(|p| p[k]);
        v.clone().fold(f64::MIN, f64::max) - v.fold(f64::MAX, f64::min)
    };
    for k in 0..3 {
        assert!(ext(k) > 50.0 && ext(k) < 200.0, "axis {k} extent {} mm", ext(k));
    }
    assert!(!l.warnings.iter().any(|w| w.contains("no length unit")), "{:?}", l.warnings);
    assert_eq!(c.stations.len(), 1);
    assert_eq!(c.stations[0].name, "bun000");
    assert_eq!(c.stations[0].range, 0..40256);
    c.validate().unwrap();

    let default = read_cloud(BUNNY, &ReadParams::default()).unwrap();
    assert_eq!(default.cloud.units, SourceUnits::Unknown);
    assert!(default.warnings.iter().any(|w| w.contains("no length unit")));
    assert_eq!(default.cloud.points[0], Point3::new(-0.06325, 0.0359793, 0.0420873));
}

#[test]
fn pawn_binary_le_matches_raw_bytes() {
    let l = read_cloud(PAWN, &ReadParams::default()).unwrap();
    let c = &l.cloud;
    assert_eq!(c.len(), 204162);
    assert_eq!(l.dropped_non_finite, 0);
    // Oracle: decode the float triples straight from the file bytes.
    let bytes = std::fs::read(PAWN).unwrap();
    let body = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(bytes.len() - body, 204162 * 12);
    for i in [0usize, 1, 1000, 204161] {
        let f = |k: usize| {
            let o = body + i * 12 + k * 4;
            f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as f64
        };
        assert_eq!(c.points[i], Point3::new(f(0), f(1), f(2)), "point {i}");
    }
}

#[test]
fn round_trip_binary_is_bit_exact() {
    let d = tmp_dir("round_trip");
    let c = sample_cloud(1000);
    let f = d.join("out.ply");
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let p = ReadParams { units: SourceUnits::Millimetre, ..Default::default() };
    let l = read_cloud(&f, &p).unwrap();
    let r = &l.cloud;
    assert_eq!(r.len(), c.len());
    for (a, b) in r.points.iter().zip(&c.points) {
        for k in 0..3 {
            assert_eq!(a[k].to_bits(), b[k].to_bits());
        }
    }
    assert_eq!(r.normals, c.normals);
    assert_eq!(r.colors, c.colors);
    assert_eq!(r.intensity, c.intensity);
    assert_eq!(r.scalar("curvature").unwrap(), c.scalar("curvature").unwrap());
    assert_eq!(r.scalar("ring_id").unwrap(), c.scalar("ring id").unwrap());
    assert_eq!(r.units, SourceUnits::Millimetre);
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    // Only the output file is left in the directory (no temporary files).
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
}

#[test]
fn writes_never_replace_without_permission_or_the_source() {
    let d = tmp_dir("overwrite");
    let f = d.join("a.ply");
    let c = sample_cloud(10);
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let before = std::fs::read(&f).unwrap();
    let small = c.select(&[0, 1]);
    let e = write_cloud(&f, &small, &WriteParams::default()).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("exists"), "{e}");
    assert_eq!(std::fs::read(&f).unwrap(), before);
    let over = WriteParams { overwrite: true, ..Default::default() };
    write_cloud(&f, &small, &over).unwrap();
    let loaded = read_cloud(&f, &ReadParams::default()).unwrap().cloud;
    assert_eq!(loaded.len(), 2);
    let e = write_cloud(&f, &loaded, &over).unwrap_err();
    assert!(e.to_string().contains("an input of this run"), "{e}");
    assert_eq!(read_cloud(&f, &ReadParams::default()).unwrap().cloud.len(), 2);
    assert!(write_cloud(d.join("x.unknown"), &c, &WriteParams::default()).is_err());
    let mut bad = c.clone();
    bad.intensity = Some(vec![1.0]);
    assert!(matches!(write_cloud(d.join("b.ply"), &bad, &WriteParams::default()), Err(Error::InvalidInput { .. })));
    assert!(!d.join("b.ply").exists());
    assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
}

/// One header + body per encoding, same content: mixed scalar types, a face element with
/// list properties before the vertex element, an extra vertex property.
fn mixed_file(enc: &str) -> Vec<u8> {
    let mut h = format!("ply\r\nformat {enc} 1.0\r\ncomment mixed types\r\n");
    h += "element face 2\nproperty list uchar int vertex_indices\nproperty uint8 flags\n";
    h += "element vertex 3\nproperty float64 x\nproperty float y\nproperty int z\n";
    h += "property float32 nx\nproperty float ny\nproperty float nz\n";
    h += "property uchar red\nproperty uint8 green\nproperty uchar blue\n";
    h += "property short quality\nproperty ushort scan_idx\nproperty char c8\nproperty uint u32\n";
    h += "property float scalar_Intensity\n";
    h += "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";
    let faces: [(&[i32], u8); 2] = [(&[0, 1, 2], 7), (&[2, 1, 0, 1], 9)];
    type Vertex = (f64, f32, i32, [f32; 3], [u8; 3], i16, u16, i8, u32, f32);
    let verts: [Vertex; 3] = [
        (1.25, -2.5, 3, [1.0, 0.0, 0.0], [255, 0, 10], -300, 60000, -5, 4_000_000_000, 0.5),
        (-1e10, 1e-3, -7, [0.0, 1.0, 0.0], [1, 2, 3], 300, 1, 5, 0, 1.5),
        (0.1, 3.0e7, 2_000_000_000, [0.0, 0.0, -1.0], [0, 0, 0], 0, 0, 0, 1, 2.5),
    ];
    let mut b = h.into_bytes();
    match enc {
        "ascii" => {
            for (ix, fl) in faces {
                let s: Vec<String> = ix.iter().map(|i| i.to_string()).collect();
                b.extend(format!("{} {} {fl}\n", ix.len(), s.join(" ")).bytes());
            }
            b.extend(b"\n"); // blank lines are tolerated
            for v in verts {
                let line = format!(
                    "{:?} {:?} {} {:?} {:?} {:?} {} {} {} {} {} {} {} {:?}\r\n",
                    v.0,
                    v.1 as f64,
                    v.2,
                    v.3[0] as f64,
                    v.3[1] as f64,
                    v.3[2] as f64,
                    v.4[0],
                    v.4[1],
                    v.4[2],
                    v.5,
                    v.6,
                    v.7,
                    v.8,
                    v.9 as f64
                );
                b.extend(line.bytes());
            }
            b.extend(b"0 1\n");
        }
        _ => {
            let be = enc == "binary_big_endian";
            macro_rules! put {
                ($v:expr) => {
                    if be {
                        b.extend_from_slice(&$v.to_be_bytes())
                    } else {
                        b.extend_from_slice(&$v.to_le_bytes())
                    }
                };
            }
            for (ix, fl) in faces {
                b.push(ix.len() as u8);
                for &i in ix {
                    put!(i);
                }
                b.push(fl);
            }
            for v in verts {
                put!(v.0);
                put!(v.1);
                put!(v.2);
                for n in v.3 {
                    put!(n);
                }
                b.extend_from_slice(&v.4);
                put!(v.5);
                put!(v.6);
                put!(v.7);
                put!(v.8);
                put!(v.9);
            }
            put!(0i32);
            put!(1i32);
        }
    }
    b
}

#[test]
fn all_encodings_and_scalar_types_agree() {
    let d = tmp_dir("encodings");
    let mut clouds = Vec::new();
    for enc in ["ascii", "binary_little_endian", "binary_big_endian"] {
        let f = d.join(format!("{enc}.ply"));
        std::fs::write(&f, mixed_file(enc)).unwrap();
        let p = ReadParams { global_shift: GlobalShift::Off, ..Default::default() };
        let l = read_cloud(&f, &p).unwrap_or_else(|e| panic!("{enc}: {e}"));
        clouds.push(l.cloud);
    }
    let c = &clouds[0];
    assert_eq!(c.len(), 3);
    assert_eq!(c.points[0], Point3::new(1.25, -2.5, 3.0));
    assert_eq!(c.points[1], Point3::new(-1e10, 1e-3f32 as f64, -7.0));
    assert_eq!(c.points[2], Point3::new(0.1, 3.0e7, 2e9));
    assert_eq!(c.normals.as_ref().unwrap()[2], Vector3::new(0.0, 0.0, -1.0));
    assert_eq!(c.colors.as_ref().unwrap()[0], [255, 0, 10]);
    assert_eq!(c.intensity.as_ref().unwrap(), &[0.5, 1.5, 2.5]);
    assert_eq!(c.scalar("quality").unwrap(), &[-300.0, 300.0, 0.0]);
    assert_eq!(c.scalar("scan_idx").unwrap(), &[60000.0, 1.0, 0.0]);
    assert_eq!(c.scalar("c8").unwrap(), &[-5.0, 5.0, 0.0]);
    assert_eq!(c.scalar("u32").unwrap(), &[4e9, 0.0, 1.0]);
    assert_eq!(c.scalars.len(), 4);
    for other in &clouds[1..] {
        assert_eq!(other.points, c.points);
        assert_eq!(other.normals, c.normals);
        assert_eq!(other.colors, c.colors);
        assert_eq!(other.intensity, c.intensity);
        assert_eq!(other.scalars, c.scalars);
    }
}

#[test]
fn large_coordinates_are_shifted_and_restored() {
    let d = tmp_dir("shift");
    let mut c = PointCloud::new(vec![
        Point3::new(5_432_109.876_543, 2_345_678.125, 312.5),
        Point3::new(5_432_209.5, 2_345_778.062_5, 318.75),
    ]);
    c.intensity = Some(vec![1.0, 2.0]);
    let f = d.join("utm.ply");
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    let s = l.cloud.global_shift;
    assert_eq!(s, Vector3::new(5_432_000.0, 2_346_000.0, 0.0));
    assert!(l.cloud.points.iter().all(|p| p.coords.amax() < 1e4));
    assert!(l.warnings.iter().any(|w| w.contains("global shift")));
    let g = d.join("back.ply");
    write_cloud(&g, &l.cloud, &WriteParams::default()).unwrap();
    let back = read_cloud(&g, &ReadParams { global_shift: GlobalShift::Off, ..Default::default() }).unwrap();
    assert_eq!(back.cloud.points, c.points);
    assert!(back.warnings.iter().any(|w| w.contains("no global shift")));
    let fixed = read_cloud(
        &g,
        &ReadParams { global_shift: GlobalShift::Fixed(Vector3::new(1.0, 2.0, 3.0)), ..Default::default() },
    )
    .unwrap();
    assert_eq!(fixed.cloud.points[0], c.points[0] - Vector3::new(1.0, 2.0, 3.0));
    // The file states its unit (mm, in an `asbuilt units` comment): a requested unit is ignored.
    let ft =
        read_cloud(&g, &ReadParams { units: SourceUnits::Foot, global_shift: GlobalShift::Off, ..Default::default() })
            .unwrap();
    assert_eq!(ft.cloud.points[1].z, 318.75);
    assert!(ft.warnings.iter().any(|w| w.contains("states its unit (mm)")), "{:?}", ft.warnings);
}

#[test]
fn non_finite_points_are_dropped_and_counted() {
    let d = tmp_dir("nan");
    let f = d.join("nan.ply");
    let body = "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty float q\nend_header\n\
                1 2 3 10\nnan 0 0 11\n4 5 6 12\n0 inf 0 13\n7 8 9 14\n";
    std::fs::write(&f, body).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    assert_eq!(l.dropped_non_finite, 2);
    assert_eq!(l.cloud.len(), 3);
    assert_eq!(l.cloud.scalar("q").unwrap(), &[10.0, 12.0, 14.0]);
    assert_eq!(l.cloud.stations[0].range, 0..3);
    l.cloud.validate().unwrap();
}

#[test]
fn bad_input_is_an_error_with_file_and_location() {
    let d = tmp_dir("bad");
    let pawn = std::fs::read(PAWN).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let f = d.join(name);
        std::fs::write(&f, bytes).unwrap();
        f
    };
    let read = |f: &Path| read_cloud(f, &ReadParams::default());
    let ok_head = "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";

    // Truncated binary body: caught from the header against the file length.
    let f = write("truncated.ply", &pawn[..pawn.len() - 7]);
    assert_parse_err(&f, read(&f).unwrap_err(), "line 4");
    // Truncated inside a list element before the vertices.
    let mut t = b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list uchar int idx\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    t.extend([200u8, 1, 0, 0, 0]);
    let f = write("list_trunc.ply", &t);
    assert_parse_err(&f, read(&f).unwrap_err(), "byte ");
    // 10^12 points claimed in a small file: no allocation, an error at the element line.
    let huge = ok_head.replace("vertex 2", "vertex 1000000000000");
    let mut b = huge.into_bytes();
    b.extend([0u8; 24]);
    let f = write("huge.ply", &b);
    assert_parse_err(&f, read(&f).unwrap_err(), "line 3");
    let f = write("huge_ascii.ply", b"ply\nformat ascii 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n");
    assert_parse_err(&f, read(&f).unwrap_err(), "line 3");
    let f = write("overflow.ply", ok_head.replace("vertex 2", "vertex 18446744073709551615").as_bytes());
    assert_parse_err(&f, read(&f).unwrap_err(), "line 3");
    // Header problems.
    for (name, head, loc) in [
        ("noformat.ply", "ply\nelement vertex 0\nproperty float x\nend_header\n", "line 4"),
        ("twoformats.ply", "ply\nformat ascii 1.0\nformat binary_little_endian 1.0\nend_header\n", "line 3"),
        ("badformat.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n", "line 2"),
        ("badtype.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float128 x\nend_header\n", "line 4"),
        ("floatcount.ply", "ply\nformat ascii 1.0\nelement face 0\nproperty list float int i\nend_header\n", "line 4"),
        ("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n", "line 3"),
        (
            "dupprop.ply",
            "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty double x\nend_header\n",
            "line 5",
        ),
        ("dupelem.ply", "ply\nformat ascii 1.0\nelement vertex 0\nelement vertex 0\nend_header\n", "line 4"),
        ("badcount.ply", "ply\nformat ascii 1.0\nelement vertex -3\nend_header\n", "line 3"),
        ("garbled.ply", "ply\nformat ascii 1.0\nhello world\nend_header\n", "line 3"),
        ("novertex.ply", "ply\nformat ascii 1.0\nelement face 0\nend_header\n", "line 4"),
        (
            "noz.ply",
            "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nend_header\n",
            "line 3",
        ),
        ("noend.ply", "ply\nformat ascii 1.0\nelement vertex 0\n", "line 3"),
    ] {
        let f = write(name, head.as_bytes());
        assert_parse_err(&f, read(&f).unwrap_err(), loc);
    }
    // ASCII body problems.
    let ah =
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    for (name, body, loc) in [
        ("short_line.ply", "1.0 2.0 3.0\n4 5\n", "line 9"),
        ("not_number.ply", "1 2 3\n4 five 6\n", "line 9"),
        ("extra.ply", "1 2 3 4\n4 5 6\n", "line 8"),
        ("missing_line.ply", "1.0000 2.0000 3.0000\n", "line 8"),
    ] {
        let f = write(name, format!("{ah}{body}").as_bytes());
        assert_parse_err(&f, read(&f).unwrap_err(), loc);
    }
    // Empty file, binary garbage, a long binary header line.
    let f = write("empty.ply", b"");
    assert_parse_err(&f, read(&f).unwrap_err(), "byte 0");
    let garbage: Vec<u8> = (0..100_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    let f = write("garbage.ply", &garbage);
    assert_parse_err(&f, read(&f).unwrap_err(), "byte 0");
    let mut g = b"ply\n".to_vec();
    g.extend(garbage.iter().map(|&b| if b == b'\n' { 0 } else { b }));
    g.extend(std::iter::repeat_n(7u8, 2 << 20));
    let f = write("garbage_header.ply", &g);
    assert_parse_err(&f, read(&f).unwrap_err(), "line ");
    // A directory and a missing file are I/O errors naming the path.
    let dir = d.join("adir.ply");
    std::fs::create_dir(&dir).unwrap();
    let e = read(&dir).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("adir.ply"), "{e}");
    let e = read(&d.join("missing.ply")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("missing.ply"), "{e}");
    // Writing over a directory fails too.
    assert!(write_cloud(&dir, &sample_cloud(3), &WriteParams { overwrite: true, ..Default::default() }).is_err());
}

#[test]
fn every_truncation_of_a_binary_file_is_an_error_not_a_panic() {
    let d = tmp_dir("cuts");
    let mut c = sample_cloud(4);
    c.scalars.clear();
    let f = d.join("full.ply");
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let bytes = std::fs::read(&f).unwrap();
    let g = d.join("cut.ply");
    for n in 0..bytes.len() {
        std::fs::write(&g, &bytes[..n]).unwrap();
        assert!(read_cloud(&g, &ReadParams::default()).is_err(), "cut at {n} read fine");
    }
}

/// Throughput check, not a test: `cargo test --release -p asbuilt-core --test io_ply -- --ignored --nocapture`.
#[test]
#[ignore]
fn bench_binary_ply_throughput() {
    let d = tmp_dir("bench");
    let n = 5_000_000;
    let f = d.join("big.ply");
    // float x y z + uchar rgb: the common scanner layout (15 bytes per point).
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    )
    .into_bytes();
    for i in 0..n {
        for k in 0..3 {
            b.extend_from_slice(&((i * 3 + k) as f32 * 1e-3).to_le_bytes());
        }
        b.extend_from_slice(&[1, 2, 3]);
    }
    std::fs::write(&f, &b).unwrap();
    let t = std::time::Instant::now();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    let s = t.elapsed().as_secs_f64();
    assert_eq!(l.cloud.len(), n);
    println!("binary PLY: {:.0} MB/s, {:.1} Mpts/s", b.len() as f64 / s / 1e6, n as f64 / s / 1e6);
    let g = d.join("out.ply");
    let t = std::time::Instant::now();
    write_cloud(&g, &l.cloud, &WriteParams::default()).unwrap();
    println!("write: {:.1} Mpts/s", n as f64 / t.elapsed().as_secs_f64() / 1e6);
    let _ = std::fs::remove_dir_all(&d);
}

/// Every Stanford bunny scan loads with the vertex count of SOURCES.md and the bounds that a
/// plain independent parse of its text gives.
#[test]
fn every_stanford_scan_loads_with_its_count_and_bounds() {
    let counts = [
        ("bun000", 40256),
        ("bun045", 40097),
        ("bun090", 30379),
        ("bun180", 40251),
        ("bun270", 31701),
        ("bun315", 35336),
        ("chin", 37738),
        ("ear_back", 32193),
        ("top2", 38298),
        ("top3", 36023),
    ];
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/stanford_bunny");
    for (name, n) in counts {
        let path = dir.join(format!("{name}.ply"));
        let l = read_cloud(&path, &ReadParams { units: SourceUnits::Metre, ..Default::default() }).unwrap();
        assert_eq!((l.cloud.len(), l.records), (n, n), "{name}");
        let text = std::fs::read_to_string(&path).unwrap();
        let body = text.split("end_header\n").nth(1).unwrap();
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for line in body.lines().take(n) {
            for (k, v) in line.split_whitespace().take(3).enumerate() {
                let v: f64 = v.parse().unwrap();
                lo[k] = lo[k].min(v * 1000.0);
                hi[k] = hi[k].max(v * 1000.0);
            }
        }
        let (a, b) = l.cloud.bounds(0..n).unwrap();
        assert_eq!(([a.x, a.y, a.z], [b.x, b.y, b.z]), (lo, hi), "{name}");
    }
}
