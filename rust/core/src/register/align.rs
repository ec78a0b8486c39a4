//! Scan → design registration with no initial guess, and an honest verdict.
//!
//! [`coarse`] proposes a few distinct poses; each is refined by ICP on the exact faces on a
//! subsample of the scan and scored by the share of those points within
//! [`AlignParams::score_distance`] of the design. The best is refined on (up to
//! [`AlignParams::max_points`]) all points. The verdict then says how far to trust it:
//! - **failed**: even the best pose leaves most of the scan off the design;
//! - **ambiguous**: another distinct pose fits nearly as well (a symmetric part: the
//!   alternatives come with their scores), or the scan does not fix every motion (a band
//!   around a cylinder: ICP's [`WeakMotion`]s, e.g. the spin about the axis, which itself is
//!   fixed);
//! - **success** otherwise.
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use super::coarse::{coarse_samples_with, design_diagonal, distinct, CoarseParams, DesignSamples, Hypothesis};
use super::icp::{evaluate_at, icp, IcpParams, IcpResult, WeakMotion};
use super::primitive::{cylinder_poses, fit_cylinder, refine_cylinder, CylinderFit};
use crate::deviation::DeviationModel;
use crate::{Error, Progress, Result};

/// Length of the second RANSAC, in first ones (320 000 draws by default).
const LONGER_RANSAC: usize = 2;

/// Parameters of [`align`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignParams {
    /// The coarse stage (used when the [`DesignSamples`] are built by [`align_to_design`]).
    pub coarse: CoarseParams,
    /// The final ICP (its `max_distance`, locks, datum faces and weights apply there).
    pub icp: IcpParams,
    /// Scan points each coarse hypothesis is refined and scored on. Default 3000.
    pub refine_points: usize,
    /// ICP iterations of that refinement. Default 25.
    pub refine_iterations: usize,
    /// Scan points of the final ICP at most (an even subsample beyond). Default 200 000.
    pub max_points: usize,
    /// A scan point fits when it lies within this distance of the design, in voxels of the
    /// coarse stage. Default 0.5.
    pub score_distance: f64,
    /// Below this share of fitting points the registration has failed. Default 0.5.
    pub min_score: f64,
    /// Below this share of the scan within 3 robust σ of the design the result is not a
    /// success (ambiguous). Default 0.8.
    pub min_fit: f64,
    /// A distinct pose scoring at least this share of the best one makes the result ambiguous.
    /// Default 0.95.
    pub ambiguity: f64,
}

impl Default for AlignParams {
    fn default() -> Self {
        AlignParams {
            coarse: CoarseParams::default(),
            icp: IcpParams::default(),
            refine_points: 3000,
            refine_iterations: 25,
            max_points: 200_000,
            score_distance: 0.5,
            min_score: 0.5,
            min_fit: 0.8,
            ambiguity: 0.95,
        }
    }
}

impl AlignParams {
    /// Checks the parameters (the ICP ones when it runs).
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.coarse.validate()?;
        if self.refine_points < 16 {
            return Err(Error::param("refine_points", self.refine_points, ">= 16"));
        }
        if self.refine_iterations == 0 {
            return Err(Error::param("refine_iterations", 0, ">= 1"));
        }
        if self.max_points < 16 {
            return Err(Error::param("max_points", self.max_points, ">= 16"));
        }
        Error::positive("score_distance", self.score_distance)?;
        if !(0.0..=1.0).contains(&self.min_score) {
            return Err(Error::param("min_score", self.min_score, "a share in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&self.min_fit) {
            return Err(Error::param("min_fit", self.min_fit, "a share in [0, 1]"));
        }
        if !(self.ambiguity > 0.0 && self.ambiguity <= 1.0) {
            return Err(Error::param("ambiguity", self.ambiguity, "a share in (0, 1]"));
        }
        Ok(())
    }
}

/// How far to trust an [`Alignment`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// One pose fits clearly best and the scan fixes all six degrees of freedom.
    Success,
    /// Another pose fits nearly as well, or some motion is not fixed by the scan.
    Ambiguous,
    /// No pose puts enough of the scan on the design.
    Failed,
}

