//! The safety filter's claims (docs/theory.md section 11), on files with a
//! `safety { ... }` block (`not_applicable` without one):
//!
//! - `safety.formation_safe`: the look-ahead points of the desired formation,
//!   `ξ̃ᵢ = ξᵢ + λ ξᵢ'/|ξᵢ'|`, keep every barrier positive over `s_range` (pairs at
//!   equal s), by branch and bound as `formation.sanity`;
//! - `safety.feasible`: on the safe set the QP is feasible (fact 1): u = 0 is;
//! - `safety.invariance`: the exact filter keeps the safe set forward invariant from
//!   the file's starts (facts 2 and 3), premises checked in interval arithmetic;
//! - `safety.convergence`: a simulation verdict, never `proved`: the filtered runs
//!   from the file's start and from random starts reach the formation.

use serde_json::{json, Value};

use formation_core::bounds::{minimise_above, Budget, Minimum};
use formation_core::interval::Interval;
use formation_core::parallel::{parallel_map, thread_count};
use formation_core::plant::{simulate_sampled_filtered_with, PlantOptions};
use formation_core::random::Xoshiro256;
use formation_core::safety::barrier::{violations, BarrierKind, Timing};
use formation_core::safety::filter::SafetyFilter;
use formation_core::safety::{FilterStats, FilteredLoop, Obstacle, SafetySpec, TOLERANCE};
use formation_core::simulate::{simulate_loop_with, Sample, SimulationError};
use formation_core::{Formation, Pose};

use crate::context::{Context, Outcome};
use crate::problem::IntervalPath;
use crate::report::Status;
use crate::rounding;
use crate::smooth::derivatives;

/// The outcome of a claim on a file without a filter.
fn not_applicable() -> Outcome {
    let mut out = Outcome::new(Status::NotApplicable, json!({}));
    out.summary = "no safety filter".into();
    out.reason = Some("the file has no `safety { ... }` block".into());
    out
}

/// The filter's timing in this file.
fn timing(cx: &Context<'_>) -> Timing {
    match cx.problem.sampled {
        Some(sc) => Timing::Sampled { period: sc.period },
        None => Timing::Continuous,
    }
}

/// A barrier in words.
fn barrier_name(f: &Formation, spec: &SafetySpec, kind: BarrierKind) -> String {
    match kind {
        BarrierKind::Pair(i, j) => format!("`{}`–`{}`", f.robots[i].name, f.robots[j].name),
        BarrierKind::Obstacle(i, o) => match spec.obstacles[o] {
            Obstacle::Circle { centre, radius } => {
                format!(
                    "`{}` and circle {o} (centre ({}, {}), radius {radius})",
                    f.robots[i].name, centre.x, centre.y
                )
            }
            Obstacle::Wall { point, normal } => format!(
                "`{}` and wall {o} (through ({}, {}), normal ({}, {}))",
                f.robots[i].name, point.x, point.y, normal.x, normal.y
            ),
        },
    }
}

/// The look-ahead point of the desired position, `ξ + λ ξ'/|ξ'|`, over `s`.
fn desired_lookahead(path: &dyn IntervalPath, s: Interval, lambda: f64) -> [Interval; 2] {
    let mut d = [[Interval::ZERO; 2]; 2];
    // Where the path is not smooth the derivative comes back ENTIRE: still sound.
    let _ = derivatives(path, s, &mut d);
    let speed = (d[1][0].sqr() + d[1][1].sqr()).sqrt();
    [d[0][0] + d[1][0] / speed * lambda, d[0][1] + d[1][1] / speed * lambda]
}

/// h of barrier `kind` between the desired look-ahead points at s (an enclosure).
fn desired_h(cx: &Context<'_>, spec: &SafetySpec, kind: BarrierKind, s: Interval) -> Interval {
    let paths = &cx.problem.interval_paths;
    let lambda = spec.lookahead;
    let at = |i: usize| paths[i].as_ref().map(|p| desired_lookahead(p.as_ref(), s, lambda));
    let nai = Interval::ENTIRE;
    match kind {
        BarrierKind::Pair(i, j) => match (at(i), at(j)) {
            (Some(a), Some(b)) => {
                let big_r = Interval::point(spec.outer_radius());
                (a[0] - b[0]).sqr() + (a[1] - b[1]).sqr() - big_r.sqr()
            }
            _ => nai,
        },
        BarrierKind::Obstacle(i, o) => match at(i) {
            None => nai,
            Some(a) => match spec.obstacles[o] {
                Obstacle::Circle { centre, radius } => {
                    let keep = Interval::point(radius)
                        + Interval::point(spec.radius) / 2.0
                        + Interval::point(lambda);
                    (a[0] - centre.x).sqr() + (a[1] - centre.y).sqr() - keep.sqr()
                }
                Obstacle::Wall { point, normal } => {
                    (a[0] - point.x) * normal.x + (a[1] - point.y) * normal.y
                        - Interval::point(spec.radius) / 2.0
                        - Interval::point(lambda)
                }
            },
        },
    }
}

