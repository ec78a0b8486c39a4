//! Fine registration: point-to-plane ICP against the **exact** design faces.
//!
//! Each iteration moves the scan by the current pose, takes every point's closest point on the
//! trimmed faces from the deviation engine ([`DeviationModel::closest_point`]) and solves the
//! linearised point-to-plane problem `min Σ w_i (d_i + ω·((p_i − c) × n_i) + t·n_i)²` for a
//! small rotation ω about the scan's centroid `c` and a translation `t` (the free degrees of freedom
//! only). The weights are Tukey's biweight on the signed distance, scaled by the median
//! absolute distance (× 1.4826): outliers, parts of the scan the design does not
//! cover and the real deformation of the part weigh little or nothing, as in the robust ICP of
//! metrology tools. The update is applied as an exact rotation (Rodrigues), so the pose stays
//! rigid; iterations stop when the step falls below the tolerances.
//!
//! A scan that does not fix every degree of freedom (a band around a cylinder cannot tell a
//! spin about its axis or a slide along it; a surface of revolution, its spin) makes the
//! normal equations (nearly) singular. The step is then solved in the observable subspace only
//! (eigenvectors of the normal matrix, rotations scaled by the scan's radius of gyration so both
//! kinds compare) and the unobservable motions are reported as [`WeakMotion`]s: the pose along
//! them is the initial one, and a registration built on this says "ambiguous".
use nalgebra::{DMatrix, DVector, Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::deviation::{DeviationModel, Location};
use crate::{Error, Progress, Result};

/// Which of the six degrees of freedom ICP may change, in the design frame (rotations about
/// axes through the scan's centroid).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Dof {
    /// Rotation about x, y, z.
    pub rotate: [bool; 3],
    /// Translation along x, y, z.
    pub translate: [bool; 3],
}

impl Default for Dof {
    fn default() -> Self {
        Dof { rotate: [true; 3], translate: [true; 3] }
    }
}

impl Dof {
    fn free(&self) -> Vec<usize> {
        (0..6).filter(|&k| if k < 3 { self.rotate[k] } else { self.translate[k - 3] }).collect()
    }
}

/// Parameters of [`icp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpParams {
    /// Iterations at most. Default 60.
    pub max_iterations: usize,
    /// Points farther than this from the design (mm, after the current pose) get no
    /// correspondence. Default 5.
    pub max_distance: f64,
    /// Tukey biweight constant in robust standard deviations (1.4826 · MAD). Default 4.685.
    pub tukey_c: f64,
    /// Floor of the robust scale (mm), so that noise-free data keeps its weights. Default 1e-4.
    pub min_scale: f64,
    /// Stop when the rotation step is below this (degrees) ... Default 1e-7.
    pub angle_tolerance_deg: f64,
    /// ... and the translation step below this (mm). Default 1e-7.
    pub translation_tolerance: f64,
    /// Degrees of freedom ICP may change. Default all six.
    pub dof: Dof,
    /// Use only points whose closest face is one of these (datum faces); empty: all faces.
    pub faces: Vec<usize>,
    /// Weight per face (face, weight ≥ 0) multiplying the robust weight; others weigh 1.
    pub face_weights: Vec<(usize, f64)>,
    /// A motion is unobservable when its eigenvalue of the (scaled) normal matrix is below this
    /// share of the largest. The closest points' normals come from the exact design, so a motion
    /// the design's geometry leaves free (the spin of a surface of revolution) has an eigenvalue
    /// of rounding size, while a motion fixed by a few percent of the points scores 1e-3 or more.
    /// Default 1e-5.
    pub weak_ratio: f64,
    /// A motion is also reported weak when fewer than this share of the inliers bear on it
    /// (their residual changes by at least 0.3 mm per mm of the motion): fixed by a few points
    /// only, so that a local deviation there moves it. Default 0 (off): on a 1M-point scan of
    /// the machined part the holes alone, 1–2 % of the points, fix a translation well.
    pub min_support: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_iterations: 60,
            max_distance: 5.0,
            tukey_c: 4.685,
            min_scale: 1e-4,
            angle_tolerance_deg: 1e-7,
            translation_tolerance: 1e-7,
            dof: Dof::default(),
            faces: Vec::new(),
            face_weights: Vec::new(),
            weak_ratio: 1e-5,
            min_support: 0.0,
        }
    }
}

