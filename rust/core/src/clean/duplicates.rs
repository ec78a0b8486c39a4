//! Removal of duplicate (coincident or nearly coincident) points.
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::selection::{Reason, Selection};
use crate::local::par::map_points;
use crate::local::SpatialIndex;
use crate::{Error, Progress, Result};

/// Parameters of [`remove_duplicates`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DuplicateParams {
    /// Points within this distance (mm, inclusive) of a kept point of lower index go.
    /// Default 0: exact duplicates only.
    pub tolerance: f64,
}

impl Default for DuplicateParams {
    fn default() -> Self {
        DuplicateParams { tolerance: 0.0 }
    }
}

impl DuplicateParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for a tolerance that is not finite and >= 0.
    pub fn validate(&self) -> Result<()> {
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::param("tolerance", self.tolerance, "a finite distance >= 0 mm"));
        }
        Ok(())
    }
}

/// Removes every point within `tolerance` of a kept point of lower index ([`Reason::Duplicate`]);
/// the first of each group stays. Non-finite points go as [`Reason::NonFinite`].
///
/// ```
/// use asbuilt_core::clean::{remove_duplicates, DuplicateParams};
/// use nalgebra::Point3;
/// let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 0.0, 0.0)];
/// let sel = remove_duplicates(&pts, &DuplicateParams::default(), &asbuilt_core::Progress::new()).unwrap();
/// assert_eq!(sel.kept(), vec![0, 1]);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`DuplicateParams::validate`]; [`Error::Cancelled`].
pub fn remove_duplicates(points: &[Point3<f64>], params: &DuplicateParams, progress: &Progress) -> Result<Selection> {
    params.validate()?;
    let finite: Vec<usize> = (0..points.len()).filter(|&i| points[i].coords.iter().all(|c| c.is_finite())).collect();
    let sub: Vec<Point3<f64>> = finite.iter().map(|&i| points[i]).collect();
    let index = SpatialIndex::new(&sub)?;
    progress.start(sub.len() as u64);
    let earlier = map_points(sub.len(), progress, |i| {
        index.within(&sub[i], params.tolerance).into_iter().map(|x| x.0).filter(|&j| (j as usize) < i).collect::<Vec<u32>>()
    })?;
    // Sequential pass: a point goes only if a *kept* earlier point is within the tolerance.
    let mut kept = vec![true; sub.len()];
    for i in 0..sub.len() {
        kept[i] = !earlier[i].iter().any(|&j| kept[j as usize]);
    }
    let mut sel = Selection { reasons: vec![Some(Reason::NonFinite); points.len()] };
    for (s, &i) in finite.iter().enumerate() {
        sel.reasons[i] = (!kept[s]).then_some(Reason::Duplicate);
    }
    Ok(sel)
}
