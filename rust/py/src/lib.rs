//! `asbuilt._native`: the Rust half of the AsBuilt Python API (pyo3, abi3).
//!
//! Thin wrappers, one file per stage: [`cloud`] (point-cloud I/O), [`clean`] (filters,
//! normals, mean shift), [`shape`] (CAD: info,
//! check, design summary, NURBS round trip), [`inspect`] (deviation, statistics, report),
//! [`stations`] (sphere targets, joining stations). Arrays cross as numpy arrays, shapes as BREP
//! strings. Every core call runs with the GIL released and under `catch_unwind` (see
//! [`errors::run`]); failures raise the `AsBuiltError` hierarchy or `OSError`.
//! The documented API is the pure-Python package `asbuilt` that wraps this module.
use pyo3::prelude::*;

mod clean;
mod cloud;
mod errors;
mod inspect;
mod progress;
mod shape;
mod stations;
mod synth;

/// Panics inside a wrapped call (for the test that a panic arrives as `AsBuiltError`).
#[pyfunction]
fn _test_panic(py: Python<'_>) -> PyResult<()> {
    errors::run(py, || -> errors::Fallible<()> { panic!("test panic from asbuilt._native") })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    // A crash inside OCCT on a malformed file (seen: truncated IGES) becomes an OcctError of
    // the call instead of taking FreeCAD down (the bridge wraps readers in OCC_CATCH_SIGNALS).
    asbuilt_occt::catch_occt_signals().map_err(|e| errors::OcctError::new_err(e.to_string()))?;
    m.add_class::<progress::PyProgress>()?;
    m.add("MAX_SECTIONS", asbuilt_core::section::MAX_SECTIONS)?;
    m.add_function(wrap_pyfunction!(cloud::read_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(cloud::write_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(clean::clean_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(clean::default_clean_params, m)?)?;
    m.add_function(wrap_pyfunction!(clean::estimate_normals, m)?)?;
    m.add_function(wrap_pyfunction!(clean::mean_shift, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::inspect, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::modeling_error, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::sections, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::refine_pose, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::register_scan, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::segment, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::rebuild_scan, m)?)?;
    m.add_function(wrap_pyfunction!(inspect::pose_from_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(stations::detect_spheres, m)?)?;
    m.add_function(wrap_pyfunction!(stations::join_stations, m)?)?;
    m.add_function(wrap_pyfunction!(shape::read_shape_info, m)?)?;
    m.add_function(wrap_pyfunction!(shape::read_shape_brep, m)?)?;
    m.add_function(wrap_pyfunction!(shape::check_brep, m)?)?;
    m.add_function(wrap_pyfunction!(shape::roundtrip_brep, m)?)?;
    m.add_function(wrap_pyfunction!(shape::design_summary, m)?)?;
    m.add_function(wrap_pyfunction!(synth::synth, m)?)?;
    m.add_function(wrap_pyfunction!(_test_panic, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
