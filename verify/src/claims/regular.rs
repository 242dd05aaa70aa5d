//! Claim `assumption1.regular`: Assumption 1 (4), `|ξᵢ'(s)|² ≥ ε₁ > 0` on s_range,
//! with ε₁ above an absolute floor (the tolerance `regularity`, default 1e-12, in the
//! squared units of ξ'), certified by branch and bound over interval enclosures of
//! the path (section 9).
//!
//! - **proved**: the certified lower bound of |ξ'|² over s_range exceeds the floor,
//!   from a cover of s_range by boxes on every one of which the path is smooth (C^∞;
//!   a box that is not encloses |ξ'|² by ENTIRE, so it is bisected until its parts
//!   are smooth, or blocks the proof);
//! - **refuted**: only with a witness, a point where the path is smooth and the
//!   interval enclosure of |ξ'|² (natural form, re-evaluated when the result is built)
//!   is entirely ≤ the floor. It proves `|ξ'(s)|² ≤ floor` at that s, so no ε₁ above
//!   the floor exists (a stationary point or cusp has |ξ'|² = 0 there);
//! - **inconclusive** otherwise, with the reason: a box where the path is not known to
//!   be smooth (where, and which primitive: a jump, a kink, a pole, a domain edge),
//!   or bounds that do not decide against the floor (with max/min of |ξ'|²).

use serde_json::json;

use formation_core::interval::Interval;
use formation_core::smoothness::Smoothness;

use std::cell::RefCell;

use crate::bits_map::BitsMap;
use crate::bounds::{maximise_until, minimise_until, taylor_flagged, Budget, Minimum};
use crate::cases::readable_candidates;
use crate::context::{Context, Outcome};
use crate::problem::IntervalPath;
use crate::report::Status;
use crate::rounding;
use crate::smooth::{derivatives, Rough};
use formation_core::parallel::{parallel_map, thread_count};
use formation_core::Cancel;

/// Boxes per robot and bound (min and max of |ξ'|²).
const MAX_BOXES: u64 = 20_000;

/// The natural enclosures of `g = |ξ'|²` over `s`, of `g' = 2 ξ'·ξ''` and of
/// `g'' = 2 (|ξ''|² + ξ'·ξ''')`, and the path's smoothness on `s` to order 2 (the
/// derivatives ENTIRE where it is not smooth; `g''` ENTIRE where the path is smooth
/// to order 2 but not to order 3).
///
/// At a point `g''` is ENTIRE without ξ''' being evaluated: a point is a Taylor
/// form's centre, which needs `g` and `g'` only ([`taylor_flagged`] never reads a
/// centre's highest part), or a probe of f, which needs `g`. The flag of orders 0–2
/// already covers every primitive of the path (docs/theory.md section 9).
fn speed2_parts(path: &dyn IntervalPath, s: Interval) -> ([Interval; 3], Smoothness) {
    let dot = |x: [Interval; 2], y: [Interval; 2]| x[0] * y[0] + x[1] * y[1];
    let two = Interval::point(2.0);
    if s.lo() == s.hi() {
        let mut d = [[Interval::ZERO; 2]; 3];
        let flag = derivatives(path, s, &mut d);
        return ([dot(d[1], d[1]), dot(d[1], d[2]) * two, Interval::ENTIRE], flag);
    }
    let mut d = [[Interval::ZERO; 2]; 4];
    if path.eval_interval(s, &mut d).is_smooth() {
        let g2 = (dot(d[2], d[2]) + dot(d[1], d[3])) * two;
        return ([dot(d[1], d[1]), dot(d[1], d[2]) * two, g2], Smoothness::Smooth);
    }
    let mut d = [[Interval::ZERO; 2]; 3];
    let flag = derivatives(path, s, &mut d);
    ([dot(d[1], d[1]), dot(d[1], d[2]) * two, Interval::ENTIRE], flag)
}

/// An enclosure of `|ξ'(s)|²` over `s`: natural ∩ its Taylor forms of orders 1 and 2
/// where the path is smooth on `s`, ENTIRE where it is not; and the box's smoothness
/// (the caller notes it in its `Rough`). `parts` is [`speed2_parts`] of the path.
fn speed2(parts: impl Fn(Interval) -> ([Interval; 3], Smoothness), s: Interval) -> (Interval, Smoothness) {
    let (e, flag) = taylor_flagged(s, parts);
    (if flag.is_smooth() { e } else { Interval::ENTIRE }, flag)
}

