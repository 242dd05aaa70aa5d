//! Rigorous bounds on the minimum of a function of one variable over an interval,
//! by interval evaluation refined by bisection (branch and bound, docs/theory.md section 9).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::cancel::Cancel;
use crate::interval::Interval;
use crate::smoothness::Smoothness;

/// The minimum of f over a range, bracketed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimum {
    /// A certified lower bound on `min f` (−∞ if some enclosure was unbounded or NaI).
    pub lower: f64,
    /// A certified upper bound on `min f`: the upper end of f's enclosure at `arg`.
    pub upper: f64,
    /// The point where the smallest upper bound was found: where the minimum is approached.
    pub arg: f64,
    /// Boxes evaluated.
    pub boxes: u64,
    /// Whether the gap closed within the budget, or ([`minimise_above`]) the minimum
    /// was proved at or above the cutoff.
    pub converged: bool,
}

/// When to stop and how much to spend.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Budget {
    /// Stop when `upper − lower ≤ max(rel · |upper|, abs)`.
    pub rel: f64,
    /// Absolute gap, see `rel`.
    pub abs: f64,
    /// Largest number of boxes evaluated.
    pub max_boxes: u64,
}

impl Default for Budget {
    fn default() -> Self {
        Budget { rel: 1e-6, abs: 0.0, max_boxes: 20_000 }
    }
}

/// A box with the lower end of f's enclosure on it; the heap pops the smallest.
struct Candidate {
    lower: f64,
    x: Interval,
}

impl PartialEq for Candidate {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Candidate {}
impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        // Reversed: BinaryHeap is a max-heap. Ties broken by position, for determinism.
        other.lower.total_cmp(&self.lower).then_with(|| other.x.lo().total_cmp(&self.x.lo()))
    }
}

/// The lower end of an enclosure, −∞ for NaI (the box may then hold anything).
fn lower_of(e: Interval) -> f64 {
    if e.is_nai() {
        f64::NEG_INFINITY
    } else {
        e.lo()
    }
}

/// Brackets `min f` over `[lo, hi]`. `f` must enclose the function over any
/// interval it is given (a point interval included).
pub fn minimise(lo: f64, hi: f64, f: impl Fn(Interval) -> Interval, budget: Budget) -> Minimum {
    minimise_until(lo, hi, f, budget, None)
}

/// [`minimise`], stopped as if its budget ran out (a certified bracket, `converged`
/// false) once `cancel` is set; checked before every box is split.
pub fn minimise_until(
    lo: f64,
    hi: f64,
    f: impl Fn(Interval) -> Interval,
    budget: Budget,
    cancel: Option<&Cancel>,
) -> Minimum {
    minimise_above(lo, hi, f, budget, f64::INFINITY, cancel)
}

