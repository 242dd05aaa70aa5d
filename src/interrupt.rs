//! SIGINT and SIGTERM. The libraries install no signal handler: they stop at their
//! next step or sub-box when a [`Cancel`] is set. The binary owns that flag: the
//! first signal sets it, the command returns its `Cancelled` error and drops its
//! uncommitted outputs, and the program exits with 128 + the signal's number, as a
//! shell reports a process killed by it. A second signal, or a run that has not
//! stopped within [`GRACE`], falls back to removing the temporary output files and
//! exiting at once, so a step that never returns cannot make Ctrl-C useless.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::Duration;

use formation_core::{Cancel, RunControl};

use crate::output;

/// How long the running command has to stop after the first signal.
pub const GRACE: Duration = Duration::from_secs(2);

/// The flag every command's runs are given.
static CANCEL: OnceLock<Cancel> = OnceLock::new();
/// The first signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// Held by whichever thread ends the process, so that only one calls `exit`.
static EXITING: Mutex<()> = Mutex::new(());

/// The program's cancel flag (every clone is the same flag).
pub fn cancel() -> Cancel {
    CANCEL.get_or_init(Cancel::new).clone()
}

/// A run control holding [`cancel`].
pub fn control() -> RunControl<'static> {
    RunControl::new().with_cancel(cancel())
}

/// A command stopped by the signal: says where (`cancelled`, the library's
/// `Cancelled` error) and returns the exit status, 128 + the signal's number.
pub fn stopped(cancelled: impl std::fmt::Display) -> u8 {
    let signal = SIGNAL.load(Ordering::SeqCst);
    let name = match signal {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        _ => "a signal",
    };
    crate::diagnostics::error(format!("interrupted by {name}: {cancelled}"));
    u8::try_from(128 + signal).unwrap_or(u8::MAX)
}

/// Removes the temporary output files and exits with 128 + `signal`.
fn exit_on(signal: i32) -> ! {
    let _only_one = EXITING.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    output::remove_temporary_files();
    std::process::exit(128 + signal)
}

/// Handles SIGINT and SIGTERM on a thread of its own (not in the signal handler, so
/// the clean-up may allocate and lock).
pub fn install() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return;
    };
    let cancel = cancel();
    std::thread::spawn(move || {
        for signal in signals.forever() {
            if SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst).is_err() {
                // A second signal: stop now.
                exit_on(signal);
            }
            cancel.cancel();
            std::thread::spawn(move || {
                std::thread::sleep(GRACE);
                exit_on(signal);
            });
        }
    });
}

/// Ends the program with `status`, or with 128 + the signal if one was received
/// (the command stopped on it; its outputs were not committed).
pub fn exit(status: u8) -> ! {
    let signal = SIGNAL.load(Ordering::SeqCst);
    if signal != 0 {
        exit_on(signal);
    }
    let _only_one = EXITING.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    std::process::exit(i32::from(status))
}
