//! Reverse modeling (issue 7) against the generator's truth: the machined part deformed by up to
//! 0.5 mm, noise σ = 0.02 mm, 2 % outliers, three stations, registered.
//!
//! - Fit, on six generated parts (seeds 1-6: six deformations and scans of about 308k points,
//!   spacing 0.118 mm): per face, over the true surface points of the face (edge bands
//!   included), the distance from the true deformed surface to the rebuilt face: RMS <= 0.2 σ on
//!   every face with >= 300 points (the figure at the density it asks, >= ~25 points
//!   per control value: the 5 mm countersinks have 36-39 on 24 control values, the one seen
//!   least 15-21), max <= 2 σ on the faces covered >= 90 %.
//!   At half that density (151k points, the smallest cones with 360-600 points) 5 of 192 faces
//!   (seeds 1-12) are at 0.205-0.235 σ, the least-squares floor σ √(24 / n) of their 24 control
//!   values.
//! - Topology: the as-built shape from `build_shape` (shared edges, sewn) is valid, one closed
//!   solid with the design's face and edge counts; edge gaps <= 0.1 σ; normals across tangent
//!   edges within 0.2°.
use asbuilt_core::deviation::project::project_surface;
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::rebuild::{rebuild, FaceOverride, RebuildParams};
use asbuilt_core::nurbs::BSplineSurface;
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, PointKind, SynthCase};
use nalgebra::Point3;

/// The machined part deformed 0.5 mm, scanned from three stations at `spacing` with noise
/// `sigma`; and the measured points of all stations.
fn case(sigma: f64, spacing: f64, seed: u64) -> (SynthCase, Vec<Point3<f64>>) {
    let mut p = CaseParams::preset("machined").unwrap();
    p.deformation.amplitude = 0.5;
    p.scan.noise_sigma = sigma;
    p.scan.stations = 3;
    p.scan.spacing = spacing;
    p.scan.targets = 0;
    let c = generate(&p, seed).unwrap();
    let pts = c.scan.stations.iter().flat_map(|s| s.truth.measured.iter().copied()).collect();
    (c, pts)
}

/// Per true surface point of design face `face`: its distance to `surface` (the rebuilt face)
/// and its true parameters.
fn truth_distances(c: &SynthCase, face: usize, surface: &BSplineSurface) -> Vec<(f64, [f64; 2])> {
    let mut out = Vec::new();
    for t in c.scan.stations.iter().map(|s| &s.truth) {
        for i in 0..t.len() {
            if t.kind[i] == PointKind::Surface && t.face[i] == face as i32 {
                out.push((project_surface(surface, &t.clean[i], t.uv[i], 1e-12).dist2.sqrt(), t.uv[i]));
            }
        }
    }
    out
}

#[test]
fn machined_part_rebuilt_within_a_fifth_of_sigma() {
    for seed in 1..=6 {
        rebuilt_within_a_fifth_of_sigma(0.02, seed);
    }
}

