//! Issue 5 accuracy of mean-shift denoising (seed 000 eq. 1–2): RMS distance to the true
//! surface reduced by >= 40 %, spacing kept in the default (normal-only) mode, points near a
//! sharp fold not moved by more than the noise σ, the two sides of a thin wall kept apart.
#[path = "local_synth.rs"]
mod synth;

use asbuilt_core::clean::{mean_shift, MeanShiftParams, ShiftMode};
use asbuilt_core::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation, Viewpoint};
use asbuilt_core::{Error, Progress};
use nalgebra::{Point3, Vector3};
use synth::{angle_deg, median, Scan, Shape};

fn rms(scan: &Scan, pts: &[Point3<f64>]) -> f64 {
    (pts.iter().enumerate().map(|(i, p)| scan.distance(scan.shape[i], p).powi(2)).sum::<f64>() / pts.len() as f64).sqrt()
}

fn setup(scan: &Scan) -> (Neighbourhoods, Vec<Vector3<f64>>) {
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams::default(), &p).unwrap();
    let n = estimate_normals(&scan.points, &nb, &NormalParams { orientation: Orientation::None, ..Default::default() }, &p)
        .unwrap()
        .normals;
    (nb, n)
}

fn mean_nn(pts: &[Point3<f64>]) -> f64 {
    let nb = Neighbourhoods::build(pts, &NeighbourParams { k: 1, radius: None }, &Progress::new()).unwrap();
    (0..pts.len()).map(|i| (pts[nb.knn(i)[0] as usize] - pts[i]).norm()).sum::<f64>() / pts.len() as f64
}

#[test]
fn reduces_rms_to_true_surface() {
    let scan = Scan::scene(1.0, 0.1, 31);
    let (nb, n) = setup(&scan);
    let before = rms(&scan, &scan.points);
    let p = Progress::new();
    let out = mean_shift(&scan.points, &n, &nb, &MeanShiftParams::default(), &p).unwrap();
    let after = rms(&scan, &out.points);
    let per_shape: Vec<(f64, f64)> = (0..3)
        .map(|s| {
            let idx: Vec<usize> = (0..scan.points.len()).filter(|&i| scan.shape[i] == s).collect();
            let r = |pts: &[Point3<f64>]| {
                (idx.iter().map(|&i| scan.distance(s, &pts[i]).powi(2)).sum::<f64>() / idx.len() as f64).sqrt()
            };
            (r(&scan.points), r(&out.points))
        })
        .collect();
    let spacing = (mean_nn(&scan.points), mean_nn(&out.points));
    eprintln!(
        "mean shift (normal mode): RMS {before:.4} → {after:.4} mm ({:.1} % less); per shape {per_shape:.4?}; \
         iterations {} unconverged {} max shift {:.3}; mean NN spacing {:.4} → {:.4}",
        100.0 * (1.0 - after / before),
        out.iterations,
        out.unconverged,
        out.max_shift,
        spacing.0,
        spacing.1
    );
    assert!(after <= 0.6 * before, "RMS {before} → {after}");
    assert_eq!(out.unconverged, 0);
    // Only normal motion: the spacing along the surface stays (noise removal shrinks NN distances slightly).
    assert!((spacing.1 / spacing.0 - 1.0).abs() < 0.05, "{spacing:?}");

    let lit = mean_shift(&scan.points, &n, &nb, &MeanShiftParams { mode: ShiftMode::Literal, ..Default::default() }, &p).unwrap();
    let lit_spacing = mean_nn(&lit.points);
    eprintln!("mean shift (literal): RMS {:.4} mm, mean NN spacing {:.4} (clumping)", rms(&scan, &lit.points), lit_spacing);
    assert!(lit_spacing < spacing.1);
}

