//! Progress reporting and cancellation shared between a running stage and its caller.
//!
//! The stage polls [`Progress::check`] between chunks of work; the caller (a Qt timer in
//! FreeCAD, the CLI, a test) reads [`Progress::fraction`] and may call [`Progress::cancel`] from
//! another thread. Only atomics: no locks on the hot path.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// Atomic progress counter plus cancel flag. A sub-stage runs under a [`Progress::child`]: its
/// own counter, the same cancel flag, so that Cancel stops whatever runs.
#[derive(Debug, Default)]
pub struct Progress {
    cancelled: Arc<AtomicBool>,
    done: AtomicU64,
    total: AtomicU64,
}

impl Progress {
    /// A fresh, not-cancelled progress with nothing to do yet.
    pub fn new() -> Self {
        Self::default()
    }
    /// A progress for a sub-stage: a counter of its own (the caller's bar moves between its
    /// stages, not within this one) and the caller's cancel flag.
    pub fn child(&self) -> Self {
        Progress { cancelled: Arc::clone(&self.cancelled), ..Self::default() }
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
    fn a_child_shares_the_cancel_and_not_the_counter() {
        let p = Progress::new();
        p.start(4);
        p.advance(1);
        let c = p.child();
        c.start(10);
        c.advance(10);
        assert_eq!((p.fraction(), c.fraction()), (0.25, 1.0));
        assert!(c.check().is_ok());
        p.cancel();
        assert!(c.check().is_err() && c.child().is_cancelled());
    }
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
