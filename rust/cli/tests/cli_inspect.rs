//! `asbuilt inspect` end to end on the real pawn (STEP in inches, structured-light scan in mm,
//! pose from pawn_geometry.json): the deviation the data documents, exit codes, and the report
//! folder's files agreeing with each other.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use nalgebra::{Matrix3, Rotation3, Vector3};

const BIN: &str = env!("CARGO_BIN_EXE_asbuilt");

fn pawn(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/scanner_sim_pawn").join(name)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_cli_inspect_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The scan → design pose in mm from pawn_geometry.json (SOURCES.md: p_cad[in] =
/// R·(p_scan[mm]/1000 − t)/0.0254, i.e. p_cad[mm] = R·p_scan[mm] − 1000·R·t), with R made
/// exactly orthonormal (the file lists it to 9 digits).
fn pose_file(dir: &Path) -> PathBuf {
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(pawn("pawn_geometry.json")).unwrap()).unwrap();
    let r = &g["obj_rotation"];
    let m = Matrix3::from_fn(|i, j| r[i][j].as_f64().unwrap());
    let rot = Rotation3::from_matrix_eps(&m, 1e-15, 100, Rotation3::identity());
    let t = Vector3::from_iterator((0..3).map(|k| g["obj_translation"][k].as_f64().unwrap()));
    let tr = -(rot * t) * 1000.0;
    let rm = rot.matrix();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| vec![rm[(i, 0)], rm[(i, 1)], rm[(i, 2)], tr[i]])
        .chain(std::iter::once(vec![0.0, 0.0, 0.0, 1.0]))
        .collect();
    let f = dir.join("pose.json");
    std::fs::write(&f, serde_json::json!({ "matrix": rows }).to_string()).unwrap();
    f
}

fn inspect(dir: &Path, extra: &[&str]) -> Output {
    let pose = pose_file(dir);
    let mut args = vec![
        "inspect".to_string(),
        "--design".into(),
        pawn("PawnTargetv6.step").display().to_string(),
        "--scan".into(),
        pawn("pawn_ring.ply").display().to_string(),
        "--units".into(),
        "mm".into(),
        "--pose".into(),
        pose.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    Command::new(BIN).args(&args).output().expect("run asbuilt")
}

fn summary(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|_| panic!("stdout is JSON; stderr: {}", String::from_utf8_lossy(&out.stderr)))
}

