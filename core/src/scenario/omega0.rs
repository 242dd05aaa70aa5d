//! The one rigorous bracket of inf and sup ω₀(t) over `[0, t_end]` (docs/theory.md
//! section 9): branch and bound on ω₀'s interval enclosure, and whether ω₀ > 0 there.
//! The language refuses a file with a re-checked witness of `ω₀(t) ≤ 0`, warns when
//! the budget cannot decide, `verify` reads its (21) margin from it, and the
//! default `s_range` its reach.

pub use crate::bounds::Positivity;
use crate::bounds::{maximise, minimise, Budget, Minimum};
use crate::enclosure::IntervalFunction;
use crate::interval::Interval;
use crate::path::ScalarFunction;

/// The budget: a narrow dip must be found, so up to 20,000 boxes per bound.
const BUDGET: Budget = Budget { rel: 1e-9, abs: 1e-12, max_boxes: 20_000 };

/// Upper bound on boxes × [`IntervalFunction::cost`] per bound, so that a huge ω₀
/// expression cannot make the check slow (it is then undecided sooner, a warning).
const WORK: usize = 20_000_000;

/// Grid points of the search for non-finite values (positivity is never sampled).
const FINITE_GRID: usize = 1_001;

/// inf and sup of ω₀ over `[0, t_end]`, bracketed, and its positivity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Omega0Bounds {
    /// inf ω₀: `lower` certified (−∞ without an enclosure).
    pub inf: Minimum,
    /// sup ω₀: `upper` certified (+∞ without an enclosure).
    pub sup: Minimum,
    /// Whether `ω₀ > 0` on `[0, t_end]` is proved, refuted (witness) or undecided.
    pub positive: Positivity,
    /// A time where ω₀ evaluates to a non-finite value (found on a grid and at the
    /// extremes' arguments), if any: ω₀ must be defined on the whole range.
    pub non_finite: Option<f64>,
    /// Whether the brackets come from an interval enclosure (else they are
    /// estimates on a grid and `positive` is undecided).
    pub certified: bool,
}

/// Grid points of the estimate when ω₀ has no enclosure.
const ESTIMATE_GRID: usize = 10_000;

impl Omega0Bounds {
    /// Brackets ω₀ over `[0, t_end]`: by branch and bound on its enclosure or, without
    /// one, estimated on a grid (not certified; positivity then undecided).
    pub fn of(omega0: &dyn ScalarFunction, t_end: f64) -> Omega0Bounds {
        match omega0.enclosure() {
            Some(enclosure) => Self::of_enclosure(enclosure, omega0, t_end),
            None => Self::estimate(omega0, t_end),
        }
    }

    /// Brackets ω₀ over `[0, t_end]` by branch and bound on `enclosure` (which must
    /// enclose `omega0`; tests plant enclosures apart from the function).
    pub fn of_enclosure(
        enclosure: &dyn IntervalFunction,
        omega0: &dyn ScalarFunction,
        t_end: f64,
    ) -> Omega0Bounds {
        let grid = (0..FINITE_GRID).map(|k| t_end * k as f64 / (FINITE_GRID - 1) as f64);
        let f = |t: Interval| enclosure.eval_interval(t);
        let boxes = (WORK / enclosure.cost().max(1)).clamp(200, BUDGET.max_boxes as usize);
        let budget = Budget { max_boxes: boxes as u64, ..BUDGET };
        let inf = minimise(0.0, t_end, f, budget);
        let sup = maximise(0.0, t_end, f, budget);
        let non_finite = [inf.arg, sup.arg].into_iter().chain(grid).find(|&t| !omega0.value(t).is_finite());
        Omega0Bounds { inf, sup, positive: Positivity::of(&inf, f), non_finite, certified: true }
    }

    /// The estimate without an enclosure: extremes on a grid, never certified.
    fn estimate(omega0: &dyn ScalarFunction, t_end: f64) -> Omega0Bounds {
        let (mut lo, mut hi) = ((f64::INFINITY, 0.0), (f64::NEG_INFINITY, 0.0));
        let mut non_finite = None;
        for k in 0..=ESTIMATE_GRID {
            let t = t_end * k as f64 / ESTIMATE_GRID as f64;
            let v = omega0.value(t);
            if !v.is_finite() {
                non_finite = non_finite.or(Some(t));
            }
            if v < lo.0 {
                lo = (v, t);
            }
            if v > hi.0 {
                hi = (v, t);
            }
        }
        let estimate = |lower, upper, arg| Minimum {
            lower,
            upper,
            arg,
            boxes: ESTIMATE_GRID as u64 + 1,
            converged: false,
        };
        let inf = estimate(f64::NEG_INFINITY, lo.0, lo.1);
        Omega0Bounds {
            inf,
            sup: estimate(hi.0, f64::INFINITY, hi.1),
            positive: Positivity::Undecided { lower: f64::NEG_INFINITY, upper: lo.0, t: lo.1 },
            non_finite,
            certified: false,
        }
    }
}
