//! The one transform convention (a row-major 4x4 in mm mapping the scan's source coordinates
//! into the design frame) applied to points and normals.
use asbuilt_core::cloud::PointCloud;
use nalgebra::{Isometry3, Point3, Vector3};

/// The cloud's points in the design frame: source coordinates (shift added back) through `pose`.
pub fn design_frame_points(cloud: &PointCloud, pose: Option<&Isometry3<f64>>) -> Vec<Point3<f64>> {
    let s = cloud.global_shift;
    cloud
        .points
        .iter()
        .map(|p| {
            let src = p + s;
            pose.map_or(src, |t| t * src)
        })
        .collect()
}

/// The cloud's normals (if any) turned by `pose` into the design frame.
pub fn design_frame_normals(cloud: &PointCloud, pose: Option<&Isometry3<f64>>) -> Option<Vec<Vector3<f64>>> {
    cloud.normals.as_ref().map(|n| match pose {
        Some(p) => n.iter().map(|v| p.rotation * v).collect(),
        None => n.clone(),
    })
}

/// The rigid pose of a row-major 4x4 parameter (None: identity is meant).
///
/// # Errors
/// [`asbuilt_core::Error::InvalidParam`] naming `pose` when the matrix is not rigid.
pub fn pose_of(m: Option<&[f64; 16]>) -> Result<Option<Isometry3<f64>>, asbuilt_core::Error> {
    m.map(asbuilt_core::transform::from_row_major)
        .transpose()
        .map_err(|e| asbuilt_core::Error::param("pose", "the 4x4 given", e.to_string()))
}

/// A tessellation deflection must be finite and > 0.
pub(crate) fn check_deflection(d: f64) -> Result<(), asbuilt_core::Error> {
    if d > 0.0 && d.is_finite() {
        Ok(())
    } else {
        Err(asbuilt_core::Error::param("mesh_deflection", d, "finite and > 0 (mm)"))
    }
}
