//! ω₀'s instruction list as core's [`IntervalFunction`] and [`ScalarFunction`], so
//! that the language brackets inf and sup ω₀ over `[0, t_end]` with core's one
//! rigorous bracket ([`Omega0Bounds::of_enclosure`], branch and bound, docs/theory.md
//! section 9) before the program is assembled. The language refuses a file with a
//! re-checked witness of `ω₀(t) ≤ 0`, warns when the budget cannot decide, and
//! `verify` treats every claim that needs forward motion as inconclusive then.

pub use formation_core::bounds::Positivity;
use formation_core::enclosure::IntervalFunction;
use formation_core::interval::Interval;
pub use formation_core::scenario::Omega0Bounds;
use formation_core::ScalarFunction;

use crate::program::Code;

/// Group 0 of a code in `t`: ω₀ itself.
#[derive(Debug)]
struct Omega0Code<'a>(&'a Code);

impl IntervalFunction for Omega0Code<'_> {
    fn eval_interval(&self, t: Interval) -> Interval {
        self.0.eval(t, 0)[0][0]
    }
    fn cost(&self) -> usize {
        self.0.len_for(0)
    }
}

impl ScalarFunction for Omega0Code<'_> {
    fn max_order(&self) -> usize {
        0
    }
    fn eval_into(&self, t: f64, out: &mut [f64]) {
        if let Some(o) = out.first_mut() {
            *o = self.0.with_f64(t, 0, |r| r.get(0, 0));
        }
    }
}

/// Brackets ω₀ (group 0 of `code`, a function of `t`) over `[0, t_end]`.
pub fn bounds_of(code: &Code, t_end: f64) -> Omega0Bounds {
    let f = Omega0Code(code);
    Omega0Bounds::of_enclosure(&f, &f, t_end)
}
