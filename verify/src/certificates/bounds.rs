//! Certificate B (docs/theory.md section 8, "bounds along the run"), as two claims with their
//! own premises (issue 12):
//!
//! - `cert.bounds`: V (14) — V₂ (33) for a dynamic controller — never increases, so
//!   every state stays in `{V ≤ c}` with `c` the largest V(t₀) over every declared start
//!   (the file's and its start boxes): per robot `|x_e|, |y_e| ≤ sqrt(2c)`,
//!   `|θ_e| ≤ min(π, sqrt(2c))`, `|sᵢ − s₀| ≤ sqrt(2c/γᵢ)`; dynamic: `ν_eᵀM̄ν_e ≤ 2c₂`,
//!   Θ̂ in the projection box widened by k. These need only V̇ ≤ 0, which holds while
//!   the paths are regular: for as long as every sᵢ surely stays in s_range (T*, or
//!   less when (21) is not certified and sᵢ may run backwards).
//! - `cert.input_bounds`: with the path bounds over s_range, valid while every sᵢ stays
//!   in s_range (t ≤ T*, which needs (21)): |vᵢ| from (12) and |ωᵢ| from (18), the
//!   latter the maximum of a linear function over the ellipsoid ∩ `|θ_e| ≤ π`: an SOCP,
//!   solved by Clarabel and re-checked by weak duality in interval arithmetic.

use serde_json::{json, Value};

use formation_core::interval::Interval;

use super::socp::{Affine, Cone, Socp, SolveError};
use super::Common;
use crate::claims::{Context, Outcome};
use crate::gain::finite;
use crate::report::Status;

/// The maximum of `k θ + a y` over `θ² + y² ≤ r²`, `0 ≤ θ ≤ π`, `y ≥ 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LinearMax {
    /// A rigorous upper bound (weak duality with the solver's multiplier, enclosed).
    pub upper: f64,
    /// The value at the solver's point made feasible: a lower bound on the maximum.
    pub lower: f64,
    /// The closed form without the box, `r ‖(k, a)‖₂` (also rigorous, never smaller).
    pub closed_form: f64,
}

/// Solves the SOCP of [`LinearMax`] with Clarabel and re-checks it: for any µ ≥ 0,
/// `max ≤ r ‖(k − µ, a)‖ + µπ` (Lagrange on `θ ≤ π`), evaluated in interval arithmetic.
pub(crate) fn linear_max_over_ball_box(k: f64, a: f64, r: f64) -> Result<LinearMax, SolveError> {
    let ri = Interval::point(r);
    let norm = |x: Interval, y: Interval| (x.sqr() + y.sqr()).sqrt();
    let closed_form = (ri * norm(Interval::point(k), Interval::point(a))).hi();
    let pi = Interval::PI.hi();
    let mut s = Socp::new(2);
    s.minimise_linear(0, -k);
    s.minimise_linear(1, -a);
    s.constrain(Cone::Soc, vec![Affine::constant(r), Affine::var(0, 1.0), Affine::var(1, 1.0)]);
    let cap = s.constrain(
        Cone::Nonneg,
        vec![{
            let mut e = Affine::var(0, -1.0);
            e.constant = pi;
            e
        }],
    );
    s.constrain(Cone::Nonneg, vec![Affine::var(0, 1.0), Affine::var(1, 1.0)]);
    let sol = s.solve()?;
    if !sol.solved() {
        return Err(SolveError::Setup { message: format!("status {:?}", sol.status) });
    }
    let mu = sol.block_duals(cap)[0].max(0.0);
    let mui = Interval::point(mu);
    let dual = (ri * norm(Interval::point(k) - mui, Interval::point(a)) + mui * Interval::PI).hi();
    // The primal point pulled into the feasible set.
    let (mut th, mut y) = (sol.x[0].clamp(0.0, pi), sol.x[1].max(0.0));
    let n = (th * th + y * y).sqrt();
    if n > r {
        th *= r / n * (1.0 - 1e-12);
        y *= r / n * (1.0 - 1e-12);
    }
    let lower = (Interval::point(k) * th + Interval::point(a) * y).lo();
    Ok(LinearMax { upper: dual.min(closed_form), lower, closed_form })
}

