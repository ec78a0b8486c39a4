//! Non-uniform rational B-splines: surfaces and curves, evaluated with derivatives.
//!
//! Data layout follows OCCT (distinct knots + multiplicities, poles, optional weights) so that
//! the bridge copies arrays without reinterpreting them; evaluation follows The NURBS Book
//! (Piegl & Tiller, 2nd ed., A2.1–A2.3, A3.2, A3.6, A4.2, A4.4). Evaluation allocates nothing:
//! basis functions live in stack arrays sized for [`MAX_DEGREE`].
//!
//! ```
//! use asbuilt_core::nurbs::BSplineCurve3;
//! use nalgebra::Point3;
//! // Quarter circle of radius 2 as a rational quadratic Bézier arc.
//! let w = std::f64::consts::FRAC_1_SQRT_2;
//! let arc = BSplineCurve3::new(
//!     2, vec![0.0, 1.0], vec![3, 3],
//!     vec![Point3::new(2.0, 0.0, 0.0), Point3::new(2.0, 2.0, 0.0), Point3::new(0.0, 2.0, 0.0)],
//!     vec![1.0, w, 1.0],
//! ).unwrap();
//! assert!((arc.point(0.37).coords.norm() - 2.0).abs() < 1e-14);
//! ```
mod basis;
mod curve;
mod knot;
mod surface;

pub(crate) use basis::{basis_on_span, eval_basis};
pub use basis::MAX_DEGREE;
pub use curve::{BSplineCurve, BSplineCurve2, BSplineCurve3, ControlPoint, CurveDerivatives};
pub use surface::{BSplineSurface, SurfaceDerivatives};
