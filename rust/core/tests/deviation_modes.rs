//! The deviation modes and the modeling error on a plane face whose truth is known by hand:
//! shortest distance, normal component, component along a fixed axis (inside the face and
//! beyond its edge), and the modeling error: model → scan from samples by area, scan → model.
use asbuilt_core::deviation::{deviation, modeling_error, DeviationMode, DeviationParams, Location};
use asbuilt_core::design::*;
use asbuilt_core::nurbs::BSplineSurface;
use nalgebra::{Point2, Point3};

/// The square 0 ≤ x, y ≤ 10 of the plane z = 0, outward normal +z, meshed by `n` × `n` cells.
fn square_meshed(n: usize) -> Design {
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
    let h = 10.0 / n as f64;
    let uv: Vec<Point2<f64>> =
        (0..=n).flat_map(|i| (0..=n).map(move |j| Point2::new(i as f64 * h, j as f64 * h))).collect();
    let id = |i: usize, j: usize| (i * (n + 1) + j) as u32;
    let triangles = (0..n)
        .flat_map(|i| (0..n).flat_map(move |j| [[id(i, j), id(i + 1, j), id(i + 1, j + 1)], [id(i, j), id(i + 1, j + 1), id(i, j + 1)]]))
        .collect();
    let mesh = Tessellation { vertices: uv.iter().map(|q| Point3::new(q.x, q.y, 0.0)).collect(), uv, triangles };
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

fn square() -> Design {
    square_meshed(1)
}

#[test]
fn modeling_error_both_ways_on_an_offset_grid() {
    let d = square_meshed(10);
    // The scan: a 0.05 mm grid 0.1 mm above the left half (x ≤ 5) only.
    let pts: Vec<Point3<f64>> =
        (0..=100).flat_map(|i| (0..=200).map(move |j| Point3::new(i as f64 * 0.05, j as f64 * 0.05, 0.1))).collect();
    let p = DeviationParams { max_distance: 0.5, ..Default::default() };
    let e = modeling_error(&d, &pts, &p, &Default::default()).unwrap();
    // No denser than the scan: its spacing is 0.05 mm, but 100 mm² at that would be 40k
    // samples for 20k points, so the samples are as many as the points (0.9 of them).
    let s = e.sample_spacing;
    assert!((s - (100.0 / (0.9 * pts.len() as f64)).sqrt()).abs() < 1e-12, "spacing {s}");
    assert!(e.samples <= pts.len() && (e.samples as f64 - 100.0 / (s * s)).abs() < 0.02 * e.samples as f64, "{} samples", e.samples);
    assert_eq!(e.faces[0].samples, e.samples);
    // Covered: the half under the scan and the band beyond x = 5 where a point is within 0.5 mm
    // (0.49 mm wide at 0.1 mm under the points).
    let covered = (5.0 + (0.5f64 * 0.5 - 0.01).sqrt()) / 10.0;
    assert!((e.coverage - covered).abs() < 0.01, "coverage {}", e.coverage);
    assert_eq!(e.model_to_scan.count, e.faces[0].matched);
    // Under the scan a sample is 0.1 mm below its nearest point and at most half the grid's
    // diagonal aside; beyond the edge up to the search distance.
    let under = 0.1f64.hypot(0.025 * 2f64.sqrt());
    assert!(e.model_to_scan.max <= 0.5 && e.model_to_scan.max > 0.45, "max {}", e.model_to_scan.max);
    let share_under = 5.0 / (10.0 * e.coverage);
    assert!(e.model_to_scan.mean > 0.1 && e.model_to_scan.mean < share_under * under + (1.0 - share_under) * 0.5);
    assert!(e.bytes as f64 <= 1.5 * 24.0 * pts.len() as f64, "{} bytes for {} points", e.bytes, pts.len());
    assert_eq!(e.scan_to_model.count, pts.len());
    assert!((e.scan_to_model.max - 0.1).abs() < 1e-6 && (e.scan_to_model.rms - 0.1).abs() < 1e-6);
    assert!(modeling_error(&d, &[], &p, &Default::default()).is_err());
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
