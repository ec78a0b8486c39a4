//! Issue 5 accuracy of local geometry against the generator's truth: PCA normal angle error,
//! no flipped normal after consistent orientation on closed shapes, surface variation, feature
//! degree and points (seed 001 eq. 1–5); contracts on degenerate input and bad parameters.
#[path = "local_synth.rs"]
mod synth;

use asbuilt_core::local::{
    estimate_normals, feature_degree, ConsistentParams, FeatureParams, NeighbourParams, Neighbourhoods, NormalParams,
    Orientation, Viewpoint,
};
use asbuilt_core::{Error, Progress};
use nalgebra::{Point3, Vector3};
use synth::{angle_deg, median, Scan, Shape};

fn normals_pass(scan: &Scan, k: usize, orientation: Orientation, passes: usize) -> Vec<Vector3<f64>> {
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams { k, radius: None }, &p).unwrap();
    estimate_normals(&scan.points, &nb, &NormalParams { k, orientation, smoothing_passes: passes, ..Default::default() }, &p).unwrap().normals
}

fn normals_of(scan: &Scan, k: usize, orientation: Orientation) -> Vec<Vector3<f64>> {
    normals_pass(scan, k, orientation, 1)
}

fn median_error(scan: &Scan, n: &[Vector3<f64>]) -> f64 {
    median((0..n.len()).map(|i| angle_deg(&n[i], &scan.normals[i])).collect())
}

/// Median angular error at σ = 0.05 and 0.1 × spacing, k = 20. Plain PCA on 21 points is at
/// its information limit at 0.1 spacing: tilt s.d. ≈ σ / sqrt(Σ x²) = 0.1 / sqrt(21 · 6.7 / 4)
/// ≈ 0.017 rad, a Rayleigh median of ≈ 1.1°; one bilateral smoothing pass (the default) gets
/// under 1°.
#[test]
fn pca_normal_accuracy() {
    for sigma in [0.05, 0.1] {
        let scan = Scan::scene(1.0, sigma, 11);
        for passes in [0, 1] {
            let n = normals_pass(&scan, 20, Orientation::None, passes);
            let per_shape: Vec<f64> = (0..3)
                .map(|s| median((0..n.len()).filter(|&i| scan.shape[i] == s).map(|i| angle_deg(&n[i], &scan.normals[i])).collect()))
                .collect();
            let m = median_error(&scan, &n);
            eprintln!("normals k=20 sigma={sigma} spacing=1 smoothing_passes={passes}: median error {m:.3}° (plane, cylinder, sphere {per_shape:.3?})");
            let limit = if passes == 0 { 1.3 * sigma / 0.1 } else { 1.0 * sigma / 0.1 };
            assert!(m < limit, "sigma {sigma} passes {passes}: median {m}");
        }
    }
}

