//! Claim `eq37.printed`: (37) as printed, `V̇₂ ≤ δV₂ + ρ`: true but vacuous, since
//! V̇₂ ≤ 0 by (36) and δV₂ + ρ ≥ 0 (docs/theory.md erratum 5).

use serde_json::json;

use super::{delta, rho};
use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::report::Status;

/// Is V₂ ≥ 0 everywhere: M̄ ⪰ 0 and Γ⁻¹ ⪰ 0 (symmetric parts)?
fn v2_nonnegative(data: &DynData<'_>) -> bool {
    data.dynamics.iter().zip(&data.gain_inv_sym).all(|(d, gs)| {
        let m = (d.plant.m_bar + d.plant.m_bar.transpose()) * 0.5;
        let m_ok = m[(0, 0)] >= 0.0 && m[(1, 1)] >= 0.0 && m.determinant() >= 0.0;
        m_ok && gs.cholesky().is_some()
    })
}

/// Claim `eq37.printed`.
pub(crate) fn run(_cx: &Context<'_>, data: &DynData<'_>) -> Outcome {
    let (d, mu) = delta(data);
    let (r, per) = rho(data);
    let nonneg = v2_nonnegative(data);
    let evidence = json!({
        "delta": d, "mu": mu, "rho": r, "rho_per_robot": per,
        "v2_nonnegative": nonneg,
        "argument": "V̇₂ ≤ 0 by (36) (claim eq36.v2_decrease) and δV₂ + ρ ≥ 0 since V₂ ≥ 0, δ > 0, ρ ≥ 0",
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    if nonneg && d > 0.0 && r >= 0.0 {
        out.summary = format!("true but vacuous: V̇₂ ≤ 0 ≤ δV₂ + ρ (δ = {d:.4}, ρ = {r:.4e})");
        out.warnings.push(
            "as printed, (37) V̇₂ ≤ δV₂ + ρ is true but vacuous: V̇₂ ≤ 0 ≤ δV₂ + ρ, so it gives no decay rate and (38) does not follow from it; the intended sign is eq37.intended (docs/theory.md erratum 5)"
                .into(),
        );
    } else {
        out.status = Status::Inconclusive;
        out.summary = "V₂ is not shown non-negative".into();
        out.reason = Some("M̄ or Γ⁻¹ is not positive semidefinite, so δV₂ + ρ ≥ 0 is not shown".into());
    }
    out
}
