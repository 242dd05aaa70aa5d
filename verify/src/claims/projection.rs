//! Claims `projection.a` … `projection.d`: properties (a)–(d) of the projection
//! operator of docs/theory.md section 5, for every adapted parameter of every robot with the
//! file's bounds (centre c, radius µ_M, layer k), against the operator under test
//! ([`crate::problem::ProjectionOperator`]). One file per claim (`a`, `b`, `c`, `d`);
//! here what they share: the parameters and, for (b)–(d), the property tests over
//! `|e| ≤ µ_M + k` (e = µ̂ − c), `|π| ≤ P` with P = [`PI_MAX`], and true µ with
//! `|µ − c| ≤ µ_M` (`Property`, `run_sampled`).

use serde_json::{json, Value};

use formation_core::projection::ProjectionBounds;

use crate::cases::{shrink_by, Coordinates};
use crate::context::{finite, Context, Outcome};
use crate::dynamic::{DynData, PARAMETER_NAMES};
use crate::problem::ProjectionOperator;
use crate::report::Status;
use crate::sampling::{run_batches, salt, Xoshiro256};

pub(crate) mod a;
pub(crate) mod b;
pub(crate) mod c;
pub(crate) mod d;

/// The stated bound P on |π| of the domain of (b)–(d) and of the adversarial π of (a).
pub const PI_MAX: f64 = 100.0;

/// One adapted parameter: robot, index in Θ, bounds, and its diagonal gain Γⱼⱼ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Param {
    robot: usize,
    j: usize,
    bounds: ProjectionBounds,
    gain: f64,
}

fn params(data: &DynData<'_>) -> Vec<Param> {
    data.dynamics
        .iter()
        .enumerate()
        .flat_map(|(robot, d)| {
            (0..6).map(move |j| Param { robot, j, bounds: d.bounds[j], gain: d.gain[(j, j)] })
        })
        .collect()
}

/// `µ_M + k`, the half-width of the projection set.
pub(crate) fn outer(b: &ProjectionBounds) -> f64 {
    b.radius + b.layer
}

/// `k² + 2kµ_M`.
fn scale(b: &ProjectionBounds) -> f64 {
    b.layer * b.layer + 2.0 * b.layer * b.radius
}

fn param_json(data: &DynData<'_>, p: &Param) -> Value {
    json!({
        "robot": data.f.robots[p.robot].name,
        "parameter": PARAMETER_NAMES[p.j],
        "centre": p.bounds.centre,
        "radius": p.bounds.radius,
        "layer": p.bounds.layer,
    })
}

/// A case of (b)–(d): parameter index and up to four coordinates
/// (b: µ̂₁, π₁, µ̂₂, π₂; c: µ̂, π; d: µ̂, π, µ).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ProjCase {
    p: usize,
    v: [f64; 4],
}

impl Coordinates for ProjCase {
    fn coords(&self) -> usize {
        4
    }
    fn coord(&self, k: usize) -> f64 {
        self.v[k]
    }
    fn set_coord(&mut self, k: usize, v: f64) {
        self.v[k] = v;
    }
}

/// An estimate in the projection set, half the time in the layer, one time in
/// sixteen exactly on `|e| = µ_M` or `|e| = µ_M + k`.
fn draw_estimate(rng: &mut Xoshiro256, b: &ProjectionBounds) -> f64 {
    let sign = if rng.one_in(2) { 1.0 } else { -1.0 };
    let e = if rng.one_in(16) {
        if rng.one_in(2) {
            b.radius
        } else {
            outer(b)
        }
    } else if rng.one_in(2) {
        rng.uniform(b.radius, outer(b))
    } else {
        rng.uniform(-outer(b), outer(b))
    };
    b.centre + sign * e
}

fn draw_pi(rng: &mut Xoshiro256) -> f64 {
    if rng.one_in(16) {
        if rng.one_in(2) {
            PI_MAX
        } else {
            -PI_MAX
        }
    } else {
        rng.uniform(-PI_MAX, PI_MAX)
    }
}

/// The range and shrink target of an estimate coordinate: `|µ̂ − c| ≤ µ_M + k`.
fn estimate_range(b: &ProjectionBounds) -> ((f64, f64), f64) {
    let w = outer(b);
    ((b.centre - w, b.centre + w), b.centre)
}

/// The range and shrink target of a π coordinate: `|π| ≤ P`.
const PI_RANGE: ((f64, f64), f64) = ((-PI_MAX, PI_MAX), 0.0);

/// A coordinate a property does not use.
const UNUSED: ((f64, f64), f64) = ((0.0, 0.0), 0.0);

/// One of the properties (b)–(d), tested on cases `[µ̂, π, …]`.
pub(crate) trait Property: Sync {
    /// The evidence key of the reported metric.
    const METRIC: &'static str;

    /// Draws the coordinates after `case.v = [µ̂, π, 0, 0]` (drawn by the caller).
    fn draw_rest(&self, rng: &mut Xoshiro256, b: &ProjectionBounds, case: &mut ProjCase);

    /// Coordinate k's range and shrink target.
    fn bounds(&self, b: &ProjectionBounds, k: usize) -> ((f64, f64), f64);

    /// `(badness, metric)`: badness > 1 fails; metric is what the evidence reports.
    fn judge(&self, op: &dyn ProjectionOperator, b: &ProjectionBounds, v: &[f64; 4]) -> (f64, f64);

