//! Claim-by-claim verification of a formation against the theory of Ghommam et al.
//! (2010), as `formation verify` reports it (issue 3; equations refer to
//! `docs/theory.md`).
//!
//! ```
//! use formation_core::reference;
//! use formation_verify::{verify, Status, VerifyOptions};
//!
//! // The paper's Fig. 4 formation, built in code (no file, no language crate).
//! let scenario = reference::fig4();
//! let only = Some(vec!["assumption1.regular".to_string(), "eq21.gain_condition".to_string()]);
//! let report = verify(&scenario, &VerifyOptions { only, ..VerifyOptions::default() })?;
//! assert!(report.claims.iter().all(|c| c.status == Status::Proved));
//! # Ok::<(), formation_verify::VerifyError>(())
//! ```
//!
//! [`verify`] checks eighteen claims on a [`Scenario`] (through a [`Problem`], where
//! tests replace the vector fields under test), each with a fixed id and its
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
//! | `cert.local_rate` | section 8 U: local rate α and ultimate bound (linearisation) | polytopic LMI with exact PSD blocks (barrier method; SDD blocks with Clarabel as a fallback), interval-Cholesky re-check, sampled decay |
//!
//! [`verify_with`] and [`tune_with`] take a [`Control`]: a progress callback and a
//! [`formation_core::Cancel`] flag, checked at every sampled case, branch-and-bound
//! box, bisection step and integration step inside the claims; a cancelled run
//! returns [`VerifyError::Cancelled`] (or [`TuneError::Cancelled`]) and nothing
//! partial.
//!
//! The sampled claims draw their cases from a seeded, platform-independent
//! generator ([`sampling`]) in batches across threads, with results independent of
//! the thread count (`FORMATION_THREADS`, or [`sampling::with_threads`]; default:
//! the machine's parallelism); a failing case is shrunk to a readable counterexample.
//! The claims themselves run side by side on as many threads (a claim's run reads no
//! other claim's result) and are taken back in report order, so the report does not
//! depend on the thread count either.
//! The [`Report`] serialises to the JSON of `verify/schema/report.schema.json`.
//!
//! With the feature `proptest`, `testing` is a property-test kit: strategies
//! and assertions that run these conditions on a user's own scenarios in their own
//! `cargo test` (README, "Property tests in your CI").
//!
//! # Modules
//!
//! Imports run one way, from the claims down to the shared machinery; no shared
//! module uses a claim module, and no two modules use each other:
//!
//! - the crate root: [`verify`] and its options, re-exports;
//! - [`claims`]: the ids ([`ClaimId`], one exhaustive dispatch) and the table
//!   [`CLAIMS`], and one module per claim (`claims::regular`, `gain_condition`,
//!   `lyapunov`, `s_rate`, `simulation`, `sanity`, `model`, [`claims::projection`]
//!   with `a` … `d`, `v2_decrease`, `eq37` with `printed` and `intended`, `bounds`,
//!   `input_bounds`, `gains`, `local_rate`), each with its `run` and what only it uses;
//! - `premises`: the premise rule (a claim is at most as strong as its weakest premise);
//! - shared by the claims: [`dynamic`] (the dynamic loop evaluated independently,
//!   its random cases and sampled runs), `sampled` (the kinematic sampled runs),
//!   [`certificates`] (section 8 machinery: the gain SOCP, the torque LP, the
//!   local-rate LMI, SOCP helpers over Clarabel, interval Cholesky; and `tune`);
//! - below them: `context` (what every claim reads and returns), `control` (the
//!   caller's progress and cancel flag), `cert_inputs`
//!   (the certificates' common inputs, cached in the context), `gain` (bounds on ω₀
//!   and the margin ε₂), [`lyapunov`] (V̇ by the chain rule), [`cases`] (random
//!   states and shrinking), `smooth` (path derivatives with their smoothness),
//!   `dual` (forward-mode numbers), `tolerances`, `options`;
//! - leaves: [`sampling`] (seeded streams, batches across threads), [`problem`] (what
//!   is verified), [`report`], [`render`] (the report for people), [`schema`],
//!   [`fixtures`], and branch and bound (`formation_core::bounds`).
#![warn(missing_docs)]

// Branch and bound over interval enclosures lives in core (shared with the language).
pub(crate) use formation_core::bounds;
mod bits_map;
pub mod cases;
mod cert_inputs;
pub mod certificates;
pub mod claims;
mod context;
mod control;
mod dual;
pub mod dynamic;
mod enclosure_cache;
pub mod fixtures;
mod gain;
pub mod lyapunov;
mod options;
mod premises;
pub mod problem;
pub mod render;
pub mod report;
mod rounding;
mod sampled;
pub mod sampling;
pub mod schema;
mod smooth;
#[cfg(feature = "proptest")]
pub mod testing;
mod tolerances;

