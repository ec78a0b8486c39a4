//! Item 4 of the foundation issue on real files: design → exact NURBS + boundary → rebuilt →
//! joined per solid gives a faithful copy (interiors within 1e-7 mm, boundaries within the
//! original edge tolerances, same faces, closed solids closed, validity no worse).
use std::path::PathBuf;

use asbuilt_occt::{roundtrip, RoundtripParams, Shape};

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

fn check(file: &str, faces: u32, closed_solids: u32) {
    let input = Shape::read(real(file)).unwrap();
    let (output, r) = roundtrip(&input, &RoundtripParams::default(), &asbuilt_core::Progress::new()).unwrap();
    eprintln!(
        "{file}: {} faces, interior {:.1e} mm, boundary {:.1e} mm, pcurve {:.1e} mm, {:?}",
        r.output.faces, r.max_interior_deviation, r.max_boundary_deviation, r.max_pcurve_error, r.seconds
    );
    assert!(r.faithful, "{file}: {:?}", r.failures);
    assert_eq!(r.input.faces, faces, "{file}: faces as OCCT reads the input");
    assert_eq!(r.output.faces, faces);
    assert_eq!(r.output_check.closed_solids, closed_solids);
    assert!(r.output_check.valid);
    assert!(r.max_interior_deviation <= 1e-7);
    assert!(r.max_boundary_excess <= 0.0);
    // The result survives BREP text (FreeCAD's exchange format) unchanged.
    let again = Shape::from_brep_string(&output.to_brep_string().unwrap()).unwrap();
    assert_eq!(again.info().unwrap().faces, faces);
}

#[test]
fn screw_every_analytic_kind() {
    check("step/screw.step", 10, 1);
}

#[test]
fn valve_422_faces_in_4_solids() {
    check("step/bug33398.step", 422, 4);
}

#[test]
fn assembly_with_located_instances() {
    check("step/as1-oc-214-mat.stp", 160, 18);
}

#[test]
fn pawn_in_inches_and_iges_shell() {
    check("scanner_sim_pawn/PawnTargetv6.step", 46, 1);
    check("iges/bearing.iges", 213, 0);
}

#[test]
fn faces_meeting_off_period_and_sliver_faces() {
    // Full cylinders whose period starts at 5.75 rad; plates with slots (sewing alone would
    // recompute their pcurves and leave self-intersecting wires).
    check("step/bug27453_165-174_piattello.stp", 313, 1);
    check("step/bug32596_abc_0_13.step", 99, 1);
}

#[test]
fn source_edges_that_are_not_same_parameter() {
    // linkrods: pcurves up to 1.4e-4 mm off edges of tolerance 3.5e-5 (valid only because the
    // edges are flagged not same-parameter); the rebuild must keep that honest.
    check("step/linkrods.step", 37, 1);
}

#[test]
fn a_cancelled_round_trip_stops_with_an_error() {
    let input = Shape::read(real("step/screw.step")).unwrap();
    let progress = asbuilt_core::Progress::new();
    progress.cancel();
    let e = roundtrip(&input, &RoundtripParams::default(), &progress).err().expect("cancelled");
    assert!(e.to_string().contains("cancelled"), "{e}");
}
