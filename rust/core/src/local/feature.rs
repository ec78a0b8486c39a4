//! Feature degree and feature points (seed 001 eq. 3–5).
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::neighbours::Neighbourhoods;
use super::par::{map_points, ordered_sum};
use crate::{Error, Progress, Result};

/// Parameters of [`feature_degree`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureParams {
    /// Neighbours in the average of eq. 3. Default 20.
    pub k: usize,
}

impl Default for FeatureParams {
    fn default() -> Self {
        FeatureParams { k: 20 }
    }
}

impl FeatureParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` = 0.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::param("k", self.k, ">= 1"));
        }
        Ok(())
    }
}

/// Feature degrees and the feature points they select.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureDegree {
    /// σ_i = (1/k) Σ_j |n_ij · n_i| (seed 001 eq. 3), in [0, 1]; 1 on a plane, lower at edges.
    pub sigma: Vec<f64>,
    /// Mean σ over the cloud (eq. 4).
    pub mean: f64,
    /// Indices of the feature points P' = {p_i | σ_i < σ̄} (eq. 5), ascending.
    pub features: Vec<u32>,
}

/// Feature degree of every point (seed 001 eq. 3), its mean (eq. 4) and the feature points
/// (eq. 5). Orientation-independent (absolute dot products).
///
/// ```
/// use asbuilt_core::local::{feature_degree, FeatureParams, Neighbourhoods, NeighbourParams};
/// use nalgebra::{Point3, Vector3};
/// let pts: Vec<_> = (0..8).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
/// let normals: Vec<_> = (0..8).map(|i| if i < 7 { Vector3::z() } else { Vector3::x() }).collect();
/// let p = asbuilt_core::Progress::new();
/// let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 2, radius: None }, &p).unwrap();
/// let f = feature_degree(&normals, &nb, &FeatureParams { k: 2 }, &p).unwrap();
/// assert_eq!(f.sigma[0], 1.0);
/// assert_eq!(f.features, vec![6, 7]);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`FeatureParams::validate`] or when `nb` holds fewer than `k`;
/// [`Error::InvalidInput`] when `nb` covers another count; [`Error::Cancelled`].
pub fn feature_degree(
    normals: &[Vector3<f64>],
    nb: &Neighbourhoods,
    params: &FeatureParams,
    progress: &Progress,
) -> Result<FeatureDegree> {
    params.validate()?;
    let n = normals.len();
    nb.require(n, params.k)?;
    progress.start(n as u64);
    let k = params.k.min(nb.k());
    let sigma = map_points(n, progress, |i| {
        let nbrs = nb.knn_first(i, k);
        if nbrs.is_empty() {
            return 1.0;
        }
        ordered_sum(nbrs.iter().map(|&j| normals[j as usize].dot(&normals[i]).abs())) / nbrs.len() as f64
    })?;
    let mean = if n == 0 { 0.0 } else { ordered_sum(sigma.iter().copied()) / n as f64 };
    let features = (0..n as u32).filter(|&i| sigma[i as usize] < mean).collect();
    Ok(FeatureDegree { sigma, mean, features })
}
