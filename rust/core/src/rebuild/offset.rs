//! One design face seen as the base of an offset surface: O(w) = S(w) + d(w) n(w), with S
//! continued past its NURBS domain (the as-built face may reach beyond the design's edge).
use nalgebra::{Matrix2, Point3, Vector2, Vector3};

use super::field::SplineField;
use crate::design::DesignFace;

/// The design face's surface with closed directions wrapped and a second-order continuation
/// past its domain.
#[derive(Clone, Copy)]
pub(crate) struct BaseSurface<'a> {
    pub face: &'a DesignFace,
    /// NURBS domain [u0, u1, v0, v1].
    pub domain: [f64; 4],
    /// Closed in u / v: the face wraps there (a seam), so parameters are taken modulo the period.
    pub closed: [bool; 2],
    /// +1, or -1 for a reversed face: the outward normal is `sign (S_u × S_v)`.
    sign: f64,
}

/// S, its first derivatives and the outward unit normal at one parameter.
pub(crate) struct Local {
    pub point: Point3<f64>,
    pub du: Vector3<f64>,
    pub dv: Vector3<f64>,
    pub normal: Vector3<f64>,
}

impl<'a> BaseSurface<'a> {
    pub fn new(face: &'a DesignFace) -> Self {
        let s = &face.surface;
        let domain = s.domain();
        let [u0, u1, v0, v1] = domain;
        let b = face.uv_bounds;
        let full =
            |a: f64, c: f64, lo: f64, hi: f64| (a - lo).abs() <= 1e-9 * (hi - lo) && (c - hi).abs() <= 1e-9 * (hi - lo);
        let gap = |p: Point3<f64>, q: Point3<f64>| (p - q).norm();
        let vm = 0.5 * (v0 + v1);
        let um = 0.5 * (u0 + u1);
        let closed_u = s.periodic_u
            || (full(b[0], b[1], u0, u1)
                && gap(s.point(u0, vm), s.point(u1, vm)) < 1e-7
                && gap(s.point(u0, v0), s.point(u1, v0)) < 1e-7);
        let closed_v = s.periodic_v
            || (full(b[2], b[3], v0, v1)
                && gap(s.point(um, v0), s.point(um, v1)) < 1e-7
                && gap(s.point(u0, v0), s.point(u0, v1)) < 1e-7);
        BaseSurface { face, domain, closed: [closed_u, closed_v], sign: if face.reversed { -1.0 } else { 1.0 } }
    }

    /// `rect` ([u0, u1, v0, v1]) grown by `pad` (parameter units) in each open direction; a
    /// closed direction takes the whole domain.
    pub fn grown(&self, rect: [f64; 4], pad: [f64; 2]) -> [f64; 4] {
        let mut r = rect;
        for k in 0..2 {
            if self.closed[k] {
                r[2 * k] = self.domain[2 * k];
                r[2 * k + 1] = self.domain[2 * k + 1];
            } else {
                r[2 * k] -= pad[k];
                r[2 * k + 1] += pad[k];
            }
        }
        r
    }

    /// `w` with closed directions brought into the domain.
    pub fn wrap(&self, w: [f64; 2]) -> [f64; 2] {
        let [u0, u1, v0, v1] = self.domain;
        let f = |t: f64, a: f64, b: f64, c: bool| if c && (t < a || t > b) { a + (t - a).rem_euclid(b - a) } else { t };
        [f(w[0], u0, u1, self.closed[0]), f(w[1], v0, v1, self.closed[1])]
    }

    /// S, S_u, S_v and the outward normal at `w`; past the domain, the second-order Taylor
    /// expansion from the nearest point of the domain. None where the normal is undefined.
    pub fn local(&self, w: [f64; 2]) -> Option<Local> {
        let [u0, u1, v0, v1] = self.domain;
        let w = self.wrap(w);
        let c = [w[0].clamp(u0, u1), w[1].clamp(v0, v1)];
        let d = self.face.surface.derivatives(c[0], c[1]);
        let (a, b) = (w[0] - c[0], w[1] - c[1]);
        let (point, du, dv) = if a == 0.0 && b == 0.0 {
            (d.point, d.du, d.dv)
        } else {
            (
                d.point + d.du * a + d.dv * b + (d.duu * (a * a) + d.duv * (2.0 * a * b) + d.dvv * (b * b)) * 0.5,
                d.du + d.duu * a + d.duv * b,
                d.dv + d.duv * a + d.dvv * b,
            )
        };
        let n = du.cross(&dv);
        let len = n.norm();
        if len.is_nan() || len <= 1e-14 * (du.norm() + dv.norm()).powi(2) {
            return None;
        }
        Some(Local { point, du, dv, normal: n * (self.sign / len) })
    }

    /// The parameter direction whose image is the tangent vector closest to `t` (least squares
    /// through the first fundamental form).
    pub fn param_direction(l: &Local, t: &Vector3<f64>) -> [f64; 2] {
        let g = Matrix2::new(l.du.dot(&l.du), l.du.dot(&l.dv), l.du.dot(&l.dv), l.dv.dot(&l.dv));
        let r = Vector2::new(l.du.dot(t), l.dv.dot(t));
        g.try_inverse().map_or([0.0, 0.0], |gi| {
            let x = gi * r;
            [x.x, x.y]
        })
    }
}

/// The as-built face being built: base surface and offset field d.
#[derive(Clone)]
pub(crate) struct OffsetFace<'a> {
    pub base: BaseSurface<'a>,
    pub offset: SplineField,
}

