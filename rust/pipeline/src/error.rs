//! The pipeline's error: from OCCT (reading or exporting a design, building the model) or from
//! a core stage (a parameter, the scan, a cancelled run).
use asbuilt_occt::OcctError;

/// A failure of a job's stage.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading, exporting, cutting or building a shape.
    #[error(transparent)]
    Occt(#[from] OcctError),
    /// Reading the scan, a parameter, or a stage.
    #[error(transparent)]
    Core(#[from] asbuilt_core::Error),
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
