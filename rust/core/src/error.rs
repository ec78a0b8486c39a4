//! The one error type of the core crate.
use std::path::PathBuf;

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything a core stage can report instead of a result.
///
/// Every variant names the culprit (parameter, file and line/byte, element) so that a message
/// shown to a user says what is wrong and where.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter is outside its valid range.
    #[error("invalid parameter `{name}` = {value}: expected {expected}")]
    InvalidParam {
        /// Parameter name as it appears in the params struct / CLI.
        name: &'static str,
        /// The offending value, formatted.
        value: String,
        /// What would have been accepted.
        expected: String,
    },
    /// Input data is malformed (wrong sizes, NaN where not allowed, inconsistent knots, ...).
    #[error("invalid input {what}: {msg}")]
    InvalidInput {
        /// What was being checked (e.g. "B-spline surface of face 12").
        what: String,
        /// What is wrong.
        msg: String,
    },
    /// A file could not be parsed.
    #[error("{}:{location}: {msg}", path.display())]
    Parse {
        /// File being read.
        path: PathBuf,
        /// "line N" or "byte N".
        location: String,
        /// What is wrong there.
        msg: String,
    },
    /// An operating-system I/O error on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// File involved.
        path: PathBuf,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A stage needs more points than it was given.
    #[error("{stage}: needs at least {need} points, got {got}")]
    TooFewPoints {
        /// Stage name.
        stage: &'static str,
        /// Minimum count.
        need: usize,
        /// Actual count.
        got: usize,
    },
    /// An iterative method stopped without converging.
    #[error("{stage}: no convergence after {iterations} iterations")]
    NoConvergence {
        /// Stage name.
        stage: &'static str,
        /// Iterations done.
        iterations: usize,
    },
    /// The user cancelled the run through [`crate::Progress::cancel`].
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    /// Shorthand for [`Error::InvalidParam`].
    pub fn param(name: &'static str, value: impl std::fmt::Display, expected: impl Into<String>) -> Self {
        Error::InvalidParam { name, value: value.to_string(), expected: expected.into() }
    }
    /// `Ok` for a finite `v > 0`, else [`Error::InvalidParam`] naming `name`.
    pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), Self> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::param(name, v, "a finite number > 0"))
        }
    }
    /// Shorthand for [`Error::InvalidInput`].
    pub fn input(what: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::InvalidInput { what: what.into(), msg: msg.into() }
    }
    /// Shorthand for [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }
}
