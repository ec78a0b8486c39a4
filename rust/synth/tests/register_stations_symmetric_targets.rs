//! Station to station on the generator's default target layout (a nearly symmetric ring of 5
//! spheres): the inlet channel from 4 stations, seed 7, σ 0.05 mm. Some target matches are a
//! mirror image (distances agree, rigid-fit residuals of tens of mm) and some an exact but wrong
//! permutation of the ring. Given the true station poses the join keeps them; without poses
//! the join must not report success on a pose hundreds of mm off.
use asbuilt_core::register::{join_stations, JoinParams, JoinVerdict, SphereParams};
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, SynthCase};
use nalgebra::{Isometry3, Point3};

fn case() -> SynthCase {
    let mut p = CaseParams::preset("inlet").unwrap();
    p.deformed_cad.enabled = false;
    p.scan.noise_sigma = 0.05;
    p.scan.stations = 4;
    p.scan.targets = 5;
    generate(&p, 7).unwrap()
}

/// Largest displacement (mm) of station `s`'s points, estimate vs truth, relative to station 0.
fn error(c: &SynthCase, est: &[Isometry3<f64>], truth: &[Isometry3<f64>], s: usize) -> f64 {
    let m = est[0].inverse() * est[s];
    c.scan.stations[s].points.iter().step_by(20).map(|q| (m * q - truth[s] * q).norm()).fold(0.0, f64::max)
}

#[test]
fn symmetric_default_targets_never_join_wrongly() {
    let c = case();
    let pts: Vec<&[Point3<f64>]> = c.scan.stations.iter().map(|s| s.points.as_slice()).collect();
    let t0 = c.scan.stations[0].pose;
    let truth: Vec<Isometry3<f64>> = c.scan.stations.iter().map(|s| t0.inverse() * s.pose).collect();
    let params = JoinParams { targets: Some(SphereParams { radius: c.scan.targets[0].radius, ..Default::default() }), ..Default::default() };

    // The file's own (true) poses: kept, every target edge used a rigid fit within tolerance.
    let r = join_stations(&pts, Some(&truth), &params, &Progress::new()).unwrap();
    assert_eq!(r.verdict, JoinVerdict::Success, "{:?}", r.edges);
    for s in 1..4 {
        let e = error(&c, &r.poses, &truth, s);
        assert!(e < 0.25, "station {s}: {e} mm off its true pose");
    }
    for e in r.edges.iter().filter(|e| e.used) {
        assert!(e.target_residuals.iter().all(|&x| x <= params.target_tolerance), "{e:?}");
        if let Some(icp) = &e.icp {
            assert!(icp.overlap >= params.min_overlap || e.note.is_some(), "{e:?}");
        }
    }

    // No poses: a success must be right; otherwise it fails and says why.
    let r = join_stations(&pts, None, &params, &Progress::new()).unwrap();
    match &r.verdict {
        JoinVerdict::Success => {
            for s in 1..4 {
                let e = error(&c, &r.poses, &truth, s);
                assert!(e < 0.25, "success, yet station {s} is {e} mm off its true pose");
            }
        }
        JoinVerdict::Failed { reason } => assert!(reason.contains("ambiguous") || reason.contains("symmetric"), "{reason}"),
    }
    assert!(r.edges.iter().all(|e| e.target_residuals.iter().all(|&x| x <= params.target_tolerance)), "{:?}", r.edges);
}
