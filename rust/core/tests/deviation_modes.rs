//! The deviation modes on a plane face whose truth is known by hand: shortest distance, normal
//! component, and the component along a fixed axis, inside the face and beyond its edge.
use asbuilt_core::deviation::{deviation, DeviationMode, DeviationParams, Location};
use asbuilt_core::design::*;
use asbuilt_core::nurbs::BSplineSurface;
use nalgebra::{Point2, Point3};

/// The square 0 ≤ x, y ≤ 10 of the plane z = 0, outward normal +z.
fn square() -> Design {
    let s = BSplineSurface::new(
        1,
        1,
        vec![0.0, 10.0],
        vec![2, 2],
        vec![0.0, 10.0],
        vec![2, 2],
        vec![Point3::new(0.0, 0.0, 0.0), Point3::new(0.0, 10.0, 0.0), Point3::new(10.0, 0.0, 0.0), Point3::new(10.0, 10.0, 0.0)],
        vec![],
    )
    .unwrap();
    let mesh = Tessellation {
        vertices: s.poles.clone(),
        uv: vec![Point2::new(0.0, 0.0), Point2::new(0.0, 10.0), Point2::new(10.0, 0.0), Point2::new(10.0, 10.0)],
        triangles: vec![[0, 2, 3], [0, 3, 1]],
    };
    let face = DesignFace {
        id: 0,
        kind: SurfaceKind::BSpline,
        reversed: false,
        surface: s,
        nurbs_tolerance: 0.0,
        uv_bounds: [0.0, 10.0, 0.0, 10.0],
        wires: vec![],
        solid: None,
        tolerance: 1e-7,
        mesh: Some(mesh),
    };
    Design { faces: vec![face], ..Default::default() }
}

#[test]
fn modes_inside_and_beyond_the_edge() {
    let d = square();
    let pts = [Point3::new(3.0, 4.0, 0.25), Point3::new(12.0, 5.0, 1.0), Point3::new(5.0, 5.0, -0.5)];
    let run = |mode| {
        let p = DeviationParams { mode, ..Default::default() };
        deviation(&d, &pts, &p, &Default::default()).unwrap()
    };
    let shortest = run(DeviationMode::Shortest);
    let normal = run(DeviationMode::Normal);
    let along_x = run(DeviationMode::Axis { axis: [2.0, 0.0, 0.0] });
    let along_z = run(DeviationMode::Axis { axis: [0.0, 0.0, -1.0] });
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    // Inside: every mode agrees with the plane's height (axis −z flips the sign).
    assert!(close(shortest.distance[0], 0.25) && close(normal.distance[0], 0.25));
    assert!(close(along_z.distance[0], -0.25) && close(along_x.distance[0], 0.0));
    // Beyond the edge x = 10: the foot is on the edge; the modes differ.
    assert!(matches!(shortest.location[1], Some(Location::Edge(_)) | Some(Location::Face)));
    assert!(close(shortest.distance[1], 5f64.sqrt()), "{}", shortest.distance[1]);
    assert!(close(normal.distance[1], 1.0), "{}", normal.distance[1]);
    assert!(close(along_x.distance[1], 2.0), "{}", along_x.distance[1]);
    // The feet are the same whatever the mode.
    assert_eq!(shortest.foot, normal.foot);
    assert!(close(shortest.distance[2], -0.5) && close(normal.distance[2], -0.5));
    let bad = DeviationParams { mode: DeviationMode::Axis { axis: [0.0; 3] }, ..Default::default() };
    let err = deviation(&d, &pts, &bad, &Default::default()).unwrap_err().to_string();
    assert!(err.contains("mode.axis"), "{err}");
}
