//! Statistical (3σ-type) and radius outlier filters (seed 001 §3.2.1).
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::par::ordered_sum;
use crate::local::Neighbourhoods;
use crate::{Error, Progress, Result};

/// Parameters of [`remove_statistical_outliers`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StatisticalParams {
    /// Neighbours in each point's mean distance. Default 20.
    pub k: usize,
    /// Threshold in standard deviations above the mean of the mean distances. Default 2.0.
    pub std_ratio: f64,
}

impl Default for StatisticalParams {
    fn default() -> Self {
        StatisticalParams { k: 20, std_ratio: 2.0 }
    }
}

impl StatisticalParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` = 0 or `std_ratio` not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::param("k", self.k, ">= 1"));
        }
        if !(self.std_ratio.is_finite() && self.std_ratio > 0.0) {
            return Err(Error::param("std_ratio", self.std_ratio, "a finite number > 0"));
        }
        Ok(())
    }
}

/// Statistical outlier removal: `d_i` = mean distance to the `k` nearest neighbours; a point
/// goes when `d_i > μ + std_ratio·σ` over all `d_i` ([`Reason::Statistical`]).
///
/// Catches scattered noise; dense clusters and near-surface outliers pass (see
/// [`super::remove_small_clusters`], [`super::remove_surface_outliers`]).
/// Fewer than 2 points: everything kept.
///
/// ```
/// use asbuilt_core::clean::{remove_statistical_outliers, StatisticalParams};
/// use asbuilt_core::local::{Neighbourhoods, NeighbourParams};
/// use nalgebra::Point3;
/// let mut pts: Vec<_> = (0..15).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
/// pts.push(Point3::new(7.0, 50.0, 0.0));
/// let p = asbuilt_core::Progress::new();
/// let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 3, radius: None }, &p).unwrap();
/// let sel = remove_statistical_outliers(&pts, &nb, &StatisticalParams { k: 3, std_ratio: 2.0 }, &p).unwrap();
/// assert_eq!(sel.kept_count(), 15);
/// assert!(!sel.is_kept(15));
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`StatisticalParams::validate`] or when `nb` holds fewer than
/// `k` neighbours; [`Error::InvalidInput`] when `nb` covers another point count; [`Error::Cancelled`].
pub fn remove_statistical_outliers(
    points: &[Point3<f64>],
    nb: &Neighbourhoods,
    params: &StatisticalParams,
    progress: &Progress,
) -> Result<Selection> {
    params.validate()?;
    let n = points.len();
    nb.require(n, params.k)?;
    let k = params.k.min(nb.k());
    if k == 0 {
        return Ok(Selection::keep_all(n));
    }
    progress.start(n as u64);
    let d = nb.map_knn(k, progress, |i, nbrs| {
        ordered_sum(nbrs.iter().map(|&j| (points[j as usize] - points[i]).norm())) / k as f64
    })?;
    let mean = ordered_sum(d.iter().copied()) / n as f64;
    let var = ordered_sum(d.iter().map(|x| (x - mean) * (x - mean))) / n as f64;
    let limit = mean + params.std_ratio * var.sqrt();
    Ok(Selection { reasons: d.iter().map(|&x| (x > limit).then_some(Reason::Statistical)).collect() })
}

/// Parameters of [`remove_radius_outliers`]; the radius is that of the neighbourhoods given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RadiusParams {
    /// Minimum number of other points within the radius for a point to stay. Default 4.
    pub min_neighbours: usize,
}

impl Default for RadiusParams {
    fn default() -> Self {
        RadiusParams { min_neighbours: 4 }
    }
}

/// Radius outlier removal: a point with fewer than `min_neighbours` other points within the
/// radius of `nb`'s radius lists goes ([`Reason::Radius`]).
///
/// # Errors
/// [`Error::InvalidParam`] named `radius` when `nb` has no radius lists;
/// [`Error::InvalidInput`] when `nb` covers another point count.
pub fn remove_radius_outliers(
    points: &[Point3<f64>],
    nb: &Neighbourhoods,
    params: &RadiusParams,
) -> Result<Selection> {
    nb.require(points.len(), 0)?;
    if nb.radius().is_none() {
        return Err(Error::param("radius", "none", "neighbourhoods built with a radius (NeighbourParams::radius)"));
    }
    Ok(Selection {
        reasons: (0..points.len())
            .map(|i| {
                let c = nb.within(i).map_or(0, <[u32]>::len);
                (c < params.min_neighbours).then_some(Reason::Radius)
            })
            .collect(),
    })
}
