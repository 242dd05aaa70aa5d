//! Claim-by-claim verification of a formation against the theory of Ghommam et al.
//! (2010), as `formation verify` reports it (issue 3; equations refer to
//! `docs/theory.md`).
//!
//! [`verify`] checks eighteen claims on a [`Problem`], each with a fixed id and its
//! premises (`depends_on`: a claim is at most as strong as its weakest premise); eight
//! (issue 4) apply to a dynamic controller ([`Problem::dynamics`]) and are
//! `not_applicable` ("kinematic controller") otherwise:
//!
//! | id | claim | how |
//! |---|---|---|
//! | `assumption1.regular` | Assumption 1 (4), `|ξᵢ'|² ≥ ε₁ > 0` | branch and bound on interval enclosures |
//! | `eq21.gain_condition` | (21), `ε_ω < inf ω₀ (1 − κ1)(1 − κ3)` | interval bound on inf ω₀ |
//! | `eq19.lyapunov` | (19), V̇ identity and `V̇ ≤ 0`; dynamic: `V̇ = rhs(19) + x_e ν_ev + θ_e ν_eω` | exact chain rule through V (14), random states |
//! | `eq22.s_rate` | (22), `ṡᵢ ≥ ε₂ > 0` | random states |
//! | `theorem2.simulation` | Theorem 2 on the file's scenario | simulation |
//! | `formation.sanity` | distinct starts, safety radius | exact / branch and bound |
//! | `model.structure` | (29): M̄ ≻ 0, C̄ skew, D̄ ⪰ 0, B̄ invertible | exact and interval checks |
//! | `projection.a` | section 5 (a): Θ̂ stays in its projection set | interval boundary argument, adversarial simulation, search under non-diagonal Γ |
//! | `projection.b` … `.d` | section 5 (b)–(d) | property tests over the stated domains |
//! | `eq36.v2_decrease` | (36): V̇₂ ≤ −Σ(…) | exact chain rule through V₂ (33), α̇ by forward mode, random states |
//! | `eq37.printed` | (37) as printed (origin `paper`) | algebra: true but vacuous |
//! | `eq37.intended` | (37)–(38) as intended (origin `paper`) | search for a violating state, then a trajectory |
//! | `cert.bounds` | section 8 B: error bounds along the run from `c = max V(t₀)` over the declared starts | interval arithmetic |
//! | `cert.input_bounds` | section 8 B: bounds on v, ω for t ≤ T* (needs (21) and the path bounds) | interval arithmetic; the |ω| bound an SOCP (Clarabel) re-checked by weak duality |
//! | `cert.gains` | section 8 G: gains meeting `limits` and (21) (`not_applicable` without limits); dynamic: K1 with \|τ\| ≤ tau_max | SOCP (dynamic: LP over diag(K1)) with Clarabel, re-checked; infeasibility explained from the dual ray |
//! | `cert.local_rate` | section 8 U: local rate α and ultimate bound (linearisation) | polytopic LMI with SDD blocks (Clarabel), interval-Cholesky re-check, sampled decay |
//!
//! The sampled claims draw their cases from a seeded, platform-independent
//! generator ([`sampling`]) in batches across threads, with results independent of
//! the thread count (`FORMATION_THREADS`, or [`sampling::with_threads`]; default:
//! the machine's parallelism); a failing case is shrunk to a readable counterexample.
//! The [`Report`] serialises to the JSON of `verify/schema/report.schema.json`.
//!
//! With the feature `proptest`, `testing` is a property-test kit: strategies
//! and assertions that run these conditions on a user's own scenarios in their own
//! `cargo test` (README, "Property tests in your CI").
#![warn(missing_docs)]

// Branch and bound over interval enclosures lives in core (shared with the language).
pub(crate) use formation_core::bounds;
pub mod cases;
pub mod certificates;
pub mod claims;
mod dual;
pub mod dynamic;
mod eq37;
pub mod fixtures;
mod gain;
pub mod lyapunov;
mod model;
pub mod problem;
pub mod projection_claims;
mod regularity;
pub mod render;
pub mod report;
mod sampled;
pub mod sampling;
mod sanity;
pub mod schema;
mod simulation;
mod smooth;
#[cfg(feature = "proptest")]
pub mod testing;

use std::time::Instant;

use formation_core::Scenario;
use thiserror::Error;

pub use certificates::tune::{tune, write_gains, write_k1, TuneError, TuneOutcome, TunedGains, TunedK1};
pub use claims::{claim_ids, premises, ClaimInfo, Tolerances, CLAIMS};
pub use problem::{
    DynamicVectorField, ImplementedDynamicField, ImplementedField, ImplementedProjection, IntervalFunction,
    IntervalPath, Problem, ProjectionOperator, Singularity, Smoothness, VectorField, VerifySettings,
};
pub use report::{ClaimResult, Origin, Report, Status};

use claims::Context;
use gain::{omega0_bounds, Margin};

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
}

/// Why `verify` could not produce a report.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum VerifyError {
    /// An id in `--only` that names no claim (input error, exit 2).
    #[error("unknown claim `{id}`; valid ids: {valid}")]
    UnknownClaim {
        /// The unknown id.
        id: String,
        /// The valid ids, comma-separated.
        valid: String,
    },
    /// A range that is empty or not finite (input error, exit 2).
    #[error("{what} = ({lo}, {hi}) must be finite with lo < hi")]
    InvalidRange {
        /// `s_range` or `[0, t_end]`.
        what: &'static str,
        /// Its lower end.
        lo: f64,
        /// Its upper end.
        hi: f64,
    },
    /// A given s_range that misses a start parameter (input error, exit 2).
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
    /// [`formation_core::resolution::MAX_VERIFY_SAMPLES`] (input error, exit 2).
    #[error("samples = {samples} is above the cap of {cap} cases per sampled claim")]
    TooManySamples {
        /// The cases asked for.
        samples: u64,
        /// The cap.
        cap: u64,
    },
    /// `FORMATION_THREADS` is set but not a positive integer (input error, exit 2).
    #[error("{0}")]
    InvalidThreads(String),
    /// A quantity every claim needs is not finite (numerical failure, exit 3).
    #[error("numerical failure: {what}")]
    Numerical {
        /// What failed.
        what: String,
    },
}

