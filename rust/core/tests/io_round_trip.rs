//! Write → read round trips across formats: every field, the stations with their poses, the
//! source unit and the global shift come back; bit for bit wherever the format stores the values
//! as they are.
use std::path::PathBuf;

use asbuilt_core::cloud::{PointCloud, SourceUnits, Station};
use asbuilt_core::io::{read_cloud, write_cloud, Loaded, ReadParams, WriteParams};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

mod common;
use common::tmp_dir;

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn bits(p: &Point3<f64>) -> [u64; 3] {
    [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]
}

/// Two stations, the second posed, with every kind of field. Coordinates are metre values
/// converted to mm, as a reader makes them (E57 stores metres: an arbitrary mm value has no
/// metre value that converts back to it exactly, see `io::source_coords`).
fn two_station_cloud() -> PointCloud {
    let n = 300;
    let m = |v: f64| v * 1000.0;
    let pts = (0..n)
        .map(|i| Point3::new(m((i as f64 * 0.37).sin()), m(1e-3 / (i as f64 + 3.0)), m(-(i as f64) * 1e-6)))
        .collect();
    let mut c = PointCloud::new(pts);
    c.points[0].x = -0.0;
    c.normals = Some((0..n).map(|i| Vector3::new(1.0, i as f64, 0.5).normalize()).collect());
    c.colors = Some((0..n).map(|i| [i as u8, 7, 255 - i as u8]).collect());
    c.intensity = Some((0..n).map(|i| i as f32 / 3.0).collect());
    c.scalars.push(("row".into(), (0..n).map(|i| (i / 20) as f64).collect()));
    c.scalars.push(("column".into(), (0..n).map(|i| (i % 20) as f64).collect()));
    c.scalars.push(("dev_mm".into(), (0..n).map(|i| i as f64 * 0.001 - 0.1).collect()));
    let pose = Isometry3::from_parts(
        Translation3::new(1250.5, -40.25, 1800.0),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5),
    );
    c.stations = vec![Station::new("north", 0..120), Station { name: "south 2".into(), pose, range: 120..n }];
    c
}

fn mm() -> ReadParams {
    ReadParams { units: SourceUnits::Millimetre, ..Default::default() }
}

#[test]
fn e57_keeps_every_field_and_station() {
    let d = tmp_dir("e57_fields");
    let c = two_station_cloud();
    let f = d.join("two.e57");
    write_cloud(&f, &c, &WriteParams::default()).unwrap();
    let l = read_cloud(&f, &ReadParams::default()).unwrap();
    let r = &l.cloud;
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    assert_eq!(r.units, SourceUnits::Metre);
    assert_eq!(r.len(), c.len());
    assert_eq!(r.stations.len(), 2);
    for (a, b) in r.stations.iter().zip(&c.stations) {
        assert_eq!((&a.name, &a.range), (&b.name, &b.range));
        assert_eq!(a.pose.rotation.coords, b.pose.rotation.coords, "rotation bit for bit");
        assert!((a.pose.translation.vector - b.pose.translation.vector).norm() < 1e-9);
    }
    // The unposed station is bit for bit; the posed one goes through pose⁻¹ and back.
    for i in 0..120 {
        assert_eq!(bits(&r.points[i]), bits(&c.points[i]), "point {i}");
    }
    let worst = (120..c.len()).map(|i| (r.points[i] - c.points[i]).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "posed station moved by {worst} mm");
    let nworst = (0..c.len())
        .map(|i| (r.normals.as_ref().unwrap()[i] - c.normals.as_ref().unwrap()[i]).norm())
        .fold(0.0, f64::max);
    assert!(nworst < 1e-14, "normals differ by {nworst}");
    assert_eq!(r.colors, c.colors);
    assert_eq!(r.intensity, c.intensity);
    for name in ["row", "column", "dev_mm"] {
        assert_eq!(r.scalar(name), c.scalar(name), "{name}");
    }
    assert_eq!(r.scalars.len(), 3);
}

