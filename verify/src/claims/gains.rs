//! Claim `cert.gains` (docs/theory.md section 8 G): the file's gains satisfy (21) with
//! margin and keep `|vᵢ| ≤ v_max`, `|ωᵢ| ≤ ω_max` for t ≤ T* — the SOCP of
//! [`crate::certificates::gains`] with Clarabel, re-checked, infeasibility explained
//! from the dual ray (the closed form answers where Clarabel stalls); for a dynamic controller, K1 keeping every wheel torque
//! `|τ| ≤ tau_max`, the LP over diag(K1) of [`crate::certificates::torque`].

use serde_json::{json, Value};

use crate::cert_inputs::Common;
use crate::certificates::gains::{GainAnswer, GainProblem, Objective};
use crate::certificates::torque::{has_limits, inputs, speed_conflicts, TorqueAnswer, K1_BOX, WHEELS};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let na = |why: &str| {
        let mut out = Outcome::new(Status::NotApplicable, json!({ "section": "8 (G)" }));
        out.summary = why.into();
        out.reason = Some(why.into());
        out
    };
    if p.dynamics.is_some() {
        return run_dynamic(cx, common);
    }
    let Some(g) = GainProblem::of(cx, common) else {
        return na("no limits { v_max, omega_max } in the file");
    };
    let mut evidence = json!({
        "section": "8 (G)",
        "controller": "kinematic",
        "radius": finite(g.r),
        "w_hi": finite(g.w_hi),
        "limit21": finite(g.limit21),
        "margin": g.margin,
        "k1_box": [g.k1_box.0, g.k1_box.1],
        "k2_box": [g.k2_box.0, g.k2_box.1],
        "eps_box": [g.eps_box.0, g.eps_box.1],
        "horizon_t_star": finite(common.t_star),
    });
    let mut out = Outcome::new(Status::Inconclusive, Value::Null);
    if let Some(m) = &common.missing {
        out.summary = "inputs not certified".into();
        out.reason = Some(m.clone());
        out.evidence = evidence;
        return out;
    }
    let file_point: Vec<(f64, f64)> = g.robots.iter().map(|r| r.file).collect();
    let file_ok = g.holds(&file_point, g.eps_file);
    let obj = evidence.as_object_mut().expect("object");
    obj.insert("file_gains_feasible".into(), json!(file_ok));
    match g.solve(Objective::NearestFile) {
        Err(e) => {
            out.summary = "solver answer not re-checked".into();
            out.reason = Some(e.to_string());
        }
        Ok(GainAnswer::Feasible(fs)) => {
            obj.insert("feasible".into(), json!(true));
            if let Some(status) = &fs.stalled {
                obj.insert("answered_by".into(), json!(format!("the closed form (Clarabel: {status})")));
            }
            let robots: Vec<Value> = g
                .robots
                .iter()
                .zip(&fs.ranges)
                .zip(&fs.point.0)
                .map(|((rb, (k1, k2)), pt)| {
                    json!({ "robot": rb.name, "k1": [k1.0, k1.1], "k2": [k2.0, k2.1], "chosen": { "k1": pt.0, "k2": pt.1 }, "v_max": rb.v_max, "omega_max": rb.omega_max, "v_bar": rb.v_bar, "omega_bar": rb.w_bar })
                })
                .collect();
            obj.insert("robots".into(), Value::Array(robots));
            obj.insert("eps_omega".into(), json!([fs.eps.0, fs.eps.1]));
            obj.insert("chosen_eps_omega".into(), json!(fs.point.1));
            if file_ok {
                out.status = Status::Proved;
                out.summary = format!(
                    "the file's gains keep |v| and |ω| within the limits for t ≤ T* = {:.1}",
                    common.t_star
                );
            } else {
                let pt = &fs.point;
                out.summary = "the file's gains are outside the certified set".into();
                out.reason = Some(format!(
                    "the file's gains do not satisfy G; the nearest certified gains are {} with ε_ω = {:.6} (see `formation tune`)",
                    g.robots.iter().zip(&pt.0).map(|(r, k)| format!("{}: k1 = {:.4}, k2 = {:.4}", r.name, k.0, k.1)).collect::<Vec<_>>().join("; "),
                    pt.1
                ));
            }
        }
        Ok(GainAnswer::Infeasible(cs)) => {
            obj.insert("feasible".into(), json!(false));
            obj.insert(
                "conflicts".into(),
                Value::Array(cs.iter().map(|c| json!({ "limit": c.limit, "robot": c.robot, "value": c.value, "needed": c.needed, "message": c.message })).collect()),
            );
            out.summary = format!("no gains meet the limits: {}", cs[0].message);
            out.reason = Some(cs.iter().map(|c| c.message.clone()).collect::<Vec<_>>().join("; "));
        }
    }
    out.evidence = evidence;
    out
}

