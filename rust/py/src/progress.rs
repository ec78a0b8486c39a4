//! `asbuilt._native.Progress`: a progress counter and cancel flag shared with a running call.
use std::sync::Arc;

use pyo3::prelude::*;

/// Progress and cancellation of a long call.
///
/// Pass one as `progress=` to a long function; read `fraction()` from a timer on another thread
/// and call `cancel()` to stop the run at its next check (it then raises `CancelledError`).
/// Thread-safe: only atomics.
#[pyclass(module = "asbuilt._native", name = "Progress", frozen)]
#[derive(Default, Clone)]
pub struct PyProgress {
    pub(crate) inner: Arc<asbuilt_core::Progress>,
}

#[pymethods]
impl PyProgress {
    #[new]
    fn new() -> Self {
        Self::default()
    }
    /// Done fraction in [0, 1].
    fn fraction(&self) -> f64 {
        self.inner.fraction()
    }
    /// Ask the running call to stop.
    fn cancel(&self) {
        self.inner.cancel()
    }
    /// True once `cancel()` was called.
    fn is_cancelled(&self) -> bool {
        self.inner.is_cancelled()
    }
    fn __repr__(&self) -> String {
        format!(
            "Progress(fraction={:.3}, cancelled={})",
            self.inner.fraction(),
            self.inner.is_cancelled()
        )
    }
}

/// The shared progress of an optional `progress=` argument (a fresh one when absent).
pub fn shared(p: Option<&Bound<'_, PyProgress>>) -> Arc<asbuilt_core::Progress> {
    p.map(|b| b.get().inner.clone()).unwrap_or_default()
}
