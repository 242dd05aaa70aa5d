//! Claim `formation.sanity`: no two robots start at the same position, and, with
//! `limits { safety_radius }`, no two desired positions at equal s come closer than
//! it. The closest approach of desired positions at equal s is evidence either way
//! (paths may cross at different s, which is fine).

use std::cell::RefCell;

use serde_json::json;

use formation_core::interval::Interval;

use formation_core::smoothness::Smoothness;

use crate::bits_map::BitsMap;
use crate::bounds::{minimise_above, taylor_flagged, Budget, Minimum};
use crate::context::{Context, Outcome};
use crate::problem::IntervalPath;
use crate::report::Status;
use crate::smooth::{derivatives, Rough};

/// Grid points per pair when a path has no enclosure.
const GRID: usize = 10_000;

/// The branch and bound of one pair's closest approach.
const PAIR_BUDGET: Budget = Budget { rel: 5e-5, abs: 1e-18, max_boxes: 50_000 };

/// Entries of a [`PathMemo`] at most (about 150 bytes each: 22 MB).
const MEMO_ENTRIES: usize = 150_000;

/// One robot's path derivatives 0–3 over a box, with its smoothness there.
type PathBox = ([[Interval; 2]; 4], Smoothness);

/// Each robot's path derivatives by box, shared by the pairs: every pair's branch and
/// bound bisects the same s-range the same way, so a robot's boxes recur across its
/// pairs. The same enclosures as computed afresh, bit for bit (a test compares); at
/// most `capacity` entries are kept.
struct PathMemo {
    seen: RefCell<BitsMap<(usize, u64, u64), PathBox>>,
    capacity: usize,
}

impl PathMemo {
    fn new(capacity: usize) -> Self {
        PathMemo { seen: RefCell::default(), capacity }
    }

    /// Robot `robot`'s path `path` over `s`, as [`derivatives`] encloses it.
    fn derivatives(&self, (robot, path): Robot<'_>, s: Interval) -> PathBox {
        let key = (robot, s.lo().to_bits(), s.hi().to_bits());
        if let Some(known) = self.seen.borrow().get(&key) {
            return *known;
        }
        let mut out = [[Interval::ENTIRE; 2]; 4];
        // At a point (a Taylor form's centre, or a probe) the third derivative is not
        // used (`taylor_flagged` never reads a centre's highest part): ENTIRE there.
        let orders = if s.lo() == s.hi() { 3 } else { 4 };
        let flag = derivatives(path, s, &mut out[..orders]);
        let mut seen = self.seen.borrow_mut();
        if seen.len() < self.capacity {
            seen.insert(key, (out, flag));
        }
        (out, flag)
    }
}

/// A robot's index and its path.
type Robot<'a> = (usize, &'a dyn IntervalPath);

/// Natural enclosures of `g = |d|²`, `d = ξᵢ(s) − ξⱼ(s)`, and of its derivatives
/// `g' = 2 d·d'`, `g'' = 2 (d'·d' + d·d'')`, `g''' = 2 (3 d'·d'' + d·d''')` over `s`,
/// and whether both paths are smooth there (the derivatives ENTIRE where they are not).
fn gap2_parts(memo: &PathMemo, a: Robot<'_>, b: Robot<'_>, s: Interval) -> ([Interval; 4], Smoothness) {
    let ((pa, fa), (pb, fb)) = (memo.derivatives(a, s), memo.derivatives(b, s));
    let flag = fa.and(fb);
    let d: [[Interval; 2]; 4] = std::array::from_fn(|k| [pa[k][0] - pb[k][0], pa[k][1] - pb[k][1]]);
    let dot = |x: [Interval; 2], y: [Interval; 2]| x[0] * y[0] + x[1] * y[1];
    let sq = |x: [Interval; 2]| x[0].sqr() + x[1].sqr();
    let two = Interval::point(2.0);
    (
        [
            sq(d[0]),
            dot(d[0], d[1]) * two,
            (sq(d[1]) + dot(d[0], d[2])) * two,
            (dot(d[1], d[2]) * Interval::point(3.0) + dot(d[0], d[3])) * two,
        ],
        flag,
    )
}

/// `|ξᵢ(s) − ξⱼ(s)|²`, enclosed: natural ∩ the Taylor forms of orders 1 to 3 where
/// both paths are smooth on `s`, the natural form alone where not (recorded in
/// `rough`: the distance itself needs no derivative, so such a box is still bounded).
fn gap2(memo: &PathMemo, a: Robot<'_>, b: Robot<'_>, s: Interval, rough: &Rough) -> Interval {
    let (e, flag) = taylor_flagged(s, |x| gap2_parts(memo, a, b, x));
    rough.note(s, flag);
    e
}

