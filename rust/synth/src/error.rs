//! The error type of the generator.
use std::path::PathBuf;

/// Result with the generator's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything the generator can report instead of a case.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: expected {expected}")]
    InvalidParam {
        /// Parameter path as in the JSON/CLI (e.g. `scan.spacing`).
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What would have been accepted.
        expected: String,
    },
    /// The case name is not one of the presets.
    #[error("unknown case `{0}`: expected one of machined, nozzle, inlet")]
    UnknownCase(String),
    /// OCCT failed to build, check, export or write a shape.
    #[error("OCCT {op}: {message}")]
    Occt {
        /// Bridge operation (e.g. `make_machined`).
        op: &'static str,
        /// OCCT's message (exception type and text).
        message: String,
    },
    /// The exported design lacks what the simulation needs (e.g. a face without tessellation).
    #[error("design: {0}")]
    Design(String),
    /// A core stage or writer failed.
    #[error(transparent)]
    Core(#[from] asbuilt_core::Error),
    /// An operating-system I/O error on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// File involved.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    /// Shorthand for [`Error::InvalidParam`].
    pub fn param(name: &'static str, value: impl std::fmt::Debug, expected: impl Into<String>) -> Self {
        Error::InvalidParam { name, value: format!("{value:?}"), expected: expected.into() }
    }
    /// An [`Error::Io`] on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
}
