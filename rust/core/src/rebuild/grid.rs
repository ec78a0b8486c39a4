//! Grid-point offset (seed 001 §3.3.3): a regular grid in the design face's parameter space, each
//! grid point moved onto the scan along the design normal.
//!
//! A grid point's offset comes from a robust weighted plane fit of the exact signed distances of
//! the face's points nearby (Gaussian weights in distance, Tukey reweighting against stray
//! points), in the tangent plane of the design at the grid point. It is the plane's value at the
//! weighted centroid of those points, where the fit is surest: near the rim of the data, where
//! the points lie to one side, the value stays on the data instead of extrapolating to the grid
//! point, so that the data up to the rim count without the fit running past it.
use nalgebra::{Matrix2, Matrix3, Point3, Vector2, Vector3};
use rayon::prelude::*;

use super::offset::BaseSurface;
use crate::local::SpatialIndex;

/// A scan point of one face: its exact foot on the design and signed distance (mm, + outside).
#[derive(Clone, Copy, Debug)]
pub(crate) struct FacePoint {
    pub foot: Point3<f64>,
    pub distance: f64,
}

/// One grid point with data.
#[derive(Clone, Copy, Debug)]
pub(crate) struct GridValue {
    /// Where the offset holds: the parameters of the weighted centroid of the grid point's
    /// neighbourhood (the grid point itself inside the data).
    pub uv: [f64; 2],
    /// Offset along the outward design normal (mm).
    pub offset: f64,
    /// Relative weight (0–1]: the share of a full neighbourhood the fit had.
    pub weight: f64,
}

/// Offsets on the grid `us` × `vs` from `points` (indexed by `index` over their feet). A grid
/// point's neighbourhood is every point within `radius`, or its `min_points` nearest when fewer
/// lie that close and they are within `reach`; a grid point farther from the data, or past its
/// rim (the neighbours' centroid farther off to one side than the neighbourhood's radius), gets
/// none.
#[allow(clippy::too_many_arguments)]
pub(crate) fn grid_offsets(
    base: &BaseSurface,
    us: &[f64],
    vs: &[f64],
    points: &[FacePoint],
    index: &SpatialIndex,
    radius: f64,
    reach: f64,
    min_points: usize,
) -> Vec<GridValue> {
    let full = (min_points * 2) as f64;
    us.par_iter().flat_map_iter(|&u| {
        // Along a grid line, the previous grid point's `min_points` nearest lie within its
        // farthest distance plus the step of this one: a tighter bound for the search.
        let mut prev: Option<(Point3<f64>, f64)> = None;
        vs.iter().filter_map(move |&v| {
            let Some(l) = base.local([u, v]) else {
                prev = None;
                return None;
            };
            let bound = prev.map_or(reach, |(p, far)| reach.min(far + (l.point - p).norm()) * (1.0 + 1e-9));
            let nearest = index.nearest_n_within(&l.point, min_points, bound);
            let far2 = nearest.last().filter(|_| nearest.len() == min_points).map(|&(_, d2)| d2);
            prev = far2.map(|d2| (l.point, d2.sqrt()));
            let far2 = far2?;
            let scale = radius.max(far2.sqrt());
            let near = if far2 <= radius * radius { index.within(&l.point, radius) } else { nearest };
            // Not past the rim of the data: the neighbours' centroid within the neighbourhood's
            // radius.
            let centroid =
                near.iter().fold(nalgebra::Vector3::zeros(), |a, &(i, _)| a + points[i as usize].foot.coords)
                    / near.len() as f64;
            if (centroid - l.point.coords).norm() > scale.min(radius.max(0.5 * reach)) {
                return None;
            }
            let e1 = l.du.normalize();
            let e2 = l.normal.cross(&e1);
            let samples: Vec<(f64, f64, f64, f64)> = near
                .iter()
                .map(|&(i, d2)| {
                    let p = &points[i as usize];
                    let r = p.foot - l.point;
                    (r.dot(&e1), r.dot(&e2), p.distance, (-2.0 * d2 / (scale * scale)).exp())
                })
                .collect();
            let (plane, _se) = robust_plane(&samples)?;
            let total: f64 = samples.iter().map(|s| s.3).sum();
            let weight = (total / full).min(1.0);
            // The plane at the weighted centroid, and its parameters from the tangent-plane
            // coordinates through the surface's first derivatives.
            let (cx, cy) = samples.iter().fold((0.0, 0.0), |a, s| (a.0 + s.0 * s.3, a.1 + s.1 * s.3));
            let (cx, cy) = (cx / total, cy / total);
            let jacobian = Matrix2::new(l.du.dot(&e1), l.dv.dot(&e1), l.du.dot(&e2), l.dv.dot(&e2));
            let duv = jacobian.try_inverse()? * Vector2::new(cx, cy);
            let offset = plane.x + plane.y * cx + plane.z * cy;
            Some(GridValue { uv: [u + duv.x, v + duv.y], offset, weight })
        })
    })
    .collect()
}

