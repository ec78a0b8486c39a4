//! kNN and radius neighbourhoods, built once per point set and shared by the stages of a run.
use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::batch::Scratch;
use super::kdtree::{Best, KdTree};
use super::par::{concat, fill_rows, map_chunks, map_points};
use crate::{Error, Progress, Result};

/// kd-tree over a point set, answering kNN and radius queries with point indices.
///
/// Results are sorted by distance, ties by index, so they do not depend on the tree layout.
pub struct SpatialIndex {
    tree: KdTree,
}

impl std::fmt::Debug for SpatialIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpatialIndex").field("len", &self.tree.len()).finish()
    }
}

/// Checks that every coordinate is finite and that indices fit in `u32`.
///
/// # Errors
/// [`Error::InvalidInput`] naming the first non-finite point, or a set too large for u32.
pub fn check_points(points: &[Point3<f64>]) -> Result<()> {
    if points.len() >= u32::MAX as usize {
        return Err(Error::input("points", format!("{} points exceed the u32 index range", points.len())));
    }
    if let Some(i) = points.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(Error::input(
            "points",
            format!("point {i} is not finite ({}, {}, {})", points[i].x, points[i].y, points[i].z),
        ));
    }
    Ok(())
}

impl SpatialIndex {
    /// Builds the tree. O(n log n), parallel at the top levels.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if a point is not finite (see [`check_points`]).
    pub fn new(points: &[Point3<f64>]) -> Result<Self> {
        check_points(points)?;
        Ok(SpatialIndex { tree: KdTree::new(points.par_iter().map(|p| [p.x, p.y, p.z])) })
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.tree.len()
    }

    /// True when no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.tree.len() == 0
    }

    /// The `k` nearest points to `q` as `(index, dist2)`, nearest first, ties by index.
    ///
    /// Fewer than `k` when the set is smaller. Of points tied at the k-th distance, the lowest
    /// indices are kept.
    pub fn nearest_n(&self, q: &Point3<f64>, k: usize) -> Vec<(u32, f64)> {
        let mut best = Best::new(k);
        self.tree.nearest(&[q.x, q.y, q.z], k, usize::MAX, &mut best);
        best.id.iter().copied().zip(best.d2.iter().copied()).collect()
    }

    /// The nearest point to `q` within `radius` (inclusive) as `(index, dist2)`, ties by index;
    /// `None` when there is none. Cheap for a query far from every point (ICP correspondences
    /// from a poor start), where [`Self::nearest_n`] visits much of the tree.
    pub fn nearest_within(&self, q: &Point3<f64>, radius: f64) -> Option<(u32, f64)> {
        let mut best = Best::new(1);
        self.tree.nearest_bounded(&[q.x, q.y, q.z], 1, usize::MAX, radius * radius, &mut best);
        best.id.first().copied().zip(best.d2.first().copied())
    }

    /// The `k` nearest points to `q` within `radius` (inclusive) as `(index, dist2)`, nearest
    /// first: fewer (maybe none) when fewer lie that close. Cheap for a query far from the data.
    pub fn nearest_n_within(&self, q: &Point3<f64>, k: usize, radius: f64) -> Vec<(u32, f64)> {
        let mut best = Best::new(k);
        self.tree.nearest_bounded(&[q.x, q.y, q.z], k, usize::MAX, radius * radius, &mut best);
        best.id.iter().copied().zip(best.d2.iter().copied()).collect()
    }

    /// All points within `radius` (inclusive) of `q` as `(index, dist2)`, nearest first, ties by index.
    pub fn within(&self, q: &Point3<f64>, radius: f64) -> Vec<(u32, f64)> {
        let mut v = Vec::new();
        self.tree.within(&[q.x, q.y, q.z], radius * radius, usize::MAX, &mut v);
        v.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v.into_iter().map(|(d, i)| (i, d)).collect()
    }
}

/// Which neighbourhoods to build.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NeighbourParams {
    /// Neighbours per point, the point itself excluded. Default 20.
    pub k: usize,
    /// Radius (mm) of the fixed-radius neighbourhoods; `None` (default) builds none.
    pub radius: Option<f64>,
}

