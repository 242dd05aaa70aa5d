//! Certificate B (docs/theory.md section 8, "bounds along the run"): V (14) — V₂ (33) for a
//! dynamic controller — never increases, so every state stays in `{V ≤ c}` with
//! `c = V(t₀)` (maximised over the start boxes): per robot `|x_e|, |y_e| ≤ sqrt(2c)`,
//! `|θ_e| ≤ min(π, sqrt(2c))`, `|sᵢ − s₀| ≤ sqrt(2c/γᵢ)`; dynamic: `ν_eᵀM̄ν_e ≤ 2c₂`,
//! Θ̂ in the projection box widened by k. The input bound on |ωᵢ| is the maximum of a
//! linear function over the ellipsoid ∩ `|θ_e| ≤ π`: an SOCP, solved by Clarabel and
//! re-checked by weak duality in interval arithmetic. Valid for t ≤ T*.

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

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let c = common.c();
    let r = common.radius();
    let rint = Interval::point(r);
    let t_end = cx.t_range.1;
    let mut robots = Vec::new();
    let mut failure: Option<String> = None;
    let mut gamma_warnings = Vec::new();
    let w_hi = common.w_hi;
    for (i, robot) in f.robots.iter().enumerate() {
        let g = robot.gains;
        let pi = Interval::PI.hi();
        let sigma = ((Interval::point(c) * 2.0) / g.gamma).sqrt().hi();
        let mut entry = json!({
            "robot": robot.name,
            "xe": r,
            "ye": r,
            "thetae": r.min(pi),
            "s_minus_s0": sigma,
        });
        if let Some(pr) = common.paths[i] {
            // |v| ≤ k1 |x_e| + V̄ W̄ (12); |ω| ≤ max(k2|θ_e| + V̄W̄|y_e|) + Ω̄W̄ (18), |sinc| ≤ 1.
            let ff_v = (Interval::point(pr.v_max()) * w_hi).hi();
            let ff_w = (Interval::point(pr.w_abs_max()) * w_hi).hi();
            let v_bound = (rint * g.k1 + ff_v).hi();
            let cross = (Interval::point(pr.v_max()) * w_hi).hi();
            match linear_max_over_ball_box(g.k2, cross, r) {
                Ok(m) if m.lower <= m.upper && m.upper - m.lower <= 1e-6 * (1.0 + m.upper.abs()) => {
                    let w_bound = (Interval::point(m.upper) + ff_w).hi();
                    let obj = entry.as_object_mut().expect("object");
                    obj.insert("v_bound".into(), json!(finite(v_bound)));
                    obj.insert("omega_bound".into(), json!(finite(w_bound)));
                    obj.insert(
                        "omega_bound_closed_form".into(),
                        json!(finite((Interval::point(m.closed_form) + ff_w).hi())),
                    );
                    obj.insert("omega_socp_gap".into(), json!(m.upper - m.lower));
                    obj.insert("feed_forward_v".into(), json!(finite(ff_v)));
                    obj.insert("feed_forward_omega".into(), json!(finite(ff_w)));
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
        if let (Some(d), Some(c2)) = (p.dynamics.as_ref().map(|d| &d[i]), common.c2) {
            // ν_eᵀM̄ν_e ≤ 2c₂ with the smallest M̄ᵢᵢ of the parameter box (Θ₂ = M̄11, Θ₃ = M̄22).
            let m11 = d.bounds[1].centre - d.bounds[1].radius;
            let m22 = d.bounds[2].centre - d.bounds[2].radius;
            let nb = |m: f64| {
                if m > 0.0 {
                    ((Interval::point(c2) * 2.0) / Interval::point(m).lo()).sqrt().hi()
                } else {
                    f64::INFINITY
                }
            };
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
            obj.insert("nu_ev".into(), json!(finite(nb(m11))));
            obj.insert("nu_eomega".into(), json!(finite(nb(m22))));
            obj.insert("theta_hat".into(), if diagonal { Value::Array(theta_hat) } else { Value::Null });
        }
        robots.push(entry);
    }
    // The default s_range is computed in floating point from the same W̄: allow its rounding.
    let covers = common.t_star >= t_end * (1.0 - 1e-12);
    let evidence = json!({
        "section": "8 (B)",
        "lyapunov_function": if p.dynamics.is_some() { "V2" } else { "V" },
        "c": finite(c),
        "c_start": finite(common.c_start),
        "c_box": common.c_box,
        "c2": common.c2.and_then(finite),
        "start_boxes": p.start_boxes.iter().filter(|b| b.is_some()).count(),
        "radius": finite(r),
        "horizon_t_star": finite(common.t_star),
        "t_end": t_end,
        "horizon_covers_t_end": covers,
        "s_range": [cx.s_range.0, cx.s_range.1],
        "w_lo": finite(common.w_lo),
        "w_hi": finite(common.w_hi),
        "periodic": "not checked: the bounds hold for t ≤ T*",
        "robots": robots,
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    if let Some(m) = &common.missing {
        out.status = Status::Inconclusive;
        out.summary = "inputs not certified".into();
        out.reason = Some(m.clone());
        return out;
    }
    if let Some(m) = failure {
        out.status = Status::Inconclusive;
        out.summary = "solver answer not re-checked".into();
        out.reason = Some(m);
        return out;
    }
    if !(c.is_finite() && common.t_star > 0.0) {
        out.status = Status::Inconclusive;
        out.summary = format!("c = {c}, T* = {}", common.t_star);
        out.reason = Some("the level c or the horizon T* is not finite and positive".into());
        return out;
    }
    let level = if p.dynamics.is_some() { "V₂(t₀) ≤ c₂" } else { "V(t₀) ≤ c" };
    out.summary = format!(
        "{level} = {c:.4}: |x_e|, |y_e| ≤ {r:.4}, |θ_e| ≤ {:.4} for t ≤ T* = {:.1}",
        r.min(Interval::PI.hi()),
        common.t_star
    );
    if !covers {
        out.warnings.push(format!(
            "the horizon T* = {:.3} is shorter than t_end = {t_end}: s_range ends before the run does",
            common.t_star
        ));
    }
    if p.dynamics.is_some() {
        out.warnings
            .push("dynamic controller: ν_e(t₀) is a float evaluation with a relative margin of 1e-9".into());
    }
    out.warnings.extend(gamma_warnings);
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
