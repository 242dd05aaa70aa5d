//! `formation completions SHELL` and `formation man`: generated from the clap
//! definitions, so they never drift from the real flags.

use clap::CommandFactory;

use super::write_text;
use crate::args::{Cli, Shell};
use crate::exit;

/// Writes the completion script for `shell` on standard output.
pub fn completions(shell: Shell) -> u8 {
    use clap_complete::Shell as S;
    let shell = match shell {
        Shell::Bash => S::Bash,
        Shell::Zsh => S::Zsh,
        Shell::Fish => S::Fish,
        Shell::Powershell => S::PowerShell,
        Shell::Elvish => S::Elvish,
    };
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut Cli::command(), "formation", &mut script);
    match write_text(None, &String::from_utf8_lossy(&script)) {
        Ok(()) => exit::OK,
        Err(status) => status,
    }
}

/// Writes the man page (roff) on standard output.
pub fn man() -> u8 {
    let mut page = Vec::new();
    if let Err(e) = clap_mangen::Man::new(Cli::command()).render(&mut page) {
        crate::diagnostics::error(format!("cannot render the manual page: {e}"));
        return exit::INPUT;
    }
    match write_text(None, &String::from_utf8_lossy(&page)) {
        Ok(()) => exit::OK,
        Err(status) => status,
    }
}
