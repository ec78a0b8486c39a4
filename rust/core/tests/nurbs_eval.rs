//! NURBS evaluation against analytic truth (circle, cylinder, sphere), oracles (Cox–de Boor,
//! de Casteljau, finite differences) and the validation contract.
use std::f64::consts::{FRAC_1_SQRT_2, PI};

use asbuilt_core::nurbs::{BSplineCurve2, BSplineCurve3, BSplineSurface};
use asbuilt_core::Error;
use nalgebra::{Point2, Point3, Vector3};

/// Deterministic xorshift64*, so the tests need no RNG crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

/// Unit full circle as the classic 9-pole rational quadratic (The NURBS Book §7.5), in (x, y).
fn unit_circle() -> (Vec<[f64; 2]>, Vec<f64>, Vec<f64>, Vec<u32>) {
    let s = FRAC_1_SQRT_2;
    let poles = vec![
        [1.0, 0.0],
        [1.0, 1.0],
        [0.0, 1.0],
        [-1.0, 1.0],
        [-1.0, 0.0],
        [-1.0, -1.0],
        [0.0, -1.0],
        [1.0, -1.0],
        [1.0, 0.0],
    ];
    let weights = vec![1.0, s, 1.0, s, 1.0, s, 1.0, s, 1.0];
    (poles, weights, vec![0.0, 0.25, 0.5, 0.75, 1.0], vec![3, 2, 2, 2, 3])
}

fn circle3(c: Point3<f64>, r: f64) -> BSplineCurve3 {
    let (p, w, k, m) = unit_circle();
    let poles = p.iter().map(|q| Point3::new(c.x + r * q[0], c.y + r * q[1], c.z)).collect();
    BSplineCurve3::new(2, k, m, poles, w).unwrap().with_periodic(true)
}

/// Cylinder x² + y² = r² around the z axis, u = angle (periodic, [0, 2π)), v = z in [z0, z1].
fn cylinder(r: f64, z0: f64, z1: f64) -> BSplineSurface {
    let (p, w, k, m) = unit_circle();
    let k: Vec<f64> = k.iter().map(|t| t * 2.0 * PI).collect();
    let mut poles = Vec::new();
    let mut weights = Vec::new();
    for (q, wi) in p.iter().zip(&w) {
        for z in [z0, z1] {
            poles.push(Point3::new(r * q[0], r * q[1], z));
            weights.push(*wi);
        }
    }
    BSplineSurface::new(2, 1, k, m, vec![z0, z1], vec![2, 2], poles, weights).unwrap().with_periodic(true, false)
}

