//! Inspection: exact deviations of a scan from a design, statistics, colours, report folder.
use std::path::PathBuf;

use asbuilt_core::cloud::PointCloud;
use asbuilt_core::deviation::{Location, NO_FACE};
use asbuilt_core::report::{InputFile, Provenance, ReportParams};
use asbuilt_pipeline::{InspectParams, Job};
use nalgebra::{Point3, Vector3};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::Deserialize;

use crate::cloud::rows3;
use crate::errors::{run, Failure, Fallible};
use crate::progress::{shared, PyProgress};
use crate::shape::parse_brep;

/// What the report needs beyond the measurements.
#[derive(Deserialize, Default)]
#[serde(default)]
struct ReportRequest {
    title: String,
    /// `(role, path)` of the input files to hash.
    inputs: Vec<(String, PathBuf)>,
    params: ReportParams,
}

/// The cloud of `pts` (source frame less `shift`) with its shift.
fn shifted_cloud(pts: Vec<Vector3<f64>>, shift: [f64; 3]) -> PointCloud {
    let mut cloud = PointCloud::new(pts.into_iter().map(Point3::from).collect());
    cloud.global_shift = Vector3::from(shift);
    cloud
}

/// The common body of the design-and-scan calls: parses `params_json` (naming `what` when it
/// is bad), runs `f` on the BREP and the shifted cloud off the GIL and returns what it returns.
fn with_design_and_cloud<P, T, F>(
    py: Python<'_>,
    brep: String,
    points: &PyReadonlyArray2<'_, f64>,
    shift: [f64; 3],
    params_json: &str,
    what: &str,
    f: F,
) -> PyResult<T>
where
    P: serde::de::DeserializeOwned + Send,
    T: Send,
    F: FnOnce(&asbuilt_occt::Shape, &PointCloud, &P) -> Fallible<T> + Send,
{
    let pts = rows3("points", points, None)?;
    let params: P = serde_json::from_str(params_json).map_err(|e| Failure::Input(format!("{what}: {e}")))?;
    run(py, move || f(&parse_brep(&brep)?, &shifted_cloud(pts, shift), &params))
}

/// [`with_design_and_cloud`] for the calls whose result goes back as JSON.
fn design_and_cloud_json<P, R, F>(
    py: Python<'_>,
    brep: String,
    points: &PyReadonlyArray2<'_, f64>,
    shift: [f64; 3],
    params_json: &str,
    what: &str,
    f: F,
) -> PyResult<String>
where
    P: serde::de::DeserializeOwned + Send,
    R: serde::Serialize,
    F: FnOnce(&asbuilt_occt::Shape, &PointCloud, &P) -> Result<R, asbuilt_pipeline::Error> + Send,
{
    with_design_and_cloud(py, brep, points, shift, params_json, what, move |shape, cloud, params: &P| {
        let r = f(shape, cloud, params)?;
        serde_json::to_string(&r).map_err(|e| Failure::Internal(e.to_string()))
    })
}

/// Inspects the BREP `brep` against `points` ((N, 3) mm, source frame less `shift`).
///
/// `params_json` is an `InspectParams` (deviation, stats, pose, scale, ...). With `report_dir`,
/// the report folder is written (`report_json`: `title`, `inputs` [(role, path)], `params`).
/// Returns a dict: `distance` (N,), `face` (N,) int64 (−1 no data), `foot` (N, 3), `uv` (N, 2),
/// `location` (N,) int8 (0 no data, 1 face, 2 edge, 3 vertex), `colors` (N, 3) uint8,
/// `stats_json`, `scale_json`, `report_json` (the files written, or None).
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, report_dir=None, report_json=None, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn inspect<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    report_dir: Option<PathBuf>,
    report_json: Option<String>,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<Bound<'py, PyDict>> {
    let pts = rows3("points", &points, None)?;
    let params: InspectParams =
        serde_json::from_str(&params_json).map_err(|e| Failure::Input(format!("inspect parameters: {e}")))?;
    let request: ReportRequest = match &report_json {
        Some(j) => serde_json::from_str(j).map_err(|e| Failure::Input(format!("report options: {e}")))?,
        None => ReportRequest::default(),
    };
    let progress = shared(progress);
    let (r, files) = run(py, move || {
        params.validate()?;
        let shape = parse_brep(&brep)?;
        let mut job = Job::new(&shape, &params.job_options())?;
        job.set_scan(shifted_cloud(pts, shift), Vec::new());
        let r = job.inspect(&params, &progress)?;
        let files = match report_dir {
            Some(dir) => {
                let inputs =
                    request.inputs.iter().map(|(role, p)| InputFile::hash(role, p)).collect::<Result<Vec<_>, _>>()?;
                let provenance = Provenance::now(inputs, serde_json::to_value(&params).unwrap_or_default());
                Some(job.write_report(&dir, &r, request.title.clone(), provenance, &request.params)?)
            }
            None => None,
        };
        Ok((r, files))
    })?;
    inspection_dict(py, &r, files)
}

