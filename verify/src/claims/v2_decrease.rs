//! Claim `eq36.v2_decrease`: (36), `V̇₂ ≤ −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ +
//! ν_eᵀ(D̄ + K1)ν_e)` along the dynamic closed loop, by the exact chain rule through
//! V₂ (33) with α̇ by forward mode, at random dynamic states ([`crate::dynamic`]).

use serde_json::json;

use crate::context::{Context, Outcome};
use crate::dynamic::{domain, outcome, sample, DynData, DynJudge, DynamicRates, PARAMETER_NAMES};
use crate::report::Status;
use crate::sampled::Judged;

/// (36): `V̇₂ ≤ −Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ + ν_eᵀ (D̄ + K1) ν_e)` within `tol · scale`.
struct Eq36Judge {
    tol: f64,
}

impl DynJudge for Eq36Judge {
    fn judge(&self, r: &DynamicRates) -> Judged {
        let excess = (r.v2_dot - r.bound36) / r.scale36;
        Judged { badness: excess / self.tol, metric: excess }
    }
}

/// Is every true parameter of every robot inside its bounds `|Θⱼ − cⱼ| ≤ µ_Mⱼ`?
/// Returns the first that is not: (robot, parameter, value).
fn true_parameters_outside(data: &DynData<'_>) -> Option<(usize, usize, f64)> {
    data.dynamics.iter().enumerate().find_map(|(i, d)| {
        let theta = d.plant.theta();
        (0..6).find(|&j| !d.bounds[j].contains_true(theta[j])).map(|j| (i, j, theta[j]))
    })
}

/// Claim `eq36.v2_decrease`.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    let judge = Eq36Judge { tol: cx.tol.lyapunov };
    let d = domain(cx, data);
    let Some(run) = sample(data, cx.samples, cx.seed, id, &d, &judge) else {
        return Outcome::stopped();
    };
    let worst = run.worst.as_ref().map(|(m, _)| *m);
    let outside = true_parameters_outside(data);
    let evidence = json!({
        "tolerance": cx.tol.lyapunov,
        "max_relative_excess": worst,
        "true_parameters_inside_bounds": outside.is_none(),
        "bound": "−Σ (k1 x_e² + k2 θ_e² + ε_ω φ tanh φ + ν_eᵀ (D̄ + K1) ν_e)",
    });
    let mut out = outcome(cx, data, &d, id, &run, &judge, evidence);
    out.summary = match out.status {
        Status::Held => format!(
            "{} dynamic states, max (V̇₂ − bound(36)) / (1 + Σ|terms|) = {:.2e}",
            run.cases,
            worst.unwrap_or(0.0)
        ),
        _ => format!("{} of {} cases failed", run.failures + run.nonfinite, run.cases),
    };
    if let Some((i, j, v)) = outside {
        let msg = format!(
            "the true {} = {v} of `{}` lies outside its bounds, so projection property (d) and with it (36) are not guaranteed",
            PARAMETER_NAMES[j], data.f.robots[i].name
        );
        if out.status == Status::Held {
            out.status = Status::Inconclusive;
            out.reason = Some(msg);
        } else {
            out.warnings.push(msg);
        }
    }
    out
}