/// Sphere of radius r at c: u = longitude (circle, periodic), v = latitude from south to north
/// pole (rational quadratic semicircle), weights the products.
fn sphere(c: Point3<f64>, r: f64) -> BSplineSurface {
    let (p, w, k, m) = unit_circle();
    let s = FRAC_1_SQRT_2;
    // (rho, z) of the meridian semicircle from (0, -1) through (1, 0) to (0, 1).
    let meridian = [[0.0, -1.0], [1.0, -1.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    let mw = [1.0, s, 1.0, s, 1.0];
    let mut poles = Vec::new();
    let mut weights = Vec::new();
    for (q, wi) in p.iter().zip(&w) {
        for (mp, wj) in meridian.iter().zip(&mw) {
            poles.push(Point3::new(c.x + r * mp[0] * q[0], c.y + r * mp[0] * q[1], c.z + r * mp[1]));
            weights.push(wi * wj);
        }
    }
    BSplineSurface::new(2, 2, k, m, vec![0.0, 0.5, 1.0], vec![3, 2, 3], poles, weights).unwrap().with_periodic(true, false)
}

fn params(n: usize, a: f64, b: f64) -> impl Iterator<Item = f64> {
    (0..=n).map(move |i| a + (b - a) * i as f64 / n as f64)
}

#[test]
fn circle_points_lie_on_circle_and_wrap() {
    let c = Point3::new(3.0, -2.0, 5.0);
    let circ = circle3(c, 4.0);
    assert_eq!(circ.domain(), [0.0, 1.0]);
    for t in params(400, 0.0, 1.0) {
        let d = circ.derivatives(t);
        assert!(((d.point - c).norm() - 4.0).abs() < 1e-12, "t={t}");
        assert!((d.point.z - 5.0).abs() < 1e-14);
        // Tangent is perpendicular to the radius; curvature vector points at the centre side.
        assert!(d.d1.dot(&(d.point - c)).abs() < 1e-10 * d.d1.norm());
        let kappa = d.d1.cross(&d.d2).norm() / d.d1.norm().powi(3);
        assert!((kappa - 0.25).abs() < 1e-10, "t={t} kappa={kappa}");
        assert_eq!(circ.point(t), d.point);
        assert!((circ.point(t + 1.0) - d.point).norm() < 1e-12);
        assert!((circ.point(t - 3.0) - d.point).norm() < 1e-12);
    }
    // Closed: both ends and the knots between spans agree.
    assert!((circ.point(0.0) - circ.point(1.0)).norm() < 1e-15);
    // Non-periodic curves clamp.
    let open = circ.clone().with_periodic(false);
    assert_eq!(open.point(-0.5), open.point(0.0));
    assert_eq!(open.point(7.0), open.point(1.0));
}

#[test]
fn pcurve_2d_matches_3d() {
    let (p, w, k, m) = unit_circle();
    let c2 = BSplineCurve2::new(2, k.clone(), m.clone(), p.iter().map(|q| Point2::new(q[0], q[1])).collect(), w.clone())
        .unwrap();
    let c3 = BSplineCurve3::new(2, k, m, p.iter().map(|q| Point3::new(q[0], q[1], 0.0)).collect(), w).unwrap();
    for t in params(50, 0.0, 1.0) {
        let (a, b) = (c2.derivatives(t), c3.derivatives(t));
        assert_eq!(a.point.coords, b.point.coords.xy());
        assert_eq!(a.d1, b.d1.xy());
        assert_eq!(a.d2, b.d2.xy());
        assert!((a.point.coords.norm() - 1.0).abs() < 1e-14);
    }
}

#[test]
fn cylinder_points_and_normals() {
    let (r, z0, z1) = (12.5, -3.0, 40.0);
    let cyl = cylinder(r, z0, z1);
    assert_eq!((cyl.nu(), cyl.nv()), (9, 2));
    assert!(cyl.is_rational());
    let [u0, u1, v0, v1] = cyl.domain();
    assert_eq!([u0, v0, v1], [0.0, z0, z1]);
    assert!((u1 - 2.0 * PI).abs() < 1e-15);
    for u in params(97, u0, u1) {
        for v in params(7, v0, v1) {
            let p = cyl.point(u, v);
            assert!((p.coords.xy().norm() - r).abs() < 1e-12, "u={u} v={v}");
            assert!((p.z - v).abs() < 1e-12);
            let n = cyl.normal(u, v).unwrap();
            let radial = Vector3::new(p.x, p.y, 0.0).normalize();
            assert!((n.into_inner() - radial).norm() < 1e-12, "u={u} v={v}");
            assert_eq!(cyl.derivatives(u, v).point, p);
        }
    }
    // Periodic in u, clamped in v.
    assert!((cyl.point(1.0 + 2.0 * PI, 0.0) - cyl.point(1.0, 0.0)).norm() < 1e-12);
    assert!((cyl.point(-1.0, 0.0) - cyl.point(2.0 * PI - 1.0, 0.0)).norm() < 1e-12);
    assert_eq!(cyl.point(1.0, 100.0), cyl.point(1.0, z1));
}

#[test]
fn sphere_points_normals_and_poles() {
    let c = Point3::new(100.0, -50.0, 20.0);
    let r = 7.0;
    let sph = sphere(c, r);
    for u in params(61, 0.0, 1.0) {
        for v in params(41, 0.0, 1.0) {
            let p = sph.point(u, v);
            assert!(((p - c).norm() - r).abs() < 1e-12, "u={u} v={v}");
            let n = sph.normal(u, v).unwrap_or_else(|| panic!("no normal at u={u} v={v}"));
            let radial = (p - c).normalize();
            assert!((n.into_inner() - radial).norm() < 1e-11, "u={u} v={v}: {n:?} vs {radial:?}");
        }
    }
    // The poles: du collapses, the limit normal is the exact one.
    for u in params(13, 0.0, 1.0) {
        let south = sph.derivatives(u, 0.0);
        assert!(south.du.norm() < 1e-12, "du at the pole: {}", south.du.norm());
        assert!((south.point - Point3::new(c.x, c.y, c.z - r)).norm() < 1e-12);
        let ns = sph.normal(u, 0.0).unwrap();
        let nn = sph.normal(u, 1.0).unwrap();
        assert!((ns.into_inner() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12, "u={u} {ns:?}");
        assert!((nn.into_inner() - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12, "u={u} {nn:?}");
        // Just off the poles, on either side of the degeneracy test.
        for dv in [1e-15, 1e-12, 1e-10, 1e-9, 1e-8, 1e-6, 1e-4] {
            for v in [dv, 1.0 - dv] {
                let p = sph.point(u, v);
                let n = sph.normal(u, v).unwrap();
                let err = (n.into_inner() - (p - c).normalize()).norm();
                assert!(err < 1e-11 + 2e-16 / dv, "u={u} v={v}: normal off by {err:e}");
            }
        }
    }
}

/// Central differences of `derivatives` against itself, relative to the derivative scale.
fn check_fd(s: &BSplineSurface, u: f64, v: f64, h: f64, tol: f64) {
    let d = s.derivatives(u, v);
    let (pu, mu) = (s.derivatives(u + h, v), s.derivatives(u - h, v));
    let (pv, mv) = (s.derivatives(u, v + h), s.derivatives(u, v - h));
    let scale = 1.0 + d.du.norm() + d.dv.norm() + d.duu.norm() + d.dvv.norm() + d.duv.norm();
    let checks = [
        ("du", (pu.point - mu.point) / (2.0 * h), d.du),
        ("dv", (pv.point - mv.point) / (2.0 * h), d.dv),
        ("duu", (pu.du - mu.du) / (2.0 * h), d.duu),
        ("dvv", (pv.dv - mv.dv) / (2.0 * h), d.dvv),
        ("duv", (pv.du - mv.du) / (2.0 * h), d.duv),
        ("dvu", (pu.dv - mu.dv) / (2.0 * h), d.duv),
    ];
    for (name, fd, exact) in checks {
        assert!((fd - exact).norm() < tol * scale, "{name} at ({u}, {v}): fd {fd:?} vs {exact:?}");
    }
}

#[test]
fn derivatives_match_finite_differences() {
    let cyl = cylinder(3.0, 0.0, 5.0);
    let sph = sphere(Point3::new(1.0, 2.0, 3.0), 2.0);
    let mut rng = Rng(7);
    for _ in 0..200 {
        check_fd(&cyl, rng.range(0.01, 6.27), rng.range(0.01, 4.99), 1e-5, 1e-7);
        // Stay inside the knot spans (0.25 steps in u, 0.5 in v) so the difference is smooth.
        let u = (rng.range(0.0, 4.0).floor() + rng.range(0.01, 0.99)) * 0.25;
        let v = (rng.range(0.0, 2.0).floor() + rng.range(0.01, 0.99)) * 0.5;
        check_fd(&sph, u, v, 1e-6, 1e-6);
    }
    let wild = random_surface(&mut rng, 3, 2, true);
    for _ in 0..300 {
        let (u, v) = inside_span(&mut rng, &wild);
        check_fd(&wild, u, v, 1e-6, 1e-5);
    }
}

#[test]
fn curve_derivatives_match_finite_differences() {
    let circ = circle3(Point3::new(1.0, 1.0, 1.0), 3.0);
    let h = 1e-6;
    for t in [0.05, 0.2, 0.3, 0.49, 0.6, 0.8, 0.97] {
        let d = circ.derivatives(t);
        let (p, m) = (circ.derivatives(t + h), circ.derivatives(t - h));
        assert!(((p.point - m.point) / (2.0 * h) - d.d1).norm() < 1e-6 * d.d1.norm());
        assert!(((p.d1 - m.d1) / (2.0 * h) - d.d2).norm() < 1e-6 * d.d2.norm());
    }
}

/// A random clamped surface with interior knots of every multiplicity up to the degree and,
/// if `rational`, weights spread over six orders of magnitude.
fn random_surface(rng: &mut Rng, pu: usize, pv: usize, rational: bool) -> BSplineSurface {
    let knots = |rng: &mut Rng, p: usize| {
        let mut k = vec![-1.5];
        let mut m = vec![p as u32 + 1];
        for i in 1..=5 {
            k.push(k[i - 1] + rng.range(0.2, 1.0));
            m.push((i % p) as u32 + 1);
        }
        k.push(k[5] + 0.7);
        m.push(p as u32 + 1);
        (k, m)
    };
    let (ku, mu) = knots(rng, pu);
    let (kv, mv) = knots(rng, pv);
    let nu = mu.iter().sum::<u32>() as usize - pu - 1;
    let nv = mv.iter().sum::<u32>() as usize - pv - 1;
    let poles = (0..nu * nv)
        .map(|_| Point3::new(rng.range(-50.0, 50.0), rng.range(-50.0, 50.0), rng.range(-50.0, 50.0)))
        .collect();
    let weights = if rational { (0..nu * nv).map(|_| 10f64.powf(rng.range(-3.0, 3.0))).collect() } else { vec![] };
    BSplineSurface::new(pu, pv, ku, mu, kv, mv, poles, weights).unwrap()
}

/// A random (u, v) at least 1e-3 away from every knot.
fn inside_span(rng: &mut Rng, s: &BSplineSurface) -> (f64, f64) {
    let pick = |rng: &mut Rng, k: &[f64]| {
        let i = ((rng.next() * (k.len() - 1) as f64) as usize).min(k.len() - 2);
        k[i] + (k[i + 1] - k[i]) * rng.range(0.01, 0.99)
    };
    (pick(rng, &s.knots_u), pick(rng, &s.knots_v))
}

/// Cox–de Boor on the expanded knot vector, last non-empty span closed at its right end.
fn cox_de_boor(i: usize, p: usize, t: f64, u: &[f64]) -> f64 {
    if p == 0 {
        let last = (0..u.len() - 1).rev().find(|&k| u[k] < u[k + 1]).unwrap();
        return f64::from(u8::from((u[i] <= t && t < u[i + 1]) || (i == last && t == u[i + 1])));
    }
    let mut v = 0.0;
    if u[i + p] > u[i] {
        v += (t - u[i]) / (u[i + p] - u[i]) * cox_de_boor(i, p - 1, t, u);
    }
    if u[i + p + 1] > u[i + 1] {
        v += (u[i + p + 1] - t) / (u[i + p + 1] - u[i + 1]) * cox_de_boor(i + 1, p - 1, t, u);
    }
    v
}

fn expand(k: &[f64], m: &[u32]) -> Vec<f64> {
    k.iter().zip(m).flat_map(|(&k, &m)| std::iter::repeat_n(k, m as usize)).collect()
}

/// S(u, v) straight from the NURBS definition.
fn oracle_point(s: &BSplineSurface, u: f64, v: f64) -> Point3<f64> {
    let (ku, kv) = (expand(&s.knots_u, &s.mults_u), expand(&s.knots_v, &s.mults_v));
    let (nu, nv) = (s.nu(), s.nv());
    let mut num = Vector3::zeros();
    let mut den = 0.0;
    for i in 0..nu {
        let bi = cox_de_boor(i, s.degree_u, u, &ku);
        for j in 0..nv {
            let w = if s.weights.is_empty() { 1.0 } else { s.weights[i * nv + j] };
            let b = bi * cox_de_boor(j, s.degree_v, v, &kv) * w;
            num += b * s.poles[i * nv + j].coords;
            den += b;
        }
    }
    Point3::from(num / den)
}

#[test]
fn matches_definition_at_knots_ends_and_random_points() {
    let mut rng = Rng(42);
    for (pu, pv, rational) in [(1, 1, false), (2, 3, false), (3, 2, true), (4, 4, true), (5, 1, true)] {
        let s = random_surface(&mut rng, pu, pv, rational);
        let mut us: Vec<f64> = s.knots_u.clone();
        let mut vs: Vec<f64> = s.knots_v.clone();
        for _ in 0..6 {
            let (u, v) = inside_span(&mut rng, &s);
            us.push(u);
            vs.push(v);
        }
        for &u in &us {
            for &v in &vs {
                let got = s.point(u, v);
                let want = oracle_point(&s, u, v);
                assert!((got - want).norm() < 1e-11, "p=({pu},{pv}) ({u}, {v}): {got:?} vs {want:?}");
                assert!((s.derivatives(u, v).point - got).norm() < 1e-11);
            }
        }
    }
}

#[test]
fn partition_of_unity_and_linear_precision() {
    let mut rng = Rng(3);
    let s = random_surface(&mut rng, 3, 2, false);
    let (nu, nv) = (s.nu(), s.nv());
    // All poles at one point: the surface is that point, derivatives vanish.
    let c = Point3::new(1.5, -2.5, 3.25);
    let flat = BSplineSurface { poles: vec![c; nu * nv], ..s.clone() };
    // Poles at the Greville abscissae reproduce (u, v, u - 2v) exactly.
    let greville = |k: &[f64], m: &[u32], p: usize| {
        let e = expand(k, m);
        (0..e.len() - p - 1).map(|i| e[i + 1..=i + p].iter().sum::<f64>() / p as f64).collect::<Vec<_>>()
    };
    let gu = greville(&s.knots_u, &s.mults_u, s.degree_u);
    let gv = greville(&s.knots_v, &s.mults_v, s.degree_v);
    let mut poles = Vec::new();
    for a in &gu {
        for b in &gv {
            poles.push(Point3::new(*a, *b, a - 2.0 * b));
        }
    }
    let lin = BSplineSurface { poles, ..s.clone() };
    let rational_flat = BSplineSurface { weights: (0..nu * nv).map(|_| rng.range(0.01, 100.0)).collect(), ..flat.clone() };
    let [u0, u1, v0, v1] = s.domain();
    for u in params(37, u0, u1) {
        for v in params(23, v0, v1) {
            for f in [&flat, &rational_flat] {
                let d = f.derivatives(u, v);
                assert!((d.point - c).norm() < 1e-13);
                assert!(d.du.norm() + d.dv.norm() < 1e-11 && d.duu.norm() + d.duv.norm() + d.dvv.norm() < 1e-9);
            }
            let d = lin.derivatives(u, v);
            assert!((d.point - Point3::new(u, v, u - 2.0 * v)).norm() < 1e-13, "({u}, {v})");
            assert!((d.du - Vector3::new(1.0, 0.0, 1.0)).norm() < 1e-11);
            assert!((d.dv - Vector3::new(0.0, 1.0, -2.0)).norm() < 1e-11);
        }
    }
}

/// Rational de Casteljau in homogeneous coordinates, row by row then down the column.
fn de_casteljau(poles: &[Point3<f64>], w: &[f64], pu: usize, pv: usize, u: f64, v: f64) -> Point3<f64> {
    let lerp = |pts: &mut Vec<[f64; 4]>, t: f64| {
        while pts.len() > 1 {
            for k in 0..pts.len() - 1 {
                let next = pts[k + 1];
                for (a, b) in pts[k].iter_mut().zip(next) {
                    *a = (1.0 - t) * *a + t * b;
                }
            }
            pts.pop();
        }
        pts[0]
    };
    let mut col = Vec::new();
    for i in 0..=pu {
        let mut row: Vec<[f64; 4]> = (0..=pv)
            .map(|j| {
                let (p, wt) = (poles[i * (pv + 1) + j], w[i * (pv + 1) + j]);
                [wt * p.x, wt * p.y, wt * p.z, wt]
            })
            .collect();
        col.push(lerp(&mut row, v));
    }
    let h = lerp(&mut col, u);
    Point3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3])
}

#[test]
fn bezier_patch_equals_de_casteljau() {
    let mut rng = Rng(11);
    for (pu, pv) in [(1, 1), (2, 3), (3, 3), (5, 2), (7, 4)] {
        let n = (pu + 1) * (pv + 1);
        let poles: Vec<_> = (0..n).map(|_| Point3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0))).collect();
        let w: Vec<f64> = (0..n).map(|_| 10f64.powf(rng.range(-2.0, 2.0))).collect();
        let poly = BSplineSurface::bezier(pu, pv, poles.clone(), vec![]).unwrap();
        let rat = BSplineSurface::bezier(pu, pv, poles.clone(), w.clone()).unwrap();
        for u in params(10, 0.0, 1.0) {
            for v in params(10, 0.0, 1.0) {
                let want = de_casteljau(&poles, &vec![1.0; n], pu, pv, u, v);
                assert!((poly.point(u, v) - want).norm() < 1e-14, "({pu},{pv}) ({u},{v})");
                let want = de_casteljau(&poles, &w, pu, pv, u, v);
                assert!((rat.point(u, v) - want).norm() < 1e-13, "({pu},{pv}) ({u},{v})");
            }
        }
    }
}

