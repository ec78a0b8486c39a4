//! Segmentation by design faces (issue 7, stage 1) against the generator's truth: the machined
//! part deformed by up to 0.5 mm, noise σ = 0.02 mm, 2 % outliers, spacing 1 mm, in the design
//! frame (registered). Outside a band of 2 spacings around the design edges (measured on the
//! true surface point), >= 99 % of the surface points are assigned to their true face; the
//! outliers are left out; coverage is reported per face.
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::local::SpatialIndex;
use asbuilt_core::segment::{segment, SegmentParams, Unassigned};
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, PointKind};
use nalgebra::Point3;

#[test]
fn machined_part_points_go_to_their_true_faces() {
    let mut p = CaseParams::preset("machined").unwrap();
    p.deformation.amplitude = 0.5;
    p.scan.noise_sigma = 0.02;
    p.scan.stations = 3;
    p.scan.spacing = 1.0;
    p.scan.targets = 0;
    let c = generate(&p, 4).unwrap();
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let st = &c.scan.stations;
    let pts: Vec<Point3<f64>> = st.iter().flat_map(|s| s.truth.measured.iter().copied()).collect();
    let kind: Vec<PointKind> = st.iter().flat_map(|s| s.truth.kind.iter().copied()).collect();
    let face: Vec<i32> = st.iter().flat_map(|s| s.truth.face.iter().copied()).collect();
    let clean: Vec<Point3<f64>> = st.iter().flat_map(|s| s.truth.clean.iter().copied()).collect();
    let t0 = std::time::Instant::now();
    let seg = segment(&model, &pts, None, &SegmentParams::default(), &Progress::new()).unwrap();
    eprintln!(
        "{} points, spacing {:.3} mm, band {:.3} mm, {:.2} s",
        pts.len(),
        seg.spacing,
        seg.edge_band,
        t0.elapsed().as_secs_f64()
    );
    // The band on the truth: the true surface point within 2 spacings of a design edge (edges
    // sampled densely; seams are no edges).
    let design = &c.design;
    let mut seam = vec![false; design.edges.len()];
    for f in &design.faces {
        for u in f.wires.iter().flat_map(|w| &w.edges) {
            seam[u.edge] |= u.seam;
        }
    }
    let mut samples = Vec::new();
    for (e, s) in design.edges.iter().zip(&seam) {
        if let (Some(cv), false) = (&e.curve, *s) {
            let [a, b] = e.range;
            samples.extend((0..=2000).map(|i| cv.point(a + (b - a) * i as f64 / 2000.0)));
        }
    }
    let edges = SpatialIndex::new(&samples).unwrap();
    let band = 2.0 * seg.spacing;
    let (mut inside, mut right, mut outliers, mut outliers_left_out) = (0usize, 0usize, 0usize, 0usize);
    for i in 0..pts.len() {
        if kind[i] == PointKind::Surface {
            let d2 = edges.nearest_n(&clean[i], 1)[0].1;
            if d2 > band * band {
                inside += 1;
                right += (seg.face[i] == face[i]) as usize;
            }
        } else if matches!(kind[i], PointKind::FarOutlier | PointKind::ClusterOutlier) {
            outliers += 1;
            outliers_left_out += (seg.face[i] < 0) as usize;
        }
    }
    let share = right as f64 / inside as f64;
    let mut why = std::collections::BTreeMap::new();
    for i in 0..pts.len() {
        if kind[i] == PointKind::Surface && edges.nearest_n(&clean[i], 1)[0].1 > band * band && seg.face[i] != face[i] {
            *why.entry(format!("{:?} got {} want {}", seg.unassigned[i], seg.face[i], face[i])).or_insert(0) += 1;
        }
    }
    let mut w: Vec<_> = why.into_iter().collect();
    w.sort_by_key(|x| std::cmp::Reverse(x.1));
    eprintln!("misses: {:?}", &w[..w.len().min(12)]);
    eprintln!("outside the band: {right} of {inside} on their true face ({:.3} %); far/cluster outliers left out {outliers_left_out} of {outliers}", 100.0 * share);
    assert!(share >= 0.99, "{share}");
    assert!(outliers_left_out as f64 >= 0.99 * outliers as f64, "{outliers_left_out} of {outliers}");
    // Every point is either assigned or says why not; the band is there.
    let band_points = seg.unassigned.iter().filter(|u| **u == Unassigned::EdgeBand).count();
    assert!(band_points > 0 && seg.face.iter().zip(&seg.unassigned).all(|(f, u)| (*f >= 0) == (*u == Unassigned::No)));
    // Coverage: the faces the stations see are mostly covered, some faces (the bottom) are not.
    for f in &seg.faces {
        eprintln!(
            "Face{}: {} points, covered {:.2}{}",
            f.face + 1,
            f.points,
            f.covered,
            if f.flagged { " (flagged)" } else { "" }
        );
    }
    assert!(seg.faces.iter().any(|f| f.covered > 0.9));
    assert!(seg.faces.iter().all(|f| (0.0..=1.0).contains(&f.covered) && (f.points < 50) == f.flagged));
}
