//! Local closest-point iterations on the exact NURBS: Newton on a surface in (u, v) and on a
//! curve in t, with backtracking and bounds.
use nalgebra::{Point2, Point3};

use crate::nurbs::{BSplineCurve2, BSplineCurve3, BSplineSurface};

/// Maximum Newton iterations.
const MAX_ITER: usize = 40;

/// The result of a local projection onto a surface.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceFoot {
    /// Parameters of the foot on the NURBS.
    pub uv: [f64; 2],
    /// Foot point.
    pub point: Point3<f64>,
    /// Squared distance (mm²).
    pub dist2: f64,
    /// True when the iteration converged to a stationary point of the distance, i.e. not held
    /// by a non-periodic domain bound and not stopped by the iteration limit.
    pub stationary: bool,
}

/// Newton iteration for the foot of `p` on `s`, from `uv0`.
///
/// Minimises `|S(u,v) - p|²` with the full Hessian (`J^T J + r·S_xx`), falling back to
/// Gauss-Newton where that is not positive definite (beyond a focal point, at a pole) and
/// halving steps that do not decrease the distance. Periodic directions wrap, others are held at
/// the domain bounds (an active bound makes the foot non-stationary). Stops when the 3-D step is
/// below `tol` (mm).
pub fn project_surface(
    s: &BSplineSurface,
    p: &Point3<f64>,
    uv0: [f64; 2],
    tol: f64,
) -> SurfaceFoot {
    let (u, v) = s.normalize_params(uv0[0], uv0[1]);
    if let Some(dir) = degenerate_row(s, u, v) {
        return around_row(s, p, [u, v], dir, tol);
    }
    let r = newton_surface(s, p, [u, v], tol);
    if !r.stationary {
        // Ran into a collapsed row from the wrong side: restart around it.
        if let Some(dir) = degenerate_row(s, r.uv[0], r.uv[1]) {
            let q = around_row(s, p, r.uv, dir, tol);
            if (q.stationary && !r.stationary) || q.dist2 < r.dist2 {
                return q;
            }
        }
    }
    r
}

/// `Some(true)` when S_u vanishes at (u, v) (a row of constant v collapsed to a point, as at a
/// sphere pole or cone apex), `Some(false)` when S_v does.
fn degenerate_row(s: &BSplineSurface, u: f64, v: f64) -> Option<bool> {
    let d = s.derivatives(u, v);
    let (lu, lv) = (d.du.norm(), d.dv.norm());
    if lu <= 1e-8 * lv {
        Some(true)
    } else if lv <= 1e-8 * lu {
        Some(false)
    } else {
        None
    }
}

/// A start on a collapsed row has no tangent along the row, and Newton could never turn
/// there: start just off the row from four points around it and keep the best.
fn around_row(
    s: &BSplineSurface,
    p: &Point3<f64>,
    [u, v]: [f64; 2],
    degenerate_u: bool,
    tol: f64,
) -> SurfaceFoot {
    let [u0, u1, v0, v1] = s.domain();
    let mut best: Option<SurfaceFoot> = None;
    for k in 0..4 {
        let start = if degenerate_u {
            let vn = if v - v0 < v1 - v {
                v + 1e-3 * (v1 - v0)
            } else {
                v - 1e-3 * (v1 - v0)
            };
            [u + (u1 - u0) * k as f64 / 4.0, vn]
        } else {
            let un = if u - u0 < u1 - u {
                u + 1e-3 * (u1 - u0)
            } else {
                u - 1e-3 * (u1 - u0)
            };
            [un, v + (v1 - v0) * k as f64 / 4.0]
        };
        let (a, b) = s.normalize_params(start[0], start[1]);
        let r = newton_surface(s, p, [a, b], tol);
        let better = match &best {
            None => true,
            Some(b) => {
                (r.stationary && !b.stationary)
                    || (r.stationary == b.stationary && r.dist2 < b.dist2)
            }
        };
        if better {
            best = Some(r);
        }
    }
    best.unwrap_or_else(|| newton_surface(s, p, [u, v], tol))
}

