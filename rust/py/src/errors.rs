//! The Python exception hierarchy and the one place where Rust failures become Python errors.
//!
//! `AsBuiltError(Exception)` > `InvalidInputError`, `OcctError`, `CancelledError`; operating
//! system errors become `OSError` with errno and file name, so Python picks the subclass
//! (`FileNotFoundError`, `IsADirectoryError`, ...). A Rust panic never reaches Python as
//! `PanicException` (a `BaseException` that `except Exception` misses): [`run`] catches it and
//! raises `AsBuiltError("internal: ...")`.
use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyOSError};
use pyo3::prelude::*;

create_exception!(
    asbuilt._native,
    AsBuiltError,
    PyException,
    "Base class of every AsBuilt error."
);
create_exception!(
    asbuilt._native,
    InvalidInputError,
    AsBuiltError,
    "Bad input: a malformed file (the message names file and line or byte), an invalid parameter or array."
);
create_exception!(
    asbuilt._native,
    OcctError,
    AsBuiltError,
    "OpenCASCADE failed (the message names the operation and the OCCT exception type)."
);
create_exception!(
    asbuilt._native,
    CancelledError,
    AsBuiltError,
    "The run was cancelled through its Progress."
);

/// Every way a wrapped call can fail, converted to a Python exception by `From<Failure> for PyErr`.
///
/// A newtype is needed because the orphan rule forbids `From<asbuilt_core::Error> for PyErr` here.
#[derive(Debug)]
pub enum Failure {
    /// An error of the core crate.
    Core(asbuilt_core::Error),
    /// An error of the OCCT bridge.
    Occt(asbuilt_occt::OcctError),
    /// Bad argument detected by the wrapper itself.
    Input(String),
    /// An internal error (panic, broken invariant).
    Internal(String),
}

impl From<asbuilt_core::Error> for Failure {
    fn from(e: asbuilt_core::Error) -> Self {
        Failure::Core(e)
    }
}

impl From<asbuilt_occt::OcctError> for Failure {
    fn from(e: asbuilt_occt::OcctError) -> Self {
        Failure::Occt(e)
    }
}

impl From<asbuilt_pipeline::Error> for Failure {
    fn from(e: asbuilt_pipeline::Error) -> Self {
        match e {
            asbuilt_pipeline::Error::Occt(e) => Failure::Occt(e),
            asbuilt_pipeline::Error::Core(e) => Failure::Core(e),
        }
    }
}

impl From<Failure> for PyErr {
    fn from(f: Failure) -> PyErr {
        use asbuilt_core::Error as E;
        match f {
            Failure::Core(E::Io { path, source }) => {
                let errno = source.raw_os_error().unwrap_or(0);
                let msg = format!("{}: {source}", path.display());
                if errno != 0 {
                    PyOSError::new_err((errno, msg, path.display().to_string()))
                } else {
                    PyOSError::new_err(msg)
                }
            }
            Failure::Core(
                e @ (E::InvalidParam { .. }
                | E::InvalidInput { .. }
                | E::Parse { .. }
                | E::TooFewPoints { .. }),
            ) => InvalidInputError::new_err(e.to_string()),
            Failure::Core(E::Cancelled) => CancelledError::new_err("cancelled"),
            Failure::Core(e) => AsBuiltError::new_err(e.to_string()),
            Failure::Occt(e) => OcctError::new_err(e.to_string()),
            Failure::Input(m) => InvalidInputError::new_err(m),
            Failure::Internal(m) => AsBuiltError::new_err(format!("internal: {m}")),
        }
    }
}

/// Result of a wrapped call.
pub type Fallible<T> = Result<T, Failure>;

/// Runs `f` with the GIL released and any panic caught.
///
/// `f` must not touch Python objects (it is `Send`); copy arrays in before and build Python
/// objects after.
pub fn run<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Fallible<T> + Send,
{
    let out = py.detach(move || catch_unwind(AssertUnwindSafe(f)));
    match out {
        Ok(r) => r.map_err(PyErr::from),
        Err(payload) => {
            let msg = if let Some(s) = payload.downcast_ref::<&str>() {
                (*s).to_string()
            } else if let Some(s) = payload.downcast_ref::<String>() {
                s.clone()
            } else {
                "panic with a non-string payload".to_string()
            };
            Err(Failure::Internal(msg).into())
        }
    }
}

/// Registers the exception classes on the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("AsBuiltError", py.get_type::<AsBuiltError>())?;
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("OcctError", py.get_type::<OcctError>())?;
    m.add("CancelledError", py.get_type::<CancelledError>())?;
    Ok(())
}
