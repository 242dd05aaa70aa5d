//! `formation simulate FILE --sweep NAME=start:stop:step|NAME=a,b,… [--sweep …]
//! [--converged-below E] [--out PATH] [--format csv|json]`.

use std::path::Path;

use formation_core::sweep::{gain_condition, Point, Sweep, SweepError, SweepPlan};
use formation_verify::sampling;
use serde::Serialize;

use super::{print_warnings, report_config_error, write_text};
use crate::args::Format;
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::progress::Progress;

#[derive(Serialize)]
struct Report<'a> {
    formation: &'a str,
    /// The swept settings, in command-line order (the order of each point's `values`).
    settings: Vec<&'a str>,
    converged_below: f64,
    points: &'a [Point],
    converged_points: usize,
    /// One-dimensional sweeps only.
    largest_converging: Option<f64>,
    /// One-dimensional sweeps only: is the converged set an interval of the values?
    converged_is_interval: Option<bool>,
}

pub fn run(
    file: &Path,
    out: Option<&Path>,
    format: Format,
    overrides: SimulationOverrides,
    sweeps: &[Sweep],
    converged_below: f64,
) -> u8 {
    if !(converged_below.is_finite() && converged_below > 0.0) {
        diagnostics::error(format!("--converged-below must be positive and finite, got {converged_below}"));
        return exit::INPUT;
    }
    let config::Loaded { compiled, .. } = match config::load(file) {
        Ok(c) => c,
        Err(e) => return report_config_error(&e),
    };
    let base = match overrides.apply_to(compiled.scenario()) {
        Ok(s) => s,
        Err(e) => return report_config_error(&e),
    };
    // Every point must be a valid scenario: all are checked before any runs.
    let plan = match SweepPlan::new(&base, sweeps) {
        Ok(p) => p,
        Err(e @ SweepError::Grid { .. }) => {
            diagnostics::error(format!("--sweep: {e}"));
            return exit::INPUT;
        }
        // `--sweep k1=0: k1 must be positive, got 0`, `--sweep t_end=…: <why the point is invalid>`.
        Err(e) => {
            diagnostics::error(format!("--sweep {e}"));
            return exit::INPUT;
        }
    };
    warn_gain_condition(&compiled, &plan);
    if let Err(e) = sampling::threads_from_env() {
        diagnostics::error(e);
        return exit::INPUT;
    }
    let names: Vec<&str> = sweeps.iter().map(|s| s.name.as_str()).collect();
    let progress = Progress::new(format!("sweep {}", names.join(" × ")), plan.points().len() as u64);
    // Points run on FORMATION_THREADS threads (default: all cores); each result lands
    // in its own slot, so the report does not depend on the thread count.
    let result = plan.run(converged_below, &|| progress.tick(), Some(&crate::interrupt::cancel()));
    progress.finish();
    // Stopped by SIGINT/SIGTERM: no partial table.
    let result = match result {
        Ok(r) => r,
        Err(e) => return crate::interrupt::stopped(format!("the sweep was {e}; nothing was written")),
    };
    let points = result.points;
    let one_dimensional = sweeps.len() == 1;
    let (largest, interval, converged) =
        (result.largest_converging, result.converged_is_interval, result.converged_points);
    let label = |values: &[f64]| plan.label(values);
    let formation = compiled.scenario().formation();
    let robots: Vec<&str> = formation.robots.iter().map(|r| r.name.as_str()).collect();
    let text = match format {
        Format::Json => {
            let report = Report {
                formation: &formation.name,
                settings: names.clone(),
                converged_below,
                points: &points,
                converged_points: converged,
                largest_converging: largest,
                converged_is_interval: interval,
            };
            serde_json::to_string_pretty(&report).unwrap_or_default() + "\n"
        }
        Format::Csv => csv(&names, &robots, &points),
    };
    if let Err(status) = write_text(out, &text) {
        return status;
    }
    if crate::ui::quiet() {
        return exit::OK;
    }
    let rule = format!("every error below {converged_below} over the last 10 % of the run");
    for p in &points {
        let worst =
            p.final_errors.iter().fold(0.0f64, |m, e| m.max(e.xe.abs()).max(e.ye.abs()).max(e.thetae.abs()));
        let verdict = if p.converged { "converged" } else { "did not converge" };
        let eq21 = if p.eq21 { "" } else { "  (21) violated" };
        match &p.failure {
            Some(f) => eprintln!("{:<12} failed: {f}", label(&p.values)),
            None => eprintln!("{:<12} {verdict:<17} largest final error {worst:.4}{eq21}", label(&p.values)),
        }
    }
    if one_dimensional {
        let name = &sweeps[0].name;
        match largest {
            Some(v) => eprintln!("largest {name} that still converges ({rule}): {v}"),
            None => eprintln!("no value converged from the first on ({rule})"),
        }
        if interval == Some(false) {
            eprintln!(
                "note: the converged values of {name} are not an interval: some converge again after a value that did not"
            );
        }
    } else {
        eprintln!("{converged} of {} points converged ({rule})", points.len());
    }
    exit::OK
}

/// The CSV table: one column per swept setting (command-line order), then
/// `converged, reason, eq21, tail_error`, then the final errors per robot.
fn csv(settings: &[&str], robots: &[&str], points: &[Point]) -> String {
    let mut s = settings.join(",");
    s += ",converged,reason,eq21,tail_error";
    for n in robots {
        s += &format!(",{n}.xe,{n}.ye,{n}.thetae");
    }
    s.push('\n');
    for p in points {
        let values: Vec<String> = p.values.iter().map(f64::to_string).collect();
        s += &format!(
            "{},{},{},{},{}",
            values.join(","),
            p.converged,
            p.reason.as_str(),
            p.eq21,
            p.tail_error
        );
        if p.final_errors.is_empty() {
            // A failed run has no final errors: empty fields keep the columns aligned.
            s += &",".repeat(3 * robots.len());
        }
        for e in &p.final_errors {
            s += &format!(",{},{},{}", e.xe, e.ye, e.thetae);
        }
        s.push('\n');
    }
    s
}

/// The (21) warning `simulate` gives, for a sweep: the file's own when every point
/// violates (21) as the file does, else one line naming the points that surely
/// violate it (the certified bracket of inf ω₀ fails even at its upper end).
fn warn_gain_condition(base: &formation_dsl::Compiled, plan: &SweepPlan) {
    let bad: Vec<String> = plan
        .points()
        .iter()
        .filter(|(_, s)| gain_condition(s) == Some(false))
        .map(|(v, _)| plan.label(v))
        .collect();
    if !base.warnings.is_empty() && bad.len() == plan.points().len() {
        print_warnings(base);
    } else if !bad.is_empty() {
        diagnostics::warning(format!(
            "gain condition (21) eps_omega < inf omega0 (1 - kappa1)(1 - kappa3) is violated at {}; \
             `verify` reports claim (21) refuted there",
            bad.join(", ")
        ));
    }
}
