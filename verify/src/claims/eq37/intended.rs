//! Claim `eq37.intended`: (37)–(38) as intended, `V̇₂ ≤ −δV₂ + ρ`, is false: a search
//! for a violating state, then (38) failing along the trajectory from there
//! (docs/theory.md erratum 5).

use serde_json::{json, Value};

use formation_core::dynamic_loop::{DynamicLoop, DYNAMIC_ROBOT_STATES, SHARED};
use formation_core::dynamic_loop_jacobian::DynamicNewton;
use formation_core::integrator::{BlockAggregateSystem, OdeSystem, Tolerances};
use formation_core::simulate::{integrate_by_method, output_grid, MethodChoice};
use formation_core::{Method, NumericalFailure};

use super::{delta, rho};
use crate::cases::POSITION_BOX;
use crate::context::{Context, Outcome};
use crate::control::RunStop;
use crate::dynamic::{
    case_json, domain, lyapunov2_at, rates_json, sample, shrink_failure, DynData, DynJudge, DynScratch,
    DynamicCase, DynamicRates,
};
use crate::report::Status;
use crate::sampled::Judged;

/// Rounds of the search; round r draws positions within ±5 · 4ʳ m of the desired ones.
const ROUNDS: u32 = 6;

/// The intended (37): `V̇₂ + δV₂ − ρ ≤ 0`; badness `1 + (V̇₂ + δV₂ − ρ)/(1 + ρ)`.
struct IntendedJudge {
    delta: f64,
    rho: f64,
}

impl DynJudge for IntendedJudge {
    fn judge(&self, r: &DynamicRates) -> Judged {
        let g = (r.v2_dot + self.delta * r.v2 - self.rho) / (1.0 + self.rho);
        Judged { badness: 1.0 + g, metric: g }
    }
}

/// The dynamic field under test as an ODE.
struct FieldSystem<'a, 'b> {
    data: &'a DynData<'b>,
    lp: DynamicLoop<'b>,
}

/// Radau IIA's Newton matrix is the implemented loop's structured Jacobian (what
/// `simulate` uses); the residuals are the field under test's. For the implemented
/// field the two agree; for a planted one the matrix is an approximation, which
/// changes how fast Newton converges (the step size adapts), not what it solves.
impl BlockAggregateSystem<DYNAMIC_ROBOT_STATES, SHARED> for FieldSystem<'_, '_> {
    fn rhs_with_shared(
        &mut self,
        t: f64,
        y: &[f64],
        frozen: Option<&[f64; SHARED]>,
        dy: &mut [f64],
        parts: &mut [[f64; SHARED]],
    ) -> Result<[f64; SHARED], NumericalFailure> {
        self.lp.rhs_with_shared(t, y, frozen, dy, parts)
    }
}

impl OdeSystem for FieldSystem<'_, '_> {
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> Result<(), NumericalFailure> {
        self.data.field.rhs(&mut self.lp, t, y, dy)
    }
}

