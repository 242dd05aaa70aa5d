//! Rigorous bounds on ω₀(t) over `[0, t_end]`: inf and sup by branch and bound on the
//! interval evaluation of its instruction list (docs/theory.md section 9), and whether ω₀ is
//! positive there. The language refuses a file with a re-checked witness of
//! `ω₀(t) ≤ 0`, warns when the budget cannot decide, and `verify` treats every claim
//! that needs forward motion as inconclusive then (issue 12).

pub use formation_core::bounds::Positivity;
use formation_core::bounds::{maximise, minimise, Budget, Minimum};
use formation_core::interval::Interval;

use crate::code::Code;

/// The budget: a narrow dip must be found, so up to 20,000 boxes per bound.
const BUDGET: Budget = Budget { rel: 1e-9, abs: 1e-12, max_boxes: 20_000 };

/// Upper bound on boxes × instructions per bound, so that a huge ω₀ expression
/// cannot make the check slow (it is then undecided sooner, a warning).
const WORK: usize = 20_000_000;

/// inf and sup of ω₀ over `[0, t_end]`, bracketed, and its positivity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Omega0Bounds {
    /// inf ω₀: `lower` certified.
    pub inf: Minimum,
    /// sup ω₀: `upper` certified.
    pub sup: Minimum,
    /// Whether `ω₀ > 0` on `[0, t_end]` is proved, refuted (witness) or undecided.
    pub positive: Positivity,
    /// A time where ω₀ evaluates to a non-finite value (found on a grid and at the
    /// extremes' arguments), if any: ω₀ must be defined on the whole range.
    pub non_finite: Option<f64>,
}

/// Grid points of the search for non-finite values (positivity is never sampled).
const FINITE_GRID: usize = 1_001;

impl Omega0Bounds {
    /// Bounds ω₀ (group 0 of `code`, a function of `t`) over `[0, t_end]`.
    pub fn of(code: &Code, t_end: f64) -> Omega0Bounds {
        let f = |t: Interval| code.eval(t, 0)[0][0];
        let boxes = (WORK / code.len_for(0).max(1)).clamp(200, BUDGET.max_boxes as usize);
        let budget = Budget { max_boxes: boxes as u64, ..BUDGET };
        let inf = minimise(0.0, t_end, f, budget);
        let sup = maximise(0.0, t_end, f, budget);
        let value = |t: f64| code.with_f64(t, 0, |r| r.get(0, 0));
        let grid = (0..FINITE_GRID).map(|k| t_end * k as f64 / (FINITE_GRID - 1) as f64);
        let non_finite = [inf.arg, sup.arg].into_iter().chain(grid).find(|&t| !value(t).is_finite());
        Omega0Bounds { inf, sup, positive: Positivity::of(&inf, f), non_finite }
    }
}