/// The weighted least-squares plane h = a + b x + c y through samples `(x, y, h, w)`, with three
/// Tukey reweightings, as (a, b, c), and the standard error of a; the weighted median (a flat
/// plane) when the samples are too close to collinear for a plane.
fn robust_plane(s: &[(f64, f64, f64, f64)]) -> Option<(Vector3<f64>, f64)> {
    let mut robust = vec![1.0; s.len()];
    let median = weighted_median(s)?;
    let mut se = 0.0;
    let mut coef = Vector3::new(median, 0.0, 0.0);
    for iter in 0..4 {
        let mut m = Matrix3::zeros();
        let mut r = Vector3::zeros();
        for (k, &(x, y, h, w)) in s.iter().enumerate() {
            let ww = w * robust[k];
            let phi = Vector3::new(1.0, x, y);
            m += phi * phi.transpose() * ww;
            r += phi * (h * ww);
        }
        let Some(mi) = m.try_inverse().filter(|_| m.determinant().abs() > 1e-12 * m[(0, 0)].powi(3)) else {
            return median.is_finite().then_some((Vector3::new(median, 0.0, 0.0), 0.0));
        };
        coef = mi * r;
        let res: Vec<f64> = s.iter().map(|&(x, y, h, _)| h - (coef.x + coef.y * x + coef.z * y)).collect();
        if iter == 3 {
            // Sandwich variance of the intercept with the weighted residual scale.
            let (mut sw, mut swr) = (0.0, 0.0);
            let mut meat = Matrix3::zeros();
            for (k, &(x, y, _, w)) in s.iter().enumerate() {
                let ww = w * robust[k];
                sw += ww;
                swr += ww * res[k] * res[k];
                let phi = Vector3::new(1.0, x, y);
                meat += phi * phi.transpose() * (ww * ww);
            }
            let s2 = swr / sw.max(1e-300);
            se = (s2 * (mi * meat * mi)[(0, 0)]).max(0.0).sqrt();
            break;
        }
        // Tukey biweight on the residuals, scale from their median absolute value.
        let mut abs: Vec<f64> = res.iter().map(|r| r.abs()).collect();
        let half = abs.len() / 2;
        let scale = (*abs.select_nth_unstable_by(half, f64::total_cmp).1 * 1.4826).max(1e-9);
        let c = 4.685 * scale;
        for (k, r) in res.iter().enumerate() {
            let z = r / c;
            robust[k] = if z.abs() < 1.0 { (1.0 - z * z).powi(2) } else { 0.0 };
        }
    }
    coef.x.is_finite().then_some((coef, se))
}

fn weighted_median(s: &[(f64, f64, f64, f64)]) -> Option<f64> {
    let mut v: Vec<(f64, f64)> = s.iter().map(|&(_, _, h, w)| (h, w)).collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = 0.5 * v.iter().map(|x| x.1).sum::<f64>();
    let mut acc = 0.0;
    for (h, w) in v {
        acc += w;
        if acc >= half {
            return Some(h);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_value_ignores_a_stray_point() {
        let mut s: Vec<(f64, f64, f64, f64)> = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                let (x, y) = (i as f64 - 3.0, j as f64 - 3.0);
                s.push((x, y, 0.2 + 0.01 * x - 0.02 * y, 1.0));
            }
        }
        s.push((0.5, 0.5, 3.0, 1.0));
        assert!((robust_plane(&s).unwrap().0.x - 0.2).abs() < 1e-9);
    }
}