/// The dict [`inspect`] returns: per-point arrays, then the JSON of the statistics, scale,
/// legend, report files, sections and band, and the reader's warnings.
fn inspection_dict<'py>(
    py: Python<'py>,
    r: &asbuilt_pipeline::Inspection,
    files: Option<asbuilt_core::report::ReportFiles>,
) -> PyResult<Bound<'py, PyDict>> {
    let n = r.points.len();
    let dev = &r.deviations;
    let d = PyDict::new(py);
    d.set_item("distance", Array1::from_vec(dev.distance.clone()).into_pyarray(py))?;
    let face: Vec<i64> = dev.face.iter().map(|&f| if f == NO_FACE { -1 } else { f as i64 }).collect();
    d.set_item("face", Array1::from_vec(face).into_pyarray(py))?;
    let foot: Vec<f64> = dev.foot.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let uv: Vec<f64> = dev.uv.iter().flat_map(|u| *u).collect();
    let shape_err = |e: numpy::ndarray::ShapeError| PyErr::from(Failure::Internal(e.to_string()));
    d.set_item("foot", Array2::from_shape_vec((n, 3), foot).map_err(shape_err)?.into_pyarray(py))?;
    d.set_item("uv", Array2::from_shape_vec((n, 2), uv).map_err(shape_err)?.into_pyarray(py))?;
    let loc: Vec<i8> = dev
        .location
        .iter()
        .map(|l| match l {
            None => 0,
            Some(Location::Face) => 1,
            Some(Location::Edge(_)) => 2,
            Some(Location::Vertex(_)) => 3,
        })
        .collect();
    d.set_item("location", Array1::from_vec(loc).into_pyarray(py))?;
    let colors: Vec<u8> = r.scale.colors(&dev.distance).into_iter().flatten().collect();
    d.set_item("colors", Array2::from_shape_vec((n, 3), colors).map_err(shape_err)?.into_pyarray(py))?;
    let js = |v: serde_json::Result<String>| v.map_err(|e| PyErr::from(Failure::Internal(e.to_string())));
    d.set_item("stats_json", js(serde_json::to_string(&r.stats))?)?;
    d.set_item("scale_json", js(serde_json::to_string(&r.scale))?)?;
    d.set_item("legend_json", js(serde_json::to_string(&r.scale.legend()))?)?;
    d.set_item(
        "report_json",
        files
            .map(|f| serde_json::to_string(&f))
            .transpose()
            .map_err(|e| PyErr::from(Failure::Internal(e.to_string())))?,
    )?;
    d.set_item("sections_json", js(serde_json::to_string(&r.sections))?)?;
    d.set_item("band_json", js(serde_json::to_string(&r.band))?)?;
    d.set_item("warnings", r.warnings.clone())?;
    Ok(d)
}

/// Modeling error both ways of the BREP `brep` against `points` ((N, 3) mm, source frame less
/// `shift`), with `params_json` (an `InspectParams`: pose, deviation.max_distance,
/// mesh_deflection of the tessellation the engine starts from). Returns the `ModelingError` as JSON.
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, progress=None))]
pub fn modeling_error<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let progress = shared(progress);
    design_and_cloud_json(
        py,
        brep,
        &points,
        shift,
        &params_json,
        "parameters",
        move |shape, cloud, params: &InspectParams| asbuilt_pipeline::modeling_error(shape, cloud, params, &progress),
    )
}

/// Fine registration of `points` ((N, 3) mm, source frame less `shift`) on the BREP `brep`:
/// ICP against its exact faces with `params_json` (a `RegisterParams`: initial `pose`, `icp`
/// {max_distance, max_iterations, dof, faces, face_weights, ...}, mesh_deflection). Returns
/// the `IcpResult` as JSON (pose row-major 4x4, rms, overlap, converged, iterations,
/// face_residuals).
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, progress=None))]
pub fn refine_pose<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let progress = shared(progress);
    design_and_cloud_json(
        py,
        brep,
        &points,
        shift,
        &params_json,
        "registration parameters",
        move |shape, cloud, params: &asbuilt_pipeline::RegisterParams| {
            asbuilt_pipeline::refine_pose(shape, cloud, params, &progress)
        },
    )
}