/// [`minimise_until`] that also stops once `min f ≥ cutoff` is proved (every box left
/// has its lower bound at or above `cutoff`): the bracket is then certified but may be
/// wide, `lower ≥ cutoff` (or `lower = upper`) and `converged` is true. A caller that
/// only needs to know whether `min f` is below `cutoff`, and how far below, loses
/// nothing; with `cutoff = +∞` this is [`minimise_until`].
pub fn minimise_above(
    lo: f64,
    hi: f64,
    f: impl Fn(Interval) -> Interval,
    budget: Budget,
    cutoff: f64,
    cancel: Option<&Cancel>,
) -> Minimum {
    let mut best =
        Minimum { lower: f64::NEG_INFINITY, upper: f64::INFINITY, arg: lo, boxes: 0, converged: false };
    let range = Interval::new(lo, hi);
    if range.is_nai() {
        return best;
    }
    let probe = |x: f64, best: &mut Minimum| {
        let e = f(Interval::point(x));
        best.boxes += 1;
        if !e.is_nai() && e.hi() < best.upper {
            best.upper = e.hi();
            best.arg = x;
        }
    };
    probe(lo, &mut best);
    probe(hi, &mut best);
    let mut heap = BinaryHeap::new();
    heap.push(Candidate { lower: lower_of(f(range)), x: range });
    best.boxes += 1;
    // The smallest lower bound of boxes set aside (gap closed there, or too narrow to split).
    let mut discarded = f64::INFINITY;
    let gap = |upper: f64, b: &Budget| (b.rel * upper.abs()).max(b.abs);
    while let Some(c) = heap.pop() {
        if c.lower >= best.upper - gap(best.upper, &budget) {
            best.lower = c.lower.min(discarded).min(best.upper);
            best.converged = true;
            return best;
        }
        // Every box left is at or above the cutoff; boxes set aside count too.
        if c.lower >= cutoff && discarded >= cutoff {
            best.lower = c.lower.min(discarded).min(best.upper);
            best.converged = true;
            return best;
        }
        if best.boxes >= budget.max_boxes || cancel.is_some_and(Cancel::is_cancelled) {
            best.lower = c.lower.min(discarded);
            return best;
        }
        let (a, b) = c.x.bisect();
        if a.hi() <= a.lo() || b.hi() <= b.lo() {
            discarded = discarded.min(c.lower);
            continue;
        }
        probe(a.hi(), &mut best);
        for half in [a, b] {
            let lower = lower_of(f(half)).max(c.lower);
            best.boxes += 1;
            if lower < best.upper - gap(best.upper, &budget) {
                heap.push(Candidate { lower, x: half });
            } else {
                discarded = discarded.min(lower);
            }
        }
    }
    best.lower = discarded.min(best.upper);
    best.converged = true;
    best
}

/// The mean-value (centred) form intersected with the natural enclosure:
/// `f(S) ⊆ f(m) + f'(S)(S − m)`, which shrinks quadratically with the width of S
/// and so defeats the dependency problem (e.g. `ξᵢ(s) − ξⱼ(s)` for parallel paths).
/// `f_df(S)` returns the natural enclosures of f and of the formula of f' over S,
/// and whether f is smooth on S. The mean-value theorem needs f to be C¹ on S, so
/// where `f_df` reports [`Smoothness::NotSmooth`] (e.g. `atan2` across its branch
/// cut, where the formula of f' misses a jump) only the natural enclosure is used.
pub fn centred(s: Interval, f_df: impl Fn(Interval) -> (Interval, Interval, Smoothness)) -> Interval {
    taylor(s, |x| {
        let (f, df, smooth) = f_df(x);
        ([f, df], smooth)
    })
}

/// Taylor forms of orders 1 to `N − 1` intersected with the natural enclosure (the
/// branch and bound's arithmetic, docs/soundness.md section "Arithmetic"): for f
/// of class C^k on S, `f(S) ⊆ Σ_{i<k} f⁽ⁱ⁾(m)(S − m)ⁱ/i! + f⁽ᵏ⁾(S)(S − m)ᵏ/k!` for every
/// k < N (the Lagrange remainder; k = 1 is the centred form of [`centred`]). The
/// overestimate of order k shrinks like the width of S to the power k + 1, which is
/// what a nearly constant f needs (the distance within a rigid formation, the speed
/// along a circle), where the centred form needs far narrower boxes.
/// `f_d(S)` returns the natural enclosures `[f, f', …, f⁽ᴺ⁻¹⁾]` (of f and of the
/// formulas of its derivatives) over S, and whether f is smooth on S; where it is not,
/// only the natural enclosure is used.
/// At the centre m only `f(m), …, f⁽ᴺ⁻²⁾(m)` are read: callers may leave the last
/// entry of a point evaluation unevaluated.
pub fn taylor<const N: usize>(
    s: Interval,
    f_d: impl Fn(Interval) -> ([Interval; N], Smoothness),
) -> Interval {
    taylor_flagged(s, f_d).0
}

