//! The as-built edges and vertices (seed 001 §3.4.2), which make neighbouring fits meet.
//!
//! - **Tangent edges**: the two faces' offsets and cross slopes along the edge are averaged,
//!   each weighted by its precision there (the inverse of its variance, from the face's normal
//!   equations), and both faces are refitted constrained to that shared boundary, so they meet
//!   with the same tangent plane (G1).
//! - **Vertices**: the point closest, in least squares, to the offset surfaces of every face
//!   around the design vertex, moving no farther than they require.
//! - **Edge samples**: along each edge, the as-built point in the plane normal to the design edge
//!   (shifted along the edge as its end vertices moved): at a sharp edge the intersection of the
//!   two offset surfaces, elsewhere the offset surface itself. Each face then gets, per sample,
//!   the base parameter its as-built surface must use at the pcurve point, which the
//!   reparameterisation δ is fitted to.
use nalgebra::{Matrix3, Matrix4, Point3, Vector3, Vector4};

use super::field::{Axis, FieldFit, FieldPrecision, SplineField};
use super::offset::{BaseSurface, OffsetFace};
use crate::design::{Design, EdgeContinuity};
use crate::deviation::DeviationModel;
use crate::nurbs::BSplineCurve2;

/// Sample parameters along an edge: `count` + 1 uniform values over its range.
pub(crate) fn edge_params(range: [f64; 2], count: usize) -> Vec<f64> {
    (0..=count).map(|i| range[0] + (range[1] - range[0]) * i as f64 / count as f64).collect()
}

/// The pcurves of `edge` on `face` (two for a seam).
pub(crate) fn pcurves(design: &Design, face: usize, edge: usize) -> Vec<&BSplineCurve2> {
    design.faces[face].wires.iter().flat_map(|w| &w.edges).filter(|u| u.edge == edge).map(|u| &u.pcurve).collect()
}

fn uv_of(c: &BSplineCurve2, t: f64) -> [f64; 2] {
    let p = c.point(t);
    [p.x, p.y]
}

/// The pcurve at `t`, continued along its end tangent outside `range`.
fn uv_continued(c: &BSplineCurve2, t: f64, range: [f64; 2]) -> [f64; 2] {
    let tc = t.clamp(range[0], range[1]);
    let d = c.derivatives(tc);
    [d.point.x + d.d1.x * (t - tc), d.point.y + d.d1.y * (t - tc)]
}

/// A value-and-slope constraint on one face's offset field.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Constraint {
    pub uv: [f64; 2],
    pub value: f64,
    /// Parameter direction and the derivative of the field along it.
    pub slope: Option<([f64; 2], f64)>,
}

/// The unit direction into `face` across the edge at `uv` (tangent plane, normal to the edge
/// tangent `t`), with its parameter direction; None when neither side tests inside.
fn inward(
    model: &DeviationModel,
    base: &BaseSurface,
    face: usize,
    uv: [f64; 2],
    t: &Vector3<f64>,
) -> Option<(Vector3<f64>, [f64; 2])> {
    let l = base.local(uv)?;
    let nu = l.normal.cross(t).try_normalize(1e-12)?;
    let w = BaseSurface::param_direction(&l, &nu);
    // A parameter step of 1e-3 of the face's parameter box.
    let [u0, u1, v0, v1] = base.face.uv_bounds;
    let step = 1e-3 * (u1 - u0).hypot(v1 - v0) / w[0].hypot(w[1]).max(1e-300);
    let inside = |s: f64| model.face_contains(face, base.wrap([uv[0] + s * w[0], uv[1] + s * w[1]]));
    match (inside(step), inside(-step)) {
        (true, false) => Some((nu, w)),
        (false, true) => Some((-nu, [-w[0], -w[1]])),
        _ => None,
    }
}

/// The field's value at `uv` and its derivative along the parameter direction `dir`.
fn offset_and_slope(field: &SplineField, uv: [f64; 2], dir: [f64; 2]) -> (f64, f64) {
    let (d, g) = field.value_grad(uv[0], uv[1]);
    (d, g[0] * dir[0] + g[1] * dir[1])
}

/// Offset d, slope along the unit inward direction and the stretch `1 + d κ` of the offset
/// surface across the edge (κ the design's normal curvature along it).
fn side(face: &OffsetFace, uv: [f64; 2], dir: [f64; 2], nu: &Vector3<f64>) -> Option<(f64, f64, f64)> {
    let (d, slope) = offset_and_slope(&face.offset, uv, dir);
    let h = 1e-5;
    let a = face.base.local([uv[0] + h * dir[0], uv[1] + h * dir[1]])?;
    let b = face.base.local([uv[0] - h * dir[0], uv[1] - h * dir[1]])?;
    let kappa = (a.normal - b.normal).dot(nu) / (2.0 * h);
    Some((d, slope, kappa))
}

