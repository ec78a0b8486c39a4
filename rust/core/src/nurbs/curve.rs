//! NURBS curves in 2-D (pcurves) and 3-D (edge curves).
use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

/// A clamped NURBS curve with points of type `P` (`Point2<f64>` or `Point3<f64>`), laid out
/// as OCCT's `Geom(2d)_BSplineCurve`: distinct knots + multiplicities, end multiplicities
/// `degree + 1`, `weights` empty for a polynomial curve. `periodic` as for
/// [`super::BSplineSurface::periodic_u`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BSplineCurve<P> {
    /// Degree.
    pub degree: usize,
    /// Distinct knots, increasing.
    pub knots: Vec<f64>,
    /// Multiplicity of each knot.
    pub mults: Vec<u32>,
    /// Control points.
    pub poles: Vec<P>,
    /// Weights (empty = all 1).
    pub weights: Vec<f64>,
    /// Periodic in the source.
    pub periodic: bool,
}

/// A pcurve: a curve in a surface's (u, v) parameter plane.
pub type BSplineCurve2 = BSplineCurve<Point2<f64>>;
/// A 3-D edge curve.
pub type BSplineCurve3 = BSplineCurve<Point3<f64>>;
