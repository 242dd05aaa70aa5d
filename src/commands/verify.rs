//! `formation verify FILE [--json] [--samples N] [--seed S] [--only ID,...] [--out PATH]`.

use std::path::Path;

use formation_core::resolution::MAX_VERIFY_SAMPLES;
use formation_core::Scenario;
use formation_verify::{verify_with, Control, Report, VerifyError, VerifyOptions, CLAIMS};

use super::{print_warnings, report_config_error, write_text};
use crate::config;
use crate::diagnostics;
use crate::exit;
use crate::progress::Progress;

/// The report of `verify` on `scenario`: the claims, and the program's warning when
/// the file's plant is not the ideal loop the claims are about.
pub fn report(
    scenario: &Scenario,
    options: &VerifyOptions,
    control: Control<'_>,
) -> Result<Report, VerifyError> {
    let mut report = verify_with(scenario, options, control)?;
    let plant = scenario.plant();
    let warning = match (plant.saturate, plant.sampled.is_some()) {
        (false, false) => None,
        (true, false) => {
            Some("verify analyses the ideal loop: the file's actuator limits apply to `simulate` and `plot` only")
        }
        (false, true) => Some(
            "verify analyses the continuous loop, except `cert.sampled`, which certifies the file's sample \
             period and delay (linearised, without measurement noise)",
        ),
        (true, true) => Some(
            "verify analyses the ideal loop, except `cert.sampled`, which certifies the file's sample period \
             and delay (linearised, without measurement noise and saturation); the actuator limits apply to \
             `simulate` and `plot` only",
        ),
    };
    if let Some(w) = warning {
        report.warnings.push(w.into());
    }
    Ok(report)
}

/// Runs one `verify` and returns its exit status.
pub fn run(file: &Path, json: bool, options: &VerifyOptions, out: Option<&Path>) -> u8 {
    if let Some(samples) = options.samples.filter(|&n| n > MAX_VERIFY_SAMPLES) {
        return report_config_error(&config::ConfigError::TooManyCases { samples, cap: MAX_VERIFY_SAMPLES });
    }
    let config::Loaded { compiled, .. } = match config::load(file) {
        Ok(c) => c,
        Err(e) => return report_config_error(&e),
    };
    let scenario = compiled.scenario();
    print_warnings(&compiled);
    let total = options.only.as_ref().map_or(CLAIMS.len(), Vec::len) as u64;
    let progress = Progress::new("verify", total);
    let mut tick = |_: usize, _: usize, _: &str| progress.tick();
    let control = Control::new().with_cancel(crate::interrupt::cancel()).with_progress(&mut tick);
    let result = report(scenario, options, control);
    progress.finish();
    let report = match result {
        Ok(r) => r,
        // Stopped by SIGINT/SIGTERM: no report.
        Err(e @ VerifyError::Cancelled { .. }) => return crate::interrupt::stopped(e),
        Err(e) => {
            diagnostics::error(&e);
            return exit::of_verify_error(&e);
        }
    };
    let status = exit::of_report(&report);
    let text = if json {
        report.to_json() + "\n"
    } else {
        // Colour only on a terminal: never into a file.
        let color = out.is_none() && crate::terminal::default_color();
        let style = formation_verify::render::Style {
            color,
            width: crate::terminal::width(),
            exit_status: Some(status),
        };
        report.render(&style)
    };
    if let Err(status) = write_text(out, &text) {
        return status;
    }
    status
}
