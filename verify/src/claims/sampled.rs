//! Claim `cert.sampled` (docs/theory.md section 10, certificate S): with the file's
//! sample period T and delay D, the linearised sampled-data loop near the formation
//! contracts by a certified ρ < 1 per sample in one P-norm for every transition the
//! p-box allows — [`crate::certificates::sampled_rate`], proved by branch and bound
//! with interval Cholesky.

use serde_json::{json, Value};

use formation_core::interval::Interval;
use formation_core::parallel::{join, parallel_map, thread_count};

use crate::cert_inputs::Common;
use crate::certificates::local_rate::Linearisation;
use crate::certificates::sampled::inputs::{omega0_ranges, plant_of, unsaturated};
use crate::certificates::sampled::margins::{max_delay, max_sample_period, Margin};
use crate::certificates::sampled::refute::{frozen_screen, unstable_eigenvalue, Eigenvalue};
use crate::certificates::sampled::{
    certify, certify_refined_in, margin_seed, Boxes, OwnBound, Plant, SampledFailure, SampledLoop,
    SampledRate,
};
use crate::context::{finite, Context, Outcome};
use crate::report::Status;
use crate::rounding;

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
    let varpi = ((Interval::point(common.w_lo) * (Interval::ONE - f.sync.kappa1)).lo(), common.w_hi);
    // The dynamic loop's extra parameters (ϖ̇ is shared; v̄′, ω̄′ per robot).
    let omega0 = p.dynamics.as_ref().map(|_| omega0_ranges(cx, common));
    let mut robots = Vec::new();
    let mut failure: Option<String> = None;
    // Per distinct linearisation: its result and the first robot that has it.
    let mut cache: Vec<(Linearisation, Plant, Result<SampledRate, SampledFailure>, String)> = Vec::new();
    // The dynamic loop over the `true_within` box: per distinct loop, its verdict.
    let mut robust: Vec<Value> = Vec::new();
    // Robots whose frozen loop is unstable somewhere on the p-box: refutation candidates.
    let mut unstable: Vec<(usize, SampledLoop)> = Vec::new();
    let (mut min_alpha, mut max_rho, mut ell) = (f64::INFINITY, f64::NEG_INFINITY, None);
    for (i, robot) in f.robots.iter().enumerate() {
        let Some(pr) = common.paths[i] else { continue };
        if let Err(e) = unsaturated(robot, &pr, common) {
            failure.get_or_insert(format!("robot {}: {e}", robot.name));
            continue;
        }
        let g = robot.gains;
        let lin = Linearisation::new(g.k1, g.k2, g.gamma, f.sync.eps_omega, &pr, varpi);
        let (plant, box_plant) = match plant_of(cx, i, omega0.as_ref()) {
            Ok(pl) => pl,
            Err(e) => {
                failure.get_or_insert(format!("robot {}: {e}", robot.name));
                continue;
            }
        };
        let res = match cache.iter().find(|(l, pl, _, _)| *l == lin && *pl == plant) {
            Some((_, _, r, _)) => r.clone(),
            None => {
                let built = SampledLoop::new(lin, period, delay).map_err(SampledFailure::Setup);
                if let Ok(sl) = &built {
                    ell = Some(sl.ell);
                }
                // The rate and the `true_within` block are independent: side by side
                // (the answers are the serial ones).
                let cancel = cx.cancel();
                let (r, verdict) = join(
                    || {
                        built.clone().and_then(|sl| {
                            // One set of enclosures for the rate's proof and the components'.
                            certify_refined_in(&Boxes::shared(sl.with_plant(plant)), cancel)
                        })
                    },
                    || match (&built, box_plant) {
                        (Ok(sl), Some(bp)) => Some(robust_block(&sl.with_plant(bp), &robot.name, cancel)),
                        _ => None,
                    },
                );
                robust.extend(verdict);
                if cx.cancelled() {
                    return Outcome::stopped();
                }
                cache.push((lin, plant, r.clone(), robot.name.clone()));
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
                    "ultimate_bound_per_unit_d": r.ultimate.as_ref().map(|u| ultimate_json(u, &r.own_ultimate)),
                }));
            }
            Err(e) => {
                if let (SampledFailure::FrozenUnstable { .. }, Ok(sl)) =
                    (&e, SampledLoop::new(lin, period, delay))
                {
                    unstable.push((i, sl.with_plant(plant)));
                }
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
        for (lin, plant, rate, robot) in &cache {
            let seed = match (rate, SampledLoop::new(*lin, period, delay)) {
                (Ok(_), Ok(sl)) => margin_seed(&sl.with_plant(*plant), cx.cancel()),
                _ => None,
            };
            // The two searches are independent: side by side (the answers are the serial ones).
            let cancel = cx.cancel();
            let found = parallel_map(
                2,
                thread_count(2),
                || (),
                |_, j| match j {
                    0 => max_delay(*lin, *plant, period, seed.clone(), cancel),
                    _ => max_sample_period(*lin, *plant, period, delay, seed.clone(), cancel),
                },
            );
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
    // A delay margin none of whose intervals was proved has no value: D = 0 itself is
    // not the file's (proved) point. The period margin starts at the file's T.
    let margin_json = |m: &Option<(Margin, String)>, from_file: bool| match m {
        None => Value::Null,
        Some((m, robot)) => json!({
            "value": (from_file || !m.intervals.is_empty()).then_some(m.value),
            "proved_on": (from_file || !m.intervals.is_empty()).then_some([m.start, m.value]),
            "intervals": m.intervals.iter().map(|i| json!({ "lo": i.lo, "hi": i.hi, "ell": i.ell, "rho": i.rho, "cond_p": i.cond })).collect::<Vec<Value>>(),
            "stopped": m.stopped,
            "robot": robot,
        }),
    };
    let evidence = json!({
        "section": "10 (S)",
        "method": "ζ_{k+1} = M(p) ζ_k with p frozen within a sample and free in the p-box between samples; \
                   P from the exact LMIs at sample points (barrier method, Stein start; SDD fallback); proof by branch and bound over sub-boxes: \
                   centred form of N = (M − I)/T (interval forward-mode derivatives), the vertices of its affine part \
                   (Q is matrix-concave in N), interval Cholesky of cP − (NᵀP + PN) − T NᵀPN",
        "model": "file",
        "T": period,
        "D": delay,
        "ell": ell,
        "varpi": [varpi.0, varpi.1],
        "rho": finite(max_rho),
        "alpha_s": finite(min_alpha),
        "max_sample_period": margin_json(&margins[1], true),
        "max_delay": margin_json(&margins[0], delay == 0.0),
        "labels": {
            "certified": ["rho", "alpha_s", "p", "p_box"],
            "candidate": ["candidate_alpha_s"],
            "cap": ["frozen_radius"],
            "meaning": "certified: proved in interval arithmetic; candidate: the floating-point value at the sample points, not certified; cap: the largest spectral radius of a frozen M(p) on a grid (floating point), which no P can beat",
        },
        "robots": robots,
        // One block per distinct dynamic loop; null for kinematic files.
        "robust": if robust.is_empty() { Value::Null } else { Value::Array(robust) },
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    out.warnings = vec![
        "S is local (the linearisation at zero error) and holds p constant within each sample: it bounds the \
         transitions of the linearised sampled loop, not the decay of large errors; on a curved path the held \
         feed-forward keeps the errors at a small ultimate bound, not at zero"
            .into(),
    ];
    if p.dynamics.is_some() {
        out.warnings.push(
            "dynamic loop: S holds the estimates at Θ̂ = Θ (adaptation gain → 0) and is stated for the file's \
             `model`; with adaptation on, Θ̃ couples at first order and its marginal modes are not certified; \
             the `true_within` box is the evidence block `robust`"
                .into(),
        );
    }
    let refutation = if unstable.is_empty() || common.missing.is_some() {
        None
    } else {
        match refute_on_run(cx, &unstable) {
            Ok(r) => r,
            Err(RunFailure::Cancelled) => return Outcome::stopped(),
            Err(RunFailure::Failed(e)) => {
                out.warnings.push(format!("no refutation: the ideal run failed ({e})"));
                None
            }
        }
    };
    if let Some(m) = &common.missing {
        out.status = Status::Inconclusive;
        out.summary = "inputs not certified".into();
        out.reason = Some(m.clone());
    } else if let Some((summary, witness)) = refutation {
        out.status = Status::Refuted;
        out.summary = summary;
        out.reason = failure;
        out.counterexample = Some(witness);
    } else if let Some(m) = failure {
        out.status = Status::Inconclusive;
        out.summary = "no certified sampled rate".into();
        out.reason = Some(m);
    } else {
        out.summary = format!(
            "sampled loop (T = {period} s, D = {delay} s) contracts by ρ ≤ {} per sample, α_S ≥ {} (linearisation, proved)",
            rounding::up(max_rho, 6),
            rounding::down(min_alpha, 6)
        );
    }
    out
}

/// The ultimate bound per unit disturbance as JSON: per coordinate of z, and what it
/// bounds.
fn ultimate_json(u: &[f64], own: &[Option<OwnBound>]) -> Value {
    const NAMES: [&str; 6] = ["xe", "ye", "thetae", "s_minus_s0", "ve", "omegae"];
    let mut m = serde_json::Map::new();
    for (name, v) in NAMES.iter().zip(u) {
        m.insert((*name).into(), json!(v));
    }
    // The components proved with a P of their own: that P and its ρ (the others use
    // the robot's p and rho).
    let proofs: Vec<Value> = NAMES
        .iter()
        .zip(own)
        .filter_map(|(name, o)| {
            let o = o.as_ref()?;
            let pm: Vec<Vec<f64>> = (0..o.p.nrows()).map(|a| (0..o.p.ncols()).map(|b| o.p[(a, b)]).collect()).collect();
            Some(json!({ "component": name, "bound": o.bound, "rho": o.rho, "p": pm, "sub_boxes": o.sub_boxes }))
        })
        .collect();
    m.insert("own_p".into(), json!(proofs));
    m.insert(
        "disturbance".into(),
        json!(if u.len() > 4 {
            "|d| ≤ 1 added to the held generalised forces (f_v, f_ω) = B̄δτ"
        } else {
            "|d| ≤ 1 added to the held commands (δv, δω)"
        }),
    );
    m.insert("at".into(), json!("the sampling instants t_k − D, ultimately (limsup)"));
    Value::Object(m)
}

/// Why the ideal run gave no refutation.
enum RunFailure {
    /// The caller's flag stopped it.
    Cancelled,
    /// The simulation failed.
    Failed(String),
}

/// An enclosed eigenvalue in words: `λ ∈ [..]` or the pair `a ± ib`, with |λ| > 1.
fn eigenvalue_words(e: &Eigenvalue) -> String {
    match e.lambda_im {
        None => format!("λ ∈ [{:.6}, {:.6}], |λ| > 1", e.lambda.0, e.lambda.1),
        Some(b) => format!(
            "the pair λ = a ± ib, a ∈ [{:.6}, {:.6}], b ∈ [{:.6}, {:.6}], |λ| ≥ {:.6} > 1",
            e.lambda.0, e.lambda.1, b.0, b.1, e.modulus
        ),
    }
}

/// The enclosure's fields of a witness: `lambda` (λ, or the pair's real part),
/// `lambda_im` (null for a real λ), `modulus_lower`, `rechecked`.
fn eigenvalue_json(e: &Eigenvalue, witness: &mut Value) {
    witness["lambda"] = json!([e.lambda.0, e.lambda.1]);
    witness["lambda_im"] = e.lambda_im.map_or(Value::Null, |b| json!([b.0, b.1]));
    witness["modulus_lower"] = json!(e.modulus);
    witness["rechecked"] = json!(true);
}

/// A p the ideal run visits: the frozen spectral radius there, t, sᵢ and p.
type Visited = (f64, f64, f64, [f64; 3]);

/// Output samples of the ideal run examined for a refutation, at most.
const REFUTATION_SAMPLES: usize = 400;

/// Refutation of the file's loop (docs/theory.md section 10): the ideal run (the one
/// `theorem2.simulation` computes) visits `p(t) = (v̄(sᵢ(t)), w̄(sᵢ(t)), ω₀(t)(1 − κ1
/// e^{−κ2 t}))`; the worst frozen `M(p(t))` over its samples, if its spectral radius is
/// ≥ 1 in floating point, is re-checked by an enclosed eigenvalue (real, or a complex pair) with |λ| > 1
/// ([`unstable_eigenvalue`]). Returns the summary and the witness.
fn refute_on_run(
    cx: &Context<'_>,
    unstable: &[(usize, SampledLoop)],
) -> Result<Option<(String, Value)>, RunFailure> {
    use formation_core::dynamic_loop::DynamicLoop;
    use formation_core::quantities::PathQuantities;
    use formation_core::simulate::{simulate_loop_with, simulate_with, Sample, SimulationError};
    let p = cx.problem;
    let f = &p.formation;
    let every = (formation_core::simulate::output_count(p.simulate.t_end, p.simulate.output_step)
        / REFUTATION_SAMPLES as f64)
        .ceil()
        .max(1.0) as usize;
    // Per unstable robot, its worst visited p.
    let mut worst: Vec<Option<Visited>> = vec![None; unstable.len()];
    let mut k = 0usize;
    let mut sink = |smp: &Sample| {
        k += 1;
        if !(k - 1).is_multiple_of(every) {
            return Ok(());
        }
        let varpi = f.sync.omega0.value(smp.t) * f.sync.ramp(smp.t);
        for (w, (i, sl)) in worst.iter_mut().zip(unstable) {
            let Some(r) = smp.robots.get(*i) else { continue };
            let q = PathQuantities::from_derivatives(&f.robots[*i].path.derivatives(r.s, 2));
            let at = [q.v_bar, q.omega_bar, varpi];
            let Some(m) = sl.m_at(at) else { continue };
            let radius = m.complex_eigenvalues().iter().map(|c| c.norm()).fold(0.0f64, f64::max);
            if radius.is_finite() && w.is_none_or(|(b, ..)| radius > b) {
                *w = Some((radius, smp.t, r.s, at));
            }
        }
        Ok(())
    };
    let control = crate::control::run_control(cx.cancel());
    let run = match &p.dynamics {
        Some(dynamics) => simulate_loop_with(DynamicLoop::new(f, dynamics), &p.simulate, control, &mut sink),
        None => simulate_with(f, &p.simulate, control, &mut sink),
    };
    match run {
        Ok(_) => {}
        Err(SimulationError::Cancelled { .. }) => return Err(RunFailure::Cancelled),
        Err(e) => return Err(RunFailure::Failed(e.to_string())),
    }
    for (w, (i, sl)) in worst.iter().zip(unstable) {
        let Some((radius, t, s, at)) = *w else { continue };
        if radius < 1.0 {
            continue;
        }
        let Some(e) = unstable_eigenvalue(sl, at) else { continue };
        let robot = &f.robots[*i].name;
        let summary = format!(
            "robot {robot}: at t = {t} of the ideal run the frozen sampled loop has {}",
            eigenvalue_words(&e)
        );
        let mut witness = json!({
            "statement": "no P contracts the sampled loop at the p the ideal run visits at t: the frozen one-step map \
                          M(p) there has an eigenvalue λ (real, or a complex pair) with |λ| > 1, enclosed by Krawczyk's \
                          operator, so the linearised sampled loop is unstable wherever the path holds this p constant \
                          (a line, a circle, constant ω₀); it does not prove divergence on a path whose p varies",
            "robot": robot,
            "t": t,
            "s": s,
            "p": at,
            "frozen_radius": radius,
        });
        eigenvalue_json(&e, &mut witness);
        return Ok(Some((summary, witness)));
    }
    Ok(None)
}

/// The robust block: S over the `true_within` box (Θ̂ = Θ at every Θ of the box). First
/// the box's vertices at grid points of the p-box in floating point; an unstable frozen
/// map there is re-checked by an enclosed eigenpair (refuted) or stays evidence
/// (inconclusive); otherwise the branch and bound over the whole box.
fn robust_block(sl: &SampledLoop, robot: &str, cancel: Option<&formation_core::Cancel>) -> Value {
    let Plant::Dynamic(model) = sl.plant else { return Value::Null };
    let theta_box: Vec<Value> = model.theta.iter().map(|(a, b)| json!([a, b])).collect();
    let worst = frozen_screen(sl, &model, true);
    let Some((radius, theta, p)) = worst else {
        return json!({ "model": "true_within", "robot": robot, "theta_box": theta_box, "verdict": "inconclusive",
                       "reason": "the series for e^{FT} did not settle on the box" });
    };
    if radius >= 1.0 {
        let vertex = sl.with_plant(Plant::Dynamic(model.at_theta(theta)));
        return match unstable_eigenvalue(&vertex, p) {
            Some(e) => {
                let mut witness = json!({ "theta": theta, "p": e.p });
                eigenvalue_json(&e, &mut witness);
                json!({
                    "model": "true_within", "robot": robot, "theta_box": theta_box, "verdict": "refuted",
                    "statement": "no P serves the whole true_within box: with the true Θ below (a vertex of the box, Θ̂ = Θ) \
                                  the frozen sampled loop at p has an eigenvalue λ (real, or a complex pair) with |λ| > 1, \
                                  enclosed by Krawczyk's operator, so it is unstable wherever the path holds p constant",
                    "witness": witness,
                })
            }
            None => json!({
                "model": "true_within", "robot": robot, "theta_box": theta_box, "verdict": "inconclusive",
                "reason": format!("the frozen loop has spectral radius {radius:.6} ≥ 1 at a vertex of the box (floating point; \
                                   its enclosure by Krawczyk's operator failed, so it is not re-checked)"),
                "witness": { "theta": theta, "p": p, "radius": radius, "rechecked": false },
            }),
        };
    }
    match certify(sl, cancel) {
        Ok(r) => json!({ "model": "true_within", "robot": robot, "theta_box": theta_box, "verdict": "proved",
                         "rho": r.rho, "alpha_s": r.alpha_s, "sub_boxes": r.sub_boxes }),
        Err(e) => {
            json!({ "model": "true_within", "robot": robot, "theta_box": theta_box, "verdict": "inconclusive",
                          "reason": e.to_string() })
        }
    }
}