/// Every barrier of the file: pairs, then robot–obstacle.
fn barriers(n: usize, spec: &SafetySpec) -> Vec<BarrierKind> {
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            out.push(BarrierKind::Pair(i, j));
        }
    }
    for i in 0..n {
        for o in 0..spec.obstacles.len() {
            out.push(BarrierKind::Obstacle(i, o));
        }
    }
    out
}

/// `safety.formation_safe`.
pub(crate) fn formation_safe(cx: &Context<'_>) -> Outcome {
    let Some(spec) = &cx.problem.safety else { return not_applicable() };
    let f = &cx.problem.formation;
    let (lo, hi) = cx.s_range;
    let budget = Budget { rel: 1e-4, abs: 1e-18, max_boxes: 50_000 };
    let mut worst: Option<(Minimum, BarrierKind)> = None;
    let mut all_proved = true;
    let mut refuted: Option<(BarrierKind, f64, f64)> = None;
    for kind in barriers(f.robots.len(), spec) {
        // Proved positive once every box's lower end is positive.
        let m =
            minimise_above(lo, hi, |s| desired_h(cx, spec, kind, s), budget, f64::MIN_POSITIVE, cx.cancel());
        if cx.cancelled() {
            return Outcome::stopped();
        }
        all_proved &= m.lower > 0.0;
        // The witness, re-checked by a point evaluation of its own.
        let at = desired_h(cx, spec, kind, Interval::point(m.arg));
        if !at.is_nai() && at.hi() < 0.0 && refuted.is_none() {
            refuted = Some((kind, m.arg, at.hi()));
        }
        if worst.as_ref().is_none_or(|(w, _)| m.upper < w.upper) {
            worst = Some((m, kind));
        }
    }
    let mut out = Outcome::new(Status::Proved, json!({}));
    out.evidence = json!({
        "s_range": [lo, hi],
        "outer_radius": spec.outer_radius(),
        "lookahead": spec.lookahead,
        "closest": worst.as_ref().map(|(m, k)| json!({
            "barrier": barrier_name(f, spec, *k),
            "h_lower": crate::context::finite(m.lower),
            "h_upper": crate::context::finite(m.upper),
            "s": m.arg,
            "boxes": m.boxes,
        })),
    });
    if let Some((kind, s, h)) = refuted {
        out.status = Status::Refuted;
        out.summary =
            format!("{} violates its barrier at s = {s:.6} (h ≤ {h:.4e})", barrier_name(f, spec, kind));
        out.reason = Some(format!(
            "the desired formation's look-ahead points break barrier {} at s = {s}: h ≤ {h:.6e} < 0 (re-checked at the point), so the filter must hold the robots off their paths there",
            barrier_name(f, spec, kind)
        ));
        out.counterexample = Some(json!({ "barrier": barrier_name(f, spec, kind), "s": s, "h_upper": h }));
    } else if all_proved {
        let (m, k) = worst
            .as_ref()
            .map(|(m, k)| (m.lower, barrier_name(f, spec, *k)))
            .unwrap_or((f64::INFINITY, "none".into()));
        out.summary = format!(
            "every barrier of the desired formation positive on s_range (closest {k}, h ≥ {})",
            rounding::down_e(m, 4)
        );
    } else {
        out.status = Status::Inconclusive;
        out.summary = "some barrier not bracketed above 0".into();
        out.reason = Some(
            "the branch and bound did not prove every barrier of the desired look-ahead points positive within its budget (or a path has no enclosure)"
                .into(),
        );
    }
    out
}

