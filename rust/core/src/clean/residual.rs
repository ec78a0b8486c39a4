//! Local surface-residual test: catches near-surface outliers that density filters keep.
use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::{median_in_place, plane_of, Neighbourhoods};
use crate::{Error, Progress, Result};

/// Parameters of [`remove_surface_outliers`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResidualParams {
    /// Neighbours whose PCA plane the point is tested against (the point itself excluded).
    /// Default 20.
    pub k: usize,
    /// A point goes when its distance to the plane exceeds `ratio` robust scales. Default 5.
    pub ratio: f64,
    /// Floor of the local scale as a fraction of the cloud's median local scale, so that very
    /// flat neighbourhoods do not flag ordinary noise. Default 0.5.
    pub scale_floor: f64,
    /// Absolute floor of the scale, mm (e.g. the scanner's quantisation). Default 0.
    pub min_scale: f64,
}

impl Default for ResidualParams {
    fn default() -> Self {
        ResidualParams { k: 20, ratio: 5.0, scale_floor: 0.5, min_scale: 0.0 }
    }
}

impl ResidualParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` < 3, or `ratio`, `scale_floor`, `min_scale` not finite
    /// (and > 0 for `ratio`, >= 0 for the floors).
    pub fn validate(&self) -> Result<()> {
        if self.k < 3 {
            return Err(Error::param("k", self.k, ">= 3 (a plane needs 3 neighbours)"));
        }
        if !(self.ratio.is_finite() && self.ratio > 0.0) {
            return Err(Error::param("ratio", self.ratio, "a finite number > 0"));
        }
        if !(self.scale_floor.is_finite() && self.scale_floor >= 0.0) {
            return Err(Error::param("scale_floor", self.scale_floor, "a finite number >= 0"));
        }
        if !(self.min_scale.is_finite() && self.min_scale >= 0.0) {
            return Err(Error::param("min_scale", self.min_scale, "a finite length >= 0 mm"));
        }
        Ok(())
    }
}

/// Residual of point `i` to the PCA plane of its neighbours and the neighbours' robust scale
/// (1.4826 × median absolute residual).
fn residual(points: &[Point3<f64>], i: usize, nbrs: &[u32]) -> (f64, f64) {
    let m = nbrs.len() as f64;
    let mut c = Vector3::zeros();
    for &j in nbrs {
        c += points[j as usize].coords;
    }
    c /= m;
    let mut cov = Matrix3::zeros();
    for &j in nbrs {
        let d = points[j as usize].coords - c;
        cov += d * d.transpose();
    }
    let (n, _, degenerate) = plane_of(cov / m);
    if degenerate {
        return (0.0, 0.0);
    }
    // A stack buffer for the usual k (no allocation per point).
    let mut buf = [0.0; 64];
    let mut heap = Vec::new();
    let res: &mut [f64] = if nbrs.len() <= buf.len() {
        &mut buf[..nbrs.len()]
    } else {
        heap.resize(nbrs.len(), 0.0);
        &mut heap
    };
    for (r, &j) in res.iter_mut().zip(nbrs) {
        *r = (points[j as usize].coords - c).dot(&n).abs();
    }
    // NOTE: on noise-free (synthetic, CAD-sampled) data the MAD is rounding noise; a floor of
    // 1e-6 × the neighbourhood size keeps exact surface points from being flagged.
    let size = (nbrs.iter().map(|&j| (points[j as usize].coords - c).norm_squared()).sum::<f64>() / m).sqrt();
    let scale = (1.4826 * median_in_place(res)).max(1e-6 * size);
    ((points[i].coords - c).dot(&n).abs(), scale)
}

/// Local surface-residual test: a point goes ([`Reason::SurfaceResidual`]) when its distance
/// to the PCA plane of its `k` neighbours exceeds `ratio × max(s_i, scale_floor × median s,
/// min_scale)`, `s_i` the robust scale of the neighbours' own residuals.
///
/// The point is left out of its own plane fit, so an outlier cannot pull the plane towards
/// itself. Neighbourhoods with no plane (collinear, coincident) keep their point. Fewer than
/// 4 points: everything kept.
///
/// # Errors
/// [`Error::InvalidParam`] from [`ResidualParams::validate`] or when `nb` holds fewer than `k`
/// neighbours; [`Error::InvalidInput`] when `nb` covers another point count; [`Error::Cancelled`].
pub fn remove_surface_outliers(
    points: &[Point3<f64>],
    nb: &Neighbourhoods,
    params: &ResidualParams,
    progress: &Progress,
) -> Result<Selection> {
    params.validate()?;
    let n = points.len();
    nb.require(n, params.k)?;
    let k = params.k.min(nb.k());
    if k < 3 {
        return Ok(Selection::keep_all(n));
    }
    progress.start(n as u64);
    let rs = nb.map_knn(k, progress, |i, nbrs| residual(points, i, nbrs))?;
    let mut scales: Vec<f64> = rs.iter().map(|r| r.1).collect();
    let global = median_in_place(&mut scales);
    let floor = (params.scale_floor * global).max(params.min_scale);
    Ok(Selection {
        reasons: rs
            .iter()
            .map(|&(r, s)| (r > params.ratio * s.max(floor)).then_some(Reason::SurfaceResidual))
            .collect(),
    })
}