use std::time::Instant;

use formation_core::parallel::{self, thread_count};
use formation_core::Scenario;

pub use certificates::tune::{tune, tune_with, TuneError, TuneOutcome, TunedGains, TunedK1};
/// The projection claims (a)–(d) (was a module of its own; now [`claims::projection`]).
pub use claims::projection as projection_claims;
pub use claims::{claim_ids, premises, premises_of, ClaimId, ClaimInfo, UnknownClaimId, CLAIMS};
pub use control::{Control, Progress};
pub use options::{VerifyError, VerifyOptions};
pub use problem::{
    DynamicVectorField, ImplementedDynamicField, ImplementedField, ImplementedProjection, IntervalFunction,
    IntervalPath, Problem, ProjectionOperator, Singularity, Smoothness, VectorField, VerifySettings,
};
pub use report::{ClaimResult, Origin, Report, Status, Verdict};
pub use tolerances::Tolerances;

// `tune` calls `crate::context(..)`; the context lives in its own module.
pub(crate) use context::context;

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

/// Checks every selected claim on `scenario` and reports. Claim failures, including
/// numerical ones, are in the report ([`Report::verdict`]); an `Err` means no
/// report could be made.
pub fn verify(scenario: &Scenario, options: &VerifyOptions) -> Result<Report, VerifyError> {
    verify_with(scenario, options, Control::default())
}

/// [`verify`] watched and stoppable: `control`'s progress gets `(done, total, id)`
/// after each selected claim, and its [`formation_core::Cancel`] flag stops the run
/// inside the claim running (at its next sampled case, box, bisection or integration
/// step) with [`VerifyError::Cancelled`] and no report. With the default control the
/// report is [`verify`]'s.
pub fn verify_with(
    scenario: &Scenario,
    options: &VerifyOptions,
    control: Control<'_>,
) -> Result<Report, VerifyError> {
    verify_problem_with(&Problem::from_scenario(scenario), options, control)
}

/// [`verify`] on a [`Problem`]: a scenario's data with the vector fields and
/// operators under test replaceable (the mutation tests plant wrong ones).
pub fn verify_problem(problem: &Problem, options: &VerifyOptions) -> Result<Report, VerifyError> {
    verify_problem_with(problem, options, Control::default())
}

/// [`verify_problem`] under `control`, as [`verify_with`].
pub fn verify_problem_with(
    problem: &Problem,
    options: &VerifyOptions,
    mut control: Control<'_>,
) -> Result<Report, VerifyError> {
    let start = Instant::now();
    sampling::threads_from_env().map_err(VerifyError::InvalidThreads)?;
    let claims = selected(&options.only)?;
    let dynamic = problem.dynamics.is_some();
    // Premises run too (in the fixed order they come first), reported only if selected.
    let needed: Vec<&ClaimInfo> = CLAIMS
        .iter()
        .filter(|info| {
            claims.iter().any(|c| c.id == info.id || claims::premises(c, dynamic).contains(&info.id))
        })
        .collect();
    let cancelled = |info: &ClaimInfo| VerifyError::Cancelled { claim: info.id.into() };
    if let Some(first) = needed.first().filter(|_| control.cancelled()) {
        return Err(cancelled(first));
    }
    let (cx, warnings) = context(problem, options, control.cancel.clone())?;
    let (seed, samples, s_range, t_range) = (cx.seed, cx.samples, cx.s_range, cx.t_range);
    let total = claims.len();
    let mut done: Vec<ClaimResult> = Vec::with_capacity(needed.len());
    let mut reported = 0;
    // A claim's run reads only the context, never another claim's result (premises
    // apply afterwards, in report order), so the claims run side by side, the longest
    // first, and are taken back in their fixed order: the same report on any number
    // of threads, in less time.
    let start_order: Vec<usize> = claims::LONGEST_FIRST
        .iter()
        .filter_map(|id| needed.iter().position(|info| info.claim == *id))
        .collect();
    let cx = &cx;
    parallel::in_order(
        needed.len(),
        thread_count(needed.len()),
        &start_order,
        // `None`: not run, or the flag was seen during the claim (its loops stop at
        // once) or just after.
        |k| {
            let result = (!cx.cancelled()).then(|| claims::run_claim(cx, needed[k]));
            result.filter(|_| !cx.cancelled())
        },
        |k, result| {
            let info = needed[k];
            // The first claim, in report order, that did not finish: no report.
            let Some(mut result) = result else { return Err(cancelled(info)) };
            result.depends_on = claims::premises(info, dynamic).into_iter().map(String::from).collect();
            claims::apply_premises(&mut result, &done);
            if claims.iter().any(|c| c.id == info.id) {
                reported += 1;
                control.report(reported, total, info.id);
            }
            done.push(result);
            Ok(())
        },
    )?;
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
