//! Station to station: sphere targets and the join of several stations into one frame.
use asbuilt_core::register::{JoinParams, SphereParams};
use nalgebra::{Isometry3, Point3};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;

use crate::cloud::rows3;
use crate::errors::{run, Failure};
use crate::progress::{shared, PyProgress};

fn points(name: &str, a: &PyReadonlyArray2<'_, f64>) -> Result<Vec<Point3<f64>>, Failure> {
    Ok(rows3(name, a, None)?.into_iter().map(Point3::from).collect())
}

/// Sphere targets of a known radius in `points` ((N, 3) mm, one station). `params_json` is a
/// `SphereParams` (`radius` required). Returns the spheres as JSON (centre, rms, points, band,
/// cap_deg), most inliers first.
#[pyfunction]
#[pyo3(signature = (points, params_json, progress=None))]
pub fn detect_spheres<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'py, f64>,
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let pts = self::points("points", &points)?;
    let params: SphereParams =
        serde_json::from_str(&params_json).map_err(|e| Failure::Input(format!("sphere parameters: {e}")))?;
    let progress = shared(progress);
    run(py, move || {
        let s = asbuilt_core::register::detect_spheres(&pts, &params, &progress)?;
        serde_json::to_string(&s).map_err(|e| Failure::Internal(e.to_string()))
    })
}

/// Joins `stations` (a list of (N, 3) mm arrays, each in its own frame) into station 0's frame.
/// `poses`, when given, holds one row-major 4x4 (16 numbers) starting pose per station.
/// `params_json` is a `JoinParams`. Returns the `JoinResult` as JSON (poses row-major, stations,
/// edges, targets, verdict).
#[pyfunction]
#[pyo3(signature = (stations, poses, params_json, progress=None))]
pub fn join_stations<'py>(
    py: Python<'py>,
    stations: Vec<PyReadonlyArray2<'py, f64>>,
    poses: Option<Vec<Vec<f64>>>,
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let pts: Vec<Vec<Point3<f64>>> = stations
        .iter()
        .enumerate()
        .map(|(k, a)| self::points(&format!("stations[{k}]"), a))
        .collect::<Result<_, _>>()?;
    let initial: Option<Vec<Isometry3<f64>>> = match poses {
        None => None,
        Some(v) => Some(
            v.iter()
                .enumerate()
                .map(|(k, m)| {
                    let m: [f64; 16] = m
                        .as_slice()
                        .try_into()
                        .map_err(|_| Failure::Input(format!("poses[{k}]: {} numbers, expected 16 (a 4x4 matrix)", m.len())))?;
                    asbuilt_core::transform::from_row_major(&m).map_err(|e| Failure::Input(format!("poses[{k}]: {e}")))
                })
                .collect::<Result<_, Failure>>()?,
        ),
    };
    let params: JoinParams =
        serde_json::from_str(&params_json).map_err(|e| Failure::Input(format!("join parameters: {e}")))?;
    let progress = shared(progress);
    run(py, move || {
        let parts: Vec<&[Point3<f64>]> = pts.iter().map(|p| p.as_slice()).collect();
        let r = asbuilt_core::register::join_stations(&parts, initial.as_deref(), &params, &progress)?;
        serde_json::to_string(&r).map_err(|e| Failure::Internal(e.to_string()))
    })
}
