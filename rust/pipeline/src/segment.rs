//! Segmentation: the registered scan's points assigned to the design's faces.
use asbuilt_core::cloud::PointCloud;
use asbuilt_core::segment::Segmentation;
use asbuilt_core::Progress;
use asbuilt_occt::Shape;

use crate::inspect::job_with_scan;
use crate::{Job, Result, SegmentRequest};

impl Job<'_> {
    /// Segments the job's scan under `params.pose` by the design's faces
    /// ([`asbuilt_core::segment::segment`]), using the scan's normals when it has them (turned
    /// by the pose).
    ///
    /// # Errors
    /// A bad pose or parameter, no scan, a cancelled run.
    pub fn segment(&mut self, params: &SegmentRequest, progress: &Progress) -> Result<Segmentation> {
        self.frame(params.pose.as_ref())?;
        let f = self.framed();
        Ok(asbuilt_core::segment::segment(self.model(), f.points, f.normals, &params.segment, progress)?)
    }
}

/// Segments the registered `cloud` by the faces of `shape`: a job for one segmentation.
///
/// # Errors
/// As [`Job::new`] and [`Job::segment`].
pub fn segment_scan(shape: &Shape, cloud: &PointCloud, params: &SegmentRequest, progress: &Progress) -> Result<Segmentation> {
    crate::frame::pose_of(params.pose.as_ref())?;
    job_with_scan(shape, cloud, &params.job_options())?.segment(params, progress)
}
