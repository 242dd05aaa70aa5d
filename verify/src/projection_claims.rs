//! Claims `projection.a` … `projection.d`: properties (a)–(d) of the projection
//! operator of docs/theory.md section 5, for every adapted parameter of every robot with the
//! file's bounds (centre c, radius µ_M, layer k), against the operator under test
//! ([`crate::problem::ProjectionOperator`]).
//!
//! - (b), (c), (d): property tests over `|e| ≤ µ_M + k` (e = µ̂ − c), `|π| ≤ P` with
//!   P = [`PI_MAX`], and true µ with `|µ − c| ≤ µ_M`; (b) with the explicit constant
//!   `L = 1 + 2P(µ_M + k)/(k² + 2kµ_M)` in the max norm `‖(Δπ, Δµ̂)‖∞`.
//! - (a): the boundary argument (Ξ = 1 on `|e| = µ_M + k`, enclosed by interval
//!   arithmetic; the operator cancels an outward π there and points inward beyond),
//!   and a simulation of `dµ̂/dt = g proj(π(t), µ̂)` with an adversarial outward π.
//!   With a non-diagonal adaptation gain Γ, (a) is not guaranteed: a search looks for
//!   a Θ̂ on the boundary of one component and a π with `(Γ proj(π, Θ̂))ⱼ` outward.

use serde_json::{json, Value};

use formation_core::integrator::{Dopri5, OdeSystem, Tolerances};
use formation_core::interval::Interval;
use formation_core::projection::ProjectionBounds;
use formation_core::NumericalFailure;

use crate::cases::{shrink_by, Coordinates};
use crate::claims::{Context, Outcome};
use crate::dynamic::{DynData, PARAMETER_NAMES};
use crate::problem::ProjectionOperator;
use crate::report::Status;
use crate::sampling::{run_batches, salt, Xoshiro256};

/// The stated bound P on |π| of the domain of (b)–(d) and of the adversarial π of (a).
pub const PI_MAX: f64 = 100.0;

/// One adapted parameter: robot, index in Θ, bounds, and its diagonal gain Γⱼⱼ.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Param {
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

/// The Lipschitz constant of (b), computed here: `1 + 2P(µ_M + k)/(k² + 2kµ_M)`.
fn lipschitz_constant(b: &ProjectionBounds, p: f64) -> f64 {
    1.0 + 2.0 * p * outer(b) / scale(b)
}

