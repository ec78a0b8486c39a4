//! Global adjustment of station poses: pose-graph least squares on SE(3) (Gauss–Newton), one
//! station pinned, so that the loops of pairwise measurements close.
//!
//! Unknowns: the poses `T_k` (station frame → joined frame). An edge `(i, j)` measures the
//! relative pose `Z_ij ≈ T_i⁻¹ T_j` (station j's frame → station i's frame, e.g. from pairwise
//! ICP of j onto i or from shared targets) with a 6×6 information matrix `Ω` in station i's frame
//! (rotation in rad about i's origin, translation in mm). The error of an edge is the small
//! motion `E = T_i⁻¹ T_j Z_ij⁻¹` written as `e = (rotation vector, translation)`, and the
//! adjustment minimises `Σ eᵀ Ω e`. Poses are updated on the left, `T_k ← exp(δ_k) T_k`, so
//! they stay rigid; the Jacobians are central differences (a handful of stations: exact enough
//! and free of derivation slips).
use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// One relative-pose measurement between two stations.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseEdge {
    /// Station i.
    pub from: usize,
    /// Station j.
    pub to: usize,
    /// `Z_ij`: station j's frame → station i's frame.
    pub measured: Isometry3<f64>,
    /// Information matrix in station i's frame (rotation rad about its origin, translation mm).
    pub information: Matrix6<f64>,
}

/// Parameters of [`adjust_poses`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseGraphParams {
    /// Gauss–Newton iterations at most. Default 50.
    pub max_iterations: usize,
    /// Stop when the largest rotation step is below this (degrees) ... Default 1e-9.
    pub angle_tolerance_deg: f64,
    /// ... and the largest translation step below this (mm). Default 1e-8.
    pub translation_tolerance: f64,
}

impl Default for PoseGraphParams {
    fn default() -> Self {
        PoseGraphParams { max_iterations: 50, angle_tolerance_deg: 1e-9, translation_tolerance: 1e-8 }
    }
}

impl PoseGraphParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(Error::param("graph.max_iterations", 0, ">= 1"));
        }
        for (name, v) in [
            ("graph.angle_tolerance_deg", self.angle_tolerance_deg),
            ("graph.translation_tolerance", self.translation_tolerance),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(name, v, "a finite number > 0"));
            }
        }
        Ok(())
    }
}

/// Result of [`adjust_poses`].
#[derive(Clone, Debug, PartialEq)]
pub struct PoseGraphResult {
    /// Adjusted poses, station frame → joined frame.
    pub poses: Vec<Isometry3<f64>>,
    /// Gauss–Newton iterations done.
    pub iterations: usize,
    /// True when the steps fell below the tolerances.
    pub converged: bool,
    /// `eᵀ Ω e` of each edge at the adjusted poses.
    pub chi2: Vec<f64>,
}

/// `exp(δ)`: rotation vector δ[0..3] (rad), translation δ[3..6] (mm); `p ↦ R p + t`.
pub(crate) fn exp(d: &Vector6<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(d[3], d[4], d[5]),
        UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])),
    )
}

/// The error of an edge at the poses `ti`, `tj`.
pub(crate) fn edge_error(e: &PoseEdge, ti: &Isometry3<f64>, tj: &Isometry3<f64>) -> Vector6<f64> {
    let m = ti.inverse() * tj * e.measured.inverse();
    let r = m.rotation.scaled_axis();
    let t = m.translation.vector;
    Vector6::new(r.x, r.y, r.z, t.x, t.y, t.z)
}

