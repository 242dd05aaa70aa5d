//! `formation`: describe a multi-robot formation in a `.formation` file, simulate it,
//! and check the theory of Ghommam et al. (2010) on it. A thin program over the
//! `formation-core`, `formation-dsl` and `formation-verify` crates.

mod args;
pub mod commands;
mod config;
mod decimal;
mod diagnostics;
mod layout;
mod meta;
mod output;
mod plot;
mod progress;
mod replay;
mod sha256;
mod terminal;
mod ui;

use std::process::ExitCode;

use clap::Parser;

pub mod exit;

/// On SIGINT or SIGTERM: remove the uncommitted temporary output files, then exit
/// with 128 + the signal's number, as a shell reports a process killed by it. The
/// signal is handled on a thread of its own (not in the signal handler), so the
/// clean-up may allocate and lock.
fn remove_temporary_files_on_signal() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            output::remove_temporary_files();
            std::process::exit(128 + signal);
        }
    });
}

fn main() -> ExitCode {
    remove_temporary_files_on_signal();
    let args = args::Cli::parse();
    ExitCode::from(commands::run(args))
}
