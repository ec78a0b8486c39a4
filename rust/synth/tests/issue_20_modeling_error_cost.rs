//! Issue 20 item 2: the modeling error, on by default, took 52 of a 61 s rebuild of the
//! validation nozzle (OCCT's BRepMesh on the fitted B-spline faces at 0.05 mm) and 2.0-2.3 GB.
//! Now the model's exact faces are sampled by area at the scan's spacing and each point starts
//! from its foot on the design; what holds:
//!
//! - time: the modeling error takes <= 20 % of a default rebuild (`rebuild_scan`) of a generated
//!   nozzle (223k points) and machined part (307k), both measured in the same run so that
//!   machine load cancels (a second run when the first is above the bound);
//! - memory: no more model samples than scan points, and working buffers (`bytes`) <= 1.5x the
//!   raw points (24 bytes each);
//! - meaning: scan → model equals the deviation engine's on the model tessellated by OCCT (the
//!   previous method) to f32 rounding, point by point in count, RMS and max; model → scan agrees
//!   with an independent area sampler (random points on that tessellation's triangles mapped onto
//!   the exact faces, at the same density) within 0.1 σ in RMS and 0.01 in coverage (the
//!   previous method's samples, the tessellation's nodes, are printed: on planes they are the
//!   boundaries only);
//! - the model kept for the report (the design's tessellation carried onto the model's faces)
//!   gives the same deviations as the model tessellated by OCCT.
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::{deviation, DeviationParams};
use asbuilt_core::local::SpatialIndex;
use asbuilt_core::Progress;
use asbuilt_occt::{export_design, ExportOptions};
use asbuilt_pipeline::{rebuild_scan, RebuildRequest};
use asbuilt_synth::{generate, CaseParams};
use nalgebra::Point3;

/// A registered scan of the preset `name` (three stations, σ 0.02 mm, the default
/// deformation) at `spacing`.
fn scan(name: &str, spacing: f64, seed: u64) -> (asbuilt_synth::SynthCase, Vec<Point3<f64>>) {
    let mut c = CaseParams::preset(name).unwrap();
    c.scan.spacing = spacing;
    c.scan.noise_sigma = 0.02;
    c.scan.stations = 3;
    c.scan.targets = 0;
    c.deformed_cad.enabled = false;
    let case = generate(&c, seed).unwrap();
    let pts = case.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect();
    (case, pts)
}