    /// Adds this property's entries to one parameter's evidence.
    fn parameter_evidence(&self, _p: &Param, _v: &mut Value) {}

    /// The domain of the property, for the evidence (`domain`: of µ̂ and π).
    fn domain_evidence(&self, domain: &str, evidence: &mut Value) {
        evidence["domain"] = json!(domain);
    }

    /// The summary of a run of `cases` cases over `params` parameters.
    fn summary(&self, cases: u64, params: usize, worst: f64) -> String;

    /// The shrunk case `v` of parameter `p` in the counterexample `ce`.
    fn counterexample(&self, op: &dyn ProjectionOperator, p: &Param, v: &[f64; 4], ce: &mut Value);
}

/// Draws one case of `prop`.
fn draw<P: Property>(prop: &P, rng: &mut Xoshiro256, b: &ProjectionBounds, case: &mut ProjCase) {
    let (m, pi) = (draw_estimate(rng, b), draw_pi(rng));
    case.v = [m, pi, 0.0, 0.0];
    prop.draw_rest(rng, b, case);
}

/// Per-parameter results of a sampled run.
#[derive(Clone, Debug, Default)]
struct PropRun {
    cases: u64,
    failures: u64,
    first_failure: Option<(u64, ProjCase)>,
    /// Per parameter: cases and the worst metric.
    per_param: Vec<(u64, f64)>,
}

fn sample<P: Property>(
    cx: &Context<'_>,
    ps: &[Param],
    op: &dyn ProjectionOperator,
    prop: &P,
    id: &str,
) -> Option<PropRun> {
    let np = ps.len() as u64;
    let batches =
        run_batches(cx.samples, cx.seed, salt(id), cx.cancel(), ProjCase::default, |case, rng, range| {
            let mut out = PropRun { per_param: vec![(0, f64::NEG_INFINITY); ps.len()], ..PropRun::default() };
            for k in range {
                if cx.cancelled() {
                    break;
                }
                let p = (k % np) as usize;
                case.p = p;
                draw(prop, rng, &ps[p].bounds, case);
                let (bad, metric) = prop.judge(op, &ps[p].bounds, &case.v);
                out.cases += 1;
                let slot = &mut out.per_param[p];
                slot.0 += 1;
                slot.1 = slot.1.max(metric);
                if bad > 1.0 || bad.is_nan() {
                    out.failures += 1;
                    if out.first_failure.is_none() {
                        out.first_failure = Some((k, *case));
                    }
                }
            }
            out
        })?;
    let mut run = PropRun { per_param: vec![(0, f64::NEG_INFINITY); ps.len()], ..PropRun::default() };
    for b in batches {
        run.cases += b.cases;
        run.failures += b.failures;
        if run.first_failure.is_none() {
            run.first_failure = b.first_failure;
        }
        for (a, x) in run.per_param.iter_mut().zip(b.per_param) {
            a.0 += x.0;
            a.1 = a.1.max(x.1);
        }
    }
    Some(run)
}

/// Claims `projection.b`, `projection.c`, `projection.d`: property `prop` on random cases.
fn run_sampled<P: Property>(cx: &Context<'_>, data: &DynData<'_>, prop: &P, id: &str) -> Outcome {
    let ps = params(data);
    let op = cx.problem.projection.as_ref();
    let Some(run) = sample(cx, &ps, op, prop, id) else {
        return Outcome::stopped();
    };
    let metric_name = P::METRIC;
    let per: Vec<Value> = ps
        .iter()
        .zip(&run.per_param)
        .map(|(p, (n, m))| {
            let mut v = param_json(data, p);
            v["cases"] = json!(n);
            v[metric_name] = json!(finite(*m));
            prop.parameter_evidence(p, &mut v);
            v
        })
        .collect();
    let worst = run.per_param.iter().map(|x| x.1).fold(f64::NEG_INFINITY, f64::max);
    let mut evidence = json!({
        "pi_max": PI_MAX,
        "cases": run.cases,
        "seed": cx.seed,
        "failures": run.failures,
        "parameters": per,
    });
    evidence[metric_name] = json!(finite(worst));
    prop.domain_evidence("|µ̂ − c| ≤ µ_M + k, |π| ≤ P", &mut evidence);
    let mut out = Outcome::new(Status::Held, evidence);
    if run.cases == 0 {
        out.status = Status::Inconclusive;
        out.reason = Some("no cases were drawn (samples = 0)".into());
        out.summary = "no cases".into();
        return out;
    }
    out.summary = prop.summary(run.cases, ps.len(), worst);
    if let Some((k, case)) = run.first_failure {
        let p = ps[case.p];
        let small = shrink_by(&case, |k, _| prop.bounds(&p.bounds, k), |c| prop.judge(op, &p.bounds, &c.v).0);
        let mut ce = param_json(data, &p);
        let v = small.v;
        prop.counterexample(op, &p, &v, &mut ce);
        let (bad, metric) = prop.judge(op, &p.bounds, &v);
        ce["badness"] = json!(finite(bad));
        ce[metric_name] = json!(finite(metric));
        ce["case_index"] = json!(k);
        ce["seed"] = json!(cx.seed);
        out.status = Status::Refuted;
        out.reason = Some(format!(
            "{} of {} cases failed; the first (case {k}, {} of `{}`) shrunk to the counterexample below",
            run.failures, run.cases, PARAMETER_NAMES[p.j], data.f.robots[p.robot].name
        ));
        out.counterexample = Some(ce);
    }
    out
}
