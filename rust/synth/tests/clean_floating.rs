//! Floating clusters (issue 20 item 4): gaussian blobs off the part, as birds, cables or people
//! leave, must go with the default clean (>= 98 % of their points) while the part loses at
//! most 0.1 % of its points.
//!
//! Each case: the generator's part scanned from four stations, two blobs of 600 points per
//! station (eight in all), each blob's σ drawn in the family's range and its centre that far
//! off the part (`cluster_clearance`: a normal that meets the part again, across a bore, is
//! drawn again), with the generator's far and near-surface outliers. Parts: the machined block
//! (holes, countersinks, fillets, a step: small features and sharp edges) at 1 mm, the nozzle
//! (a 4 mm wall seen from both sides) at 1.5 mm, the inlet loft at 2 mm (σ 0.1), and a nozzle
//! seven times the size at 2.5 mm (σ 0.1, 150k points: the validation nozzle's kind).
//!
//! Developed on seeds 1, 2 and 3 (and 11, whose first run failed the dense blobs near the large
//! nozzle at 97.97 %, before the noise floor went from 3 to 2 σ); asserted on seeds 21 and 22,
//! not used in development (`ASBUILT_FLOATING_SEEDS=3,4` runs others).
use asbuilt_core::clean::{clean, CleanParams, Reason};
use asbuilt_core::Progress;
use asbuilt_synth::{generate, CaseParams, DesignParams, NozzleParams, PointKind};

