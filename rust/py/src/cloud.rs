//! Point-cloud I/O wrappers: `read_cloud` and `write_cloud`, numpy arrays in and out.
use std::path::PathBuf;

use asbuilt_core::cloud::{PointCloud, SourceUnits, Station};
use asbuilt_core::io::{self, GlobalShift, Loaded, ReadParams, WriteParams};
use asbuilt_core::transform::{from_row_major, to_row_major};
use nalgebra::{Point3, Vector3};
use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{run, Failure, Fallible};

/// Parses a unit name (`mm`, `m`, `in`, `ft`, `us_ft`, `unknown` or the long names; None:
/// unknown), as the core's `SourceUnits::from_str`.
pub fn parse_units(name: Option<&str>) -> Fallible<SourceUnits> {
    let Some(name) = name else {
        return Ok(SourceUnits::Unknown);
    };
    name.parse::<SourceUnits>().map_err(|e| Failure::Input(format!("units = {name:?}: {e}")))
}

fn parse_shift(shift: Option<&Bound<'_, PyAny>>) -> PyResult<GlobalShift> {
    let Some(s) = shift else {
        return Ok(GlobalShift::Auto);
    };
    if s.is_none() {
        return Ok(GlobalShift::Auto);
    }
    if let Ok(name) = s.extract::<String>() {
        return match name.as_str() {
            "auto" => Ok(GlobalShift::Auto),
            "off" => Ok(GlobalShift::Off),
            other => Err(Failure::Input(format!(
                "global_shift = {other:?}: expected \"auto\", \"off\" or three numbers (mm)"
            ))
            .into()),
        };
    }
    let v: Vec<f64> = s.extract().map_err(|_| {
        PyErr::from(Failure::Input(
            "global_shift: expected \"auto\", \"off\" or three numbers (mm)".into(),
        ))
    })?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => {
            Ok(GlobalShift::Fixed(Vector3::new(*x, *y, *z)))
        }
        _ => Err(Failure::Input(format!(
            "global_shift = {v:?}: expected three finite numbers (mm)"
        ))
        .into()),
    }
}

/// Flattened copies of the arrays of a loaded cloud, made with the GIL released.
struct Flat {
    loaded: Loaded,
    points: Vec<f64>,
    normals: Option<Vec<f64>>,
    colors: Option<Vec<u8>>,
}

fn flatten(loaded: Loaded) -> Flat {
    let c = &loaded.cloud;
    let points = c.points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let normals = c
        .normals
        .as_ref()
        .map(|v| v.iter().flat_map(|n| [n.x, n.y, n.z]).collect());
    let colors = c
        .colors
        .as_ref()
        .map(|v| v.iter().flat_map(|c| *c).collect());
    Flat {
        loaded,
        points,
        normals,
        colors,
    }
}

fn nx3<'py, T: numpy::Element>(py: Python<'py>, v: Vec<T>) -> PyResult<Bound<'py, PyAny>> {
    let n = v.len() / 3;
    let a = Array2::from_shape_vec((n, 3), v)
        .map_err(|e| PyErr::from(Failure::Internal(e.to_string())))?;
    Ok(a.into_pyarray(py).into_any())
}

/// Reads a point cloud (PLY ascii/binary, XYZ/ASC/TXT/CSV) into numpy arrays.
///
/// Returns a dict: `points` (N,3) float64 mm in the shifted frame, `normals` (N,3) float64 or
/// None, `colors` (N,3) uint8 or None, `intensity` (N,) float32 or None, `scalars` {name: (N,)
/// float64}, `units` (source unit name), `shift` (x, y, z) mm subtracted at load, `stations`
/// [{name, start, stop, pose (4x4 row-major)}], `warnings` [str], `dropped_non_finite` int,
/// `path` str.
///
/// `units`: unit of the file ("mm", "m", "in", "ft"; None = unknown, taken as mm).
/// `global_shift`: "auto" (default), "off" or (x, y, z) mm. `format`: "ply", "xyz" or None (by
/// extension). `xyz_json`: JSON of the text-format options (delimiter, columns, skip_lines,
/// header).
#[pyfunction]
#[pyo3(signature = (path, units=None, global_shift=None, format=None, xyz_json=None))]
pub fn read_cloud<'py>(
    py: Python<'py>,
    path: PathBuf,
    units: Option<&str>,
    global_shift: Option<&Bound<'py, PyAny>>,
    format: Option<&str>,
    xyz_json: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut params = ReadParams {
        units: parse_units(units)?,
        global_shift: parse_shift(global_shift)?,
        ..Default::default()
    };
    params.format = match format {
        None => None,
        Some("ply") => Some(io::Format::Ply),
        Some("xyz") | Some("csv") | Some("txt") | Some("asc") => Some(io::Format::Xyz),
        Some(other) => {
            return Err(Failure::Input(format!(
                "format = {other:?}: expected \"ply\", \"xyz\" or None"
            ))
            .into())
        }
    };
    if let Some(j) = xyz_json {
        params.xyz = serde_json::from_str(j)
            .map_err(|e| PyErr::from(Failure::Input(format!("xyz options: {e}"))))?;
    }
    let flat = run(py, move || Ok(flatten(io::read_cloud(&path, &params)?)))?;
    let Flat {
        loaded,
        points,
        normals,
        colors,
    } = flat;
    let Loaded {
        cloud,
        warnings,
        dropped_non_finite,
        ..
    } = loaded;

    let d = PyDict::new(py);
    d.set_item("points", nx3(py, points)?)?;
    d.set_item("normals", normals.map(|v| nx3(py, v)).transpose()?)?;
    d.set_item("colors", colors.map(|v| nx3(py, v)).transpose()?)?;
    d.set_item(
        "intensity",
        cloud
            .intensity
            .map(|v| Array1::from_vec(v).into_pyarray(py)),
    )?;
    let scalars = PyDict::new(py);
    for (name, v) in cloud.scalars {
        scalars.set_item(name, Array1::from_vec(v).into_pyarray(py))?;
    }
    d.set_item("scalars", scalars)?;
    d.set_item("units", cloud.units.name())?;
    let s = cloud.global_shift;
    d.set_item("shift", (s.x, s.y, s.z))?;
    let stations = PyList::empty(py);
    for st in &cloud.stations {
        let sd = PyDict::new(py);
        sd.set_item("name", &st.name)?;
        sd.set_item("start", st.range.start)?;
        sd.set_item("stop", st.range.end)?;
        let m = to_row_major(&st.pose);
        let pose = Array2::from_shape_vec((4, 4), m.to_vec())
            .map_err(|e| PyErr::from(Failure::Internal(e.to_string())))?;
        sd.set_item("pose", pose.into_pyarray(py))?;
        stations.append(sd)?;
    }
    d.set_item("stations", stations)?;
    d.set_item("warnings", warnings)?;
    d.set_item("dropped_non_finite", dropped_non_finite)?;
    d.set_item("path", cloud.source_path.map(|p| p.display().to_string()))?;
    Ok(d)
}

