//! Contracts of each filter: truth on small constructed clouds, every parameter error named,
//! empty / one point / duplicate / collinear / NaN input give an Err or a defined result.
#[path = "local_synth.rs"]
mod synth;

use asbuilt_core::clean::*;
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::local::{NeighbourParams, Neighbourhoods};
use asbuilt_core::{Error, Progress};
use nalgebra::{Point3, Vector3};
use synth::{Rng, Scan};

fn named<T: std::fmt::Debug>(r: Result<T, Error>, name: &str) {
    match r {
        Err(Error::InvalidParam { name: n, .. }) if n == name => {}
        other => panic!("expected InvalidParam `{name}`, got {other:?}"),
    }
}

fn inputs() -> Vec<(&'static str, Vec<Point3<f64>>)> {
    vec![
        ("empty", vec![]),
        ("one", vec![Point3::new(1.0, 2.0, 3.0)]),
        ("duplicates", vec![Point3::new(1.0, 1.0, 1.0); 40]),
        ("collinear", (0..40).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect()),
        ("nan", vec![Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, f64::INFINITY, 1.0)]),
    ]
}

#[test]
fn degenerate_inputs_never_panic() {
    let p = Progress::new();
    for (name, pts) in inputs() {
        let n = pts.len();
        let sel = clean(&pts, &CleanParams::default(), &p).unwrap();
        assert_eq!(sel.len(), n, "{name}");
        let all = CleanParams {
            steps: vec![
                Filter::Duplicates(DuplicateParams::default()),
                Filter::Statistical(StatisticalParams::default()),
                Filter::Radius(RadiusParams::default()),
                Filter::Clusters(ClusterParams::default()),
                Filter::SurfaceResidual(ResidualParams::default()),
                Filter::Voxel(VoxelParams::default()),
                Filter::Crop(CropParams { region: Region::Sphere { center: [0.0; 3], radius: 100.0 }, invert: false }),
            ],
            ..Default::default()
        };
        let sel = clean(&pts, &all, &p).unwrap();
        assert_eq!(sel.len(), n, "{name}");
        if name == "nan" {
            assert_eq!(sel.removed_for(Reason::NonFinite), 2);
        }
        if name == "duplicates" {
            // One survivor of the duplicates, then too small a cluster on its own.
            assert_eq!(sel.removed_for(Reason::Duplicate), 39);
        }
        let dup = remove_duplicates(&pts, &DuplicateParams::default(), &p).unwrap();
        assert_eq!(dup.len(), n);
        let vox = downsample_voxel(&pts, &VoxelParams::default(), &p).unwrap();
        assert_eq!(vox.voxel_of.len(), n);
        let cr = crop(&pts, &CropParams { region: Region::Box { min: [-1.0; 3], max: [5.0; 3] }, invert: false }, &p).unwrap();
        assert_eq!(cr.len(), n);
        if name != "nan" {
            let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 20, radius: Some(1.5) }, &p).unwrap();
            assert_eq!(remove_statistical_outliers(&pts, &nb, &StatisticalParams::default(), &p).unwrap().len(), n);
            assert_eq!(remove_radius_outliers(&pts, &nb, &RadiusParams::default()).unwrap().len(), n);
            assert_eq!(remove_small_clusters(&pts, &nb, &ClusterParams::default()).unwrap().len(), n);
            assert_eq!(remove_surface_outliers(&pts, &nb, &ResidualParams::default(), &p).unwrap().len(), n);
        }
    }
}

