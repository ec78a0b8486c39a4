//! Floating clusters: volumetric blobs of points off the surface (birds, cables, people,
//! spray) that the density and residual filters keep because they are dense and connected.
//!
//! A scanned surface is a sheet at the scale of a point's neighbours: a flat or curved face, a
//! fold, a corner, one side of a thin wall seen from both sides, the edge of the scan. Each of
//! them has a plane through the point with all its neighbours on one side, up to the noise:
//! the point lies on the boundary of its neighbours' convex hull. A point inside a blob has
//! neighbours beyond every plane through it. And no plane through a blob point holds half its
//! neighbours within a thin band, as the plane of the sheet does for a surface point, even one
//! that a penetrating blob surrounds. Enclosed points off every sheet that hang together in a
//! group are a blob when the group stays volumetric three neighbour radii out, where a patch of
//! a real scan that is merely noisy (thick at the scale of its neighbours: stereo, grazing
//! range, overlapping layers) turns into a sheet.
//!
//! Limits, measured (rust/synth/tests/clean_floating.rs): blob points within about 1 mm of the
//! surface they cross stay (about 2 % of a blob of σ 15 mm whose centre is 10 mm off; 0.5 mm is
//! 5 noise σ there); a blob as dense as the surface that fills a bore of a small part takes some
//! of the bore's wall with it; dense vegetation (an aerial scan's tree crowns) is volumetric and
//! goes.
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::{median_in_place, plane_of, Neighbourhoods};
use crate::{Error, Progress, Result};

/// Parameters of [`remove_floating_clusters`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FloatingParams {
    /// Neighbours each point is judged among (the point itself excluded), 8–64. Default 20.
    pub k: usize,
    /// Depth a point must lie inside its neighbours' hull to be enclosed: this fraction of the
    /// neighbourhood's RMS radius (at least `noise_ratio` × the scan's noise). Default 0.2.
    pub margin: f64,
    /// Half-width of the band that makes a sheet: a plane through the point with half its
    /// neighbours within this fraction of the RMS radius (at least `noise_ratio` × the noise)
    /// of it. Default 0.1.
    pub band: f64,
    /// Floor of `margin` and `band` in units of the scan's noise (the median robust scale of
    /// the residuals to the plane of the 10 nearest neighbours). Default 2: a band of 2 σ holds
    /// 95 % of a noisy sheet's points, and 2 σ is about the largest of 20 noise values.
    pub noise_ratio: f64,
    /// Fewest connected enclosed points that make a floating cluster. Default 40.
    pub min_points: usize,
}

impl Default for FloatingParams {
    fn default() -> Self {
        FloatingParams { k: 20, margin: 0.2, band: 0.1, noise_ratio: 2.0, min_points: 40 }
    }
}

