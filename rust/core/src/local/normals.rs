//! PCA normals and surface variation (seed 001, §3.2.2), with the orientation rules of
//! [`super::orient`].
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::neighbours::Neighbourhoods;
use super::orient::{orient_consistent, orient_mean_neighbour, orient_towards, ConsistentParams};
use crate::{Error, Progress, Result};

/// How estimated normals are oriented (PCA gives a direction, not a sign).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Orientation {
    /// Canonical sign only: the largest-magnitude component is positive.
    None,
    /// Seed 001 eq. 2: `n` if `(p − p_m)·n > 0` with `p_m` the mean of the neighbours (eq. 1).
    /// Points outward on convex parts; unreliable where the surface is flat.
    MeanNeighbour,
    /// Each point's normal faces the viewpoint whose index range holds it (scanner origins of
    /// the stations, see [`Orientation::from_stations`]), mm, cloud frame.
    Viewpoints(Vec<Viewpoint>),
    /// Globally consistent by propagation over the kNN graph (see [`ConsistentParams`]).
    Consistent(ConsistentParams),
}

/// A viewpoint (scanner origin) for a contiguous range of points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Viewpoint {
    /// First point index.
    pub start: usize,
    /// One past the last point index.
    pub end: usize,
    /// Origin, mm, cloud frame.
    pub origin: [f64; 3],
}

impl Orientation {
    /// Orientation towards the scanner origin of each station of `cloud`.
    pub fn from_stations(cloud: &crate::cloud::PointCloud) -> Self {
        Orientation::Viewpoints(
            cloud
                .stations
                .iter()
                .map(|s| {
                    let t = s.pose.translation.vector;
                    Viewpoint { start: s.range.start, end: s.range.end, origin: [t.x, t.y, t.z] }
                })
                .collect(),
        )
    }
}

/// Parameters of [`estimate_normals`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NormalParams {
    /// Neighbours in the PCA (the point itself is added). Default 20.
    pub k: usize,
    /// Orientation rule. Default [`Orientation::Consistent`] with its defaults.
    pub orientation: Orientation,
    /// Passes of bilateral normal smoothing after PCA: each normal becomes the mean of its own
    /// and its neighbours' normals weighted by `exp(−(1 − |n_i·n_j|)/smoothing_tolerance)`, so
    /// noise averages over about k² points while normals across a sharp edge (weight ≈ 0) do
    /// not mix. Default 1; 0 gives plain PCA.
    pub smoothing_passes: usize,
    /// Tolerance of the smoothing weight, in units of 1 − cos(angle). Default 0.02 (≈ 11°).
    pub smoothing_tolerance: f64,
    /// With [`Orientation::Viewpoints`]: passes that refit each oriented normal from only the
    /// neighbours facing the same way (within 90°), then orient it again. Where two stations
    /// see the two sides of a thin wall, the neighbourhoods of either side take in the other
    /// side's points and their plane tilts; the scanner's side of each point tells them apart
    /// (nozzle with a 4 mm wall, noise σ 1 mm, k 100: 90th-percentile normal error 31° → 11°).
    /// Default 2; other orientations ignore it.
    pub same_side_passes: usize,
}

impl Default for NormalParams {
    fn default() -> Self {
        NormalParams {
            k: 20,
            orientation: Orientation::Consistent(ConsistentParams::default()),
            smoothing_passes: 1,
            smoothing_tolerance: 0.02,
            same_side_passes: 2,
        }
    }
}

