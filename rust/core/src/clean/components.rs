//! Removal of small connected clusters (drift and isolated noise of seed 000).
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::Neighbourhoods;
use crate::{Error, Result};

/// Parameters of [`remove_small_clusters`]; points link when closer than the radius of the
/// neighbourhoods given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClusterParams {
    /// Clusters with fewer points than this go. Default 20.
    pub min_points: usize,
    /// Clusters smaller than this fraction of the largest cluster go. Default 0.01.
    pub min_fraction: f64,
}

impl Default for ClusterParams {
    fn default() -> Self {
        ClusterParams { min_points: 20, min_fraction: 0.01 }
    }
}

impl ClusterParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `min_fraction` outside [0, 1].
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.min_fraction) {
            return Err(Error::param("min_fraction", self.min_fraction, "a fraction in [0, 1]"));
        }
        Ok(())
    }
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

/// Connected clusters of the radius graph: cluster label per point (labels numbered by the
/// lowest index in each cluster) and the size of each cluster.
///
/// # Errors
/// [`Error::InvalidParam`] named `radius` when `nb` has no radius lists.
pub fn connected_clusters(nb: &Neighbourhoods) -> Result<(Vec<u32>, Vec<usize>)> {
    clusters_among(nb, None)
}

/// [`connected_clusters`] of the graph's points where `alive` is true (all when `None`): the
/// radius graph of a subset is the full graph's restricted to it. Dead points get label
/// `u32::MAX`.
fn clusters_among(nb: &Neighbourhoods, alive: Option<&[bool]>) -> Result<(Vec<u32>, Vec<usize>)> {
    if nb.radius().is_none() {
        return Err(Error::param("radius", "none", "neighbourhoods built with a radius (NeighbourParams::radius)"));
    }
    let n = nb.len();
    let live = |i: usize| alive.is_none_or(|a| a[i]);
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for i in (0..n).filter(|&i| live(i)) {
        for &j in nb.within(i).unwrap_or(&[]) {
            if !live(j as usize) {
                continue;
            }
            let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j));
            if a != b {
                // Root at the lower index: labels then do not depend on the union order.
                let (lo, hi) = if a < b { (a, b) } else { (b, a) };
                parent[hi as usize] = lo;
            }
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut sizes = Vec::new();
    for i in (0..n).filter(|&i| live(i)) {
        let r = find(&mut parent, i as u32) as usize;
        if label[r] == u32::MAX {
            label[r] = sizes.len() as u32;
            sizes.push(0);
        }
        label[i] = label[r];
        sizes[label[i] as usize] += 1;
    }
    Ok((label, sizes))
}

/// [`remove_small_clusters`] of the points of `nb` where `alive` is true, on neighbourhoods
/// built over a superset of them (exact: see [`clusters_among`]); dead points stay `None`.
pub(crate) fn remove_small_clusters_among(nb: &Neighbourhoods, alive: &[bool], params: &ClusterParams) -> Result<Selection> {
    params.validate()?;
    nb.require(alive.len(), 0)?;
    let (label, sizes) = clusters_among(nb, Some(alive))?;
    Ok(small(&label, &sizes, params))
}

fn small(label: &[u32], sizes: &[usize], params: &ClusterParams) -> Selection {
    let largest = sizes.iter().copied().max().unwrap_or(0);
    let min = (params.min_points as f64).max(params.min_fraction * largest as f64);
    Selection {
        reasons: label
            .iter()
            .map(|&l| (l != u32::MAX && (sizes[l as usize] as f64) < min).then_some(Reason::SmallCluster))
            .collect(),
    }
}

/// Removes the points of connected clusters (radius graph of `nb`) smaller than
/// `max(min_points, min_fraction × largest)` ([`Reason::SmallCluster`]).
///
/// # Errors
/// [`Error::InvalidParam`] from [`ClusterParams::validate`] or named `radius` when `nb` has no
/// radius lists; [`Error::InvalidInput`] when `nb` covers another point count.
pub fn remove_small_clusters(points: &[Point3<f64>], nb: &Neighbourhoods, params: &ClusterParams) -> Result<Selection> {
    params.validate()?;
    nb.require(points.len(), 0)?;
    let (label, sizes) = connected_clusters(nb)?;
    Ok(small(&label, &sizes, params))
}
