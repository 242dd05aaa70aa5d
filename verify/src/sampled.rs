//! The machinery of the kinematic sampled claims (`eq19.lyapunov`, `eq22.s_rate`):
//! random states in batches, the vector field under test at each, a per-case
//! judgement ([`Judge`]), the merged run, shrinking of a failure, and the outcome.

use serde_json::{json, Value};

use formation_core::closed_loop::{ClosedLoop, ROBOT_STATES};
use formation_core::{Formation, NumericalFailure};

use crate::cases::{case_json, shrink, Case, Domain, Scratch};
use crate::context::{Context, Outcome};
use crate::report::Status;
use crate::sampling::{run_batches, salt};

/// A per-case test: `badness > 1` fails; `metric` orders cases, larger is worse.
pub(crate) trait Judge: Sync {
    /// Judges the state in `scratch` (with `dy` from the vector field).
    fn judge(&self, f: &Formation, scratch: &Scratch) -> Judged;
}

/// What a judge says about one case.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Judged {
    pub badness: f64,
    pub metric: f64,
}

/// The merged results of a sampled run over cases of type `C`.
#[derive(Clone, Debug)]
pub(crate) struct SampleRun<C = Case> {
    pub cases: u64,
    pub failures: u64,
    pub first_failure: Option<(u64, C)>,
    pub worst: Option<(f64, C)>,
    pub nonfinite: u64,
    pub first_nonfinite: Option<(u64, C, String)>,
}

impl<C> Default for SampleRun<C> {
    fn default() -> Self {
        SampleRun {
            cases: 0,
            failures: 0,
            first_failure: None,
            worst: None,
            nonfinite: 0,
            first_nonfinite: None,
        }
    }
}

impl<C: Clone> SampleRun<C> {
    /// Records case `k`: its judgement, or the failure of its evaluation.
    pub(crate) fn record(&mut self, k: u64, case: &C, judged: Result<Judged, String>) {
        self.cases += 1;
        match judged {
            Ok(j) => {
                if j.badness > 1.0 {
                    self.failures += 1;
                    if self.first_failure.is_none() {
                        self.first_failure = Some((k, case.clone()));
                    }
                }
                // NaN never becomes the worst: then the worst of merged batches is the
                // worst of the serial run (the first on ties), whatever the split.
                if !j.metric.is_nan() && self.worst.as_ref().is_none_or(|(w, _)| j.metric > *w) {
                    self.worst = Some((j.metric, case.clone()));
                }
            }
            Err(e) => {
                self.nonfinite += 1;
                if self.first_nonfinite.is_none() {
                    self.first_nonfinite = Some((k, case.clone(), e));
                }
            }
        }
    }

    /// Merges a later batch into this one (batches arrive in case order).
    pub(crate) fn merge(&mut self, b: SampleRun<C>) {
        self.cases += b.cases;
        self.failures += b.failures;
        self.nonfinite += b.nonfinite;
        if self.first_failure.is_none() {
            self.first_failure = b.first_failure;
        }
        if self.first_nonfinite.is_none() {
            self.first_nonfinite = b.first_nonfinite;
        }
        if let Some((m, c)) = b.worst {
            if self.worst.as_ref().is_none_or(|(w, _)| m > *w) {
                self.worst = Some((m, c));
            }
        }
    }
}

/// Fills the state, applies the vector field under test and judges the case.
fn evaluate(
    cx: &Context<'_>,
    lp: &mut ClosedLoop<'_>,
    sc: &mut Scratch,
    case: &Case,
    judge: &dyn Judge,
) -> Result<Judged, NumericalFailure> {
    let f = &cx.problem.formation;
    sc.fill(f, case);
    cx.problem.field.rhs_with_path_derivatives(lp, case.t, &sc.y, &sc.derivs, &mut sc.dy)?;
    if let Some(i) = sc.dy.iter().position(|v| !v.is_finite()) {
        return Err(NumericalFailure::NonFinite {
            robot: f.robots.get(i / ROBOT_STATES).map_or("formation".into(), |r| r.name.clone()),
            t: case.t,
            quantity: "state derivative".into(),
        });
    }
    Ok(judge.judge(f, sc))
}

/// The sampling domain of the context.
pub(crate) fn domain(cx: &Context<'_>) -> Domain {
    Domain::new(cx.t_range, cx.s_range)
}

