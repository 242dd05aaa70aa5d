//! Derivative enclosures only where they are derivatives (docs/theory.md section 9).
//!
//! An [`IntervalPath`] returns, with its enclosures, whether the path is C^∞ on the
//! box ([`Smoothness`]). Every bound whose statement presupposes differentiability
//! (|ξ'|² of Assumption 1, the path bounds V̄ and Ω̄, the q-box, s̈₀ from ω₀') reads
//! the derivative outputs through [`derivatives`], which widens them to ENTIRE on a
//! box that is not smooth, so nothing is proved there; [`Rough`] remembers where
//! that happened and why, for the claim's reason.

use std::cell::RefCell;

use formation_core::interval::Interval;
use formation_core::smoothness::{Singularity, Smoothness};

use crate::problem::IntervalPath;

/// Evaluates `path` over `s` into `out` (orders `0 .. out.len()`). Where the path is
/// not smooth on `s`, the outputs of order ≥ 1 are replaced by ENTIRE: they enclose
/// a derivative formula, not the derivative (e.g. `d/ds atan2(sin s, cos s)` is 1,
/// but the function jumps by 2π at s = π). Order 0 is a valid enclosure either way.
pub(crate) fn derivatives(path: &dyn IntervalPath, s: Interval, out: &mut [[Interval; 2]]) -> Smoothness {
    let flag = path.eval_interval(s, out);
    if !flag.is_smooth() {
        for o in out.iter_mut().skip(1) {
            *o = [Interval::ENTIRE; 2];
        }
    }
    flag
}

/// The narrowest box on which an evaluation was not smooth, and why.
#[derive(Debug, Default)]
pub(crate) struct Rough(RefCell<Option<(Interval, Singularity)>>);

impl Rough {
    /// Records `flag` for the box `s`.
    pub fn note(&self, s: Interval, flag: Smoothness) {
        let Some(why) = flag.singularity() else { return };
        let mut r = self.0.borrow_mut();
        let narrower =
            r.is_none_or(|(b, _)| s.width() < b.width() || (s.width() == b.width() && s.lo() < b.lo()));
        if narrower {
            *r = Some((s, why));
        }
    }

    /// The box and the singularity, if any evaluation was not smooth.
    pub fn get(&self) -> Option<(Interval, Singularity)> {
        *self.0.borrow()
    }

    /// `"s ∈ [a, b]: atan2 crosses its branch cut …"`, if any evaluation was not smooth.
    pub fn describe(&self) -> Option<String> {
        self.get().map(|(s, why)| describe(s, why))
    }
}

/// `"s ∈ [a, b]: <why>"` (or `"s = a"` for a point).
pub(crate) fn describe(s: Interval, why: Singularity) -> String {
    if s.lo() == s.hi() {
        format!("s = {}: {why}", s.lo())
    } else {
        format!("s ∈ [{}, {}]: {why}", s.lo(), s.hi())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rough_keeps_the_narrowest_box() {
        let r = Rough::default();
        assert_eq!(r.describe(), None);
        r.note(Interval::new(0.0, 4.0), Smoothness::Smooth);
        assert_eq!(r.get(), None);
        r.note(Interval::new(0.0, 4.0), Smoothness::NotSmooth(Singularity::Sqrt));
        r.note(Interval::new(3.0, 3.5), Smoothness::NotSmooth(Singularity::Atan2Cut));
        r.note(Interval::new(1.0, 2.0), Smoothness::NotSmooth(Singularity::TanPole));
        let d = r.describe().unwrap();
        assert!(d.starts_with("s ∈ [3, 3.5]: atan2 crosses its branch cut"), "{d}");
        assert_eq!(
            describe(Interval::point(1.5), Singularity::TanPole),
            "s = 1.5: tan may reach a pole π/2 + kπ"
        );
    }
}
