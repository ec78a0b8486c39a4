//! Sections: the design's exact profile and the scan's fitted as-built profile in each plane.
use asbuilt_core::section::{section_profile, SectionParams, SectionPlane, SectionProfile};
use asbuilt_occt::Shape;
use nalgebra::Point3;

use crate::{Job, Result};

/// Deflection of the design section polylines (mm): the chord error of the areas is about
/// ⅔ · deflection · perimeter (4e-4 mm² on a Ø 20 mm circle), far below any scan's noise.
pub const SECTION_DEFLECTION: f64 = 1e-5;

/// Sections of `shape` and of the scan `points` (mm, design frame) by `planes`: the design
/// profile from the exact B-rep (polylines within `deflection`), the fitted as-built profile,
/// the deviation along it, and both areas and centroids.
///
/// # Errors
/// [`crate::Error::Occt`] when OCCT cannot cut the shape; [`crate::Error::Core`] for bad
/// parameters.
pub fn sections(
    shape: &Shape,
    points: &[Point3<f64>],
    planes: &[SectionPlane],
    params: &SectionParams,
    deflection: f64,
) -> Result<Vec<SectionProfile>> {
    if planes.len() > asbuilt_core::section::MAX_SECTIONS {
        return Err(asbuilt_core::Error::param(
            "sections",
            planes.len(),
            format!("at most {} planes", asbuilt_core::section::MAX_SECTIONS),
        )
        .into());
    }
    planes
        .iter()
        .map(|pl| {
            let design = shape.section(pl.origin, pl.normal, deflection)?;
            Ok(section_profile(pl, design, points, params)?)
        })
        .collect()
}

impl Job<'_> {
    /// [`sections`] of the design and of the job's scan under `pose` (row-major 4x4; None:
    /// identity), the design profiles within [`SECTION_DEFLECTION`].
    ///
    /// # Errors
    /// As [`sections`]; a bad pose; no scan.
    pub fn sections(
        &mut self,
        pose: Option<&[f64; 16]>,
        planes: &[SectionPlane],
        params: &SectionParams,
    ) -> Result<Vec<SectionProfile>> {
        self.frame(pose)?;
        sections(self.shape(), self.framed().points, planes, params, SECTION_DEFLECTION)
    }
}
