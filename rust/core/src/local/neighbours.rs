//! kNN and radius neighbourhoods, built once per point set and shared by the stages of a run.
use std::num::NonZero;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::par::{map_chunks, map_points};
use crate::{Error, Progress, Result};

/// kd-tree over a point set, answering kNN and radius queries with point indices.
///
/// Results are sorted by distance, ties by index, so they do not depend on the tree layout.
pub struct SpatialIndex {
    tree: ImmutableKdTree<f64, u32, 3, 32>,
    points: Vec<[f64; 3]>,
}

impl std::fmt::Debug for SpatialIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpatialIndex").field("len", &self.points.len()).finish()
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
    /// Builds the tree. O(n log n), single-threaded.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if a point is not finite (see [`check_points`]).
    pub fn new(points: &[Point3<f64>]) -> Result<Self> {
        check_points(points)?;
        let points: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&points);
        Ok(SpatialIndex { tree, points })
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when no point is indexed.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The `k` nearest points to `q` as `(index, dist2)`, nearest first, ties by index.
    ///
    /// Fewer than `k` when the set is smaller. Ties at the k-th distance are broken by the tree,
    /// not by index (the distances are exact either way).
    pub fn nearest_n(&self, q: &Point3<f64>, k: usize) -> Vec<(u32, f64)> {
        let Some(k) = NonZero::new(k.min(self.points.len())) else { return Vec::new() };
        let mut v: Vec<(u32, f64)> = self
            .tree
            .nearest_n::<SquaredEuclidean>(&[q.x, q.y, q.z], k)
            .into_iter()
            .map(|nn| (nn.item, nn.distance))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        v
    }

    /// All points within `radius` (inclusive) of `q` as `(index, dist2)`, nearest first, ties by index.
    pub fn within(&self, q: &Point3<f64>, radius: f64) -> Vec<(u32, f64)> {
        if self.points.is_empty() {
            return Vec::new();
        }
        let r2 = radius * radius;
        let mut v: Vec<(u32, f64)> = self
            .tree
            // kiddo's bound may be strict: query a hair wider, then keep `<= r2` exactly.
            .within_unsorted::<SquaredEuclidean>(&[q.x, q.y, q.z], r2 * (1.0 + 1e-12) + f64::MIN_POSITIVE)
            .into_iter()
            .filter(|nn| nn.distance <= r2)
            .map(|nn| (nn.item, nn.distance))
            .collect();
        v.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        v
    }
}

/// Which neighbourhoods to build.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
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

/// kNN lists (flat, `k` per point) and optional radius lists (CSR), indices as `u32`.
///
/// A point's own index is never in its lists. Lists are sorted by distance, ties by index.
/// When the set has `k` points or fewer, every point gets `len - 1` neighbours ([`Self::k`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbourhoods {
    n: usize,
    k: usize,
    knn: Vec<u32>,
    radius: Option<f64>,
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
        progress.start(if params.radius.is_some() { 2 * n as u64 } else { n as u64 });
        let rows = map_chunks(n, progress, |r| {
            let mut out = Vec::with_capacity(r.len() * k);
            for i in r {
                let nn = index.nearest_n(&points[i], k + 1);
                let mut row: Vec<u32> = nn.iter().map(|x| x.0).filter(|&j| j as usize != i).collect();
                row.truncate(k);
                // With more than k+1 coincident points the query may miss `i` itself; the
                // truncation above then keeps k others, which is the defined result.
                out.extend_from_slice(&row);
            }
            out
        })?;
        let mut knn = Vec::with_capacity(n * k);
        for r in rows {
            knn.extend(r);
        }
        let (offsets, within) = match params.radius {
            Some(rad) => radius_lists(index, points, rad, progress)?,
            None => (Vec::new(), Vec::new()),
        };
        Ok(Neighbourhoods { n, k, knn, radius: params.radius, offsets, within })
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
        &self.knn[i * self.k..(i + 1) * self.k]
    }

    /// The first `k` of the kNN list of point `i` (`k <= self.k()`).
    pub fn knn_first(&self, i: usize, k: usize) -> &[u32] {
        &self.knn[i * self.k..i * self.k + k.min(self.k)]
    }

    /// Radius the radius lists were built with, if any.
    pub fn radius(&self) -> Option<f64> {
        self.radius
    }

    /// The radius list of point `i` (nearest first), if radius lists were built.
    pub fn within(&self, i: usize) -> Option<&[u32]> {
        self.radius.map(|_| &self.within[self.offsets[i]..self.offsets[i + 1]])
    }

    /// Checks that these neighbourhoods cover `n` points with at least `k` neighbours each.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if built over another point count; [`Error::InvalidParam`] named
    /// `k` if they hold fewer neighbours than asked while the point set has more.
    pub fn require(&self, n: usize, k: usize) -> Result<()> {
        if self.n != n {
            return Err(Error::input(
                "neighbourhoods",
                format!("built over {} points, used with {n}", self.len()),
            ));
        }
        if k > self.k && self.k < n.saturating_sub(1) {
            return Err(Error::param("k", k, format!("<= {} (the k the neighbourhoods were built with)", self.k)));
        }
        Ok(())
    }
}

/// Radius lists in CSR form (self excluded).
fn radius_lists(
    index: &SpatialIndex,
    points: &[Point3<f64>],
    radius: f64,
    progress: &Progress,
) -> Result<(Vec<usize>, Vec<u32>)> {
    let rows = map_points(points.len(), progress, |i| {
        index.within(&points[i], radius).into_iter().map(|x| x.0).filter(|&j| j as usize != i).collect::<Vec<u32>>()
    })?;
    let mut offsets = Vec::with_capacity(points.len() + 1);
    offsets.push(0);
    let total: usize = rows.iter().map(Vec::len).sum();
    let mut within = Vec::with_capacity(total);
    for r in rows {
        within.extend_from_slice(&r);
        offsets.push(within.len());
    }
    Ok((offsets, within))
}

/// Median distance (mm) from each point to its nearest other point: the scan's point spacing.
///
/// 0 for fewer than two points.
pub fn median_spacing(points: &[Point3<f64>], nb: &Neighbourhoods) -> f64 {
    if nb.k() == 0 {
        return 0.0;
    }
    let mut d: Vec<f64> =
        (0..points.len()).map(|i| (points[nb.knn(i)[0] as usize] - points[i]).norm()).collect();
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
