//! Claim `eq19.lyapunov`: the identity (19), `V̇ = −Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ)`,
//! and `V̇ ≤ 0`, by the exact chain rule through V (14) at random states of the
//! kinematic loop ([`crate::sampled`]); for a dynamic controller the identity with the
//! coupling terms `Σ(x_e ν_ev + θ_e ν_eω)` at random dynamic states ([`crate::dynamic`]).

use serde_json::json;

use formation_core::Formation;

use crate::cases::{Scratch, POSITION_BOX};
use crate::context::{Context, Outcome};
use crate::dynamic::{
    domain, outcome as dynamic_outcome, sample as dynamic_sample, DynData, DynJudge, DynamicRates,
};
use crate::lyapunov::lyapunov_rate;
use crate::report::Status;
use crate::sampled::{outcome, sample, Judge, Judged};

/// (19): V̇ along the field equals `−Σ(k1 x_e² + k2 θ_e² + ε_ω φ tanh φ)` within
/// `tol · (1 + Σ|terms|)`, and is ≤ 0 within the same tolerance.
pub(crate) struct LyapunovJudge {
    pub tol: f64,
}

impl Judge for LyapunovJudge {
    fn judge(&self, f: &Formation, scratch: &Scratch) -> Judged {
        let r = lyapunov_rate(f, scratch);
        let allowed = self.tol * r.scale;
        let err = (r.v_dot - r.rhs19).abs().max(r.v_dot);
        Judged { badness: err / allowed, metric: r.residual() }
    }
}

/// Dynamic (19): `V̇ = rhs(19) + Σ (x_e ν_ev + θ_e ν_eω)` within `tol · (1 + Σ|terms|)`.
struct Eq19Judge {
    tol: f64,
}

impl DynJudge for Eq19Judge {
    fn judge(&self, r: &DynamicRates) -> Judged {
        let res = (r.v_dot - r.rhs19_coupled).abs() / r.scale19;
        Judged { badness: res / self.tol, metric: res }
    }
}

/// Runs claim `eq19.lyapunov`.
pub(crate) fn run(cx: &Context<'_>, id: &str) -> Outcome {
    let judge = LyapunovJudge { tol: cx.tol.lyapunov };
    let Some(run) = sample(cx, id, &judge) else {
        return Outcome::stopped();
    };
    let worst = run.worst.as_ref().map(|(m, _)| *m);
    let evidence = json!({
        "tolerance": cx.tol.lyapunov,
        "max_relative_residual": worst,
        "position_box": POSITION_BOX,
    });
    let mut out = outcome(cx, id, &run, &judge, evidence);
    out.summary = match out.status {
        Status::Held => {
            format!("{} cases, max |V̇ − rhs(19)| / (1 + Σ|terms|) = {:.2e}", run.cases, worst.unwrap_or(0.0))
        }
        _ => format!("{} of {} cases failed", run.failures + run.nonfinite, run.cases),
    };
    out
}

/// Claim `eq19.lyapunov` on a dynamic problem.
pub(crate) fn run_dynamic(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    let judge = Eq19Judge { tol: cx.tol.lyapunov };
    let d = domain(cx, data);
    let Some(run) = dynamic_sample(data, cx.samples, cx.seed, id, &d, &judge) else {
        return Outcome::stopped();
    };
    let worst = run.worst.as_ref().map(|(m, _)| *m);
    let evidence = json!({
        "tolerance": cx.tol.lyapunov,
        "max_relative_residual": worst,
        "controller": "dynamic",
        "identity": "V̇ = rhs(19) + Σ (x_e ν_ev + θ_e ν_eω), ν_e = ν − α",
    });
    let mut out = dynamic_outcome(cx, data, &d, id, &run, &judge, evidence);
    out.summary = match out.status {
        Status::Held => format!(
            "{} dynamic states, max |V̇ − rhs(19) − coupling| / (1 + Σ|terms|) = {:.2e}",
            run.cases,
            worst.unwrap_or(0.0)
        ),
        _ => format!("{} of {} cases failed", run.failures + run.nonfinite, run.cases),
    };
    out
}