impl NormalParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] for `k` < 2, a non-finite viewpoint, or invalid consistent params.
    pub fn validate(&self) -> Result<()> {
        if self.k < 2 {
            return Err(Error::param("k", self.k, ">= 2 (a plane needs 3 points)"));
        }
        if !(self.smoothing_tolerance.is_finite() && self.smoothing_tolerance > 0.0) {
            return Err(Error::param("smoothing_tolerance", self.smoothing_tolerance, "a finite number > 0"));
        }
        match &self.orientation {
            Orientation::Viewpoints(v) => {
                if let Some(b) = v.iter().find(|v| !v.origin.iter().all(|c| c.is_finite()) || v.end < v.start) {
                    return Err(Error::param(
                        "orientation.viewpoints",
                        format!("{:?} {}..{}", b.origin, b.start, b.end),
                        "finite origins and ranges with start <= end",
                    ));
                }
            }
            Orientation::Consistent(c) => c.validate()?,
            _ => {}
        }
        Ok(())
    }
}

/// Per-point PCA results.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normals {
    /// Unit normals (eigenvector of the smallest covariance eigenvalue), oriented as asked.
    pub normals: Vec<Vector3<f64>>,
    /// Surface variation λ0/(λ0+λ1+λ2) in [0, 1/3] (0 on a plane, 1/3 for isotropic scatter).
    pub curvature: Vec<f64>,
    /// True where the neighbourhood has no plane (coincident or collinear points): the normal
    /// is then an arbitrary unit vector perpendicular to the spread, not a surface normal.
    pub degenerate: Vec<bool>,
}

impl Normals {
    /// The per-point results of [`pca`], split into their fields.
    fn from_pca(res: Vec<(Vector3<f64>, f64, bool)>) -> Self {
        Normals {
            normals: res.iter().map(|r| r.0).collect(),
            curvature: res.iter().map(|r| r.1).collect(),
            degenerate: res.iter().map(|r| r.2).collect(),
        }
    }
}

/// Principal directions of `i` and its neighbours: (normal, surface variation, degenerate).
pub(crate) fn pca(points: &[Point3<f64>], i: usize, nbrs: &[u32]) -> (Vector3<f64>, f64, bool) {
    // One pass over offsets from the point itself: they are of the neighbourhood's size, so
    // unlike sums of raw coordinates far from the origin they keep the noise scale.
    let o = points[i].coords;
    let (mut s, mut xx, mut xy, mut xz, mut yy, mut yz, mut zz) = (Vector3::zeros(), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for &j in nbrs {
        let d = points[j as usize].coords - o;
        s += d;
        xx += d.x * d.x;
        xy += d.x * d.y;
        xz += d.x * d.z;
        yy += d.y * d.y;
        yz += d.y * d.z;
        zz += d.z * d.z;
    }
    let inv = 1.0 / (nbrs.len() + 1) as f64;
    let c = s * inv;
    let cov = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz) * inv - c * c.transpose();
    plane_of(cov)
}

/// Smallest eigenvalue gap, relative to the largest eigenvalue, solved in closed form; below
/// it (near-degenerate spreads) the iterative solver is used.
const CLOSED_FORM_GAP: f64 = 1e-3;

/// Eigenvalues (ascending) and the eigenvector of the smallest of a symmetric 3×3 matrix, in
/// closed form (trigonometric solution of the characteristic cubic, the eigenvector as the
/// largest cross product of two rows of `A − λ0 I`). None when the two smallest eigenvalues
/// are closer than [`CLOSED_FORM_GAP`] of the largest, where the cross products lose accuracy.
fn smallest_eigen_closed_form(a: &Matrix3<f64>) -> Option<([f64; 3], Vector3<f64>)> {
    let (a00, a01, a02, a11, a12, a22) = (a[(0, 0)], a[(0, 1)], a[(0, 2)], a[(1, 1)], a[(1, 2)], a[(2, 2)]);
    let q = (a00 + a11 + a22) / 3.0;
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let (b00, b11, b22) = (a00 - q, a11 - q, a22 - q);
    let p = ((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * p1) / 6.0).sqrt();
    if !(p > 0.0 && p.is_finite()) {
        return None;
    }
    // det((A − qI)/p) / 2, in [−1, 1].
    let det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
    let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l2 = q + 2.0 * p * phi.cos();
    let l0 = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let l1 = 3.0 * q - l0 - l2;
    if !(l1 - l0 > CLOSED_FORM_GAP * l2.abs()) {
        return None;
    }
    let r0 = Vector3::new(a00 - l0, a01, a02);
    let r1 = Vector3::new(a01, a11 - l0, a12);
    let r2 = Vector3::new(a02, a12, a22 - l0);
    let c = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = c.iter().max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    let norm = best.norm();
    if !(norm > 0.0 && norm.is_finite()) {
        return None;
    }
    Some(([l0, l1, l2], best / norm))
}

