//! How far from the design the scan's surface reaches, measured on the scan itself.
//!
//! A fixed band (the old default, 1 mm) silently drops the real surface of any part deformed
//! by more: the centres of bumps become holes the fitted fields bridge flat, and a cast part or
//! seed 000's channel loses most of its data. The band here comes from the distribution of the
//! registered scan's signed distances to the design, with the outliers separated from it by what
//! tells them apart from surface, not by their size:
//!
//! 1. **Coherence.** A surface point's distance agrees with its neighbours' (the deformation is
//!    a smooth field over the spacing); an outlier's does not (near-surface outliers sit among
//!    surface points at another distance, a floating cluster's points scatter over its σ). A
//!    point is coherent when its distance is within `4 σ + 0.1 spacing` of the median of its
//!    neighbours', σ being the scan's noise along the normal measured from the same differences
//!    (robustly: their median absolute value).
//! 2. **Contiguity.** Sorted, the coherent distances of a deformed surface run without a gap
//!    from its lowest to its highest point; a separate object (a target sphere's far cap, a
//!    pipe) lies beyond a gap. From the median outwards, the band ends at the first step wider
//!    than `8 σ` (at least half a spacing), or at the first stray value: one that no
//!    [`SUPPORT`] consecutive values within that gap of each other hold.
//! 3. **Margin.** The noise spreads the outermost surface points by up to ~3 σ past the coherent
//!    ones; the band is widened by that much on each side.
//!
//! Whatever coherent surface still lies beyond the band (targets, clutter, or a real part of
//! the surface) is reported as patches with their extent ([`LeftOut`]), never dropped silently.
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::deviation::ClosestPoint;
use crate::local::Neighbourhoods;

/// Consecutive coherent distances that must fit within the gap for the band to go on: a few
/// stray coherent points (two outliers side by side) do not bridge a gap.
const SUPPORT: usize = 4;
/// Coherent patches beyond the band that are reported one by one (largest first).
const MAX_PATCHES: usize = 10;

/// The signed distances (mm, design frame) a segmentation takes points from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceBand {
    /// Lowest signed distance taken (mm).
    pub lo: f64,
    /// Highest signed distance taken (mm).
    pub hi: f64,
    /// True when measured from the scan (`max_distance` not given), false for `±max_distance`.
    pub from_data: bool,
    /// Noise along the normal measured from neighbour differences (mm; 0 when not measured).
    pub noise: f64,
    /// How far from the design the data were searched (mm).
    pub searched: f64,
    /// Points with a foot on a face within `searched` (measured bands only).
    pub on_faces: usize,
    /// Of those, the ones whose distance agrees with their neighbours'.
    pub coherent: usize,
    /// Coherent points outside the band.
    pub coherent_outside: usize,
    /// The largest coherent patches outside the band (of `min_region` points or more).
    pub left_out: Vec<LeftOut>,
}

/// A patch of coherent surface outside the band: real surface the band still leaves out, or
/// an object that is not the design's (a target, clutter).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeftOut {
    /// Points in the patch.
    pub points: usize,
    /// Range of their signed distances to the design (mm).
    pub distance: [f64; 2],
    /// Centroid (mm, design frame).
    pub centre: [f64; 3],
    /// Diagonal of the bounding box (mm).
    pub extent: f64,
    /// The design face most of its points lie over.
    pub face: u32,
}

impl DistanceBand {
    /// `±max_distance`, as given.
    pub fn fixed(max_distance: f64) -> Self {
        DistanceBand {
            lo: -max_distance,
            hi: max_distance,
            from_data: false,
            noise: 0.0,
            searched: max_distance,
            on_faces: 0,
            coherent: 0,
            coherent_outside: 0,
            left_out: Vec::new(),
        }
    }

    /// True when the signed distance `d` is taken.
    pub fn contains(&self, d: f64) -> bool {
        d >= self.lo && d <= self.hi
    }

    /// The largest distance from the design taken, either side (mm).
    pub fn max_distance(&self) -> f64 {
        self.hi.max(-self.lo)
    }
}

