//! The closed-form projections (planes, cylinders, cones, spheres, tori) against the Newton
//! engine on the same exact NURBS ([`DeviationModel::new_newton_only`]), on real STEP parts and
//! the synthetic machined block: points offset from face interiors, near edges and vertices
//! (convex and concave corners, inside and outside the material). Signed distances agree to
//! 1e-9 mm, and the closed form is used on the faces it applies to. Where they differ the
//! closed form must be the closer one, with its foot on the trimmed face by OCCT's
//! `BRepClass_FaceClassifier` (Newton missed a candidate); such points are counted and rare.
use std::path::PathBuf;

use asbuilt_core::design::{Design, SurfaceKind};
use asbuilt_core::deviation::{measure, DeviationModel, DeviationParams, EngineParams, Location};
use asbuilt_occt::modeling::{make_machined, HoleSpec, MachinedSpec};
use asbuilt_occt::{export_design, ExportOptions, Shape};
use nalgebra::{Point3, Vector3};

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
    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0, self.f() * 2.0 - 1.0);
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

fn analytic(k: &SurfaceKind) -> bool {
    matches!(
        k,
        SurfaceKind::Plane { .. }
            | SurfaceKind::Cylinder { .. }
            | SurfaceKind::Cone { .. }
            | SurfaceKind::Sphere { .. }
            | SurfaceKind::Torus { .. }
    )
}

/// Points on every face offset along the normal, near edges and vertices, and a few far ones.
fn points(d: &Design, seed: u64, per_face: usize, near: usize) -> Vec<Point3<f64>> {
    let mut rng = Rng(seed);
    let mut pts = Vec::new();
    for f in &d.faces {
        let m = f.mesh.as_ref().unwrap();
        for _ in 0..per_face {
            let t = m.triangles[(rng.f() * m.triangles.len() as f64) as usize % m.triangles.len()];
            let (b1, b2) = (rng.f(), rng.f());
            let (b1, b2) = if b1 + b2 > 1.0 { (1.0 - b1, 1.0 - b2) } else { (b1, b2) };
            let b0 = 1.0 - b1 - b2;
            let q = t.map(|k| m.uv[k as usize]);
            let uv = [q[0].x * b0 + q[1].x * b1 + q[2].x * b2, q[0].y * b0 + q[1].y * b1 + q[2].y * b2];
            let Some(n) = f.surface.normal(uv[0], uv[1]) else { continue };
            let mag = 1e-4 * (3e4f64).powf(rng.f());
            let dist = if rng.f() < 0.5 { -mag } else { mag };
            pts.push(f.surface.point(uv[0], uv[1]) + n.into_inner() * dist);
        }
    }
    let edges: Vec<usize> =
        (0..d.edges.len()).filter(|&e| d.edges[e].curve.is_some() && !d.edges[e].degenerate).collect();
    for k in 0..near {
        let base = if k % 4 == 3 && !d.vertices.is_empty() {
            d.vertices[(rng.f() * d.vertices.len() as f64) as usize % d.vertices.len()].point
        } else {
            let e = &d.edges[edges[(rng.f() * edges.len() as f64) as usize % edges.len()]];
            let c = e.curve.as_ref().unwrap();
            c.point(e.range[0] + (e.range[1] - e.range[0]) * rng.f())
        };
        let r = 1e-4 * (3e4f64).powf(rng.f());
        pts.push(base + rng.unit() * r);
    }
    pts
}