pub(crate) fn rows3(
    name: &str,
    a: &PyReadonlyArray2<'_, f64>,
    n: Option<usize>,
) -> Fallible<Vec<Vector3<f64>>> {
    let shape = a.shape();
    if shape.len() != 2 || shape[1] != 3 || n.is_some_and(|n| n != shape[0]) {
        return Err(Failure::Input(format!(
            "{name}: expected an array of shape ({}, 3), got {shape:?}",
            n.map_or("N".to_string(), |n| n.to_string())
        )));
    }
    let v = a.as_array();
    Ok(v.rows()
        .into_iter()
        .map(|r| Vector3::new(r[0], r[1], r[2]))
        .collect())
}

/// Writes a point cloud atomically (binary PLY for `.ply`, text for `.xyz .asc .txt .csv`).
///
/// `points` (N,3) float64 mm in the shifted frame; `shift` (x, y, z) mm is added back when
/// `apply_shift` (default true). `units` is the unit written ("mm" default). An existing file is
/// replaced only with `overwrite=True`, and none of `inputs` ever. Raises OSError on write
/// failure or when the target is one of `inputs` (target untouched).
#[pyfunction]
#[pyo3(signature = (path, points, normals=None, colors=None, intensity=None, scalars=None, shift=None, units="mm", apply_shift=true, overwrite=false, stations=None, inputs=Vec::new()))]
#[allow(clippy::too_many_arguments)]
pub fn write_cloud(
    py: Python<'_>,
    path: PathBuf,
    points: PyReadonlyArray2<'_, f64>,
    normals: Option<PyReadonlyArray2<'_, f64>>,
    colors: Option<PyReadonlyArray2<'_, u8>>,
    intensity: Option<PyReadonlyArray1<'_, f32>>,
    scalars: Option<Vec<(String, PyReadonlyArray1<'_, f64>)>>,
    shift: Option<[f64; 3]>,
    units: &str,
    apply_shift: bool,
    overwrite: bool,
    stations: Option<Vec<(String, usize, usize, Vec<f64>)>>,
    inputs: Vec<PathBuf>,
) -> PyResult<()> {
    let pts = rows3("points", &points, None)?;
    let n = pts.len();
    let mut cloud = PointCloud::new(pts.into_iter().map(Point3::from).collect());
    if let Some(a) = &normals {
        cloud.normals = Some(rows3("normals", a, Some(n))?);
    }
    if let Some(a) = &colors {
        let shape = a.shape();
        if shape != [n, 3] {
            return Err(Failure::Input(format!(
                "colors: expected shape ({n}, 3) uint8, got {shape:?}"
            ))
            .into());
        }
        cloud.colors = Some(
            a.as_array()
                .rows()
                .into_iter()
                .map(|r| [r[0], r[1], r[2]])
                .collect(),
        );
    }
    if let Some(a) = &intensity {
        cloud.intensity = Some(a.as_array().to_vec());
    }
    for (name, a) in scalars.unwrap_or_default() {
        cloud.scalars.push((name, a.as_array().to_vec()));
    }
    if let Some(s) = shift {
        cloud.global_shift = Vector3::from(s);
    }
    if let Some(list) = stations {
        cloud.stations = Vec::with_capacity(list.len());
        for (name, start, stop, pose) in list {
            let m: [f64; 16] = pose.try_into().map_err(|v: Vec<f64>| {
                Failure::Input(format!("station `{name}`: pose has {} numbers, expected 16 (4x4)", v.len()))
            })?;
            let pose = from_row_major(&m).map_err(|e| Failure::Input(format!("station `{name}`: {e}")))?;
            cloud.stations.push(Station { name, pose, range: start..stop });
        }
    }
    let units = match parse_units(Some(units))? {
        SourceUnits::Unknown => SourceUnits::Millimetre,
        u => u,
    };
    let params = WriteParams {
        units,
        apply_shift,
        overwrite,
        inputs,
        ..Default::default()
    };
    run(py, move || Ok(io::write_cloud(&path, &cloud, &params)?))
}