/// A distinct pose that fits too (ambiguous results), after its refinement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Alternative {
    /// Scan frame → design frame (row-major 4x4 in JSON).
    #[serde(serialize_with = "super::icp::row_major")]
    pub pose: Isometry3<f64>,
    /// Share of the refinement points within `score_distance` of the design.
    pub score: f64,
    /// Share of them within the result's `fit_distance`: the number compared with the
    /// result's `fit` (within `ambiguity` of it, the result is ambiguous).
    pub fit: f64,
    /// ICP RMS at that pose (mm).
    pub rms: f64,
}

/// Result of [`align`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Alignment {
    /// How far to trust `pose`.
    pub verdict: Verdict,
    /// Why, in words.
    pub reason: String,
    /// Scan frame → design frame (row-major 4x4 in JSON).
    #[serde(serialize_with = "super::icp::row_major")]
    pub pose: Isometry3<f64>,
    /// Share of the final ICP's points within `score_distance` of the design.
    pub score: f64,
    /// The distance behind `score` (mm).
    pub score_distance: f64,
    /// Share of the refinement points within `fit_distance` of the design (below `min_fit`: not
    /// a success; compared with the alternatives' `fit`).
    pub fit: f64,
    /// Three robust standard deviations of the final residuals (mm).
    pub fit_distance: f64,
    /// The final ICP (RMS, overlap, per-face residuals, weak motions, log).
    pub icp: IcpResult,
    /// Other distinct poses, best first, with their scores (the ones within `ambiguity` of the
    /// best make the verdict ambiguous).
    pub alternatives: Vec<Alternative>,
    /// Coarse hypotheses tried.
    pub hypotheses: usize,
}

/// An even subsample of at most `n` points (every k-th, from the first).
fn subsample(points: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    let step = points.len().div_ceil(n.max(1)).max(1);
    points.iter().step_by(step).copied().collect()
}

/// Share of `points` within `thr` of the design after `pose`.
fn score_of(model: &DeviationModel, points: &[Point3<f64>], pose: &Isometry3<f64>, thr: f64) -> f64 {
    use rayon::prelude::*;
    let fit = points
        .par_iter()
        .filter(|p| model.closest_point(&(pose * *p), thr).is_some_and(|c| c.distance.abs() <= thr))
        .count();
    fit as f64 / points.len().max(1) as f64
}