/// How well a face's data pin its field down: the factored normal equations of a fit to its
/// points and their residual variance (mm²).
pub(crate) struct FacePrecision {
    pub precision: FieldPrecision,
    pub variance: f64,
}

impl FacePrecision {
    /// Variance of the field's value (`dir` None) or of its slope along the parameter direction
    /// `dir` at `uv`; infinite without a precision (a face without data has no say).
    fn of(p: Option<&FacePrecision>, uv: [f64; 2], dir: Option<[f64; 2]>) -> f64 {
        p.map_or(f64::INFINITY, |p| (p.variance * p.precision.variance(uv[0], uv[1], dir)).max(1e-30))
    }
}

/// The precision-weighted mean of two estimates `(value, variance)`; the plain mean when
/// neither has a finite variance.
fn weighted_mean(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (wa, wb) = (1.0 / a.1, 1.0 / b.1);
    if wa + wb > 0.0 {
        (wa * a.0 + wb * b.0) / (wa + wb)
    } else {
        0.5 * (a.0 + b.0)
    }
}

/// One sample across a tangent edge between faces A and B: the edge parameter, each side's
/// parameters there and unit inward parameter direction, and its field's offset, slope along
/// that direction and normal curvature κ across the edge (design).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TangentSample {
    pub t: f64,
    pub uv: [[f64; 2]; 2],
    pub inward: [[f64; 2]; 2],
    pub offset: [f64; 2],
    pub slope: [f64; 2],
    pub kappa: [f64; 2],
}

/// A tangent edge between two distinct faces, with its samples.
#[derive(Clone, Debug)]
pub(crate) struct TangentEdge {
    pub edge: usize,
    /// Faces A and B (the samples' sides 0 and 1).
    pub faces: [usize; 2],
    pub samples: Vec<TangentSample>,
}

/// The tangent edges between two distinct faces, each with its faces and samples about every
/// `step`, continued `extend` (mm) past the edge's ends (the pcurves continued along their end
/// tangents), as far as the fields reach: the as-built edge ends where its vertices moved to.
pub(crate) fn tangent_samples(
    design: &Design,
    model: &DeviationModel,
    faces: &[OffsetFace],
    step: f64,
    extend: f64,
) -> Vec<TangentEdge> {
    let mut out = Vec::new();
    for e in &design.edges {
        let (Some(curve), EdgeContinuity::Tangent) = (&e.curve, e.continuity) else { continue };
        if e.faces.len() != 2 || e.faces[0] == e.faces[1] {
            continue;
        }
        let (fa, fb) = (e.faces[0], e.faces[1]);
        let (Some(pa), Some(pb)) =
            (pcurves(design, fa, e.id).first().copied(), pcurves(design, fb, e.id).first().copied())
        else {
            continue;
        };
        let count = samples_for(curve, e.range, step);
        let ts = edge_params(e.range, count);
        let dt = ts[1] - ts[0];
        let spacing = edge_length(curve, e.range) / count as f64;
        let beyond = ((extend / spacing.max(1e-9)).ceil() as usize).min(count);
        let extended = (1..=beyond)
            .rev()
            .map(|k| ts[0] - k as f64 * dt)
            .chain(ts.iter().copied())
            .chain((1..=beyond).map(|k| ts[count] + k as f64 * dt));
        let mut rows = Vec::new();
        for t in extended {
            let tc = t.clamp(e.range[0], e.range[1]);
            let cd = curve.derivatives(tc);
            let Some(tan) = cd.d1.try_normalize(1e-12) else { continue };
            let (ua, ub) = (uv_continued(pa, t, e.range), uv_continued(pb, t, e.range));
            let (Some((na, wa)), Some((nb, wb))) = (
                inward(model, &faces[fa].base, fa, uv_of(pa, tc), &tan),
                inward(model, &faces[fb].base, fb, uv_of(pb, tc), &tan),
            ) else {
                continue;
            };
            let (Some((da, sa, ka)), Some((db, sb, kb))) =
                (side(&faces[fa], ua, wa, &na), side(&faces[fb], ub, wb, &nb))
            else {
                continue;
            };
            rows.push(TangentSample {
                t,
                uv: [ua, ub],
                inward: [wa, wb],
                offset: [da, db],
                slope: [sa, sb],
                kappa: [ka, kb],
            });
        }
        if rows.len() >= 4 {
            out.push(TangentEdge { edge: e.id, faces: [fa, fb], samples: rows });
        }
    }
    out
}