impl IcpParams {
    fn validate(&self, faces: usize) -> Result<()> {
        let pos = Error::positive;
        if self.max_iterations == 0 {
            return Err(Error::param("max_iterations", 0, ">= 1"));
        }
        pos("max_distance", self.max_distance)?;
        pos("tukey_c", self.tukey_c)?;
        pos("min_scale", self.min_scale)?;
        pos("angle_tolerance_deg", self.angle_tolerance_deg)?;
        pos("translation_tolerance", self.translation_tolerance)?;
        if !(0.0..1.0).contains(&self.min_support) {
            return Err(Error::param("min_support", self.min_support, "a share in [0, 1)"));
        }
        if !(self.weak_ratio >= 0.0 && self.weak_ratio < 1.0) {
            return Err(Error::param("weak_ratio", self.weak_ratio, "a number in [0, 1)"));
        }
        if self.dof.free().is_empty() {
            return Err(Error::param("dof", "all locked", "at least one free degree of freedom"));
        }
        for &f in &self.faces {
            if f >= faces {
                return Err(Error::param("faces", f, format!("face ids below {faces}")));
            }
        }
        for &(f, w) in &self.face_weights {
            if f >= faces || !(w.is_finite() && w >= 0.0) {
                return Err(Error::param(
                    "face_weights",
                    format!("({f}, {w})"),
                    format!("face < {faces}, weight >= 0"),
                ));
            }
        }
        Ok(())
    }
}

/// One iteration of [`icp`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IcpIteration {
    /// Weighted RMS of the signed distances before the step (mm).
    pub rms: f64,
    /// Points with a correspondence and a non-zero weight.
    pub inliers: usize,
    /// Robust scale (mm) the weights used.
    pub scale: f64,
    /// Rotation of the step (degrees).
    pub rotation_step_deg: f64,
    /// Translation of the step at the centroid (mm).
    pub translation_step: f64,
}

/// Residuals of the points whose closest face is `face`, after the final pose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FaceResidual {
    /// Face id.
    pub face: usize,
    /// Inlier points on it.
    pub count: usize,
    /// Mean signed distance (mm).
    pub mean: f64,
    /// RMS signed distance (mm).
    pub rms: f64,
}

/// A rigid motion the scan cannot observe (see the module doc), in the design frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WeakMotion {
    /// Unit axis of the rotation, or direction of the translation.
    pub direction: Vector3<f64>,
    /// A point on the rotation axis; `None` for a pure translation.
    pub axis_point: Option<Point3<f64>>,
    /// Translation along the axis per radian of rotation (mm/rad; 0 for a pure rotation).
    pub pitch: f64,
    /// Its eigenvalue over the largest one (0 = not seen at all).
    pub ratio: f64,
    /// Share of the inliers that bear on it (see [`IcpParams::min_support`]).
    pub support: f64,
}

/// Result of [`icp`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IcpResult {
    /// Scan frame → design frame (as a row-major 4x4 in JSON).
    #[serde(serialize_with = "row_major")]
    pub pose: Isometry3<f64>,
    /// Weighted RMS of the signed distances at `pose` (mm).
    pub rms: f64,
    /// Share of the points with a correspondence within `max_distance` and a non-zero weight.
    pub overlap: f64,
    /// True when the step fell below the tolerances before `max_iterations`.
    pub converged: bool,
    /// Per-iteration log.
    pub iterations: Vec<IcpIteration>,
    /// Per face, at `pose`, the faces with inliers only.
    pub face_residuals: Vec<FaceResidual>,
    /// Motions the final correspondences do not fix (empty when the pose is fully determined).
    pub weak: Vec<WeakMotion>,
}

pub(crate) fn row_major<S: serde::Serializer>(pose: &Isometry3<f64>, s: S) -> std::result::Result<S::Ok, S::Error> {
    crate::transform::to_row_major(pose).serialize(s)
}

