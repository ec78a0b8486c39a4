//! CAD wrappers: shape info, validity check, design summary and the NURBS round trip.
//!
//! Shapes cross into Python only as BREP strings (what `Part.Shape.exportBrepToString` gives
//! and `importBrepFromString` takes): exact and independent of FreeCAD's OCCT handles. Every
//! OCCT call runs with the GIL released; OCCT shapes never leave the closure (they are not
//! `Send`).
use std::path::PathBuf;

use asbuilt_occt::{ExportOptions, RoundtripParams, Shape};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{run, Failure};
use crate::progress::{shared, PyProgress};

fn json_to_py<'py>(py: Python<'py>, json: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (json,))
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String, Failure> {
    serde_json::to_string(v).map_err(|e| Failure::Internal(format!("serialising report: {e}")))
}

pub(crate) fn parse_brep(brep: &str) -> Result<Shape, Failure> {
    if brep.trim().is_empty() {
        return Err(Failure::Input("empty BREP string".into()));
    }
    Ok(Shape::from_brep_string(brep)?)
}

/// Reads a STEP/IGES/BREP file (by extension) and returns its topology counts as a dict:
/// `shape_type`, `solids`, `shells`, `faces`, `edges`, `vertices`.
///
/// A file that reads as a null shape (FreeCAD 0.20 gives a silent null shape for some AP242
/// files) raises OcctError, as does a file OCCT cannot parse.
#[pyfunction]
pub fn read_shape_info<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyAny>> {
    let json = run(py, move || {
        std::fs::metadata(&path).map_err(|e| asbuilt_core::Error::io(&path, e))?;
        if path.is_dir() {
            return Err(
                asbuilt_core::Error::io(&path, std::io::Error::from_raw_os_error(21)).into(),
            );
        }
        let shape = Shape::read(&path)?;
        to_json(&shape.info()?)
    })?;
    json_to_py(py, &json)
}

/// Reads a STEP/IGES/BREP file and returns it as a BREP string.
#[pyfunction]
pub fn read_shape_brep(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    run(py, move || {
        std::fs::metadata(&path).map_err(|e| asbuilt_core::Error::io(&path, e))?;
        if path.is_dir() {
            return Err(
                asbuilt_core::Error::io(&path, std::io::Error::from_raw_os_error(21)).into(),
            );
        }
        Ok(Shape::read(&path)?.to_brep_string()?)
    })
}

/// Checks a BREP string with `BRepCheck_Analyzer`.
///
/// Returns a dict: `valid`, `invalid_faces` (MapShapes indices), `messages`, `free_edges`,
/// `closed_solids`, `solids`, plus `info` (topology counts).
#[pyfunction]
pub fn check_brep<'py>(py: Python<'py>, brep: String) -> PyResult<Bound<'py, PyAny>> {
    let (check, info) = run(py, move || {
        let shape = parse_brep(&brep)?;
        Ok((to_json(&shape.check()?)?, to_json(&shape.info()?)?))
    })?;
    let d = json_to_py(py, &check)?;
    d.set_item("info", json_to_py(py, &info)?)?;
    Ok(d)
}

/// Rebuilds a shape from the NURBS data of its own faces, following its topology.
///
/// Every face is exported as exact NURBS (poles, knots, weights) with its trim loops, rebuilt
/// as a B-spline face, sewn (`sew_tolerance`, mm) and checked. Returns `(brep_out,
/// report_json)`; the report holds faces in/out, per-face failures with reasons, the max
/// deviation from the original (mm), `valid`, `closed` and `faithful`.
#[pyfunction]
#[pyo3(signature = (brep, sew_tolerance=None, progress=None))]
pub fn roundtrip_brep(
    py: Python<'_>,
    brep: String,
    sew_tolerance: Option<f64>,
    progress: Option<&Bound<'_, PyProgress>>,
) -> PyResult<(String, String)> {
    let mut params = RoundtripParams::default();
    if let Some(t) = sew_tolerance {
        if !(t.is_finite() && t > 0.0) {
            return Err(Failure::Input(format!(
                "sew_tolerance = {t}: expected a positive length (mm)"
            ))
            .into());
        }
        params.build.sew_tolerance = t;
    }
    let progress = shared(progress);
    run(py, move || {
        progress.check()?;
        let shape = parse_brep(&brep)?;
        // The round trip itself advances `progress` through its steps and polls its cancel flag.
        let result = asbuilt_occt::roundtrip(&shape, &params, &progress);
        progress.check()?; // a cancel is reported as CancelledError, not as an OCCT error
        let (out, report) = result?;
        Ok((out.to_brep_string()?, report_json(&report)?))
    })
}