/// Adjusts `initial` (one pose per station) to the `edges`, station `pinned` held fixed.
///
/// # Errors
/// [`Error::InvalidParam`]; [`Error::InvalidInput`] when an edge names a station that does not
/// exist or links a station to itself, an information matrix is not finite, or the edges leave
/// a station unconstrained (the graph is not connected).
pub fn adjust_poses(
    initial: &[Isometry3<f64>],
    edges: &[PoseEdge],
    pinned: usize,
    params: &PoseGraphParams,
) -> Result<PoseGraphResult> {
    params.validate()?;
    let n = initial.len();
    if pinned >= n {
        return Err(Error::param("pinned", pinned, format!("a station below {n}")));
    }
    for (k, e) in edges.iter().enumerate() {
        if e.from >= n || e.to >= n || e.from == e.to {
            return Err(Error::input("pose graph", format!("edge {k} links stations {} and {} of {n}", e.from, e.to)));
        }
        if !e.information.iter().all(|v| v.is_finite()) {
            return Err(Error::input("pose graph", format!("edge {k} has a non-finite information matrix")));
        }
    }
    // Column of each free station (the pinned one has none).
    let col: Vec<Option<usize>> =
        (0..n).scan(0, |c, k| Some(if k == pinned { None } else { *c += 1; Some(6 * (*c - 1)) })).collect();
    let dim = 6 * (n - 1);
    let mut poses = initial.to_vec();
    let (mut iterations, mut converged) = (0, dim == 0);
    let h = 1e-6;
    while !converged && iterations < params.max_iterations {
        let mut a = DMatrix::<f64>::zeros(dim, dim);
        let mut b = DVector::<f64>::zeros(dim);
        for e in edges {
            let r0 = edge_error(e, &poses[e.from], &poses[e.to]);
            // Jacobian columns of the two end stations (central differences).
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
        let Some(chol) = a.clone().cholesky() else {
            return Err(Error::input("pose graph", "the edges do not constrain every station (the graph is not connected)"));
        };
        // A singular direction shows as a pivot far below the largest diagonal.
        let diag_max = (0..dim).map(|i| a[(i, i)]).fold(0.0, f64::max);
        if (0..dim).any(|i| chol.l_dirty()[(i, i)].powi(2) < 1e-14 * diag_max) {
            return Err(Error::input("pose graph", "the edges do not constrain every station (the graph is not connected)"));
        }
        let x = chol.solve(&-b);
        let (mut da, mut dt) = (0.0f64, 0.0f64);
        for k in 0..n {
            let Some(c) = col[k] else { continue };
            let d = Vector6::from_iterator((0..6).map(|q| x[c + q]));
            poses[k] = exp(&d) * poses[k];
            da = da.max(Vector3::new(d[0], d[1], d[2]).norm().to_degrees());
            dt = dt.max(Vector3::new(d[3], d[4], d[5]).norm());
        }
        iterations += 1;
        converged = da < params.angle_tolerance_deg && dt < params.translation_tolerance;
    }
    let chi2 = edges
        .iter()
        .map(|e| {
            let r = edge_error(e, &poses[e.from], &poses[e.to]);
            r.dot(&(e.information * r))
        })
        .collect();
    Ok(PoseGraphResult { poses, iterations, converged, chi2 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(ax: f64, ay: f64, az: f64, t: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(Vector3::from(t)), UnitQuaternion::from_euler_angles(ax, ay, az))
    }

    #[test]
    fn a_loop_closes_and_noise_is_shared() {
        let truth = [pose(0.0, 0.0, 0.0, [0.0; 3]), pose(0.1, -0.2, 1.2, [100.0, 20.0, 3.0]), pose(-0.1, 0.05, 2.5, [40.0, 120.0, -8.0])];
        // Rotations weigh far more than translations, so that the loop shares the translation.
        let info = Matrix6::from_diagonal(&Vector6::new(1e8, 1e8, 1e8, 1.0, 1.0, 1.0));
        // Exact edges, a start 2° and 5 mm off: the truth comes back.
        let edge = |i: usize, j: usize, off: Isometry3<f64>| PoseEdge {
            from: i,
            to: j,
            measured: off * truth[i].inverse() * truth[j],
            information: info,
        };
        let id = Isometry3::identity();
        let edges = vec![edge(0, 1, id), edge(1, 2, id), edge(0, 2, id)];
        let start: Vec<_> = truth.iter().map(|t| pose(0.03, 0.0, 0.0, [5.0, 0.0, 0.0]) * t).collect();
        let mut start = start;
        start[0] = truth[0];
        let r = adjust_poses(&start, &edges, 0, &PoseGraphParams::default()).unwrap();
        assert!(r.converged);
        for (p, t) in r.poses.iter().zip(&truth) {
            assert!((p.inverse() * t).translation.vector.norm() < 1e-9 && (p.inverse() * t).rotation.angle() < 1e-12);
        }
        // One edge 0.3 mm off: with equal weights the loop shares it, a third per edge.
        let edges = vec![edge(0, 1, Isometry3::translation(0.3, 0.0, 0.0)), edge(1, 2, id), edge(0, 2, id)];
        let r = adjust_poses(&truth, &edges, 0, &PoseGraphParams::default()).unwrap();
        let e = edge_error(&edges[0], &r.poses[0], &r.poses[1]);
        assert!((e[3] + 0.1).abs() < 1e-5, "{e}");
        let chi2: f64 = r.chi2.iter().sum();
        assert!((chi2 - 3.0 * 0.01).abs() < 1e-6, "{:?}", r.chi2);
        // Station 2 linked to nothing: an error, not a guess.
        let e = adjust_poses(&truth, &edges[..1], 0, &PoseGraphParams::default()).unwrap_err();
        assert!(e.to_string().contains("not connected"), "{e}");
        assert!(adjust_poses(&truth, &edges, 5, &PoseGraphParams::default()).is_err());
    }
}