#[test]
fn invalid_params_are_named() {
    let p = Progress::new();
    let pts: Vec<_> = (0..30).map(|i| Point3::new((i % 6) as f64, (i / 6) as f64, 0.0)).collect();
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 10, radius: None }, &p).unwrap();
    named(remove_statistical_outliers(&pts, &nb, &StatisticalParams { k: 0, ..Default::default() }, &p), "k");
    named(remove_statistical_outliers(&pts, &nb, &StatisticalParams { k: 20, ..Default::default() }, &p), "k");
    named(remove_statistical_outliers(&pts, &nb, &StatisticalParams { std_ratio: -1.0, ..Default::default() }, &p), "std_ratio");
    named(remove_radius_outliers(&pts, &nb, &RadiusParams::default()), "radius");
    named(remove_small_clusters(&pts, &nb, &ClusterParams::default()), "radius");
    named(remove_small_clusters(&pts, &nb, &ClusterParams { min_fraction: 2.0, ..Default::default() }), "min_fraction");
    named(remove_surface_outliers(&pts, &nb, &ResidualParams { k: 2, ..Default::default() }, &p), "k");
    named(remove_surface_outliers(&pts, &nb, &ResidualParams { ratio: 0.0, ..Default::default() }, &p), "ratio");
    named(remove_surface_outliers(&pts, &nb, &ResidualParams { scale_floor: f64::NAN, ..Default::default() }, &p), "scale_floor");
    named(remove_surface_outliers(&pts, &nb, &ResidualParams { min_scale: -1.0, ..Default::default() }, &p), "min_scale");
    named(remove_duplicates(&pts, &DuplicateParams { tolerance: -1.0 }, &p), "tolerance");
    named(downsample_voxel(&pts, &VoxelParams { size: 0.0, ..Default::default() }, &p), "size");
    named(downsample_voxel(&[Point3::origin(), Point3::new(1e9, 0.0, 0.0)], &VoxelParams { size: 1e-6, ..Default::default() }, &p), "size");
    let c = |region| CropParams { region, invert: false };
    named(crop(&pts, &c(Region::Box { min: [1.0; 3], max: [0.0; 3] }), &p), "region.min");
    named(crop(&pts, &c(Region::Sphere { center: [f64::NAN; 3], radius: 1.0 }), &p), "region.center");
    named(crop(&pts, &c(Region::Sphere { center: [0.0; 3], radius: 0.0 }), &p), "region.radius");
    named(crop(&pts, &c(Region::Prism { polygon: vec![[0.0, 0.0]], z_min: 0.0, z_max: 1.0 }), &p), "region.polygon");
    named(crop(&pts, &c(Region::Prism { polygon: vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], z_min: 1.0, z_max: 0.0 }), &p), "region.z_min");
    named(clean(&pts, &CleanParams { radius: Some(0.0), ..Default::default() }, &p), "radius");
    named(clean(&pts, &CleanParams { radius_factor: f64::INFINITY, ..Default::default() }, &p), "radius_factor");
    named(clean(&pts, &CleanParams { steps: vec![Filter::Voxel(VoxelParams { size: -1.0, ..Default::default() })], ..Default::default() }, &p), "size");
    let other = Neighbourhoods::build(&pts[1..], &NeighbourParams { k: 10, radius: None }, &p).unwrap();
    assert!(matches!(remove_statistical_outliers(&pts, &other, &StatisticalParams { k: 5, ..Default::default() }, &p), Err(Error::InvalidInput { .. })));
    named(remove_floating_clusters(&pts, &nb, &FloatingParams { k: 20, ..Default::default() }, &p), "k");
    named(remove_floating_clusters(&pts, &nb, &FloatingParams { k: 8, margin: 1.5, ..Default::default() }, &p), "margin");
    named(clean(&pts, &CleanParams { steps: vec![Filter::Floating(FloatingParams { min_points: 0, ..Default::default() })], ..Default::default() }, &p), "min_points");
}

/// The cluster step after another step judges the survivors on the radius graph of the points
/// before it (no new search): exactly what a fresh search over the survivors gives.
#[test]
fn clusters_after_a_step_judge_the_survivors_as_a_fresh_search_does() {
    let mut scan = Scan::scene(2.0, 0.1, 21);
    scan.add_outliers(0.03, 22);
    let p = Progress::new();
    let radius = Some(6.0);
    for first in [Filter::Floating(FloatingParams::default()), Filter::SurfaceResidual(ResidualParams::default())] {
        let both = CleanParams { radius, steps: vec![first.clone(), Filter::Clusters(ClusterParams::default())], ..Default::default() };
        let shared = clean(&scan.points, &both, &p).unwrap();
        let one = clean(&scan.points, &CleanParams { radius, steps: vec![first.clone()], ..Default::default() }, &p).unwrap();
        let kept = one.kept();
        let sub: Vec<_> = kept.iter().map(|&i| scan.points[i]).collect();
        let fresh = clean(&sub, &CleanParams { radius, steps: vec![Filter::Clusters(ClusterParams::default())], ..Default::default() }, &p).unwrap();
        let mut want = one.clone();
        want.compose(&fresh);
        assert!(fresh.kept_count() < sub.len(), "the cluster step removes something here");
        assert_eq!(shared, want, "{first:?}");
    }
}

