//! Every bridge function fails cleanly: OCCT exceptions and bad input arrive as `Err` naming
//! the operation (and the OCCT exception type where OCCT threw), never as a crash.
use std::path::PathBuf;

use asbuilt_core::design::Design;
use asbuilt_occt::{build_shape, export_design, BuildParams, ExportOptions, Shape};

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("asbuilt-bridge-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn err_of<T>(r: asbuilt_occt::Result<T>) -> String {
    match r {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn reading_bad_files_gives_clear_errors() {
    let missing = tmp("missing.step");
    assert!(err_of(Shape::read(&missing)).contains("no such file"));
    let dir = tmp("a_dir.step");
    std::fs::create_dir_all(&dir).unwrap();
    assert!(err_of(Shape::read(&dir)).contains("is a directory"));
    for ext in ["step", "iges", "brep"] {
        let empty = tmp(&format!("empty.{ext}"));
        std::fs::write(&empty, b"").unwrap();
        assert!(err_of(Shape::read(&empty)).contains("empty"), "{ext}");
        let garbage = tmp(&format!("garbage.{ext}"));
        std::fs::write(&garbage, (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect::<Vec<_>>()).unwrap();
        let e = err_of(Shape::read(&garbage));
        assert!(e.starts_with("read "), "{ext}: {e}");
    }
    assert!(err_of(Shape::read(tmp("x.dwg"))).contains("unknown extension"));
}

#[test]
fn truncated_cad_files_are_errors_not_crashes() {
    // Without this, OCCT 7.6 segfaults inside IGESGeom_BSplineCurve::Init on the truncated IGES.
    asbuilt_occt::catch_occt_signals().unwrap();
    for (src, name) in [("step/screw.step", "trunc.step"), ("iges/hammer.iges", "trunc.iges")] {
        let data = std::fs::read(real(src)).unwrap();
        let p = tmp(name);
        std::fs::write(&p, &data[..data.len() / 3]).unwrap();
        // OCCT may recover part of a truncated file; either way: no crash, and a result
        // that is not silently empty.
        match Shape::read(&p) {
            Ok(s) => assert!(s.info().unwrap().faces > 0),
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
    let brep = Shape::read(real("step/screw.step")).unwrap().to_brep_string().unwrap();
    let cut = &brep[..brep.len() / 2];
    let e = Shape::from_brep_string(cut).map(|s| s.info().unwrap().faces);
    assert!(e.is_err() || e.unwrap() < 10, "half a BREP must not read as the whole part");
    assert!(err_of(Shape::from_brep_string("")).contains("empty"));
    assert!(Shape::from_brep_string("not a brep at all").is_err());
}

#[test]
fn null_shape_step_is_an_error() {
    // NIST CTC-05 (AP242): FreeCAD 0.20 reads it as a null shape.
    let e = err_of(Shape::read(real("step/bug29241.stp")));
    assert!(e.contains("bug29241.stp"), "{e}");
}

#[test]
fn writing_into_a_missing_folder_fails_and_leaves_nothing() {
    let shape = Shape::read(real("step/screw.step")).unwrap();
    for ext in ["step", "iges", "brep"] {
        let p = tmp("no/such/dir").join(format!("out.{ext}"));
        let e = err_of(shape.write(&p));
        assert!(e.starts_with("write"), "{ext}: {e}");
        assert!(!p.exists());
    }
    // A good write replaces the target only when complete (temp file + rename).
    let p = tmp("ok.brep");
    shape.write(&p).unwrap();
    let back = Shape::read(&p).unwrap();
    assert_eq!(back.info().unwrap().faces, 10);
    assert!(std::fs::read_dir(p.parent().unwrap()).unwrap().flatten().all(|e| !e.file_name().to_string_lossy().contains("partial")));
}

#[test]
fn face_indices_out_of_range_are_errors() {
    let shape = Shape::read(real("step/screw.step")).unwrap();
    let e = err_of(shape.eval_exported_surface(10, &[0.0, 0.0]));
    assert!(e.contains("face index 10 out of range") && e.contains("10 faces"), "{e}");
    assert!(err_of(shape.distance_to_original_surface(99, &[0.0, 0.0, 0.0])).contains("out of range"));
}

#[test]
fn occt_construction_errors_name_the_occt_type() {
    let shape = Shape::read(real("step/screw.step")).unwrap();
    let mut design: Design = export_design(&shape, &ExportOptions::default()).unwrap();
    // Knots that decrease pass our size checks but make Geom_BSplineSurface throw.
    let s = &mut design.faces[0].surface;
    let n = s.knots_u.len();
    assert!(n >= 2);
    s.knots_u.swap(0, n - 1);
    // Bad pole count for face 1: caught before OCCT, named.
    design.faces[1].surface.poles.pop();
    let (rebuilt, report) = build_shape(&design, &BuildParams::default()).unwrap();
    assert!(report.failures.iter().any(|f| f.face == 0 && f.reason.starts_with("Face1:") && f.reason.contains("Standard_ConstructionError")), "{:?}", report.failures);
    assert!(report.failures.iter().any(|f| f.face == 1 && f.reason.starts_with("Face2:") && f.reason.contains("poles")), "{:?}", report.failures);
    assert_eq!(report.face_map[0], None);
    assert_eq!(rebuilt.info().unwrap().faces, 8);
    let e = err_of(build_shape(&design, &BuildParams { sew_tolerance: 0.0, ..Default::default() }));
    assert!(e.contains("sew tolerance"), "{e}");
}
