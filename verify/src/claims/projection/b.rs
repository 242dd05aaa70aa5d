//! Claim `projection.b`: proj is Lipschitz on `|e| ≤ µ_M + k`, `|π| ≤ P`, with the
//! explicit constant `L = 1 + 2P(µ_M + k)/(k² + 2kµ_M)` in the max norm
//! `‖(Δπ, Δµ̂)‖∞`, tested on random pairs of points.

use serde_json::{json, Value};

use formation_core::projection::ProjectionBounds;

use super::{
    draw_estimate, draw_pi, estimate_range, outer, run_sampled, scale, Param, ProjCase, Property, PI_MAX,
    PI_RANGE,
};
use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::problem::ProjectionOperator;
use crate::sampling::Xoshiro256;

/// The Lipschitz constant of (b), computed here: `1 + 2P(µ_M + k)/(k² + 2kµ_M)`.
fn lipschitz_constant(b: &ProjectionBounds, p: f64) -> f64 {
    1.0 + 2.0 * p * outer(b) / scale(b)
}

/// (b) on cases `[µ̂₁, π₁, µ̂₂, π₂]`.
pub(crate) struct Lipschitz;

impl Property for Lipschitz {
    const METRIC: &'static str = "max_ratio_to_bound";

    fn draw_rest(&self, rng: &mut Xoshiro256, b: &ProjectionBounds, case: &mut ProjCase) {
        let [m, pi, _, _] = case.v;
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

    fn bounds(&self, b: &ProjectionBounds, k: usize) -> ((f64, f64), f64) {
        match k {
            0 | 2 => estimate_range(b),
            _ => PI_RANGE,
        }
    }

    fn judge(&self, op: &dyn ProjectionOperator, b: &ProjectionBounds, v: &[f64; 4]) -> (f64, f64) {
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

    fn parameter_evidence(&self, p: &Param, v: &mut Value) {
        v["lipschitz_bound"] = json!(lipschitz_constant(&p.bounds, PI_MAX));
        v["core_lipschitz_bound"] = json!(p.bounds.lipschitz_bound(PI_MAX));
    }

    fn domain_evidence(&self, domain: &str, evidence: &mut Value) {
        evidence["norm"] = json!("max norm: |Δproj| ≤ L · max(|Δπ|, |Δµ̂|), the strictest p-norm for this L");
        evidence["domain"] = json!(domain);
    }

    fn summary(&self, cases: u64, params: usize, worst: f64) -> String {
        format!("{cases} pairs over {params} parameters, max |Δproj| / (L ‖Δ‖∞) = {worst:.4}")
    }

    fn counterexample(&self, op: &dyn ProjectionOperator, p: &Param, v: &[f64; 4], ce: &mut Value) {
        ce["points"] = json!([
            { "estimate": v[0], "pi": v[1], "proj": op.project(&p.bounds, v[1], v[0]) },
            { "estimate": v[2], "pi": v[3], "proj": op.project(&p.bounds, v[3], v[2]) },
        ]);
        ce["lipschitz_bound"] = json!(lipschitz_constant(&p.bounds, PI_MAX));
    }
}

/// Runs claim `projection.b`.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, &Lipschitz, id)
}
