//! The synthetic designs' exported NURBS agree with OCCT (see rust/occt/tests/nurbs_agreement.rs).
use asbuilt_occt::{export_design, nurbs_agreement, ExportOptions};
use asbuilt_synth::{design::build_design, CaseParams};

#[test]
fn core_nurbs_agrees_with_occt_on_synthetic_designs() {
    for name in ["machined", "nozzle", "inlet"] {
        let shape = build_design(&CaseParams::preset(name).unwrap().design).unwrap();
        let design = export_design(&shape, &ExportOptions { mesh_deflection: 0.0, ..Default::default() }).unwrap();
        let a = nurbs_agreement(&shape, &design, 7).unwrap();
        eprintln!("{name}: {a:?}");
        assert!(a.invalid.is_empty(), "{name}: invalid NURBS data {:?}", a.invalid);
        assert!(a.worst_relative <= 1e-9, "{name}: {:.2e} at {:?}", a.worst_relative, a.worst_relative_at);
        assert!(a.worst_distance <= 1e-7, "{name}: {:.2e} mm off Face{:?}", a.worst_distance, a.worst_distance_face);
    }
}