fn newton_surface(s: &BSplineSurface, p: &Point3<f64>, uv0: [f64; 2], tol: f64) -> SurfaceFoot {
    let [u0, u1, v0, v1] = s.domain();
    let (mut u, mut v) = s.normalize_params(uv0[0], uv0[1]);
    let mut d = s.derivatives(u, v);
    let mut r = d.point - p;
    let mut f = r.norm_squared();
    let mut stationary = false;
    for _ in 0..MAX_ITER {
        let gu = r.dot(&d.du);
        let gv = r.dot(&d.dv);
        let (guu, guv, gvv) = (d.du.dot(&d.du), d.du.dot(&d.dv), d.dv.dot(&d.dv));
        let (mut a, mut b, mut c) = (
            guu + r.dot(&d.duu),
            guv + r.dot(&d.duv),
            gvv + r.dot(&d.dvv),
        );
        if !(a > 0.0 && a * c - b * b > 1e-14 * (a * c).abs()) {
            // Gauss-Newton, regularised where the metric is singular (pole rows).
            let lam = 1e-12 * (guu + gvv) + 1e-300;
            a = guu + lam;
            b = guv;
            c = gvv + lam;
        }
        // Active bounds: a non-periodic direction at its bound with the step pointing out is
        // frozen, and the other direction solved alone.
        let solve = |fix_u: bool, fix_v: bool| -> (f64, f64) {
            match (fix_u, fix_v) {
                (false, false) => {
                    let det = a * c - b * b;
                    ((-gu * c + gv * b) / det, (gu * b - gv * a) / det)
                }
                (true, false) => (0.0, -gv / c),
                (false, true) => (-gu / a, 0.0),
                (true, true) => (0.0, 0.0),
            }
        };
        let (mut du_, mut dv_) = solve(false, false);
        let out_u = |x: f64| !s.periodic_u && ((u <= u0 && x < 0.0) || (u >= u1 && x > 0.0));
        let out_v = |x: f64| !s.periodic_v && ((v <= v0 && x < 0.0) || (v >= v1 && x > 0.0));
        let (mut fix_u, mut fix_v) = (out_u(du_), out_v(dv_));
        if fix_u || fix_v {
            (du_, dv_) = solve(fix_u, fix_v);
            fix_u |= out_u(du_);
            fix_v |= out_v(dv_);
            (du_, dv_) = solve(fix_u, fix_v);
        }
        if !(du_.is_finite() && dv_.is_finite()) {
            break;
        }
        let step3 = (d.du * du_ + d.dv * dv_).norm();
        let held = fix_u || fix_v;
        if step3 <= tol {
            stationary = !held;
            // Take the last tiny step too (quadratic convergence makes it exact).
            let (nu, nv) = s.normalize_params(u + du_, v + dv_);
            let nd = s.derivatives(nu, nv);
            let nf = (nd.point - p).norm_squared();
            if nf <= f {
                (u, v, d, f) = (nu, nv, nd, nf);
            }
            break;
        }
        // Backtracking on |S - p|².
        let mut t = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let (nu, nv) = s.normalize_params(u + t * du_, v + t * dv_);
            let nd = s.derivatives(nu, nv);
            let nr = nd.point - p;
            let nf = nr.norm_squared();
            // NOTE: near the foot |S - p|² is flat to rounding (a 1e-10 mm step changes it by
            // ~1e-19 while rounding the coordinates of S moves it by 2|r|·ulp(|p|)): accept
            // steps within that noise so the gradient, not f, decides.
            if nf <= f + noise(f, p) {
                (u, v, d, r, f) = (nu, nv, nd, nr, nf);
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            // No descent along the Newton direction within rounding: we are at the minimum.
            stationary = !held;
            break;
        }
    }
    if !stationary {
        // Stopped by the iteration limit while creeping at rounding level: stationary when the
        // gradient is orthogonal to both tangents to rounding and no bound holds.
        let (gu, gv) = (r.dot(&d.du), r.dot(&d.dv));
        let rn = r.norm();
        let held = (!s.periodic_u && ((u <= u0 && gu > 0.0) || (u >= u1 && gu < 0.0)))
            || (!s.periodic_v && ((v <= v0 && gv > 0.0) || (v >= v1 && gv < 0.0)));
        let ec = coord_eps(p);
        let small = |g: f64, t: f64| g.abs() <= t * (1e-8 * rn + 16.0 * ec);
        stationary = !held && small(gu, d.du.norm()) && small(gv, d.dv.norm());
    }
    SurfaceFoot {
        uv: [u, v],
        point: d.point,
        dist2: f,
        stationary,
    }
}