/// Registers `points` (mm, scan frame) on the design of `model` with no initial guess; see the
/// module doc. `design` holds the coarse stage's samples of the same design.
///
/// # Errors
/// [`Error::InvalidParam`] for bad parameters; [`Error::TooFewPoints`] or
/// [`Error::InvalidInput`] for a scan too small or not finite; [`Error::Cancelled`]. A scan that
/// matches nothing is no error: the verdict is [`Verdict::Failed`].
pub fn align(
    model: &DeviationModel,
    design: &DesignSamples,
    points: &[Point3<f64>],
    params: &AlignParams,
    progress: &Progress,
) -> Result<Alignment> {
    params.validate()?;
    let voxel = design.voxel;
    let thr = params.score_distance * voxel;
    let few = subsample(points, params.refine_points);
    // The scan's samples serve both RANSAC runs (the second only after a local optimum).
    let scan = match design.scan_samples(points, progress) {
        Ok(s) => Some(s),
        Err(Error::InvalidInput { .. }) => None,
        Err(e) => return Err(e),
    };
    let ransac = |p: &CoarseParams| -> Result<Vec<Hypothesis>> {
        match scan.as_ref().map(|s| coarse_samples_with(design, p, s, progress)) {
            Some(Ok(h)) => Ok(h),
            None | Some(Err(Error::InvalidInput { .. })) => Ok(Vec::new()),
            Some(Err(e)) => Err(e),
        }
    };
    // The second RANSAC, longer and with other draws: after a first that found nothing, or a
    // local optimum (below).
    let mut longer = Some(CoarseParams {
        iterations: LONGER_RANSAC * design.params().iterations,
        seed: design.params().seed.wrapping_add(1),
        ..design.params().clone()
    });
    let mut hypotheses = ransac(design.params())?;
    if let Some(p) = longer.take_if(|_| hypotheses.is_empty()) {
        hypotheses = ransac(&p)?;
    }
    let (from_cylinder, cylinder) = primitive_hypotheses(model.design(), &few, voxel, progress)?;
    hypotheses.extend(from_cylinder);
    if hypotheses.is_empty() {
        return Ok(failed("no pose found: the scan matches no part of the design (descriptors or primitives)".into()));
    }
    let refine = IcpParams {
        max_iterations: params.refine_iterations,
        max_distance: 3.0 * voxel,
        angle_tolerance_deg: 1e-4,
        translation_tolerance: 1e-4 * voxel,
        ..params.icp.clone()
    };
    let centre = super::coarse::centroid(&few);
    let distinct_poses = refined_poses(model, &few, &hypotheses, &refine, thr, &centre, voxel, progress)?;
    let Some(best) = distinct_poses.first().cloned() else {
        return Ok(failed("ICP found the design from none of the coarse poses".into()));
    };
    let mut alternatives: Vec<Alternative> = distinct_poses.into_iter().skip(1).collect();
    let mut a = match finish(model, points, &best.pose, voxel, params, progress)? {
        Ok(a) => a,
        Err(reason) => return Ok(failed(reason)),
    };
    // Most of the scan near the design but too little of it at the noise, with every motion
    // observed: a local optimum (a face slid along a row of holes, a part turned a few degrees),
    // which on a large scan with many alike features can be all the first RANSAC found. The
    // second one's best pose stands if it fits more points at the finer of the two noises.
    let local_optimum = a.verdict == Verdict::Ambiguous && a.icp.weak.is_empty() && a.fit < params.min_fit;
    if let Some(longer) = longer.filter(|_| local_optimum) {
        let more = refined_poses(model, &few, &ransac(&longer)?, &refine, thr, &centre, voxel, progress)?;
        if let Some(first) = more.first() {
            if let Ok(b) = finish(model, points, &first.pose, voxel, params, progress)? {
                let d = a.fit_distance.min(b.fit_distance);
                if score_of(model, &few, &b.pose, d) > score_of(model, &few, &a.pose, d) {
                    let before = Alternative { pose: a.pose, score: a.score, fit: a.fit, rms: a.icp.rms };
                    alternatives = more.into_iter().skip(1).chain(alternatives).chain([before]).collect();
                    a = b;
                }
            }
        }
    }
    // Rivals are judged at the noise of the result (3 robust σ of its residuals), where a
    // local optimum a few degrees off, which still puts most points within a voxel, falls away
    // and a symmetric twin does not. A close contender gets the same full ICP as the result
    // before the comparison.
    let best_fit = a.fit;
    for alt in &mut alternatives {
        progress.check()?;
        alt.fit = score_of(model, &few, &alt.pose, a.fit_distance);
        if alt.fit >= 0.75 * params.ambiguity * best_fit {
            if let Ok(r) = icp(model, &few, &alt.pose, &params.icp, &progress.child()) {
                (alt.pose, alt.rms) = (r.pose, r.rms);
                alt.score = score_of(model, &few, &r.pose, thr);
                alt.fit = score_of(model, &few, &r.pose, a.fit_distance);
            }
        }
    }
    alternatives.retain(|x| distinct(&x.pose, &a.pose, &centre, voxel));
    let rivals: Vec<&Alternative> = alternatives.iter().filter(|x| x.fit >= params.ambiguity * best_fit).collect();
    if a.verdict == Verdict::Success && !rivals.is_empty() {
        a.verdict = Verdict::Ambiguous;
        a.reason = format!(
            "{} other pose(s) fit nearly as well ({} of the points within {:.3} mm against {:.3}): the part may be symmetric",
            rivals.len(),
            rivals.iter().map(|x| format!("{:.3}", x.fit)).collect::<Vec<_>>().join(", "),
            a.fit_distance,
            best_fit
        );
    }
    a.alternatives = alternatives;
    a.hypotheses = hypotheses.len();
    if let Some(c) = cylinder.and_then(|fit| axis_from_cylinder(model, points, &a, &fit, voxel)) {
        let tilt = (a.pose.rotation.inverse() * c.pose.rotation).angle().to_degrees();
        let all = subsample(points, params.max_points);
        let at = evaluate_at(model, &all, &c.pose, &params.icp);
        a.pose = c.pose;
        a.score = score_of(model, &all, &c.pose, thr);
        (a.icp.pose, a.icp.rms, a.icp.overlap, a.icp.face_residuals) = (c.pose, at.rms, at.overlap, at.face_residuals);
        a.icp.weak = c.weak;
        a.reason = format!(
            "the scan is one cylinder: it does not fix {}: {}; its axis comes from a cylinder fit of the scan (radius {:.3} mm, the design's {:.3} mm; {tilt:.3}° from the rigid fit)",
            if a.icp.weak.len() == 2 { "the spin about its axis nor the slide along it" } else { "the spin about its axis" },
            describe(&a.icp.weak),
            c.fit.radius,
            c.design_radius
        );
    }
    Ok(a)
}

