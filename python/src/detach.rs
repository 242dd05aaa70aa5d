//! Rust work off the GIL, stoppable by Ctrl-C.
//!
//! The work runs on a scoped worker thread; the calling thread releases the GIL and
//! waits for it in slices of [`SLICE`], taking the GIL back between slices to run
//! Python's signal handlers (`check_signals`). When a handler raises (a Ctrl-C is
//! `KeyboardInterrupt`), the work's [`Cancel`] is set, the worker stops at its next
//! check (an integration step, a sampled case, a branch-and-bound box) and the
//! exception propagates. Off the main thread (a Dask worker) `check_signals` never
//! raises and this is a plain call.

use std::sync::{mpsc, Mutex};
use std::time::Duration;

use formation_core::Cancel;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// How long the calling thread waits between two signal checks (the issue asks ≤ 100 ms).
pub const SLICE: Duration = Duration::from_millis(50);

/// Runs `work(cancel)` on a worker thread with the GIL released; a signal handler that
/// raises sets `cancel`, waits for the work to stop and returns the handler's error.
pub fn run<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce(&Cancel) -> T + Send,
{
    let cancel = Cancel::new();
    let cancel = &cancel;
    std::thread::scope(|scope| {
        let (done, result) = mpsc::channel();
        // A `Receiver` is not `Sync`; the GIL-free closures borrow it through a lock.
        let result = Mutex::new(result);
        let recv = |timeout: Option<Duration>| {
            let r = result.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            match timeout {
                Some(t) => r.recv_timeout(t),
                None => r.recv().map_err(|_| mpsc::RecvTimeoutError::Disconnected),
            }
        };
        let worker = std::thread::Builder::new()
            .name("formation".into())
            .spawn_scoped(scope, move || {
                let _ = done.send(work(cancel));
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start a worker thread: {e}")))?;
        loop {
            match py.detach(|| recv(Some(SLICE))) {
                Ok(value) => return Ok(value),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(raised) = py.check_signals() {
                        cancel.cancel();
                        // The worker stops at its next check; its partial result is dropped.
                        let _ = py.detach(|| recv(None));
                        return Err(raised);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    // The worker ended without a result: it panicked. Say so in Python.
                    let why = match worker.join() {
                        Err(panic) => panic
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_else(|| "unknown panic".into()),
                        Ok(()) => "no result".into(),
                    };
                    return Err(PyRuntimeError::new_err(format!(
                        "internal error in formation (please report it): {why}"
                    )));
                }
            }
        }
    })
}
