//! `formation`: describe a multi-robot formation in a `.formation` file, simulate it,
//! and check the theory of Ghommam et al. (2010) on it. A thin program over the
//! `formation-core`, `formation-dsl` and `formation-verify` crates.

mod animate;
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
mod raster;
mod replay;
mod sha256;
mod terminal;
mod ui;

use clap::Parser;

pub mod exit;

fn main() {
    interrupt::install();
    let args = args::Cli::parse();
    interrupt::exit(commands::run(args))
}