/// The re-check of a refutation, independent of the branch and bound: an upper
/// bound on `|ξᵢ(s) − ξⱼ(s)|²` at the point `s` from the natural enclosure.
fn gap2_at(a: &dyn IntervalPath, b: &dyn IntervalPath, s: f64) -> f64 {
    let (mut pa, mut pb) = ([[Interval::ZERO; 2]; 1], [[Interval::ZERO; 2]; 1]);
    // Order 0 only: a distance needs no smoothness.
    let _ = (a.eval_interval(Interval::point(s), &mut pa), b.eval_interval(Interval::point(s), &mut pb));
    let d = (pa[0][0] - pb[0][0]).sqr() + (pa[0][1] - pb[0][1]).sqr();
    if d.is_nai() {
        f64::INFINITY
    } else {
        d.hi()
    }
}

/// s-boxes of the coarse test that clears most pairs before any branch and bound
/// (ring-100: 200 of 4,950 pairs left, against 300 with 64 boxes; 256 boxes leave
/// 100, but their enclosures cost what the pairs saved).
const COARSE_BOXES: usize = 128;
/// Robots from which the coarse test runs: below, the branch and bound of the few
/// pairs costs less than the robots' coarse enclosures (diamond-circle, 4 robots:
/// 77 ms with the test, 75 without).
const COARSE_ROBOTS: usize = 10;

/// Each robot's desired position enclosed (natural form, order 0: a position needs
/// no smoothness) over [`COARSE_BOXES`] equal boxes covering the s-range exactly;
/// `None` for a path without an enclosure.
fn coarse_positions(cx: &Context<'_>) -> Vec<Option<Vec<[Interval; 2]>>> {
    let (lo, hi) = cx.s_range;
    let edge =
        |k: usize| if k == COARSE_BOXES { hi } else { lo + (hi - lo) * k as f64 / COARSE_BOXES as f64 };
    cx.problem
        .interval_paths
        .iter()
        .map(|p| {
            let p = p.as_ref()?;
            Some(
                (0..COARSE_BOXES)
                    .map(|k| {
                        let mut out = [[Interval::ZERO; 2]; 1];
                        let _ = p.eval_interval(Interval::new(edge(k), edge(k + 1)), &mut out);
                        out[0]
                    })
                    .collect(),
            )
        })
        .collect()
}

/// A lower bound on `min_s |ξᵢ(s) − ξⱼ(s)|²` from the coarse boxes (−∞ where a box's
/// enclosure is NaI).
fn coarse_gap2_lower(a: &[[Interval; 2]], b: &[[Interval; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            let d = (p[0] - q[0]).sqr() + (p[1] - q[1]).sqr();
            if d.is_nai() {
                f64::NEG_INFINITY
            } else {
                d.lo()
            }
        })
        .fold(f64::INFINITY, f64::min)
}

/// Closest approach of one pair: squared distance bracketed, and where. The branch and
/// bound stops once the pair is proved no closer than `cutoff` (the closest pair so
/// far): its bracket then only says so, which is all the claim needs of it.
fn closest(cx: &Context<'_>, memo: &PathMemo, i: usize, j: usize, cutoff: f64) -> (Minimum, bool) {
    let p = cx.problem;
    let (lo, hi) = cx.s_range;
    if let (Some(a), Some(b)) = (&p.interval_paths[i], &p.interval_paths[j]) {
        let rough = Rough::default();
        let gap = |s| gap2(memo, (i, a.as_ref()), (j, b.as_ref()), s, &rough);
        let mut m = minimise_above(lo, hi, gap, PAIR_BUDGET, cutoff, cx.cancel());
        // The upper bound is a refutation's witness: re-checked at its point, by itself.
        m.upper = gap2_at(a.as_ref(), b.as_ref(), m.arg);
        return (m, true);
    }
    let (pa, pb) = (&p.formation.robots[i].path, &p.formation.robots[j].path);
    let mut best = (f64::INFINITY, lo);
    for k in 0..=GRID {
        let s = lo + (hi - lo) * k as f64 / GRID as f64;
        let d = (pa.derivatives(s, 0)[0] - pb.derivatives(s, 0)[0]).norm_squared();
        if d < best.0 {
            best = (d, s);
        }
    }
    let m = Minimum {
        lower: f64::NEG_INFINITY,
        upper: best.0,
        arg: best.1,
        boxes: GRID as u64 + 1,
        converged: false,
    };
    (m, false)
}