impl<'a> OffsetFace<'a> {
    /// O(w) = S(w) + d(w) n(w).
    pub fn offset_point(&self, w: [f64; 2]) -> Option<Point3<f64>> {
        let l = self.base.local(w)?;
        let w = self.base.wrap(w);
        Some(l.point + l.normal * self.offset.value(w[0], w[1]))
    }

    /// ∂O/∂u, ∂O/∂v by central differences (step relative to the domain).
    pub fn offset_jacobian(&self, w: [f64; 2]) -> Option<[Vector3<f64>; 2]> {
        let [u0, u1, v0, v1] = self.base.domain;
        let (hu, hv) = (1e-6 * (u1 - u0).max(1e-9), 1e-6 * (v1 - v0).max(1e-9));
        let du = (self.offset_point([w[0] + hu, w[1]])? - self.offset_point([w[0] - hu, w[1]])?) / (2.0 * hu);
        let dv = (self.offset_point([w[0], w[1] + hv])? - self.offset_point([w[0], w[1] - hv])?) / (2.0 * hv);
        Some([du, dv])
    }

    /// The parameter w near `start` whose offset point is closest to `x` (Gauss–Newton).
    ///
    /// The normal equations carry a ridge of 1e-12 of their trace. Where one parameter hardly
    /// moves the point (a cone's apex, a sphere's pole, any row of poles collapsed to a point) the
    /// undamped step along it is the ratio of two round-off-sized numbers, so its size is down
    /// to rounding: the seams of the real pawn's cones end 6e-14 mm from their apex; read from
    /// STEP the last foot stayed put, read back from BREP text (15 digits) it went 8e10 rad
    /// around and took the seam's pcurves 5 mm off the face (issue 19). With the ridge that
    /// parameter keeps its start value; elsewhere the ridge is far below the equations' own
    /// size and the foot is the same.
    pub fn foot(&self, x: &Point3<f64>, start: [f64; 2]) -> Option<[f64; 2]> {
        let mut w = start;
        for _ in 0..20 {
            let o = self.offset_point(w)?;
            let [ju, jv] = self.offset_jacobian(w)?;
            let g = Matrix2::new(ju.dot(&ju), ju.dot(&jv), ju.dot(&jv), jv.dot(&jv));
            let ridge = 1e-12 * g.trace();
            let r = x - o;
            let step = (g + Matrix2::identity() * ridge).try_inverse()? * Vector2::new(ju.dot(&r), jv.dot(&r));
            if !(step.x.is_finite() && step.y.is_finite()) {
                return None;
            }
            w = [w[0] + step.x, w[1] + step.y];
            if (ju * step.x + jv * step.y).norm() < 1e-11 {
                return Some(w);
            }
        }
        Some(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::SurfaceKind;
    use crate::nurbs::BSplineSurface;
    use crate::rebuild::field::Axis;

    /// A square pyramid as a bilinear B-spline: u around the base (closed, 4 spans), v from the
    /// apex (v = 0, the whole row of poles at the origin) to the base at z = 1.
    fn pyramid() -> DesignFace {
        let base = [[1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]];
        let poles = base.iter().flat_map(|[x, y]| [Point3::origin(), Point3::new(*x, *y, 1.0)]).collect();
        let surface = BSplineSurface {
            degree_u: 1,
            degree_v: 1,
            knots_u: vec![0.0, 1.0, 2.0, 3.0, 4.0],
            mults_u: vec![2, 1, 1, 1, 2],
            knots_v: vec![0.0, 1.0],
            mults_v: vec![2, 2],
            poles,
            weights: vec![],
            periodic_u: false,
            periodic_v: false,
        };
        DesignFace {
            id: 0,
            kind: SurfaceKind::BSpline,
            reversed: false,
            surface,
            nurbs_tolerance: 0.0,
            uv_bounds: [0.0, 4.0, 0.0, 1.0],
            wires: vec![],
            solid: None,
            tolerance: 1e-7,
            mesh: None,
        }
    }

    /// Issue 19: a foot started a round-off away from an apex (where the edge of a seam read
    /// back from BREP text ends) stays at its start around the apex, and lands on the point.
    #[test]
    fn foot_next_to_an_apex_keeps_its_start_around_it() {
        let design = pyramid();
        let face = OffsetFace {
            base: BaseSurface::new(&design),
            offset: SplineField::zero(Axis::new(0.0, 4.0, 4, true), Axis::new(0.0, 1.0, 2, false)),
        };
        assert!(face.base.closed[0]);
        // The as-built vertex 10 nm from the apex, inside the pyramid; the start a round-off
        // (5e-14) up the face from the apex, where the normal is still defined.
        let x = Point3::new(1e-9, 0.5e-9, 1e-8);
        for u in [0.0, 0.7, 2.5, 4.0] {
            let w = face.foot(&x, [u, 5e-14]).expect("a foot");
            assert!((w[0] - u).abs() < 1e-4, "start u {u}: foot {w:?}");
            let miss = (face.offset_point(w).unwrap() - x).norm();
            assert!(miss <= x.coords.norm() + 1e-12, "start u {u}: foot {w:?} {miss:.2e} mm from the point");
        }
        // Away from the apex the foot is the exact one.
        let x = design.surface.point(1.3, 0.6);
        let w = face.foot(&x, [1.2, 0.5]).expect("a foot");
        assert!((w[0] - 1.3).abs() < 1e-9 && (w[1] - 0.6).abs() < 1e-9, "{w:?}");
    }
}
