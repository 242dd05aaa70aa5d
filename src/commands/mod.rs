//! The subcommands, each turning validated configuration into output and an exit status.

mod check;
mod plot;
pub mod simulate;
mod sweep;
mod tune;
mod verify;

use crate::args::{Cli, Command};
use crate::config::{ConfigError, SimulationOverrides};
use crate::diagnostics;
use crate::exit;

/// Runs one invocation and returns its exit status.
pub fn run(cli: Cli) -> u8 {
    match cli.command {
        Command::Check { file, show_derivatives } => check::run(&file, show_derivatives),
        Command::Simulate {
            file,
            out,
            format,
            t_end,
            output_step,
            rtol,
            atol,
            layout,
            meta,
            from,
            claim,
            sweep,
            converged_below,
        } => {
            let overrides = SimulationOverrides { t_end, output_step, rtol, atol };
            if sweep.is_empty() {
                let replay = from.as_deref().zip(claim.as_deref());
                let req = simulate::Request {
                    file: &file,
                    out: out.as_deref(),
                    format,
                    layout,
                    meta: meta.as_deref(),
                    overrides,
                    replay,
                };
                return simulate::run(&req);
            }
            // A sweep writes a table of points, not a trajectory.
            let trajectory_only = [
                ("--layout long", layout == crate::args::Layout::Long),
                ("--meta", meta.is_some()),
                ("--from", from.is_some()),
            ];
            if let Some((flag, _)) = trajectory_only.iter().find(|(_, given)| *given) {
                diagnostics::error(format!("{flag} applies to a trajectory, not to --sweep"));
                return exit::INPUT;
            }
            sweep::run(&file, out.as_deref(), format, overrides, &sweep, converged_below)
        }
        Command::Plot { file, out, format, t_end } => {
            let overrides = SimulationOverrides { t_end, ..SimulationOverrides::default() };
            plot::run(&file, &out, &format, overrides)
        }
        Command::Verify { file, json, samples, seed, only, out } => {
            let options =
                formation_verify::VerifyOptions { file: file.display().to_string(), samples, seed, only };
            verify::run(&file, json, &options, out.as_deref())
        }
        Command::Tune { file, json, write } => tune::run(&file, json, write.as_deref()),
    }
}

/// Reports a configuration error on standard error; returns exit status 2.
fn report_config_error(e: &ConfigError) -> u8 {
    match e {
        ConfigError::Compile(d) => {
            // One report per error, each with its own source excerpt.
            for e in d.errors() {
                eprint!("{}", diagnostics::render(e));
            }
            if d.errors().len() > 1 {
                eprintln!("{} errors", d.errors().len());
            }
        }
        other => diagnostics::error(other),
    }
    exit::INPUT
}

/// Writes `text` to `out` (atomically) or standard output; an I/O error is exit 2.
fn write_text(out: Option<&std::path::Path>, text: &str) -> Result<(), u8> {
    use std::io::Write as _;
    let fail = |e: std::io::Error| {
        let shown = out.map_or("standard output".into(), |p| format!("`{}`", p.display()));
        diagnostics::error(format!("cannot write {shown}: {e}"));
        exit::INPUT
    };
    let mut dest = crate::output::Output::create(out).map_err(fail)?;
    dest.writer().write_all(text.as_bytes()).map_err(fail)?;
    dest.commit().map_err(fail)
}

/// Prints the file's warnings (e.g. a violated (21)) on standard error.
fn print_warnings(compiled: &formation_dsl::Compiled) {
    for w in &compiled.warnings {
        eprint!("{}", diagnostics::render(w));
    }
}
