//! Closed-form closest points on planes, cylinders, cones, spheres and ring tori, and the map
//! from their analytic parameters to the parameters of the face's NURBS.
//!
//! On these surfaces the distance from a point `p` has at most one local minimum (two on a
//! cone: one per nappe) away from the axis, poles and tube core, and it is found in closed form
//! in the meridian plane through `p`. A trimmed face's closest point is then that foot when it
//! lies inside the trim, else on the boundary — no Newton, no tessellation seed.
//!
//! The NURBS (u, v) of a foot come from the analytic parameters through an exact map per
//! direction: affine, or a chain of rational quadratic arcs (OCCT's conversion of circles:
//! inside a span of angle `Δ`, `tan((θ - θ_mid) / 2) = tan(Δ / 4) (2 s - 1)`). A face only gets
//! the closed form when [`AnalyticFace::new`] verified that map, the surface parameters and the
//! orientation against its NURBS on a grid; anything else stays with Newton.
use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Vector3};

use crate::design::{DesignFace, SurfaceKind};
use crate::nurbs::BSplineSurface;

/// Radius of the degenerate zone (axis, pole, apex, tube core) relative to the surface size:
/// inside it the closed form hands over to Newton.
const DEGENERATE_REL: f64 = 1e-7;

/// Geometric type and size.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Shape {
    Plane,
    Cylinder {
        r: f64,
    },
    /// `r` at v = 0, `sin`/`cos` of the (signed) semi-angle.
    Cone {
        r: f64,
        sin: f64,
        cos: f64,
    },
    Sphere {
        r: f64,
    },
    /// Ring torus only (`small < big`).
    Torus {
        big: f64,
        small: f64,
    },
}

/// A plane, cylinder, cone, sphere or ring torus in OCCT's parametrisation:
/// - plane `O + u X + v Y`;
/// - cylinder `O + R (cos u X + sin u Y) + v Z`;
/// - cone `O + (R + v sin a) (cos u X + sin u Y) + v cos a Z`;
/// - sphere `O + R cos v (cos u X + sin u Y) + R sin v Z`;
/// - torus `O + (R + r cos v) (cos u X + sin u Y) + r sin v Z`.
#[derive(Clone, Debug)]
pub struct AnalyticSurface {
    shape: Shape,
    o: Point3<f64>,
    x: Vector3<f64>,
    y: Vector3<f64>,
    z: Vector3<f64>,
}

/// A local minimum of the distance to an analytic surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticFoot {
    /// Foot point.
    pub point: Point3<f64>,
    /// Analytic parameters (angles in radians, in (-π, π] for the first angle).
    pub params: [f64; 2],
    /// Squared distance (mm²).
    pub dist2: f64,
    /// `(p - foot) · n` with `n` the surface's natural normal ([`AnalyticSurface::normal`]).
    pub signed: f64,
}

/// The local minima of the distance from one point.
#[derive(Clone, Copy, Debug)]
pub enum Feet {
    /// `feet[..count]`, nearest first; `lower_bound` is the distance to the whole untrimmed
    /// surface (even when `count` is 0: the minimum is then the cone apex).
    Found {
        /// The local minima.
        feet: [AnalyticFoot; 2],
        /// How many of `feet` are set.
        count: usize,
        /// Distance (mm) from the point to the untrimmed surface.
        lower_bound: f64,
    },
    /// The point is (nearly) on the axis, at the centre or on the tube core: the minima form a
    /// circle or a sphere, or the foot is at a pole or the apex.
    Degenerate,
}

const NO_FOOT: AnalyticFoot =
    AnalyticFoot { point: Point3::new(0.0, 0.0, 0.0), params: [0.0; 2], dist2: f64::INFINITY, signed: 0.0 };

impl AnalyticSurface {
    /// The surface of `kind`, or None for B-spline / other kinds, non-orthonormal frames,
    /// non-positive radii and non-ring tori.
    pub fn from_kind(kind: &SurfaceKind) -> Option<Self> {
        let (frame, shape) = match kind {
            SurfaceKind::Plane { frame } => (frame, Shape::Plane),
            SurfaceKind::Cylinder { frame, radius } => (frame, Shape::Cylinder { r: *radius }),
            SurfaceKind::Cone { frame, ref_radius, semi_angle } => {
                (frame, Shape::Cone { r: *ref_radius, sin: semi_angle.sin(), cos: semi_angle.cos() })
            }
            SurfaceKind::Sphere { frame, radius } => (frame, Shape::Sphere { r: *radius }),
            SurfaceKind::Torus { frame, major_radius, minor_radius } => {
                (frame, Shape::Torus { big: *major_radius, small: *minor_radius })
            }
            SurfaceKind::BSpline | SurfaceKind::Other { .. } => return None,
        };
        let ok = match shape {
            Shape::Plane => true,
            Shape::Cylinder { r } | Shape::Sphere { r } => r.is_finite() && r > 0.0,
            // A cone needs 0 < |a| < π/2: cos > 0 and sin != 0.
            Shape::Cone { r, sin, cos } => r.is_finite() && r >= 0.0 && cos > 1e-9 && sin.abs() > 1e-9,
            Shape::Torus { big, small } => big.is_finite() && small > 0.0 && small < big,
        };
        let (x, y, z) = (frame.x, frame.y, frame.z);
        let unit = |v: &Vector3<f64>| (v.norm() - 1.0).abs() <= 1e-12;
        let orth = x.dot(&y).abs() <= 1e-12 && x.dot(&z).abs() <= 1e-12 && y.dot(&z).abs() <= 1e-12;
        let finite = frame.origin.coords.iter().chain(x.iter()).chain(y.iter()).chain(z.iter()).all(|c| c.is_finite());
        (ok && finite && unit(&x) && unit(&y) && unit(&z) && orth).then_some(AnalyticSurface {
            shape,
            o: frame.origin,
            x,
            y,
            z,
        })
    }

