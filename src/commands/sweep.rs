//! `formation simulate FILE --sweep NAME=start:stop:step|NAME=a,b,… [--sweep …]
//! [--converged-below E] [--out PATH] [--format csv|json]`.

use std::path::Path;

use formation_core::plant::{check_sampled_work, SampledControl};
use formation_core::simulate::validate_settings;
use formation_core::SimulationSettings;
use formation_dsl::Compiled;
use formation_verify::sampling;
use serde::Serialize;

use super::simulate::{plant_options, run_loop};
use super::{print_warnings, report_config_error, write_text};
use crate::args::Format;
use crate::config::{self, SimulationOverrides};
use crate::diagnostics;
use crate::exit;
use crate::progress::Progress;
use crate::sweep::{converged_is_interval, grid, largest_converging, FinalError, Point, Reason, Sweep, Tail};

/// Samples of ω₀ over [0, t_end] for the (21) column, as `check` takes them.
const OMEGA0_SAMPLES: usize = 10_000;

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
    let compiled = match config::load(file) {
        Ok((_, c)) => c,
        Err(e) => return report_config_error(&e),
    };
    let points = match grid(sweeps) {
        Ok(p) => p,
        Err(e) => {
            diagnostics::error(format!("--sweep: {e}"));
            return exit::INPUT;
        }
    };
    let label = |values: &[f64]| -> String {
        sweeps.iter().zip(values).map(|(s, v)| format!("{}={v}", s.name)).collect::<Vec<_>>().join(" ")
    };
    // Every point must be a valid file: check them all before running any.
    let mut cases = Vec::with_capacity(points.len());
    for values in points {
        let mut c = compiled.clone();
        for (s, &v) in sweeps.iter().zip(&values) {
            c = match s.apply(&c, v) {
                Ok(c) => c,
                Err(e) => {
                    diagnostics::error(format!("--sweep {}={v}: {e}", s.name));
                    return exit::INPUT;
                }
            };
        }
        let settings = match overrides.apply(c.simulate) {
            Ok(s) => s,
            Err(e) => return report_config_error(&e),
        };
        if let Err(e) = validate_settings(&settings) {
            diagnostics::error(format!("--sweep {}: {e}", label(&values)));
            return exit::INPUT;
        }
        // A swept sample period or delay (or t_end) must leave the sampled run bounded.
        if let Some(period) = c.sampled.sample_period {
            let sc = SampledControl { period, delay: c.sampled.delay.unwrap_or(0.0), noise: None, seed: 0 };
            if let Err(e) = check_sampled_work(&sc, settings.t_end) {
                diagnostics::error(format!("--sweep {}: {e}", label(&values)));
                return exit::INPUT;
            }
        }
        cases.push((values, c, settings));
    }
    warn_gain_condition(&compiled, &label, &cases);
    if let Err(e) = sampling::threads_from_env() {
        diagnostics::error(e);
        return exit::INPUT;
    }
    let names: Vec<&str> = sweeps.iter().map(|s| s.name.as_str()).collect();
    let progress = Progress::new(format!("sweep {}", names.join(" × ")), cases.len() as u64);
    // Points run on `threads` threads (FORMATION_THREADS; default: all cores), one at
    // a time as threads come free; each result lands in its own slot, so the report
    // does not depend on the thread count.
    let threads = sampling::thread_count(cases.len());
    let points = sampling::parallel_map(
        cases.len(),
        threads,
        || (),
        |_, k| {
            let (values, c, settings) = &cases[k];
            let point = run_point(values.clone(), c, settings, converged_below);
            progress.tick();
            point
        },
    );
    progress.finish();
    let one_dimensional = sweeps.len() == 1;
    let largest = largest_converging(&points).filter(|_| one_dimensional);
    let interval = one_dimensional.then(|| converged_is_interval(&points));
    let converged = points.iter().filter(|p| p.converged).count();
    let robots: Vec<&str> = compiled.formation.robots.iter().map(|r| r.name.as_str()).collect();
    let text = match format {
        Format::Json => {
            let report = Report {
                formation: &compiled.formation.name,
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
/// violates (21) as the file does, else one line naming the points that violate it.
fn warn_gain_condition(
    base: &Compiled,
    label: &dyn Fn(&[f64]) -> String,
    cases: &[(Vec<f64>, Compiled, SimulationSettings)],
) {
    let violates = |c: &Compiled, t_end: f64| {
        let sy = &c.formation.sync;
        sy.forward_margin(sy.sampled_inf_omega0(t_end, OMEGA0_SAMPLES)) <= 0.0
    };
    let bad: Vec<String> =
        cases.iter().filter(|(_, c, s)| violates(c, s.t_end)).map(|(v, _, _)| label(v)).collect();
    if !base.warnings.is_empty() && bad.len() == cases.len() {
        print_warnings(base);
    } else if !bad.is_empty() {
        diagnostics::warning(format!(
            "gain condition (21) eps_omega < inf omega0 (1 - kappa1)(1 - kappa3) is violated at {}; \
             `verify` reports claim (21) refuted there",
            bad.join(", ")
        ));
    }
}

/// Simulates one point of the sweep.
fn run_point(values: Vec<f64>, c: &Compiled, settings: &SimulationSettings, converged_below: f64) -> Point {
    let mut tail = Tail::new(settings.t_end);
    let options = plant_options(c);
    let sync = &c.formation.sync;
    let eq21 = sync.forward_margin(sync.sampled_inf_omega0(settings.t_end, OMEGA0_SAMPLES)) > 0.0;
    let result = run_loop(c, settings, &options, |s| {
        tail.record(s);
        Ok(())
    });
    match result {
        Ok(run) => {
            let converged = tail.max < converged_below;
            Point {
                values,
                converged,
                reason: if converged { Reason::Converged } else { Reason::AboveTolerance },
                eq21,
                tail_error: tail.max,
                final_errors: c
                    .formation
                    .robots
                    .iter()
                    .zip(&run.stats.last.robots)
                    .map(|(n, r)| FinalError { robot: n.name.clone(), xe: r.xe, ye: r.ye, thetae: r.thetae })
                    .collect(),
                failure: None,
            }
        }
        Err(e) => Point {
            values,
            converged: false,
            reason: Reason::NumericalFailure,
            eq21,
            tail_error: f64::INFINITY,
            final_errors: Vec::new(),
            failure: Some(e.to_string()),
        },
    }
}
