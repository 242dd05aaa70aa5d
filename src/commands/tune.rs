//! `formation tune FILE [--json] [--write PATH]`: certificates G and U of docs/theory.md
//! section 8 choose the gains (on a dynamic file: K1 from the LP of G, with k1, k2,
//! ε_ω kept); the fragment (or JSON) goes to standard output.

use std::path::Path;

use formation_verify::{tune, write_gains, write_k1, TuneOutcome};

use super::{print_warnings, report_config_error, write_text};
use crate::config;
use crate::diagnostics;

pub fn run(file: &Path, json: bool, write: Option<&Path>) -> u8 {
    let config::Loaded { source, compiled, scenario } = match config::load_scenario(file) {
        Ok(x) => x,
        Err(e) => return report_config_error(&e),
    };
    print_warnings(&compiled);
    let ticker = crate::progress::Ticker::start("tune");
    let outcome = tune(&scenario);
    drop(ticker);
    let outcome = match outcome {
        Ok(o) => o,
        Err(e) => {
            diagnostics::error(&e);
            return e.exit_status();
        }
    };
    let gamma = compiled.formation.robots.first().map_or(1.0, |r| r.gains.gamma);
    let text = if json {
        serde_json::to_string_pretty(&outcome.to_json()).unwrap_or_default() + "\n"
    } else {
        outcome.fragment(gamma)
    };
    if let Err(status) = write_text(None, &text) {
        return status;
    }
    if let Some(path) = write {
        let copy = match &outcome {
            TuneOutcome::Found(g) => write_gains(&compiled, &source, g),
            TuneOutcome::Dynamic(g) => write_k1(&compiled, &source, g),
            TuneOutcome::Infeasible(_) => return outcome.exit_status(),
        };
        let copy = match copy {
            Ok(c) => c,
            Err(e) => {
                diagnostics::error(&e);
                return e.exit_status();
            }
        };
        if let Err(status) = write_text(Some(path), &copy) {
            return status;
        }
    }
    outcome.exit_status()
}
