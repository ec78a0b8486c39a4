//! What [`super::join_stations`] reports: per station, per pair, per target, and the verdict.
use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::targets::{RejectedSphere, Sphere};

fn row_major_all<S: serde::Serializer>(poses: &[Isometry3<f64>], s: S) -> std::result::Result<S::Ok, S::Error> {
    poses.iter().map(crate::transform::to_row_major).collect::<Vec<_>>().serialize(s)
}

/// Where a station's starting pose came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// Given by the caller (e.g. the E57/PTX station pose).
    Given,
    /// The pinned station without a given pose: the identity.
    Pinned,
    /// Chained from shared targets.
    Targets,
    /// From the geometry alone (multi-start ICP).
    Coarse,
    /// Not placed.
    None,
}

/// One station of a [`JoinResult`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StationReport {
    /// Points of the station.
    pub points: usize,
    /// Points used (the even-stride sample).
    pub used_points: usize,
    /// Sphere targets found, in the station's frame.
    pub spheres: Vec<Sphere>,
    /// Candidates not taken for targets, and why (the 10 with the most points).
    pub rejected_spheres: Vec<RejectedSphere>,
    /// Where its starting pose came from.
    pub start: Start,
}

/// One pair of stations of a [`JoinResult`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EdgeReport {
    /// Station i (the target of the ICP).
    pub from: usize,
    /// Station j (moved onto i).
    pub to: usize,
    /// Targets the two share (matched by distances), with their Kabsch residuals (mm).
    pub target_residuals: Vec<f64>,
    /// The shared-target match was ambiguous (a symmetric layout) and the points did not decide.
    pub ambiguous: bool,
    /// Overlap share at the starting poses.
    pub start_overlap: f64,
    /// ICP: weighted RMS (mm), overlap share, pairs, converged; `None` when not run or failed.
    pub icp: Option<EdgeIcp>,
    /// Why ICP was not run or failed.
    pub note: Option<String>,
    /// Used in the final adjustment.
    pub used: bool,
    /// After adjustment: displacement (mm) of the overlap centre between this edge's
    /// measurement and the adjusted poses (the ICP one when there is one).
    pub residual_mm: f64,
    /// ... and their rotation difference (degrees).
    pub residual_deg: f64,
}

/// ICP figures of an [`EdgeReport`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EdgeIcp {
    /// Weighted RMS of the point-to-plane distances (mm).
    pub rms: f64,
    /// Share of the source sample with a non-zero weight.
    pub overlap: f64,
    /// Pairs with a non-zero weight.
    pub pairs: usize,
    /// Converged before the iteration limit.
    pub converged: bool,
    /// Iterations done.
    pub iterations: usize,
}

/// A target seen by a station: how far its centre lies, with the adjusted poses, from the mean
/// of every station's view of the same target.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetResidual {
    /// Station.
    pub station: usize,
    /// Index in that station's `spheres`.
    pub sphere: usize,
    /// The physical target (one id per group of matched spheres).
    pub track: usize,
    /// Stations that saw it.
    pub seen_by: usize,
    /// Distance (mm) from the mean position over those stations, joined frame.
    pub residual: f64,
}

/// The verdict of [`join_stations`].
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum JoinVerdict {
    /// Every station is joined and every used measurement agrees with the result.
    Success,
    /// The stations could not be joined; `reason` says why (poses are then not to be used).
    Failed {
        /// What is missing or inconsistent.
        reason: String,
    },
}

/// Result of [`join_stations`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct JoinResult {
    /// Per station: its frame → the joined frame (station 0's starting frame), row-major 4x4 in JSON.
    #[serde(serialize_with = "row_major_all")]
    pub poses: Vec<Isometry3<f64>>,
    /// Per station.
    pub stations: Vec<StationReport>,
    /// Per pair of stations that share targets or overlap.
    pub edges: Vec<EdgeReport>,
    /// Per target seen by two or more stations.
    pub targets: Vec<TargetResidual>,
    /// Gauss–Newton iterations of the adjustment.
    pub graph_iterations: usize,
    /// Iterations of the joint refinement.
    pub joint_iterations: usize,
    /// Success, or failed with the reason.
    pub verdict: JoinVerdict,
}

impl JoinResult {
    /// True for [`JoinVerdict::Success`].
    pub fn is_success(&self) -> bool {
        self.verdict == JoinVerdict::Success
    }
}
