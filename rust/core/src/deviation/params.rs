//! Parameters of the deviation stage, with their defaults.
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Knobs of the closest-point engine ([`super::DeviationModel`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EngineParams {
    /// Newton iterations stop once the 3-D step is below this (mm). Quadratic convergence makes
    /// the foot good to about its square. Default 1e-10.
    pub newton_tolerance: f64,
    /// Factor applied to the largest mesh-to-surface gap sampled on each face's triangles, to
    /// bound how much closer the exact face can be than its tessellation (candidate faces are
    /// those whose mesh comes within `best + bound`). Default 1.5.
    pub deflection_safety: f64,
}

impl Default for EngineParams {
    fn default() -> Self {
        EngineParams {
            newton_tolerance: 1e-10,
            deflection_safety: 1.5,
        }
    }
}

impl EngineParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `newton_tolerance` (must be finite, > 0) or
    /// `deflection_safety` (finite, >= 1).
    pub fn validate(&self) -> Result<()> {
        if !(self.newton_tolerance.is_finite() && self.newton_tolerance > 0.0) {
            return Err(Error::param(
                "newton_tolerance",
                self.newton_tolerance,
                "finite and > 0 (mm)",
            ));
        }
        if !(self.deflection_safety.is_finite() && self.deflection_safety >= 1.0) {
            return Err(Error::param(
                "deflection_safety",
                self.deflection_safety,
                "finite and >= 1",
            ));
        }
        Ok(())
    }
}

/// Which deviation is reported for each point (its foot is always the exact closest point).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum DeviationMode {
    /// The signed shortest distance (default).
    #[default]
    Shortest,
    /// The component of `point − foot` along the face's outward normal at the foot: equal to
    /// the shortest distance inside a face, and without the tangential part where the foot is
    /// on an edge or vertex.
    Normal,
    /// The component of `point − foot` along a fixed direction (normalised), e.g. `[0, 0, 1]`
    /// for height deviations; positive along the direction.
    Axis {
        /// The direction (any non-zero length).
        axis: [f64; 3],
    },
}

/// Parameters of [`super::deviation`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeviationParams {
    /// Closest-point engine.
    pub engine: EngineParams,
    /// The deviation reported per point. Default [`DeviationMode::Shortest`].
    pub mode: DeviationMode,
    /// Points farther than this from every face are "no data" (mm). Default 10.
    pub max_distance: f64,
    /// Points per parallel work unit; progress and cancellation are checked once per chunk.
    /// The result does not depend on it. Default 4096.
    pub chunk_size: usize,
}

impl Default for DeviationParams {
    fn default() -> Self {
        DeviationParams {
            engine: EngineParams::default(),
            mode: DeviationMode::Shortest,
            max_distance: 10.0,
            chunk_size: 4096,
        }
    }
}

impl DeviationParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the field: `max_distance` (> 0, may be infinite),
    /// `chunk_size` (>= 1), `mode.axis` (finite, non-zero), or those of
    /// [`EngineParams::validate`].
    pub fn validate(&self) -> Result<()> {
        self.engine.validate()?;
        if !(self.max_distance > 0.0) {
            return Err(Error::param("max_distance", self.max_distance, "> 0 (mm)"));
        }
        if self.chunk_size == 0 {
            return Err(Error::param("chunk_size", self.chunk_size, ">= 1"));
        }
        if let DeviationMode::Axis { axis } = self.mode {
            let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
            if !(n.is_finite() && n > 0.0) {
                return Err(Error::param("mode.axis", format!("{axis:?}"), "a finite, non-zero direction"));
            }
        }
        Ok(())
    }
}

/// An inspection tolerance: a deviation `d` is within when `-lower <= d <= upper`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tolerance {
    /// Upper limit (mm, >= 0): largest allowed deviation outside the material.
    pub upper: f64,
    /// Lower limit magnitude (mm, >= 0): largest allowed deviation into the material.
    pub lower: f64,
}