/// (38) along the trajectory from `case`: `V₂(t) ≤ V₂(t₀) e^{−δτ} + ρ/δ (1 − e^{−δτ})`,
/// τ = t − t₀; `None` if the caller's flag stopped it (checked before every step).
fn trajectory(cx: &Context<'_>, data: &DynData<'_>, case: &DynamicCase, d: f64, r: f64) -> Option<Value> {
    let n = data.f.robots.len();
    let mut sc = DynScratch::new(n);
    sc.fill(data.f, case);
    let y0 = sc.y.clone();
    let t0 = case.base.t;
    let settings = &cx.problem.simulate;
    let horizon = settings.t_end;
    let v2_0 = lyapunov2_at(data, t0, &y0, &mut sc);
    let bound = |tau: f64| v2_0 * (-d * tau).exp() + r / d * (1.0 - (-d * tau).exp());
    let tol = 1e-9 * (1.0 + v2_0);
    let mut sys = FieldSystem { data, lp: DynamicLoop::new(data.f, data.dynamics) };
    let mut first: Option<f64> = None;
    let mut worst = (f64::NEG_INFINITY, 0.0, 0.0, 0.0);
    let mut last = (t0, v2_0);
    let mut grid = output_grid(horizon, settings.output_step).map(|tau| t0 + tau).peekable();
    let tols = Tolerances::new(settings.rtol, settings.atol);
    let mut control = crate::control::run_control(cx.cancel());
    let mut on_output = |_: &mut FieldSystem<'_, '_>, t: f64, y: &[f64]| {
        let v2 = lyapunov2_at(data, t, y, &mut sc);
        let b = bound(t - t0);
        if v2 - b > tol && first.is_none() {
            first = Some(t - t0);
        }
        if v2 - b > worst.0 {
            worst = (v2 - b, t - t0, v2, b);
        }
        last = (t, v2);
        Ok::<(), RunStop>(())
    };
    // The file's method, as `simulate` runs it: `auto` is Dormand–Prince watched for
    // stiffness, handing over to Radau IIA where the test fires (the dynamic loop's
    // ω-loop is stiff).
    let mut newton = DynamicNewton::new(n);
    let choice = MethodChoice { method: settings.method, spectral_radius: None, probe: None };
    let end = t0 + horizon;
    let run = integrate_by_method(
        &mut sys,
        Some(&mut newton),
        choice,
        (t0, &y0),
        end,
        &tols,
        &mut grid,
        &mut control,
        &mut on_output,
    );
    let handover = run.as_ref().ok().and_then(|r| r.switched_at).map(|t| t - t0);
    let method = match (&run, settings.method) {
        (Ok(r), _) if r.switched_at.is_some() => "explicit (Dormand–Prince), then implicit (Radau IIA)",
        (Ok(r), _) if r.method == Method::Implicit => "implicit (Radau IIA)",
        (Ok(_), _) | (Err(_), Method::Explicit) => "explicit (Dormand–Prince)",
        (Err(_), Method::Implicit) => "implicit (Radau IIA)",
        (Err(_), _) => "auto (stopped by the error)",
    };
    let result = run.map(|_| ());
    let mut out = json!({
        "t0": t0,
        "horizon": horizon,
        "v2_initial": v2_0,
        "bound_limit": r / d,
        "tolerance": tol,
        "first_violation_after": first,
        "max_violation": crate::context::finite(worst.0),
        "at_elapsed": worst.1,
        "v2_at_max_violation": worst.2,
        "bound_at_max_violation": worst.3,
        "v2_final": last.1,
        "violated": first.is_some(),
        "method": method,
        "switched_after": handover,
    });
    match result {
        Err(RunStop::Cancelled) => return None,
        Err(RunStop::Failed(e)) => out["error"] = json!(e.to_string()),
        Ok(_) => {}
    }
    Some(out)
}

/// The state's shape, as erratum 5 describes it.
fn shape(data: &DynData<'_>, case: &DynamicCase) -> Value {
    let ce = case_json(data, case);
    let robots = ce["robots"].as_array().cloned().unwrap_or_default();
    let get = |r: &Value, k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    let max_abs = |k: &str| robots.iter().map(|r| get(r, k).abs()).fold(0.0, f64::max);
    let sum_sq = |k: &str| robots.iter().map(|r| get(r, k).powi(2)).sum::<f64>();
    let nu_e = robots
        .iter()
        .map(|r| {
            r["nu_e"]["v"].as_f64().unwrap_or(0.0).abs().max(r["nu_e"]["omega"].as_f64().unwrap_or(0.0).abs())
        })
        .fold(0.0, f64::max);
    let tilde = robots
        .iter()
        .flat_map(|r| r["theta_tilde"].as_array().cloned().unwrap_or_default())
        .map(|v| v.as_f64().unwrap_or(0.0).abs())
        .fold(0.0, f64::max);
    json!({
        "max_abs_xe": max_abs("xe"),
        "max_abs_thetae": max_abs("thetae"),
        "max_abs_nu_e": nu_e,
        "max_abs_theta_tilde": tilde,
        "sum_ye2": sum_sq("ye"),
        "sum_s_minus_s0_2": sum_sq("s_minus_s0"),
    })
}

/// One family of the search: the worst violating state found, shrunk, with its round.
struct Found {
    case: DynamicCase,
    round: u32,
}