/// One seed's checks.
fn rebuilt_within_a_fifth_of_sigma(sigma: f64, seed: u64) {
    eprintln!("seed {seed}");
    // The scanner's nominal spacing: 0.118 mm measured on the part, three stations together.
    let (c, pts) = case(sigma, 0.35, seed);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let t0 = std::time::Instant::now();
    let r = rebuild(&model, &pts, None, &RebuildParams::default(), &Progress::new()).unwrap();
    eprintln!(
        "{} points, spacing {:.3} mm, mesh {:.3} mm, radius {:.3} mm, {:.2} s {:?}",
        pts.len(),
        r.spacing,
        r.mesh,
        r.radius,
        t0.elapsed().as_secs_f64(),
        r.seconds
    );
    // Fit against the truth, per face.
    let mut worst_rms = 0.0f64;
    let mut worst_small = 0.0f64;
    let mut covered_faces = 0;
    let mut worst_max = 0.0f64;
    for f in &r.faces {
        let truth = truth_distances(&c, f.face, &r.design.faces[f.face].surface);
        let worst = truth.iter().copied().fold((0.0, [0.0; 2]), |w, x| if x.0 > w.0 { x } else { w });
        let d: Vec<f64> = truth.iter().map(|x| x.0).collect();
        if worst.0 > 2.0 * sigma {
            eprintln!("  worst at uv {:?}: {:.4}", worst.1, worst.0);
        }
        let rms = if d.is_empty() { 0.0 } else { (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt() };
        let max = d.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "Face{:>2}: {:>6} pts, cov {:.2}, spans {:?}, {:>5.0} pts/ctrl, resid {:.4}/{:.4}, poles {:?}, surf err {:.1e}, truth rms {:.4} max {:.4} ({} samples){}",
            f.face + 1,
            f.points,
            f.covered,
            f.spans,
            f.points_per_control,
            f.residual_rms,
            f.residual_max,
            f.poles,
            f.surface_error,
            rms,
            max,
            d.len(),
            f.flag.as_deref().map(|x| format!(" [{x}]")).unwrap_or_default()
        );
        if f.covered >= 0.9 {
            worst_rms = worst_rms.max(rms);
            worst_max = worst_max.max(max);
            covered_faces += 1;
        }
        if f.points >= 300 {
            worst_small = worst_small.max(rms);
        }
    }
    let mut gap = 0.0f64;
    let mut jump = 0.0f64;
    for e in &r.edges {
        let de = &c.design.edges[e.edge];
        if e.gap > 0.1 * sigma || e.normal_jump_deg.is_some_and(|j| j > 0.2) {
            eprintln!("Edge{}: {:?} faces {:?} gap {:.4} jump {:?}", e.edge + 1, e.continuity, de.faces.iter().map(|f| f + 1).collect::<Vec<_>>(), e.gap, e.normal_jump_deg);
        }
        gap = gap.max(e.gap);
        if let Some(j) = e.normal_jump_deg {
            jump = jump.max(j);
        }
    }
    eprintln!(
        "{covered_faces} faces covered >= 90 %: worst rms {worst_rms:.4} max {worst_max:.4}; every face with >= 300 points: worst rms {worst_small:.4}; edge gap {gap:.2e} mm; tangent jump {jump:.3} deg"
    );
    let (shape, build) =
        asbuilt_occt::build_shape(&r.design, &asbuilt_occt::BuildParams { sew_tolerance: 1e-3, share_edges: true }).unwrap();
    let info = shape.info().unwrap();
    let check = shape.check().unwrap();
    eprintln!("build failures {:?}; {:?}; check {:?}", build.failures, info, check);
    assert!(covered_faces >= 3, "{covered_faces}");
    assert!(worst_rms <= 0.2 * sigma && worst_small <= 0.2 * sigma, "rms {worst_rms} {worst_small}");
    assert!(worst_max <= 2.0 * sigma, "max {worst_max}");
    assert!(gap <= 0.1 * sigma, "gap {gap}");
    assert!(jump <= 0.2, "jump {jump}");
    assert!(check.valid, "{check:?}");
    let design_info = c.shape.info().unwrap();
    assert_eq!((info.faces, info.edges, info.solids), (design_info.faces, design_info.edges, design_info.solids));
}

