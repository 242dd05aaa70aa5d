//! The subcommands, each turning validated configuration into output and an exit status.

mod check;
mod docs;
mod plot;
pub mod simulate;
mod sweep;
mod tune;
pub mod verify;

use std::io;
use std::path::Path;

use crate::args::{Cli, Command, Format};
use crate::config::{ConfigError, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::ui;

/// Runs one invocation and returns its exit status.
pub fn run(cli: Cli) -> u8 {
    let check_json = matches!(cli.command, Command::Check { json: true, .. });
    ui::init_with_json(&cli.global, check_json);
    match cli.command {
        Command::Check { file, show_derivatives, json } => check::run(&file, show_derivatives, json),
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
            no_safety,
            sweep,
            converged_below,
        } => {
            let overrides = SimulationOverrides { t_end, output_step, rtol, atol };
            let format = match trajectory_format(format, out.as_deref()) {
                Ok(f) => f,
                Err(status) => return status,
            };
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
                    no_safety,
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
        Command::Plot {
            file,
            out,
            format,
            t_end,
            no_safety,
            animate,
            fps,
            duration,
            size,
            dpi,
            font_size,
        } => {
            let overrides = SimulationOverrides { t_end, ..SimulationOverrides::default() };
            let options = animation_timing(animate, fps, duration)
                .and_then(|a| Ok((a, plot_style(size.as_deref(), dpi, font_size)?)));
            match options {
                Ok((animation, style)) => {
                    plot::run(&file, &out, &format, overrides, animation, style, no_safety)
                }
                Err(message) => {
                    diagnostics::error(message);
                    exit::INPUT
                }
            }
        }
        Command::Verify { file, json, samples, seed, only, margins, out } => {
            let json = match report_is_json(json, out.as_deref()) {
                Ok(j) => j,
                Err(status) => return status,
            };
            let options = formation_verify::VerifyOptions {
                file: file.display().to_string(),
                samples,
                seed,
                only,
                margins,
            };
            verify::run(&file, json, &options, out.as_deref())
        }
        Command::Tune { file, json, write } => tune::run(&file, json, write.as_deref()),
        Command::Completions { shell } => docs::completions(shell),
        Command::Man => docs::man(),
    }
}

/// `--animate`'s timing from `--fps` and `--duration`, checked before any work: a
/// value out of range, or either without `--animate`, is a usage error.
fn animation_timing(
    animate: bool,
    fps: Option<i64>,
    duration: Option<f64>,
) -> Result<Option<crate::animate::Timing>, String> {
    if !animate {
        return match (fps, duration) {
            (Some(_), _) => Err("--fps applies to --animate".into()),
            (_, Some(_)) => Err("--duration applies to --animate".into()),
            _ => Ok(None),
        };
    }
    let fps = fps.unwrap_or(20);
    if !(1..=100).contains(&fps) {
        return Err(format!(
            "--fps must be a whole number from 1 to 100 (GIF counts time in 1/100 s), not {fps}"
        ));
    }
    let duration = duration.unwrap_or(crate::animate::DEFAULT_DURATION);
    if !(duration.is_finite() && (0.01..=3600.0).contains(&duration)) {
        return Err(format!("--duration must be from 0.01 to 3600 seconds, not {duration}"));
    }
    Ok(Some(crate::animate::Timing { fps: fps as u32, duration }))
}

/// `--size WxH`, `--dpi` and `--font-size`, checked before any work.
fn plot_style(
    size: Option<&str>,
    dpi: Option<f64>,
    font_size: Option<f64>,
) -> Result<crate::plot::Style, String> {
    let mut style = crate::plot::Style::default();
    if let Some(text) = size {
        let parsed = text
            .split_once(['x', 'X'])
            .and_then(|(w, h)| Some((w.parse::<u32>().ok()?, h.parse::<u32>().ok()?)));
        match parsed {
            Some((w, h)) if (200..=8000).contains(&w) && (150..=8000).contains(&h) => style.size = (w, h),
            _ => {
                return Err(format!(
                    "--size must be WxH with W from 200 to 8000 and H from 150 to 8000 pixels, not `{text}`"
                ))
            }
        }
    }
    if let Some(d) = dpi {
        if !(d.is_finite() && (24.0..=600.0).contains(&d)) {
            return Err(format!("--dpi must be from 24 to 600, not {d}"));
        }
        style.dpi = d;
    }
    if let Some(f) = font_size {
        if !(f.is_finite() && (6.0..=48.0).contains(&f)) {
            return Err(format!("--font-size must be from 6 to 48 pixels, not {f}"));
        }
        style.font_size = f;
    }
    // The largest PNG, the overview at this size and dpi, within 200 megapixels.
    let scale = style.dpi / 96.0;
    let pixels = (2.0 * style.size.0 as f64 * scale) * (2.0 * style.size.1 as f64 * scale);
    if pixels > 2e8 {
        return Err(format!(
            "--size {}x{} at --dpi {} makes an overview of {:.0} megapixels; at most 200",
            style.size.0,
            style.size.1,
            style.dpi,
            pixels / 1e6
        ));
    }
    Ok(style)
}

/// The extension of `--out`, if it names a file that is (or will be) a regular one:
/// devices such as /dev/null have no format to infer.
fn out_extension(out: Option<&Path>) -> Option<Option<String>> {
    let out = out?;
    if out.exists() && !out.is_file() {
        return None;
    }
    Some(out.extension().map(|e| e.to_string_lossy().to_lowercase()))
}

/// `--format`, else the format `--out`'s extension names (`.csv`, `.json`), else CSV;
/// another extension without `--format` is a usage error (exit 2).
fn trajectory_format(explicit: Option<Format>, out: Option<&Path>) -> Result<Format, u8> {
    if let Some(f) = explicit {
        return Ok(f);
    }
    match out_extension(out) {
        None => Ok(Format::Csv),
        Some(Some(e)) if e == "csv" => Ok(Format::Csv),
        Some(Some(e)) if e == "json" => Ok(Format::Json),
        Some(_) => {
            diagnostics::error(format!(
                "cannot tell the output format from `{}`: name it `*.csv` or `*.json`, or pass `--format csv|json`",
                out.map_or(String::new(), |p| p.display().to_string())
            ));
            Err(exit::INPUT)
        }
    }
}

/// `--json`, or an `--out` ending in `.json`; `.txt` (or no `--out`) is the readable
/// report; another extension without `--json` is a usage error (exit 2).
fn report_is_json(json: bool, out: Option<&Path>) -> Result<bool, u8> {
    if json {
        return Ok(true);
    }
    match out_extension(out) {
        None => Ok(false),
        Some(Some(e)) if e == "json" => Ok(true),
        Some(Some(e)) if e == "txt" => Ok(false),
        Some(_) => {
            diagnostics::error(format!(
                "cannot tell the report format from `{}`: name it `*.json` or `*.txt`, or pass `--json`",
                out.map_or(String::new(), |p| p.display().to_string())
            ));
            Err(exit::INPUT)
        }
    }
}

/// Standard output was closed by its reader (`| head`): stop quietly with success,
/// as other Unix tools do.
pub fn is_closed_pipe(e: &io::Error) -> bool {
    e.kind() == io::ErrorKind::BrokenPipe
}

/// The exit status for a failed write: 0 for a closed pipe (quietly), else the
/// message and 2.
fn write_failure(what: &str, out: Option<&Path>, e: &io::Error) -> u8 {
    if is_closed_pipe(e) {
        return exit::OK;
    }
    let shown = out.map_or("standard output".into(), |p| format!("`{}`", p.display()));
    diagnostics::error(format!("cannot write {what}{shown}: {e}"));
    exit::INPUT
}

/// Reports a configuration error on standard error; returns exit status 2.
fn report_config_error(e: &ConfigError) -> u8 {
    match e {
        ConfigError::Compile(d) => {
            // One report per error, each with its own source excerpt.
            for e in d.errors() {
                diagnostics::emit(e);
            }
            if d.errors().len() > 1 && !ui::json_messages() {
                eprintln!("{} errors", d.errors().len());
            }
        }
        other => diagnostics::error(other),
    }
    exit::INPUT
}

/// Writes `text` to `out` (atomically) or standard output; an I/O error is exit 2,
/// a closed pipe `Err(0)` (stop quietly).
fn write_text(out: Option<&Path>, text: &str) -> Result<(), u8> {
    use std::io::Write as _;
    let fail = |e: std::io::Error| write_failure("", out, &e);
    let mut dest = crate::output::Output::create(out).map_err(fail)?;
    dest.writer().write_all(text.as_bytes()).map_err(fail)?;
    dest.commit().map_err(fail)
}

/// Prints the file's warnings (e.g. a violated (21)) on standard error.
fn print_warnings(compiled: &formation_dsl::Compiled) {
    for w in &compiled.warnings {
        diagnostics::emit(w);
    }
}