    /// Size used for the degenerate zones (mm).
    fn size(&self) -> f64 {
        match self.shape {
            Shape::Plane => 1.0,
            Shape::Cylinder { r } | Shape::Sphere { r } => r,
            Shape::Cone { r, .. } => r.max(1.0),
            Shape::Torus { small, .. } => small,
        }
    }

    /// True when the first (second) parameter is an angle.
    fn angular(&self) -> [bool; 2] {
        match self.shape {
            Shape::Plane => [false, false],
            Shape::Cylinder { .. } | Shape::Cone { .. } => [true, false],
            Shape::Sphere { .. } | Shape::Torus { .. } => [true, true],
        }
    }

    /// The point at analytic parameters `t`.
    pub fn point(&self, t: [f64; 2]) -> Point3<f64> {
        let [u, v] = t;
        let e = |u: f64| self.x * u.cos() + self.y * u.sin();
        match self.shape {
            Shape::Plane => self.o + self.x * u + self.y * v,
            Shape::Cylinder { r } => self.o + e(u) * r + self.z * v,
            Shape::Cone { r, sin, cos } => self.o + e(u) * (r + v * sin) + self.z * (v * cos),
            Shape::Sphere { r } => self.o + e(u) * (r * v.cos()) + self.z * (r * v.sin()),
            Shape::Torus { big, small } => self.o + e(u) * (big + small * v.cos()) + self.z * (small * v.sin()),
        }
    }

    /// The natural unit normal at analytic parameters `t`: the plane's Z, away from the axis
    /// (cylinder, cone nappe at positive radius), away from the centre (sphere) or the tube
    /// core (torus). A face's outward normal is this times a constant sign.
    pub fn normal(&self, t: [f64; 2]) -> Vector3<f64> {
        let [u, v] = t;
        let e = self.x * u.cos() + self.y * u.sin();
        match self.shape {
            Shape::Plane => self.z,
            Shape::Cylinder { .. } => e,
            Shape::Cone { sin, cos, .. } => e * cos - self.z * sin,
            Shape::Sphere { .. } | Shape::Torus { .. } => e * v.cos() + self.z * v.sin(),
        }
    }

    /// Analytic parameters of a point on (or near) the surface; None in a degenerate zone
    /// where the first angle is undefined (axis, pole, apex).
    pub fn params_of(&self, q: &Point3<f64>) -> Option<[f64; 2]> {
        let (t, defined) = self.params_raw(q);
        defined.then_some(t)
    }

    /// Analytic parameters of a point, and whether the first one is defined (off the axis).
    fn params_raw(&self, q: &Point3<f64>) -> ([f64; 2], bool) {
        let d = q - self.o;
        let (x, y, z) = (d.dot(&self.x), d.dot(&self.y), d.dot(&self.z));
        let rho = x.hypot(y);
        let defined = matches!(self.shape, Shape::Plane) || rho > DEGENERATE_REL * self.size();
        let t = match self.shape {
            Shape::Plane => [x, y],
            Shape::Cylinder { .. } => [y.atan2(x), z],
            Shape::Cone { sin, cos, r } => {
                // v from the axial coordinate; the angle flips on the nappe of negative radius.
                let v = z / cos;
                let rv = r + v * sin;
                [if rv >= 0.0 { y.atan2(x) } else { (-y).atan2(-x) }, v]
            }
            Shape::Sphere { .. } => [y.atan2(x), z.atan2(rho)],
            Shape::Torus { big, .. } => [y.atan2(x), z.atan2(rho - big)],
        };
        (t, defined)
    }