/// The re-check of a witness, independent of the branch and bound: an upper bound
/// on `|ξ'|²` over `s` from the natural enclosure, if the path is smooth on `s`.
fn recheck(path: &dyn IntervalPath, s: Interval) -> Option<f64> {
    let mut d = [[Interval::ZERO; 2]; 2];
    let flag = path.eval_interval(s, &mut d);
    let v = d[1][0].sqr() + d[1][1].sqr();
    (flag.is_smooth() && !v.is_nai()).then(|| v.hi())
}

/// One robot's verdict and evidence.
struct RobotRegularity {
    status: Status,
    min: Minimum,
    max: Minimum,
    /// Where `|ξ'|² ≤ floor` for certain (readable), with the re-checked upper bound.
    witness: Option<(f64, f64)>,
    /// The narrowest box where the path was not known to be smooth, described (the
    /// branch and bound may have refined it away; reported when not proved).
    rough: Option<String>,
}

impl RobotRegularity {
    /// `max |ξ'|² / min |ξ'|²` from the upper bounds (how ill-conditioned the path is).
    fn ratio(&self) -> f64 {
        self.max.upper / self.min.upper
    }
}

fn check_robot(
    path: &dyn IntervalPath,
    range: (f64, f64),
    floor: f64,
    cancel: Option<&Cancel>,
) -> RobotRegularity {
    check_robot_remembering(path, range, floor, cancel, true)
}

