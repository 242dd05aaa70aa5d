//! What every claim reads ([`Context`]: seed, samples, tolerances, the bounds on ω₀
//! and the ranges, the certificates' common inputs on first use) and what each
//! returns before its fixed description is attached ([`Outcome`]).

use formation_core::Cancel;
use serde_json::Value;

use crate::cert_inputs::Common;
use crate::gain::{omega0_bounds, Margin, Omega0Bounds};
use crate::options::{VerifyError, VerifyOptions};
use crate::problem::Problem;
use crate::report::Status;
use crate::tolerances::Tolerances;

/// What every claim reads.
#[derive(Debug)]
pub(crate) struct Context<'a> {
    pub problem: &'a Problem,
    pub seed: u64,
    pub samples: u64,
    pub s_range: (f64, f64),
    pub t_range: (f64, f64),
    pub tol: Tolerances,
    pub omega0: Omega0Bounds,
    pub margin: Margin,
    /// The certificates' common inputs, computed on first use.
    pub cert: std::sync::OnceLock<Common>,
    /// The caller's flag, checked in every long loop ([`crate::control`]).
    pub cancel: Option<Cancel>,
    /// Compute `cert.sampled`'s margins ([`VerifyOptions::margins`]).
    pub margins: bool,
}

impl Context<'_> {
    /// The certificates' common inputs (section 8), computed once.
    pub(crate) fn common(&self) -> &Common {
        self.cert.get_or_init(|| {
            Common::of(self.problem, self.s_range, &self.omega0, &self.margin, self.cancel.as_ref())
        })
    }

    /// The caller's flag, if any.
    pub(crate) fn cancel(&self) -> Option<&Cancel> {
        self.cancel.as_ref()
    }

    /// Has the caller asked the run to stop?
    pub(crate) fn cancelled(&self) -> bool {
        crate::control::is_set(self.cancel.as_ref())
    }
}

/// A claim's outcome before its fixed description is attached.
#[derive(Clone, Debug)]
pub(crate) struct Outcome {
    pub status: Status,
    pub summary: String,
    pub reason: Option<String>,
    pub warnings: Vec<String>,
    pub evidence: Value,
    pub counterexample: Option<Value>,
    pub numerical_failure: Option<String>,
}

impl Outcome {
    /// The outcome of a claim whose loops were stopped by the caller: never reported
    /// (the run returns `Cancelled`), and inconclusive should it ever be read.
    pub(crate) fn stopped() -> Self {
        let mut out = Outcome::new(Status::Inconclusive, serde_json::json!({}));
        out.summary = "cancelled".into();
        out.reason = Some("cancelled by the caller before the check finished".into());
        out
    }

    pub(crate) fn new(status: Status, evidence: Value) -> Self {
        Outcome {
            status,
            summary: String::new(),
            reason: None,
            warnings: Vec::new(),
            evidence,
            counterexample: None,
            numerical_failure: None,
        }
    }
}

/// The shared context of every claim (and of `tune`): seed, samples, tolerances,
/// bounds on ω₀ and the s_range, with the input warnings; `cancel` stops its loops.
pub(crate) fn context<'a>(
    problem: &'a Problem,
    options: &VerifyOptions,
    cancel: Option<Cancel>,
) -> Result<(Context<'a>, Vec<String>), VerifyError> {
    let settings = &problem.settings;
    let seed = options.seed.unwrap_or(settings.seed);
    let samples = options.samples.unwrap_or(settings.samples);
    let cap = formation_core::resolution::MAX_VERIFY_SAMPLES;
    if samples > cap {
        return Err(VerifyError::TooManySamples { samples, cap });
    }
    let (tol, warnings) = Tolerances::from_named(&settings.tolerances);
    let t_end = problem.simulate.t_end;
    let t_range = (0.0, t_end);
    if !(t_end.is_finite() && t_end > 0.0) {
        return Err(VerifyError::InvalidRange { what: "[0, t_end]", lo: 0.0, hi: t_end });
    }
    let omega0 = omega0_bounds(problem);
    let margin = Margin::new(&problem.formation, &omega0);
    let (start_lo, start_hi) = problem.start_parameters();
    let s_range = match settings.s_range {
        Some(r) => r,
        None => {
            // The one default (docs/language.md), as the language and Scenario compute it.
            let range =
                formation_core::scenario::default_s_range(&problem.formation, margin.sup_omega0, t_end);
            if !range.1.is_finite() {
                return Err(VerifyError::Omega0Unbounded { t_end, sup: margin.sup_omega0 });
            }
            range
        }
    };
    if !(s_range.0.is_finite() && s_range.1.is_finite() && s_range.0 < s_range.1) {
        return Err(VerifyError::InvalidRange { what: "s_range", lo: s_range.0, hi: s_range.1 });
    }
    if let Some(&s) = [start_lo, start_hi].iter().find(|s| !(s_range.0..=s_range.1).contains(*s)) {
        return Err(VerifyError::RangeMissesStart { lo: s_range.0, hi: s_range.1, start: s });
    }
    let cx = Context {
        problem,
        seed,
        samples,
        s_range,
        t_range,
        tol,
        omega0,
        margin,
        cert: std::sync::OnceLock::new(),
        cancel,
        margins: options.margins,
    };
    Ok((cx, warnings))
}

/// `v`, or `None` (JSON null) when not finite.
pub(crate) fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