/// Normal, surface variation and degeneracy of a covariance matrix.
pub(crate) fn plane_of(cov: Matrix3<f64>) -> (Vector3<f64>, f64, bool) {
    if let Some(([l0, l1, l2], n)) = smallest_eigen_closed_form(&cov) {
        let (l0, l1, l2) = (l0.max(0.0), l1.max(0.0), l2.max(0.0));
        let sum = l0 + l1 + l2;
        let degenerate = !(l1 > 1e-12 * l2);
        return (canonical(n), if sum > 0.0 { l0 / sum } else { 0.0 }, degenerate);
    }
    let eig = SymmetricEigen::new(cov);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let l0 = eig.eigenvalues[idx[0]].max(0.0);
    let l1 = eig.eigenvalues[idx[1]].max(0.0);
    let l2 = eig.eigenvalues[idx[2]].max(0.0);
    let sum = l0 + l1 + l2;
    let mut n: Vector3<f64> = eig.eigenvectors.column(idx[0]).into_owned();
    let norm = n.norm();
    // NOTE: the relative threshold separates a real (noisy) plane from collinear/coincident
    // points, whose second eigenvalue is rounding noise.
    let degenerate = !(l1 > 1e-12 * l2) || !(norm > 0.0) || !n.iter().all(|c| c.is_finite());
    if !(norm > 0.0) || !n.iter().all(|c| c.is_finite()) {
        n = Vector3::z();
    } else {
        n /= norm;
    }
    (canonical(n), if sum > 0.0 { l0 / sum } else { 0.0 }, degenerate)
}

/// Sign such that the largest-magnitude component is positive (ties: first axis).
pub(crate) fn canonical(n: Vector3<f64>) -> Vector3<f64> {
    let a = n.iamax();
    if n[a] < 0.0 {
        -n
    } else {
        n
    }
}

