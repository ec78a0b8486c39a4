//! Non-uniform rational B-splines: surfaces and curves, evaluated with derivatives.
//!
//! Data layout follows OCCT (distinct knots + multiplicities, poles, optional weights) so that
//! the bridge copies arrays without reinterpreting them; evaluation follows The NURBS Book
//! (Piegl & Tiller, 2nd ed., A2.1–A2.3, A3.6, A4.4).
mod curve;
mod surface;

pub use curve::{BSplineCurve, BSplineCurve2, BSplineCurve3};
pub use surface::{BSplineSurface, SurfaceDerivatives};
