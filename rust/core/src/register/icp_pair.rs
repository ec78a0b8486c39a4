//! Pairwise point-to-plane ICP between two point clouds (station to station), on their overlap.
//!
//! The same scheme as the ICP against the design ([`super::icp`]): each iteration moves a
//! sample of the source cloud by the current pose, takes each point's nearest target point
//! (the crate's kd-tree) and the target's local surface there, and solves the linearised
//! point-to-plane problem for a small rotation about the moved source centroid and a
//! translation, weighted by Tukey's biweight on the signed distance scaled by 1.4826 · MAD.
//!
//! The local surface is a quadric `z = f(x, y)` fitted once per target point to its PCA
//! neighbourhood (in the frame of its centroid and PCA normal), and the distance and normal are
//! those of the quadric at the moved point. The tangent plane at the nearest point alone is
//! biased on curved surfaces: a point at tangential distance `t` lies `κ t² / 2` off it, always
//! on the concave side, which on a convex view (most of a scanned object) adds up to a shift of a
//! noise σ or more; measured on one station split in two interleaved halves of a channel (spacing
//! 2.5 mm, σ 0.05 mm): 0.075 mm with the plane, against a few µm with the quadric.
//! Only the overlap counts: pairs farther than `max_distance`, pairs whose foot lies off the
//! target's surface sideways (more than `edge_spacings` target spacings: the source runs past the
//! target's border) and pairs with a degenerate target normal get no weight.
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation, SpatialIndex};
use crate::{Error, Progress, Result};

/// Parameters of [`icp_pair`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairIcpParams {
    /// Iterations at most. Default 40.
    pub max_iterations: usize,
    /// Source points farther than this from the target (mm, after the current pose) get no
    /// correspondence. Default 5.
    pub max_distance: f64,
    /// Tukey biweight constant in robust standard deviations (1.4826 · MAD). Default 4.685.
    pub tukey_c: f64,
    /// Floor of the robust scale (mm), so that noise-free data keeps its weights. Default 1e-4.
    pub min_scale: f64,
    /// A pair whose foot is farther sideways (along the target's tangent plane) than this many
    /// median target spacings is dropped: the source runs past the target's border. Default 1.5.
    pub edge_spacings: f64,
    /// Source points used at most (an even stride over the source). Default 5000.
    pub max_source_points: usize,
    /// Stop when the rotation step is below this (degrees) ... Default 1e-5.
    pub angle_tolerance_deg: f64,
    /// ... and the translation step below this (mm). Default 1e-4.
    pub translation_tolerance: f64,
}

impl Default for PairIcpParams {
    fn default() -> Self {
        PairIcpParams {
            max_iterations: 40,
            max_distance: 5.0,
            tukey_c: 4.685,
            min_scale: 1e-4,
            edge_spacings: 1.5,
            max_source_points: 5000,
            angle_tolerance_deg: 1e-5,
            translation_tolerance: 1e-4,
        }
    }
}

impl PairIcpParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::param(name, v, "a finite number > 0"))
            }
        };
        if self.max_iterations == 0 {
            return Err(Error::param("icp.max_iterations", 0, ">= 1"));
        }
        pos("icp.max_distance", self.max_distance)?;
        pos("icp.tukey_c", self.tukey_c)?;
        pos("icp.min_scale", self.min_scale)?;
        pos("icp.edge_spacings", self.edge_spacings)?;
        if self.max_source_points < 6 {
            return Err(Error::param("icp.max_source_points", self.max_source_points, ">= 6"));
        }
        pos("icp.angle_tolerance_deg", self.angle_tolerance_deg)?;
        pos("icp.translation_tolerance", self.translation_tolerance)
    }
}

/// Result of [`icp_pair`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PairIcpResult {
    /// Source frame → target frame (as a row-major 4x4 in JSON).
    #[serde(serialize_with = "crate::register::stations::row_major")]
    pub pose: Isometry3<f64>,
    /// Weighted RMS of the signed point-to-plane distances at `pose` (mm).
    pub rms: f64,
    /// Share of the used source points paired at `pose` within 3 σ, σ the combined noise of the
    /// two clouds (each estimated from the residuals of its local surface fits).
    pub overlap: f64,
    /// Source points so paired.
    pub pairs: usize,
    /// True when the step fell below the tolerances before `max_iterations`.
    pub converged: bool,
    /// Iterations done.
    pub iterations: usize,
    /// Information matrix of the pose at `pose`: `Σ w J Jᵀ / rms²` over those pairs, `J = [q × n; n]` in the
    /// target frame (rotation, rad, about the target origin; translation, mm), for the pose graph.
    #[serde(skip)]
    pub information: Matrix6<f64>,
    /// Centroid of the paired source points, target frame (mm).
    #[serde(skip)]
    pub centroid: Point3<f64>,
}

