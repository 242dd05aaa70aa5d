//! How a caller watches and stops [`crate::verify_with`] and [`crate::tune_with`]:
//! one shape for both, after core's [`formation_core::RunControl`]. The library
//! installs no signal handler; the caller (the binary, a notebook, a GUI) owns the
//! [`Cancel`] flag and sets it from anywhere, another thread included.
//!
//! The flag is checked in every long loop — each sampled case, each branch-and-bound
//! box, each bisection step, each integration step of a simulation a claim runs —
//! and once set it stays set, so a loop cut short is always seen afterwards: the
//! cut-short result is thrown away ([`Stopped`]), never reported as proved or held.

use formation_core::{Cancel, Cancelled, NumericalFailure, RunControl};

/// A progress callback: `(done, total, what)`.
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize, &str);

/// What the caller of `verify` or `tune` watches and may stop. The default watches
/// nothing and never stops: a run with it is the plain run.
#[derive(Default)]
pub struct Control<'a> {
    /// Stops the run at its next case, box, step or claim; the run then returns its
    /// `Cancelled` error and no partial result.
    pub cancel: Option<Cancel>,
    /// Called as `(done, total, what)`: by `verify` after each selected claim (`what`
    /// its id), by `tune` after each phase or candidate (`what` says which).
    pub progress: Option<Progress<'a>>,
}

impl<'a> Control<'a> {
    /// No cancellation, no progress.
    pub fn new() -> Self {
        Control::default()
    }

    /// Stops the run when `cancel` is set.
    pub fn with_cancel(mut self, cancel: Cancel) -> Self {
        self.cancel = Some(cancel);
        self
    }

    /// Reports progress to `progress`.
    pub fn with_progress(mut self, progress: Progress<'a>) -> Self {
        self.progress = Some(progress);
        self
    }

    /// Has the caller asked the run to stop?
    pub(crate) fn cancelled(&self) -> bool {
        is_set(self.cancel.as_ref())
    }

    /// Reports `done` of `total`, at `what`.
    pub(crate) fn report(&mut self, done: usize, total: usize, what: &str) {
        if let Some(p) = self.progress.as_mut() {
            p(done, total, what);
        }
    }
}

impl std::fmt::Debug for Control<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Control")
            .field("cancel", &self.cancel)
            .field("progress", &self.progress.as_ref().map(|_| "FnMut(usize, usize, &str)"))
            .finish()
    }
}

/// A loop stopped because the caller's flag was set: its result is incomplete and is
/// discarded (the claim or search that ran it reports nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Stopped;

/// Is `cancel` set?
#[inline]
pub(crate) fn is_set(cancel: Option<&Cancel>) -> bool {
    cancel.is_some_and(Cancel::is_cancelled)
}

/// `Err(Stopped)` if `cancel` is set.
#[inline]
pub(crate) fn check(cancel: Option<&Cancel>) -> Result<(), Stopped> {
    if is_set(cancel) {
        Err(Stopped)
    } else {
        Ok(())
    }
}

/// Why an integration a claim runs itself ended early: a numerical failure (part of
/// the claim's answer), or the caller's flag (no answer).
pub(crate) enum RunStop {
    Failed(NumericalFailure),
    Cancelled,
}

impl From<NumericalFailure> for RunStop {
    fn from(e: NumericalFailure) -> Self {
        RunStop::Failed(e)
    }
}

impl From<Cancelled> for RunStop {
    fn from(_: Cancelled) -> Self {
        RunStop::Cancelled
    }
}

/// A run control for a simulation a claim runs: stopped by `cancel` at its next step.
pub(crate) fn run_control(cancel: Option<&Cancel>) -> RunControl<'static> {
    match cancel {
        Some(c) => RunControl::new().with_cancel(c.clone()),
        None => RunControl::new(),
    }
}
