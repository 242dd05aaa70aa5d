//! The exit statuses, decided here only: the libraries return verdicts, outcomes and
//! errors, and the program turns each into 0 (yes), 1 (no), 2 (input) or 3 (numerical).

use formation_verify::{Report, TuneError, TuneOutcome, Verdict, VerifyError};

/// Success.
pub const OK: u8 = 0;
/// Ran, and the answer is no (a refuted claim, infeasible limits).
pub const NO: u8 = 1;
/// Input, usage or I/O error.
pub const INPUT: u8 = 2;
/// A numerical failure during a run.
pub const NUMERICAL: u8 = 3;

/// A verify report: 0 passed, 1 a toolkit claim refuted or inconclusive, 3 a
/// numerical failure.
pub fn of_report(report: &Report) -> u8 {
    match report.verdict() {
        Verdict::Passed => OK,
        Verdict::Failed => NO,
        Verdict::NumericalFailure => NUMERICAL,
        // A verdict added later counts as a failure until it is given its own status.
        _ => NO,
    }
}

/// `verify` made no report: 3 for a numerical failure, else an input error.
pub fn of_verify_error(e: &VerifyError) -> u8 {
    match e {
        VerifyError::Omega0Unbounded { .. } => NUMERICAL,
        _ => INPUT,
    }
}

/// `tune`'s answer: 0 gains found, 1 the limits cannot be met.
pub fn of_tune_outcome(outcome: &TuneOutcome) -> u8 {
    match outcome {
        TuneOutcome::Found(_) | TuneOutcome::Dynamic(_) => OK,
        TuneOutcome::Infeasible(_) => NO,
        // An outcome added later is not "found" until it is given its own status.
        _ => NO,
    }
}

/// `tune` could not answer: as for verify, a missing certificate input is an input
/// error, no certifiable candidate a numerical failure.
pub fn of_tune_error(e: &TuneError) -> u8 {
    match e {
        TuneError::Verify(e) => of_verify_error(e),
        TuneError::Uncertified { .. } => INPUT,
        TuneError::NoCertificate { .. } => NUMERICAL,
        _ => INPUT,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_map_to_input_or_numerical() {
        assert_eq!(
            of_verify_error(&VerifyError::Omega0Unbounded { t_end: 1.0, sup: f64::INFINITY }),
            NUMERICAL
        );
        assert_eq!(of_verify_error(&VerifyError::InvalidThreads("x".into())), INPUT);
        assert_eq!(of_tune_error(&TuneError::Uncertified { what: "x".into() }), INPUT);
        assert_eq!(of_tune_error(&TuneError::NoCertificate { what: "x".into() }), NUMERICAL);
        assert_eq!(
            of_tune_error(&TuneError::Verify(VerifyError::Omega0Unbounded {
                t_end: 1.0,
                sup: f64::INFINITY
            })),
            NUMERICAL
        );
        assert_eq!(of_tune_outcome(&TuneOutcome::Infeasible(vec![])), NO);
    }
}