/// The samples' offsets and slopes again, from new `fields` of the faces.
pub(crate) fn resample_offsets(edges: &mut [TangentEdge], fields: &[&SplineField]) {
    for e in edges {
        for r in &mut e.samples {
            for side in 0..2 {
                (r.offset[side], r.slope[side]) = offset_and_slope(fields[e.faces[side]], r.uv[side], r.inward[side]);
            }
        }
    }
}

/// Shared boundary values and slopes of every tangent edge, as constraints per face, from the
/// edges' samples ([`tangent_samples`]) for `faces` faces; `spans` is each face's field span length (mm) and
/// `precision` what each face's say is worth.
pub(crate) fn tangent_constraints(
    design: &Design,
    edges: &[TangentEdge],
    faces: usize,
    precision: &[Option<FacePrecision>],
    spans: &[f64],
) -> Vec<Vec<Constraint>> {
    let mut out = vec![Vec::new(); faces];
    for TangentEdge { edge, faces: [fa, fb], samples: rows } in edges {
        let (fa, fb) = (*fa, *fb);
        let e = &design.edges[*edge];
        let Some(curve) = &e.curve else { continue };
        let (prec_a, prec_b) = (precision[fa].as_ref(), precision[fb].as_ref());
        let var = FacePrecision::of;
        // Each side's estimate weighted by its precision there, which varies smoothly along
        // the edge (a weight that jumped would put its steps into the shared boundary).
        let (d, tilt): (Vec<f64>, Vec<f64>) = rows
            .iter()
            .map(|r| {
                let ([ua, ub], [wa, wb]) = (r.uv, r.inward);
                let d = weighted_mean((r.offset[0], var(prec_a, ua, None)), (r.offset[1], var(prec_b, ub, None)));
                // G1: the offset surfaces' cross tangents (1 + d κ) ν + s n are opposite.
                let tilt = weighted_mean(
                    (r.slope[0] / (1.0 + r.offset[0] * r.kappa[0]), var(prec_a, ua, Some(wa))),
                    (-r.slope[1] / (1.0 + r.offset[1] * r.kappa[1]), var(prec_b, ub, Some(wb))),
                );
                (d, tilt)
            })
            .unzip();
        // The shared boundary at the coarser side's resolution, so that both can follow it.
        let len = edge_length(curve, e.range);
        let n = ((len / spans[fa].max(spans[fb]).max(1e-9)).round() as usize).clamp(1, rows.len() / 4);
        let ts: Vec<f64> = rows.iter().map(|r| r.t).collect();
        let span_range = [ts[0], ts[ts.len() - 1]];
        let d = smooth_along(&ts, &d, span_range, n);
        let tilt = smooth_along(&ts, &tilt, span_range, n);
        for (k, r) in rows.iter().enumerate() {
            let (d, tilt) = (d[k], tilt[k]);
            out[fa].push(Constraint { uv: r.uv[0], value: d, slope: Some((r.inward[0], tilt * (1.0 + d * r.kappa[0]))) });
            out[fb].push(Constraint { uv: r.uv[1], value: d, slope: Some((r.inward[1], -tilt * (1.0 + d * r.kappa[1]))) });
        }
    }
    out
}

