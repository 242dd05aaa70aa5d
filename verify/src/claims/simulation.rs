//! Claim `theorem2.simulation`: on the file's own scenario, V (14) is non-increasing
//! up to the integrator tolerance and `ṡᵢ ≥ ε₂` (22) at every sample; the errors at
//! t_end are evidence, and a large one is a warning (Theorem 2 is asymptotic). With a
//! dynamic controller the run is the dynamic loop and the non-increasing function is
//! V₂ (33); the largest excursion of Θ̂ beyond its projection set is evidence.

use serde_json::json;

use formation_core::dynamic_loop::DynamicLoop;
use formation_core::simulate::{simulate_loop_with, simulate_with, Sample, SimulationError};
use formation_core::CoreError;

use crate::context::{Context, Outcome};
use crate::report::Status;

/// Where the worst increase of V and the smallest ṡᵢ were seen.
#[derive(Clone, Debug, Default)]
struct Track {
    v0: f64,
    v_max_state: f64,
    prev_v: Option<f64>,
    max_increase: (f64, f64),
    min_s_dot: (f64, f64, usize),
    v_final: f64,
}

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let settings = &p.simulate;
    let mut tr = Track { min_s_dot: (f64::INFINITY, 0.0, 0), ..Track::default() };
    let mut estimate_excess = f64::NEG_INFINITY;
    let mut sink = |s: &Sample| {
        // V (14), or V₂ (33) for a dynamic loop.
        let v = s.lyapunov2.unwrap_or(s.lyapunov);
        match tr.prev_v {
            None => tr.v0 = v,
            Some(prev) if v - prev > tr.max_increase.0 => tr.max_increase = (v - prev, s.t),
            _ => {}
        }
        tr.prev_v = Some(v);
        tr.v_max_state = tr.v_max_state.max(v);
        for (i, r) in s.robots.iter().enumerate() {
            if r.s_dot < tr.min_s_dot.0 {
                tr.min_s_dot = (r.s_dot, s.t, i);
            }
        }
        if let Some(dynamics) = &p.dynamics {
            for (d, rd) in s.dynamic.iter().zip(dynamics) {
                for (th, b) in d.theta_hat.iter().zip(&rd.bounds) {
                    estimate_excess = estimate_excess.max((th - b.centre).abs() - (b.radius + b.layer));
                }
            }
        }
        tr.v_final = v;
        Ok(())
    };
    // Stopped at its next step by the caller's flag.
    let control = crate::control::run_control(cx.cancel());
    let result = match &p.dynamics {
        Some(dynamics) => simulate_loop_with(DynamicLoop::new(f, dynamics), settings, control, &mut sink),
        None => simulate_with(f, settings, control, &mut sink),
    };
    let function = if p.dynamics.is_some() { "V2" } else { "V" };
    let stats = match result {
        Ok(stats) => stats,
        Err(SimulationError::Cancelled { .. }) => return Outcome::stopped(),
        Err(e) => {
            let mut out = Outcome::new(Status::Inconclusive, json!({ "t_end": settings.t_end }));
            out.summary = "the simulation did not finish".into();
            out.reason = Some(format!("the simulation failed: {e}"));
            if let SimulationError::Core(CoreError::Numerical(n)) = &e {
                out.numerical_failure = Some(n.to_string());
            }
            return out;
        }
    };
    // V's error is about its gradient (√(2V)) times the state error (rtol·|y| + atol),
    // accumulated over the samples; a hundredfold margin keeps noise from refuting.
    let scale = 1.0 + cx.s_range.0.abs().max(cx.s_range.1.abs());
    let v_tol = cx.tol.v_increase * (settings.rtol * scale + settings.atol) * (1.0 + (2.0 * tr.v0).sqrt());
    let last = &stats.last;
    let finals: Vec<_> = f
        .robots
        .iter()
        .zip(&last.robots)
        .map(|(robot, r)| {
            json!({ "robot": robot.name, "xe": r.xe, "ye": r.ye, "thetae": r.thetae, "s_minus_s0": r.s - last.s0 })
        })
        .collect();
    let m = &cx.margin;
    let threshold = if m.eps2 > 0.0 { m.eps2 } else { 0.0 };
    let s_tol = cx.tol.s_rate * (1.0 + m.sup_omega0.abs() + f.sync.eps_omega);
    let evidence = json!({
        "t_end": settings.t_end,
        "samples": stats.samples,
        "steps": stats.steps.accepted,
        "rejected_steps": stats.steps.rejected,
        "lyapunov_function": function,
        "v_initial": tr.v0,
        "v_final": tr.v_final,
        "max_v_increase": tr.max_increase.0,
        "t_of_max_v_increase": tr.max_increase.1,
        "v_increase_tolerance": v_tol,
        "min_s_dot": stats.min_s_dot,
        "t_of_min_s_dot": tr.min_s_dot.1,
        "eps2": crate::context::finite(m.eps2),
        "sync_error": last.sync_error(),
        "final_errors": finals,
    });
    let mut evidence = evidence;
    if p.dynamics.is_some() {
        evidence["max_estimate_excess"] = json!(crate::context::finite(estimate_excess));
    }
    let mut out = Outcome::new(Status::Held, evidence);
    let vname = if p.dynamics.is_some() { "V₂" } else { "V" };
    out.summary = format!(
        "{vname} {:.4e} → {:.4e}, max increase {:.1e}, min ṡᵢ = {:.4}",
        tr.v0, tr.v_final, tr.max_increase.0, stats.min_s_dot
    );
    let mut why = Vec::new();
    if tr.max_increase.0 > v_tol {
        why.push(format!(
            "{vname} increased by {:.3e} (more than the integrator tolerance {v_tol:.3e}) before t = {}",
            tr.max_increase.0, tr.max_increase.1
        ));
    }
    if stats.min_s_dot < threshold - s_tol {
        let robot = &f.robots[tr.min_s_dot.2].name;
        why.push(format!("ṡ of `{robot}` = {} < ε₂ = {threshold} at t = {}", tr.min_s_dot.0, tr.min_s_dot.1));
        out.counterexample = Some(json!({ "robot": robot, "t": tr.min_s_dot.1, "s_dot": tr.min_s_dot.0 }));
    }
    if !why.is_empty() {
        out.status = Status::Refuted;
        if out.counterexample.is_none() {
            out.counterexample = Some(json!({ "t": tr.max_increase.1, "v_increase": tr.max_increase.0 }));
        }
        out.reason = Some(format!(
            "{}; Theorem 2 assumes Assumption 1 (4) and (21), see those claims",
            why.join("; ")
        ));
    } else if m.eps2 <= 0.0 {
        out.status = Status::Inconclusive;
        out.reason = Some("(21) fails, so there is no ε₂ > 0 to check ṡᵢ against".into());
    }
    for (robot, r) in f.robots.iter().zip(&last.robots) {
        let errs = [
            ("x_e", r.xe, " m"),
            ("y_e", r.ye, " m"),
            ("θ_e", r.thetae, " rad"),
            ("sᵢ − s₀", r.s - last.s0, ""),
        ];
        let large: Vec<String> = errs
            .iter()
            .filter(|(_, v, _)| v.abs() > cx.tol.converged)
            .map(|(name, v, unit)| format!("{name} = {v:.4}{unit}"))
            .collect();
        if !large.is_empty() {
            out.warnings.push(format!(
                "robot `{}` still has {} at t = {}: Theorem 2 is asymptotic, so errors may remain at t_end (slow lateral decay: docs/theory.md erratum 8)",
                robot.name,
                large.join(", "),
                settings.t_end
            ));
        }
    }
    out
}
