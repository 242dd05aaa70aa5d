//! What the caller asks of [`crate::verify`] and why it may produce no report.

use thiserror::Error;

/// What the caller (the `formation verify` program) asks for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct VerifyOptions {
    /// The file's name as the user gave it (for the report).
    pub file: String,
    /// Cases per sampled claim; overrides the file's `verify { samples }`.
    pub samples: Option<u64>,
    /// Seed; overrides the file's `verify { seed }`.
    pub seed: Option<u64>,
    /// Run only these claim ids (in the fixed order); `None`: all.
    pub only: Option<Vec<String>>,
    /// Compute the margins of `cert.sampled` (`--margins`): the largest delay and
    /// sample period on whose whole range S is proved.
    pub margins: bool,
}

/// Why `verify` could not produce a report.
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum VerifyError {
    /// The caller's cancel flag was set ([`crate::Control`]): no report, since a
    /// claim cut short proves nothing.
    #[error("cancelled at claim `{claim}`: no report")]
    Cancelled {
        /// The claim running (or about to run) when the flag was seen.
        claim: String,
    },
    /// An id in `--only` that names no claim (an input error).
    #[error("unknown claim `{id}`; valid ids: {valid}")]
    UnknownClaim {
        /// The unknown id.
        id: String,
        /// The valid ids, comma-separated.
        valid: String,
    },
    /// A range that is empty or not finite (an input error).
    #[error("{what} = ({lo}, {hi}) must be finite with lo < hi")]
    InvalidRange {
        /// `s_range` or `[0, t_end]`.
        what: &'static str,
        /// Its lower end.
        lo: f64,
        /// Its upper end.
        hi: f64,
    },
    /// A given s_range that misses a start parameter (an input error).
    #[error("s_range = ({lo}, {hi}) does not contain the start parameter {start}")]
    RangeMissesStart {
        /// Lower end of s_range.
        lo: f64,
        /// Upper end of s_range.
        hi: f64,
        /// The start parameter outside it.
        start: f64,
    },
    /// More cases per sampled claim than
    /// [`formation_core::resolution::MAX_VERIFY_SAMPLES`] (an input error).
    #[error("samples = {samples} is above the cap of {cap} cases per sampled claim")]
    TooManySamples {
        /// The cases asked for.
        samples: u64,
        /// The cap.
        cap: u64,
    },
    /// `FORMATION_THREADS` is set but not a positive integer (an input error).
    #[error("{0}")]
    InvalidThreads(String),
    /// The bracket of sup ω₀ over `[0, t_end]` is not finite, so the default
    /// `s_range` has no end (a numerical failure; give `verify { s_range }` or a
    /// bounded ω₀).
    #[error("numerical failure: sup ω₀ over [0, {t_end}] is not finite ({sup})")]
    Omega0Unbounded {
        /// The end of the time range.
        t_end: f64,
        /// The upper end of the bracket of sup ω₀.
        sup: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_values() {
        let e = VerifyError::Omega0Unbounded { t_end: 30.0, sup: f64::INFINITY };
        assert_eq!(e.to_string(), "numerical failure: sup ω₀ over [0, 30] is not finite (inf)");
        let e = VerifyError::RangeMissesStart { lo: 1.0, hi: 2.0, start: 0.5 };
        assert_eq!(e.to_string(), "s_range = (1, 2) does not contain the start parameter 0.5");
    }
}
