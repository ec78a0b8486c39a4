//! The deformed part as CAD: every face's surface replaced by a bicubic B-spline that
//! interpolates `S + d(S) n` on a uniform grid over the face's (u, v) bounds, so the face's
//! pcurves stay valid; every edge curve replaced by a cubic through `c + d(c) m`, where
//! `m = (n1 + n2) / (1 + n1 · n2)` is the offset of the intersection of the two displaced
//! tangent planes (`n` on a seam or a free edge). The faces are rebuilt and sewn by the bridge
//! (`asbuilt_occt::build_shape`); edge tolerances cover the measured gap between each edge
//! curve and the deformed faces along it, which is about `d tan(θ/2)` at a crease of angle θ:
//! the deformed faces of a sharp edge do not meet exactly.
use nalgebra::{DMatrix, Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

use asbuilt_core::design::{Design, DesignFace, SurfaceKind};
use asbuilt_core::nurbs::{BSplineCurve, BSplineSurface};

use crate::field::DeformationField;
use crate::{Error, Result};

/// Parameters of the deformed CAD.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeformedCadParams {
    /// Build `deformed.step` at all. Default true.
    pub enabled: bool,
    /// Interpolation grid per face and direction (points). Default 32.
    pub grid: usize,
    /// Samples per edge curve. Default 24.
    pub edge_samples: usize,
}

impl Default for DeformedCadParams {
    fn default() -> Self {
        DeformedCadParams { enabled: true, grid: 32, edge_samples: 24 }
    }
}

impl DeformedCadParams {
    pub(crate) fn validate(&self) -> Result<()> {
        if !(4..=200).contains(&self.grid) {
            return Err(Error::param("deformed_cad.grid", self.grid, "4..=200"));
        }
        if !(4..=500).contains(&self.edge_samples) {
            return Err(Error::param("deformed_cad.edge_samples", self.edge_samples, "4..=500"));
        }
        Ok(())
    }
}

/// How well the deformed CAD follows the true deformed surfaces.
#[derive(Clone, Debug, Default, Serialize)]
pub struct DeformedReport {
    /// Largest distance, per face, between the fitted B-spline and `S + d(S) n` at grid-cell
    /// centres (mm).
    pub fit_error: Vec<f64>,
    /// Largest edge tolerance set (mm): the gap between an edge curve and its deformed faces.
    pub max_edge_gap: f64,
    /// Sewing tolerance used (mm).
    pub sew_tolerance: f64,
    /// Faces that could not be rebuilt ("Face12: reason") or a sewing/validity note.
    pub failures: Vec<String>,
    /// `BRepCheck_Analyzer` verdict on the result.
    pub valid: bool,
}

/// Outward unit normal of `face` at (u, v), if defined.
fn outward(face: &DesignFace, u: f64, v: f64) -> Option<Vector3<f64>> {
    let n = face.surface.normal(u, v)?.into_inner();
    Some(if face.reversed { -n } else { n })
}

/// The displaced point `S + d(S) n` of `face` at (u, v).
fn displaced(face: &DesignFace, field: &DeformationField, u: f64, v: f64) -> Point3<f64> {
    let s = face.surface.point(u, v);
    match outward(face, u, v) {
        Some(n) => s + n * field.value(&s),
        None => s,
    }
}

/// Clamped cubic knot vector (full, with repeats) for `m` uniform parameters on [a, b], by
/// averaging (The NURBS Book eq. 9.8), and those parameters.
fn cubic_knots(a: f64, b: f64, m: usize) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..m).map(|i| a + (b - a) * i as f64 / (m - 1) as f64).collect();
    let mut k = vec![a; 4];
    for j in 1..m - 3 {
        k.push((t[j] + t[j + 1] + t[j + 2]) / 3.0);
    }
    k.extend([b; 4]);
    (k, t)
}

/// Cubic B-spline basis values N_{i,3}(x) for all `n` functions of the full knot vector `k`.
fn basis_row(k: &[f64], n: usize, x: f64) -> Vec<f64> {
    let p = 3;
    let span = if x >= k[n] { n - 1 } else { (p..n).rev().find(|&i| k[i] <= x).unwrap_or(p) };
    let mut nv = [0.0; 4];
    nv[0] = 1.0;
    let (mut left, mut right) = ([0.0; 4], [0.0; 4]);
    for j in 1..=p {
        left[j] = x - k[span + 1 - j];
        right[j] = k[span + j] - x;
        let mut saved = 0.0;
        for r in 0..j {
            let tmp = nv[r] / (right[r + 1] + left[j - r]);
            nv[r] = saved + right[r + 1] * tmp;
            saved = left[j - r] * tmp;
        }
        nv[j] = saved;
    }
    let mut row = vec![0.0; n];
    for (j, v) in nv.iter().enumerate() {
        row[span - p + j] = *v;
    }
    row
}