fn seeds() -> Vec<u64> {
    std::env::var("ASBUILT_FLOATING_SEEDS")
        .ok()
        .map(|s| s.split(',').filter_map(|t| t.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![21, 22])
}

/// Parts: (name, preset, spacing, noise σ).
const PARTS: [(&str, &str, f64, f64); 4] =
    [("machined", "machined", 1.0, 0.05), ("nozzle", "nozzle", 1.5, 0.05), ("inlet", "inlet", 2.0, 0.1), ("nozzle_large", "nozzle", 2.5, 0.1)];

fn case(part: (&str, &str, f64, f64), sigma: [f64; 2], offset: [f64; 2]) -> CaseParams {
    let (name, preset, spacing, noise) = part;
    let mut c = CaseParams::preset(preset).unwrap();
    if name == "nozzle_large" {
        c.design = DesignParams::Nozzle(NozzleParams {
            length: 600.0,
            inlet_radius: 120.0,
            throat_radius: 65.0,
            exit_radius: 140.0,
            wall: 6.0,
            ..NozzleParams::default()
        });
    }
    c.scan.spacing = spacing;
    c.scan.noise_sigma = noise;
    c.scan.stations = 4;
    c.scan.clusters_per_station = 2;
    c.scan.cluster_points = 600;
    c.scan.cluster_sigma = sigma;
    c.scan.cluster_offset = offset;
    c.scan.cluster_clearance = true;
    c.deformed_cad.enabled = false;
    c
}

/// One blob's figures.
struct Blob {
    sigma: f64,
    clearance: f64,
    points: usize,
    removed: usize,
}

/// What the default clean did to one case.
struct Outcome {
    blobs: Vec<Blob>,
    part_points: usize,
    part_lost: usize,
    lost_floating: usize,
}

/// The default clean of every station's points in the design frame (one cloud).
fn run(c: &CaseParams, seed: u64) -> Outcome {
    let s = generate(c, seed).unwrap();
    let mut points = Vec::new();
    let mut kind = Vec::new();
    let mut blob = Vec::new();
    let mut blobs = Vec::new();
    for st in &s.scan.stations {
        let first = blobs.len() as i32;
        points.extend_from_slice(&st.truth.measured);
        kind.extend_from_slice(&st.truth.kind);
        blob.extend(st.truth.blob.iter().map(|&b| if b >= 0 { first + b } else { -1 }));
        blobs.extend(st.blobs.iter().map(|b| Blob { sigma: b.sigma, clearance: b.clearance, points: b.points, removed: 0 }));
    }
    let sel = clean(&points, &CleanParams::default(), &Progress::new()).unwrap();
    let mut out = Outcome { blobs, part_points: 0, part_lost: 0, lost_floating: 0 };
    for i in 0..points.len() {
        let gone = !sel.is_kept(i);
        match kind[i] {
            // The targets are real surface too.
            PointKind::Surface | PointKind::Target => {
                out.part_points += 1;
                out.part_lost += usize::from(gone);
                out.lost_floating += usize::from(sel.reasons[i] == Some(Reason::FloatingCluster));
            }
            PointKind::ClusterOutlier => out.blobs[blob[i] as usize].removed += usize::from(gone),
            _ => {}
        }
    }
    out
}

/// Runs one family over the parts and seeds; prints each case and blob; returns the share of
/// the blobs' points removed and the worst share of a part lost.
fn family(label: &str, sigma: [f64; 2], offset: [f64; 2], seeds: &[u64]) -> (f64, f64) {
    let (mut removed, mut total, mut worst) = (0, 0, 0.0f64);
    for &seed in seeds {
        for part in PARTS {
            let t = std::time::Instant::now();
            let o = run(&case(part, sigma, offset), seed);
            let lost = o.part_lost as f64 / o.part_points as f64;
            worst = worst.max(lost);
            let (r, n): (usize, usize) = o.blobs.iter().fold((0, 0), |a, b| (a.0 + b.removed, a.1 + b.points));
            removed += r;
            total += n;
            eprintln!(
                "{label} {} seed {seed}: blobs {:.2} % removed, part lost {}/{} = {:.4} % ({} as floating), {:.1} s",
                part.0,
                100.0 * r as f64 / n as f64,
                o.part_lost,
                o.part_points,
                100.0 * lost,
                o.lost_floating,
                t.elapsed().as_secs_f64()
            );
            for b in &o.blobs {
                eprintln!(
                    "    blob σ {:5.2} clearance {:6.2}: {:3}/{} removed",
                    b.sigma, b.clearance, b.removed, b.points
                );
            }
        }
    }
    let share = removed as f64 / total as f64;
    eprintln!("{label}: {removed}/{total} = {:.2} % of the blobs' points removed, worst part loss {:.4} %", 100.0 * share, 100.0 * worst);
    (share, worst)
}

/// The mix: σ uniform in 3–15 mm, centres 10–100 mm off the part.
#[test]
fn floating_clusters_go_and_the_part_stays() {
    let (share, worst) = family("mix", [3.0, 15.0], [10.0, 100.0], &seeds());
    assert!(share >= 0.98, "{:.2} % of the blobs' points removed", 100.0 * share);
    assert!(worst <= 0.001, "a part lost {:.4} % of its points", 100.0 * worst);
}

/// The corners of the range, one seed each. Dense (σ 3) blobs near and far and wide (σ 15) far
/// ones go as the mix does. Wide blobs 10–30 mm off cross the surface: the points of theirs
/// within about 1 mm of it are the surface's noise band (5 noise σ is 0.25–0.5 mm here) and
/// stay, as do some within a few mm (the surface dominates their neighbourhoods); asserted at
/// 90 %, measured 94–97 % on the development seeds.
#[test]
fn floating_cluster_families_at_the_corners() {
    let seed = [seeds()[0]];
    for (label, sigma, offset, least) in [
        ("dense_near", [3.0, 3.0], [10.0, 30.0], 0.98),
        ("dense_far", [3.0, 3.0], [60.0, 100.0], 0.98),
        ("wide_far", [15.0, 15.0], [60.0, 100.0], 0.98),
        ("wide_near", [15.0, 15.0], [10.0, 30.0], 0.90),
    ] {
        let (share, worst) = family(label, sigma, offset, &seed);
        assert!(share >= least, "{label}: {:.2} % of the blobs' points removed", 100.0 * share);
        assert!(worst <= 0.001, "{label}: a part lost {:.4} % of its points", 100.0 * worst);
    }
}
