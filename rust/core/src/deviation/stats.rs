//! Statistics of the signed deviations per face and overall, against tolerances.
use serde::{Deserialize, Serialize};

use super::params::{StatsParams, Tolerance};
use super::stage::{PointDeviations, NO_FACE};
use crate::Result;

/// Summary of one set of signed deviations (mm).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Measured points.
    pub count: usize,
    /// Smallest signed deviation (NaN when empty).
    pub min: f64,
    /// Largest signed deviation.
    pub max: f64,
    /// Mean.
    pub mean: f64,
    /// Root mean square.
    pub rms: f64,
    /// Standard deviation (population).
    pub std: f64,
    /// 5th percentile (linear interpolation between order statistics).
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Points within tolerance.
    pub within: usize,
    /// `within / count` (NaN when empty).
    pub within_share: f64,
    /// Points above `+upper`.
    pub above: usize,
    /// Points below `-lower`.
    pub below: usize,
}

/// What an inspection, or one face of it, concluded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Enough was measured, and it is within tolerance.
    Pass,
    /// Out of tolerance.
    Fail,
    /// Too little was measured to judge: never a pass.
    NoData,
}

impl Verdict {
    /// `"pass"`, `"fail"` or `"no_data"`: its JSON spelling, in every summary.
    pub fn label(self) -> &'static str {
        match self {
            Verdict::Pass => "pass",
            Verdict::Fail => "fail",
            Verdict::NoData => "no_data",
        }
    }
}

/// One point among the worst.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorstPoint {
    /// Index of the point in the input.
    pub index: usize,
    /// Signed deviation (mm).
    pub distance: f64,
    /// Face id.
    pub face: u32,
}

/// Statistics of one face.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceStats {
    /// Face id (MapShapes index).
    pub face: usize,
    /// The tolerance applied.
    pub tolerance: Tolerance,
    /// The numbers (count 0 for a face no point is nearest to).
    pub summary: Summary,
    /// Largest |d| first (ties by index).
    pub worst: Vec<WorstPoint>,
    /// No data below [`StatsParams::min_face_points`] measured points, else pass or fail.
    pub verdict: Verdict,
    /// `verdict == Pass`.
    pub pass: bool,
}

/// Counts of the signed deviations in equal bins.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    /// Bin edges (mm), `counts.len() + 1` of them.
    pub edges: Vec<f64>,
    /// Points per bin (the last bin includes its upper edge).
    pub counts: Vec<usize>,
    /// Points below the first edge.
    pub underflow: usize,
    /// Points above the last edge.
    pub overflow: usize,
}

/// The statistics of a deviation run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeviationStats {
    /// All measured points, each judged by its face's tolerance.
    pub overall: Summary,
    /// Points without data (beyond the search distance or not finite).
    pub no_data: usize,
    /// One entry per design face, by id.
    pub faces: Vec<FaceStats>,
    /// Histogram of all measured points.
    pub histogram: Histogram,
    /// Worst points of the part (largest |d| first).
    pub worst: Vec<WorstPoint>,
    /// Share of the scan's points that were measured (NaN for an empty scan).
    pub measured_share: f64,
    /// Fail when a face fails or the overall share within tolerance is below the threshold;
    /// else no data when less than [`StatsParams::min_measured_share`] of the scan was
    /// measured or no face was; else pass.
    pub verdict: Verdict,
    /// `verdict == Pass`.
    pub pass: bool,
}

/// Statistics of `dev` over a design of `face_count` faces.
///
/// Deterministic: sums in input order, percentiles from sorted values.
///
/// # Errors
/// [`crate::Error::InvalidParam`] from [`StatsParams::validate`].
///
/// ```
/// # use asbuilt_core::deviation::*;
/// let dev = PointDeviations {
///     distance: vec![0.05, -0.02, 0.2, f64::NAN],
///     face: vec![0, 0, 1, NO_FACE],
///     foot: vec![nalgebra::Point3::origin(); 4],
///     uv: vec![[0.0; 2]; 4],
///     location: vec![Some(Location::Face), Some(Location::Face), Some(Location::Face), None],
/// };
/// let params = StatsParams { min_face_points: 1, ..Default::default() };
/// let s = statistics(&dev, 2, &params).unwrap();
/// assert_eq!((s.overall.count, s.overall.within, s.no_data), (3, 2, 1));
/// assert!(s.faces[0].pass && !s.faces[1].pass && !s.pass);
/// assert_eq!(s.verdict, Verdict::Fail);
/// assert_eq!(s.worst[0].index, 2);
/// ```
pub fn statistics(
    dev: &PointDeviations,
    face_count: usize,
    params: &StatsParams,
) -> Result<DeviationStats> {
    params.validate()?;
    let mut tol = vec![params.tolerance; face_count];
    for ft in &params.face_tolerances {
        if ft.face < face_count {
            tol[ft.face] = ft.tolerance;
        }
    }
    let mut per_face: Vec<Vec<usize>> = vec![Vec::new(); face_count];
    let mut all = Vec::new();
    let mut no_data = 0;
    for i in 0..dev.len() {
        let f = dev.face[i];
        let d = dev.distance[i];
        if f == NO_FACE || !d.is_finite() || f as usize >= face_count {
            no_data += 1;
            continue;
        }
        per_face[f as usize].push(i);
        all.push(i);
    }
    let tol_of = |i: usize| tol[dev.face[i] as usize];
    let faces: Vec<FaceStats> = per_face
        .iter()
        .enumerate()
        .map(|(f, idx)| {
            let summary = summarise(dev, idx, &|_| tol[f]);
            let verdict = if summary.count < params.min_face_points {
                Verdict::NoData
            } else if summary.within_share >= params.min_within_share {
                Verdict::Pass
            } else {
                Verdict::Fail
            };
            FaceStats {
                face: f,
                tolerance: tol[f],
                worst: worst(dev, idx, params.worst_count),
                summary,
                verdict,
                pass: verdict == Verdict::Pass,
            }
        })
        .collect();
    let overall = summarise(dev, &all, &tol_of);
    let measured_share = all.len() as f64 / dev.len() as f64;
    let verdict = part_verdict(&faces, &overall, measured_share, params);
    let histogram = histogram(dev, &all, &overall, params);
    Ok(DeviationStats {
        worst: worst(dev, &all, params.worst_count),
        overall,
        no_data,
        faces,
        histogram,
        measured_share,
        verdict,
        pass: verdict == Verdict::Pass,
    })
}