/// Draws `cx.samples` cases for claim `id` and judges each; `None` if the caller's
/// flag stopped it (checked before every case).
pub(crate) fn sample(cx: &Context<'_>, id: &str, judge: &dyn Judge) -> Option<SampleRun> {
    let f = &cx.problem.formation;
    let n = f.robots.len();
    let d = domain(cx);
    let batches = run_batches(
        cx.samples,
        cx.seed,
        salt(id),
        cx.cancel(),
        || (ClosedLoop::new(f), Scratch::new(n), Case::zeros(n)),
        |(lp, sc, case), rng, range| {
            let mut out = SampleRun::default();
            for k in range {
                if cx.cancelled() {
                    break;
                }
                case.draw(rng, &d);
                let judged = evaluate(cx, lp, sc, case, judge).map_err(|e| e.to_string());
                out.record(k, case, judged);
            }
            out
        },
    )?;
    let mut run = SampleRun::default();
    for b in batches {
        run.merge(b);
    }
    Some(run)
}

/// Shrinks a failing case (see [`shrink`]); a case whose evaluation fails counts
/// as not failing, so shrinking never wanders into a numerical failure.
pub(crate) fn shrink_failure(cx: &Context<'_>, case: &Case, judge: &dyn Judge) -> Case {
    let f = &cx.problem.formation;
    let mut lp = ClosedLoop::new(f);
    let mut sc = Scratch::new(f.robots.len());
    shrink(case, &domain(cx), |c| evaluate(cx, &mut lp, &mut sc, c, judge).map_or(0.0, |j| j.badness))
}

/// Judged values of a case, for the report.
pub(crate) fn judged_json(cx: &Context<'_>, case: &Case, judge: &dyn Judge) -> Value {
    let f = &cx.problem.formation;
    let mut lp = ClosedLoop::new(f);
    let mut sc = Scratch::new(f.robots.len());
    match evaluate(cx, &mut lp, &mut sc, case, judge) {
        Ok(j) => json!({ "badness": j.badness, "metric": j.metric, "state_derivative": sc.dy }),
        Err(e) => json!({ "numerical_failure": e.to_string() }),
    }
}

/// Common evidence and status of a sampled claim.
pub(crate) fn outcome(
    cx: &Context<'_>,
    id: &str,
    run: &SampleRun,
    judge: &dyn Judge,
    evidence: Value,
) -> Outcome {
    let f = &cx.problem.formation;
    outcome_of_run(
        cx.seed,
        id,
        run,
        evidence,
        |c| case_json(f, c),
        |case| {
            let small = shrink_failure(cx, case, judge);
            let mut ce = case_json(f, &small);
            ce["judged"] = judged_json(cx, &small, judge);
            ce
        },
    )
}

/// The status, reason and counterexample of a sampled run over any kind of case:
/// held, refuted by the first failure (shrunk by `shrunk_counterexample`), or
/// inconclusive on no cases or a non-finite vector field. Adds the sampling keys to
/// `evidence`.
pub(crate) fn outcome_of_run<C>(
    seed: u64,
    id: &str,
    run: &SampleRun<C>,
    mut evidence: Value,
    case_json: impl Fn(&C) -> Value,
    shrunk_counterexample: impl FnOnce(&C) -> Value,
) -> Outcome {
    evidence["cases"] = json!(run.cases);
    evidence["seed"] = json!(seed);
    evidence["failures"] = json!(run.failures);
    evidence["non_finite"] = json!(run.nonfinite);
    evidence["worst_case"] = run.worst.as_ref().map_or(Value::Null, |(_, c)| case_json(c));
    let mut out = Outcome::new(Status::Held, evidence);
    if run.cases == 0 {
        out.status = Status::Inconclusive;
        out.reason = Some("no cases were drawn (samples = 0)".into());
    } else if let Some((k, case)) = &run.first_failure {
        let mut ce = shrunk_counterexample(case);
        ce["case_index"] = json!(k);
        ce["seed"] = json!(seed);
        out.status = Status::Refuted;
        out.counterexample = Some(ce);
        out.reason = Some(format!(
            "{} of {} cases failed; the first (case {k} of seed {seed}) shrunk to the counterexample below",
            run.failures, run.cases
        ));
    } else if let Some((k, case, msg)) = &run.first_nonfinite {
        out.status = Status::Inconclusive;
        out.numerical_failure = Some(format!("{msg} (case {k} of claim {id})"));
        out.reason = Some(format!("{} of {} cases gave a non-finite vector field", run.nonfinite, run.cases));
        out.counterexample = Some(case_json(case));
    }
    out
}
