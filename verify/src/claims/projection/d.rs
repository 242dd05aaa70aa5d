//! Claim `projection.d`: `(µ − µ̂) proj(π, µ̂) ≥ (µ − µ̂) π` for every true µ with
//! `|µ − c| ≤ µ_M`, tested on random cases `[µ̂, π, µ]`.

use serde_json::{json, Value};

use formation_core::projection::ProjectionBounds;

use super::{estimate_range, run_sampled, Param, ProjCase, Property, PI_RANGE, UNUSED};
use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::problem::ProjectionOperator;
use crate::sampling::Xoshiro256;

/// (d) on cases `[µ̂, π, µ]`.
pub(crate) struct TowardsTruth;

impl Property for TowardsTruth {
    const METRIC: &'static str = "max_relative_excess";

    fn draw_rest(&self, rng: &mut Xoshiro256, b: &ProjectionBounds, case: &mut ProjCase) {
        case.v[2] = if rng.one_in(8) {
            b.centre + if rng.one_in(2) { b.radius } else { -b.radius }
        } else {
            rng.uniform(b.centre - b.radius, b.centre + b.radius)
        };
    }

    fn bounds(&self, b: &ProjectionBounds, k: usize) -> ((f64, f64), f64) {
        match k {
            0 => estimate_range(b),
            1 => PI_RANGE,
            2 => ((b.centre - b.radius, b.centre + b.radius), b.centre),
            _ => UNUSED,
        }
    }

    fn judge(&self, op: &dyn ProjectionOperator, b: &ProjectionBounds, v: &[f64; 4]) -> (f64, f64) {
        let tiny = f64::MIN_POSITIVE;
        let (est, pi, mu) = (v[0], v[1], v[2]);
        let pr = op.project(b, pi, est);
        // (d) ⇔ (µ − µ̂)(π − proj) ≤ 0.
        let excess = (mu - est) * (pi - pr);
        let unit = (mu - est).abs() * pi.abs() + tiny;
        (excess / (1e-12 * unit), excess / unit)
    }

    fn domain_evidence(&self, domain: &str, evidence: &mut Value) {
        evidence["domain"] = json!(format!("{domain}, |µ − c| ≤ µ_M"));
    }

    fn summary(&self, cases: u64, params: usize, worst: f64) -> String {
        format!("{cases} cases over {params} parameters, max (µ − µ̂)(π − proj) / (|µ − µ̂||π|) = {worst:.2e}")
    }

    fn counterexample(&self, op: &dyn ProjectionOperator, p: &Param, v: &[f64; 4], ce: &mut Value) {
        ce["estimate"] = json!(v[0]);
        ce["pi"] = json!(v[1]);
        ce["true_value"] = json!(v[2]);
        ce["proj"] = json!(op.project(&p.bounds, v[1], v[0]));
    }
}

/// Runs claim `projection.d`.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, &TowardsTruth, id)
}
