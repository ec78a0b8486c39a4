//! AsBuilt synthetic test data: design parts built with OCCT and simulated multi-station scans
//! of deformed copies, with the truth of every point.
//!
//! ```no_run
//! let case = asbuilt_synth::CaseParams::preset("machined")?;
//! let synth = asbuilt_synth::generate(&case, 42)?;
//! synth.write("out/machined_42")?;
//! # Ok::<(), asbuilt_synth::Error>(())
//! ```
//!
//! - [`design`]: the parts (OCCT, `asbuilt_occt::modeling`): `machined` (block with planes, a
//!   step, through and blind holes, fillets, chamfers), `nozzle` (revolved B-spline profile
//!   with wall thickness, closed solid), `inlet` (loft rectangle → circle, closed solid).
//! - [`scan`]: the scan simulation on the exported [`Design`] (exact NURBS + tessellation).
//! - [`output`]: the files of a case folder.
//!
//! Deterministic from the seed (ChaCha8 streams keyed by purpose, station and face), and
//! independent of the thread count.
// `!(x > 0.0)` is how NaN is rejected together with the out-of-range values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
use std::path::Path;

use asbuilt_core::design::Design;
use asbuilt_occt::{ExportOptions, Shape};

pub mod bvh;
pub mod deformed;
pub mod design;
pub mod error;
pub mod field;
pub mod output;
pub mod params;
pub mod scan;

pub use deformed::{DeformedCadParams, DeformedReport};
pub use error::{Error, Result};
pub use field::DeformationField;
pub use params::{
    CaseParams, DeformationParams, DesignParams, Hole, InletParams, MachinedParams, NozzleParams, ScanParams, PRESETS,
};
pub use scan::{simulate, Blob, PointKind, PointTruth, ScanSim, StationScan, Target};

/// One generated case, in memory.
pub struct SynthCase {
    /// The parameters it was made from.
    pub params: CaseParams,
    /// The seed.
    pub seed: u64,
    /// The design part (one valid closed solid).
    pub shape: Shape,
    /// The design as exported data (exact NURBS faces, trim loops, tessellation).
    pub design: Design,
    /// The scan: field, poses, stations with points and truth, targets.
    pub scan: ScanSim,
    /// The deformed part as CAD, when it could be built.
    pub deformed_shape: Option<Shape>,
    /// The deformed part as design data (faces interpolating S + d n), when enabled.
    pub deformed_design: Option<Design>,
    /// How the deformed CAD was built.
    pub deformed: Option<DeformedReport>,
}

impl SynthCase {
    /// Writes the case folder (see [`output`]).
    ///
    /// # Errors
    /// [`Error::Io`], [`Error::Core`] (PLY writing) or [`Error::Occt`] (STEP/BREP writing).
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<()> {
        output::write_case(self, dir.as_ref())
    }

    /// The `truth.json` content as a JSON value.
    pub fn truth_json(&self) -> serde_json::Value {
        serde_json::to_value(output::truth_json(self)).unwrap_or(serde_json::Value::Null)
    }
}

/// Builds the design of `case`, exports it and simulates its scan with `seed`.
///
/// # Errors
/// [`Error::InvalidParam`] for a bad parameter; [`Error::Occt`] when OCCT cannot build or
/// export the part; [`Error::Design`] when the export lacks what the simulation needs.
pub fn generate(case: &CaseParams, seed: u64) -> Result<SynthCase> {
    case.validate()?;
    let shape = design::build_design(&case.design)?;
    let options = ExportOptions {
        mesh_deflection: case.scan.mesh_deflection,
        mesh_angle: case.scan.mesh_angle,
        ..ExportOptions::default()
    };
    let design = asbuilt_occt::export_design(&shape, &options)
        .map_err(|e| Error::Occt { op: "export_design", message: e.message })?;
    let scan = simulate(&design, case, seed)?;
    let (deformed_shape, deformed_design, deformed) = if case.deformed_cad.enabled {
        let (shape, data, report) = build_deformed(&design, &scan.field, &case.deformed_cad)?;
        (shape, Some(data), Some(report))
    } else {
        (None, None, None)
    };
    Ok(SynthCase { params: case.clone(), seed, shape, design, scan, deformed_shape, deformed_design, deformed })
}

/// The deformed CAD (see [`deformed`]): the shape when OCCT could rebuild and sew it, its
/// design data, and the report (fit errors, gaps, failures) in any case.
///
/// # Errors
/// [`Error::Design`] when a face cannot be interpolated; OCCT failures are reported in
/// [`DeformedReport::failures`] instead.
pub fn build_deformed(
    design: &Design,
    field: &DeformationField,
    params: &DeformedCadParams,
) -> Result<(Option<Shape>, Design, DeformedReport)> {
    let (data, fit_error, max_gap) = deformed::deformed_design(design, field, params)?;
    let fit = fit_error.iter().copied().fold(0.0, f64::max);
    let sew_tolerance = (3.0 * max_gap + 2.0 * fit).max(1e-4);
    let mut report = DeformedReport { fit_error, max_edge_gap: max_gap, sew_tolerance, ..Default::default() };
    match asbuilt_occt::build_shape(&data, &asbuilt_occt::BuildParams { sew_tolerance, share_edges: false }) {
        Ok((shape, build)) => {
            report.failures = build.failures.into_iter().map(|f| f.reason).collect();
            match shape.check() {
                Ok(c) => {
                    report.valid = c.valid;
                    report.failures.extend(c.messages);
                }
                Err(e) => report.failures.push(format!("check: {e}")),
            }
            Ok((Some(shape), data, report))
        }
        Err(e) => {
            report.failures.push(e.to_string());
            Ok((None, data, report))
        }
    }
}