/// `safety.feasible`.
pub(crate) fn feasible(cx: &Context<'_>) -> Outcome {
    let Some(spec) = &cx.problem.safety else { return not_applicable() };
    let t = timing(cx);
    let g = t.effective_gain(spec.gain);
    let f = &cx.problem.formation;
    let limits: Vec<Value> = f
        .robots
        .iter()
        .map(|r| json!({ "robot": r.name, "v_max": r.limits.v_max, "omega_max": r.limits.omega_max }))
        .collect();
    let mut out = Outcome::new(
        Status::Proved,
        json!({
            "effective_gain": g,
            "tolerance": TOLERANCE,
            "safe_set": format!("every h ≥ ε/g = {:e}", TOLERANCE / g),
            "limits": limits,
            "sampled": matches!(t, Timing::Sampled { .. }),
        }),
    );
    // The premises of fact 1: g > 0 and limits that contain 0 (validated: positive),
    // so u = 0 meets ḣ(u) − Σcᵢ|ωᵢ| = 0 ≥ −g h + ε wherever h ≥ ε/g.
    let positive = g > 0.0 && g.is_finite();
    let limits_ok = f
        .robots
        .iter()
        .all(|r| r.limits.v_max.is_none_or(|m| m > 0.0) && r.limits.omega_max.is_none_or(|m| m > 0.0));
    let noise = cx.problem.sampled.and_then(|s| s.noise).is_some_and(|(a, b)| a > 0.0 || b > 0.0);
    if !(positive && limits_ok) {
        out.status = Status::Inconclusive;
        out.reason = Some("the gain or a limit is not positive".into());
    } else if noise {
        out.status = Status::Inconclusive;
        out.summary = "measurement noise".into();
        out.reason = Some(
            "with measurement noise the filter acts on a noisy prediction, which may lie outside the safe set while the robots are inside it"
                .into(),
        );
    } else {
        out.summary = format!("u = 0 is feasible wherever every h ≥ ε/g = {:.1e}", TOLERANCE / g);
    }
    out
}

/// What a filtered run showed.
#[derive(Debug, Default)]
struct RunShown {
    min_h: (f64, f64),
    min_d: (f64, f64),
    fallback_samples: u64,
    active_samples: u64,
    samples: u64,
    stats: Option<FilterStats>,
    /// (robot, t): the first robot stopped by the filter for ≥ 1 s while its law asks to move.
    deadlock: Option<(usize, f64)>,
    /// Per robot the largest of |x_e|, |y_e|, |θ_e|, |sᵢ − s₀| at the last sample.
    final_errors: Vec<f64>,
    t_end: f64,
}

/// |u| below this while the law asks for more than [`MOVING`] counts as stopped.
const STOPPED: f64 = 1e-6;
/// A nominal |u⁰| above this is a robot that is asked to move.
const MOVING: f64 = 1e-3;
/// How long a stop must last to be a deadlock (s).
const DEADLOCK: f64 = 1.0;

/// The filtered run of `f` (its own starts), watched.
fn filtered_run(cx: &Context<'_>, f: &Formation, spec: &SafetySpec) -> Result<RunShown, String> {
    let settings = &cx.problem.simulate;
    let n = f.robots.len();
    let mut shown = RunShown {
        min_h: (f64::INFINITY, 0.0),
        min_d: (f64::INFINITY, 0.0),
        final_errors: vec![0.0; n],
        ..RunShown::default()
    };
    let mut stopped_since: Vec<Option<f64>> = vec![None; n];
    let mut sink = |s: &Sample| {
        shown.samples += 1;
        shown.t_end = s.t;
        if let Some(fs) = s.safety {
            if fs.h_min < shown.min_h.0 {
                shown.min_h = (fs.h_min, s.t);
            }
            if fs.d_min < shown.min_d.0 {
                shown.min_d = (fs.d_min, s.t);
            }
            shown.fallback_samples += u64::from(fs.fallback);
            shown.active_samples += u64::from(fs.active);
            for (i, r) in s.robots.iter().enumerate() {
                let stopped =
                    fs.active == 1 && r.v.hypot(r.omega) <= STOPPED && r.v_cmd.hypot(r.omega_cmd) > MOVING;
                match (stopped, stopped_since[i]) {
                    (true, None) => stopped_since[i] = Some(s.t),
                    (true, Some(t0)) if s.t - t0 >= DEADLOCK && shown.deadlock.is_none() => {
                        shown.deadlock = Some((i, t0))
                    }
                    (false, _) => stopped_since[i] = None,
                    _ => {}
                }
            }
        }
        for (k, r) in s.robots.iter().enumerate() {
            shown.final_errors[k] = r.xe.abs().max(r.ye.abs()).max(r.thetae.abs()).max((r.s - s.s0).abs());
        }
        Ok(())
    };
    let control = crate::control::run_control(cx.cancel());
    let stats = match cx.problem.sampled {
        Some(sc) => {
            let options = PlantOptions { saturate: true, sampled: Some(sc) };
            simulate_sampled_filtered_with(f, settings, &options, spec, control, &mut sink).map(|p| p.safety)
        }
        None => {
            let mut lp = FilteredLoop::new(f, spec).map_err(|e| e.to_string())?;
            simulate_loop_with(&mut lp, settings, control, &mut sink).map(|_| Some(lp.filter_stats().clone()))
        }
    };
    match stats {
        Ok(st) => {
            shown.stats = st;
            Ok(shown)
        }
        Err(SimulationError::Cancelled { .. }) => Err("cancelled".into()),
        Err(e) => Err(format!("the filtered simulation failed: {e}")),
    }
}

