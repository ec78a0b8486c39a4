//! Scan → design registration with no initial guess (issue 6): coarse (FPFH + RANSAC) then ICP
//! on the exact faces, and the verdict. Ground truth from the generator: the scan frame is the
//! design frame moved by a random pose (any rotation, translation up to the part's size), with
//! noise σ = 0.02 mm, 2 % outliers of three kinds and the partial coverage of two stations.
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::register::{align, icp, AlignParams, CoarseParams, DesignSamples, IcpParams, Verdict};
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, SynthCase};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIGMA: f64 = 0.02;

fn case(name: &str, amplitude: f64, spacing: f64) -> SynthCase {
    let mut p = CaseParams::preset(name).unwrap();
    p.deformation.amplitude = amplitude;
    p.scan.noise_sigma = SIGMA;
    p.scan.stations = 2;
    p.scan.spacing = spacing;
    p.scan.targets = 0;
    generate(&p, 11).unwrap()
}

/// Every point of every station in the design frame, as measured (outliers included).
fn measured(c: &SynthCase) -> Vec<Point3<f64>> {
    c.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect()
}

/// A uniformly random rotation and a translation up to `max_mm` per axis.
fn random_pose(rng: &mut ChaCha8Rng, max_mm: f64) -> Isometry3<f64> {
    let q = nalgebra::Quaternion::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0f64),
    );
    let t =
        Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * max_mm;
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_quaternion(q))
}

/// Rotation angle (degrees) of `a⁻¹ b` and the displacement (mm) of `c` between the poses.
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>, c: &Point3<f64>) -> (f64, f64) {
    ((a.rotation.inverse() * b.rotation).angle().to_degrees(), (a * c - b * c).norm())
}

fn centroid(p: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(p.iter().map(|p| p.coords).sum::<Vector3<f64>>() / p.len() as f64)
}

fn poses() -> usize {
    std::env::var("ASBUILT_REGISTER_POSES").ok().and_then(|s| s.parse().ok()).unwrap_or(100)
}

