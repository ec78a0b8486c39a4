//! `asbuilt demo`: the main job on its embedded default writes the deviation report and the
//! rebuilt STEP, and its summary says what they hold.
use std::process::Command;

#[test]
fn demo_writes_the_report_and_the_rebuilt_step() {
    let out = std::env::temp_dir().join(format!("asbuilt_cli_demo_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_asbuilt")).args(["demo", "--out"]).arg(&out).output().unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["rebuilt"]["faithful"], true);
    assert!(out.join("design_rebuilt.step").is_file());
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
