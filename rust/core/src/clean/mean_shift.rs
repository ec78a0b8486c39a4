//! Mean-shift denoising with a normal-weighted Gaussian kernel (seed 000 eq. 1–2).
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::local::par::map_points;
use crate::local::Neighbourhoods;
use crate::{Error, Progress, Result};

/// Which part of the mean-shift vector moves a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShiftMode {
    /// Only the component along the point's normal: noise across the surface is removed, the
    /// spacing along it is kept (default).
    #[default]
    Normal,
    /// The whole vector, as seed 000 eq. 2 writes it: seeks density modes, so points clump.
    Literal,
}

/// Parameters of [`mean_shift`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MeanShiftParams {
    /// Neighbours q_ij in the kernel sum (the point itself is added). Default 20.
    pub k: usize,
    /// Bandwidth of the Gaussian on the normal difference ‖n_i − n_ij‖ (unitless; the
    /// neighbour's normal is taken with the sign closest to n_i). Default 0.3 (≈ 17°).
    pub normal_bandwidth: f64,
    /// Bandwidth (mm) of the Gaussian on the distance from the current position to each
    /// neighbour; `None` (default): per point, the RMS distance to its k neighbours.
    pub spatial_bandwidth: Option<f64>,
    /// What moves the point. Default [`ShiftMode::Normal`].
    pub mode: ShiftMode,
    /// Stop when |M_S| < epsilon, mm. Default 1e-4.
    pub epsilon: f64,
    /// Iteration cap per point. Default 20.
    pub max_iterations: usize,
}

impl Default for MeanShiftParams {
    fn default() -> Self {
        MeanShiftParams {
            k: 20,
            normal_bandwidth: 0.3,
            spatial_bandwidth: None,
            mode: ShiftMode::Normal,
            epsilon: 1e-4,
            max_iterations: 20,
        }
    }
}

impl MeanShiftParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming `k`, `normal_bandwidth`, `spatial_bandwidth`, `epsilon`
    /// or `max_iterations`.
    pub fn validate(&self) -> Result<()> {
        if self.k == 0 {
            return Err(Error::param("k", self.k, ">= 1"));
        }
        if !(self.normal_bandwidth.is_finite() && self.normal_bandwidth > 0.0) {
            return Err(Error::param("normal_bandwidth", self.normal_bandwidth, "a finite number > 0"));
        }
        if let Some(h) = self.spatial_bandwidth {
            if !(h.is_finite() && h > 0.0) {
                return Err(Error::param("spatial_bandwidth", h, "a finite length > 0 mm"));
            }
        }
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return Err(Error::param("epsilon", self.epsilon, "a finite length > 0 mm"));
        }
        if self.max_iterations == 0 {
            return Err(Error::param("max_iterations", self.max_iterations, ">= 1"));
        }
        Ok(())
    }
}

/// Result of [`mean_shift`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeanShift {
    /// The moved points, in input order (attributes of the input cloud still apply).
    pub points: Vec<Point3<f64>>,
    /// Largest iteration count of any point.
    pub iterations: usize,
    /// Points that hit `max_iterations` before |M_S| < epsilon.
    pub unconverged: usize,
    /// Largest displacement of any point, mm.
    pub max_shift: f64,
}

/// Mean-shift denoising (seed 000 eq. 1–2): for each point, starting at M = p_i,
/// `M_S = Σ g_j (q_j − M) / Σ g_j` and `M ← M + M_S` until |M_S| < ε.
///
/// The kernel `g_j = exp(−‖n_i − n_j‖²/2h_n²) · exp(−‖q_j − M‖²/2h_s²)` weights the neighbours
/// by normal agreement (the paper's normal-weighted Gaussian) and, so that the iteration has a
/// fixed point other than the plain weighted mean, by distance to the current position.
/// Neighbours keep their input positions (Jacobi form): each output depends on the input only,
/// so the result is parallel and identical on any thread count. Points whose normal is not
/// finite stay where they are.
///
/// NOTE: on curved surfaces the neighbourhood mean lies inside the curvature by about r²/4R
/// (r the neighbourhood radius, R the curvature radius): mean shift trades noise for this bias.
///
/// # Errors
/// [`Error::InvalidParam`] from [`MeanShiftParams::validate`] or when `nb` holds fewer than `k`
/// neighbours; [`Error::InvalidInput`] when `normals` or `nb` do not match `points`;
/// [`Error::Cancelled`].
pub fn mean_shift(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    nb: &Neighbourhoods,
    params: &MeanShiftParams,
    progress: &Progress,
) -> Result<MeanShift> {
    params.validate()?;
    let n = points.len();
    if normals.len() != n {
        return Err(Error::input("normals", format!("{} normals for {n} points", normals.len())));
    }
    nb.require(n, params.k)?;
    let k = params.k.min(nb.k());
    progress.start(n as u64);
    let inv_hn = 1.0 / (2.0 * params.normal_bandwidth * params.normal_bandwidth);
    let res = map_points(n, progress, |i| {
        let ni = normals[i];
        let nbrs = nb.knn_first(i, k);
        if nbrs.is_empty() || !ni.iter().all(|c| c.is_finite()) {
            return (points[i], 0usize, false);
        }
        let hs = params.spatial_bandwidth.unwrap_or_else(|| {
            let s: f64 = nbrs.iter().map(|&j| (points[j as usize] - points[i]).norm_squared()).sum();
            (s / nbrs.len() as f64).sqrt()
        });
        let inv_hs = if hs > 0.0 { 1.0 / (2.0 * hs * hs) } else { 0.0 };
        let wn = |j: usize| {
            let nj = normals[j];
            let d = if ni.dot(&nj) < 0.0 { ni + nj } else { ni - nj };
            let e = d.norm_squared();
            if e.is_finite() {
                (-e * inv_hn).exp()
            } else {
                0.0
            }
        };
        let ws: Vec<f64> = std::iter::once(1.0).chain(nbrs.iter().map(|&j| wn(j as usize))).collect();
        let q = |t: usize| if t == 0 { points[i] } else { points[nbrs[t - 1] as usize] };
        let mut m = points[i];
        for it in 1..=params.max_iterations {
            let (mut num, mut den) = (Vector3::zeros(), 0.0);
            for (t, &w) in ws.iter().enumerate() {
                let d = q(t) - m;
                let g = w * (-d.norm_squared() * inv_hs).exp();
                num += g * d;
                den += g;
            }
            if !(den > 0.0) {
                return (m, it, true);
            }
            let mut ms = num / den;
            if params.mode == ShiftMode::Normal {
                ms = ni * ms.dot(&ni);
            }
            m += ms;
            if ms.norm() < params.epsilon {
                return (m, it, true);
            }
        }
        (m, params.max_iterations, false)
    })?;
    let mut out = MeanShift { points: Vec::with_capacity(n), iterations: 0, unconverged: 0, max_shift: 0.0 };
    for (i, (p, it, ok)) in res.into_iter().enumerate() {
        out.iterations = out.iterations.max(it);
        out.unconverged += usize::from(!ok);
        out.max_shift = out.max_shift.max((p - points[i]).norm());
        out.points.push(p);
    }
    Ok(out)
}