#[test]
fn points_near_sharp_fold_move_less_than_sigma() {
    let sigma = 0.1;
    let scan = Scan::new(
        vec![
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::x(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
            Shape::Plane { origin: Point3::new(0.0, 0.0, 0.0), u: Vector3::z(), v: Vector3::y(), lu: 40.0, lv: 40.0 },
        ],
        1.0,
        sigma,
        8,
    );
    let (nb, n) = setup(&scan);
    // The feature cap is on by default (1 σ).
    let out = mean_shift(&scan.points, &n, &nb, &MeanShiftParams::default(), &Progress::new()).unwrap();
    let uncapped = MeanShiftParams { feature_shift_factor: None, ..Default::default() };
    let plain = mean_shift(&scan.points, &n, &nb, &uncapped, &Progress::new()).unwrap();
    let near: Vec<usize> = (0..scan.points.len())
        .filter(|&i| scan.points[i].x.max(scan.points[i].z) < 2.0 && scan.points[i].y > 3.0 && scan.points[i].y < 37.0)
        .collect();
    let moves_of = |pts: &[Point3<f64>]| -> Vec<f64> { near.iter().map(|&i| (pts[i] - scan.points[i]).norm()).collect() };
    let p95_of = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() * 95 / 100]
    };
    let moves = moves_of(&out.points);
    let m = median(moves.clone());
    let p95 = p95_of(moves.clone());
    let p95_plain = p95_of(moves_of(&plain.points));
    let r = |pts: &[Point3<f64>]| {
        (near.iter().map(|&i| scan.distance(scan.shape[i], &pts[i]).powi(2)).sum::<f64>() / near.len() as f64).sqrt()
    };
    let max = moves.iter().fold(0.0f64, |a, &b| a.max(b));
    let (before, after) = (r(&scan.points), r(&out.points));
    eprintln!(
        "mean shift within 2 spacings of a 90° fold: median move {m:.4} mm, p95 {p95:.4} mm, max {max:.4} mm \
         (σ {sigma}); RMS to the true faces {before:.4} → {after:.4} mm; {} feature points, cap {:.4} mm; \
         p95 without the cap {p95_plain:.4} mm",
        out.feature_points, out.feature_cap
    );
    assert!(p95_plain > sigma, "the fold is sharp enough to need the cap: p95 {p95_plain}");
    assert!(p95 < sigma, "p95 move {p95}");
    assert!(after < before, "RMS near the fold {before} → {after}");
}

#[test]
fn small_curved_face_at_high_noise_is_not_a_feature() {
    // A cylinder of radius 4 spacings at σ = 0.5 spacing: its normals disagree from point to
    // point as much as at a fold, but its points do not leave their plane by more than the
    // noise, so the feature cap must not hold them back (it did, before the offset test, on
    // the 4 mm exit ring of seed 001's Table 1 nozzle).
    let sigma = 0.5;
    let scan = Scan::new(vec![Shape::Cylinder { base: Point3::origin(), r: 4.0, h: 60.0 }], 1.0, sigma, 12);
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams { k: 60, radius: None }, &p).unwrap();
    let np = NormalParams { k: 60, orientation: Orientation::None, ..Default::default() };
    let n = estimate_normals(&scan.points, &nb, &np, &p).unwrap().normals;
    let out = mean_shift(&scan.points, &n, &nb, &MeanShiftParams::default(), &p).unwrap();
    let uncapped = MeanShiftParams { feature_shift_factor: None, ..Default::default() };
    let plain = mean_shift(&scan.points, &n, &nb, &uncapped, &p).unwrap();
    let (before, after, after_plain) = (rms(&scan, &scan.points), rms(&scan, &out.points), rms(&scan, &plain.points));
    eprintln!(
        "cylinder R 4 spacings, σ {sigma} spacing: RMS {before:.4} → {after:.4} mm ({after_plain:.4} without the \
         feature cap); {} of {} points taken for features",
        out.feature_points,
        scan.points.len()
    );
    assert!(out.feature_points * 100 < scan.points.len(), "{} feature points", out.feature_points);
    assert!(after < 1.02 * after_plain, "RMS {after} with the cap, {after_plain} without");
}

#[test]
fn one_and_two_threads_agree() {
    let scan = Scan::scene(2.0, 0.1, 2);
    let (nb, n) = setup(&scan);
    let run = |t| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| mean_shift(&scan.points, &n, &nb, &MeanShiftParams::default(), &Progress::new()).unwrap())
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn contracts() {
    let p = Progress::new();
    let scan = Scan::scene(4.0, 0.1, 2);
    let (nb, n) = setup(&scan);
    let bad = [
        (MeanShiftParams { k: 0, ..Default::default() }, "k"),
        (MeanShiftParams { k: 50, ..Default::default() }, "k"),
        (MeanShiftParams { normal_bandwidth: 0.0, ..Default::default() }, "normal_bandwidth"),
        (MeanShiftParams { spatial_bandwidth: Some(f64::NAN), ..Default::default() }, "spatial_bandwidth"),
        (MeanShiftParams { epsilon: -1.0, ..Default::default() }, "epsilon"),
        (MeanShiftParams { max_iterations: 0, ..Default::default() }, "max_iterations"),
    ];
    for (params, name) in bad {
        match mean_shift(&scan.points, &n, &nb, &params, &p) {
            Err(Error::InvalidParam { name: got, .. }) => assert_eq!(got, name),
            other => panic!("{name}: {:?}", other.map(|_| ())),
        }
    }
    assert!(matches!(mean_shift(&scan.points, &n[1..], &nb, &MeanShiftParams::default(), &p), Err(Error::InvalidInput { .. })));
    // Empty, one point, NaN normal: defined results.
    let empty = Neighbourhoods::build(&[], &NeighbourParams::default(), &p).unwrap();
    assert!(mean_shift(&[], &[], &empty, &MeanShiftParams::default(), &p).unwrap().points.is_empty());
    let one = [Point3::new(1.0, 2.0, 3.0)];
    let nb1 = Neighbourhoods::build(&one, &NeighbourParams::default(), &p).unwrap();
    assert_eq!(mean_shift(&one, &[Vector3::z()], &nb1, &MeanShiftParams::default(), &p).unwrap().points, one.to_vec());
    let mut nn = n.clone();
    nn[0] = Vector3::new(f64::NAN, 0.0, 0.0);
    let out = mean_shift(&scan.points, &nn, &nb, &MeanShiftParams::default(), &p).unwrap();
    assert_eq!(out.points[0], scan.points[0]);
    assert!(out.points.iter().all(|q| q.coords.iter().all(|c| c.is_finite())));
    let c = Progress::new();
    c.cancel();
    assert!(matches!(mean_shift(&scan.points, &n, &nb, &MeanShiftParams::default(), &c), Err(Error::Cancelled)));
}