impl VerifyError {
    /// The exit status the program should use: 2 for input errors, 3 for numerical failures.
    pub fn exit_status(&self) -> u8 {
        match self {
            VerifyError::Numerical { .. } => 3,
            _ => 2,
        }
    }
}

/// The claims selected by `only`, in the fixed order.
fn selected(only: &Option<Vec<String>>) -> Result<Vec<&'static ClaimInfo>, VerifyError> {
    let Some(only) = only else {
        return Ok(CLAIMS.iter().collect());
    };
    if let Some(bad) = only.iter().find(|id| !CLAIMS.iter().any(|c| c.id == id.as_str())) {
        return Err(VerifyError::UnknownClaim { id: bad.clone(), valid: claim_ids().join(", ") });
    }
    Ok(CLAIMS.iter().filter(|c| only.iter().any(|id| id == c.id)).collect())
}

/// The shared context of every claim (and of `tune`): seed, samples, tolerances,
/// bounds on ω₀ and the s_range, with the input warnings.
pub(crate) fn context<'a>(
    problem: &'a Problem,
    options: &VerifyOptions,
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
    let omega0 = omega0_bounds(problem, t_range);
    let margin = Margin::new(&problem.formation, &omega0);
    let (start_lo, start_hi) = problem.start_parameters();
    let s_range = match settings.s_range {
        Some(r) => r,
        None => {
            // docs/language.md (and Scenario::default_s_range): from the smallest robot
            // start parameter to the largest plus (sup ω₀ + ε_ω) t_end.
            let reach = (margin.sup_omega0 + problem.formation.sync.eps_omega) * t_end;
            if !reach.is_finite() {
                return Err(VerifyError::Numerical {
                    what: format!("sup ω₀ over [0, {t_end}] is not finite ({})", margin.sup_omega0),
                });
            }
            (start_lo, start_hi + reach.max(0.0))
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
    };
    Ok((cx, warnings))
}

/// Checks every selected claim on `scenario` and reports. Claim failures, including
/// numerical ones, are in the report ([`Report::exit_status`]); an `Err` means no
/// report could be made.
pub fn verify(scenario: &Scenario, options: &VerifyOptions) -> Result<Report, VerifyError> {
    verify_problem(&Problem::from_scenario(scenario), options)
}

/// [`verify`], calling `on_claim(done, total, id)` after each claim (for a progress
/// display; it does not change the report).
pub fn verify_with_progress(
    scenario: &Scenario,
    options: &VerifyOptions,
    on_claim: &mut dyn FnMut(usize, usize, &str),
) -> Result<Report, VerifyError> {
    verify_problem_with_progress(&Problem::from_scenario(scenario), options, on_claim)
}

/// [`verify`] on a [`Problem`]: a scenario's data with the vector fields and
/// operators under test replaceable (the mutation tests plant wrong ones).
pub fn verify_problem(problem: &Problem, options: &VerifyOptions) -> Result<Report, VerifyError> {
    verify_problem_with_progress(problem, options, &mut |_, _, _| {})
}

/// [`verify_problem`] with a progress callback, as [`verify_with_progress`].
pub fn verify_problem_with_progress(
    problem: &Problem,
    options: &VerifyOptions,
    on_claim: &mut dyn FnMut(usize, usize, &str),
) -> Result<Report, VerifyError> {
    let start = Instant::now();
    sampling::threads_from_env().map_err(VerifyError::InvalidThreads)?;
    let claims = selected(&options.only)?;
    let (cx, warnings) = context(problem, options)?;
    let (seed, samples, s_range, t_range) = (cx.seed, cx.samples, cx.s_range, cx.t_range);
    let dynamic = problem.dynamics.is_some();
    // Premises run too (in the fixed order they come first), reported only if selected.
    let needed: Vec<&ClaimInfo> = CLAIMS
        .iter()
        .filter(|info| {
            claims.iter().any(|c| c.id == info.id || claims::premises(c, dynamic).contains(&info.id))
        })
        .collect();
    let total = claims.len();
    let mut done: Vec<ClaimResult> = Vec::with_capacity(needed.len());
    let mut reported = 0;
    for info in needed {
        let mut result = claims::run_claim(&cx, info);
        result.depends_on = claims::premises(info, dynamic).into_iter().map(String::from).collect();
        claims::apply_premises(&mut result, &done);
        if claims.iter().any(|c| c.id == info.id) {
            reported += 1;
            on_claim(reported, total, info.id);
        }
        done.push(result);
    }
    let claims: Vec<ClaimResult> = done.into_iter().filter(|r| claims.iter().any(|c| c.id == r.id)).collect();
    Ok(Report {
        tool: "formation verify".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        schema_version: report::SCHEMA_VERSION,
        file: options.file.clone(),
        formation: problem.formation.name.clone(),
        seed,
        samples,
        s_range: [s_range.0, s_range.1],
        t_range: [t_range.0, t_range.1],
        warnings,
        claims,
        elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}