/// [`taylor`], and whether f is smooth on S (the flag of `f_d(S)`), for a caller that
/// records where it was not.
pub fn taylor_flagged<const N: usize>(
    s: Interval,
    f_d: impl Fn(Interval) -> ([Interval; N], Smoothness),
) -> (Interval, Smoothness) {
    let (over, smooth) = f_d(s);
    let natural = over[0];
    if N < 2 || s.lo() == s.hi() || !smooth.is_smooth() {
        return (natural, smooth);
    }
    let m = s.mid();
    let (at, _) = f_d(Interval::point(m));
    let h = s - m;
    let mut out = natural;
    // Σ_{i<k} f⁽ⁱ⁾(m) hⁱ/i!, built up order by order; hᵏ through h² so that an even
    // power is [0, rᵏ], not [−rᵏ, rᵏ].
    let mut poly = at[0];
    let mut factorial = 1.0;
    for k in 1..N {
        factorial *= k as f64;
        let half = h.sqr().powi((k / 2) as i32);
        let hk = if k % 2 == 0 { half } else { half * h } / Interval::point(factorial);
        let form = poly + over[k] * hk;
        match out.intersect(form) {
            Some(x) if !x.is_nai() => out = x,
            // Disjoint only by a rounding slip; NaI where one form failed: keep the other.
            _ if out.is_nai() => out = form,
            _ => {}
        }
        if k + 1 < N {
            poly += at[k] * hk;
        }
    }
    (out, smooth)
}

/// Whether a function is positive on a range, decided by branch and bound.
#[derive(Clone, Copy, Debug, PartialEq)]
// Exhaustive on purpose: proved, refuted or undecided is the whole trichotomy, and
// a caller must handle each (a wildcard arm could hide a new "proved").
pub enum Positivity {
    /// `inf f > 0`: the certified lower bound of the minimum is positive.
    Proved,
    /// A witness: the enclosure of `f` at the point `t` has upper end `upper ≤ 0`.
    Refuted {
        /// Where.
        t: f64,
        /// The upper end of the enclosure of `f(t)`, ≤ 0.
        upper: f64,
    },
    /// Neither within the budget: `inf f` is in `[lower, upper]` with `lower ≤ 0 < upper`,
    /// `upper` attained (enclosed) at `t`.
    Undecided {
        /// Certified lower bound of `inf f` (−∞ if some enclosure was unbounded).
        lower: f64,
        /// Upper bound of `inf f`.
        upper: f64,
        /// Where `upper` was found.
        t: f64,
    },
}

impl Positivity {
    /// Whether positivity is proved.
    pub fn is_proved(&self) -> bool {
        matches!(self, Positivity::Proved)
    }

    /// Decides from a bracket of the minimum. A refutation is re-checked: `f` is
    /// evaluated again on the point interval of the witness.
    pub fn of(m: &Minimum, f: impl Fn(Interval) -> Interval) -> Positivity {
        if m.lower > 0.0 {
            return Positivity::Proved;
        }
        let at = f(Interval::point(m.arg));
        if !at.is_nai() && at.hi() <= 0.0 {
            return Positivity::Refuted { t: m.arg, upper: at.hi() };
        }
        Positivity::Undecided { lower: m.lower, upper: m.upper, t: m.arg }
    }
}

/// Brackets `max f` over `[lo, hi]`, as `−min(−f)`: in the result `lower` and
/// `upper` bound the maximum from below and above.
pub fn maximise(lo: f64, hi: f64, f: impl Fn(Interval) -> Interval, budget: Budget) -> Minimum {
    maximise_until(lo, hi, f, budget, None)
}

