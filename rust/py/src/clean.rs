//! Cleaning and local-geometry wrappers: `clean_cloud` (filter stack → per-point reasons),
//! `estimate_normals` and `mean_shift`; numpy arrays in and out, GIL released.
use asbuilt_core::clean::{self, CleanParams, MeanShiftParams, Reason, ShiftMode};
use asbuilt_core::local::{self, ConsistentParams, NormalParams, Orientation};
use nalgebra::{Point3, Vector3};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{run, Failure, Fallible};
use crate::progress::{shared, PyProgress};


fn points_of(name: &str, a: &PyReadonlyArray2<'_, f64>) -> Fallible<Vec<Point3<f64>>> {
    rows(name, a, None).map(|v| v.into_iter().map(Point3::from).collect())
}

fn rows(name: &str, a: &PyReadonlyArray2<'_, f64>, n: Option<usize>) -> Fallible<Vec<Vector3<f64>>> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] != 3 || n.is_some_and(|n| n != shape[0]) {
        return Err(Failure::Input(format!(
            "{name}: expected a float64 array of shape ({}, 3), got {shape:?}",
            n.map_or("N".to_string(), |n| n.to_string())
        )));
    }
    Ok(a.as_array()
        .rows()
        .into_iter()
        .map(|r| Vector3::new(r[0], r[1], r[2]))
        .collect())
}

fn nx3<'py>(py: Python<'py>, v: &[Vector3<f64>]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = v.iter().flat_map(|n| [n.x, n.y, n.z]).collect();
    let a = Array2::from_shape_vec((v.len(), 3), flat)
        .map_err(|e| PyErr::from(Failure::Internal(e.to_string())))?;
    Ok(a.into_pyarray(py).into_any())
}

/// Runs the filter stack `params_json` (CleanParams JSON; None = the default stack) on
/// `points` (N,3) float64 mm.
///
/// Returns `(reasons, reason_names, summary_json)`: `reasons` (N,) uint8, 0 for a kept point
/// and i for `reason_names[i]`; the summary holds `points`, `kept`, `removed` {reason: count},
/// `spacing_mm` (90th percentile of the nearest-neighbour distances of the finite input), `radius_mm` (of the
/// radius-based steps, None without one), `params` (the stack run) and `seconds`.
#[pyfunction]
#[pyo3(signature = (points, params_json=None, progress=None))]
pub fn clean_cloud<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    params_json: Option<&str>,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<(Bound<'py, PyAny>, Vec<String>, String)> {
    let pts = points_of("points", &points)?;
    let params: CleanParams = match params_json {
        None => CleanParams::default(),
        Some(j) => serde_json::from_str(j)
            .map_err(|e| PyErr::from(Failure::Input(format!("clean params: {e}"))))?,
    };
    let progress = shared(progress);
    let (codes, summary) = run(py, move || -> Fallible<(Vec<u8>, String)> {
        let cleaned = asbuilt_pipeline::clean_scan(&pts, &params, &progress)?;
        let sel = &cleaned.selection;
        let codes = reason_codes(sel)?;
        let summary = serde_json::json!({
            "points": sel.len(), "kept": sel.kept_count(), "removed_total": sel.len() - sel.kept_count(),
            "removed": asbuilt_pipeline::removed_counts(sel), "spacing_mm": cleaned.spacing,
            "radius_mm": cleaned.radius, "params": params,
            "seconds": { "spacing": cleaned.seconds_spacing, "clean": cleaned.seconds_clean },
        });
        Ok((codes, summary.to_string()))
    })?;
    let mut names = vec!["kept".to_string()];
    names.extend(Reason::ALL.iter().map(|&r| r.name().to_string()));
    Ok((Array1::from_vec(codes).into_pyarray(py).into_any(), names, summary))
}

/// Per point: 0 kept, i for the i-th of [`Reason::ALL`] (1-based).
fn reason_codes(sel: &clean::Selection) -> Fallible<Vec<u8>> {
    sel.reasons
        .iter()
        .map(|r| match r {
            None => Ok(0u8),
            Some(r) => Reason::ALL
                .iter()
                .position(|x| x == r)
                .map(|i| i as u8 + 1)
                .ok_or_else(|| Failure::Internal(format!("unlisted reason {r:?}"))),
        })
        .collect()
}

/// The default filter stack (`CleanParams::default()`) as JSON.
#[pyfunction]
pub fn default_clean_params() -> PyResult<String> {
    serde_json::to_string(&CleanParams::default()).map_err(|e| PyErr::from(Failure::Internal(e.to_string())))
}