/// Registration of `points` ((N, 3) mm, source frame less `shift`) on the BREP `brep` with no
/// initial guess (coarse FPFH + RANSAC, then ICP on the exact faces) or from `params_json`'s
/// `pose` (an `AlignRequest`: pose, align {coarse, icp, score_distance, min_score, ambiguity,
/// ...}, mesh_deflection). Returns the `Alignment` as JSON (verdict, reason, pose row-major 4x4,
/// score, icp {rms, overlap, face_residuals, weak, iterations}, alternatives).
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, progress=None))]
pub fn register_scan<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let progress = shared(progress);
    design_and_cloud_json(
        py,
        brep,
        &points,
        shift,
        &params_json,
        "registration parameters",
        move |shape, cloud, params: &asbuilt_pipeline::AlignRequest| {
            Ok(asbuilt_pipeline::register_scan(shape, cloud, params, &progress)?.alignment)
        },
    )
}

/// Segmentation of `points` ((N, 3) mm, source frame less `shift`) by the faces of the BREP
/// `brep` with `params_json` (a `SegmentRequest`: pose, segment {max_distance, max_angle_deg,
/// edge_band, k, min_region, min_points}). Returns the `Segmentation` as JSON (face and
/// unassigned reason per point, per-face coverage, spacing, edge_band).
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, progress=None))]
pub fn segment<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<String> {
    let progress = shared(progress);
    design_and_cloud_json(
        py,
        brep,
        &points,
        shift,
        &params_json,
        "segmentation parameters",
        move |shape, cloud, params: &asbuilt_pipeline::SegmentRequest| {
            asbuilt_pipeline::segment_scan(shape, cloud, params, &progress)
        },
    )
}

/// The as-built model of the BREP `brep` from the registered `points` ((N, 3) mm, source frame
/// less `shift`) with `params_json` (a `RebuildRequest`: pose, rebuild {segment, mesh,
/// mesh_spacings, points_per_control, fairing, surface_tolerance, ...}, mesh_deflection,
/// sew_tolerance, modeling_error). Returns `(model_brep, report_json, face)`: the sewn model as
/// a BREP string, its `RebuildReport` as JSON, and per point its design face ((N,) int64, −1
/// none).
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json, progress=None))]
pub fn rebuild_scan<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
    progress: Option<&Bound<'py, PyProgress>>,
) -> PyResult<(String, String, Bound<'py, numpy::PyArray1<i64>>)> {
    let progress = shared(progress);
    let (model, report, face) = with_design_and_cloud(
        py,
        brep,
        &points,
        shift,
        &params_json,
        "rebuild parameters",
        move |shape, cloud, params: &asbuilt_pipeline::RebuildRequest| {
            let built = asbuilt_pipeline::rebuild_scan(shape, cloud, params, &progress)?;
            let report = serde_json::to_string(&built.report).map_err(|e| Failure::Internal(e.to_string()))?;
            Ok((built.shape.to_brep_string()?, report, built.face))
        },
    )?;
    let face: Vec<i64> = face.into_iter().map(i64::from).collect();
    Ok((model, report, Array1::from(face).into_pyarray(py)))
}

/// The rigid pose of point pairs `scan` → `design` ((N, 3) each, N >= 3, mm): a row-major 4x4
/// list and the residual of each pair (mm).
#[pyfunction]
pub fn pose_from_pairs<'py>(
    scan: PyReadonlyArray2<'py, f64>,
    design: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Vec<f64>, Vec<f64>)> {
    let a: Vec<Point3<f64>> = rows3("scan", &scan, None)?.into_iter().map(Point3::from).collect();
    let b: Vec<Point3<f64>> = rows3("design", &design, None)?.into_iter().map(Point3::from).collect();
    let (pose, res) = asbuilt_core::register::pose_from_pairs(&a, &b).map_err(Failure::from)?;
    Ok((asbuilt_core::transform::to_row_major(&pose).to_vec(), res))
}

/// Sections of the BREP `brep` and of `points` ((N, 3) mm, source frame less `shift`) by
/// `params_json`'s `sections` planes (an `InspectParams`: pose, sections, section). Returns
/// the profiles as JSON.
#[pyfunction]
#[pyo3(signature = (brep, points, shift, params_json))]
pub fn sections<'py>(
    py: Python<'py>,
    brep: String,
    points: PyReadonlyArray2<'py, f64>,
    shift: [f64; 3],
    params_json: String,
) -> PyResult<String> {
    let pts = rows3("points", &points, None)?;
    let params: InspectParams =
        serde_json::from_str(&params_json).map_err(|e| Failure::Input(format!("parameters: {e}")))?;
    run(py, move || {
        let shape = parse_brep(&brep)?;
        let cloud = shifted_cloud(pts, shift);
        let pose = asbuilt_pipeline::pose_of(params.pose.as_ref())?;
        let design_pts = asbuilt_pipeline::design_frame_points(&cloud, pose.as_ref());
        let s = asbuilt_pipeline::sections(
            &shape,
            &design_pts,
            &params.sections,
            &params.section,
            asbuilt_pipeline::SECTION_DEFLECTION,
        )?;
        serde_json::to_string(&s).map_err(|e| Failure::Internal(e.to_string()))
    })
}