/// The run's evidence as JSON.
fn run_evidence(r: &RunShown) -> Value {
    json!({
        "samples": r.samples,
        "min_h": crate::context::finite(r.min_h.0),
        "t_of_min_h": r.min_h.1,
        "min_centre_distance": crate::context::finite(r.min_d.0),
        "t_of_min_centre_distance": r.min_d.1,
        "active_samples": r.active_samples,
        "fallback_samples": r.fallback_samples,
        "filter": r.stats,
    })
}

/// h of barrier `kind` at the start poses, in interval arithmetic.
fn start_h(spec: &SafetySpec, poses: &[Pose], kind: BarrierKind) -> Interval {
    let lambda = Interval::point(spec.lookahead);
    let la = |p: Pose| {
        let th = Interval::point(p.theta);
        [Interval::point(p.x) + lambda * th.cos(), Interval::point(p.y) + lambda * th.sin()]
    };
    match kind {
        BarrierKind::Pair(i, j) => {
            let (a, b) = (la(poses[i]), la(poses[j]));
            let big_r = Interval::point(spec.radius) + lambda * 2.0;
            (a[0] - b[0]).sqr() + (a[1] - b[1]).sqr() - big_r.sqr()
        }
        BarrierKind::Obstacle(i, o) => {
            let a = la(poses[i]);
            let half = Interval::point(spec.radius) / 2.0;
            match spec.obstacles[o] {
                Obstacle::Circle { centre, radius } => {
                    let keep = Interval::point(radius) + half + lambda;
                    (a[0] - centre.x).sqr() + (a[1] - centre.y).sqr() - keep.sqr()
                }
                Obstacle::Wall { point, normal } => {
                    (a[0] - point.x) * normal.x + (a[1] - point.y) * normal.y - half - lambda
                }
            }
        }
    }
}