/// The relative error of Ξ at a rounded boundary point: `e` is off by an ulp of
/// `|c| + µ_M + k`, which Ξ' = 2e/(k² + 2kµ_M) amplifies; a thousandfold margin.
pub(crate) fn boundary_tolerance(b: &ProjectionBounds) -> f64 {
    1e3 * f64::EPSILON * (1.0 + (b.centre.abs() + outer(b)) * 2.0 * outer(b) / scale(b))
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
struct ProjCase {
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

/// Which property a sampled run tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Property {
    B,
    C,
    D,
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

impl Property {
    fn draw(self, rng: &mut Xoshiro256, b: &ProjectionBounds, case: &mut ProjCase) {
        let (m, pi) = (draw_estimate(rng, b), draw_pi(rng));
        case.v = [m, pi, 0.0, 0.0];
        match self {
            Property::B => {
                if rng.one_in(4) {
                    case.v[2] = draw_estimate(rng, b);
                    case.v[3] = draw_pi(rng);
                } else {
                    // A nearby second point, at a random scale from 1e-9 to 1 of the domain.
                    let h = 10f64.powf(rng.uniform(-9.0, 0.0));
                    let w = outer(b);
                    case.v[2] = (m + h * w * rng.uniform(-1.0, 1.0)).clamp(b.centre - w, b.centre + w);
                    case.v[3] = (pi + h * PI_MAX * rng.uniform(-1.0, 1.0)).clamp(-PI_MAX, PI_MAX);
                }
            }
            Property::C => {}
            Property::D => {
                case.v[2] = if rng.one_in(8) {
                    b.centre + if rng.one_in(2) { b.radius } else { -b.radius }
                } else {
                    rng.uniform(b.centre - b.radius, b.centre + b.radius)
                };
            }
        }
    }

    /// Coordinate k's range and shrink target.
    fn bounds(self, b: &ProjectionBounds, k: usize) -> ((f64, f64), f64) {
        let w = outer(b);
        match (self, k) {
            (_, 0) | (Property::B, 2) => ((b.centre - w, b.centre + w), b.centre),
            (_, 1) | (Property::B, 3) => ((-PI_MAX, PI_MAX), 0.0),
            (Property::D, 2) => ((b.centre - b.radius, b.centre + b.radius), b.centre),
            _ => ((0.0, 0.0), 0.0),
        }
    }

    /// `(badness, metric)`: badness > 1 fails; metric is what the evidence reports.
    pub(crate) fn judge(self, op: &dyn ProjectionOperator, b: &ProjectionBounds, v: &[f64; 4]) -> (f64, f64) {
        let tiny = f64::MIN_POSITIVE;
        match self {
            Property::B => {
                let (p1, p2) = (op.project(b, v[1], v[0]), op.project(b, v[3], v[2]));
                let delta = (v[1] - v[3]).abs().max((v[0] - v[2]).abs());
                if delta == 0.0 {
                    return (0.0, 0.0);
                }
                let l = lipschitz_constant(b, PI_MAX);
                let lhs = (p1 - p2).abs();
                let allowed = l * delta * (1.0 + 1e-12) + 1e-13 * PI_MAX;
                (lhs / allowed, lhs / (l * delta))
            }
            Property::C => {
                let pr = op.project(b, v[1], v[0]);
                (pr.abs() / (v[1].abs() * (1.0 + 1e-12) + tiny), pr.abs() / (v[1].abs() + tiny))
            }
            Property::D => {
                let (est, pi, mu) = (v[0], v[1], v[2]);
                let pr = op.project(b, pi, est);
                // (d) ⇔ (µ − µ̂)(π − proj) ≤ 0.
                let excess = (mu - est) * (pi - pr);
                let unit = (mu - est).abs() * pi.abs() + tiny;
                (excess / (1e-12 * unit), excess / unit)
            }
        }
    }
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

fn sample(cx: &Context<'_>, ps: &[Param], op: &dyn ProjectionOperator, prop: Property, id: &str) -> PropRun {
    let np = ps.len() as u64;
    let batches = run_batches(cx.samples, cx.seed, salt(id), ProjCase::default, |case, rng, range| {
        let mut out = PropRun { per_param: vec![(0, f64::NEG_INFINITY); ps.len()], ..PropRun::default() };
        for k in range {
            let p = (k % np) as usize;
            case.p = p;
            prop.draw(rng, &ps[p].bounds, case);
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
    });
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
    run
}

/// Claims `projection.b`, `projection.c`, `projection.d`.
fn run_sampled(cx: &Context<'_>, data: &DynData<'_>, prop: Property, id: &str) -> Outcome {
    let ps = params(data);
    let op = cx.problem.projection.as_ref();
    let run = sample(cx, &ps, op, prop, id);
    let metric_name = match prop {
        Property::B => "max_ratio_to_bound",
        Property::C => "max_ratio",
        Property::D => "max_relative_excess",
    };
    let per: Vec<Value> = ps
        .iter()
        .zip(&run.per_param)
        .map(|(p, (n, m))| {
            let mut v = param_json(data, p);
            v["cases"] = json!(n);
            v[metric_name] = json!(crate::gain::finite(*m));
            if prop == Property::B {
                v["lipschitz_bound"] = json!(lipschitz_constant(&p.bounds, PI_MAX));
                v["core_lipschitz_bound"] = json!(p.bounds.lipschitz_bound(PI_MAX));
            }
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
    evidence[metric_name] = json!(crate::gain::finite(worst));
    let domain = "|µ̂ − c| ≤ µ_M + k, |π| ≤ P";
    match prop {
        Property::B => {
            evidence["norm"] =
                json!("max norm: |Δproj| ≤ L · max(|Δπ|, |Δµ̂|), the strictest p-norm for this L");
            evidence["domain"] = json!(domain);
        }
        Property::C => evidence["domain"] = json!(domain),
        Property::D => evidence["domain"] = json!(format!("{domain}, |µ − c| ≤ µ_M")),
    }
    let mut out = Outcome::new(Status::Held, evidence);
    if run.cases == 0 {
        out.status = Status::Inconclusive;
        out.reason = Some("no cases were drawn (samples = 0)".into());
        out.summary = "no cases".into();
        return out;
    }
    out.summary = match prop {
        Property::B => {
            format!("{} pairs over {} parameters, max |Δproj| / (L ‖Δ‖∞) = {:.4}", run.cases, ps.len(), worst)
        }
        Property::C => {
            format!("{} cases over {} parameters, max |proj| / |π| = {:.6}", run.cases, ps.len(), worst)
        }
        Property::D => format!(
            "{} cases over {} parameters, max (µ − µ̂)(π − proj) / (|µ − µ̂||π|) = {:.2e}",
            run.cases,
            ps.len(),
            worst
        ),
    };
    if let Some((k, case)) = run.first_failure {
        let p = ps[case.p];
        let small = shrink_by(&case, |k, _| prop.bounds(&p.bounds, k), |c| prop.judge(op, &p.bounds, &c.v).0);
        let mut ce = param_json(data, &p);
        let v = small.v;
        match prop {
            Property::B => {
                ce["points"] = json!([
                    { "estimate": v[0], "pi": v[1], "proj": op.project(&p.bounds, v[1], v[0]) },
                    { "estimate": v[2], "pi": v[3], "proj": op.project(&p.bounds, v[3], v[2]) },
                ]);
                ce["lipschitz_bound"] = json!(lipschitz_constant(&p.bounds, PI_MAX));
            }
            Property::C => {
                ce["estimate"] = json!(v[0]);
                ce["pi"] = json!(v[1]);
                ce["proj"] = json!(op.project(&p.bounds, v[1], v[0]));
            }
            Property::D => {
                ce["estimate"] = json!(v[0]);
                ce["pi"] = json!(v[1]);
                ce["true_value"] = json!(v[2]);
                ce["proj"] = json!(op.project(&p.bounds, v[1], v[0]));
            }
        }
        let (bad, metric) = prop.judge(op, &p.bounds, &v);
        ce["badness"] = json!(crate::gain::finite(bad));
        ce[metric_name] = json!(crate::gain::finite(metric));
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

/// Claim `projection.b`.
pub(crate) fn run_b(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, Property::B, id)
}

/// Claim `projection.c`.
pub(crate) fn run_c(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, Property::C, id)
}

/// Claim `projection.d`.
pub(crate) fn run_d(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, Property::D, id)
}

/// `dµ̂/dt = g proj(π(t), µ̂)` with `π(t) = side · P (3 + sin(8πt/T))/4`, always outward.
struct Adversary<'a> {
    op: &'a dyn ProjectionOperator,
    bounds: ProjectionBounds,
    gain: f64,
    side: f64,
    period: f64,
}

impl Adversary<'_> {
    fn pi(&self, t: f64) -> f64 {
        self.side * PI_MAX * (3.0 + (std::f64::consts::TAU * t / self.period).sin()) / 4.0
    }
}

impl OdeSystem for Adversary<'_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        dy[0] = self.gain * self.op.project(&self.bounds, self.pi(t), y[0]);
        if dy[0].is_finite() {
            Ok(())
        } else {
            Err(NumericalFailure::NonFinite { robot: "projection".into(), t, quantity: "dµ̂/dt".into() })
        }
    }
}

/// The simulation of (a) for one parameter and side: the largest excess of
/// `side · (µ̂ − c)` over `µ_M + k`, when, the tolerance, and the final gap.
fn simulate_side(op: &dyn ProjectionOperator, p: &Param, side: f64) -> Result<Value, String> {
    let b = p.bounds;
    let w = outer(&b);
    let t_end = 20.0 * w / (p.gain * PI_MAX);
    let mut sys = Adversary { op, bounds: b, gain: p.gain, side, period: t_end / 4.0 };
    let (rtol, atol) = (1e-10, 1e-12 * (b.centre.abs() + w));
    let mut tol = Tolerances::new(rtol, atol);
    tol.max_steps = 200_000;
    let mut work = Dopri5::new(1);
    let y0 = [b.centre + side * w / 2.0];
    let mut worst = (f64::NEG_INFINITY, 0.0, y0[0]);
    let grid = (0..=400).map(|k| t_end * k as f64 / 400.0);
    let result = work.integrate(&mut sys, 0.0, &y0, t_end, &tol, grid, |_, t, y| {
        let excess = side * (y[0] - b.centre) - w;
        if excess > worst.0 {
            worst = (excess, t, y[0]);
        }
        Ok::<(), NumericalFailure>(())
    });
    let (y_end, steps) = result.map_err(|e| e.to_string())?;
    let allowed = 100.0 * (rtol * (b.centre.abs() + w) + atol) + boundary_tolerance(&b) * w;
    Ok(json!({
        "side": if side > 0.0 { "upper" } else { "lower" },
        "gain": p.gain,
        "t_end": t_end,
        "start": y0[0],
        "max_excess": worst.0,
        "t_of_max_excess": worst.1,
        "estimate_at_max_excess": worst.2,
        "tolerance": allowed,
        "final_gap": w - side * (y_end[0] - b.centre),
        "steps": steps.accepted,
        "held": worst.0 <= allowed,
    }))
}

/// The boundary argument of (a) for one parameter: Ξ on `|e| = µ_M + k` enclosed,
/// and the operator's outward component at and just beyond the boundary.
fn boundary(op: &dyn ProjectionOperator, p: &Param) -> (bool, Value) {
    let b = p.bounds;
    let (mu, k) = (Interval::point(b.radius), Interval::point(b.layer));
    // (µ_M + k)² − µ_M² = k² + 2kµ_M exactly, so Ξ = 1 on the boundary; enclosed:
    let e = mu + k;
    let xi = (e.sqr() - mu.sqr()) / (k.sqr() + k * mu * 2.0);
    let xi_ok = xi.contains(1.0);
    let tol = boundary_tolerance(&b);
    let w = outer(&b);
    let mut worst: (f64, f64, f64) = (f64::NEG_INFINITY, 0.0, 0.0);
    for side in [1.0, -1.0] {
        for beyond in [0.0, 1e-9, 1e-6, 1e-3] {
            let est = b.centre + side * w * (1.0 + beyond);
            for mag in [1.0, 0.5, 1e-3] {
                let pi = side * PI_MAX * mag;
                let outward = side * op.project(&b, pi, est) / PI_MAX;
                if outward > worst.0 {
                    worst = (outward, est, pi);
                }
            }
        }
    }
    let ok = xi_ok && worst.0 <= tol;
    (
        ok,
        json!({
            "xi_at_boundary": [xi.lo(), xi.hi()],
            "xi_encloses_one": xi_ok,
            "max_outward_over_pi_max": worst.0,
            "at_estimate": worst.1,
            "at_pi": worst.2,
            "tolerance": tol,
        }),
    )
}

/// A case of the non-diagonal-Γ search: component j on its boundary (`side`), and
/// coordinates `π₁…π₆, Θ̂₁…Θ̂₆`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct GainCase {
    j: usize,
    side: f64,
    v: [f64; 12],
}

