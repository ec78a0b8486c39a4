//! Progress reporting and cancellation shared between a running stage and its caller.
//!
//! The stage polls [`Progress::check`] between chunks of work; the caller (a Qt timer in
//! FreeCAD, the CLI, a test) reads [`Progress::fraction`] and may call [`Progress::cancel`] from
//! another thread. Only atomics: no locks on the hot path.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Atomic progress counter plus cancel flag.
#[derive(Debug, Default)]
pub struct Progress {
    cancelled: AtomicBool,
    done: AtomicU64,
    total: AtomicU64,
}

impl Progress {
    /// A fresh, not-cancelled progress with nothing to do yet.
    pub fn new() -> Self {
        Self::default()
    }
    /// Start a (sub)task of `total` units; resets the done counter.
    pub fn start(&self, total: u64) {
        self.total.store(total, Ordering::Relaxed);
        self.done.store(0, Ordering::Relaxed);
    }
    /// Record `n` more units done.
    pub fn advance(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
    }
    /// Done fraction in [0, 1] (0 when no total is set).
    pub fn fraction(&self) -> f64 {
        let total = self.total.load(Ordering::Relaxed);
        if total == 0 {
            return 0.0;
        }
        (self.done.load(Ordering::Relaxed) as f64 / total as f64).min(1.0)
    }
    /// Ask the running stage to stop at its next check.
    pub fn cancel(&self) {
        self.cancelled.store(true, Ordering::Relaxed);
    }
    /// True once [`Progress::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
    /// `Err(Error::Cancelled)` once cancelled; stages call this between chunks.
    pub fn check(&self) -> crate::Result<()> {
        if self.is_cancelled() {
            Err(crate::Error::Cancelled)
        } else {
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn cancel_is_seen_by_check() {
        let p = Progress::new();
        p.start(4);
        p.advance(1);
        assert_eq!(p.fraction(), 0.25);
        assert!(p.check().is_ok());
        p.cancel();
        assert!(matches!(p.check(), Err(crate::Error::Cancelled)));
    }
}