    /// The local minima of the distance from `p` to the untrimmed surface, in closed form.
    pub fn feet(&self, p: &Point3<f64>) -> Feet {
        let d = p - self.o;
        let (x, y, z) = (d.dot(&self.x), d.dot(&self.y), d.dot(&self.z));
        let one = |f: AnalyticFoot| Feet::Found { feet: [f, NO_FOOT], count: 1, lower_bound: f.signed.abs() };
        if let Shape::Plane = self.shape {
            return one(AnalyticFoot { point: p - self.z * z, params: [x, y], dist2: z * z, signed: z });
        }
        let rho = x.hypot(y);
        let eps = DEGENERATE_REL * self.size();
        if !(rho > eps) {
            return Feet::Degenerate;
        }
        // Radial unit vector of p and its angle.
        let w = self.x * x + self.y * y;
        let er = w / rho;
        let th = y.atan2(x);
        match self.shape {
            Shape::Plane => unreachable!(),
            Shape::Cylinder { r } => {
                let s = rho - r;
                one(AnalyticFoot { point: p - er * s, params: [th, z], dist2: s * s, signed: s })
            }
            Shape::Sphere { r } => {
                let l = rho.hypot(z);
                let s = l - r;
                let point = p - (d / l) * s;
                one(AnalyticFoot { point, params: [th, z.atan2(rho)], dist2: s * s, signed: s })
            }
            Shape::Torus { big, small } => {
                let (a, b) = (rho - big, z);
                let l = a.hypot(b);
                if !(l > DEGENERATE_REL * small) {
                    return Feet::Degenerate;
                }
                let s = l - small;
                let point = p - (er * a + self.z * b) * (s / l);
                one(AnalyticFoot { point, params: [th, b.atan2(a)], dist2: s * s, signed: s })
            }
            Shape::Cone { r, sin, cos } => {
                // In the meridian plane (radial coordinate along er, axial along Z) the cone is
                // the lines A (R + v sin, v cos) and B (-(R + v sin), v cos). A foot is a local
                // minimum on the surface when it lies on p's side of the axis.
                let sa = (rho - r) * cos - z * sin;
                let va = (rho - r) * sin + z * cos;
                let ra = r + va * sin;
                let sb = -(rho + r) * cos - z * sin;
                let vb = -(rho + r) * sin + z * cos;
                let rb = r + vb * sin;
                let lower_bound = sa.abs().min(sb.abs());
                let zone = eps.max(DEGENERATE_REL * rho);
                if ra.abs() <= zone || rb.abs() <= zone {
                    // A foot at (or next to) the apex.
                    return Feet::Degenerate;
                }
                let mut feet = [NO_FOOT; 2];
                let mut count = 0;
                if ra > 0.0 {
                    let point = self.o + er * ra + self.z * (va * cos);
                    feet[count] = AnalyticFoot { point, params: [th, va], dist2: sa * sa, signed: sa };
                    count += 1;
                }
                if rb < 0.0 {
                    let thb = if th > 0.0 { th - PI } else { th + PI };
                    let point = self.o - er * rb + self.z * (vb * cos);
                    feet[count] = AnalyticFoot { point, params: [thb, vb], dist2: sb * sb, signed: sb };
                    count += 1;
                }
                if count == 2 && feet[1].dist2 < feet[0].dist2 {
                    feet.swap(0, 1);
                }
                Feet::Found { feet, count, lower_bound }
            }
        }
    }
}

/// Map of one analytic parameter to one NURBS parameter.
#[derive(Clone, Debug)]
enum Map1 {
    /// `nurbs = a + b t`.
    Affine { a: f64, b: f64 },
    /// Rational quadratic arcs: on knot span `[k[i], k[i+1]]` the angle runs from `phi[i]` to
    /// `phi[i+1]` (monotone in i); `tq[i] = tan((phi[i+1] - phi[i]) / 4)`.
    Arcs { k: Vec<f64>, phi: Vec<f64>, tq: Vec<f64> },
}

/// One direction: the map and the range of the analytic parameter over the NURBS domain.
#[derive(Clone, Debug)]
struct Dir {
    map: Map1,
    /// Analytic range covered by the domain, `lo < hi`.
    lo: f64,
    hi: f64,
    /// The parameter is an angle (wrapped by 2π into the range).
    angular: bool,
    /// NURBS domain in this direction.
    d0: f64,
    d1: f64,
}

/// Slack (radians or mm, relative) for parameters that leave the domain by rounding only.
const RANGE_EPS: f64 = 1e-12;

impl Dir {
    /// The NURBS parameter for analytic `t`, None outside the domain (beyond rounding).
    #[inline]
    fn eval(&self, t: f64) -> Option<f64> {
        let eps = RANGE_EPS * (1.0 + self.lo.abs().max(self.hi.abs()));
        let mut t = t;
        if self.angular {
            t = self.lo + (t - self.lo).rem_euclid(TAU);
            if t > self.hi + eps && t - TAU >= self.lo - eps {
                t -= TAU;
            }
        }
        if !(t >= self.lo - eps && t <= self.hi + eps) {
            return None;
        }
        let t = t.clamp(self.lo, self.hi);
        let n = match &self.map {
            Map1::Affine { a, b } => a + b * t,
            Map1::Arcs { k, phi, tq } => {
                let m = k.len() - 1;
                let inc = phi[m] > phi[0];
                let mut i = 0;
                while i + 1 < m && (if inc { t > phi[i + 1] } else { t < phi[i + 1] }) {
                    i += 1;
                }
                let mid = 0.5 * (phi[i] + phi[i + 1]);
                let s = (0.5 * (1.0 + (0.5 * (t - mid)).tan() / tq[i])).clamp(0.0, 1.0);
                k[i] + s * (k[i + 1] - k[i])
            }
        };
        Some(n.clamp(self.d0, self.d1))
    }
}

/// Map of the analytic parameters of a face to its NURBS parameters.
#[derive(Clone, Debug)]
enum UvMap {
    /// `uv = uv0 + m (t - t0)` (planes).
    Affine2 { t0: [f64; 2], m: [[f64; 2]; 2], uv0: [f64; 2], domain: [f64; 4] },
    /// One map per direction.
    Separable([Dir; 2]),
}