fn cross_check(name: &str, shape: &Shape, d: &Design, seed: u64, per_face: usize, near: usize) -> usize {
    let engine = EngineParams::default();
    let a = DeviationModel::new(d, &engine).unwrap();
    let b = DeviationModel::new_newton_only(d, &engine).unwrap();
    let closed = a.closed_form_faces();
    let eligible = d.faces.iter().filter(|f| analytic(&f.kind)).count();
    eprintln!("{name}: {} faces, {eligible} analytic, {} in closed form", d.faces.len(), closed.len());
    assert!(b.closed_form_faces().is_empty());
    let pts = points(d, seed, per_face, near);
    let params = DeviationParams { max_distance: 100.0, ..Default::default() };
    let ra = measure(&a, &pts, &params, &Default::default()).unwrap();
    let rb = measure(&b, &pts, &params, &Default::default()).unwrap();
    let mut worst = (0.0f64, 0usize);
    let mut locs = [0usize; 3];
    let mut on_closed = 0;
    let mut newton_missed = 0;
    for i in 0..pts.len() {
        let (x, y) = (ra.distance[i], rb.distance[i]);
        let err = (x - y).abs();
        let what =
            || {
                format!(
                "{name}: point {i} {:?}: closed form {x:.12} ({:?} Face{}) vs Newton {y:.12} ({:?} Face{}): {err:.2e}",
                pts[i], ra.location[i], ra.face[i] + 1, rb.location[i], rb.face[i] + 1
            )
            };
        if err > 1e-9 {
            // Only a closer point that is on the design.
            let f = ra.foot[i];
            let on = shape.face_contains_points(ra.face[i], &[f.x, f.y, f.z], 1e-7).unwrap()[0];
            assert!(
                x.abs() < y.abs() - 1e-9 && on == Some(true) && ((pts[i] - f).norm() - x.abs()).abs() <= 1e-9,
                "{} (foot on face: {on:?})",
                what()
            );
            newton_missed += 1;
            continue;
        }
        if err > worst.0 {
            worst = (err, i);
        }
        match ra.location[i] {
            Some(Location::Face) => locs[0] += 1,
            Some(Location::Edge(_)) => locs[1] += 1,
            Some(Location::Vertex(_)) => locs[2] += 1,
            None => {}
        }
        if closed.contains(&(ra.face[i] as usize)) {
            on_closed += 1;
        }
        // Interior feet in closed form: the same foot and (u, v) as Newton.
        if ra.location[i] == Some(Location::Face)
            && rb.location[i] == Some(Location::Face)
            && ra.face[i] == rb.face[i]
            && x.abs() > 1e-6
        {
            assert!(
                (ra.foot[i] - rb.foot[i]).norm() <= 1e-7,
                "{name}: point {i}: feet {:?} vs {:?}",
                ra.foot[i],
                rb.foot[i]
            );
        }
    }
    let w = worst.1;
    eprintln!(
        "{name}: {} points ({locs:?} face/edge/vertex), {on_closed} on closed-form faces, {newton_missed} closer than Newton (foot verified), worst |diff| {:.2e} mm at {:?}: {:.12} ({:?} Face{}) vs {:.12} ({:?} Face{})",
        pts.len(), worst.0, pts[w], ra.distance[w], ra.location[w], ra.face[w] + 1, rb.distance[w], rb.location[w], rb.face[w] + 1
    );
    assert!(newton_missed * 200 <= pts.len(), "{name}: Newton missed {newton_missed} points");
    // Same bits for any chunking.
    let r1 = measure(&a, &pts, &DeviationParams { chunk_size: 7, ..params }, &Default::default()).unwrap();
    assert!(ra.distance.iter().zip(&r1.distance).all(|(p, q)| p.to_bits() == q.to_bits()) && ra.face == r1.face);
    assert!(on_closed * 2 > pts.len(), "{name}: closed form used for {on_closed} of {} points", pts.len());
    closed.len()
}

#[test]
fn machined_block_closed_form_matches_newton() {
    let shape = make_machined(&MachinedSpec {
        length: 120.0,
        width: 80.0,
        height: 30.0,
        corner_radius: 8.0,
        step_length: 25.0,
        step_depth: 10.0,
        holes: vec![
            HoleSpec { x: -35.0, y: -20.0, diameter: 10.0, depth: 0.0 },
            HoleSpec { x: -35.0, y: 20.0, diameter: 10.0, depth: 0.0 },
            HoleSpec { x: 5.0, y: 0.0, diameter: 12.0, depth: 18.0 },
            HoleSpec { x: 20.0, y: 25.0, diameter: 6.0, depth: 10.0 },
        ],
        chamfer: 1.5,
    })
    .unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.1, ..Default::default() }).unwrap();
    let n = cross_check("machined", &shape, &d, 3, 300, 3000);
    assert_eq!(n, d.faces.len(), "every face of the block is a plane, cylinder or cone");
}

#[test]
fn screw_closed_form_matches_newton() {
    let shape = Shape::read(real("step/screw.step")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    // Its three tori are spindle tori (minor radius > major): Newton.
    assert!(cross_check("screw", &shape, &d, 5, 40, 3000) >= 7);
}

#[test]
fn pawn_closed_form_matches_newton() {
    let shape = Shape::read(real("scanner_sim_pawn/PawnTargetv6.step")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    assert!(cross_check("pawn", &shape, &d, 7, 60, 2000) > 0);
}

#[test]
fn shapes_target_closed_form_matches_newton() {
    let shape = Shape::read(real("scanner_sim_pawn/ShapesTargetv4.step")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    assert!(cross_check("shapes", &shape, &d, 9, 60, 2000) > 0);
}

#[test]
fn plate_closed_form_matches_newton() {
    // The plate whose trim boundaries once let feet through just outside Face19.
    let shape = Shape::read(real("step/bug27453_165-174_piattello.stp")).unwrap();
    let d = export_design(&shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    assert!(cross_check("plate", &shape, &d, 13, 20, 3000) > 0);
}
