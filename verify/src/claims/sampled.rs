//! Claim `cert.sampled` (docs/theory.md section 10, certificate S): with the file's
//! sample period T and delay D, the linearised sampled-data loop near the formation
//! contracts by a certified ρ < 1 per sample in one P-norm for every transition the
//! p-box allows — [`crate::certificates::sampled_rate`], proved by branch and bound
//! with interval Cholesky.

use serde_json::{json, Value};

use formation_core::interval::Interval;

use crate::cert_inputs::Common;
use crate::certificates::local_rate::Linearisation;
use crate::certificates::sampled::margins::{max_delay, max_sample_period, Margin};
use crate::certificates::sampled::{certify, SampledFailure, SampledLoop, SampledRate};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>, common: &Common) -> Outcome {
    let p = cx.problem;
    let f = &p.formation;
    let Some(sampled) = p.sampled else {
        let mut out = Outcome::new(Status::NotApplicable, json!({}));
        out.summary = "continuous control".into();
        out.reason = Some("no `sample_period` in `simulate { }`: the loop is not sampled".into());
        return out;
    };
    let (period, delay) = (sampled.period, sampled.delay);
    if p.dynamics.is_some() {
        let mut out = Outcome::new(Status::Inconclusive, json!({ "T": period, "D": delay }));
        out.summary = "dynamic loop: not certified".into();
        out.reason = Some(
            "S for the dynamic loop (torques and ṡᵢ held, ν_e in the state; section 10) is not implemented yet, \
             and the kinematic S does not describe a loop whose held inputs are torques"
                .into(),
        );
        return out;
    }
    let varpi = ((Interval::point(common.w_lo) * (Interval::ONE - f.sync.kappa1)).lo(), common.w_hi);
    let mut robots = Vec::new();
    let mut failure: Option<String> = None;
    // Per distinct linearisation: its result and the first robot that has it.
    let mut cache: Vec<(Linearisation, Result<SampledRate, SampledFailure>, String)> = Vec::new();
    let (mut min_alpha, mut max_rho, mut ell) = (f64::INFINITY, f64::NEG_INFINITY, None);
    for (i, robot) in f.robots.iter().enumerate() {
        let Some(pr) = common.paths[i] else { continue };
        // S linearises the unsaturated loop: the nominal inputs v̄ϖ, w̄ϖ must stay
        // strictly inside the actuator limits (then small errors do too).
        let w_hi = Interval::point(common.w_hi);
        let nominal = [
            ("v_max", robot.limits.v_max, (Interval::point(pr.v_max()) * w_hi).hi(), "v̄ϖ"),
            ("omega_max", robot.limits.omega_max, (Interval::point(pr.w_abs_max()) * w_hi).hi(), "|w̄|ϖ"),
        ];
        if let Some((name, Some(l), bound, what)) =
            nominal.into_iter().find(|(_, l, b, _)| l.is_some_and(|l| l <= *b))
        {
            failure.get_or_insert(format!(
                "robot {}: the nominal input {what} reaches {bound:.6}, not below {name} = {l}: S linearises the unsaturated loop",
                robot.name
            ));
            continue;
        }
        let g = robot.gains;
        let lin = Linearisation::new(g.k1, g.k2, g.gamma, f.sync.eps_omega, &pr, varpi);
        let res = match cache.iter().find(|(l, _, _)| *l == lin) {
            Some((_, r, _)) => r.clone(),
            None => {
                let r = SampledLoop::new(lin, period, delay).map_err(SampledFailure::Setup).and_then(|sl| {
                    ell = Some(sl.ell);
                    certify(&sl, cx.cancel())
                });
                if cx.cancelled() {
                    return Outcome::stopped();
                }
                cache.push((lin, r.clone(), robot.name.clone()));
                r
            }
        };
        let p_box: Vec<Value> = lin.p.iter().map(|(a, b)| json!([a, b])).collect();
        match res {
            Ok(r) => {
                min_alpha = min_alpha.min(r.alpha_s);
                max_rho = max_rho.max(r.rho);
                let pm: Vec<Vec<f64>> =
                    (0..r.p.nrows()).map(|a| (0..r.p.ncols()).map(|b| r.p[(a, b)]).collect()).collect();
                robots.push(json!({
                    "robot": robot.name,
                    "rho": r.rho,
                    "alpha_s": r.alpha_s,
                    "candidate_alpha_s": r.candidate_alpha_s,
                    "frozen_radius": r.frozen_radius.0,
                    "frozen_radius_at": r.frozen_radius.1,
                    "p": pm,
                    "p_box": p_box,
                    "sub_boxes": r.sub_boxes,
                    "depth": r.depth,
                    "rechecked": true,
                    "ultimate_bound_per_unit_d": null,
                }));
            }
            Err(e) => {
                failure.get_or_insert(format!("robot {}: {e}", robot.name));
                let failed = match &e {
                    SampledFailure::NotProved { failed: Some(b), .. } => {
                        json!({ "p_box": b.p_box.iter().map(|(a, b)| json!([a, b])).collect::<Vec<Value>>(), "depth": b.depth })
                    }
                    _ => Value::Null,
                };
                robots.push(json!({
                    "robot": robot.name, "rho": null, "alpha_s": null, "p_box": p_box,
                    "failure": e.to_string(), "failed_sub_box": failed, "rechecked": false,
                }));
            }
        }
    }
    // The margins (`--margins`): per distinct linearisation, the smallest over robots.
    let mut margins: [Option<(Margin, String)>; 2] = [None, None];
    if cx.margins && failure.is_none() && common.missing.is_none() {
        for (lin, _, robot) in &cache {
            let found =
                [max_delay(*lin, period, cx.cancel()), max_sample_period(*lin, period, delay, cx.cancel())];
            if cx.cancelled() {
                return Outcome::stopped();
            }
            for (slot, m) in margins.iter_mut().zip(found) {
                match m {
                    Ok(m) => {
                        if slot.as_ref().is_none_or(|(old, _)| m.value < old.value) {
                            *slot = Some((m, robot.clone()));
                        }
                    }
                    Err(e) => failure = Some(format!("margins, robot {robot}: {e}")),
                }
            }
        }
    }
    let margin_json = |m: &Option<(Margin, String)>| match m {
        None => Value::Null,
        Some((m, robot)) => json!({
            "value": m.value,
            "proved_on": [m.start, m.value],
            "intervals": m.intervals.iter().map(|i| json!({ "lo": i.lo, "hi": i.hi, "ell": i.ell, "rho": i.rho })).collect::<Vec<Value>>(),
            "stopped": m.stopped,
            "robot": robot,
        }),
    };
    let evidence = json!({
        "section": "10 (S)",
        "method": "ζ_{k+1} = M(p) ζ_k with p frozen within a sample and free in the p-box between samples; \
                   P from SDD LMIs at sample points (Stein start); proof by branch and bound over sub-boxes: \
                   centred form of N = (M − I)/T (interval forward-mode derivatives), its 8 affine vertices \
                   (Q is matrix-concave in N), interval Cholesky of cP − (NᵀP + PN) − T NᵀPN",
        "model": "file",
        "T": period,
        "D": delay,
        "ell": ell,
        "varpi": [varpi.0, varpi.1],
        "rho": finite(max_rho),
        "alpha_s": finite(min_alpha),
        "max_sample_period": margin_json(&margins[1]),
        "max_delay": margin_json(&margins[0]),
        "labels": {
            "certified": ["rho", "alpha_s", "p", "p_box"],
            "candidate": ["candidate_alpha_s"],
            "cap": ["frozen_radius"],
            "meaning": "certified: proved in interval arithmetic; candidate: the floating-point value at the sample points, not certified; cap: the largest spectral radius of a frozen M(p) on a grid (floating point), which no P can beat",
        },
        "robots": robots,
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    out.warnings = vec![
        "S is local (the linearisation at zero error) and holds p constant within each sample: it bounds the \
         transitions of the linearised sampled loop, not the decay of large errors; on a curved path the held \
         feed-forward keeps the errors at a small ultimate bound, not at zero"
            .into(),
    ];
    if let Some(m) = &common.missing {
        out.status = Status::Inconclusive;
        out.summary = "inputs not certified".into();
        out.reason = Some(m.clone());
    } else if let Some(m) = failure {
        out.status = Status::Inconclusive;
        out.summary = "no certified sampled rate".into();
        out.reason = Some(m);
    } else {
        out.summary = format!(
            "sampled loop (T = {period} s, D = {delay} s) contracts by ρ ≤ {max_rho:.6} per sample, α_S ≥ {min_alpha:.6} (linearisation, proved)"
        );
    }
    out
}