/// Distinct knots and multiplicities of a full knot vector.
fn compress(k: &[f64]) -> (Vec<f64>, Vec<u32>) {
    let mut knots: Vec<f64> = Vec::new();
    let mut mults: Vec<u32> = Vec::new();
    for &x in k {
        if knots.last() == Some(&x) {
            *mults.last_mut().unwrap_or_else(|| unreachable!()) += 1;
        } else {
            knots.push(x);
            mults.push(1);
        }
    }
    (knots, mults)
}

/// Full knot vector, parameters and the LU factors of the collocation matrix.
type Collocation = (Vec<f64>, Vec<f64>, nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>);

/// The collocation matrix of `m` uniform parameters on [a, b], factored.
fn collocation(a: f64, b: f64, m: usize) -> Result<Collocation> {
    let (k, t) = cubic_knots(a, b, m);
    let mut mat = DMatrix::zeros(m, m);
    for (i, &x) in t.iter().enumerate() {
        for (j, v) in basis_row(&k, m, x).into_iter().enumerate() {
            mat[(i, j)] = v;
        }
    }
    let lu = mat.lu();
    if lu.determinant().abs() < 1e-300 {
        return Err(Error::Design("singular interpolation matrix".into()));
    }
    Ok((k, t, lu))
}

/// The bicubic interpolant of `S + d n` over the face's uv bounds, and its error at cell centres.
fn deform_face(face: &DesignFace, field: &DeformationField, m: usize) -> Result<(BSplineSurface, f64)> {
    let [u0, u1, v0, v1] = face.uv_bounds;
    if !(u1 > u0 && v1 > v0) {
        return Err(Error::Design(format!("face {}: empty uv bounds {:?}", face.id, face.uv_bounds)));
    }
    let (ku, tu, lu_u) = collocation(u0, u1, m)?;
    let (kv, tv, lu_v) = collocation(v0, v1, m)?;
    // Q[i][j] → solve along v for each i (rows), then along u for each column.
    let mut q = DMatrix::<f64>::zeros(m, 3 * m); // row i: (x, y, z) of every j
    for (i, &u) in tu.iter().enumerate() {
        for (j, &v) in tv.iter().enumerate() {
            let p = displaced(face, field, u, v);
            for c in 0..3 {
                q[(i, 3 * j + c)] = p[c];
            }
        }
    }
    let solve_err = || Error::Design(format!("face {}: interpolation solve failed", face.id));
    let r = lu_u.solve(&q).ok_or_else(solve_err)?; // R[i][j] = along-u control values
    // Now along v: for each i, solve over j.
    let mut rt = DMatrix::<f64>::zeros(m, 3 * m); // row j: (x, y, z) of every i
    for i in 0..m {
        for j in 0..m {
            for c in 0..3 {
                rt[(j, 3 * i + c)] = r[(i, 3 * j + c)];
            }
        }
    }
    let p = lu_v.solve(&rt).ok_or_else(solve_err)?;
    let mut poles = Vec::with_capacity(m * m);
    for i in 0..m {
        for j in 0..m {
            poles.push(Point3::new(p[(j, 3 * i)], p[(j, 3 * i + 1)], p[(j, 3 * i + 2)]));
        }
    }
    let (knots_u, mults_u) = compress(&ku);
    let (knots_v, mults_v) = compress(&kv);
    let s = BSplineSurface::new(3, 3, knots_u, mults_u, knots_v, mults_v, poles, Vec::new())?;
    let mut err: f64 = 0.0;
    for i in 0..m - 1 {
        for j in 0..m - 1 {
            let (u, v) = (0.5 * (tu[i] + tu[i + 1]), 0.5 * (tv[j] + tv[j + 1]));
            err = err.max((s.point(u, v) - displaced(face, field, u, v)).norm());
        }
    }
    Ok((s, err))
}