#[test]
fn crop_regions() {
    let p = Progress::new();
    let pts: Vec<_> = (0..100).map(|i| Point3::new((i % 10) as f64, (i / 10) as f64, 0.5)).collect();
    let b = crop(&pts, &CropParams { region: Region::Box { min: [2.0, 2.0, 0.0], max: [4.0, 3.0, 1.0] }, invert: false }, &p).unwrap();
    assert_eq!(b.kept_count(), 6);
    let inv = crop(&pts, &CropParams { region: Region::Box { min: [2.0, 2.0, 0.0], max: [4.0, 3.0, 1.0] }, invert: true }, &p).unwrap();
    assert_eq!(inv.kept_count(), 94);
    // Triangle (0,0)-(9,0)-(0,9) open on the hypotenuse side: x + y < 9 strictly inside.
    let tri = Region::Prism { polygon: vec![[-0.5, -0.5], [9.6, -0.5], [-0.5, 9.6]], z_min: 0.0, z_max: 1.0 };
    let t = crop(&pts, &CropParams { region: tri, invert: false }, &p).unwrap();
    assert_eq!(t.kept_count(), (0..100).filter(|i| i % 10 + i / 10 <= 9).count());
    let cloud = PointCloud::new(pts.clone());
    assert_eq!(b.apply(&cloud).len(), 6);
}

#[test]
fn statistical_radius_and_clusters_on_known_cloud() {
    let p = Progress::new();
    // A 30×30 grid (spacing 1) plus one far point and a tight 5-point cluster 20 mm above.
    let mut pts: Vec<_> = (0..900).map(|i| Point3::new((i % 30) as f64, (i / 30) as f64, 0.0)).collect();
    pts.push(Point3::new(15.0, 15.0, 40.0));
    for d in 0..5 {
        pts.push(Point3::new(5.0 + 0.1 * d as f64, 5.0, 20.0));
    }
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 8, radius: Some(1.5) }, &p).unwrap();
    let s = remove_statistical_outliers(&pts, &nb, &StatisticalParams { k: 8, std_ratio: 3.0 }, &p).unwrap();
    assert!(!s.is_kept(900) && s.kept_count() >= 900 - 4, "{}", s.kept_count());
    // A grid corner has exactly 3 others within 1.5.
    let r = remove_radius_outliers(&pts, &nb, &RadiusParams { min_neighbours: 3 }).unwrap();
    assert_eq!((0..900).filter(|&i| !r.is_kept(i)).count(), 0);
    // The isolated point goes; the dense cluster passes the radius test (clusters need the cluster filter).
    assert!(!r.is_kept(900) && r.is_kept(901));
    let c = remove_small_clusters(&pts, &nb, &ClusterParams { min_points: 6, min_fraction: 0.0 }).unwrap();
    assert_eq!(c.kept(), (0..900).collect::<Vec<_>>());
    assert_eq!(c.removed_for(Reason::SmallCluster), 6);
    let (labels, sizes) = connected_clusters(&nb).unwrap();
    assert_eq!(sizes, vec![900, 1, 5]);
    assert_eq!(labels[905], 2);
}

