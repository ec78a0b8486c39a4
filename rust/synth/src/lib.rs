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

pub use deformed::DeformedReport;
pub use error::{Error, Result};
pub use field::DeformationField;
pub use params::{
    CaseParams, DeformationParams, DesignParams, Hole, InletParams, MachinedParams, NozzleParams, ScanParams, PRESETS,
};
pub use scan::{simulate, PointKind, PointTruth, ScanSim, StationScan, Target};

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
    Ok(SynthCase { params: case.clone(), seed, shape, design, scan, deformed_shape: None, deformed: None })
}
