//! Mean-shift denoising with a normal-weighted Gaussian kernel (seed 000 eq. 1–2).
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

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

/// A point is at a sharp feature ([`MeanShiftParams::feature_shift_factor`]) when the mean
/// normal weight of its neighbours is below this fraction of the scan's median. At 1/2 (of
/// an absolute weight), points one or two spacings from a fold, whose normals are only partly
/// blended, still moved 1.6 σ at the 95th percentile.
pub const FEATURE_WEIGHT: f64 = 0.7;

/// ... and when its neighbours' RMS offset along its normal is above this multiple of the
/// scan's median (the noise scale): across a fold the neighbours leave the plane by far more
/// than the noise, while on a small curved face at high noise (σ = spacing, the 4 mm exit ring
/// of seed 001's Table 1 nozzle) the normals disagree as much as at a fold but the offsets are
/// the noise's. At 2 the ring still had points taken for a fold and its rebuilt face went
/// 1.1-1.7 spacings off (0.34-0.86 without the cap); at 2.5 and 3 it is as without.
pub const FEATURE_RESIDUAL: f64 = 2.5;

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
    /// neighbour; `None` (default): per point, the median distance to its k neighbours (not
    /// the RMS: at a table edge a few neighbours on the floor 30 mm below would widen the
    /// kernel until they pull the point off its own surface).
    pub spatial_bandwidth: Option<f64>,
    /// What moves the point. Default [`ShiftMode::Normal`].
    pub mode: ShiftMode,
    /// Stop when |M_S| < epsilon, mm. Default 1e-4.
    pub epsilon: f64,
    /// Iteration cap per point. Default 20.
    pub max_iterations: usize,
    /// Largest displacement of a point, as a multiple of the cloud's noise scale (the median
    /// over the points of the RMS offset of their neighbours along their normal). Denoising
    /// moves points by about the noise; a point that would go further (a stray point the
    /// filters kept, one side of a thin wall seeing the other) is reshaped, not denoised, so
    /// it stops there. Normal mode only (the literal form moves points along the surface by
    /// design). `None`: no cap. Default 3.
    pub max_shift_factor: Option<f64>,
    /// Largest displacement of a point at a sharp feature, as a multiple of the cloud's noise
    /// σ (estimated as the noise scale / √2). A point is at a feature when its neighbours'
    /// normals disagree with its own ([`FEATURE_WEIGHT`]) and they leave its tangent plane by
    /// much more than the noise ([`FEATURE_RESIDUAL`]): its PCA normal there blends the faces'
    /// normals, and the shift along it would round the edge off (within 2 spacings of a 90°
    /// fold at σ 0.1 spacing: 2.7 σ at the 95th percentile without this cap, 0.87 σ with 1).
    /// Normal mode only. `None`: no such cap. Default 1.
    pub feature_shift_factor: Option<f64>,
    /// The normals are oriented (each towards its scanner, as [`Orientation::Viewpoints`]
    /// gives them): a neighbour facing more than 90° away is the other side of a thin wall,
    /// seen from another station, and gets no weight. `false` (default): normals are
    /// directions, each neighbour's taken with the sign closest to n_i, and the two sides of a
    /// wall thinner than about 4σ pull each other together (nozzle with a 4 mm wall, σ 1 mm,
    /// k 40: 0.58 σ left along the normal; oriented 0.33 σ).
    ///
    /// [`Orientation::Viewpoints`]: crate::local::Orientation::Viewpoints
    pub oriented: bool,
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
            max_shift_factor: Some(3.0),
            feature_shift_factor: Some(1.0),
            oriented: false,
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
        if let Some(f) = self.max_shift_factor {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::param("max_shift_factor", f, "a finite number > 0"));
            }
        }
        if let Some(f) = self.feature_shift_factor {
            if !(f.is_finite() && f > 0.0) {
                return Err(Error::param("feature_shift_factor", f, "a finite number > 0"));
            }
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
    /// Points stopped by a displacement cap ([`MeanShiftParams::max_shift_factor`], or
    /// [`MeanShiftParams::feature_shift_factor`] at a feature).
    pub capped: usize,
    /// The cap applied (mm); infinite when none.
    pub shift_cap: f64,
    /// Points at sharp features ([`MeanShiftParams::feature_shift_factor`]).
    pub feature_points: usize,
    /// The cap applied to them (mm); infinite when none.
    pub feature_cap: f64,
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
    let inv_hn = 1.0 / (2.0 * params.normal_bandwidth * params.normal_bandwidth);
    let normal_mode = params.mode == ShiftMode::Normal;
    let offsets = if normal_mode && (params.max_shift_factor.is_some() || params.feature_shift_factor.is_some()) {
        normal_offsets(points, normals, nb, k, progress)?
    } else {
        Vec::new()
    };
    // The cloud's noise scale (mm): on a smooth surface sampled with spacing h and noise σ, about
    // √2·σ plus a curvature term of order h²/R.
    let scale = finite_median(&offsets);
    let cap_of = |f: Option<f64>| match f {
        Some(f) if normal_mode => f * scale,
        _ => f64::INFINITY,
    };
    let shift_cap = cap_of(params.max_shift_factor);
    let feature_cap = cap_of(params.feature_shift_factor) / std::f64::consts::SQRT_2;
    // The normal-difference factor of the kernel.
    let weight = |ni: &Vector3<f64>, j: usize| {
        let nj = normals[j];
        let facing = ni.dot(&nj);
        if params.oriented && !(facing > 0.0) {
            return 0.0;
        }
        let d = if facing < 0.0 { ni + nj } else { ni - nj };
        let e = d.norm_squared();
        if e.is_finite() {
            (-e * inv_hn).exp()
        } else {
            0.0
        }
    };
    // A feature is a point whose neighbours' normals agree with its own much less than is
    // typical of this scan (with noisy normals the weights are low everywhere, not only at
    // edges) and whose neighbours leave its plane by much more than the noise.
    // Each point's mean neighbour weight, and the level below which it is a feature.
    let agreement = if feature_cap.is_finite() {
        progress.start(n as u64);
        let a = nb.map_knn(k, progress, |i, nbrs| {
            let ni = normals[i];
            if nbrs.is_empty() || !ni.iter().all(|c| c.is_finite()) {
                return f64::NAN;
            }
            nbrs.iter().map(|&j| weight(&ni, j as usize)).sum::<f64>() / nbrs.len() as f64
        })?;
        let below = FEATURE_WEIGHT * finite_median(&a);
        Some((a, below))
    } else {
        None
    };
    let is_feature = |i: usize| {
        agreement.as_ref().is_some_and(|(a, below)| a[i] < *below && offsets[i] > FEATURE_RESIDUAL * scale)
    };
    let cap_for = |feature: bool| if feature { shift_cap.min(feature_cap) } else { shift_cap };
    progress.start(n as u64);
    let res = nb.map_knn(k, progress, |i, nbrs| {
        let ni = normals[i];
        if nbrs.is_empty() || !ni.iter().all(|c| c.is_finite()) {
            return (points[i], 0usize, false, false);
        }
        let hs = params.spatial_bandwidth.unwrap_or_else(|| {
            let mut d: Vec<f64> = nbrs.iter().map(|&j| (points[j as usize] - points[i]).norm()).collect();
            let mid = d.len() / 2;
            *d.select_nth_unstable_by(mid, f64::total_cmp).1
        });
        let inv_hs = if hs > 0.0 { 1.0 / (2.0 * hs * hs) } else { 0.0 };
        let ws: Vec<f64> = std::iter::once(1.0).chain(nbrs.iter().map(|&j| weight(&ni, j as usize))).collect();
        let feature = is_feature(i);
        let cap = cap_for(feature);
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
                return (m, it, true, feature);
            }
            let mut ms = num / den;
            if params.mode == ShiftMode::Normal {
                ms = ni * ms.dot(&ni);
            }
            m += ms;
            let moved = m - points[i];
            if moved.norm() > cap {
                return (points[i] + moved * (cap / moved.norm()), it, true, feature);
            }
            if ms.norm() < params.epsilon {
                return (m, it, true, feature);
            }
        }
        (m, params.max_iterations, false, feature)
    })?;
    let mut out = MeanShift {
        points: Vec::with_capacity(n),
        iterations: 0,
        unconverged: 0,
        capped: 0,
        shift_cap,
        feature_points: 0,
        feature_cap,
        max_shift: 0.0,
    };
    for (i, (p, it, ok, feature)) in res.into_iter().enumerate() {
        let shift = (p - points[i]).norm();
        out.iterations = out.iterations.max(it);
        out.unconverged += usize::from(!ok);
        out.feature_points += usize::from(feature);
        let cap = cap_for(feature);
        // Relative slack: a capped point sits exactly at the cap up to rounding.
        out.capped += usize::from(shift >= cap * (1.0 - 1e-12));
        out.max_shift = out.max_shift.max(shift);
        out.points.push(p);
    }
    Ok(out)
}

/// Each point's RMS offset (mm) of its k neighbours along the point's normal; NaN where the
/// normal is not finite.
fn normal_offsets(points: &[Point3<f64>], normals: &[Vector3<f64>], nb: &Neighbourhoods, k: usize, progress: &Progress) -> Result<Vec<f64>> {
    progress.start(points.len() as u64);
    nb.map_knn(k, progress, |i, nbrs| {
        let ni = normals[i];
        if nbrs.is_empty() || !ni.iter().all(|c| c.is_finite()) {
            return f64::NAN;
        }
        let s: f64 = nbrs.iter().map(|&j| (points[j as usize] - points[i]).dot(&ni).powi(2)).sum();
        (s / nbrs.len() as f64).sqrt()
    })
}

/// The median of the finite values of `v`; infinite when none is.
fn finite_median(v: &[f64]) -> f64 {
    let mut finite: Vec<f64> = v.iter().copied().filter(|r| r.is_finite()).collect();
    if finite.is_empty() {
        return f64::INFINITY;
    }
    crate::local::median_in_place(&mut finite)
}
