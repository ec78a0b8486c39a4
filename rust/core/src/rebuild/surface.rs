//! The final B-spline forms (seed 001 §3.4): each as-built face as a B-spline surface of degrees
//! (p, q) (bicubic by default) fitted by least squares to its offset surface on the design's own
//! parameters; each as-built edge, and each of its pcurves, as a cubic interpolating its samples
//! on the design edge's parameters.
use nalgebra::{DMatrix, Point3};

use super::offset::OffsetFace;
use crate::nurbs::{eval_basis, BSplineCurve, BSplineSurface, ControlPoint};
use crate::{Error, Result};

/// Degree of the edge curves and pcurves.
const CURVE_DEGREE: usize = 3;

/// Distinct knots and multiplicities of a clamped B-spline of degree `p` on [a, b]: `spans`
/// uniform spans plus the interior knots `extra` (with the multiplicity each needs), merged.
fn knots(a: f64, b: f64, spans: usize, extra: &[(f64, u32)], p: usize) -> (Vec<f64>, Vec<u32>) {
    let mut k: Vec<(f64, u32)> = (0..=spans).map(|i| (a + (b - a) * i as f64 / spans as f64, 1)).collect();
    let near = 1e-3 * (b - a) / spans as f64;
    for &(t, m) in extra {
        if !(t > a + near && t < b - near) {
            continue;
        }
        match k.iter_mut().find(|x| (x.0 - t).abs() < near) {
            Some(x) => {
                x.0 = t;
                x.1 = x.1.max(m);
            }
            None => k.push((t, m)),
        }
    }
    k.sort_by(|x, y| x.0.total_cmp(&y.0));
    let last = k.len() - 1;
    k[0].1 = p as u32 + 1;
    k[last].1 = p as u32 + 1;
    k.into_iter().unzip()
}

/// Sample parameters: `per` per knot interval and the end.
fn samples(knots: &[f64], per: usize) -> Vec<f64> {
    let mut t: Vec<f64> =
        knots.windows(2).flat_map(|w| (0..per).map(move |i| w[0] + (w[1] - w[0]) * i as f64 / per as f64)).collect();
    t.push(knots[knots.len() - 1]);
    t
}

/// Collocation matrix of the clamped degree-`p` basis at `t`.
fn collocation(knots: &[f64], mults: &[u32], t: &[f64], p: usize) -> DMatrix<f64> {
    let n = mults.iter().map(|&m| m as usize).sum::<usize>() - p - 1;
    let mut b = DMatrix::zeros(t.len(), n);
    for (i, &x) in t.iter().enumerate() {
        let bs = eval_basis(x, p, knots, mults, 0);
        for r in 0..=p {
            b[(i, bs.first + r)] = bs.ders[0][r];
        }
    }
    b
}

/// `(BᵀB)⁻¹ Bᵀ`: the least-squares operator of one direction.
fn lsq_operator(b: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let bt = b.transpose();
    let chol = (&bt * b).cholesky().ok_or_else(|| Error::input("as-built fit", "singular collocation matrix"))?;
    Ok(chol.solve(&bt))
}

/// Interior knots of the design surface (of degree `degree`) in one direction, with the
/// multiplicity a degree-`p` B-spline needs to keep the design's continuity there.
pub(crate) fn design_knots(knots: &[f64], mults: &[u32], degree: usize, p: usize) -> Vec<(f64, u32)> {
    let n = knots.len();
    (1..n.saturating_sub(1))
        .map(|i| (knots[i], (mults[i] as usize + p).saturating_sub(degree).clamp(1, p) as u32))
        .collect()
}

/// How [`fit_surface`] fits a face: over `rect` = [u0, u1, v0, v1], degrees `degree` (u, v),
/// from `spans` uniform spans plus the knots `refined` (where the offset field was refined
/// locally), within `tolerance`, up to `max_spans`.
pub(crate) struct SurfaceFit {
    pub rect: [f64; 4],
    pub spans: [usize; 2],
    pub refined: [Vec<f64>; 2],
    pub degree: [usize; 2],
    pub tolerance: f64,
    pub max_spans: usize,
}