/// Runs the claim.
pub(crate) fn run(cx: &Context<'_>) -> Outcome {
    let f = &cx.problem.formation;
    let n = f.robots.len();
    let name = |i: usize| f.robots[i].name.clone();
    let mut out = Outcome::new(Status::Proved, json!({}));
    // Start positions.
    let mut closest_start: Option<(f64, usize, usize)> = None;
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&f.robots[i].start, &f.robots[j].start);
            let d = (a.x - b.x).hypot(a.y - b.y);
            if closest_start.is_none_or(|(c, _, _)| d < c) {
                closest_start = Some((d, i, j));
            }
        }
    }
    // Desired positions at equal s.
    let mut closest_desired: Option<(Minimum, bool, usize, usize)> = None;
    let mut all_certified = true;
    let mut all_enclosed = true;
    let mut min_lower = f64::INFINITY;
    let coarse = if n >= COARSE_ROBOTS { coarse_positions(cx) } else { vec![None; n] };
    let memo = PathMemo::new(MEMO_ENTRIES);
    for i in 0..n {
        for j in i + 1..n {
            // A pair proved no closer than the closest so far changes neither the
            // closest pair nor the smallest lower bound (the closest's is below it).
            let cutoff = match &closest_desired {
                Some((c, true, ..)) if all_enclosed => c.upper,
                _ => f64::INFINITY,
            };
            // The coarse boxes prove most pairs of a large formation so, without a
            // branch and bound: what `closest` would conclude, certified and converged.
            if let (Some(a), Some(b)) = (&coarse[i], &coarse[j]) {
                let lower = coarse_gap2_lower(a, b);
                if lower > cutoff {
                    min_lower = min_lower.min(lower);
                    continue;
                }
            }
            let (m, certified) = closest(cx, &memo, i, j, cutoff);
            if cx.cancelled() {
                return Outcome::stopped();
            }
            all_certified &= certified && m.converged;
            all_enclosed &= certified;
            min_lower = min_lower.min(m.lower);
            if closest_desired.as_ref().is_none_or(|(c, ..)| m.upper < c.upper) {
                closest_desired = Some((m, certified, i, j));
            }
        }
    }
    let r = f.safety_radius;
    out.evidence = json!({
        "s_range": [cx.s_range.0, cx.s_range.1],
        "safety_radius": r,
        "coincidence_tolerance": cx.tol.coincidence,
        "closest_start": closest_start.map(|(d, i, j)| json!({ "robots": [name(i), name(j)], "distance": d })),
        "closest_desired": closest_desired.as_ref().map(|(m, c, i, j)| json!({
            "robots": [name(*i), name(*j)],
            "s": m.arg,
            "distance_upper": m.upper.max(0.0).sqrt(),
            "distance_lower": min_lower.is_finite().then(|| min_lower.max(0.0).sqrt()),
            "certified": c,
        })),
    });
    if let Some((d, i, j)) = closest_start {
        if d <= cx.tol.coincidence {
            let s = &f.robots[i].start;
            out.status = Status::Refuted;
            out.summary = format!("`{}` and `{}` start at the same position", name(i), name(j));
            out.reason = Some(format!(
                "robots `{}` and `{}` both start at ({}, {}) (distance {d:e}); no real formation can start there",
                name(i),
                name(j),
                s.x,
                s.y
            ));
            out.counterexample =
                Some(json!({ "robots": [name(i), name(j)], "position": [s.x, s.y], "distance": d }));
            return out;
        }
        if let Some(r) = r.filter(|&r| d < r) {
            out.warnings.push(format!(
                "robots `{}` and `{}` start {d:.4} m apart, closer than the safety radius {r}",
                name(i),
                name(j)
            ));
        }
    }
    let Some((m, _, i, j)) = closest_desired else {
        out.summary = if n < 2 { "a single robot".into() } else { "distinct start positions".into() };
        return out;
    };
    let (dmin, dlow) = (m.upper.max(0.0).sqrt(), min_lower.max(0.0).sqrt());
    out.summary =
        format!("closest desired positions {dmin:.4} m (`{}`, `{}` at s = {:.4})", name(i), name(j), m.arg);
    match r {
        None => {
            if m.upper <= cx.tol.coincidence.powi(2) {
                out.warnings.push(format!(
                    "the desired positions of `{}` and `{}` coincide at s = {}",
                    name(i),
                    name(j),
                    m.arg
                ));
            }
        }
        // r² enclosed, so that rounding cannot decide either way.
        Some(r) if m.upper < Interval::point(r).sqr().lo() => {
            out.status = Status::Refuted;
            out.reason = Some(format!(
                "at s = {}, the desired positions of `{}` and `{}` are {dmin} m apart, closer than the safety radius {r}",
                m.arg,
                name(i),
                name(j)
            ));
            out.counterexample = Some(
                json!({ "robots": [name(i), name(j)], "s": m.arg, "distance": dmin, "safety_radius": r }),
            );
        }
        Some(r) if all_certified && min_lower.is_finite() && min_lower >= Interval::point(r).sqr().hi() => {}
        Some(r) => {
            out.status = if all_enclosed { Status::Inconclusive } else { Status::Held };
            if !all_enclosed {
                out.warnings.push(format!(
                    "the closest approach {dmin:.4} m ≥ {r} was found on a grid, not certified (no interval enclosure)"
                ));
            } else if !all_certified {
                out.status = Status::Inconclusive;
                out.reason = Some(format!(
                    "the bisection budget ran out with the closest approach in [{dlow}, {dmin}] m, safety radius {r}"
                ));
            } else {
                out.reason = Some(format!(
                    "the bounds [{dlow}, {dmin}] m on the closest approach do not decide it against {r}"
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::smoothness;

    /// `(atan2(sin s, cos s), 0)` with the language's derivative formula (1, 0).
    #[derive(Debug)]
    struct Saw;
    impl IntervalPath for Saw {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            let (sn, cs) = (s.sin(), s.cos());
            for (k, o) in out.iter_mut().enumerate() {
                *o = [
                    if k == 0 {
                        sn.atan2(cs)
                    } else if k == 1 {
                        Interval::ONE
                    } else {
                        Interval::ZERO
                    },
                    Interval::ZERO,
                ];
            }
            smoothness::atan2(sn, cs)
        }
    }

    /// The point `(π, 0)`.
    #[derive(Debug)]
    struct Point;
    impl IntervalPath for Point {
        fn eval_interval(&self, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
            for (k, o) in out.iter_mut().enumerate() {
                *o = [if k == 0 { Interval::PI } else { Interval::ZERO }, Interval::ZERO];
            }
            smoothness::entire(&[s])
        }
    }

    /// Pairs bounded in order through one shared memo give the brackets of pairs bounded
    /// each afresh, bit for bit, with and without cutoffs (Fig. 4's three paths).
    #[test]
    fn the_shared_path_memo_changes_no_bracket() {
        let paths = formation_core::reference::fig4_paths();
        let robot = |k: usize| (k, &paths[k] as &dyn IntervalPath);
        let shared = PathMemo::new(MEMO_ENTRIES);
        for cutoff in [f64::INFINITY, 0.5] {
            for (i, j) in [(0, 1), (0, 2), (1, 2)] {
                let bracket = |memo: &PathMemo| {
                    let rough = Rough::default();
                    let gap = |s| gap2(memo, robot(i), robot(j), s, &rough);
                    let m = minimise_above(2.0, 155.6, gap, PAIR_BUDGET, cutoff, None);
                    (m.lower.to_bits(), m.upper.to_bits(), m.arg.to_bits(), m.boxes, m.converged)
                };
                assert_eq!(bracket(&shared), bracket(&PathMemo::new(0)), "({i}, {j}), cutoff {cutoff}");
            }
        }
        assert!(shared.seen.borrow().len() > 100);
    }

    #[test]
    fn gap_across_a_jump_keeps_the_natural_enclosure() {
        // On [3, 3.3] the sawtooth jumps at π: |saw(3) − π|² ≈ 0.02 but at 3.15 it is
        // ≈ 39.4; a mean-value form around 3.15 with the formula's derivative would give
        // ≈ [37.5, 41.3] and miss 0.02.
        let rough = Rough::default();
        let memo = PathMemo::new(0);
        let e = gap2(&memo, (0, &Saw), (1, &Point), Interval::new(3.0, 3.3), &rough);
        let true_at_3 = (3.0f64.sin().atan2(3.0f64.cos()) - std::f64::consts::PI).powi(2);
        assert!(e.contains(true_at_3), "{e} misses {true_at_3}");
        assert!(rough.describe().unwrap().contains("atan2 crosses its branch cut"));
        // Away from the cut the centred form is used and tight.
        let rough = Rough::default();
        let e = gap2(&memo, (0, &Saw), (1, &Point), Interval::new(1.0, 1.001), &rough);
        assert!(rough.get().is_none() && e.width() < 1e-2, "{e}");
        // The re-check of a refutation at a point agrees with the enclosure there.
        let v = gap2_at(&Saw, &Point, 3.0);
        assert!(v >= true_at_3 && v < true_at_3 * (1.0 + 1e-12));
    }
}
