//! `formation`: describe a multi-robot formation in a `.formation` file, simulate it,
//! and check the theory of Ghommam et al. (2010) on it. A thin program over the
//! `formation-core`, `formation-dsl` and `formation-verify` crates, through the
//! program's own library (`src/lib.rs`).

use clap::Parser;
use formation_cli::{args, commands, interrupt};

fn main() {
    interrupt::install();
    let args = args::Cli::parse();
    interrupt::exit(commands::run(args))
}