#[test]
fn machined_part_from_random_poses() {
    let c = case("machined", 0.0, 2.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let params = AlignParams::default();
    let samples = DesignSamples::new(&c.design, &params.coarse, &Progress::new()).unwrap();
    let design_pts = measured(&c);
    eprintln!(
        "{} scan points, {} design samples, voxel {:.2} mm",
        design_pts.len(),
        samples.samples.len(),
        samples.voxel
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (n, mut ok, mut worst) = (poses(), 0, (0.0f64, 0.0f64));
    for k in 0..n {
        let truth = random_pose(&mut rng, 120.0);
        let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
        let t0 = std::time::Instant::now();
        let r = align(&model, &samples, &scan, &params, &Progress::new()).unwrap();
        let (deg, mm) = pose_error(&r.pose, &truth, &centroid(&scan));
        let right = deg < 0.01 && mm < 0.2 * SIGMA;
        eprintln!(
            "pose {k}: {:?} score {:.3} rms {:.4} error {deg:.2e} deg {mm:.2e} mm, {} alternatives, {:.2} s: {}",
            r.verdict,
            r.score,
            r.icp.rms,
            r.alternatives.len(),
            t0.elapsed().as_secs_f64(),
            r.reason
        );
        for a in r.alternatives.iter().filter(|a| a.score > 0.9) {
            let (d, m) = pose_error(&a.pose, &r.pose, &centroid(&scan));
            eprintln!(
                "  alternative score {:.3} fit {:.3} (result {:.3}) rms {:.3}: {d:.2} deg {m:.2} mm from the result",
                a.score, a.fit, r.fit, a.rms
            );
        }
        // A wrong pose is never reported as a success.
        assert!(right || r.verdict != Verdict::Success, "pose {k}: success at {deg} deg, {mm} mm");
        if r.verdict == Verdict::Success {
            ok += 1;
            worst = (worst.0.max(deg), worst.1.max(mm));
        }
    }
    eprintln!("{ok} of {n} succeeded; worst success {:.2e} deg {:.2e} mm", worst.0, worst.1);
    assert!(ok as f64 >= 0.99 * n as f64, "{ok} of {n}");
}

#[test]
fn deformed_part_reaches_the_optimum_of_the_true_pose() {
    let c = case("machined", 0.5, 2.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let params = AlignParams::default();
    let samples = DesignSamples::new(&c.design, &params.coarse, &Progress::new()).unwrap();
    let design_pts = measured(&c);
    // The optimum: ICP started at the true pose (the identity in the design frame).
    let opt = icp(&model, &design_pts, &Isometry3::identity(), &IcpParams::default(), &Progress::new()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for k in 0..(poses() / 5).max(1) {
        let truth = random_pose(&mut rng, 120.0);
        let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
        let r = align(&model, &samples, &scan, &params, &Progress::new()).unwrap();
        let (deg, mm) = pose_error(&r.pose, &(opt.pose * truth), &centroid(&scan));
        eprintln!("start {k}: {:?} error to the optimum {deg:.2e} deg {mm:.2e} mm: {}", r.verdict, r.reason);
        assert_eq!(r.verdict, Verdict::Success, "start {k}: {}", r.reason);
        assert!(deg < 0.01 && mm < 0.1 * SIGMA, "start {k}: {deg} deg, {mm} mm");
    }
}

#[test]
fn nozzle_is_ambiguous_about_its_axis_which_is_recovered() {
    let c = case("nozzle", 0.0, 3.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let params = AlignParams::default();
    let samples = DesignSamples::new(&c.design, &params.coarse, &Progress::new()).unwrap();
    let design_pts = measured(&c);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    for k in 0..(poses() / 20).max(1) {
        let truth = random_pose(&mut rng, 200.0);
        let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
        let r = align(&model, &samples, &scan, &params, &Progress::new()).unwrap();
        eprintln!("pose {k}: {:?} score {:.3}: {}", r.verdict, r.score, r.reason);
        assert_eq!(r.verdict, Verdict::Ambiguous, "pose {k}: {}", r.reason);
        // The pose error is a spin about the design's axis (z through the origin): the axis is
        // recovered even though the spin is not.
        let err = r.pose * truth.inverse();
        let axis_dir = err.rotation * Vector3::z();
        let tilt = axis_dir.angle(&Vector3::z()).to_degrees();
        let shift = (err * Point3::new(0.0, 0.0, 100.0)).coords.xy().norm();
        eprintln!(
            "  axis tilt {tilt:.2e} deg, axis shift {shift:.2e} mm, spin {:.1} deg",
            err.rotation.angle().to_degrees()
        );
        assert!(tilt < 0.01, "pose {k}: axis {tilt} deg off");
        assert!(shift < 0.2 * SIGMA, "pose {k}: axis {shift} mm off");
        // ICP reports the spin as its weak motion: a rotation about z through the axis.
        assert!(
            r.icp.weak.iter().any(|w| w.direction.cross(&Vector3::z()).norm() < 1e-3
                && w.axis_point.is_some_and(|p| p.coords.xy().norm() < 0.1)),
            "{:?}",
            r.icp.weak
        );
    }
}

#[test]
fn a_scan_of_another_part_is_never_a_success() {
    let machined = case("machined", 0.0, 3.0);
    let nozzle = case("nozzle", 0.0, 3.0);
    let model = DeviationModel::new(&machined.design, &EngineParams::default()).unwrap();
    let params = AlignParams { coarse: CoarseParams::default(), ..Default::default() };
    let samples = DesignSamples::new(&machined.design, &params.coarse, &Progress::new()).unwrap();
    let r = align(&model, &samples, &measured(&nozzle), &params, &Progress::new()).unwrap();
    eprintln!("{:?} score {:.3}: {}", r.verdict, r.score, r.reason);
    assert_ne!(r.verdict, Verdict::Success, "{}", r.reason);
}

#[test]
fn normals_are_oriented_by_the_design_once_registered() {
    use asbuilt_core::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation};
    use asbuilt_core::register::orient_by_design;
    use asbuilt_synth::PointKind;
    let c = case("machined", 0.0, 2.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let pts = measured(&c);
    let nb = Neighbourhoods::build(&pts, &NeighbourParams::default(), &Progress::new()).unwrap();
    let params = NormalParams { orientation: Orientation::None, ..Default::default() };
    let mut normals = estimate_normals(&pts, &nb, &params, &Progress::new()).unwrap().normals;
    // Against the true outward normals of the surface points.
    let truth: Vec<Option<Vector3<f64>>> = c
        .scan
        .stations
        .iter()
        .flat_map(|s| s.truth.kind.iter().zip(&s.truth.normal).map(|(k, n)| (*k == PointKind::Surface).then_some(*n)))
        .collect();
    let outward =
        |normals: &[Vector3<f64>]| truth.iter().zip(normals).filter(|(t, n)| t.is_some_and(|t| t.dot(n) > 0.0)).count();
    let surface = truth.iter().flatten().count();
    let before = outward(&normals);
    let flipped = orient_by_design(&model, &pts, &mut normals, 1.0);
    let after = outward(&normals);
    eprintln!("{flipped} flipped; outward before {before}, after {after} of {surface} surface normals");
    assert!((before as f64) < 0.9 * surface as f64, "{before}");
    assert!(after as f64 > 0.999 * surface as f64, "{after} of {surface}");
}
