//! Registration of the scan on the design: ICP against the job's exact faces
//! ([`asbuilt_core::register::icp`]), or the whole scan → design registration with its verdict
//! ([`asbuilt_core::register::align_to_design`]).
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::DeviationModel;
use asbuilt_core::register::{align_from, align_to_design, icp, orient_by_design, Alignment, IcpResult, Verdict};
use asbuilt_core::Progress;
use asbuilt_occt::Shape;
use nalgebra::{Point3, Vector3};

use crate::frame::pose_of;
use crate::inspect::job_with_scan;
use crate::{AlignRequest, Job, RegisterParams, Result};

/// Result of [`Job::register`].
#[derive(Clone, Debug, PartialEq)]
pub struct ScanRegistration {
    /// Pose, verdict, residuals.
    pub alignment: Alignment,
    /// The cloud's normals turned into the design frame and oriented by the design's faces
    /// ([`asbuilt_core::register::orient_by_design`]); None when the cloud has none or the
    /// registration failed.
    pub normals: Option<Vec<Vector3<f64>>>,
}

impl Job<'_> {
    /// Registers the job's scan on the design with no initial guess (coarse FPFH + RANSAC,
    /// then ICP on the exact faces), or from `params.pose`; the verdict says success,
    /// ambiguous (with the alternatives or the unobserved motions) or failed. The pose maps the
    /// scan's source coordinates to the design frame. `params.mesh_deflection` is not used.
    ///
    /// # Errors
    /// [`crate::Error::Core`] for bad parameters, no scan or a scan too small. A scan that does
    /// not match is no error: the verdict says so.
    pub fn register(&mut self, params: &AlignRequest, progress: &Progress) -> Result<ScanRegistration> {
        let initial = pose_of(params.pose.as_ref())?;
        self.frame(None)?;
        let (model, source) = (self.model(), self.framed());
        let alignment = match initial {
            Some(p) => align_from(model, source.points, &p, &params.align, progress)?,
            None => align_to_design(model, source.points, &params.align, progress)?,
        };
        let normals = source
            .normals
            .filter(|_| alignment.verdict != Verdict::Failed)
            .map(|n| oriented_normals(model, &alignment, source.points, n, params.align.icp.max_distance));
        Ok(ScanRegistration { alignment, normals })
    }

    /// Refines the pose of the job's scan on the design's exact faces from `params.pose`
    /// (identity when None); the result's pose maps the scan's source coordinates to the
    /// design frame (as `inspect --pose` takes it).
    ///
    /// # Errors
    /// [`crate::Error::Core`] for bad parameters, no scan, a lost scan or a degenerate problem
    /// (see [`icp`]).
    pub fn refine(&mut self, params: &RegisterParams, progress: &Progress) -> Result<IcpResult> {
        let initial = pose_of(params.pose.as_ref())?.unwrap_or_else(nalgebra::Isometry3::identity);
        self.frame(None)?;
        Ok(icp(self.model(), self.framed().points, &initial, &params.icp, progress)?)
    }
}

/// The scan's `normals` (source frame) turned by the registered pose and oriented by the
/// design's faces within `max_distance`.
fn oriented_normals(
    model: &DeviationModel<'_>,
    alignment: &Alignment,
    source: &[Point3<f64>],
    normals: &[Vector3<f64>],
    max_distance: f64,
) -> Vec<Vector3<f64>> {
    let pose = alignment.pose;
    let moved: Vec<_> = source.iter().map(|p| pose * p).collect();
    let mut turned: Vec<_> = normals.iter().map(|n| pose.rotation * n).collect();
    orient_by_design(model, &moved, &mut turned, max_distance);
    turned
}

/// Refines the pose of `cloud` (mm, shifted as loaded) on `shape`: a job for one ICP.
///
/// # Errors
/// As [`Job::new`] and [`Job::refine`].
pub fn refine_pose(shape: &Shape, cloud: &PointCloud, params: &RegisterParams, progress: &Progress) -> Result<IcpResult> {
    pose_of(params.pose.as_ref())?;
    job_with_scan(shape, cloud, &params.job_options())?.refine(params, progress)
}

/// Registers `cloud` (mm, shifted as loaded) on `shape`: a job for one registration.
///
/// # Errors
/// As [`Job::new`] and [`Job::register`].
pub fn register_scan(
    shape: &Shape,
    cloud: &PointCloud,
    params: &AlignRequest,
    progress: &Progress,
) -> Result<ScanRegistration> {
    pose_of(params.pose.as_ref())?;
    job_with_scan(shape, cloud, &params.job_options())?.register(params, progress)
}