/// A cloud ready for pairwise ICP: points, PCA normals, kd-tree, median spacing and the source
/// sample (indices).
pub(crate) struct IcpCloud {
    pub points: Vec<Point3<f64>>,
    pub normals: Vec<Vector3<f64>>,
    pub degenerate: Vec<bool>,
    pub index: SpatialIndex,
    pub spacing: f64,
    pub sample: Vec<usize>,
    /// Noise σ (mm) estimated from the patch residuals.
    pub noise: f64,
    patches: Vec<Patch>,
}

/// The local surface of a target point: `z = c0 + c1 x + c2 y + c3 x² + c4 x y + c5 y²` in the
/// frame (`o`; `u`, `v`, `n`) of its neighbourhood's centroid and PCA normal.
#[derive(Clone, Copy)]
struct Patch {
    o: Point3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    n: Vector3<f64>,
    c: [f64; 6],
}

impl Patch {
    /// Signed distance (along the patch normal at the foot) and that unit normal, frame of the cloud.
    fn distance(&self, q: &Point3<f64>) -> (f64, Vector3<f64>) {
        let r = q - self.o;
        let (x, y, z) = (r.dot(&self.u), r.dot(&self.v), r.dot(&self.n));
        let c = &self.c;
        let f = c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * x * y + c[5] * y * y;
        let (fx, fy) = (c[1] + 2.0 * c[3] * x + c[4] * y, c[2] + c[4] * x + 2.0 * c[5] * y);
        let len = (1.0 + fx * fx + fy * fy).sqrt();
        ((z - f) / len, (self.n - fx * self.u - fy * self.v) / len)
    }
}