#[test]
fn surface_residual_catches_near_surface_outliers() {
    let p = Progress::new();
    let mut scan = Scan::scene(1.0, 0.1, 5);
    let n_in = scan.points.len();
    let mut rng = Rng::new(6);
    for _ in 0..200 {
        let i = (rng.next_u64() % n_in as u64) as usize;
        let q = scan.points[i] + rng.range(1.0, 2.0) * scan.normals[i];
        scan.points.push(q);
    }
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams::default(), &p).unwrap();
    let s = remove_surface_outliers(&scan.points, &nb, &ResidualParams::default(), &p).unwrap();
    let found = (n_in..scan.points.len()).filter(|&i| !s.is_kept(i)).count();
    let lost = (0..n_in).filter(|&i| !s.is_kept(i)).count();
    eprintln!("surface residual alone: 1–2 mm outliers found {found}/200, inliers lost {lost}/{n_in}");
    assert!(found >= 190 && (lost as f64) < 0.005 * n_in as f64);
}

#[test]
fn duplicates_with_tolerance_chain() {
    let p = Progress::new();
    // 0 — 0.6 — 1.2: with tolerance 0.7, 1 is a duplicate of 0; 2 is only near the removed 1, so it stays.
    let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(0.6, 0.0, 0.0), Point3::new(1.2, 0.0, 0.0)];
    let s = remove_duplicates(&pts, &DuplicateParams { tolerance: 0.7 }, &p).unwrap();
    assert_eq!(s.kept(), vec![0, 2]);
    assert_eq!(s.reasons[1], Some(Reason::Duplicate));
}

#[test]
fn voxel_matches_brute_force_grouping() {
    let p = Progress::new();
    let mut rng = Rng::new(9);
    let pts: Vec<_> = (0..5000).map(|_| Point3::new(rng.range(0.0, 20.0), rng.range(0.0, 20.0), rng.range(0.0, 3.0))).collect();
    let v = downsample_voxel(&pts, &VoxelParams { size: 2.0, mode: VoxelMode::Centroid }, &p).unwrap();
    // Oracle: group by floor((p − min)/size) with a map.
    let lo = pts.iter().fold(Vector3::repeat(f64::MAX), |a, q| a.inf(&q.coords));
    let mut groups = std::collections::BTreeMap::<[i64; 3], Vec<usize>>::new();
    for (i, q) in pts.iter().enumerate() {
        let k = ((q.coords - lo) / 2.0).map(|c| c.floor() as i64);
        groups.entry([k.x, k.y, k.z]).or_default().push(i);
    }
    assert_eq!(v.points.len(), groups.len());
    for ((_, members), (c, &r)) in groups.iter().zip(v.points.iter().zip(&v.representatives)) {
        let mean = members.iter().fold(Vector3::zeros(), |a, &i| a + pts[i].coords) / members.len() as f64;
        assert!((mean - c.coords).norm() < 1e-9);
        let best = members.iter().map(|&i| (pts[i].coords - mean).norm_squared()).fold(f64::MAX, f64::min);
        assert_eq!((pts[r as usize].coords - mean).norm_squared(), best);
    }
    assert_eq!(v.selection.kept_count(), groups.len());
    let mut cloud = PointCloud::new(pts.clone());
    cloud.intensity = Some((0..5000).map(|i| i as f32).collect());
    let down = v.to_cloud(&cloud, VoxelMode::Centroid);
    down.validate().unwrap();
    assert_eq!(down.len(), groups.len());
}

#[test]
fn one_and_two_threads_agree_per_filter() {
    let mut scan = Scan::scene(2.0, 0.1, 12);
    scan.add_outliers(0.02, 13);
    let run = |t| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| {
            let p = Progress::new();
            let nb = Neighbourhoods::build(&scan.points, &NeighbourParams { k: 20, radius: Some(5.0) }, &p).unwrap();
            (
                remove_statistical_outliers(&scan.points, &nb, &StatisticalParams::default(), &p).unwrap(),
                remove_surface_outliers(&scan.points, &nb, &ResidualParams::default(), &p).unwrap(),
                remove_duplicates(&scan.points, &DuplicateParams { tolerance: 0.3 }, &p).unwrap(),
                downsample_voxel(&scan.points, &VoxelParams::default(), &p).unwrap(),
                remove_floating_clusters(&scan.points, &nb, &FloatingParams::default(), &p).unwrap(),
            )
        })
    };
    assert_eq!(run(1), run(2));
}
