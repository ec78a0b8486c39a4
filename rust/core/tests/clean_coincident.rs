//! Coincident points (issue 26 item 4): a pile of identical points, such as a scanner's "no
//! return" written at the origin, costs O(n log n) in the cleaning and its neighbour queries
//! instead of O(n²)–O(n³) (1000 identical points took 3.4 s, 4000 over 120 s, and 3000 at the
//! origin beside a 20k-point sphere 46 s against 0.16 s without them), and gets a verdict.
use std::time::{Duration, Instant};

use asbuilt_core::clean::{clean, radius_spacing, CleanParams, DuplicateParams, Filter, Reason, VoxelParams};
use asbuilt_core::local::{NeighbourParams, Neighbourhoods};
use asbuilt_core::Progress;
use nalgebra::Point3;

/// `n` points spread evenly over a sphere of radius 50 mm (a Fibonacci lattice).
fn sphere(n: usize) -> Vec<Point3<f64>> {
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = i as f64 * 2.399_963_229_728_653;
            Point3::new(50.0 * r * t.cos(), 50.0 * r * t.sin(), 50.0 * z)
        })
        .collect()
}

/// Generous for a debug build on a loaded 2-core machine; the quadratic paths took minutes.
const BUDGET: Duration = Duration::from_secs(10);

#[test]
fn a_pile_at_the_origin_beside_a_sphere_goes_quickly_and_the_sphere_stays() {
    let mut pts = sphere(20_000);
    pts.extend(std::iter::repeat_n(Point3::origin(), 3000));
    let t = Instant::now();
    let sel = clean(&pts, &CleanParams::default(), &Progress::new()).unwrap();
    assert!(t.elapsed() < BUDGET, "{:?}", t.elapsed());
    assert!(sel.reasons[..20_000].iter().all(Option::is_none), "sphere points removed");
    assert!(sel.reasons[20_000..].iter().all(|r| r == &Some(Reason::SmallCluster)), "the pile is one lone point");
}

#[test]
fn many_identical_points_cost_n_log_n() {
    let pts = vec![Point3::new(1.0, 2.0, 3.0); 50_000];
    let t = Instant::now();
    let sel = clean(&pts, &CleanParams::default(), &Progress::new()).unwrap();
    assert!(t.elapsed() < BUDGET, "{:?}", t.elapsed());
    assert_eq!(sel.kept_count(), 0, "one place is no surface");
    assert_eq!(radius_spacing(&pts, &Progress::new()).unwrap(), 0.0);
}

#[test]
fn neighbour_lists_of_a_pile_are_exact_and_quick() {
    // 4000 coincident points among a sphere: every kNN of the pile ties at distance 0, broken by
    // index (the tie sort was an insertion sort over the whole pile per query).
    let mut pts = sphere(2000);
    pts.extend(std::iter::repeat_n(Point3::origin(), 4000));
    let t = Instant::now();
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 20, radius: None }, &Progress::new()).unwrap();
    assert!(t.elapsed() < BUDGET, "{:?}", t.elapsed());
    let i = 2000 + 1234;
    let expect: Vec<u32> = (2000..2021).filter(|&j| j != i as u32).take(20).collect();
    assert_eq!(nb.knn(i), &expect[..]);
}

#[test]
fn duplicates_and_voxel_steps_keep_one_of_a_group_and_the_spacing_ignores_copies() {
    // The sphere twice over: the same spacing as once, the second copy the duplicates.
    let one = sphere(5000);
    let two: Vec<_> = one.iter().chain(&one).copied().collect();
    let p = Progress::new();
    assert_eq!(radius_spacing(&two, &p).unwrap(), radius_spacing(&one, &p).unwrap());
    let default = clean(&two, &CleanParams::default(), &p).unwrap();
    assert_eq!(default.kept_count(), 10_000, "copies are kept unless a step thins them");
    let dedupe = CleanParams { steps: vec![Filter::Duplicates(DuplicateParams::default())], ..Default::default() };
    let s = clean(&two, &dedupe, &p).unwrap();
    assert_eq!(s.kept(), (0..5000).collect::<Vec<_>>());
    assert!(s.reasons[5000..].iter().all(|r| r == &Some(Reason::Duplicate)));
    let voxel = CleanParams { steps: vec![Filter::Voxel(VoxelParams { size: 1e-3, ..Default::default() })], ..Default::default() };
    let s = clean(&two, &voxel, &p).unwrap();
    assert_eq!(s.kept_count(), 5000, "one point per (tiny) voxel");
}
