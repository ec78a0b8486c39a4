//! Station to station (issue 6): the generator's inlet channel scanned from 3 stations, each
//! station's points in its own scanner frame, with sphere targets and noise σ = 0.05 mm (and
//! the default outliers: far, near the surface, clusters). Joined from no pose at all (targets,
//! pairwise ICP, pose graph), every station's points land within 0.5 σ of where the true poses
//! put them relative to station 0. Without targets the join is reported as failed with the
//! reason, never as a success.
use asbuilt_core::register::{join_stations, JoinParams, JoinVerdict, SphereParams, Start};
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, PointKind, SynthCase};
use nalgebra::{Isometry3, Point3};

const SIGMA: f64 = 0.05;
const RADIUS: f64 = 12.0;

fn case(targets: bool) -> SynthCase {
    let mut p = CaseParams::preset("inlet").unwrap();
    p.deformation.amplitude = 0.0;
    p.deformed_cad.enabled = false;
    p.scan.noise_sigma = SIGMA;
    p.scan.stations = 3;
    p.scan.spacing = 2.5;
    p.scan.target_radius = RADIUS;
    // An irregular layout, as surveyors place targets (a regular ring would be symmetric).
    p.scan.target_centres = if targets {
        vec![
            [190.0, 30.0, 40.0],
            [-170.0, 90.0, 80.0],
            [20.0, -190.0, 150.0],
            [-60.0, 180.0, 210.0],
            [150.0, -120.0, 230.0],
            [-180.0, -100.0, 20.0],
        ]
    } else {
        Vec::new()
    };
    p.scan.targets = 0;
    generate(&p, 11).unwrap()
}

fn params() -> JoinParams {
    JoinParams { targets: Some(SphereParams { radius: RADIUS, ..Default::default() }), ..Default::default() }
}

/// Largest displacement (mm) of station `s`'s points between the estimated and the true pose,
/// both taken relative to station 0 (the joined frame is station 0's, the truth's the design's).
fn displacement(c: &SynthCase, est: &[Isometry3<f64>], s: usize) -> f64 {
    let t0 = c.scan.stations[0].pose;
    let st = &c.scan.stations[s];
    let moved = t0 * est[0].inverse() * est[s];
    st.points
        .iter()
        .zip(&st.truth.kind)
        .filter(|(_, k)| !k.is_outlier())
        .map(|(p, _)| (moved * p - st.pose * p).norm())
        .fold(0.0, f64::max)
}

#[test]
fn three_stations_with_targets_join_within_half_sigma() {
    let c = case(true);
    let pts: Vec<&[Point3<f64>]> = c.scan.stations.iter().map(|s| s.points.as_slice()).collect();
    let t = std::time::Instant::now();
    let r = join_stations(&pts, None, &params(), &Progress::new()).unwrap();
    eprintln!("join: {:.2} s, verdict {:?}", t.elapsed().as_secs_f64(), r.verdict);
    for (k, s) in r.stations.iter().enumerate() {
        let seen = c.scan.stations[k].truth.kind.iter().filter(|&&x| x == PointKind::Target).count();
        eprintln!("station {k}: {} points, {} spheres ({} target points), start {:?}", s.points, s.spheres.len(), seen, s.start);
    }
    for e in &r.edges {
        eprintln!(
            "edge {}-{}: targets {:?}, icp {:?}, used {}, residual {:.2e} mm {:.2e} deg {:?}",
            e.from, e.to, e.target_residuals, e.icp, e.used, e.residual_mm, e.residual_deg, e.note
        );
    }
    assert_eq!(r.verdict, JoinVerdict::Success);
    assert!(r.stations[1..].iter().all(|s| s.start == Start::Targets));
    for s in 1..3 {
        let d = displacement(&c, &r.poses, s);
        eprintln!("station {s}: largest displacement {d:.4} mm ({:.2} sigma)", d / SIGMA);
        assert!(d <= 0.5 * SIGMA, "station {s}: {d} mm");
    }
    // Every detected sphere is a real target, centred to a fraction of σ (about 110 points on a
    // 75° cap: σ_centre ≈ 0.009 mm per axis).
    for (k, s) in r.stations.iter().enumerate() {
        assert!(s.spheres.len() >= 3, "station {k}: {:?}", s.spheres);
        let pose = c.scan.stations[k].pose;
        for sp in &s.spheres {
            let d = c.scan.targets.iter().map(|t| (pose * sp.centre - Point3::from(t.centre)).norm()).fold(f64::INFINITY, f64::min);
            assert!(d < 0.8 * SIGMA, "station {k}: sphere {sp:?} is {d} mm from every target");
            assert!((sp.rms - SIGMA).abs() < 0.3 * SIGMA, "{sp:?}");
        }
    }
    // Target residuals are reported for every target seen twice, and agree to < σ.
    assert!(r.targets.len() >= 6, "{:?}", r.targets);
    assert!(r.targets.iter().all(|t| t.seen_by >= 2 && t.residual < SIGMA), "{:?}", r.targets);
    // Stations 120° apart round a closed channel: only 0 and 2 overlap (21 % of the sample
    // within 3 σ); the other pairs are joined by their targets alone.
    assert!(r.edges.iter().any(|e| e.used && e.icp.as_ref().is_some_and(|i| i.overlap > 0.15)), "{:?}", r.edges);
    assert!(r.edges.iter().all(|e| !e.used || e.residual_mm < 0.5 * SIGMA), "{:?}", r.edges);
}