impl Tolerance {
    /// `±t`.
    pub fn symmetric(t: f64) -> Self {
        Tolerance { upper: t, lower: t }
    }
    /// True when `d` is within.
    #[inline]
    pub fn contains(&self, d: f64) -> bool {
        d <= self.upper && d >= -self.lower
    }
    fn validate(&self, name: &'static str) -> Result<()> {
        if !(self.upper >= 0.0
            && self.lower >= 0.0
            && self.upper.is_finite()
            && self.lower.is_finite())
        {
            return Err(Error::param(
                name,
                format!("+{}/-{}", self.upper, self.lower),
                "finite upper and lower >= 0 (mm)",
            ));
        }
        Ok(())
    }
}

impl Default for Tolerance {
    fn default() -> Self {
        Tolerance::symmetric(0.1)
    }
}

/// A tolerance for one face, overriding the global one.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FaceTolerance {
    /// Face id (MapShapes index; FreeCAD `Face{face+1}`).
    pub face: usize,
    /// Its tolerance.
    pub tolerance: Tolerance,
}

/// Parameters of [`super::statistics`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StatsParams {
    /// Global tolerance. Default ±0.1 mm.
    pub tolerance: Tolerance,
    /// Per-face overrides (a later entry for the same face wins). Default none.
    pub face_tolerances: Vec<FaceTolerance>,
    /// A face (and the whole part) passes when at least this share of its measured points is
    /// within tolerance. Default 1.0 (every point).
    pub min_within_share: f64,
    /// The inspection can pass only when at least this share of the scan's points was
    /// measured (found a face within the search distance); below it the verdict is "no data",
    /// never "pass" (an unregistered scan, a wrong unit, the wrong part). Default 0.5: crop
    /// clutter first, or lower it for scans that hold much besides the part.
    pub min_measured_share: f64,
    /// A face with fewer measured points than this is "no data": neither passed nor failed.
    /// Default 10.
    pub min_face_points: usize,
    /// Histogram bins. Default 40.
    pub histogram_bins: usize,
    /// Histogram range (mm); None: from the smallest to the largest measured deviation.
    /// Default None.
    pub histogram_range: Option<[f64; 2]>,
    /// How many worst points (largest |d|, over the part and per face) to keep. Default 10.
    pub worst_count: usize,
}

impl Default for StatsParams {
    fn default() -> Self {
        StatsParams {
            tolerance: Tolerance::default(),
            face_tolerances: Vec::new(),
            min_within_share: 1.0,
            min_measured_share: 0.5,
            min_face_points: 10,
            histogram_bins: 40,
            histogram_range: None,
            worst_count: 10,
        }
    }
}

impl StatsParams {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `tolerance`, `face_tolerances`, `min_within_share` or
    /// `min_measured_share` (in [0, 1]), `min_face_points` (>= 1), `histogram_bins` (>= 1) or
    /// `histogram_range` (finite, lo < hi).
    pub fn validate(&self) -> Result<()> {
        self.tolerance.validate("tolerance")?;
        for f in &self.face_tolerances {
            f.tolerance.validate("face_tolerances")?;
        }
        if !(0.0..=1.0).contains(&self.min_within_share) {
            return Err(Error::param(
                "min_within_share",
                self.min_within_share,
                "in [0, 1]",
            ));
        }
        if !(0.0..=1.0).contains(&self.min_measured_share) {
            return Err(Error::param("min_measured_share", self.min_measured_share, "in [0, 1]"));
        }
        if self.min_face_points == 0 {
            return Err(Error::param("min_face_points", 0, ">= 1"));
        }
        if self.histogram_bins == 0 {
            return Err(Error::param("histogram_bins", 0, ">= 1"));
        }
        if let Some([lo, hi]) = self.histogram_range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::param(
                    "histogram_range",
                    format!("[{lo}, {hi}]"),
                    "finite with lo < hi (mm)",
                ));
            }
        }
        Ok(())
    }
}
