//! Crop to a box, a sphere or a vertical prism.
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::par::map_points;
use crate::{Error, Progress, Result};

/// A crop region in the cloud frame (mm). Boundaries count as inside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Region {
    /// Axis-aligned box.
    Box {
        /// Lower corner.
        min: [f64; 3],
        /// Upper corner.
        max: [f64; 3],
    },
    /// Ball.
    Sphere {
        /// Centre.
        center: [f64; 3],
        /// Radius, > 0.
        radius: f64,
    },
    /// Prism over a simple polygon in the XY plane, between two heights (even-odd rule).
    Prism {
        /// Polygon vertices (x, y), at least 3, not repeated at the end.
        polygon: Vec<[f64; 2]>,
        /// Lower height.
        z_min: f64,
        /// Upper height.
        z_max: f64,
    },
}

/// Parameters of [`crop`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CropParams {
    /// Region to keep.
    pub region: Region,
    /// Remove the inside instead of the outside. Default false.
    #[serde(default)]
    pub invert: bool,
}

impl CropParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `region.min`/`max`, `region.radius`, `region.polygon` or
    /// `region.z_min`.
    pub fn validate(&self) -> Result<()> {
        let fin = |v: &[f64]| v.iter().all(|c| c.is_finite());
        match &self.region {
            Region::Box { min, max } => {
                if !fin(min) || !fin(max) || (0..3).any(|a| min[a] > max[a]) {
                    return Err(Error::param(
                        "region.min",
                        format!("{min:?} (max {max:?})"),
                        "finite corners with min <= max on every axis",
                    ));
                }
            }
            Region::Sphere { center, radius } => {
                if !fin(center) {
                    return Err(Error::param("region.center", format!("{center:?}"), "a finite point"));
                }
                if !(radius.is_finite() && *radius > 0.0) {
                    return Err(Error::param("region.radius", radius, "a finite radius > 0 mm"));
                }
            }
            Region::Prism { polygon, z_min, z_max } => {
                if polygon.len() < 3 || !polygon.iter().all(|v| fin(v)) {
                    return Err(Error::param(
                        "region.polygon",
                        format!("{} vertices", polygon.len()),
                        "at least 3 finite vertices",
                    ));
                }
                if !(z_min.is_finite() && z_max.is_finite() && z_min <= z_max) {
                    return Err(Error::param("region.z_min", format!("{z_min} (z_max {z_max})"), "finite, <= z_max"));
                }
            }
        }
        Ok(())
    }
}

fn inside(region: &Region, p: &Point3<f64>) -> bool {
    match region {
        Region::Box { min, max } => (0..3).all(|a| p[a] >= min[a] && p[a] <= max[a]),
        Region::Sphere { center, radius } => (p - Point3::from(*center)).norm_squared() <= radius * radius,
        Region::Prism { polygon, z_min, z_max } => {
            if !(p.z >= *z_min && p.z <= *z_max) {
                return false;
            }
            let mut odd = false;
            let mut j = polygon.len() - 1;
            for i in 0..polygon.len() {
                let (a, b) = (polygon[i], polygon[j]);
                if (a[1] > p.y) != (b[1] > p.y) && p.x < (b[0] - a[0]) * (p.y - a[1]) / (b[1] - a[1]) + a[0] {
                    odd = !odd;
                }
                j = i;
            }
            odd
        }
    }
}

/// Keeps the points inside the region (outside if inverted); non-finite points are removed
/// as [`Reason::NonFinite`].
///
/// ```
/// use asbuilt_core::clean::{crop, CropParams, Reason, Region};
/// use nalgebra::Point3;
/// let pts: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
/// let params = CropParams { region: Region::Sphere { center: [0.0; 3], radius: 4.5 }, invert: false };
/// let sel = crop(&pts, &params, &asbuilt_core::Progress::new()).unwrap();
/// assert_eq!(sel.kept_count(), 5);
/// assert_eq!(sel.reasons[9], Some(Reason::Cropped));
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`CropParams::validate`]; [`Error::Cancelled`].
pub fn crop(points: &[Point3<f64>], params: &CropParams, progress: &Progress) -> Result<Selection> {
    params.validate()?;
    progress.start(points.len() as u64);
    let reasons = map_points(points.len(), progress, |i| {
        let p = &points[i];
        if !p.coords.iter().all(|c| c.is_finite()) {
            Some(Reason::NonFinite)
        } else if inside(&params.region, p) != params.invert {
            None
        } else {
            Some(Reason::Cropped)
        }
    })?;
    Ok(Selection { reasons })
}

/// Removes the points with a NaN or infinite coordinate ([`Reason::NonFinite`]).
pub fn remove_non_finite(points: &[Point3<f64>]) -> Selection {
    Selection {
        reasons: points
            .iter()
            .map(|p| if p.coords.iter().all(|c| c.is_finite()) { None } else { Some(Reason::NonFinite) })
            .collect(),
    }
}
