//! Item 3 of the foundation issue: the core NURBS evaluation agrees with OCCT's own
//! evaluation of the same exported surfaces to 1e-9 relative, and the exported NURBS lie on
//! the original faces, on every face of real STEP files (planes, cylinders, cones, spheres,
//! tori, B-splines, surfaces of revolution).
use std::path::PathBuf;

use asbuilt_occt::{export_design, nurbs_agreement, ExportOptions, Shape};

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

#[test]
fn core_nurbs_agrees_with_occt_on_real_step_files() {
    for f in [
        "step/screw.step",
        "step/bug33398.step",
        "step/as1-oc-214-mat.stp",
        "step/trj10_b2-oc-214.stp",
        "step/ec_turbine-A.stp",
        "step/bug32596_abc_0_13.step",
        "step/linkrods.step",
        "scanner_sim_pawn/PawnTargetv6.step",
    ] {
        let shape = Shape::read(real(f)).unwrap();
        let design = export_design(&shape, &ExportOptions { mesh_deflection: 0.0, ..Default::default() }).unwrap();
        let a = nurbs_agreement(&shape, &design, 7).unwrap();
        eprintln!("{f}: {a:?}");
        assert!(a.invalid.is_empty(), "{f}: invalid NURBS data {:?}", a.invalid);
        assert!(a.worst_relative <= 1e-9, "{f}: core vs OCCT {:.2e} at {:?}", a.worst_relative, a.worst_relative_at);
        assert!(a.worst_distance <= 1e-7, "{f}: NURBS {:.2e} mm off Face{:?}", a.worst_distance, a.worst_distance_face);
    }
}

