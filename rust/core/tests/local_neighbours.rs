//! Brute-force oracle for the kd-tree kNN and radius queries, and the neighbourhood contract
//! (self excluded, sorted by distance, u32, identical on 1 and 2 threads).
#[path = "local_synth.rs"]
mod synth;

use asbuilt_core::local::{NeighbourParams, Neighbourhoods, SpatialIndex};
use asbuilt_core::{Error, Progress};
use nalgebra::Point3;
use synth::Rng;

fn cloud(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = Rng::new(seed);
    let mut v: Vec<_> = (0..n).map(|_| Point3::new(rng.range(-10.0, 10.0), rng.range(-10.0, 10.0), rng.range(0.0, 2.0))).collect();
    // Exact duplicates and a collinear run: ties the tree must handle.
    for i in 0..20 {
        let p = v[i];
        v.push(p);
    }
    for i in 0..30 {
        v.push(Point3::new(i as f64 * 0.1, 0.0, 5.0));
    }
    v
}

fn brute_knn(pts: &[Point3<f64>], q: &Point3<f64>, k: usize) -> Vec<f64> {
    let mut d: Vec<f64> = pts.iter().map(|p| (p - q).norm_squared()).collect();
    d.sort_by(|a, b| a.total_cmp(b));
    d.truncate(k);
    d
}

#[test]
fn knn_matches_brute_force() {
    let pts = cloud(3000, 1);
    let index = SpatialIndex::new(&pts).unwrap();
    let mut rng = Rng::new(2);
    for t in 0..500 {
        let q = if t % 2 == 0 { pts[t] } else { Point3::new(rng.range(-12.0, 12.0), rng.range(-12.0, 12.0), rng.range(-1.0, 6.0)) };
        for k in [1, 7, 20] {
            let got: Vec<f64> = index.nearest_n(&q, k).iter().map(|x| x.1).collect();
            assert_eq!(got, brute_knn(&pts, &q, k), "query {t} k {k}");
            for (i, d) in index.nearest_n(&q, k) {
                assert_eq!((pts[i as usize] - q).norm_squared(), d);
            }
        }
    }
}

#[test]
fn radius_matches_brute_force() {
    let pts = cloud(3000, 3);
    let index = SpatialIndex::new(&pts).unwrap();
    let mut rng = Rng::new(4);
    for t in 0..300 {
        let q = Point3::new(rng.range(-10.0, 10.0), rng.range(-10.0, 10.0), rng.range(0.0, 2.0));
        for r in [0.0, 0.3, 1.5] {
            let mut want: Vec<u32> =
                (0..pts.len() as u32).filter(|&i| (pts[i as usize] - q).norm_squared() <= r * r).collect();
            let mut got: Vec<u32> = index.within(&q, r).iter().map(|x| x.0).collect();
            want.sort();
            got.sort();
            assert_eq!(got, want, "query {t} radius {r}");
        }
    }
    // Radius 0 finds exact duplicates of a data point.
    assert_eq!(index.within(&pts[5], 0.0).len(), 2);
}

#[test]
fn neighbourhoods_contract() {
    let pts = cloud(2000, 5);
    let p = Progress::new();
    let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 12, radius: Some(0.8) }, &p).unwrap();
    assert_eq!(nb.len(), pts.len());
    assert_eq!(nb.k(), 12);
    for i in 0..pts.len() {
        let row = nb.knn(i);
        assert_eq!(row.len(), 12);
        assert!(!row.contains(&(i as u32)));
        let d: Vec<f64> = row.iter().map(|&j| (pts[j as usize] - pts[i]).norm_squared()).collect();
        assert!(d.windows(2).all(|w| w[0] <= w[1]));
        // Self excluded: the k distances are the brute-force 2nd..(k+1)th.
        let b = brute_knn(&pts, &pts[i], 13);
        assert_eq!(d, b[1..].to_vec(), "point {i}");
        let w = nb.within(i).unwrap();
        let want = (0..pts.len()).filter(|&j| j != i && (pts[j] - pts[i]).norm_squared() <= 0.8 * 0.8).count();
        assert_eq!(w.len(), want);
        assert!(!w.contains(&(i as u32)));
    }
}

#[test]
fn one_and_two_threads_agree() {
    let pts = cloud(20000, 6);
    let run = |t| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| Neighbourhoods::build(&pts, &NeighbourParams { k: 20, radius: Some(0.5) }, &Progress::new()).unwrap())
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn degenerate_inputs() {
    let p = Progress::new();
    let params = NeighbourParams::default();
    let empty = Neighbourhoods::build(&[], &params, &p).unwrap();
    assert_eq!((empty.len(), empty.k()), (0, 0));
    let one = Neighbourhoods::build(&[Point3::origin()], &params, &p).unwrap();
    assert_eq!((one.len(), one.k()), (1, 0));
    assert!(one.knn(0).is_empty());
    let three = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0), Point3::new(3.0, 0.0, 0.0)];
    let nb = Neighbourhoods::build(&three, &params, &p).unwrap();
    assert_eq!(nb.k(), 2);
    assert_eq!(nb.knn(2), &[1, 0]);
    let same = vec![Point3::new(1.0, 2.0, 3.0); 50];
    let nb = Neighbourhoods::build(&same, &params, &p).unwrap();
    assert!((0..50).all(|i| nb.knn(i).len() == 20 && !nb.knn(i).contains(&(i as u32))));
    let nan = vec![Point3::origin(), Point3::new(f64::NAN, 0.0, 0.0)];
    let e = Neighbourhoods::build(&nan, &params, &p).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { .. }) && e.to_string().contains("point 1"), "{e}");
}

#[test]
fn invalid_params_are_named() {
    let p = Progress::new();
    let pts = vec![Point3::origin(); 3];
    let e = Neighbourhoods::build(&pts, &NeighbourParams { k: 0, radius: None }, &p).unwrap_err();
    assert!(matches!(e, Error::InvalidParam { name: "k", .. }), "{e}");
    for r in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = Neighbourhoods::build(&pts, &NeighbourParams { k: 2, radius: Some(r) }, &p).unwrap_err();
        assert!(matches!(e, Error::InvalidParam { name: "radius", .. }), "{e}");
    }
    let cancelled = Progress::new();
    cancelled.cancel();
    let e = Neighbourhoods::build(&pts, &NeighbourParams::default(), &cancelled).unwrap_err();
    assert!(matches!(e, Error::Cancelled));
}
