//! `asbuilt register` end to end on a generated machined part (no deformation, noise 0.02 mm):
//! with no initial pose (coarse + ICP) and started 2° and 1.5 mm off the generating pose, the
//! written pose is the generating one to < 0.01° and < 0.004 mm, the aligned cloud keeps every
//! point in order, and `inspect --pose` then measures the noise; verdicts, exit codes and the
//! refusal to overwrite.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run asbuilt")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_register_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn iso(m: &[f64]) -> Isometry3<f64> {
    let m = Matrix4::from_row_slice(m);
    let r = Rotation3::from_matrix_eps(&m.fixed_view::<3, 3>(0, 0).into_owned(), 1e-15, 100, Rotation3::identity());
    Isometry3::from_parts(Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]), UnitQuaternion::from_rotation_matrix(&r))
}

fn matrix_json(p: &Isometry3<f64>) -> String {
    let m = p.to_homogeneous();
    let rows: Vec<Vec<f64>> = (0..4).map(|i| (0..4).map(|j| m[(i, j)]).collect()).collect();
    serde_json::json!({ "matrix": rows }).to_string()
}

fn synth(dir: &Path) -> Isometry3<f64> {
    let out = run(&[
        "synth",
        "machined",
        "--out",
        dir.to_str().unwrap(),
        "--amplitude",
        "0",
        "--noise",
        "0.02",
        "--stations",
        "2",
        "--spacing",
        "1.5",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let m: Vec<f64> = t["scan_pose"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    iso(&m)
}

#[test]
fn register_recovers_the_generating_pose_and_inspect_uses_it() {
    let dir = tmp_dir("pose");
    let truth = synth(&dir);
    let off = Isometry3::from_parts(
        Translation3::new(1.0, -0.8, 0.7),
        UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(0.3, -1.0, 0.5)),
            2f64.to_radians(),
        ),
    );
    let init = dir.join("init.json");
    std::fs::write(&init, matrix_json(&(off * truth))).unwrap();
    let (design, scan, pose) = (dir.join("design.step"), dir.join("scan.ply"), dir.join("pose.json"));
    let args = [
        "register",
        "--design",
        design.to_str().unwrap(),
        "--scan",
        scan.to_str().unwrap(),
        "--pose",
        init.to_str().unwrap(),
        "--out",
        pose.to_str().unwrap(),
    ];
    let out = run(&args);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["converged"], true);
    assert!(s["iterations"].as_array().unwrap().len() >= 2);
    assert!(s["faces"].as_array().unwrap().iter().all(|f| f["face"].as_str().unwrap().starts_with("Face")));
    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&pose).unwrap()).unwrap();
    let m: Vec<f64> = written["matrix"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let got = iso(&m);
    let deg = (got.rotation.inverse() * truth.rotation).angle().to_degrees();
    let centre = Point3::new(0.0, 0.0, 15.0);
    let mm = (got * (truth.inverse() * centre) - centre).norm();
    assert!(deg < 0.01 && mm < 0.004, "{deg} deg {mm} mm");
    // The same command again would overwrite the pose: refused.
    let again = run(&args);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--overwrite"));
    // Inspect with the registered pose: the scan sits on the design within its noise.
    let out = run(&[
        "inspect",
        "--design",
        design.to_str().unwrap(),
        "--scan",
        scan.to_str().unwrap(),
        "--pose",
        pose.to_str().unwrap(),
        "--tol",
        "0.1",
        "--min-within",
        "0.9",
    ]);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let p50 = s["p50"].as_f64().unwrap_or_else(|| panic!("{s}"));
    assert!(p50.abs() < 0.005, "median {p50}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn register_errors_name_what_is_wrong() {
    let dir = tmp_dir("errors");
    synth(&dir);
    let (design, scan) = (dir.join("design.step"), dir.join("scan.ply"));
    let (d, s) = (design.to_str().unwrap(), scan.to_str().unwrap());
    let bad_lock = run(&["register", "--design", d, "--scan", s, "--lock", "rq"]);
    assert_eq!(bad_lock.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad_lock.stderr).contains("--lock `rq`"));
    let bad_face = run(&["register", "--design", d, "--scan", s, "--faces", "Face0"]);
    assert!(String::from_utf8_lossy(&bad_face.stderr).contains("--faces `Face0`"));
    // 1 m off: nothing within the search distance: a failed registration (exit 3), not a pose.
    let far = dir.join("far.json");
    std::fs::write(&far, matrix_json(&Isometry3::translation(1000.0, 0.0, 0.0))).unwrap();
    let lost = run(&["register", "--design", d, "--scan", s, "--pose", far.to_str().unwrap()]);
    assert_eq!(lost.status.code(), Some(3), "{}", String::from_utf8_lossy(&lost.stderr));
    let v: serde_json::Value = serde_json::from_slice(&lost.stdout).unwrap();
    assert_eq!(v["verdict"], "failed");
    assert!(v["reason"].as_str().unwrap().contains("initial pose"), "{v}");
    let both = run(&["register", "--design", d, "--scan", s, "--out", "x.json", "--report", "y.json"]);
    assert_eq!(both.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&both.stderr).contains("--report"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn register_starts_from_picked_point_pairs() {
    let dir = tmp_dir("pairs");
    let truth = synth(&dir);
    // Four picked pairs, one picked 0.3 mm off: the design points and where the scan has them.
    let design = [
        Point3::new(-60.0, -40.0, 0.0),
        Point3::new(60.0, -40.0, 0.0),
        Point3::new(-60.0, 40.0, 30.0),
        Point3::new(0.0, 0.0, 30.0),
    ];
    let mut scan: Vec<Point3<f64>> = design.iter().map(|p| truth.inverse() * p).collect();
    scan[1].x += 0.3;
    let rows = |v: &[Point3<f64>]| v.iter().map(|p| vec![p.x, p.y, p.z]).collect::<Vec<_>>();
    let pairs = dir.join("pairs.json");
    std::fs::write(&pairs, serde_json::json!({"scan": rows(&scan), "design": rows(&design)}).to_string()).unwrap();
    let (d, s) = (dir.join("design.step"), dir.join("scan.ply"));
    let out = run(&[
        "register",
        "--design",
        d.to_str().unwrap(),
        "--scan",
        s.to_str().unwrap(),
        "--pairs",
        pairs.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let res: Vec<f64> = v["pair_residuals"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    assert_eq!(res.len(), 4);
    assert!(res.iter().cloned().fold(0.0, f64::max) > 0.1, "the off pick shows: {res:?}");
    let m: Vec<f64> = v["pose"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let got = iso(&m);
    let deg = (got.rotation.inverse() * truth.rotation).angle().to_degrees();
    let centre = Point3::new(0.0, 0.0, 15.0);
    let mm = (got * (truth.inverse() * centre) - centre).norm();
    assert!(deg < 0.01 && mm < 0.004, "{deg} deg {mm} mm");
    // Too few pairs is an error naming the file.
    std::fs::write(&pairs, serde_json::json!({"scan": rows(&scan[..2]), "design": rows(&design[..2])}).to_string())
        .unwrap();
    let bad = run(&[
        "register",
        "--design",
        d.to_str().unwrap(),
        "--scan",
        s.to_str().unwrap(),
        "--pairs",
        pairs.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("at least 3"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn register_with_no_initial_pose_writes_the_aligned_cloud() {
    let dir = tmp_dir("coarse");
    let truth = synth(&dir);
    let (d, s) = (dir.join("design.step"), dir.join("scan.ply"));
    let aligned = dir.join("aligned.ply");
    let args = [
        "register",
        "--design",
        d.to_str().unwrap(),
        "--scan",
        s.to_str().unwrap(),
        "--out",
        aligned.to_str().unwrap(),
    ];
    let out = run(&args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["verdict"], "success", "{}", v["reason"]);
    let m: Vec<f64> = v["matrix"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    let got = iso(&m);
    let deg = (got.rotation.inverse() * truth.rotation).angle().to_degrees();
    let centre = Point3::new(0.0, 0.0, 15.0);
    let mm = (got * (truth.inverse() * centre) - centre).norm();
    assert!(deg < 0.01 && mm < 0.004, "{deg} deg {mm} mm");
    // The summary beside the cloud equals stdout; the aligned cloud holds every point, in order,
    // moved by the pose.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("aligned.register.json")).unwrap()).unwrap();
    assert_eq!(report["matrix"], v["matrix"]);
    let read = |p: &Path| {
        let o = asbuilt_core::io::read_cloud(p, &asbuilt_core::io::ReadParams::default()).unwrap();
        let sh = o.cloud.global_shift;
        o.cloud.points.iter().map(|p| p + sh).collect::<Vec<_>>()
    };
    let (src, dst) = (read(&s), read(&aligned));
    assert_eq!(src.len(), dst.len());
    let worst = src.iter().zip(&dst).map(|(a, b)| (got * a - b).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-3, "aligned point off its pose by {worst} mm");
    // Again: refused, nothing overwritten.
    let again = run(&args);
    assert_eq!(again.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The help states the exit codes `register` returns (0, 1, 3, 2): it said "1 not" for a run
/// that failed with 3.
#[test]
fn register_help_states_its_exit_codes() {
    let out = Command::new(BIN).args(["register", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout).replace('\n', " ");
    let help = help.split_whitespace().collect::<Vec<_>>().join(" ");
    for code in ["exit 0 registered", "1 ambiguous", "3 failed", "2 error"] {
        assert!(help.contains(code), "register --help lacks {code:?}: {help}");
    }
}