/// The offset surface of `face` as a B-spline as `how` says: start at its spans (and its
/// refined knots, and the design's own) and double the spans until the fit is within the
/// tolerance at the points between the samples, or the most spans are reached. Returns the
/// surface and its largest measured error. Errors name the face as `Face{id + 1}` (`id` its id
/// in the whole design).
pub(crate) fn fit_surface(face: &OffsetFace, id: usize, how: &SurfaceFit) -> Result<(BSplineSurface, f64)> {
    let SurfaceFit { rect, spans, degree, tolerance, max_spans, .. } = *how;
    let s = &face.base.face.surface;
    let [pu, pv] = degree;
    let with_refined = |mut k: Vec<(f64, u32)>, refined: &[f64]| {
        k.extend(refined.iter().map(|&t| (t, 1)));
        k
    };
    let extra_u = with_refined(design_knots(&s.knots_u, &s.mults_u, s.degree_u, pu), &how.refined[0]);
    let extra_v = with_refined(design_knots(&s.knots_v, &s.mults_v, s.degree_v, pv), &how.refined[1]);
    let mut spans = [spans[0].max(1), spans[1].max(1)];
    loop {
        let (ku, mu) = knots(rect[0], rect[1], spans[0], &extra_u, pu);
        let (kv, mv) = knots(rect[2], rect[3], spans[1], &extra_v, pv);
        // At least as many samples per knot interval as the degree: more samples than poles.
        let (tu, tv) = (samples(&ku, pu.max(3)), samples(&kv, pv.max(3)));
        let (ou, ov) = (lsq_operator(&collocation(&ku, &mu, &tu, pu))?, lsq_operator(&collocation(&kv, &mv, &tv, pv))?);
        let mut x = [
            DMatrix::zeros(tu.len(), tv.len()),
            DMatrix::zeros(tu.len(), tv.len()),
            DMatrix::zeros(tu.len(), tv.len()),
        ];
        for (i, &u) in tu.iter().enumerate() {
            for (j, &v) in tv.iter().enumerate() {
                let q = face.offset_point([u, v]).ok_or_else(|| {
                    Error::input(format!("Face{}", id + 1), format!("no normal at (u, v) = ({u}, {v})"))
                })?;
                for c in 0..3 {
                    x[c][(i, j)] = q[c];
                }
            }
        }
        let p: Vec<DMatrix<f64>> = x.iter().map(|xc| &ou * xc * ov.transpose()).collect();
        let (nu, nv) = (p[0].nrows(), p[0].ncols());
        let poles: Vec<Point3<f64>> = (0..nu)
            .flat_map(|i| (0..nv).map(move |j| (i, j)))
            .map(|(i, j)| Point3::new(p[0][(i, j)], p[1][(i, j)], p[2][(i, j)]))
            .collect();
        let surface = BSplineSurface::new(pu, pv, ku, mu, kv, mv, poles, Vec::new())?;
        // Check between the samples.
        let mut err = [0.0f64; 2];
        for w in tu.windows(2) {
            for z in tv.windows(2) {
                let (u, v) = (0.5 * (w[0] + w[1]), 0.5 * (z[0] + z[1]));
                let Some(q) = face.offset_point([u, v]) else { continue };
                let e = (surface.point(u, v) - q).norm();
                // Blame the direction whose span is coarser in the parameter metric.
                let k = if (w[1] - w[0]) * (rect[3] - rect[2]) >= (z[1] - z[0]) * (rect[1] - rect[0]) { 0 } else { 1 };
                err[k] = err[k].max(e);
            }
        }
        let worst = err[0].max(err[1]);
        if worst <= tolerance || (spans[0] >= max_spans && spans[1] >= max_spans) {
            return Ok((surface, worst));
        }
        for k in 0..2 {
            if err[k] > tolerance || err[1 - k] <= tolerance {
                spans[k] = (spans[k] * 2).min(max_spans);
            }
        }
    }
}

/// The cubic through `points` at parameters `t` (increasing), knots by averaging (The NURBS
/// Book eq. 9.8), so it passes through every sample and keeps the edge's parameterisation.
pub(crate) fn interpolate_curve<P: ControlPoint + Copy>(
    t: &[f64],
    points: &[P],
    dim: usize,
) -> Result<BSplineCurve<P>> {
    let m = t.len();
    if m < 2 || points.len() != m {
        return Err(Error::input("as-built edge", format!("{m} samples: need at least 2")));
    }
    let p = CURVE_DEGREE.min(m - 1);
    let mut full = vec![t[0]; p + 1];
    for j in 1..m - p {
        full.push(t[j..j + p].iter().sum::<f64>() / p as f64);
    }
    full.extend(std::iter::repeat_n(t[m - 1], p + 1));
    let (mut knots, mut mults): (Vec<f64>, Vec<u32>) = (Vec::new(), Vec::new());
    for &k in &full {
        if knots.last() == Some(&k) {
            if let Some(x) = mults.last_mut() {
                *x += 1;
            }
        } else {
            knots.push(k);
            mults.push(1);
        }
    }
    let mut a = DMatrix::zeros(m, m);
    for (i, &x) in t.iter().enumerate() {
        let b = eval_basis(x, p, &knots, &mults, 0);
        for r in 0..=p {
            a[(i, b.first + r)] = b.ders[0][r];
        }
    }
    let lu = a.lu();
    let mut coords = vec![[0.0; 3]; m];
    for c in 0..dim {
        let rhs = nalgebra::DVector::from_iterator(m, points.iter().map(|q| q.to_xyz()[c]));
        let x = lu.solve(&rhs).ok_or_else(|| Error::input("as-built edge", "singular interpolation"))?;
        for (pole, v) in coords.iter_mut().zip(x.iter()) {
            pole[c] = *v;
        }
    }
    let poles = coords.into_iter().map(P::point_from_xyz).collect();
    BSplineCurve::new(p, knots, mults, poles, Vec::new())
}
