//! `asbuilt register` on the real pawn (STEP in inches, structured-light scan of a band around
//! its base cylinder, in the scanner's frame, mm) with no initial pose. The band cannot tell a
//! spin about the cylinder's axis, and its slide along it is held only by the few points where
//! the next faces begin: the answer is "ambiguous" with both motions reported, and the axis
//! itself is the one pawn_geometry.json gives.
use std::path::PathBuf;
use std::process::Command;

use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn pawn(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/scanner_sim_pawn").join(name)
}

/// pawn_geometry.json's pose as scan[mm] → design[mm]: rotation R, translation −1000·R·t.
fn truth() -> (Rotation3<f64>, Vector3<f64>) {
    let g: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pawn("pawn_geometry.json")).unwrap()).unwrap();
    let r = &g["obj_rotation"];
    let m = Matrix3::from_fn(|i, j| r[i][j].as_f64().unwrap());
    let rot = Rotation3::from_matrix_eps(&m, 1e-15, 100, Rotation3::identity());
    let t = Vector3::from_iterator((0..3).map(|k| g["obj_translation"][k].as_f64().unwrap()));
    (rot, -(rot * t) * 1000.0)
}

#[test]
fn the_pawn_band_is_ambiguous_about_spin_and_slide_with_its_axis_found() {
    let out = Command::new(BIN)
        .args(["register", "--design"])
        .arg(pawn("PawnTargetv6.step"))
        .arg("--scan")
        .arg(pawn("pawn_ring.ply"))
        .args(["--units", "mm"])
        .output()
        .expect("run asbuilt");
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    eprintln!("{} {} rms {} weak {}", v["verdict"], v["reason"], v["rms"], v["weak"]);
    assert_eq!(out.status.code(), Some(1), "{}", v["reason"]);
    assert_eq!(v["verdict"], "ambiguous");
    let weak = v["weak"].as_array().unwrap();
    assert_eq!(weak.len(), 2, "{weak:?}");
    let m: Vec<f64> = v["matrix"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let m = Matrix4::from_row_slice(&m);
    let rot = m.fixed_view::<3, 3>(0, 0).into_owned();
    let tr = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    let (r0, t0) = truth();
    // The design's axis (z through the origin), seen from the scan by either pose.
    let axis_found = rot.transpose() * Vector3::z();
    let axis_true = r0.inverse() * Vector3::z();
    // An axis is a line: the band fits end over end as well (both ends of it are the same
    // cylinder), so which way the found axis points is not observed either.
    let tilt = axis_found.angle(&axis_true).to_degrees();
    let tilt = tilt.min(180.0 - tilt);
    let on_axis = |r: &Matrix3<f64>, t: &Vector3<f64>| Point3::from(r.transpose() * (Vector3::new(0.0, 0.0, 5.0) - t));
    let d = on_axis(&rot, &tr) - on_axis(r0.matrix(), &t0);
    let off = (d - axis_true * axis_true.dot(&d)).norm();
    eprintln!("axis tilt {tilt:.4} deg, axis offset {off:.3} mm, slide {:.3} mm", axis_true.dot(&d));
    assert!(tilt < 0.05, "axis {tilt} deg off");
    // The published pose is an estimate (its band radius is 0.23 mm larger than the CAD's).
    assert!(off < 0.1, "axis {off} mm off");
    // Spin about that axis and slide along it are the two weak motions.
    let dirs: Vec<Vector3<f64>> = weak
        .iter()
        .map(|w| Vector3::from_iterator(w["direction"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap())))
        .collect();
    assert!(dirs.iter().all(|d| d.cross(&Vector3::z()).norm() < 1e-2), "{dirs:?}");
    assert!(weak.iter().any(|w| w["axis_point"].is_null()) && weak.iter().any(|w| !w["axis_point"].is_null()));
    assert!(v["reason"].as_str().unwrap().contains("cylinder fit"), "{}", v["reason"]);
}