/// [`check_robot`], remembering the parts at points or not (the same verdict and
/// evidence, bit for bit: a test compares).
fn check_robot_remembering(
    path: &dyn IntervalPath,
    (lo, hi): (f64, f64),
    floor: f64,
    cancel: Option<&Cancel>,
    remember: bool,
) -> RobotRegularity {
    let rough = Rough::default();
    // A box's Taylor forms are centred at its midpoint, where the search then splits it
    // and probes f: the parts at a point are computed once (the same bits; a third
    // of the evaluations on a nearly constant |ξ'|², diamond-circle's).
    let centres: RefCell<BitsMap<u64, ([Interval; 3], Smoothness)>> = RefCell::default();
    let parts = |s: Interval| {
        if !remember || s.lo() != s.hi() {
            return speed2_parts(path, s);
        }
        let known = centres.borrow().get(&s.lo().to_bits()).copied();
        known.unwrap_or_else(|| {
            let fresh = speed2_parts(path, s);
            centres.borrow_mut().insert(s.lo().to_bits(), fresh);
            fresh
        })
    };
    // The two searches bisect the same range the same way: each box's enclosure is
    // computed once (the same enclosures bit for bit; roughness noted at every lookup).
    let seen: RefCell<BitsMap<(u64, u64), (Interval, Smoothness)>> = RefCell::default();
    let f = |s: Interval| {
        let key = (s.lo().to_bits(), s.hi().to_bits());
        let known = seen.borrow().get(&key).copied();
        let (e, flag) = known.unwrap_or_else(|| speed2(parts, s));
        if known.is_none() {
            seen.borrow_mut().insert(key, (e, flag));
        }
        rough.note(s, flag);
        e
    };
    let max = maximise_until(lo, hi, f, Budget { rel: 1e-3, abs: 0.0, max_boxes: MAX_BOXES }, cancel);
    let budget = Budget { rel: 1e-5, abs: 1e-3 * floor, max_boxes: MAX_BOXES };
    let min = minimise_until(lo, hi, f, budget, cancel);
    let rough = rough.describe();
    // A witness: the shortest decimal near the minimiser that re-checks below the floor.
    let witness = (min.upper <= floor)
        .then(|| {
            readable_candidates(min.arg)
                .filter(|s| (lo..=hi).contains(s))
                // `+ 0.0` reads −0 as 0.
                .find_map(|s| recheck(path, Interval::point(s)).filter(|&v| v <= floor).map(|v| (s + 0.0, v)))
        })
        .flatten();
    // Sound with rough boxes on the way: a box that is not smooth encloses |ξ'|² by
    // ENTIRE, so `min.lower` comes from a cover of s_range by boxes that are smooth
    // (each leaf's bound is its own or a smooth ancestor's).
    let status = if witness.is_some() {
        Status::Refuted
    } else if min.lower > floor {
        Status::Proved
    } else {
        Status::Inconclusive
    };
    RobotRegularity { status, min, max, witness, rough }
}

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>) -> Outcome {
    let p = cx.problem;
    let mut robots = Vec::new();
    let mut missing = Vec::new();
    let mut worst: Option<(f64, usize)> = None;
    let mut refuted: Option<(usize, f64, f64, Option<String>)> = None;
    let mut inconclusive = Vec::new();
    // Each robot's searches depend on its path alone: side by side, in robot order.
    let n = p.formation.robots.len();
    let checked = parallel_map(
        n,
        thread_count(n),
        || (),
        |_, i| {
            let ip = p.interval_paths.get(i).and_then(Option::as_ref);
            ip.map(|ip| check_robot(ip.as_ref(), cx.s_range, cx.tol.regularity, cx.cancel()))
        },
    );
    if cx.cancelled() {
        return Outcome::stopped();
    }
    for (i, (robot, r)) in p.formation.robots.iter().zip(checked).enumerate() {
        let Some(r) = r else {
            missing.push(robot.name.clone());
            continue;
        };
        robots.push(json!({
            "robot": robot.name,
            "status": r.status,
            "eps1_lower": r.min.lower,
            "min_upper": r.min.upper,
            "s_at_min": r.min.arg,
            "max_speed2_lower": r.max.lower,
            "max_speed2_upper": r.max.upper,
            "speed2_ratio": r.ratio(),
            "not_smooth": r.rough,
            "boxes": r.min.boxes + r.max.boxes,
            "converged": r.min.converged,
        }));
        if worst.is_none_or(|(w, _)| r.min.lower < w) {
            worst = Some((r.min.lower, i));
        }
        match (r.status, r.witness) {
            (Status::Refuted, Some((s, v))) if refuted.is_none() => {
                refuted = Some((i, s, v, r.rough.clone()))
            }
            (Status::Inconclusive, _) => {
                inconclusive.push(why_inconclusive(&robot.name, &r, cx.tol.regularity))
            }
            _ => {}
        }
    }
    let names = |i: usize| p.formation.robots[i].name.clone();
    let eps1 = worst.map(|(w, _)| w);
    let evidence = json!({
        "s_range": [cx.s_range.0, cx.s_range.1],
        "floor": cx.tol.regularity,
        "eps1": eps1,
        "worst_robot": worst.map(|(_, i)| names(i)),
        "robots": robots,
    });
    let mut out = Outcome::new(Status::Proved, evidence);
    if let Some((i, s, v, rough)) = refuted {
        let floor = cx.tol.regularity;
        out.status = Status::Refuted;
        out.summary = format!("|ξ'(s)|² ≤ {} at s = {s} ({})", rounding::up_e(v, 3), names(i));
        let rough =
            rough.map_or(String::new(), |r| format!("; nearby the path is not known to be smooth ({r})"));
        out.reason = Some(format!(
            "robot `{}`: the path is smooth at s = {s} and its interval enclosure there gives |ξ'(s)|² ≤ {}, \
             at most the floor {floor:e} (tolerance `regularity`): no ε₁ above the floor exists \
             (a stationary point, a cusp or a near-stop of the parametrisation){rough}",
            names(i),
            rounding::up_e(v, 3)
        ));
        out.counterexample = Some(json!({ "robot": names(i), "s": s, "speed2_upper": v, "floor": floor }));
    } else if !inconclusive.is_empty() || !missing.is_empty() {
        out.status = Status::Inconclusive;
        let mut why = inconclusive;
        if !missing.is_empty() {
            why.push(format!("no interval enclosure of the path of {}", missing.join(", ")));
        }
        out.reason = Some(why.join("; "));
        out.summary = match eps1.filter(|e| *e > 0.0) {
            Some(e) => {
                format!("ε₁ ≥ {}, not above the floor {:e}", rounding::down_e(e, 4), cx.tol.regularity)
            }
            None => "no certified ε₁ > 0".into(),
        };
    } else if let Some((w, i)) = worst {
        out.summary = format!("ε₁ ≥ {} ({})", rounding::down_e(w, 4), names(i));
    } else {
        out.status = Status::NotApplicable;
        out.reason = Some("the formation has no robots".into());
        out.summary = "no robots".into();
    }
    out
}

