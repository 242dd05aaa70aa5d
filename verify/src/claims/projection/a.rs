//! Claim `projection.a`: with `dΘ̂/dt = Γ proj(π, Θ̂)`, every `|Θ̂ⱼ − cⱼ|` stays
//! ≤ `µ_Mⱼ + kⱼ`: the boundary argument (Ξ = 1 on `|e| = µ_M + k`, enclosed by
//! interval arithmetic; the operator cancels an outward π there and points inward
//! beyond), and a simulation of `dµ̂/dt = g proj(π(t), µ̂)` with an adversarial
//! outward π. With a non-diagonal adaptation gain Γ, (a) is not guaranteed: a search
//! looks for a Θ̂ on the boundary of one component and a π with `(Γ proj(π, Θ̂))ⱼ`
//! outward.

use serde_json::{json, Value};

use formation_core::integrator::{Dopri5, OdeSystem, Tolerances};
use formation_core::interval::Interval;
use formation_core::projection::ProjectionBounds;
use formation_core::NumericalFailure;

use super::{outer, param_json, params, scale, Param, PI_MAX};
use crate::cases::{shrink_by, Coordinates};
use crate::context::{Context, Outcome};
use crate::control::RunStop;
use crate::dynamic::{DynData, PARAMETER_NAMES};
use crate::problem::ProjectionOperator;
use crate::report::Status;
use crate::sampling::{salt, Xoshiro256};

/// The relative error of Ξ at a rounded boundary point: `e` is off by an ulp of
/// `|c| + µ_M + k`, which Ξ' = 2e/(k² + 2kµ_M) amplifies; a thousandfold margin.
pub(crate) fn boundary_tolerance(b: &ProjectionBounds) -> f64 {
    1e3 * f64::EPSILON * (1.0 + (b.centre.abs() + outer(b)) * 2.0 * outer(b) / scale(b))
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
/// `side · (µ̂ − c)` over `µ_M + k`, when, the tolerance, and the final gap; an
/// `Err` also when `cancel` stopped it (the caller checks the flag).
fn simulate_side(
    op: &dyn ProjectionOperator,
    p: &Param,
    side: f64,
    cancel: Option<&formation_core::Cancel>,
) -> Result<Value, String> {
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
    let mut control = crate::control::run_control(cancel);
    let result = work.integrate_monitored(&mut sys, 0.0, &y0, t_end, &tol, grid, &mut control, |_, t, y| {
        let excess = side * (y[0] - b.centre) - w;
        if excess > worst.0 {
            worst = (excess, t, y[0]);
        }
        Ok::<(), RunStop>(())
    });
    let (y_end, steps) = result.map_err(|e| match e {
        RunStop::Failed(e) => e.to_string(),
        RunStop::Cancelled => "cancelled".to_string(),
    })?;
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
        if cx.cancelled() {
            break;
        }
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
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>) -> Outcome {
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
                .map(|&side| match simulate_side(op, p, side, cx.cancel()) {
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
            if cx.cancelled() {
                return Outcome::stopped();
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
        if cx.cancelled() {
            return Outcome::stopped();
        }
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