/// Rounding of a coordinate near `p` (mm): a few ulps of its magnitude.
#[inline]
fn coord_eps(p: &Point3<f64>) -> f64 {
    4.0 * f64::EPSILON * (p.coords.abs().max() + 1.0)
}

/// Rounding noise of `|S - p|² = f` from the coordinates of S and p.
#[inline]
fn noise(f: f64, p: &Point3<f64>) -> f64 {
    let e = coord_eps(p);
    4.0 * f.sqrt() * e + 3.0 * e * e
}

/// The result of a local projection onto a curve.
#[derive(Clone, Copy, Debug)]
pub struct CurveFoot {
    /// Curve parameter.
    pub t: f64,
    /// Foot point.
    pub point: Point3<f64>,
    /// Squared distance (mm²).
    pub dist2: f64,
}

/// Newton iteration for the foot of `p` on `c` restricted to `[a, b]`, from `t0`.
pub fn project_curve(
    c: &BSplineCurve3,
    p: &Point3<f64>,
    t0: f64,
    [a, b]: [f64; 2],
    tol: f64,
) -> CurveFoot {
    let mut t = t0.clamp(a, b);
    let mut d = c.derivatives(t);
    let mut r = d.point - p;
    let mut f = r.norm_squared();
    for _ in 0..MAX_ITER {
        let g = r.dot(&d.d1);
        let g2 = d.d1.norm_squared();
        let mut h = g2 + r.dot(&d.d2);
        if !(h > 0.0) {
            h = g2 + 1e-300;
        }
        let mut dt = -g / h;
        if (t <= a && dt < 0.0) || (t >= b && dt > 0.0) || !dt.is_finite() {
            break;
        }
        if t + dt < a {
            dt = a - t;
        } else if t + dt > b {
            dt = b - t;
        }
        let step3 = d.d1.norm() * dt.abs();
        let mut s = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let nt = (t + s * dt).clamp(a, b);
            let nd = c.derivatives(nt);
            let nr = nd.point - p;
            let nf = nr.norm_squared();
            if nf <= f + noise(f, p) {
                (t, d, r, f) = (nt, nd, nr, nf);
                accepted = true;
                break;
            }
            s *= 0.5;
        }
        if !accepted || step3 <= tol {
            break;
        }
    }
    CurveFoot {
        t,
        point: d.point,
        dist2: f,
    }
}

/// Newton for the parameter of the point of the 2-D curve `c` nearest to `q`, on `[a, b]`.
pub fn project_curve2(c: &BSplineCurve2, q: &Point2<f64>, t0: f64, [a, b]: [f64; 2]) -> f64 {
    let mut t = t0.clamp(a, b);
    for _ in 0..MAX_ITER {
        let d = c.derivatives(t);
        let r = d.point - q;
        let g = r.dot(&d.d1);
        let mut h = d.d1.norm_squared() + r.dot(&d.d2);
        if !(h > 0.0) {
            h = d.d1.norm_squared() + 1e-300;
        }
        let nt = (t - g / h).clamp(a, b);
        if !nt.is_finite() {
            break;
        }
        let done = (nt - t).abs() <= 1e-15 * (1.0 + t.abs());
        t = nt;
        if done {
            break;
        }
    }
    t
}
