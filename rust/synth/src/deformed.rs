//! The deformed part as CAD: every face's surface replaced by a B-spline through S + d(S)·n.
use serde::Serialize;

/// How well the deformed CAD follows the true deformed surfaces.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DeformedReport {
    /// Largest distance, per face, between the fitted B-spline and S + d(S)·n at grid-cell
    /// centres (mm).
    pub fit_error: Vec<f64>,
    /// Faces that could not be rebuilt ("Face12: reason").
    pub failures: Vec<String>,
    /// Sewing tolerance used (mm).
    pub sew_tolerance: f64,
}
