//! Claim `eq21.gain_condition`: the forward-motion condition (21),
//! `ε_ω < inf ω₀ (1 − κ1)(1 − κ3)` over `[0, t_end]`, with inf ω₀ bounded by interval
//! arithmetic ([`crate::gain`]), and the margin `ε₂ = inf ω₀ (1 − κ1)(1 − κ3) − ε_ω` of (22).

use serde_json::json;

use formation_core::interval::Interval;
use formation_core::Formation;

use crate::context::{finite, Context, Outcome};
use crate::gain::factor;
use crate::report::Status;
use crate::rounding;

/// Parameters outside the ranges of section 3: `(name, value, allowed)`.
fn range_violations(f: &Formation) -> Vec<(&'static str, f64, &'static str)> {
    let s = &f.sync;
    let mut v = Vec::new();
    if !(s.eps_omega > 0.0 && s.eps_omega.is_finite()) {
        v.push(("eps_omega", s.eps_omega, "ε_ω > 0"));
    }
    if !(0.0..1.0).contains(&s.kappa1) {
        v.push(("kappa1", s.kappa1, "0 ≤ κ1 < 1"));
    }
    if !(s.kappa2 >= 0.0 && s.kappa2.is_finite()) {
        v.push(("kappa2", s.kappa2, "κ2 ≥ 0"));
    }
    if !(0.0..1.0).contains(&s.kappa3) {
        v.push(("kappa3", s.kappa3, "0 ≤ κ3 < 1"));
    }
    v
}

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>) -> Outcome {
    let f = &cx.problem.formation;
    let s = &f.sync;
    let b = &cx.omega0;
    let m = &cx.margin;
    let limit_lower = if b.certified { (Interval::point(b.inf.lower) * factor(f)).lo() } else { f64::NAN };
    let evidence = json!({
        "eps_omega": s.eps_omega,
        "kappa1": s.kappa1,
        "kappa2": s.kappa2,
        "kappa3": s.kappa3,
        "t_range": [cx.t_range.0, cx.t_range.1],
        "certified": b.certified,
        "inf_omega0_lower": finite(b.inf.lower),
        "inf_omega0_upper": finite(b.inf.upper),
        "t_at_inf": b.inf.arg,
        "sup_omega0_upper": finite(b.sup.upper),
        "limit_lower": finite(limit_lower),
        "eps2": finite(m.eps2),
        "boxes": b.inf.boxes + b.sup.boxes,
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    let bad = range_violations(f);
    if let Some(&(name, value, allowed)) = bad.first() {
        out.status = Status::Refuted;
        out.summary = format!("{name} = {value} outside {allowed}");
        out.reason = Some(format!("{name} = {value}, but section 3 requires {allowed}"));
        out.counterexample = Some(json!({ "parameter": name, "value": value, "required": allowed }));
        return out;
    }
    if b.certified && m.eps2 > 0.0 {
        out.summary = format!(
            "ε₂ ≥ {} (ε_ω = {} < {})",
            rounding::down(m.eps2, 6),
            s.eps_omega,
            rounding::up(limit_lower, 6)
        );
        return out;
    }
    // At the minimiser of ω₀: refuted when even the upper end of the limit is ≤ ε_ω.
    let t = b.inf.arg;
    let w_at = match &cx.problem.interval_omega0 {
        Some(w) => w.eval_interval(Interval::point(t)),
        None => Interval::point(s.omega0.value(t)),
    };
    let limit_at = (w_at * factor(f)).hi();
    if limit_at <= s.eps_omega {
        out.status = Status::Refuted;
        out.summary = format!("ε_ω = {} ≥ ω₀(1 − κ1)(1 − κ3) = {limit_at:.6} at t = {t}", s.eps_omega);
        out.reason = Some(format!(
            "(21) fails: at t = {t}, ω₀ (1 − κ1)(1 − κ3) = {} · {} · {} = {limit_at} ≤ ε_ω = {}",
            w_at.hi(),
            1.0 - s.kappa1,
            1.0 - s.kappa3,
            s.eps_omega
        ));
        out.counterexample = Some(json!({
            "t": t,
            "omega0": w_at.hi(),
            "limit": limit_at,
            "eps_omega": s.eps_omega,
        }));
        return out;
    }
    out.status = Status::Inconclusive;
    out.summary = format!("ε₂ ≈ {:.6}, not certified", m.eps2);
    out.reason = Some(if b.certified {
        format!(
            "the bounds on inf ω₀, [{}, {}], do not decide (21) against ε_ω = {}",
            b.inf.lower, b.inf.upper, s.eps_omega
        )
    } else {
        "ω₀ has no interval enclosure, so inf ω₀ is only estimated on a grid".into()
    });
    out
}
