//! Claim `cert.bounds` (docs/theory.md section 8 B): V (14) — V₂ (33) for a dynamic
//! controller — never increases, so every state stays in `{V ≤ c}` with `c` the
//! largest V(t₀) over every declared start (the file's and its start boxes): per robot
//! `|x_e|, |y_e| ≤ sqrt(2c)`, `|θ_e| ≤ min(π, sqrt(2c))`, `|sᵢ − s₀| ≤ sqrt(2c/γᵢ)`;
//! dynamic: `ν_eᵀM̄ν_e ≤ 2c₂`, Θ̂ in the projection box widened by k. These need only
//! V̇ ≤ 0, which holds while the paths are regular: for as long as every sᵢ surely
//! stays in s_range (T*, or less when (21) is not certified and sᵢ may run backwards).

use serde_json::{json, Value};

use formation_core::interval::Interval;

use crate::cert_inputs::Common;
use crate::certificates::bounds::{level_evidence, level_failure, nu_e_bounds};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;
use crate::rounding;

/// The error bounds of one robot from the level c: `(|x_e|, |y_e|, |θ_e|, |sᵢ − s₀|)`.
fn error_bounds(c: f64, r: f64, gamma: f64) -> (f64, f64, f64, f64) {
    let sigma = ((Interval::point(c) * 2.0) / gamma).sqrt().hi();
    (r, r, r.min(Interval::PI.hi()), sigma)
}

/// Runs `cert.bounds`: the error bounds from `{V ≤ c}` (they need only V̇ ≤ 0, so no
/// horizon and no path bounds).
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let c = common.c();
    let r = common.radius();
    let mut robots = Vec::new();
    let mut gamma_warnings = Vec::new();
    for (i, robot) in f.robots.iter().enumerate() {
        let (xe, ye, th, sigma) = error_bounds(c, r, robot.gains.gamma);
        let mut entry = json!({ "robot": robot.name, "xe": xe, "ye": ye, "thetae": th, "s_minus_s0": sigma });
        if let (Some(d), Some(c2)) = (p.dynamics.as_ref().map(|d| &d[i]), common.c2) {
            let nu = nu_e_bounds(d, c2);
            let theta_hat: Vec<Value> = d
                .bounds
                .iter()
                .map(|b| {
                    let w = Interval::point(b.radius) + b.layer;
                    json!([(Interval::point(b.centre) - w).lo(), (Interval::point(b.centre) + w).hi()])
                })
                .collect();
            // Projection (a) bounds Θ̂ only for a diagonal Γ (section 5).
            let diagonal = (0..6).all(|a| (0..6).all(|b| a == b || d.gain[(a, b)] == 0.0));
            if !diagonal {
                gamma_warnings.push(format!(
                    "the adaptation gain Γ of {} is not diagonal: projection (a) may fail, so Θ̂ has no certified box (theta_hat is null)",
                    robot.name
                ));
            }
            let obj = entry.as_object_mut().expect("object");
            obj.insert("nu_ev".into(), json!(finite(nu[0])));
            obj.insert("nu_eomega".into(), json!(finite(nu[1])));
            obj.insert("theta_hat".into(), if diagonal { Value::Array(theta_hat) } else { Value::Null });
        }
        robots.push(entry);
    }
    let t_end = cx.t_range.1;
    let horizon = common.t_stay;
    let mut evidence = level_evidence(cx, common);
    evidence.insert("horizon".into(), json!(finite(horizon)));
    evidence.insert("t_end".into(), json!(t_end));
    evidence.insert("horizon_covers_t_end".into(), json!(horizon >= t_end * (1.0 - 1e-12)));
    evidence.insert("s_range".into(), json!([cx.s_range.0, cx.s_range.1]));
    evidence.insert("robots".into(), Value::Array(robots));
    let mut out = Outcome::new(Status::Proved, Value::Object(evidence));
    if let Some(m) = level_failure(common) {
        out.status = Status::Inconclusive;
        out.summary = "level c not certified".into();
        out.reason = Some(m);
        return out;
    }
    if horizon.is_nan() || horizon <= 0.0 {
        out.status = Status::Inconclusive;
        out.summary = "no positive horizon".into();
        out.reason = Some(format!(
            "some sᵢ starts at the end of s_range = ({}, {}) and may leave it at once (without (21) with a certified margin, sᵢ may run backwards), where the paths are not known to be regular",
            cx.s_range.0, cx.s_range.1
        ));
        return out;
    }
    let level = if p.dynamics.is_some() { "V₂(t₀) ≤ c₂" } else { "V(t₀) ≤ c" };
    out.summary = format!(
        "{level} = {c:.4}: |x_e|, |y_e| ≤ {}, |θ_e| ≤ {} for t ≤ {:.1}",
        rounding::up(r, 4),
        rounding::up(r.min(Interval::PI.hi()), 4),
        horizon
    );
    if horizon < t_end * (1.0 - 1e-12) {
        out.warnings.push(format!(
            "the horizon {horizon:.3} (while every sᵢ surely stays in s_range, where the paths are regular) is shorter than t_end = {t_end}"
        ));
    }
    if p.dynamics.is_some() {
        out.warnings.push(
            "dynamic controller: Θ̃ᵀΓ⁻¹Θ̃ uses a float Γ⁻¹ with a relative margin of 1e-9 (ν_e(t₀) is enclosed over the start boxes)".into(),
        );
    }
    out.warnings.extend(gamma_warnings);
    out
}
