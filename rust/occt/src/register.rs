//! Registration of a scan to a design shape: the design exported once, then the core's ICP
//! against its exact faces ([`asbuilt_core::register::icp`]), or the whole scan → design
//! registration with its verdict ([`asbuilt_core::register::align`]).
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::{DeviationModel, EngineParams};
use asbuilt_core::register::{
    align_from, align_to_design, icp, orient_by_design, AlignParams, Alignment, IcpParams, IcpResult, Verdict,
};
use asbuilt_core::Progress;
use serde::{Deserialize, Serialize};

use crate::inspect::{check_deflection, design_frame_points, pose_of, InspectError};
use crate::{export_design, ExportOptions, Shape};

/// Parameters of [`refine_pose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterParams {
    /// Initial scan → design transform (row-major 4x4, mm), applied to the scan's source
    /// coordinates; identity when None.
    pub pose: Option<[f64; 16]>,
    /// The ICP stage.
    pub icp: IcpParams,
    /// Deflection of the design tessellation the closest-point engine starts from (mm); the
    /// distances are exact whatever it is. Default 0.1.
    pub mesh_deflection: f64,
}

impl Default for RegisterParams {
    fn default() -> Self {
        RegisterParams { pose: None, icp: IcpParams::default(), mesh_deflection: 0.1 }
    }
}

/// Refines the pose of `cloud` (mm, shifted as loaded) on `shape`'s exact faces; the result's
/// pose maps the cloud's source coordinates to the design frame (as `inspect --pose` takes it).
///
/// # Errors
/// [`InspectError::Core`] for bad parameters, a lost scan or a degenerate problem (see
/// [`icp`]); [`InspectError::Occt`] when the design cannot be exported.
pub fn refine_pose(
    shape: &Shape,
    cloud: &PointCloud,
    params: &RegisterParams,
    progress: &Progress,
) -> Result<IcpResult, InspectError> {
    let initial = pose_of(params.pose.as_ref())?.unwrap_or_else(nalgebra::Isometry3::identity);
    check_deflection(params.mesh_deflection)?;
    let design =
        export_design(shape, &ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() })?;
    let model = DeviationModel::new(&design, &EngineParams::default())?;
    let points = design_frame_points(cloud, None);
    Ok(icp(&model, &points, &initial, &params.icp, progress)?)
}

/// Parameters of [`register_scan`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignRequest {
    /// Initial scan → design transform (row-major 4x4, mm, applied to the scan's source
    /// coordinates): ICP from there, no coarse stage. None (default): coarse + ICP.
    pub pose: Option<[f64; 16]>,
    /// Coarse stage, ICP and verdict parameters.
    pub align: AlignParams,
    /// Deflection of the design tessellation (mm): where coarse samples come from and where the
    /// closest-point engine starts (distances are exact whatever it is). Default 0.1.
    pub mesh_deflection: f64,
}

impl Default for AlignRequest {
    fn default() -> Self {
        AlignRequest { pose: None, align: AlignParams::default(), mesh_deflection: 0.1 }
    }
}

/// Result of [`register_scan`].
#[derive(Clone, Debug, PartialEq)]
pub struct ScanRegistration {
    /// Pose, verdict, residuals.
    pub alignment: Alignment,
    /// The cloud's normals turned into the design frame and oriented by the design's faces
    /// ([`asbuilt_core::register::orient_by_design`]); None when the cloud has none or the
    /// registration failed.
    pub normals: Option<Vec<nalgebra::Vector3<f64>>>,
}

/// Registers `cloud` (mm, shifted as loaded) on `shape` with no initial guess (coarse FPFH +
/// RANSAC, then ICP on the exact faces), or from `params.pose`; the verdict says success,
/// ambiguous (with the alternatives or the unobserved motions) or failed. The pose maps the
/// cloud's source coordinates to the design frame.
///
/// # Errors
/// [`InspectError::Core`] for bad parameters or a scan too small; [`InspectError::Occt`] when
/// the design cannot be exported. A scan that does not match is no error: the verdict says so.
pub fn register_scan(
    shape: &Shape,
    cloud: &PointCloud,
    params: &AlignRequest,
    progress: &Progress,
) -> Result<ScanRegistration, InspectError> {
    let initial = pose_of(params.pose.as_ref())?;
    check_deflection(params.mesh_deflection)?;
    let design =
        export_design(shape, &ExportOptions { mesh_deflection: params.mesh_deflection, ..Default::default() })?;
    let model = DeviationModel::new(&design, &EngineParams::default())?;
    let points = design_frame_points(cloud, None);
    let alignment = match initial {
        Some(p) => align_from(&model, &points, &p, &params.align, progress)?,
        None => align_to_design(&model, &points, &params.align, progress)?,
    };
    let normals = cloud.normals.as_ref().filter(|_| alignment.verdict != Verdict::Failed).map(|n| {
        let pose = alignment.pose;
        let moved: Vec<_> = points.iter().map(|p| pose * p).collect();
        let mut turned: Vec<_> = n.iter().map(|n| pose.rotation * n).collect();
        orient_by_design(&model, &moved, &mut turned, params.align.icp.max_distance);
        turned
    });
    Ok(ScanRegistration { alignment, normals })
}