/// Smoothing keeps a sharp 90° fold: outside a band of 2 spacings the error stays small.
#[test]
fn smoothing_keeps_sharp_edges() {
    let scan = Scan::new(
        vec![
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::x(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::z(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
        ],
        1.0,
        0.1,
        4,
    );
    let n = normals_pass(&scan, 20, Orientation::None, 1);
    let band = |i: usize| {
        let d = scan.points[i].x.max(scan.points[i].z);
        d > 2.0 && d < 6.0 && scan.points[i].y > 5.0 && scan.points[i].y < 35.0
    };
    let e: Vec<f64> = (0..n.len()).filter(|&i| band(i)).map(|i| angle_deg(&n[i], &scan.normals[i])).collect();
    let (m, worst) = (median(e.clone()), e.iter().cloned().fold(0.0, f64::max));
    eprintln!("normals 2..6 spacings from a 90° fold: median {m:.3}°, max {worst:.2}°");
    assert!(m < 1.5, "{m}");
}

fn closed_shapes() -> Vec<(&'static str, Scan)> {
    // A capped cylinder (sharp 90° rims), a sphere with a hole, and both as one cloud.
    let cyl = vec![
        Shape::Cylinder { base: Point3::new(0.0, 0.0, 0.0), r: 20.0, h: 60.0 },
        Shape::Plane { origin: Point3::new(-20.0, -20.0, 0.0), u: Vector3::y(), v: Vector3::x(), lu: 40.0, lv: 40.0 },
        Shape::Plane { origin: Point3::new(-20.0, -20.0, 60.0), u: Vector3::x(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
    ];
    let mut capped = Scan::new(cyl, 1.0, 0.05, 21);
    // Keep the caps' disc only.
    let keep: Vec<usize> = (0..capped.points.len())
        .filter(|&i| capped.shape[i] == 0 || capped.points[i].x.hypot(capped.points[i].y) <= 20.0)
        .collect();
    capped = Scan {
        points: keep.iter().map(|&i| capped.points[i]).collect(),
        normals: keep.iter().map(|&i| capped.normals[i]).collect(),
        shape: keep.iter().map(|&i| capped.shape[i]).collect(),
        kind: keep.iter().map(|&i| capped.kind[i]).collect(),
        shapes: capped.shapes.clone(),
    };
    let holed = Scan::new(vec![Shape::Sphere { c: Point3::new(0.0, 0.0, 0.0), r: 25.0, cut: Some(18.0) }], 1.0, 0.05, 22);
    vec![("capped cylinder", capped), ("sphere with hole", holed)]
}

#[test]
fn consistent_orientation_has_no_flips_on_closed_shapes() {
    for (name, scan) in closed_shapes() {
        let n = normals_of(&scan, 20, Orientation::Consistent(ConsistentParams::default()));
        let flipped = (0..n.len()).filter(|&i| n[i].dot(&scan.normals[i]) < 0.0).count();
        eprintln!("consistent orientation, {name}: {} points, {flipped} flipped", n.len());
        assert_eq!(flipped, 0, "{name}");
        // Seeding towards an inside point turns every normal inward.
        let c = scan.points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / scan.points.len() as f64;
        let inward = Orientation::Consistent(ConsistentParams { k: 10, toward: Some([c.x, c.y, c.z]) });
        let n = normals_of(&scan, 20, inward);
        assert!((0..n.len()).all(|i| n[i].dot(&scan.normals[i]) < 0.0), "{name} inward");
    }
}

#[test]
fn mean_neighbour_rule_orients_convex_parts_outward() {
    // Seed 001 eq. 2 on a sphere (convex everywhere): outward.
    let scan = Scan::new(vec![Shape::Sphere { c: Point3::origin(), r: 25.0, cut: None }], 1.0, 0.02, 5);
    let n = normals_of(&scan, 20, Orientation::MeanNeighbour);
    let flipped = (0..n.len()).filter(|&i| n[i].dot(&scan.normals[i]) < 0.0).count();
    eprintln!("mean-neighbour rule on a sphere: {flipped} of {} flipped", n.len());
    assert!(flipped * 100 < n.len(), "{flipped}");
}

#[test]
fn viewpoint_orientation_faces_the_scanner() {
    let scan = Scan::scene(2.0, 0.05, 9);
    let origin = [0.0, 0.0, 500.0];
    let n = normals_of(&scan, 20, Orientation::Viewpoints(vec![Viewpoint { start: 0, end: scan.points.len(), origin }]));
    assert!((0..n.len()).all(|i| (Point3::from(origin) - scan.points[i]).dot(&n[i]) >= 0.0));
}

#[test]
fn curvature_and_feature_points() {
    // A box corner region: two perpendicular plates; the fold is the feature.
    let scan = Scan::new(
        vec![
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::x(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::z(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
        ],
        1.0,
        0.02,
        3,
    );
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams::default(), &p).unwrap();
    let out = estimate_normals(&scan.points, &nb, &NormalParams { k: 20, orientation: Orientation::None, ..Default::default() }, &p).unwrap();
    // One coordinate of x, z is ~0 on each plate, so the distance to the fold is the other.
    let fold_dist = |i: usize| scan.points[i].x.max(scan.points[i].z);
    let inner_y = |i: usize| scan.points[i].y > 5.0 && scan.points[i].y < 35.0;
    let near_fold = |i: usize| fold_dist(i) < 1.0 && inner_y(i);
    let flat = |i: usize| fold_dist(i) > 5.0 && fold_dist(i) < 35.0 && inner_y(i);
    let curv_fold = median((0..scan.points.len()).filter(|&i| near_fold(i)).map(|i| out.curvature[i]).collect());
    let curv_flat = median((0..scan.points.len()).filter(|&i| flat(i)).map(|i| out.curvature[i]).collect());
    eprintln!("surface variation: fold {curv_fold:.4}, flat {curv_flat:.5}");
    assert!(curv_fold > 10.0 * curv_flat);
    let f = feature_degree(&out.normals, &nb, &FeatureParams::default(), &p).unwrap();
    let mean_check = f.sigma.iter().sum::<f64>() / f.sigma.len() as f64;
    assert!((f.mean - mean_check).abs() < 1e-12);
    let feat: std::collections::HashSet<u32> = f.features.iter().copied().collect();
    let share = |sel: &dyn Fn(usize) -> bool| {
        let pts: Vec<usize> = (0..scan.points.len()).filter(|&i| sel(i)).collect();
        pts.iter().filter(|&&i| feat.contains(&(i as u32))).count() as f64 / pts.len().max(1) as f64
    };
    let fold_hit = share(&near_fold);
    let flat_hit = share(&flat);
    eprintln!("feature points (eq. 5): {} of {}, mean σ {:.4}; fold points flagged {fold_hit:.3}, flat points flagged {flat_hit:.3}",
        f.features.len(), scan.points.len(), f.mean);
    assert!(fold_hit > 0.9, "{fold_hit}");
    assert!(flat_hit < 0.05, "{flat_hit}");
    assert!(f.features.windows(2).all(|w| w[0] < w[1]));
    assert!(f.features.iter().all(|&i| f.sigma[i as usize] < f.mean));
}

#[test]
fn one_and_two_threads_agree() {
    let scan = Scan::scene(2.0, 0.1, 2);
    let run = |t| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| {
            let p = Progress::new();
            let nb = Neighbourhoods::build(&scan.points, &NeighbourParams::default(), &p).unwrap();
            let n = estimate_normals(&scan.points, &nb, &NormalParams::default(), &p).unwrap();
            let f = feature_degree(&n.normals, &nb, &FeatureParams::default(), &p).unwrap();
            (n, f)
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn degenerate_inputs_give_err_or_defined_result() {
    let p = Progress::new();
    let np = NeighbourParams::default();
    let params = NormalParams::default();
    for pts in [vec![], vec![Point3::origin()], vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]] {
        let nb = Neighbourhoods::build(&pts, &np, &p).unwrap();
        let e = estimate_normals(&pts, &nb, &params, &p).unwrap_err();
        assert!(matches!(e, Error::TooFewPoints { stage: "normals", need: 3, .. }), "{e}");
    }
    // Collinear and coincident: flagged degenerate, unit normals, no panic.
    let line: Vec<_> = (0..30).map(|i| Point3::new(i as f64, 2.0 * i as f64, 0.0)).collect();
    let same = vec![Point3::new(3.0, 3.0, 3.0); 30];
    for pts in [line, same] {
        let nb = Neighbourhoods::build(&pts, &np, &p).unwrap();
        let out = estimate_normals(&pts, &nb, &params, &p).unwrap();
        assert!(out.degenerate.iter().all(|&d| d));
        assert!(out.normals.iter().all(|n| (n.norm() - 1.0).abs() < 1e-9));
        let f = feature_degree(&out.normals, &nb, &FeatureParams::default(), &p).unwrap();
        assert!(f.sigma.iter().all(|s| s.is_finite()));
    }
    // Fewer points than k: k shrinks to len - 1.
    let small: Vec<_> = (0..6).map(|i| Point3::new((i % 3) as f64, (i / 3) as f64, 0.0)).collect();
    let nb = Neighbourhoods::build(&small, &np, &p).unwrap();
    let out = estimate_normals(&small, &nb, &params, &p).unwrap();
    assert!(out.normals.iter().all(|n| n.z.abs() > 0.999));
}

#[test]
fn invalid_params_are_named() {
    let scan = Scan::scene(4.0, 0.1, 2);
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams { k: 10, radius: None }, &p).unwrap();
    let check = |r: Result<_, Error>, name: &str| match r {
        Err(Error::InvalidParam { name: n, .. }) if n == name => {}
        other => panic!("expected InvalidParam {name}, got {:?}", other.map(|_: asbuilt_core::local::Normals| ())),
    };
    check(estimate_normals(&scan.points, &nb, &NormalParams { k: 1, orientation: Orientation::None, ..Default::default() }, &p), "k");
    check(estimate_normals(&scan.points, &nb, &NormalParams { k: 20, orientation: Orientation::None, ..Default::default() }, &p), "k");
    check(
        estimate_normals(&scan.points, &nb, &NormalParams { k: 10, orientation: Orientation::Consistent(ConsistentParams { k: 0, toward: None }), ..Default::default() }, &p),
        "orientation.k",
    );
    check(
        estimate_normals(&scan.points, &nb, &NormalParams { k: 10, orientation: Orientation::Consistent(ConsistentParams { k: 5, toward: Some([f64::NAN, 0.0, 0.0]) }), ..Default::default() }, &p),
        "orientation.toward",
    );
    check(
        estimate_normals(&scan.points, &nb, &NormalParams { k: 10, orientation: Orientation::Viewpoints(vec![Viewpoint { start: 0, end: 1, origin: [f64::INFINITY, 0.0, 0.0] }]), ..Default::default() }, &p),
        "orientation.viewpoints",
    );
    let n = estimate_normals(&scan.points, &nb, &NormalParams { k: 10, orientation: Orientation::None, ..Default::default() }, &p).unwrap().normals;
    let e = feature_degree(&n, &nb, &FeatureParams { k: 0 }, &p).unwrap_err();
    assert!(matches!(e, Error::InvalidParam { name: "k", .. }));
    let e = feature_degree(&n[1..], &nb, &FeatureParams { k: 5 }, &p).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { .. }), "{e}");
    let other = Neighbourhoods::build(&scan.points[1..], &NeighbourParams { k: 10, radius: None }, &p).unwrap();
    let e = estimate_normals(&scan.points, &other, &NormalParams { k: 10, orientation: Orientation::None, ..Default::default() }, &p).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { .. }), "{e}");
    let c = Progress::new();
    c.cancel();
    let e = estimate_normals(&scan.points, &nb, &NormalParams { k: 10, orientation: Orientation::None, ..Default::default() }, &c).unwrap_err();
    assert!(matches!(e, Error::Cancelled));
}