/// `RebuildParams::faces`: the top face and one neighbour alone, the top face a surface of
/// degrees (5, 4), the neighbour (`overrides`) bicubic on a grid of 1.2 mm.
/// The scan is still segmented by every face; the model has the two faces, named by their design ids, on the edges they use
/// (the shared one keeps its continuity, the others become boundaries), and the top face fits
/// as well as in the whole part. An id out of range is an error naming the face; so is an
/// override of a face not in the design or not rebuilt, or of one face twice.
#[test]
fn selected_faces_rebuilt_alone() {
    let sigma = 0.02;
    let (c, pts) = case(sigma, 1.0, 4);
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    // The top face (the design's Face1) and the face across its first shared edge.
    let shared = c.design.edges.iter().find(|e| e.faces.len() == 2 && e.faces.contains(&0) && !e.faces.contains(&1)).unwrap();
    let other = shared.faces.iter().copied().find(|&f| f != 0).unwrap();
    let over = FaceOverride { face: other, mesh: Some(1.2), mesh_spacings: None, degree: Some([3, 3]) };
    let params = RebuildParams { faces: vec![other, 0, other], degree: [5, 4], overrides: vec![over.clone()], ..Default::default() };
    let r = rebuild(&model, &pts, None, &params, &Progress::new()).unwrap();
    assert_eq!(r.design.faces.len(), 2);
    assert_eq!(r.faces.iter().map(|f| f.face).collect::<Vec<_>>(), vec![0, other]);
    let used: std::collections::BTreeSet<usize> =
        [0, other].iter().flat_map(|&f| c.design.faces[f].wires.iter().flat_map(|w| w.edges.iter().map(|u| u.edge))).collect();
    assert_eq!(r.edges.iter().map(|e| e.edge).collect::<std::collections::BTreeSet<_>>(), used);
    for (e, fit) in r.design.edges.iter().zip(&r.edges) {
        let whole = &c.design.edges[fit.edge];
        if fit.edge == shared.id {
            assert_eq!((e.faces.len(), e.continuity), (2, whole.continuity));
        } else if e.faces.len() == 1 && whole.faces.len() == 2 {
            assert_eq!(e.continuity, asbuilt_core::design::EdgeContinuity::Boundary);
        }
    }
    assert_eq!(r.design.solid_count, 0);
    let degrees: Vec<_> = r.design.faces.iter().map(|f| (f.surface.degree_u, f.surface.degree_v)).collect();
    assert_eq!(degrees, vec![(5, 4), (3, 3)]);
    assert_eq!((r.faces[0].degree, r.faces[1].degree), ([5, 4], [3, 3]));
    assert_eq!((r.faces[0].mesh, r.faces[1].mesh), (r.mesh, 1.2));
    assert!((r.mesh - 1.2).abs() > 0.3, "the run's mesh {}", r.mesh);
    // The top face against the truth, as in the whole part.
    let truth = truth_distances(&c, 0, &r.design.faces[0].surface);
    let n = truth.len();
    let rms = (truth.iter().map(|x| x.0 * x.0).sum::<f64>() / n as f64).sqrt();
    eprintln!("top face alone: {n} true points, rms {rms:.4} mm; {:?}", r.faces[0]);
    assert!(rms <= 0.2 * sigma, "rms {rms}");
    let (shape, build) =
        asbuilt_occt::build_shape(&r.design, &asbuilt_occt::BuildParams { sew_tolerance: 1e-3, share_edges: true }).unwrap();
    let (info, check) = (shape.info().unwrap(), shape.check().unwrap());
    assert!(build.failures.is_empty() && check.valid, "{:?} {check:?}", build.failures);
    assert_eq!((info.faces, info.solids), (2, 0));

    let bad = RebuildParams { faces: vec![0, 999], ..Default::default() };
    let e = rebuild(&model, &pts, None, &bad, &Progress::new()).unwrap_err().to_string();
    assert!(e.contains("Face1000"), "{e}");
    let unknown = FaceOverride { face: 999, ..over.clone() };
    for (overrides, faces, says) in [
        (vec![unknown], vec![], "face 999 is not in the design"),
        (vec![over.clone()], vec![0], "is not among the faces rebuilt"),
        (vec![over.clone(), over.clone()], vec![], "given twice"),
        (vec![FaceOverride { mesh: Some(-1.0), ..over.clone() }], vec![], "mesh = -1"),
        (vec![FaceOverride { degree: Some([3, 12]), ..over.clone() }], vec![], "degree = 12"),
    ] {
        let bad = RebuildParams { faces, overrides, ..Default::default() };
        let e = rebuild(&model, &pts, None, &bad, &Progress::new()).unwrap_err().to_string();
        assert!(e.contains("overrides") && e.contains(says), "{e}");
    }
}