/// ICP from `initial` (a pose picked or known, no coarse stage) and the verdict on its result:
/// failed or ambiguous as for [`align`], without alternatives.
///
/// # Errors
/// As [`icp`], except that a scan that finds no design is a [`Verdict::Failed`].
pub fn align_from(
    model: &DeviationModel,
    points: &[Point3<f64>],
    initial: &Isometry3<f64>,
    params: &AlignParams,
    progress: &Progress,
) -> Result<Alignment> {
    params.validate()?;
    let voxel = if params.coarse.voxel > 0.0 { params.coarse.voxel } else { design_diagonal(model.design())? / 50.0 };
    Ok(finish(model, points, initial, voxel, params, progress)?.unwrap_or_else(failed))
}

/// Each hypothesis refined by ICP on `few` and scored; the distinct ones, best first.
#[allow(clippy::too_many_arguments)]
fn refined_poses(
    model: &DeviationModel,
    few: &[Point3<f64>],
    hypotheses: &[Hypothesis],
    refine: &IcpParams,
    thr: f64,
    centre: &Point3<f64>,
    voxel: f64,
    progress: &Progress,
) -> Result<Vec<Alternative>> {
    let mut refined: Vec<Alternative> = Vec::new();
    for h in hypotheses {
        progress.check()?;
        let Ok(r) = icp(model, few, &h.pose, refine, &progress.child()) else { continue };
        refined.push(Alternative { score: score_of(model, few, &r.pose, thr), fit: 0.0, pose: r.pose, rms: r.rms });
    }
    refined.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out: Vec<Alternative> = Vec::new();
    for a in refined {
        if out.iter().all(|d| distinct(&d.pose, &a.pose, centre, voxel)) {
            out.push(a);
        }
    }
    Ok(out)
}