/// `safety.invariance`.
pub(crate) fn invariance(cx: &Context<'_>) -> Outcome {
    let Some(spec) = &cx.problem.safety else { return not_applicable() };
    let f = &cx.problem.formation;
    let t = timing(cx);
    let g = t.effective_gain(spec.gain);
    // The safe set of the enforced conditions: h ≥ ε/g, the floor rounded up.
    let floor = (Interval::point(TOLERANCE) / Interval::point(g)).hi();
    let poses: Vec<Pose> = f.robots.iter().map(|r| r.start).collect();
    let mut lowest: Option<(BarrierKind, f64)> = None;
    for kind in barriers(f.robots.len(), spec) {
        let h = start_h(spec, &poses, kind);
        let lo = if h.is_nai() { f64::NEG_INFINITY } else { h.lo() };
        if lowest.is_none_or(|(_, l)| lo < l) {
            lowest = Some((kind, lo));
        }
    }
    let starts_in = lowest.is_none_or(|(_, l)| l >= floor);
    let limits: Vec<_> = f.robots.iter().map(|r| r.limits).collect();
    let names: Vec<&str> = f.robots.iter().map(|r| r.name.as_str()).collect();
    let filter = SafetyFilter::new(spec, t, &limits, &names);
    let (sensing, exact) = filter.as_ref().map_or((f64::NAN, false), |fl| (fl.sensing(), fl.is_exact()));
    let noise = cx.problem.sampled.and_then(|s| s.noise).is_some_and(|(a, b)| a > 0.0 || b > 0.0);
    let run = filtered_run(cx, f, spec);
    if cx.cancelled() {
        return Outcome::stopped();
    }
    let mut evidence = json!({
        "timing": match t { Timing::Continuous => "continuous".to_string(), Timing::Sampled { period } => format!("sampled, T = {period}") },
        "effective_gain": g,
        "safe_set_floor": floor,
        "lowest_start_barrier": lowest.map(|(k, l)| json!({ "barrier": barrier_name(f, spec, k), "h_lower": crate::context::finite(l) })),
        "sensing_distance": crate::context::finite(sensing),
        "exact_filter": exact,
    });
    match &run {
        Ok(r) => evidence["run"] = run_evidence(r),
        Err(e) => evidence["run"] = json!({ "error": e }),
    }
    let mut out = Outcome::new(Status::Proved, evidence);
    if !starts_in {
        out.status = Status::Inconclusive;
        out.summary = "a start is not certified inside the safe set".into();
        out.reason = Some(format!(
            "the start's barrier {} is not certified ≥ ε/g = {floor:e} in interval arithmetic",
            lowest.map(|(k, _)| barrier_name(f, spec, k)).unwrap_or_default()
        ));
        return out;
    }
    if filter.is_err() || noise {
        out.status = Status::Inconclusive;
        out.summary =
            if noise { "measurement noise".into() } else { "the sampled filter needs limits".into() };
        out.reason = Some(if noise {
            "with measurement noise the prediction of the sampled filter is not the state: nothing is proved"
                .into()
        } else {
            "the sampled condition (fact 3) bounds the look-ahead speed by the limits, which are missing"
                .into()
        });
        return out;
    }
    if exact {
        out.summary = match t {
            Timing::Continuous => {
                "the exact continuous filter keeps every h ≥ ε/g from the file's starts (comparison lemma)"
                    .into()
            }
            Timing::Sampled { .. } => {
                "the exact sampled filter keeps every h ≥ 0 at all times from the file's starts (fact 3)"
                    .into()
            }
        };
        return out;
    }
    // A local filter (sensing below D*): the run is all there is.
    out.warnings.push(format!(
        "sensing = {sensing} is below the proved distance: a local filter, whose invariance is not proved"
    ));
    match run {
        Ok(r) if r.min_h.0 >= 0.0 => {
            out.status = Status::Held;
            out.summary = format!("the local filter's run kept every h ≥ {}", rounding::down_e(r.min_h.0, 4));
        }
        Ok(r) => {
            out.status = Status::Refuted;
            out.summary =
                format!("the local filter's run reached h = {:.4e} at t = {}", r.min_h.0, r.min_h.1);
            out.reason = Some("a barrier beyond the sensing distance became active".into());
            out.counterexample = Some(json!({ "t": r.min_h.1, "h": r.min_h.0 }));
        }
        Err(e) => {
            out.status = Status::Inconclusive;
            out.reason = Some(e);
        }
    }
    out
}

/// Robot poses of one random start: each robot with a start box drawn uniformly in
/// it, the others at their file start.
fn random_start(cx: &Context<'_>, rng: &mut Xoshiro256) -> Vec<Pose> {
    let f = &cx.problem.formation;
    f.robots
        .iter()
        .zip(&cx.problem.start_boxes)
        .map(|(r, b)| match b {
            Some(b) => {
                let mut draw = |(lo, hi): (f64, f64)| lo + (hi - lo) * rng.uniform();
                Pose { x: draw(b[0]), y: draw(b[1]), theta: draw(b[2]) }
            }
            None => r.start,
        })
        .collect()
}

/// Why a run did not converge, if it did not.
fn failure(r: &RunShown, f: &Formation, tol: f64) -> Option<String> {
    if let Some((i, t)) = r.deadlock {
        return Some(format!(
            "deadlock: filter active with |u| ≤ {STOPPED:e} for ≥ {DEADLOCK} s at t = {t:.3} (robot `{}` stopped while its law asks it to move)",
            f.robots[i].name
        ));
    }
    let worst = r.final_errors.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    worst.1.partial_cmp(&tol).is_none_or(|o| o.is_gt()).then(|| {
        format!(
            "not converged by t_end = {}: robot `{}` has max(|x_e|, |y_e|, |θ_e|, |sᵢ − s₀|) = {:.4e} > {tol}",
            r.t_end,
            f.robots[worst.0].name,
            worst.1
        )
    })
}