#[test]
fn pawn_band_sits_0_22_mm_proud_and_the_report_agrees_with_itself() {
    let dir = tmp_dir("pawn");
    let report = dir.join("report");
    let sec = ["--section-axis", "0,0,1", "--section-step", "2", "--section-count", "4", "--section-origin", "0,0,3"];
    let mut args = vec!["--tol", "0.5", "--report", report.to_str().unwrap()];
    args.extend(sec);
    let out = inspect(&dir, &args);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&out);
    // Sections across the scanned band: the design profile is closed, the scan covers part of it.
    let secs = s["sections"].as_array().unwrap();
    assert_eq!(secs.len(), 4);
    assert!(secs.iter().all(|x| x["design_area"]["area"].as_f64().unwrap() > 1000.0));
    assert!(secs.iter().any(|x| x["points_used"].as_u64().unwrap() > 1000));
    assert_eq!(s["verdict"], "pass");
    assert_eq!(s["points"], 204162);
    assert_eq!(s["no_data"], 0);
    let p50 = s["p50"].as_f64().unwrap();
    assert!((p50 - 0.22).abs() < 0.02, "median deviation {p50} mm (SOURCES.md: ≈ +0.22)");

    // points.csv: one row per point, in input order; its deviations give the documented spread.
    let csv = std::fs::read_to_string(report.join("points.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("index,x,y,z,deviation,face"));
    let mut d: Vec<f64> = Vec::new();
    for (i, l) in lines.enumerate() {
        let mut f = l.split(',');
        assert_eq!(f.next().unwrap(), i.to_string());
        d.push(f.nth(3).unwrap().parse().unwrap());
    }
    assert_eq!(d.len(), 204162);
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let m = med(&mut d.clone());
    let spread = 1.4826 * med(&mut d.iter().map(|x| (x - m).abs()).collect());
    assert!((spread - 0.08).abs() < 0.03, "robust spread {spread} mm (SOURCES.md: σ ≈ 0.08)");

    // summary.json agrees with stdout; deviation.ply carries the same values bit for bit.
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(report.join("summary.json")).unwrap()).unwrap();
    assert_eq!(j["verdict"], "pass");
    assert_eq!(j["stats"]["overall"]["p50"], s["p50"]);
    assert_eq!(j["provenance"]["inputs"].as_array().unwrap().len(), 3);
    assert_eq!(j["provenance"]["inputs"][0]["sha256"].as_str().unwrap().len(), 64);
    let ply = asbuilt_core::io::read_cloud(report.join("deviation.ply"), &Default::default()).unwrap();
    assert_eq!(ply.cloud.scalar("deviation").unwrap(), d.as_slice());
    assert!(ply.cloud.colors.is_some());

    // report.html: self-contained, with the four views, legend, histogram and face table.
    let html = std::fs::read_to_string(report.join("report.html")).unwrap();
    assert_eq!(html.matches("data:image/png;base64,").count(), 4);
    for needle in ["PASS", "deviation (mm)", "Histogram", "Face1", "SHA-256", "no data", "<h2>Sections</h2>"] {
        assert!(html.contains(needle), "report.html lacks {needle}");
    }
    assert!(!html.contains("src=\"http"), "no external resources");
    for v in ["iso", "top", "front", "right"] {
        let png = std::fs::read(report.join("views").join(format!("{v}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }

    // An existing report is not replaced without --overwrite.
    let again = inspect(&dir, &["--tol", "0.5", "--report", report.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("already there"));
}

#[test]
fn exit_codes_follow_the_verdict() {
    let dir = tmp_dir("codes");
    // ±0.1 mm: the band sits 0.22 mm proud, so it fails, naming the failing faces.
    let out = inspect(&dir, &["--tol", "0.1"]);
    assert_eq!(out.status.code(), Some(1), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&out);
    assert_eq!(s["verdict"], "fail");
    assert!(!s["faces_failed"].as_array().unwrap().is_empty());
    // Asymmetric +0.5/−0.1 passes: the deviations are all above −0.1.
    let out = inspect(&dir, &["--tol", "+0.5/-0.1"]);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    // Bad arguments and files are errors (2) that say what is wrong.
    for (extra, needle) in [
        (vec!["--tol", "abc"], "tolerance `abc`"),
        (vec!["--face-tol", "Face0=0.1"], "FreeCAD counts from 1"),
        (vec!["--mode", "axis"], "--axis"),
    ] {
        let out = inspect(&dir, &extra);
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(needle), "{extra:?}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let bad_pose = dir.join("bad.json");
    std::fs::write(&bad_pose, "[1, 2, 3]").unwrap();
    let out = Command::new(BIN)
        .args(["inspect", "--design", pawn("PawnTargetv6.step").to_str().unwrap(), "--scan"])
        .arg(pawn("pawn_ring.ply"))
        .arg("--pose")
        .arg(&bad_pose)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.json"));
}

/// The HTML report's legend holds all its text: its box is sized to the widest band bounds and
/// reaches below the "no data" row, and the views beside it cannot shrink it (a fixed
/// 190-pixel box in a flex row cut the bounds and the "no data" row off).
#[test]
fn the_report_legend_holds_its_bounds_and_no_data() {
    let d = tmp_dir("legend");
    let o = Command::new(BIN).args(["synth", "machined", "--out", d.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success());
    let r = d.join("R");
    let o = Command::new(BIN)
        .args(["inspect", "--design", d.join("design.step").to_str().unwrap(), "--scan", d.join("scan.ply").to_str().unwrap()])
        .args(["--report", r.to_str().unwrap(), "--tol", "0.05"])
        .output()
        .unwrap();
    assert!(matches!(o.status.code(), Some(0 | 1 | 3)), "{}", String::from_utf8_lossy(&o.stderr));
    let page = std::fs::read_to_string(r.join("report.html")).unwrap();
    let at = page.find("deviation (mm)</text>").expect("the legend");
    let start = page[..at].rfind("<svg").unwrap();
    let svg = &page[start..start + page[start..].find("</svg>").unwrap()];
    let attr = |tag: &str, name: &str| -> f64 {
        let i = tag.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        tag[i..i + tag[i..].find('"').unwrap()].parse().unwrap()
    };
    let (width, height) = (attr(svg, "width"), attr(svg, "height"));
    let texts: Vec<(f64, f64)> = svg
        .match_indices("<text ")
        .map(|(i, _)| {
            let tag = &svg[i..];
            let body = &tag[tag.find('>').unwrap() + 1..tag.find("</text>").unwrap()];
            // 12 px text: about 6.5 px a character.
            (attr(tag, "y"), attr(tag, "x") + 6.5 * body.chars().count() as f64)
        })
        .collect();
    assert!(svg.contains(">no data</text>"));
    for (y, right) in &texts {
        assert!(*y + 4.0 <= height, "text at y {y} below the legend's height {height}");
        assert!(*right <= width, "text reaching {right} px in a {width} px legend");
    }
    let wrapper = &page[..start];
    assert!(wrapper.ends_with("<div style=\"flex:none\">"), "the legend may shrink beside the views");
}