/// The final ICP on up to `max_points` points and the verdict from its score and weak motions;
/// `Err(reason)` when ICP finds too little of the design.
fn finish(
    model: &DeviationModel,
    points: &[Point3<f64>],
    initial: &Isometry3<f64>,
    voxel: f64,
    params: &AlignParams,
    progress: &Progress,
) -> Result<std::result::Result<Alignment, String>> {
    let thr = params.score_distance * voxel;
    let all = subsample(points, params.max_points);
    let fine = match icp(model, &all, initial, &params.icp, progress) {
        Ok(r) => r,
        Err(Error::InvalidInput { msg, .. }) => return Ok(Err(msg)),
        Err(e) => return Err(e),
    };
    let score = score_of(model, &all, &fine.pose, thr);
    // The fit at the result's own noise (3 robust σ of its residuals): a wrong pose that still
    // puts most of the scan near the design (a part turned 180° about a near-symmetry) leaves
    // a good share of it far outside that.
    let fit_distance = (3.0 * fine.iterations.last().map_or(params.icp.min_scale, |i| i.scale)).max(1e-3 * voxel);
    let fit = score_of(model, &subsample(points, params.refine_points), &fine.pose, fit_distance);
    let (verdict, reason) = if score < params.min_score {
        (
            Verdict::Failed,
            format!(
                "only {:.0} % of the scan lies within {thr:.3} mm of the design at the best pose (at least {:.0} % expected)",
                100.0 * score,
                100.0 * params.min_score
            ),
        )
    } else if !fine.weak.is_empty() {
        (
            Verdict::Ambiguous,
            format!("the scan does not fix {} degree(s) of freedom: {}", fine.weak.len(), describe(&fine.weak)),
        )
    } else if fit < params.min_fit {
        (
            Verdict::Ambiguous,
            format!(
                "only {:.0} % of the scan lies within {fit_distance:.3} mm (3 robust sigma) of the design: the pose may be wrong, or the scan holds much that is not the part",
                100.0 * fit
            ),
        )
    } else {
        (
            Verdict::Success,
            format!("{:.1} % of the scan within {thr:.3} mm of the design; RMS {:.4} mm", 100.0 * score, fine.rms),
        )
    };
    Ok(Ok(Alignment {
        verdict,
        reason,
        pose: fine.pose,
        score,
        score_distance: thr,
        fit,
        fit_distance,
        icp: fine,
        alternatives: Vec::new(),
        hypotheses: 0,
    }))
}

/// Poses from a cylinder fitted to the scan, when most of it is one (see [`super::primitive`]).
fn primitive_hypotheses(
    design: &crate::design::Design,
    few: &[Point3<f64>],
    voxel: f64,
    progress: &Progress,
) -> Result<(Vec<Hypothesis>, Option<CylinderFit>)> {
    use crate::local::{estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Orientation};
    if few.len() < 32 {
        return Ok((Vec::new(), None));
    }
    let nb = Neighbourhoods::build(few, &NeighbourParams::default(), progress)?;
    let params = NormalParams { orientation: Orientation::None, ..Default::default() };
    let normals = estimate_normals(few, &nb, &params, progress)?.normals;
    let Some(fit) = fit_cylinder(few, &normals, 0.25 * voxel, 7) else { return Ok((Vec::new(), None)) };
    if fit.inliers < 0.6 {
        return Ok((Vec::new(), None));
    }
    let tol = (0.05 * fit.radius).max(0.5 * voxel);
    let poses = cylinder_poses(design, few, &fit, tol)
        .into_iter()
        .map(|pose| Hypothesis { pose, fitness: 0.0, inliers: 0, flipped: false })
        .collect();
    Ok((poses, Some(fit)))
}

/// A scan that is one cylinder, put on a design cylinder by its own axis.
struct CylinderAxis {
    pose: Isometry3<f64>,
    fit: CylinderFit,
    design_radius: f64,
    /// The motions left free: the spin, and the slide when the scan is shorter than the face.
    weak: Vec<WeakMotion>,
}

