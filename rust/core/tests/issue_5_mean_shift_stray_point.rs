//! Regression: mean shift moved a stray point of the real table scene (PCL LMS400, 6 mm
//! spacing) by 34 mm: a point the filters kept, floating above a surface, took its neighbours'
//! normal and was pulled onto that surface. Denoising moves points by about the noise, so the
//! normal-mode displacement is now capped at 3× the cloud's noise scale; the literal form is
//! left as the paper writes it.
use asbuilt_core::clean::{mean_shift, MeanShiftParams};
use asbuilt_core::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams};
use asbuilt_core::Progress;
use nalgebra::Point3;

#[test]
fn a_stray_point_is_not_pulled_onto_a_far_surface() {
    // A 1 mm grid on z = 0 with ±0.05 mm deterministic noise, and one point 5 mm above it.
    let mut pts = Vec::new();
    for i in 0..40 {
        for j in 0..40 {
            let noise = 0.05 * (((i * 7919 + j * 104729) % 1000) as f64 / 500.0 - 1.0);
            pts.push(Point3::new(i as f64, j as f64, noise));
        }
    }
    let stray = pts.len();
    pts.push(Point3::new(20.3, 20.4, 5.0));
    let p = Progress::new();
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 20, radius: None }, &p).unwrap();
    let normals = estimate_normals(&pts, &nb, &NormalParams::default(), &p).unwrap().normals;
    let out = mean_shift(&pts, &normals, &nb, &MeanShiftParams::default(), &p).unwrap();
    let moved = (out.points[stray] - pts[stray]).norm();
    // Noise scale here: RMS of ±0.05 mm uniform offsets (≈0.03–0.05 mm); cap 3× that.
    assert!(out.shift_cap > 0.05 && out.shift_cap < 0.3, "cap {}", out.shift_cap);
    assert!(moved <= out.shift_cap * (1.0 + 1e-9), "stray point moved {moved} mm (cap {})", out.shift_cap);
    assert!(out.capped >= 1);
    let uncapped = mean_shift(&pts, &normals, &nb, &MeanShiftParams { max_shift_factor: None, ..Default::default() }, &p).unwrap();
    assert!((uncapped.points[stray] - pts[stray]).norm() > 1.0, "without the cap the point is pulled down");
    // Surface points still lose their noise.
    let rms = |q: &[Point3<f64>]| (q[..stray].iter().map(|p| p.z * p.z).sum::<f64>() / stray as f64).sqrt();
    assert!(rms(&out.points) < 0.6 * rms(&pts), "{} → {}", rms(&pts), rms(&out.points));
}