impl Coordinates for GainCase {
    fn coords(&self) -> usize {
        12
    }
    fn coord(&self, k: usize) -> f64 {
        self.v[k]
    }
    fn set_coord(&mut self, k: usize, v: f64) {
        self.v[k] = v;
    }
}

/// `side · (Γ proj(π, Θ̂))ⱼ`, the outward rate of component j.
fn outward_rate(
    op: &dyn ProjectionOperator,
    bounds: &[ProjectionBounds; 6],
    gain: &nalgebra::Matrix6<f64>,
    c: &GainCase,
) -> f64 {
    let mut rate = 0.0;
    for l in 0..6 {
        rate += gain[(c.j, l)] * op.project(&bounds[l], c.v[l], c.v[6 + l]);
    }
    c.side * rate
}

/// Searches for a counterexample to (a) under robot `i`'s non-diagonal Γ.
fn gain_search(cx: &Context<'_>, data: &DynData<'_>, i: usize) -> (Value, Option<Value>) {
    let d = &data.dynamics[i];
    let op = cx.problem.projection.as_ref();
    let cases = cx.samples.clamp(1, 20_000);
    let mut rng = Xoshiro256::stream(cx.seed, salt("projection.a/gain"), i as u64);
    let row_scale = |j: usize| (0..6).map(|l| d.gain[(j, l)].abs()).sum::<f64>() * PI_MAX;
    let threshold = |c: &GainCase| {
        boundary_tolerance(&d.bounds[c.j]) * PI_MAX * d.gain[(c.j, c.j)].abs() + 1e-12 * row_scale(c.j)
    };
    let mut best: Option<(f64, GainCase)> = None;
    let mut found = 0u64;
    let mut case = GainCase { j: 0, side: 1.0, v: [0.0; 12] };
    for _ in 0..cases {
        case.j = (rng.next_u64() % 6) as usize;
        case.side = if rng.one_in(2) { 1.0 } else { -1.0 };
        for l in 0..6 {
            case.v[l] = rng.uniform(-PI_MAX, PI_MAX);
            let b = &d.bounds[l];
            case.v[6 + l] = if l == case.j {
                b.centre + case.side * outer(b)
            } else {
                rng.uniform(b.centre - outer(b), b.centre + outer(b))
            };
        }
        let rate = outward_rate(op, &d.bounds, &d.gain, &case);
        if rate > threshold(&case) {
            found += 1;
        }
        if best.as_ref().is_none_or(|(r, _)| rate > *r) {
            best = Some((rate, case));
        }
    }
    let robot = &data.f.robots[i].name;
    let Some((rate, case)) = best.filter(|(r, c)| *r > threshold(c)) else {
        return (
            json!({ "robot": robot, "cases": cases, "found": 0, "max_outward_rate": best.map(|b| b.0) }),
            None,
        );
    };
    let small = shrink_by(
        &case,
        |k, c| {
            let l = k % 6;
            let b = &d.bounds[l];
            if k < 6 {
                ((-PI_MAX, PI_MAX), 0.0)
            } else if l == c.j {
                let edge = b.centre + c.side * outer(b);
                ((edge, edge), edge)
            } else {
                ((b.centre - outer(b), b.centre + outer(b)), b.centre)
            }
        },
        |c| outward_rate(op, &d.bounds, &d.gain, c) / threshold(c),
    );
    let projected: Vec<f64> = (0..6).map(|l| op.project(&d.bounds[l], small.v[l], small.v[6 + l])).collect();
    let row: Vec<f64> = (0..6).map(|l| d.gain[(small.j, l)]).collect();
    let ce = json!({
        "robot": robot,
        "parameter": PARAMETER_NAMES[small.j],
        "side": if small.side > 0.0 { "upper" } else { "lower" },
        "boundary": small.v[6 + small.j],
        "theta_hat": &small.v[6..],
        "pi": &small.v[..6],
        "proj": projected,
        "gain_row": row,
        "outward_rate": outward_rate(op, &d.bounds, &d.gain, &small),
    });
    (json!({ "robot": robot, "cases": cases, "found": found, "max_outward_rate": rate }), Some(ce))
}