/// [`maximise`] stopped by `cancel` as [`minimise_until`].
pub fn maximise_until(
    lo: f64,
    hi: f64,
    f: impl Fn(Interval) -> Interval,
    budget: Budget,
    cancel: Option<&Cancel>,
) -> Minimum {
    let m = minimise_until(lo, hi, |x| -f(x), budget, cancel);
    Minimum { lower: -m.upper, upper: -m.lower, ..m }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::smoothness::Singularity;

    #[test]
    fn brackets_a_parabola() {
        // (x − 1/3)² + 2 on [−3, 5]: min 2 at 1/3.
        let m = minimise(-3.0, 5.0, |x| (x - 1.0 / 3.0).sqr() + 2.0, Budget::default());
        assert!(m.converged);
        assert!(m.lower <= 2.0 && m.upper >= 2.0 && m.upper - m.lower < 1e-5);
        assert!((m.arg - 1.0 / 3.0).abs() < 1e-2);
    }

    #[test]
    fn centred_form_cancels_dependency() {
        // f(s) = (0.1 s) − (0.1 s) + 1 ≡ 1: the natural form is wide, the centred one exact-ish.
        let f_df = |s: Interval| (s * 0.1 - s * 0.1 + 1.0, Interval::point(0.1) - 0.1, Smoothness::Smooth);
        let s = Interval::new(0.0, 100.0);
        assert!(f_df(s).0.width() > 10.0);
        let c = centred(s, f_df);
        assert!(c.contains(1.0) && c.width() < 1e-12, "{c}");
    }

    /// `sin²s + cos²s ≡ 1` with its derivative formulas (all exact zeros only in exact
    /// arithmetic): the forms' overestimate falls like the width to the power N.
    fn pythagoras<const N: usize>(s: Interval) -> ([Interval; N], Smoothness) {
        let (sn, cs) = (s.sin(), s.cos());
        // g = sn² + cs²; g' = 2 sn cs − 2 cs sn; g'' = 2(cs² − sn²) − 2(cs² − sn²); …
        let d1 = sn * cs * 2.0 - cs * sn * 2.0;
        let d2 = (cs.sqr() - sn.sqr()) * 2.0 - (cs.sqr() - sn.sqr()) * 2.0;
        let d3 = sn * cs * -8.0 + cs * sn * 8.0;
        let all = [sn.sqr() + cs.sqr(), d1, d2, d3];
        (std::array::from_fn(|k| all[k]), Smoothness::Smooth)
    }

    #[test]
    fn taylor_forms_gain_an_order_each() {
        let width = |n: usize, w: f64| {
            let s = Interval::new(0.3, 0.3 + w);
            let e = match n {
                1 => taylor::<1>(s, pythagoras::<1>),
                2 => taylor::<2>(s, pythagoras::<2>),
                _ => taylor::<4>(s, pythagoras::<4>),
            };
            assert!(e.contains(1.0), "{e}");
            e.width()
        };
        // Natural only (N = 1): the width falls like w; the centred form like w²; the
        // third-order form like w⁴ (until the rounding floor).
        assert!(width(1, 0.2) / width(1, 0.1) > 1.8);
        assert!(width(2, 0.2) / width(2, 0.1) > 3.5);
        assert!(width(4, 0.2) / width(4, 0.1) > 12.0);
        assert!(width(4, 0.1) < 1e-2 * width(2, 0.1), "{} vs {}", width(4, 0.1), width(2, 0.1));
        // A box that is not smooth gets the natural enclosure only.
        let rough = |s: Interval| {
            let (v, _) = pythagoras::<4>(s);
            (v, Smoothness::NotSmooth(Singularity::Sqrt))
        };
        let s = Interval::new(0.3, 0.5);
        assert_eq!(taylor(s, rough), pythagoras::<4>(s).0[0]);
    }

    /// The claims' parts leave a centre's highest entry ENTIRE (they do not evaluate
    /// it there): the forms must not read it.
    #[test]
    fn a_centres_highest_part_is_never_read() {
        let s = Interval::new(0.3, 0.45);
        let want = taylor::<4>(s, pythagoras::<4>);
        let blind = |x: Interval| {
            let (mut v, flag) = pythagoras::<4>(x);
            if x.lo() == x.hi() {
                v[3] = Interval::NAI;
            }
            (v, flag)
        };
        let got = taylor::<4>(s, blind);
        assert_eq!((got.lo().to_bits(), got.hi().to_bits()), (want.lo().to_bits(), want.hi().to_bits()));
    }

    proptest::proptest! {
        /// Every point value of `e^{s/2} sin 3s` on a random box lies in the Taylor
        /// enclosure of order 3 (the derivatives by the product rule).
        #[test]
        fn taylor_encloses_every_point(lo in -5.0f64..5.0, w in 1e-6f64..2.0, t in 0.0f64..=1.0) {
            let f = |s: Interval| {
                let (e, sn, cs) = ((s * 0.5).exp(), (s * 3.0).sin(), (s * 3.0).cos());
                let d = [
                    e * sn,
                    e * (sn * 0.5 + cs * 3.0),
                    e * (sn * -8.75 + cs * 3.0),
                    e * (sn * -13.375 - cs * 24.75),
                ];
                (d, Smoothness::Smooth)
            };
            let s = Interval::new(lo, lo + w);
            let x = lo + t * w;
            let v = (0.5 * x).exp() * (3.0 * x).sin();
            let e = taylor(s, f);
            proptest::prop_assert!(e.lo() <= v + 1e-12 * v.abs().max(1.0) && v - 1e-12 * v.abs().max(1.0) <= e.hi(), "{e} misses {v}");
        }
    }

    #[test]
    fn positivity_finds_a_dip_between_grid_points() {
        // 1 − 50 exp(−1e6 (t − 50.005)²) on [0, 100]: negative only on a width ~3e-3
        // around 50.005, which a 10,001-point grid (step 0.01) misses.
        let f = |t: Interval| Interval::ONE - ((t - 50.005).sqr() * -1e6).exp() * 50.0;
        let grid_min =
            (0..=10_000).map(|k| 1.0 - 50.0 * (-1e6 * (k as f64 * 0.01 - 50.005f64).powi(2)).exp());
        assert!(grid_min.fold(f64::INFINITY, f64::min) > 0.0, "the grid must miss the dip");
        let m = minimise(0.0, 100.0, f, Budget { rel: 1e-9, abs: 1e-12, max_boxes: 20_000 });
        match Positivity::of(&m, f) {
            Positivity::Refuted { t, upper } => {
                assert!(upper <= 0.0 && (t - 50.005).abs() < 2e-3, "{t} {upper}");
            }
            other => panic!("{other:?}"),
        }
        // A positive function is proved positive; one whose margin is below rounding is undecided.
        let m = minimise(0.0, 100.0, |t| (t - 3.0).sqr() + 0.5, Budget::default());
        assert_eq!(Positivity::of(&m, |t| (t - 3.0).sqr() + 0.5), Positivity::Proved);
        // sin² + cos² − 1 + 1e-20 > 0, but rounding hides the margin from intervals.
        let g = |t: Interval| t.sin().sqr() + t.cos().sqr() - 1.0 + 1e-20;
        let m = minimise(0.0, 100.0, g, Budget { max_boxes: 2_000, ..Budget::default() });
        assert!(matches!(Positivity::of(&m, g), Positivity::Undecided { .. }));
    }

    #[test]
    fn centred_form_is_not_used_across_a_jump() {
        // The sawtooth f(s) = atan2(sin s, cos s) on [3, 3.3] jumps from π to −π at s = π,
        // but the formula of f' is 1: around f(3.15) = 3.15 − 2π the mean-value form gives
        // ≈ [−3.29, −2.98], which misses f(3) = 3. Flagged non-smooth, only the natural
        // form ([−π, π]) is used.
        let f_df = |s: Interval| {
            let f = s.sin().atan2(s.cos());
            let flag = crate::smoothness::atan2(s.sin(), s.cos());
            (f, Interval::ONE, flag)
        };
        let s = Interval::new(3.0, 3.3);
        assert_eq!(f_df(s).2, Smoothness::NotSmooth(Singularity::Atan2Cut));
        let c = centred(s, f_df);
        let true_value = 3.0f64.sin().atan2(3.0f64.cos());
        assert!((true_value - 3.0).abs() < 1e-15);
        assert!(c.contains(true_value), "{c}");
        // The same call with the flag forced smooth shows what the check prevents.
        let lie = centred(s, |s| (f_df(s).0, f_df(s).1, Smoothness::Smooth));
        assert!(!lie.contains(true_value), "{lie}");
    }

    #[test]
    fn maximum_of_sine() {
        let m = maximise(0.0, 3.0, |x| x.sin(), Budget::default());
        assert!(m.lower <= 1.0 && m.upper >= 1.0 && m.upper - m.lower < 1e-5);
    }

    #[test]
    fn a_cancelled_search_stops_unconverged_with_a_certified_bracket() {
        // (x − 1/3)² + 2 on [−3, 5], the flag set at the 10th enclosure.
        let calls = std::cell::Cell::new(0);
        let cancel = Cancel::new();
        let f = |x: Interval| {
            calls.set(calls.get() + 1);
            if calls.get() == 10 {
                cancel.cancel();
            }
            (x - 1.0 / 3.0).sqr() + 2.0
        };
        let m = minimise_until(-3.0, 5.0, f, Budget::default(), Some(&cancel));
        assert!(!m.converged && m.lower <= 2.0 && m.upper >= 2.0, "{m:?}");
        // Stopped before the next split: at most the two halves and a probe after the flag.
        assert!(calls.get() <= 13, "{}", calls.get());
        let full = minimise(-3.0, 5.0, |x| (x - 1.0 / 3.0).sqr() + 2.0, Budget::default());
        assert!(full.converged && full.boxes > 30, "{full:?}");
        // Without a flag, or with one never set: minimise, bit for bit.
        let unset = minimise_until(
            -3.0,
            5.0,
            |x| (x - 1.0 / 3.0).sqr() + 2.0,
            Budget::default(),
            Some(&Cancel::new()),
        );
        assert_eq!(unset, full);
    }

    #[test]
    fn a_cutoff_stops_once_the_minimum_is_proved_above_it() {
        // (x − 1/3)² + 2 on [−3, 5]: min 2. Either the search stops with lower ≥ cutoff,
        // or it is the full search, bit for bit; the bracket always holds the minimum.
        let f = |x: Interval| (x - 1.0 / 3.0).sqr() + 2.0;
        let full = minimise(-3.0, 5.0, f, Budget::default());
        for cutoff in [f64::NEG_INFINITY, -1.0, 0.0, 1.0, 1.9, 1.99, 2.0, 2.01, 2.5, 10.0, f64::INFINITY] {
            let m = minimise_above(-3.0, 5.0, f, Budget::default(), cutoff, None);
            assert!(m.converged, "{cutoff}: {m:?}");
            assert!(m.lower <= 2.0 && m.upper >= 2.0, "{cutoff}: {m:?}");
            assert!(m.lower >= cutoff || m == full, "{cutoff}: {m:?} against {full:?}");
            if cutoff > 2.0 {
                assert_eq!(m, full, "{cutoff}: a cutoff above the minimum changes nothing");
            }
        }
        let early = minimise_above(-3.0, 5.0, f, Budget::default(), 1.0, None);
        assert!(early.boxes < full.boxes / 4, "{} boxes against {}", early.boxes, full.boxes);
        // Boxes set aside below the cutoff keep it from stopping early: cos + 2 on [0, 20]
        // has min 1 at π and 3π; a cutoff of 0.5 stops with a lower bound of at least 0.5.
        let g = |x: Interval| x.cos() + 2.0;
        let m = minimise_above(0.0, 20.0, g, Budget::default(), 0.5, None);
        assert!(m.converged && m.lower >= 0.5 && m.lower <= 1.0, "{m:?}");
    }

    #[test]
    fn never_claims_more_than_it_knows() {
        // 1/x on [−1, 1] has no lower bound: NaI / infinite enclosures keep lower at −∞.
        let m = minimise(-1.0, 1.0, |x| Interval::ONE / x, Budget { max_boxes: 200, ..Budget::default() });
        assert_eq!(m.lower, f64::NEG_INFINITY);
        assert!(!m.converged);
    }
}