/// Least-squares quadric of `i` and its neighbours (a plane where the quadric is ill-posed),
/// and the RMS of its residuals (NaN for a plane).
fn fit_patch(points: &[Point3<f64>], i: usize, nbrs: &[u32], n: Vector3<f64>) -> (Patch, f64) {
    let m = (nbrs.len() + 1) as f64;
    let o = Point3::from((points[i].coords + nbrs.iter().map(|&j| points[j as usize].coords).sum::<Vector3<f64>>()) / m);
    let u = n.cross(&if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
    let v = n.cross(&u);
    let mut a = nalgebra::Matrix6::<f64>::zeros();
    let mut b = nalgebra::Vector6::<f64>::zeros();
    let mut r2max = 0.0f64;
    for p in std::iter::once(&points[i]).chain(nbrs.iter().map(|&j| &points[j as usize])) {
        let r = p - o;
        let (x, y, z) = (r.dot(&u), r.dot(&v), r.dot(&n));
        r2max = r2max.max(x * x + y * y);
        let row = nalgebra::Vector6::new(1.0, x, y, x * x, x * y, y * y);
        a += row * row.transpose();
        b += z * row;
    }
    let plane = (Patch { o, u, v, n, c: [0.0; 6] }, f64::NAN);
    if nbrs.len() < 8 || r2max <= 0.0 {
        return plane;
    }
    // Scale the unknowns so that the conditioning test does not depend on the spacing.
    let s = nalgebra::Vector6::new(1.0, r2max.sqrt(), r2max.sqrt(), r2max, r2max, r2max);
    let scaled = nalgebra::Matrix6::from_fn(|r, c| a[(r, c)] / (s[r] * s[c]));
    let eig = scaled.symmetric_eigen().eigenvalues;
    if !(eig.min() > 1e-6 * eig.max()) {
        return plane;
    }
    match a.cholesky() {
        Some(ch) => {
            let x = ch.solve(&b);
            let patch = Patch { o, u, v, n, c: [x[0], x[1], x[2], x[3], x[4], x[5]] };
            let s2: f64 = std::iter::once(&points[i])
                .chain(nbrs.iter().map(|&j| &points[j as usize]))
                .map(|p| patch.distance(p).0.powi(2))
                .sum();
            // Six unknowns fitted to m points leave m − 6 degrees of freedom.
            (patch, (s2 / (m - 6.0)).sqrt())
        }
        None => plane,
    }
}

impl IcpCloud {
    /// Normals with `k` neighbours (sign left as PCA gives it: point-to-plane does not need it).
    pub fn new(points: Vec<Point3<f64>>, k: usize, max_source: usize, progress: &Progress) -> Result<Self> {
        if points.len() < k.max(6) + 1 {
            return Err(Error::TooFewPoints { stage: "station ICP", need: k.max(6) + 1, got: points.len() });
        }
        let index = SpatialIndex::new(&points)?;
        let nb = Neighbourhoods::build_with(&index, &points, &NeighbourParams { k, radius: None }, progress)?;
        let np = NormalParams { k, orientation: Orientation::None, smoothing_passes: 0, ..Default::default() };
        let n = estimate_normals(&points, &nb, &np, progress)?;
        let spacing = crate::local::median_spacing(&points, &nb);
        let stride = points.len().div_ceil(max_source).max(1);
        let sample = (0..points.len()).step_by(stride).collect();
        let fitted = crate::local::par::map_points(points.len(), progress, |i| fit_patch(&points, i, nb.knn(i), n.normals[i]))?;
        let noise = median(fitted.iter().map(|f| f.1).filter(|r| r.is_finite()).collect());
        let patches = fitted.into_iter().map(|f| f.0).collect();
        Ok(IcpCloud { points, normals: n.normals, degenerate: n.degenerate, index, spacing, sample, noise, patches })
    }
}

/// One pair: target-frame source point, target normal, signed distance.
#[derive(Clone, Copy)]
pub(crate) struct Pair {
    pub q: Point3<f64>,
    pub n: Vector3<f64>,
    pub d: f64,
}

pub(crate) fn pairs_at(
    source: &IcpCloud,
    sample: &[usize],
    target: &IcpCloud,
    pose: &Isometry3<f64>,
    params: &PairIcpParams,
) -> Vec<Option<Pair>> {
    let side = params.edge_spacings * target.spacing.max(1e-9);
    sample
        .par_iter()
        .with_min_len(512)
        .map(|&i| {
            let q = pose * source.points[i];
            let (j, _) = target.index.nearest_within(&q, params.max_distance)?;
            let j = j as usize;
            if target.degenerate[j] {
                return None;
            }
            let off = q - target.points[j];
            let nj = target.normals[j];
            if (off - off.dot(&nj) * nj).norm() > side {
                return None;
            }
            let (d, n) = target.patches[j].distance(&q);
            Some(Pair { q, n, d })
        })
        .collect()
}

/// `a += w j jᵀ` (upper triangle) and `b += w d j` on plain arrays: nalgebra's generic small
/// matrix products cost several times more in the unoptimised test builds.
pub(crate) fn accumulate(a: &mut [[f64; 6]; 6], b: &mut [f64; 6], j: &[f64; 6], w: f64, d: f64) {
    for r in 0..6 {
        let wr = w * j[r];
        b[r] += wr * d;
        for k in r..6 {
            a[r][k] += wr * j[k];
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

pub(crate) fn weights(pairs: &[Option<Pair>], params: &PairIcpParams) -> Vec<f64> {
    let mad = median(pairs.iter().flatten().map(|p| p.d.abs()).collect());
    let c = params.tukey_c * (1.4826 * mad).max(params.min_scale);
    pairs
        .iter()
        .map(|p| match p {
            Some(p) if p.d.abs() < c => (1.0 - (p.d / c).powi(2)).powi(2),
            _ => 0.0,
        })
        .collect()
}

fn weighted_rms(pairs: &[Option<Pair>], w: &[f64]) -> f64 {
    let (mut s, mut sw) = (0.0, 0.0);
    for (p, &w) in pairs.iter().zip(w) {
        if let Some(p) = p {
            s += w * p.d * p.d;
            sw += w;
        }
    }
    if sw > 0.0 {
        (s / sw).sqrt()
    } else {
        f64::NAN
    }
}

/// The overlap share of `source` on `target` at `pose`, without iterating (a cheap score).
pub(crate) fn overlap_at(source: &IcpCloud, target: &IcpCloud, pose: &Isometry3<f64>, params: &PairIcpParams) -> f64 {
    let pairs = pairs_at(source, &source.sample, target, pose, params);
    let w = weights(&pairs, params);
    w.iter().filter(|&&w| w > 0.0).count() as f64 / source.sample.len().max(1) as f64
}

pub(crate) fn icp_clouds(
    source: &IcpCloud,
    target: &IcpCloud,
    initial: &Isometry3<f64>,
    params: &PairIcpParams,
    progress: &Progress,
) -> Result<PairIcpResult> {
    icp_sample(source, &source.sample, target, initial, params, progress)
}

/// [`icp_clouds`] on the source points `sample` (indices) instead of the cloud's own sample.
pub(crate) fn icp_sample(
    source: &IcpCloud,
    sample: &[usize],
    target: &IcpCloud,
    initial: &Isometry3<f64>,
    params: &PairIcpParams,
    progress: &Progress,
) -> Result<PairIcpResult> {
    let sc = sample.iter().map(|&i| source.points[i].coords).sum::<Vector3<f64>>() / sample.len().max(1) as f64;
    let mut pose = *initial;
    let mut converged = false;
    let mut iterations = 0;
    for _ in 0..params.max_iterations {
        progress.check()?;
        let pairs = pairs_at(source, sample, target, &pose, params);
        let w = weights(&pairs, params);
        let inliers = w.iter().filter(|&&w| w > 0.0).count();
        if inliers < 6 {
            return Err(Error::input(
                "station ICP",
                format!("only {inliers} of {} points found the other station within {} mm", sample.len(), params.max_distance),
            ));
        }
        // Rotations about the moved source centroid keep the unknowns well scaled.
        let c = (pose * Point3::from(sc)).coords;
        let (mut a, mut b) = ([[0.0; 6]; 6], [0.0; 6]);
        for (p, &w) in pairs.iter().zip(&w) {
            let Some(p) = p else { continue };
            if w == 0.0 {
                continue;
            }
            let r = (p.q.coords - c).cross(&p.n);
            accumulate(&mut a, &mut b, &[r.x, r.y, r.z, p.n.x, p.n.y, p.n.z], w, p.d);
        }
        let a = Matrix6::from_fn(|r, k| if r <= k { a[r][k] } else { a[k][r] });
        let b = -Vector6::from_column_slice(&b);
        let eig = a.symmetric_eigen();
        let (lo, hi) = eig.eigenvalues.iter().fold((f64::INFINITY, 0.0f64), |(l, h), &e| (l.min(e), h.max(e)));
        if !(lo > 1e-12 * hi) {
            return Err(Error::input(
                "station ICP",
                "the overlap does not fix every degree of freedom (a plane or a surface of revolution alone leaves some free)",
            ));
        }
        let x = a.cholesky().ok_or_else(|| Error::input("station ICP", "singular normal equations"))?.solve(&b);
        let omega = Vector3::new(x[0], x[1], x[2]);
        let t = Vector3::new(x[3], x[4], x[5]);
        let step = Translation3::from(c + t) * UnitQuaternion::from_scaled_axis(omega) * Translation3::from(-c);
        pose = step * pose;
        iterations += 1;
        if omega.norm().to_degrees() < params.angle_tolerance_deg && t.norm() < params.translation_tolerance {
            converged = true;
            break;
        }
    }
    let pairs = pairs_at(source, sample, target, &pose, params);
    let w = weights(&pairs, params);
    let rms = weighted_rms(&pairs, &w);
    let sigma2 = rms.max(params.min_scale).powi(2);
    // The overlap counts the pairs that agree to the noise of the two clouds (3 σ), so that a
    // pose that only brings surfaces near each other does not pass for an overlap.
    let strict = 3.0 * (source.noise.powi(2) + target.noise.powi(2)).sqrt().max(params.min_scale);
    let (mut info, mut unused) = ([[0.0; 6]; 6], [0.0; 6]);
    let (mut centroid, mut sw, mut count) = (Vector3::zeros(), 0.0, 0);
    for (p, &w) in pairs.iter().zip(&w) {
        let Some(p) = p else { continue };
        if w == 0.0 || p.d.abs() > strict {
            continue;
        }
        let r = p.q.coords.cross(&p.n);
        accumulate(&mut info, &mut unused, &[r.x, r.y, r.z, p.n.x, p.n.y, p.n.z], w / sigma2, 0.0);
        centroid += w * p.q.coords;
        sw += w;
        count += 1;
    }
    let information = Matrix6::from_fn(|r, k| if r <= k { info[r][k] } else { info[k][r] });
    Ok(PairIcpResult {
        pose,
        rms,
        overlap: count as f64 / sample.len().max(1) as f64,
        pairs: count,
        converged,
        iterations,
        information,
        centroid: Point3::from(centroid / sw.max(1e-300)),
    })
}

/// Refines `initial` (source frame → target frame) so that the overlapping part of `source`
/// lies on `target`; see the module doc. Normals of the target are estimated here with 16
/// neighbours.
///
/// # Errors
/// [`Error::InvalidParam`]; [`Error::TooFewPoints`] for a cloud of fewer than 17 points;
/// [`Error::InvalidInput`] for non-finite points, when fewer than 6 points find the target, or
/// when the overlap leaves a degree of freedom free; [`Error::Cancelled`].
pub fn icp_pair(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    initial: &Isometry3<f64>,
    params: &PairIcpParams,
    progress: &Progress,
) -> Result<PairIcpResult> {
    params.validate()?;
    let s = IcpCloud::new(source.to_vec(), 16, params.max_source_points, progress)?;
    let t = IcpCloud::new(target.to_vec(), 16, params.max_source_points, progress)?;
    icp_clouds(&s, &t, initial, params, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wavy surface z = f(x, y) on a grid: every degree of freedom is fixed.
    fn surface(x0: f64, x1: f64) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        let mut x = x0;
        while x <= x1 {
            for j in 0..60 {
                let y = j as f64;
                v.push(Point3::new(x, y, 4.0 * (x / 9.0).sin() * (y / 7.0).cos() + 0.02 * x * y / 10.0));
            }
            x += 1.0;
        }
        v
    }

    #[test]
    fn nearest_within_agrees_with_brute_force() {
        let mut seed = 5u64;
        let mut u = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<Point3<f64>> = (0..3000).map(|_| Point3::new(50.0 * u(), 50.0 * u(), 5.0 * u())).collect();
        let index = SpatialIndex::new(&pts).unwrap();
        for t in 0..2000 {
            let q = Point3::new(70.0 * u() - 10.0, 70.0 * u() - 10.0, 40.0 * u() - 20.0);
            let r = [0.5, 2.0, 10.0][t % 3];
            let brute = (0..pts.len())
                .map(|i| ((pts[i] - q).norm_squared(), i as u32))
                .filter(|&(d2, _)| d2 <= r * r)
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            assert_eq!(index.nearest_within(&q, r), brute.map(|(d2, i)| (i, d2)), "query {t}");
        }
    }

    #[test]
    fn recovers_a_known_motion_on_partial_overlap() {
        let target = surface(0.0, 60.0);
        let truth = Isometry3::from_parts(
            Translation3::new(0.4, -0.3, 0.2),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.5f64.to_radians()),
        );
        // The source covers x in [30, 90]: half of it lies beyond the target's border.
        let source: Vec<_> = surface(30.0, 90.0).iter().map(|p| truth.inverse() * p).collect();
        let tight = PairIcpParams { angle_tolerance_deg: 1e-8, translation_tolerance: 1e-7, max_iterations: 100, ..Default::default() };
        let r = icp_pair(&source, &target, &Isometry3::identity(), &tight, &Progress::new()).unwrap();
        assert!(r.converged, "{r:?}");
        // Noise-free, so only the quadric patches' approximation of the wavy surface (cubic
        // terms over a 16-neighbour patch) is left: 0.2 µm at the centroid.
        assert!((r.pose.rotation.inverse() * truth.rotation).angle() < 2e-5, "{r:?}");
        assert!((r.pose.translation.vector - truth.translation.vector).norm() < 1e-3, "{r:?}");
        assert!(r.rms < 1e-3, "{r:?}");
        assert!(r.overlap > 0.4 && r.overlap < 0.6, "{}", r.overlap);
        let e = icp_pair(&source, &target, &Isometry3::identity(), &PairIcpParams { max_distance: -1.0, ..Default::default() }, &Progress::new())
            .unwrap_err();
        assert!(e.to_string().contains("icp.max_distance"), "{e}");
        let far = Isometry3::translation(0.0, 0.0, 100.0);
        assert!(icp_pair(&source, &target, &far, &PairIcpParams::default(), &Progress::new()).is_err());
    }
}
