//! `formation plot FILE --out DIR [--format svg,png] [--t-end T] [--size WxH] [--dpi D]
//! [--font-size PX] [--no-safety] [--animate [--fps N] [--duration SECONDS]]`.

use std::path::Path;

use formation_core::scenario::RunOptions;
use formation_core::simulate::SimulationError;
use formation_core::CoreError;

use super::{print_warnings, report_config_error};
use crate::animate::{write_animation, Timing};
use crate::args::PlotFormat;
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::output::{Distances, Summary};
use crate::plot::{write_figures, ImageFormat, Run, Style};

pub fn run(
    file: &Path,
    out: &Path,
    formats: &[PlotFormat],
    overrides: SimulationOverrides,
    animation: Option<Timing>,
    style: Style,
    no_safety: bool,
) -> u8 {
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
    let options = if no_safety { RunOptions::default().unfiltered() } else { RunOptions::default() };
    let result = scenario.simulate_with(&options, crate::interrupt::control(), |s| {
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
    let safety = scenario.safety().filter(|_| !no_safety).cloned();
    let run =
        Run { formation, samples: &samples, true_theta, shape: compiled.plot.shape.clone(), style, safety };
    let written = write_figures(out, &stem, &run, &formats).and_then(|mut files| {
        if let Some(timing) = animation {
            let (gif, plan) = write_animation(out, &stem, &run, timing)?;
            if let Some(asked) = plan.subsampled_from {
                // Said even with --quiet: the animation is not what was asked for.
                diagnostics::warning(format!(
                    "{asked} frames asked for ({} fps for {} s); the animation has {} frames, one every {} s",
                    timing.fps,
                    timing.duration,
                    plan.frames.len(),
                    f64::from(plan.delay) / 100.0
                ));
            }
            files.push(gif);
        }
        Ok(files)
    });
    match written {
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
