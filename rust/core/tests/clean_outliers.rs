//! Issue 5 accuracy: outliers of three kinds (far, near-surface, dense clusters) at 2 % of a
//! scan with 0.1 mm noise at 1 mm spacing; the default `clean` stack (small clusters, then the
//! surface residual) must find >= 95 % of them and lose <= 1 % of the inliers.
#[path = "local_synth.rs"]
mod synth;

use asbuilt_core::clean::{
    clean, remove_statistical_outliers, CleanParams, Reason, Selection, StatisticalParams,
};
use asbuilt_core::local::{NeighbourParams, Neighbourhoods};
use asbuilt_core::Progress;
use synth::Scan;

fn score(scan: &Scan, sel: &Selection) -> (f64, f64, [f64; 3]) {
    let mut per = [(0usize, 0usize); 3];
    let (mut lost, mut n_in) = (0usize, 0usize);
    for (i, &k) in scan.kind.iter().enumerate() {
        if k == 0 {
            n_in += 1;
            lost += usize::from(!sel.is_kept(i));
        } else {
            per[k as usize - 1].0 += 1;
            per[k as usize - 1].1 += usize::from(!sel.is_kept(i));
        }
    }
    let found: usize = per.iter().map(|p| p.1).sum();
    let total: usize = per.iter().map(|p| p.0).sum();
    let kinds = per.map(|(t, f)| f as f64 / t.max(1) as f64);
    (found as f64 / total as f64, lost as f64 / n_in as f64, kinds)
}

#[test]
fn default_stack_meets_issue_targets() {
    let mut scan = Scan::scene(1.0, 0.1, 7);
    scan.add_outliers(0.02, 8);
    let sel = clean(&scan.points, &CleanParams::default(), &Progress::new()).unwrap();
    let (recall, lost, kinds) = score(&scan, &sel);
    eprintln!(
        "clean default: {} points, recall {:.4} (far {:.4}, near {:.4}, cluster {:.4}), inliers lost {:.5}; \
         removed clusters {} residual {}",
        scan.points.len(),
        recall,
        kinds[0],
        kinds[1],
        kinds[2],
        lost,
        sel.removed_for(Reason::SmallCluster),
        sel.removed_for(Reason::SurfaceResidual)
    );
    assert!(recall >= 0.95, "recall {recall}");
    assert!(lost <= 0.01, "inliers lost {lost}");
}

/// The statistical filter alone (Open3D's usual k = 20, std 2) misses most of these outliers:
/// this is why the default stack does not use it.
#[test]
fn statistical_filter_alone_misses_clusters_and_near_surface() {
    let mut scan = Scan::scene(1.0, 0.1, 7);
    scan.add_outliers(0.02, 8);
    let p = Progress::new();
    let nb = Neighbourhoods::build(&scan.points, &NeighbourParams::default(), &p).unwrap();
    let sel = remove_statistical_outliers(&scan.points, &nb, &StatisticalParams::default(), &p).unwrap();
    let (recall, lost, kinds) = score(&scan, &sel);
    eprintln!(
        "statistical k=20 std=2: recall {recall:.4} (far {:.4}, near {:.4}, cluster {:.4}), inliers lost {lost:.5}",
        kinds[0], kinds[1], kinds[2]
    );
    assert!(kinds[0] > 0.9, "far outliers are what it is for");
    assert!(kinds[2] < 0.2, "dense clusters look like surface to it");
}

#[test]
fn one_and_two_threads_agree() {
    let mut scan = Scan::scene(2.0, 0.2, 3);
    scan.add_outliers(0.02, 4);
    let run = |t| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| clean(&scan.points, &CleanParams::default(), &Progress::new()).unwrap())
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn cancelled_run_returns_cancelled() {
    let scan = Scan::scene(2.0, 0.1, 1);
    let p = Progress::new();
    p.cancel();
    assert!(matches!(clean(&scan.points, &CleanParams::default(), &p), Err(asbuilt_core::Error::Cancelled)));
}