/// A failure anywhere fails the part; short of one, too little measured is no data, not a pass.
fn part_verdict(faces: &[FaceStats], overall: &Summary, measured_share: f64, params: &StatsParams) -> Verdict {
    let fails = faces.iter().any(|f| f.verdict == Verdict::Fail)
        || (overall.count > 0 && overall.within_share < params.min_within_share);
    let judged = faces.iter().any(|f| f.verdict != Verdict::NoData);
    if fails {
        Verdict::Fail
    } else if !judged || !(measured_share >= params.min_measured_share) {
        Verdict::NoData
    } else {
        Verdict::Pass
    }
}

fn summarise(dev: &PointDeviations, idx: &[usize], tol: &dyn Fn(usize) -> Tolerance) -> Summary {
    let n = idx.len();
    if n == 0 {
        let nan = f64::NAN;
        return Summary {
            min: nan,
            max: nan,
            mean: nan,
            rms: nan,
            std: nan,
            p5: nan,
            p50: nan,
            p95: nan,
            within_share: nan,
            ..Default::default()
        };
    }
    let mut v: Vec<f64> = idx.iter().map(|&i| dev.distance[i]).collect();
    let (mut sum, mut sum2) = (0.0, 0.0);
    let (mut within, mut above, mut below) = (0, 0, 0);
    for (&i, &d) in idx.iter().zip(&v) {
        sum += d;
        sum2 += d * d;
        let t = tol(i);
        if d > t.upper {
            above += 1;
        } else if d < -t.lower {
            below += 1;
        } else {
            within += 1;
        }
    }
    let mean = sum / n as f64;
    // Second pass about the mean: no cancellation for a large common offset.
    let var = v.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / n as f64;
    v.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        let x = q * (n - 1) as f64;
        let lo = x.floor() as usize;
        let hi = (lo + 1).min(n - 1);
        v[lo] + (x - lo as f64) * (v[hi] - v[lo])
    };
    Summary {
        count: n,
        min: v[0],
        max: v[n - 1],
        mean,
        rms: (sum2 / n as f64).sqrt(),
        std: var.sqrt(),
        p5: pct(0.05),
        p50: pct(0.5),
        p95: pct(0.95),
        within,
        within_share: within as f64 / n as f64,
        above,
        below,
    }
}

fn worst(dev: &PointDeviations, idx: &[usize], k: usize) -> Vec<WorstPoint> {
    let mut w: Vec<usize> = idx.to_vec();
    let key = |a: &usize, b: &usize| {
        dev.distance[*b]
            .abs()
            .total_cmp(&dev.distance[*a].abs())
            .then(a.cmp(b))
    };
    if w.len() > k && k > 0 {
        w.select_nth_unstable_by(k - 1, key);
    }
    w.truncate(k);
    w.sort_by(key);
    w.into_iter()
        .map(|i| WorstPoint {
            index: i,
            distance: dev.distance[i],
            face: dev.face[i],
        })
        .collect()
}

fn histogram(
    dev: &PointDeviations,
    idx: &[usize],
    overall: &Summary,
    params: &StatsParams,
) -> Histogram {
    let nb = params.histogram_bins;
    let [lo, hi] = match params.histogram_range {
        Some(r) => r,
        None if overall.count == 0 => return Histogram::default(),
        None if overall.max > overall.min => [overall.min, overall.max],
        None => [overall.min - 0.5, overall.min + 0.5],
    };
    let w = (hi - lo) / nb as f64;
    let edges = (0..=nb)
        .map(|k| if k == nb { hi } else { lo + w * k as f64 })
        .collect();
    let mut h = Histogram {
        edges,
        counts: vec![0; nb],
        underflow: 0,
        overflow: 0,
    };
    for &i in idx {
        let d = dev.distance[i];
        if d < lo {
            h.underflow += 1;
        } else if d > hi {
            h.overflow += 1;
        } else {
            let b = (((d - lo) / w) as usize).min(nb - 1);
            h.counts[b] += 1;
        }
    }
    h
}
