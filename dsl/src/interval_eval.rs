//! Interval evaluation of compiled programs (docs/theory.md section 9): [`Scalar`] for
//! `formation_core::interval::Interval`, and rigorous enclosures of paths and ω₀.
//!
//! Constants enter as enclosures ([`crate::graph::Const`]): `pi` is
//! `[PI, next_up(PI)]`, and a literal like `0.1` that no f64 represents exactly is
//! `[next_down(0.1), next_up(0.1)]`, so results contain the true real values.

use formation_core::interval::Interval;

use crate::graph::Const;
use crate::program::Program;
use crate::scalar::Scalar;

impl Scalar for Interval {
    fn from_f64(x: f64) -> Self {
        Interval::point(x)
    }
    fn from_const(c: &Const) -> Self {
        Interval::new(c.lo, c.hi)
    }
    fn powi(self, n: i32) -> Self {
        Interval::powi(self, n)
    }
    fn powf(self, y: Self) -> Self {
        Interval::powf(self, y)
    }
    fn sqrt(self) -> Self {
        Interval::sqrt(self)
    }
    fn exp(self) -> Self {
        Interval::exp(self)
    }
    fn ln(self) -> Self {
        Interval::ln(self)
    }
    fn sin(self) -> Self {
        Interval::sin(self)
    }
    fn cos(self) -> Self {
        Interval::cos(self)
    }
    fn tan(self) -> Self {
        Interval::tan(self)
    }
    fn asin(self) -> Self {
        Interval::asin(self)
    }
    fn acos(self) -> Self {
        Interval::acos(self)
    }
    fn atan(self) -> Self {
        Interval::atan(self)
    }
    fn atan2(self, x: Self) -> Self {
        Interval::atan2(self, x)
    }
    fn sinh(self) -> Self {
        Interval::sinh(self)
    }
    fn cosh(self) -> Self {
        Interval::cosh(self)
    }
    fn tanh(self) -> Self {
        Interval::tanh(self)
    }
}

impl Program {
    /// Enclosures of `[x⁽ᵏ⁾, y⁽ᵏ⁾]`, `k = 0 ..= order`, of robot `robot`'s path for
    /// every `s` in the interval `s`.
    pub fn eval_interval(&self, robot: usize, s: Interval, order: usize) -> Vec<[Interval; 2]> {
        self.eval_path(robot, s, order)
    }

    /// Enclosures of `ω₀⁽ᵏ⁾`, `k = 0 ..= order` (≤ 2), for every `t` in `t`.
    pub fn eval_omega0_interval(&self, t: Interval, order: usize) -> Vec<Interval> {
        self.eval_omega0(t, order)
    }
}