#[test]
fn real_e57_files_survive_e57_and_ply() {
    let d = tmp_dir("e57_real");
    for name in ["pumpAVisualReferenceImage.e57", "PDAL_A_moved_B.e57", "bunnyInt32.e57", "tiny_spherical.e57"] {
        let a = read_cloud(real("e57").join(name), &ReadParams::default()).unwrap().cloud;
        for ext in ["e57", "ply"] {
            let f = d.join(format!("{name}.{ext}"));
            let units = if ext == "e57" { SourceUnits::Metre } else { a.units };
            write_cloud(&f, &a, &WriteParams { units, ..Default::default() }).unwrap();
            let b: Loaded = read_cloud(&f, &ReadParams::default()).unwrap();
            let b = b.cloud;
            assert_eq!(b.units, a.units, "{name} via {ext}");
            assert_eq!(b.global_shift, a.global_shift, "{name} via {ext}");
            assert_eq!(b.len(), a.len(), "{name} via {ext}");
            assert_eq!(b.stations.len(), a.stations.len(), "{name} via {ext}");
            for (sa, sb) in a.stations.iter().zip(&b.stations) {
                assert_eq!((&sa.name, &sa.range), (&sb.name, &sb.range), "{name} via {ext}");
                assert_eq!(sa.pose.rotation.coords, sb.pose.rotation.coords, "{name} via {ext}");
                assert!((sa.pose.translation.vector - sb.pose.translation.vector).norm() < 1e-9, "{name} via {ext}");
                let posed = sa.pose.rotation != UnitQuaternion::identity();
                for i in sa.range.clone() {
                    if ext == "ply" || !posed {
                        assert_eq!(bits(&a.points[i]), bits(&b.points[i]), "{name} via {ext}: point {i}");
                    } else {
                        assert!((a.points[i] - b.points[i]).norm() < 1e-9, "{name} via {ext}: point {i}");
                    }
                }
            }
            assert_eq!(b.colors, a.colors, "{name} via {ext}");
            assert_eq!(b.intensity, a.intensity, "{name} via {ext}");
            assert_eq!(b.scalars, a.scalars, "{name} via {ext}");
        }
    }
}

#[test]
fn survey_feet_come_back_bit_for_bit_in_feet() {
    let d = tmp_dir("feet");
    // State-plane coordinates in US survey feet, written by some other program.
    let mut text = String::new();
    for i in 0..500 {
        let t = i as f64;
        text += &format!(
            "{:.4} {:.4} {:.3}\n",
            2_104_650.123_4 + t * 0.731,
            721_404.987_6 - t * 0.113,
            612.25 + (t * 0.1).sin()
        );
    }
    let src = d.join("site.xyz");
    std::fs::write(&src, text).unwrap();
    let a = read_cloud(&src, &ReadParams { units: SourceUnits::UsSurveyFoot, ..Default::default() }).unwrap().cloud;
    assert!(a.global_shift.norm() > 1e8, "survey coordinates are shifted");
    for ext in ["xyz", "ply", "csv"] {
        let f = d.join(format!("back.{ext}"));
        write_cloud(&f, &a, &WriteParams { units: a.units, ..Default::default() }).unwrap();
        // Text files state no unit: it is given again; the PLY says it itself.
        let units = if ext == "ply" { SourceUnits::Unknown } else { SourceUnits::UsSurveyFoot };
        let b = read_cloud(&f, &ReadParams { units, ..Default::default() }).unwrap();
        assert_eq!(b.cloud.units, SourceUnits::UsSurveyFoot, "{ext}");
        assert_eq!(b.cloud.global_shift, a.global_shift, "{ext}");
        for (p, q) in a.points.iter().zip(&b.cloud.points) {
            assert_eq!(bits(p), bits(q), "{ext}");
        }
    }
    // Written in feet, the file holds the original numbers.
    let first = std::fs::read_to_string(d.join("back.xyz")).unwrap();
    assert!(first.lines().next().unwrap().starts_with("2104650.1234 721404.9876 612.25"), "{first:.200}");
}

#[test]
fn e57_normals_extension_is_read() {
    let l = read_cloud(real("e57/testWithNormals.e57"), &ReadParams::default()).unwrap();
    let n = l.cloud.normals.as_ref().expect("normals from the nor: extension");
    assert_eq!(n.len(), l.cloud.len());
    assert!(n.iter().all(|v| (v.norm() - 1.0).abs() < 1e-6), "{n:?}");
}

#[test]
fn malformed_station_comments_are_ignored_with_a_warning() {
    let d = tmp_dir("ply_meta");
    let f = d.join("s.ply");
    write_cloud(&f, &two_station_cloud(), &WriteParams::default()).unwrap();
    let mut bytes = std::fs::read(&f).unwrap();
    let at = bytes.windows(10).position(|w| w == b"station 12").unwrap();
    bytes[at + 8..at + 11].copy_from_slice(b"121"); // second station no longer continues the first
    let g = d.join("bad.ply");
    std::fs::write(&g, bytes).unwrap();
    let l = read_cloud(&g, &mm()).unwrap();
    assert_eq!(l.cloud.stations.len(), 1);
    assert!(l.warnings.iter().any(|w| w.contains("station comments ignored")), "{:?}", l.warnings);
}
