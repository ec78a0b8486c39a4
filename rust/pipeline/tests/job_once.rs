//! Issue 21: one job reads and exports the design once and builds its closest-point model
//! once for registration, inspection, segmentation, rebuild and the modeling error, and every stage run
//! on the job gives the figures the one-stage calls give (which export at their own
//! deflection: 0.1 mm for register and inspect, 0.05 mm for rebuild).
//!
//! One test in this file: the counters are per process.
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::models_built;
use asbuilt_core::Progress;
use asbuilt_occt::design_exports;
use asbuilt_pipeline::{
    inspect, rebuild_scan, register_scan, AlignRequest, InspectParams, Job, JobOptions, RebuildRequest, SegmentRequest,
};
use asbuilt_synth::{generate, CaseParams};

#[test]
fn one_export_and_one_model_for_the_whole_chain() {
    let mut p = CaseParams::preset("machined").unwrap();
    p.scan.spacing = 1.0;
    let case = generate(&p, 1).unwrap();
    let pts: Vec<_> = case.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect();
    let cloud = PointCloud::new(pts);
    let progress = Progress::new();

    let (exports, models) = (design_exports(), models_built());
    let mut job = Job::new(&case.shape, &JobOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    job.set_scan(cloud.clone(), Vec::new());
    let reg = job.register(&AlignRequest::default(), &progress).unwrap();
    let pose = asbuilt_core::transform::to_row_major(&reg.alignment.pose);
    let ip = InspectParams { pose: Some(pose), ..Default::default() };
    let insp = job.inspect(&ip, &progress).unwrap();
    let seg = job.segment(&SegmentRequest { pose: Some(pose), ..Default::default() }, &progress).unwrap();
    let rq = RebuildRequest { pose: Some(pose), modeling_error: false, ..Default::default() };
    let built = job.rebuild(&rq, &progress).unwrap();
    let me = job.modeling_error(&ip, &progress).unwrap();
    assert!(me.scan_to_model.count > 0);
    assert_eq!(design_exports() - exports, 1, "the job exports its design once");
    assert_eq!(models_built() - models, 1, "the job builds its closest-point model once");
    assert!(built.report.faithful && seg.face.len() == cloud.len());

    // The one-stage calls, each with its own export and model, agree with the job's stages.
    let one = register_scan(&case.shape, &cloud, &AlignRequest::default(), &progress).unwrap();
    assert_eq!(one.alignment.verdict, reg.alignment.verdict);
    let moved = (one.alignment.pose.inverse() * reg.alignment.pose).translation.vector.norm();
    assert!(moved < 1e-6, "register on the job's 0.05 mm export vs its own 0.1 mm: {moved} mm");
    let i1 = inspect(&case.shape, &cloud, &ip, &progress).unwrap();
    assert_eq!(i1.stats.overall.count, insp.stats.overall.count);
    assert!((i1.stats.overall.rms - insp.stats.overall.rms).abs() < 1e-9, "{} vs {}", i1.stats.overall.rms, insp.stats.overall.rms);
    let b1 = rebuild_scan(&case.shape, &cloud, &rq, &progress).unwrap();
    assert_eq!(b1.face, built.face, "same segmentation");
    assert_eq!(b1.report.max_gap, built.report.max_gap);
    assert_eq!(design_exports() - exports, 4, "one export per one-stage call");
}
