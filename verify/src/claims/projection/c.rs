//! Claim `projection.c`: `|proj(π, µ̂)| ≤ |π|` on `|e| ≤ µ_M + k`, tested on random
//! cases `[µ̂, π]`.

use serde_json::{json, Value};

use formation_core::projection::ProjectionBounds;

use super::{estimate_range, run_sampled, Param, ProjCase, Property, PI_RANGE, UNUSED};
use crate::context::{Context, Outcome};
use crate::dynamic::DynData;
use crate::problem::ProjectionOperator;
use crate::sampling::Xoshiro256;

/// (c) on cases `[µ̂, π]`.
pub(crate) struct NoLarger;

impl Property for NoLarger {
    const METRIC: &'static str = "max_ratio";

    fn draw_rest(&self, _rng: &mut Xoshiro256, _b: &ProjectionBounds, _case: &mut ProjCase) {}

    fn bounds(&self, b: &ProjectionBounds, k: usize) -> ((f64, f64), f64) {
        match k {
            0 => estimate_range(b),
            1 => PI_RANGE,
            _ => UNUSED,
        }
    }

    fn judge(&self, op: &dyn ProjectionOperator, b: &ProjectionBounds, v: &[f64; 4]) -> (f64, f64) {
        let tiny = f64::MIN_POSITIVE;
        let pr = op.project(b, v[1], v[0]);
        (pr.abs() / (v[1].abs() * (1.0 + 1e-12) + tiny), pr.abs() / (v[1].abs() + tiny))
    }

    fn summary(&self, cases: u64, params: usize, worst: f64) -> String {
        format!("{cases} cases over {params} parameters, max |proj| / |π| = {worst:.6}")
    }

    fn counterexample(&self, op: &dyn ProjectionOperator, p: &Param, v: &[f64; 4], ce: &mut Value) {
        ce["estimate"] = json!(v[0]);
        ce["pi"] = json!(v[1]);
        ce["proj"] = json!(op.project(&p.bounds, v[1], v[0]));
    }
}

/// Runs claim `projection.c`.
pub(crate) fn run(cx: &Context<'_>, data: &DynData<'_>, id: &str) -> Outcome {
    run_sampled(cx, data, &NoLarger, id)
}