/// The report as JSON, with a flat summary added at the top level: `faces_in`, `faces_out`,
/// `max_deviation` (mm, interior or boundary), `valid` (output passes BRepCheck), `closed`
/// (every output solid closed).
fn report_json(r: &asbuilt_occt::RoundtripReport) -> Result<String, Failure> {
    let mut v = serde_json::to_value(r)
        .map_err(|e| Failure::Internal(format!("serialising report: {e}")))?;
    if let Some(m) = v.as_object_mut() {
        m.insert("faces_in".into(), r.input.faces.into());
        m.insert("faces_out".into(), r.output.faces.into());
        m.insert(
            "max_deviation".into(),
            r.max_interior_deviation
                .max(r.max_boundary_deviation)
                .into(),
        );
        m.insert("valid".into(), r.output_check.valid.into());
        m.insert(
            "closed".into(),
            (r.output_check.closed_solids == r.output_check.solids).into(),
        );
    }
    to_json(&v)
}

/// Summary of the design data of a BREP string: one entry per face (`id` = MapShapes index,
/// FreeCAD `Face{id+1}`; `kind`; `reversed`; `solid`; `wires`; NURBS `degree`, `poles`
/// counts and `rational`; `nurbs_tolerance`), plus `edges`, `vertices` and `solids` counts.
#[pyfunction]
pub fn design_summary<'py>(py: Python<'py>, brep: String) -> PyResult<Bound<'py, PyDict>> {
    let design = run(py, move || {
        let shape = parse_brep(&brep)?;
        let opts = ExportOptions {
            mesh_deflection: 0.0,
            ..Default::default()
        };
        Ok(asbuilt_occt::export_design(&shape, &opts)?)
    })?;
    let d = PyDict::new(py);
    let faces = PyList::empty(py);
    for f in &design.faces {
        let fd = PyDict::new(py);
        fd.set_item("id", f.id)?;
        fd.set_item("name", format!("Face{}", f.id + 1))?;
        let kind = serde_json::to_value(&f.kind)
            .ok()
            .and_then(|v| v.get("type").and_then(|t| t.as_str().map(String::from)));
        fd.set_item("kind", kind.unwrap_or_else(|| "unknown".into()))?;
        fd.set_item("reversed", f.reversed)?;
        fd.set_item("solid", f.solid)?;
        fd.set_item("wires", f.wires.len())?;
        fd.set_item(
            "trim_edges",
            f.wires.iter().map(|w| w.edges.len()).sum::<usize>(),
        )?;
        fd.set_item("degree", (f.surface.degree_u, f.surface.degree_v))?;
        fd.set_item("poles", (f.surface.nu(), f.surface.nv()))?;
        fd.set_item("rational", f.surface.is_rational())?;
        fd.set_item("nurbs_tolerance", f.nurbs_tolerance)?;
        fd.set_item("uv_bounds", f.uv_bounds.to_vec())?;
        faces.append(fd)?;
    }
    d.set_item("faces", faces)?;
    d.set_item("edges", design.edges.len())?;
    d.set_item("vertices", design.vertices.len())?;
    d.set_item("solids", design.solid_count)?;
    Ok(d)
}