/// For a scan that is one cylinder and leaves the spin about it free: the pose whose axis is
/// the scan's own least-squares cylinder axis (radius free) put on the axis of the design face
/// most of the scan lies on, keeping the ICP pose's spin and slide. With the design's radius
/// held, as in ICP, a part a little larger or smaller than designed is fitted by tilting the
/// axis (3° on the real pawn, whose band is 0.23 mm larger in radius) and by sliding its edge
/// onto the next face; the free fit is not. The slide is free when the scan's length along the
/// axis is shorter than the face's by more than a quarter voxel.
fn axis_from_cylinder(
    model: &DeviationModel,
    points: &[Point3<f64>],
    a: &Alignment,
    fit: &CylinderFit,
    voxel: f64,
) -> Option<CylinderAxis> {
    let mapped = a.pose.rotation * fit.axis;
    let spins = a.icp.weak.iter().any(|w| w.axis_point.is_some() && w.direction.cross(&mapped).norm() < 0.2);
    if !spins {
        return None;
    }
    let face = a.icp.face_residuals.iter().max_by_key(|f| f.count)?;
    let crate::design::SurfaceKind::Cylinder { frame, radius } = &model.design().faces[face.face].kind else {
        return None;
    };
    let pts = subsample(points, 50_000);
    let refined = refine_cylinder(&pts, fit, 0.25 * voxel, 30);
    let z = frame.z.normalize();
    let m = a.pose.rotation * refined.axis;
    let target = if m.dot(&z) >= 0.0 { z } else { -z };
    let fix = nalgebra::UnitQuaternion::rotation_between(&m, &target)?;
    let rotation = fix * a.pose.rotation;
    // Keep the slide: the refined axis point goes where the ICP pose puts it along the axis.
    let q = a.pose * refined.point;
    let on_axis = frame.origin + z * z.dot(&(q - frame.origin));
    let t = on_axis.coords - rotation * refined.point.coords;
    let pose = Isometry3::from_parts(nalgebra::Translation3::from(t), rotation);
    // Lengths along the axis: the scan's points on the cylinder, and the face's tessellation.
    let extent =
        |v: &mut dyn Iterator<Item = f64>| v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
    let tol = 0.25 * voxel;
    let (sl, sh) = extent(
        &mut pts
            .iter()
            .filter(|p| ((*p - refined.point).cross(&refined.axis).norm() - refined.radius).abs() < tol)
            .map(|p| refined.axis.dot(&(p - refined.point))),
    );
    let mesh = model.design().faces[face.face].mesh.as_ref()?;
    let (fl, fh) = extent(&mut mesh.vertices.iter().map(|v| z.dot(&(v - frame.origin))));
    let mut weak =
        vec![WeakMotion { direction: z, axis_point: Some(frame.origin), pitch: 0.0, ratio: 0.0, support: 0.0 }];
    if (fh - fl) - (sh - sl) > tol {
        weak.push(WeakMotion { direction: z, axis_point: None, pitch: 0.0, ratio: 0.0, support: 0.0 });
    }
    Some(CylinderAxis { pose, fit: refined, design_radius: *radius, weak })
}

/// Builds the design's samples with `params.coarse`, then [`align`].
///
/// # Errors
/// As [`DesignSamples::new`] and [`align`].
pub fn align_to_design(
    model: &DeviationModel,
    points: &[Point3<f64>],
    params: &AlignParams,
    progress: &Progress,
) -> Result<Alignment> {
    let design = DesignSamples::new(model.design(), &params.coarse, progress)?;
    align(model, &design, points, params, progress)
}

fn describe(weak: &[WeakMotion]) -> String {
    weak.iter()
        .map(|w| {
            let d = w.direction;
            match w.axis_point {
                Some(p) => format!(
                    "rotation about the axis ({:.4}, {:.4}, {:.4}) through ({:.2}, {:.2}, {:.2})",
                    d.x, d.y, d.z, p.x, p.y, p.z
                ),
                None => format!("translation along ({:.4}, {:.4}, {:.4})", d.x, d.y, d.z),
            }
        })
        .collect::<Vec<_>>()
        .join("; ")
}

fn failed(reason: String) -> Alignment {
    Alignment {
        verdict: Verdict::Failed,
        reason,
        pose: Isometry3::identity(),
        score: 0.0,
        score_distance: 0.0,
        fit: 0.0,
        fit_distance: 0.0,
        icp: IcpResult {
            pose: Isometry3::identity(),
            rms: f64::NAN,
            overlap: 0.0,
            converged: false,
            iterations: Vec::new(),
            face_residuals: Vec::new(),
            weak: Vec::new(),
        },
        alternatives: Vec::new(),
        hypotheses: 0,
    }
}