/// Cubic interpolant of `pts` at uniform parameters on [a, b].
fn interpolate_curve(a: f64, b: f64, pts: &[Point3<f64>]) -> Result<BSplineCurve<Point3<f64>>> {
    let m = pts.len();
    let (k, _, lu) = collocation(a, b, m)?;
    let mut q = DMatrix::<f64>::zeros(m, 3);
    for (i, p) in pts.iter().enumerate() {
        for c in 0..3 {
            q[(i, c)] = p[c];
        }
    }
    let sol = lu.solve(&q).ok_or_else(|| Error::Design("edge interpolation failed".into()))?;
    let poles = (0..m).map(|i| Point3::new(sol[(i, 0)], sol[(i, 1)], sol[(i, 2)])).collect();
    let (knots, mults) = compress(&k);
    Ok(BSplineCurve { degree: 3, knots, mults, poles, weights: Vec::new(), periodic: false })
}

/// The deformed design data (see the module doc) and the per-face fit errors.
///
/// # Errors
/// [`Error::Design`] when a face has empty bounds or an interpolation system is singular.
pub fn deformed_design(design: &Design, field: &DeformationField, params: &DeformedCadParams) -> Result<(Design, Vec<f64>, f64)> {
    let mut out = design.clone();
    let mut fit = Vec::with_capacity(design.faces.len());
    for (f, face) in design.faces.iter().enumerate() {
        let (s, err) = deform_face(face, field, params.grid)?;
        let nf = &mut out.faces[f];
        nf.surface = s;
        nf.kind = SurfaceKind::BSpline;
        nf.nurbs_tolerance = 0.0;
        nf.mesh = None;
        nf.tolerance = face.tolerance.max(err);
        fit.push(err);
    }
    // Pcurve of edge e on face f (first use), to find the face normals along the edge.
    let pcurve_on = |f: usize, e: usize| {
        design.faces[f].wires.iter().flat_map(|w| &w.edges).find(|u| u.edge == e).map(|u| &u.pcurve)
    };
    let mut max_gap: f64 = 0.0;
    let mut vertex_moves: Vec<Vec<Point3<f64>>> = vec![Vec::new(); design.vertices.len()];
    for (e, edge) in design.edges.iter().enumerate() {
        let Some(curve) = &edge.curve else { continue };
        if edge.degenerate {
            continue;
        }
        let [a, b] = edge.range;
        let n = params.edge_samples;
        let faces: Vec<usize> = {
            let mut f = edge.faces.clone();
            f.dedup();
            f
        };
        let mut pts = Vec::with_capacity(n);
        for i in 0..n {
            let t = a + (b - a) * i as f64 / (n - 1) as f64;
            let c = curve.point(t);
            let normals: Vec<Vector3<f64>> = faces
                .iter()
                .filter_map(|&f| {
                    let pc = pcurve_on(f, e)?;
                    let uv: Point2<f64> = pc.point(t);
                    outward(&design.faces[f], uv.x, uv.y)
                })
                .collect();
            let m = match normals.as_slice() {
                [n1, n2, ..] if 1.0 + n1.dot(n2) > 1e-6 => (n1 + n2) / (1.0 + n1.dot(n2)),
                [n1, ..] => *n1,
                [] => Vector3::zeros(),
            };
            pts.push(c + m * field.value(&c));
        }
        let new_curve = interpolate_curve(a, b, &pts)?;
        // Gap between the new edge curve and each deformed face along it.
        let mut gap: f64 = 0.0;
        for i in 0..2 * n {
            let t = a + (b - a) * (i as f64 + 0.5) / (2 * n) as f64;
            let c = new_curve.point(t);
            for &f in &faces {
                for u in out.faces[f].wires.iter().flat_map(|w| &w.edges).filter(|u| u.edge == e) {
                    let uv: Point2<f64> = u.pcurve.point(t);
                    gap = gap.max((out.faces[f].surface.point(uv.x, uv.y) - c).norm());
                }
            }
        }
        max_gap = max_gap.max(gap);
        let oe = &mut out.edges[e];
        oe.curve = Some(new_curve);
        oe.tolerance = edge.tolerance.max(1.2 * gap + 1e-6);
        vertex_moves[edge.vertices[0]].push(pts[0]);
        vertex_moves[edge.vertices[1]].push(pts[n - 1]);
    }
    for (v, moves) in vertex_moves.iter().enumerate() {
        if moves.is_empty() {
            continue;
        }
        let c = Point3::from(moves.iter().map(|p| p.coords).sum::<Vector3<f64>>() / moves.len() as f64);
        let spread = moves.iter().map(|p| (p - c).norm()).fold(0.0, f64::max);
        out.vertices[v].point = c;
        out.vertices[v].tolerance = out.vertices[v].tolerance.max(1.2 * (spread + max_gap) + 1e-6);
    }
    Ok((out, fit, max_gap))
}
