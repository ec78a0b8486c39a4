//! NURBS curves in 2-D (pcurves) and 3-D (edge curves).
use nalgebra::{Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::basis::{eval_basis, normalize_param, pole_count, validate_knots};
use super::surface::validate_weights;
use crate::{Error, Result};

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

/// A control point type a [`BSplineCurve`] can be evaluated with: `Point2<f64>` or `Point3<f64>`.
///
/// Evaluation runs in homogeneous `[x, y, z, w]` arrays (z = 0 in 2-D), so one code path serves
/// both dimensions without allocation.
pub trait ControlPoint: Copy {
    /// The matching vector type (`Vector2<f64>` / `Vector3<f64>`).
    type Vector: Copy + std::fmt::Debug + PartialEq;
    /// Coordinates padded with zeros to three.
    fn to_xyz(&self) -> [f64; 3];
    /// The point with the first `dim` of `c`.
    fn point_from_xyz(c: [f64; 3]) -> Self;
    /// The vector with the first `dim` of `c`.
    fn vector_from_xyz(c: [f64; 3]) -> Self::Vector;
}

impl ControlPoint for Point2<f64> {
    type Vector = Vector2<f64>;
    #[inline(always)]
    fn to_xyz(&self) -> [f64; 3] {
        [self.x, self.y, 0.0]
    }
    #[inline(always)]
    fn point_from_xyz(c: [f64; 3]) -> Self {
        Point2::new(c[0], c[1])
    }
    #[inline(always)]
    fn vector_from_xyz(c: [f64; 3]) -> Self::Vector {
        Vector2::new(c[0], c[1])
    }
}

impl ControlPoint for Point3<f64> {
    type Vector = Vector3<f64>;
    #[inline(always)]
    fn to_xyz(&self) -> [f64; 3] {
        [self.x, self.y, self.z]
    }
    #[inline(always)]
    fn point_from_xyz(c: [f64; 3]) -> Self {
        Point3::new(c[0], c[1], c[2])
    }
    #[inline(always)]
    fn vector_from_xyz(c: [f64; 3]) -> Self::Vector {
        Vector3::new(c[0], c[1], c[2])
    }
}

/// Position and derivatives of a curve at one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurveDerivatives<P: ControlPoint> {
    /// C(t).
    pub point: P,
    /// C'(t).
    pub d1: P::Vector,
    /// C''(t).
    pub d2: P::Vector,
}

impl<P: ControlPoint> BSplineCurve<P> {
    /// Builds a non-periodic curve from OCCT-style arrays and [validates](Self::validate) it.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] as listed for [`Self::validate`].
    pub fn new(degree: usize, knots: Vec<f64>, mults: Vec<u32>, poles: Vec<P>, weights: Vec<f64>) -> Result<Self> {
        let c = BSplineCurve { degree, knots, mults, poles, weights, periodic: false };
        c.validate()?;
        Ok(c)
    }

    /// Marks the curve as periodic in the source (parameters then wrap).
    pub fn with_periodic(mut self, periodic: bool) -> Self {
        self.periodic = periodic;
        self
    }

