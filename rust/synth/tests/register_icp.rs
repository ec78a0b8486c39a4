//! Fine registration (issue 6): point-to-plane ICP against the exact design faces, on the
//! generator's machined part with noise σ = 0.02 mm and 2 % outliers of three kinds (far, near
//! the surface, clusters), started from random poses a few degrees and millimetres off.
//! Undeformed: the generating pose is recovered to < 0.01° and < 0.2 σ. Deformed: every start
//! reaches the optimum that ICP reaches from the true pose to < 0.01° and < 0.1 σ.
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::register::{icp, Dof, IcpParams};
use asbuilt_core::{Error, Progress};
use asbuilt_synth::{generate, CaseParams, SynthCase};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SIGMA: f64 = 0.02;

fn case(amplitude: f64) -> SynthCase {
    let mut p = CaseParams::preset("machined").unwrap();
    p.deformation.amplitude = amplitude;
    p.scan.noise_sigma = SIGMA;
    p.scan.stations = 2;
    p.scan.spacing = 1.5;
    generate(&p, 7).unwrap()
}

/// Every point of every station in the design frame, as measured (outliers included).
fn measured(c: &SynthCase) -> Vec<Point3<f64>> {
    c.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect()
}

fn random_pose(rng: &mut ChaCha8Rng, max_deg: f64, max_mm: f64) -> Isometry3<f64> {
    let axis = nalgebra::Unit::new_normalize(Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    ));
    let angle = rng.random_range(0.3..1.0) * max_deg.to_radians();
    let t =
        Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * max_mm;
    Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_axis_angle(&axis, angle))
}

/// Rotation angle (degrees) of `a⁻¹ b` and the displacement (mm) of `c` between the two poses.
fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>, c: &Point3<f64>) -> (f64, f64) {
    ((a.rotation.inverse() * b.rotation).angle().to_degrees(), (a * c - b * c).norm())
}

fn centroid(p: &[Point3<f64>]) -> Point3<f64> {
    Point3::from(p.iter().map(|p| p.coords).sum::<Vector3<f64>>() / p.len() as f64)
}

#[test]
fn undeformed_part_recovers_the_generating_pose() {
    let c = case(0.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let design_pts = measured(&c);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..4 {
        // The scan frame is the design frame moved by `truth⁻¹`; ICP starts at the identity.
        let truth = random_pose(&mut rng, 4.0, 2.0);
        let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
        let r = icp(&model, &scan, &Isometry3::identity(), &IcpParams::default(), &Progress::new()).unwrap();
        let (deg, mm) = pose_error(&r.pose, &truth, &centroid(&scan));
        eprintln!(
            "start {k}: {} iterations, rms {:.4} mm, overlap {:.3}, error {deg:.2e} deg {mm:.2e} mm",
            r.iterations.len(),
            r.rms,
            r.overlap
        );
        assert!(r.converged, "start {k}: not converged in {} iterations", r.iterations.len());
        assert!(deg < 0.01 && mm < 0.2 * SIGMA, "start {k}: {deg} deg, {mm} mm");
        // 2 % outliers and a few points that see no face: the overlap says so.
        assert!(r.overlap > 0.9 && r.overlap < 0.995, "overlap {}", r.overlap);
        assert!((r.rms - SIGMA).abs() < 0.3 * SIGMA, "rms {}", r.rms);
        assert!(r.face_residuals.iter().all(|f| f.rms < 3.0 * SIGMA));
        assert!(r.iterations.windows(2).all(|w| w[1].rms <= w[0].rms * 1.05 + 1e-6), "{:?}", r.iterations);
    }
}

#[test]
fn deformed_part_reaches_the_same_optimum_from_every_start() {
    let c = case(0.3);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let design_pts = measured(&c);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let truth = random_pose(&mut rng, 4.0, 2.0);
    let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
    let at = centroid(&scan);
    let best = icp(&model, &scan, &truth, &IcpParams::default(), &Progress::new()).unwrap();
    assert!(best.converged);
    // The deformation moves the best fit away from the generating pose, but not far.
    let (deg, mm) = pose_error(&best.pose, &truth, &at);
    assert!(deg < 0.2 && mm < 0.3, "optimum {deg} deg {mm} mm from the generating pose");
    for k in 0..3 {
        let start = random_pose(&mut rng, 4.0, 2.0) * truth;
        let r = icp(&model, &scan, &start, &IcpParams::default(), &Progress::new()).unwrap();
        let (deg, mm) = pose_error(&r.pose, &best.pose, &at);
        eprintln!("start {k}: {} iterations, {deg:.2e} deg {mm:.2e} mm from the optimum", r.iterations.len());
        assert!(r.converged && deg < 0.01 && mm < 0.1 * SIGMA, "start {k}: {deg} deg {mm} mm");
    }
}

#[test]
fn locked_degrees_of_freedom_stay_put() {
    let c = case(0.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let design_pts = measured(&c);
    // The scan is off by a turn about z and a shift in x, y and z; only the turn about z and
    // x, y are free: z stays off by its 0.5 mm, and the rotation stays about z.
    let truth = Isometry3::from_parts(
        Translation3::new(0.8, -0.6, 0.5),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()),
    );
    let scan: Vec<Point3<f64>> = design_pts.iter().map(|p| truth.inverse() * p).collect();
    let params =
        IcpParams { dof: Dof { rotate: [false, false, true], translate: [true, true, false] }, ..Default::default() };
    let r = icp(&model, &scan, &Isometry3::identity(), &params, &Progress::new()).unwrap();
    assert!(r.converged, "{:#?}", &r.iterations[r.iterations.len() - 3..]);
    let axis = r.pose.rotation.axis().unwrap();
    assert!(axis.z.abs() > 1.0 - 1e-12, "{axis:?}");
    assert!((r.pose.rotation.angle().to_degrees() - 2.0).abs() < 0.01);
    // z of every point is unchanged: the top and bottom faces show the 0.5 mm.
    for p in scan.iter().step_by(97) {
        assert!(((r.pose * p).z - p.z).abs() < 1e-9);
    }
}

#[test]
fn bad_parameters_and_lost_scans_are_errors() {
    let c = case(0.0);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let scan = measured(&c);
    let p = Progress::new();
    let locked = IcpParams { dof: Dof { rotate: [false; 3], translate: [false; 3] }, ..Default::default() };
    assert!(matches!(
        icp(&model, &scan, &Isometry3::identity(), &locked, &p),
        Err(Error::InvalidParam { name: "dof", .. })
    ));
    let face = IcpParams { faces: vec![10_000], ..Default::default() };
    assert!(matches!(
        icp(&model, &scan, &Isometry3::identity(), &face, &p),
        Err(Error::InvalidParam { name: "faces", .. })
    ));
    // A scan 1 m away finds nothing within 5 mm.
    let far = Isometry3::translation(1000.0, 0.0, 0.0);
    let e = icp(&model, &scan, &far, &IcpParams::default(), &p).unwrap_err();
    assert!(e.to_string().contains("initial pose"), "{e}");
}
