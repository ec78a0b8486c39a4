//! The distance band measured from the data (issue 20 item 1): on a part deformed past the old
//! fixed bands, the band holds the whole true surface and is no wider than the noise needs, and
//! an inspection that takes its "no data" distance from it measures every surface point where a
//! fixed 1 mm loses the bulges. (The band is a range of distances: near-surface outliers within
//! it are the segmentation's and the cleaning's to remove, not the band's.)
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::segment::{measure_band, SegmentParams};
use asbuilt_core::Progress;
use asbuilt_pipeline::{inspect, InspectParams};
use asbuilt_synth::{generate, CaseParams, PointKind};

const SIGMA: f64 = 0.02;

#[test]
fn the_band_holds_a_deformed_surface_and_not_its_outliers() {
    let mut p = CaseParams::preset("machined").unwrap();
    p.deformation.amplitude = 2.5; // 125 sigma
    p.scan.noise_sigma = SIGMA;
    p.scan.stations = 2;
    p.scan.spacing = 0.5;
    p.scan.targets = 0;
    let c = generate(&p, 31).unwrap();
    let t: Vec<_> = c.scan.stations.iter().map(|s| &s.truth).collect();
    let pts: Vec<_> = t.iter().flat_map(|t| t.measured.iter().copied()).collect();
    let kind: Vec<PointKind> = t.iter().flat_map(|t| t.kind.iter().copied()).collect();
    // Signed distance of each measured point along its normal: the truth's plus its noise.
    let dist: Vec<f64> =
        t.iter().flat_map(|t| t.distance.iter().zip(&t.noise).map(|(d, n)| d + n)).collect();
    let model = DeviationModel::new(&c.design, &EngineParams::default()).unwrap();
    let b = measure_band(&model, &pts, None, &SegmentParams::default(), &Progress::new()).unwrap();
    // The true surface's signed distances (deformation plus noise).
    let surface: Vec<f64> = (0..pts.len()).filter(|&i| kind[i] == PointKind::Surface).map(|i| dist[i]).collect();
    let (lo, hi) = surface.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &d| (a.0.min(d), a.1.max(d)));
    eprintln!("band {:+.3}..{:+.3} mm, noise {:.4}; surface {lo:+.3}..{hi:+.3}; {:?}", b.lo, b.hi, b.noise, b.left_out.first());
    assert!(b.from_data && (b.noise - SIGMA).abs() < 0.25 * SIGMA, "noise {}", b.noise);
    // Every surface point but the noise's farthest few (1 in 10^4) inside; no wider than 10 sigma past.
    let outside = surface.iter().filter(|&&d| !b.contains(d)).count();
    assert!(outside * 10_000 <= surface.len(), "{outside} of {} surface points outside", surface.len());
    assert!(b.lo >= lo - 10.0 * SIGMA && b.hi <= hi + 10.0 * SIGMA, "band {:?} vs {lo}..{hi}", (b.lo, b.hi));
    // The inspection: a fixed 1 mm loses the bulges, the measured band none.
    let cloud = asbuilt_core::cloud::PointCloud::new(pts.clone());
    let share = |from_data: bool| {
        let mut ip = InspectParams { max_distance_from_data: from_data, ..Default::default() };
        ip.deviation.max_distance = 1.0;
        let r = inspect(&c.shape, &cloud, &ip, &Progress::new()).unwrap();
        let measured = (0..pts.len()).filter(|&i| kind[i] == PointKind::Surface && r.deviations.distance[i].is_finite()).count();
        (measured as f64 / surface.len() as f64, r.band.is_some())
    };
    let (fixed, _) = share(false);
    let (auto, reported) = share(true);
    eprintln!("surface measured: fixed 1 mm {:.2} %, from the data {:.3} %", 100.0 * fixed, 100.0 * auto);
    assert!(fixed < 0.9, "the case should bulge past 1 mm: {fixed}");
    assert!(auto >= 0.9999 && reported, "{auto}");
}