/// Summary of unsigned distances: (count, rms, max).
fn summary(d: &[f64]) -> (usize, f64, f64) {
    let n = d.len().max(1) as f64;
    (d.len(), (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(), d.iter().copied().fold(0.0, f64::max))
}

#[test]
fn modeling_error_takes_a_fifth_of_a_default_rebuild_at_most() {
    for (name, spacing) in [("nozzle", 0.6), ("machined", 0.35)] {
        let (case, pts) = scan(name, spacing, 11);
        let cloud = PointCloud::new(pts.clone());
        // The share within one run; a second run only when the first is above the bound (load
        // from other processes changing between the stages of one run).
        let mut shares = Vec::new();
        for _ in 0..2 {
            let t = std::time::Instant::now();
            let built = rebuild_scan(&case.shape, &cloud, &RebuildRequest::default(), &Progress::new()).unwrap();
            let wall = t.elapsed().as_secs_f64();
            let r = &built.report;
            let m = r.modeling_error.as_ref().expect("the modeling error is on by default");
            let me = r.seconds["modeling error"];
            shares.push(me / wall);
            eprintln!(
                "{name}: {} points, rebuild {wall:.2} s, modeling error {me:.2} s ({:.1} %) {:?}; {} samples at {:.3} mm, {} bytes ({:.2}x raw)",
                pts.len(),
                100.0 * me / wall,
                m.seconds,
                m.samples,
                m.sample_spacing,
                m.bytes,
                m.bytes as f64 / (24.0 * pts.len() as f64)
            );
            assert!(r.faithful, "{name}: not faithful");
            assert!(m.samples <= pts.len(), "{name}: {} samples for {} points", m.samples, pts.len());
            assert!(
                m.samples as f64 >= 0.5 * pts.len() as f64 || m.sample_spacing <= r.spacing * 1.0001,
                "{name}: sparser than needed"
            );
            assert!(
                m.bytes as f64 <= 1.5 * 24.0 * pts.len() as f64,
                "{name}: {} bytes for {} points",
                m.bytes,
                pts.len()
            );
            assert!(m.coverage > 0.3 && m.scan_to_model.count as f64 > 0.9 * pts.len() as f64, "{name}: {m:?}");
            if me / wall <= 0.2 {
                break;
            }
        }
        let best = shares.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(best <= 0.2, "{name}: the modeling error took {:.0} % of a default rebuild", 100.0 * best);
    }
}

#[test]
fn modeling_error_agrees_with_the_tessellated_model() {
    for (name, spacing) in [("nozzle", 1.0), ("machined", 0.6)] {
        agrees_with_the_tessellated_model(name, spacing, 12);
    }
}

/// One case of [`modeling_error_agrees_with_the_tessellated_model`].
fn agrees_with_the_tessellated_model(name: &str, spacing: f64, seed: u64) {
    let (case, pts) = scan(name, spacing, seed);
    let sigma = 0.02;
    let cloud = PointCloud::new(pts.clone());
    let built = rebuild_scan(&case.shape, &cloud, &RebuildRequest::default(), &Progress::new()).unwrap();
    let m = built.report.modeling_error.clone().unwrap();
    let band = m.scan_to_model.max.max(1e-3);
    let max_distance = {
        // The search distance the rebuild used: the segmentation's band.
        let b = &built.report.band;
        b.max_distance()
    };
    assert!(band <= max_distance * (1.0 + 1e-6));
    // The previous method: the built shape tessellated by OCCT at 0.05 mm, the engine for scan →
    // model, the tessellation's nodes → nearest point for model → scan.
    let tess = export_design(&built.shape, &ExportOptions { mesh_deflection: 0.05, ..Default::default() }).unwrap();
    let dp = DeviationParams { max_distance, ..Default::default() };
    let dev = deviation(&tess, &pts, &dp, &Progress::new()).unwrap();
    let s2m: Vec<f64> = dev.distance.iter().filter(|d| d.is_finite()).map(|d| d.abs()).collect();
    let (n, rms, max) = summary(&s2m);
    eprintln!("{name}: scan to model: engine {n} rms {rms:.6} max {max:.6}; from feet {:?}", m.scan_to_model);
    assert_eq!(m.scan_to_model.count, n);
    assert!((m.scan_to_model.rms - rms).abs() < 1e-6 && (m.scan_to_model.max - max).abs() < 1e-5);
    let index = SpatialIndex::new(&pts).unwrap();
    let near = |q: &Point3<f64>| index.nearest_within(q, max_distance).map(|(_, d2)| d2.sqrt());
    // An independent sampler at the same density: random points by area on the OCCT
    // tessellation's triangles, mapped onto the exact faces (DesignFace::sample_by_area).
    let density = 1.0 / (m.sample_spacing * m.sample_spacing);
    let oracle: Vec<Point3<f64>> =
        tess.faces.iter().flat_map(|f| f.sample_by_area(density, 5)).map(|(q, _)| q).collect();
    let o2s: Vec<f64> = oracle.iter().filter_map(near).collect();
    let (k, rms, max) = summary(&o2s);
    let coverage = k as f64 / oracle.len() as f64;
    // The previous method's samples: the tessellation's nodes (on planes, the boundaries only).
    let nodes: Vec<&Point3<f64>> =
        tess.faces.iter().filter_map(|f| f.mesh.as_ref()).flat_map(|m| &m.vertices).collect();
    let n2s: Vec<f64> = nodes.iter().filter_map(|q| near(q)).collect();
    let (kn, rms_nodes, max_nodes) = summary(&n2s);
    eprintln!(
        "{name}: model to scan: {} samples, coverage {:.4} {:?}; area oracle {} samples, coverage {coverage:.4} rms {rms:.5} max {max:.5}; nodes {}, coverage {:.4} rms {rms_nodes:.5} max {max_nodes:.5}",
        m.samples,
        m.coverage,
        m.model_to_scan,
        oracle.len(),
        nodes.len(),
        kn as f64 / nodes.len() as f64,
    );
    assert!(
        (m.samples as f64 - oracle.len() as f64).abs() < 0.03 * oracle.len() as f64,
        "{} samples, oracle {}",
        m.samples,
        oracle.len()
    );
    assert!((m.model_to_scan.rms - rms).abs() < 0.1 * sigma, "rms {} vs {rms}", m.model_to_scan.rms);
    assert!((m.coverage - coverage).abs() < 0.01, "coverage {} vs {coverage}", m.coverage);
    assert!(m.model_to_scan.max <= max_distance * (1.0 + 1e-6));

    // The model for the report (the design's tessellation carried onto the shape's faces):
    // the same deviations as the OCCT tessellation gives.
    let kept = built.inspection_model().unwrap().expect("the design's tessellation carried onto every face");
    let again = deviation(&kept, &pts, &dp, &Progress::new()).unwrap();
    let mut worst = 0.0f64;
    for i in 0..pts.len() {
        assert_eq!(dev.has_data(i), again.has_data(i), "point {i}");
        if dev.has_data(i) {
            worst = worst.max((dev.distance[i] - again.distance[i]).abs());
        }
    }
    assert!(worst < 1e-7, "deviation against the kept model differs by {worst}");
}

/// The modeling error measures the data the bridge built the shape from (`Rebuild::design`)
/// when it built every face in order: the built shape's export has the same faces, surface for
/// surface, orientation and loop for loop (pcurves through the same points), in the same order.
#[test]
fn the_model_measured_is_the_built_shape() {
    use asbuilt_core::deviation::{DeviationModel, EngineParams};
    use asbuilt_core::rebuild::rebuild;
    use asbuilt_occt::{build_shape, BuildParams};
    for (name, spacing) in [("nozzle", 2.0), ("machined", 1.0)] {
        let (case, pts) = scan(name, spacing, 14);
        let request = RebuildRequest::default();
        let design = export_design(
            &case.shape,
            &ExportOptions { mesh_deflection: request.mesh_deflection, ..Default::default() },
        )
        .unwrap();
        let engine = DeviationModel::new(&design, &EngineParams::default()).unwrap();
        let r = rebuild(&engine, &pts, None, &request.rebuild, &Progress::new()).unwrap();
        let (shape, report) =
            build_shape(&r.design, &BuildParams { sew_tolerance: request.sew_tolerance, share_edges: true }).unwrap();
        assert!(report.face_map.iter().enumerate().all(|(k, j)| *j == Some(k as u32)), "{name}: {:?}", report.face_map);
        let given = &r.design;
        let exported = export_design(&shape, &ExportOptions { mesh_deflection: 0.0, ..Default::default() }).unwrap();
        assert_eq!(given.faces.len(), exported.faces.len(), "{name}");
        for (a, b) in given.faces.iter().zip(&exported.faces) {
            let face = format!("{name} Face{}", a.id + 1);
            assert_eq!(a.reversed, b.reversed, "{face}");
            let [u0, u1, v0, v1] = a.uv_bounds;
            for k in 0..=20 {
                let (u, v) = (u0 + (u1 - u0) * k as f64 / 20.0, v0 + (v1 - v0) * ((k * 7) % 21) as f64 / 20.0);
                assert!((a.surface.point(u, v) - b.surface.point(u, v)).norm() < 1e-9, "{face} at ({u}, {v})");
            }
            // Loop by loop, the same pcurve points (edge ids aside).
            let loops = |f: &asbuilt_core::design::DesignFace| -> Vec<Vec<[i64; 2]>> {
                f.wires
                    .iter()
                    .map(|w| {
                        let mut q: Vec<[i64; 2]> = w
                            .edges
                            .iter()
                            .flat_map(|e| {
                                let [t0, t1] = e.pcurve.domain();
                                (0..=4).map(move |k| e.pcurve.point(t0 + (t1 - t0) * k as f64 / 4.0))
                            })
                            .map(|p| [(p.x * 1e6).round() as i64, (p.y * 1e6).round() as i64])
                            .collect();
                        q.sort_unstable();
                        q
                    })
                    .collect()
            };
            assert_eq!(loops(a), loops(b), "{face}");
        }
        assert_eq!(given.edges.len(), exported.edges.len(), "{name}");
        eprintln!(
            "{name}: {} faces, {} edges: the data measured is the built shape's",
            given.faces.len(),
            given.edges.len()
        );
    }
}

/// The same figures on one thread as on two, bit for bit (times aside).
#[test]
fn modeling_error_is_the_same_on_one_and_two_threads() {
    use asbuilt_core::deviation::{modeling_error_from_feet, DeviationModel, EngineParams, ModelingParams};
    use asbuilt_core::rebuild::rebuild;
    let (case, pts) = scan("machined", 0.8, 15);
    let request = RebuildRequest::default();
    let design =
        export_design(&case.shape, &ExportOptions { mesh_deflection: request.mesh_deflection, ..Default::default() })
            .unwrap();
    let engine = DeviationModel::new(&design, &EngineParams::default()).unwrap();
    let r = rebuild(&engine, &pts, None, &request.rebuild, &Progress::new()).unwrap();
    let mut face_of = vec![None; design.faces.len()];
    for (k, f) in r.faces.iter().enumerate() {
        face_of[f.face] = Some(k);
    }
    let mp = ModelingParams { max_distance: r.segmentation.band.max_distance(), sample_spacing: r.spacing };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let mut m = pool
            .install(|| {
                modeling_error_from_feet(
                    &r.design,
                    &engine,
                    &face_of,
                    &r.segmentation.feet,
                    &pts,
                    &mp,
                    &Progress::new(),
                )
            })
            .unwrap();
        m.seconds.clear();
        m
    };
    let (one, two) = (run(1), run(2));
    assert!(one.samples > 1000 && one.scan_to_model.count > 1000);
    // Debug prints every float exactly, and a face without matches (NaN figures) as itself.
    assert_eq!(format!("{one:?}"), format!("{two:?}"));
}