/// Claim `projection.a`.
pub(crate) fn run_a(cx: &Context<'_>, data: &DynData<'_>) -> Outcome {
    let ps = params(data);
    let op = cx.problem.projection.as_ref();
    let mut per = Vec::new();
    let mut first_bad: Option<(Value, String)> = None;
    let mut numerical: Option<String> = None;
    for p in &ps {
        let mut v = param_json(data, p);
        let (ok, ev) = boundary(op, p);
        v["boundary"] = ev.clone();
        if !ok && first_bad.is_none() {
            let mut ce = param_json(data, p);
            ce["boundary"] = ev;
            first_bad = Some((
                ce,
                format!(
                    "at the boundary |e| = µ_M + k of {} of `{}`, proj does not cancel an outward π",
                    PARAMETER_NAMES[p.j], data.f.robots[p.robot].name
                ),
            ));
        }
        if p.gain > 0.0 && p.gain.is_finite() {
            let sims: Vec<Value> = [1.0, -1.0]
                .iter()
                .map(|&side| match simulate_side(op, p, side) {
                    Ok(s) => s,
                    Err(e) => {
                        numerical.get_or_insert_with(|| e.clone());
                        json!({ "side": side, "error": e })
                    }
                })
                .collect();
            if let Some(bad) = sims.iter().find(|s| s["held"] == json!(false)) {
                if first_bad.is_none() {
                    let mut ce = param_json(data, p);
                    ce["simulation"] = bad.clone();
                    first_bad = Some((
                        ce,
                        format!(
                            "with π pushing outward, {} of `{}` left its projection set by {:.3e} at t = {:.4e}",
                            PARAMETER_NAMES[p.j],
                            data.f.robots[p.robot].name,
                            bad["max_excess"].as_f64().unwrap_or(f64::NAN),
                            bad["t_of_max_excess"].as_f64().unwrap_or(f64::NAN)
                        ),
                    ));
                }
            }
            v["simulation"] = json!(sims);
        } else {
            v["simulation"] = json!(format!("skipped: Γⱼⱼ = {} is not positive", p.gain));
        }
        per.push(v);
    }
    // Non-diagonal Γ: (a) is not guaranteed; search for an outward boundary point.
    let mut searches = Vec::new();
    let mut gain_ce: Option<Value> = None;
    let mut undecided_gain = false;
    let diagonal: Vec<bool> = data
        .dynamics
        .iter()
        .map(|d| (0..6).all(|i| (0..6).all(|j| i == j || d.gain[(i, j)] == 0.0)))
        .collect();
    for (i, diag) in diagonal.iter().enumerate() {
        if *diag {
            continue;
        }
        let (ev, ce) = gain_search(cx, data, i);
        searches.push(ev);
        match ce {
            Some(c) if gain_ce.is_none() => gain_ce = Some(c),
            Some(_) => {}
            None => undecided_gain = true,
        }
    }
    let nonpositive = ps.iter().any(|p| !(p.gain > 0.0 && p.gain.is_finite()));
    let evidence = json!({
        "pi_max": PI_MAX,
        "gain_diagonal": diagonal,
        "parameters": per,
        "gain_search": searches,
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    if let Some((ce, why)) = first_bad {
        out.status = Status::Refuted;
        out.summary = why.clone();
        out.reason = Some(format!("{why}; the counterexample below shows where"));
        out.counterexample = Some(ce);
    } else if let Some(ce) = gain_ce {
        out.status = Status::Refuted;
        out.summary = format!(
            "Γ of `{}` is not diagonal: (Γ proj(π, Θ̂))ⱼ points outward on the boundary of {}",
            ce["robot"].as_str().unwrap_or("?"),
            ce["parameter"].as_str().unwrap_or("?")
        );
        out.reason = Some(
            "with a non-diagonal adaptation gain Γ, property (a) is not guaranteed (docs/theory.md section 5): Γ mixes other components into one that sits on its boundary; the search found the boundary point and π below, where the estimate leaves its projection set"
                .into(),
        );
        out.counterexample = Some(ce);
    } else if let Some(e) = numerical {
        out.status = Status::Inconclusive;
        out.summary = "a simulation of (a) failed".into();
        out.reason = Some(format!("the adversarial simulation failed: {e}"));
    } else if undecided_gain {
        out.status = Status::Inconclusive;
        out.summary = "non-diagonal Γ, no counterexample found".into();
        out.reason = Some(
            "Γ is not diagonal, so (a) is not guaranteed, but the search found no outward boundary point"
                .into(),
        );
    } else if nonpositive {
        out.status = Status::Inconclusive;
        out.summary = "a diagonal gain Γⱼⱼ is not positive".into();
        out.reason = Some("(a) needs g = Γⱼⱼ > 0 for every adapted parameter".into());
    } else {
        out.summary = format!(
            "{} parameters: Ξ = 1 on |e| = µ_M + k (interval), outward π cancelled; adversarial runs stayed inside",
            ps.len()
        );
    }
    out
}