/// How far to search for the design when the band comes from the data: 5 % of the scan's
/// extent, at least 20 spacings. A deformation larger than that is no longer "the part as
/// built" but a wrong registration or another part.
pub(crate) fn search_reach(points: &[Point3<f64>], spacing: f64) -> f64 {
    let (mut lo, mut hi) = (Point3::from([f64::INFINITY; 3]), Point3::from([f64::NEG_INFINITY; 3]));
    for p in points {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    (0.05 * (hi - lo).norm()).max(20.0 * spacing)
}

/// The band measured from `feet` (each point's closest point on the design within `searched`,
/// None beyond) over the kNN lists `nb` (their first `k`); see the module doc. `eligible`
/// says which points could seed a face (foot inside a face, normal check passed); patches of
/// fewer than `min_patch` points are counted but not listed.
#[allow(clippy::too_many_arguments)]
pub(crate) fn measure(
    points: &[Point3<f64>],
    feet: &[Option<ClosestPoint>],
    eligible: &[bool],
    nb: &Neighbourhoods,
    k: usize,
    spacing: f64,
    searched: f64,
    min_patch: usize,
) -> DistanceBand {
    let residual = neighbour_residuals(feet, nb, k);
    let on_faces: Vec<usize> = (0..points.len()).filter(|&i| eligible[i] && residual[i].is_finite()).collect();
    let mut band = DistanceBand { from_data: true, searched, on_faces: on_faces.len(), ..DistanceBand::fixed(searched) };
    if on_faces.is_empty() {
        return band;
    }
    band.noise = noise_of(&on_faces, &residual, k);
    let tolerance = 4.0 * band.noise + 0.1 * spacing;
    let coherent: Vec<bool> = residual.iter().map(|r| r.abs() <= tolerance).collect();
    let mut d: Vec<f64> =
        on_faces.iter().filter(|&&i| coherent[i]).map(|&i| feet[i].as_ref().map_or(0.0, |c| c.distance)).collect();
    band.coherent = d.len();
    if d.is_empty() {
        return band;
    }
    d.sort_unstable_by(f64::total_cmp);
    let gap = (8.0 * band.noise).max(0.5 * spacing);
    let (lo, hi) = contiguous_run(&d, gap);
    let margin = 3.0 * band.noise;
    band.lo = (lo - margin).max(-searched);
    band.hi = (hi + margin).min(searched);
    let outside: Vec<usize> = on_faces
        .iter()
        .copied()
        .filter(|&i| coherent[i] && !band.contains(feet[i].as_ref().map_or(0.0, |c| c.distance)))
        .collect();
    band.coherent_outside = outside.len();
    band.left_out = patches(points, feet, &outside, nb, k, min_patch);
    band
}

/// Per point: its signed distance minus the median of its neighbours' (NaN without a foot or
/// with fewer than half its neighbours footed).
fn neighbour_residuals(feet: &[Option<ClosestPoint>], nb: &Neighbourhoods, k: usize) -> Vec<f64> {
    use rayon::prelude::*;
    (0..feet.len())
        .into_par_iter()
        .map(|i| {
            let Some(c) = &feet[i] else { return f64::NAN };
            let mut near: Vec<f64> =
                nb.knn_first(i, k).iter().filter_map(|&j| feet[j as usize].as_ref().map(|f| f.distance)).collect();
            if 2 * near.len() < k.min(nb.k()) {
                return f64::NAN;
            }
            c.distance - median(&mut near)
        })
        .collect()
}

/// σ along the normal from the residuals of the points `at`: the median absolute residual of a
/// gaussian is 0.674 σ·√(1 + π/2k) (the neighbours' median carries noise of its own).
fn noise_of(at: &[usize], residual: &[f64], k: usize) -> f64 {
    let mut a: Vec<f64> = at.iter().map(|&i| residual[i].abs()).collect();
    median(&mut a) / (0.6745 * (1.0 + std::f64::consts::PI / (2.0 * k as f64)).sqrt())
}

/// The range of sorted `d` reached from its median without crossing a gap: a step wider than
/// `gap`, or onto a value that no [`SUPPORT`] consecutive values within `gap` of each other
/// hold (a stray).
fn contiguous_run(d: &[f64], gap: f64) -> (f64, f64) {
    let n = d.len();
    let s = SUPPORT.min(n);
    let dense: Vec<bool> = (0..=n - s).map(|w| d[w + s - 1] - d[w] <= gap).collect();
    let supported = |j: usize| (j.saturating_sub(s - 1)..=j.min(n - s)).any(|w| dense[w]);
    let step = |a: usize, b: usize| (d[a] - d[b]).abs() <= gap && supported(b);
    let m = n / 2;
    let mut hi = m;
    while hi + 1 < n && step(hi, hi + 1) {
        hi += 1;
    }
    let mut lo = m;
    while lo > 0 && step(lo, lo - 1) {
        lo -= 1;
    }
    (d[lo], d[hi])
}

/// Connected patches (over the kNN graph) of the points `outside` with `min_patch` points or
/// more, largest first.
fn patches(
    points: &[Point3<f64>],
    feet: &[Option<ClosestPoint>],
    outside: &[usize],
    nb: &Neighbourhoods,
    k: usize,
    min_patch: usize,
) -> Vec<LeftOut> {
    let mut member = vec![false; points.len()];
    for &i in outside {
        member[i] = true;
    }
    let mut seen = vec![false; points.len()];
    let mut out = Vec::new();
    for &s in outside {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut stack = vec![s];
        let mut patch = Vec::new();
        while let Some(i) = stack.pop() {
            patch.push(i);
            for &j in nb.knn_first(i, k) {
                let j = j as usize;
                if member[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if patch.len() >= min_patch {
            out.push(describe(points, feet, &patch));
        }
    }
    out.sort_by(|a, b| b.points.cmp(&a.points));
    out.truncate(MAX_PATCHES);
    out
}

fn describe(points: &[Point3<f64>], feet: &[Option<ClosestPoint>], patch: &[usize]) -> LeftOut {
    let (mut lo, mut hi) = (Point3::from([f64::INFINITY; 3]), Point3::from([f64::NEG_INFINITY; 3]));
    let mut sum = nalgebra::Vector3::zeros();
    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut faces: Vec<u32> = Vec::with_capacity(patch.len());
    for &i in patch {
        let p = &points[i];
        lo = lo.inf(p);
        hi = hi.sup(p);
        sum += p.coords;
        if let Some(c) = &feet[i] {
            range = [range[0].min(c.distance), range[1].max(c.distance)];
            faces.push(c.face);
        }
    }
    faces.sort_unstable();
    let face = faces
        .chunk_by(|a, b| a == b)
        .max_by_key(|run| run.len())
        .map_or(0, |run| run[0]);
    let c = sum / patch.len() as f64;
    LeftOut { points: patch.len(), distance: range, centre: [c.x, c.y, c.z], extent: (hi - lo).norm(), face }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

#[cfg(test)]
mod tests {
    use super::contiguous_run;

    #[test]
    fn the_run_stops_at_a_gap_and_not_before() {
        // A dense surface from -1 to 2, a lump at 10–11 beyond a gap.
        let mut d: Vec<f64> = (0..=3000).map(|i| -1.0 + i as f64 * 1e-3).collect();
        d.extend((0..100).map(|i| 10.0 + i as f64 * 0.01));
        let (lo, hi) = contiguous_run(&d, 0.5);
        assert!((lo + 1.0).abs() < 1e-9 && (hi - 2.0).abs() < 1e-9, "{lo} {hi}");
    }

    #[test]
    fn a_few_stray_values_do_not_bridge_a_gap() {
        let mut d: Vec<f64> = (0..=1000).map(|i| i as f64 * 1e-3).collect();
        d.extend([1.4, 1.8, 2.2, 2.6, 3.0]); // strays 0.4 apart, within the gap one by one
        d.extend((0..100).map(|i| 3.3 + i as f64 * 1e-3));
        let (_, hi) = contiguous_run(&d, 0.5);
        assert!(hi < 1.5, "{hi}");
    }
}
