//! `formation plot FILE --out DIR [--format svg,png] [--t-end T]`.

use std::path::Path;

use formation_core::scenario::RunOptions;
use formation_core::simulate::SimulationError;
use formation_core::CoreError;

use super::{print_warnings, report_config_error};
use crate::args::PlotFormat;
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::output::{Distances, Summary};
use crate::plot::{write_figures, ImageFormat, Run};

pub fn run(file: &Path, out: &Path, formats: &[PlotFormat], overrides: SimulationOverrides) -> u8 {
    let config::Loaded { compiled, .. } = match config::load(file) {
        Ok(c) => c,
        Err(e) => return report_config_error(&e),
    };
    let scenario = match overrides.apply_to(compiled.scenario()) {
        Ok(s) => s,
        Err(e) => return report_config_error(&e),
    };
    // The directory must be writable before the run starts.
    if let Err(e) = std::fs::create_dir_all(out) {
        diagnostics::error(format!("cannot write `{}`: {e}", out.display()));
        return exit::INPUT;
    }
    print_warnings(&compiled);
    let formation = scenario.formation();
    let names: Vec<String> = formation.robots.iter().map(|r| r.name.clone()).collect();
    let mut distances = Distances::new(names.len(), formation.safety_radius);
    let mut samples = Vec::new();
    let result = scenario.simulate_with(&RunOptions::default(), crate::interrupt::control(), |s| {
        distances.record(s);
        samples.push(s.clone());
        Ok(())
    });
    let summary = match result {
        Ok(run) => Summary::new(&names, &run, &distances),
        Err(SimulationError::Core(CoreError::Numerical(e))) => {
            diagnostics::error(format!("numerical failure: {e}"));
            return exit::NUMERICAL;
        }
        Err(e @ SimulationError::Cancelled { .. }) => {
            return crate::interrupt::stopped(format!("{e}; no figures were written"))
        }
        Err(e) => {
            diagnostics::error(e);
            return exit::INPUT;
        }
    };
    let stem = file.file_stem().map_or("formation".into(), |s| s.to_string_lossy().into_owned());
    let formats: Vec<ImageFormat> = formats
        .iter()
        .map(|f| match f {
            PlotFormat::Svg => ImageFormat::Svg,
            PlotFormat::Png => ImageFormat::Png,
        })
        .collect();
    let true_theta = scenario.dynamics().map(|d| d.iter().map(|r| r.plant.theta().into()).collect());
    let run = Run { formation, samples: &samples, true_theta, shape: compiled.plot.shape.clone() };
    match write_figures(out, &stem, &run, &formats) {
        Ok(files) => {
            if !crate::ui::quiet() {
                // The same summary as `simulate`: what the figures show, in numbers.
                eprintln!("{}", summary.render());
                for f in &files {
                    eprintln!("wrote {}", f.display());
                }
            }
            exit::OK
        }
        Err(e) => {
            diagnostics::error(e);
            exit::INPUT
        }
    }
}