/// Searches one family (`pin_s`: every sᵢ = s₀) over growing position boxes;
/// `None` if the caller's flag stopped it.
fn search(
    cx: &Context<'_>,
    data: &DynData<'_>,
    judge: &IntendedJudge,
    id: &str,
    pin_s: bool,
) -> Option<(Value, Option<Found>)> {
    let per_round = cx.samples.min(4096);
    let family = if pin_s { "lateral" } else { "free" };
    let mut rounds = Vec::new();
    let mut found = None;
    for round in 0..ROUNDS {
        let mut dom = domain(cx, data);
        dom.base.position = POSITION_BOX * 4f64.powi(round as i32);
        dom.pin_s = pin_s;
        let run = sample(data, per_round, cx.seed, &format!("{id}/{family}/round{round}"), &dom, judge)?;
        let worst = run.worst.as_ref().map(|(m, _)| *m);
        rounds.push(json!({
            "position_box": dom.base.position,
            "cases": run.cases,
            "violations": run.failures,
            "non_finite": run.nonfinite,
            "max_scaled_excess": worst.and_then(crate::context::finite),
        }));
        if run.failures > 0 {
            if let Some((_, c)) = run.worst {
                let case = shrink_failure(data, &dom, &c, judge);
                found = Some(Found { case, round });
                break;
            }
        }
    }
    let mut ev = json!({
        "family": family,
        "description": if pin_s {
            "every sᵢ = s₀ (the family of docs/theory.md erratum 5: V̇₂ does not dominate y_e²)"
        } else {
            "sᵢ free in s_range (V̇₂ does not dominate (sᵢ − s₀)² either)"
        },
        "rounds": rounds,
    });
    if let Some(f) = &found {
        let judged = rates_json(data, &f.case);
        let (v2_dot, v2) =
            (judged["V2_dot"].as_f64().unwrap_or(f64::NAN), judged["V2"].as_f64().unwrap_or(f64::NAN));
        ev["found_in_round"] = json!(f.round);
        ev["excess"] = json!(v2_dot + judge.delta * v2 - judge.rho);
        ev["shape"] = shape(data, &f.case);
    }
    Some((ev, found))
}

/// Claim `eq37.intended`.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    let (d, mu) = delta(data);
    let (r, per) = rho(data);
    let judge = IntendedJudge { delta: d, rho: r };
    let per_round = cx.samples.min(4096);
    let searches = search(cx, data, &judge, id, true).zip(search(cx, data, &judge, id, false));
    let Some(((lateral_ev, lateral), (free_ev, free))) = searches else {
        return Outcome::stopped();
    };
    let mut evidence = json!({
        "delta": d, "mu": mu, "rho": r, "rho_per_robot": per,
        "search": "random states in growing position boxes (ν_e and Θ̂ as in eq36), maximising (V̇₂ + δV₂ − ρ)/(1 + ρ), in two families (sᵢ = s₀; sᵢ free); the worst violating state of a family is shrunk, and the first family's is the counterexample",
        "rounds": [lateral_ev, free_ev],
        "samples_per_round": per_round,
        "seed": cx.seed,
    });
    let Some(found) = lateral.or(free) else {
        let mut out = Outcome::new(Status::Inconclusive, evidence);
        out.summary = "no violating state found".into();
        out.reason = Some(format!(
            "the search over {ROUNDS} rounds of {per_round} states per family found no state with V̇₂ > −δV₂ + ρ"
        ));
        return out;
    };
    let small = found.case;
    let mut ce = case_json(data, &small);
    ce["judged"] = rates_json(data, &small);
    let judged = &ce["judged"];
    let (v2_dot, v2) =
        (judged["V2_dot"].as_f64().unwrap_or(f64::NAN), judged["V2"].as_f64().unwrap_or(f64::NAN));
    ce["rhs37"] = json!(-d * v2 + r);
    ce["excess"] = json!(v2_dot + d * v2 - r);
    ce["shape"] = shape(data, &small);
    ce["found_in_round"] = json!(found.round);
    let Some(traj) = trajectory(cx, data, &small, d, r) else {
        return Outcome::stopped();
    };
    evidence["trajectory38"] = traj.clone();
    ce["trajectory38"] = traj.clone();
    let mut out = Outcome::new(Status::Refuted, evidence);
    out.summary = format!(
        "V̇₂ = {v2_dot:.4e} > −δV₂ + ρ = {:.4e} at a found state; (38) fails along the trajectory{}",
        -d * v2 + r,
        traj["first_violation_after"].as_f64().map_or(String::new(), |t| format!(" after {t:.3} s"))
    );
    out.reason = Some(format!(
        "the intended (37) V̇₂ ≤ −δV₂ + ρ (δ = {d:.4}, ρ = {r:.4e}) fails: V̇₂ does not dominate y_e² or (sᵢ − s₀)², so at a state with large V₂ and little dissipation V̇₂ ≈ 0 > −δV₂ + ρ (docs/theory.md erratum 5); the exponential bound (38)–(39) does not follow"
    ));
    if !traj["violated"].as_bool().unwrap_or(false) {
        out.warnings
            .push("the trajectory from the counterexample did not violate (38) within the horizon".into());
    }
    out.counterexample = Some(ce);
    out
}