/// The formation `f` with its robots started at `poses`.
fn started_at(f: &Formation, poses: &[Pose]) -> Formation {
    let mut fk = f.clone();
    for (r, p) in fk.robots.iter_mut().zip(poses) {
        r.start = *p;
    }
    fk
}

/// `safety.convergence`.
pub(crate) fn convergence(cx: &Context<'_>) -> Outcome {
    let Some(spec) = &cx.problem.safety else { return not_applicable() };
    let f = &cx.problem.formation;
    let t = timing(cx);
    let tol = cx.tol.converged;
    let m = cx.problem.settings.safety_samples;
    let has_boxes = cx.problem.start_boxes.iter().any(Option::is_some);
    // Seeded from verify's seed, apart from the other claims' streams.
    let mut rng = Xoshiro256::seed_from(cx.seed ^ 0x5AFE_5AFE_5AFE_5AFE);
    let mut starts = vec![f.robots.iter().map(|r| r.start).collect::<Vec<_>>()];
    let mut rejected = 0u64;
    if has_boxes {
        let mut attempts = 0;
        while (starts.len() as u64) < m + 1 && attempts < 20 * (m + 1) {
            attempts += 1;
            let poses = random_start(cx, &mut rng);
            if violations(spec, t, &poses).is_empty() {
                starts.push(poses);
            } else {
                rejected += 1;
            }
        }
    }
    let mut runs = Vec::new();
    let mut failed: Option<(usize, String)> = None;
    // The runs are independent: side by side, read in start order (the first failure
    // is the same whatever the thread count).
    let n = starts.len();
    let shown =
        parallel_map(n, thread_count(n), || (), |_, k| filtered_run(cx, &started_at(f, &starts[k]), spec));
    for (k, shown) in shown.into_iter().enumerate() {
        let shown = match shown {
            Ok(s) => s,
            Err(e) => {
                if cx.cancelled() {
                    return Outcome::stopped();
                }
                let mut out = Outcome::new(Status::Inconclusive, json!({ "start": k }));
                out.summary = "a filtered run failed".into();
                out.reason = Some(e);
                return out;
            }
        };
        let why = failure(&shown, f, tol);
        runs.push(json!({
            "start": k,
            "converged": why.is_none(),
            "max_final_error": shown.final_errors.iter().copied().fold(0.0, f64::max),
            "min_centre_distance": crate::context::finite(shown.min_d.0),
            "fallback_samples": shown.fallback_samples,
        }));
        if let (Some(w), None) = (why, &failed) {
            failed = Some((k, w));
        }
    }
    let evidence = json!({
        "starts": starts.len(),
        "random_starts": starts.len() - 1,
        "rejected_outside_safe_set": rejected,
        "tolerance": tol,
        "seed": cx.seed,
        "runs": runs,
    });
    let mut out = Outcome::new(Status::Held, evidence);
    if !has_boxes {
        out.warnings.push("no start_box: only the file's own start was run".into());
    }
    match failed {
        None => {
            out.summary = format!("{} filtered runs reached the formation within {tol}", starts.len());
        }
        Some((k, why)) => {
            // Re-checked: the same start run again (deterministic) must fail the same way.
            let again =
                filtered_run(cx, &started_at(f, &starts[k]), spec).ok().and_then(|r| failure(&r, f, tol));
            if again.as_deref() != Some(why.as_str()) {
                out.status = Status::Inconclusive;
                out.reason = Some(format!("start {k} failed once ({why}) but not when run again"));
                return out;
            }
            out.status = Status::Refuted;
            out.summary = why.clone();
            out.reason = Some(format!("{why} (start {k}; `simulate` with these starts replays it)"));
            let poses: Vec<Value> = f
                .robots
                .iter()
                .zip(&starts[k])
                .map(|(r, p)| json!({ "robot": r.name, "x": p.x, "y": p.y, "theta": p.theta }))
                .collect();
            out.counterexample = Some(json!({ "start": k, "starts": poses, "reason": why }));
        }
    }
    out
}