/// A 3 mm wall seen from both sides by two stations, noise σ 0.75 mm (the wall is 4σ, as the
/// nozzle's 4 mm wall at σ 1 mm in the Table 1 bench): every neighbourhood takes in points of
/// the other side. Normals facing each scanner and refitted from the neighbours facing the same
/// way, and a shift that gives the other side no weight, denoise each side on its own.
#[test]
fn thin_wall_sides_stay_apart_with_oriented_normals() {
    let (wall, sigma) = (3.0, 0.75);
    let side = |z: f64, u: Vector3<f64>, v: Vector3<f64>| Shape::Plane { origin: Point3::new(0.0, 0.0, z), u, v, lu: 40.0, lv: 40.0 };
    let scan = Scan::new(vec![side(0.0, Vector3::x(), Vector3::y()), side(-wall, Vector3::y(), Vector3::x())], 1.0, sigma, 5);
    let split = scan.shape.iter().position(|&s| s == 1).unwrap();
    let viewpoints = Orientation::Viewpoints(vec![
        Viewpoint { start: 0, end: split, origin: [20.0, 20.0, 60.0] },
        Viewpoint { start: split, end: scan.points.len(), origin: [20.0, 20.0, -60.0 - wall] },
    ]);
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams { k: 60, radius: None }, &p).unwrap();
    let normals = |same_side_passes| {
        let np = NormalParams { k: 60, orientation: viewpoints.clone(), same_side_passes, ..Default::default() };
        estimate_normals(&scan.points, &nb, &np, &p).unwrap().normals
    };
    // Away from the plate's rim, where the neighbourhoods are one-sided anyway.
    let inner: Vec<usize> =
        (0..scan.points.len()).filter(|&i| (5.0..35.0).contains(&scan.points[i].x) && (5.0..35.0).contains(&scan.points[i].y)).collect();
    let p90_angle = |n: &[Vector3<f64>]| {
        let mut a: Vec<f64> = inner.iter().map(|&i| angle_deg(&n[i], &scan.normals[i])).collect();
        a.sort_by(f64::total_cmp);
        a[a.len() * 9 / 10]
    };
    let rms = |pts: &[Point3<f64>]| {
        (inner.iter().map(|&i| scan.distance(scan.shape[i], &pts[i]).powi(2)).sum::<f64>() / inner.len() as f64).sqrt()
    };
    let (plain, sided) = (normals(0), normals(2));
    let shift = |n: &[Vector3<f64>], oriented| {
        mean_shift(&scan.points, n, &nb, &MeanShiftParams { k: 40, oriented, ..Default::default() }, &p).unwrap().points
    };
    let before = rms(&scan.points);
    let (unoriented, oriented) = (rms(&shift(&sided, false)), rms(&shift(&sided, true)));
    eprintln!(
        "thin wall {wall} mm, σ {sigma}: normals p90 error {:.1}° plain, {:.1}° same-side; RMS to own side {before:.3} → \
         {unoriented:.3} (sides mixed) / {oriented:.3} mm (oriented)",
        p90_angle(&plain),
        p90_angle(&sided)
    );
    assert!(p90_angle(&sided) < 0.5 * p90_angle(&plain), "{} vs {}", p90_angle(&sided), p90_angle(&plain));
    assert!(oriented < 0.7 * unoriented, "{oriented} vs {unoriented}");
    assert!(oriented < 0.5 * before, "{oriented} vs {before}");
}