/// The error bounds of one robot from the level c: `(|x_e|, |y_e|, |θ_e|, |sᵢ − s₀|)`.
fn error_bounds(c: f64, r: f64, gamma: f64) -> (f64, f64, f64, f64) {
    let sigma = ((Interval::point(c) * 2.0) / gamma).sqrt().hi();
    (r, r, r.min(Interval::PI.hi()), sigma)
}

/// Dynamic: `|ν_ek| ≤ sqrt(2c₂ / M̄_kk)` with the smallest true M̄_kk of the parameter
/// box (Θ₂ = M̄11, Θ₃ = M̄22), since V₂ (33) holds the true M̄.
fn nu_e_bounds(d: &formation_core::dynamic_loop::RobotDynamics, c2: f64) -> [f64; 2] {
    let nb = |m: f64| {
        if m > 0.0 {
            ((Interval::point(c2) * 2.0) / Interval::point(m).lo()).sqrt().hi()
        } else {
            f64::INFINITY
        }
    };
    [nb(d.bounds[1].centre - d.bounds[1].radius), nb(d.bounds[2].centre - d.bounds[2].radius)]
}

/// The evidence both claims share: the level and where it comes from.
fn level_evidence(cx: &Context<'_>, common: &Common) -> serde_json::Map<String, Value> {
    let p = cx.problem;
    let c = common.c();
    let mut m = serde_json::Map::new();
    m.insert("section".into(), json!("8 (B)"));
    m.insert("lyapunov_function".into(), json!(if p.dynamics.is_some() { "V2" } else { "V" }));
    m.insert("c".into(), json!(finite(c)));
    m.insert("c_start".into(), json!(finite(common.c_start)));
    m.insert("c_box".into(), json!(common.c_box));
    m.insert("c2".into(), json!(common.c2.and_then(finite)));
    m.insert("start_boxes".into(), json!(p.start_boxes.iter().filter(|b| b.is_some()).count()));
    m.insert("radius".into(), json!(finite(common.radius())));
    m
}

/// Why the level c is not certified, if it is not.
fn level_failure(common: &Common) -> Option<String> {
    if let Some(m) = &common.missing_level {
        return Some(m.clone());
    }
    let c = common.c();
    (!c.is_finite()).then(|| format!("the level c = V(t₀) is not finite ({c})"))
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
        "{level} = {c:.4}: |x_e|, |y_e| ≤ {r:.4}, |θ_e| ≤ {:.4} for t ≤ {:.1}",
        r.min(Interval::PI.hi()),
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

/// Runs `cert.input_bounds`: the bounds on vᵢ, ωᵢ from (12), (18) with the path bounds
/// over s_range and W̄ = sup ω₀, valid for t ≤ T* (while every sᵢ stays in s_range).
pub(crate) fn run_inputs(cx: &Context<'_>, common: &Common) -> Outcome {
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
        "|v| ≤ {:.4}, |ω| ≤ {:.4} for t ≤ T* = {:.1}",
        worst("v_bound"),
        worst("omega_bound"),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_box_cuts_the_ball() {
        // max θ over θ² + y² ≤ 16, 0 ≤ θ ≤ π: π, not 4; with a = 0.
        let m = linear_max_over_ball_box(1.0, 0.0, 4.0).unwrap();
        assert!(m.upper >= std::f64::consts::PI && m.upper < std::f64::consts::PI + 1e-6, "{m:?}");
        assert!((m.closed_form - 4.0).abs() < 1e-12);
        // Inside the box the ball decides: max 3θ + 4y over r = 1 is 5.
        let m = linear_max_over_ball_box(3.0, 4.0, 1.0).unwrap();
        assert!(m.upper >= 5.0 && m.upper - 5.0 < 1e-6 && m.lower <= 5.0, "{m:?}");
        // Both: r = 5, (k, a) = (1, 1): θ = π, y = sqrt(25 − π²).
        let m = linear_max_over_ball_box(1.0, 1.0, 5.0).unwrap();
        let want = std::f64::consts::PI + (25.0 - std::f64::consts::PI.powi(2)).sqrt();
        assert!(m.upper >= want && m.upper - want < 1e-6 && m.lower <= want, "{m:?} {want}");
    }
}
