//! Cancellation and progress of a run, for callers that are not the binary.
//!
//! A run takes a [`RunControl`]: an optional [`Cancel`] handle, checked by the
//! integrators before every attempted step, and an optional progress callback,
//! called with the time reached after every accepted step. The library installs no
//! signal handler: the binary (or a Python or GUI caller) owns the handle and calls
//! [`Cancel::cancel`] from wherever it likes, another thread included. A cancelled
//! run stops with [`Cancelled`], never with a numerical failure.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A cancellation flag shared between a run and whoever may stop it; cheap to clone
/// (every clone is the same flag), `Send + Sync`.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A flag that is not set.
    pub fn new() -> Self {
        Cancel::default()
    }

    /// Asks every run holding this flag (or a clone) to stop at its next step.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Has [`Cancel::cancel`] been called?
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// A run stopped because its [`Cancel`] flag was set: not a failure of the problem.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("cancelled at t = {t}")]
pub struct Cancelled {
    /// The time reached (the end of the last accepted step).
    pub t: f64,
}

/// How a caller watches and stops a run. The default watches nothing and never
/// stops: a run with it is the run without one, bit for bit.
#[derive(Default)]
pub struct RunControl<'a> {
    /// Checked before every attempted step (accepted or rejected).
    pub cancel: Option<Cancel>,
    /// Called with the time reached after every accepted step.
    pub progress: Option<&'a mut dyn FnMut(f64)>,
}

impl<'a> RunControl<'a> {
    /// No cancellation, no progress.
    pub fn new() -> Self {
        RunControl::default()
    }

    /// Stops the run when `cancel` is set.
    pub fn with_cancel(mut self, cancel: Cancel) -> Self {
        self.cancel = Some(cancel);
        self
    }

    /// Reports the time of every accepted step to `progress`.
    pub fn with_progress(mut self, progress: &'a mut dyn FnMut(f64)) -> Self {
        self.progress = Some(progress);
        self
    }

    /// `Err(Cancelled { t })` if the run has been cancelled.
    #[inline]
    pub fn check(&self, t: f64) -> Result<(), Cancelled> {
        match &self.cancel {
            Some(c) if c.is_cancelled() => Err(Cancelled { t }),
            _ => Ok(()),
        }
    }

    /// Reports an accepted step ending at `t`.
    #[inline]
    pub fn report(&mut self, t: f64) {
        if let Some(p) = self.progress.as_mut() {
            p(t);
        }
    }
}

impl std::fmt::Debug for RunControl<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunControl")
            .field("cancel", &self.cancel)
            .field("progress", &self.progress.as_ref().map(|_| "FnMut(f64)"))
            .finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_one_flag_across_threads() {
        let c = Cancel::new();
        let other = c.clone();
        assert!(!c.is_cancelled());
        std::thread::spawn(move || other.cancel()).join().unwrap();
        assert!(c.is_cancelled());
        let control = RunControl::new().with_cancel(c);
        assert_eq!(control.check(1.5), Err(Cancelled { t: 1.5 }));
        assert_eq!(RunControl::new().check(1.5), Ok(()));
    }
}
