//! `asbuilt join-stations` end to end: the generator's inlet channel from 3 stations (each
//! station file in its own scanner frame, σ 0.05 mm, 6 sphere targets of 12 mm), joined from no
//! pose: the printed 4x4 poses put every station within 0.5 σ of where the true poses put it
//! (relative to station 0), the joined cloud keeps every point in input order, target residuals
//! are reported; without targets the join fails (exit 1) and writes nothing; an existing output
//! is not replaced without --overwrite.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use asbuilt_core::cloud::SourceUnits;
use asbuilt_core::io::{read_cloud, ReadParams};
use asbuilt_core::transform::from_row_major;
use nalgebra::Isometry3;

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");
const SIGMA: f64 = 0.05;

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("run asbuilt")
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_join_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pose(v: &serde_json::Value) -> Isometry3<f64> {
    let m: Vec<f64> = v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    from_row_major(&m.try_into().unwrap()).unwrap()
}

/// The case folder and the true station → design poses.
fn synth(dir: &Path) -> Vec<Isometry3<f64>> {
    let params = dir.join("params.json");
    std::fs::write(
        &params,
        r#"{"deformation":{"amplitude":0.0},"deformed_cad":{"enabled":false},
            "scan":{"noise_sigma":0.05,"stations":3,"spacing":2.5,"target_radius":12.0,"targets":0,
            "target_centres":[[190,30,40],[-170,90,80],[20,-190,150],[-60,180,210],[150,-120,230],[-180,-100,20]]}}"#,
    )
    .unwrap();
    let out = run(&["synth", "inlet", "--seed", "11", "--params", params.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    truth["stations"].as_array().unwrap().iter().map(|s| pose(&s["pose"])).collect()
}

fn load(p: &Path) -> Vec<nalgebra::Point3<f64>> {
    read_cloud(p, &ReadParams { units: SourceUnits::Millimetre, ..Default::default() }).unwrap().cloud.points
}

#[test]
fn inlet_stations_join_from_no_pose() {
    let d = tmp_dir("inlet");
    let truth = synth(&d);
    let files: Vec<String> = (0..3).map(|k| d.join(format!("station_{k:02}.ply")).to_str().unwrap().to_string()).collect();
    let joined = d.join("joined.ply");
    let json = d.join("join.json");
    let mut args = vec!["join-stations"];
    args.extend(files.iter().map(|s| s.as_str()));
    args.extend(["--units", "mm", "--target-radius", "12", "--out", joined.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    let out = run(&args);
    assert!(out.status.success(), "exit {:?}: {}", out.status, String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["success"], true);
    assert_eq!(j["verdict"]["status"], "success");
    assert_eq!(j, serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&json).unwrap()).unwrap());
    let poses: Vec<Isometry3<f64>> = j["stations"].as_array().unwrap().iter().map(|s| pose(&s["pose"])).collect();
    // Every point of the joined cloud, in input order, is its input point moved by its pose.
    let inputs: Vec<_> = files.iter().map(|f| load(Path::new(f))).collect();
    let all = load(&joined);
    assert_eq!(all.len(), inputs.iter().map(|v| v.len()).sum::<usize>());
    let mut k = 0;
    for (s, pts) in inputs.iter().enumerate() {
        let moved = truth[0] * poses[0].inverse() * poses[s];
        let mut worst = 0.0f64;
        for p in pts {
            assert!((all[k] - poses[s] * p).norm() < 1e-9, "point {k}");
            worst = worst.max((moved * p - truth[s] * p).norm());
            k += 1;
        }
        eprintln!("station {s}: largest displacement {worst:.4} mm");
        assert!(worst <= 0.5 * SIGMA, "station {s}: {worst} mm");
    }
    let targets = j["targets"].as_array().unwrap();
    assert!(targets.len() >= 6 && targets.iter().all(|t| t["residual"].as_f64().unwrap() < SIGMA), "{targets:?}");

    // The output exists: refused without --overwrite, and the input is never the output.
    let again = run(&args);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--overwrite"));
    let mut onto_input = args.clone();
    let n = onto_input.len();
    onto_input[n - 3] = files[1].as_str();
    onto_input.push("--overwrite");
    let e = run(&onto_input);
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("an input of this run"), "{}", String::from_utf8_lossy(&e.stderr));

    // Without targets: failed, the reason printed, nothing written.
    let none = d.join("none.ply");
    let mut args = vec!["join-stations"];
    args.extend(files.iter().map(|s| s.as_str()));
    args.extend(["--units", "mm", "--out", none.to_str().unwrap()]);
    let out = run(&args);
    assert_eq!(out.status.code(), Some(1), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["success"], false);
    assert!(j["verdict"]["reason"].as_str().unwrap().contains("targets missing"), "{}", j["verdict"]);
    assert!(!none.exists());
}

/// A check on a case from another generator (`../shared/data/validation/channel`, not tuned
/// on): three TLS stations of a flow channel (range noise σ 2 mm, sphere targets of radius
/// 75 mm, neighbours sharing 3). It failed "targets missing" while the targets were searched in
/// the ICP's 60 000-point sample (one station's six spheres came out as two); every station is
/// now within σ of its true pose relative to station 0 (0.1° at the channel's 4 m is 7 mm).
#[test]
fn validation_channel_joins_through_its_targets() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/validation/channel");
    if !dir.join("truth.json").exists() {
        eprintln!("skipped: {} not found", dir.display());
        return;
    }
    let d = tmp_dir("validation_channel");
    let files: Vec<String> = (1..=3).map(|k| dir.join(format!("scan_s{k}.ply")).to_str().unwrap().to_string()).collect();
    let out = d.join("joined.ply");
    let mut args: Vec<&str> = vec!["join-stations"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["--target-radius", "75", "--units", "mm", "--out", out.to_str().unwrap()]);
    let o = run(&args);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).unwrap()).unwrap();
    let flat = |m: &serde_json::Value| serde_json::Value::Array(m.as_array().unwrap().iter().flat_map(|r| r.as_array().unwrap().clone()).collect());
    let truth: Vec<Isometry3<f64>> = t["stations"].as_array().unwrap().iter().map(|s| pose(&flat(&s["T_design_from_station"]))).collect();
    let sigma = 2.0;
    let stations = j["stations"].as_array().unwrap();
    assert_eq!(stations[1]["spheres"].as_array().unwrap().len(), 6, "the middle station sees all six targets");
    assert!(stations.iter().all(|s| s["rejected_spheres"].is_array()), "each station says what it did not take");
    for (k, s) in stations.iter().enumerate() {
        let err = (truth[0].inverse() * truth[k]).inverse() * pose(&s["pose"]);
        let (deg, mm) = (err.rotation.angle().to_degrees(), err.translation.vector.norm());
        assert!(deg < 0.1 && mm < sigma, "station {k}: {deg:.4} deg, {mm:.3} mm off");
    }
}
