//! `asbuilt rebuild` end to end on a generated case (the machined part, deformed 0.5 mm, σ 0.05,
//! spacing 2 mm, four stations; the scan placed by the generator's true pose): the STEP is
//! written and reads back as one valid solid with the design's face and edge counts, the JSON
//! says faithful with small gaps, `--report` writes `rebuild.json` and the deviation report;
//! bad input is an error naming it, exit 2, and nothing is overwritten without `--overwrite`.
use std::path::Path;
use std::process::Command;

use asbuilt_synth::{generate, CaseParams};

fn tmp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_rebuild_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn asbuilt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_asbuilt"))
}

fn case(dir: &Path) -> std::path::PathBuf {
    let c = generate(&CaseParams::preset("machined").unwrap(), 3).unwrap();
    c.write(dir).unwrap();
    let pose = dir.join("pose.json");
    let m = asbuilt_core::transform::to_row_major(&c.scan.scan_pose);
    std::fs::write(&pose, serde_json::json!({ "matrix": m }).to_string()).unwrap();
    pose
}

#[test]
fn rebuild_writes_a_faithful_step_and_its_report() {
    let dir = tmp_dir("faithful");
    let pose = case(&dir);
    let out = dir.join("asbuilt.step");
    let report = dir.join("report");
    let run_to = |out: &Path, extra: &[&str]| {
        asbuilt()
            .args(["rebuild", "--design"])
            .arg(dir.join("design.step"))
            .arg("--scan")
            .arg(dir.join("scan.ply"))
            .arg("--pose")
            .arg(&pose)
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let run = |extra: &[&str]| run_to(&out, extra);
    let o = run(&["--report", &report.to_string_lossy()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["faithful"], true, "{v}");
    assert_eq!(v["output"]["faces"], v["design"]["faces"]);
    assert_eq!(v["output"]["edges"], v["design"]["edges"]);
    assert_eq!(v["output"]["solids"], 1);
    // Adjacent faces meet within a fraction of the noise σ (0.05 mm).
    assert!(v["max_gap"].as_f64().unwrap() < 0.5 * 0.05, "{}", v["max_gap"]);
    assert!(v["modeling_error"]["scan_to_model"]["count"].as_u64().unwrap() > 1000);
    // The scan against the model (points within 1 mm): the noise (σ 0.05), not the
    // deformation (0.5 mm), is left.
    let s2m = &v["modeling_error"]["scan_to_model"];
    assert!(s2m["rms"].as_f64().unwrap() < 0.08 && s2m["mean"].as_f64().unwrap() < 0.06, "{s2m}");
    assert!(report.join("rebuild.json").exists() && report.join("report.html").exists());
    // The report measures the scan against the model as exported for its modeling error (not
    // exported again): the same as `asbuilt inspect` of the STEP written (both within 10 mm,
    // outliers included).
    let saved: serde_json::Value = serde_json::from_slice(&std::fs::read(report.join("rebuild.json")).unwrap()).unwrap();
    let o = asbuilt()
        .args(["inspect", "--design"])
        .arg(&out)
        .arg("--scan")
        .arg(dir.join("scan.ply"))
        .arg("--pose")
        .arg(&pose)
        .output()
        .unwrap();
    let inspected: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (report_rms, step_rms) = (saved["scan_to_model_rms"].as_f64().unwrap(), inspected["rms"].as_f64().unwrap());
    eprintln!("scan to model RMS: report {report_rms:.6} mm, inspect of the STEP {step_rms:.6} mm");
    assert!((report_rms - step_rms).abs() < 1e-4, "{report_rms} vs {step_rms}");
    // The STEP reads back as the same topology.
    let shape = asbuilt_occt::Shape::read(&out).unwrap();
    let (info, check) = (shape.info().unwrap(), shape.check().unwrap());
    assert!(check.valid && info.solids == 1 && info.faces as u64 == v["design"]["faces"].as_u64().unwrap());
    // Not overwritten without --overwrite.
    let before = std::fs::metadata(&out).unwrap().len();
    let o = run(&[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--overwrite"));
    assert_eq!(std::fs::metadata(&out).unwrap().len(), before);
    // Two faces alone: an open shell of those faces, faithful to them; Face3 of degree 5 on a
    // 1 mm grid.
    let o = run_to(&dir.join("two.brep"), &["--faces", "Face1,3", "--degree", "4", "--override", "Face3 degree=5 mesh=1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((v["faithful"].as_bool(), v["output"]["faces"].as_u64(), v["output"]["solids"].as_u64()), (Some(true), Some(2), Some(0)), "{v}");
    assert_eq!(v["faces"][1]["face"], 2);
    // Every part of the report names design faces.
    let named: Vec<u64> = v["modeling_error"]["faces"].as_array().unwrap().iter().map(|f| f["face"].as_u64().unwrap()).collect();
    assert!(!named.is_empty() && named.iter().all(|f| [0, 2].contains(f)), "{named:?}");
    assert_eq!(v["faces"][0]["degree"], serde_json::json!([4, 4]));
    assert_eq!((&v["faces"][1]["degree"], &v["faces"][1]["mesh"]), (&serde_json::json!([5, 5]), &serde_json::json!(1.0)));
    assert_eq!(v["faces"][0]["mesh"], v["mesh"]);
}

#[test]
fn bad_input_is_named() {
    let dir = tmp_dir("bad");
    let cases: [(&[&str], &str, &str); 5] = [
        (&["--design", "nowhere.step", "--scan", "nowhere.ply"], "x.step", "nowhere.step"),
        (&["--design", "a.step", "--scan", "b.ply", "--mesh", "fine"], "x.step", "--mesh `fine`"),
        (&["--design", "a.step", "--scan", "b.ply", "--faces", "Face0"], "x.step", "--faces `Face0`"),
        (&["--design", "a.step", "--scan", "b.ply", "--override", "Face3 tol=1"], "x.step", "--override `Face3 tol=1`"),
        (&["--design", "a.step", "--scan", "b.ply"], "x.obj", ".step, .iges or .brep"),
    ];
    for (args, out, named) in cases {
        let o = asbuilt().arg("rebuild").args(args).arg("--out").arg(dir.join(out)).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(named), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
}
