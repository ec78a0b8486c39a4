//! AsBuilt's bridge to OpenCASCADE: read and write STEP/IGES/BREP, turn a shape into plain
//! [`Design`] data (exact NURBS faces, trim loops, tessellation, adjacency), rebuild shapes
//! from such data, sew and check them. The stages that run on a design (inspect, register,
//! rebuild, ...) are orchestrated by the `asbuilt-pipeline` crate's `Job`.
//!
//! Links the system OCCT that FreeCAD itself links (never a second copy). Every call returns
//! `Result<_, OcctError>`: OCCT's `Standard_Failure` is caught in C++ (`cpp/trycatch.h`) and
//! arrives here as an error naming the OCCT exception type.
#![warn(missing_docs)]

mod agreement;
mod convert;
pub(crate) mod ffi;
pub mod modeling;
pub mod precheck;
mod roundtrip;
mod shape;

pub use agreement::{nurbs_agreement, Agreement};
pub use convert::{build_shape, design_exports, export_design, BuildParams, BuildReport, ExportOptions, FaceFailure};
pub use roundtrip::{roundtrip, RoundtripParams, RoundtripReport};
pub use shape::{CadFormat, CheckReport, Shape, ShapeInfo};

/// An error from OCCT or from the bridge.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{op}: {message}")]
pub struct OcctError {
    /// The bridge operation that failed (e.g. "read STEP").
    pub op: &'static str,
    /// What OCCT said, starting with the exception type name when OCCT threw.
    pub message: String,
}

impl OcctError {
    pub(crate) fn from_cxx(op: &'static str, e: cxx::Exception) -> Self {
        OcctError { op, message: e.what().to_string() }
    }
    pub(crate) fn new(op: &'static str, message: impl Into<String>) -> Self {
        OcctError { op, message: message.into() }
    }
}

/// Mutes OCCT's console chatter (STEP/IGES transfer statistics) below failures, or restores
/// it. Process-wide: for the CLI, whose stdout carries JSON; FreeCAD keeps its own settings.
pub fn set_occt_console(verbose: bool) -> Result<()> {
    ffi::ffi::set_occt_console(verbose).map_err(|e| OcctError::from_cxx("set OCCT console", e))
}

/// Makes a segmentation fault inside OCCT (seen on truncated IGES files) an `Err` of the
/// bridge call instead of the end of the process: installs OCCT's signal handlers once
/// (`OSD::SetSignal`, the same FreeCAD installs). Idempotent.
pub fn catch_occt_signals() -> Result<()> {
    ffi::ffi::catch_occt_signals().map_err(|e| OcctError::from_cxx("catch OCCT signals", e))
}

/// Result with [`OcctError`].
pub type Result<T, E = OcctError> = std::result::Result<T, E>;
