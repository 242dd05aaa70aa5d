//! The `formation` program as a library: the subcommands, the trajectory layouts, the
//! run summary and the diagnostics, shared by the binary (`src/main.rs`, which only
//! parses the arguments and exits) and the Python package (`python/`), so that both
//! print and return the same things.
//!
//! The mathematics lives in `formation-core`, `formation-dsl` and `formation-verify`;
//! this crate turns their results into the program's outputs.

#![warn(missing_docs)]

mod animate;
pub mod args;
pub mod commands;
pub mod config;
mod decimal;
pub mod diagnostics;
pub mod exit;
pub mod interrupt;
pub mod layout;
mod meta;
pub mod output;
mod plot;
mod progress;
mod raster;
mod replay;
mod sha256;
pub mod terminal;
mod ui;
