//! The deviation engine against OCCT's own `BRepExtrema_DistShapeShape` on real CAD files:
//! |signed distance| agrees within the tolerance of the vertex, edge or face OCCT lands on
//! (the geometry is only defined that well), for points near faces, near edges and vertices,
//! and up to 50 mm away.
//!
//! Where AsBuilt finds a closer point than BRepExtrema, its foot must lie on the exact trimmed
//! face (`BRepClass_FaceClassifier`) and not farther than the tessellation node the point was
//! made from: then BRepExtrema missed it (it does on the pawn's revolved and B-spline faces),
//! and the case is counted, not failed. AsBuilt farther than BRepExtrema always fails.
use std::path::PathBuf;

use asbuilt_core::deviation::{deviation, DeviationParams};
use asbuilt_occt::{export_design, ExportOptions, Shape};
use nalgebra::Point3;

fn real(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/real").join(rel)
}

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Points around the design: tessellation nodes (on faces, edges and vertices) moved by up to
/// `reach` mm in a random direction; with each, its distance to the node (an upper bound of
/// the true distance: the node is on the surface).
fn points_around(d: &asbuilt_core::design::Design, n: usize, reach: f64, seed: u64) -> Vec<(Point3<f64>, f64)> {
    let nodes: Vec<Point3<f64>> = d.faces.iter().filter_map(|f| f.mesh.as_ref()).flat_map(|m| m.vertices.iter().copied()).collect();
    let mut r = Rng(seed);
    (0..n)
        .map(|_| {
            let p = nodes[(r.f() * nodes.len() as f64) as usize % nodes.len()];
            let dir = nalgebra::Vector3::new(r.f() - 0.5, r.f() - 0.5, r.f() - 0.5).normalize();
            let t = reach * r.f() * r.f();
            (p + dir * t, t)
        })
        .collect()
}

/// Checks one file; returns (worst |Δ| / tolerance where both agree, BRepExtrema misses, unsolved).
fn check(rel: &str, n: usize) -> (f64, usize, usize) {
    let shape = Shape::read(real(rel)).unwrap();
    let design = export_design(&shape, &ExportOptions::default()).unwrap();
    let mut made = points_around(&design, n, 2.0, 7);
    made.extend(points_around(&design, n / 4, 50.0, 11));
    let pts: Vec<Point3<f64>> = made.iter().map(|m| m.0).collect();
    let params = DeviationParams { max_distance: 1e3, ..Default::default() };
    let ours = deviation(&design, &pts, &params, &Default::default()).unwrap();
    let flat: Vec<f64> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let occt = shape.extrema_distances(&flat).unwrap();
    let (mut worst_excess, mut missed, mut unsolved) = (0.0f64, 0, 0);
    for (i, o) in occt.iter().enumerate() {
        let Some((d, tol)) = *o else {
            unsolved += 1;
            continue;
        };
        let a = ours.distance[i].abs();
        let allowed = tol.max(1e-6);
        if a > d + allowed {
            panic!("{rel}: point {i} {:?}: asbuilt {a} is farther than BRepExtrema {d} (tolerance {tol})", pts[i]);
        }
        if a < d - allowed {
            // AsBuilt closer: its foot must be on the trimmed face and within the node bound.
            let f = ours.foot[i];
            let on = shape.face_contains_points(ours.face[i], &[f.x, f.y, f.z], 1e-7).unwrap()[0];
            assert!(
                on == Some(true) && a <= made[i].1 + 1e-9,
                "{rel}: point {i} {:?}: asbuilt {a} (foot {f:?} on Face{}: {on:?}) vs BRepExtrema {d}",
                pts[i],
                ours.face[i] + 1
            );
            missed += 1;
            continue;
        }
        worst_excess = worst_excess.max((a - d).abs() / allowed);
    }
    assert!(unsolved * 50 <= occt.len(), "{rel}: BRepExtrema found no solution for {unsolved} points");
    (worst_excess, missed, unsolved)
}

fn check_all(files: &[(&str, usize)]) {
    for &(rel, n) in files {
        let (worst, missed, unsolved) = check(rel, n);
        eprintln!("{rel}: worst |Δ| / tolerance = {worst:.3}; BRepExtrema farther (AsBuilt's foot verified on the face) {missed}, unsolved {unsolved}");
    }
}

#[test]
fn agrees_with_brepextrema_on_real_files() {
    check_all(&[("scanner_sim_pawn/PawnTargetv6.step", 300), ("step/linkrods.step", 200), ("iges/bearing.iges", 200)]);
}

/// Found by this comparison: near some trim boundaries the engine accepted a foot just outside
/// the face (screw Face7, a cone: 0.06 mm out, distance 2.5 µm short; plate Face19: 2.6e-4 mm
/// short). Two causes, both fixed in the trim test: consecutive pcurves met only to rounding,
/// so a ray along a straight boundary could slip through the gap, and a point past the end of a
/// straight pcurve piece was judged by the side of its end tangent.
#[test]
fn agrees_with_brepextrema_near_trim_boundaries() {
    check_all(&[("step/screw.step", 400), ("step/bug27453_165-174_piattello.stp", 200)]);
}