impl FloatingParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` outside 8..=64, `margin` or `band` not in (0, 1),
    /// `noise_ratio` not finite and >= 0, or `min_points` = 0.
    pub fn validate(&self) -> Result<()> {
        if !(MIN_K..=MAX_K).contains(&self.k) {
            return Err(Error::param("k", self.k, format!("{MIN_K}..={MAX_K} neighbours")));
        }
        if !(self.margin > 0.0 && self.margin < 1.0) {
            return Err(Error::param("margin", self.margin, "a fraction in (0, 1) of the neighbourhood's radius"));
        }
        if !(self.band > 0.0 && self.band < 1.0) {
            return Err(Error::param("band", self.band, "a fraction in (0, 1) of the neighbourhood's radius"));
        }
        if !(self.noise_ratio.is_finite() && self.noise_ratio >= 0.0) {
            return Err(Error::param("noise_ratio", self.noise_ratio, "a finite number >= 0"));
        }
        if self.min_points == 0 {
            return Err(Error::param("min_points", 0, ">= 1"));
        }
        Ok(())
    }
}

const MIN_K: usize = 8;
const MAX_K: usize = 64;
/// Stack buffer of the usual k.
const SMALL_K: usize = 24;
/// Planes through the point are spanned by pairs of its `PAIR_NEIGHBOURS` nearest neighbours
/// (66 planes): a sheet's plane, a fold's faces and a thin wall's side each pass through the
/// point and two of its nearest neighbours.
const PAIR_NEIGHBOURS: usize = 12;
/// Neighbours of the noise estimate (few, so that curvature and the far side of a thin wall
/// stay out of it).
const NOISE_K: usize = 10;
/// Points sampled for the noise estimate.
const NOISE_SAMPLES: usize = 20_000;
/// Rounds of growth from the enclosed cores into the blobs' shells.
const GROWTH_ROUNDS: usize = 16;
/// Points of a group whose wide neighbourhood is measured.
const WIDE_SAMPLES: usize = 24;
/// Least median surface variation (λ3 / Σλ) of a group's wide neighbourhoods: an isotropic
/// cloud has 1/3 (a gaussian blob's, skewed towards its centre, 0.22–0.25); a sheet's falls as
/// its neighbourhood grows past the noise (a noisy patch of a real scan, thick at the scale of
/// its neighbours, fell to 0.03–0.16 three hops out).
const WIDE_VARIATION: f64 = 0.18;
/// kNN hops of a wide neighbourhood (about three times the neighbours' radius).
const WIDE_HOPS: usize = 3;

/// The scan's noise: median over up to [`NOISE_SAMPLES`] points spread over the input of the
/// robust scale (1.4826 × MAD) of their [`NOISE_K`] nearest neighbours' residuals to their plane.
fn noise_scale(points: &[Point3<f64>], nb: &Neighbourhoods) -> f64 {
    let n = points.len();
    let m = n.min(NOISE_SAMPLES);
    let mut scales: Vec<f64> = (0..m)
        .filter_map(|s| {
            let nbrs = nb.knn_first(s * n / m, NOISE_K);
            if nbrs.len() < 3 {
                return None;
            }
            let (c, cov) = moments(points, nbrs);
            let (normal, _, degenerate) = plane_of(cov);
            if degenerate {
                return Some(0.0);
            }
            let mut r: Vec<f64> = nbrs.iter().map(|&j| (points[j as usize].coords - c).dot(&normal).abs()).collect();
            Some(1.4826 * median_in_place(&mut r))
        })
        .collect();
    median_in_place(&mut scales)
}

/// Centroid and covariance of `points[nbrs]`.
fn moments(points: &[Point3<f64>], nbrs: &[u32]) -> (Vector3<f64>, Matrix3<f64>) {
    let m = nbrs.len() as f64;
    let c = nbrs.iter().fold(Vector3::zeros(), |a, &j| a + points[j as usize].coords) / m;
    let cov = nbrs.iter().fold(Matrix3::zeros(), |a, &j| {
        let d = points[j as usize].coords - c;
        a + d * d.transpose()
    }) / m;
    (c, cov)
}

/// What the neighbourhood of one point says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Verdict {
    /// Enclosed (beyond every plane through the point lies a neighbour, on both sides, by
    /// the margin) and on no sheet.
    floating: bool,
    /// Whether some plane through the point holds half its neighbours within the band, when
    /// the test got that far.
    sheet: Option<bool>,
}

/// Judges point `i` among its neighbours `nbrs`; `floor` is `noise_ratio` × the noise.
/// `sheet_only`: decide only whether the point is on a sheet (for the growth); otherwise stop
/// as soon as the point is plainly not floating.
fn judge(points: &[Point3<f64>], i: usize, nbrs: &[u32], params: &FloatingParams, floor: f64, sheet_only: bool) -> Verdict {
    // The neighbours' offsets on the stack, in a buffer of the default k's size where it fits.
    if nbrs.len() <= SMALL_K {
        judge_in(&mut [Vector3::zeros(); SMALL_K][..nbrs.len()], points, i, nbrs, params, floor, sheet_only)
    } else {
        judge_in(&mut [Vector3::zeros(); MAX_K][..nbrs.len()], points, i, nbrs, params, floor, sheet_only)
    }
}

/// [`judge`] with a scratch buffer of `nbrs.len()` offsets.
fn judge_in(
    q: &mut [Vector3<f64>],
    points: &[Point3<f64>],
    i: usize,
    nbrs: &[u32],
    params: &FloatingParams,
    floor: f64,
    sheet_only: bool,
) -> Verdict {
    let k = nbrs.len();
    let p = points[i];
    let (mut sum, mut sum2) = (Vector3::zeros(), 0.0);
    for (slot, &j) in q.iter_mut().zip(nbrs) {
        *slot = points[j as usize] - p;
        sum += *slot;
        sum2 += slot.norm_squared();
    }
    let q = &*q;
    let mean = sum / k as f64;
    // RMS distance of the neighbours from their centroid.
    let rho = (sum2 / k as f64 - mean.norm_squared()).max(0.0).sqrt();
    let tau = (params.margin * rho).max(floor);
    let beta = (params.band * rho).max(floor);
    let need = k.div_ceil(2);
    let (mut depth, mut held) = (usize::MAX, 0);
    let mut settled = |u: &Vector3<f64>| {
        let (d, h) = side_counts(q, u, tau, beta);
        depth = depth.min(d);
        held = held.max(h);
        held >= need || (depth == 0 && !sheet_only)
    };
    let plane = |a: usize, b: usize| {
        let u = q[a].cross(&q[b]);
        let len = u.norm();
        (len > 1e-12 * q[a].norm() * q[b].norm()).then(|| u / len)
    };
    // The plane parallel to the neighbours' PCA plane settles a sheet, flat or curved; the
    // plane facing their centroid a fold and the side of a thin wall (whose far side, within
    // the neighbourhood, turns the PCA plane across the wall).
    let cov = q.iter().fold(Matrix3::zeros(), |a, v| a + v * v.transpose()) / k as f64 - mean * mean.transpose();
    let (normal, _, degenerate) = plane_of(cov);
    if degenerate {
        // Collinear or coincident neighbours: a line is no blob.
        return Verdict { floating: false, sheet: Some(true) };
    }
    let mut done = settled(&normal) || (mean.norm() > 0.0 && settled(&mean.normalize()));
    let pairs = PAIR_NEIGHBOURS.min(k);
    'planes: for a in 0..pairs {
        for b in a + 1..pairs {
            if done {
                break 'planes;
            }
            if let Some(u) = plane(a, b) {
                done = settled(&u);
            }
        }
    }
    let sheet = held >= need;
    // Without `done` every plane was tried: the sheet flag is final.
    Verdict { floating: depth > 0 && !sheet, sheet: (sheet || !done).then_some(sheet) }
}

/// Scratch of [`Wide::variation`].
struct Wide {
    mark: Vec<bool>,
    list: Vec<u32>,
}

impl Wide {
    /// Surface variation (λ3 / Σλ) of the points within [`WIDE_HOPS`] kNN hops of `i`.
    fn variation(&mut self, points: &[Point3<f64>], nb: &Neighbourhoods, k: usize, i: usize) -> f64 {
        self.list.clear();
        self.list.push(i as u32);
        self.mark[i] = true;
        let mut from = 0;
        for _ in 0..WIDE_HOPS {
            let to = self.list.len();
            for at in from..to {
                for &j in nb.knn_first(self.list[at] as usize, k) {
                    if !self.mark[j as usize] {
                        self.mark[j as usize] = true;
                        self.list.push(j);
                    }
                }
            }
            from = to;
        }
        for &j in &self.list {
            self.mark[j as usize] = false;
        }
        let (_, cov) = moments(points, &self.list);
        plane_of(cov).1
    }
}

/// For the plane through the origin with unit normal `u`: the fewer of the points beyond `tau`
/// on either side, and the points within `beta` of it.
fn side_counts(q: &[Vector3<f64>], u: &Vector3<f64>, tau: f64, beta: f64) -> (usize, usize) {
    let (mut up, mut down, mut held) = (0, 0, 0);
    for v in q {
        let d = v.dot(u);
        up += usize::from(d > tau);
        down += usize::from(d < -tau);
        held += usize::from(d.abs() <= beta);
    }
    (up.min(down), held)
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

/// Removes floating clusters ([`Reason::FloatingCluster`]): connected groups (through the kNN
/// lists) of at least `min_points` points that are enclosed by their neighbours and on no
/// sheet and that stay volumetric at a wider scale, grown into their shells: a point on no
/// sheet joins a cluster when half its neighbours belong to it.
///
/// A point is enclosed when every plane through it (the plane parallel to its neighbours' PCA
/// plane, the plane facing their centroid, and the planes through it and two of its 12 nearest
/// neighbours) has a neighbour farther than `margin` × the neighbourhood's RMS radius on each
/// side; it is on a sheet when one of those planes holds half its neighbours within `band` ×
/// that radius. Both lengths are at least `noise_ratio` × the scan's noise, so that a noisy
/// sheet stays a sheet. A group is volumetric when the median surface variation (λ3 / Σλ) of
/// the points within three kNN hops of 24 of its points is at least 0.18 (an isotropic cloud:
/// 1/3). Isolated enclosed points (a concave corner, a countersink's rim) are left alone.
///
/// Cost: one pass over the kNN lists; the plane tests only where the neighbourhood is not
/// plainly flat (O(66 k) each); the rest is in proportion to the clusters.
///
/// ```
/// use asbuilt_core::clean::{remove_floating_clusters, FloatingParams};
/// use asbuilt_core::local::{NeighbourParams, Neighbourhoods};
/// use asbuilt_core::Progress;
/// use nalgebra::Point3;
/// // A plane of 30 x 30 points at spacing 1, and 300 points of a blob 10 above it.
/// let mut pts: Vec<_> = (0..900).map(|i| Point3::new((i % 30) as f64, (i / 30) as f64, 0.0)).collect();
/// let mut s = 7u64;
/// let mut u = || { s = s.wrapping_mul(6364136223846793005).wrapping_add(1); (s >> 11) as f64 / (1u64 << 53) as f64 };
/// for _ in 0..300 {
///     let mut g = || 2.0 * (u() + u() + u() - 1.5);
///     pts.push(Point3::new(15.0 + g(), 15.0 + g(), 10.0 + g()));
/// }
/// let p = Progress::new();
/// let nb = Neighbourhoods::build(&pts, &NeighbourParams::default(), &p).unwrap();
/// let sel = remove_floating_clusters(&pts, &nb, &FloatingParams::default(), &p).unwrap();
/// assert!((0..900).all(|i| sel.is_kept(i)));
/// assert!((900..1200).filter(|&i| !sel.is_kept(i)).count() >= 280);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`FloatingParams::validate`] or when `nb` holds fewer than `k`
/// neighbours; [`Error::InvalidInput`] when `nb` covers another point count; [`Error::Cancelled`].
pub fn remove_floating_clusters(
    points: &[Point3<f64>],
    nb: &Neighbourhoods,
    params: &FloatingParams,
    progress: &Progress,
) -> Result<Selection> {
    params.validate()?;
    let n = points.len();
    nb.require(n, params.k)?;
    let k = params.k.min(nb.k());
    if k < MIN_K {
        return Ok(Selection::keep_all(n));
    }
    progress.start(n as u64);
    let floor = params.noise_ratio * noise_scale(points, nb);
    let verdicts = nb.map_knn(k, progress, |i, nbrs| judge(points, i, nbrs, params, floor, false))?;
    let floating: Vec<bool> = verdicts.iter().map(|v| v.floating).collect();

    // Connected floating points; groups of min_points or more are cluster cores.
    let mut parent: Vec<u32> = (0..n as u32).collect();
    let members: Vec<usize> = (0..n).filter(|&i| floating[i]).collect();
    for &i in &members {
        for &j in nb.knn_first(i, k) {
            if floating[j as usize] {
                let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
                if a != b {
                    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                    parent[hi as usize] = lo;
                }
            }
        }
    }
    let mut size = vec![0u32; n];
    for &i in &members {
        let r = find(&mut parent, i as u32) as usize;
        size[r] += 1;
    }
    // Groups of min_points or more that stay volumetric at a wider scale are cluster cores.
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> = std::collections::BTreeMap::new();
    for &i in &members {
        let r = find(&mut parent, i as u32) as usize;
        if size[r] as usize >= params.min_points {
            groups.entry(r).or_default().push(i);
        }
    }
    let mut cluster = vec![false; n];
    if groups.is_empty() {
        return Ok(Selection::keep_all(n));
    }
    let mut wide = Wide { mark: vec![false; n], list: Vec::new() };
    for group in groups.values() {
        progress.check()?;
        let step = group.len().div_ceil(WIDE_SAMPLES);
        let mut variation: Vec<f64> = group.iter().step_by(step).map(|&i| wide.variation(points, nb, k, i)).collect();
        if median_in_place(&mut variation) >= WIDE_VARIATION {
            for &i in group {
                cluster[i] = true;
            }
        }
    }
    if !cluster.iter().any(|&c| c) {
        return Ok(Selection::keep_all(n));
    }

    // Growth into the shells, in rounds on a frozen copy (so the result has no order), over
    // the points next to the cluster (in a cluster point's kNN list).
    let mut sheet: Vec<Option<bool>> = verdicts.iter().map(|v| v.sheet).collect();
    let need = k.div_ceil(2);
    let next_to = |added: &[usize], cluster: &[bool]| -> Vec<usize> {
        let mut seen = vec![false; n];
        let mut out = Vec::new();
        for &j in added {
            for &i in nb.knn_first(j, k) {
                let i = i as usize;
                if !cluster[i] && !seen[i] {
                    seen[i] = true;
                    out.push(i);
                }
            }
        }
        out.sort_unstable();
        out
    };
    let mut added: Vec<usize> = (0..n).filter(|&i| cluster[i]).collect();
    for _ in 0..GROWTH_ROUNDS {
        progress.check()?;
        let candidates = next_to(&added, &cluster);
        let joins: Vec<usize> = candidates
            .into_iter()
            .filter(|&i| nb.knn_first(i, k).iter().filter(|&&j| cluster[j as usize]).count() >= need)
            .filter(|&i| {
                !*sheet[i].get_or_insert_with(|| judge(points, i, nb.knn_first(i, k), params, floor, true).sheet.unwrap_or(true))
            })
            .collect();
        if joins.is_empty() {
            break;
        }
        for &i in &joins {
            cluster[i] = true;
        }
        added = joins;
    }
    Ok(Selection { reasons: cluster.iter().map(|&c| c.then_some(Reason::FloatingCluster)).collect() })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::local::NeighbourParams;

    /// A 40 x 40 plane at spacing 1 with a dense gaussian-like blob 10 above it.
    fn plane_and_blob() -> (Vec<Point3<f64>>, usize) {
        let mut pts: Vec<Point3<f64>> =
            (0..1600).map(|i| Point3::new((i % 40) as f64, (i / 40) as f64, 0.0)).collect();
        let plane = pts.len();
        let mut s = 99u64;
        let mut u = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let g = Vector3::new(u() + u() + u() - 1.5, u() + u() + u() - 1.5, u() + u() + u() - 1.5) * 2.0;
            pts.push(Point3::new(20.0, 20.0, 10.0) + g);
        }
        (pts, plane)
    }

    #[test]
    fn a_blob_goes_and_the_plane_stays() {
        let (pts, plane) = plane_and_blob();
        let nb = Neighbourhoods::build(&pts, &NeighbourParams::default(), &Progress::new()).unwrap();
        let sel = remove_floating_clusters(&pts, &nb, &FloatingParams::default(), &Progress::new()).unwrap();
        assert_eq!((0..plane).filter(|&i| !sel.is_kept(i)).count(), 0);
        let gone = (plane..pts.len()).filter(|&i| !sel.is_kept(i)).count();
        assert!(gone >= 290, "{gone} of 300");
    }

    #[test]
    fn bad_parameters_name_themselves() {
        for (p, name) in [
            (FloatingParams { k: 4, ..Default::default() }, "k"),
            (FloatingParams { margin: 0.0, ..Default::default() }, "margin"),
            (FloatingParams { band: f64::NAN, ..Default::default() }, "band"),
            (FloatingParams { noise_ratio: -1.0, ..Default::default() }, "noise_ratio"),
            (FloatingParams { min_points: 0, ..Default::default() }, "min_points"),
        ] {
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
