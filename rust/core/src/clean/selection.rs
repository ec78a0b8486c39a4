//! The result of every filter: which points stay, and why each other one goes.
use serde::{Deserialize, Serialize};

use crate::cloud::PointCloud;

/// Why a filter removed a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Reason {
    /// A coordinate is NaN or infinite.
    NonFinite,
    /// Outside (or, inverted, inside) the crop region.
    Cropped,
    /// Mean distance to the k nearest neighbours above μ + ratio·σ (statistical filter).
    Statistical,
    /// Fewer neighbours within the radius than required (radius filter).
    Radius,
    /// Within the tolerance of a kept point of lower index.
    Duplicate,
    /// Member of a connected cluster that is too small (drift or isolated noise).
    SmallCluster,
    /// Too far from the local plane of its neighbours (near-surface outlier).
    SurfaceResidual,
    /// Not the representative of its voxel (downsampling).
    Voxel,
    /// Member of a volumetric blob off the surface (floating cluster).
    FloatingCluster,
}

impl Reason {
    /// Every reason, in declaration order (the order of reason codes in the Python API).
    pub const ALL: [Reason; 9] = [
        Reason::NonFinite,
        Reason::Cropped,
        Reason::Statistical,
        Reason::Radius,
        Reason::Duplicate,
        Reason::SmallCluster,
        Reason::SurfaceResidual,
        Reason::Voxel,
        Reason::FloatingCluster,
    ];

    /// The snake_case name, as serde writes it in JSON configs and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Reason::NonFinite => "non_finite",
            Reason::Cropped => "cropped",
            Reason::Statistical => "statistical",
            Reason::Radius => "radius",
            Reason::Duplicate => "duplicate",
            Reason::SmallCluster => "small_cluster",
            Reason::SurfaceResidual => "surface_residual",
            Reason::Voxel => "voxel",
            Reason::FloatingCluster => "floating_cluster",
        }
    }
}

/// Keep-mask with a reason per removed point; one entry per input point, in input order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Selection {
    /// `None` for a kept point, `Some(reason)` for a removed one.
    pub reasons: Vec<Option<Reason>>,
}

impl Selection {
    /// Everything kept.
    pub fn keep_all(n: usize) -> Self {
        Selection { reasons: vec![None; n] }
    }

    /// Number of input points.
    pub fn len(&self) -> usize {
        self.reasons.len()
    }

    /// True for a selection over no point.
    pub fn is_empty(&self) -> bool {
        self.reasons.is_empty()
    }

    /// True if point `i` is kept.
    pub fn is_kept(&self, i: usize) -> bool {
        self.reasons[i].is_none()
    }

    /// The keep-mask.
    pub fn keep_mask(&self) -> Vec<bool> {
        self.reasons.iter().map(Option::is_none).collect()
    }

    /// Indices of the kept points, ascending.
    pub fn kept(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.is_kept(i)).collect()
    }

    /// Number of kept points.
    pub fn kept_count(&self) -> usize {
        self.reasons.iter().filter(|r| r.is_none()).count()
    }

    /// Number of points removed for `reason`.
    pub fn removed_for(&self, reason: Reason) -> usize {
        self.reasons.iter().filter(|r| **r == Some(reason)).count()
    }

    /// Marks `i` removed for `reason` unless it is already removed (the first reason stays).
    pub fn remove(&mut self, i: usize, reason: Reason) {
        if self.reasons[i].is_none() {
            self.reasons[i] = Some(reason);
        }
    }

    /// Folds in a selection made on the kept points of `self` (`sub.len() == self.kept_count()`):
    /// points `sub` removes get its reason. Returns false (and changes nothing) on a length mismatch.
    pub fn compose(&mut self, sub: &Selection) -> bool {
        let kept = self.kept();
        if kept.len() != sub.len() {
            return false;
        }
        for (j, &i) in kept.iter().enumerate() {
            if let Some(r) = sub.reasons[j] {
                self.reasons[i] = Some(r);
            }
        }
        true
    }

    /// The kept points of `cloud` with all their attributes ([`PointCloud::select`]).
    ///
    /// # Panics
    /// If the selection is longer than the cloud (a selection made on another cloud).
    pub fn apply(&self, cloud: &PointCloud) -> PointCloud {
        cloud.select(&self.kept())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reason_names_are_the_serde_names() {
        for r in Reason::ALL {
            assert_eq!(serde_json::to_value(r).unwrap(), serde_json::json!(r.name()));
        }
    }
}
