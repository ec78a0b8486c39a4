//! The synthetic test-data generator for Python tests: the same cases as `asbuilt synth`.
use pyo3::prelude::*;

use crate::errors::{run, Failure};

impl From<asbuilt_synth::Error> for Failure {
    fn from(e: asbuilt_synth::Error) -> Self {
        match e {
            asbuilt_synth::Error::Core(c) => Failure::Core(c),
            asbuilt_synth::Error::Occt { op, message } => Failure::Occt(asbuilt_occt::OcctError { op, message }),
            asbuilt_synth::Error::InvalidParam { .. } | asbuilt_synth::Error::UnknownCase(_) => {
                Failure::Input(e.to_string())
            }
            other => Failure::Internal(other.to_string()),
        }
    }
}

/// Generates synthetic case `case` (machined, nozzle, inlet) with `seed` and writes it into
/// `out_dir` (design.step/.brep, deformed.step, scan.ply, station_NN.ply, truth.csv,
/// truth.json). `params_json` optionally overrides the preset (a full `CaseParams` JSON).
/// Returns the truth summary as JSON text.
#[pyfunction]
#[pyo3(signature = (case, seed, out_dir, params_json=None))]
pub fn synth(py: Python<'_>, case: String, seed: u64, out_dir: String, params_json: Option<String>) -> PyResult<String> {
    run(py, move || {
        let params = match params_json {
            Some(text) => serde_json::from_str(&text).map_err(|e| Failure::Input(format!("params_json: {e}")))?,
            None => asbuilt_synth::CaseParams::preset(&case)?,
        };
        let c = asbuilt_synth::generate(&params, seed)?;
        c.write(&out_dir)?;
        serde_json::to_string(&c.truth_json()).map_err(|e| Failure::Internal(e.to_string()))
    })
}
