//! `formation tune FILE [--json] [--write PATH]`: certificates G and U of docs/theory.md
//! section 8 choose the gains (on a dynamic file: K1 from the LP of G, with k1, k2,
//! ε_ω kept); the fragment (or JSON) goes to standard output.

use std::path::Path;

use formation_dsl::edit::{write_gains, GainEdit};
use formation_verify::{tune_with, Control, TuneError, TuneOutcome, TunedGains, TunedK1};

use super::{print_warnings, report_config_error, write_text};
use crate::config;
use crate::diagnostics;
use crate::exit;

pub fn run(file: &Path, json: bool, write: Option<&Path>) -> u8 {
    let config::Loaded { source, compiled } = match config::load(file) {
        Ok(x) => x,
        Err(e) => return report_config_error(&e),
    };
    let scenario = compiled.scenario();
    print_warnings(&compiled);
    let ticker = crate::progress::Ticker::start("tune");
    let outcome = tune_with(scenario, Control::new().with_cancel(crate::interrupt::cancel()));
    drop(ticker);
    let outcome = match outcome {
        Ok(o) => o,
        // Stopped by SIGINT/SIGTERM: no gains.
        Err(e @ TuneError::Cancelled { .. }) => return crate::interrupt::stopped(e),
        Err(e) => {
            diagnostics::error(&e);
            return exit::of_tune_error(&e);
        }
    };
    let gamma = scenario.formation().robots.first().map_or(1.0, |r| r.gains.gamma);
    let text = if json {
        serde_json::to_string_pretty(&outcome.to_json()).unwrap_or_default() + "\n"
    } else {
        outcome.fragment(gamma)
    };
    if let Err(status) = write_text(None, &text) {
        return status;
    }
    if let Some(path) = write {
        let edit = match &outcome {
            TuneOutcome::Found(g) => kinematic_edit(g),
            TuneOutcome::Dynamic(g) => dynamic_edit(g),
            _ => return exit::of_tune_outcome(&outcome),
        };
        let copy = match write_gains(&compiled, &source, &edit) {
            Ok(c) => c,
            Err(e) => {
                diagnostics::error(&e);
                return exit::INPUT;
            }
        };
        if let Err(status) = write_text(Some(path), &copy) {
            return status;
        }
    }
    exit::of_tune_outcome(&outcome)
}

/// `--write` after a kinematic tune: k1, k2 (controller) and ε_ω.
fn kinematic_edit(g: &TunedGains) -> GainEdit {
    GainEdit { k1: Some(g.k1), k2: Some(g.k2), eps_omega: Some(g.eps_omega), k1_diag: None }
}

/// `--write` after a dynamic tune: K1 (controller and every robot that sets its own),
/// and k1, k2, ε_ω when U chose them. Without tau_max the file's K1 is kept.
fn dynamic_edit(g: &TunedK1) -> GainEdit {
    let kinematic = g.tuned.as_ref().map(kinematic_edit).unwrap_or_default();
    let k1_bounded = g.robots.iter().any(|r| r.1.is_some());
    GainEdit { k1_diag: k1_bounded.then_some(g.k1_diag), ..kinematic }
}