/// A side of the image of the NURBS domain: a segment, or a circle containing the side.
#[derive(Clone, Copy, Debug)]
enum Side {
    Segment(Point3<f64>, Point3<f64>),
    /// Centre, unit normal, radius.
    Circle(Point3<f64>, Vector3<f64>, f64),
}

impl Side {
    /// Distance from `p` (mm); for a circle, to the whole circle.
    #[inline]
    fn dist(&self, p: &Point3<f64>) -> f64 {
        match *self {
            Side::Segment(a, b) => {
                let ab = b - a;
                let l2 = ab.norm_squared();
                let t = if l2 > 0.0 { ((p - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
                (p - (a + ab * t)).norm()
            }
            Side::Circle(c, n, r) => {
                let d = p - c;
                let h = d.dot(&n);
                let rho = (d - n * h).norm();
                (rho - r).hypot(h)
            }
        }
    }
}

/// A face whose closest points have the closed form: its analytic surface, the verified map
/// to its NURBS parameters, the sign that makes [`AnalyticSurface::normal`] outward, and the
/// sides of its NURBS domain's image.
#[derive(Clone, Debug)]
pub struct AnalyticFace {
    surface: AnalyticSurface,
    map: UvMap,
    orient: f64,
    sides: Vec<Side>,
}

impl AnalyticFace {
    /// The closed form for `face`, or None when its kind has none or any check against its
    /// NURBS fails: the analytic surface must carry every NURBS grid point (to 1e-9 mm plus
    /// rounding), the parameter map must return each grid point's (u, v) (to 1e-9 mm in 3-D)
    /// and the outward normal must be a fixed sign times the natural one.
    pub fn new(face: &DesignFace) -> Option<Self> {
        let surface = AnalyticSurface::from_kind(&face.kind)?;
        let s = &face.surface;
        let [u0, u1, v0, v1] = s.domain();
        if !(u1 > u0 && v1 > v0) {
            return None;
        }
        let us = samples(&s.knots_u, 8);
        let vs = samples(&s.knots_v, 8);
        let map = match surface.shape {
            Shape::Plane => plane_map(&surface, s)?,
            _ => {
                let ang = surface.angular();
                let du = fit_dir(&surface, s, 0, &us, &vs, ang[0])?;
                let dv = fit_dir(&surface, s, 1, &vs, &us, ang[1])?;
                UvMap::Separable([du, dv])
            }
        };
        let sides = domain_sides(&surface, &map, s)?;
        let mut af = AnalyticFace { surface, map, orient: 0.0, sides };
        // Grid check.
        let mut scale: f64 = 1.0;
        for &u in &us {
            for &v in &vs {
                scale = scale.max((s.point(u, v) - af.surface.o).norm());
            }
        }
        let tol3 = 1e-9 + 1e-13 * scale;
        for &u in &us {
            for &v in &vs {
                let d = s.derivatives(u, v);
                let q = d.point;
                match af.surface.feet(&q) {
                    Feet::Found { lower_bound, .. } if lower_bound > tol3 + face.nurbs_tolerance => return None,
                    _ => {}
                }
                let Some(t) = af.surface.params_of(&q) else { continue };
                if (af.surface.point(t) - q).norm() > tol3 + face.nurbs_tolerance {
                    return None;
                }
                let uv = af.nurbs_uv(t)?;
                let back = s.point(uv[0], uv[1]);
                if (back - q).norm() > tol3 {
                    return None;
                }
                let n = d.du.cross(&d.dv);
                let len = d.du.norm() * d.dv.norm();
                if n.norm() > 1e-6 * len && len > 0.0 {
                    let n = n / n.norm() * if face.reversed { -1.0 } else { 1.0 };
                    let c = n.dot(&af.surface.normal(t));
                    if af.orient == 0.0 {
                        af.orient = if c > 0.0 { 1.0 } else { -1.0 };
                    }
                    if c * af.orient < 1.0 - 1e-9 {
                        return None;
                    }
                }
            }
        }
        (af.orient != 0.0).then_some(af)
    }

    /// The analytic surface.
    pub fn surface(&self) -> &AnalyticSurface {
        &self.surface
    }

    /// +1 or -1: the outward normal of the face is this times [`AnalyticSurface::normal`].
    pub fn orientation(&self) -> f64 {
        self.orient
    }

    /// Lower bound (mm) of the distance from `p` to the image of the NURBS domain when no
    /// local minimum of the untrimmed surface lies inside it: the patch's closest point is then
    /// on its sides.
    #[inline]
    pub fn outside_lower_bound(&self, p: &Point3<f64>) -> f64 {
        self.sides.iter().map(|s| s.dist(p)).fold(f64::INFINITY, f64::min)
    }

    /// NURBS (u, v) of the analytic parameters `t`, None outside the NURBS domain.
    #[inline]
    pub fn nurbs_uv(&self, t: [f64; 2]) -> Option<[f64; 2]> {
        match &self.map {
            UvMap::Affine2 { t0, m, uv0, domain } => {
                let (a, b) = (t[0] - t0[0], t[1] - t0[1]);
                let u = uv0[0] + m[0][0] * a + m[0][1] * b;
                let v = uv0[1] + m[1][0] * a + m[1][1] * b;
                let [u0, u1, v0, v1] = *domain;
                let eu = RANGE_EPS * (1.0 + u0.abs().max(u1.abs()));
                let ev = RANGE_EPS * (1.0 + v0.abs().max(v1.abs()));
                (u >= u0 - eu && u <= u1 + eu && v >= v0 - ev && v <= v1 + ev)
                    .then(|| [u.clamp(u0, u1), v.clamp(v0, v1)])
            }
            UvMap::Separable([du, dv]) => Some([du.eval(t[0])?, dv.eval(t[1])?]),
        }
    }
}

/// The sides of the image of the NURBS domain, from the analytic ranges of the two directions
/// (a direction that closes a full turn has no sides).
fn domain_sides(a: &AnalyticSurface, map: &UvMap, s: &BSplineSurface) -> Option<Vec<Side>> {
    let mut sides = Vec::new();
    let ([ulo, uhi], [vlo, vhi], ufull, vfull) = match map {
        UvMap::Affine2 { .. } => {
            let [u0, u1, v0, v1] = s.domain();
            let c = [s.point(u0, v0), s.point(u1, v0), s.point(u1, v1), s.point(u0, v1)];
            for i in 0..4 {
                sides.push(Side::Segment(c[i], c[(i + 1) % 4]));
            }
            return Some(sides);
        }
        UvMap::Separable([du, dv]) => {
            let full = |d: &Dir| d.angular && d.hi - d.lo >= TAU * (1.0 - 1e-9);
            ([du.lo, du.hi], [dv.lo, dv.hi], full(du), full(dv))
        }
    };
    if let Shape::Cone { r, sin, .. } = a.shape {
        // The apex inside the domain would be an interior point where the distance may have
        // its minimum without a foot: not handled.
        // (An apex at a domain end, to rounding, is a side of radius 0.)
        let (ra, rb) = (r + vlo * sin, r + vhi * sin);
        let eps = 1e-9 * (r.abs() + (vlo.abs() + vhi.abs()) * sin.abs()) + 1e-12;
        if ra * rb < 0.0 && ra.abs() > eps && rb.abs() > eps {
            return None;
        }
    }
    let (o, z) = (a.o, a.z);
    let e = |u: f64| a.x * u.cos() + a.y * u.sin();
    let de = |u: f64| a.y * u.cos() - a.x * u.sin();
    if !vfull {
        for v in [vlo, vhi] {
            sides.push(match a.shape {
                Shape::Cylinder { .. } | Shape::Cone { .. } => {
                    let q = a.point([0.0, v]);
                    let h = (q - o).dot(&z);
                    Side::Circle(o + z * h, z, (q - (o + z * h)).norm())
                }
                Shape::Sphere { r } => Side::Circle(o + z * (r * v.sin()), z, (r * v.cos()).abs()),
                Shape::Torus { big, small } => Side::Circle(o + z * (small * v.sin()), z, (big + small * v.cos()).abs()),
                Shape::Plane => return None,
            });
        }
    }
    if !ufull {
        for u in [ulo, uhi] {
            sides.push(match a.shape {
                Shape::Cylinder { .. } | Shape::Cone { .. } => Side::Segment(a.point([u, vlo]), a.point([u, vhi])),
                Shape::Sphere { r } => Side::Circle(o, de(u), r),
                Shape::Torus { big, small } => Side::Circle(o + e(u) * big, de(u), small),
                Shape::Plane => return None,
            });
        }
    }
    Some(sides)
}

/// The distinct knots and `per_span - 1` points inside each span.
fn samples(knots: &[f64], per_span: usize) -> Vec<f64> {
    let mut out = vec![knots[0]];
    for w in knots.windows(2) {
        for j in 1..=per_span {
            out.push(if j == per_span { w[1] } else { w[0] + (w[1] - w[0]) * j as f64 / per_span as f64 });
        }
    }
    out
}

/// The affine map of a plane: three corners of the NURBS domain fix it, the grid check tests it.
fn plane_map(a: &AnalyticSurface, s: &BSplineSurface) -> Option<UvMap> {
    let [u0, u1, v0, v1] = s.domain();
    let t00 = a.params_of(&s.point(u0, v0))?;
    let t10 = a.params_of(&s.point(u1, v0))?;
    let t01 = a.params_of(&s.point(u0, v1))?;
    // Columns: dt/du and dt/dv (per unit parameter); invert the 2x2.
    let (a11, a21) = ((t10[0] - t00[0]) / (u1 - u0), (t10[1] - t00[1]) / (u1 - u0));
    let (a12, a22) = ((t01[0] - t00[0]) / (v1 - v0), (t01[1] - t00[1]) / (v1 - v0));
    let det = a11 * a22 - a12 * a21;
    if !(det.abs() > 1e-12 * (a11.abs() + a21.abs()) * (a12.abs() + a22.abs())) {
        return None;
    }
    let m = [[a22 / det, -a12 / det], [-a21 / det, a11 / det]];
    Some(UvMap::Affine2 { t0: t00, m, uv0: [u0, v0], domain: [u0, u1, v0, v1] })
}

/// Fits the map of direction `dir` (0 = u, 1 = v) from the analytic parameter along a line of
/// the grid: arcs when the NURBS is a rational quadratic with C0 knots in that direction,
/// affine otherwise.
fn fit_dir(
    a: &AnalyticSurface,
    s: &BSplineSurface,
    dir: usize,
    along: &[f64],
    across: &[f64],
    angular: bool,
) -> Option<Dir> {
    let at = |t: f64, c: f64| if dir == 0 { s.point(t, c) } else { s.point(c, t) };
    let (knots, mults, degree) =
        if dir == 0 { (&s.knots_u, &s.mults_u, s.degree_u) } else { (&s.knots_v, &s.mults_v, s.degree_v) };
    // A line across the domain where every point has analytic parameters (off poles and apex).
    let (c0, c1) = (across[0], across[across.len() - 1]);
    let ts: Vec<f64> = [0.5, 0.37, 0.63, 0.21, 0.79].iter().find_map(|f| {
        let c = c0 + (c1 - c0) * f;
        let mut out = Vec::with_capacity(along.len());
        for &t in along {
            let (tt, defined) = a.params_raw(&at(t, c));
            if dir == 0 && !defined {
                return None;
            }
            out.push(tt[dir]);
        }
        Some(out)
    })?;
    // Unwrap the angles along the line, then require a strictly monotone parameter.
    let mut ts = ts;
    if angular {
        for i in 1..ts.len() {
            let d = ts[i] - ts[i - 1];
            ts[i] -= TAU * (d / TAU).round();
        }
    }
    let inc = ts[ts.len() - 1] > ts[0];
    if !ts.windows(2).all(|w| if inc { w[1] > w[0] } else { w[1] < w[0] }) {
        return None;
    }
    let (first, last) = (ts[0], ts[ts.len() - 1]);
    let (lo, hi) = if inc { (first, last) } else { (last, first) };
    if angular && hi - lo > TAU * (1.0 + 1e-12) {
        return None;
    }
    let arcs = degree == 2
        && s.is_rational()
        && mults[1..mults.len() - 1].iter().all(|&m| m as usize >= degree)
        && knots.len() >= 2;
    let map = if arcs {
        // The samples at the knots: every `per_span`-th.
        let per = (along.len() - 1) / (knots.len() - 1);
        let phi: Vec<f64> = (0..knots.len()).map(|i| ts[i * per]).collect();
        let tq: Vec<f64> = phi.windows(2).map(|w| (0.25 * (w[1] - w[0])).tan()).collect();
        if phi.windows(2).any(|w| (w[1] - w[0]).abs() >= PI) {
            return None;
        }
        Map1::Arcs { k: knots.clone(), phi, tq }
    } else {
        let b = (knots[knots.len() - 1] - knots[0]) / (last - first);
        Map1::Affine { a: knots[0] - b * first, b }
    };
    let (d0, d1) = (knots[0], knots[knots.len() - 1]);
    Some(Dir { map, lo, hi, angular, d0, d1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::Frame;
    use crate::deviation::project::project_surface;
    use std::f64::consts::FRAC_1_SQRT_2;

    struct Rng(u64);
    impl Rng {
        fn f(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// A tilted, off-origin frame (right-handed, or left-handed with `flip`).
    fn frame(flip: bool) -> Frame {
        let z = Vector3::new(0.3, -0.5, 0.8).normalize();
        let x = Vector3::new(1.0, 0.2, 0.0).cross(&z).normalize();
        let y = z.cross(&x);
        Frame { origin: Point3::new(12.0, -7.0, 3.5), x, y: if flip { -y } else { y }, z }
    }

    /// Rational quadratic arcs of `n` spans from angle `a0` to `a1`: knots, mults, (cos, sin)
    /// control directions scaled by 1/cos(half span) at the middle poles, weights.
    fn arcs(a0: f64, a1: f64, n: usize) -> (Vec<f64>, Vec<u32>, Vec<(f64, f64, f64)>) {
        let h = (a1 - a0) / n as f64 / 2.0;
        let mut knots = vec![a0];
        let mut mults = vec![3];
        let mut ctrl = vec![(a0.cos(), a0.sin(), 1.0)];
        for i in 0..n {
            let m = a0 + (2 * i + 1) as f64 * h;
            let e = a0 + (2 * i + 2) as f64 * h;
            ctrl.push((m.cos() / h.cos(), m.sin() / h.cos(), h.cos()));
            ctrl.push((e.cos(), e.sin(), 1.0));
            knots.push(e);
            mults.push(if i + 1 == n { 3 } else { 2 });
        }
        (knots, mults, ctrl)
    }

    fn face(kind: SurfaceKind, surface: BSplineSurface) -> DesignFace {
        DesignFace {
            id: 0,
            kind,
            reversed: false,
            surface,
            nurbs_tolerance: 0.0,
            uv_bounds: [0.0; 4],
            wires: vec![],
            solid: None,
            tolerance: 1e-7,
            mesh: None,
        }
    }

    /// NURBS of a surface of revolution `(radius(t), height(t))` swept over `[a0, a1]` in u,
    /// with the profile given as a polynomial line (v linear) or arcs.
    fn revolve(
        f: &Frame,
        a0: f64,
        a1: f64,
        nu: usize,
        prof: &[(f64, f64, f64)],
        kv: Vec<f64>,
        mv: Vec<u32>,
        dv: usize,
    ) -> BSplineSurface {
        let (ku, mu, cu) = arcs(a0, a1, nu);
        let mut poles = Vec::new();
        let mut w = Vec::new();
        for &(c, s, wu) in &cu {
            for &(r, h, wv) in prof {
                poles.push(f.origin + (f.x * c + f.y * s) * r + f.z * h);
                w.push(wu * wv);
            }
        }
        BSplineSurface::new(2, dv, ku, mu, kv, mv, poles, w).unwrap()
    }

    fn cylinder(f: &Frame, r: f64, a0: f64, a1: f64, h0: f64, h1: f64) -> DesignFace {
        let s = revolve(f, a0, a1, 3, &[(r, h0, 1.0), (r, h1, 1.0)], vec![h0, h1], vec![2, 2], 1);
        face(SurfaceKind::Cylinder { frame: f.clone(), radius: r }, s)
    }

    fn cone(f: &Frame, r: f64, a: f64, v0: f64, v1: f64) -> DesignFace {
        let pt = |v: f64| (r + v * a.sin(), v * a.cos(), 1.0);
        let s = revolve(f, -1.0, 4.0, 3, &[pt(v0), pt(v1)], vec![v0, v1], vec![2, 2], 1);
        face(SurfaceKind::Cone { frame: f.clone(), ref_radius: r, semi_angle: a }, s)
    }

    fn sphere(f: &Frame, r: f64) -> DesignFace {
        let (kv, mv, cv) = arcs(-PI / 2.0, PI / 2.0, 2);
        let prof: Vec<(f64, f64, f64)> = cv.iter().map(|&(c, s, w)| (r * c, r * s, w)).collect();
        let s = revolve(f, 0.0, TAU, 3, &prof, kv, mv, 2).with_periodic(true, false);
        face(SurfaceKind::Sphere { frame: f.clone(), radius: r }, s)
    }

    fn torus(f: &Frame, big: f64, small: f64) -> DesignFace {
        let (kv, mv, cv) = arcs(0.0, TAU, 4);
        let prof: Vec<(f64, f64, f64)> = cv.iter().map(|&(c, s, w)| (big * w + small * c, small * s, w)).collect();
        // (big + small cos v) with the arc weights: the pole radius is big + small c / w·w...
        // written directly: radius pole = big + small * c_scaled, height = small * s_scaled.
        let prof: Vec<(f64, f64, f64)> =
            cv.iter().zip(&prof).map(|(&(c, s, w), _)| (big + small * c, small * s, w)).collect();
        let s = revolve(f, 0.0, TAU, 4, &prof, kv, mv, 2).with_periodic(true, true);
        face(SurfaceKind::Torus { frame: f.clone(), major_radius: big, minor_radius: small }, s)
    }

    fn plane(f: &Frame) -> DesignFace {
        let poles = vec![
            f.origin + f.x * -5.0 + f.y * -3.0,
            f.origin + f.x * -5.0 + f.y * 4.0,
            f.origin + f.x * 6.0 + f.y * -3.0,
            f.origin + f.x * 6.0 + f.y * 4.0,
        ];
        let s = BSplineSurface::new(1, 1, vec![10.0, 21.0], vec![2, 2], vec![-1.0, 6.0], vec![2, 2], poles, vec![])
            .unwrap();
        face(SurfaceKind::Plane { frame: f.clone() }, s)
    }

    /// Best stationary Newton foot inside the domain from a grid of seeds (the reference).
    fn newton_best(s: &BSplineSurface, p: &Point3<f64>) -> Option<(f64, [f64; 2])> {
        let [u0, u1, v0, v1] = s.domain();
        let mut best: Option<(f64, [f64; 2])> = None;
        for i in 0..=12 {
            for j in 0..=12 {
                let uv = [u0 + (u1 - u0) * i as f64 / 12.0, v0 + (v1 - v0) * j as f64 / 12.0];
                let f = project_surface(s, p, uv, 1e-12);
                if f.stationary && best.is_none_or(|b| f.dist2 < b.0) {
                    best = Some((f.dist2, f.uv));
                }
            }
        }
        best
    }

    /// Every face: the closed form against Newton on the NURBS from many seeds, against the
    /// analytic truth `p = S(t) + d n`, and the map against the NURBS point.
    fn check(fc: &DesignFace, seed: u64, dmax: f64) {
        let af = AnalyticFace::new(fc).expect("closed form accepted");
        let s = &fc.surface;
        let [u0, u1, v0, v1] = s.domain();
        let mut rng = Rng(seed);
        let mut checked = 0;
        for _ in 0..300 {
            // Offset points with known signed distance.
            let uv = [u0 + (u1 - u0) * rng.f(), v0 + (v1 - v0) * rng.f()];
            let q = s.point(uv[0], uv[1]);
            let Some(t) = af.surface().params_of(&q) else { continue };
            let n = af.surface().normal(t);
            let d = dmax * (2.0 * rng.f() - 1.0);
            let p = q + n * d;
            match af.surface().feet(&p) {
                Feet::Found { feet, count, lower_bound } => {
                    assert!(count >= 1);
                    let f = feet[0];
                    assert!((f.signed - d).abs() <= 1e-9, "signed {} vs {d}", f.signed);
                    assert!((f.point - q).norm() <= 1e-9, "foot {:?} vs {q:?}", f.point);
                    assert!((lower_bound - d.abs()).abs() <= 1e-9);
                    let m = af.nurbs_uv(f.params).expect("in domain");
                    assert!((s.point(m[0], m[1]) - q).norm() <= 1e-9);
                    // Newton agrees.
                    let nf = project_surface(s, &p, m, 1e-12);
                    assert!((nf.dist2.sqrt() - d.abs()).abs() <= 1e-9);
                    checked += 1;
                }
                Feet::Degenerate => {}
            }
        }
        assert!(checked > 200, "{checked}");
        // Random points: the nearest in-domain closed-form foot is Newton's best stationary
        // foot whenever that one lies inside the domain.
        let c = s.point(0.5 * (u0 + u1), 0.5 * (v0 + v1));
        let mut agreed = 0;
        for _ in 0..200 {
            let p = c + Vector3::new(rng.f() - 0.5, rng.f() - 0.5, rng.f() - 0.5) * 20.0;
            let Feet::Found { feet, count, lower_bound } = af.surface().feet(&p) else { continue };
            let Some((nd2, _)) = newton_best(s, &p) else { continue };
            let inside: Vec<AnalyticFoot> =
                feet[..count].iter().copied().filter(|f| af.nurbs_uv(f.params).is_some()).collect();
            assert!(lower_bound <= nd2.sqrt() + 1e-9);
            if let Some(f) = inside.first() {
                // Newton may stop at a foot on the domain bound; stationary ones are minima.
                assert!(f.dist2.sqrt() <= nd2.sqrt() + 1e-9, "closed {} newton {}", f.dist2.sqrt(), nd2.sqrt());
                if (f.dist2.sqrt() - nd2.sqrt()).abs() <= 1e-9 {
                    agreed += 1;
                }
            }
        }
        assert!(agreed >= 20, "{agreed}");
    }

    #[test]
    fn plane_matches_newton_and_truth() {
        check(&plane(&frame(false)), 1, 10.0);
        check(&plane(&frame(true)), 2, 10.0);
    }

    #[test]
    fn cylinder_matches_newton_and_truth() {
        check(&cylinder(&frame(false), 4.0, 0.0, TAU, -2.0, 6.0), 3, 3.5);
        check(&cylinder(&frame(true), 4.0, 0.3, 2.0, -2.0, 6.0), 4, 3.5);
    }

    #[test]
    fn cone_matches_newton_and_truth() {
        check(&cone(&frame(false), 3.0, 0.4, 0.5, 5.0), 5, 1.0);
        check(&cone(&frame(true), 3.0, -0.6, -3.0, 2.0), 6, 0.5);
    }

    #[test]
    fn sphere_matches_newton_and_truth() {
        check(&sphere(&frame(false), 5.0), 7, 4.0);
    }

    #[test]
    fn torus_matches_newton_and_truth() {
        check(&torus(&frame(false), 6.0, 2.0), 8, 1.5);
        check(&torus(&frame(true), 6.0, 2.0), 9, 1.5);
    }

    #[test]
    fn mismatched_kind_is_refused() {
        // Cylinder data labelled with another radius, and a plane labelled with a tilted frame.
        let mut c = cylinder(&frame(false), 4.0, 0.0, TAU, -2.0, 6.0);
        c.kind = SurfaceKind::Cylinder { frame: frame(false), radius: 4.0 + 1e-6 };
        assert!(AnalyticFace::new(&c).is_none());
        let mut p = plane(&frame(false));
        let mut f = frame(false);
        f.z = (f.z + f.x * 1e-6).normalize();
        f.x = f.y.cross(&f.z);
        p.kind = SurfaceKind::Plane { frame: f };
        assert!(AnalyticFace::new(&p).is_none());
        // B-spline kind: no closed form.
        p.kind = SurfaceKind::BSpline;
        assert!(AnalyticFace::new(&p).is_none());
        let _ = FRAC_1_SQRT_2;
    }

    #[test]
    fn degenerate_points_hand_over() {
        let f = frame(false);
        let c = AnalyticFace::new(&cylinder(&f, 4.0, 0.0, TAU, -2.0, 6.0)).unwrap();
        assert!(matches!(c.surface().feet(&(f.origin + f.z * 2.0)), Feet::Degenerate));
        let s = AnalyticFace::new(&sphere(&f, 5.0)).unwrap();
        assert!(matches!(s.surface().feet(&f.origin), Feet::Degenerate));
        let t = AnalyticFace::new(&torus(&f, 6.0, 2.0)).unwrap();
        assert!(matches!(t.surface().feet(&(f.origin + f.x * 6.0)), Feet::Degenerate));
    }
}
