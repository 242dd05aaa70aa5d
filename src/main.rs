//! `formation`: describe a multi-robot formation in a `.formation` file, simulate it,
//! and check the theory of Ghommam et al. (2010) on it. A thin program over the
//! `formation-core`, `formation-dsl` and `formation-verify` crates.

mod args;
pub mod commands;
mod config;
mod decimal;
mod diagnostics;
mod interrupt;
mod layout;
mod meta;
mod output;
mod plot;
mod progress;
mod replay;
mod sha256;
mod terminal;
mod ui;

use clap::Parser;

/// Exit statuses shared by every subcommand.
pub mod exit {
    /// Success.
    pub const OK: u8 = 0;
    /// Ran, and the answer is no (a refuted claim, infeasible limits).
    pub const NO: u8 = 1;
    /// Input, usage or I/O error.
    pub const INPUT: u8 = 2;
    /// A numerical failure during a run.
    pub const NUMERICAL: u8 = 3;
}

fn main() {
    interrupt::install();
    let args = args::Cli::parse();
    interrupt::exit(commands::run(args))
}
