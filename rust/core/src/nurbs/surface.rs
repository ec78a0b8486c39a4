//! Tensor-product NURBS surface.
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// A clamped (non-periodic form) NURBS surface, laid out as OCCT's `Geom_BSplineSurface`.
///
/// - `knots_u` are the distinct knots, `mults_u` their multiplicities; the end multiplicities
///   are `degree_u + 1` (clamped). Same for v.
/// - `poles` has `nu * nv` entries, index `i * nv + j` for pole (i along u, j along v), where
///   `nu = sum(mults_u) - degree_u - 1`.
/// - `weights` is empty for a polynomial surface, else one weight per pole, all > 0.
/// - `periodic_u`: the surface was periodic in u in OCCT (cylinder, torus, periodic B-spline);
///   its data is the equivalent clamped form, closed in u with period = knot span. Parameters
///   outside the span may be wrapped.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BSplineSurface {
    /// Degree in u.
    pub degree_u: usize,
    /// Degree in v.
    pub degree_v: usize,
    /// Distinct knots in u, increasing.
    pub knots_u: Vec<f64>,
    /// Multiplicity of each u knot.
    pub mults_u: Vec<u32>,
    /// Distinct knots in v, increasing.
    pub knots_v: Vec<f64>,
    /// Multiplicity of each v knot.
    pub mults_v: Vec<u32>,
    /// Control points, u-major (`i * nv + j`).
    pub poles: Vec<Point3<f64>>,
    /// Weights (empty = all 1).
    pub weights: Vec<f64>,
    /// Periodic in u in the source (see type doc).
    pub periodic_u: bool,
    /// Periodic in v in the source.
    pub periodic_v: bool,
}

/// Position and derivatives of a surface at one (u, v).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceDerivatives {
    /// S(u, v).
    pub point: Point3<f64>,
    /// ∂S/∂u.
    pub du: Vector3<f64>,
    /// ∂S/∂v.
    pub dv: Vector3<f64>,
    /// ∂²S/∂u².
    pub duu: Vector3<f64>,
    /// ∂²S/∂u∂v.
    pub duv: Vector3<f64>,
    /// ∂²S/∂v².
    pub dvv: Vector3<f64>,
}