#[test]
fn without_targets_the_join_fails_and_says_so() {
    let c = case(false);
    let pts: Vec<&[Point3<f64>]> = c.scan.stations.iter().map(|s| s.points.as_slice()).collect();
    let r = join_stations(&pts, None, &params(), &Progress::new()).unwrap();
    let JoinVerdict::Failed { reason } = &r.verdict else { panic!("no targets, yet {:?}", r.verdict) };
    assert!(reason.contains("targets missing") && reason.contains("symmetric"), "{reason}");
    assert!(r.stations.iter().all(|s| s.spheres.is_empty()), "{:?}", r.stations);
    // Without the targets option at all, the same.
    let r = join_stations(&pts, None, &JoinParams::default(), &Progress::new()).unwrap();
    assert!(!r.is_success());
    // Bad input is an error naming the culprit.
    let bad = JoinParams { min_overlap: 0.0, ..params() };
    let e = join_stations(&pts, None, &bad, &Progress::new()).unwrap_err();
    assert!(e.to_string().contains("min_overlap"), "{e}");
    let e = join_stations(&pts, Some(&[Isometry3::identity()]), &params(), &Progress::new()).unwrap_err();
    assert!(e.to_string().contains("1 initial poses for 3 stations"), "{e}");
}


#[test]
fn a_cloud_with_station_poses_starts_from_them() {
    use asbuilt_core::cloud::{PointCloud, Station};
    use asbuilt_core::register::join_cloud;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    let c = case(true);
    // As an E57 reader gives it: every station moved into one frame by a scanner pose that is
    // a little off (0.2° and 0.4 mm, as a survey would be), the pose kept on the station.
    let mut cloud = PointCloud::new(Vec::new());
    cloud.stations.clear();
    let mut given = Vec::new();
    for (k, st) in c.scan.stations.iter().enumerate() {
        let off = Isometry3::from_parts(
            Translation3::new(0.4, -0.2 * k as f64, 0.1),
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(1.0, k as f64, 2.0)), 0.2f64.to_radians()),
        );
        let pose = if k == 0 { st.pose } else { off * st.pose };
        let start = cloud.points.len();
        cloud.points.extend(st.points.iter().map(|p| pose * p));
        cloud.stations.push(Station { name: st.name.clone(), pose, range: start..cloud.points.len() });
        given.push(pose);
    }
    let r = join_cloud(&cloud, &params(), &Progress::new()).unwrap();
    assert_eq!(r.verdict, JoinVerdict::Success);
    assert!(r.stations.iter().all(|s| s.start == Start::Given));
    // The result maps cloud-frame points: station k's scanner points go by `r.poses[k] * given[k]`.
    let est: Vec<Isometry3<f64>> = r.poses.iter().zip(&given).map(|(p, g)| p * g).collect();
    assert!(r.poses[0] == Isometry3::identity());
    for s in 1..3 {
        let d = displacement(&c, &est, s);
        assert!(d <= 0.5 * SIGMA, "station {s}: {d} mm");
    }
    // Without the targets the poses are the start, but station 1 overlaps no other station.
    let r = join_cloud(&cloud, &JoinParams::default(), &Progress::new()).unwrap();
    let JoinVerdict::Failed { reason } = &r.verdict else { panic!("{:?}", r.verdict) };
    assert!(reason.contains("stations [1] neither overlap"), "{reason}");
}