    /// Checks the data against the layout contract of the type.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] with `what = "B-spline curve"` and a message naming the field and
    /// index: a degree of 0 or above 25; fewer than 2 knots; `mults` and `knots` of different
    /// lengths; a knot that is not finite or not strictly above its predecessor; an end
    /// multiplicity other than `degree + 1`; an interior one of 0 or above the degree; a pole
    /// count other than `sum(mults) - degree - 1`; a non-finite pole; a non-empty `weights`
    /// whose length is not the pole count; a weight that is not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        const WHAT: &str = "B-spline curve";
        let n = validate_knots(WHAT, "", self.degree, &self.knots, &self.mults)?;
        if self.poles.len() != n {
            return Err(Error::input(
                WHAT,
                format!("poles has {} entries: expected sum(mults) - degree - 1 = {n}", self.poles.len()),
            ));
        }
        if let Some(i) = self.poles.iter().position(|p| !p.to_xyz().iter().all(|c| c.is_finite())) {
            return Err(Error::input(WHAT, format!("poles[{i}] = {:?} is not finite", self.poles[i].to_xyz())));
        }
        validate_weights(WHAT, &self.weights, self.poles.len())
    }

    /// Number of poles (`sum(mults) - degree - 1`).
    pub fn pole_count(&self) -> usize {
        pole_count(self.degree, &self.mults)
    }

    /// Parameter domain `[tmin, tmax]` (first and last knots).
    pub fn domain(&self) -> [f64; 2] {
        [self.knots[0], self.knots[self.knots.len() - 1]]
    }

    /// Whether the curve has weights.
    pub fn is_rational(&self) -> bool {
        !self.weights.is_empty()
    }

    /// Brings `t` into the domain: wrapped if periodic, clamped otherwise; NaN stays NaN.
    pub fn normalize_param(&self, t: f64) -> f64 {
        let [t0, t1] = self.domain();
        normalize_param(t, t0, t1, self.periodic)
    }

    /// C(t). Parameters outside the domain as in [`Self::normalize_param`]; no allocation.
    pub fn point(&self, t: f64) -> P {
        let h = self.homogeneous_ders(t, 0);
        if self.is_rational() {
            P::point_from_xyz(div(h[0], h[0][3]))
        } else {
            P::point_from_xyz(xyz(h[0]))
        }
    }

    /// C(t), C'(t) and C''(t).
    ///
    /// Homogeneous derivatives (The NURBS Book A3.2) and the quotient rule of A4.2
    /// (RatCurveDerivs) for rational curves. At a knot the derivatives are those of the span to
    /// the right (left at the upper end).
    pub fn derivatives(&self, t: f64) -> CurveDerivatives<P> {
        let [a0, a1, a2] = self.homogeneous_ders(t, 2);
        if !self.is_rational() {
            return CurveDerivatives {
                point: P::point_from_xyz(xyz(a0)),
                d1: P::vector_from_xyz(xyz(a1)),
                d2: P::vector_from_xyz(xyz(a2)),
            };
        }
        let (w, w1, w2) = (a0[3], a1[3], a2[3]);
        let mut c = [0.0; 3];
        let mut c1 = [0.0; 3];
        let mut c2 = [0.0; 3];
        for k in 0..3 {
            c[k] = a0[k] / w;
            c1[k] = (a1[k] - w1 * c[k]) / w;
            c2[k] = (a2[k] - 2.0 * w1 * c1[k] - w2 * c[k]) / w;
        }
        CurveDerivatives { point: P::point_from_xyz(c), d1: P::vector_from_xyz(c1), d2: P::vector_from_xyz(c2) }
    }

    /// Derivatives `0..=order` of the homogeneous curve `Σ N_i (w_i P_i, w_i)`.
    #[inline]
    fn homogeneous_ders(&self, t: f64, order: usize) -> [[f64; 4]; 3] {
        let t = self.normalize_param(t);
        let p = self.degree;
        let b = eval_basis(t, p, &self.knots, &self.mults, order);
        let rational = self.is_rational();
        let mut out = [[0.0; 4]; 3];
        for r in 0..=p {
            let idx = b.first + r;
            let c = self.poles[idx].to_xyz();
            let w = if rational { self.weights[idx] } else { 1.0 };
            let pw = [w * c[0], w * c[1], w * c[2], w];
            for (k, o) in out.iter_mut().enumerate().take(order + 1) {
                let n = b.ders[k][r];
                for (oc, pc) in o.iter_mut().zip(pw) {
                    *oc += n * pc;
                }
            }
        }
        out
    }
}

#[inline(always)]
fn xyz(a: [f64; 4]) -> [f64; 3] {
    [a[0], a[1], a[2]]
}

#[inline(always)]
fn div(a: [f64; 4], w: f64) -> [f64; 3] {
    [a[0] / w, a[1] / w, a[2] / w]
}
