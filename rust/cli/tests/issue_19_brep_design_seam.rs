//! Issue 19 item 4: the same inputs gave max gap 4.96 mm in one run and 0.0005 mm in another.
//! The real pawn rebuilt from its design read back from BREP text (what `asbuilt.read_shape_brep`
//! and the FreeCAD workbench hand over) was invalid, with 4.96 mm gaps on the seams of its two
//! small cones (Edge6 and Edge31, which end at the cones' apex), and valid from the STEP file.
//! The seams' pcurves came through the round trip in the same order and orientation; what
//! differed was the rounding of the apex (15 digits in BREP text), where the foot of the seam's
//! last sample went 8e10 rad around the cone (an undamped Gauss–Newton step along a parameter
//! that hardly moves the point). Now both designs give the same valid faces, seams within 1e-6 mm.
//! Only the two cones' faces are rebuilt (Face3, Face13: the bug needs nothing else).
use std::path::{Path, PathBuf};
use std::process::Command;

use asbuilt_occt::Shape;
use nalgebra::{Matrix3, Rotation3, Vector3};

fn pawn(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real/scanner_sim_pawn").join(name)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt_issue_19_{}_{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The scan → design pose in mm from pawn_geometry.json, as cli_inspect.rs makes it.
fn pose_file(dir: &Path) -> PathBuf {
    let g: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(pawn("pawn_geometry.json")).unwrap()).unwrap();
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

fn rebuild(dir: &Path, design: &Path, out: &str) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_asbuilt"))
        .args(["rebuild", "--design"])
        .arg(design)
        .arg("--scan")
        .arg(pawn("pawn_ring.ply"))
        .args(["--units", "mm", "--pose"])
        .arg(pose_file(dir))
        .args(["--faces", "Face3,Face13", "--out"])
        .arg(dir.join(out))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}: {}", design.display(), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn seam_gaps(v: &serde_json::Value) -> Vec<f64> {
    [5, 30]
        .iter()
        .map(|&e| {
            let fit = v["edges"].as_array().unwrap().iter().find(|x| x["edge"] == e).expect("the seam is reported");
            fit["gap"].as_f64().unwrap()
        })
        .collect()
}

#[test]
fn pawn_cones_rebuilt_from_brep_text_are_valid_like_from_step() {
    let dir = tmp_dir("seam");
    let step = pawn("PawnTargetv6.step");
    let brep = dir.join("pawn.brep");
    std::fs::write(&brep, Shape::read(&step).unwrap().to_brep_string().unwrap()).unwrap();
    let from_step = rebuild(&dir, &step, "from_step.brep");
    let from_brep = rebuild(&dir, &brep, "from_brep.brep");
    for (name, v) in [("STEP", &from_step), ("BREP", &from_brep)] {
        assert_eq!(v["valid"], true, "{name}: {v}");
        assert_eq!(v["faithful"], true, "{name}: {v}");
        assert_eq!(v["output"]["faces"], 2, "{name}");
        let gap = v["max_gap"].as_f64().unwrap();
        assert!(gap <= 1e-3, "{name}: max gap {gap} mm");
        for g in seam_gaps(v) {
            assert!(g <= 1e-6, "{name}: seam gap {g} mm");
        }
    }
    for (a, b) in seam_gaps(&from_step).iter().zip(seam_gaps(&from_brep)) {
        assert!((a - b).abs() <= 1e-9, "seam gaps from STEP {a} and from BREP {b}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
