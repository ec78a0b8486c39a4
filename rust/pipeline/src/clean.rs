//! Cleaning and local geometry of the scan: the filter stack with the spacing its radius comes
//! from, then on request PCA normals and mean-shift smoothing on one neighbourhood graph.
use std::time::Instant;

use asbuilt_core::clean::{clean_with_spacing, mean_shift, CleanParams, Filter, MeanShift, MeanShiftParams, Reason, Selection};
use asbuilt_core::local::{check_points, estimate_normals, NeighbourParams, Neighbourhoods, NormalParams, Normals};
use asbuilt_core::Progress;
use nalgebra::{Point3, Vector3};

use crate::{Job, Result};

/// What [`clean_scan`] kept and measured.
#[derive(Clone, Debug)]
pub struct CleanRun {
    /// Kept indices and the reason each other point went.
    pub selection: Selection,
    /// The spacing the stack derives its radius from (mm; 90th percentile of the
    /// nearest-neighbour distances of the finite input).
    pub spacing: f64,
    /// The radius of the radius-based steps (mm), None without one.
    pub radius: Option<f64>,
    /// Seconds of the spacing and of the filters.
    pub seconds_spacing: f64,
    /// See `seconds_spacing`.
    pub seconds_clean: f64,
}

/// Runs the filter stack `params` on `points` (mm), with the spacing and radius it used (the
/// spacing measured once, for the report and the stack).
///
/// # Errors
/// [`asbuilt_core::Error::InvalidParam`] from [`CleanParams::validate`]; the filters' errors;
/// a cancelled run.
pub fn clean_scan(points: &[Point3<f64>], params: &CleanParams, progress: &Progress) -> Result<CleanRun> {
    params.validate()?;
    let t = Instant::now();
    let finite: Vec<Point3<f64>> = points.iter().copied().filter(|p| p.iter().all(|c| c.is_finite())).collect();
    let spacing = asbuilt_core::clean::radius_spacing(&finite, progress)?;
    drop(finite);
    let seconds_spacing = t.elapsed().as_secs_f64();
    let uses_radius = params.steps.iter().any(|s| matches!(s, Filter::Radius(_) | Filter::Clusters(_)));
    let radius = uses_radius.then(|| params.radius.unwrap_or(params.radius_factor * spacing));
    let t = Instant::now();
    let selection = clean_with_spacing(points, params, Some(spacing), progress)?;
    Ok(CleanRun { selection, spacing, radius, seconds_spacing, seconds_clean: t.elapsed().as_secs_f64() })
}

/// Removed-point counts per reason name (every reason, zeros included).
pub fn removed_counts(sel: &Selection) -> serde_json::Map<String, serde_json::Value> {
    Reason::ALL.iter().map(|&r| (r.name().to_string(), serde_json::json!(sel.removed_for(r)))).collect()
}

/// What [`estimate_scan_normals`] computed.
#[derive(Clone, Debug)]
pub struct ScanNormals {
    /// Normals, curvature, degenerate flags.
    pub normals: Normals,
    /// The mean-shift smoothing when asked for.
    pub mean_shift: Option<MeanShift>,
    /// Seconds of the neighbourhoods and normals, and of the smoothing.
    pub seconds_normals: f64,
    /// See `seconds_normals`.
    pub seconds_shift: Option<f64>,
}

/// PCA normals of `points` (mm) and, with `shift`, mean-shift smoothing along them, on one
/// neighbourhood graph of the larger of the two `k`.
///
/// # Errors
/// Invalid parameters (named), non-finite points, a cancelled run.
pub fn estimate_scan_normals(
    points: &[Point3<f64>],
    params: &NormalParams,
    shift: Option<&MeanShiftParams>,
    progress: &Progress,
) -> Result<ScanNormals> {
    params.validate()?;
    check_points(points)?;
    let t = Instant::now();
    let k = shift.map_or(params.k, |m| params.k.max(m.k));
    let nb = Neighbourhoods::build(points, &NeighbourParams { k, radius: None }, progress)?;
    let normals = estimate_normals(points, &nb, params, progress)?;
    let seconds_normals = t.elapsed().as_secs_f64();
    let Some(msp) = shift else {
        return Ok(ScanNormals { normals, mean_shift: None, seconds_normals, seconds_shift: None });
    };
    let t = Instant::now();
    let ms = mean_shift(points, &normals.normals, &nb, msp, progress)?;
    Ok(ScanNormals { normals, mean_shift: Some(ms), seconds_normals, seconds_shift: Some(t.elapsed().as_secs_f64()) })
}

/// Mean-shift smoothing (seed 000 eq. 1–2) of `points` with their `normals`, on the
/// neighbourhoods of `params.k`.
///
/// # Errors
/// Invalid parameters, non-finite points, a cancelled run.
pub fn mean_shift_scan(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    params: &MeanShiftParams,
    progress: &Progress,
) -> Result<MeanShift> {
    params.validate()?;
    check_points(points)?;
    let nb = Neighbourhoods::build(points, &NeighbourParams { k: params.k, radius: None }, progress)?;
    Ok(mean_shift(points, normals, &nb, params, progress)?)
}

impl Job<'_> {
    /// Cleans the job's scan with `params`: the scan becomes the kept points (with their
    /// attributes).
    ///
    /// # Errors
    /// As [`clean_scan`]; no scan.
    pub fn clean(&mut self, params: &CleanParams, progress: &Progress) -> Result<CleanRun> {
        let run = clean_scan(&self.scan_ref()?.cloud.points, params, progress)?;
        let kept = run.selection.apply(&self.scan_ref()?.cloud);
        self.replace_cloud(kept)?;
        Ok(run)
    }

    /// Estimates the scan's normals (and, with `shift`, smooths it along them): the scan then
    /// carries the normals (and the smoothed points).
    ///
    /// # Errors
    /// As [`estimate_scan_normals`]; no scan.
    pub fn estimate_normals(
        &mut self,
        params: &NormalParams,
        shift: Option<&MeanShiftParams>,
        progress: &Progress,
    ) -> Result<ScanNormals> {
        let out = estimate_scan_normals(&self.scan_ref()?.cloud.points, params, shift, progress)?;
        let mut cloud = self.scan_ref()?.cloud.clone();
        if let Some(ms) = &out.mean_shift {
            cloud.points = ms.points.clone();
        }
        cloud.normals = Some(out.normals.normals.clone());
        self.replace_cloud(cloud)?;
        Ok(out)
    }
}
