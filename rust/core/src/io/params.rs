//! Parameters and results of [`read_cloud`](super::read_cloud) and [`write_cloud`](super::write_cloud).
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::xyz::{XyzReadParams, XyzWriteParams};
use super::Format;
use crate::cloud::{PointCloud, SourceUnits};

/// Coordinates whose magnitude exceeds this (mm) trigger the automatic global shift.
pub const SHIFT_THRESHOLD_MM: f64 = 1e5;
/// The automatic shift is a multiple of this (mm), so shifted values stay exact and readable.
pub const SHIFT_ROUNDING_MM: f64 = 1e3;

/// How large coordinates are moved near the origin at load.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GlobalShift {
    /// If any |coordinate| > [`SHIFT_THRESHOLD_MM`], subtract the bounding-box centre rounded
    /// to [`SHIFT_ROUNDING_MM`] per axis (default).
    #[default]
    Auto,
    /// Never shift (a warning is given for large coordinates).
    Off,
    /// Subtract this offset (mm), e.g. to give several stations the same frame.
    Fixed(Vector3<f64>),
}

/// Options for [`read_cloud`](super::read_cloud).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReadParams {
    /// File format; `None` (default) decides by extension, then by content.
    pub format: Option<Format>,
    /// Unit of the coordinates in the file, for formats that do not state one (PLY, XYZ).
    /// Default [`SourceUnits::Unknown`]: values are taken as millimetres, with a warning.
    pub units: SourceUnits,
    /// Global shift policy (default [`GlobalShift::Auto`]).
    pub global_shift: GlobalShift,
    /// Column layout and delimiter of text files (default: detected).
    pub xyz: XyzReadParams,
}

/// Options for [`write_cloud`](super::write_cloud).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WriteParams {
    /// File format; `None` (default) decides by extension.
    pub format: Option<Format>,
    /// Unit of the written coordinates (default millimetres; `Unknown` also writes mm).
    pub units: SourceUnits,
    /// Add the cloud's global shift back so the file holds source coordinates (default true).
    pub apply_shift: bool,
    /// Replace an existing file (default false). The file the cloud was read from, and any of
    /// [`WriteParams::inputs`], are never replaced, whatever this says.
    pub overwrite: bool,
    /// The run's input files: the writer refuses any of them (by any name) as its target.
    pub inputs: Vec<std::path::PathBuf>,
    /// Text-format options.
    pub xyz: XyzWriteParams,
}

impl Default for WriteParams {
    fn default() -> Self {
        WriteParams {
            format: None,
            units: SourceUnits::Millimetre,
            apply_shift: true,
            overwrite: false,
            inputs: Vec::new(),
            xyz: XyzWriteParams::default(),
        }
    }
}

/// A cloud as loaded, with what the reader had to say about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    /// The cloud: millimetres, shifted by `cloud.global_shift`, non-finite points removed.
    pub cloud: PointCloud,
    /// Things the user should know (unit assumed, properties ignored, shift applied, ...).
    pub warnings: Vec<String>,
    /// Number of points dropped because a coordinate was NaN or infinite.
    pub dropped_non_finite: usize,
    /// Number of point records the file holds, valid or not (all stations).
    pub records: usize,
    /// Records the file itself flags as invalid (E57 invalid state, PTX `0 0 0` points), dropped.
    /// Valid count = `records - dropped_invalid - dropped_non_finite` = `cloud.len()`.
    pub dropped_invalid: usize,
}