/// PCA normals, surface variation and orientation (seed 001 §3.2.2, eq. 1–2).
///
/// Each normal comes from the covariance of the point and its first `k` neighbours in `nb`.
/// Parallel in fixed chunks (bit-identical on any thread count) except the consistent
/// orientation, which is a sequential graph walk.
///
/// ```
/// use asbuilt_core::local::{estimate_normals, Neighbourhoods, NeighbourParams, NormalParams, Orientation};
/// use nalgebra::Point3;
/// let pts: Vec<_> = (0..16).map(|i| Point3::new((i % 4) as f64, (i / 4) as f64, 0.0)).collect();
/// let p = asbuilt_core::Progress::new();
/// let nb = Neighbourhoods::build(&pts, &NeighbourParams { k: 8, radius: None }, &p).unwrap();
/// let params = NormalParams { k: 8, orientation: Orientation::None, ..Default::default() };
/// let out = estimate_normals(&pts, &nb, &params, &p).unwrap();
/// assert!((out.normals[5].z - 1.0).abs() < 1e-12);
/// assert!(out.curvature[5].abs() < 1e-12);
/// ```
///
/// # Errors
/// [`Error::InvalidParam`] from [`NormalParams::validate`] or when `nb` holds fewer than `k`
/// neighbours; [`Error::TooFewPoints`] with fewer than 3 points; [`Error::InvalidInput`] when
/// `nb` was built over another point set; [`Error::Cancelled`].
pub fn estimate_normals(
    points: &[Point3<f64>],
    nb: &Neighbourhoods,
    params: &NormalParams,
    progress: &Progress,
) -> Result<Normals> {
    params.validate()?;
    let n = points.len();
    if n < 3 {
        return Err(Error::TooFewPoints { stage: "normals", need: 3, got: n });
    }
    nb.require(n, params.k)?;
    progress.start(n as u64);
    let k = params.k.min(nb.k());
    let mut out = Normals::from_pca(nb.map_knn(k, progress, |i, nbrs| pca(points, i, nbrs))?);
    for _ in 0..params.smoothing_passes {
        let inv_t = 1.0 / params.smoothing_tolerance;
        let cur = &out.normals;
        let deg = &out.degenerate;
        let next = nb.map_knn(k, progress, |i, nbrs| {
            if deg[i] {
                return cur[i];
            }
            let ni = cur[i];
            let mut acc = ni;
            for &j in nbrs {
                let nj = cur[j as usize];
                let d = ni.dot(&nj);
                if deg[j as usize] {
                    continue;
                }
                acc += (-(1.0 - d.abs()) * inv_t).exp() * d.signum() * nj;
            }
            canonical(acc.normalize())
        })?;
        out.normals = next;
    }
    match &params.orientation {
        Orientation::None => {}
        Orientation::MeanNeighbour => orient_mean_neighbour(points, &mut out.normals, nb, k, progress)?,
        Orientation::Viewpoints(v) => {
            orient_viewpoints(points, &mut out.normals, v);
            for _ in 0..params.same_side_passes {
                let cur = &out.normals;
                out = Normals::from_pca(nb.map_knn(k, progress, |i, nbrs| {
                    let same: Vec<u32> = nbrs.iter().copied().filter(|&j| cur[j as usize].dot(&cur[i]) > 0.0).collect();
                    pca(points, i, &same)
                })?);
                orient_viewpoints(points, &mut out.normals, v);
            }
        }
        Orientation::Consistent(c) => orient_consistent(points, &mut out.normals, nb, c, progress)?,
    }
    Ok(out)
}

/// Turns each normal towards the viewpoint whose range holds its point.
fn orient_viewpoints(points: &[Point3<f64>], normals: &mut [Vector3<f64>], viewpoints: &[Viewpoint]) {
    let n = points.len();
    for vp in viewpoints {
        let r = vp.start.min(n)..vp.end.min(n);
        orient_towards(&points[r.clone()], &mut normals[r], &Point3::from(vp.origin));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_agrees_with_symmetric_eigen() {
        let mut seed = 3u64;
        let mut u = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut closed = 0;
        for t in 0..2000 {
            // Random rotations of diagonal spreads from isotropic to nearly planar.
            let axis = Vector3::new(u(), u(), u()).normalize();
            let rot = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 6.0 * u());
            let s = 10f64.powf(-4.0 * (t % 7) as f64 / 6.0);
            let d = Matrix3::from_diagonal(&Vector3::new(1.0 + u(), 0.5 + 0.4 * u(), s * (0.5 + u())));
            let a = rot.matrix() * d * rot.matrix().transpose() * 10f64.powi((t % 5) as i32 - 2);
            let eig = SymmetricEigen::new(a);
            let mut ev: Vec<f64> = eig.eigenvalues.iter().copied().collect();
            ev.sort_by(f64::total_cmp);
            let i0 = (0..3).min_by(|&x, &y| eig.eigenvalues[x].total_cmp(&eig.eigenvalues[y])).unwrap();
            let want = eig.eigenvectors.column(i0).into_owned();
            if let Some((l, n)) = smallest_eigen_closed_form(&a) {
                closed += 1;
                for j in 0..3 {
                    assert!((l[j] - ev[j]).abs() <= 1e-12 * ev[2], "{t}: {l:?} vs {ev:?}");
                }
                assert!(n.dot(&want).abs() > 1.0 - 1e-12, "{t}: {n} vs {want}");
            }
        }
        assert!(closed > 1500, "{closed}");
    }
}