/// A correspondence: signed distance, outward normal at the foot, face, point (design frame).
#[derive(Clone, Copy)]
struct Pair {
    d: f64,
    n: Vector3<f64>,
    face: usize,
    p: Point3<f64>,
}

fn correspondences(
    model: &DeviationModel,
    pts: &[Point3<f64>],
    pose: &Isometry3<f64>,
    params: &IcpParams,
) -> Vec<Option<Pair>> {
    let design = model.design();
    pts.par_iter()
        .with_min_len(1024)
        .map(|q| {
            let p = pose * q;
            let c = model.closest_point(&p, params.max_distance)?;
            let face = c.face as usize;
            if !params.faces.is_empty() && !params.faces.contains(&face) {
                return None;
            }
            let off = p - c.foot;
            let len = off.norm();
            // At a face foot the offset is along the normal; at an edge or a vertex it is the
            // direction that matters, and on the surface itself the face normal.
            let n = if len > 1e-9 {
                off / len * c.distance.signum()
            } else {
                let f = &design.faces[face];
                let n = f.surface.normal(c.uv[0], c.uv[1])?.into_inner();
                let n = if f.reversed { -n } else { n };
                if c.location != Location::Face {
                    return None;
                }
                n
            };
            Some(Pair { d: c.distance, n, face, p })
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

/// Tukey weights of the pairs (0 for none), and the robust scale used. The residuals are
/// measured from 0, not from their median: with locked degrees of freedom a face may keep a
/// real offset, and centring on it would drop the faces that fix the free ones.
fn weights(pairs: &[Option<Pair>], params: &IcpParams, face_weight: &[f64]) -> (Vec<f64>, f64) {
    let mad = median(pairs.iter().flatten().map(|p| p.d.abs()).collect());
    let scale = (1.4826 * mad).max(params.min_scale);
    let c = params.tukey_c * scale;
    let w = pairs
        .iter()
        .map(|p| match p {
            Some(p) if p.d.abs() < c => {
                let r = p.d / c;
                (1.0 - r * r).powi(2) * face_weight[p.face]
            }
            _ => 0.0,
        })
        .collect();
    (w, scale)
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

/// Refines `initial` (scan frame → design frame) so that the scan `points` lie on the design's
/// exact faces; see the module doc.
///
/// # Errors
/// [`Error::InvalidParam`] for bad parameters; [`Error::InvalidInput`] when fewer than 6 points
/// (or fewer points than free degrees of freedom) find a correspondence; [`Error::Cancelled`].
/// A problem degenerate in some free direction (a plane alone cannot fix a translation along
/// itself) is no error: those motions stay at `initial` and come back in [`IcpResult::weak`].
pub fn icp(
    model: &DeviationModel,
    points: &[Point3<f64>],
    initial: &Isometry3<f64>,
    params: &IcpParams,
    progress: &Progress,
) -> Result<IcpResult> {
    let nf = model.design().faces.len();
    params.validate(nf)?;
    let free = params.dof.free();
    let mut face_weight = vec![1.0; nf];
    for &(f, w) in &params.face_weights {
        face_weight[f] = w;
    }
    if points.is_empty() {
        return Err(Error::input("icp", "the scan has no points"));
    }
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64);
    progress.start(params.max_iterations as u64);
    let mut pose = *initial;
    let mut log = Vec::new();
    let mut converged = false;
    for _ in 0..params.max_iterations {
        progress.check()?;
        let pairs = correspondences(model, points, &pose, params);
        let (w, scale) = weights(&pairs, params, &face_weight);
        let inliers = w.iter().filter(|&&w| w > 0.0).count();
        if inliers < 6.max(free.len()) {
            return Err(Error::input(
                "icp",
                format!("only {inliers} of {} points found the design within {} mm with a non-zero weight: check the initial pose", points.len(), params.max_distance),
            ));
        }
        // Rotations turn about the scan's centroid (a fixed point of the scan, moved with the
        // pose), so a locked translation keeps it in place along that axis.
        let c = (pose * centroid).coords;
        let system = NormalSystem::new(&pairs, &w, c, &free);
        let full = system.solve(params.weak_ratio);
        let omega = Vector3::new(full[0], full[1], full[2]);
        let t = Vector3::new(full[3], full[4], full[5]);
        let rot = UnitQuaternion::from_scaled_axis(omega);
        // p ↦ c + R (p − c) + t, composed after the current pose.
        let step = Translation3::from(c + t) * rot * Translation3::from(-c);
        pose = step * pose;
        let (da, dt) = (omega.norm().to_degrees(), t.norm());
        log.push(IcpIteration {
            rms: weighted_rms(&pairs, &w),
            inliers,
            scale,
            rotation_step_deg: da,
            translation_step: dt,
        });
        progress.advance(1);
        if da < params.angle_tolerance_deg && dt < params.translation_tolerance {
            converged = true;
            break;
        }
    }
    Ok(IcpResult {
        converged,
        iterations: log,
        ..evaluate(model, points, &pose, &centroid, params, &face_weight, &free)
    })
}

/// Residuals, overlap and weak motions of `points` at `pose` (no step), as [`icp`] reports
/// them at its end.
pub(crate) fn evaluate_at(
    model: &DeviationModel,
    points: &[Point3<f64>],
    pose: &Isometry3<f64>,
    params: &IcpParams,
) -> IcpResult {
    let nf = model.design().faces.len();
    let mut face_weight = vec![1.0; nf];
    for &(f, w) in &params.face_weights {
        if f < nf {
            face_weight[f] = w;
        }
    }
    let centroid = Point3::from(points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len().max(1) as f64);
    evaluate(model, points, pose, &centroid, params, &face_weight, &params.dof.free())
}

fn evaluate(
    model: &DeviationModel,
    points: &[Point3<f64>],
    pose: &Isometry3<f64>,
    centroid: &Point3<f64>,
    params: &IcpParams,
    face_weight: &[f64],
    free: &[usize],
) -> IcpResult {
    let pairs = correspondences(model, points, pose, params);
    let (w, _) = weights(&pairs, params, face_weight);
    let inliers = w.iter().filter(|&&w| w > 0.0).count();
    let mut per = vec![(0usize, 0.0f64, 0.0f64); face_weight.len()];
    for (p, &w) in pairs.iter().zip(&w) {
        if let (Some(p), true) = (p, w > 0.0) {
            let e = &mut per[p.face];
            e.0 += 1;
            e.1 += p.d;
            e.2 += p.d * p.d;
        }
    }
    let c = (pose * centroid).coords;
    let weak = NormalSystem::new(&pairs, &w, c, free).weak(&pairs, &w, params);
    let face_residuals = per
        .iter()
        .enumerate()
        .filter(|(_, e)| e.0 > 0)
        .map(|(face, &(n, s, s2))| FaceResidual { face, count: n, mean: s / n as f64, rms: (s2 / n as f64).sqrt() })
        .collect();
    IcpResult {
        pose: *pose,
        rms: weighted_rms(&pairs, &w),
        overlap: inliers as f64 / points.len().max(1) as f64,
        converged: false,
        iterations: Vec::new(),
        face_residuals,
        weak,
    }
}

/// The linearised point-to-plane problem over the free parameters, rotations scaled by the
/// radius of gyration `scale` of the points about `c` so that its eigenvalues compare.
struct NormalSystem<'a> {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: Vector3<f64>,
    scale: f64,
    free: &'a [usize],
}

impl<'a> NormalSystem<'a> {
    fn new(pairs: &[Option<Pair>], w: &[f64], c: Vector3<f64>, free: &'a [usize]) -> Self {
        let (mut s2, mut sw) = (0.0, 0.0);
        for (p, &w) in pairs.iter().zip(w) {
            if let (Some(p), true) = (p, w > 0.0) {
                s2 += w * (p.p.coords - c).norm_squared();
                sw += w;
            }
        }
        let scale = if sw > 0.0 { (s2 / sw).sqrt().max(1e-9) } else { 1.0 };
        let k = free.len();
        let mut a = DMatrix::<f64>::zeros(k, k);
        let mut b = DVector::<f64>::zeros(k);
        let mut row = vec![0.0; k];
        for (p, &w) in pairs.iter().zip(w) {
            let Some(p) = p else { continue };
            if w == 0.0 {
                continue;
            }
            let r = (p.p.coords - c).cross(&p.n) / scale;
            let full = [r.x, r.y, r.z, p.n.x, p.n.y, p.n.z];
            for (j, &f) in free.iter().enumerate() {
                row[j] = full[f];
            }
            for i in 0..k {
                b[i] -= w * row[i] * p.d;
                for j in i..k {
                    a[(i, j)] += w * row[i] * row[j];
                }
            }
        }
        for i in 0..k {
            for j in 0..i {
                a[(i, j)] = a[(j, i)];
            }
        }
        NormalSystem { a, b, c, scale, free }
    }

    /// The step (ω, t) over all six parameters, solved in the observable subspace only.
    fn solve(&self, weak_ratio: f64) -> [f64; 6] {
        let eig = self.a.clone().symmetric_eigen();
        let top = eig.eigenvalues.iter().fold(0.0f64, |m, &e| m.max(e));
        let mut y = DVector::<f64>::zeros(self.free.len());
        for (j, &l) in eig.eigenvalues.iter().enumerate() {
            if l > weak_ratio * top && l > 0.0 {
                let v = eig.eigenvectors.column(j);
                y += v * (v.dot(&self.b) / l);
            }
        }
        let mut full = [0.0; 6];
        for (j, &f) in self.free.iter().enumerate() {
            full[f] = if f < 3 { y[j] / self.scale } else { y[j] };
        }
        full
    }

    /// The unobservable or poorly supported motions, as rotation axes or translation directions.
    fn weak(&self, pairs: &[Option<Pair>], w: &[f64], params: &IcpParams) -> Vec<WeakMotion> {
        let eig = self.a.clone().symmetric_eigen();
        let top = eig.eigenvalues.iter().fold(0.0f64, |m, &e| m.max(e));
        let rows: Vec<[f64; 6]> = pairs
            .iter()
            .zip(w)
            .filter_map(|(p, &w)| {
                let p = p.as_ref().filter(|_| w > 0.0)?;
                let r = (p.p.coords - self.c).cross(&p.n) / self.scale;
                Some([r.x, r.y, r.z, p.n.x, p.n.y, p.n.z])
            })
            .collect();
        let mut out = Vec::new();
        for (j, &l) in eig.eigenvalues.iter().enumerate() {
            let v = eig.eigenvectors.column(j);
            let bearing = rows
                .iter()
                .filter(|r| self.free.iter().enumerate().map(|(i, &f)| r[f] * v[i]).sum::<f64>().abs() > 0.3)
                .count();
            let support = bearing as f64 / rows.len().max(1) as f64;
            if l > params.weak_ratio * top && top > 0.0 && support >= params.min_support {
                continue;
            }
            let mut full = [0.0; 6];
            for (i, &f) in self.free.iter().enumerate() {
                full[f] = v[i];
            }
            let (rot, t) = (Vector3::new(full[0], full[1], full[2]), Vector3::new(full[3], full[4], full[5]));
            let ratio = if top > 0.0 { (l / top).max(0.0) } else { 0.0 };
            // The twist p ↦ ω × (p − c) + t (ω = rot / scale) is a screw about the line through
            // c + ω × t / |ω|² along ω, with pitch ω·t / |ω|².
            out.push(if rot.norm() > 0.1 {
                let omega = rot / self.scale;
                let w2 = omega.norm_squared();
                WeakMotion {
                    direction: omega.normalize(),
                    axis_point: Some(Point3::from(self.c + omega.cross(&t) / w2)),
                    pitch: omega.dot(&t) / w2,
                    ratio,
                    support,
                }
            } else {
                WeakMotion { direction: t.normalize(), axis_point: None, pitch: 0.0, ratio, support }
            });
        }
        out
    }
}
