//! Joint refinement of every station pose on every overlapping pair at once (multi-view ICP).
//!
//! The pose graph ([`super::adjust_poses`]) combines pairwise results through their information
//! matrices, a quadratic model of each pair's misfit around its own optimum. Real scans are not
//! perfectly rigid copies of each other, so those optima disagree slightly and the model is
//! only an approximation. This stage minimises the misfit itself: each iteration takes, for
//! every overlapping pair (i, j), station j's sample paired with station i's local surfaces at
//! the current poses (as [`super::icp_pair`] does), writes the point-to-plane residual in the
//! joined frame as a function of both poses, `d + n·((ω_j − ω_i) × x + t_j − t_i)`, adds the
//! target measurements as pose priors, and solves one least-squares problem for all the free
//! poses (left updates about the joined frame's origin, station `pinned` held). Each pair's
//! points are weighted by Tukey's biweight over its robust scale squared, so every term is in
//! units of its own noise.
use nalgebra::{DMatrix, DVector, Isometry3, Vector6};

use super::icp_pair::{accumulate, pairs_at, weights, IcpCloud, PairIcpParams};
use super::pose_graph::{edge_error, exp, PoseEdge};
use crate::{Error, Progress, Result};

/// Robust scale of the pairs (1.4826 · MAD, floored).
fn scale(pairs: &[Option<super::icp_pair::Pair>], params: &PairIcpParams) -> f64 {
    let mut v: Vec<f64> = pairs.iter().flatten().map(|p| p.d.abs()).collect();
    if v.is_empty() {
        return params.min_scale;
    }
    let m = v.len() / 2;
    let mad = *v.select_nth_unstable_by(m, f64::total_cmp).1;
    (1.4826 * mad).max(params.min_scale)
}

/// Refines `poses` jointly over `pairs` (i, j: j's sample on i's surfaces) and the `priors`;
/// returns the iterations done.
///
/// # Errors
/// [`Error::InvalidInput`] when the normal equations are singular (a station constrained by
/// nothing); [`Error::Cancelled`].
pub(crate) fn refine_jointly(
    clouds: &[IcpCloud],
    poses: &mut [Isometry3<f64>],
    pairs: &[(usize, usize)],
    priors: &[PoseEdge],
    pinned: usize,
    icp: &PairIcpParams,
    max_iterations: usize,
    progress: &Progress,
) -> Result<usize> {
    let n = poses.len();
    let col: Vec<Option<usize>> =
        (0..n).scan(0, |c, k| Some(if k == pinned { None } else { *c += 1; Some(6 * (*c - 1)) })).collect();
    let dim = 6 * (n - 1);
    if dim == 0 || max_iterations == 0 {
        return Ok(0);
    }
    let h = 1e-6;
    for it in 0..max_iterations {
        progress.check()?;
        let mut a = DMatrix::<f64>::zeros(dim, dim);
        let mut b = DVector::<f64>::zeros(dim);
        for &(i, j) in pairs {
            let z = poses[i].inverse() * poses[j];
            let prs = pairs_at(&clouds[j], &clouds[j].sample, &clouds[i], &z, icp);
            let w = weights(&prs, icp);
            let s2 = scale(&prs, icp).powi(2);
            let (mut aa, mut g) = ([[0.0; 6]; 6], [0.0; 6]);
            for (p, &w) in prs.iter().zip(&w) {
                let Some(p) = p else { continue };
                if w == 0.0 {
                    continue;
                }
                let x = poses[i] * p.q;
                let nw = poses[i].rotation * p.n;
                let r = x.coords.cross(&nw);
                accumulate(&mut aa, &mut g, &[r.x, r.y, r.z, nw.x, nw.y, nw.z], w / s2, p.d);
            }
            // The residual moves with +J under station j's update and −J under station i's.
            for (ni, si) in [(i, -1.0), (j, 1.0)] {
                let Some(ci) = col[ni] else { continue };
                for r in 0..6 {
                    b[ci + r] += si * g[r];
                }
                for (nk, sk) in [(i, -1.0), (j, 1.0)] {
                    let Some(ck) = col[nk] else { continue };
                    for r in 0..6 {
                        for k in 0..6 {
                            let v = if r <= k { aa[r][k] } else { aa[k][r] };
                            a[(ci + r, ck + k)] += si * sk * v;
                        }
                    }
                }
            }
        }
        for e in priors {
            let r0 = edge_error(e, &poses[e.from], &poses[e.to]);
            let mut jac: Vec<(usize, Vector6<f64>)> = Vec::with_capacity(12);
            for (node, is_from) in [(e.from, true), (e.to, false)] {
                let Some(c) = col[node] else { continue };
                for q in 0..6 {
                    let mut d = Vector6::zeros();
                    d[q] = h;
                    let (plus, minus) = (exp(&d) * poses[node], exp(&-d) * poses[node]);
                    let (ep, em) = if is_from {
                        (edge_error(e, &plus, &poses[e.to]), edge_error(e, &minus, &poses[e.to]))
                    } else {
                        (edge_error(e, &poses[e.from], &plus), edge_error(e, &poses[e.from], &minus))
                    };
                    jac.push((c + q, (ep - em) / (2.0 * h)));
                }
            }
            for &(ci, ji) in &jac {
                let oj = e.information * ji;
                b[ci] += oj.dot(&r0);
                for &(cj, jj) in &jac {
                    a[(ci, cj)] += oj.dot(&jj);
                }
            }
        }
        let chol = a
            .cholesky()
            .ok_or_else(|| Error::input("joint refinement", "singular normal equations: a station is constrained by nothing"))?;
        let x = chol.solve(&-b);
        let (mut da, mut dt) = (0.0f64, 0.0f64);
        for k in 0..n {
            let Some(c) = col[k] else { continue };
            let d = Vector6::from_iterator((0..6).map(|q| x[c + q]));
            poses[k] = exp(&d) * poses[k];
            da = da.max(d.fixed_rows::<3>(0).norm().to_degrees());
            // The largest displacement the step makes within the clouds' reach.
            dt = dt.max(d.fixed_rows::<3>(3).norm());
        }
        if da < icp.angle_tolerance_deg && dt < icp.translation_tolerance {
            return Ok(it + 1);
        }
    }
    Ok(max_iterations)
}