impl Default for NeighbourParams {
    fn default() -> Self {
        NeighbourParams { k: 20, radius: None }
    }
}

impl NeighbourParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` = 0 or a radius that is not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::param("k", self.k, ">= 1"));
        }
        if let Some(r) = self.radius {
            if !(r.is_finite() && r > 0.0) {
                return Err(Error::param("radius", r, "a finite radius > 0 mm"));
            }
        }
        Ok(())
    }
}

/// Most kNN list entries (n × k, 4 bytes each: 2 GB): a k set by the user beyond any filter's
/// use (k = 1e9 took every other point as a neighbour of each, n² of them).
const MAX_KNN_ENTRIES: f64 = 5e8;

/// kNN lists (flat, `k` per point) and optional radius lists (CSR), indices as `u32`.
///
/// A point's own index is never in its lists. Lists are sorted by distance, ties by index.
/// When the set has `k` points or fewer, every point gets `len - 1` neighbours ([`Self::k`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbourhoods {
    n: usize,
    k: usize,
    /// The kNN lists in the tree's order of the points (as they were searched), and the row
    /// of each point: written in place by the searches instead of copied to the points' order.
    knn: Vec<u32>,
    row: Vec<u32>,
    /// The point of each row (the inverse of `row`).
    point_of_row: Vec<u32>,
    radius: Option<f64>,
    /// The radius lists, in CSR form over the same rows.
    offsets: Vec<usize>,
    within: Vec<u32>,
}

impl Neighbourhoods {
    /// Builds kNN (and, if asked, radius) neighbourhoods of `points`, in parallel.
    ///
    /// O(n log n + n k log k); memory 4 k bytes per point, plus 4 bytes per radius neighbour.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] from [`NeighbourParams::validate`]; [`Error::InvalidInput`] for a
    /// non-finite point; [`Error::Cancelled`].
    pub fn build(points: &[Point3<f64>], params: &NeighbourParams, progress: &Progress) -> Result<Self> {
        params.validate()?;
        let index = SpatialIndex::new(points)?;
        Self::build_with(&index, points, params, progress)
    }

    /// As [`Self::build`] with an index already built over the same `points`.
    ///
    /// # Errors
    /// As [`Self::build`].
    pub fn build_with(
        index: &SpatialIndex,
        points: &[Point3<f64>],
        params: &NeighbourParams,
        progress: &Progress,
    ) -> Result<Self> {
        params.validate()?;
        if index.len() != points.len() {
            return Err(Error::input("neighbourhoods", "index and points differ in length"));
        }
        let n = points.len();
        let k = params.k.min(n.saturating_sub(1));
        if n as f64 * k as f64 > MAX_KNN_ENTRIES {
            return Err(Error::param(
                "k",
                params.k,
                format!("at most {:.0} for these {n} points (n × k <= {MAX_KNN_ENTRIES:.0e} list entries)", MAX_KNN_ENTRIES / n as f64),
            ));
        }
        progress.start(n as u64);
        let tree = &index.tree;
        // Queries run in tree order (neighbouring queries share their tree paths and leaves).
        let row = tree.slots_of_ids();
        let Some(rad) = params.radius else {
            let knn = fill_rows(n, k, progress, <(Scratch, Vec<u32>)>::default, |(sc, buf), r, dst| {
                buf.clear();
                tree.knn_slots(r, k, sc, buf);
                dst.copy_from_slice(buf);
            })?;
            return Ok(Neighbourhoods { n, k, knn, row, point_of_row: tree.ids.clone(), radius: None, offsets: Vec::new(), within: Vec::new() });
        };
        let rows = map_chunks(n, progress, |r| {
            let (mut ids, mut lens) = (Vec::new(), Vec::with_capacity(r.len()));
            tree.within_slots(r.clone(), rad, &mut Scratch::default(), &mut ids, &mut lens);
            // Both lists are sorted by (dist2, index): a radius list of k or more starts with
            // the kNN list. Only the points with fewer neighbours in the radius need a search.
            let mut knn = Vec::with_capacity(r.len() * k);
            let mut best = Best::new(k);
            let mut a = 0;
            for (s, &l) in r.zip(&lens) {
                let l = l as usize;
                if l >= k {
                    knn.extend_from_slice(&ids[a..a + k]);
                } else {
                    tree.nearest(tree.point(s), k, s, &mut best);
                    knn.extend_from_slice(&best.id);
                }
                a += l;
            }
            (knn, (ids, lens))
        })?;
        // Radius lists in CSR form, in tree order as the kNN lists.
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        for (_, (_, lens)) in &rows {
            for &l in lens {
                offsets.push(offsets[offsets.len() - 1] + l as usize);
            }
        }
        let knn = concat(&rows.iter().map(|(knn, _)| &knn[..]).collect::<Vec<_>>());
        let within = concat(&rows.iter().map(|(_, (ids, _))| &ids[..]).collect::<Vec<_>>());
        Ok(Neighbourhoods { n, k, knn, row, point_of_row: tree.ids.clone(), radius: params.radius, offsets, within })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when built over no point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Neighbours per point in the kNN lists (`min(params.k, len - 1)`).
    pub fn k(&self) -> usize {
        self.k
    }

    /// The kNN list of point `i`, nearest first.
    pub fn knn(&self, i: usize) -> &[u32] {
        let a = self.row[i] as usize * self.k;
        &self.knn[a..a + self.k]
    }

    /// `f(i, first k of the kNN list of i)` for every point `i`, in parallel (fixed chunks), in
    /// the points' order. The calls run in the lists' order: a pass in the points' order would
    /// jump between lists, one cache miss each.
    ///
    /// # Errors
    /// [`Error::Cancelled`].
    pub(crate) fn map_knn<T, F>(&self, k: usize, progress: &Progress, f: F) -> Result<Vec<T>>
    where
        T: Clone + Send + Sync,
        F: Fn(usize, &[u32]) -> T + Sync,
    {
        let kk = k.min(self.k);
        let by_row = map_points(self.n, progress, |r| {
            let a = r * self.k;
            f(self.point_of_row[r] as usize, &self.knn[a..a + kk])
        })?;
        Ok(self.row.par_iter().map(|&r| by_row[r as usize].clone()).collect())
    }

    /// The first `k` of the kNN list of point `i` (`k <= self.k()`).
    pub fn knn_first(&self, i: usize, k: usize) -> &[u32] {
        let a = self.row[i] as usize * self.k;
        &self.knn[a..a + k.min(self.k)]
    }

    /// Radius the radius lists were built with, if any.
    pub fn radius(&self) -> Option<f64> {
        self.radius
    }

    /// The radius list of point `i` (nearest first), if radius lists were built.
    pub fn within(&self, i: usize) -> Option<&[u32]> {
        let s = self.row[i] as usize;
        self.radius.map(|_| &self.within[self.offsets[s]..self.offsets[s + 1]])
    }

    /// Checks that these neighbourhoods cover `n` points with at least `k` neighbours each.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if built over another point count; [`Error::InvalidParam`] named
    /// `k` if they hold fewer neighbours than asked while the point set has more.
    pub fn require(&self, n: usize, k: usize) -> Result<()> {
        if self.n != n {
            return Err(Error::input("neighbourhoods", format!("built over {} points, used with {n}", self.len())));
        }
        if k > self.k && self.k < n.saturating_sub(1) {
            return Err(Error::param("k", k, format!("<= {} (the k the neighbourhoods were built with)", self.k)));
        }
        Ok(())
    }
}

/// Median distance (mm) from each point to its nearest other point: the scan's point spacing.
///
/// 0 for fewer than two points.
pub fn median_spacing(points: &[Point3<f64>], nb: &Neighbourhoods) -> f64 {
    if nb.k() == 0 {
        return 0.0;
    }
    let mut d: Vec<f64> = (0..points.len()).map(|i| (points[nb.knn(i)[0] as usize] - points[i]).norm()).collect();
    median_in_place(&mut d)
}

/// Median of a slice (reorders it); 0 for an empty slice. The upper median for even lengths.
pub(crate) fn median_in_place(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    let (_, x, _) = v.select_nth_unstable_by(m, |a, b| a.total_cmp(b));
    *x
}
