//! `asbuilt demo`: the main job on its embedded default (scan → clean → register with no pose →
//! deviation report → as-built STEP) writes the report and the as-built model, and its summary
//! says what they hold.
use std::process::Command;

#[test]
fn demo_runs_the_whole_chain() {
    let out = std::env::temp_dir().join(format!("asbuilt_cli_demo_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_asbuilt")).args(["demo", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    // Registered with no initial pose, near the generating pose (the deformation moves the
    // best fit a little away from it).
    let r = &s["registration"];
    assert_eq!(r["verdict"], "success", "{r}");
    assert!(r["rotation_error_deg"].as_f64().unwrap() < 0.5 && r["centroid_error_mm"].as_f64().unwrap() < 1.0, "{r}");
    // Cleaning kept the part: outliers are 2 %.
    let kept = s["clean"]["kept"].as_f64().unwrap();
    assert!(kept > 0.95 * s["scan"]["points"].as_f64().unwrap(), "{}", s["clean"]);
    // The as-built model: the design's topology, valid, closed, faces meeting.
    let a = &s["as_built"];
    assert_eq!(a["faithful"], true, "{a}");
    assert_eq!(a["faces"], a["design_faces"]);
    assert_eq!(a["edges"], a["design_edges"]);
    assert_eq!(a["closed_solids"], 1);
    assert!(a["max_gap_mm"].as_f64().unwrap() < 0.01, "{a}");
    let step = asbuilt_occt::Shape::read(out.join("asbuilt.step")).unwrap();
    assert!(step.check().unwrap().valid);
    // One job: the design read and exported once, its closest-point model built once, for
    // registration, deviation and rebuild alike (issue 21; it was three of each).
    assert_eq!(s["counts"]["design_exports"], 1, "{}", s["counts"]);
    assert_eq!(s["counts"]["models_built"], 1, "{}", s["counts"]);
    let d = &s["deviation"];
    assert!(d["measured"].as_u64().unwrap() > 10_000, "{d}");
    // The machined case is deformed by up to a few tenths of a millimetre.
    assert!(d["median_mm"].as_f64().unwrap().abs() < 0.5, "{d}");
    for f in ["report.html", "summary.json", "points.csv", "deviation.ply", "views/iso.png"] {
        assert!(out.join("report").join(f).is_file(), "{f}");
    }
    let html = std::fs::read_to_string(out.join("report/report.html")).unwrap();
    assert!(html.contains("<h2>Sections</h2>"));
    std::fs::remove_dir_all(&out).unwrap();
}
