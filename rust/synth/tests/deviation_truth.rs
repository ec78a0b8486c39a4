//! The deviation engine on the generator's deformed cases against the per-point truth: a
//! surface point is measured at S(u, v) + (d + noise)·n, so its signed distance is d + noise
//! wherever its foot stays at (u, v); everywhere else the truth foot bounds |distance| from
//! above.
use asbuilt_core::deviation::{deviation, DeviationParams, Location};
use asbuilt_synth::scan::PointKind;
use asbuilt_synth::{generate, CaseParams};

fn check(case: &str) -> (usize, usize, f64) {
    let c = generate(&CaseParams::preset(case).unwrap(), 1).unwrap();
    let (mut compared, mut elsewhere, mut worst) = (0, 0, 0.0f64);
    for st in &c.scan.stations {
        let t = &st.truth;
        let idx: Vec<usize> = (0..t.len()).filter(|&i| t.kind[i] == PointKind::Surface && t.face[i] >= 0).collect();
        let pts: Vec<_> = idx.iter().map(|&i| t.measured[i]).collect();
        let r = deviation(&c.design, &pts, &DeviationParams { max_distance: 50.0, ..Default::default() }, &Default::default())
            .unwrap();
        for (k, &i) in idx.iter().enumerate() {
            let truth = t.distance[i] + t.noise[i];
            let ours = r.distance[k];
            // The truth foot is a point of the design at |truth|: nothing can be farther.
            assert!(ours.abs() <= truth.abs() + 1e-9, "{case}: point {i}: |{ours}| > |{truth}|");
            if r.location[k] == Some(Location::Face) && r.face[k] as i32 == t.face[i] {
                let du = (r.uv[k][0] - t.uv[i][0]).abs() + (r.uv[k][1] - t.uv[i][1]).abs();
                if du < 1e-6 {
                    let e = (ours - truth).abs();
                    assert!(e <= 1e-6, "{case}: point {i}: {ours} vs truth {truth}");
                    worst = worst.max(e);
                    compared += 1;
                    continue;
                }
            }
            elsewhere += 1;
        }
    }
    (compared, elsewhere, worst)
}

fn check_cases(cases: &[&str]) {
    for &case in cases {
        let (compared, elsewhere, worst) = check(case);
        eprintln!("{case}: {compared} points at their truth foot, worst |error| {worst:.2e} mm; {elsewhere} with a closer foot elsewhere");
        assert!(compared as f64 >= 0.9 * (compared + elsewhere) as f64, "{case}: only {compared} of {} compared", compared + elsewhere);
    }
}

#[test]
fn signed_distances_match_the_generator_truth() {
    check_cases(&["machined", "inlet"]);
}

/// Found by this test: the generator sampled points on the tessellation, which overhangs the
/// trim by its chord sag inside the nozzle's bore, so some truth feet lay off their face (the
/// engine was right: the wall at 0.028 mm, not the end face's plane at 0.010 mm). The
/// generator now keeps only candidates inside the trimmed face.
#[test]
fn signed_distances_match_the_generator_truth_nozzle() {
    check_cases(&["nozzle"]);
}
