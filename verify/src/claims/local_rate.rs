//! Claim `cert.local_rate` (docs/theory.md section 8 U): the per-robot error dynamics
//! near the formation decay at a certified rate α > 0, with an ultimate bound per unit
//! actuation error — the polytopic LMI of [`crate::certificates::local_rate`] (exact
//! blocks by the barrier method, SDD blocks with Clarabel as the fallback), re-checked
//! by interval Cholesky, and a sampled decay of the nonlinear loop.

use nalgebra::Matrix4;
use serde_json::{json, Value};

use formation_core::interval::Interval;
use formation_core::parallel::{parallel_map, thread_count};

use crate::cert_inputs::Common;
use crate::certificates::local_rate::{certify, sampled_decay, Linearisation, Rate, RateFailure};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;
use crate::rounding;

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let varpi = ((Interval::point(common.w_lo) * (Interval::ONE - f.sync.kappa1)).lo(), common.w_hi);
    let mut robots = Vec::new();
    let mut rates: Vec<Option<(f64, Matrix4<f64>)>> = Vec::new();
    let mut failure: Option<String> = None;
    let lins: Vec<Option<Linearisation>> = f
        .robots
        .iter()
        .zip(&common.paths)
        .map(|(robot, pr)| {
            let g = robot.gains;
            pr.map(|pr| Linearisation::new(g.k1, g.k2, g.gamma, f.sync.eps_omega, &pr, varpi))
        })
        .collect();
    // Each distinct linearisation certified once, side by side (in robot order,
    // whatever the thread count).
    let mut distinct: Vec<Linearisation> = Vec::new();
    for lin in lins.iter().flatten() {
        if !distinct.contains(lin) {
            distinct.push(*lin);
        }
    }
    let cancel = cx.cancel();
    let results = parallel_map(
        distinct.len(),
        thread_count(distinct.len()),
        || (),
        |_, k| certify(&distinct[k], true, cancel),
    );
    if cx.cancelled() {
        return Outcome::stopped();
    }
    let cache: Vec<(Linearisation, Result<Rate, RateFailure>)> = distinct.into_iter().zip(results).collect();
    let mut min_alpha = f64::INFINITY;
    for (robot, lin) in f.robots.iter().zip(&lins) {
        let Some(lin) = *lin else {
            rates.push(None);
            continue;
        };
        let res = cache
            .iter()
            .find(|(l, _)| *l == lin)
            .map(|(_, r)| r.clone())
            .expect("every distinct linearisation");
        match res {
            Ok(rate) => {
                min_alpha = min_alpha.min(rate.alpha);
                let pm: Vec<Vec<f64>> = (0..4).map(|a| (0..4).map(|b| rate.p[(a, b)]).collect()).collect();
                robots.push(json!({
                    "robot": robot.name,
                    "alpha": rate.alpha,
                    "candidate_alpha": rate.candidate,
                    "solver": rate.solver.name(),
                    "eigenvalue_cap": rate.eigenvalue_cap,
                    "eigenvalue_cap_q_vertices": rate.vertex_bound,
                    "vertices": rate.vertices,
                    "q_box": lin.q.iter().map(|(a, b)| json!([a, b])).collect::<Vec<Value>>(),
                    "p": pm,
                    "ultimate_bound_per_unit_d": rate.ultimate.map(|u| json!({
                        "xe": u[0], "ye": u[1], "thetae": u[2], "s_minus_s0": u[3], "alpha_used": 0.9 * rate.alpha,
                    })),
                    "rechecked": true,
                }));
                rates.push(Some((rate.alpha, rate.p)));
            }
            Err(e) => {
                failure.get_or_insert(format!("robot {}: {e}", robot.name));
                robots.push(json!({ "robot": robot.name, "alpha": null, "failure": e.to_string() }));
                rates.push(None);
            }
        }
    }
    let horizon = cx.t_range.1.min(30.0);
    let sampled = if failure.is_none() && common.missing.is_none() {
        sampled_decay(f, &p.simulate, &rates, horizon, 1e-3, cx.cancel())
    } else {
        Err("not run".into())
    };
    if cx.cancelled() {
        return Outcome::stopped();
    }
    let mut warnings = vec![
        "U is local: it certifies the linearisation at zero error (section 8), not the decay of large errors"
            .to_string(),
    ];
    if p.dynamics.is_some() {
        warnings.push(
            "dynamic controller: U is computed on the kinematic part (12), (18), with ν_e = 0; the sampled check runs the kinematic loop".into(),
        );
    }
    let mut sampled_json = Vec::new();
    match &sampled {
        Ok(v) => {
            for (i, s) in v.iter().enumerate() {
                if let Some((ratio, bound)) = s {
                    let ok = *ratio <= bound + 1e-3;
                    if !ok {
                        warnings.push(format!(
                            "sampled check: robot {} decayed by {ratio:.6} over {horizon} s, slower than e^(−αT) = {bound:.6}",
                            f.robots[i].name
                        ));
                    }
                    sampled_json.push(
                        json!({ "robot": f.robots[i].name, "ratio": ratio, "bound": bound, "held": ok }),
                    );
                }
            }
        }
        Err(e) if failure.is_none() && common.missing.is_none() => {
            warnings.push(format!("sampled check could not run: {e}"));
        }
        Err(_) => {}
    }
    let evidence = json!({
        "section": "8 (U)",
        "method": "exact LMIs by the barrier method, α by a safeguarded Newton iteration on the largest slack; where that P fails the re-check, the SDD inner approximation (2×2 SOC blocks, Clarabel) with a basis change and bisection on α",
        "recheck": "interval Cholesky of P and of −(AⱼᵀP + PAⱼ + 2αP) at every vertex",
        "varpi": [varpi.0, varpi.1],
        "labels": {
            "certified": ["alpha", "p", "q_box", "ultimate_bound_per_unit_d"],
            "candidate": ["candidate_alpha"],
            "cap": ["eigenvalue_cap", "eigenvalue_cap_q_vertices"],
            "meaning": "certified: re-checked in interval arithmetic; candidate: the solver's value before the re-check, not certified; cap: an upper bound no P can beat (p-box grid and q-box vertices, floating point)",
        },
        "alpha": finite(min_alpha),
        "robots": robots,
        "sampled_check": { "horizon": horizon, "offset_ye": 1e-3, "tolerance": 1e-3, "robots": sampled_json },
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    out.warnings = warnings;
    if let Some(m) = &common.missing {
        out.status = Status::Inconclusive;
        out.summary = "inputs not certified".into();
        out.reason = Some(m.clone());
    } else if let Some(m) = failure {
        out.status = Status::Inconclusive;
        out.summary = "no certified rate".into();
        out.reason = Some(m);
    } else {
        out.summary = format!("local rate α ≥ {} (linearisation, re-checked)", rounding::down(min_alpha, 6));
    }
    out
}
