//! `formation simulate FILE [--out PATH] [--format csv|json] [--t-end T] …`.

use std::path::Path;

use formation_core::dynamic_loop::DynamicLoop;
use formation_core::plant::{simulate_plant, PlantOptions, SampledControl};
use formation_core::simulate::{
    output_count, simulate, simulate_loop, validate_settings, RunStats, Sample, SimulationError,
};
use formation_core::{CoreError, SimulationSettings};
use formation_dsl::Compiled;

use super::{print_warnings, report_config_error};
use crate::args::Format;
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::output::{self, JsonHead, JsonWriter, Output, Summary};
use crate::progress::Progress;

pub fn run(file: &Path, out: Option<&Path>, format: Format, overrides: SimulationOverrides) -> u8 {
    let compiled = match config::load(file) {
        Ok((_, c)) => c,
        Err(e) => return report_config_error(&e),
    };
    let settings = match overrides.apply(compiled.simulate) {
        Ok(s) => s,
        Err(e) => return report_config_error(&e),
    };
    if let Err(e) = validate_settings(&settings) {
        diagnostics::error(e);
        return exit::INPUT;
    }
    print_warnings(&compiled);
    let formation = &compiled.formation;
    let names: Vec<String> = formation.robots.iter().map(|r| r.name.clone()).collect();
    // Open the destination before the run: an unwritable path is an I/O error up front.
    let mut dest = match Output::create(out) {
        Ok(d) => d,
        Err(e) => {
            return super::write_failure("", out, &e);
        }
    };
    let options = plant_options(&compiled);
    // Counted, never walked: the grid is bounded by validate_settings, but counting it
    // by iteration would still cost as much as the run's bookkeeping.
    let progress = Progress::new("simulate", output_count(settings.t_end, settings.output_step) as u64);
    let columns = output::Columns { dynamic: compiled.dynamics.is_some(), commanded: options.saturate };
    let mut distances = output::Distances::new(names.len(), formation.safety_radius);
    let result = match format {
        Format::Csv => {
            let w = dest.writer();
            let mut rows = output::CsvRows::new(columns);
            output::write_csv_header(w, &names, columns).map_err(SimulationError::from).and_then(|()| {
                let run = run_loop(&compiled, &settings, &options, |s| {
                    distances.record(s);
                    progress.tick();
                    rows.push(w, s)
                });
                // Also after a failure: the samples before it are written.
                let written = rows.finish(w);
                let run = run?;
                written?;
                Ok(run)
            })
        }
        Format::Json => {
            let head =
                JsonHead { formation: &formation.name, robots: &names, settings: &settings, plant: &options };
            let w = dest.writer();
            JsonWriter::start(w, &head).map_err(SimulationError::from).and_then(|mut jw| {
                let run = run_loop(&compiled, &settings, &options, |s| {
                    distances.record(s);
                    progress.tick();
                    jw.sample(w, s)
                })?;
                jw.finish(w, &Summary::new(&names, &run, &distances))?;
                Ok(run)
            })
        }
    };
    progress.finish();
    let run = match result {
        Ok(run) => run,
        Err(SimulationError::Core(CoreError::Numerical(e))) => {
            diagnostics::error(format!("numerical failure: {e}"));
            return exit::NUMERICAL;
        }
        Err(SimulationError::Core(e)) => {
            diagnostics::error(e);
            return exit::INPUT;
        }
        // A reader that closed the pipe (`| head`) ends the program at once, quietly.
        Err(SimulationError::Io(e)) if super::is_closed_pipe(&e) => return exit::OK,
        Err(SimulationError::Io(e)) => {
            diagnostics::error(format!("writing the trajectory failed: {e}"));
            return exit::INPUT;
        }
    };
    if let Err(e) = dest.commit() {
        if super::is_closed_pipe(&e) {
            return exit::OK;
        }
        diagnostics::error(format!("writing the trajectory failed: {e}"));
        return exit::INPUT;
    }
    if !crate::ui::quiet() {
        eprintln!("{}", Summary::new(&names, &run, &distances).render());
    }
    exit::OK
}

/// The plant the file asks for: saturation when robots have limits, sampled-data
/// control when `simulate { sample_period }` is set (`verify` never uses these).
pub fn plant_options(c: &Compiled) -> PlantOptions {
    let saturate = c.formation.robots.iter().any(|r| {
        let l = r.limits;
        l.v_max.is_some() || l.omega_max.is_some() || l.tau_max.is_some()
    });
    let sampled = c.sampled.sample_period.map(|period| SampledControl {
        period,
        delay: c.sampled.delay.unwrap_or(0.0),
        noise: c.sampled.noise,
        seed: c.sampled.seed.unwrap_or(0),
    });
    PlantOptions { saturate, sampled }
}

/// A finished run: the loop's statistics and, for a realistic plant, its own.
pub struct RunResult {
    /// Steps, V, ṡᵢ, the last sample.
    pub stats: RunStats,
    /// Per robot, samples with a saturated input (saturation active only).
    pub saturated: Option<Vec<u64>>,
}

/// Simulates the file's loop — dynamic (29)–(35) for `controller dynamic`, else
/// kinematic — ideal, or with the plant of [`plant_options`].
pub fn run_loop(
    compiled: &Compiled,
    settings: &SimulationSettings,
    options: &PlantOptions,
    sink: impl FnMut(&Sample) -> std::io::Result<()>,
) -> Result<RunResult, SimulationError> {
    if !options.is_ideal() {
        let p = simulate_plant(&compiled.formation, compiled.dynamics.as_deref(), settings, options, sink)?;
        return Ok(RunResult { stats: p.run, saturated: options.saturate.then_some(p.saturated_samples) });
    }
    let stats = match &compiled.dynamics {
        Some(d) => simulate_loop(DynamicLoop::new(&compiled.formation, d), settings, sink),
        None => simulate(&compiled.formation, settings, sink),
    }?;
    Ok(RunResult { stats, saturated: None })
}
