//! Modeling error in both directions between a shape and a cloud (seed 001, §4): the model is
//! sampled, each sample is matched with its nearest cloud point, and the largest matched
//! distance is the modeling error; the other direction is the exact point-to-surface deviation.
//!
//! Samples are the nodes of each face's tessellation, which OCCT places on the exact surface,
//! so their density follows the tessellation's deflection. Faces whose samples have no cloud
//! point within `max_distance` (parts the scan did not see) are reported but left out of the
//! model → scan figures.
use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::params::DeviationParams;
use super::stage::deviation;
use crate::design::Design;
use crate::local::SpatialIndex;
use crate::{Error, Progress, Result};

/// Distances of one direction (mm, unsigned).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DistanceSummary {
    /// Matched pairs.
    pub count: usize,
    /// Largest distance: the modeling error of this direction.
    pub max: f64,
    /// Mean distance.
    pub mean: f64,
    /// Root mean square.
    pub rms: f64,
    /// 95th percentile.
    pub p95: f64,
}

impl DistanceSummary {
    fn of(mut d: Vec<f64>) -> DistanceSummary {
        if d.is_empty() {
            return DistanceSummary { count: 0, max: f64::NAN, mean: f64::NAN, rms: f64::NAN, p95: f64::NAN };
        }
        d.sort_by(f64::total_cmp);
        let n = d.len() as f64;
        let k = ((d.len() - 1) as f64 * 0.95).round() as usize;
        DistanceSummary {
            count: d.len(),
            max: d[d.len() - 1],
            mean: d.iter().sum::<f64>() / n,
            rms: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
            p95: d[k],
        }
    }
}

/// Model → scan figures of one face.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaceModelingError {
    /// Face id (MapShapes index).
    pub face: usize,
    /// Samples on the face.
    pub samples: usize,
    /// Samples with a cloud point within `max_distance`.
    pub matched: usize,
    /// Their distances.
    pub summary: DistanceSummary,
}

/// Modeling error both ways.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelingError {
    /// Model samples → nearest cloud point, over the faces the scan covers (seed 001's
    /// modeling error is `model_to_scan.max`).
    pub model_to_scan: DistanceSummary,
    /// Cloud points → exact surfaces (|signed deviation|), points within `max_distance`.
    pub scan_to_model: DistanceSummary,
    /// Per face, model → scan.
    pub faces: Vec<FaceModelingError>,
}

/// Modeling error of `design` against `points` (mm, design frame). `params.max_distance`
/// bounds both directions.
///
/// # Errors
/// [`Error::InvalidParam`] from the parameters; [`Error::InvalidInput`] for non-finite
/// points or a design without tessellation; [`Error::TooFewPoints`] for an empty cloud;
/// [`Error::Cancelled`].
pub fn modeling_error(
    design: &Design,
    points: &[Point3<f64>],
    params: &DeviationParams,
    progress: &Progress,
) -> Result<ModelingError> {
    params.validate()?;
    if points.is_empty() {
        return Err(Error::TooFewPoints { stage: "modeling error", need: 1, got: 0 });
    }
    if design.faces.iter().all(|f| f.mesh.is_none()) {
        return Err(Error::input("design", "no face is tessellated: export it with a mesh deflection"));
    }
    let index = SpatialIndex::new(points)?;
    let dev = deviation(design, points, params, progress)?;
    let scan_to_model = DistanceSummary::of(dev.distance.iter().filter(|d| d.is_finite()).map(|d| d.abs()).collect());
    let faces: Vec<(FaceModelingError, Vec<f64>)> = design
        .faces
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let nodes = f.mesh.as_ref().map_or(&[][..], |m| m.vertices.as_slice());
            let d: Vec<f64> = nodes
                .iter()
                // Bounded: a node far from the scan (a face it did not see, the axis of a ring
                // of points) made the unbounded nearest visit most of the tree (38 % of a
                // rebuild of the real pawn, whose scan covers one face of 46).
                .filter_map(|q| index.nearest_within(q, params.max_distance).map(|(_, d2)| d2.sqrt()))
                .collect();
            let fe = FaceModelingError {
                face: i,
                samples: nodes.len(),
                matched: d.len(),
                summary: DistanceSummary::of(d.clone()),
            };
            (fe, d)
        })
        .collect();
    progress.check()?;
    let all: Vec<f64> = faces.iter().flat_map(|(_, d)| d.iter().copied()).collect();
    Ok(ModelingError {
        model_to_scan: DistanceSummary::of(all),
        scan_to_model,
        faces: faces.into_iter().map(|(f, _)| f).collect(),
    })
}