/// Length of an edge (mm, from a 32-segment polyline).
fn edge_length(curve: &crate::nurbs::BSplineCurve3, range: [f64; 2]) -> f64 {
    let pts: Vec<Point3<f64>> = edge_params(range, 32).iter().map(|&t| curve.point(t)).collect();
    pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// `values` at `t` smoothed by a least-squares cubic of `spans` uniform spans over `range`.
fn smooth_along(t: &[f64], values: &[f64], range: [f64; 2], spans: usize) -> Vec<f64> {
    let mut fit = FieldFit::new(Axis::new(range[0], range[1], spans, false), Axis::new(0.0, 1.0, 1, false));
    for (&x, &v) in t.iter().zip(values) {
        fit.add_value(x, 0.0, v, 1.0);
    }
    match fit.solve(1e-6) {
        Some(f) => t.iter().map(|&x| f.value(x, 0.0)).collect(),
        None => values.to_vec(),
    }
}

/// Number of sample intervals along an edge: about one per `step` of its length, 8 to 256.
pub(crate) fn samples_for(curve: &crate::nurbs::BSplineCurve3, range: [f64; 2], step: f64) -> usize {
    // And at most 0.1 rad of turning per interval: the cubics through the samples then stay
    // within ~1e-5 of the radius of a circle, whatever the mesh.
    let tangents: Vec<Vector3<f64>> =
        edge_params(range, 64).iter().filter_map(|&t| curve.derivatives(t).d1.try_normalize(1e-12)).collect();
    let turning: f64 = tangents.windows(2).map(|w| w[0].dot(&w[1]).clamp(-1.0, 1.0).acos()).sum();
    let by_length = (edge_length(curve, range) / step).ceil() as usize;
    by_length.max((turning / 0.1).ceil() as usize).clamp(8, 256)
}

/// A start parameter on `face` for design vertex `v`: the end of a pcurve of an edge there.
fn vertex_uv(design: &Design, face: usize, v: usize) -> Option<[f64; 2]> {
    for u in design.faces[face].wires.iter().flat_map(|w| &w.edges) {
        let e = &design.edges[u.edge];
        if e.vertices[0] == v {
            return Some(uv_of(&u.pcurve, e.range[0]));
        }
        if e.vertices[1] == v {
            return Some(uv_of(&u.pcurve, e.range[1]));
        }
    }
    None
}

/// As-built vertex positions: Gauss–Newton on the distances, along each face's normal at the
/// design vertex, to the offset surfaces of the faces around each vertex, with a small ridge so
/// that directions none of them constrains (along and across a tangent edge, say) keep the
/// design position.
pub(crate) fn vertices(design: &Design, faces: &[OffsetFace]) -> Vec<Point3<f64>> {
    let mut around: Vec<Vec<usize>> = vec![Vec::new(); design.vertices.len()];
    for e in &design.edges {
        for &v in &e.vertices {
            for &f in &e.faces {
                if !around[v].contains(&f) {
                    around[v].push(f);
                }
            }
        }
    }
    design
        .vertices
        .iter()
        .enumerate()
        .map(|(vi, dv)| {
            let mut x = dv.point;
            let mut w: Vec<(usize, [f64; 2])> =
                around[vi].iter().filter_map(|&f| Some((f, vertex_uv(design, f, vi)?))).collect();
            // Each face's normal at the design vertex, held: faces that meet tangentially there
            // then share it exactly, so the direction across their edge stays where the design
            // puts it (on the G1 line) instead of drifting with the feet.
            let held: Vec<Option<Vector3<f64>>> =
                w.iter().map(|(f, uv)| faces[*f].base.local(*uv).map(|l| l.normal)).collect();
            for _ in 0..10 {
                let mut m = Matrix3::zeros();
                let mut r = Vector3::zeros();
                for ((f, uv), n0) in w.iter_mut().zip(&held) {
                    let face = &faces[*f];
                    let Some(foot) = face.foot(&x, *uv) else { continue };
                    *uv = foot;
                    let (Some(o), Some(l)) = (face.offset_point(foot), face.base.local(foot)) else { continue };
                    let n = n0.unwrap_or(l.normal);
                    m += n * n.transpose();
                    r += n * n.dot(&(o - x));
                }
                let ridge = 1e-6 * m.trace().max(1e-12);
                let Some(step) = (m + Matrix3::identity() * ridge).try_inverse().map(|mi| mi * r) else { break };
                x += step;
                if step.norm() < 1e-11 {
                    break;
                }
            }
            x
        })
        .collect()
}

/// Per sample of one pcurve: the parameters of the as-built point's foot on the face.
pub(crate) type Feet = Vec<[f64; 2]>;

/// The samples of one edge: parameters, as-built points, and per face using it the parameters
/// of each sample's foot on that face (one list per pcurve).
pub(crate) struct EdgeSamples {
    pub t: Vec<f64>,
    pub points: Vec<Point3<f64>>,
    /// (face, pcurve index on the face, feet).
    pub targets: Vec<(usize, usize, Feet)>,
}

/// Samples of every non-degenerate edge (None for degenerate ones); see the module doc.
pub(crate) fn edge_samples(
    design: &Design,
    faces: &[OffsetFace],
    vertex: &[Point3<f64>],
    step: f64,
) -> Vec<Option<EdgeSamples>> {
    design
        .edges
        .iter()
        .map(|e| {
            let curve = e.curve.as_ref().filter(|_| !e.degenerate)?;
            let count = samples_for(curve, e.range, step);
            let ts = edge_params(e.range, count);
            let moved = [
                vertex[e.vertices[0]] - design.vertices[e.vertices[0]].point,
                vertex[e.vertices[1]] - design.vertices[e.vertices[1]].point,
            ];
            let mut uses: Vec<(usize, usize, &BSplineCurve2)> = Vec::new();
            let mut faces_of_edge: Vec<usize> = e.faces.clone();
            faces_of_edge.dedup();
            for &f in &faces_of_edge {
                for (k, pc) in pcurves(design, f, e.id).into_iter().enumerate() {
                    uses.push((f, k, pc));
                }
            }
            if uses.is_empty() {
                return None;
            }
            let sharp = e.continuity == EdgeContinuity::Sharp && faces_of_edge.len() == 2;
            let mut points = Vec::with_capacity(ts.len());
            let mut targets: Vec<(usize, usize, Feet)> = uses.iter().map(|&(f, k, _)| (f, k, Vec::new())).collect();
            for (i, &t) in ts.iter().enumerate() {
                let s = (t - e.range[0]) / (e.range[1] - e.range[0]);
                let cd = curve.derivatives(t);
                let tan = cd.d1.try_normalize(1e-12).unwrap_or_else(Vector3::zeros);
                let anchor = cd.point + moved[0] * (1.0 - s) + moved[1] * s;
                let pcs: Vec<[f64; 2]> = uses.iter().map(|u| uv_of(u.2, t)).collect();
                let end = if i == 0 {
                    Some(vertex[e.vertices[0]])
                } else if i + 1 == ts.len() {
                    Some(vertex[e.vertices[1]])
                } else {
                    None
                };
                let x = match end {
                    Some(v) => v,
                    None => {
                        let solved = if sharp {
                            let (a, b) = (
                                uses.iter().position(|u| u.0 == faces_of_edge[0]),
                                uses.iter().position(|u| u.0 == faces_of_edge[1]),
                            );
                            a.zip(b).and_then(|(a, b)| {
                                intersect(&faces[uses[a].0], &faces[uses[b].0], pcs[a], pcs[b], &anchor, &tan)
                            })
                        } else {
                            None
                        };
                        solved.unwrap_or_else(|| {
                            // On the offset surfaces (their mean), slid along the edge into the
                            // plane and projected back onto the surfaces, twice.
                            let mean = |w: &[[f64; 2]]| {
                                let on: Vec<Point3<f64>> =
                                    uses.iter().zip(w).filter_map(|(u, &uv)| faces[u.0].offset_point(uv)).collect();
                                Point3::from(
                                    on.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / on.len().max(1) as f64,
                                )
                            };
                            let mut w = pcs.clone();
                            let mut m = mean(&w);
                            for _ in 0..2 {
                                let slid = m + tan * (anchor - m).dot(&tan);
                                w = uses
                                    .iter()
                                    .zip(&w)
                                    .map(|(u, &uv)| faces[u.0].foot(&slid, uv).unwrap_or(uv))
                                    .collect();
                                m = mean(&w);
                            }
                            m
                        })
                    }
                };
                points.push(x);
                for ((tg, u), &uv) in targets.iter_mut().zip(&uses).zip(&pcs) {
                    tg.2.push(faces[u.0].foot(&x, uv).unwrap_or(uv));
                }
            }
            Some(EdgeSamples { t: ts, points, targets })
        })
        .collect()
}

/// The point on both offset surfaces in the plane through `anchor` normal to `tan` (Newton on
/// the two faces' parameters), or None when it does not converge.
fn intersect(
    a: &OffsetFace,
    b: &OffsetFace,
    wa: [f64; 2],
    wb: [f64; 2],
    anchor: &Point3<f64>,
    tan: &Vector3<f64>,
) -> Option<Point3<f64>> {
    let (mut wa, mut wb) = (wa, wb);
    for _ in 0..12 {
        let (oa, ob) = (a.offset_point(wa)?, b.offset_point(wb)?);
        let ([au, av], [bu, bv]) = (a.offset_jacobian(wa)?, b.offset_jacobian(wb)?);
        let diff = oa - ob;
        let f = Vector4::new(diff.x, diff.y, diff.z, (oa - anchor).dot(tan));
        let mut j = Matrix4::zeros();
        for r in 0..3 {
            j[(r, 0)] = au[r];
            j[(r, 1)] = av[r];
            j[(r, 2)] = -bu[r];
            j[(r, 3)] = -bv[r];
        }
        j[(3, 0)] = au.dot(tan);
        j[(3, 1)] = av.dot(tan);
        let step = j.try_inverse()? * (-f);
        wa = [wa[0] + step[0], wa[1] + step[1]];
        wb = [wb[0] + step[2], wb[1] + step[3]];
        if f.norm() < 1e-11 {
            let p = Point3::from((a.offset_point(wa)?.coords + b.offset_point(wb)?.coords) * 0.5);
            return Some(p);
        }
    }
    None
}