fn parse_orientation(o: &Bound<'_, PyAny>) -> PyResult<Orientation> {
    if o.is_none() {
        return Ok(Orientation::None);
    }
    if let Ok(name) = o.extract::<String>() {
        return match name.replace('-', "_").as_str() {
            "none" => Ok(Orientation::None),
            "mean_neighbour" | "mean_neighbor" => Ok(Orientation::MeanNeighbour),
            "consistent" => Ok(Orientation::Consistent(ConsistentParams::default())),
            other => Err(Failure::Input(format!(
                "orientation = {other:?}: expected \"consistent\", \"mean_neighbour\", \"none\" or a viewpoint (x, y, z) mm"
            ))
            .into()),
        };
    }
    if let Ok(v) = o.extract::<[f64; 3]>() {
        if v.iter().all(|c| c.is_finite()) {
            return Ok(Orientation::Viewpoints(vec![local::Viewpoint { start: 0, end: usize::MAX, origin: v }]));
        }
    }
    // Per station: (start, stop, (x, y, z)), the scanner origin of the points start..stop.
    if let Ok(list) = o.extract::<Vec<(usize, usize, [f64; 3])>>() {
        return Ok(Orientation::Viewpoints(
            list.into_iter().map(|(start, end, origin)| local::Viewpoint { start, end, origin }).collect(),
        ));
    }
    Err(Failure::Input(
        "orientation: expected \"consistent\", \"mean_neighbour\", \"none\", a finite viewpoint (x, y, z) mm or stations [(start, stop, (x, y, z)), ...]".into(),
    )
    .into())
}

/// PCA normals of `points` (N,3) float64 mm over `k` neighbours, oriented by `orientation`
/// ("consistent", "mean_neighbour", "none" or a viewpoint (x, y, z) the normals face).
///
/// Returns `(normals (N,3) float64 unit, curvature (N,) float64 surface variation,
/// degenerate (N,) bool)`.
#[pyfunction]
#[pyo3(signature = (points, k=20, orientation=None, smoothing_passes=1, progress=None))]
pub fn estimate_normals<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    k: usize,
    orientation: Option<&Bound<'py, PyAny>>,
    smoothing_passes: usize,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let pts = points_of("points", &points)?;
    let orientation = match orientation {
        None => NormalParams::default().orientation,
        Some(o) => parse_orientation(o)?,
    };
    let params = NormalParams { k, orientation, smoothing_passes, ..Default::default() };
    let progress = shared(progress);
    let out = run(py, move || -> Fallible<local::Normals> {
        Ok(asbuilt_pipeline::estimate_scan_normals(&pts, &params, None, &progress)?.normals)
    })?;
    Ok((
        nx3(py, &out.normals)?,
        Array1::from_vec(out.curvature).into_pyarray(py).into_any(),
        Array1::from_vec(out.degenerate).into_pyarray(py).into_any(),
    ))
}

/// Mean-shift denoising (seed 000 eq. 1–2) of `points` (N,3) with their `normals` (N,3).
///
/// `mode` "normal" (default: each point moves only along its normal) or "literal";
/// `spatial_bandwidth` None = per point, the median distance to its k neighbours;
/// `feature_shift_factor` (default 1; None: no such cap): at a sharp feature (neighbours'
/// normals mostly disagreeing with the point's, neighbours far off its plane) a point moves at
/// most this many noise σ.
/// Returns `(points (N,3) float64, summary dict {iterations, unconverged, max_shift_mm,
/// capped, shift_cap_mm, feature_points, feature_cap_mm})`.
#[pyfunction]
#[pyo3(signature = (points, normals, k=20, normal_bandwidth=0.3, spatial_bandwidth=None, mode="normal", epsilon=1e-4, max_iterations=20, oriented=false, feature_shift_factor=Some(1.0), progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn mean_shift<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    normals: PyReadonlyArray2<'py, f64>,
    k: usize,
    normal_bandwidth: f64,
    spatial_bandwidth: Option<f64>,
    mode: &str,
    epsilon: f64,
    max_iterations: usize,
    oriented: bool,
    feature_shift_factor: Option<f64>,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let pts = points_of("points", &points)?;
    let nrm = rows("normals", &normals, Some(pts.len()))?;
    let mode = match mode {
        "normal" => ShiftMode::Normal,
        "literal" => ShiftMode::Literal,
        other => {
            return Err(Failure::Input(format!(
                "mode = {other:?}: expected \"normal\" or \"literal\""
            ))
            .into())
        }
    };
    let params = MeanShiftParams {
        k,
        normal_bandwidth,
        spatial_bandwidth,
        mode,
        epsilon,
        max_iterations,
        oriented,
        feature_shift_factor,
        ..Default::default()
    };
    let progress = shared(progress);
    let out = run(py, move || -> Fallible<clean::MeanShift> {
        Ok(asbuilt_pipeline::mean_shift_scan(&pts, &nrm, &params, &progress)?)
    })?;
    let moved: Vec<Vector3<f64>> = out.points.iter().map(|p| p.coords).collect();
    let d = PyDict::new(py);
    d.set_item("iterations", out.iterations)?;
    d.set_item("unconverged", out.unconverged)?;
    d.set_item("max_shift_mm", out.max_shift)?;
    d.set_item("capped", out.capped)?;
    d.set_item("shift_cap_mm", if out.shift_cap.is_finite() { Some(out.shift_cap) } else { None })?;
    d.set_item("feature_points", out.feature_points)?;
    d.set_item("feature_cap_mm", if out.feature_cap.is_finite() { Some(out.feature_cap) } else { None })?;
    Ok((nx3(py, &moved)?, d))
}
