//! Sphere targets say why a candidate was not taken (issue 20 item 3): a cylinder of the
//! target's radius gives centre votes along its axis, each a ring of points, and is listed as
//! rejected with that reason, while a real sphere beside it is found.
use asbuilt_core::register::{detect_spheres_explained, SphereParams};
use asbuilt_core::Progress;
use nalgebra::Point3;

#[test]
fn a_cylinder_of_the_target_radius_is_rejected_with_its_reason() {
    let r = 10.0;
    let mut pts = Vec::new();
    // A cylinder of radius 10 along z, 60 mm long, 1 mm spacing.
    for i in 0..60 {
        for j in 0..63 {
            let t = j as f64 * std::f64::consts::TAU / 63.0;
            pts.push(Point3::new(r * t.cos(), r * t.sin(), i as f64));
        }
    }
    // A half sphere of radius 10 centred 100 mm away.
    for i in 0..16 {
        for j in 0..40 {
            let (a, b) = (0.05 + 1.5 * i as f64 / 16.0, j as f64 * std::f64::consts::TAU / 40.0);
            pts.push(Point3::new(100.0 + r * a.sin() * b.cos(), r * a.sin() * b.sin(), 30.0 + r * a.cos()));
        }
    }
    let (found, rejected) = detect_spheres_explained(&pts, &SphereParams { radius: r, ..Default::default() }, &Progress::new()).unwrap();
    assert_eq!(found.len(), 1, "{found:?}");
    assert!((found[0].centre - Point3::new(100.0, 0.0, 30.0)).norm() < 1e-3);
    assert!(!rejected.is_empty(), "the cylinder's candidates are listed");
    for x in &rejected {
        assert!(x.centre.x.abs() < 1.0 && x.centre.y.abs() < 1.0, "a rejected candidate off the cylinder's axis: {x:?}");
        assert!(x.reason.contains("ring or arc") || x.reason.contains("cap") || x.reason.contains("larger surface"), "{}", x.reason);
    }
}

#[test]
fn a_target_radius_larger_than_the_scan_is_refused_at_once() {
    // The votes of a radius of 1e9 mm all counted for each other: minutes on a real station.
    let pts: Vec<_> = (0..20_000).map(|i| Point3::new((i % 200) as f64, (i / 200) as f64, ((i % 7) as f64).sin())).collect();
    let t = std::time::Instant::now();
    let e = detect_spheres_explained(&pts, &SphereParams { radius: 1e9, ..Default::default() }, &Progress::new()).unwrap_err();
    assert!(e.to_string().contains("extent"), "{e}");
    assert!(t.elapsed().as_secs() < 5, "{:?}", t.elapsed());
}
