//! Tensor-product NURBS surface.
use nalgebra::{Point3, Unit, Vector3, Vector4};
use serde::{Deserialize, Serialize};

use super::basis::{eval_basis, normalize_param, pole_count, validate_knots};
use crate::{Error, Result};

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
///
/// Evaluation assumes [`BSplineSurface::validate`] passed (the bridge and [`BSplineSurface::new`]
/// check it); on invalid data it may panic or return garbage, never undefined behaviour.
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

/// `du × dv` counts as degenerate below `ANISO (|du| + |dv|)² + ROUND (|du| + |dv|) |S|`.
///
/// NOTE: at an exact pole the collapsed derivative is not zero but rounding noise of the pole
/// coordinates (~1e-16 |S|), hence the `|S|` term; the first term catches points so close to
/// a pole (1e-10 relative) that the limit normal is the better answer there anyway.
const NORMAL_ANISO: f64 = 1e-10;
/// See [`NORMAL_ANISO`].
const NORMAL_ROUND: f64 = 1e-13;

impl BSplineSurface {
    /// Builds a surface from OCCT-style arrays and [validates](Self::validate) it.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] as listed for [`Self::validate`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        degree_u: usize,
        degree_v: usize,
        knots_u: Vec<f64>,
        mults_u: Vec<u32>,
        knots_v: Vec<f64>,
        mults_v: Vec<u32>,
        poles: Vec<Point3<f64>>,
        weights: Vec<f64>,
    ) -> Result<Self> {
        let s = BSplineSurface {
            degree_u,
            degree_v,
            knots_u,
            mults_u,
            knots_v,
            mults_v,
            poles,
            weights,
            periodic_u: false,
            periodic_v: false,
        };
        s.validate()?;
        Ok(s)
    }

    /// A rational or polynomial Bézier patch on `[0, 1]²` with `(degree_u + 1) x (degree_v + 1)`
    /// poles, u-major.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] as listed for [`Self::validate`] (wrong pole or weight count, ...).
    pub fn bezier(degree_u: usize, degree_v: usize, poles: Vec<Point3<f64>>, weights: Vec<f64>) -> Result<Self> {
        let mu = degree_u as u32 + 1;
        let mv = degree_v as u32 + 1;
        Self::new(degree_u, degree_v, vec![0.0, 1.0], vec![mu, mu], vec![0.0, 1.0], vec![mv, mv], poles, weights)
    }

    /// Marks the directions in which the source surface was periodic (parameters then wrap).
    pub fn with_periodic(mut self, periodic_u: bool, periodic_v: bool) -> Self {
        self.periodic_u = periodic_u;
        self.periodic_v = periodic_v;
        self
    }

    /// Checks the data against the layout contract of the type.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] with `what = "B-spline surface"` and a message naming the field and
    /// index: a degree of 0 or above 25 ([`MAX_DEGREE`](super::MAX_DEGREE)); fewer than 2 knots;
    /// `mults_*` and `knots_*` of different lengths; a knot that is not finite or not strictly
    /// above its predecessor; an end multiplicity other than `degree + 1`; an interior one of 0
    /// or above the degree; a `poles` count other than `nu * nv`; a non-finite pole; a
    /// non-empty `weights` whose length is not the pole count; a weight that is not finite and > 0.
    pub fn validate(&self) -> Result<()> {
        const WHAT: &str = "B-spline surface";
        let nu = validate_knots(WHAT, "u", self.degree_u, &self.knots_u, &self.mults_u)?;
        let nv = validate_knots(WHAT, "v", self.degree_v, &self.knots_v, &self.mults_v)?;
        if self.poles.len() != nu * nv {
            return Err(Error::input(
                WHAT,
                format!("poles has {} entries: expected nu * nv = {nu} * {nv} = {}", self.poles.len(), nu * nv),
            ));
        }
        if let Some(i) = self.poles.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
            return Err(Error::input(WHAT, format!("poles[{i}] = {:?} is not finite", self.poles[i].coords.as_slice())));
        }
        validate_weights(WHAT, &self.weights, self.poles.len())
    }

    /// Number of poles along u.
    pub fn nu(&self) -> usize {
        pole_count(self.degree_u, &self.mults_u)
    }

    /// Number of poles along v.
    pub fn nv(&self) -> usize {
        pole_count(self.degree_v, &self.mults_v)
    }

    /// Parameter domain `[umin, umax, vmin, vmax]` (first and last knots).
    pub fn domain(&self) -> [f64; 4] {
        [self.knots_u[0], self.knots_u[self.knots_u.len() - 1], self.knots_v[0], self.knots_v[self.knots_v.len() - 1]]
    }

    /// Whether the surface has weights (an all-equal weight vector still counts as rational).
    pub fn is_rational(&self) -> bool {
        !self.weights.is_empty()
    }

    /// Brings `(u, v)` into the domain: wrapped in a periodic direction, clamped otherwise.
    ///
    /// NaN stays NaN (and evaluates to NaN coordinates); an infinite parameter clamps, or becomes
    /// NaN in a periodic direction.
    pub fn normalize_params(&self, u: f64, v: f64) -> (f64, f64) {
        let [u0, u1, v0, v1] = self.domain();
        (normalize_param(u, u0, u1, self.periodic_u), normalize_param(v, v0, v1, self.periodic_v))
    }

    /// S(u, v). Parameters outside the domain are handled as in [`Self::normalize_params`].
    ///
    /// Cost O(p_u p_v + p_u² + p_v² + number of knots), no allocation.
    pub fn point(&self, u: f64, v: f64) -> Point3<f64> {
        let (u, v) = self.normalize_params(u, v);
        let (pu, pv) = (self.degree_u, self.degree_v);
        let bu = eval_basis(u, pu, &self.knots_u, &self.mults_u, 0);
        let bv = eval_basis(v, pv, &self.knots_v, &self.mults_v, 0);
        let nv = self.nv();
        let rational = self.is_rational();
        // Relative to a pole of the span, as in `derivatives` (same operations, same bits).
        let origin = self.poles[bu.first * nv + bv.first].coords;
        let mut acc = Vector4::zeros();
        for a in 0..=pu {
            let row = (bu.first + a) * nv + bv.first;
            let mut tmp = Vector4::zeros();
            for b in 0..=pv {
                tmp += bv.ders[0][b] * self.homogeneous_rel(row + b, rational, &origin);
            }
            acc += bu.ders[0][a] * tmp;
        }
        // Polynomial: Σ N = 1 up to rounding; dividing would only add rounding.
        if rational {
            Point3::from(acc.xyz() / acc.w + origin)
        } else {
            Point3::from(acc.xyz() + origin)
        }
    }

    /// S and its partial derivatives up to second order at `(u, v)`.
    ///
    /// Homogeneous derivatives by The NURBS Book A3.6 (SurfaceDerivsAlg1), then the quotient
    /// rule of A4.4 (RatSurfaceDerivs), so rational surfaces are exact. Parameters outside the
    /// domain as in [`Self::normalize_params`]; at a knot the derivatives are those of the span
    /// to the right (left at the upper end), as in OCCT.
    pub fn derivatives(&self, u: f64, v: f64) -> SurfaceDerivatives {
        let (u, v) = self.normalize_params(u, v);
        let (pu, pv) = (self.degree_u, self.degree_v);
        let bu = eval_basis(u, pu, &self.knots_u, &self.mults_u, 2);
        let bv = eval_basis(v, pv, &self.knots_v, &self.mults_v, 2);
        let nv = self.nv();
        let rational = self.is_rational();
        // Affine invariance: summing poles relative to one pole of the span keeps the rounding
        // of the quotient rule at the scale of the patch, not of its distance from the origin
        // (parts far from the origin, derivatives at a collapsed pole).
        let origin = self.poles[bu.first * nv + bv.first].coords;
        // a[k][l] = ∂^{k+l} Sw / ∂u^k ∂v^l for k + l <= 2 (a[1][2] etc. unused).
        let mut a = [[Vector4::<f64>::zeros(); 3]; 3];
        for r in 0..=pu {
            let row = (bu.first + r) * nv + bv.first;
            // tmp[l] = Σ_s N^{(l)}_s(v) Pw_{r,s}: the inner sum of A3.6.
            let mut tmp = [Vector4::<f64>::zeros(); 3];
            for s in 0..=pv {
                let pw = self.homogeneous_rel(row + s, rational, &origin);
                tmp[0] += bv.ders[0][s] * pw;
                tmp[1] += bv.ders[1][s] * pw;
                tmp[2] += bv.ders[2][s] * pw;
            }
            let (n0, n1, n2) = (bu.ders[0][r], bu.ders[1][r], bu.ders[2][r]);
            a[0][0] += n0 * tmp[0];
            a[0][1] += n0 * tmp[1];
            a[0][2] += n0 * tmp[2];
            a[1][0] += n1 * tmp[0];
            a[1][1] += n1 * tmp[1];
            a[2][0] += n2 * tmp[0];
        }
        if !rational {
            return SurfaceDerivatives {
                point: Point3::from(a[0][0].xyz() + origin),
                du: a[1][0].xyz(),
                dv: a[0][1].xyz(),
                duu: a[2][0].xyz(),
                duv: a[1][1].xyz(),
                dvv: a[0][2].xyz(),
            };
        }
        // A4.4 written out for order 2: S_kl = (A_kl - Σ binom · w_ij S_{k-i, l-j}) / w.
        let w = a[0][0].w;
        let (wu, wv, wuu, wuv, wvv) = (a[1][0].w, a[0][1].w, a[2][0].w, a[1][1].w, a[0][2].w);
        let s = a[0][0].xyz() / w;
        let su = (a[1][0].xyz() - wu * s) / w;
        let sv = (a[0][1].xyz() - wv * s) / w;
        let suu = (a[2][0].xyz() - 2.0 * wu * su - wuu * s) / w;
        let svv = (a[0][2].xyz() - 2.0 * wv * sv - wvv * s) / w;
        let suv = (a[1][1].xyz() - wv * su - wu * sv - wuv * s) / w;
        SurfaceDerivatives { point: Point3::from(s + origin), du: su, dv: sv, duu: suu, duv: suv, dvv: svv }
    }

    /// Unit normal `du × dv` at `(u, v)`, oriented as the parametrisation (not as a B-rep face).
    ///
    /// Where `du × dv` degenerates (a collapsed pole row as at a sphere pole or cone apex; the
    /// test is `|du × dv| <= 1e-10 L² + 1e-13 L |S|` with `L = |du| + |dv|`), returns the one-sided limit normal approached from
    /// inside the domain, from the first-order Taylor expansion of `du × dv`:
    /// `h (duu × dv + du × duv) + k (duv × dv + du × dvv)`, with `h` (resp. `k`) = -1 in the upper
    /// half of the u (v) domain and +1 in the lower half, i.e. pointing away from the nearer end.
    /// This is the exact surface normal at a pole of a sphere, cone or revolved surface (poles
    /// sit on domain edges); at a degenerate point inside the domain it is one of the one-sided
    /// limits. NOTE: within ~1e-8 (relative, in parameter) of a pole the direction of `du` is
    /// itself rounding-limited, so the normal there is good to about `1e-16 / distance`. Returns `None` if that also vanishes (e.g. all
    /// poles coincide) or the input is NaN.
    pub fn normal(&self, u: f64, v: f64) -> Option<Unit<Vector3<f64>>> {
        let d = self.derivatives(u, v);
        let n = d.du.cross(&d.dv);
        let len = d.du.norm() + d.dv.norm();
        if n.norm() > NORMAL_ANISO * len * len + NORMAL_ROUND * len * d.point.coords.norm() {
            return Unit::try_new(n, 0.0);
        }
        // The degenerate line is almost always a domain edge (pole row); approach it from the
        // interior, i.e. step away from the nearer end.
        let (u, v) = self.normalize_params(u, v);
        let [u0, u1, v0, v1] = self.domain();
        let h = if u - u0 > u1 - u { -1.0 } else { 1.0 };
        let k = if v - v0 > v1 - v { -1.0 } else { 1.0 };
        let nu = d.duu.cross(&d.dv) + d.du.cross(&d.duv);
        let nv = d.duv.cross(&d.dv) + d.du.cross(&d.dvv);
        let lim = h * nu + k * nv;
        let lscale = d.duu.norm() * d.dv.norm() + d.duv.norm() * (d.du.norm() + d.dv.norm()) + d.du.norm() * d.dvv.norm();
        // Also None for NaN input, where every comparison fails.
        if lim.norm() > 1e-12 * lscale {
            Unit::try_new(lim, 0.0)
        } else {
            None
        }
    }

    /// Pole `idx` minus `origin` in homogeneous form.
    #[inline(always)]
    fn homogeneous_rel(&self, idx: usize, rational: bool, origin: &Vector3<f64>) -> Vector4<f64> {
        let p = self.poles[idx].coords - origin;
        let w = if rational { self.weights[idx] } else { 1.0 };
        Vector4::new(w * p.x, w * p.y, w * p.z, w)
    }
}

/// Checks `weights`: empty, or `n` finite positive values.
pub(crate) fn validate_weights(what: &str, weights: &[f64], n: usize) -> Result<()> {
    if weights.is_empty() {
        return Ok(());
    }
    if weights.len() != n {
        return Err(Error::input(
            what,
            format!("weights has {} entries: expected 0 (polynomial) or one per pole ({n})", weights.len()),
        ));
    }
    if let Some(i) = weights.iter().position(|w| !(w.is_finite() && *w > 0.0)) {
        return Err(Error::input(what, format!("weights[{i}] = {}: expected finite and > 0", weights[i])));
    }
    Ok(())
}