#[test]
fn nan_and_infinite_parameters_are_defined() {
    let sph = sphere(Point3::origin(), 1.0);
    let p = sph.point(f64::NAN, 0.3);
    assert!(p.coords.iter().all(|c| c.is_nan()));
    let d = sph.derivatives(0.2, f64::NAN);
    assert!(d.point.x.is_nan() && d.du.x.is_nan());
    assert!(sph.normal(f64::NAN, f64::NAN).is_none());
    // Infinite: periodic u has no meaningful wrap (NaN), clamped v goes to the pole.
    assert!(sph.point(f64::INFINITY, 0.5).x.is_nan());
    assert!((sph.point(0.3, f64::INFINITY) - Point3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
    assert!((sph.point(0.3, f64::NEG_INFINITY) - Point3::new(0.0, 0.0, -1.0)).norm() < 1e-15);
    let circ = circle3(Point3::origin(), 1.0);
    assert!(circ.point(f64::NAN).x.is_nan());
    assert!(circ.derivatives(f64::NAN).d2.x.is_nan());
    let open = circ.with_periodic(false);
    assert_eq!(open.point(f64::NEG_INFINITY), open.point(0.0));
}

#[test]
fn degenerate_normal_is_none_when_no_limit_exists() {
    // Every pole at one point: no tangent plane anywhere.
    let s = BSplineSurface::bezier(2, 2, vec![Point3::new(1.0, 2.0, 3.0); 9], vec![]).unwrap();
    assert!(s.normal(0.5, 0.5).is_none());
    assert!(s.normal(0.0, 1.0).is_none());
}

#[test]
fn serde_round_trip() {
    let sph = sphere(Point3::new(1.0, 2.0, 3.0), 4.0);
    let json = serde_json::to_string(&sph).unwrap();
    let back: BSplineSurface = serde_json::from_str(&json).unwrap();
    assert_eq!(back, sph);
    assert!(back.validate().is_ok());
}

fn assert_invalid(s: &BSplineSurface, needle: &str) {
    match s.validate() {
        Err(Error::InvalidInput { what, msg }) => {
            assert_eq!(what, "B-spline surface");
            assert!(msg.contains(needle), "message {msg:?} does not name {needle:?}");
        }
        other => panic!("expected InvalidInput naming {needle:?}, got {other:?}"),
    }
}

#[test]
fn validate_names_each_problem() {
    let good = BSplineSurface::bezier(3, 2, vec![Point3::origin(); 12], vec![1.0; 12]).unwrap();
    assert!(good.validate().is_ok());
    let with = |f: &dyn Fn(&mut BSplineSurface)| {
        let mut s = good.clone();
        f(&mut s);
        s
    };
    assert_invalid(&with(&|s| s.degree_u = 0), "degree_u = 0");
    assert_invalid(&with(&|s| s.degree_v = 26), "degree_v = 26");
    assert_invalid(&with(&|s| s.knots_u = vec![0.0]), "knots_u has 1 entries");
    assert_invalid(&with(&|s| s.mults_v = vec![3, 1, 3]), "mults_v has 3 entries");
    assert_invalid(&with(&|s| s.knots_u[1] = f64::NAN), "knots_u[1] = NaN");
    assert_invalid(&with(&|s| s.knots_v[1] = f64::INFINITY), "knots_v[1] = inf");
    assert_invalid(&with(&|s| s.knots_u[1] = 0.0), "knots_u[1] = 0 does not exceed knots_u[0]");
    assert_invalid(&with(&|s| s.mults_u[0] = 3), "mults_u[0] = 3: expected 4");
    assert_invalid(&with(&|s| s.mults_v[1] = 2), "mults_v[1] = 2: expected 3");
    assert_invalid(
        &with(&|s| {
            s.knots_u = vec![0.0, 0.5, 1.0];
            s.mults_u = vec![4, 4, 4];
        }),
        "mults_u[1] = 4 exceeds degree 3",
    );
    assert_invalid(
        &with(&|s| {
            s.knots_u = vec![0.0, 0.5, 1.0];
            s.mults_u = vec![4, 0, 4];
        }),
        "mults_u[1] = 0",
    );
    assert_invalid(&with(&|s| s.poles.pop().map(|_| ()).unwrap()), "poles has 11 entries: expected nu * nv = 4 * 3");
    assert_invalid(&with(&|s| s.poles[5].y = f64::NAN), "poles[5]");
    assert_invalid(&with(&|s| s.weights.truncate(3)), "weights has 3 entries");
    assert_invalid(&with(&|s| s.weights[7] = 0.0), "weights[7] = 0");
    assert_invalid(&with(&|s| s.weights[2] = -1.0), "weights[2] = -1");
    assert_invalid(&with(&|s| s.weights[4] = f64::NAN), "weights[4] = NaN");
    // The constructor refuses the same data.
    assert!(BSplineSurface::bezier(3, 2, vec![Point3::origin(); 11], vec![]).is_err());
    // Highest supported degree works and evaluates.
    let hi = BSplineSurface::bezier(25, 1, vec![Point3::new(1.0, 1.0, 1.0); 52], vec![]).unwrap();
    assert!((hi.point(0.3, 0.7) - Point3::new(1.0, 1.0, 1.0)).norm() < 1e-12);
}

#[test]
fn curve_validate_names_each_problem() {
    let good = circle3(Point3::origin(), 1.0);
    let check = |c: BSplineCurve3, needle: &str| match c.validate() {
        Err(Error::InvalidInput { what, msg }) => {
            assert_eq!(what, "B-spline curve");
            assert!(msg.contains(needle), "message {msg:?} does not name {needle:?}");
        }
        other => panic!("expected InvalidInput naming {needle:?}, got {other:?}"),
    };
    check(BSplineCurve3 { degree: 0, ..good.clone() }, "degree = 0");
    check(BSplineCurve3 { mults: vec![3, 3, 2, 2, 3], ..good.clone() }, "mults[1] = 3 exceeds degree 2");
    check(BSplineCurve3 { knots: vec![0.0, 0.5, 0.5, 0.75, 1.0], ..good.clone() }, "knots[2] = 0.5 does not exceed");
    check(BSplineCurve3 { poles: good.poles[..8].to_vec(), ..good.clone() }, "poles has 8 entries: expected sum(mults) - degree - 1 = 9");
    check(BSplineCurve3 { weights: vec![1.0; 8], ..good.clone() }, "weights has 8 entries");
    let mut bad = good.clone();
    bad.poles[3].x = f64::INFINITY;
    check(bad, "poles[3]");
    assert_eq!(good.pole_count(), 9);
}

#[test]
fn knot_insertion_keeps_the_geometry() {
    let mut rng = Rng(99);
    let circ = circle3(Point3::new(1.0, 2.0, 3.0), 5.0);
    // New knot, an existing one up to full multiplicity, then one too many.
    let c1 = circ.insert_knot(0.3, 2).unwrap();
    let c2 = c1.insert_knot(0.5, 0).unwrap().insert_knot(0.6, 1).unwrap();
    assert_eq!(c2.knots, vec![0.0, 0.25, 0.3, 0.5, 0.6, 0.75, 1.0]);
    assert_eq!(c2.mults, vec![3, 2, 2, 2, 1, 2, 3]);
    assert!(c2.validate().is_ok());
    for t in params(200, 0.0, 1.0) {
        assert!((c2.point(t) - circ.point(t)).norm() < 1e-13, "t={t}");
        let (a, b) = (c2.derivatives(t + 1e-3), circ.derivatives(t + 1e-3));
        assert!((a.d1 - b.d1).norm() < 1e-10 * b.d1.norm());
    }
    assert!(matches!(c2.insert_knot(0.3, 1), Err(Error::InvalidParam { name: "times", .. })));
    assert!(matches!(circ.insert_knot(1.0, 1), Err(Error::InvalidParam { name: "t", .. })));
    assert!(matches!(circ.insert_knot(f64::NAN, 1), Err(Error::InvalidParam { name: "t", .. })));

    for rational in [false, true] {
        let s = random_surface(&mut rng, 3, 2, rational);
        let (u_new, v_old) = (s.knots_u[1] + 0.1, s.knots_v[2]);
        let r = s.insert_knot_u(u_new, 3).unwrap().insert_knot_v(v_old, 1).unwrap();
        assert!(r.validate().is_ok());
        assert_eq!((r.nu(), r.nv()), (s.nu() + 3, s.nv() + 1));
        assert_eq!(r.is_rational(), rational);
        let [u0, u1, v0, v1] = s.domain();
        for u in params(29, u0, u1) {
            for v in params(31, v0, v1) {
                assert!((r.point(u, v) - s.point(u, v)).norm() < 1e-10, "({u}, {v})");
            }
        }
        for _ in 0..50 {
            let (u, v) = inside_span(&mut rng, &s);
            let (a, b) = (r.derivatives(u, v), s.derivatives(u, v));
            let scale = 1.0 + b.du.norm() + b.dv.norm() + b.duu.norm() + b.duv.norm() + b.dvv.norm();
            for (x, y) in [(a.du, b.du), (a.dv, b.dv), (a.duu, b.duu), (a.duv, b.duv), (a.dvv, b.dvv)] {
                assert!((x - y).norm() < 1e-9 * scale);
            }
        }
        assert!(matches!(s.insert_knot_v(v0, 1), Err(Error::InvalidParam { name: "v", .. })));
        assert!(matches!(s.insert_knot_u(s.knots_u[2], 3), Err(Error::InvalidParam { name: "times", .. })));
    }
}
