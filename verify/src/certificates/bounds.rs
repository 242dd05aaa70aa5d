//! What the two claims of certificate B (docs/theory.md section 8, "bounds along the
//! run", each with its own premises, issue 12) share: the level and its evidence, the
//! bound on ν_e, and the SOCP of the |ω| bound. The claims:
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
use crate::context::finite;
use crate::context::Context;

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
        return Err(SolveError::Stalled { status: format!("{:?}", sol.status), also: String::new() });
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

/// Dynamic: `|ν_ek| ≤ sqrt(2c₂ / M̄_kk)` with the smallest true M̄_kk of the parameter
/// box (Θ₂ = M̄11, Θ₃ = M̄22), since V₂ (33) holds the true M̄.
pub(crate) fn nu_e_bounds(d: &formation_core::dynamic_loop::RobotDynamics, c2: f64) -> [f64; 2] {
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
pub(crate) fn level_evidence(cx: &Context<'_>, common: &Common) -> serde_json::Map<String, Value> {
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
pub(crate) fn level_failure(common: &Common) -> Option<String> {
    if let Some(m) = &common.missing_level {
        return Some(m.clone());
    }
    let c = common.c();
    (!c.is_finite()).then(|| format!("the level c = V(t₀) is not finite ({c})"))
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
