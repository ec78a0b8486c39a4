//! A neighbour count set beyond any use is refused before its lists are allocated (issue 26
//! item 3): k = 1e9 made every other point a neighbour of each, n² entries.
use asbuilt_core::local::{NeighbourParams, Neighbourhoods};
use asbuilt_core::{Error, Progress};
use nalgebra::Point3;

#[test]
fn a_k_whose_lists_would_not_fit_is_refused_at_once() {
    let pts: Vec<_> = (0..30_000).map(|i| Point3::new((i % 200) as f64, (i / 200) as f64, 0.0)).collect();
    let t = std::time::Instant::now();
    let e = Neighbourhoods::build(&pts, &NeighbourParams { k: 1_000_000_000, radius: None }, &Progress::new()).unwrap_err();
    assert!(matches!(e, Error::InvalidParam { name: "k", .. }), "{e}");
    assert!(e.to_string().contains("at most 16667"), "{e}");
    assert!(t.elapsed().as_secs() < 5);
    // An ordinary k on the same points is fine.
    assert!(Neighbourhoods::build(&pts, &NeighbourParams { k: 20, radius: None }, &Progress::new()).is_ok());
}
