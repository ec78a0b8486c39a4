//! The exported design data is consistent: tessellation vertices sit on the NURBS at their
//! (u, v), pcurves run along their edges, adjacency matches the wires, fillets come out
//! tangent and box edges sharp, face ids follow TopExp::MapShapes (FreeCAD's FaceN − 1).
use std::path::PathBuf;

use asbuilt_core::design::{EdgeContinuity, SurfaceKind};
use asbuilt_occt::{export_design, ExportOptions, Shape};

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

#[test]
fn valve_design_data_is_consistent() {
    let shape = Shape::read(real("step/bug33398.step")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    assert_eq!(d.faces.len(), 422);
    assert_eq!(d.solid_count, 4);
    let info = shape.info().unwrap();
    assert_eq!(d.edges.len(), info.edges as usize);
    let mut kinds = std::collections::BTreeMap::new();
    for (i, f) in d.faces.iter().enumerate() {
        assert_eq!(f.id, i);
        assert!(f.solid.is_some());
        let name = match f.kind {
            SurfaceKind::Plane { .. } => "plane",
            SurfaceKind::Cylinder { .. } => "cylinder",
            SurfaceKind::Cone { .. } => "cone",
            SurfaceKind::Sphere { .. } => "sphere",
            SurfaceKind::Torus { .. } => "torus",
            SurfaceKind::BSpline => "bspline",
            SurfaceKind::Other { .. } => "other",
        };
        *kinds.entry(name).or_insert(0) += 1;
        // Tessellation: every vertex lies on the exact NURBS at its recorded (u, v); nodes on
        // the boundary sit on the edge curves, so within the edge tolerances.
        let m = f.mesh.as_ref().expect("mesh requested");
        assert!(!m.triangles.is_empty());
        let edge_tol = f.wires.iter().flat_map(|w| &w.edges).map(|u| d.edges[u.edge].tolerance).fold(f.tolerance, f64::max);
        for (p, uv) in m.vertices.iter().zip(&m.uv) {
            let q = f.surface.point(uv.x, uv.y);
            // (2x: boundary nodes may lie a hair outside the domain, where the core clamps.)
            assert!((p - q).norm() <= 1e-9 + 2.0 * edge_tol, "Face{} ({:?}, tol {edge_tol:.1e}, dom {:?}): mesh vertex at uv {uv:?} {:.2e} mm off S(u,v)", i + 1, f.kind, f.surface.domain(), (p - q).norm());
        }
        // Pcurves: S(pcurve(t)) follows the edge curve, within the reported error.
        for w in &f.wires {
            for u in &w.edges {
                let e = &d.edges[u.edge];
                assert!(e.faces.contains(&i), "Face{} uses Edge{} which does not list it", i + 1, u.edge + 1);
                let Some(c) = &e.curve else { continue };
                for k in 0..=8 {
                    let t = e.range[0] + (e.range[1] - e.range[0]) * k as f64 / 8.0;
                    let uv = u.pcurve.point(t);
                    let [u0, u1, v0, v1] = f.surface.domain();
                    if uv.x < u0 || uv.x > u1 || uv.y < v0 || uv.y > v1 {
                        continue; // OCCT extrapolates there, the core clamps: not comparable
                    }
                    let gap = (f.surface.point(uv.x, uv.y) - c.point(t)).norm();
                    // Within what the bridge measured (or the edge tolerance, B-rep's own bound).
                    let bound = u.pcurve_error.max(e.tolerance) + 1e-9;
                    assert!(gap <= bound, "Face{} Edge{}: {gap:.2e} > {bound:.2e}", i + 1, u.edge + 1);
                }
            }
        }
    }
    eprintln!("kinds {kinds:?}");
    for k in ["plane", "cylinder", "cone", "torus", "bspline"] {
        assert!(kinds.get(k).copied().unwrap_or(0) > 0, "the valve has {k} faces");
    }
    let tangent = d.edges.iter().filter(|e| e.continuity == EdgeContinuity::Tangent).count();
    let sharp = d.edges.iter().filter(|e| e.continuity == EdgeContinuity::Sharp).count();
    eprintln!("edges: {tangent} tangent, {sharp} sharp of {}", d.edges.len());
    assert!(tangent > 20 && sharp > 20);
    // A closed solid: every non-degenerate edge bounds two faces, or one face twice (a seam).
    for e in d.edges.iter().filter(|e| !e.degenerate) {
        assert!(e.faces.len() == 2 || e.faces.len() == 1, "Edge{}: {:?}", e.id + 1, e.faces);
    }
}

#[test]
fn sphere_poles_and_seams_are_flagged() {
    // The pawn has a sphere (poles → degenerate edges) and full cylinders/tori (seams).
    let shape = Shape::read(real("scanner_sim_pawn/PawnTargetv6.step")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.0, ..Default::default() }).unwrap();
    assert!(d.faces.iter().all(|f| f.mesh.is_none()));
    let seams = d.faces.iter().flat_map(|f| &f.wires).flat_map(|w| &w.edges).filter(|u| u.seam).count();
    assert!(seams >= 2 && seams % 2 == 0, "seam uses come in pairs: {seams}");
    let sphere = d.faces.iter().find(|f| matches!(f.kind, SurfaceKind::Sphere { .. })).expect("a sphere");
    if let SurfaceKind::Sphere { radius, .. } = sphere.kind {
        assert!(radius > 1.0);
    }
    // Every periodic-source NURBS is closed in that direction.
    for f in d.faces.iter().filter(|f| f.surface.periodic_u) {
        let [u0, u1, v0, v1] = f.surface.domain();
        let v = 0.5 * (v0 + v1);
        assert!((f.surface.point(u0, v) - f.surface.point(u1, v)).norm() < 1e-9, "Face{}", f.id + 1);
    }
}
