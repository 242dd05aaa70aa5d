//! `formation simulate FILE [--out PATH] [--format csv|json] [--layout wide|long]
//! [--meta PATH] [--from REPORT.json --claim ID] [--t-end T] …`.

use std::path::Path;

use formation_core::plant::PlantOptions;
use formation_core::scenario::RunOptions;
use formation_core::simulate::{output_count, Sample, SimulationError};
use formation_core::CoreError;

use super::{print_warnings, report_config_error};
use crate::args::{Format, Layout};
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::interrupt;
use crate::meta::{self, HashedFile, Meta};
use crate::output::{self, JsonHead, JsonWriter, Output, Shape, Summary};
use crate::progress::Progress;
use crate::sha256::{Hashing, Sha256};

/// One `simulate` invocation (without `--sweep`).
pub struct Request<'a> {
    /// The .formation file.
    pub file: &'a Path,
    /// `--out`.
    pub out: Option<&'a Path>,
    /// `--format`.
    pub format: Format,
    /// `--layout` (CSV only).
    pub layout: Layout,
    /// `--meta`.
    pub meta: Option<&'a Path>,
    /// `--t-end` and friends.
    pub overrides: SimulationOverrides,
    /// `--from REPORT --claim ID`.
    pub replay: Option<(&'a Path, &'a str)>,
    /// `--no-safety`: run without the file's safety filter.
    pub no_safety: bool,
}

/// Runs one `simulate` and returns its exit status.
pub fn run(req: &Request<'_>) -> u8 {
    let (file, out, format) = (req.file, req.out, req.format);
    let config::Loaded { source, compiled } = match config::load(file) {
        Ok(c) => c,
        Err(e) => return report_config_error(&e),
    };
    if req.layout == Layout::Long && format == Format::Json {
        diagnostics::error(
            "--layout long applies to CSV output; JSON samples already hold one record per robot",
        );
        return exit::INPUT;
    }
    let replay = match req.replay {
        Some((report, claim)) => match crate::replay::prepare(report, claim, file, compiled.scenario()) {
            Ok(r) => Some(r),
            Err(e) => {
                diagnostics::error(e);
                return exit::INPUT;
            }
        },
        None => None,
    };
    let scenario = match req.overrides.apply_to(compiled.scenario()) {
        Ok(s) => s,
        Err(e) => return report_config_error(&e),
    };
    let settings = *scenario.simulation();
    print_warnings(&compiled);
    let formation = scenario.formation();
    let names: Vec<String> = formation.robots.iter().map(|r| r.name.clone()).collect();
    // Open the destination before the run: an unwritable path is an I/O error up front.
    let mut dest = match Output::create(out) {
        Ok(d) => d,
        Err(e) => {
            return super::write_failure("", out, &e);
        }
    };
    // A replay runs the ideal loop, the one the claims are about.
    let options = if replay.is_some() { PlantOptions::default() } else { scenario.plant() };
    // Counted, never walked: the grid is bounded by validate_settings, but counting it
    // by iteration would still cost as much as the run's bookkeeping.
    let progress = Progress::new("simulate", output_count(settings.t_end, settings.output_step) as u64);
    let filtered = scenario.safety().is_some() && !req.no_safety && replay.is_none();
    let columns = output::Columns {
        dynamic: scenario.dynamics().is_some(),
        commanded: options.saturate,
        safety: filtered,
    };
    let shape = match req.layout {
        Layout::Wide => Shape::Wide,
        Layout::Long => Shape::long(&names, columns),
    };
    let mut distances = output::Distances::new(names.len(), formation.safety_radius);
    let mut watch = replay.as_ref().map(|r| crate::replay::Watch::new(r.prediction.clone()));
    let t0 = replay.as_ref().map_or(0.0, |r| r.t0);
    let mut observe = |s: &Sample| {
        distances.record(s);
        if let Some(w) = &mut watch {
            w.record(s);
        }
        progress.tick();
    };
    let run_any = |sink: &mut dyn FnMut(&Sample) -> std::io::Result<()>| match &replay {
        Some(r) => crate::replay::run_from(&scenario, &r.spec, t0, interrupt::control(), sink),
        None => {
            let run = if filtered { RunOptions::default() } else { RunOptions::default().unfiltered() };
            scenario.simulate_with(&run, interrupt::control(), sink)
        }
    };
    let mut hashing = Hashing::new(dest.writer(), req.meta.is_some());
    let result = match format {
        Format::Csv => {
            let w = &mut hashing;
            let mut rows = output::CsvRows::new(columns, shape);
            output::write_csv_header(w, &names, columns, rows.shape())
                .map_err(SimulationError::from)
                .and_then(|()| {
                    let run = run_any(&mut |s| {
                        observe(s);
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
            let w = &mut hashing;
            let json = (|| {
                let mut jw = JsonWriter::start(w, &head)?;
                let run = run_any(&mut |s| {
                    observe(s);
                    jw.sample(w, s)
                })?;
                Ok::<_, SimulationError>((run, jw))
            })();
            json.and_then(|(run, jw)| {
                jw.finish(w, &Summary::new(&names, &run, &distances))?;
                Ok(run)
            })
        }
    };
    let (hash, bytes) = (hashing.hash.take(), hashing.bytes);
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
        // Stopped by SIGINT/SIGTERM: the output is not committed (dropped, removed).
        Err(e @ SimulationError::Cancelled { .. }) => {
            return interrupt::stopped(format!("{e}; nothing was written"))
        }
        // Kinds added later.
        Err(e) => {
            diagnostics::error(e);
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
    if let (Some(meta_path), Some(hash)) = (req.meta, hash) {
        let mut input = Sha256::default();
        input.update(source.as_bytes());
        let meta = Meta {
            tool: "formation simulate",
            tool_version: env!("CARGO_PKG_VERSION"),
            input: HashedFile {
                file: file.display().to_string(),
                sha256: input.hex(),
                bytes: source.len() as u64,
            },
            output: HashedFile {
                file: out.map_or("-".into(), |p| p.display().to_string()),
                sha256: hash.hex(),
                bytes,
            },
            format: match format {
                Format::Csv => "csv",
                Format::Json => "json",
            },
            layout: (format == Format::Csv).then_some(match req.layout {
                Layout::Wide => "wide",
                Layout::Long => "long",
            }),
            formation: &formation.name,
            robots: &names,
            settings: &settings,
            plant: &options,
            replay: replay
                .as_ref()
                .map(|r| serde_json::json!({ "report": r.report, "claim": r.claim, "t0": r.t0 })),
            columns: match format {
                Format::Csv => meta::csv_columns(&names, columns, req.layout == Layout::Long),
                Format::Json => meta::json_columns(columns),
            },
        };
        let text = serde_json::to_string_pretty(&meta).unwrap_or_default() + "\n";
        if let Err(status) = super::write_text(Some(meta_path), &text) {
            return status;
        }
    }
    if !crate::ui::quiet() {
        eprintln!("{}", Summary::new(&names, &run, &distances).render());
        if let (Some(r), Some(w)) = (&replay, &watch) {
            eprintln!(
                "replay of `{}` from `{}`: the run starts at its counterexample, t = {}",
                r.claim, r.report, r.t0
            );
            for n in &r.notes {
                eprintln!("  note: {n}");
            }
            eprintln!("{}", w.verdict(&r.claim, &names, settings.rtol.max(1e-9)));
        }
    }
    exit::OK
}