/// Runs the claim for a dynamic file.
fn run_dynamic(cx: &Context<'_>, common: &Common) -> Outcome {
    if !has_limits(cx) {
        let mut out =
            Outcome::new(Status::NotApplicable, json!({ "section": "8 (G)", "controller": "dynamic" }));
        out.summary = "no limits { tau_max, v_max, omega_max } in the file".into();
        out.reason = Some(out.summary.clone());
        return out;
    }
    let t_end = cx.t_range.1;
    let horizon = common.t_star.min(t_end);
    let mut evidence = json!({
        "section": "8 (G)",
        "controller": "dynamic",
        "radius": finite(common.radius()),
        "c2": common.c2.and_then(finite),
        "horizon_t_star": finite(common.t_star),
        "t_end": t_end,
        "K1_box": [K1_BOX.0, K1_BOX.1],
    });
    let mut out = Outcome::new(Status::Inconclusive, Value::Null);
    let inp = match inputs(cx, common) {
        Ok(x) => x,
        Err(m) => {
            out.summary = "inputs not certified".into();
            out.reason = Some(m);
            out.evidence = evidence;
            return out;
        }
    };
    let obj = evidence.as_object_mut().expect("object");
    obj.insert("s0_ddot".into(), json!([inp.s0_ddot.0, inp.s0_ddot.1]));
    obj.insert("omega0_prime".into(), json!([inp.omega0_prime.0, inp.omega0_prime.1]));
    obj.insert("q_dot_bound".into(), json!(inp.q_dot));
    let speed = speed_conflicts(&inp);
    let answer = inp.lp.solve();
    let choices = match &answer {
        Ok(TorqueAnswer::Feasible(c)) => Some(c.clone()),
        _ => None,
    };
    let robots: Vec<Value> = inp
        .lp
        .robots
        .iter()
        .zip(&inp.extras)
        .enumerate()
        .map(|(i, (rb, ex))| {
            let wheels: Vec<Value> = (0..2)
                .map(|j| {
                    json!({
                        "wheel": WHEELS[j],
                        "k1_coefficients": rb.coef(j),
                        "constant": rb.constant(j),
                        "feed_forward": rb.feed_forward(j),
                        "feedback": rb.feedback(j),
                        "file_torque_bound": rb.torque_bound(j, rb.file_k1),
                    })
                })
                .collect();
            let mut e = json!({
                "robot": rb.name,
                "tau_max": rb.tau_max,
                "v_max": ex.v_max,
                "omega_max": ex.omega_max,
                "nu_e": rb.nu_e,
                "alpha": ex.alpha,
                "alpha_dot": ex.alpha_dot,
                "phi_theta_hat": rb.phi_theta,
                "errors": rb.err,
                "b_bar_inverse_abs": rb.binv,
                "wheels": wheels,
                "v_bound": finite(ex.v_bound),
                "omega_bound": finite(ex.omega_bound),
                "file_K1": rb.file_k1,
                "file_K1_feasible": rb.holds(rb.file_k1),
                "feasible_set": rb.tau_max.map(|t| format!(
                    "K1 = diag(a, b), a, b in [{}, {}], with {:.6} a + {:.6} b ≤ {:.6} (right) and {:.6} a + {:.6} b ≤ {:.6} (left)",
                    K1_BOX.0, K1_BOX.1, rb.coef(0)[0], rb.coef(0)[1], t - rb.constant(0), rb.coef(1)[0], rb.coef(1)[1], t - rb.constant(1)
                )),
            });
            if let Some(c) = choices.as_ref().map(|c| c[i]) {
                let o = e.as_object_mut().expect("object");
                o.insert("largest_min_K1".into(), json!(c.t_star));
                o.insert("lp_optimum".into(), json!(c.lp));
                o.insert("chosen_K1".into(), json!(c.chosen));
            }
            e
        })
        .collect();
    obj.insert("robots".into(), Value::Array(robots));
    let file_ok = inp.lp.robots.iter().all(|r| r.holds(r.file_k1)) && speed.is_empty();
    obj.insert("file_gains_feasible".into(), json!(file_ok));
    match answer {
        Err(e) => {
            out.summary = "solver answer not re-checked".into();
            out.reason = Some(e.to_string());
        }
        Ok(a) => {
            let mut conflicts = speed.clone();
            if let TorqueAnswer::Infeasible(cs) = a {
                conflicts.extend(cs);
            }
            obj.insert("feasible".into(), json!(conflicts.is_empty()));
            if !conflicts.is_empty() {
                obj.insert(
                    "conflicts".into(),
                    Value::Array(conflicts.iter().map(|c| json!({ "limit": c.limit, "robot": c.robot, "value": c.value, "needed": c.needed, "message": c.message })).collect()),
                );
                out.summary = format!("no K1 meets the limits: {}", conflicts[0].message);
                out.reason = Some(conflicts.iter().map(|c| c.message.clone()).collect::<Vec<_>>().join("; "));
            } else if file_ok {
                out.status = Status::Proved;
                out.summary = format!(
                    "the file's K1 keeps every wheel torque within tau_max (and v, ω within their limits) for t ≤ {horizon:.1}"
                );
            } else {
                let cs = choices.unwrap_or_default();
                out.summary = "the file's K1 is outside the certified set".into();
                out.reason = Some(format!(
                    "the file's K1 does not satisfy G; the certified set is non-empty, with largest min diag(K1): {} (see `formation tune`)",
                    inp.lp.robots.iter().zip(&cs).map(|(r, c)| format!("{}: K1 = diag({}, {})", r.name, c.chosen[0], c.chosen[1])).collect::<Vec<_>>().join("; ")
                ));
            }
        }
    }
    out.warnings.push(
        "dynamic G bounds |τ| through B (V₂ ≤ c₂): valid for the ideal loop with the true parameters inside the declared box, not under saturation or sampled control".into(),
    );
    out.evidence = evidence;
    out
}
