//! Claim `cert.input_bounds` (docs/theory.md section 8 B): with the path bounds over
//! s_range, valid while every sᵢ stays in s_range (t ≤ T*, which needs (21)): |vᵢ|
//! from (12) and |ωᵢ| from (18), the latter the maximum of a linear function over the
//! ellipsoid ∩ `|θ_e| ≤ π`: an SOCP, solved by Clarabel and re-checked by weak duality
//! in interval arithmetic ([`crate::certificates::bounds::linear_max_over_ball_box`]).

use serde_json::{json, Value};

use formation_core::interval::Interval;

use crate::cert_inputs::Common;
use crate::certificates::bounds::{level_evidence, level_failure, linear_max_over_ball_box, nu_e_bounds};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;
use crate::rounding;

/// Runs `cert.input_bounds`: the bounds on vᵢ, ωᵢ from (12), (18) with the path bounds
/// over s_range and W̄ = sup ω₀, valid for t ≤ T* (while every sᵢ stays in s_range).
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let r = common.radius();
    let rint = Interval::point(r);
    let t_end = cx.t_range.1;
    let mut robots = Vec::new();
    let mut failure: Option<String> = None;
    let w_hi = common.w_hi;
    for (i, robot) in f.robots.iter().enumerate() {
        let g = robot.gains;
        let Some(pr) = common.paths[i] else {
            robots.push(json!({ "robot": robot.name, "v_bound": null, "omega_bound": null }));
            continue;
        };
        // Dynamic: v = α_v + ν_ev, ω = α_ω + ν_eω with α the kinematic law (30).
        let nu = match (p.dynamics.as_ref().map(|d| &d[i]), common.c2) {
            (Some(d), Some(c2)) => nu_e_bounds(d, c2),
            _ => [0.0, 0.0],
        };
        // |v| ≤ k1 |x_e| + V̄ W̄ (12); |ω| ≤ max(k2|θ_e| + V̄W̄|y_e|) + Ω̄W̄ (18), |sinc| ≤ 1.
        let ff_v = (Interval::point(pr.v_max()) * w_hi).hi();
        let ff_w = (Interval::point(pr.w_abs_max()) * w_hi).hi();
        let v_bound = (rint * g.k1 + ff_v + nu[0]).hi();
        let cross = (Interval::point(pr.v_max()) * w_hi).hi();
        match linear_max_over_ball_box(g.k2, cross, r) {
            Ok(m) if m.lower <= m.upper && m.upper - m.lower <= 1e-6 * (1.0 + m.upper.abs()) => {
                let w_bound = (Interval::point(m.upper) + ff_w + nu[1]).hi();
                robots.push(json!({
                    "robot": robot.name,
                    "v_bound": finite(v_bound),
                    "omega_bound": finite(w_bound),
                    "omega_bound_closed_form": finite((Interval::point(m.closed_form) + ff_w + nu[1]).hi()),
                    "omega_socp_gap": m.upper - m.lower,
                    "feed_forward_v": finite(ff_v),
                    "feed_forward_omega": finite(ff_w),
                }));
            }
            Ok(m) => {
                failure.get_or_insert(format!(
                    "re-check of the |ω| SOCP of robot {} failed: dual bound {} vs primal value {}",
                    robot.name, m.upper, m.lower
                ));
            }
            Err(e) => {
                failure.get_or_insert(format!("|ω| SOCP of robot {}: {e}", robot.name));
            }
        }
    }
    // The default s_range is computed in floating point from the same W̄: allow its rounding.
    let covers = common.t_star >= t_end * (1.0 - 1e-12);
    let mut evidence = level_evidence(cx, common);
    for (k, v) in [
        ("horizon_t_star", json!(finite(common.t_star))),
        ("t_end", json!(t_end)),
        ("horizon_covers_t_end", json!(covers)),
        ("s_range", json!([cx.s_range.0, cx.s_range.1])),
        ("w_lo", json!(finite(common.w_lo))),
        ("w_hi", json!(finite(common.w_hi))),
        ("periodic", json!("not checked: the bounds hold for t ≤ T*")),
        ("robots", Value::Array(robots)),
    ] {
        evidence.insert(k.into(), v);
    }
    let mut out = Outcome::new(Status::Proved, Value::Object(evidence));
    if let Some(m) = level_failure(common).or_else(|| common.missing.clone()) {
        out.status = Status::Inconclusive;
        out.summary = "inputs not certified".into();
        out.reason = Some(m);
        return out;
    }
    if let Some(m) = failure {
        out.status = Status::Inconclusive;
        out.summary = "solver answer not re-checked".into();
        out.reason = Some(m);
        return out;
    }
    if !(common.t_star.is_finite() && common.t_star > 0.0) {
        out.status = Status::Inconclusive;
        out.summary = format!("T* = {}", common.t_star);
        out.reason = Some("the horizon T* is not finite and positive".into());
        return out;
    }
    let worst = |key: &str| {
        out.evidence["robots"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|r| r[key].as_f64())
            .fold(0.0_f64, f64::max)
    };
    out.summary = format!(
        "|v| ≤ {}, |ω| ≤ {} for t ≤ T* = {:.1}",
        rounding::up(worst("v_bound"), 4),
        rounding::up(worst("omega_bound"), 4),
        common.t_star
    );
    if !covers {
        out.warnings.push(format!(
            "the horizon T* = {:.3} is shorter than t_end = {t_end}: s_range ends before the run does",
            common.t_star
        ));
    }
    out
}