/// Why one robot's regularity is undecided: a box that is not smooth, or bounds that
/// straddle the floor (with the max/min ratio of |ξ'|²).
fn why_inconclusive(name: &str, r: &RobotRegularity, floor: f64) -> String {
    let bounds = format!(
        "min |ξ'|² ∈ [{}, {}], max |ξ'|² ≤ {} (ratio {:.3e})",
        rounding::down_e(r.min.lower, 4),
        rounding::up_e(r.min.upper, 4),
        rounding::up_e(r.max.upper, 4),
        r.ratio()
    );
    // A rough box blocks the proof only while it is a leaf (lower bound −∞).
    match r.rough.as_ref().filter(|_| r.min.lower == f64::NEG_INFINITY) {
        Some(rough) => format!(
            "robot `{name}`: the path is not known to be C¹ on {rough}, so |ξ'|² has no certified bound there \
             and no witness of |ξ'|² ≤ {floor:e} was found ({bounds})"
        ),
        None if !r.min.converged => format!(
            "robot `{name}`: the bisection budget ran out before ε₁ > {floor:e} was shown ({bounds})"
        ),
        None => format!("robot `{name}`: the bounds do not decide ε₁ against the floor {floor:e} ({bounds})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{fig4_paths, CuspPath};
    use formation_core::smoothness;

    /// `(s, eˢ)`: |ξ'|² = 1 + e²ˢ ≥ 1, smooth everywhere.
    #[derive(Debug)]
    struct ExpPath;
    impl IntervalPath for ExpPath {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            for (k, o) in out.iter_mut().enumerate() {
                *o = [
                    if k == 0 {
                        s
                    } else if k == 1 {
                        Interval::ONE
                    } else {
                        Interval::ZERO
                    },
                    s.exp(),
                ];
            }
            smoothness::entire(&[s])
        }
    }

    /// `(s, tan s)`: ξ' = (1, 1 + tan²), ξ'' = (0, 2 tan (1 + tan²)); poles at π/2 + kπ.
    #[derive(Debug)]
    struct TanPath;
    impl IntervalPath for TanPath {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            let t = s.tan();
            let d1 = Interval::ONE + t.sqr();
            let ys = [t, d1, t * d1 * 2.0];
            for (k, o) in out.iter_mut().enumerate() {
                *o = [
                    if k == 0 {
                        s
                    } else if k == 1 {
                        Interval::ONE
                    } else {
                        Interval::ZERO
                    },
                    ys[k.min(2)],
                ];
            }
            smoothness::tan(s)
        }
    }

    /// The path `((s − π) a(s) + π s, (s − π)²)` with `a = atan2(sin s, cos s)`,
    /// its derivatives by the formulas the language derives (a' = 1).
    #[derive(Debug)]
    struct KinkPath;
    impl IntervalPath for KinkPath {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            let (sn, cs) = (s.sin(), s.cos());
            let a = sn.atan2(cs);
            let u = s - Interval::PI;
            let x = [u * a + Interval::PI * s, a + u + Interval::PI, Interval::point(2.0)];
            let y = [u.sqr(), u * 2.0, Interval::point(2.0)];
            for (k, o) in out.iter_mut().enumerate() {
                *o = [x[k.min(2)], y[k.min(2)]];
            }
            smoothness::atan2(sn, cs)
        }
    }

    #[test]
    fn a_long_range_of_exp_is_proved() {
        // max |ξ'|² ≈ 1e130: a floor relative to it used to refute at s = 0.
        let r = check_robot(&ExpPath, (0.0, 150.0), 1e-12, None);
        assert_eq!(r.status, Status::Proved, "{:?}", r.min);
        assert!(r.min.lower <= 2.0 && r.min.lower > 1.99, "{:?}", r.min);
        assert!(r.ratio() > 1e100);
    }

    #[test]
    fn a_pole_is_not_a_stationary_point() {
        let r = check_robot(&TanPath, (0.0, 3.0), 1e-12, None);
        assert_eq!(r.status, Status::Inconclusive);
        assert!(r.witness.is_none());
        let rough = r.rough.clone().unwrap();
        assert!(rough.contains("tan may reach a pole"), "{rough}");
        // The box named holds the pole π/2.
        let why = why_inconclusive("r1", &r, 1e-12);
        assert!(why.contains("not known to be C¹") && why.contains("ratio"), "{why}");
        let (a, b) = bracket(&rough);
        assert!(
            a <= std::f64::consts::FRAC_PI_2 && std::f64::consts::FRAC_PI_2 <= b && b - a < 1e-6,
            "{rough}"
        );
    }

    #[test]
    fn a_kink_across_the_atan2_cut_is_not_proved() {
        // Before the smoothness flag the centred form proved ε₁ ≥ 1.03 here.
        let r = check_robot(&KinkPath, (1.0, 6.0), 1e-12, None);
        assert_ne!(r.status, Status::Proved);
        let rough = r.rough.clone().unwrap();
        assert!(rough.contains("atan2 crosses its branch cut"), "{rough}");
        let (a, b) = bracket(&rough);
        assert!(a - 1e-12 <= std::f64::consts::PI && std::f64::consts::PI <= b + 1e-12, "{rough}");
        // Where refuted, the witness lies just after π, where |ξ'|² = 8 (s − π)² is tiny.
        if let Some((s, v)) = r.witness {
            assert!(s > std::f64::consts::PI && s - std::f64::consts::PI < 1e-5 && v <= 1e-12, "{s} {v}");
            assert!(recheck(&KinkPath, Interval::point(s)).is_some_and(|u| u <= 1e-12));
        }
    }

    /// `[a, b]` of a description `s ∈ [a, b]: …` (or `s = a: …`).
    fn bracket(d: &str) -> (f64, f64) {
        if let Some(p) = d.strip_prefix("s = ") {
            let a = p.split_once(':').unwrap().0.parse().unwrap();
            return (a, a);
        }
        let inner = d.split_once('[').unwrap().1.split_once(']').unwrap().0;
        let (a, b) = inner.split_once(", ").unwrap();
        (a.parse().unwrap(), b.parse().unwrap())
    }

    #[test]
    fn cusp_is_refuted_at_zero() {
        let r = check_robot(&CuspPath, (-2.0, 155.6), 1e-12, None);
        assert_eq!(r.status, Status::Refuted);
        assert_eq!(r.witness.map(|w| w.0), Some(0.0));
    }

    /// The parts remembered at points change nothing: the same brackets, arguments,
    /// box counts, witnesses and rough boxes as computing every one afresh.
    #[test]
    fn remembering_the_centres_changes_no_bound() {
        let fig4 = fig4_paths();
        // The example the memo is for: body-frame offsets round a circle, |ξ'|² constant.
        let text = include_str!("../../../examples/diamond-circle.formation");
        let compiled = formation_dsl::compile("diamond-circle.formation", text).expect("compiles");
        let scenario = compiled.scenario();
        let diamond: Vec<_> = scenario
            .formation()
            .robots
            .iter()
            .map(|r| crate::problem::enclosure_of(&r.path).expect("an enclosure"))
            .collect();
        let mut cases: Vec<(&dyn IntervalPath, (f64, f64))> = vec![
            (&ExpPath, (0.0, 150.0)),
            (&TanPath, (0.0, 3.0)),
            (&KinkPath, (1.0, 6.0)),
            (&CuspPath, (-2.0, 155.6)),
            (&fig4[0], (2.0, 155.6)),
            (&fig4[2], (2.0, 155.6)),
        ];
        cases.extend(diamond.iter().map(|p| (p.as_ref(), (0.0, 270.0))));
        for (path, range) in cases {
            let fresh = check_robot_remembering(path, range, 1e-12, None, false);
            let kept = check_robot(path, range, 1e-12, None);
            assert_eq!((kept.status, kept.min, kept.max), (fresh.status, fresh.min, fresh.max), "{path:?}");
            assert_eq!((kept.witness, &kept.rough), (fresh.witness, &fresh.rough), "{path:?}");
            // Bit for bit, not only equal as floats.
            for (a, b) in [(kept.min.lower, fresh.min.lower), (kept.max.upper, fresh.max.upper)] {
                assert_eq!(a.to_bits(), b.to_bits(), "{path:?}");
            }
        }
    }

    #[test]
    fn fig4_paths_are_regular() {
        for p in fig4_paths() {
            let r = check_robot(&p, (2.0, 155.6), 1e-12, None);
            assert_eq!(r.status, Status::Proved);
            // |ξ'|² = 0.01 + 0.0025 sin²(0.1 s) ≥ 0.01, attained at s = 10π k.
            assert!(r.min.lower <= 0.01 && r.min.lower > 0.0099, "{:?}", r.min);
        }
    }
}
