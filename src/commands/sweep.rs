//! `formation simulate FILE --sweep NAME=start:stop:step [--out PATH] [--format csv|json]`.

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
use crate::sweep::{largest_converging, Point, Sweep, Tail, CONVERGED};

#[derive(Serialize)]
struct Report<'a> {
    formation: &'a str,
    setting: &'a str,
    converged_below: f64,
    points: &'a [Point],
    largest_converging: Option<f64>,
}

pub fn run(
    file: &Path,
    out: Option<&Path>,
    format: Format,
    overrides: SimulationOverrides,
    sweep: &Sweep,
) -> u8 {
    let compiled = match config::load(file) {
        Ok((_, c)) => c,
        Err(e) => return report_config_error(&e),
    };
    // Every point must be a valid file: check them all before running any.
    let mut cases = Vec::with_capacity(sweep.values.len());
    for &v in &sweep.values {
        let c = match sweep.apply(&compiled, v) {
            Ok(c) => c,
            Err(e) => {
                diagnostics::error(format!("--sweep {}={v}: {e}", sweep.name));
                return exit::INPUT;
            }
        };
        let settings = match overrides.apply(c.simulate) {
            Ok(s) => s,
            Err(e) => return report_config_error(&e),
        };
        if let Err(e) = validate_settings(&settings) {
            diagnostics::error(format!("--sweep {}={v}: {e}", sweep.name));
            return exit::INPUT;
        }
        // A swept sample period or delay (or t_end) must leave the sampled run bounded.
        if let Some(period) = c.sampled.sample_period {
            let sc = SampledControl { period, delay: c.sampled.delay.unwrap_or(0.0), noise: None, seed: 0 };
            if let Err(e) = check_sampled_work(&sc, settings.t_end) {
                diagnostics::error(format!("--sweep {}={v}: {e}", sweep.name));
                return exit::INPUT;
            }
        }
        cases.push((v, c, settings));
    }
    warn_gain_condition(&compiled, sweep, &cases);
    if let Err(e) = sampling::threads_from_env() {
        diagnostics::error(e);
        return exit::INPUT;
    }
    let progress = Progress::new(format!("sweep {}", sweep.name), cases.len() as u64);
    // Points run on `threads` threads (FORMATION_THREADS; default: all cores), one at
    // a time as threads come free; each result lands in its own slot, so the report
    // does not depend on the thread count.
    let threads = sampling::thread_count(cases.len());
    let points = sampling::parallel_map(
        cases.len(),
        threads,
        || (),
        |_, k| {
            let (value, c, settings) = &cases[k];
            let point = run_point(*value, c, settings);
            progress.tick();
            point
        },
    );
    progress.finish();
    let largest = largest_converging(&points);
    let names: Vec<&str> = compiled.formation.robots.iter().map(|r| r.name.as_str()).collect();
    let text = match format {
        Format::Json => {
            let report = Report {
                formation: &compiled.formation.name,
                setting: &sweep.name,
                converged_below: CONVERGED,
                points: &points,
                largest_converging: largest,
            };
            serde_json::to_string_pretty(&report).unwrap_or_default() + "\n"
        }
        Format::Csv => {
            let mut s = format!("{},converged,tail_error", sweep.name);
            for n in &names {
                s += &format!(",{n}.xe,{n}.ye,{n}.thetae");
            }
            s.push('\n');
            for p in &points {
                s += &format!("{},{},{}", p.value, p.converged, p.tail_error);
                for e in &p.final_errors {
                    s += &format!(",{},{},{}", e[0], e[1], e[2]);
                }
                s.push('\n');
            }
            s
        }
    };
    if let Err(status) = write_text(out, &text) {
        return status;
    }
    if crate::ui::quiet() {
        return exit::OK;
    }
    for p in &points {
        let worst = p.final_errors.iter().flatten().fold(0.0f64, |m, e| m.max(e.abs()));
        let verdict = if p.converged { "converged" } else { "did not converge" };
        match &p.failure {
            Some(f) => eprintln!("{} = {:<10} failed: {f}", sweep.name, p.value),
            None => {
                eprintln!("{} = {:<10} {verdict:<17} largest final error {worst:.4}", sweep.name, p.value)
            }
        }
    }
    match largest {
        Some(v) => eprintln!(
            "largest {} that still converges (every error below {CONVERGED} over the last 10 % of the run): {v}",
            sweep.name
        ),
        None => eprintln!("no value converged (every error below {CONVERGED} over the last 10 % of the run)"),
    }
    exit::OK
}

/// Samples of ω₀ for the (21) estimate, as `check` takes them.
const OMEGA0_SAMPLES: usize = 10_000;

/// The (21) warning `simulate` gives, for a sweep: the file's own when every point
/// violates (21) as the file does, else one line naming the values that violate it.
fn warn_gain_condition(base: &Compiled, sweep: &Sweep, cases: &[(f64, Compiled, SimulationSettings)]) {
    let violates = |c: &Compiled, t_end: f64| {
        let sy = &c.formation.sync;
        sy.forward_margin(sy.sampled_inf_omega0(t_end, OMEGA0_SAMPLES)) <= 0.0
    };
    let bad: Vec<String> =
        cases.iter().filter(|(_, c, s)| violates(c, s.t_end)).map(|(v, _, _)| v.to_string()).collect();
    if !base.warnings.is_empty() && bad.len() == cases.len() {
        print_warnings(base);
    } else if !bad.is_empty() {
        diagnostics::warning(format!(
            "gain condition (21) eps_omega < inf omega0 (1 - kappa1)(1 - kappa3) is violated at {} = {}; \
             `verify` reports claim (21) refuted there",
            sweep.name,
            bad.join(", ")
        ));
    }
}

/// Simulates one point of the sweep.
fn run_point(value: f64, c: &Compiled, settings: &SimulationSettings) -> Point {
    let mut tail = Tail::new(settings.t_end);
    let options = plant_options(c);
    let result = run_loop(c, settings, &options, |s| {
        tail.record(s);
        Ok(())
    });
    match result {
        Ok(run) => Point {
            value,
            converged: tail.max < CONVERGED,
            tail_error: tail.max,
            final_errors: run.stats.last.robots.iter().map(|r| [r.xe, r.ye, r.thetae]).collect(),
            failure: None,
        },
        Err(e) => Point {
            value,
            converged: false,
            tail_error: f64::INFINITY,
            final_errors: Vec::new(),
            failure: Some(e.to_string()),
        },
    }
}
